//! The direct term with emitters clustered with the VPLs (issue 23): stratified emitter VPLs
//! (exact flux, every light served, equal-area strata), `pbgi` and `bidir` at ε = 0 equal
//! to `vpl`'s exact sum of the same emitter VPLs, point and spot lights evaluated exactly
//! under `direct=vpl` against light sampling, the defaults against pbrt-v3's `d1.pfm` (Cornell
//! box, Sibenik; skipped without the pack), and an environment-map-only scene (direct light
//! sampled, no warnings). Float tolerances: `gather_common`'s header.

mod gather_common;
mod vpl_common;

use bicluster::geometry::{Rgb, Vec2, Vec3};
use bicluster::integrators::bidir::{BidirSettings, Bidirectional};
use bicluster::integrators::pbgi::{LightCuts, Visibility};
use bicluster::integrators::pipeline::{self, Direct, Gather};
use bicluster::integrators::vpl::ExactSum;
use bicluster::lights::{LightStrategy, SceneLights};
use bicluster::scene::Light;
use bicluster::vpl::{allocate_by_power, emitter_vpls, stratum};
use gather_common::*;
use vpl_common::*;

// ---- stratified emitter VPLs -----------------------------------------------------------------

/// A closed room with 24 large dim emitting squares on its ceiling and one tiny bright one
/// (a thousandth of the total flux), and a two-sided emitter: the allocation's hard cases.
fn many_emitters() -> bicluster::scene::Scene {
    let mut s = empty_scene();
    let m = add_material(&mut s, Rgb::splat(0.5));
    add_box(&mut s, Vec3::new(-6.0, -6.0, 0.0), Vec3::new(6.0, 6.0, 4.0), true, m);
    let dark = add_material(&mut s, Rgb::ZERO);
    for k in 0..24 {
        let (x, y) = ((k % 6) as f32 * 2.0 - 5.0, (k / 6) as f32 * 2.0 - 3.0);
        add_square(&mut s, Vec3::new(x, y, 3.99), 0.9, -Vec3::Z, dark, Some((Rgb::new(0.2, 0.25, 0.3), false)));
    }
    // Tiny and bright: area 1e-4 · L 2000 against 24 · 3.24 · 0.25 of the dim ones.
    add_square(&mut s, Vec3::new(0.0, 5.0, 2.0), 0.005, -Vec3::Y, dark, Some((Rgb::splat(2000.0), false)));
    add_square(&mut s, Vec3::new(0.0, -4.0, 2.0), 0.3, Vec3::X, dark, Some((Rgb::new(1.0, 0.5, 0.2), true)));
    s
}

fn light_flux(lights: &SceneLights) -> [f64; 3] {
    let mut t = [0.0f64; 3];
    for i in (0..lights.len() as u32).filter(|&i| lights.is_area(i)) {
        let p = lights.power(i);
        for c in 0..3 {
            t[c] += p[c] as f64;
        }
    }
    t
}

#[test]
fn emitter_vpls_carry_exactly_the_lights_flux_and_serve_every_light() {
    let scene = many_emitters();
    let accel = BruteAccel::new(&scene);
    let lights = SceneLights::new(&scene, &accel, LightStrategy::Power);
    let exact = light_flux(&lights);
    // Sides: 25 one-sided squares and a two-sided one, two triangles each: 54.
    for count in [54usize, 60, 500, 10_000] {
        let v = emitter_vpls(&lights, count, 7);
        assert_eq!(v.len(), count);
        let t = v.total_power();
        for c in 0..3 {
            // Each side's n VPLs carry Φ/n in f32 (relative rounding 2⁻²⁴ each), summed in
            // f64: far below 1e-6 relative.
            assert!((t[c] - exact[c]).abs() <= 1e-6 * exact[c], "{count} VPLs, channel {c}: {} vs {}", t[c], exact[c]);
        }
        // The tiny bright light (its two triangles) has VPLs at every count, both sides of
        // the two-sided one have.
        let tiny = v.position.iter().filter(|p| (p.y - 5.0).abs() < 1e-3 && p.x.abs() <= 0.0051).count();
        assert!(tiny >= 2, "{count} VPLs: {tiny} on the tiny light");
        let front = v.normal.iter().zip(&v.position).filter(|(n, p)| (p.y + 4.0).abs() < 0.31 && p.z > 1.69 && p.z < 2.31 && n.x > 0.9).count();
        let back = v.normal.iter().zip(&v.position).filter(|(n, p)| (p.y + 4.0).abs() < 0.31 && p.z > 1.69 && p.z < 2.31 && n.x < -0.9).count();
        assert!(front >= 2 && back >= 2, "{count} VPLs: two-sided light {front} / {back}");
        assert!(v.power.iter().all(|p| p.is_finite() && p.min_element() >= 0.0));
        assert!(v.area.iter().all(|a| a.is_finite() && *a > 0.0));
    }
    // The same seed gives the same VPLs; another seed moves them within their strata only.
    assert!(emitter_vpls(&lights, 500, 7) == emitter_vpls(&lights, 500, 7));
    assert!(emitter_vpls(&lights, 500, 7) != emitter_vpls(&lights, 500, 8));
    // Fewer VPLs than sides: systematic sampling, still `count` VPLs of finite power.
    let few = emitter_vpls(&lights, 10, 3);
    assert_eq!(few.len(), 10);
    assert!(few.power.iter().all(|p| p.is_finite() && p.max_element() > 0.0));
}

