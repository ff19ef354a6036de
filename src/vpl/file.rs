//! The VPL file (`bicluster vpls` writes it, `render --vpls` reads it): one frame's VPL set,
//! written once and shared by every tile, with a header saying where it came from.
//!
//! # Layout (format 3), little-endian
//! ```text
//! bytes 0..8        magic "BCVPL03\n" (the digits are the format)
//! bytes 8..12       u32 H: length of the header text (at most 65536)
//! next H bytes      header text, UTF-8, one "key=value" a line, in this order:
//!                     format=3
//!                     scene=<16 hex>      fingerprint::scene_hash of the scene
//!                     count=<N>           VPLs in the body
//!                     emitters=<E>        how many of them (the last) stand for emitters
//!                     body=<16 hex>       fingerprint::hash_bytes of the body
//!                     writer=bicluster <version>   (informative, not checked)
//!                     gen.<name>=<value>  the generator's parameters and seeds, in order
//! next 8 bytes      u64: fingerprint::hash_bytes of everything before it (header checksum)
//! body              N × 44 bytes: positions (3 f32 each), normals (3 f32), powers (3 f32),
//!                   radii (f32), areas (f32), column after column
//! ```
//! Checked on load, in order: magic and format, header length, header checksum, the fields,
//! the count (at most [`super::MAX_VPLS`]), the body's length (truncated or trailing bytes),
//! the body checksum, finite values. `render --vpls` then compares the scene hash and every
//! generator parameter with its own and names each that differs.

use crate::diag::{Error, Result};
use crate::fingerprint::{hash_bytes, hex, parse_hex};
use std::io::Read;

/// The format this build writes and reads.
pub const FORMAT: u32 = 3;
const MAGIC: &[u8; 8] = b"BCVPL03\n";
/// Older formats, recognised to say so.
const OLD_MAGICS: &[(&[u8; 8], &str)] = &[(b"BCVPL01\n", "1 (no VPL areas)"), (b"BCVPL02\n", "2 (no header: no scene hash, parameters or checksum)")];
/// The longest header text accepted.
pub const MAX_HEADER: usize = 1 << 16;

/// Where a VPL set comes from: what `render --vpls` requires to be its own.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Provenance {
    /// [`crate::fingerprint::scene_hash`] of the scene the VPLs were generated for.
    pub scene_hash: u64,
    /// The generator's parameters and seeds, (name, value) in a fixed order
    /// (`integrators::pipeline::VplSettings::generator`).
    pub generator: Vec<(String, String)>,
    /// How many of the VPLs (the last ones) stand for emitters (`direct=vpl`).
    pub emitters: u64,
}

impl Provenance {
    /// The sampler seed (`--seed`) the set was generated with, if the file records it.
    pub fn sampler_seed(&self) -> Option<u64> {
        self.generator.iter().find(|(k, _)| k == "samplerseed").and_then(|(_, v)| v.parse().ok())
    }

    /// What differs between this file's provenance and what a render expects (`want`), one
    /// phrase per difference; empty when the set may be used. The emitter count is not
    /// compared (the generator parameters decide it).
    pub fn differences(&self, want_scene: u64, want_generator: &[(String, String)]) -> Vec<String> {
        let mut d = Vec::new();
        if self.scene_hash != want_scene {
            d.push(format!(
                "another scene (scene hash {} in the file, {} for this scene: geometry, materials, textures or lights differ)",
                hex(self.scene_hash),
                hex(want_scene)
            ));
        }
        let get = |v: &[(String, String)], k: &str| v.iter().find(|(n, _)| n == k).map(|(_, x)| x.clone());
        let mut keys: Vec<&str> = want_generator.iter().map(|(k, _)| k.as_str()).collect();
        for (k, _) in &self.generator {
            if !keys.contains(&k.as_str()) {
                keys.push(k);
            }
        }
        for k in keys {
            let (file, here) = (get(&self.generator, k), get(want_generator, k));
            if file != here {
                let show = |v: Option<String>| v.unwrap_or_else(|| "(not set)".into());
                d.push(format!("{k} = {} in the file, {} here", show(file), show(here)));
            }
        }
        d
    }
}

/// A VPL file's header as read (or about to be written).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct FileHeader {
    pub format: u32,
    pub provenance: Provenance,
    pub count: u64,
    pub body_checksum: u64,
}

