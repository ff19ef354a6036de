//! The `pbgi` integrator through the VPL pipeline (issue 19): against `vpl` on the same VPLs
//! and shading points where it must be exact, at the extremes (no VPL, one, coincident ones,
//! tiny and huge scenes, a receiver on a VPL), `errorpoints`, the visibility modes and thread
//! counts. A hand-built room (brute-force accelerator) and a Cornell box crop (skipped without
//! the scene pack).
//!
//! Tolerances: `gather_common`'s header.

mod gather_common;
mod vpl_common;

use bicluster::geometry::{Rgb, Vec3};
use bicluster::cluster::cut::{CutSettings, Visibility};
use bicluster::integrators::pbgi::{self, LightCuts, PbgiIntegrator};
use bicluster::integrators::pipeline::{self, Direct, Gather, VplInputs, VplSettings};
use bicluster::integrators::vpl::{ExactSum, VplIntegrator};
use bicluster::vpl::vsl::VplEval;
use gather_common::*;
use vpl_common::*;

// ---- ε = 0: every VPL exact ------------------------------------------------------------------

/// εL = ε̃L = 0, and either of them 0 with the other huge: every comparison is strict, so no
/// cluster is accepted (A(ω) ≥ 0 and π r² ≥ 0), every VPL is evaluated as `vpl` evaluates it,
/// and culling only drops pairs with G = 0 or of rounding, so the shadow rays are at most as many.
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
        // Culling drops pairs of G = 0 and of an emitter cosine of rounding (`LightTree::grazes`):
        // the exact sum traces those too.
        assert!(r.gather_stats.rays.shadow <= exact.gather_stats.rays.shadow, "{label}: no VPL-point pair beyond vpl's");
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
            i.vpls.to_mut().position.iter_mut().for_each(|x| *x = p);
            i.vpls.to_mut().normal.iter_mut().for_each(|x| *x = n);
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
            i.vpls.to_mut().position[0] = i.hits.points.position[k];
            i.vpls.to_mut().normal[0] = i.hits.points.normal[k];
            i.vpls.to_mut().position[1] = i.hits.points.position[k + 1];
            i.vpls.to_mut().normal[1] = -i.hits.points.normal[k + 1];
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
    sv.direct_vpls = Some(500);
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
