//! The error-bounded cut (`error=E`, issue 37): the bound holds, E = 0 is the exact sum, a huge
//! E is the root alone, `bidir` with ε̃E = 0 is `pbgi`, thread counts change nothing, and the
//! result at E = 0.02 is near the exact sum. A hand-built room and a Cornell box crop (skipped
//! without the scene pack). Tolerances: `gather_common`'s header, and each test's own.

mod gather_common;
mod vpl_common;

use bicluster::cluster::cone::Cone;
use bicluster::cluster::cut::{self, CutSettings, ErrorBound, Receiver};
use bicluster::cluster::light_tree::{LightTree, LightTreeParams};
use bicluster::cluster::octree::Sphere;
use bicluster::geometry::{Bounds3, Rgb, Vec3};
use bicluster::integrators::bidir::{self, Bidirectional};
use bicluster::integrators::pbgi::{self, LightCuts};
use bicluster::integrators::pipeline::Direct;
use bicluster::integrators::vpl::ExactSum;
use bicluster::vpl::vsl::{self, VplEval};
use gather_common::*;
use vpl_common::{unit, within, TestRng};

fn bounded(error: f32) -> CutSettings {
    CutSettings { error: Some(ErrorBound { error, maxcut: 1000 }), ..defaults() }
}

// ---- the bound --------------------------------------------------------------------------------

/// For random receivers (points, and clusters of random radius and normal cone) in and around
/// a cloud of VPLs with random normals, powers and VSL radii, every light node's bound is at
/// least the exact unoccluded irradiance its VPLs give each of 12 points drawn in the
/// receiver's sphere with normals in its cone (the sphere's surface and the cone's rim
/// included), under each VPL evaluation, per colour; the slack 1e-4 relative covers the f32
/// sums. A bound is never NaN.
#[test]
fn the_bound_holds_for_every_node_and_receiver() {
    let mut r = TestRng::new(37);
    // Three clumps: on a plane, on a sphere, and scattered, so nodes of every shape occur.
    let vpls: bicluster::vpl::VplSet = (0..3000)
        .map(|i| {
            let (position, normal) = match i % 3 {
                0 => (Vec3::new(r.f() * 2.0 - 1.0, -1.0, r.f() * 2.0 - 1.0), Vec3::Y),
                1 => {
                    let u = unit(&mut r);
                    (Vec3::new(0.5, 0.3, 0.2) + u * 0.4, -u)
                }
                _ => (Vec3::new(r.f(), r.f(), r.f()) * 3.0 - Vec3::splat(1.5), unit(&mut r)),
            };
            let power = Rgb::new(r.f(), r.f(), r.f()) * 0.01;
            bicluster::vpl::Vpl { position, normal, power, area: 0.01, radius: 0.005 + 0.05 * r.f() }
        })
        .collect();
    let tree = LightTree::build(&vpls, Default::default(), LightTreeParams::default());
    let nodes = tree.octree.num_nodes() as u32;
    let evals = [VplEval::Vsl, VplEval::Point, VplEval::Clamped { glimit: 20.0 }];
    let mut checked = 0u64;
    for trial in 0..60 {
        let center = Vec3::new(r.f(), r.f(), r.f()) * 4.0 - Vec3::splat(2.0);
        let axis = unit(&mut r);
        let (radius, theta) = if trial % 3 == 0 { (0.0, 0.0) } else { (0.5 * r.f() * r.f(), 1.2 * r.f()) };
        let mut pts = Vec::new();
        for k in 0..12 {
            let off = if radius > 0.0 { unit(&mut r) * radius * if k % 2 == 0 { 1.0 } else { r.f() } } else { Vec3::ZERO };
            let n = if theta > 0.0 { within(axis, theta * if k % 3 == 0 { 1.0 } else { r.f() }, &mut r) } else { axis };
            pts.push((center + off, n));
        }
        let rec = if radius > 0.0 {
            let b = Bounds3::from_points(pts.iter().map(|(p, _)| p));
            Receiver::cluster(Sphere { center, radius }, Cone::new(axis, theta), b, 1)
        } else {
            Receiver::point(&bicluster::geometry::SurfacePoint { p: center, n: axis, ng: axis }, 1)
        };
        for eval in evals {
            for n in 0..nodes {
                let b = cut::bound(&tree, n, &rec, eval);
                assert!(!b.is_nan(), "node {n}: NaN bound");
                for &(x, nx) in &pts {
                    let mut e = Rgb::ZERO;
                    for s in tree.rows(n) {
                        let v = &tree.vpls;
                        e += vsl::irradiance(v.power[s], vsl::geometry(eval, x, nx, v.position[s], v.normal[s], v.radius[s]));
                    }
                    for c in 0..3 {
                        assert!(e[c] as f64 <= b[c] as f64 * (1.0 + 1e-4) + 1e-30, "{eval:?} node {n} (r {}, {} rows), receiver r {radius} θ {theta}: exact {} > bound {}", tree.sphere(n).radius, tree.rows(n).len(), e[c], b[c]);
                    }
                    checked += 1;
                }
            }
        }
    }
    assert!(checked > 1_000_000, "{checked} checks");
}

