//! The light tree as `pbgi` uses it (issue 19): the octree's invariants seen through
//! `LightTree`, a cluster's closed form where the cut is the root alone, and the projected
//! area of a disc of VPLs against a·max(cos, 0). Hand-made VPL sets and shading points;
//! no scene pack needed.
//!
//! Float tolerances: a recursive f32 sum of n non-negative terms is within (n−1)·u of the
//! exact sum, relative, with u = 2⁻²⁴ (Higham, "Accuracy and Stability", §4.2), whatever the
//! order and grouping; two such sums of the same terms differ by at most 2(n−1)·u.

mod vpl_common;

use bicluster::cluster::light_tree::{LightTree, LightTreeParams, ShSet};
use bicluster::geometry::{Rgb, Vec2, Vec3};
use bicluster::cluster::cut::{CutSettings, ShadingCriteria, Visibility};
use bicluster::integrators::pbgi::cut_at_point;
use bicluster::shading_points::{ShadingPoint, ShadingPoints};
use bicluster::vpl::vsl::{self, VplEval};
use bicluster::vpl::{Vpl, VplSet};
use std::f64::consts::PI;
use vpl_common::{empty_scene, unit, within, BruteAccel, TestRng};

/// f32 unit round-off.
const U: f64 = 1.0 / (1u64 << 24) as f64;

/// The largest error of the order-2 SH projection of a clamped cosine against the cosine
/// itself: 3/32, attained at the horizon (src/sh.rs, `delta_irradiance_approximates_cosine`
/// and `disc_projected_area`).
const SH2_RINGING: f64 = 3.0 / 32.0;

/// A hand-made point's random-stream key: from its position (camera points use
/// `shading_points::sample_key`), so distinct points draw distinct streams.
fn key_of(p: Vec3) -> u64 {
    bicluster::sampling::rng::hash_words(&[p.x.to_bits() as u64, p.y.to_bits() as u64, p.z.to_bits() as u64])
}

fn point(p: Vec3, n: Vec3, albedo: Rgb) -> ShadingPoint {
    ShadingPoint { position: p, normal: n, ng: n, albedo, wo: n, weight: 1.0, p_film: Vec2::ZERO, emitted: Rgb::ZERO, key: key_of(p) }
}

fn huge() -> CutSettings {
    CutSettings { epsl: 1e30, epsltilde: 1e30, tree: LightTreeParams::default(), visibility: Visibility::Stochastic, shading: ShadingCriteria::POINTS_ONLY, error: None }
}

// ---- the octree through the light tree -------------------------------------------------------

/// VPLs as `vpl::generate` makes them in a closed room with a point light (20 k).
fn room_vpls(n: usize) -> VplSet {
    use bicluster::lights::{LightStrategy, SceneLights};
    let mut s = empty_scene();
    let m = vpl_common::add_material(&mut s, Rgb::new(0.6, 0.5, 0.4));
    vpl_common::add_box(&mut s, Vec3::new(-2.0, -2.0, -1.0), Vec3::new(2.0, 2.0, 4.0), true, m);
    vpl_common::add_box(&mut s, Vec3::new(-0.5, -0.5, 1.0), Vec3::new(0.5, 0.5, 2.0), false, m);
    s.lights.push(bicluster::scene::Light::Point { pos: Vec3::new(1.0, 1.5, 0.5), intensity: Rgb::splat(5.0) });
    let accel = BruteAccel::new(&s);
    let lights = SceneLights::new(&s, &accel, LightStrategy::Power);
    let p = bicluster::vpl::VplParams { mode: bicluster::vpl::VplMode::Surface, count: n, max_depth: 1, light_samples: 1, seed: 7, vsl_k: 8, vsl_scale: 1.0 };
    bicluster::vpl::generate(&s, &accel, &lights, &p).unwrap().0
}

