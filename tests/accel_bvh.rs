//! CwBvhAccel against brute force on a real mesh (the Stanford bunny, read through our PLY
//! code), interval edges, occlusion/closest-hit agreement and extreme scales.

use bicluster::accel::cwbvh::CwBvhAccel;
use bicluster::accel::policy::BuildQuality;
use bicluster::accel::Accel;
use bicluster::geometry::{Ray, Vec3};
use bicluster::scene::shapes::{load_ply_mesh, scene_from_meshes};
use bicluster::scene::{Mesh, Scene};
use rand::Rng;

/// The shared bunny scaled by `scale` on a floor, or `None` (a skip) without the scene pack.
fn bunny_scene(scale: f32) -> Option<Scene> {
    let bunny = bicluster::testdata::scene("bunny/geometry/bunny.ply")?;
    let mut m = load_ply_mesh(&bunny).expect("bunny loads").mesh;
    for p in &mut m.p {
        *p *= scale;
    }
    // A floor under it, so that many rays hit something large as well.
    let floor = Mesh {
        p: vec![
            Vec3::new(-0.3, 0.033, -0.3) * scale,
            Vec3::new(0.3, 0.033, -0.3) * scale,
            Vec3::new(0.3, 0.033, 0.3) * scale,
            Vec3::new(-0.3, 0.033, 0.3) * scale,
        ],
        indices: vec![[0, 1, 2], [2, 3, 0]],
        material: 1,
        ..Default::default()
    };
    Some(scene_from_meshes(vec![m, floor]))
}

/// Brute-force closest hit in f64 (Möller-Trumbore), independent of the accelerator's
/// watertight f32 test. Returns (t, smallest barycentric) so that callers can tell
/// edge-grazing hits, where f32 and f64 may legitimately disagree.
fn brute(scene: &Scene, r: &Ray) -> Option<(f64, f64)> {
    let o = r.o.as_dvec3();
    let d = r.d.as_dvec3();
    let mut best: Option<(f64, f64)> = None;
    for m in scene.meshes.iter() {
        for idx in &m.indices {
            let [a, b, c] = idx.map(|i| m.p[i as usize].as_dvec3());
            let e1 = b - a;
            let e2 = c - a;
            let pv = d.cross(e2);
            let det = e1.dot(pv);
            if det == 0.0 {
                continue;
            }
            let tv = o - a;
            let u = tv.dot(pv) / det;
            let qv = tv.cross(e1);
            let v = d.dot(qv) / det;
            let t = e2.dot(qv) / det;
            if u < 0.0 || v < 0.0 || u + v > 1.0 || !(t > 0.0) || !(t < r.tmax as f64) {
                continue;
            }
            if best.is_none_or(|(bt, _)| t < bt) {
                best = Some((t, u.min(v).min(1.0 - u - v)));
            }
        }
    }
    best
}

fn random_rays(scene: &Scene, n: usize, seed: u64) -> Vec<Ray> {
    let mut rng = bicluster::sampling::rng::Rng::new(seed, 0);
    let b = scene.bounds;
    let ext = b.diagonal();
    let mut out = Vec::with_capacity(n);
    for _ in 0..n {
        // Origins in the bounds grown by half their size; directions towards a random point
        // of the bounds, so that most rays come near geometry.
        let o = b.min - ext * 0.5 + ext * 2.0 * Vec3::new(rng.random(), rng.random(), rng.random());
        let target = b.min + ext * Vec3::new(rng.random(), rng.random(), rng.random());
        let d = (target - o).normalize();
        out.push(Ray::new(o, d));
    }
    out
}

/// Closest hits agree with brute force. Tolerance: t within 1e-4 relative (f32 against f64
/// over distances of the scene's size gives ~1e-6; 1e-4 leaves room for a 10x larger error
/// without admitting a different surface), except where the brute-force hit lies within
/// 1e-4 (barycentric) of an edge, where either answer is right; those must stay rare.
fn check_against_brute(scene: &Scene, accel: &CwBvhAccel, rays: &[Ray]) {
    let mut ambiguous = 0;
    let mut hits = 0;
    for r in rays {
        let got = accel.intersect(r).map(|h| h.t as f64);
        let want = brute(scene, r);
        match (got, want) {
            (Some(g), Some((w, _))) if (g - w).abs() <= 1e-4 * w.max(1e-30) => hits += 1,
            (None, None) => {}
            (_, Some((_, edge))) if edge < 1e-4 => ambiguous += 1,
            (g, w) => panic!("ray {:?}: accel {:?}, brute force {:?}", r, g, w),
        }
    }
    assert!(hits > rays.len() / 4, "too few hits ({}) for the test to mean much", hits);
    assert!(ambiguous * 100 < rays.len(), "{} edge-ambiguous rays of {}", ambiguous, rays.len());
}

