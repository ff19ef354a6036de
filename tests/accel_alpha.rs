//! Alpha cut-outs: a hit where the mesh's alpha texture is 0 is no hit, for closest-hit and
//! occlusion alike (pbrt-v3 Triangle::Intersect / IntersectP with testAlphaTexture).

use bicluster::accel::cwbvh::CwBvhAccel;
use bicluster::accel::Accel;
use bicluster::geometry::{Ray, Vec2, Vec3};
use bicluster::scene::shapes::scene_from_meshes;
use bicluster::scene::{Mesh, TexRef, Texture, UvMapping};
use rand::Rng;

fn quad(z: f32, material: u32, uv: bool) -> Mesh {
    Mesh {
        p: vec![Vec3::new(0.0, 0.0, z), Vec3::new(2.0, 0.0, z), Vec3::new(2.0, 2.0, z), Vec3::new(0.0, 2.0, z)],
        uv: uv.then(|| vec![Vec2::new(0.0, 0.0), Vec2::new(2.0, 0.0), Vec2::new(2.0, 2.0), Vec2::new(0.0, 2.0)]),
        indices: vec![[0, 1, 2], [0, 2, 3]],
        material,
        ..Default::default()
    }
}

/// Front quad at z = 1 cut by a 2x2 checkerboard (tex1 = 0 on even cells: holes), back quad
/// at z = 0 solid. Rays come down from z = 5 over the whole square.
#[test]
fn checkerboard_cut_out() {
    let mut front = quad(1.0, 1, true);
    front.alpha = Some(0);
    let mut scene = scene_from_meshes(vec![front, quad(0.0, 2, true)]);
    scene.float_textures =
        vec![Texture::Checkerboard { tex1: TexRef::Constant(0.0), tex2: TexRef::Constant(1.0), mapping: UvMapping::default() }];
    let a = CwBvhAccel::build(&scene);
    let mut rng = bicluster::sampling::rng::Rng::new(5, 0);
    let (mut holes, mut solid) = (0, 0);
    for _ in 0..2000 {
        let (x, y): (f32, f32) = (rng.random::<f32>() * 2.0, rng.random::<f32>() * 2.0);
        // Stay clear of cell borders, where f32 uv interpolation may round either way.
        if (x - 1.0).abs() < 1e-3 || (y - 1.0).abs() < 1e-3 {
            continue;
        }
        let hole = (x.floor() as i32 + y.floor() as i32) % 2 == 0;
        let r = Ray::new(Vec3::new(x, y, 5.0), -Vec3::Z);
        let h = a.intersect(&r).expect("the back quad is solid");
        assert_eq!(h.material, if hole { 2 } else { 1 }, "at ({}, {})", x, y);
        // A segment that ends between the two quads is blocked only by the solid cells.
        let s = Ray::segment(Vec3::new(x, y, 5.0), -Vec3::Z, 4.5);
        assert_eq!(a.occluded(&s), !hole);
        if hole { holes += 1 } else { solid += 1 }
    }
    assert!(holes > 500 && solid > 500);
}

/// A constant 0 alpha removes the mesh from both queries; default uvs are used for the
/// look-up when the mesh has none.
#[test]
fn constant_zero_alpha_removes_the_mesh() {
    let mut front = quad(1.0, 1, false);
    front.alpha = Some(0);
    let mut scene = scene_from_meshes(vec![front]);
    scene.float_textures = vec![Texture::Constant(0.0)];
    let a = CwBvhAccel::build(&scene);
    let r = Ray::new(Vec3::new(0.5, 0.7, 5.0), -Vec3::Z);
    assert!(a.intersect(&r).is_none());
    assert!(!a.occluded(&r));
    // Non-zero alpha keeps it (pbrt-v3 tests == 0 only; no stochastic transparency).
    scene.float_textures = vec![Texture::Constant(0.3)];
    let a = CwBvhAccel::build(&scene);
    assert!(a.intersect(&r).is_some() && a.occluded(&r));
}
