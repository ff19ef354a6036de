//! Tessellated sphere, cylinder and disk: areas against closed forms, pbrt-v3's normal
//! orientation (outward; flipped by ReverseOrientation ^ handedness), texture coordinates.

use bicluster::accel::cwbvh::CwBvhAccel;
use bicluster::accel::Accel;
use bicluster::diag::{Diagnostics, FileLoc};
use bicluster::geometry::{Mat4, Ray, Vec3};
use bicluster::parse::{ParamValues, RawParam};
use bicluster::scene::shapes::{create_shape, scene_from_meshes, ShapeContext, ShapeMesh};
use bicluster::scene::ParamSet;
use std::f32::consts::PI;

fn loc() -> FileLoc {
    FileLoc::new("test.pbrt".into(), 1, 1)
}

fn floats(list: &[(&str, f32)]) -> ParamSet {
    let raw = list
        .iter()
        .map(|(n, v)| RawParam { ty: "float".into(), name: n.to_string(), values: ParamValues::Numbers(vec![*v as f64]), loc: loc() })
        .collect();
    ParamSet::from_raw(raw, Some(loc()), &mut Diagnostics::default()).unwrap()
}

fn ctx(m: Mat4, ro: bool) -> ShapeContext {
    ShapeContext { object_to_world: m, reverse_orientation: ro, search_dirs: vec![], loc: loc() }
}

fn make(name: &str, p: &[(&str, f32)], m: Mat4, ro: bool) -> ShapeMesh {
    let ps = floats(p);
    let mut d = Diagnostics::default();
    let s = create_shape(name, &ps, &ctx(m, ro), &mut d).unwrap().unwrap();
    assert!(ps.unused().next().is_none(), "all parameters used");
    assert!(d.warnings.is_empty(), "{:?}", d.warnings);
    s
}

fn area(s: &ShapeMesh) -> f64 {
    let m = &s.mesh;
    m.indices
        .iter()
        .map(|t| {
            let [a, b, c] = t.map(|i| m.p[i as usize].as_dvec3());
            0.5 * (b - a).cross(c - a).length()
        })
        .sum()
}

/// Relative area error must stay under 0.5% (the tessellation budget the builder relies on
/// for emitted power); the tessellation aims at 0.2%.
fn check_area(s: &ShapeMesh, want: f64, what: &str) {
    let got = area(s);
    assert!(((got - want) / want).abs() < 0.005, "{}: area {} vs {}", what, got, want);
    assert_eq!(s.degenerate, 0, "{}: quadric grids make no degenerate triangles", what);
    assert_eq!(s.triangles_read, 0);
    assert!(s.is_quadric);
}

#[test]
fn sphere_areas() {
    for &(r, z0, z1, ph) in &[
        (1.0f32, -1.0f32, 1.0f32, 360.0f32),
        (0.25, -0.25, 0.25, 360.0),
        (3.0, -3.0, 3.0, 90.0),
        (2.0, -0.5, 1.5, 360.0),
        (2.0, 1.5, -0.5, 200.0), // zmin > zmax: pbrt-v3 sorts them
        (1.0, -5.0, 0.2, 45.0),  // clamped to the sphere
        (1e-5, -1e-5, 1e-5, 360.0),
        (1e5, 0.0, 1e5, 360.0),
        (1.0, 0.99, 1.0, 360.0), // a small cap
    ] {
        let s = make("sphere", &[("radius", r), ("zmin", z0), ("zmax", z1), ("phimax", ph)], Mat4::IDENTITY, false);
        let (lo, hi) = (z0.min(z1).clamp(-r, r) as f64, z0.max(z1).clamp(-r, r) as f64);
        check_area(&s, (ph as f64).to_radians() * r as f64 * (hi - lo), &format!("sphere {r} {z0} {z1} {ph}"));
    }
    // Defaults: the unit sphere.
    let s = make("sphere", &[], Mat4::IDENTITY, false);
    check_area(&s, 4.0 * std::f64::consts::PI, "default sphere");
}