#[test]
fn fewer_vpls_than_sides_is_unbiased_in_the_flux() {
    // Systematic sampling by power: the expected flux is exact. 400 seeds of 10 VPLs over 54
    // sides: the flux per seed varies by up to a few tens of percent (one VPL stands for a
    // tenth of the flux), so the mean of 400 is within about 2% (4 standard errors).
    let scene = many_emitters();
    let accel = BruteAccel::new(&scene);
    let lights = SceneLights::new(&scene, &accel, LightStrategy::Power);
    let exact = light_flux(&lights);
    let n = 400;
    let flux: Vec<f64> = (0..n).map(|s| emitter_vpls(&lights, 10, s).total_power()[1]).collect();
    let mean = flux.iter().sum::<f64>() / n as f64;
    let sd = (flux.iter().map(|f| (f - mean).powi(2)).sum::<f64>() / (n as f64 - 1.0)).sqrt();
    let se = sd / (n as f64).sqrt();
    eprintln!("10 VPLs over 54 sides: mean flux {mean:.4} (exact {:.4}), standard error {se:.4}", exact[1]);
    assert!((mean - exact[1]).abs() <= 4.0 * se.max(1e-9 * exact[1]), "{mean} vs {}", exact[1]);
}

#[test]
fn allocation_is_proportional_with_one_each() {
    let w = [0.0, 1e-9, 5.0, 1.0, 0.0, 3.0, 1e-3];
    for count in [5usize, 6, 7, 100, 1001] {
        let n = allocate_by_power(&w, count).unwrap();
        assert_eq!(n.iter().sum::<usize>(), count);
        let total: f64 = w.iter().sum();
        for (k, (&wk, &nk)) in w.iter().zip(&n).enumerate() {
            if wk == 0.0 {
                assert_eq!(nk, 0, "no VPL on a dark light");
                continue;
            }
            assert!(nk >= 1, "{count}: light {k} starved");
            // One each, then Hamilton's largest remainder: within one of the quota.
            let quota = 1.0 + (count - 5) as f64 * wk / total;
            assert!((nk as f64 - quota).abs() < 1.0 + 1e-9, "{count}: light {k} gets {nk}, quota {quota}");
        }
    }
    assert!(allocate_by_power(&w, 4).is_none(), "5 lights with power cannot all get one of 4");
    assert_eq!(allocate_by_power(&[0.0, 0.0], 3), Some(vec![0, 0]), "no light with power: nothing to allocate");
}

