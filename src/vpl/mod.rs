//! Virtual point lights as data: generation (`surface`, the paper's; `lighttrace`, Keller's
//! instant radiosity), the virtual-spherical-light radius (k nearest neighbours), the
//! evaluation shared by every VPL integrator ([`vsl`]) and a binary file format ([`file`]).
//! This module knows nothing of integrators.
//!
//! # Power convention
//! Every VPL is a Lambertian emitter whose stored `power` Φ (RGB, watts) is the flux it
//! reflects (for emitter VPLs, emits) into its hemisphere around `normal`. Its radiant
//! intensity toward a direction at angle θ from the normal is `Φ/π · cos θ`, so a diffuse
//! receiver x (albedo ρx, normal nx) at distance d sees
//! `L = ρx/π · Φ/π · cos θ_vpl · cos θ_x / d² · V`.
//! For a surface sample with irradiance E, albedo ρ, drawn from N samples over a total area
//! A_total, Φ = ρ · E · A_total / N; for a particle of flux β arriving at a surface, Φ = ρ · β.
//!
//! # Determinism
//! Sample i draws its random numbers from a stream keyed by (seed, i) only, and work is cut
//! in fixed-size chunks whose results are concatenated in order: the same seed gives the
//! same VPLs, bit for bit, at any thread count.

use crate::accel::Accel;
use crate::diag::{Error, Result};
use crate::geometry::{Rgb, Vec3};
use crate::lights::SceneLights;
use crate::memory::MemoryBudget;
use crate::scene::Scene;
use std::io::{Read, Write};
use std::path::Path;
use std::time::Instant;

pub mod brute;
pub mod delta;
pub mod file;
pub mod knn;
mod lighttrace;

mod surface;
pub mod vsl;

/// Bytes of one VPL in a [`VplSet`] (and in its file).
pub const VPL_BYTES: usize = std::mem::size_of::<Vpl>();

/// The largest VPL count accepted (memory bound: 44 bytes each).
pub const MAX_VPLS: usize = 200_000_000;

/// Neighbours of the density estimate that gives light-traced VPLs their area when the
/// VSL radius does not already ask for a k (`vslk` = 0).
pub const DENSITY_K: usize = 8;

/// How VPLs are placed.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum VplMode {
    /// Surfaces sampled uniformly by area; direct irradiance from every light at each.
    Surface,
    /// Particles traced from the lights, a VPL at each diffuse hit up to `max_depth`.
    LightTrace,
}

impl VplMode {
    pub fn parse(s: &str) -> Option<VplMode> {
        match s {
            "surface" => Some(VplMode::Surface),
            "lighttrace" => Some(VplMode::LightTrace),
            _ => None,
        }
    }
}

/// Generation parameters.
#[derive(Clone, Debug)]
pub struct VplParams {
    pub mode: VplMode,
    /// Surface mode: number of VPLs; lighttrace: number of light paths.
    pub count: usize,
    /// Lighttrace: the deepest bounce that deposits a VPL (1 = one-bounce indirect).
    pub max_depth: u32,
    /// Surface mode: light samples (each with one shadow ray) per surface sample.
    pub light_samples: u32,
    pub seed: u64,
    /// k of the k-nearest-neighbour VSL radius (0: radius 0, point lights).
    pub vsl_k: usize,
    /// The VSL radius is `vsl_scale` times the distance to the k-th nearest VPL.
    pub vsl_scale: f32,
}

impl Default for VplParams {
    fn default() -> Self {
        VplParams { mode: VplMode::Surface, count: 100_000, max_depth: 1, light_samples: 1, seed: 0, vsl_k: 8, vsl_scale: 1.0 }
    }
}

/// Generation statistics.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize)]
pub struct VplStats {
    pub count: u64,
    pub total_power: [f64; 3],
    /// Surface mode: samples of the final draw; lighttrace: light paths.
    pub samples: u64,
    /// Surface mode: occlusion rays toward the light samples.
    pub shadow_rays: u64,
    /// Lighttrace: closest-hit rays of the light paths.
    pub path_rays: u64,
    pub seconds_generate: f64,
    pub seconds_radius: f64,
}

