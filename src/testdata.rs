//! Where the tests (the library's own and those in `tests/`) and the benchmarks find the
//! scene pack and pbrt-v3's reference images. Not part of the renderer.
//!
//! - `BICLUSTER_SCENES`: the scene pack, default `<CARGO_MANIFEST_DIR>/../shared/scenes`.
//! - `BICLUSTER_REFERENCES`: pbrt-v3's reference images, default
//!   `<CARGO_MANIFEST_DIR>/../shared/references`.
//! - `BICLUSTER_REQUIRE_DATA=1`: a missing pack fails the test that needs it (CI sets it);
//!   without it the test prints one `skipped: ...` line and returns early.
//!
//! Relative paths in the variables are taken from the package root (where `cargo test`
//! runs every test binary). A test that needs data starts with
//!
//! ```text
//! let Some(scene) = bicluster::testdata::scene("cornell-box/cornell-box.pbrt") else { return };
//! ```
//!
//! Only a missing pack directory is a skip: a file missing from a pack that is there is a
//! broken pack, and the test fails whatever the variables say.

use std::io::Write;
use std::path::{Path, PathBuf};

/// One of the two data directories the tests read.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Pack {
    /// The pbrt-v3 scene pack (`scenes.tsv`, one folder a scene, each with an `ORIGIN.md`).
    Scenes,
    /// pbrt-v3's reference images (`<scene>/d{1,2,5}.pfm`).
    References,
}

impl Pack {
    /// The environment variable that places this pack.
    pub fn variable(self) -> &'static str {
        match self {
            Pack::Scenes => "BICLUSTER_SCENES",
            Pack::References => "BICLUSTER_REFERENCES",
        }
    }

    fn what(self) -> &'static str {
        match self {
            Pack::Scenes => "scene pack",
            Pack::References => "pbrt-v3 reference images",
        }
    }

    fn default_dir(self) -> &'static str {
        match self {
            Pack::Scenes => concat!(env!("CARGO_MANIFEST_DIR"), "/../shared/scenes"),
            Pack::References => concat!(env!("CARGO_MANIFEST_DIR"), "/../shared/references"),
        }
    }

    /// Where this pack is looked for: the variable if set (and not empty), else the default.
    /// Whether it is there is not checked.
    pub fn dir(self) -> PathBuf {
        match std::env::var_os(self.variable()) {
            Some(v) if !v.is_empty() => Path::new(env!("CARGO_MANIFEST_DIR")).join(v),
            _ => PathBuf::from(self.default_dir()),
        }
    }

    /// The pack's directory when it is there. Otherwise prints one line saying what is
    /// missing and where it was looked for, and returns `None` (the caller returns: the test
    /// is skipped); under `BICLUSTER_REQUIRE_DATA=1` panics with that line instead.
    pub fn root(self) -> Option<PathBuf> {
        let dir = self.dir();
        if dir.is_dir() {
            return Some(dir);
        }
        let why = format!("{} not found at {} (set {})", self.what(), dir.display(), self.variable());
        if require_data() {
            panic!("{} and BICLUSTER_REQUIRE_DATA is set", why);
        }
        skip_line(&why);
        None
    }

    /// `rel` inside the pack, when the pack is there (see [`Pack::root`]). Panics when the
    /// pack is there but `rel` is not: that is a broken pack, not a missing one.
    pub fn file(self, rel: &str) -> Option<PathBuf> {
        let root = self.root()?;
        let p = root.join(rel);
        assert!(p.exists(), "{} at {} has no {} (a broken pack: not skipped)", self.what(), root.display(), rel);
        Some(p)
    }
}

/// Whether missing data fails the tests (`BICLUSTER_REQUIRE_DATA` set, and not empty or `0`).
pub fn require_data() -> bool {
    std::env::var_os("BICLUSTER_REQUIRE_DATA").is_some_and(|v| !v.is_empty() && v != "0")
}

/// The scene pack's directory, or `None` after a skip line (see [`Pack::root`]).
pub fn scenes() -> Option<PathBuf> {
    Pack::Scenes.root()
}

/// `rel` in the scene pack, e.g. `"cornell-box/cornell-box.pbrt"`, or `None` after a skip
/// line (see [`Pack::file`]).
pub fn scene(rel: &str) -> Option<PathBuf> {
    Pack::Scenes.file(rel)
}

/// The reference images' directory, or `None` after a skip line (see [`Pack::root`]).
pub fn references() -> Option<PathBuf> {
    Pack::References.root()
}

/// `rel` in the reference images, e.g. `"cornell-box/d2.pfm"`, or `None` after a skip line
/// (see [`Pack::file`]).
pub fn reference(rel: &str) -> Option<PathBuf> {
    Pack::References.file(rel)
}

/// Writes the skip line to the process's stderr directly: the test harness captures
/// `eprintln!` of passing tests, and a skip must stay visible. The test's name (its
/// thread's name under libtest) ends the line.
fn skip_line(why: &str) {
    let t = std::thread::current();
    let line = match t.name() {
        Some(n) if n != "main" => format!("skipped: {} [{}]\n", why, n),
        _ => format!("skipped: {}\n", why),
    };
    let _ = std::io::stderr().lock().write_all(line.as_bytes());
}

/// `n` area-uniform random points (point, geometric normal) on the triangles of `a`, from
/// `seed`: the ends of the segments and the origins of the rays that the backend tests and
/// the accelerator benchmark trace.
pub fn surface_points(a: &dyn crate::accel::Accel, n: usize, seed: u64) -> Vec<(crate::geometry::Vec3, crate::geometry::Vec3)> {
    use rand::Rng as _;
    let mut cdf = Vec::with_capacity(a.triangle_count());
    let mut sum = 0.0f64;
    for i in 0..a.triangle_count() as u32 {
        sum += a.triangle(i).area as f64;
        cdf.push(sum);
    }
    let mut rng = crate::sampling::rng::Rng::new(seed, 0);
    (0..n)
        .map(|_| {
            let x = rng.random::<f64>() * sum;
            let t = a.triangle(cdf.partition_point(|&c| c < x).min(cdf.len() - 1) as u32);
            let (u, v): (f32, f32) = (rng.random(), rng.random());
            let su = u.sqrt();
            let (b0, b1) = (1.0 - su, v * su);
            (t.point([b0, b1, 1.0 - b0 - b1]), t.ng)
        })
        .collect()
}

/// The arguments of a small render of the bundled `pbrt-scenes/cornell-sphere.pbrt` (32×24,
/// 2 spp, quiet) with `integrator`, `--set` strings `sets`, `seed` and `threads`: the
/// determinism tests' common case (they add a crop window or views by struct update).
pub fn small_render_args(integrator: &str, sets: &[&str], seed: u64, threads: usize) -> crate::cli::render::RenderArgs {
    crate::cli::render::RenderArgs {
        scene: "cornell-sphere.pbrt".into(),
        integrator: Some(integrator.to_string()),
        set: sets.iter().map(|s| s.to_string()).collect(),
        spp: Some(2),
        seed: Some(seed),
        resolution: Some("32x24".into()),
        quiet: true,
        nthreads: threads,
        ..Default::default()
    }
}

/// An image's pixels as bits, for comparisons that allow no tolerance.
pub fn pixel_bits(image: &crate::film::Image) -> Vec<u32> {
    image.pixels.iter().flat_map(|p| p.to_array()).map(f32::to_bits).collect()
}
