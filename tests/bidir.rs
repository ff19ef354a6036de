//! The `bidir` integrator (issue 20) through the VPL pipeline: against `vpl` and `pbgi` on the
//! same VPLs and shading points where it must equal them, the normal-cone criterion α, thread
//! counts, the extremes (no VPL, one, coincident VPLs or shading points, tiny and huge scenes,
//! 1 × 1 and 1 × N images) and `errorpoints`. A hand-built room and Cornell box frames (skipped
//! without the scene pack). Tolerances: `gather_common`'s header.

mod gather_common;
mod vpl_common;

use bicluster::geometry::{Rgb, Vec3};
use bicluster::integrators::bidir::{self, BidirIntegrator, BidirSettings, Bidirectional};
use bicluster::cluster::cut::{CutSettings, Visibility};
use bicluster::integrators::pbgi::{self, LightCuts, PbgiIntegrator};
use bicluster::integrators::pipeline::{self, Direct, Gather, VplInputs};
use bicluster::integrators::vpl::{ExactSum, VplIntegrator};
use gather_common::*;

/// `bidir` with the Figure 7 shading thresholds over light thresholds `cut`.
fn figure7(cut: CutSettings) -> BidirSettings {
    bidir_with(cut, 1e-4, 0.1, 8)
}

fn with(cut: CutSettings, epsetilde: f32, alpha: f32, shading_leafsize: usize) -> BidirSettings {
    bidir_with(cut, epsetilde, alpha, shading_leafsize)
}

fn integrator(nvpls: usize, direct: Direct, b: BidirSettings) -> BidirIntegrator {
    BidirIntegrator { settings: settings(nvpls, direct), bidir: b }
}

// ---- every ε = 0: the exact sum ----------------------------------------------------------------

/// εL = ε̃L = 0 (with ε̃E = 0, or ε̃E huge and α = π): no pair can terminate at a light
/// cluster, so every VPL reaches every point as a leaf-leaf pair, evaluated as `vpl` does;
/// culling drops only pairs with G = 0, or an emitter cosine of rounding (a receiver on the
/// VPLs' own plane, `LightTree::grazes`), so the shadow rays are at most `vpl`'s.
fn check_exact(f: &Frame, nvpls: usize, label: &str) {
    let s = settings(nvpls, Direct::Sampled);
    let zero = cut(0.0, 0.0, Visibility::Stochastic);
    let pb = LightCuts(zero);
    let bs = [with(zero, 0.0, 0.1, 8), with(zero, 1e30, std::f32::consts::PI, 8), with(zero, 1e30, std::f32::consts::PI, 1)].map(Bidirectional);
    let mut all: Vec<&dyn Gather> = vec![&ExactSum, &pb];
    all.extend(bs.iter().map(|b| b as &dyn Gather));
    let (p, runs) = f.run(&s, &|_| {}, &all);
    let n = p.vpls.len();
    assert!(n > nvpls / 2 && p.points.len() > 100, "{label}: {n} VPLs, {} points", p.points.len());
    let tol = sum_tolerance(n);
    let exact = &runs[0];
    assert!(exact.gathered.iter().any(|l| l.max_element() > 0.0));
    for (r, b) in runs[2..].iter().zip(&bs) {
        let e = max_rel(&r.gathered, &exact.gathered);
        let ep = max_rel(&r.gathered, &runs[1].gathered);
        eprintln!("{label}: epsetilde {} alpha {} shadingleafsize {}: {n} VPLs, {} points: max rel. difference to vpl {e:.2e}, to pbgi at 0 {ep:.2e} (tolerance {tol:.2e})", b.0.cut.shading.epsetilde, b.0.cut.shading.alpha, b.0.shading_leafsize, p.points.len());
        assert!(e <= tol && ep <= tol, "{label} {:?}: differs from vpl by {e}, from pbgi by {ep} (> {tol})", b.0);
        assert!(max_rel(&r.image.pixels, &exact.image.pixels) <= tol, "{label}: the image too");
        assert_eq!(r.gather_stats.counter(&bidir::PAIRS), 0.0, "no shading cluster terminates a pair at εL = 0");
        assert_eq!(r.gather_stats.counter(&bidir::POINT_CUT_CLUSTERS), 0.0, "no light cluster at a point either");
        assert!(r.gather_stats.rays.shadow <= exact.gather_stats.rays.shadow, "{label}: no VPL-point pair beyond vpl's");
    }
}

