//! Shapes, all ending as world-space triangle meshes: trianglemesh, plymesh, sphere,
//! cylinder, disk (and loopsubdiv). Filled in by the shapes work; the builder calls
//! [`create_shape`] and knows nothing of the individual shapes.

use super::{Mesh, ParamSet};
use crate::diag::{Diagnostics, FileLoc, Result};
use crate::geometry::Mat4;
use std::path::PathBuf;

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
    let _ = (name, params, ctx, diags);
    todo!("shapes")
}
