//! Every ray backend (`native`, and `embree` when built with `--features embree`) on the
//! cases that break ray tracers: degenerate triangles, rays along edges and through
//! vertices, zero-length, non-finite and empty rays, in single and batch queries. With the
//! feature, Embree against the native BVH on the shared scenes (hit distance, triangle,
//! barycentrics; alpha cut-outs included). Without it, `--accel embree` is a clear error.

use bicluster::accel::policy::BuildQuality;
use bicluster::accel::{build, Accel, Backend};
use bicluster::geometry::{Ray, Vec2, Vec3};
use bicluster::scene::shapes::scene_from_meshes;
use bicluster::scene::{Mesh, Scene, TexRef, Texture, UvMapping};

/// Every backend this build has, built over `scene`.
fn backends(scene: &Scene) -> Vec<(&'static str, Box<dyn Accel>)> {
    let mut v = vec![("native", build(scene, Backend::Native, BuildQuality::Auto).expect("native builds"))];
    if Backend::EMBREE_BUILT {
        v.push(("embree", build(scene, Backend::Embree, BuildQuality::Auto).expect("embree builds")));
    }
    v
}

/// A fan of 8 triangles around the origin in the z = 0 plane (a shared centre vertex and
/// shared spokes), a degenerate triangle (three collinear points), one with a repeated
/// vertex, one with a NaN vertex and one with an index out of range.
fn fan_scene() -> Scene {
    let n = 8;
    let mut p = vec![Vec3::ZERO];
    for i in 0..n {
        let a = std::f32::consts::TAU * i as f32 / n as f32;
        p.push(Vec3::new(a.cos(), a.sin(), 0.0));
    }
    let indices = (0..n).map(|i| [0, 1 + i, 1 + (i + 1) % n]).collect();
    let fan = Mesh { p, indices, ..Default::default() };
    let bad = Mesh {
        p: vec![Vec3::new(0.0, 0.0, 2.0), Vec3::new(1.0, 0.0, 2.0), Vec3::new(2.0, 0.0, 2.0), Vec3::new(0.0, 1.0, 2.0), Vec3::new(f32::NAN, 0.0, 2.0)],
        indices: vec![[0, 1, 2], [0, 0, 3], [0, 4, 3], [0, 1, 99]],
        material: 1,
        ..Default::default()
    };
    scene_from_meshes(vec![fan, bad])
}

#[test]
fn degenerate_triangles_are_left_out() {
    let scene = fan_scene();
    for (name, a) in backends(&scene) {
        assert_eq!(a.triangle_count(), 8, "{name}: only the fan's triangles are traced");
        // Straight down through the degenerate ones' plane at z = 2 onto the fan.
        for x in [0.0f32, 0.5, 1.0, 1.5] {
            let r = Ray::new(Vec3::new(x * 0.5, 0.1, 3.0), -Vec3::Z);
            let h = a.intersect(&r).unwrap_or_else(|| panic!("{name}: the fan is below ({x})"));
            assert_eq!(h.material, 0, "{name}: hit a degenerate triangle");
            assert!((h.t - 3.0).abs() < 1e-5, "{name}: t {}", h.t);
        }
    }
}

/// Rays through the fan's shared centre vertex and along its shared spokes hit (watertight
/// tests: a point shared by several triangles belongs to at least one of them).
#[test]
fn rays_through_vertices_and_edges_hit() {
    let scene = fan_scene();
    for (name, a) in backends(&scene) {
        let mut rays = vec![Ray::new(Vec3::new(0.0, 0.0, 1.0), -Vec3::Z)];
        for i in 0..8 {
            let t = std::f32::consts::TAU * i as f32 / 8.0;
            for s in [0.25f32, 0.5, 0.75] {
                // Through a point of spoke i, from above, straight and slanted.
                let q = Vec3::new(t.cos(), t.sin(), 0.0) * s;
                rays.push(Ray::new(q + Vec3::Z, -Vec3::Z));
                rays.push(Ray::new(q + Vec3::new(0.3, -0.2, 1.0), Vec3::new(-0.3, 0.2, -1.0)));
            }
        }
        let mut batch = vec![false; rays.len()];
        a.occluded_batch(&rays, &mut batch);
        for (r, b) in rays.iter().zip(&batch) {
            let h = a.intersect(r).unwrap_or_else(|| panic!("{name}: {r:?} leaks through the fan"));
            assert!((r.at(h.t).z).abs() < 1e-5, "{name}: hit off the plane");
            assert!(a.occluded(r) && *b, "{name}: {r:?} not occluded");
        }
    }
}

