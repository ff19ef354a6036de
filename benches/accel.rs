//! Ray backends side by side on the same rays: the native BVH (`CwBvhAccel`), obvhs' own
//! CWBVH traversal (a baseline) and, built with `--features embree`, Embree through the
//! backend (`EmbreeAccel`, robust as the renderer uses it) and called directly (the same
//! scene, raw `rtcOccluded1` / `rtcIntersect1` on prepared rays: the FFI and wrapping
//! overhead is the difference), plus Embree without the robust flag (its fastest).
//!
//! Scenes: the conference room and the San Miguel subset, as the renderer loads them. Rays
//! (shared/references/README.md's kinds): occlusion, 2^20 segments between random
//! area-uniform surface points (`geometry::shadow_ray`, as the integrators build them);
//! incoherent closest hit, 2^20 cosine directions from random surface points. Batches:
//! the same segments to `occluded_batch` in runs of 64 (a shading node's worth), as they
//! come and sorted by the cells of their ends (`-sorted`: nearby points to nearby points);
//! Embree's streams also flagged coherent (packets). The native backend's batch is the
//! trait's loop (a loop sorted by ray octant measured no better).
//! Also the build of each backend. Traced on 2 rayon threads; the measurement is the
//! process's CPU time (the machine is shared), so "elements/s" is rays per CPU second.
//!
//! `cargo bench --bench accel [--features embree] [-- FILTER]`.

mod common;

use bicluster::accel::cwbvh::CwBvhAccel;
use bicluster::accel::policy::BuildQuality;
use bicluster::accel::Accel;
use bicluster::geometry::{offset_ray_origin, shadow_ray, Frame, Ray, Vec3};
use bicluster::scene::Scene;
use common::{CpuTime, PROCESS_CPU};
use criterion::{criterion_group, criterion_main, BenchmarkGroup, Criterion, Throughput};
use rand::Rng;
use rayon::prelude::*;

const RAYS: usize = 1 << 20;
/// Rays a batch (`occluded_batch`).
const BATCH: usize = 64;

fn load(rel: &str) -> Scene {
    let path = bicluster::testdata::Pack::Scenes.dir().join(rel);
    bicluster::scene::load_scene(&path, &bicluster::scene::LoadOptions::default()).expect("scene loads")
}

fn occlusion_rays(a: &dyn Accel, seed: u64) -> Vec<Ray> {
    let pts = bicluster::testdata::surface_points(a, 2 * RAYS, seed);
    pts.chunks_exact(2).map(|c| shadow_ray(c[0].0, c[0].1, c[1].0, c[1].1)).collect()
}

