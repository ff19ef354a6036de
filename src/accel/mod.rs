//! Ray queries behind a small trait, so that another backend (Embree, a GPU) can be added.
//!
//! The scene's triangles are flattened into one array in BVH order; a hit names the
//! triangle by that index, and [`TriangleData`] gives what shading needs.

use crate::geometry::{Ray, Vec2, Vec3};
use std::ops::{Add, Mul};

mod binned;
mod collapse;
mod paired;
pub mod policy;
mod wide;
pub mod cwbvh;

/// A closest hit with the surface data shading needs.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Hit {
    pub t: f32,
    pub p: Vec3,
    /// Geometric normal (unit), oriented as pbrt-v3 triangle.cpp orients it:
    /// normalize((p0 - p2) x (p1 - p2)), negated when `Mesh::flip_normal`
    /// (ReverseOrientation ^ handedness); when the mesh has per-vertex normals it is then
    /// turned to the side of `ns` instead.
    pub ng: Vec3,
    /// Interpolated shading normal (unit), on the same side as `ng`; `ng` when the mesh has none.
    pub ns: Vec3,
    pub uv: Vec2,
    /// dp/du and dp/dv of the triangle's parameterisation (for bump mapping).
    pub dpdu: Vec3,
    pub dpdv: Vec3,
    pub material: u32,
    /// Index into `Scene::area_lights` if the triangle emits.
    pub area_light: Option<u32>,
    /// Index of the triangle in the accelerator's (BVH-order) triangle array.
    pub prim: u32,
}

/// The query interface every integrator uses.
pub trait Accel: Send + Sync {
    /// Closest hit along `ray` in `(0, ray.tmax)`, honouring alpha cut-outs.
    fn intersect(&self, ray: &Ray) -> Option<Hit>;
    /// True if anything blocks `ray` in `(0, ray.tmax)`, honouring alpha cut-outs.
    fn occluded(&self, ray: &Ray) -> bool;
    /// Number of triangles.
    fn triangle_count(&self) -> usize;
    /// Vertices, material and emission of triangle `prim` (BVH order), for sampling surfaces.
    fn triangle(&self, prim: u32) -> TriangleData;
}

/// One triangle as stored by the accelerator.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TriangleData {
    pub p: [Vec3; 3],
    /// Shading normals per vertex, if the mesh had them.
    pub n: Option<[Vec3; 3]>,
    pub uv: [Vec2; 3],
    /// Geometric normal (unit), pbrt-v3 orientation.
    pub ng: Vec3,
    pub area: f32,
    pub material: u32,
    pub area_light: Option<u32>,
    /// Index of the mesh in `Scene::meshes`.
    pub mesh: u32,
}

/// The barycentric blend `v0 b0 + v1 b1 + v2 b2` of three vertex values: the one
/// interpolation of positions, uvs and normals over a triangle (hits and samples alike).
#[inline]
pub fn blend<T: Copy + Mul<f32, Output = T> + Add<Output = T>>(v: [T; 3], b: [f32; 3]) -> T {
    v[0] * b[0] + v[1] * b[1] + v[2] * b[2]
}

impl TriangleData {
    #[inline]
    pub fn point(&self, b: [f32; 3]) -> Vec3 {
        blend(self.p, b)
    }
    #[inline]
    pub fn uv_at(&self, b: [f32; 3]) -> Vec2 {
        blend(self.uv, b)
    }
    /// The interpolated shading normal turned to the geometric normal's side (`ng` when the
    /// mesh has no normals or they cancel): the normal a reflecting surface point uses.
    #[inline]
    pub fn shading_normal(&self, b: [f32; 3]) -> Vec3 {
        match self.n {
            Some(n) => {
                let s = blend(n, b).normalize_or(self.ng);
                if s.dot(self.ng) < 0.0 { -s } else { s }
            }
            None => self.ng,
        }
    }
    /// The side a one-sided emitter emits toward: the geometric normal turned to the
    /// interpolated shading normal's side (pbrt-v3's Triangle::Sample).
    #[inline]
    pub fn emitting_normal(&self, b: [f32; 3]) -> Vec3 {
        match self.n {
            Some(n) if blend(n, b).dot(self.ng) < 0.0 => -self.ng,
            _ => self.ng,
        }
    }
}