crate::soa! {
    /// VPLs as a structure of arrays (rows in generation order until a tree reorders them).
    pub struct VplSet / Vpl {
        pub position: Vec3,
        /// Unit normal of the emitting side.
        pub normal: Vec3,
        /// Φ of the module notes (RGB flux).
        pub power: Rgb,
        /// VSL radius (0 = a point light).
        pub radius: f32,
        /// The surface area the VPL stands for (a_s of the paper's A(ω) = Σ a_s ⟨n_s, ω⟩⁺):
        /// surface mode, the area share of one sample; light tracing, π d_k² / k from the
        /// k-nearest-VPL density; emitter VPLs, the emitter area over its expected samples.
        pub area: f32,
    }
}

impl VplSet {
    pub fn total_power(&self) -> [f64; 3] {
        let mut t = [0.0f64; 3];
        for p in &self.power {
            for c in 0..3 {
                t[c] += p[c] as f64;
            }
        }
        t
    }
    pub fn total_area(&self) -> f64 {
        self.area.iter().map(|&a| a as f64).sum()
    }

    /// Sets every radius to `scale` × the distance to the k-th nearest other VPL (0 when
    /// `k` is 0 or there are fewer than two VPLs). With `density_area`, also sets each area
    /// to π d_k² / k (the disc holding the k nearest VPLs, shared among them): light tracing
    /// knows no area of its own. `density_k` is used when `k` is 0.
    pub fn compute_radii(&mut self, k: usize, scale: f32, density_area: bool) {
        let kd = if k > 0 { k } else { DENSITY_K };
        let want_knn = (k > 0 || density_area) && self.len() >= 2;
        let d = if want_knn { knn::kth_neighbour_distance(&self.position, kd) } else { vec![0.0; self.len()] };
        for (r, d) in self.radius.iter_mut().zip(&d) {
            *r = if k > 0 { d * scale } else { 0.0 };
        }
        if density_area {
            for (a, d) in self.area.iter_mut().zip(&d) {
                *a = std::f32::consts::PI * d * d / kd as f32;
            }
        }
    }

    /// The body of a VPL file: the columns one after another (positions, normals, powers
    /// as 3 f32 each; radii; areas), little-endian, [`VPL_BYTES`] per VPL.
    pub fn body_bytes(&self) -> Vec<u8> {
        let mut buf = Vec::with_capacity(self.len() * VPL_BYTES);
        for arr in [&self.position, &self.normal, &self.power] {
            for v in arr.iter() {
                for c in v.to_array() {
                    buf.extend_from_slice(&c.to_le_bytes());
                }
            }
        }
        for col in [&self.radius, &self.area] {
            for r in col.iter() {
                buf.extend_from_slice(&r.to_le_bytes());
            }
        }
        buf
    }

    /// The checksum of [`VplSet::body_bytes`] ([`crate::fingerprint::hash_bytes`]): what a
    /// VPL file's header records, and what identifies the set in tile images.
    pub fn checksum(&self) -> u64 {
        crate::fingerprint::hash_bytes(&self.body_bytes())
    }

    /// Writes a VPL file (see [`file`]): header with `provenance`, then the body.
    pub fn write_to(&self, w: &mut impl Write, provenance: &Provenance) -> std::io::Result<()> {
        let body = self.body_bytes();
        let header = FileHeader {
            format: file::FORMAT,
            provenance: provenance.clone(),
            count: self.len() as u64,
            body_checksum: crate::fingerprint::hash_bytes(&body),
        };
        w.write_all(&header.encode())?;
        w.write_all(&body)
    }

    /// Reads a VPL file written by [`VplSet::write_to`]: a wrong magic or format, a header
    /// whose checksum fails, a count beyond [`MAX_VPLS`], a truncated body, trailing bytes,
    /// a body whose checksum fails and non-finite values are errors. Never allocates more
    /// than the bytes actually there (a lying count cannot make it), and checks the count
    /// against the process's memory budget ([`MemoryBudget::process`]) first.
    pub fn read_from(r: &mut impl Read) -> Result<(FileHeader, VplSet)> {
        Self::read_within(r, &MemoryBudget::process())
    }

