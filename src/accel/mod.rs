//! Ray queries behind a small trait with two backends: the own BVH ([`cwbvh`]) and, with
//! the cargo feature `embree`, Intel's Embree 3 ([`embree`]); [`build`] makes the one a
//! [`Backend`] names.
//!
//! The scene's triangles are flattened into one array in the backend's order (the native
//! BVH's leaf order; Embree's: opaque triangles in mesh order, then cut-out ones); a hit
//! names the triangle by that index, and [`TriangleData`] gives what shading needs. Both
//! backends take the same rays (`geometry::shadow_ray`'s offsets, `(0, tmax)`), refuse the
//! same invalid ones (non-finite, zero direction, `tmax` not positive: no hit), honour alpha
//! cut-outs and report hits through one piece of code (`triangles.rs`).

use crate::diag::{Error, Result};
use crate::geometry::{Ray, Vec2, Vec3};
use crate::scene::Scene;
use policy::BuildQuality;
use std::ops::{Add, Mul};

mod binned;
mod bvh8;
mod collapse;
#[cfg(feature = "embree")]
pub mod embree;
mod paired;
pub mod policy;
mod triangles;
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
    /// `out[i] = self.occluded(&rays[i])` for a batch (e.g. the shadow rays of one shading
    /// node), which a backend may trace together (Embree's ray streams). Panics if the
    /// lengths differ.
    fn occluded_batch(&self, rays: &[Ray], out: &mut [bool]) {
        assert_eq!(rays.len(), out.len(), "occluded_batch: one answer per ray");
        for (r, o) in rays.iter().zip(out.iter_mut()) {
            *o = self.occluded(r);
        }
    }
    /// What `info` reports of the structure (a test's stand-in backend keeps the default).
    fn structure(&self) -> Structure {
        Structure { backend: "other", builder: String::new(), nodes: None }
    }
    /// Number of triangles.
    fn triangle_count(&self) -> usize;
    /// Vertices, material and emission of triangle `prim` (BVH order), for sampling surfaces.
    fn triangle(&self, prim: u32) -> TriangleData;
}

/// What a backend built: its name, its builder, its node count where it knows it.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Structure {
    /// `native` or `embree` (`other` for a stand-in).
    pub backend: &'static str,
    /// The native BVH's builder (`Auto` resolved), or Embree's build quality.
    pub builder: String,
    /// Nodes of the native BVH (None for Embree, which does not say).
    pub nodes: Option<usize>,
}

/// Which backend traces the rays (`--accel`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum Backend {
    /// The own BVH ([`cwbvh::CwBvhAccel`]).
    Native,
    /// Intel's Embree 3 (cargo feature `embree`).
    Embree,
    /// Embree where it is compiled in, else native.
    #[default]
    Auto,
}

/// How to get the Embree backend, for the error of a build without it.
pub const EMBREE_HOWTO: &str =
    "this bicluster was built without Embree: install Debian's libembree-dev (apt-get install -y libembree-dev) \
     and build with `cargo build --release --features embree`";

impl Backend {
    pub const NAMES: [(&'static str, Backend); 3] = [("native", Backend::Native), ("embree", Backend::Embree), ("auto", Backend::Auto)];

    /// Is the Embree backend compiled in?
    pub const EMBREE_BUILT: bool = cfg!(feature = "embree");

    /// The backend `name` names; an error for an unknown name, and for `embree` in a build
    /// without it (saying how to get it).
    pub fn from_name(name: &str) -> Result<Backend> {
        match Self::NAMES.iter().find(|(n, _)| *n == name) {
            Some((_, Backend::Embree)) if !Self::EMBREE_BUILT => Err(Error::new(format!("--accel embree: {}", EMBREE_HOWTO))),
            Some(&(_, b)) => Ok(b),
            None => Err(Error::new(format!("--accel {}: expected native, embree or auto", name))),
        }
    }

    /// [`Backend::from_name`] for clap (`--accel`).
    pub fn parse(name: &str) -> std::result::Result<Backend, String> {
        Self::from_name(name).map_err(|e| e.to_string().trim_start_matches("--accel embree: ").to_string())
    }

    pub fn name(self) -> &'static str {
        Self::NAMES.iter().find(|(_, b)| *b == self).map_or("", |(n, _)| n)
    }

    /// `Auto` resolved: Embree where it is compiled in.
    pub fn resolve(self) -> Backend {
        match self {
            Backend::Auto if Self::EMBREE_BUILT => Backend::Embree,
            Backend::Auto => Backend::Native,
            b => b,
        }
    }
}

/// Builds the backend `backend` over the scene's triangles; `quality` chooses the native
/// BVH's builder (Embree builds its own). An error where Embree is asked for and not
/// compiled in, or cannot start (an unsupported CPU).
pub fn build(scene: &Scene, backend: Backend, quality: BuildQuality) -> Result<Box<dyn Accel>> {
    match backend.resolve() {
        Backend::Native => Ok(Box::new(cwbvh::CwBvhAccel::build_with(scene, quality))),
        #[cfg(feature = "embree")]
        Backend::Embree => Ok(Box::new(embree::EmbreeAccel::build(scene)?)),
        _ => Err(Error::new(format!("--accel embree: {}", EMBREE_HOWTO))),
    }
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
