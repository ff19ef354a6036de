//! Analytic furnaces for the `path` and `direct` integrators.
//!
//! 1. Inside a sphere (radius 1, Kd = rho = 0.5) with a point light of intensity pi at the
//!    centre. Every surface point receives E = I / r^2 = pi at normal incidence, so the
//!    direct reflected radiance is L_1 = (rho / pi) * pi = rho. A closed surface of uniform
//!    outgoing radiance L gives every point of it irradiance pi * L, so each further bounce
//!    multiplies by rho: the k-th bounce adds rho^k, and pbrt-v3's maxdepth m (1 = direct
//!    only) gives  L(m) = sum_{k=1..m} rho^k = 1 - 0.5^m  (0.5, 0.75, 0.875, ...; -> 1).
//!    For m <= 5 the estimator is noise-free (delta light, unoccluded; cosine sampling makes
//!    f cos / pdf = rho exactly; roulette only starts after bounce 3 and at m = 5 its
//!    survivors find no emission), so only tessellation and float error remain.
//!    Tessellation: 256 x 128 lat-long quads. At a point of a flat facet at distance d from
//!    the centre with plane distance h, E = pi h / d^3; h >= cos(pi/128)^2 ~ 0.9994 and
//!    d <= 1, so E is within ~0.2% above pi (points nearer the centre get more). We allow 0.5%
//!    relative for m <= 5; for large m (roulette noise, std ~0.2 per sample) the mean over
//!    32 x 32 px x 16 spp has std < 0.002 and the test allows 0.02 as the brief asks.
//! 2. A convex sphere (rho = 0.5) under a constant environment of radiance 1, seen from
//!    outside: every point sees only sky over its hemisphere, E = pi, L = rho = 0.5 for any
//!    maxdepth >= 1 (no interreflection on a convex body); background pixels see 1 exactly.

mod render_common;
use bicluster::geometry::{Mat4, Rgb, Vec3};
use bicluster::scene::{Light, Projection};
use render_common::*;

fn inside_furnace(spp: u32) -> bicluster::scene::Scene {
    let sphere = sphere_mesh(Vec3::ZERO, 1.0, 256, 128);
    base_scene(
        vec![sphere],
        vec![matte(Rgb::splat(0.5))],
        vec![Light::Point { pos: Vec3::ZERO, intensity: Rgb::splat(std::f32::consts::PI) }],
        // Camera off-centre inside the sphere, looking along +z.
        Mat4::from_translation(Vec3::new(0.1, -0.2, -0.3)),
        Projection::Perspective { fov_deg: 90.0 },
        (32, 32),
        spp,
    )
}

#[test]
fn point_light_furnace_finite_depths_are_exact() {
    let scene = inside_furnace(4);
    for m in 1..=5u32 {
        let expect = 1.0 - 0.5f32.powi(m as i32);
        let r = render(&scene, args("path", &[&format!("maxdepth={}", m)], 2));
        for p in &r.image.pixels {
            for c in [p.x, p.y, p.z] {
                assert!((c - expect).abs() <= 0.005 * expect, "maxdepth {}: pixel {} vs {}", m, c, expect);
            }
        }
    }
    // `direct` is emission + direct light: L(1).
    let r = render(&scene, args("direct", &[], 2));
    assert!(r.image.pixels.iter().all(|p| (p.x - 0.5).abs() < 0.0025));
}

#[test]
fn point_light_furnace_converges_to_one() {
    let scene = inside_furnace(16);
    for m in [10u32, 64] {
        let expect = 1.0 - 0.5f64.powi(m as i32);
        let r = render(&scene, args("path", &[&format!("maxdepth={}", m)], 2));
        let mean = r.image.mean();
        for c in mean {
            assert!((c - expect).abs() < 0.02, "maxdepth {}: mean {} vs {}", m, c, expect);
        }
        assert!(r.image.pixels.iter().all(|p| p.is_finite()));
    }
}

fn sky_furnace(spp: u32) -> bicluster::scene::Scene {
    let sphere = sphere_mesh(Vec3::ZERO, 1.0, 128, 64);
    let mut s = base_scene(
        vec![sphere],
        vec![matte(Rgb::splat(0.5))],
        vec![Light::Infinite { radiance: Rgb::ONE, map: None, light_to_world: Mat4::IDENTITY }],
        Mat4::from_translation(Vec3::new(0.0, 0.0, -5.0)),
        Projection::Orthographic,
        (48, 48),
        spp,
    );
    // Screen window [-1.5, 1.5]^2: the unit sphere spans the middle two thirds.
    s.camera.screen_window = Some([-1.5, 1.5, -1.5, 1.5]);
    s
}

/// Pixels surely inside / outside the sphere's silhouette (one pixel margin).
fn classify(x: usize, y: usize, n: usize) -> Option<bool> {
    let px = 3.0 / n as f32;
    let sx = -1.5 + (x as f32 + 0.5) * px;
    let sy = 1.5 - (y as f32 + 0.5) * px;
    let r = (sx * sx + sy * sy).sqrt();
    // The tessellated sphere lies inside the unit sphere, outside radius cos(pi/64).
    if r < 0.99 - 1.5 * px {
        Some(true)
    } else if r > 1.0 + 1.5 * px {
        Some(false)
    } else {
        None
    }
}

#[test]
fn constant_environment_furnace() {
    let scene = sky_furnace(64);
    for (integ, sets) in [("path", vec!["maxdepth=1"]), ("path", vec!["maxdepth=5"]), ("direct", vec![])] {
        let r = render(&scene, args(integ, &sets, 2));
        let n = r.image.width;
        let (mut sum, mut count) = (0.0f64, 0usize);
        for y in 0..n {
            for x in 0..n {
                let p = r.image.get(x, y);
                match classify(x, y, n) {
                    Some(true) => {
                        sum += p.x as f64;
                        count += 1;
                    }
                    Some(false) => assert_eq!(p, Rgb::ONE, "background at {},{}", x, y),
                    None => {}
                }
            }
        }
        // MIS of sky and BSDF samples is noisy per sample (std ~0.3); the mean over ~1000
        // pixels x 64 spp has std ~0.001; allow 0.01 (facet normals differ from the
        // sphere's, which does not change E = pi on a convex body).
        let mean = sum / count as f64;
        assert!((mean - 0.5).abs() < 0.01, "{} {:?}: sphere mean {}", integ, sets, mean);
    }
}

#[test]
fn same_bytes_at_any_thread_count() {
    let scene = sky_furnace(8);
    let a = render(&scene, args("path", &[], 1));
    let b = render(&scene, args("path", &[], 2));
    let c = render(&scene, args("path", &[], 3));
    let bits = |im: &bicluster::film::Image| im.pixels.iter().flat_map(|p| p.to_array()).map(f32::to_bits).collect::<Vec<_>>();
    assert_eq!(bits(&a.image), bits(&b.image));
    assert_eq!(bits(&a.image), bits(&c.image));
    assert_eq!(a.stats.rays, b.stats.rays);
    // Another seed gives another image (the noise is real).
    let d = render(&scene, bicluster::cli::render::RenderArgs { seed: Some(1), ..args("path", &[], 2) });
    assert_ne!(bits(&a.image), bits(&d.image));
}