/// Every structural invariant `pbgi` relies on, checked on one tree.
fn check_tree(t: &LightTree, input: &VplSet) {
    let n = input.len();
    let o = &t.octree;
    let root = t.root().expect("a non-empty set has a root");
    // The order is a permutation of the input and the tree's VPLs are the input in that order.
    let mut ord = o.order().to_vec();
    ord.sort_unstable();
    assert!(ord.iter().enumerate().all(|(i, &k)| i == k as usize), "order is not a permutation");
    assert_eq!(*t.vpls, input.gather(o.order()));
    // Every VPL in exactly one leaf: the leaves' ranges, sorted, tile 0..n; no leaf is empty
    // or above the leaf size, unless it is a leaf of coincident points at the depth cap.
    let mut leaves: Vec<std::ops::Range<usize>> = o.leaves().map(|l| o.node(l).range()).collect();
    leaves.sort_by_key(|r| r.start);
    let mut next = 0;
    for r in &leaves {
        assert_eq!(r.start, next, "leaves overlap or leave a gap");
        assert!(!r.is_empty() && r.len() <= t.params.leafsize, "leaf of {} VPLs", r.len());
        next = r.end;
    }
    assert_eq!(next, n);
    assert_eq!(o.node(root).range(), 0..n);
    for id in 0..o.num_nodes() as u32 {
        let node = o.node(id);
        // Children partition their parent's range, in order.
        if !node.is_leaf() {
            let mut at = node.range().start;
            for c in node.children() {
                assert_eq!(o.node(c).range().start, at);
                at = o.node(c).range().end;
            }
            assert_eq!(at, node.range().end);
        }
        // Spheres contain their VPLs: the radius is the f64 distance rounded up to f32, so
        // the f64 distance from the f32 centre is at most the radius, with no tolerance.
        let s = t.sphere(id);
        for k in node.range() {
            let d = (t.vpls.position[k].as_dvec3() - s.center.as_dvec3()).length();
            assert!(d <= s.radius as f64, "node {id}: VPL at {d} outside radius {}", s.radius);
            assert!(t.vpls.radius[k] <= t.vsl_radius(id));
        }
        assert!(t.power(id).is_finite() && t.centroid(id).is_finite());
        assert!(t.sh_row(id).iter().all(|x| x.is_finite()));
    }
    // Sums at the root: power, and the area from A's band-0 coefficient (c_00 = √π/2 · Σ a).
    let tp = input.total_power();
    let p = t.power(root);
    let ta = input.total_area();
    let area = t.sh_set(root, ShSet::Area)[0] as f64 * 2.0 / PI.sqrt();
    // Power: two f32 summations of n terms (2(n−1)u); area: the same plus the SH basis
    // constant (a few u).
    let tol = 2.0 * n as f64 * U + 8.0 * U;
    for c in 0..3 {
        assert!((p[c] as f64 - tp[c]).abs() <= tol * tp[c], "power {c}: {} vs {}", p[c], tp[c]);
    }
    assert!((area - ta).abs() <= tol * ta, "area {area} vs {ta}");
    eprintln!(
        "tree of {n} VPLs: {} nodes, depth {}; root power rel. error {:.2e}, area {:.2e} (tolerance {tol:.2e})",
        o.num_nodes(),
        o.stats().depth,
        (0..3).map(|c| (p[c] as f64 / tp[c] - 1.0).abs()).fold(0.0, f64::max),
        (area / ta - 1.0).abs()
    );
}

#[test]
fn octree_invariants_on_generated_vpls() {
    let v = room_vpls(20_000);
    assert!(v.len() > 10_000);
    check_tree(&LightTree::build(&v, Default::default(), LightTreeParams::default()), &v);
    check_tree(&LightTree::build(&v, Default::default(), LightTreeParams { leafsize: 1, ..Default::default() }), &v);
}

