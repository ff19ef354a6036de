//! SceneLights against closed forms. Monte Carlo estimates are accepted within 4 standard
//! errors (computed from the samples themselves: a false failure has probability ~6e-5), and
//! every test also requires the standard error to be small, so a broken estimator cannot pass
//! by being noisy.

mod vpl_common;

use bicluster::geometry::{Mat4, Rgb, Vec3};
use bicluster::lights::{LightStrategy, SceneLights};
use bicluster::scene::textures::TexImage;
use bicluster::scene::{Light, Scene};
use std::f32::consts::PI;
use std::sync::Arc;
use vpl_common::*;

/// Mean and standard error of a sample.
fn mean_se(xs: &[f64]) -> (f64, f64) {
    let n = xs.len() as f64;
    let m = xs.iter().sum::<f64>() / n;
    let v = xs.iter().map(|x| (x - m) * (x - m)).sum::<f64>() / (n - 1.0);
    (m, (v / n).sqrt())
}

fn assert_mc(name: &str, est: (f64, f64), exact: f64, max_rel_se: f64) {
    let (m, se) = est;
    eprintln!("{name}: estimate {m:.6} +- {se:.6}, exact {exact:.6}");
    assert!(se <= max_rel_se * exact.abs().max(1e-12), "{name}: standard error {se} too large");
    assert!((m - exact).abs() <= 4.0 * se + 1e-6 * exact.abs(), "{name}: {m} vs exact {exact} (se {se})");
}

/// Irradiance at `p` (normal `n`) from light `i`, one sample_li per draw (green channel).
fn irradiance_samples(lights: &SceneLights, i: u32, p: Vec3, n: Vec3, count: usize, seed: u64) -> Vec<f64> {
    let mut rng = TestRng::new(seed);
    (0..count)
        .map(|_| match lights.sample_li(i, p, rng.v2()) {
            Some(s) => (s.li.y * s.wi.dot(n).max(0.0) / s.pdf) as f64,
            None => 0.0,
        })
        .collect()
}

/// Form factor from a point to a parallel rectangle a x b with one corner above it at height h.
fn corner_form_factor(a: f64, b: f64, h: f64) -> f64 {
    let (x, y) = (a / h, b / h);
    let sx = (1.0 + x * x).sqrt();
    let sy = (1.0 + y * y).sqrt();
    (x / sx * (y / sx).atan() + y / sy * (x / sy).atan()) / (2.0 * std::f64::consts::PI)
}

fn square_light_scene(two_sided: bool) -> Scene {
    let mut s = empty_scene();
    // A floor (so the scene has bounds), and a 2x2 square light at height 1 facing down.
    add_square(&mut s, Vec3::new(0.0, 0.0, -0.01), 5.0, Vec3::Z, 0, None);
    add_square(&mut s, Vec3::new(0.0, 0.0, 1.0), 1.0, -Vec3::Z, 0, Some((Rgb::new(1.0, 2.0, 3.0), two_sided)));
    s
}

#[test]
fn square_area_light_irradiance_matches_form_factor() {
    let s = square_light_scene(false);
    let accel = BruteAccel::new(&s);
    let lights = SceneLights::new(&s, &accel, LightStrategy::Power);
    assert_eq!(lights.len(), 2, "two emitting triangles");
    // E = L * pi * F with F four corner rectangles of 1x1 at height 1; L green = 2.
    let exact = 2.0 * std::f64::consts::PI * 4.0 * corner_form_factor(1.0, 1.0, 1.0);
    let mut rng = TestRng::new(7);
    let xs: Vec<f64> = (0..200_000)
        .map(|_| {
            let (i, pmf) = lights.choose(rng.f()).unwrap();
            match lights.sample_li(i, Vec3::ZERO, rng.v2()) {
                Some(s) => (s.li.y * s.wi.z.max(0.0) / (s.pdf * pmf)) as f64,
                None => 0.0,
            }
        })
        .collect();
    assert_mc("square light E", mean_se(&xs), exact, 0.005);
    // The back of a one-sided emitter gives nothing; a two-sided one gives the same E.
    let above = irradiance_samples(&lights, 0, Vec3::new(0.0, 0.0, 2.0), -Vec3::Z, 1000, 3);
    assert!(above.iter().all(|&x| x == 0.0));
    let s2 = square_light_scene(true);
    let accel2 = BruteAccel::new(&s2);
    let l2 = SceneLights::new(&s2, &accel2, LightStrategy::Uniform);
    let mut xs = irradiance_samples(&l2, 0, Vec3::new(0.0, 0.0, 2.0), -Vec3::Z, 100_000, 4);
    xs.extend(irradiance_samples(&l2, 1, Vec3::new(0.0, 0.0, 2.0), -Vec3::Z, 100_000, 5));
    let (m, se) = mean_se(&xs);
    assert_mc("two-sided back E", (m * 2.0, se * 2.0), exact, 0.005);
}