impl FileHeader {
    /// Bytes up to the body: magic, length, text, header checksum.
    pub fn encode(&self) -> Vec<u8> {
        let p = &self.provenance;
        let mut text = format!(
            "format={}\nscene={}\ncount={}\nemitters={}\nbody={}\nwriter=bicluster {}\n",
            self.format,
            hex(p.scene_hash),
            self.count,
            p.emitters,
            hex(self.body_checksum),
            env!("CARGO_PKG_VERSION")
        );
        for (k, v) in &p.generator {
            debug_assert!(!k.contains(['=', '\n']) && !v.contains('\n'));
            text.push_str(&format!("gen.{k}={v}\n"));
        }
        let mut out = Vec::with_capacity(20 + text.len());
        out.extend_from_slice(MAGIC);
        out.extend_from_slice(&(text.len() as u32).to_le_bytes());
        out.extend_from_slice(text.as_bytes());
        let sum = hash_bytes(&out);
        out.extend_from_slice(&sum.to_le_bytes());
        out
    }

    /// Reads and checks the header (everything before the body).
    pub fn read(r: &mut impl Read) -> Result<FileHeader> {
        let mut head = [0u8; 12];
        r.read_exact(&mut head).map_err(|e| Error::new(format!("VPL file: cannot read the header ({e}): empty or truncated")))?;
        let magic: &[u8; 8] = head[..8].try_into().unwrap();
        if let Some((_, what)) = OLD_MAGICS.iter().find(|(m, _)| *m == magic) {
            return Err(Error::new(format!(
                "VPL file: format {what} is no longer read (this build reads format {FORMAT}); write it again with `bicluster vpls`"
            )));
        }
        if magic != MAGIC {
            if &magic[..5] == b"BCVPL" {
                return Err(Error::new(format!(
                    "VPL file: format \"{}\" is not one this build reads (format {FORMAT})",
                    String::from_utf8_lossy(&magic[5..7])
                )));
            }
            return Err(Error::new("VPL file: not a bicluster VPL file (bad magic)"));
        }
        let h = u32::from_le_bytes(head[8..12].try_into().unwrap()) as usize;
        if h > MAX_HEADER {
            return Err(Error::new(format!("VPL file: header length {h} exceeds {MAX_HEADER} bytes: corrupted")));
        }
        let mut text = vec![0u8; h];
        r.read_exact(&mut text).map_err(|_| Error::new("VPL file: truncated inside the header"))?;
        let mut sum = [0u8; 8];
        r.read_exact(&mut sum).map_err(|_| Error::new("VPL file: truncated inside the header"))?;
        let mut all = head.to_vec();
        all.extend_from_slice(&text);
        if hash_bytes(&all) != u64::from_le_bytes(sum) {
            return Err(Error::new("VPL file: the header is corrupted (its checksum does not match)"));
        }
        let text = String::from_utf8(text).map_err(|_| Error::new("VPL file: the header is not UTF-8"))?;
        Self::parse(&text)
    }

    fn parse(text: &str) -> Result<FileHeader> {
        let bad = |m: String| Error::new(format!("VPL file: header: {m}"));
        let mut fields: Vec<(&str, &str)> = Vec::new();
        for line in text.lines() {
            let (k, v) = line.split_once('=').ok_or_else(|| bad(format!("line \"{line}\" is not key=value")))?;
            fields.push((k, v));
        }
        let field = |k: &str| fields.iter().find(|(n, _)| *n == k).map(|(_, v)| *v).ok_or_else(|| bad(format!("no \"{k}\"")));
        let number = |k: &str| field(k).and_then(|v| v.parse::<u64>().map_err(|_| bad(format!("{k} \"{v}\" is not a count"))));
        let hash = |k: &str| field(k).and_then(|v| parse_hex(v).ok_or_else(|| bad(format!("{k} \"{v}\" is not a 16-digit hex hash"))));
        let format = number("format")?;
        if format != FORMAT as u64 {
            return Err(bad(format!("format {format}, this build reads {FORMAT}")));
        }
        let count = number("count")?;
        if count > super::MAX_VPLS as u64 {
            return Err(Error::new(format!("VPL file: count {count} exceeds the limit {}", super::MAX_VPLS)));
        }
        let emitters = number("emitters")?;
        if emitters > count {
            return Err(bad(format!("{emitters} emitter VPLs of {count}")));
        }
        let generator = fields
            .iter()
            .filter_map(|(k, v)| k.strip_prefix("gen.").map(|k| (k.to_string(), v.to_string())))
            .collect();
        Ok(FileHeader {
            format: FORMAT,
            provenance: Provenance { scene_hash: hash("scene")?, generator, emitters },
            count,
            body_checksum: hash("body")?,
        })
    }

    /// The generator parameters as one line, `name=value` separated by spaces.
    pub fn generator_line(&self) -> String {
        self.provenance.generator.iter().map(|(k, v)| format!("{k}={v}")).collect::<Vec<_>>().join(" ")
    }
}