    /// [`VplSet::read_from`] with the count checked against `budget`.
    pub fn read_within(r: &mut impl Read, budget: &MemoryBudget) -> Result<(FileHeader, VplSet)> {
        let header = FileHeader::read(r)?;
        let n = header.count as usize;
        let size = n * VPL_BYTES;
        // The body is read, then copied into the set's columns: twice its size at the peak.
        budget.check(&format!("the header's {n} VPLs"), 2 * size as u64, "a VPL file of fewer VPLs (bicluster vpls --set nvpls=N)")?;
        let mut body = Vec::new();
        // Read at most the expected size + 1 byte, so a lying header cannot make us allocate more.
        r.take((size + 1) as u64).read_to_end(&mut body).map_err(|e| Error::new(format!("VPL file: {e}")))?;
        if body.len() < size {
            return Err(Error::new(format!(
                "VPL file: truncated: the header promises {n} VPLs ({size} bytes of data), the file has {} (an interrupted write? generate it again)",
                body.len()
            )));
        }
        if body.len() > size {
            return Err(Error::new(format!("VPL file: trailing bytes after the {n} VPLs the header promises (not a file `bicluster vpls` wrote)")));
        }
        let sum = crate::fingerprint::hash_bytes(&body);
        if sum != header.body_checksum {
            return Err(Error::new(format!(
                "VPL file: the VPL data is corrupted: its checksum is {}, the header says {}",
                crate::fingerprint::hex(sum),
                crate::fingerprint::hex(header.body_checksum)
            )));
        }
        let f = |i: usize| f32::from_le_bytes(body[i * 4..i * 4 + 4].try_into().unwrap());
        let v3 = |base: usize, i: usize| Vec3::new(f(base + 3 * i), f(base + 3 * i + 1), f(base + 3 * i + 2));
        let s = VplSet {
            position: (0..n).map(|i| v3(0, i)).collect(),
            normal: (0..n).map(|i| v3(3 * n, i)).collect(),
            power: (0..n).map(|i| v3(6 * n, i)).collect(),
            radius: (0..n).map(|i| f(9 * n + i)).collect(),
            area: (0..n).map(|i| f(10 * n + i)).collect(),
        };
        let finite = s.position.iter().chain(&s.normal).chain(&s.power).all(|v| v.is_finite())
            && s.radius.iter().chain(&s.area).all(|r| r.is_finite() && *r >= 0.0);
        if !finite {
            return Err(Error::new("VPL file: non-finite or negative values"));
        }
        Ok((header, s))
    }

    /// Writes a VPL file at `path`, through a temporary file beside it renamed into place,
    /// so that a reader never sees half a file under the final name.
    pub fn save(&self, path: &Path, provenance: &Provenance) -> Result<()> {
        crate::outfile::write_atomically(path, |tmp| {
            let err = |e: std::io::Error| Error::new(format!("{}: {e}", path.display()));
            let f = std::fs::File::create(tmp).map_err(err)?;
            let mut w = std::io::BufWriter::new(f);
            self.write_to(&mut w, provenance).and_then(|_| w.flush()).map_err(err)
        })
    }
    /// Reads a VPL file (see [`VplSet::read_from`]); errors name the file.
    pub fn load(path: &Path) -> Result<(FileHeader, VplSet)> {
        let f = std::fs::File::open(path).map_err(|e| Error::new(format!("{}: {e}", path.display())))?;
        Self::read_within(&mut std::io::BufReader::new(f), &MemoryBudget::process()).map_err(|e| Error::new(format!("{}: {}", path.display(), e)))
    }
}

pub use file::{FileHeader, Provenance};

