//! VPL energy against closed forms. In a closed diffuse box of albedo ρ every photon a light
//! emits lands on a wall once before its first bounce, so the one-bounce VPL power (the flux
//! the walls reflect) is exactly ρ × the light's total flux, whatever the box's shape:
//! a point light gives ρ·4πI, a one-sided square emitter ρ·πAL.

mod vpl_common;

use bicluster::geometry::{Rgb, Vec3};
use bicluster::lights::{LightStrategy, SceneLights};
use bicluster::scene::{Light, Scene};
use bicluster::vpl::{emitter_vpls, generate, Provenance, VplMode, VplParams, VplSet};
use vpl_common::*;

const RHO: Rgb = Rgb::new(0.5, 0.7, 0.3);

fn box_scene() -> Scene {
    let mut s = empty_scene();
    let m = add_material(&mut s, RHO);
    add_box(&mut s, Vec3::new(-1.0, -2.0, 0.0), Vec3::new(3.0, 2.0, 2.5), true, m);
    s
}

fn point_box() -> (Scene, Rgb) {
    let mut s = box_scene();
    let i = Rgb::new(1.0, 2.0, 0.5);
    s.lights.push(Light::Point { pos: Vec3::new(0.3, 0.4, 1.0), intensity: i });
    (s, RHO * i * (4.0 * std::f32::consts::PI))
}

fn area_box() -> (Scene, Rgb) {
    let mut s = box_scene();
    let l = Rgb::new(3.0, 1.0, 2.0);
    let m = add_material(&mut s, Rgb::splat(0.8));
    add_square(&mut s, Vec3::new(0.5, 0.0, 2.0), 0.25, -Vec3::Z, m, Some((l, false)));
    (s, RHO * l * (std::f32::consts::PI * 0.25))
}

fn params(mode: VplMode, count: usize) -> VplParams {
    VplParams { mode, count, max_depth: 1, light_samples: 1, seed: 42, vsl_k: 8, vsl_scale: 1.0 }
}

fn rel_err(total: [f64; 3], exact: Rgb) -> f64 {
    (0..3).map(|c| (total[c] / exact[c] as f64 - 1.0).abs()).fold(0.0, f64::max)
}

#[test]
fn one_bounce_power_matches_closed_form_in_both_modes() {
    for (name, (scene, exact)) in [("point", point_box()), ("area", area_box())] {
        let accel = BruteAccel::new(&scene);
        let lights = SceneLights::new(&scene, &accel, LightStrategy::Power);
        let (sv, ss) = generate(&scene, &accel, &lights, &params(VplMode::Surface, 100_000)).unwrap();
        let (lv, ls) = generate(&scene, &accel, &lights, &params(VplMode::LightTrace, 100_000)).unwrap();
        let (es, el) = (rel_err(ss.total_power, exact), rel_err(ls.total_power, exact));
        eprintln!("{name}: exact {exact:?}; surface {:?} ({} VPLs, err {es:.4}); lighttrace {:?} ({} VPLs, err {el:.4})", ss.total_power, sv.len(), ls.total_power, lv.len());
        // The brief's 1% at 100k VPLs. Light tracing is exact here up to float sums
        // (every particle carries the same flux and hits a wall); surface sampling is
        // Monte Carlo over the walls (stratified), its error measured ~0.1-0.3%.
        assert!(es < 0.01, "{name} surface: relative error {es}");
        assert!(el < 0.01, "{name} lighttrace: relative error {el}");
        // Agreement between the modes (both within 1% of the truth, so within 2% of each other).
        assert!(rel_err(ss.total_power, Rgb::new(ls.total_power[0] as f32, ls.total_power[1] as f32, ls.total_power[2] as f32)) < 0.02);
        assert_eq!(ss.count as usize, sv.len());
        // Rays by kind: surface samples cast shadow rays, light paths closest-hit rays (one
        // per path at maxdepth 1: every particle of these lights leaves and hits a wall).
        assert!(ss.shadow_rays > 0 && ss.path_rays == 0);
        assert_eq!((ls.shadow_rays, ls.path_rays), (0, 100_000));
        assert!(sv.normal.iter().all(|n| (n.length() - 1.0).abs() < 1e-4));
        assert!(sv.radius.iter().all(|r| r.is_finite() && *r > 0.0));
        assert!(sv.power.iter().chain(&lv.power).all(|p| p.is_finite() && p.min_element() >= 0.0));
    }
}