#[test]
fn cylinder_and_disk_areas() {
    for &(r, z0, z1, ph) in &[(1.0f32, -1.0f32, 1.0f32, 360.0f32), (0.5, 0.0, 3.0, 270.0), (2.0, 1.0, -1.0, 10.0), (1e4, 0.0, 1.0, 360.0)] {
        let s = make("cylinder", &[("radius", r), ("zmin", z0), ("zmax", z1), ("phimax", ph)], Mat4::IDENTITY, false);
        check_area(&s, (ph as f64).to_radians() * r as f64 * (z1 - z0).abs() as f64, &format!("cylinder {r} {z0} {z1} {ph}"));
    }
    for &(h, r, ri, ph) in &[(0.0f32, 1.0f32, 0.0f32, 360.0f32), (2.0, 0.25, 0.0, 360.0), (0.0, 3.0, 1.0, 360.0), (-1.0, 2.0, 1.5, 120.0), (0.0, 1.0, 0.0, 30.0)] {
        let s = make("disk", &[("height", h), ("radius", r), ("innerradius", ri), ("phimax", ph)], Mat4::IDENTITY, false);
        check_area(&s, (ph as f64).to_radians() * 0.5 * ((r * r - ri * ri) as f64), &format!("disk {h} {r} {ri} {ph}"));
        assert!(s.mesh.p.iter().all(|p| p.z == h), "disk lies at its height");
    }
}

/// Hit from a ray fired at `target` from `from`, through an accelerator over `s` alone.
fn hit(s: &ShapeMesh, from: Vec3, target: Vec3) -> bicluster::accel::Hit {
    let scene = scene_from_meshes(vec![s.mesh.clone()]);
    let a = CwBvhAccel::build(&scene);
    a.intersect(&Ray::new(from, (target - from).normalize())).expect("hit")
}

#[test]
fn sphere_orientation_follows_pbrt() {
    let from = Vec3::new(5.0, 0.3, 0.2);
    // Outward (pbrt-v3: dp/du x dp/dv), shading normal on the same side.
    let s = make("sphere", &[], Mat4::IDENTITY, false);
    let h = hit(&s, from, Vec3::ZERO);
    assert!(h.ng.dot(h.p) > 0.9 && h.ns.dot(h.p) > 0.99, "{:?}", h);
    // The shading normal is the smooth sphere normal, the flat facet's normal is close.
    assert!((h.ns - h.p.normalize()).length() < 1e-3);
    // ReverseOrientation: inward.
    let s = make("sphere", &[], Mat4::IDENTITY, true);
    let h = hit(&s, from, Vec3::ZERO);
    assert!(h.ng.dot(h.p) < -0.9 && h.ns.dot(h.p) < -0.99);
    // A mirroring transform: pbrt-v3 flips the quadric's normal by RO ^ handedness after
    // computing it in object space, so a mirrored sphere points inward...
    let mirror = Mat4::from_scale(Vec3::new(-1.0, 1.0, 1.0));
    let s = make("sphere", &[], mirror, false);
    let h = hit(&s, from, Vec3::ZERO);
    assert!(h.ng.dot(h.p) < -0.9 && h.ns.dot(h.p) < -0.99, "{:?}", h);
    assert!(s.mesh.flip_normal);
    // ... and a mirrored, reversed one outward.
    let s = make("sphere", &[], mirror, true);
    let h = hit(&s, from, Vec3::ZERO);
    assert!(h.ng.dot(h.p) > 0.9 && h.ns.dot(h.p) > 0.99);
}