/// Rays in the triangles' own plane (along an edge, across the fan) and rays that start
/// or end exactly on a vertex: any answer is right, a panic or a non-finite hit is not.
#[test]
fn rays_in_the_plane_and_from_vertices_do_not_break() {
    let scene = fan_scene();
    for (name, a) in backends(&scene) {
        let rays = [
            Ray::new(Vec3::new(-2.0, 0.0, 0.0), Vec3::X),
            Ray::new(Vec3::new(-2.0, 0.3, 0.0), Vec3::X),
            Ray::new(Vec3::ZERO, Vec3::X),
            Ray::new(Vec3::ZERO, Vec3::Z),
            Ray::segment(Vec3::new(0.0, 0.0, 1.0), -Vec3::Z, 1.0),
            Ray::new(Vec3::new(1.0, 0.0, 0.0), Vec3::new(-1.0, 0.0, 0.0)),
        ];
        let mut batch = vec![false; rays.len()];
        a.occluded_batch(&rays, &mut batch);
        for (r, b) in rays.iter().zip(&batch) {
            if let Some(h) = a.intersect(r) {
                assert!(h.t > 0.0 && h.t.is_finite() && h.p.is_finite() && h.ng.is_finite(), "{name}: {r:?} gave {h:?}");
            }
            assert_eq!(a.occluded(r), *b, "{name}: batch and single ray disagree on {r:?}");
        }
    }
}

/// Zero-length, non-finite and empty rays are refused (no hit, not occluded), single and in
/// a batch among valid ones; an empty scene hits nothing.
#[test]
fn invalid_rays_are_refused() {
    let scene = fan_scene();
    let c = Vec3::new(0.1, 0.1, 1.0);
    let bad = [
        Ray::new(c, Vec3::ZERO),
        Ray::new(Vec3::splat(f32::NAN), -Vec3::Z),
        Ray::new(c, Vec3::new(f32::NAN, 0.0, -1.0)),
        Ray::new(Vec3::new(f32::INFINITY, 0.0, 1.0), -Vec3::Z),
        Ray::new(c, Vec3::new(0.0, f32::NEG_INFINITY, -1.0)),
        Ray::segment(c, -Vec3::Z, 0.0),
        Ray::segment(c, -Vec3::Z, -1.0),
        Ray::segment(c, -Vec3::Z, f32::NAN),
    ];
    let good = Ray::new(c, -Vec3::Z);
    for (name, a) in backends(&scene) {
        for r in &bad {
            assert!(a.intersect(r).is_none(), "{name}: {r:?} hit");
            assert!(!a.occluded(r), "{name}: {r:?} occluded");
        }
        let rays: Vec<Ray> = bad.iter().flat_map(|r| [*r, good]).collect();
        let mut out = vec![true; rays.len()];
        a.occluded_batch(&rays, &mut out);
        for (i, o) in out.iter().enumerate() {
            assert_eq!(*o, i % 2 == 1, "{name}: batch entry {i}");
        }
    }
    for (name, a) in backends(&scene_from_meshes(Vec::new())) {
        assert!(a.intersect(&good).is_none() && !a.occluded(&good), "{name}: the empty scene hit");
        let mut out = [true; 3];
        a.occluded_batch(&[good; 3], &mut out);
        assert_eq!(out, [false; 3], "{name}");
    }
}