#[test]
fn area_pdf_and_le_agree_with_hits() {
    let s = square_light_scene(false);
    let accel = BruteAccel::new(&s);
    let lights = SceneLights::new(&s, &accel, LightStrategy::Uniform);
    let mut rng = TestRng::new(11);
    let p = Vec3::new(0.3, -0.2, 0.0);
    let mut checked = 0;
    for _ in 0..2000 {
        let (i, _) = lights.choose(rng.f()).unwrap();
        let Some(ls) = lights.sample_li(i, p, rng.v2()) else { continue };
        let ray = bicluster::geometry::Ray::new(p, ls.wi);
        let hit = bicluster::accel::Accel::intersect(&accel, &ray).expect("ray toward a light sample hits it");
        assert!((hit.t - ls.dist).abs() < 1e-4 * ls.dist);
        // The hit may be on the other triangle of the square when the sample is on the diagonal.
        if lights.light_of_area_hit(&hit) != i {
            continue;
        }
        let pdf = lights.pdf_li_area(p, &hit);
        // Same formula from a re-intersected point: float error only.
        assert!((pdf - ls.pdf).abs() <= 1e-3 * ls.pdf, "pdf {pdf} vs {}", ls.pdf);
        assert_eq!(lights.le_area(&hit, -ls.wi), ls.li);
        assert_eq!(lights.le_area(&hit, ls.wi), Rgb::ZERO, "one-sided: nothing toward the back");
        checked += 1;
    }
    assert!(checked > 1900);
}

#[test]
fn point_spot_distant_irradiance() {
    let mut s = empty_scene();
    add_square(&mut s, Vec3::ZERO, 1.0, Vec3::Z, 0, None);
    let i = Rgb::new(3.0, 5.0, 7.0);
    s.lights.push(Light::Point { pos: Vec3::new(0.0, 0.0, 2.0), intensity: i });
    // Spot pointing down: total width 30 degrees, falloff from 20.
    let (ct, cs) = (30f32.to_radians().cos(), 20f32.to_radians().cos());
    s.lights.push(Light::Spot { pos: Vec3::new(0.0, 0.0, 2.0), dir: -Vec3::Z, intensity: i, cos_total_width: ct, cos_falloff_start: cs });
    let wd = Vec3::new(1.0, 0.0, 1.0).normalize();
    s.lights.push(Light::Distant { dir_to_light: wd, radiance: i });
    let accel = BruteAccel::new(&s);
    let lights = SceneLights::new(&s, &accel, LightStrategy::Power);
    let n = Vec3::Z;
    let e = |light: u32, p: Vec3| irradiance_samples(&lights, light, p, n, 1, 1)[0];
    // Point: I cos / r^2 at a point off-axis.
    let p = Vec3::new(0.5, 0.0, 0.0);
    let r2 = 4.25f64;
    let exact = 5.0 * (2.0 / r2.sqrt()) / r2;
    assert!((e(0, p) - exact).abs() < 1e-5 * exact);
    // Spot on the axis: full intensity; at 25 degrees: delta^4; beyond 30: nothing.
    assert!((e(1, Vec3::ZERO) - 5.0 / 4.0).abs() < 1e-5);
    let x25 = 2.0 * 25f32.to_radians().tan();
    let c25 = 25f64.to_radians().cos();
    let delta = (c25 - ct as f64) / (cs as f64 - ct as f64);
    let d2 = 4.0 + (x25 as f64).powi(2);
    let exact = 5.0 * delta.powi(4) * c25 / d2;
    assert!((e(1, Vec3::new(x25, 0.0, 0.0)) - exact).abs() < 1e-4 * exact, "{} vs {exact}", e(1, Vec3::new(x25, 0.0, 0.0)));
    assert_eq!(e(1, Vec3::new(2.0, 0.0, 0.0)), 0.0);
    // Distant: L cos.
    assert!((e(2, Vec3::ZERO) - 5.0 * std::f64::consts::FRAC_1_SQRT_2).abs() < 1e-5);
    let ls = lights.sample_li(2, Vec3::ZERO, TestRng::new(1).v2()).unwrap();
    assert!(ls.is_delta && ls.dist.is_infinite());
    // Powers: 4 pi I, exact spot integral, pi r^2 L.
    assert!((lights.power(0).y - 4.0 * PI * 5.0).abs() < 1e-3);
    let spot = 2.0 * PI * 5.0 * ((1.0 - cs) + (cs - ct) / 5.0);
    assert!((lights.power(1).y - spot).abs() < 1e-4 * spot);
}

