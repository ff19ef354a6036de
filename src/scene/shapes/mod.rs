//! Shapes, all ending as world-space triangle meshes: trianglemesh, plymesh, sphere,
//! cylinder, disk and loopsubdiv. The builder calls [`create_shape`] and knows nothing of
//! the individual shapes.
//!
//! Orientation follows pbrt-v3 exactly (see [`Mesh`]): every shape produces an object-space
//! [`ObjectMesh`] whose winding gives pbrt-v3's geometric normal *before* its
//! `reverseOrientation ^ transformSwapsHandedness` flip; [`ObjectMesh::into_world`] transforms
//! it, sets `flip_normal` and drops degenerate triangles.

use super::{Mesh, ParamSet};
use crate::diag::{Diagnostics, FileLoc, Result};
use crate::geometry::{Mat3, Mat4, Vec2, Vec3};
use std::path::PathBuf;

mod loopsubdiv;
pub mod ply;
pub mod quadrics;
mod trianglemesh;

/// What a shape needs from the graphics state.
#[derive(Clone, Debug)]
pub struct ShapeContext {
    /// pbrt-v3's ObjectToWorld at the Shape directive (inside ObjectBegin: the object's space).
    pub object_to_world: Mat4,
    pub reverse_orientation: bool,
    /// Directories in which to resolve relative file names, in order (pbrt-v3's rule first:
    /// the main file's directory; then the including file's directory).
    pub search_dirs: Vec<PathBuf>,
    pub loc: FileLoc,
}

/// A created shape. `mesh.material`, `mesh.area_light` and `mesh.alpha` are left at their
/// defaults: the builder fills them (it also owns the `alpha` parameter).
#[derive(Clone, Debug, Default)]
pub struct ShapeMesh {
    pub mesh: Mesh,
    /// Triangles read from trianglemesh/plymesh/subdivision input (quads split), before
    /// dropping degenerates; 0 for quadrics (pbrt-v3 does not count them as mesh triangles).
    pub triangles_read: u64,
    pub degenerate: u64,
    /// pbrt-v3 counts one light per emitting triangle, but one per emitting quadric.
    pub is_quadric: bool,
}

/// Creates shape `name`. Unknown shape names give a located warning and `Ok(None)`.
/// May be called from several threads at once (the builder loads shapes in parallel).
pub fn create_shape(name: &str, params: &ParamSet, ctx: &ShapeContext, diags: &mut Diagnostics) -> Result<Option<ShapeMesh>> {
    let (obj, counted) = match name {
        "trianglemesh" => (trianglemesh::create(params, ctx, diags)?, true),
        "plymesh" => (ply::create(params, ctx, diags)?, true),
        "loopsubdiv" => (loopsubdiv::create(params, ctx, diags)?, true),
        "sphere" => (quadrics::sphere(params)?, false),
        "cylinder" => (quadrics::cylinder(params)?, false),
        "disk" => (quadrics::disk(params)?, false),
        "heightfield" | "nurbs" | "curve" | "hyperboloid" | "paraboloid" | "cone" => {
            // Their parameters are not ours to judge: do not report them as unused as well.
            params.mark_all_used();
            diags.warn(Some(&ctx.loc), format!("shape \"{}\" not supported, skipped", name))?;
            return Ok(None);
        }
        _ => {
            params.mark_all_used();
            diags.warn(Some(&ctx.loc), format!("unknown shape \"{}\", skipped", name))?;
            return Ok(None);
        }
    };
    let triangles_read = if counted { obj.indices.len() as u64 } else { 0 };
    let mut sm = obj.into_world(ctx);
    sm.triangles_read = triangles_read;
    sm.is_quadric = !counted;
    Ok(Some(sm))
}

/// A mesh in object space as a shape produced it.
#[derive(Clone, Debug, Default)]
pub(crate) struct ObjectMesh {
    pub p: Vec<Vec3>,
    /// Shading normals in object space, pointing as pbrt-v3's shading normal does before
    /// ReverseOrientation (the file's `N`, or the quadric's outward normal).
    pub n: Option<Vec<Vec3>>,
    pub uv: Option<Vec<Vec2>>,
    /// Indices, already checked to be in range.
    pub indices: Vec<[u32; 3]>,
    /// Quadrics: pbrt-v3 computes their normal from (dp/du x dp/dv) in object space,
    /// transforms it as a normal and then flips it by RO ^ handedness; triangles compute it
    /// from world-space edges. The two differ under a mirroring transform; a quadric
    /// therefore reverses its winding there so that the shared triangle rule reproduces it.
    pub quadric: bool,
}

/// Does the linear part of `m` change handedness (pbrt-v3's `SwapsHandedness`)?
pub(crate) fn swaps_handedness(m: &Mat4) -> bool {
    Mat3::from_mat4(*m).determinant() < 0.0
}

