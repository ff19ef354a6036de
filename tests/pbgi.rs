//! The `pbgi` integrator through the VPL pipeline (issue 19): against `vpl` on the same VPLs
//! and shading points where it must be exact, at the extremes (no VPL, one, coincident ones,
//! tiny and huge scenes, a receiver on a VPL), `errorpoints`, the visibility modes and thread
//! counts. A hand-built room (brute-force accelerator) and a Cornell box crop (skipped without
//! the scene pack).
//!
//! Float tolerance of "equal to the exact sum": `pbgi` adds the same terms Φ_s·G_s as `vpl`,
//! in tree order and grouped by leaf; a recursive f32 sum of n non-negative terms is within
//! (n−1)·u of the exact one, relative (u = 2⁻²⁴, Higham §4.2), so the two differ by at most
//! 2(n−1)·u relative, plus a few u for the common factor ρ/π². `sum_tolerance(n)` is that.

mod vpl_common;

use bicluster::accel::Accel;
use bicluster::camera::Camera;
use bicluster::cluster::light_tree::LightTreeParams;
use bicluster::film::{Film, Filter, Image};
use bicluster::geometry::{Rgb, Vec3};
use bicluster::integrators::pbgi::{self, CutSettings, LightCuts, PbgiIntegrator, Visibility};
use bicluster::integrators::pipeline::{self, Direct, Gather, VplInputs, VplSettings};
use bicluster::integrators::vpl::{ExactSum, VplIntegrator};
use bicluster::integrators::{Integrator, RenderContext};
use bicluster::lights::LightStrategy;
use bicluster::sampling::{SamplerKind, SamplerSettings};
use bicluster::scene::{FilmDesc, Light, Scene};
use bicluster::shading_points::ShadingPoints;
use bicluster::stats::{Progress, RenderStats};
use bicluster::vpl::vsl::{self, VplEval};
use bicluster::vpl::{VplMode, VplParams, VplSet};
use vpl_common::*;

const U: f64 = 1.0 / (1u64 << 24) as f64;

/// Two f32 sums of the same `n` non-negative terms, then ×ρ/π²: see the file's header.
fn sum_tolerance(n: usize) -> f64 {
    2.0 * n as f64 * U + 8.0 * U
}

/// A scene, its accelerator and a camera over a (cropped) film.
struct Frame {
    scene: Scene,
    accel: Box<dyn Accel>,
    desc: FilmDesc,
    camera: Camera,
}

