//! trianglemesh: parameters, index validation, degenerates, transforms and pbrt-v3's
//! normal orientation rules (ReverseOrientation ^ handedness; shading normals win).

use bicluster::accel::cwbvh::CwBvhAccel;
use bicluster::accel::Accel;
use bicluster::diag::{Diagnostics, FileLoc};
use bicluster::geometry::{Mat4, Ray, Vec2, Vec3};
use bicluster::parse::{ParamValues, RawParam};
use bicluster::scene::shapes::{create_shape, scene_from_meshes, ShapeContext, ShapeMesh};
use bicluster::scene::ParamSet;

fn loc() -> FileLoc {
    FileLoc::new("m.pbrt".into(), 4, 2)
}

fn raw(ty: &str, name: &str, v: &[f64]) -> RawParam {
    RawParam { ty: ty.into(), name: name.into(), values: ParamValues::Numbers(v.to_vec()), loc: loc() }
}

const QUAD_P: [f64; 12] = [0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 1.0, 1.0, 0.0, 0.0, 1.0, 0.0];

fn mesh(params: Vec<RawParam>, m: Mat4, ro: bool) -> (bicluster::diag::Result<ShapeMesh>, Diagnostics, ParamSet) {
    let mut d = Diagnostics::default();
    let ps = ParamSet::from_raw(params, Some(loc()), &mut d).unwrap();
    let ctx = ShapeContext { object_to_world: m, reverse_orientation: ro, search_dirs: vec![], loc: loc() };
    let r = create_shape("trianglemesh", &ps, &ctx, &mut d).map(|s| s.unwrap());
    (r, d, ps)
}

fn quad(extra: Vec<RawParam>, m: Mat4, ro: bool) -> ShapeMesh {
    let mut p = vec![raw("point3", "P", &QUAD_P), raw("integer", "indices", &[0.0, 1.0, 2.0, 0.0, 2.0, 3.0])];
    p.extend(extra);
    mesh(p, m, ro).0.unwrap()
}

fn hit_from_above(s: &ShapeMesh) -> bicluster::accel::Hit {
    let a = CwBvhAccel::build(&scene_from_meshes(vec![s.mesh.clone()]));
    let c = s.mesh.p.iter().copied().sum::<Vec3>() / s.mesh.p.len() as f32;
    a.intersect(&Ray::new(c + Vec3::new(0.01, 0.02, 5.0), -Vec3::Z)).expect("hit")
}

#[test]
fn basic_mesh_and_defaults() {
    let s = quad(vec![], Mat4::IDENTITY, false);
    assert_eq!(s.mesh.indices, vec![[0, 1, 2], [0, 2, 3]]);
    assert_eq!((s.triangles_read, s.degenerate, s.is_quadric), (2, 0, false));
    assert_eq!(s.mesh.loc, Some(loc()));
    // Three vertices need no indices.
    let (r, _, _) = mesh(vec![raw("point3", "P", &QUAD_P[..9])], Mat4::IDENTITY, false);
    assert_eq!(r.unwrap().mesh.indices, vec![[0, 1, 2]]);
    // pbrt-v3's default uv (0,0), (1,0), (1,1) when none is given.
    let h = hit_from_above(&quad(vec![], Mat4::IDENTITY, false));
    assert!(h.uv.x >= 0.0 && h.uv.x <= 1.0);
}

#[test]
fn bad_indices_are_located_errors() {
    for (idx, what) in [(&[0.0, 1.0, 4.0][..], "out of range"), (&[0.0, 1.0][..], "multiple of 3"), (&[0.0, -1.0, 2.0][..], "out of range")] {
        let (r, _, _) = mesh(vec![raw("point3", "P", &QUAD_P), raw("integer", "indices", idx)], Mat4::IDENTITY, false);
        let e = r.unwrap_err();
        assert_eq!(e.loc, Some(loc()));
        assert!(e.message.contains(what), "{}", e.message);
    }
    let (r, _, _) = mesh(vec![raw("point3", "P", &QUAD_P)], Mat4::IDENTITY, false);
    assert!(r.unwrap_err().message.contains("indices"));
    let (r, _, _) = mesh(vec![raw("integer", "indices", &[0.0, 1.0, 2.0])], Mat4::IDENTITY, false);
    assert!(r.unwrap_err().message.contains("\"P\""));
}

