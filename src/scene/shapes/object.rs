//! What every shape produces and how it reaches world space: the [`ObjectMesh`] a shape
//! creates, the [`ShapeContext`] it is created in, and [`ObjectMesh::into_world`], which
//! makes the [`ShapeMesh`] the builder receives.

use crate::diag::{FileLoc, Result};
use crate::geometry::{swaps_handedness, Mat3, Mat4, Vec2, Vec3};
use crate::scene::Mesh;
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
    if !vals.len().is_multiple_of(3) {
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
