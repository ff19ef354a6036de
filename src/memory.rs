//! The memory budget (`render --max-memory`): the render's large allocations (the shading
//! points, the shading tree, bidir's per-point accumulators) are estimated before they are
//! made, and a render whose resident set would exceed the budget stops there with an error
//! naming the knobs that shrink it, rather than being killed by the system halfway.
//!
//! The default budget is the machine's memory (`MemTotal` of /proc/meminfo); without
//! /proc it is unlimited.

use crate::diag::{Error, Result};
use std::sync::atomic::{AtomicU64, Ordering};

/// `--max-memory` for the readers ([`MemoryBudget::process`]); 0 = not given.
static PROCESS_LIMIT: AtomicU64 = AtomicU64::new(0);

/// A limit on the process's resident memory, and where it came from (for the message).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct MemoryBudget {
    pub limit: u64,
    /// `--max-memory`, or the machine's memory.
    pub from_flag: bool,
}

impl Default for MemoryBudget {
    fn default() -> Self {
        MemoryBudget::unlimited()
    }
}

impl MemoryBudget {
    pub const fn unlimited() -> Self {
        MemoryBudget { limit: u64::MAX, from_flag: false }
    }

    /// The machine's memory (`MemTotal`), or unlimited where it cannot be read.
    pub fn machine() -> Self {
        MemoryBudget { limit: machine_memory().unwrap_or(u64::MAX), from_flag: false }
    }

    pub fn flag(limit: u64) -> Self {
        MemoryBudget { limit, from_flag: true }
    }

    /// The budget of this process's file readers (textures, PLY meshes, VPL files, images
    /// and tiles read by `diff` and `merge`): what [`MemoryBudget::set_process`] set
    /// (`render --max-memory`), else the machine's memory. Readers given a budget
    /// explicitly (the byte-level ones) do not consult it.
    pub fn process() -> Self {
        match PROCESS_LIMIT.load(Ordering::Relaxed) {
            0 => MemoryBudget::machine(),
            l => MemoryBudget::flag(l),
        }
    }

    /// Sets [`MemoryBudget::process`] (the command line does, from `--max-memory`, before it
    /// reads any file).
    pub fn set_process(self) {
        if self.from_flag {
            PROCESS_LIMIT.store(self.limit.max(1), Ordering::Relaxed);
        }
    }

    /// Refuses an allocation of `bytes` for `what` if the resident set now plus `bytes`
    /// exceeds the budget. `knobs` says what makes `what` smaller (e.g. "fewer views, a
    /// lower resolution or fewer samples per pixel").
    pub fn check(&self, what: &str, bytes: u64, knobs: &str) -> Result<()> {
        let resident = current_rss_bytes();
        let need = resident.saturating_add(bytes);
        if need <= self.limit {
            return Ok(());
        }
        let whose = if self.from_flag { "the --max-memory budget" } else { "this machine's memory (the default --max-memory)" };
        Err(Error::new(format!(
            "out of memory budget: {} need {} on top of the {} in use, {} in all, over {} of {}; \
             use {}, or raise --max-memory if the machine has more",
            what,
            format_bytes(bytes),
            format_bytes(resident),
            format_bytes(need),
            whose,
            format_bytes(self.limit),
            knobs
        )))
    }
}

/// `MemTotal` of /proc/meminfo, in bytes.
pub fn machine_memory() -> Option<u64> {
    let s = std::fs::read_to_string("/proc/meminfo").ok()?;
    let kb: u64 = s.lines().find_map(|l| l.strip_prefix("MemTotal:"))?.trim().trim_end_matches("kB").trim().parse().ok()?;
    Some(kb * 1024)
}

/// The resident set size now (Linux `VmRSS`; 0 elsewhere).
pub fn current_rss_bytes() -> u64 {
    let Ok(s) = std::fs::read_to_string("/proc/self/status") else { return 0 };
    s.lines()
        .find_map(|l| l.strip_prefix("VmRSS:"))
        .and_then(|v| v.trim().trim_end_matches("kB").trim().parse::<u64>().ok())
        .map_or(0, |kb| kb * 1024)
}

/// "16G", "512M", "1.5GiB", "2000000000": bytes (K, M, G, T are binary: 1024-based).
pub fn parse_bytes(s: &str) -> std::result::Result<u64, String> {
    let bad = || format!("\"{}\": expected a size such as 16G, 512M or 1048576 (bytes)", s);
    let t = s.trim();
    let lower = t.to_ascii_lowercase();
    let num_end = lower.find(|c: char| !(c.is_ascii_digit() || c == '.')).unwrap_or(lower.len());
    let (num, unit) = lower.split_at(num_end);
    let v: f64 = num.parse().map_err(|_| bad())?;
    let mult: f64 = match unit.trim() {
        "" | "b" => 1.0,
        "k" | "kb" | "kib" => 1024.0,
        "m" | "mb" | "mib" => 1024.0 * 1024.0,
        "g" | "gb" | "gib" => 1024.0 * 1024.0 * 1024.0,
        "t" | "tb" | "tib" => 1024.0f64.powi(4),
        _ => return Err(bad()),
    };
    let b = v * mult;
    if !(1.0..1.8e19).contains(&b) {
        return Err(bad());
    }
    Ok(b as u64)
}

/// Bytes in binary units with three significant digits ("1.50 GiB").
pub fn format_bytes(b: u64) -> String {
    let units = ["B", "KiB", "MiB", "GiB", "TiB"];
    let mut v = b as f64;
    let mut u = 0;
    while v >= 1024.0 && u + 1 < units.len() {
        v /= 1024.0;
        u += 1;
    }
    if u == 0 {
        format!("{} B", b)
    } else {
        format!("{:.2} {}", v, units[u])
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sizes_parse() {
        assert_eq!(parse_bytes("16G").unwrap(), 16 << 30);
        assert_eq!(parse_bytes("512M").unwrap(), 512 << 20);
        assert_eq!(parse_bytes("1.5GiB").unwrap(), 3 << 29);
        assert_eq!(parse_bytes("1000").unwrap(), 1000);
        assert!(parse_bytes("lots").is_err());
        assert!(parse_bytes("0").is_err());
        assert!(parse_bytes("5Q").is_err());
        assert_eq!(format_bytes(3 << 29), "1.50 GiB");
    }

    #[test]
    fn budget_refuses_with_the_knobs() {
        let b = MemoryBudget::flag(1 << 20);
        let e = b.check("shading points", 1 << 30, "fewer views").unwrap_err();
        assert!(e.message.contains("shading points") && e.message.contains("fewer views") && e.message.contains("--max-memory"), "{}", e.message);
        assert!(MemoryBudget::unlimited().check("x", 1 << 40, "").is_ok());
    }
}
