//! A suite's results and their files: the records (`results.json`, `results.csv`), the run
//! they come from, and their reading and writing. Every file is written whole or not at all
//! ([`crate::outfile`]): a suite stopped at any point leaves the `results.json` of its last
//! finished group, which the next run resumes from.

use crate::diag::{Error, Result};
use serde::{Deserialize, Serialize};
use std::path::Path;

/// Error figures against the exact VPL sum (`pipeline::error_vs_exact`'s, storable).
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct ExactError {
    pub points: u64,
    pub rel_rmse: f64,
    pub mean_rel: f64,
    pub max_rel: f64,
    pub term: String,
    /// The outgoing radiance's figures (`stats::ErrorVsExact::outgoing`); absent in records
    /// made before they were measured.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub outgoing: Option<crate::stats::RelErrors>,
}

/// Image metrics against a reference image (`metrics::difference`).
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct ImageError {
    /// What the reference is: a file name, or "vpl" for the `[reference]` render.
    pub reference: String,
    pub relmse: f64,
    pub rmse: f64,
    pub flip: f64,
    /// Largest |mean(a) − mean(b)| / mean(b) over the channels, signed (the energy change).
    pub rel_mean_diff: f64,
}

/// One contender's result on one scene, resolution and spp.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Record {
    pub key: String,
    pub config: String,
    pub scene: String,
    pub width: u32,
    pub height: u32,
    pub spp: u32,
    pub crop: Option<[f32; 4]>,
    pub contender: String,
    pub integrator: String,
    /// Every `--set` string in order (suite, scene, contender).
    pub parameters: Vec<String>,
    pub swept: Option<(String, String)>,
    /// The match_time target ("bidir 2 spp"), for equal-time contenders.
    pub matched: Option<String>,
    /// The generation group (contenders sharing VPLs and shading points).
    pub group: String,
    pub shading_points: u64,
    pub camera_samples: u64,
    pub vpls: u64,
    pub repetitions: u32,
    /// Group setup (`prepare`: VPLs, shading points), shared by the group; 0 for non-VPL.
    pub setup_seconds: f64,
    /// The gather's time (non-VPL contenders: the whole render), one per repetition.
    pub gather_seconds: Vec<f64>,
    /// CPU time of the process (every thread) over each gather: on a machine shared with
    /// other work it varies less than the wall time.
    #[serde(default)]
    pub gather_cpu_seconds: Vec<f64>,
    #[serde(default)]
    pub gather_cpu_median: f64,
    pub gather_median: f64,
    pub gather_min: f64,
    pub gather_max: f64,
    /// Direct light and splatting (`finish`), once.
    pub finish_seconds: f64,
    /// setup + median gather + finish: the render's time without scene loading.
    pub total_seconds: f64,
    /// Process CPU seconds of the setup and of the finish (0 in results written before
    /// they were measured: see [`Record::cpu_total`]).
    #[serde(default)]
    pub setup_cpu_seconds: f64,
    #[serde(default)]
    pub finish_cpu_seconds: f64,
    pub shadow_rays: u64,
    pub counters: serde_json::Value,
    pub error_vs_exact: Option<ExactError>,
    pub image_error: Option<ImageError>,
    /// Files beside results.json.
    pub render_png: Option<String>,
    pub heatmap_png: Option<String>,
    /// What the heatmap compares against (the reference, or another contender).
    pub heatmap_against: Option<String>,
    /// The reference image shown beside the renders, when there is one.
    pub reference_png: Option<String>,
}

/// The machine and run a results file comes from.
#[derive(Clone, Debug, Serialize, Deserialize, Default)]
pub struct RunInfo {
    pub bicluster_version: String,
    pub git_commit: String,
    pub cpu: String,
    pub cores: usize,
    pub threads: usize,
    pub started_utc: String,
    pub load_average_start: String,
    pub load_average_end: String,
    pub command: String,
}

#[derive(Clone, Debug, Serialize, Deserialize, Default)]
pub struct Results {
    pub suite: String,
    pub title: String,
    pub quick: bool,
    pub run: RunInfo,
    /// Seconds of work in this invocation (resumed records keep theirs).
    pub wall_seconds: f64,
    /// The earlier invocations of a resumed suite whose records this one kept (oldest first):
    /// the report must not pass their records off as this run's.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub earlier_runs: Vec<EarlierRun>,
    pub records: Vec<Record>,
}

/// An earlier invocation of a resumed suite.
#[derive(Clone, Debug, Serialize, Deserialize, Default)]
pub struct EarlierRun {
    pub run: RunInfo,
    pub wall_seconds: f64,
    /// Records in its results when it ended.
    pub records: usize,
}

/// The configuration hash of a record: [`crate::fingerprint::hash_bytes`] of its
/// configuration string, as 16 hex digits. A record is resumed only when it is unchanged.
pub fn config_hash(s: &str) -> String {
    crate::fingerprint::hex(crate::fingerprint::hash_bytes(s.as_bytes()))
}

pub fn median(v: &[f64]) -> f64 {
    let mut s = v.to_vec();
    s.sort_by(f64::total_cmp);
    let n = s.len();
    if n == 0 {
        0.0
    } else if n % 2 == 1 {
        s[n / 2]
    } else {
        0.5 * (s[n / 2 - 1] + s[n / 2])
    }
}