fn incoherent_rays(a: &dyn Accel, seed: u64) -> Vec<Ray> {
    let pts = bicluster::testdata::surface_points(a, RAYS, seed);
    let mut rng = bicluster::sampling::rng::Rng::new(seed ^ 0x9e37, 0);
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

type Group<'a> = BenchmarkGroup<'a, CpuTime>;

/// Times `count(rays)` over the rays in parallel chunks.
fn rays_bench<T: Sync>(g: &mut Group, pool: &rayon::ThreadPool, name: &str, rays: &[T], f: impl Fn(&T) -> bool + Sync) {
    g.bench_function(name, |b| b.iter(|| pool.install(|| rays.par_chunks(4096).map(|ch| ch.iter().filter(|r| f(r)).count()).sum::<usize>())));
}

/// The segments sorted by the cells (16^3 over the scene) of their two ends: consecutive
/// batches then join nearby points to nearby points, as a shading node's pairs do.
fn coherent(rays: &[Ray], scene: &Scene) -> Vec<Ray> {
    let (lo, ext) = (scene.bounds.min, scene.bounds.diagonal().max(Vec3::splat(1e-30)));
    let cell = |p: Vec3| {
        let q = ((p - lo) / ext * 16.0).clamp(Vec3::ZERO, Vec3::splat(15.0));
        q.x as u32 | (q.y as u32) << 4 | (q.z as u32) << 8
    };
    let mut v = rays.to_vec();
    v.sort_by_key(|r| (cell(r.o), cell(r.o + r.d)));
    v
}

fn batch_bench(g: &mut Group, pool: &rayon::ThreadPool, name: &str, rays: &[Ray], a: &(dyn Fn(&[Ray], &mut [bool]) + Sync)) {
    g.bench_function(name, |b| {
        b.iter(|| {
            pool.install(|| {
                rays.par_chunks(4096)
                    .map(|ch| {
                        let mut out = [false; BATCH];
                        ch.chunks(BATCH)
                            .map(|c| {
                                a(c, &mut out[..c.len()]);
                                out[..c.len()].iter().filter(|&&o| o).count()
                            })
                            .sum::<usize>()
                    })
                    .sum::<usize>()
            })
        })
    });
}

/// obvhs' CWBVH (medium preset) over the same triangles, with its own traversal and
/// Möller-Trumbore test: the baseline of shared/references/README.md.
fn obvhs_baseline(g: &mut Group, pool: &rayon::ThreadPool, scene: &Scene, occ: &[Ray]) {
    let tris: Vec<obvhs::triangle::Triangle> = scene
        .meshes
        .iter()
        .flat_map(|m| m.indices.iter().map(|i| obvhs::triangle::Triangle { v0: m.p[i[0] as usize].into(), v1: m.p[i[1] as usize].into(), v2: m.p[i[2] as usize].into() }))
        .collect();
    let bvh = pool.install(|| obvhs::cwbvh::builder::build_cwbvh_from_tris(&tris, obvhs::BvhBuildParams::medium_build(), &mut Default::default()));
    let bt: Vec<_> = bvh.primitive_indices.iter().map(|&i| tris[i as usize]).collect();
    rays_bench(g, pool, "occlusion/obvhs", occ, |r| {
        let len = r.d.length();
        let ray = obvhs::ray::Ray::new(r.o.into(), (r.d / len).into(), 0.0, r.tmax * len);
        !bvh.ray_traverse_miss(ray, |ray, id| bt[id].intersect(ray))
    });
}

#[cfg(feature = "embree")]
mod raw {
    //! Embree called directly on rays converted beforehand: its own rate.
    use bicluster::accel::embree::sys::*;
    use bicluster::geometry::Ray;

    pub fn ray(r: &Ray) -> RTCRay {
        let tfar = if r.tmax.is_finite() { r.tmax.next_down() } else { r.tmax };
        RTCRay { org_x: r.o.x, org_y: r.o.y, org_z: r.o.z, tnear: f32::from_bits(1), dir_x: r.d.x, dir_y: r.d.y, dir_z: r.d.z, time: 0.0, tfar, mask: u32::MAX, id: 0, flags: 0 }
    }

    /// A scene handle that may cross threads (the bench only reads it).
    #[derive(Clone, Copy)]
    pub struct Scene(pub RTCScene);
    // SAFETY: a committed Embree scene may be traced from any thread at once.
    unsafe impl Send for Scene {}
    // SAFETY: as above.
    unsafe impl Sync for Scene {}

    pub fn occluded(s: Scene, r: &RTCRay) -> bool {
        let mut r = *r;
        let mut ctx = RTCIntersectContext::new(RTC_INTERSECT_CONTEXT_FLAG_INCOHERENT);
        // SAFETY: the scene is committed and outlives the bench; locals are valid.
        unsafe { rtcOccluded1(s.0, &mut ctx, &mut r) };
        r.tfar == f32::NEG_INFINITY
    }

    pub fn intersect(s: Scene, r: &RTCRay) -> bool {
        let mut rh = RTCRayHit { ray: *r, hit: RTCHit { geomID: RTC_INVALID_GEOMETRY_ID, instID: [RTC_INVALID_GEOMETRY_ID], ..Default::default() } };
        let mut ctx = RTCIntersectContext::new(RTC_INTERSECT_CONTEXT_FLAG_INCOHERENT);
        // SAFETY: as in `occluded`.
        unsafe { rtcIntersect1(s.0, &mut ctx, &mut rh) };
        rh.hit.geomID != RTC_INVALID_GEOMETRY_ID
    }
}

fn bench(c: &mut Criterion<CpuTime>) {
    let pool = rayon::ThreadPoolBuilder::new().num_threads(2).build().unwrap();
    for (name, file) in [("conference", "conference/conference.pbrt"), ("sanmiguel", "sanmiguel/sanmiguel-staged.pbrt")] {
        let scene = load(file);
        let mut g = c.benchmark_group(format!("build/{name}"));
        g.sample_size(10);
        g.bench_function("native", |b| b.iter(|| pool.install(|| CwBvhAccel::build_with(&scene, BuildQuality::Auto))));
        #[cfg(feature = "embree")]
        g.bench_function("embree", |b| b.iter(|| pool.install(|| bicluster::accel::embree::EmbreeAccel::build(&scene).unwrap())));
        g.finish();

        let native = pool.install(|| CwBvhAccel::build(&scene));
        let native: &dyn Accel = &native;
        let occ = occlusion_rays(native, 1);
        let sorted = coherent(&occ, &scene);
        let inc = incoherent_rays(native, 2);
        let mut g = c.benchmark_group(format!("rays/{name}"));
        g.sample_size(10);
        g.throughput(Throughput::Elements(RAYS as u64));
        rays_bench(&mut g, &pool, "occlusion/native", &occ, |r| native.occluded(r));
        rays_bench(&mut g, &pool, "closest/native", &inc, |r| native.intersect(r).is_some());
        batch_bench(&mut g, &pool, "occlusion-batch/native", &occ, &|r, o| native.occluded_batch(r, o));
        rays_bench(&mut g, &pool, "occlusion-sorted/native", &sorted, |r| native.occluded(r));
        batch_bench(&mut g, &pool, "occlusion-sorted-batch/native", &sorted, &|r, o| native.occluded_batch(r, o));
        #[cfg(feature = "embree")]
        {
            use bicluster::accel::embree::EmbreeAccel;
            let robust = EmbreeAccel::build(&scene).unwrap();
            let fast = EmbreeAccel::build_with(&scene, false).unwrap();
            let e: &dyn Accel = &robust;
            rays_bench(&mut g, &pool, "occlusion/embree", &occ, |r| e.occluded(r));
            rays_bench(&mut g, &pool, "closest/embree", &inc, |r| e.intersect(r).is_some());
            batch_bench(&mut g, &pool, "occlusion-batch/embree", &occ, &|r, o| e.occluded_batch(r, o));
            batch_bench(&mut g, &pool, "occlusion-batch-coherent/embree", &occ, &|r, o| robust.occluded_stream(r, o, true));
            rays_bench(&mut g, &pool, "occlusion-sorted/embree", &sorted, |r| e.occluded(r));
            batch_bench(&mut g, &pool, "occlusion-sorted-batch/embree", &sorted, &|r, o| e.occluded_batch(r, o));
            batch_bench(&mut g, &pool, "occlusion-sorted-batch-coherent/embree", &sorted, &|r, o| robust.occluded_stream(r, o, true));
            let (ro, ri): (Vec<_>, Vec<_>) = (occ.iter().map(raw::ray).collect(), inc.iter().map(raw::ray).collect());
            for (label, a) in [("raw-robust", &robust), ("raw-fast", &fast)] {
                let s = raw::Scene(a.raw_scene());
                rays_bench(&mut g, &pool, &format!("occlusion/embree-{label}"), &ro, |r| raw::occluded(s, r));
                rays_bench(&mut g, &pool, &format!("closest/embree-{label}"), &ri, |r| raw::intersect(s, r));
            }
        }
        obvhs_baseline(&mut g, &pool, &scene, &occ);
        g.finish();
    }
}

criterion_group! {
    name = benches;
    config = Criterion::default().with_measurement(PROCESS_CPU);
    targets = bench
}
criterion_main!(benches);