#[test]
fn uv_st_normals_and_unused_s() {
    let uv = [0.0, 0.0, 2.0, 0.0, 2.0, 2.0, 0.0, 2.0];
    for (ty, name) in [("float", "uv"), ("point2", "uv"), ("float", "st"), ("point2", "st")] {
        let s = quad(vec![raw(ty, name, &uv)], Mat4::IDENTITY, false);
        assert_eq!(s.mesh.uv.as_ref().unwrap()[2], Vec2::new(2.0, 2.0), "{} {}", ty, name);
    }
    // Too few uvs: discarded with a warning, as pbrt-v3.
    let (r, d, _) = mesh(
        vec![raw("point3", "P", &QUAD_P), raw("integer", "indices", &[0.0, 1.0, 2.0]), raw("float", "uv", &uv[..4])],
        Mat4::IDENTITY,
        false,
    );
    assert!(r.unwrap().mesh.uv.is_none() && d.warnings.len() == 1);
    // S is not read: the builder's unused report names it.
    let (_, _, ps) = mesh(
        vec![raw("point3", "P", &QUAD_P), raw("integer", "indices", &[0.0, 1.0, 2.0]), raw("vector3", "S", &QUAD_P)],
        Mat4::IDENTITY,
        false,
    );
    let unused: Vec<_> = ps.unused().map(|p| p.name.clone()).collect();
    assert_eq!(unused, vec!["S".to_string()]);
}

#[test]
fn degenerates_dropped_and_counted() {
    let p = [0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 2.0, 0.0, 0.0, 0.0, 1.0, 0.0];
    // collinear (0,1,2), repeated (0,0,3), good (0,1,3)
    let (r, _, _) = mesh(
        vec![raw("point3", "P", &p), raw("integer", "indices", &[0.0, 1.0, 2.0, 0.0, 0.0, 3.0, 0.0, 1.0, 3.0])],
        Mat4::IDENTITY,
        false,
    );
    let s = r.unwrap();
    assert_eq!((s.triangles_read, s.degenerate), (3, 2));
    assert_eq!(s.mesh.indices, vec![[0, 1, 3]]);
    // A transform that collapses everything makes every triangle degenerate.
    let s = quad(vec![], Mat4::from_scale(Vec3::new(1.0, 0.0, 1.0)), false);
    assert_eq!((s.triangles_read, s.degenerate, s.mesh.indices.len()), (2, 2, 0));
}

/// pbrt-v3 triangle.cpp: n = normalize((p0 - p2) x (p1 - p2)), negated under
/// ReverseOrientation ^ transformSwapsHandedness. The quad is wound counter-clockwise seen
/// from +z, so its normal is +z.
#[test]
fn geometric_normal_orientation() {
    let up = |s: &ShapeMesh| hit_from_above(s).ng.z;
    assert!(up(&quad(vec![], Mat4::IDENTITY, false)) > 0.999);
    assert!(up(&quad(vec![], Mat4::IDENTITY, true)) < -0.999);
    // Mirroring in x swaps handedness: the world winding turns to -z and the flip turns it
    // back, so a mirrored mesh keeps its geometric side (pbrt-v3's rule for triangles).
    let mirror = Mat4::from_scale(Vec3::new(-1.0, 1.0, 1.0));
    let s = quad(vec![], mirror, false);
    assert!(s.mesh.flip_normal);
    assert!(up(&s) > 0.999);
    assert!(up(&quad(vec![], mirror, true)) < -0.999);
    // Translation and rotation keep it.
    let m = Mat4::from_translation(Vec3::new(3.0, -2.0, 1.0)) * Mat4::from_rotation_z(1.0);
    assert!(up(&quad(vec![], m, false)) > 0.999);
}

/// With per-vertex N, pbrt-v3 makes the geometric normal face the shading normal, and the
/// shading normal is negated by ReverseOrientation (only).
#[test]
fn shading_normals_win() {
    let down = [0.0, 0.0, -1.0].repeat(4);
    let s = quad(vec![raw("normal", "N", &down)], Mat4::IDENTITY, false);
    let h = hit_from_above(&s);
    assert!(h.ns.z < -0.999 && h.ng.z < -0.999, "{:?}", h);
    let s = quad(vec![raw("normal", "N", &down)], Mat4::IDENTITY, true);
    let h = hit_from_above(&s);
    assert!(h.ns.z > 0.999 && h.ng.z > 0.999);
    // Tilted normals are interpolated, normalised and transformed with the inverse
    // transpose: under a non-uniform scale they stay perpendicular to the scaled surface.
    let tilted = [1.0, 0.0, 1.0].repeat(4);
    let m = Mat4::from_scale(Vec3::new(2.0, 1.0, 1.0));
    let s = quad(vec![raw("normal", "N", &tilted)], m, false);
    let n = s.mesh.n.as_ref().unwrap()[0];
    assert!((n - Vec3::new(0.5, 0.0, 1.0).normalize()).length() < 1e-6, "{:?}", n);
    let h = hit_from_above(&s);
    assert!((h.ns - n).length() < 1e-5 && h.ng.z > 0.999);
    // TriangleData agrees with the hit's orientation.
    let a = CwBvhAccel::build(&scene_from_meshes(vec![quad(vec![raw("normal", "N", &down)], Mat4::IDENTITY, false).mesh]));
    for i in 0..a.triangle_count() as u32 {
        let t = a.triangle(i);
        assert!(t.ng.z < -0.999 && (t.area - 0.5).abs() < 1e-6);
    }
}