#[test]
fn constant_environment_gives_pi_l() {
    let mut s = empty_scene();
    add_square(&mut s, Vec3::ZERO, 1.0, Vec3::Z, 0, None);
    s.lights.push(Light::Infinite { radiance: Rgb::splat(0.7), map: None, light_to_world: Mat4::IDENTITY });
    let accel = BruteAccel::new(&s);
    let lights = SceneLights::new(&s, &accel, LightStrategy::Power);
    let xs = irradiance_samples(&lights, 0, Vec3::ZERO, Vec3::Z, 200_000, 9);
    assert_mc("constant env E", mean_se(&xs), 0.7 * std::f64::consts::PI, 0.005);
    assert_eq!(lights.le_escape(Vec3::X), Rgb::splat(0.7));
    assert!((lights.pdf_li_escape(Vec3::Y) - 1.0 / (4.0 * PI)).abs() < 1e-7);
}

fn env_scene() -> Scene {
    let mut s = empty_scene();
    add_square(&mut s, Vec3::ZERO, 1.0, Vec3::Z, 0, None);
    let (w, h) = (16u32, 8u32);
    let texels = (0..w * h)
        .map(|k| {
            let (u, v) = (k % w, k / w);
            // A bright patch plus a dim gradient: importance sampling matters.
            let bright = if (3..6).contains(&u) && (1..3).contains(&v) { 20.0 } else { 0.0 };
            Rgb::new(0.1 + 0.05 * u as f32, 0.2 + bright, 0.05 * v as f32)
        })
        .collect();
    let map = Arc::new(TexImage { width: w, height: h, texels });
    let l2w = Mat4::from_rotation_x(-PI / 2.0) * Mat4::from_rotation_z(0.4);
    s.lights.push(Light::Infinite { radiance: Rgb::splat(1.5), map: Some(map), light_to_world: l2w });
    s
}

#[test]
fn environment_map_importance_sampling_is_unbiased_and_consistent() {
    let s = env_scene();
    let accel = BruteAccel::new(&s);
    let lights = SceneLights::new(&s, &accel, LightStrategy::Power);
    let n = Vec3::new(0.2, 0.3, 1.0).normalize();
    let is = mean_se(&irradiance_samples(&lights, 0, Vec3::ZERO, n, 200_000, 21));
    // Brute force: uniform directions, Le from le_escape.
    let mut rng = TestRng::new(22);
    let us: Vec<f64> = (0..400_000)
        .map(|_| {
            let u = rng.v2();
            let z = 1.0 - 2.0 * u.x;
            let r = (1.0 - z * z).max(0.0).sqrt();
            let w = Vec3::new(r * (2.0 * PI * u.y).cos(), r * (2.0 * PI * u.y).sin(), z);
            (lights.le_escape(w).y * w.dot(n).max(0.0) * 4.0 * PI) as f64
        })
        .collect();
    let us = mean_se(&us);
    let se = (is.1 * is.1 + us.1 * us.1).sqrt();
    eprintln!("env E: importance {:.5} +- {:.5}, uniform {:.5} +- {:.5}", is.0, is.1, us.0, us.1);
    assert!(is.1 < 0.01 * is.0 && us.1 < 0.01 * us.0);
    assert!((is.0 - us.0).abs() <= 4.0 * se, "importance-sampled and uniform estimates differ");
    // pdf consistency: pdf_li_escape (single infinite light: pmf 1) equals the sample's pdf.
    let mut rng = TestRng::new(23);
    let mut mismatched = 0;
    for _ in 0..10_000 {
        let ls = lights.sample_li(0, Vec3::ZERO, rng.v2()).unwrap();
        let pe = lights.pdf_li_escape(ls.wi);
        if (pe - ls.pdf).abs() > 1e-3 * ls.pdf {
            mismatched += 1;
        }
        assert_eq!(lights.le_escape(ls.wi), ls.li);
    }
    // A direction on a cell border may round into the neighbouring cell: allow a few.
    assert!(mismatched < 50, "{mismatched} pdf mismatches");
}