impl ObjectMesh {
    /// Transforms to world space and drops degenerate triangles (repeated indices,
    /// non-finite positions, zero world-space area), counting them.
    pub fn into_world(self, ctx: &ShapeContext) -> ShapeMesh {
        let m = ctx.object_to_world;
        let swaps = swaps_handedness(&m);
        let affine = m.row(3) == glam::Vec4::new(0.0, 0.0, 0.0, 1.0);
        // In place: the object-space arrays are not needed afterwards, and fresh memory is
        // costly to fault in (a large scene's shapes are a few tens of MiB).
        let mut p = self.p;
        if m != Mat4::IDENTITY {
            for q in &mut p {
                *q = if affine { m.transform_point3(*q) } else { m.project_point3(*q) };
            }
        }
        // Normals transform with the inverse transpose; pbrt-v3's triangle Intersect then
        // negates the interpolated shading normal under ReverseOrientation (only), and a
        // quadric's normal is flipped by RO ^ handedness.
        let n = self.n.map(|mut n| {
            let nm = Mat3::from_mat4(m).inverse().transpose();
            let flip = if self.quadric { ctx.reverse_orientation ^ swaps } else { ctx.reverse_orientation };
            let s = if flip { -1.0 } else { 1.0 };
            for v in &mut n {
                let w = nm * *v;
                let l = w.length();
                *v = if l > 0.0 && l.is_finite() { w * (s / l) } else { Vec3::ZERO };
            }
            n
        });
        let reverse_winding = self.quadric && swaps;
        let mut indices = self.indices;
        let mut kept = 0;
        for i in 0..indices.len() {
            let [a, b, c] = indices[i];
            let (pa, pb, pc) = (p[a as usize], p[b as usize], p[c as usize]);
            // The cross product itself, not its squared length, which underflows for
            // tiny (1e-6-scale) triangles that are perfectly valid.
            let cr = (pb - pa).cross(pc - pa);
            if a != b && b != c && a != c && cr.is_finite() && cr != Vec3::ZERO {
                indices[kept] = if reverse_winding { [a, c, b] } else { [a, b, c] };
                kept += 1;
            }
        }
        let degenerate = (indices.len() - kept) as u64;
        indices.truncate(kept);
        let mesh = Mesh {
            p,
            n,
            uv: self.uv,
            indices,
            flip_normal: ctx.reverse_orientation ^ swaps,
            loc: Some(ctx.loc.clone()),
            ..Default::default()
        };
        ShapeMesh { mesh, triangles_read: 0, degenerate, is_quadric: self.quadric }
    }
}

/// Converts integer parameter values to indices, each checked against `nverts`.
pub(crate) fn checked_indices(vals: &[f64], nverts: usize, what: &str, loc: &FileLoc) -> Result<Vec<[u32; 3]>> {
    if vals.len() % 3 != 0 {
        return Err(crate::diag::Error::at(loc, format!("{}: {} indices, not a multiple of 3", what, vals.len())));
    }
    let mut out = Vec::with_capacity(vals.len() / 3);
    for (k, c) in vals.chunks_exact(3).enumerate() {
        let mut t = [0u32; 3];
        for j in 0..3 {
            let v = c[j];
            if v < 0.0 || v >= nverts as f64 {
                return Err(crate::diag::Error::at(
                    loc,
                    format!("{}: index {} (entry {}) out of range: {} vertices were given", what, v, 3 * k + j, nverts),
                ));
            }
            t[j] = v as u32;
        }
        out.push(t);
    }
    Ok(out)
}

/// Reads one PLY file as a world-space mesh with an identity transform (for tools, tests
/// and benchmarks that assemble scenes by hand).
pub fn load_ply_mesh(path: &std::path::Path) -> Result<ShapeMesh> {
    let data = ply::read_ply(path).map_err(|m| crate::diag::Error::new(format!("PLY file \"{}\": {}", path.display(), m)))?;
    let ctx = ShapeContext {
        object_to_world: Mat4::IDENTITY,
        reverse_orientation: false,
        search_dirs: Vec::new(),
        loc: FileLoc::new(path.display().to_string().into(), 1, 1),
    };
    let read = data.indices.len() as u64;
    let obj = ObjectMesh { p: data.p, n: data.n, uv: data.uv, indices: data.indices, quadric: false };
    let mut sm = obj.into_world(&ctx);
    sm.triangles_read = read;
    Ok(sm)
}

/// A scene holding only `meshes` (materials, lights and camera at neutral defaults): for
/// tests and benchmarks of geometry queries before or without the scene builder.
pub fn scene_from_meshes(meshes: Vec<Mesh>) -> super::Scene {
    use super::*;
    let mut bounds = crate::geometry::Bounds3::EMPTY;
    let mut counts = SceneCounts::default();
    for m in &meshes {
        for &p in &m.p {
            bounds = bounds.union_point(p);
        }
        counts.triangles += m.indices.len() as u64;
        counts.meshes += 1;
    }
    Scene {
        meshes: std::sync::Arc::new(meshes),
        materials: Vec::new(),
        float_textures: Vec::new(),
        spectrum_textures: Vec::new(),
        area_lights: Vec::new(),
        lights: Vec::new(),
        camera: CameraDesc::default(),
        film: FilmDesc { xres: 1, yres: 1, filename: String::new(), ..Default::default() },
        sampler: SamplerDesc { name: "random".into(), pixel_samples: 1 },
        filter: FilterDesc::default(),
        integrator: IntegratorDesc { name: "path".into(), params: ParamSet::default(), loc: None },
        bounds,
        counts,
        warnings: Vec::new(),
        timings: Vec::new(),
        base_dir: PathBuf::from("."),
    }
}
