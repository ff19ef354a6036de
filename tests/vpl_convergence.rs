//! The `vpl` integrator on the Cornell box against pbrt-v3's one-bounce reference
//! (references/cornell-box/d2.pfm: path tracer, maxdepth 2, 4096 spp), on 16x16 crops of the
//! 128x128 frame so that the brute-force sum stays fast:
//! - top-left back corner (x 8..24, y 8..24): ceiling (lit only indirectly), back and left
//!   walls meeting: where VPL error shows most;
//! - bottom-left back corner (x 8..24, y 104..120): floor, back and left walls.
//!
//! Direct light uses 64 light samples per shading point, so that its noise does not hide the
//! VPL error; the same seed gives the same shading points for every VPL count.

use bicluster::accel::cwbvh::CwBvhAccel;
use bicluster::camera::Camera;
use bicluster::film::{Film, Filter, Image};
use bicluster::integrators::pipeline::{Direct, VplSettings};
use bicluster::integrators::vpl::VplIntegrator;
use bicluster::integrators::{Integrator, RenderContext};
use bicluster::lights::LightStrategy;
use bicluster::sampling::{SamplerKind, SamplerSettings};
use bicluster::scene::{load_scene, LoadOptions, Scene};
use bicluster::stats::{Progress, RenderStats};
use bicluster::vpl::vsl::VplEval;
use bicluster::vpl::{VplMode, VplParams};

use bicluster::testdata;

struct Setup {
    scene: Scene,
    accel: CwBvhAccel,
    reference: Image,
}

/// The Cornell box and its d2 reference, or `None` (a skip) when the data is missing.
fn setup() -> Option<Setup> {
    let path = testdata::scene("cornell-box/zz-ref-d2.pbrt")?;
    let reference = testdata::reference("cornell-box/d2.pfm")?;
    let scene = load_scene(&path, &LoadOptions::default()).expect("cornell box loads");
    let accel = CwBvhAccel::build(&scene);
    let reference = bicluster::film::image::read_pfm(&reference).expect("reference reads");
    assert_eq!((reference.width, reference.height), (128, 128));
    Some(Setup { scene, accel, reference })
}

fn integrator(nvpls: usize, eval: VplEval) -> VplIntegrator {
    integrator_in(VplMode::Surface, nvpls, eval)
}

/// `count` is VPLs in surface mode, light paths in lighttrace mode.
fn integrator_in(mode: VplMode, count: usize, eval: VplEval) -> VplIntegrator {
    VplIntegrator {
        settings: VplSettings {
            vpl: VplParams { mode, count, max_depth: 1, light_samples: 1, seed: 1, vsl_k: 8, vsl_scale: 1.0 },
            eval,
            direct: Direct::Sampled,
            direct_samples: 64,
            direct_vpls: Some(0),
            strategy: LightStrategy::Power,
            error_points: 0,
            explicit: Vec::new(),
        },
    }
}

/// Renders pixels [x0, x0+16) x [y0, y0+16) of the 128x128 frame.
fn render_crop(s: &Setup, it: &VplIntegrator, x0: usize, y0: usize) -> (Image, RenderStats) {
    let mut desc = s.scene.film.clone();
    let (w, h) = (desc.xres as f32, desc.yres as f32);
    desc.crop_window = [x0 as f32 / w, (x0 + 16) as f32 / w, y0 as f32 / h, (y0 + 16) as f32 / h];
    let mut film = Film::new(&desc, Filter::new(&s.scene.filter));
    let camera = Camera::new(&s.scene.camera, &desc).unwrap();
    let progress = Progress::hidden();
    let ctx = RenderContext {
        scene: &s.scene,
        accel: &s.accel,
        camera: &camera,
        sampler: SamplerSettings { kind: SamplerKind::Sobol, spp: 2, seed: 0 },
        threads: 2,
        progress: &progress,
        vpls: None,
        budget: Default::default(),
    };
    let mut stats = RenderStats::default();
    it.render(&ctx, &mut film, &mut stats).unwrap();
    let img = film.image();
    assert_eq!((img.width, img.height), (16, 16));
    (img, stats)
}