#[test]
fn every_eps_zero_equals_vpl_on_the_room() {
    check_exact(&room(1.0).resized(48, 48), 2000, "room 48²");
}

#[test]
fn every_eps_zero_equals_vpl_on_the_cornell_box() {
    let Some(f) = cornell(0, 0) else { return };
    check_exact(&f.resized(48, 48), 3000, "cornell 48²");
}

// ---- ε̃E = 0 and one point a leaf: pbgi ----------------------------------------------------------

/// With ε̃E = 0 no pair terminates at a shading cluster (π r_E²/d² < 0 never holds), every
/// shading cluster is refined down to its single points, and each point runs `pbgi`'s cut
/// from the light root with `pbgi`'s keys: the same image, bit for bit, at any light
/// thresholds and visibility (the shading tree's culling removes only light nodes that give
/// every point of the cluster G = 0, which `pbgi`'s own culling removes too).
#[test]
fn epsetilde_zero_with_one_point_leaves_is_pbgi() {
    let mut frames = vec![("room", room(1.0).resized(48, 48))];
    if let Some(c) = cornell(0, 0) {
        frames.push(("cornell", c.resized(48, 48)));
    }
    for (label, f) in &frames {
        let s = settings(5000, Direct::Sampled);
        for c in [defaults(), cut(0.05, 0.5, Visibility::Stochastic), cut(0.01, 0.1, Visibility::Centre)] {
            let (pb, bd) = (LightCuts(c), Bidirectional(with(c, 0.0, 0.1, 1)));
            let (_, runs) = f.run(&s, &|_| {}, &[&pb, &bd]);
            let e = max_rel(&runs[1].gathered, &runs[0].gathered);
            eprintln!("{label} {c:?}: bidir (epsetilde 0, leaf 1) vs pbgi: max rel. difference {e:.2e}; pbgi clusters {}", runs[0].gather_stats.counter(&pbgi::CLUSTER_EVALS));
            assert!(runs[0].gather_stats.counter(&pbgi::CLUSTER_EVALS) > 0.0, "light clusters are in use");
            assert_eq!(e, 0.0, "{label} {c:?}: bidir with ε̃E = 0 and leaf size 1 is pbgi");
            assert_eq!(runs[1].gather_stats.rays.shadow, runs[0].gather_stats.rays.shadow);
            assert_eq!(runs[1].gather_stats.counter(&bidir::PAIRS), 0.0);
        }
    }
}

// ---- α: the normal-cone criterion ---------------------------------------------------------------

