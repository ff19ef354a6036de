//! VPL throughput on the conference room (shared/scenes/conference/conference.pbrt):
//! - `generate_surface_100k`: surface-mode VPL generation (100k samples, one shadow ray each)
//!   plus VSL radii; throughput in VPL samples per second.
//! - `shade_brute`: the exact sum, 64x40 shading points x 2000 VPLs, one shadow ray per pair
//!   with G > 0; throughput in VPL evaluations (pairs) per second. Compare the shadow-ray
//!   rate printed at the end with obvhs' 6.0 M occlusion rays/s (references/README.md).
//!
//! Run with 2 threads: `RAYON_NUM_THREADS=2 cargo bench --bench vpl`.

use bicluster::accel::cwbvh::CwBvhAccel;
use bicluster::camera::Camera;
use bicluster::film::{Film, Filter};
use bicluster::lights::{LightStrategy, SceneLights};
use bicluster::sampling::{SamplerKind, SamplerSettings};
use bicluster::scene::{load_scene, LoadOptions};
use bicluster::shading_points::CameraHits;
use bicluster::vpl::vsl::VplEval;
use bicluster::vpl::{generate, VplMode, VplParams};
use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use std::time::Instant;

fn bench(c: &mut Criterion) {
    let path = bicluster::testdata::Pack::Scenes.dir().join("conference/conference.pbrt");
    let mut scene = load_scene(&path, &LoadOptions::default()).expect("conference loads");
    let accel = CwBvhAccel::build(&scene);
    let lights = SceneLights::new(&scene, &accel, LightStrategy::Power);
    let params = |count| VplParams { mode: VplMode::Surface, count, max_depth: 1, light_samples: 1, seed: 3, vsl_k: 8, vsl_scale: 1.0 };

    let mut g = c.benchmark_group("vpl");
    g.sample_size(10);
    g.throughput(Throughput::Elements(100_000));
    g.bench_function("generate_surface_100k", |b| b.iter(|| generate(&scene, &accel, &lights, &params(100_000)).unwrap()));

    scene.film.xres = 64;
    scene.film.yres = 40;
    scene.film.crop_window = [0.0, 1.0, 0.0, 1.0];
    let film = Film::new(&scene.film, Filter::new(&scene.filter));
    let camera = Camera::new(&scene.camera, &scene.film).unwrap();
    let sampler = SamplerSettings { kind: SamplerKind::Sobol, spp: 1, seed: 0 };
    let pts = CameraHits::generate(&scene, &accel, &lights, &camera, &film, &sampler).0.points;
    let (vpls, _) = generate(&scene, &accel, &lights, &params(2000)).unwrap();
    let (_, rays) = bicluster::vpl::brute::shade(&accel, &pts, &vpls, &[], VplEval::Vsl);
    g.throughput(Throughput::Elements(rays));
    g.bench_function("shade_brute", |b| b.iter(|| bicluster::vpl::brute::shade(&accel, &pts, &vpls, &[], VplEval::Vsl)));
    g.finish();

    // A plain figure for reports: shadow rays per second over a few repetitions.
    let t = Instant::now();
    let mut total = 0;
    for _ in 0..3 {
        total += bicluster::vpl::brute::shade(&accel, &pts, &vpls, &[], VplEval::Vsl).1;
    }
    let s = t.elapsed().as_secs_f64();
    println!(
        "shade_brute: {} shading points x {} VPLs: {:.2} M shadow rays/s ({} threads)",
        pts.len(),
        vpls.len(),
        total as f64 / s / 1e6,
        rayon::current_num_threads()
    );
    // The same machine, the same moment: raw occlusion rate of 1M segments between
    // area-uniform surface points (the obvhs reference suite's kind of ray), so the ratio
    // holds even when other work shares the cores.
    use bicluster::accel::Accel;
    use rayon::prelude::*;
    let n_tri = accel.triangle_count();
    let areas: Vec<f32> = (0..n_tri as u32).map(|i| accel.triangle(i).area).collect();
    let dist = bicluster::sampling::Distribution1D::new(&areas);
    let point = |r: &mut bicluster::sampling::rng::Rng| {
        let (k, _, _) = dist.sample_discrete(r.f32());
        let t = accel.triangle(k as u32);
        (t.point(bicluster::lights::barycentrics(bicluster::sampling::warp::uniform_triangle(r.v2()))), t.ng)
    };
    let segs: Vec<bicluster::geometry::Ray> = (0..1_000_000u64)
        .map(|i| {
            let mut r = bicluster::sampling::rng::Rng::new(9, i);
            let (a, na) = point(&mut r);
            let (b, nb) = point(&mut r);
            bicluster::geometry::shadow_ray(a, na, b, nb)
        })
        .collect();
    let t = Instant::now();
    let blocked = segs.par_iter().filter(|r| accel.occluded(r)).count();
    let raw = segs.len() as f64 / t.elapsed().as_secs_f64() / 1e6;
    println!("raw occlusion: {raw:.2} M rays/s ({blocked} of {} blocked); VPL shading at {:.0}% of it", segs.len(), 100.0 * (total as f64 / s / 1e6) / raw);
}

criterion_group!(benches, bench);
criterion_main!(benches);