/// The interval is open at both ends on every backend: a segment ending exactly at the
/// surface misses it, one ulp longer hits it.
#[test]
fn the_interval_is_open_at_tmax() {
    let scene = fan_scene();
    for (name, a) in backends(&scene) {
        for z in [1.0f32, 3.0, 0.37] {
            let o = Vec3::new(0.2, 0.1, z);
            let h = a.intersect(&Ray::new(o, -Vec3::Z)).expect("the fan is below");
            let s = Ray::segment(o, -Vec3::Z, h.t);
            assert!(!a.occluded(&s) && a.intersect(&s).is_none(), "{name}: hit at t == tmax (z {z})");
            let s = Ray::segment(o, -Vec3::Z, h.t.next_up());
            assert!(a.occluded(&s), "{name}: hit just inside tmax missed (z {z})");
        }
    }
}

/// Alpha cut-outs on every backend: a checkerboard of holes in a quad over a solid one.
#[test]
fn alpha_cut_outs_on_every_backend() {
    let quad = |z: f32, material: u32| Mesh {
        p: vec![Vec3::new(0.0, 0.0, z), Vec3::new(2.0, 0.0, z), Vec3::new(2.0, 2.0, z), Vec3::new(0.0, 2.0, z)],
        uv: Some(vec![Vec2::new(0.0, 0.0), Vec2::new(2.0, 0.0), Vec2::new(2.0, 2.0), Vec2::new(0.0, 2.0)]),
        indices: vec![[0, 1, 2], [0, 2, 3]],
        material,
        ..Default::default()
    };
    let mut front = quad(1.0, 1);
    front.alpha = Some(0);
    let mut scene = scene_from_meshes(vec![front, quad(0.0, 2)]);
    scene.float_textures =
        vec![Texture::Checkerboard { tex1: TexRef::Constant(0.0), tex2: TexRef::Constant(1.0), mapping: UvMapping::default() }];
    for (name, a) in backends(&scene) {
        let mut rays = Vec::new();
        for i in 0..20 {
            for j in 0..20 {
                let (x, y) = (0.05 + 0.1 * i as f32, 0.05 + 0.1 * j as f32);
                let hole = (x.floor() as i32 + y.floor() as i32) % 2 == 0;
                let r = Ray::new(Vec3::new(x, y, 5.0), -Vec3::Z);
                assert_eq!(a.intersect(&r).map(|h| h.material), Some(if hole { 2 } else { 1 }), "{name} at ({x}, {y})");
                let s = Ray::segment(Vec3::new(x, y, 5.0), -Vec3::Z, 4.5);
                assert_eq!(a.occluded(&s), !hole, "{name} at ({x}, {y})");
                rays.push((s, !hole));
            }
        }
        let segs: Vec<Ray> = rays.iter().map(|r| r.0).collect();
        let mut out = vec![false; segs.len()];
        a.occluded_batch(&segs, &mut out);
        assert!(rays.iter().zip(&out).all(|(r, o)| r.1 == *o), "{name}: batch disagrees");
    }
}

#[cfg(not(feature = "embree"))]
#[test]
fn embree_without_the_feature_is_a_clear_error() {
    let scene = concat!(env!("CARGO_MANIFEST_DIR"), "/pbrt-scenes/cornell-sphere.pbrt");
    for cmd in [&["render", scene, "--accel", "embree", "--quiet"][..], &["info", scene, "--accel", "embree"][..]] {
        let o = std::process::Command::new(env!("CARGO_BIN_EXE_bicluster")).args(cmd).output().unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{cmd:?}: {err}");
        assert!(err.contains("without Embree") && err.contains("apt-get install -y libembree-dev") && err.contains("--features embree"), "{cmd:?}: {err}");
    }
    assert!(build(&fan_scene(), Backend::Embree, BuildQuality::Auto).is_err());
    assert_eq!(Backend::Auto.resolve(), Backend::Native);
}

#[cfg(feature = "embree")]
mod embree_against_native {
    use super::*;
    use bicluster::accel::TriangleData;
    use bicluster::geometry::{offset_ray_origin, Frame};
    use rand::Rng;
    use rayon::prelude::*;