#[test]
fn closest_hit_matches_brute_force_on_bunny() {
    let Some(scene) = bunny_scene(1.0) else { return };
    for q in [BuildQuality::Binned, BuildQuality::Fast, BuildQuality::Medium] {
        let accel = CwBvhAccel::build_with(&scene, q);
        assert_eq!(accel.triangle_count(), scene.meshes.iter().map(|m| m.indices.len()).sum::<usize>());
        check_against_brute(&scene, &accel, &random_rays(&scene, 3000, 7));
    }
}

#[test]
fn extreme_scales_match_brute_force() {
    for scale in [1e-6f32, 1e6] {
        let Some(scene) = bunny_scene(scale) else { return };
        for q in [BuildQuality::Binned, BuildQuality::Medium] {
            let accel = CwBvhAccel::build_with(&scene, q);
            check_against_brute(&scene, &accel, &random_rays(&scene, 800, 11));
        }
    }
}

/// Rays starting on the surface (offset as integrators do) towards random directions:
/// the near end of the interval matters here.
#[test]
fn surface_rays_and_interval_edges() {
    let Some(scene) = bunny_scene(1.0) else { return };
    let accel = CwBvhAccel::build(&scene);
    let mut rng = bicluster::sampling::rng::Rng::new(3, 0);
    let mut checked = 0;
    for _ in 0..4000 {
        let prim = rng.random_range(0..accel.triangle_count() as u32);
        let tri = accel.triangle(prim);
        let (u, v): (f32, f32) = (rng.random(), rng.random());
        let (u, v) = if u + v > 1.0 { (1.0 - u, 1.0 - v) } else { (u, v) };
        let p = tri.p[0] * (1.0 - u - v) + tri.p[1] * u + tri.p[2] * v;
        let w = Vec3::new(rng.random::<f32>() - 0.5, rng.random::<f32>() - 0.5, rng.random::<f32>() - 0.5).normalize();
        let o = bicluster::geometry::offset_ray_origin(p, tri.ng, w);
        let r = Ray::new(o, w);
        let hit = accel.intersect(&r);
        assert_eq!(hit.is_some(), accel.occluded(&r), "occluded disagrees with intersect");
        if let Some(h) = hit {
            checked += 1;
            assert!(h.t > 0.0 && h.ng.is_normalized() && h.ns.is_normalized());
            assert!((r.at(h.t) - h.p).length() <= 1e-4 * (1.0 + h.t), "hit point off the ray");
            // The interval is open at tmax: a segment ending exactly at the hit misses it,
            // one ulp longer finds it.
            let mut s = Ray::segment(o, w, h.t);
            assert!(accel.intersect(&s).is_none_or(|g| g.t < h.t), "hit at t == tmax was reported");
            let closer = accel.intersect(&s).is_some();
            assert_eq!(accel.occluded(&s), closer);
            s.tmax = f32::from_bits(h.t.to_bits() + 1);
            assert!(accel.occluded(&s), "hit just inside tmax missed");
        }
    }
    assert!(checked > 1000);
}

#[test]
fn degenerate_rays_miss() {
    let empty = CwBvhAccel::build(&scene_from_meshes(Vec::new()));
    assert!(empty.intersect(&Ray::new(Vec3::ZERO, Vec3::X)).is_none());
    let Some(scene) = bunny_scene(1.0) else { return };
    let accel = CwBvhAccel::build(&scene);
    let c = scene.bounds.center();
    for r in [
        Ray::new(c, Vec3::ZERO),
        Ray::new(Vec3::splat(f32::NAN), Vec3::X),
        Ray::new(c, Vec3::new(f32::NAN, 0.0, 1.0)),
        Ray::segment(c, Vec3::X, 0.0),
        Ray::segment(c, Vec3::X, -1.0),
    ] {
        assert!(accel.intersect(&r).is_none());
        assert!(!accel.occluded(&r));
    }
}

