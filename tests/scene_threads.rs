//! The scene builder's parallel stages (shape creation, instance expansion) give the same
//! scene, bit for bit, at any rayon thread count.

use bicluster::scene::{load_scene, LoadOptions, Mesh, Scene};
use std::path::Path;

/// Every float of every mesh as bits, with indices and attributes, in mesh order.
fn mesh_bits(m: &Mesh) -> Vec<u32> {
    let mut v = vec![m.p.len() as u32, m.indices.len() as u32, m.material, m.flip_normal as u32];
    v.push(m.alpha.map_or(u32::MAX, |a| a));
    v.push(m.area_light.map_or(u32::MAX, |a| a));
    v.extend(m.p.iter().flat_map(|p| p.to_array().map(f32::to_bits)));
    if let Some(n) = &m.n {
        v.push(1);
        v.extend(n.iter().flat_map(|p| p.to_array().map(f32::to_bits)));
    }
    if let Some(uv) = &m.uv {
        v.push(2);
        v.extend(uv.iter().flat_map(|p| p.to_array().map(f32::to_bits)));
    }
    v.extend(m.indices.iter().flatten());
    v
}

fn load_with(threads: usize, path: &Path) -> Scene {
    let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
    pool.install(|| load_scene(path, &LoadOptions::default()).unwrap())
}

/// `rel` in the scene pack loads to the same scene at 1, 2 and 3 threads (skipped without the pack).
fn same_at_any_thread_count(rel: &str) {
    let Some(path) = bicluster::testdata::scene(rel) else { return };
    let path = path.as_path();
    let one = load_with(1, path);
    for threads in [2, 3] {
        let s = load_with(threads, path);
        assert_eq!(s.meshes.len(), one.meshes.len(), "{} threads", threads);
        for (k, (a, b)) in s.meshes.iter().zip(one.meshes.iter()).enumerate() {
            assert!(mesh_bits(a) == mesh_bits(b), "{} threads: mesh {} differs", threads, k);
            assert_eq!(a.loc, b.loc, "{} threads: mesh {}", threads, k);
        }
        let w = |s: &Scene| s.warnings.iter().map(|w| w.to_string()).collect::<Vec<_>>();
        assert_eq!(w(&s), w(&one), "{} threads: warnings", threads);
        assert_eq!(s.bounds, one.bounds, "{} threads: bounds", threads);
    }
}

#[test]
fn sanmiguel_instances_same_at_any_thread_count() {
    // 55,263 instances of 6 objects, expanded in parallel chunks.
    same_at_any_thread_count("sanmiguel/sanmiguel-staged.pbrt");
}

#[test]
fn conference_same_at_any_thread_count() {
    same_at_any_thread_count("conference/conference.pbrt");
}

/// Prints a digest of the whole scene (for comparing two builds by hand: `--ignored --nocapture`).
#[test]
#[ignore]
fn print_scene_digest() {
    for p in ["sanmiguel/sanmiguel-staged.pbrt", "conference/conference.pbrt"] {
        let Some(path) = bicluster::testdata::scene(p) else { return };
        let s = load_with(2, &path);
        let mut h: u64 = 0xcbf29ce484222325;
        for m in s.meshes.iter() {
            for x in mesh_bits(m) {
                h = (h ^ x as u64).wrapping_mul(0x100000001b3);
            }
        }
        let w: Vec<String> = s.warnings.iter().map(|w| w.to_string()).collect();
        println!("DIGEST {} meshes {} digest {:016x} warnings {:?} counts {:?}", p, s.meshes.len(), h, w, s.counts);
    }
}