#[test]
fn strata_are_equal_area_and_cover_the_square() {
    // Every point of a fine grid lies in exactly one cell (bounds from the jitters 0 and
    // 1), and each cell's area is 1/n.
    for n in [1usize, 2, 3, 5, 7, 10, 16, 17, 31, 100] {
        let cells: Vec<(Vec2, Vec2)> = (0..n).map(|k| (stratum(k, n, Vec2::ZERO), stratum(k, n, Vec2::ONE))).collect();
        for (lo, hi) in &cells {
            let a = (hi.x - lo.x) * (hi.y - lo.y);
            assert!((a - 1.0 / n as f32).abs() < 1e-5, "n {n}: a cell of area {a}");
        }
        for i in 0..40 {
            for j in 0..40 {
                let p = Vec2::new((i as f32 + 0.5) / 40.0, (j as f32 + 0.5) / 40.0);
                let inside = cells.iter().filter(|(lo, hi)| p.x >= lo.x && p.x < hi.x && p.y >= lo.y && p.y < hi.y).count();
                assert_eq!(inside, 1, "n {n}: {p:?} in {inside} cells");
            }
        }
    }
}

// ---- clustered emitters at ε = 0: the exact sum ------------------------------------------------

/// gather_common's room with its point light replaced by an area light under the ceiling.
fn area_room() -> Frame {
    let mut f = room(1.0).resized(40, 40);
    f.scene.lights.clear();
    let dark = add_material(&mut f.scene, Rgb::ZERO);
    add_square(&mut f.scene, Vec3::new(0.5, 1.99, 1.5), 0.4, -Vec3::Y, dark, Some((Rgb::new(6.0, 5.0, 4.0), false)));
    f.accel = Box::new(BruteAccel::new(&f.scene));
    f
}

fn check_eps_zero(f: &Frame, label: &str, emitters: usize) {
    // Direct only: no indirect VPL, the area light as `emitters` emitter VPLs.
    let mut s = settings(0, Direct::Vpl);
    s.direct_vpls = Some(emitters);
    let zero = cut(0.0, 0.0, Visibility::Stochastic);
    let pb = LightCuts(zero);
    let bd = Bidirectional(BidirSettings { cut: zero, epsetilde: 0.0, alpha: 0.1, shading_leafsize: 8, hybrid: true });
    let (p, runs) = f.run(&s, &|_| {}, &[&ExactSum as &dyn Gather, &pb, &bd]);
    assert_eq!(p.vpls.len(), emitters, "{label}: only emitter VPLs");
    let tol = sum_tolerance(emitters);
    assert!(runs[0].gathered.iter().filter(|l| l.max_element() > 0.0).count() > p.points.len() / 2, "{label}: a lit frame");
    for (name, r) in [("pbgi", &runs[1]), ("bidir", &runs[2])] {
        let e = max_rel(&r.gathered, &runs[0].gathered);
        let ei = max_rel(&r.image.pixels, &runs[0].image.pixels);
        eprintln!("{label}: {name} at ε = 0 against vpl direct=vpl: {emitters} emitter VPLs, {} points, max rel. difference {e:.2e} (image {ei:.2e}; tolerance {tol:.2e})", p.points.len());
        assert!(e <= tol && ei <= tol, "{label}: {name} differs from the exact sum by {e} (image {ei}) > {tol}");
        assert_eq!(r.gather_stats.rays.shadow, runs[0].gather_stats.rays.shadow, "{label}: {name}: the same VPL-point pairs");
    }
}

#[test]
fn clustered_emitters_at_eps_zero_equal_the_exact_sum_on_the_area_room() {
    check_eps_zero(&area_room(), "area room 40²", 3000);
}

#[test]
fn clustered_emitters_at_eps_zero_equal_the_exact_sum_on_the_cornell_box() {
    let Some(f) = cornell(0, 0) else { return };
    check_eps_zero(&f.resized(40, 40), "cornell 40²", 3000);
}

// ---- point and spot lights under direct=vpl ---------------------------------------------------

