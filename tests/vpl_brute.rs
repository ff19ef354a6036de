//! `vpl::brute::shade`, the exact VPL sum every clustered integrator is measured against,
//! on two-patch cases with a closed form (point-light geometry, `VplEval::Point`): a VPL of
//! power Φ at y (normal n_y) seen from a diffuse receiver at x (albedo ρ, normal n_x) adds
//!
//!   L = ρ/π · Φ/π · cos θ_y · cos θ_x / d²
//!
//! when nothing lies between them, and nothing when the segment is blocked or either
//! surface faces away (then no shadow ray is cast either). The receiver and each VPL sit on
//! small patches of real geometry (the hand-built scenes and brute-force accelerator of
//! `vpl_common`), so the shadow rays must also leave both surfaces without hitting them.

mod vpl_common;

use bicluster::geometry::{Rgb, Vec2, Vec3};
use bicluster::shading_points::{ShadingPoint, ShadingPoints};
use bicluster::vpl::brute::shade;
use bicluster::vpl::vsl::VplEval;
use bicluster::vpl::{Vpl, VplSet};
use std::f64::consts::PI;
use vpl_common::*;

const RHO: Rgb = Rgb::new(0.8, 0.5, 0.2);

/// One VPL of the cases below: position, normal (normalised here), power.
fn vpl(p: Vec3, n: Vec3, power: Rgb) -> Vpl {
    Vpl { position: p, normal: n.normalize(), power, radius: 0.0, area: 0.01 }
}

/// A receiver at the origin facing +z (the camera above it), albedo RHO.
fn receiver(x: Vec3) -> ShadingPoint {
    ShadingPoint { position: x, normal: Vec3::Z, ng: Vec3::Z, albedo: RHO, wo: Vec3::Z, weight: 1.0, p_film: Vec2::ZERO, emitted: Rgb::ZERO, key: 0 }
}

/// The closed form in f64 (its own arithmetic, not the library's): ρ/π · Φ/π · G.
fn closed_form(x: Vec3, nx: Vec3, v: &Vpl) -> [f64; 3] {
    let d = [(v.position.x - x.x) as f64, (v.position.y - x.y) as f64, (v.position.z - x.z) as f64];
    let d2 = d[0] * d[0] + d[1] * d[1] + d[2] * d[2];
    let len = d2.sqrt();
    let w = [d[0] / len, d[1] / len, d[2] / len];
    let cos_x = nx.x as f64 * w[0] + nx.y as f64 * w[1] + nx.z as f64 * w[2];
    let cos_y = -(v.normal.x as f64 * w[0] + v.normal.y as f64 * w[1] + v.normal.z as f64 * w[2]);
    let g = cos_x.max(0.0) * cos_y.max(0.0) / d2;
    [0, 1, 2].map(|c| RHO[c] as f64 / PI * v.power[c] as f64 / PI * g)
}

/// A scene with the receiver patch (side 0.1 around the origin, facing +z), a patch under
/// each VPL (facing along its normal) and optional occluders.
fn scene(vpls: &[Vpl], occluders: &[(Vec3, f32, Vec3)]) -> BruteAccel {
    let mut s = empty_scene();
    let m = add_material(&mut s, RHO);
    add_square(&mut s, Vec3::ZERO, 0.05, Vec3::Z, m, None);
    for v in vpls {
        add_square(&mut s, v.position, 0.02, v.normal, m, None);
    }
    for &(c, half, n) in occluders {
        add_square(&mut s, c, half, n, m, None);
    }
    BruteAccel::new(&s)
}

fn set(v: &[Vpl]) -> VplSet {
    v.iter().copied().collect()
}

/// Relative difference per channel, largest.
fn rel(a: Rgb, b: [f64; 3]) -> f64 {
    (0..3).map(|c| (a[c] as f64 - b[c]).abs() / b[c].abs().max(1e-30)).fold(0.0, f64::max)
}

// Tolerance of the unoccluded sums: 1e-5 relative. The library computes G and the sum in
// f32 (a few roundings of ~6e-8 each on values of order 1); 1e-5 leaves two decades, and
// any wrong factor (a missing 1/π, a cosine of the wrong side, d instead of d²) is >10%.
// Measured: 4e-8 and 1.4e-7 at the two receivers.