impl Record {
    /// The render's process CPU seconds without scene loading: setup + median gather +
    /// finish. What the trade-off and equal-time analyses compare, because on a machine
    /// shared with other work the wall time varies by 2x or more from run to run while the
    /// CPU time does not. Records from before setup and finish had CPU times use their wall
    /// seconds there (a shared group setup, small beside the gather).
    pub fn cpu_total(&self) -> f64 {
        let gather = if self.gather_cpu_median > 0.0 { self.gather_cpu_median } else { self.gather_median };
        let setup = if self.setup_cpu_seconds > 0.0 { self.setup_cpu_seconds } else { self.setup_seconds };
        let finish = if self.finish_cpu_seconds > 0.0 { self.finish_cpu_seconds } else { self.finish_seconds };
        setup + gather + finish
    }
}

pub fn read_loadavg() -> String {
    std::fs::read_to_string("/proc/loadavg").map(|s| s.split_whitespace().take(3).collect::<Vec<_>>().join(" ")).unwrap_or_default()
}

pub fn cpu_model() -> String {
    std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|s| s.lines().find(|l| l.starts_with("model name")).and_then(|l| l.split(':').nth(1)).map(|m| m.trim().to_string()))
        .unwrap_or_default()
}

pub fn git_commit(dir: &Path) -> String {
    std::process::Command::new("git")
        .args(["rev-parse", "--short", "HEAD"])
        .current_dir(dir)
        .output()
        .ok()
        .filter(|o| o.status.success())
        .map(|o| String::from_utf8_lossy(&o.stdout).trim().to_string())
        .unwrap_or_default()
}

/// UTC date and time of the Unix time `t` (seconds), "YYYY-MM-DD HH:MM".
pub fn utc(t: u64) -> String {
    let (days, secs) = ((t / 86400) as i64, t % 86400);
    // Civil from days (Howard Hinnant's algorithm).
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    let y = yoe + era * 400 + if m <= 2 { 1 } else { 0 };
    format!("{:04}-{:02}-{:02} {:02}:{:02}", y, m, d, secs / 3600, secs % 3600 / 60)
}

/// Reads `results.json` of an earlier run, if any.
pub fn load_results(out: &Path) -> Option<Results> {
    read_results(out).ok().flatten()
}

/// Reads `results.json` of an earlier run: `None` when there is none, an error when it
/// cannot be read (it is not overwritten then: it may hold hours of work).
pub fn read_results(out: &Path) -> Result<Option<Results>> {
    let p = out.join("results.json");
    let text = match std::fs::read_to_string(&p) {
        Ok(t) => t,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
        Err(e) => return Err(Error::new(format!("{}: {}", p.display(), e))),
    };
    serde_json::from_str(&text).map(Some).map_err(|e| Error::new(format!("{}: {} (move it away, or run with --fresh to start over)", p.display(), e)))
}

/// Writes results.json and results.csv, each whole or not at all.
pub fn save_results(out: &Path, r: &Results) -> Result<()> {
    let json = serde_json::to_string_pretty(r).map_err(|e| Error::new(e.to_string()))?;
    crate::outfile::write_bytes(&out.join("results.json"), json.as_bytes())?;
    crate::outfile::write_bytes(&out.join("results.csv"), csv_text(r).as_bytes())
}

fn csv_field(s: &str) -> String {
    if s.contains([',', '"', '\n']) {
        format!("\"{}\"", s.replace('"', "\"\""))
    } else {
        s.to_string()
    }
}

pub const CSV_COLUMNS: &[&str] = &[
    "scene", "width", "height", "spp", "contender", "integrator", "parameters", "shading_points", "vpls", "repetitions",
    "setup_seconds", "gather_median", "gather_min", "gather_max", "gather_cpu_median", "finish_seconds", "total_seconds", "total_cpu_seconds", "shadow_rays",
    "rel_rmse", "mean_rel", "max_rel", "error_points", "image_reference", "relmse", "flip", "rel_mean_diff",
    "outgoing_rel_rmse", "outgoing_mean_rel", "outgoing_max_rel",
];

/// results.csv: one row a record (errors empty where not measured).
pub fn csv_text(r: &Results) -> String {
    let mut s = CSV_COLUMNS.join(",") + "\n";
    let opt = |v: Option<f64>| v.map(|x| format!("{}", x)).unwrap_or_default();
    for x in &r.records {
        let e = x.error_vs_exact.as_ref();
        let i = x.image_error.as_ref();
        let row = [
            csv_field(&x.scene),
            x.width.to_string(),
            x.height.to_string(),
            x.spp.to_string(),
            csv_field(&x.contender),
            x.integrator.clone(),
            csv_field(&x.parameters.join(" ")),
            x.shading_points.to_string(),
            x.vpls.to_string(),
            x.repetitions.to_string(),
            format!("{}", x.setup_seconds),
            format!("{}", x.gather_median),
            format!("{}", x.gather_min),
            format!("{}", x.gather_max),
            format!("{}", x.gather_cpu_median),
            format!("{}", x.finish_seconds),
            format!("{}", x.total_seconds),
            format!("{}", x.cpu_total()),
            x.shadow_rays.to_string(),
            opt(e.map(|e| e.rel_rmse)),
            opt(e.map(|e| e.mean_rel)),
            opt(e.map(|e| e.max_rel)),
            e.map(|e| e.points.to_string()).unwrap_or_default(),
            i.map(|i| csv_field(&i.reference)).unwrap_or_default(),
            opt(i.map(|i| i.relmse)),
            opt(i.map(|i| i.flip)),
            opt(i.map(|i| i.rel_mean_diff)),
            opt(e.and_then(|e| e.outgoing).map(|o| o.rel_rmse)),
            opt(e.and_then(|e| e.outgoing).map(|o| o.mean_rel)),
            opt(e.and_then(|e| e.outgoing).map(|o| o.max_rel)),
        ];
        s += &row.join(",");
        s += "\n";
    }
    s
}