/// α = 0 still clusters a flat wall (θ is exactly 0 there), and refines every shading cluster
/// whose normals differ: with every point's normal tilted by its own small angle, no pair
/// terminates at a shading cluster and every point runs its own light cut.
#[test]
fn alpha_zero_clusters_flat_walls_only() {
    let f = room(1.0).resized(48, 48);
    let s = settings(5000, Direct::Sampled);
    let (b0, b1) = (Bidirectional(with(defaults(), 1e-2, 0.0, 8)), Bidirectional(with(defaults(), 1e-2, 0.1, 8)));
    let (_, flat) = f.run(&s, &|_| {}, &[&b0, &b1]);
    let pairs0 = flat[0].gather_stats.counter(&bidir::PAIRS);
    eprintln!("flat walls: terminated pairs at alpha 0: {pairs0}, at 0.1: {}", flat[1].gather_stats.counter(&bidir::PAIRS));
    assert!(pairs0 > 0.0, "α = 0 clusters coplanar points");
    // Every normal tilted by a different angle in (0.5, 1.5) mrad.
    let tilt = |i: &mut VplInputs| {
        for (k, n) in i.hits.points.normal.iter_mut().enumerate() {
            let a = 5e-4 + 1e-3 * ((k as f32 * 0.618_034).fract());
            let t = if n.x.abs() < 0.9 { Vec3::X } else { Vec3::Y };
            *n = (*n + t.cross(*n).normalize() * a).normalize();
        }
    };
    let pb = LightCuts(defaults());
    let (_, tilted) = f.run(&s, &tilt, &[&b0, &b1, &pb]);
    let (pairs0, pairs1) = (tilted[0].gather_stats.counter(&bidir::PAIRS), tilted[1].gather_stats.counter(&bidir::PAIRS));
    eprintln!("tilted normals: terminated pairs at alpha 0: {pairs0}, at 0.1: {pairs1}");
    assert_eq!(pairs0, 0.0, "α = 0: no cluster of differing normals terminates a pair");
    assert!(pairs1 > 0.0, "α = 0.1 clusters them");
    // Without shading clusters, bidir is each point's own light cut: pbgi's.
    assert_eq!(max_rel(&tilted[0].gathered, &tilted[2].gathered), 0.0);
}

// ---- accuracy at the defaults -------------------------------------------------------------------

/// The Figure 7 thresholds on the whole Cornell box at 64², 20 k VPLs: `errorpoints` (512
/// points) against the exact sum must meet issue 19's accuracy bar for `pbgi` (rel_rmse ≤ 5%,
/// |mean_rel| ≤ 1%), and `bidir` must not be less accurate than `pbgi` by more than 1.5× in
/// rel_rmse (the stochastic visibility of a cluster is one ray for many points).
#[test]
fn figure7_defaults_meet_the_accuracy_bar() {
    let Some(f) = cornell(0, 0) else { return };
    let f = f.resized(64, 64);
    let mut s = settings(20_000, Direct::None);
    s.error_points = 512;
    let (_, sb) = f.render(&BidirIntegrator { settings: s.clone(), bidir: figure7(defaults()) }, 2);
    let (_, sp) = f.render(&PbgiIntegrator { settings: s, cut: defaults() }, 2);
    let (eb, ep) = (sb.error_vs_exact.unwrap(), sp.error_vs_exact.unwrap());
    eprintln!("cornell 64², 20k VPLs: bidir {eb:?} (pairs {}), pbgi {ep:?}", sb.counter(&bidir::PAIRS));
    assert!(sb.counter(&bidir::PAIRS) > 0.0, "shading clusters are in use");
    assert!(eb.rel_rmse <= 0.05 && eb.mean_rel.abs() <= 0.01, "bidir: {eb:?}");
    assert!(ep.rel_rmse <= 0.05 && ep.mean_rel.abs() <= 0.01, "pbgi: {ep:?}");
    assert!(eb.rel_rmse <= 1.5 * ep.rel_rmse.max(0.01), "bidir {} vs pbgi {}", eb.rel_rmse, ep.rel_rmse);
}

#[test]
fn errorpoints_at_eps_zero() {
    let f = room(1.0).resized(32, 32);
    let mut s = settings(2000, Direct::Sampled);
    s.error_points = 64;
    let (_, st) = f.render(&BidirIntegrator { settings: s, bidir: with(cut(0.0, 0.0, Visibility::Stochastic), 0.0, 0.1, 8) }, 2);
    let e = st.error_vs_exact.expect("errorpoints measured");
    let tol = sum_tolerance(st.counter(&pipeline::VPLS) as usize);
    eprintln!("bidir errorpoints at ε = 0: {e:?}");
    assert_eq!((e.points, e.term), (64, "indirect"));
    assert!(e.rel_rmse <= tol && e.max_rel <= tol && e.mean_rel.abs() <= tol, "{e:?}");
    let o = e.outgoing.expect("the outgoing radiance's error");
    assert!(o.rel_rmse <= tol && o.max_rel <= tol && o.mean_rel.abs() <= tol, "{o:?}");
}

