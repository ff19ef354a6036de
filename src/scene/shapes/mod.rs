//! Shapes, all ending as world-space triangle meshes: trianglemesh, plymesh, sphere,
//! cylinder, disk and loopsubdiv. The builder calls [`create_shape`] and knows nothing of
//! the individual shapes.
//!
//! Orientation follows pbrt-v3 exactly (see [`Mesh`]): every shape produces an object-space
//! mesh (`object::ObjectMesh`) whose winding gives pbrt-v3's geometric normal *before* its
//! `reverseOrientation ^ transformSwapsHandedness` flip; `ObjectMesh::into_world` transforms
//! it, sets `flip_normal` and drops degenerate triangles.

use super::{Mesh, ParamSet};
use crate::diag::{Diagnostics, FileLoc, Result};
use crate::geometry::Mat4;
use std::path::PathBuf;

mod loopsubdiv;
mod object;
mod ply;
mod quadrics;
mod trianglemesh;

pub use object::{ShapeContext, ShapeMesh};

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

/// Reads one PLY file as a world-space mesh with an identity transform (for tools, tests
/// and benchmarks that assemble scenes by hand).
pub fn load_ply_mesh(path: &std::path::Path) -> Result<ShapeMesh> {
    let data = ply::read_ply(path).map_err(|m| crate::diag::Error::new(format!("PLY file \"{}\": {}", path.display(), m)))?;
    Ok(ply_world_mesh(data, &path.display().to_string()))
}

/// [`load_ply_mesh`] of a PLY file's bytes, with its counts checked against `budget`
/// (`name` only locates the mesh). What a scene's `plymesh` reads, for the fuzz target.
pub fn ply_mesh_from_bytes(bytes: &[u8], name: &str, budget: &crate::memory::MemoryBudget) -> std::result::Result<ShapeMesh, String> {
    Ok(ply_world_mesh(ply::parse_ply(bytes, budget)?, name))
}

fn ply_world_mesh(data: ply::PlyData, name: &str) -> ShapeMesh {
    let ctx = ShapeContext { object_to_world: Mat4::IDENTITY, reverse_orientation: false, search_dirs: Vec::new(), loc: FileLoc::new(name.into(), 1, 1) };
    let read = data.mesh.indices.len() as u64;
    let mut sm = data.mesh.into_world(&ctx);
    sm.triangles_read = read;
    sm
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