fn lum(c: bicluster::geometry::Rgb) -> f64 {
    (0.2126 * c.x + 0.7152 * c.y + 0.0722 * c.z) as f64
}

/// Relative MSE (sum of squared errors over the sum of squared reference values, all
/// channels) and per-channel relative error of the mean, against the reference crop.
fn compare(img: &Image, s: &Setup, x0: usize, y0: usize) -> (f64, [f64; 3]) {
    let r = s.reference.crop(x0, y0, 16, 16);
    let (mut se, mut ss) = (0.0f64, 0.0f64);
    let (mut ma, mut mr) = ([0.0f64; 3], [0.0f64; 3]);
    for (a, b) in img.pixels.iter().zip(&r.pixels) {
        for c in 0..3 {
            se += ((a[c] - b[c]) as f64).powi(2);
            ss += (b[c] as f64).powi(2);
            ma[c] += a[c] as f64;
            mr[c] += b[c] as f64;
        }
    }
    (se / ss, [0, 1, 2].map(|c| ma[c] / mr[c] - 1.0))
}

#[test]
fn error_falls_with_vpl_count_and_mean_matches_at_100k() {
    let Some(s) = setup() else { return };
    let (x0, y0) = (8, 8);
    let mut last = f64::INFINITY;
    for n in [1_000, 10_000, 100_000] {
        let (img, st) = render_crop(&s, &integrator(n, VplEval::Vsl), x0, y0);
        let (rmse, mean) = compare(&img, &s, x0, y0);
        eprintln!("nvpls {n}: rel MSE {rmse:.5}, mean error {mean:?}, shadow rays {}", st.rays.shadow);
        assert!(img.pixels.iter().all(|p| p.is_finite()));
        // Must fall at each tenfold step.
        assert!(rmse < last, "relative MSE did not fall at {n} VPLs: {rmse} >= {last}");
        last = rmse;
        if n == 100_000 {
            // The brief's 2%: at 100k VPLs the VPL noise in a 16x16 crop is well below it,
            // the remaining difference being VSL spreading near the corner and 2-spp camera noise.
            for c in 0..3 {
                assert!(mean[c].abs() <= 0.02, "channel {c}: mean differs by {:.4}", mean[c]);
            }
        }
    }
}

/// Light-traced VPLs per light path in this Cornell box at maxdepth 1 (measured: 81,861
/// VPLs from 100,000 paths; the rest leave through the open front or end on the light).
const LIGHTTRACE_VPLS_PER_PATH: f64 = 0.8186;

/// The test above with light-traced VPLs (`mode=lighttrace`), at the same tolerance and
/// the same crop: the relative MSE falls at each tenfold step of the VPL count and the
/// mean is within 2% of the reference at 100k VPLs. Lighttrace's `nvpls` counts light
/// paths, surface mode's VPLs; the path count is chosen to give the same VPL counts
/// (1000, 10000, 100000 paths × 1/0.8186), checked to 3% from the statistics.
#[test]
fn lighttrace_error_falls_with_vpl_count_and_mean_matches_at_100k() {
    let Some(s) = setup() else { return };
    let (x0, y0) = (8, 8);
    let mut last = f64::INFINITY;
    for n in [1_000, 10_000, 100_000] {
        let paths = (n as f64 / LIGHTTRACE_VPLS_PER_PATH).round() as usize;
        let (img, st) = render_crop(&s, &integrator_in(VplMode::LightTrace, paths, VplEval::Vsl), x0, y0);
        let vpls = st.counter(&bicluster::integrators::pipeline::VPLS);
        let (rmse, mean) = compare(&img, &s, x0, y0);
        eprintln!("lighttrace {paths} paths ({vpls} VPLs): rel MSE {rmse:.5}, mean error {mean:?}, shadow rays {}", st.rays.shadow);
        assert!((vpls / n as f64 - 1.0).abs() <= 0.03, "{paths} paths gave {vpls} VPLs, not about {n}");
        assert!(img.pixels.iter().all(|p| p.is_finite()));
        assert!(rmse < last, "relative MSE did not fall at {n} VPLs: {rmse} >= {last}");
        last = rmse;
        if n == 100_000 {
            // The surface-mode test's 2%. Measured (seed 1): rel MSE 0.00231, 0.00146,
            // 0.00054 at 1004, 9977, 99777 VPLs; mean error at 100k -0.7%, -1.4%, -1.4%
            // (surface mode: -0.1%, -1.0%, -1.1%).
            for c in 0..3 {
                assert!(mean[c].abs() <= 0.02, "channel {c}: mean differs by {:.4}", mean[c]);
            }
        }
    }
}