    /// Segments between surface points (shadow rays) and cosine rays from surface points
    /// (closest hits), as the integrators trace them.
    fn rays(a: &dyn Accel, n: usize, seed: u64) -> (Vec<Ray>, Vec<Ray>) {
        let pts = bicluster::testdata::surface_points(a, 3 * n, seed);
        let seg = pts[..2 * n]
            .chunks_exact(2)
            .map(|c| bicluster::geometry::shadow_ray(c[0].0, c[0].1, c[1].0, c[1].1))
            .collect();
        let mut rng = bicluster::sampling::rng::Rng::new(seed ^ 0x9e37, 0);
        let dirs = pts[2 * n..]
            .iter()
            .map(|&(p, n)| {
                let (u1, u2): (f32, f32) = (rng.random(), rng.random());
                let (r, phi) = (u1.sqrt(), std::f32::consts::TAU * u2);
                let d = Frame::from_normal(n).to_world(Vec3::new(r * phi.cos(), r * phi.sin(), (1.0 - u1).max(0.0).sqrt()));
                Ray::new(offset_ray_origin(p, n, d), d)
            })
            .collect();
        (seg, dirs)
    }

    fn same_triangle(a: &TriangleData, b: &TriangleData) -> bool {
        a.p == b.p && a.mesh == b.mesh
    }

    /// Disagreements between the backends on `n` segments and `n` closest-hit rays of
    /// `scene`: (occlusion answers differing, closest hits differing). Two closest hits
    /// agree when both miss, when they hit different triangles at the same place (a shared
    /// edge, coincident faces: either is right), or when they hit the same triangle at the
    /// same place: distances
    /// along the surface normal within `POS` of the coordinates' magnitude (two f32 tests of
    /// different arithmetic, Woop's shear and Plücker's edges, each a few ulps of the
    /// coordinates off: 1e-5 is about 100 ulps; along the ray that error grows as
    /// 1 / cos at grazing angles), and barycentrics within 1e-4 (a few hundred ulps of 1)
    /// plus `POS` over the triangle's smallest altitude (slivers' barycentrics are
    /// ill-conditioned). Every other field of a hit follows from the triangle, t and
    /// barycentrics through the same code on both backends (material and emission are checked
    /// equal, the geometric normal's side, turned by the shading normal, counted).
    fn disagreements(scene: &Scene, n: usize, seed: u64) -> (usize, usize) {
        const POS: f32 = 1e-5;
        let native = build(scene, Backend::Native, BuildQuality::Auto).unwrap();
        let embree = build(scene, Backend::Embree, BuildQuality::Auto).unwrap();
        assert_eq!(native.triangle_count(), embree.triangle_count());
        let (seg, dirs) = rays(&*native, n, seed);
        let mut batch = vec![false; seg.len()];
        embree.occluded_batch(&seg, &mut batch);
        let occ = seg.par_iter().zip(&batch).filter(|(r, b)| {
            let (x, y) = (native.occluded(r), embree.occluded(r));
            assert_eq!(y, **b, "embree's batch and single rays disagree on {r:?}");
            x != y
        });
        let occ = occ.count();
        let coincident = std::sync::atomic::AtomicUsize::new(0);
        let hits = dirs
            .par_iter()
            .filter(|r| match (native.intersect(r), embree.intersect(r)) {
                (None, None) => false,
                (Some(x), Some(y)) => {
                    let (tx, ty) = (native.triangle(x.prim), embree.triangle(y.prim));
                    let tol = POS * r.o.abs().max_element().max(x.p.abs().max_element());
                    let along_normal = (x.t - y.t).abs() * r.d.dot(tx.ng).abs();
                    if !same_triangle(&tx, &ty) {
                        // Two triangles at one place (a shared edge or vertex, coincident
                        // faces): either is the closest hit.
                        if along_normal <= tol && (x.t - y.t).abs() * r.d.length() <= 1e-3 * x.t * r.d.length() + tol {
                            coincident.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                            return false;
                        }
                        return true;
                    }
                    let db = (bary(&tx, x.p) - bary(&ty, y.p)).abs().max_element();
                    assert_eq!((x.material, x.area_light), (y.material, y.area_light), "{r:?}");
                    along_normal > tol || db > 1e-4 + tol / altitude(&tx) || x.ng != y.ng
                }
                _ => true,
            })
            .count();
        eprintln!("{} closest hits on different triangles at the same place (shared edges, coincident faces)", coincident.into_inner());
        (occ, hits)
    }

