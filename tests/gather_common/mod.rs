//! What the clustered integrators' tests share (`pbgi.rs`, `bidir.rs`): small frames (a
//! hand-built room, Cornell box crops), the VPL pipeline run once with several gathers on the
//! same prepared inputs, and the comparisons.
//!
//! Float tolerance of "equal to the exact sum": a clustered gather adds the same terms Φ_s·G_s
//! as `vpl`, in tree order and grouped by leaf; a recursive f32 sum of n non-negative terms is
//! within (n−1)·u of the exact one, relative (u = 2⁻²⁴, Higham §4.2), so the two differ by at
//! most 2(n−1)·u relative, plus a few u for the common factor ρ/π². `sum_tolerance(n)` is that.
#![allow(dead_code)]

use crate::vpl_common::*;
use bicluster::accel::Accel;
use bicluster::camera::Camera;
use bicluster::cluster::light_tree::LightTreeParams;
use bicluster::film::{Film, Filter, Image};
use bicluster::geometry::{Rgb, Vec3};
use bicluster::cluster::cut::{CutSettings, DirectPairs, ShadingCriteria, Visibility};
use bicluster::integrators::bidir::BidirSettings;
use bicluster::integrators::pipeline::{self, Direct, Gather, VplInputs, VplSettings};
use bicluster::integrators::{Integrator, RenderContext};
use bicluster::lights::LightStrategy;
use bicluster::sampling::{SamplerKind, SamplerSettings};
use bicluster::scene::{FilmDesc, Light, Scene};
use bicluster::shading_points::ShadingPoints;
use bicluster::stats::{Progress, RenderStats};
use bicluster::vpl::vsl::{self, VplEval};
use bicluster::vpl::{VplMode, VplParams, VplSet};

pub const U: f64 = 1.0 / (1u64 << 24) as f64;

/// Two f32 sums of the same `n` non-negative terms, then ×ρ/π²: see the file's header.
pub fn sum_tolerance(n: usize) -> f64 {
    2.0 * n as f64 * U + 8.0 * U
}

/// A scene, its accelerator and a camera over a (cropped) film.
pub struct Frame {
    pub scene: Scene,
    pub accel: Box<dyn Accel>,
    pub desc: FilmDesc,
    pub camera: Camera,
}

/// A closed room (4 × 4 × 5, inward walls), a box standing in it (shadows) and a point light,
/// all coordinates × `scale` and the intensity × scale² (so the image does not change);
/// the default camera at the origin looking down +z, 16 × 16 pixels.
pub fn room(scale: f32) -> Frame {
    let mut s = empty_scene();
    let walls = add_material(&mut s, Rgb::new(0.7, 0.6, 0.5));
    let block = add_material(&mut s, Rgb::new(0.3, 0.6, 0.8));
    add_box(&mut s, Vec3::new(-2.0, -2.0, -1.0) * scale, Vec3::new(2.0, 2.0, 4.0) * scale, true, walls);
    add_box(&mut s, Vec3::new(-0.6, -2.0, 1.5) * scale, Vec3::new(0.4, -0.5, 2.5) * scale, false, block);
    s.lights.push(Light::Point { pos: Vec3::new(1.0, 1.5, 0.5) * scale, intensity: Rgb::splat(4.0 * scale * scale) });
    let accel = Box::new(BruteAccel::new(&s));
    let desc = s.film.clone();
    let camera = Camera::new(&s.camera, &desc).unwrap();
    Frame { scene: s, accel, desc, camera }
}

/// The Cornell box, pixels [x0, x0+16) × [y0, y0+16) of a 128 × 128 frame; `None` (skip)
/// without the pack.
pub fn cornell(x0: usize, y0: usize) -> Option<Frame> {
    let crop = [x0 as f32 / 128.0, (x0 + 16) as f32 / 128.0, y0 as f32 / 128.0, (y0 + 16) as f32 / 128.0];
    pack_frame("cornell-box/cornell-box.pbrt", 128, 128, crop)
}

/// The hand-built room and, with the scene pack, the Cornell box's corner crop, both resized
/// to `w` × `w`: the pair most gather tests run on.
pub fn room_and_cornell(w: u32) -> Vec<(&'static str, Frame)> {
    let mut frames = vec![("room", room(1.0).resized(w, w))];
    if let Some(c) = cornell(0, 0) {
        frames.push(("cornell", c.resized(w, w)));
    }
    frames
}