/// direct=vpl evaluates point and spot lights exactly at every shading point; direct=sampled
/// draws one of them by power per sample. The same shading points (same camera samples), so
/// per pixel the difference exact − sampled is the sampled estimate's zero-mean noise,
/// independent between pixels (streams keyed by camera sample): its image mean must be within
/// 4 standard errors of 0 (estimated from the pixels), and the standard error small (below
/// 0.3% of the term), so that this tests the level to well under 1.2%.
#[test]
fn point_and_spot_lights_exact_equal_sampled_to_noise() {
    let mut f = room(1.0).resized(48, 48);
    f.scene.lights.push(Light::Spot {
        pos: Vec3::new(-1.2, 1.8, 2.0),
        dir: Vec3::new(0.3, -1.0, 0.4).normalize(),
        intensity: Rgb::new(20.0, 16.0, 10.0),
        cos_total_width: 35f32.to_radians().cos(),
        cos_falloff_start: 20f32.to_radians().cos(),
    });
    f.accel = Box::new(BruteAccel::new(&f.scene));
    let mut sv = settings(0, Direct::Vpl);
    sv.direct_vpls = Some(0);
    let mut ss = settings(0, Direct::Sampled);
    ss.direct_samples = 512;
    let (_, rv) = f.run(&sv, &|_| {}, &[&ExactSum]);
    let (_, rs) = f.run(&ss, &|_| {}, &[&ExactSum]);
    let (a, b) = (&rv[0].image.pixels, &rs[0].image.pixels);
    let npx = a.len() as f64;
    // Exact: one shadow ray per light (2) where the light is above the horizon.
    let points = rv[0].stats.counter(&pipeline::SHADING_POINTS);
    assert!(rv[0].finish_rays as f64 <= 2.0 * points && rv[0].finish_rays as f64 > 0.5 * points, "{} rays for {points} points", rv[0].finish_rays);
    for c in 0..3 {
        let d: Vec<f64> = a.iter().zip(b).map(|(x, y)| x[c] as f64 - y[c] as f64).collect();
        let md = d.iter().sum::<f64>() / npx;
        let sd = (d.iter().map(|x| (x - md).powi(2)).sum::<f64>() / (npx - 1.0)).sqrt();
        let se = sd / npx.sqrt();
        let m = b.iter().map(|x| x[c] as f64).sum::<f64>() / npx;
        eprintln!("channel {c}: exact − sampled {md:+.3e} ({:+.3}% of {m:.4}), standard error {:.3}%", md / m * 100.0, se / m * 100.0);
        assert!(m > 0.01);
        assert!(se <= 0.003 * m, "channel {c}: too noisy to compare");
        assert!(md.abs() <= 4.0 * se, "channel {c}: exact and sampled differ by {:.1} standard errors", md / se);
    }
    assert!(all_finite(&rv[0].image));
}

// ---- defaults against pbrt-v3 ------------------------------------------------------------------

/// `bidir` and `pbgi` with the defaults (direct=auto → vpl, directvpls=auto) and nvpls=0 (the
/// direct term alone) against pbrt-v3's maxdepth-1 image, rendering the file that made it:
/// image means within `tol` per channel. Two seeds give the standard error of our mean (as in
/// reference_images.rs); it must be below tol/3 so that the tolerance is 3 of them. The emitter
/// VPLs are one set per seed, so the seeds also sample their error. Pixels where the
/// reference is above 2 (luminance: emitters seen directly, L = 17 to 100, and their edges)
/// are left out of both means: at a few spp their antialiasing noise alone is several
/// percent of Sibenik's mean (it is why reference_images.rs needs 320 spp there), and they
/// do not test the direct term. The mask comes from the reference only, so it biases neither
/// image.
fn check_d1(scene: &str, integrator: &str, spp: u32, tol: f64) {
    use bicluster::cli::render::{render_scene, RenderArgs};
    let (Some(path), Some(rpath)) = (bicluster::testdata::scene(&format!("{scene}/zz-ref-d1.pbrt")), bicluster::testdata::reference(&format!("{scene}/d1.pfm"))) else { return };
    let r = bicluster::film::Image::read(&rpath).unwrap();
    let s0 = bicluster::scene::load_scene(&path, &Default::default()).unwrap();
    let accel = bicluster::accel::cwbvh::CwBvhAccel::build(&s0);
    let render = |seed: u64| {
        let mut s = s0.clone();
        let args = RenderArgs { scene: path.clone(), integrator: Some(integrator.into()), set: vec!["nvpls=0".into()], spp: Some(spp), seed, quiet: true, nthreads: 2, ..Default::default() };
        let out = render_scene(&mut s, &accel, &args, &mut bicluster::diag::Diagnostics::new(false)).unwrap();
        assert!(out.stats.counter(&pipeline::VPLS_EMITTER) >= pipeline::DIRECT_VPLS_MIN as f64, "the default is direct=vpl with the default count");
        out.image
    };
    let (a, b) = (render(0), render(1));
    assert_eq!((a.width, a.height), (r.width, r.height));
    let keep: Vec<usize> = (0..r.pixels.len()).filter(|&i| bicluster::lights::luminance(r.pixels[i]) <= 2.0).collect();
    assert!(keep.len() * 10 >= r.pixels.len() * 9, "{scene}: most pixels are surfaces");
    let p = keep.len() as f64;
    for c in 0..3 {
        let (mut ma, mut mr, mut d2) = (0.0f64, 0.0f64, 0.0f64);
        for &i in &keep {
            let (x, y) = (a.pixels[i][c] as f64, b.pixels[i][c] as f64);
            ma += (x + y) * 0.5;
            mr += r.pixels[i][c] as f64;
            d2 += (x - y) * (x - y);
        }
        let (ma, mr) = (ma / p, mr / p);
        let se = (d2 / 4.0).sqrt() / p / mr;
        let rel = ma / mr - 1.0;
        eprintln!("{scene} {integrator} defaults, {spp} spp × 2 seeds, {} of {} pixels: channel {c} mean {ma:.4}, pbrt-v3 d1 {mr:.4}: {:+.3}% (se {:.3}%)", keep.len(), r.pixels.len(), rel * 100.0, se * 100.0);
        assert!(se <= tol / 3.0, "{scene} channel {c}: too noisy (se {:.3}%)", se * 100.0);
        assert!(rel.abs() <= tol, "{scene} {integrator} channel {c}: mean off by {:+.2}%", rel * 100.0);
    }
}