#[test]
fn ten_thousand_vpls_at_one_point() {
    let mut r = TestRng::new(3);
    let p0 = Vec3::new(0.25, -1.5, 3.0);
    let axis = Vec3::new(0.0, 0.0, 1.0);
    let v: VplSet = (0..10_000)
        .map(|_| Vpl { position: p0, normal: within(axis, 0.6, &mut r), power: Rgb::new(r.f(), r.f(), r.f()) * 1e-3, radius: 0.0, area: 1e-4 * (0.5 + r.f()) })
        .collect();
    let t = LightTree::build(&v, Default::default(), LightTreeParams::default());
    check_tree(&t, &v);
    // Count splits: 1250 leaves of 8, depth ceil(log8(1250)) = 4 (+1 at most, octree docs).
    let st = t.octree.stats();
    assert!(st.depth <= 5, "depth {}", st.depth);
    for id in 0..t.octree.num_nodes() as u32 {
        assert_eq!(t.sphere(id).radius, 0.0);
        // A power-weighted mean of equal points, in f64: within an ulp or two.
        assert!((t.centroid(id) - p0).abs().max_element() <= 4.0 * f32::EPSILON * 3.0);
    }
    // Cuts from receivers on the axis: every normal lies within 0.6 rad of the axis, so the
    // hybrid lobes are exact for receivers within π/2 − 0.6 of it, and with the cluster a
    // point, the cut equals the exact sum to float tolerance whatever it accepts.
    let accel = BruteAccel::new(&empty_scene());
    let pts: ShadingPoints = [0.01f32, 0.3, 10.0]
        .iter()
        .map(|&d| point(p0 + axis * d, -axis, Rgb::splat(0.5)))
        .collect();
    let mut stack = Vec::new();
    for eval in [VplEval::Point, VplEval::Vsl] {
        let cuts = [huge(), CutSettings { epsl: 0.01, epsltilde: 0.1, ..huge() }];
        for (i, cut) in (0..pts.len()).flat_map(|i| cuts.iter().map(move |c| (i, *c))) {
            let (sum, c) = cut_at_point(&t, &cut, eval, &accel, &pts, i, 1, &mut stack);
            let (exact, _) = bicluster::vpl::brute::shade_point(&accel, &pts, i, &v, &[], eval);
            let got = vsl::reflected(pts.albedo[i], sum);
            assert!(got.is_finite());
            // Hybrid lobes (exact vector form): sums of 10 k terms in two groupings, plus the
            // dot products of the lobe vectors; 1e-3 is 2(n−1)u = 1.2e-3 rounded down, as
            // the terms are all positive and the measured error is below 1e-5.
            let rel = ((got - exact).abs() / exact).max_element();
            assert!(rel <= 1e-3, "eval {eval:?} point {i} cut {cut:?}: {got:?} vs {exact:?} ({c:?})");
            if cut.epsl >= 1e30 {
                assert_eq!((c.clusters, c.leaves), (1, 0), "a point cluster seen from outside is one cluster");
            }
        }
    }
}

#[test]
fn thread_count_does_not_change_the_tree() {
    let v = room_vpls(30_000);
    let build = |n| rayon::ThreadPoolBuilder::new().num_threads(n).build().unwrap().install(|| LightTree::build(&v, Default::default(), LightTreeParams::default()));
    let a = build(1);
    for n in [2, 3] {
        let b = build(n);
        assert!(a.octree == b.octree, "octree differs at {n} threads");
        assert_eq!(a.vpls, b.vpls);
        for id in 0..a.octree.num_nodes() as u32 {
            assert_eq!((a.centroid(id), a.cone(id), a.vsl_radius(id), a.power(id)), (b.centroid(id), b.cone(id), b.vsl_radius(id), b.power(id)), "node {id} differs at {n} threads");
            for w in [Vec3::X, -Vec3::X, Vec3::Y, -Vec3::Y, Vec3::Z, -Vec3::Z] {
                assert_eq!(a.area_and_intensity(id, w), b.area_and_intensity(id, w), "lobes of node {id} differ at {n} threads");
            }
            assert!(a.sh_row(id).iter().zip(b.sh_row(id)).all(|(x, y)| x.to_bits() == y.to_bits()), "SH of node {id} differs at {n} threads");
        }
    }
}

// ---- the root as one cluster -----------------------------------------------------------------

