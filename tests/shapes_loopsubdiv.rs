//! loopsubdiv: pbrt-v3's Loop subdivision, counted as mesh triangles.

use bicluster::diag::{Diagnostics, FileLoc};
use bicluster::geometry::Mat4;
use bicluster::parse::{ParamValues, RawParam};
use bicluster::scene::shapes::{create_shape, ShapeContext, ShapeMesh};
use bicluster::scene::ParamSet;

fn loc() -> FileLoc {
    FileLoc::new("s.pbrt".into(), 2, 1)
}

fn subdiv(p: &[[f32; 3]], idx: &[u32], levels: Option<i32>) -> bicluster::diag::Result<ShapeMesh> {
    let mut raw = vec![
        RawParam {
            ty: "point3".into(),
            name: "P".into(),
            values: ParamValues::Numbers(p.iter().flatten().map(|&x| x as f64).collect()),
            loc: loc(),
        },
        RawParam { ty: "integer".into(), name: "indices".into(), values: ParamValues::Numbers(idx.iter().map(|&i| i as f64).collect()), loc: loc() },
    ];
    if let Some(l) = levels {
        raw.push(RawParam { ty: "integer".into(), name: "levels".into(), values: ParamValues::Numbers(vec![l as f64]), loc: loc() });
    }
    let mut d = Diagnostics::default();
    let ps = ParamSet::from_raw(raw, Some(loc()), &mut d).unwrap();
    let ctx = ShapeContext { object_to_world: Mat4::IDENTITY, reverse_orientation: false, search_dirs: vec![], loc: loc() };
    create_shape("loopsubdiv", &ps, &ctx, &mut d).map(|s| s.unwrap())
}

fn icosahedron() -> (Vec<[f32; 3]>, Vec<u32>) {
    let t = (1.0 + 5f32.sqrt()) / 2.0;
    let p = vec![
        [-1.0, t, 0.0], [1.0, t, 0.0], [-1.0, -t, 0.0], [1.0, -t, 0.0],
        [0.0, -1.0, t], [0.0, 1.0, t], [0.0, -1.0, -t], [0.0, 1.0, -t],
        [t, 0.0, -1.0], [t, 0.0, 1.0], [-t, 0.0, -1.0], [-t, 0.0, 1.0],
    ];
    let f = vec![
        0, 11, 5, 0, 5, 1, 0, 1, 7, 0, 7, 10, 0, 10, 11, 1, 5, 9, 5, 11, 4, 11, 10, 2, 10, 7, 6, 7, 1, 8,
        3, 9, 4, 3, 4, 2, 3, 2, 6, 3, 6, 8, 3, 8, 9, 4, 9, 5, 2, 4, 11, 6, 2, 10, 8, 6, 7, 9, 8, 1,
    ];
    (p, f)
}

/// A closed icosahedron refines to a near-sphere: 20 * 4^levels triangles, all vertices at
/// almost the same radius, normals along the radius and all on one side. Tolerances: the
/// Loop limit of an icosahedron deviates from a sphere by a few percent (valence-5
/// vertices everywhere), so 5% radius spread and 0.95 cosine are loose but still catch a
/// wrong stencil (which breaks symmetry by far more).
#[test]
fn icosahedron_refines_to_a_near_sphere() {
    let (p, f) = icosahedron();
    for levels in 0..=3 {
        let s = subdiv(&p, &f, Some(levels)).unwrap();
        let n_tris = 20 * 4usize.pow(levels as u32);
        assert_eq!(s.mesh.indices.len(), n_tris);
        assert_eq!(s.triangles_read, n_tris as u64);
        assert_eq!(s.degenerate, 0);
        let r: Vec<f32> = s.mesh.p.iter().map(|q| q.length()).collect();
        let (lo, hi) = r.iter().fold((f32::MAX, 0.0f32), |(a, b), &x| (a.min(x), b.max(x)));
        assert!(hi / lo < 1.05, "levels {}: radius {}..{}", levels, lo, hi);
        let n = s.mesh.n.as_ref().unwrap();
        let signs: Vec<f32> = s.mesh.p.iter().zip(n).map(|(q, m)| q.normalize().dot(*m)).collect();
        assert!(signs.iter().all(|c| c.abs() > 0.95), "normals along the radius");
        assert!(signs.iter().all(|c| c.signum() == signs[0].signum()), "normals on one side");
    }
    // Default: 3 levels.
    assert_eq!(subdiv(&p, &f, None).unwrap().mesh.indices.len(), 20 * 64);
}

/// A planar open mesh stays planar (every stencil is an affine combination), with
/// boundary rules on its rim.
#[test]
fn planar_patch_with_boundary_stays_planar() {
    let p = [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [2.0, 0.0, 0.0], [0.0, 1.0, 0.0], [1.0, 1.0, 0.0], [2.0, 1.0, 0.0]];
    let f = [0, 1, 4, 0, 4, 3, 1, 2, 5, 1, 5, 4];
    let s = subdiv(&p, &f, Some(2)).unwrap();
    assert_eq!(s.mesh.indices.len(), 4 * 16);
    assert!(s.mesh.p.iter().all(|q| q.z == 0.0 && q.x >= 0.0 && q.x <= 2.0 && q.y >= 0.0 && q.y <= 1.0));
    // Limit normals of a plane are along z (up to f32 rounding of the tangent sums).
    assert!(s.mesh.n.as_ref().unwrap().iter().all(|n| n.x.abs() < 1e-5 && n.y.abs() < 1e-5));
    // A lone triangle works too.
    let s = subdiv(&p[..3].iter().map(|q| [q[0], q[1] + q[0] * q[0], 0.0]).collect::<Vec<_>>(), &[0, 1, 2], Some(1)).unwrap();
    assert_eq!(s.mesh.indices.len(), 4);
}

#[test]
fn bad_topology_is_a_located_error() {
    let p = [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [1.0, 1.0, 1.0]];
    // Three faces on edge 0-1.
    let e = subdiv(&p, &[0, 1, 2, 1, 0, 3, 0, 1, 4], Some(1)).unwrap_err();
    assert_eq!(e.loc, Some(loc()));
    // Two faces wound the same way along 0-1.
    assert!(subdiv(&p, &[0, 1, 2, 0, 1, 3], Some(1)).unwrap_err().message.contains("wound"));
    // Repeated corner, index out of range, absurd level count.
    assert!(subdiv(&p, &[0, 0, 2], Some(1)).is_err());
    assert!(subdiv(&p, &[0, 1, 9], Some(1)).unwrap_err().message.contains("out of range"));
    assert!(subdiv(&p, &[0, 1, 2], Some(40)).is_err());
}