// ---- E = 0 and E huge ---------------------------------------------------------------------------

/// E = 0: no bound is below 0 × the total (strict), the cap is off, so every leaf is evaluated
/// exactly, by both integrators: the exact sum within the f32 reordering of the terms.
#[test]
fn error_zero_is_the_exact_sum() {
    for (label, f) in &room_and_cornell(40) {
        let s = settings(3000, Direct::Sampled);
        let (pb, bd) = (LightCuts(bounded(0.0)), Bidirectional(bidir_with(bounded(0.0), f32::INFINITY, std::f32::consts::PI, 8)));
        let (p, runs) = f.run(&s, &|_| {}, &[&ExactSum, &pb, &bd]);
        let tol = sum_tolerance(p.vpls.len());
        for (name, r) in [("pbgi", &runs[1]), ("bidir", &runs[2])] {
            let e = max_rel(&r.gathered, &runs[0].gathered);
            eprintln!("{label} {name} error=0: max rel. difference to vpl {e:.2e} (tolerance {tol:.2e})");
            assert!(e <= tol, "{label} {name}: {e} > {tol}");
        }
        assert_eq!(runs[1].gather_stats.counter(&pbgi::CLUSTER_EVALS), 0.0);
        assert_eq!(runs[2].gather_stats.counter(&bidir::PAIRS), 0.0);
    }
}

/// E = 1e30: the root's bound (finite under VSLs, whose G is capped by 1/ρ²) is below any
/// positive total, so the cut is the root alone at every point whose root estimate is not 0;
/// where the root's one shadow ray is blocked the total is 0, which no bound is below, and
/// the root's children are tried (no point reaches a leaf).
#[test]
fn a_huge_error_uses_the_root() {
    let f = room(1.0).resized(24, 24);
    let s = settings(2000, Direct::Sampled);
    let pb = LightCuts(bounded(1e30));
    let (p, runs) = f.run(&s, &|_| {}, &[&pb]);
    let st = &runs[0].gather_stats;
    let cut = st.counters.get(&pbgi::CUT_SIZE).expect("cut size");
    eprintln!("error=1e30: {} points, cut size {cut:?}", p.points.len());
    assert_eq!(st.counter(&pbgi::LEAF_EVALS), 0.0, "no leaf is opened");
    let clusters = st.counter(&pbgi::CLUSTER_EVALS) / p.points.len() as f64;
    assert!(clusters < 2.0, "the root alone at most points: {clusters} clusters a point");
}

// ---- bidir and pbgi ---------------------------------------------------------------------------

/// Under `error` with ε̃E = 0 given, no shading cluster can terminate a pair, so it hands its
/// light nodes to its points untouched, each point cuts from the root as `pbgi` does, with
/// `pbgi`'s keys: the same values bit for bit.
#[test]
fn bidir_with_epsetilde_zero_is_pbgi_under_error() {
    let f = room(1.0).resized(48, 48);
    let s = settings(5000, Direct::Sampled);
    for e in [0.02, 0.2] {
        let (pb, bd) = (LightCuts(bounded(e)), Bidirectional(bidir_with(bounded(e), 0.0, 0.1, 1)));
        let (_, runs) = f.run(&s, &|_| {}, &[&pb, &bd]);
        assert!(runs[0].gather_stats.counter(&pbgi::CLUSTER_EVALS) > 0.0, "clusters are in use");
        assert_eq!(max_rel(&runs[1].gathered, &runs[0].gathered), 0.0, "error={e}");
        assert_eq!(runs[1].gather_stats.rays.shadow, runs[0].gather_stats.rays.shadow);
    }
}