/// Generates the VPLs of `scene` (indirect light only: emission stays with direct lighting)
/// and their VSL radii.
pub fn generate(scene: &Scene, accel: &dyn Accel, lights: &SceneLights, p: &VplParams) -> Result<(VplSet, VplStats)> {
    if p.count > MAX_VPLS {
        return Err(Error::new(format!("nvpls {} exceeds the limit {MAX_VPLS}", p.count)));
    }
    let t0 = Instant::now();
    let (vpls, shadow_rays, path_rays, samples) = match p.mode {
        VplMode::Surface => {
            let (v, r, n) = surface::generate(scene, accel, lights, p);
            (v, r, 0, n)
        }
        VplMode::LightTrace => {
            let (v, r) = lighttrace::generate(scene, accel, lights, p);
            (v, 0, r, p.count as u64)
        }
    };
    let mut set: VplSet = vpls.into_iter().collect();
    let seconds_generate = t0.elapsed().as_secs_f64();
    let t1 = Instant::now();
    set.compute_radii(p.vsl_k, p.vsl_scale, p.mode == VplMode::LightTrace);
    let stats = VplStats {
        count: set.len() as u64,
        total_power: set.total_power(),
        samples,
        shadow_rays,
        path_rays,
        seconds_generate,
        seconds_radius: t1.elapsed().as_secs_f64(),
    };
    Ok((set, stats))
}

/// VPLs standing for the area lights themselves (the `direct=vpl` option): `count` points
/// on the emitting triangles, each a Lambertian emitter of its share of the light's flux.
/// Every side of an area light (one, or two if two-sided) gets its share of `count` by power
/// deterministically ([`allocate_by_power`]: at least one each when `count` allows, so a
/// small bright light is never starved), and its n VPLs are stratified over its area (one
/// jittered sample in each of n equal-area cells, [`stratum`]), each carrying exactly Φ/n:
/// the sum over the VPLs is an unbiased estimate of the light's contribution, and the total
/// flux is the lights' to float rounding. With fewer VPLs than sides, sides are drawn by
/// systematic sampling by power (unbiased, the flux exact only in expectation). Point, spot,
/// distant and infinite lights are not Lambertian emitters and are left out.
pub fn emitter_vpls(lights: &SceneLights, count: usize, seed: u64) -> VplSet {
    // (light, back side) of every emitting side, with its flux.
    let mut sides: Vec<(u32, bool)> = Vec::new();
    for i in (0..lights.len() as u32).filter(|&i| lights.is_area(i)) {
        sides.push((i, false));
        if lights.is_two_sided(i) {
            sides.push((i, true));
        }
    }
    let side_power = |&(i, _): &(u32, bool)| lights.power(i) * if lights.is_two_sided(i) { 0.5 } else { 1.0 };
    let w: Vec<f64> = sides.iter().map(|s| crate::lights::luminance(side_power(s)).max(0.0) as f64).collect();
    if sides.is_empty() || count == 0 || !(w.iter().sum::<f64>() > 0.0) {
        return VplSet::default();
    }
    let (n, scale) = match allocate_by_power(&w, count) {
        Some(n) => (n, vec![1.0f64; w.len()]),
        None => {
            // Systematic sampling: side k gets n_k ∈ {⌊c p_k⌋, ⌈c p_k⌉} VPLs, E[n_k] = c p_k,
            // each of flux Φ_k / (c p_k) so that the expected flux is Φ_k.
            let total: f64 = w.iter().sum();
            let u0 = crate::sampling::rng::Rng::new(seed ^ 0x5ec7_a7e1, 0).f32() as f64;
            let mut n = vec![0usize; w.len()];
            let (mut acc, mut next) = (0.0f64, u0);
            for (k, wk) in w.iter().enumerate() {
                acc += wk / total * count as f64;
                while next < acc && n.iter().sum::<usize>() < count {
                    n[k] += 1;
                    next += 1.0;
                }
            }
            let scale = w.iter().zip(&n).map(|(wk, &nk)| if nk > 0 { nk as f64 / (wk / total * count as f64) } else { 0.0 }).collect();
            (n, scale)
        }
    };
    // VPL i belongs to the side whose prefix range holds it.
    let mut start = Vec::with_capacity(n.len() + 1);
    start.push(0usize);
    for &k in &n {
        start.push(start.last().unwrap() + k);
    }
    let total = *start.last().unwrap();
    let v: Vec<Vpl> = crate::parallel::par_chunks_ordered(total, |i| {
        let k = start.partition_point(|&s| s <= i) - 1;
        let (light, back) = sides[k];
        let nk = n[k];
        let mut r = crate::sampling::rng::Rng::new(seed ^ 0x5eed_e417, i as u64);
        let u = stratum(i - start[k], nk, r.v2());
        let (p, normal) = lights.area_point(light, u, back)?;
        let side_area = lights.emitting_area(light) / if lights.is_two_sided(light) { 2.0 } else { 1.0 };
        let power = side_power(&sides[k]) * (scale[k] / nk as f64) as f32;
        // On the emitter's surface: shadow rays toward a VPL are offset at both ends.
        Some(Vpl { position: p, normal, power, radius: 0.0, area: side_area * scale[k] as f32 / nk as f32 })
    });
    v.into_iter().collect()
}