#[test]
fn bidir_defaults_match_pbrt_v3_direct_on_the_cornell_box() {
    // Measured: −0.33%, −0.34%, −0.37% (R, G, B), se 0.23–0.28% (pbgi the same).
    check_d1("cornell-box", "bidir", 6, 0.01);
}

#[test]
fn pbgi_defaults_match_pbrt_v3_direct_on_the_cornell_box() {
    check_d1("cornell-box", "pbgi", 6, 0.01);
}

#[test]
fn bidir_defaults_match_pbrt_v3_direct_on_sibenik() {
    // 2%, not 1%: the light cut's own bias on Sibenik. Measured at 32 spp: −0.79%, −1.38%,
    // −0.60% (R, G, B; se 0.38%, 0.42%, 0.59%); against `vpl`'s exact sum of the same emitter VPLs (a 32×19
    // crop, 4 spp) pbgi and bidir alike are −1.0%, −1.5%, −1.3% at εL = 0.01 (−0.5 to −0.75%
    // at εL = 0.003), while the exact sum is within 0.3% of light sampling: the emitter VPLs
    // are right, the clusters of the spheres' VPLs read 1-1.5% low (the indirect term's
    // mean_rel on Sibenik is −1.4% too, ARCHITECTURE.md).
    check_d1("sibenik", "bidir", 32, 0.02);
}

// ---- environment map only ----------------------------------------------------------------------

#[test]
fn environment_map_only_renders_sampled_without_warnings() {
    let dir = tempfile::tempdir().unwrap();
    let scene = concat!(env!("CARGO_MANIFEST_DIR"), "/pbrt-scenes/envmap-sky.pbrt");
    for integrator in ["bidir", "pbgi", "vpl"] {
        let (out, stats) = (dir.path().join(format!("{integrator}.exr")), dir.path().join(format!("{integrator}.json")));
        let o = std::process::Command::new(env!("CARGO_BIN_EXE_bicluster"))
            .args(["render", scene, "--integrator", integrator, "--set", "nvpls=500", "--spp", "2", "--quiet", "--nthreads", "2"])
            .arg("--outfile")
            .arg(&out)
            .arg("--stats")
            .arg(&stats)
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(o.status.success(), "{integrator}: {err}");
        assert!(err.trim().is_empty(), "{integrator}: no warning expected, got:\n{err}");
        let st: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&stats).unwrap()).unwrap();
        let text = st.to_string();
        assert!(text.contains("\"vpl/emitter\":0") || !text.contains("vpl/emitter\":"), "{integrator}: no emitter VPLs: {text}");
        let img = bicluster::film::Image::read(&out).unwrap();
        assert!(all_finite(&img));
        let m = img.mean();
        assert!(m[2] > 0.01, "{integrator}: lit by the sky ({m:?})");
    }
}