/// 1, 2 and 3 threads give the same image bit for bit under `error`, for both integrators
/// (the queue's order breaks ties by node; a shading cluster's accepted pairs are summed in
/// node order).
#[test]
fn thread_count_does_not_change_the_image_under_error() {
    let f = room(1.0).resized(64, 64);
    let s = settings(5000, Direct::Sampled);
    let its: Vec<Box<dyn bicluster::integrators::Integrator>> = vec![
        Box::new(bicluster::integrators::pbgi::PbgiIntegrator { settings: s.clone(), cut: bounded(0.02) }),
        Box::new(bicluster::integrators::bidir::BidirIntegrator { settings: s.clone(), bidir: bidir_with(bounded(0.02), f32::INFINITY, std::f32::consts::PI, 8) }),
    ];
    for it in &its {
        let (a, sa) = f.render(it.as_ref(), 1);
        for n in [2, 3] {
            let (b, sb) = f.render(it.as_ref(), n);
            assert!(same_bits(&a, &b), "{n} threads differ from 1");
            assert_eq!(sa.rays, sb.rays);
        }
    }
}

/// At E = 0.02 both integrators stay near the exact sum: over the points whose exact value is
/// above 3% of the mean (the relative error of near-black points says nothing), the RMS
/// relative error is below 5% and the mean below 1% (measured: MEASUREMENTS.md, "Error-bounded
/// cut"; the bound is per cluster, so the sum of a point's cluster errors may exceed E), and
/// bidir (at the default ε̃E and α) terminates pairs at shading clusters.
#[test]
fn error_two_percent_is_near_the_exact_sum() {
    for (label, f) in &room_and_cornell(48) {
        let runs = exact_pbgi_bidir(f, &settings(20000, Direct::Sampled));
        for (name, r) in [("pbgi", &runs[1]), ("bidir", &runs[2])] {
            let (rms, m, n) = lit_errors(&r.gathered, &runs[0].gathered);
            eprintln!("{label} {name} error=0.02: rel_rmse {rms:.4} mean_rel {m:+.4} over {n} points; pairs {}", r.gather_stats.counter(&bidir::PAIRS));
            assert!(rms < 0.05 && m.abs() < 0.01, "{label} {name}: rel_rmse {rms}, mean_rel {m}");
        }
        assert!(runs[2].gather_stats.counter(&bidir::PAIRS) > 0.0, "{label}: bidir shares pairs");
    }
}

/// The exact sum, `pbgi` and `bidir` (default ε̃E and α) at `error=0.02` on frame `f`.
fn exact_pbgi_bidir(f: &Frame, s: &bicluster::integrators::pipeline::VplSettings) -> Vec<Run> {
    let (pb, bd) = (LightCuts(bounded(0.02)), Bidirectional(bidir_with(bounded(0.02), 1e-4, 0.1, 8)));
    f.run(s, &|_| {}, &[&ExactSum, &pb, &bd]).1
}

/// RMS and mean relative error of `a` against `exact` over the points whose exact value is
/// above 3% of the mean (the relative error of near-black points says nothing), and how many.
fn lit_errors(a: &[Rgb], exact: &[Rgb]) -> (f64, f64, f64) {
    let mean = exact.iter().map(|c| c.element_sum() as f64 / 3.0).sum::<f64>() / exact.len() as f64;
    let (mut s2, mut s1, mut n) = (0.0f64, 0.0f64, 0.0f64);
    for (a, b) in a.iter().zip(exact) {
        let (a, b) = (a.element_sum() as f64, b.element_sum() as f64);
        if b > 0.03 * mean {
            let e = (a - b) / b;
            (s2, s1, n) = (s2 + e * e, s1 + e, n + 1.0);
        }
    }
    ((s2 / n).sqrt(), s1 / n, n)
}

/// Emitter clusters whose narrow normal cones cross a receiver's horizon (a sphere light's
/// rim) are not accepted with their order-2 SH, which overshoots there with one sign: two
/// sphere lights over a floor (`pbrt-scenes/sphere-lights.pbrt`, Sibenik's lights), their
/// emitter VPLs in the light tree, `error=0.02`: the mean relative error over the points lit
/// above 3% of the mean is within 0.5% for both integrators (measured −0.1%; +2.4% when such
/// clusters were accepted; the VPLs' own noise is not in it: the exact sum is over the same VPLs).
#[test]
fn sphere_lights_are_not_biased_under_error() {
    let f = repo_frame("sphere-lights.pbrt", 32, 20);
    let runs = exact_pbgi_bidir(&f, &settings(4000, Direct::Vpl));
    for (name, r) in [("pbgi", &runs[1]), ("bidir", &runs[2])] {
        let (_, m, n) = lit_errors(&r.gathered, &runs[0].gathered);
        eprintln!("sphere lights {name} error=0.02: mean_rel {m:+.4} over {n} points");
        assert!(n > 100.0 && m.abs() < 0.005, "{name}: mean_rel {m} over {n} points");
    }
}
