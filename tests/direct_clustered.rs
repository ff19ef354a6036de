//! The direct term with emitters clustered with the VPLs (issue 23): stratified emitter VPLs
//! (exact flux, every light served, equal-area strata), `pbgi` and `bidir` at ε = 0 equal
//! to `vpl`'s exact sum of the same emitter VPLs, point and spot lights as light-tree members
//! under `direct=vpl` (against light sampling to noise, at ε = 0 the exact sum, spots never
//! clustered, 200 point lights clustered within the cut's usual error), the defaults against pbrt-v3's `d1.pfm` (Cornell
//! box, Sibenik; skipped without the pack), and an environment-map-only scene (direct light
//! sampled, no warnings). Float tolerances: `gather_common`'s header.

mod gather_common;
mod vpl_common;

use bicluster::geometry::{Rgb, Vec2, Vec3};
use bicluster::integrators::bidir::Bidirectional;
use bicluster::cluster::cut::Visibility;
use bicluster::integrators::pbgi::LightCuts;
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
    let bd = Bidirectional(bidir_with(zero, 0.0, 0.1, 8));
    let (p, runs) = f.run(&s, &|_| {}, &[&ExactSum as &dyn Gather, &pb, &bd]);
    assert_eq!(p.vpls.len(), emitters, "{label}: only emitter VPLs");
    let tol = sum_tolerance(emitters);
    assert!(runs[0].gathered.iter().filter(|l| l.max_element() > 0.0).count() > p.points.len() / 2, "{label}: a lit frame");
    for (name, r) in [("pbgi", &runs[1]), ("bidir", &runs[2])] {
        let e = max_rel(&r.gathered, &runs[0].gathered);
        let ei = max_rel(&r.image.pixels, &runs[0].image.pixels);
        eprintln!("{label}: {name} at ε = 0 against vpl direct=vpl: {emitters} emitter VPLs, {} points, max rel. difference {e:.2e} (image {ei:.2e}; tolerance {tol:.2e})", p.points.len());
        assert!(e <= tol && ei <= tol, "{label}: {name} differs from the exact sum by {e} (image {ei}) > {tol}");
        assert!(r.gather_stats.rays.shadow <= runs[0].gather_stats.rays.shadow, "{label}: {name}: no VPL-point pair beyond the exact sum's (it also traces pairs of rounding-level G)");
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

// ---- point and spot lights in the light tree ---------------------------------------------------

/// A spot light in gather_common's room, aimed at the floor beside the box.
fn spot() -> Light {
    Light::Spot {
        pos: Vec3::new(-1.2, 1.8, 2.0),
        dir: Vec3::new(0.3, -1.0, 0.4).normalize(),
        intensity: Rgb::new(20.0, 16.0, 10.0),
        cos_total_width: 35f32.to_radians().cos(),
        cos_falloff_start: 20f32.to_radians().cos(),
    }
}

/// The room (48², its point light) with `lights` instead of its own.
fn room_with(lights: Vec<Light>) -> Frame {
    let mut f = room(1.0).resized(48, 48);
    f.scene.lights = lights;
    f.accel = Box::new(BruteAccel::new(&f.scene));
    f
}

/// 200 point lights on a 20 × 10 grid just under the room's ceiling, 4 W/sr in all.
fn grid_lights() -> Vec<Light> {
    (0..200)
        .map(|k| {
            let (i, j) = ((k % 20) as f32, (k / 20) as f32);
            Light::Point { pos: Vec3::new(-1.9 + 3.8 * (i + 0.5) / 20.0, 1.8, -0.8 + 4.6 * (j + 0.5) / 10.0), intensity: Rgb::new(0.024, 0.02, 0.016) }
        })
        .collect()
}

fn bidir_cut(cut: bicluster::cluster::cut::CutSettings, epsetilde: f32) -> Bidirectional {
    Bidirectional(bidir_with(cut, epsetilde, 0.1, 8))
}

/// `a` and `b` rendered from the same camera samples, `b` by light sampling: per pixel a − b
/// is the sampled estimate's zero-mean noise (plus `a`'s own error), independent between
/// pixels (streams keyed by camera sample). Its image mean must be within 4 standard errors
/// of 0 (estimated from the pixels) and `rel` of the term, and the standard error small
/// (below 0.3% of the term), so that this tests the level to about 1.2%. Returns the
/// largest relative mean difference.
fn equal_to_noise(label: &str, a: &bicluster::film::Image, b: &bicluster::film::Image, rel: f64) -> f64 {
    let npx = a.pixels.len() as f64;
    let mut worst = 0.0f64;
    for c in 0..3 {
        let d: Vec<f64> = a.pixels.iter().zip(&b.pixels).map(|(x, y)| x[c] as f64 - y[c] as f64).collect();
        let md = d.iter().sum::<f64>() / npx;
        let sd = (d.iter().map(|x| (x - md).powi(2)).sum::<f64>() / (npx - 1.0)).sqrt();
        let se = sd / npx.sqrt();
        let m = b.pixels.iter().map(|x| x[c] as f64).sum::<f64>() / npx;
        eprintln!("{label}: channel {c}: − sampled {md:+.3e} ({:+.3}% of {m:.4}), standard error {:.3}%", md / m * 100.0, se / m * 100.0);
        assert!(m > 0.001, "{label}: a lit frame");
        assert!(se <= 0.003 * m, "{label}: channel {c}: too noisy to compare");
        assert!(md.abs() <= 4.0 * se || md.abs() <= rel * m, "{label}: channel {c}: differs from light sampling by {:.1} standard errors ({:+.2}%)", md / se, md / m * 100.0);
        worst = worst.max((md / m).abs());
    }
    worst
}

/// Direct light only (no VPL of any kind) from `lights`: the exact sum (`vpl`), `pbgi` and
/// `bidir` at the defaults and at ε = 0, all with `direct=vpl` (the lights in the tree and
/// the exact sum, nothing left to `finish`), against `direct=sampled` with `samples` light
/// samples from the same camera samples. Returns the runs (exact, pbgi, bidir, pbgi ε = 0,
/// bidir ε = 0) and the sampled run.
fn lights_only(label: &str, f: &Frame, n_lights: usize, samples: u32) -> (Vec<gather_common::Run>, gather_common::Run) {
    let mut sv = settings(0, Direct::Vpl);
    sv.direct_vpls = Some(0);
    let zero = cut(0.0, 0.0, Visibility::Stochastic);
    let (pb, bd, pb0, bd0) = (LightCuts(defaults()), bidir_cut(defaults(), 1e-4), LightCuts(zero), bidir_cut(zero, 0.0));
    let (p, runs) = f.run(&sv, &|_| {}, &[&ExactSum as &dyn Gather, &pb, &bd, &pb0, &bd0]);
    assert_eq!(p.vpls.len(), 0, "{label}: no VPL");
    let mut ss = settings(0, Direct::Sampled);
    ss.direct_samples = samples;
    let (_, mut rs) = f.run(&ss, &|_| {}, &[&ExactSum]);
    let tol = sum_tolerance(n_lights);
    for (k, r) in runs.iter().enumerate() {
        assert_eq!(r.stats.counter(&pipeline::DELTA_LIGHTS), n_lights as f64, "{label}: the lights in the gather");
        assert_eq!(r.finish_rays, 0, "{label}: nothing left to sample in finish");
        assert!(all_finite(&r.image));
        if k >= 3 {
            let e = max_rel(&r.gathered, &runs[0].gathered);
            eprintln!("{label}: {} at ε = 0 against vpl direct=vpl: max rel. difference {e:.2e} (tolerance {tol:.2e})", ["", "", "", "pbgi", "bidir"][k]);
            assert!(e <= tol, "{label}: ε = 0 differs from the exact sum by {e}");
            assert!(r.gather_stats.rays.shadow <= runs[0].gather_stats.rays.shadow, "{label}: no light-point pair beyond the exact sum's");
        }
    }
    // The exact sum casts one shadow ray per light and point that the light reaches.
    let points = runs[0].stats.counter(&pipeline::SHADING_POINTS);
    assert!(runs[0].gather_stats.rays.shadow as f64 <= n_lights as f64 * points);
    (runs, rs.remove(0))
}

#[test]
fn a_point_light_in_the_tree_equals_sampled_to_noise() {
    let f = room(1.0).resized(48, 48);
    // One light: direct=sampled always picks it, so it is noise-free, and so is the exact sum.
    let (runs, sampled) = lights_only("point light", &f, 1, 16);
    for (k, name) in [(0, "vpl"), (1, "pbgi"), (2, "bidir")] {
        equal_to_noise(&format!("point light, {name} direct=vpl"), &runs[k].image, &sampled.image, 0.0);
    }
    // One light is a leaf of one row: pbgi's defaults evaluate it exactly too (bidir pairs
    // it with shading clusters: to noise above).
    assert!(max_rel(&runs[1].gathered, &runs[0].gathered) <= sum_tolerance(1));
}

#[test]
fn a_spot_light_in_the_tree_equals_sampled_to_noise() {
    let f = room_with(vec![spot()]);
    let (runs, sampled) = lights_only("spot light", &f, 1, 16);
    for (k, name) in [(0, "vpl"), (1, "pbgi"), (2, "bidir")] {
        equal_to_noise(&format!("spot light, {name} direct=vpl"), &runs[k].image, &sampled.image, 0.0);
    }
    // A spot is never a cluster, not even a one-row leaf in bidir's pairs: exact in both.
    for k in [1, 2] {
        assert!(max_rel(&runs[k].gathered, &runs[0].gathered) <= sum_tolerance(1));
    }
}

/// A spot light is never part of an accepted cluster (no order-2 SH holds its falloff): with
/// only spot lights in the tree, thresholds that would accept any node still give the exact
/// sum, to float tolerance.
#[test]
fn spot_lights_are_never_clustered() {
    let spots: Vec<Light> = (0..12)
        .map(|k| {
            let x = -1.5 + 0.25 * k as f32;
            Light::Spot { pos: Vec3::new(x, 1.8, 1.0 + 0.1 * k as f32), dir: Vec3::new(0.2, -1.0, 0.3 - 0.05 * k as f32).normalize(), intensity: Rgb::new(2.0, 1.6, 1.0), cos_total_width: 30f32.to_radians().cos(), cos_falloff_start: 10f32.to_radians().cos() }
        })
        .collect();
    let f = room_with(spots).resized(24, 24);
    let mut sv = settings(0, Direct::Vpl);
    sv.direct_vpls = Some(0);
    let coarse = cut(1e30, 1e30, Visibility::Stochastic);
    let (pb, bd) = (LightCuts(coarse), bidir_cut(coarse, 1e30));
    let (_, runs) = f.run(&sv, &|_| {}, &[&ExactSum as &dyn Gather, &pb, &bd]);
    let tol = sum_tolerance(12);
    for (k, name) in [(1, "pbgi"), (2, "bidir")] {
        let e = max_rel(&runs[k].gathered, &runs[0].gathered);
        eprintln!("12 spot lights, {name} at the coarsest thresholds against the exact sum: max rel. difference {e:.2e} (tolerance {tol:.2e})");
        assert!(e <= tol, "{name}: a spot light was clustered ({e})");
    }
}

#[test]
fn many_point_lights_are_clustered_and_match_the_exact_sum() {
    let f = room_with(grid_lights());
    // 4096 samples (one light of 200 each): a standard error of about 0.2% of the image mean.
    let (runs, sampled) = lights_only("200 point lights", &f, 200, 4096);
    equal_to_noise("200 point lights, vpl direct=vpl", &runs[0].image, &sampled.image, 0.0);
    let lum = |r: &gather_common::Run| r.gathered.iter().map(|&l| bicluster::lights::luminance(l) as f64).collect::<Vec<f64>>();
    let exact = lum(&runs[0]);
    for (k, name, clusters) in [(1, "pbgi", &bicluster::integrators::pbgi::CLUSTER_EVALS), (2, "bidir", &bicluster::integrators::bidir::PAIRS)] {
        let e = pipeline::relative_errors(&lum(&runs[k]), &exact, "direct");
        let (rays, exact_rays) = (runs[k].gather_stats.rays.shadow, runs[0].gather_stats.rays.shadow);
        // bidir counts clusters met in pairs and in its points' own cuts apart (a direct node goes to
        // the points where probes disagree): both are clusters.
        let clustered = runs[k].gather_stats.counter(clusters) + if k == 2 { runs[k].gather_stats.counter(&bicluster::integrators::bidir::POINT_CUT_CLUSTERS) } else { 0.0 };
        eprintln!("200 point lights, {name} defaults against the exact sum: {e:?}; shadow rays {rays} (exact sum {exact_rays}); clusters {clustered}");
        // The cut's usual error at the defaults (MEASUREMENTS.md: rel_rmse 0.02–0.03 for the
        // indirect term): rel_rmse ≤ 5%, the mean within 2%.
        assert!(e.rel_rmse <= 0.05 && e.mean_rel.abs() <= 0.02, "{name}: {e:?}");
        assert!(clustered > 0.0, "{name}: point lights clustered");
        assert!(rays * 2 < exact_rays, "{name}: clustering saves shadow rays ({rays} of {exact_rays})");
        equal_to_noise(&format!("200 point lights, {name} direct=vpl"), &runs[k].image, &sampled.image, 0.02);
    }
}

/// Point and spot lights in leaves shared with emitter and indirect VPLs: at ε = 0 `pbgi` and
/// `bidir` are the exact sum of all of them; and the same bytes at any thread count.
#[test]
fn point_and_spot_lights_with_vpls_at_eps_zero_and_across_threads() {
    let mut f = room_with([grid_lights(), vec![spot(), Light::Point { pos: Vec3::new(1.0, 1.5, 0.5), intensity: Rgb::splat(4.0) }]].concat()).resized(24, 24);
    let dark = add_material(&mut f.scene, Rgb::ZERO);
    add_square(&mut f.scene, Vec3::new(0.5, 1.99, 1.5), 0.4, -Vec3::Y, dark, Some((Rgb::new(6.0, 5.0, 4.0), false)));
    f.accel = Box::new(BruteAccel::new(&f.scene));
    let mut sv = settings(1000, Direct::Vpl);
    sv.direct_vpls = Some(500);
    let zero = cut(0.0, 0.0, Visibility::Stochastic);
    let (p, runs) = f.run(&sv, &|_| {}, &[&ExactSum as &dyn Gather, &LightCuts(zero), &bidir_cut(zero, 0.0)]);
    let tol = sum_tolerance(p.vpls.len() + 202);
    for (k, name) in [(1, "pbgi"), (2, "bidir")] {
        let e = max_rel(&runs[k].gathered, &runs[0].gathered);
        eprintln!("{} VPLs + 202 point and spot lights, {name} at ε = 0: max rel. difference {e:.2e} (tolerance {tol:.2e})", p.vpls.len());
        assert!(e <= tol, "{name}: {e}");
        assert!(runs[k].gather_stats.rays.shadow <= runs[0].gather_stats.rays.shadow);
    }
    use bicluster::integrators::bidir::BidirIntegrator;
    use bicluster::integrators::pbgi::PbgiIntegrator;
    let pb = PbgiIntegrator { settings: sv.clone(), cut: defaults() };
    let bd = BidirIntegrator { settings: sv.clone(), bidir: bidir_with(defaults(), 1e-4, 0.1, 8) };
    for (name, it) in [("pbgi", &pb as &dyn bicluster::integrators::Integrator), ("bidir", &bd)] {
        let (a, _) = f.render(it, 1);
        let (b, _) = f.render(it, 3);
        assert!(same_bits(&a, &b), "{name}: 1 and 3 threads differ");
    }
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
        let args = RenderArgs { scene: path.clone(), integrator: Some(integrator.into()), set: vec!["nvpls=0".into()], spp: Some(spp), seed: Some(seed), quiet: true, nthreads: 2, ..Default::default() };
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
    // Measured at 128 spp: −0.48%, −0.45%, −0.44% (R, G, B; se 0.14–0.25%), since the
    // visibility descent weighs the receiver's cosine (before, at 32 spp: −0.79%, −1.38%,
    // −0.60%: shadow rays drawn to VPLs below the receiver's horizon, blocked by its own
    // surface). 128 spp keeps the se under a third of the 1% bound. Against the exact sum of
    // the same emitter VPLs the light cut itself reads about −0.5% at εL = 0.01.
    check_d1("sibenik", "bidir", 128, 0.01);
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

/// Issue 35's first cause, against the exact sum: a small far light's shadow edge (the bundled
/// `shadow-edge.pbrt`, a post on a floor) crosses shading clusters, with the light's emitter
/// VPLs in the light tree. `bidir` at its defaults (`directpairs=probes`) must be within 1.25×
/// `pbgi`'s per-point error (rel_rmse and the 99th percentile; the paper's one shadow ray a
/// pair, `shared`, is measured beside it and must be the worse by 1.5×, so that this test
/// would see the blocks come back).
#[test]
fn a_shadow_edge_under_a_far_emitter_is_not_drawn_in_blocks() {
    let f = shadow_edge_frame(false);
    // The direct light alone (no indirect VPLs): its error is the clustering's, not noise.
    let mut s = settings(0, Direct::Vpl);
    s.direct_vpls = Some(4096);
    let with = |direct| {
        let mut b = bidir_with(defaults(), 1e-4, 0.1, 8);
        b.cut.shading.direct = direct;
        Bidirectional(b)
    };
    use bicluster::cluster::cut::DirectPairs;
    let (probes, shared) = (with(DirectPairs::Probes(16)), with(DirectPairs::Shared));
    let (_, runs) = f.run(&s, &|_| {}, &[&ExactSum as &dyn Gather, &LightCuts(defaults()), &probes, &shared]);
    let lum = |r: &gather_common::Run| r.gathered.iter().map(|&l| bicluster::lights::luminance(l) as f64).collect::<Vec<f64>>();
    let exact = lum(&runs[0]);
    // The 99th percentile of the per-point relative error: the blocks are a few per cent of
    // the points, wrong by about 100% each.
    let p99 = |r: &gather_common::Run| {
        let mut e: Vec<f64> = lum(r).iter().zip(&exact).filter(|(_, &x)| x > 0.0).map(|(a, x)| (a - x).abs() / x).collect();
        e.sort_by(f64::total_cmp);
        e[e.len() * 99 / 100]
    };
    let figures: Vec<(f64, f64)> = runs[1..].iter().map(|r| (pipeline::relative_errors(&lum(r), &exact, "direct").rel_rmse, p99(r))).collect();
    for (name, (rmse, p)) in ["pbgi", "bidir probes", "bidir shared"].iter().zip(&figures) {
        eprintln!("shadow edge, 64², {name} against the exact sum: rel_rmse {rmse:.4}, 99th percentile {p:.4}");
    }
    let [(pb, pb99), (pr, pr99), (sh, sh99)] = figures[..] else { unreachable!() };
    assert!(pr <= 1.25 * pb && pr99 <= 1.25 * pb99.max(0.01), "bidir probes {pr} / {pr99} against pbgi {pb} / {pb99}");
    assert!(sh >= 1.5 * pr, "the test must see the blocks of one ray a pair: shared {sh} / {sh99} against probes {pr}");
}

/// The bundled `shadow-edge.pbrt` at 64², its light made two-sided where `two_sided`.
fn shadow_edge_frame(two_sided: bool) -> Frame {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("pbrt-scenes/shadow-edge.pbrt");
    let mut text = std::fs::read_to_string(&path).unwrap();
    if two_sided {
        text = text.replace("\"rgb L\" [ 2500 2500 2500 ]", "\"rgb L\" [ 2500 2500 2500 ] \"bool twosided\" [ \"true\" ]");
        assert!(text.contains("twosided"));
    }
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("shadow-edge.pbrt");
    std::fs::write(&file, text).unwrap();
    let scene = bicluster::scene::load_scene(&file, &Default::default()).expect("shadow-edge.pbrt loads");
    let accel = Box::new(bicluster::accel::cwbvh::CwBvhAccel::build(&scene));
    let mut desc = scene.film.clone();
    (desc.xres, desc.yres) = (64, 64);
    let camera = bicluster::camera::Camera::new(&scene.camera, &desc).unwrap();
    Frame { scene, accel, desc, camera }
}

/// A flat two-sided emitter's VPLs face two opposite ways, so its clusters' normal cones are
/// two-sided: no exact lobe, and the order-2 SH of |cos| overshoots toward the normal (by up
/// to 12.5%). Each side is a lobe of its own (`LightTree`'s two-sided nodes): `pbgi` and
/// `bidir` at the defaults are then within 1% of the exact sum in the mean (they were +5.6%).
#[test]
fn a_two_sided_emitter_is_not_biased_at_the_defaults() {
    let f = shadow_edge_frame(true);
    let mut s = settings(0, Direct::Vpl);
    s.direct_vpls = Some(4096);
    let (_, runs) = f.run(&s, &|_| {}, &[&ExactSum as &dyn Gather, &LightCuts(defaults()), &bidir_cut(defaults(), 1e-4)]);
    let lum = |r: &gather_common::Run| r.gathered.iter().map(|&l| bicluster::lights::luminance(l) as f64).collect::<Vec<f64>>();
    let exact = lum(&runs[0]);
    for (k, name) in [(1, "pbgi"), (2, "bidir")] {
        let e = pipeline::relative_errors(&lum(&runs[k]), &exact, "direct");
        let sum = |v: &[f64]| v.iter().sum::<f64>();
        let mean = sum(&lum(&runs[k])) / sum(&exact) - 1.0;
        eprintln!("two-sided emitter, {name} defaults against the exact sum: {e:?}; image mean {mean:+.4}");
        assert!(mean.abs() <= 0.01 && e.mean_rel.abs() <= 0.01, "{name}: mean {mean:+.4}, {e:?}");
    }
}