#[test]
fn unoccluded_vpls_match_the_point_light_closed_form() {
    // Straight above at d = 2, facing down: G = 1/4. At 45° (d² = 2, cos θ_x = 1/√2) facing
    // x: G = 1/(2√2). A third off-axis, its normal tilted 0.5 rad about x (closed form only).
    let vpls = [
        vpl(Vec3::new(0.0, 0.0, 2.0), -Vec3::Z, Rgb::new(1.0, 2.0, 3.0)),
        vpl(Vec3::new(1.0, 0.0, 1.0), Vec3::new(-1.0, 0.0, -1.0), Rgb::new(0.5, 0.5, 4.0)),
        vpl(Vec3::new(0.0, -0.5, 2.0), Vec3::new(0.0, 0.5_f32.sin(), -0.5_f32.cos()), Rgb::new(2.0, 1.0, 0.25)),
    ];
    // The first two by hand, against the f64 closed form (checks the test's own formula).
    let by_hand = [0.25, 1.0 / (2.0 * 2f64.sqrt())];
    for (v, g) in vpls.iter().zip(by_hand) {
        let c = closed_form(Vec3::ZERO, Vec3::Z, v);
        for k in 0..3 {
            let want = RHO[k] as f64 / PI * v.power[k] as f64 / PI * g;
            // 1e-6: the inputs are f32 (the 45° normal is normalised in f32).
            assert!((c[k] - want).abs() <= 1e-6 * want, "the test's closed form: {} vs {want}", c[k]);
        }
    }
    let accel = scene(&vpls, &[]);
    // Two receivers on the patch: its centre and a point off-centre.
    let pts: ShadingPoints = [Vec3::ZERO, Vec3::new(0.03, -0.02, 0.0)].into_iter().map(receiver).collect();
    let (l, rays) = shade(&accel, &pts, &set(&vpls), &[], VplEval::Point);
    assert_eq!(rays, 6, "one shadow ray per pair with G > 0");
    for (i, &x) in pts.position.iter().enumerate() {
        let mut want = [0.0; 3];
        for v in &vpls {
            let c = closed_form(x, Vec3::Z, v);
            for k in 0..3 {
                want[k] += c[k];
            }
        }
        let e = rel(l[i], want);
        eprintln!("receiver {i}: {:?} vs closed form {want:?} (relative error {e:.2e})", l[i]);
        assert!(e <= 1e-5, "receiver {i}: {:?} vs {want:?}", l[i]);
    }
    // Each VPL alone, too (a sum can hide compensating errors).
    for v in &vpls {
        let (l, _) = shade(&accel, &pts, &set(&[*v]), &[], VplEval::Point);
        let e = rel(l[0], closed_form(Vec3::ZERO, Vec3::Z, v));
        assert!(e <= 1e-5, "{v:?}: relative error {e}");
    }
}

#[test]
fn an_occluder_between_removes_exactly_the_blocked_vpls() {
    let above = vpl(Vec3::new(0.0, 0.0, 2.0), -Vec3::Z, Rgb::new(1.0, 2.0, 3.0));
    let side = vpl(Vec3::new(1.0, 0.0, 1.0), Vec3::new(-1.0, 0.0, -1.0), Rgb::new(0.5, 0.5, 4.0));
    // A square of side 0.4 at height 1 over the receiver: it cuts x–above (the vertical
    // segment) and leaves x–side (which crosses z = 1 at y itself, 1 away in x).
    let occ = [(Vec3::new(0.0, 0.0, 1.0), 0.2, -Vec3::Z)];
    let accel = scene(&[above, side], &occ);
    let pts: ShadingPoints = [receiver(Vec3::ZERO)].into_iter().collect();
    let (l, rays) = shade(&accel, &pts, &set(&[above]), &[], VplEval::Point);
    assert_eq!(l[0], Rgb::ZERO, "a blocked VPL adds exactly nothing");
    assert_eq!(rays, 1, "the blocked pair still casts its shadow ray");
    let (l, rays) = shade(&accel, &pts, &set(&[above, side]), &[], VplEval::Point);
    assert_eq!(rays, 2);
    let e = rel(l[0], closed_form(Vec3::ZERO, Vec3::Z, &side));
    assert!(e <= 1e-5, "only the unblocked VPL remains: relative error {e}");
    // The occluder seen from its back (facing the receiver) blocks as well: occlusion is
    // two-sided.
    let accel = scene(&[above], &[(Vec3::new(0.0, 0.0, 1.0), 0.2, Vec3::Z)]);
    assert_eq!(shade(&accel, &pts, &set(&[above]), &[], VplEval::Point).0[0], Rgb::ZERO);
}

#[test]
fn vpls_behind_either_surface_add_nothing_and_cast_no_ray() {
    let pts: ShadingPoints = [receiver(Vec3::ZERO)].into_iter().collect();
    let cases = [
        // Above the receiver but facing away from it (cos θ_y < 0).
        ("facing away", vpl(Vec3::new(0.0, 0.0, 2.0), Vec3::Z, Rgb::ONE)),
        // Below the receiver's plane, facing it (cos θ_x < 0): behind the receiver.
        ("behind the receiver", vpl(Vec3::new(0.5, 0.0, -1.0), Vec3::new(-0.5, 0.0, 1.0), Rgb::ONE)),
        // In the receiver's plane (cos θ_x = 0), facing it.
        ("grazing", vpl(Vec3::new(1.0, 0.0, 0.0), -Vec3::X, Rgb::ONE)),
    ];
    for (what, v) in cases {
        let accel = scene(&[v], &[]);
        let (l, rays) = shade(&accel, &pts, &set(&[v]), &[], VplEval::Point);
        assert_eq!(l[0], Rgb::ZERO, "{what}");
        assert_eq!(rays, 0, "{what}: no shadow ray where G = 0");
    }
}
