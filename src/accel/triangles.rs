//! The triangles every backend traces, in the backend's own order, and what a hit or a
//! sample reads of them: vertices, uv, normals, material, emission, alpha cut-outs.
//! One copy of pbrt-v3's hit semantics (triangle.cpp) for the native BVH and Embree alike,
//! so that the two report the same `Hit` for the same triangle, distance and barycentrics.

use super::{blend, Hit, TriangleData};
use crate::geometry::{Ray, Vec2, Vec3};
use crate::scene::textures::{eval_float, TexCoord};
use crate::scene::{Mesh, Scene, TexRef, Texture};
use glam::Vec3A;
use obvhs::aabb::Aabb;
use rayon::prelude::*;
use std::sync::Arc;

/// Which mesh triangle a backend primitive is.
#[derive(Clone, Copy, Debug)]
pub(super) struct PrimRef {
    pub mesh: u32,
    pub tri: u32,
}

/// pbrt-v3's parameterisation of a triangle without `uv`.
const DEFAULT_UV: [Vec2; 3] = [Vec2::new(0.0, 0.0), Vec2::new(1.0, 0.0), Vec2::new(1.0, 1.0)];

/// The triangles in a backend's order: `tris[i]` and `prims[i]` are primitive `i`.
pub(super) struct Triangles {
    /// Vertices in the backend's order (the native BVH's leaf order: traversal reads them).
    pub tris: Vec<[Vec3; 3]>,
    pub prims: Vec<PrimRef>,
    /// The scene's meshes (shared, not copied): shading normals, uv, material, alpha.
    meshes: Arc<Vec<Mesh>>,
    float_textures: Vec<Texture<f32>>,
    any_alpha: bool,
}

/// The box of every valid triangle of the scene, in mesh order, and where it came from: the
/// builders' input. Each mesh's part is written on a parallel task, in place
/// ([`crate::parallel::par_concat`]), which is quicker than collecting and unzipping them
/// where a scene has many meshes.
pub(super) fn gather(scene: &Scene) -> (Vec<Aabb>, Vec<PrimRef>) {
    use crate::parallel::par_concat;
    let (parts, len) = (scene.meshes.len(), |mi: usize| scene.meshes[mi].indices.len());
    let boxes = par_concat(parts, len, |mi| {
        scene.meshes[mi].indices.iter().map(move |&idx| {
            let v = vertices(&scene.meshes[mi], idx).map(Vec3A::from);
            obvhs::triangle::Triangle { v0: v[0], v1: v[1], v2: v[2] }.aabb()
        })
    });
    // Defensive: shapes drop degenerates already, but a NaN box would poison the build. Such
    // triangles are marked by `tri == u32::MAX` and removed below.
    let refs = par_concat(parts, len, |mi| {
        let m = &scene.meshes[mi];
        m.indices.iter().enumerate().map(move |(ti, &idx)| {
            let v = vertices(m, idx);
            let cr = (v[1] - v[0]).cross(v[2] - v[0]);
            let ok = cr.is_finite() && cr != Vec3::ZERO;
            PrimRef { mesh: mi as u32, tri: if ok { ti as u32 } else { u32::MAX } }
        })
    });
    if refs.par_iter().any(|r| r.tri == u32::MAX) {
        return boxes.into_iter().zip(refs).filter(|(_, r)| r.tri != u32::MAX).unzip();
    }
    (boxes, refs)
}

/// The vertices of triangle `idx` of `m` (NaN for an index out of range, which marks the
/// triangle invalid).
#[inline]
pub(super) fn vertices(m: &Mesh, idx: [u32; 3]) -> [Vec3; 3] {
    idx.map(|i| m.p.get(i as usize).copied().unwrap_or(Vec3::NAN))
}

/// The rays every backend traces: finite origin and direction, a non-zero direction and a
/// positive `tmax` (NaN `tmax` fails too). Anything else misses, on every backend.
#[inline(always)]
pub(super) fn valid(r: &Ray) -> bool {
    r.o.is_finite() && r.d.is_finite() && r.d != Vec3::ZERO && r.tmax > 0.0
}

/// pbrt-v3's CoordinateSystem: two vectors perpendicular to unit `v`.
fn coordinate_system(v: Vec3) -> (Vec3, Vec3) {
    let v2 = if v.x.abs() > v.y.abs() {
        Vec3::new(-v.z, 0.0, v.x) / (v.x * v.x + v.z * v.z).sqrt()
    } else {
        Vec3::new(0.0, v.z, -v.y) / (v.y * v.y + v.z * v.z).sqrt()
    };
    (v2, v.cross(v2))
}

/// Normalises a non-zero vector whose squared length may underflow (tiny triangles).
fn unit(v: Vec3) -> Vec3 {
    (v / v.abs().max_element()).normalize()
}

fn faceforward(n: Vec3, v: Vec3) -> Vec3 {
    if n.dot(v) < 0.0 { -n } else { n }
}