/// Axis-aligned rays (direction components exactly zero, both signs) through a box of
/// quads: every one must hit the far wall at the analytic distance.
#[test]
fn axis_aligned_rays_in_a_box() {
    let s = 1.0f32;
    let mut meshes = Vec::new();
    for axis in 0..3 {
        for side in [-1.0f32, 1.0] {
            let mut p = Vec::new();
            for (a, b) in [(-1.0, -1.0), (1.0, -1.0), (1.0, 1.0), (-1.0, 1.0)] {
                let mut v = [0.0f32; 3];
                v[axis] = side * s;
                v[(axis + 1) % 3] = a * s;
                v[(axis + 2) % 3] = b * s;
                p.push(Vec3::from(v));
            }
            meshes.push(Mesh { p, indices: vec![[0, 1, 2], [2, 3, 0]], ..Default::default() });
        }
    }
    let scene = scene_from_meshes(meshes);
    let accel = CwBvhAccel::build(&scene);
    for axis in 0..3 {
        for sign in [-1.0f32, 1.0] {
            // Zero components of both signs exercise the slab test's sign convention.
            for zero in [0.0f32, -0.0] {
                let mut d = [zero; 3];
                d[axis] = sign;
                let d = Vec3::from(d);
                for o in [Vec3::ZERO, Vec3::splat(0.3), Vec3::new(0.999, -0.999, 0.5)] {
                    let mut oo = o;
                    oo[axis] = 0.0;
                    let h = accel.intersect(&Ray::new(oo, d)).expect("box wall");
                    assert!((h.t - 1.0).abs() < 1e-6, "t = {}", h.t);
                }
            }
        }
    }
}

/// Invalid triangles that reach the accelerator (a degenerate one, a NaN vertex, an index
/// past the vertex array) are left out of the BVH; the valid ones around them, in meshes
/// before and after, are all still hit, and each hit names its own mesh and triangle.
#[test]
fn invalid_triangles_are_left_out() {
    let quad = |z: f32| vec![Vec3::new(-1.0, -1.0, z), Vec3::new(1.0, -1.0, z), Vec3::new(1.0, 1.0, z), Vec3::new(-1.0, 1.0, z)];
    let mut bad = quad(1.0);
    bad.push(Vec3::new(f32::NAN, 0.0, 1.0));
    let meshes = vec![
        Mesh { p: quad(0.0), indices: vec![[0, 1, 2], [2, 3, 0]], ..Default::default() },
        // Degenerate (repeated vertex), NaN vertex, out-of-range index, then one valid.
        Mesh { p: bad, indices: vec![[0, 0, 1], [0, 1, 4], [0, 1, 9], [0, 1, 2]], ..Default::default() },
        Mesh { p: quad(2.0), indices: vec![[0, 1, 2], [2, 3, 0]], ..Default::default() },
    ];
    let scene = scene_from_meshes(meshes);
    for q in [BuildQuality::Binned, BuildQuality::Medium] {
        let accel = CwBvhAccel::build_with(&scene, q);
        assert_eq!(accel.triangle_count(), 5, "{q:?}");
        // Down the z axis from above: z = 2 first; from below: z = 0 first.
        for (o, d, z) in [(Vec3::new(0.5, -0.2, 3.0), -Vec3::Z, 2.0), (Vec3::new(0.5, -0.2, -1.0), Vec3::Z, 0.0)] {
            let h = accel.intersect(&Ray::new(o, d)).expect("hit");
            assert!((h.p.z - z).abs() < 1e-6, "{q:?}: hit at {}", h.p);
        }
        // The valid triangle of the middle mesh (x > y half of the quad at z = 1).
        let h = accel.intersect(&Ray::segment(Vec3::new(0.5, -0.2, 1.5), Vec3::new(0.0, 0.0, -1.0), 0.9)).expect("middle mesh");
        assert!((h.p.z - 1.0).abs() < 1e-6);
        let t = accel.triangle(h.prim);
        assert_eq!((t.mesh, t.p[2]), (1, Vec3::new(1.0, 1.0, 1.0)));
    }
}
