//! Path-tracing throughput in camera samples per second on the pbrt-v3 benchmark scene
//! (cornell-box/zz-bench-path.pbrt: 128x128, 64 spp, maxdepth 5). pbrt-v3 takes 3.02 s wall
//! on 2 threads (~0.35 M camera samples/s; references/README.md).
//!
//!   cargo bench --bench path
//! BICLUSTER_BENCH_THREADS sets the thread count (default 2, as pbrt-v3's figure).

use bicluster::accel::cwbvh::CwBvhAccel;
use bicluster::cli::render::{render_scene, RenderArgs};
use bicluster::diag::Diagnostics;
use bicluster::scene::{load_scene, LoadOptions};
use criterion::{criterion_group, criterion_main, Criterion, Throughput};

fn bench(c: &mut Criterion) {
    let path = bicluster::testdata::Pack::Scenes.dir().join("cornell-box/zz-bench-path.pbrt");
    let scene = load_scene(&path, &LoadOptions::default()).expect("scene");
    let accel = CwBvhAccel::build(&scene);
    let threads: usize = std::env::var("BICLUSTER_BENCH_THREADS").ok().and_then(|v| v.parse().ok()).unwrap_or(2);
    let args = RenderArgs { scene: path, quiet: true, nthreads: threads, ..Default::default() };
    // Camera samples: the film's sample bounds (130 x 130 with the radius-1 triangle filter) x 64.
    let mut probe = scene.clone();
    let samples = render_scene(&mut probe, &accel, &args, &mut Diagnostics::new(false)).expect("render").stats.camera_samples;
    let mut g = c.benchmark_group("path");
    g.sample_size(10);
    g.throughput(Throughput::Elements(samples));
    g.bench_function("cornell-box zz-bench-path (camera samples)", |b| {
        b.iter(|| {
            let mut s = scene.clone();
            render_scene(&mut s, &accel, &args, &mut Diagnostics::new(false)).expect("render").image
        })
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
