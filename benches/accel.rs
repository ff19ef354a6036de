//! CwBvhAccel: build time and occlusion / incoherent closest-hit throughput on the
//! conference room and Sibenik meshes, with the rays of shared/references/README.md
//! (occlusion: segments between random area-uniform surface points; incoherent: cosine
//! directions from random surface points), traced on 2 rayon threads.
//!
//! `cargo bench --bench accel`; throughput is reported as elements (rays) per second.

use bicluster::accel::cwbvh::CwBvhAccel;
use bicluster::accel::policy::BuildQuality;
use bicluster::accel::Accel;
use bicluster::geometry::{offset_ray_origin, Frame, Ray, Vec3};
use bicluster::scene::shapes::{load_ply_mesh, scene_from_meshes};
use bicluster::scene::Scene;
use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion, Throughput};
use rand::{Rng, SeedableRng};
use rayon::prelude::*;

const RAYS: usize = 1 << 20;

fn load_dir(dir: &str) -> Scene {
    let mut paths: Vec<_> = std::fs::read_dir(bicluster::testdata::Pack::Scenes.dir().join(dir))
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "ply"))
        .collect();
    paths.sort();
    scene_from_meshes(paths.iter().map(|p| load_ply_mesh(p).unwrap().mesh).collect())
}

/// Area-uniform surface points: (point, geometric normal).
fn surface_points(a: &CwBvhAccel, n: usize, seed: u64) -> Vec<(Vec3, Vec3)> {
    let mut cdf = Vec::with_capacity(a.triangle_count());
    let mut sum = 0.0f64;
    for i in 0..a.triangle_count() as u32 {
        sum += a.triangle(i).area as f64;
        cdf.push(sum);
    }
    let mut rng = rand_pcg::Pcg64::seed_from_u64(seed);
    (0..n)
        .map(|_| {
            let x = rng.random::<f64>() * sum;
            let i = cdf.partition_point(|&c| c < x).min(cdf.len() - 1);
            let t = a.triangle(i as u32);
            let (u, v): (f32, f32) = (rng.random(), rng.random());
            let su = u.sqrt();
            let (b0, b1) = (1.0 - su, v * su);
            (t.p[0] * b0 + t.p[1] * b1 + t.p[2] * (1.0 - b0 - b1), t.ng)
        })
        .collect()
}

fn occlusion_rays(a: &CwBvhAccel, seed: u64) -> Vec<Ray> {
    let pts = surface_points(a, 2 * RAYS, seed);
    pts.chunks_exact(2)
        .map(|c| {
            let (p, np) = c[0];
            let (q, nq) = c[1];
            let o = offset_ray_origin(p, np, q - p);
            let e = offset_ray_origin(q, nq, p - q);
            Ray::segment(o, e - o, 1.0)
        })
        .collect()
}

fn incoherent_rays(a: &CwBvhAccel, seed: u64) -> Vec<Ray> {
    let pts = surface_points(a, RAYS, seed);
    let mut rng = rand_pcg::Pcg64::seed_from_u64(seed ^ 0x9e37);
    pts.iter()
        .map(|&(p, n)| {
            let (u1, u2): (f32, f32) = (rng.random(), rng.random());
            let r = u1.sqrt();
            let phi = 2.0 * std::f32::consts::PI * u2;
            let local = Vec3::new(r * phi.cos(), r * phi.sin(), (1.0 - u1).max(0.0).sqrt());
            let d = Frame::from_normal(n).to_world(local);
            Ray::new(offset_ray_origin(p, n, d), d)
        })
        .collect()
}

fn bench(c: &mut Criterion) {
    let pool = rayon::ThreadPoolBuilder::new().num_threads(2).build().unwrap();
    for (name, dir) in [("conference", "conference/geometry"), ("sibenik", "sibenik/geometry")] {
        let scene = load_dir(dir);
        let mut g = c.benchmark_group(format!("build/{}", name));
        g.sample_size(10);
        for q in [BuildQuality::Binned, BuildQuality::Paired, BuildQuality::Fast, BuildQuality::Medium] {
            g.bench_function(format!("{:?}", q), |b| b.iter(|| pool.install(|| CwBvhAccel::build_with(&scene, q))));
        }
        g.finish();
        for q in [BuildQuality::Binned, BuildQuality::Paired, BuildQuality::Fast, BuildQuality::Medium] {
            let accel = pool.install(|| CwBvhAccel::build_with(&scene, q));
            let occ = occlusion_rays(&accel, 1);
            let inc = incoherent_rays(&accel, 2);
            let mut g = c.benchmark_group(format!("rays/{}", name));
            g.sample_size(10);
            g.throughput(Throughput::Elements(RAYS as u64));
            g.bench_with_input(BenchmarkId::new("occlusion", format!("{:?}", q)), &occ, |b, rays| {
                b.iter(|| pool.install(|| rays.par_chunks(4096).map(|ch| ch.iter().filter(|r| accel.occluded(r)).count()).sum::<usize>()))
            });
            g.bench_with_input(BenchmarkId::new("incoherent", format!("{:?}", q)), &inc, |b, rays| {
                b.iter(|| {
                    pool.install(|| rays.par_chunks(4096).map(|ch| ch.iter().filter(|r| accel.intersect(r).is_some()).count()).sum::<usize>())
                })
            });
            g.finish();
        }
        // Baseline in the same run: obvhs' own CWBVH traversal and Möller-Trumbore test on
        // the same segments, so that the ratio survives a busy machine (the reference table
        // was measured on an idle one with target-cpu=native).
        let tris: Vec<obvhs::triangle::Triangle> = scene
            .meshes
            .iter()
            .flat_map(|m| {
                m.indices.iter().map(|i| obvhs::triangle::Triangle {
                    v0: m.p[i[0] as usize].into(),
                    v1: m.p[i[1] as usize].into(),
                    v2: m.p[i[2] as usize].into(),
                })
            })
            .collect();
        let bvh = pool.install(|| {
            obvhs::cwbvh::builder::build_cwbvh_from_tris(&tris, obvhs::BvhBuildParams::medium_build(), &mut Default::default())
        });
        let bt: Vec<_> = bvh.primitive_indices.iter().map(|&i| tris[i as usize]).collect();
        let accel = pool.install(|| CwBvhAccel::build(&scene));
        let occ = occlusion_rays(&accel, 1);
        let mut g = c.benchmark_group(format!("rays/{}", name));
        g.sample_size(10);
        g.throughput(Throughput::Elements(RAYS as u64));
        g.bench_with_input(BenchmarkId::new("occlusion", "obvhs-baseline"), &occ, |b, rays| {
            b.iter(|| {
                pool.install(|| {
                    rays.par_chunks(4096)
                        .map(|ch| {
                            ch.iter()
                                .filter(|r| {
                                    let len = r.d.length();
                                    let ray = obvhs::ray::Ray::new(r.o.into(), (r.d / len).into(), 0.0, r.tmax * len);
                                    !bvh.ray_traverse_miss(ray, |ray, id| bt[id].intersect(ray))
                                })
                                .count()
                        })
                        .sum::<usize>()
                })
            })
        });
        g.finish();
    }
}

criterion_group!(benches, bench);
criterion_main!(benches);