fn all_lights_scene() -> Scene {
    let mut s = empty_scene();
    add_square(&mut s, Vec3::ZERO, 2.0, Vec3::Z, 0, None);
    add_square(&mut s, Vec3::new(0.0, 0.0, 1.5), 0.5, -Vec3::Z, 0, Some((Rgb::new(4.0, 3.0, 2.0), false)));
    add_mesh(
        &mut s,
        vec![Vec3::new(1.0, 1.0, 0.5), Vec3::new(1.5, 1.0, 0.5), Vec3::new(1.0, 1.5, 0.9)],
        vec![[0, 1, 2]],
        0,
        Some((Rgb::new(1.0, 1.0, 5.0), true)),
    );
    s.lights.push(Light::Point { pos: Vec3::new(0.0, 0.0, 1.0), intensity: Rgb::new(1.0, 2.0, 1.0) });
    let (ct, cs) = (40f32.to_radians().cos(), 10f32.to_radians().cos());
    s.lights.push(Light::Spot { pos: Vec3::new(0.5, 0.0, 1.0), dir: Vec3::new(0.1, 0.2, -1.0), intensity: Rgb::new(2.0, 1.0, 1.0), cos_total_width: ct, cos_falloff_start: cs });
    s.lights.push(Light::Distant { dir_to_light: Vec3::new(0.3, 0.1, 1.0).normalize(), radiance: Rgb::new(0.2, 0.3, 0.1) });
    s.lights.push(Light::Infinite { radiance: Rgb::new(0.01, 0.02, 0.03), map: None, light_to_world: Mat4::IDENTITY });
    s
}

#[test]
fn sample_le_emits_total_power() {
    for strategy in [LightStrategy::Uniform, LightStrategy::Power] {
        let s = all_lights_scene();
        let accel = BruteAccel::new(&s);
        let lights = SceneLights::new(&s, &accel, strategy);
        assert_eq!(lights.len(), 2 + 1 + 4);
        let total: Rgb = (0..lights.len() as u32).map(|i| lights.power(i)).sum();
        let mut rng = TestRng::new(31);
        let mut sums = [Vec::new(), Vec::new(), Vec::new()];
        for _ in 0..400_000 {
            let b = match lights.sample_le(rng.f(), rng.v2(), rng.v2()) {
                Some(le) => {
                    assert!((le.ray.d.length() - 1.0).abs() < 1e-4);
                    if le.n != Vec3::ZERO {
                        assert!(le.ray.d.dot(le.n) > 0.0, "emitted on the emitting side");
                    }
                    le.beta
                }
                None => Rgb::ZERO,
            };
            for c in 0..3 {
                sums[c].push(b[c] as f64);
            }
        }
        for c in 0..3 {
            assert_mc(&format!("{strategy:?} flux channel {c}"), mean_se(&sums[c]), total[c] as f64, 0.01);
        }
    }
}

#[test]
fn no_lights_is_empty_and_safe() {
    let mut s = empty_scene();
    add_square(&mut s, Vec3::ZERO, 1.0, Vec3::Z, 0, None);
    let accel = BruteAccel::new(&s);
    let lights = SceneLights::new(&s, &accel, LightStrategy::Power);
    assert!(lights.is_empty());
    assert!(lights.choose(0.5).is_none());
    assert!(lights.sample_le(0.5, TestRng::new(1).v2(), TestRng::new(2).v2()).is_none());
    assert_eq!(lights.le_escape(Vec3::Z), Rgb::ZERO);
}
