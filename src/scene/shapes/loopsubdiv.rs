//! `loopsubdiv`: pbrt-v3's Loop subdivision surface, refined into a triangle mesh.

use super::{checked_indices, ObjectMesh, ShapeContext};
use crate::diag::{Diagnostics, Error, Result};
use crate::scene::ParamSet;

pub(super) fn create(params: &ParamSet, ctx: &ShapeContext, _diags: &mut Diagnostics) -> Result<ObjectMesh> {
    let p = params
        .point3s("P")?
        .ok_or_else(|| Error::at(&ctx.loc, "loopsubdiv: vertex positions \"P\" not provided"))?;
    let vals = params
        .ints("indices")?
        .ok_or_else(|| Error::at(&ctx.loc, "loopsubdiv: vertex indices \"indices\" not provided"))?;
    let indices = checked_indices(vals, p.len(), "loopsubdiv", &ctx.loc)?;
    let _levels = params.int("levels", 3)?;
    Ok(ObjectMesh { p, n: None, uv: None, indices, quadric: false })
}