/// A closed room (4 × 4 × 5, inward walls), a box standing in it (shadows) and a point light,
/// all coordinates × `scale` and the intensity × scale² (so the image does not change);
/// the default camera at the origin looking down +z, 16 × 16 pixels.
fn room(scale: f32) -> Frame {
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
fn cornell(x0: usize, y0: usize) -> Option<Frame> {
    let path = bicluster::testdata::scene("cornell-box/cornell-box.pbrt")?;
    let scene = bicluster::scene::load_scene(&path, &Default::default()).expect("cornell box loads");
    let accel = Box::new(bicluster::accel::cwbvh::CwBvhAccel::build(&scene));
    let mut desc = scene.film.clone();
    desc.xres = 128;
    desc.yres = 128;
    desc.crop_window = [x0 as f32 / 128.0, (x0 + 16) as f32 / 128.0, y0 as f32 / 128.0, (y0 + 16) as f32 / 128.0];
    let camera = Camera::new(&scene.camera, &desc).unwrap();
    Some(Frame { scene, accel, desc, camera })
}

fn settings(nvpls: usize, direct: Direct) -> VplSettings {
    VplSettings {
        vpl: VplParams { mode: VplMode::Surface, count: nvpls, max_depth: 1, light_samples: 1, seed: 1, vsl_k: 8, vsl_scale: 1.0 },
        eval: VplEval::Vsl,
        direct,
        direct_samples: 1,
        direct_vpls: nvpls,
        strategy: LightStrategy::Power,
        error_points: 0,
    }
}

fn cut(epsl: f32, epsltilde: f32, visibility: Visibility) -> CutSettings {
    CutSettings { epsl, epsltilde, tree: LightTreeParams::default(), visibility }
}

fn defaults() -> CutSettings {
    cut(0.01, 0.1, Visibility::Stochastic)
}

/// One gather's results on prepared inputs.
struct Run {
    /// The gathered term per shading point (before direct light).
    gathered: Vec<Rgb>,
    /// What the gather alone recorded.
    gather_stats: RenderStats,
    /// The film after `finish`, and every statistic of prepare + gather + finish.
    image: Image,
    stats: RenderStats,
    /// Shadow rays of `finish` (direct light).
    finish_rays: u64,
}

/// What `prepare` made (owned copies, for the tests' own sums).
struct Prepared {
    vpls: VplSet,
    points: ShadingPoints,
    prepare_stats: RenderStats,
}

impl Frame {
    fn sampler(&self) -> SamplerSettings {
        SamplerSettings { kind: SamplerKind::Sobol, spp: 1, seed: 0 }
    }

    fn film(&self) -> Film {
        Film::new(&self.desc, Filter::new(&self.scene.filter))
    }

    /// The whole integrator, as `render` runs it, on `threads` threads.
    fn render(&self, it: &dyn Integrator, threads: usize) -> (Image, RenderStats) {
        let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
        pool.install(|| {
            let progress = Progress::hidden();
            let ctx = RenderContext { scene: &self.scene, accel: &*self.accel, camera: &self.camera, sampler: self.sampler(), threads, progress: &progress };
            let mut film = self.film();
            let mut stats = RenderStats::default();
            it.render(&ctx, &mut film, &mut stats).unwrap();
            (film.image(), stats)
        })
    }

    /// `prepare` once, `modify` the inputs, then each gather and `finish` on those inputs.
    fn run(&self, s: &VplSettings, modify: &dyn Fn(&mut VplInputs), gathers: &[&dyn Gather]) -> (Prepared, Vec<Run>) {
        let progress = Progress::hidden();
        let ctx = RenderContext { scene: &self.scene, accel: &*self.accel, camera: &self.camera, sampler: self.sampler(), threads: 2, progress: &progress };
        let mut prepare_stats = RenderStats::default();
        let mut inputs = pipeline::prepare(&ctx, s, &self.film(), &mut prepare_stats).unwrap();
        modify(&mut inputs);
        let runs = gathers
            .iter()
            .map(|g| {
                let mut gather_stats = RenderStats::default();
                let gathered = pipeline::gather(&ctx, s, &inputs, *g, &mut gather_stats).unwrap();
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
        (Prepared { vpls: inputs.vpls.clone(), points: inputs.hits.points.clone(), prepare_stats }, runs)
    }
}

/// The largest per-channel relative difference (0 where both are 0).
fn max_rel(a: &[Rgb], b: &[Rgb]) -> f64 {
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
fn max_rel_floor(a: &[Rgb], b: &[Rgb], floor: f64) -> f64 {
    let top = b.iter().map(|x| x.max_element() as f64).fold(0.0, f64::max);
    a.iter()
        .zip(b)
        .map(|(x, y)| (0..3).map(|c| (x[c] as f64 - y[c] as f64).abs() / (y[c] as f64).abs().max(floor * top)).fold(0.0, f64::max))
        .fold(0.0, f64::max)
}

fn all_finite(img: &Image) -> bool {
    img.pixels.iter().all(|p| p.is_finite())
}

fn mean(img: &Image) -> Rgb {
    img.pixels.iter().copied().sum::<Rgb>() / img.pixels.len() as f32
}

// ---- ε = 0: every VPL exact ------------------------------------------------------------------

/// εL = ε̃L = 0, and either of them 0 with the other huge: every comparison is strict, so no
/// cluster is accepted (A(ω) ≥ 0 and π r² ≥ 0), every VPL is evaluated as `vpl` evaluates it,
/// and culling only drops pairs with G = 0, so the shadow rays are the same in number too.
fn check_exact_against_vpl(f: &Frame, nvpls: usize, label: &str) {
    let s = settings(nvpls, Direct::Sampled);
    let gathers: Vec<LightCuts> = [(0.0, 0.0), (0.0, 1e30), (1e30, 0.0)].iter().map(|&(a, b)| LightCuts(cut(a, b, Visibility::Stochastic))).collect();
    let mut all: Vec<&dyn Gather> = vec![&ExactSum];
    all.extend(gathers.iter().map(|g| g as &dyn Gather));
    let (p, runs) = f.run(&s, &|_| {}, &all);
    let n = p.vpls.len();
    assert!(n > nvpls / 2 && p.points.len() > 100, "{label}: {n} VPLs, {} points", p.points.len());
    let tol = sum_tolerance(n);
    let exact = &runs[0];
    assert!(exact.gathered.iter().any(|l| l.max_element() > 0.0));
    for (r, g) in runs[1..].iter().zip(&gathers) {
        let e = max_rel(&r.gathered, &exact.gathered);
        let ei = max_rel(&r.image.pixels, &exact.image.pixels);
        eprintln!("{label}: epsl {} epsltilde {}: {n} VPLs, {} points: max rel. difference to vpl {e:.2e} (image {ei:.2e}; tolerance {tol:.2e})", g.0.epsl, g.0.epsltilde, p.points.len());
        assert!(e <= tol, "{label} {:?}: gathered term differs by {e} > {tol}", g.0);
        // The image adds the same direct light to both (same seed, same points).
        assert!(ei <= tol, "{label} {:?}: image differs by {ei}", g.0);
        assert_eq!(r.gather_stats.counter(&pbgi::CLUSTER_EVALS), 0.0, "no cluster at ε = 0");
        assert_eq!(r.gather_stats.rays.shadow, exact.gather_stats.rays.shadow, "{label}: the same VPL-point pairs with G > 0");
    }
}

#[test]
fn eps_zero_equals_vpl_on_the_room() {
    check_exact_against_vpl(&room(1.0), 2000, "room");
}

#[test]
fn eps_zero_equals_vpl_on_a_cornell_box_crop() {
    // The top-left back corner: ceiling, back and left walls (vpl_convergence.rs).
    let Some(f) = cornell(8, 8) else { return };
    check_exact_against_vpl(&f, 5000, "cornell (8,8)");
    let Some(f) = cornell(56, 100) else { return };
    check_exact_against_vpl(&f, 5000, "cornell (56,100)");
}

// ---- extremes --------------------------------------------------------------------------------

fn pbgi_with(s: VplSettings, c: CutSettings) -> PbgiIntegrator {
    PbgiIntegrator { settings: s, cut: c }
}

#[test]
fn no_vpl_and_one_vpl() {
    let f = room(1.0);
    // No VPL: the indirect term is 0, and with direct = none so is the image.
    let (img, st) = f.render(&pbgi_with(settings(0, Direct::None), defaults()), 2);
    assert!(all_finite(&img) && img.pixels.iter().all(|p| *p == Rgb::ZERO), "no VPL, no light");
    assert_eq!(st.counter(&pipeline::VPLS), 0.0);
    let (img, _) = f.render(&pbgi_with(settings(0, Direct::Sampled), defaults()), 2);
    assert!(all_finite(&img) && mean(&img).max_element() > 0.0);
    // A scene without lights makes no VPL either.
    let mut dark = room(1.0);
    dark.scene.lights.clear();
    let (img, _) = dark.render(&pbgi_with(settings(1000, Direct::Sampled), defaults()), 2);
    assert!(img.pixels.iter().all(|p| *p == Rgb::ZERO));
    // One VPL: the root is a leaf of one VPL, evaluated exactly as `vpl` does, in the same
    // order of operations: bit for bit the same image.
    let (a, sa) = f.render(&pbgi_with(settings(1, Direct::Sampled), defaults()), 2);
    let (b, _) = f.render(&VplIntegrator { settings: settings(1, Direct::Sampled) }, 2);
    assert_eq!(sa.counter(&pipeline::VPLS), 1.0);
    assert!(all_finite(&a));
    assert_eq!(a.pixels, b.pixels, "one VPL: pbgi and vpl agree bit for bit");
}

#[test]
fn coincident_vpls_and_a_receiver_on_a_vpl() {
    let f = room(1.0);
    let gathers: Vec<LightCuts> = [defaults(), cut(1e30, 1e30, Visibility::Stochastic), cut(0.0, 0.0, Visibility::Centre), cut(0.01, 0.1, Visibility::None)].into_iter().map(LightCuts).collect();
    let mut all: Vec<&dyn Gather> = vec![&ExactSum];
    all.extend(gathers.iter().map(|g| g as &dyn Gather));
    for eval in [VplEval::Vsl, VplEval::Point] {
        let mut s = settings(2000, Direct::Sampled);
        s.eval = eval;
        // Every VPL moved onto the first one (its normal too): one point, 2000 VPLs.
        let onto_one = |i: &mut VplInputs| {
            let (p, n) = (i.vpls.position[0], i.vpls.normal[0]);
            i.vpls.position.iter_mut().for_each(|x| *x = p);
            i.vpls.normal.iter_mut().for_each(|x| *x = n);
        };
        let (p, runs) = f.run(&s, &onto_one, &all);
        for (k, r) in runs.iter().enumerate() {
            assert!(r.gathered.iter().all(|l| l.is_finite()) && all_finite(&r.image), "{eval:?} coincident VPLs, gather {k}");
        }
        // Point lights, identical normals: the hybrid lobes are exact and the cluster is a
        // point, so every cut is the exact sum as far as geometry goes (visibility aside:
        // compare the unoccluded cut, `none`, with the unoccluded exact sum). Receivers
        // (nearly) in the VPLs' plane see G ≈ 0 and the SH's ringing in the horizon band,
        // times cos_x ≈ 0: measured against 1e-3 of the brightest point. (VSLs are not
        // compared: a cluster is evaluated as a point light, without the VSL's spreading.)
        if eval == VplEval::Point {
            let unoccluded = unoccluded_sum(&p, eval);
            let e = max_rel_floor(&runs[4].gathered, &unoccluded, 1e-3);
            eprintln!("{eval:?}: 2000 coincident VPLs, visibility none vs the unoccluded exact sum: {e:.2e}");
            assert!(e <= sum_tolerance(p.vpls.len()), "{e}");
        }

        // A shading point exactly on a VPL (position and normal): G is 0 or bounded there.
        let on_vpl = |i: &mut VplInputs| {
            let k = i.hits.points.len() / 2;
            i.vpls.position[0] = i.hits.points.position[k];
            i.vpls.normal[0] = i.hits.points.normal[k];
            i.vpls.position[1] = i.hits.points.position[k + 1];
            i.vpls.normal[1] = -i.hits.points.normal[k + 1];
        };
        let (p, runs) = f.run(&s, &on_vpl, &all);
        for (k, r) in runs.iter().enumerate() {
            assert!(r.gathered.iter().all(|l| l.is_finite()) && all_finite(&r.image), "{eval:?} receiver on a VPL, gather {k}");
        }
        // ε = 0 still equals the exact sum there.
        let e = max_rel(&runs[3].gathered, &runs[0].gathered);
        assert!(e <= sum_tolerance(p.vpls.len()), "{eval:?}: receiver on a VPL, ε = 0 vs vpl: {e}");
    }
}

/// Σ Φ·G without visibility at every point, in f64, as radiance.
fn unoccluded_sum(p: &Prepared, eval: VplEval) -> Vec<Rgb> {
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
            vsl::radiance(pts.albedo[i], Rgb::new(s[0] as f32, s[1] as f32, s[2] as f32), 1.0)
        })
        .collect()
}

/// The room at 1e-4 and 1e6 times its size, light intensity × scale²: every VPL's Φ·G and
/// every shadow ray's relative offset are unchanged, so at ε = 0 the image is the unit
/// room's up to float rounding (measured 1.6e-6 per pixel; bound 1e-4, the n = 2000 sum's
/// 2.4e-4 halved, as the VPLs are the same up to rounding too). At the default thresholds
/// (solid angles, scale-free) the octree is not: positions that differ by rounding fall on
/// either side of Morton cell boundaries (the walls lie on them), the trees differ (678 vs
/// 673 nodes) and so do the cuts, so a pixel may move by the cut's own approximation error
/// (measured 5.5%) while the mean may not: 1% (measured 2.1e-4).
#[test]
fn tiny_and_huge_scenes() {
    let it = pbgi_with(settings(2000, Direct::Sampled), defaults());
    let exact = pbgi_with(settings(2000, Direct::Sampled), cut(0.0, 0.0, Visibility::Stochastic));
    let (base, sb) = room(1.0).render(&it, 2);
    let (base_exact, _) = room(1.0).render(&exact, 2);
    let mb = mean(&base);
    for scale in [1e-4f32, 1e6] {
        let (img_exact, _) = room(scale).render(&exact, 2);
        let ee = max_rel(&img_exact.pixels, &base_exact.pixels);
        eprintln!("scale {scale:e}, ε = 0: worst pixel {ee:.2e} from the unit room's");
        assert!(all_finite(&img_exact) && ee <= 1e-4, "scale {scale}: ε = 0 image differs by {ee}");
        let (img, st) = room(scale).render(&it, 2);
        assert!(all_finite(&img), "scale {scale}: non-finite pixels");
        let m = mean(&img);
        let rel = ((m - mb).abs() / mb).max_element();
        let e = max_rel(&img.pixels, &base.pixels);
        eprintln!(
            "scale {scale:e}: image mean {m:?} vs {mb:?} (rel. {rel:.2e}); worst pixel {e:.2e}; cut size mean {:?} vs {:?}",
            st.counters.get(&pbgi::CUT_SIZE),
            sb.counters.get(&pbgi::CUT_SIZE)
        );
        assert!(rel <= 0.01, "scale {scale}: the mean moved by {rel}");
    }
}

// ---- thread counts ---------------------------------------------------------------------------

/// The light tree and every random draw are keyed by (seed, point, node), never by thread:
/// 1, 2 and 3 threads give the same image, bit for bit, with clusters and stochastic
/// visibility in use.
#[test]
fn thread_count_does_not_change_the_image() {
    let mut frames = vec![("room", room(1.0))];
    if let Some(c) = cornell(8, 8) {
        frames.push(("cornell", c));
    }
    for (label, f) in &frames {
        for c in [defaults(), cut(0.01, 0.1, Visibility::Centre)] {
            let it = pbgi_with(settings(5000, Direct::Sampled), c);
            let (a, sa) = f.render(&it, 1);
            assert!(sa.counter(&pbgi::CLUSTER_EVALS) > 0.0, "{label}: clusters are used");
            for n in [2, 3] {
                let (b, sb) = f.render(&it, n);
                let same = a.pixels.iter().zip(&b.pixels).all(|(x, y)| x.to_array().map(f32::to_bits) == y.to_array().map(f32::to_bits));
                assert!(same, "{label} {:?}: {n} threads differ from 1", c.visibility);
                assert_eq!(sa.rays, sb.rays);
                assert_eq!(sa.counters.get(&pbgi::CUT_SIZE), sb.counters.get(&pbgi::CUT_SIZE));
            }
        }
    }
}

// ---- errorpoints -----------------------------------------------------------------------------

#[test]
fn errorpoints_where_the_answer_is_known() {
    let f = room(1.0);
    let mut s = settings(2000, Direct::Sampled);
    s.error_points = 64;
    // ε = 0: the gathered term is the exact sum, so the error is 0 up to summation order.
    let (_, st) = f.render(&pbgi_with(s.clone(), cut(0.0, 0.0, Visibility::Stochastic)), 2);
    let e = st.error_vs_exact.expect("errorpoints measured");
    let tol = sum_tolerance(st.counter(&pipeline::VPLS) as usize);
    eprintln!("errorpoints at ε = 0: {e:?} (tolerance {tol:.2e})");
    assert_eq!((e.points, e.term), (64, "indirect"));
    assert!(e.rel_rmse <= tol && e.max_rel <= tol && e.mean_rel.abs() <= tol, "{e:?}");
    // The defaults: finite, the indirect term only (direct light is sampled after).
    let (_, st) = f.render(&pbgi_with(s.clone(), defaults()), 2);
    let e = st.error_vs_exact.unwrap();
    eprintln!("errorpoints at the defaults: {e:?}");
    assert_eq!(e.term, "indirect");
    assert!(e.rel_rmse.is_finite() && e.max_rel.is_finite() && e.mean_rel.is_finite());
    // direct = vpl: emitter VPLs join the set, and the term says so. Here an area light
    // 0.001 below the ceiling. Only finiteness is asserted: measured rel_rmse 0.19, max_rel
    // 1.02. The large errors are receivers just below the light's plane, seen at grazing by
    // clusters of emitter VPLs whose normal cone is all directions (one surface VPL on the
    // light's back, lit at 4e-14 W by its own coplanar emitter, faces +y), so their lobes
    // are the SH, which at the horizon gives 3/32 of the intensity instead of ~0.005.
    let mut fa = room(1.0);
    fa.scene.lights.clear();
    let m = add_material(&mut fa.scene, Rgb::splat(0.5));
    add_square(&mut fa.scene, Vec3::new(0.5, 1.999, 2.0), 0.3, -Vec3::Y, m, Some((Rgb::splat(10.0), false)));
    fa.accel = Box::new(BruteAccel::new(&fa.scene));
    let mut sv = settings(2000, Direct::Vpl);
    sv.error_points = 64;
    sv.direct_vpls = 500;
    let (img, st) = fa.render(&pbgi_with(sv.clone(), defaults()), 2);
    let e = st.error_vs_exact.unwrap();
    eprintln!("errorpoints at the defaults, direct=vpl: {e:?}");
    assert!(all_finite(&img));
    assert_eq!(e.term, "indirect+direct");
    assert!(st.counter(&pipeline::VPLS_EMITTER) > 0.0);
    assert!(e.rel_rmse.is_finite() && e.max_rel.is_finite());
    let (_, st) = fa.render(&pbgi_with(sv, cut(0.0, 0.0, Visibility::Stochastic)), 2);
    let e = st.error_vs_exact.unwrap();
    assert!(e.rel_rmse <= tol.max(sum_tolerance(st.counter(&pipeline::VPLS) as usize)), "direct=vpl at ε = 0: {e:?}");
}

// ---- visibility ------------------------------------------------------------------------------

/// Every mode runs; `none` casts no shadow ray in the gather (the full render's shadow rays
/// are then VPL generation's and direct light's alone), and at ε = 0 it is the unoccluded sum.
#[test]
fn visibility_modes() {
    let f = room(1.0);
    let s = settings(2000, Direct::Sampled);
    let modes = [Visibility::Stochastic, Visibility::Centre, Visibility::None];
    let gathers: Vec<LightCuts> = modes.iter().map(|&v| LightCuts(cut(0.01, 0.1, v))).chain([LightCuts(cut(0.0, 0.0, Visibility::None))]).collect();
    let all: Vec<&dyn Gather> = gathers.iter().map(|g| g as &dyn Gather).collect();
    let (p, runs) = f.run(&s, &|_| {}, &all);
    let prepare_rays = p.prepare_stats.rays.shadow;
    assert!(prepare_rays > 0, "surface VPLs cast shadow rays to the light");
    for (r, g) in runs.iter().zip(&gathers) {
        assert!(all_finite(&r.image));
        let rays = r.gather_stats.rays.shadow;
        eprintln!(
            "visibility {:?} (epsl {}): gather shadow rays {rays}, clusters {}, leaf VPLs {}; render total {} = prepare {prepare_rays} + gather + direct {}",
            g.0.visibility,
            g.0.epsl,
            r.gather_stats.counter(&pbgi::CLUSTER_EVALS),
            r.gather_stats.counter(&pbgi::LEAF_EVALS),
            r.stats.rays.shadow,
            r.finish_rays
        );
        assert_eq!(r.stats.rays.shadow, prepare_rays + rays + r.finish_rays);
        if g.0.visibility == Visibility::None {
            assert_eq!(rays, 0, "visibility none casts no shadow ray");
        } else {
            assert!(rays > 0);
            assert!(r.gather_stats.counter(&pbgi::CLUSTER_EVALS) > 0.0);
        }
    }
    // The same direct light follows every gather.
    assert!(runs.windows(2).all(|w| w[0].finish_rays == w[1].finish_rays));
    let e = max_rel(&runs[3].gathered, &unoccluded_sum(&p, s.eval));
    eprintln!("visibility none at ε = 0 vs the unoccluded exact sum: {e:.2e}");
    // The f64 sum is within (n−1)u of exact, pbgi's f32 one too.
    assert!(e <= sum_tolerance(p.vpls.len()), "{e}");
    // The block casts shadows: ignoring visibility adds light somewhere.
    let occluded: f32 = runs[0].gathered.iter().map(|l| l.y).sum();
    let unocc: f32 = runs[2].gathered.iter().map(|l| l.y).sum();
    assert!(unocc > occluded * 1.01, "{unocc} vs {occluded}");
}
