//! PLY reading speed: the conference room's PLYs (6.4 MiB) through `load_ply_mesh`.
//! `cargo bench --bench ply`; throughput in bytes per second.

use bicluster::scene::shapes::load_ply_mesh;
use criterion::{criterion_group, criterion_main, Criterion, Throughput};

fn bench(c: &mut Criterion) {
    let dir = bicluster::testdata::Pack::Scenes.dir().join("conference/geometry");
    let files: Vec<_> = std::fs::read_dir(&dir).unwrap().map(|e| e.unwrap().path()).collect();
    let bytes: u64 = files.iter().map(|f| f.metadata().unwrap().len()).sum();
    let mut g = c.benchmark_group("ply");
    g.sample_size(20);
    g.throughput(Throughput::Bytes(bytes));
    g.bench_function("conference", |b| b.iter(|| files.iter().map(|f| load_ply_mesh(f).unwrap().mesh.indices.len()).sum::<usize>()));
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
