//! Ray queries behind a small trait, so that another backend (Embree, a GPU) can be added.
//!
//! The scene's triangles are flattened into one array in BVH order; a hit names the
//! triangle by that index, and [`TriangleData`] gives what shading needs.

use crate::geometry::{Ray, Vec2, Vec3};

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