/// Scene `rel` of the pack over an `xres` × `yres` film with crop window `crop` (NDC x0 x1 y0
/// y1); `None` (skip) without the pack.
pub fn pack_frame(rel: &str, xres: u32, yres: u32, crop: [f32; 4]) -> Option<Frame> {
    Some(frame_of(&bicluster::testdata::scene(rel)?, xres, yres, crop))
}

/// The scene file `path` over an `xres` × `yres` film with crop window `crop`.
fn frame_of(path: &std::path::Path, xres: u32, yres: u32, crop: [f32; 4]) -> Frame {
    let scene = bicluster::scene::load_scene(path, &Default::default()).unwrap_or_else(|e| panic!("{} loads: {e:?}", path.display()));
    let accel = Box::new(bicluster::accel::cwbvh::CwBvhAccel::build(&scene));
    let mut desc = scene.film.clone();
    (desc.xres, desc.yres) = (xres, yres);
    desc.crop_window = crop;
    let camera = Camera::new(&scene.camera, &desc).unwrap();
    Frame { scene, accel, desc, camera }
}

/// One of the repository's own scenes (`pbrt-scenes/NAME`) over an `xres` × `yres` film.
pub fn repo_frame(name: &str, xres: u32, yres: u32) -> Frame {
    frame_of(&std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("pbrt-scenes").join(name), xres, yres, [0.0, 1.0, 0.0, 1.0])
}

pub fn settings(nvpls: usize, direct: Direct) -> VplSettings {
    VplSettings {
        vpl: VplParams { mode: VplMode::Surface, count: nvpls, max_depth: 1, light_samples: 1, seed: 1, vsl_k: 8, vsl_scale: 1.0 },
        eval: VplEval::Vsl,
        direct,
        direct_samples: 1,
        direct_vpls: Some(nvpls),
        strategy: LightStrategy::Power,
        error_points: 0,
        explicit: Vec::new(),
    }
}

pub fn cut(epsl: f32, epsltilde: f32, visibility: Visibility) -> CutSettings {
    CutSettings { epsl, epsltilde, tree: LightTreeParams::default(), visibility, shading: ShadingCriteria::POINTS_ONLY, error: None }
}

/// `bidir` over the light cut `cut` with the shading criteria ε̃E, α (the horizon rule on).
pub fn bidir_with(cut: CutSettings, epsetilde: f32, alpha: f32, shading_leafsize: usize) -> BidirSettings {
    BidirSettings { cut: CutSettings { shading: ShadingCriteria { epsetilde, alpha, hybrid: true, direct: DirectPairs::Points }, ..cut }, shading_leafsize }
}

pub fn defaults() -> CutSettings {
    cut(0.01, 0.1, Visibility::Stochastic)
}

/// One gather's results on prepared inputs.
pub struct Run {
    /// The gathered term per shading point (before direct light).
    pub gathered: Vec<Rgb>,
    /// What the gather alone recorded.
    pub gather_stats: RenderStats,
    /// The film after `finish`, and every statistic of prepare + gather + finish.
    pub image: Image,
    pub stats: RenderStats,
    /// Shadow rays of `finish` (direct light).
    pub finish_rays: u64,
}

/// What `prepare` made (owned copies, for the tests' own sums).
pub struct Prepared {
    pub vpls: VplSet,
    pub points: ShadingPoints,
    pub prepare_stats: RenderStats,
}

impl Frame {
    pub fn sampler(&self) -> SamplerSettings {
        SamplerSettings { kind: SamplerKind::Sobol, spp: 1, seed: 0 }
    }

    pub fn film(&self) -> Film {
        Film::new(&self.desc, Filter::new(&self.scene.filter))
    }

    /// The whole integrator, as `render` runs it, on `threads` threads.
    pub fn render(&self, it: &dyn Integrator, threads: usize) -> (Image, RenderStats) {
        let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
        pool.install(|| {
            let progress = Progress::hidden();
            let ctx = RenderContext { scene: &self.scene, accel: &*self.accel, camera: &self.camera, sampler: self.sampler(), threads, progress: &progress, vpls: None, budget: Default::default() };
            let mut film = self.film();
            let mut stats = RenderStats::default();
            it.render(&ctx, &mut film, &mut stats).unwrap();
            (film.image(), stats)
        })
    }