/// The outgoing radiance at a point is its emission, ρ/π × the gathered term and the sampled
/// direct light, the last the same in the estimate and the exact reference: point by point its
/// relative error is the gathered term's times gathered / (gathered + direct + emitted) ≤ 1, so
/// its rel_rmse and max_rel can only be lower, and strictly so where direct light falls.
#[test]
fn outgoing_error_weighs_the_gathered_term_as_the_pixel_does() {
    let f = room(1.0).resized(32, 32);
    let mut s = settings(2000, Direct::Sampled);
    s.error_points = 64;
    let (_, st) = f.render(&BidirIntegrator { settings: s, bidir: with(cut(0.01, 0.1, Visibility::Stochastic), 1e-4, 0.1, 8) }, 2);
    let e = st.error_vs_exact.expect("errorpoints measured");
    let o = e.outgoing.expect("the outgoing radiance's error");
    eprintln!("bidir defaults, gathered {e:?}, outgoing {o:?}");
    assert!(e.rel_rmse > 0.0, "the cut approximates: {e:?}");
    assert!(o.rel_rmse < e.rel_rmse && o.max_rel <= e.max_rel, "outgoing {o:?} against gathered {e:?}");
}

// ---- thread counts ---------------------------------------------------------------------------

/// Shading subtrees above 2048 points run as parallel tasks; random numbers are keyed by the
/// pair. 1, 2 and 3 threads give the same image bit for bit on 64² points (two levels of
/// parallel tasks), with shading clusters, light clusters and stochastic visibility in use.
#[test]
fn thread_count_does_not_change_the_image() {
    let mut frames = vec![("room", room(1.0).resized(64, 64))];
    if let Some(c) = cornell(0, 0) {
        frames.push(("cornell", c.resized(64, 64)));
    }
    for (label, f) in &frames {
        let it = integrator(5000, Direct::Sampled, with(defaults(), 1e-2, 0.2, 8));
        let (a, sa) = f.render(&it, 1);
        assert!(sa.counter(&bidir::PAIRS) > 0.0 && sa.counter(&bidir::POINT_CUT_CLUSTERS) > 0.0, "{label}: clusters of both kinds");
        for n in [2, 3] {
            let (b, sb) = f.render(&it, n);
            assert!(same_bits(&a, &b), "{label}: {n} threads differ from 1");
            assert_eq!(sa.rays, sb.rays);
            assert_eq!(sa.counters.get(&bidir::CUT_SIZE), sb.counters.get(&bidir::CUT_SIZE));
        }
    }
}

// ---- extremes --------------------------------------------------------------------------------

#[test]
fn no_vpl_one_vpl_and_tiny_images() {
    let f = room(1.0);
    let (img, _) = f.render(&integrator(0, Direct::None, figure7(defaults())), 2);
    assert!(img.pixels.iter().all(|p| *p == Rgb::ZERO), "no VPL, no light");
    // One VPL: both roots lead to leaf-leaf pairs, evaluated as `vpl` does: bit for bit.
    let (a, st) = f.render(&integrator(1, Direct::Sampled, figure7(defaults())), 2);
    let (b, _) = f.render(&VplIntegrator { settings: settings(1, Direct::Sampled) }, 2);
    assert_eq!(st.counter(&pipeline::VPLS), 1.0);
    assert!(same_bits(&a, &b), "one VPL: bidir and vpl agree bit for bit");
    // 1 × 1 (one shading point), 1 × 40 and 40 × 1: finite, and at ε = 0 the exact sum.
    for (w, h) in [(1, 1), (1, 40), (40, 1)] {
        let g = room(1.0).resized(w, h);
        let s = settings(2000, Direct::Sampled);
        let (b0, b1) = (Bidirectional(figure7(defaults())), Bidirectional(with(cut(0.0, 0.0, Visibility::Stochastic), 0.0, 0.1, 8)));
        let (p, runs) = g.run(&s, &|_| {}, &[&ExactSum, &b0, &b1]);
        assert!(all_finite(&runs[1].image) && all_finite(&runs[2].image), "{w}×{h}");
        assert!(runs[0].gathered.iter().any(|l| l.max_element() > 0.0), "{w}×{h}: lit");
        let e = max_rel(&runs[2].gathered, &runs[0].gathered);
        assert!(e <= sum_tolerance(p.vpls.len()), "{w}×{h}: ε = 0 vs vpl: {e}");
    }
}