#[test]
fn cylinder_and_disk_orientation() {
    let s = make("cylinder", &[], Mat4::IDENTITY, false);
    let h = hit(&s, Vec3::new(0.2, 4.0, 0.1), Vec3::new(0.0, 0.0, 0.1));
    let radial = Vec3::new(h.p.x, h.p.y, 0.0).normalize();
    assert!(h.ng.dot(radial) > 0.99 && h.ns.dot(radial) > 0.999);
    let s = make("cylinder", &[], Mat4::IDENTITY, true);
    let h = hit(&s, Vec3::new(0.2, 4.0, 0.1), Vec3::new(0.0, 0.0, 0.1));
    assert!(h.ng.dot(Vec3::new(h.p.x, h.p.y, 0.0)) < 0.0);
    // pbrt-v3's disk: dp/du x dp/dv = +z in object space.
    let s = make("disk", &[], Mat4::IDENTITY, false);
    assert!(s.mesh.n.is_none(), "flat: no shading normals");
    let h = hit(&s, Vec3::new(0.1, 0.2, 3.0), Vec3::new(0.1, 0.2, 0.0));
    assert!((h.ng - Vec3::Z).length() < 1e-5 && h.ns == h.ng);
    // Rotated as the bunny's light is (Rotate 90 1 0 0): +z goes to -y, facing down.
    let rot = Mat4::from_translation(Vec3::new(0.0, 2.0, 0.0)) * Mat4::from_rotation_x(PI / 2.0);
    let s = make("disk", &[("radius", 0.25)], rot, false);
    let h = hit(&s, Vec3::new(0.0, 0.0, 0.0), Vec3::new(0.01, 2.0, 0.02));
    assert!((h.ng - Vec3::new(0.0, -1.0, 0.0)).length() < 1e-5, "{:?}", h.ng);
    let s = make("disk", &[("radius", 0.25)], rot, true);
    let h = hit(&s, Vec3::new(0.0, 0.0, 0.0), Vec3::new(0.01, 2.0, 0.02));
    assert!((h.ng - Vec3::Y).length() < 1e-5);
}

/// pbrt-v3's (u, v): u = phi / phiMax, v from zmin to zmax. Tolerance 0.01: uv is
/// interpolated linearly over cells of 0.07 rad, and the angle-to-uv map is smooth.
#[test]
fn quadric_uv_parameterisation() {
    let s = make("sphere", &[("radius", 2.0), ("zmin", -1.0), ("zmax", 1.5), ("phimax", 270.0)], Mat4::IDENTITY, false);
    let (t0, t1) = ((-0.5f32).acos(), 0.75f32.acos());
    for target in [Vec3::new(1.0, 1.0, 0.3), Vec3::new(-1.0, 0.5, -0.2), Vec3::new(-0.3, -1.0, 0.5)] {
        let h = hit(&s, target.normalize() * 10.0, Vec3::ZERO);
        let phi = h.p.y.atan2(h.p.x).rem_euclid(2.0 * PI);
        let theta = (h.p.z / 2.0).acos();
        assert!((h.uv.x - phi / (1.5 * PI)).abs() < 0.01, "u {} phi {}", h.uv.x, phi);
        assert!((h.uv.y - (theta - t0) / (t1 - t0)).abs() < 0.01, "v {}", h.uv.y);
    }
    let s = make("disk", &[("radius", 2.0), ("innerradius", 1.0)], Mat4::IDENTITY, false);
    let h = hit(&s, Vec3::new(-1.2, -0.5, 1.0), Vec3::new(-1.2, -0.5, 0.0));
    let r = Vec3::new(-1.2, -0.5, 0.0).length();
    assert!((h.uv.y - (2.0 - r) / 1.0).abs() < 0.01);
    assert!((h.uv.x - (-0.5f32).atan2(-1.2).rem_euclid(2.0 * PI) / (2.0 * PI)).abs() < 0.01);
}

#[test]
fn unsupported_shapes_warn() {
    let mut d = Diagnostics::default();
    let ps = floats(&[("radius", 1.0)]);
    assert!(create_shape("hyperboloid", &ps, &ctx(Mat4::IDENTITY, false), &mut d).unwrap().is_none());
    assert_eq!(d.warnings.len(), 1);
    assert!(d.warnings[0].message.contains("not supported"));
    assert_eq!(d.warnings[0].loc, Some(loc()));
    let mut strict = Diagnostics::new(true);
    assert!(create_shape("cone", &ps, &ctx(Mat4::IDENTITY, false), &mut strict).is_err());
}
