//! One albedo for every integrator: `scene::materials::albedo`, clamped at 0 only (pbrt-v3's
//! `Spectrum::Clamp()`), so a matte Kd of 1.5 reflects 1.5 times what it receives in `path`
//! (through `integrators::surface::lambertian_at`) and in `vpl` (shading points and VPL
//! generation) alike.
//!
//! The scene is the point-light furnace of `tests/furnace.rs` with Kd = ρ = 1.5: a sphere of
//! radius 1 (256 × 128 lat-long quads) with a point light of intensity π at its centre, the
//! camera inside. Every point receives E = π, so the direct term is ρ = 1.5, and each
//! bounce multiplies by ρ: `path` at maxdepth 2 (emission + direct + one indirect bounce)
//! and the VPL pipeline (direct + one-bounce VPLs) both render ρ + ρ² = 3.75 (with ρ
//! clamped at 1 they would give 2).
//!
//! Tolerances: `path` at maxdepth 2 is noise-free here (delta light, cosine sampling makes
//! f cos / pdf = ρ exactly), leaving the tessellation, which raises E by up to ~0.2% (see
//! `tests/furnace.rs`): 0.5% per pixel. The VPLs are point lights (`vslradius=0`): on a
//! sphere G = cos θ_x cos θ_y / d² = 1/(4R²) for every pair of points, so the indirect term
//! is the VPLs' total power times a constant, nearly noise-free (measured at 10000 VPLs:
//! seed-to-seed difference of the image mean 3e-5 to 5e-5 relative, against path below
//! 5e-5, against 3.75 +1e-4 in both modes), and 0.5% on the mean
//! is again the tessellation's bound. An albedo clamped at 1 anywhere (VPL generation,
//! shading points, path) moves the result by 20% or more (2.0 where all clamp).
//! Virtual spherical lights are not used: in this concave sphere they add energy, measured
//! +2.6% on the image at 5000 VPLs and +1.5% at 20000 (each VSL's cap, spread over the
//! horizon of a nearby receiver, weighs more than the point's cosine), which would hide
//! what this test is about.

mod render_common;

use bicluster::geometry::{Mat4, Rgb, Vec2, Vec3};
use bicluster::scene::materials::albedo;
use bicluster::scene::{Light, Projection, Scene};
use render_common::*;

const RHO: f32 = 1.5;
const EXPECT: f64 = (RHO + RHO * RHO) as f64;

fn furnace(spp: u32) -> Scene {
    base_scene(
        vec![sphere_mesh(Vec3::ZERO, 1.0, 256, 128)],
        vec![matte(Rgb::splat(RHO))],
        vec![Light::Point { pos: Vec3::ZERO, intensity: Rgb::splat(std::f32::consts::PI) }],
        Mat4::from_translation(Vec3::new(0.1, -0.2, -0.3)),
        Projection::Perspective { fov_deg: 90.0 },
        (16, 16),
        spp,
    )
}

#[test]
fn albedo_is_clamped_at_zero_only() {
    let mut s = furnace(1);
    assert_eq!(albedo(&s, 0, Vec2::ZERO, Vec3::ZERO), Rgb::splat(1.5));
    s.materials.push(matte(Rgb::new(-0.5, 0.25, 2.0)));
    assert_eq!(albedo(&s, 1, Vec2::ZERO, Vec3::ZERO), Rgb::new(0.0, 0.25, 2.0));
}

#[test]
fn path_and_vpl_agree_with_kd_above_one() {
    let scene = furnace(1);
    let path = render(&scene, args("path", &["maxdepth=2"], 2));
    let mut worst = 0.0f64;
    for p in &path.image.pixels {
        for c in 0..3 {
            worst = worst.max((p[c] as f64 / EXPECT - 1.0).abs());
        }
    }
    let path_mean = path.image.mean();
    eprintln!("path maxdepth 2: mean {path_mean:?}, worst pixel {worst:.4} from {EXPECT}");
    assert!(worst <= 0.005, "path: a pixel is {worst:.4} (relative) from {EXPECT}");

    for mode in ["surface", "lighttrace"] {
        let mut means = Vec::new();
        for seed in [0, 1] {
            let sets = [&format!("mode={mode}") as &str, "nvpls=10000", "vslradius=0", &format!("seed={seed}")];
            let r = render(&scene, args("vpl", &sets, 2));
            means.push(r.image.mean());
        }
        for c in 0..3 {
            let m = (means[0][c] + means[1][c]) * 0.5;
            let spread = (means[0][c] - means[1][c]).abs() / m;
            let rel = m / EXPECT - 1.0;
            let vs_path = m / path_mean[c] - 1.0;
            eprintln!("vpl {mode} channel {c}: mean {m:.5} ({rel:+.4} from {EXPECT}, {vs_path:+.4} from path), seed-to-seed {spread:.5}");
            assert!(rel.abs() <= 0.005, "vpl {mode}: mean {m} vs {EXPECT}");
            assert!(vs_path.abs() <= 0.005, "vpl {mode}: mean {m} vs path's {}", path_mean[c]);
            assert!(spread <= 0.001, "vpl {mode}: seeds differ by {spread}: noise would hide a 0.5% difference");
        }
    }
}