#[test]
fn multi_bounce_light_tracing_adds_the_geometric_series() {
    // In a closed box of uniform albedo rho, bounce k reflects rho^k of the flux: the total
    // over depths 1..=D is Phi * sum rho^k. Russian roulette keeps it unbiased; with 200k
    // paths the roulette noise is ~0.3%, so 1.5% is a safe bound.
    let mut s = empty_scene();
    let m = add_material(&mut s, Rgb::splat(0.6));
    add_box(&mut s, Vec3::ZERO, Vec3::new(2.0, 1.0, 1.0), true, m);
    s.lights.push(Light::Point { pos: Vec3::new(0.5, 0.5, 0.5), intensity: Rgb::ONE });
    let accel = BruteAccel::new(&s);
    let lights = SceneLights::new(&s, &accel, LightStrategy::Power);
    let mut p = params(VplMode::LightTrace, 200_000);
    p.max_depth = 4;
    p.vsl_k = 0;
    let (_, st) = generate(&s, &accel, &lights, &p).unwrap();
    let phi = 4.0 * std::f64::consts::PI;
    let exact: f64 = (1..=4).map(|k| phi * 0.6f64.powi(k)).sum();
    let err = (st.total_power[1] / exact - 1.0).abs();
    eprintln!("multi-bounce: {} vs {exact} (err {err:.4})", st.total_power[1]);
    assert!(err < 0.015);
}

#[test]
fn same_seed_same_vpls_at_any_thread_count() {
    let (scene, _) = area_box();
    let accel = BruteAccel::new(&scene);
    let lights = SceneLights::new(&scene, &accel, LightStrategy::Power);
    let run = |threads: usize, mode: VplMode| {
        let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
        pool.install(|| generate(&scene, &accel, &lights, &params(mode, 30_000)).unwrap().0)
    };
    for mode in [VplMode::Surface, VplMode::LightTrace] {
        let a = run(1, mode);
        let b = run(2, mode);
        let c = run(3, mode);
        assert!(a == b && b == c, "{mode:?} differs between thread counts");
        let mut p = params(mode, 30_000);
        p.seed = 43;
        let d = generate(&scene, &accel, &lights, &p).unwrap().0;
        assert!(d != a, "a different seed gives different VPLs");
    }
}

#[test]
fn emitter_vpls_carry_the_light_power() {
    let (scene, _) = area_box();
    let accel = BruteAccel::new(&scene);
    let lights = SceneLights::new(&scene, &accel, LightStrategy::Power);
    let v = emitter_vpls(&lights, 10_000, 1);
    let t = v.total_power();
    // Each triangle gets its share of the 10k VPLs, each carrying the triangle's flux over
    // its count: the sum is the flux to float rounding.
    let exact = Rgb::new(3.0, 1.0, 2.0) * (std::f32::consts::PI * 0.25);
    assert!(rel_err(t, exact) < 1e-4, "{t:?} vs {exact:?}");
    assert!(v.normal.iter().all(|n| (*n - (-Vec3::Z)).length() < 1e-5));
}

#[test]
fn serialisation_round_trips_and_rejects_bad_files() {
    let (scene, _) = area_box();
    let accel = BruteAccel::new(&scene);
    let lights = SceneLights::new(&scene, &accel, LightStrategy::Power);
    let (v, _) = generate(&scene, &accel, &lights, &params(VplMode::Surface, 2000)).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("v.bin");
    let prov = Provenance { scene_hash: 42, generator: vec![("nvpls".into(), "2000".into())], emitters: 0 };
    v.save(&path, &prov).unwrap();
    let (header, back) = VplSet::load(&path).unwrap();
    assert_eq!(back, v);
    assert_eq!(header.provenance, prov);
    assert_eq!(header.count, v.len() as u64);
    assert_eq!(header.body_checksum, v.checksum());
    let bytes = std::fs::read(&path).unwrap();
    // Truncated, bad magic: errors, no panic.
    assert!(VplSet::read_from(&mut &bytes[..bytes.len() - 3]).is_err());
    let mut bad = bytes.clone();
    bad[0] = b'X';
    assert!(VplSet::read_from(&mut &bad[..]).is_err());
    assert!(VplSet::load(&dir.path().join("missing.bin")).is_err());
}