/// Ratio of our indirect-only pixels to pbrt-v3's one-bounce indirect (d2 - d1), as
/// (max over pixels whose reference exceeds a tenth of the crop mean, ratio of means).
fn ratios(img: &Image, indirect_ref: &Image, x0: usize, y0: usize) -> (f64, f64) {
    let r = indirect_ref.crop(x0, y0, 16, 16);
    let mean_r = r.pixels.iter().map(|p| lum(*p)).sum::<f64>() / r.pixels.len() as f64;
    let mut mx = 0.0f64;
    let (mut sa, mut sr) = (0.0, 0.0);
    for (a, b) in img.pixels.iter().zip(&r.pixels) {
        let (la, lb) = (lum(*a), lum(*b));
        if lb > 0.1 * mean_r {
            mx = mx.max(la / lb);
        }
        sa += la;
        sr += lb;
    }
    (mx, sa / sr)
}

#[test]
fn vsls_remove_corner_spikes_and_clamping_loses_energy() {
    let Some(s) = setup() else { return };
    let d1 = testdata::reference("cornell-box/d1.pfm").expect("d1.pfm beside d2.pfm");
    let d1 = bicluster::film::image::read_pfm(&d1).expect("d1 reads");
    let mut indirect = s.reference.clone();
    for (p, q) in indirect.pixels.iter_mut().zip(&d1.pixels) {
        *p = (*p - *q).max(bicluster::geometry::Rgb::ZERO);
    }
    let run = |n: usize, eval: VplEval, x0: usize, y0: usize| {
        let mut it = integrator(n, eval);
        it.settings.direct = Direct::None;
        ratios(&render_crop(&s, &it, x0, y0).0, &indirect, x0, y0)
    };
    // 1100 VPLs: the density these bounds were measured at (2000 samples, ~1100 lit VPLs).
    for (n, (x0, y0)) in [(1100, (8, 8)), (1100, (8, 104)), (1100, (56, 112))] {
        let p = run(n, VplEval::Point, x0, y0);
        let v = run(n, VplEval::Vsl, x0, y0);
        let c = run(n, VplEval::Clamped { glimit: 1.0 }, x0, y0);
        eprintln!("crop ({x0},{y0}) {n} VPLs, indirect only: (max pixel ratio, mean ratio) to d2-d1: point {p:?}, vsl {v:?}, clamped(glimit 1) {c:?}");
        // Measured (1100 VPLs, seed 1): VSL worst pixel 1.06x / 1.25x / 1.26x the reference
        // in the three crops (point lights 1.14x / 1.25x / 1.23x: at 128x128 and 2 spp a
        // pixel averages ~8 shading points, which hides most point-light spikes). The
        // documented bound: no VSL pixel above 1.4x the reference.
        assert!(v.0 <= 1.4, "VSL worst pixel {:.3}x the reference", v.0);
        // Clamping G at 1 removes energy near every edge (measured 0.39-0.89 of the
        // reference mean, against 0.73-0.95 for VSLs).
        assert!(c.1 < v.1, "clamping must lose energy relative to VSLs");
        assert!(c.1 < p.1, "clamping must lose energy relative to point lights");
    }
}