/// 600 VPLs in a 0.2-wide cube far from every receiver; receivers on a sphere of radius 50
/// around it (outside the root's bounding sphere), facing it, plus a few inside the sphere.
#[test]
fn huge_thresholds_give_the_root_alone_and_its_closed_form() {
    let mut r = TestRng::new(11);
    let c0 = Vec3::new(10.0, -5.0, 3.0);
    let axis = Vec3::new(1.0, 1.0, 2.0).normalize();
    let v: VplSet = (0..600)
        .map(|_| Vpl {
            position: c0 + Vec3::new(r.f() - 0.5, r.f() - 0.5, r.f() - 0.5) * 0.2,
            normal: within(axis, 0.5, &mut r),
            power: Rgb::new(0.2 + r.f(), 0.2 + r.f(), 0.2 + r.f()),
            radius: 0.0,
            area: 1e-4 * (0.5 + r.f()),
        })
        .collect();
    let t = LightTree::build(&v, Default::default(), LightTreeParams::default());
    let root = t.root().unwrap();
    let sphere = t.sphere(root);
    assert!(sphere.radius < 0.2);
    let accel = BruteAccel::new(&empty_scene());
    let albedo = Rgb::new(0.8, 0.5, 0.2);
    // Directions from the cluster: half on the normals' side (hybrid lobes exact there),
    // some across the band of the normal cone around the horizon (SH), a few behind.
    let mut pts = ShadingPoints::default();
    for _ in 0..200 {
        let w = unit(&mut r);
        let x = c0 + w * 50.0;
        pts.push(point(x, within(-w, 1.0, &mut r), albedo));
    }
    let mut stack = Vec::new();
    let (mut worst_exact, mut worst_form) = (0.0f64, 0.0f64);
    let (mut n_exact, mut n_band) = (0, 0);
    for i in 0..pts.len() {
        let x = pts.position[i];
        assert!((x - sphere.center).length() > sphere.radius);
        let (sum, c) = cut_at_point(&t, &huge(), VplEval::Point, &accel, &pts, i, 3, &mut stack);
        let got = vsl::reflected(albedo, sum);
        assert!(got.is_finite());
        if c.culled == 1 {
            // Behind the receiver's tangent plane or facing away: nothing, and the exact sum
            // agrees (culling is conservative).
            assert_eq!(sum, Rgb::ZERO);
            assert_eq!(bicluster::vpl::brute::shade_point(&accel, &pts, i, &v, &[], VplEval::Point).0, Rgb::ZERO);
            continue;
        }
        assert_eq!((c.clusters, c.leaves, c.culled), (1, 0, 0), "point {i}: the cut is the root alone");
        // The closed form ρ/π · I(ω)/d² · ⟨n_x, −ω⟩⁺ from the centroid, with the tree's I(ω).
        let to_x = x - t.centroid(root);
        let d2 = to_x.length_squared();
        let w = to_x / d2.sqrt();
        let (_, i_tree) = t.area_and_intensity(root, w);
        let cos_x = (-pts.normal[i].dot(w)).max(0.0);
        let form = albedo * i_tree * (cos_x / d2) / std::f32::consts::PI;
        // One stochastic shadow ray for the one cluster, none if it adds nothing.
        assert_eq!(c.rays, (form.max_element() > 0.0) as u32, "point {i}");
        let e = ((got - form).abs() / form.max(Rgb::splat(1e-30))).max_element() as f64;
        // The same products in another order: a few u.
        assert!(e <= 1e-5, "point {i}: {got:?} vs closed form {form:?}");
        worst_form = worst_form.max(e);
        // I(ω) against Σ Φ_s/π ⟨n_s, ω⟩⁺ in f64, and the cluster against the exact VPL sum.
        let direct: [f64; 3] = [0, 1, 2].map(|k| (0..v.len()).map(|s| v.power[s][k] as f64 / PI * (v.normal[s].dot(w) as f64).max(0.0)).sum());
        let total: [f64; 3] = [0, 1, 2].map(|k| (0..v.len()).map(|s| v.power[s][k] as f64 / PI).sum());
        let cone = t.cone(root);
        let a = bicluster::cluster::cone::angle(cone.axis, w) as f64;
        let one_side = a + (cone.theta as f64) < 0.5 * PI;
        for k in 0..3 {
            let err = (i_tree[k] as f64 - direct[k]).abs();
            if one_side {
                // Exact vector form: n-term f32 sums and a dot product.
                assert!(err <= (2.0 * v.len() as f64 * U + 1e-6) * total[k], "point {i}: I {} vs {}", i_tree[k], direct[k]);
            } else {
                // SH in the band: each lobe rings by at most 3/32 of its weight.
                assert!(err <= (SH2_RINGING + 1e-4) * total[k], "point {i}: I {} vs {} (SH)", i_tree[k], direct[k]);
            }
        }
        if one_side && direct[1] > 0.2 * total[1] {
            // Seen from 50 with the VPLs within 0.18 of the centroid, every G differs from
            // the centroid's by O(r/d): 4 r/d bounds the cluster's error against the exact sum.
            let (exact, _) = bicluster::vpl::brute::shade_point(&accel, &pts, i, &v, &[], VplEval::Point);
            let rel = ((got - exact).abs() / exact).max_element() as f64;
            let bound = 4.0 * sphere.radius as f64 / 50.0;
            assert!(rel <= bound, "point {i}: cluster {got:?} vs exact {exact:?} ({rel} > {bound})");
            worst_exact = worst_exact.max(rel);
            n_exact += 1;
        } else if !one_side {
            n_band += 1;
        }
    }
    eprintln!("root cluster: {n_exact} points vs the exact sum, worst rel. error {worst_exact:.2e} (bound {:.2e}); worst vs the closed form {worst_form:.1e}; {n_band} points in the SH band", 4.0 * sphere.radius / 50.0);
    assert!(n_exact > 20 && n_band > 5, "the directions cover both regimes ({n_exact}, {n_band})");

    // Inside the root's sphere no approximation holds: even with huge thresholds the root is
    // refined, and the result stays finite.
    let inside: ShadingPoints = [Vec3::ZERO, Vec3::new(0.05, 0.0, 0.0), Vec3::new(0.0, -0.08, 0.03)]
        .iter()
        .map(|&o| point(c0 + o, -axis, albedo))
        .collect();
    for i in 0..inside.len() {
        let (sum, c) = cut_at_point(&t, &huge(), VplEval::Vsl, &accel, &inside, i, 3, &mut stack);
        assert!(sum.is_finite());
        assert!(c.clusters + c.leaves > 1, "inside the root's sphere the root is refined: {c:?}");
    }
}