    /// `prepare` once, `modify` the inputs, then each gather and `finish` on those inputs.
    pub fn run(&self, s: &VplSettings, modify: &dyn Fn(&mut VplInputs), gathers: &[&dyn Gather]) -> (Prepared, Vec<Run>) {
        let progress = Progress::hidden();
        let ctx = RenderContext { scene: &self.scene, accel: &*self.accel, camera: &self.camera, sampler: self.sampler(), threads: 2, progress: &progress, vpls: None, budget: Default::default() };
        let mut prepare_stats = RenderStats::default();
        let mut inputs = pipeline::prepare(&ctx, s, &self.film(), &mut prepare_stats).unwrap();
        modify(&mut inputs);
        let runs = gathers
            .iter()
            .map(|g| {
                let mut gather_stats = RenderStats::default();
                let gathered = pipeline::gather(&ctx, &inputs, *g, &mut gather_stats).unwrap();
                let mut stats = prepare_stats.clone();
                stats.rays.add(&gather_stats.rays);
                stats.error_vs_exact = None;
                let before = stats.rays.shadow;
                let mut film = self.film();
                pipeline::finish(&ctx, s, &inputs, gathered.clone(), &mut film, &mut stats);
                let finish_rays = stats.rays.shadow - before;
                Run { gathered, gather_stats, image: film.image(), stats, finish_rays }
            })
            .collect();
        (Prepared { vpls: (*inputs.vpls).clone(), points: inputs.hits.points.clone(), prepare_stats }, runs)
    }
}

/// The largest per-channel relative difference (0 where both are 0).
pub fn max_rel(a: &[Rgb], b: &[Rgb]) -> f64 {
    assert_eq!(a.len(), b.len());
    a.iter()
        .zip(b)
        .map(|(x, y)| {
            (0..3)
                .map(|c| {
                    let (x, y) = (x[c] as f64, y[c] as f64);
                    if x == y { 0.0 } else { (x - y).abs() / x.abs().max(y.abs()) }
                })
                .fold(0.0, f64::max)
        })
        .fold(0.0, f64::max)
}

/// As [`max_rel`], each difference relative to at least `floor` × the largest value of `b`.
pub fn max_rel_floor(a: &[Rgb], b: &[Rgb], floor: f64) -> f64 {
    let top = b.iter().map(|x| x.max_element() as f64).fold(0.0, f64::max);
    a.iter()
        .zip(b)
        .map(|(x, y)| (0..3).map(|c| (x[c] as f64 - y[c] as f64).abs() / (y[c] as f64).abs().max(floor * top)).fold(0.0, f64::max))
        .fold(0.0, f64::max)
}

pub fn all_finite(img: &Image) -> bool {
    img.pixels.iter().all(|p| p.is_finite())
}

pub fn mean(img: &Image) -> Rgb {
    img.pixels.iter().copied().sum::<Rgb>() / img.pixels.len() as f32
}

/// Σ Φ/π·G without visibility at every point, in f64, as radiance.
pub fn unoccluded_sum(p: &Prepared, eval: VplEval) -> Vec<Rgb> {
    let (v, pts) = (&p.vpls, &p.points);
    (0..pts.len())
        .map(|i| {
            let mut s = [0.0f64; 3];
            for j in 0..v.len() {
                let g = vsl::geometry(eval, pts.position[i], pts.normal[i], v.position[j], v.normal[j], v.radius[j]) as f64;
                if g > 0.0 {
                    for c in 0..3 {
                        s[c] += v.power[j][c] as f64 * g;
                    }
                }
            }
            vsl::reflected(pts.albedo[i], vsl::irradiance(Rgb::new(s[0] as f32, s[1] as f32, s[2] as f32), 1.0))
        })
        .collect()
}


impl Frame {
    /// The same scene and camera over a `w` × `h` film (no crop window).
    pub fn resized(mut self, w: u32, h: u32) -> Frame {
        self.desc.xres = w;
        self.desc.yres = h;
        self.desc.crop_window = [0.0, 1.0, 0.0, 1.0];
        self.camera = Camera::new(&self.scene.camera, &self.desc).unwrap();
        self
    }
}

/// True if the two images are the same bit for bit.
pub fn same_bits(a: &Image, b: &Image) -> bool {
    a.pixels.len() == b.pixels.len() && a.pixels.iter().zip(&b.pixels).all(|(x, y)| x.to_array().map(f32::to_bits) == y.to_array().map(f32::to_bits))
}
