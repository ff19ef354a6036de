//! `trianglemesh`: vertices and indices given inline (pbrt-v3's CreateTriangleMeshShape).
//!
//! `S` and `faceIndices` are deliberately not read, so the unused-parameter report names
//! them; `alpha`/`shadowalpha` belong to the builder.

use super::object::{checked_indices, ObjectMesh, ShapeContext};
use crate::diag::{Diagnostics, Error, Result};
use crate::scene::ParamSet;

pub(super) fn create(params: &ParamSet, ctx: &ShapeContext, diags: &mut Diagnostics) -> Result<ObjectMesh> {
    let p = params
        .point3s("P")?
        .ok_or_else(|| Error::at(&ctx.loc, "trianglemesh: vertex positions \"P\" not provided"))?;
    let indices = match params.ints("indices")? {
        Some(v) => checked_indices(v, p.len(), "trianglemesh", &ctx.loc)?,
        // pbrt accepts a lone triangle without indices.
        None if p.len() == 3 => vec![[0, 1, 2]],
        None => return Err(Error::at(&ctx.loc, "trianglemesh: vertex indices \"indices\" not provided")),
    };
    let mut uv = params.point2s("uv")?;
    if uv.is_none() {
        uv = params.point2s("st")?;
    }
    if let Some(u) = &uv {
        if u.len() < p.len() {
            diags.warn_kind(
                Some(&ctx.loc),
                "trianglemesh: too few uv",
                format!("trianglemesh: {} \"uv\"s for {} vertices: discarding them", u.len(), p.len()),
            )?;
            uv = None;
        } else if u.len() > p.len() {
            diags.warn_kind(
                Some(&ctx.loc),
                "trianglemesh: too many uv",
                format!("trianglemesh: {} \"uv\"s for {} vertices: extra ones unused", u.len(), p.len()),
            )?;
            uv.as_mut().unwrap().truncate(p.len());
        }
    }
    let mut n = params.normals("N")?;
    if let Some(nv) = &n {
        if nv.len() != p.len() {
            diags.warn_kind(
                Some(&ctx.loc),
                "trianglemesh: N count",
                format!("trianglemesh: {} \"N\"s for {} vertices: discarding them", nv.len(), p.len()),
            )?;
            n = None;
        }
    }
    Ok(ObjectMesh { p, n, uv, indices, quadric: false })
}