impl Triangles {
    /// The triangles `order` names (indices into `refs`), in that order.
    pub fn new(scene: &Scene, refs: &[PrimRef], order: impl IndexedParallelIterator<Item = usize>) -> Triangles {
        let (tris, prims): (Vec<[Vec3; 3]>, Vec<PrimRef>) = order
            .map(|i| {
                let r = refs[i];
                let m = &scene.meshes[r.mesh as usize];
                (vertices(m, m.indices[r.tri as usize]), r)
            })
            .unzip();
        Triangles {
            tris,
            prims,
            meshes: scene.meshes.clone(),
            float_textures: scene.float_textures.clone(),
            any_alpha: scene.meshes.iter().any(|m| m.alpha.is_some()),
        }
    }

    pub fn len(&self) -> usize {
        self.tris.len()
    }

    pub fn is_empty(&self) -> bool {
        self.tris.is_empty()
    }

    #[inline]
    fn uvs(&self, prim: u32) -> [Vec2; 3] {
        let r = self.prims[prim as usize];
        let m = &self.meshes[r.mesh as usize];
        match &m.uv {
            Some(uv) => m.indices[r.tri as usize].map(|i| uv[i as usize]),
            None => DEFAULT_UV,
        }
    }

    /// pbrt-v3 alpha test: a hit at barycentrics `b` on a cut-out mesh where alpha evaluates
    /// to 0 is no hit.
    #[inline]
    pub fn alpha_rejects(&self, prim: u32, b: [f32; 3]) -> bool {
        if !self.any_alpha {
            return false;
        }
        let r = self.prims[prim as usize];
        let Some(a) = self.meshes[r.mesh as usize].alpha else { return false };
        let uv = self.uvs(prim);
        let v = &self.tris[prim as usize];
        let at = TexCoord { uv: blend(uv, b), p: blend(*v, b) };
        eval_float(&self.float_textures, &TexRef::Id(a), &at) == 0.0
    }

    /// The hit on `prim` at distance `t` and barycentrics `b` (weights of vertices 0, 1, 2).
    /// pbrt-v3 triangle.cpp semantics: `ng` = normalize((p0 - p2) x (p1 - p2)), negated when
    /// the mesh's `flip_normal`; with per-vertex normals, `ns` is their barycentric blend
    /// (normalised; `ng` if it vanishes) and `ng` is turned to `ns`'s side.
    pub fn hit(&self, prim: u32, t: f32, b: [f32; 3]) -> Hit {
        let r = self.prims[prim as usize];
        let m = &self.meshes[r.mesh as usize];
        let [p0, p1, p2] = self.tris[prim as usize];
        let uv = self.uvs(prim);
        let p = blend([p0, p1, p2], b);
        let dp02 = p0 - p2;
        let dp12 = p1 - p2;
        let mut ng = unit(dp02.cross(dp12));
        if m.flip_normal {
            ng = -ng;
        }
        let duv02 = uv[0] - uv[2];
        let duv12 = uv[1] - uv[2];
        let det = duv02.x * duv12.y - duv02.y * duv12.x;
        let mut dpdu = Vec3::ZERO;
        let mut dpdv = Vec3::ZERO;
        let degenerate_uv = det.abs() < 1e-8;
        if !degenerate_uv {
            let inv = 1.0 / det;
            dpdu = (dp02 * duv12.y - dp12 * duv02.y) * inv;
            dpdv = (dp12 * duv02.x - dp02 * duv12.x) * inv;
        }
        if degenerate_uv || dpdu.cross(dpdv).length_squared() == 0.0 {
            let (a, b) = coordinate_system(unit(dp02.cross(dp12)));
            dpdu = a;
            dpdv = b;
        }
        let mut ns = ng;
        if let Some(n) = &m.n {
            let i = m.indices[r.tri as usize];
            let s = blend(i.map(|k| n[k as usize]), b);
            if s.length_squared() > 0.0 {
                ns = s.normalize();
                ng = faceforward(ng, ns);
            }
        }
        Hit { t, p, ng, ns, uv: blend(uv, b), dpdu, dpdv, material: m.material, area_light: m.area_light, prim }
    }

    /// The triangle's data; `ng` is oriented as [`Triangles::hit`] orients it at the
    /// triangle's centre (with vertex normals: turned to their sum's side).
    pub fn data(&self, prim: u32) -> TriangleData {
        let r = self.prims[prim as usize];
        let m = &self.meshes[r.mesh as usize];
        let p = self.tris[prim as usize];
        let c = (p[0] - p[2]).cross(p[1] - p[2]);
        let mut ng = unit(c);
        if m.flip_normal {
            ng = -ng;
        }
        let i = m.indices[r.tri as usize];
        let n = m.n.as_ref().map(|n| i.map(|k| n[k as usize]));
        if let Some(nv) = n {
            let s = nv[0] + nv[1] + nv[2];
            if s.length_squared() > 0.0 {
                ng = faceforward(ng, s);
            }
        }
        TriangleData {
            p,
            n,
            uv: self.uvs(prim),
            ng,
            area: 0.5 * (c / c.abs().max_element()).length() * c.abs().max_element(),
            material: m.material,
            area_light: m.area_light,
            mesh: r.mesh,
        }
    }
}