    /// The triangle's smallest altitude (twice its area over its longest edge).
    fn altitude(t: &TriangleData) -> f32 {
        let [a, b, c] = t.p;
        let longest = (b - a).length().max((c - b).length()).max((a - c).length());
        2.0 * t.area / longest
    }

    /// Barycentrics (b1, b2) of `p` on `t`, from areas.
    fn bary(t: &TriangleData, p: Vec3) -> Vec2 {
        let [a, b, c] = t.p;
        let n = (b - a).cross(c - a);
        let inv = 1.0 / n.length_squared();
        Vec2::new((p - a).cross(c - a).dot(n) * inv, (b - a).cross(p - a).dot(n) * inv)
    }

    /// Tolerance on disagreeing answers: rays that pass within float rounding of an edge, a
    /// segment end or a cut-out's border, where two correct f32 tests differ; measured
    /// (the eprintln) and allowed at 1 in 10^4 of the rays.
    fn check(name: &str, scene: &Scene, n: usize) {
        let (occ, hits) = disagreements(scene, n, 17);
        eprintln!("{name}: {occ} occlusion and {hits} closest-hit disagreements in {n} + {n} rays");
        assert!(occ * 10_000 <= n && hits * 10_000 <= n, "{name}: {occ} occlusion, {hits} closest-hit disagreements of {n}");
    }

    /// The FFI structs have the layouts of Debian's 3.13.5 headers (sizes and the offsets
    /// Embree reads).
    #[test]
    fn ffi_layouts_match_the_headers() {
        use bicluster::accel::embree::sys::*;
        use std::mem::{align_of, offset_of, size_of};
        assert_eq!((size_of::<RTCRay>(), align_of::<RTCRay>(), offset_of!(RTCRay, tfar)), (48, 16, 32));
        assert_eq!((size_of::<RTCHit>(), offset_of!(RTCHit, primID), offset_of!(RTCHit, geomID)), (32, 20, 24));
        assert_eq!(size_of::<RTCRayHit>(), 80);
        assert_eq!((offset_of!(RTCIntersectContext, filter), offset_of!(RTCIntersectContext, instID), size_of::<RTCIntersectContext>()), (8, 16, 24));
        assert_eq!(offset_of!(RTCFilterFunctionNArguments, N), 40);
    }

    fn load(rel: &str) -> Option<Scene> {
        let path = bicluster::testdata::scene(rel)?;
        Some(bicluster::scene::load_scene(&path, &bicluster::scene::LoadOptions::default()).expect("scene loads"))
    }

    /// 2^19 segments and 2^19 closest-hit rays a scene (2^20 rays).
    #[test]
    fn embree_matches_native_on_the_conference_room() {
        let Some(scene) = load("conference/conference.pbrt") else { return };
        check("conference", &scene, 1 << 19);
    }

    #[test]
    fn embree_matches_native_on_san_miguel() {
        let Some(scene) = load("sanmiguel/sanmiguel-staged.pbrt") else { return };
        check("sanmiguel", &scene, 1 << 19);
    }

    /// Sponza with a checkerboard cut-out on every other mesh (the pack ships no alpha
    /// textures): Embree's filter against the native alpha test.
    #[test]
    fn embree_matches_native_on_sponza_with_cut_outs() {
        let Some(mut scene) = load("sponza/sponza.pbrt") else { return };
        let id = scene.float_textures.len() as u32;
        let mapping = UvMapping { su: 8.0, sv: 8.0, ..UvMapping::default() };
        scene.float_textures.push(Texture::Checkerboard { tex1: TexRef::Constant(0.0), tex2: TexRef::Constant(1.0), mapping });
        let mut meshes = (*scene.meshes).clone();
        for m in meshes.iter_mut().step_by(2) {
            m.alpha = Some(id);
        }
        scene.meshes = meshes.into();
        check("sponza with cut-outs", &scene, 1 << 18);
    }
}