/// Deterministic allocation of `count` samples to items of weight `w` (≥ 0): one to every
/// item of positive weight, the rest by largest remainder (Hamilton's method) on
/// `(count − m) · w / Σw` (m the items of positive weight; ties to the lower index); the
/// counts sum to `count`. `None` if `count < m` (not every item can get one).
pub fn allocate_by_power(w: &[f64], count: usize) -> Option<Vec<usize>> {
    let m = w.iter().filter(|&&x| x > 0.0).count();
    if count < m {
        return None;
    }
    let total: f64 = w.iter().filter(|&&x| x > 0.0).sum();
    let rest = (count - m) as f64;
    let mut n = vec![0usize; w.len()];
    let mut frac: Vec<(f64, usize)> = Vec::with_capacity(m);
    let mut given = 0usize;
    for (k, &x) in w.iter().enumerate() {
        if x > 0.0 {
            let q = rest * x / total;
            let f = q.floor();
            n[k] = 1 + f as usize;
            given += n[k];
            frac.push((q - f, k));
        }
    }
    // Float rounding can put Σ⌊q⌋ one off either way: hand out or take back by remainder.
    frac.sort_by(|a, b| b.0.total_cmp(&a.0).then(a.1.cmp(&b.1)));
    let mut j = 0;
    while given < count && !frac.is_empty() {
        n[frac[j % frac.len()].1] += 1;
        given += 1;
        j += 1;
    }
    let mut j = frac.len();
    while given > count && j > 0 {
        j -= 1;
        let k = frac[j].1;
        if n[k] > 1 {
            n[k] -= 1;
            given -= 1;
        }
    }
    Some(n)
}

/// A point of cell `k` of `n` equal-area cells of the unit square, at `jitter` ∈ [0,1)² within
/// the cell: r = round(√n) rows, the first n mod r of them with ⌈n/r⌉ cells, the others ⌊n/r⌋,
/// each row as tall as its share of the cells, so every cell has area 1/n and the cells are
/// nearly square.
pub fn stratum(k: usize, n: usize, jitter: glam::Vec2) -> glam::Vec2 {
    debug_assert!(k < n);
    let rows = ((n as f64).sqrt().round() as usize).clamp(1, n);
    let (q, e) = (n / rows, n % rows);
    let (cells, start, col) = if k < e * (q + 1) {
        (q + 1, k / (q + 1) * (q + 1), k % (q + 1))
    } else {
        let k2 = k - e * (q + 1);
        (q, e * (q + 1) + k2 / q * q, k2 % q)
    };
    let one = 1.0 - f32::EPSILON / 2.0;
    let x = ((col as f64 + jitter.x as f64) / cells as f64) as f32;
    let y = ((start as f64 + jitter.y as f64 * cells as f64) / n as f64) as f32;
    glam::Vec2::new(x.min(one), y.min(one))
}