/// All VPLs at one point, all shading points at one point (each keeps its albedo), a shading
/// point on a VPL: finite everywhere; where the shading points coincide a cluster has radius
/// 0 and one normal, so pairs terminate at once, and with visibility off and point VPLs its
/// value equals the exact unoccluded sum there (hybrid: the exact cosine of every delta).
#[test]
fn coincident_points_and_vpls() {
    let f = room(1.0).resized(32, 32);
    let mut s = settings(2000, Direct::Sampled);
    s.eval = bicluster::vpl::vsl::VplEval::Point;
    let b = [figure7(defaults()), figure7(cut(1e30, 1e30, Visibility::Stochastic)), figure7(cut(0.01, 0.1, Visibility::None))].map(Bidirectional);
    let all: Vec<&dyn Gather> = b.iter().map(|g| g as &dyn Gather).collect();
    let onto_one_vpl = |i: &mut VplInputs| {
        let (p, n) = (i.vpls.position[0], i.vpls.normal[0]);
        i.vpls.to_mut().position.iter_mut().for_each(|x| *x = p);
        i.vpls.to_mut().normal.iter_mut().for_each(|x| *x = n);
    };
    let (_, runs) = f.run(&s, &onto_one_vpl, &all);
    assert!(runs.iter().all(|r| r.gathered.iter().all(|l| l.is_finite()) && all_finite(&r.image)), "coincident VPLs");
    let onto_one_point = |i: &mut VplInputs| {
        let pts = &mut i.hits.points;
        let k = pts.len() / 2;
        let (x, n, ng) = (pts.position[k], pts.normal[k], pts.ng[k]);
        pts.position.iter_mut().for_each(|p| *p = x);
        pts.normal.iter_mut().for_each(|p| *p = n);
        pts.ng.iter_mut().for_each(|p| *p = ng);
    };
    let (p, runs) = f.run(&s, &onto_one_point, &all);
    assert!(runs.iter().all(|r| r.gathered.iter().all(|l| l.is_finite()) && all_finite(&r.image)), "coincident shading points");
    assert!(runs[0].gather_stats.counter(&bidir::PAIRS) > 0.0, "coincident points cluster");
    let e = max_rel_floor(&runs[2].gathered, &unoccluded_sum(&p, s.eval), 1e-3);
    eprintln!("2000 VPLs onto {} coincident shading points, visibility none vs the unoccluded exact sum: {e:.2e}", p.points.len());
    // Light clusters are approximate (εL = 0.01): the cut's own error, not the shading tree's.
    assert!(e <= 0.05, "{e}");
    let on_vpl = |i: &mut VplInputs| {
        let k = i.hits.points.len() / 2;
        i.vpls.to_mut().position[0] = i.hits.points.position[k];
        i.vpls.to_mut().normal[0] = i.hits.points.normal[k];
        i.vpls.to_mut().position[1] = i.hits.points.position[k + 1];
        i.vpls.to_mut().normal[1] = -i.hits.points.normal[k + 1];
    };
    let (_, runs) = f.run(&s, &on_vpl, &all);
    assert!(runs.iter().all(|r| r.gathered.iter().all(|l| l.is_finite()) && all_finite(&r.image)), "a shading point on a VPL");
}