// ---- the projected area of a disc ------------------------------------------------------------

/// 4096 VPLs on a disc of radius 0.5 (area π/4), each a/N of it, all with the disc's normal:
/// the root's A(ω) is a·max(cos, 0). With hybrid lobes the normal cone is (numerically) a
/// single direction, so A(ω) is exact except on the horizon itself; with `exact_lobes: false`
/// it is the order-2 SH, within 3/32·a everywhere and near that at the horizon. I(ω) alike.
#[test]
fn disc_of_vpls_projected_area() {
    let nd = Vec3::new(0.4, 0.7, -0.3).normalize();
    let f = bicluster::geometry::Frame::from_normal(nd);
    let n = 4096;
    let a = std::f32::consts::PI * 0.25;
    let power = Rgb::new(3.0, 2.0, 1.0);
    let mut r = TestRng::new(5);
    let mut bumpy = Vec::new();
    let v: VplSet = (0..n)
        .map(|k| {
            // Stratified in area: ring radius by √u.
            let (u1, u2) = ((k / 64) as f32 + r.f(), (k % 64) as f32 + r.f());
            let rho = 0.5 * (u1 / 64.0).sqrt();
            let phi = 2.0 * std::f32::consts::PI * u2 / 64.0;
            let p = Vec3::new(1.0, 2.0, 3.0) + (f.s * phi.cos() + f.t * phi.sin()) * rho;
            bumpy.push(within(nd, 0.3, &mut r));
            Vpl { position: p, normal: nd, power: power / n as f32, radius: 0.0, area: a / n as f32 }
        })
        .collect();
    let mut bumpy_set = v.clone();
    bumpy_set.normal = bumpy;
    let mut rr = TestRng::new(6);
    let mut dirs: Vec<Vec3> = (0..=360)
        .map(|k| {
            let t = std::f32::consts::PI * k as f32 / 360.0;
            nd * t.cos() + f.s * t.sin()
        })
        .collect();
    dirs.extend((0..300).map(|_| unit(&mut rr)));
    let sum_tol = 2.0 * n as f64 * U + 1e-6;
    for exact_lobes in [true, false] {
        let t = LightTree::build(&v, Default::default(), LightTreeParams { exact_lobes, ..Default::default() });
        let root = t.root().unwrap();
        let cone = t.cone(root);
        assert!(cone.theta < 1e-3, "one normal: cone {cone:?}");
        let mut worst: f64 = 0.0;
        let mut worst_horizon: f64 = 0.0;
        for &w in &dirs {
            let c = nd.dot(w) as f64;
            let (area, inten) = t.area_and_intensity(root, w);
            let (ea, ei) = (a as f64 * c.max(0.0), power.x as f64 / PI * c.max(0.0));
            let err = (area as f64 - ea).abs() / a as f64;
            let erri = (inten.x as f64 - ei).abs() / (power.x as f64 / PI);
            let away = (bicluster::cluster::cone::angle(cone.axis, w) - std::f32::consts::FRAC_PI_2).abs() > cone.theta + 1e-6;
            if exact_lobes && away {
                assert!(err <= sum_tol && erri <= sum_tol, "hybrid at cos {c}: A {area} vs {ea}, I {} vs {ei}", inten.x);
                worst = worst.max(err.max(erri));
            } else {
                assert!(err <= SH2_RINGING + sum_tol && erri <= SH2_RINGING + sum_tol, "SH at cos {c}: A {area} vs {ea}");
                if c.abs() < 1e-6 {
                    worst_horizon = worst_horizon.max(err);
                }
                if !exact_lobes {
                    worst = worst.max(err.max(erri));
                }
            }
        }
        eprintln!("disc, lobes {}: worst |A − a·cos⁺|/a = {worst:.2e} {}, {worst_horizon:.4} on the horizon", if exact_lobes { "hybrid" } else { "sh" }, if exact_lobes { "away from the horizon" } else { "anywhere" });
        if !exact_lobes {
            // The SH's error peaks at the horizon at its bound (the SH is used there).
            assert!(worst_horizon > 0.95 * SH2_RINGING, "{worst_horizon}");
        }
    }

    // Normals jittered within 0.3 rad: the cone has a band around the horizon where hybrid
    // lobes fall back to the SH; outside it they are exact against Σ a_s ⟨n_s, ω⟩⁺.
    let t = LightTree::build(&bumpy_set, Default::default(), LightTreeParams::default());
    let root = t.root().unwrap();
    let cone = t.cone(root);
    let (mut n_band, mut n_out) = (0, 0);
    for &w in &dirs {
        let ex: f64 = bumpy_set.normal.iter().map(|ns| a as f64 / n as f64 * (ns.dot(w) as f64).max(0.0)).sum();
        let (area, _) = t.area_and_intensity(root, w);
        let err = (area as f64 - ex).abs() / a as f64;
        let ang = bicluster::cluster::cone::angle(cone.axis, w);
        if ang + cone.theta < std::f32::consts::FRAC_PI_2 || ang - cone.theta > std::f32::consts::FRAC_PI_2 {
            assert!(err <= sum_tol, "bumpy disc outside the band: {area} vs {ex}");
            n_out += 1;
        } else {
            assert!(err <= SH2_RINGING + sum_tol, "bumpy disc in the band: {area} vs {ex}");
            n_band += 1;
        }
    }
    assert!(n_band > 10 && n_out > 100, "{n_band} {n_out}");
}