/// The room at 1e-4 and 1e6 times its size (intensity × scale²): at ε = 0 the image is the
/// unit room's to rounding (bound as in pbgi.rs: 1e-4); at the defaults the trees' cells may
/// split differently (positions differ by rounding), so only the mean is held, to 1%.
#[test]
fn tiny_and_huge_scenes() {
    let it = integrator(2000, Direct::Sampled, figure7(defaults()));
    let exact = integrator(2000, Direct::Sampled, with(cut(0.0, 0.0, Visibility::Stochastic), 0.0, 0.1, 8));
    let (base, _) = room(1.0).resized(32, 32).render(&it, 2);
    let (base_exact, _) = room(1.0).resized(32, 32).render(&exact, 2);
    let mb = mean(&base);
    for scale in [1e-4f32, 1e6] {
        let (img_exact, _) = room(scale).resized(32, 32).render(&exact, 2);
        let ee = max_rel(&img_exact.pixels, &base_exact.pixels);
        assert!(all_finite(&img_exact) && ee <= 1e-4, "scale {scale}: ε = 0 image differs by {ee}");
        let (img, _) = room(scale).resized(32, 32).render(&it, 2);
        assert!(all_finite(&img), "scale {scale}");
        let rel = ((mean(&img) - mb).abs() / mb).max_element();
        eprintln!("scale {scale:e}: ε = 0 worst pixel {ee:.2e}; defaults: mean moved by {rel:.2e}");
        assert!(rel <= 0.01, "scale {scale}: the mean moved by {rel}");
    }
}

// ---- the refinement choice where the spheres overlap ------------------------------------------

/// Where a light node's sphere overlaps a shading cluster's, Ω is undefined and Ω̃_L stands in
/// for it in h_L (Eq. 7–8). With Ω = ∞ there (before), the light side was refined down to its
/// leaves against shading clusters far larger than it, and every point below was handed those
/// leaves: on the San Miguel foliage (central crop of 128², 100 k VPLs) bidir's equivalent cut
/// was 1.12× pbgi's a point on average and 1.42× at the largest (2,177 against 1,538).
/// A point's cut from the handed-down nodes should not be finer than its own cut from the
/// root, so bidir's equivalent cut should not exceed pbgi's there (the foliage's normal cones are wider
/// than α, so few pairs terminate at shading clusters); measured after: 1.00× on both.
/// Bounds: 5% on the mean, 10% on the largest.
#[test]
fn overlapping_light_nodes_are_not_refined_past_what_the_points_need() {
    let Some(f) = pack_frame("sanmiguel/sanmiguel-staged.pbrt", 128, 128, [0.375, 0.625, 0.375, 0.625]) else { return };
    let (b, p) = (Bidirectional(figure7(defaults())), LightCuts(defaults()));
    let (prep, runs) = f.run(&settings(100_000, Direct::Sampled), &|_| {}, &[&b, &p]);
    let summary = |r: &Run, s| match r.gather_stats.counters.get(s) {
        Some(bicluster::stats::StatValue::Summary(m)) => *m,
        v => panic!("{v:?}"),
    };
    let (cb, cp) = (summary(&runs[0], &bidir::CUT_SIZE), summary(&runs[1], &pbgi::CUT_SIZE));
    eprintln!("san miguel 128² crop, {} points, {} VPLs: bidir equivalent cut mean {:.1} max {}, pbgi cut mean {:.1} max {}", prep.points.len(), prep.vpls.len(), cb.mean, cb.max, cp.mean, cp.max);
    assert!(prep.points.len() > 200, "the crop sees the foliage");
    assert!(cb.mean <= 1.05 * cp.mean && cb.max <= 1.1 * cp.max, "bidir {cb:?} against pbgi {cp:?}");
}
