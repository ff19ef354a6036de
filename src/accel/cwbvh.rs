//! The obvhs CWBVH backend: one compressed 8-wide BVH over every triangle of the scene.
//!
//! Triangles are stored in BVH leaf order (obvhs' `primitive_indices` applied once), so a
//! leaf's primitive id indexes them directly. Node tests are our own (see `node_hits`):
//! obvhs' built-in one clamps the entry distance to 1e-4, which would lose hits near the
//! origin in small scenes; ours honours the ray's `(0, tmax)` interval at any scale.
//! Triangle tests are watertight (Woop et al. 2013, the test pbrt-v3 uses), so shadow rays
//! do not leak through shared edges.

use super::policy::BuildQuality;
use super::{blend, Accel, Hit, TriangleData};
use crate::geometry::{Ray, Vec2, Vec3};
use crate::scene::textures::{eval_float, TexCoord};
use crate::scene::{Mesh, Scene, TexRef, Texture};
use glam::{UVec2, Vec3A};
use obvhs::aabb::Aabb;
use obvhs::cwbvh::node::CwBvhNode;
use obvhs::cwbvh::CwBvh;
use rayon::prelude::*;
use std::sync::Arc;
use obvhs::BvhBuildParams;

/// Builds the tree over the triangles' `boxes` (non-empty) with `builder` (`Auto` resolved
/// first).
fn build_tree(builder: BuildQuality, boxes: &[Aabb]) -> CwBvh {
    use super::{binned, collapse, paired};
    match builder {
        BuildQuality::Auto => build_tree(builder.resolve(boxes), boxes),
        BuildQuality::Binned => binned::build_cwbvh(boxes),
        BuildQuality::Paired => paired::build_cwbvh(boxes, BvhBuildParams::medium_build()),
        BuildQuality::Fast => collapse::build_cwbvh(boxes, BvhBuildParams::fast_build()),
        BuildQuality::Medium => collapse::build_cwbvh(boxes, BvhBuildParams::medium_build()),
        // slow_build pre-splits triangles, which would duplicate primitive ids; keep the
        // rest of its settings.
        BuildQuality::Slow => collapse::build_cwbvh(boxes, BvhBuildParams { pre_split: false, ..BvhBuildParams::slow_build() }),
    }
}

/// Which mesh triangle a BVH primitive is.
#[derive(Clone, Copy, Debug)]
struct PrimRef {
    mesh: u32,
    tri: u32,
}

/// pbrt-v3's parameterisation of a triangle without `uv`.
const DEFAULT_UV: [Vec2; 3] = [Vec2::new(0.0, 0.0), Vec2::new(1.0, 0.0), Vec2::new(1.0, 1.0)];

pub struct CwBvhAccel {
    bvh: CwBvh,
    /// Vertices in BVH order.
    tris: Vec<[Vec3; 3]>,
    prims: Vec<PrimRef>,
    /// The scene's meshes (shared, not copied): shading normals, uv, material, alpha.
    meshes: Arc<Vec<Mesh>>,
    float_textures: Vec<Texture<f32>>,
    any_alpha: bool,
    /// The builder used (never `Auto`).
    builder: BuildQuality,
}

/// A ray prepared for traversal: the watertight test's shear and the slab test's
/// reciprocal direction.
struct PreparedRay {
    o: Vec3,
    kx: usize,
    ky: usize,
    kz: usize,
    sx: f32,
    sy: f32,
    sz: f32,
    o_a: Vec3A,
    inv_d: Vec3A,
    neg: [bool; 3],
}

/// Reciprocal that stays finite and keeps the sign convention of obvhs' octant code
/// (`d < 0` is negative, so -0 counts as positive).
#[inline(always)]
fn safe_recip(x: f32) -> f32 {
    const TINY: f32 = 1e-30;
    if x.abs() < TINY {
        if x < 0.0 { -1.0 / TINY } else { 1.0 / TINY }
    } else {
        1.0 / x
    }
}

impl PreparedRay {
    #[inline(always)]
    fn new(r: &Ray) -> Self {
        let a = r.d.abs();
        let kz = if a.x > a.y { if a.x > a.z { 0 } else { 2 } } else if a.y > a.z { 1 } else { 2 };
        let kx = (kz + 1) % 3;
        let ky = (kx + 1) % 3;
        let dz = r.d[kz];
        PreparedRay {
            o: r.o,
            kx,
            ky,
            kz,
            sx: -r.d[kx] / dz,
            sy: -r.d[ky] / dz,
            sz: 1.0 / dz,
            o_a: Vec3A::from(r.o),
            inv_d: Vec3A::new(safe_recip(r.d.x), safe_recip(r.d.y), safe_recip(r.d.z)),
            neg: [r.d.x < 0.0, r.d.y < 0.0, r.d.z < 0.0],
        }
    }
}

/// A triangle hit: distance and barycentrics.
#[derive(Clone, Copy)]
struct TriHit {
    t: f32,
    b: [f32; 3],
}

/// Watertight ray/triangle test (Woop, Benthin, Wald 2013), two-sided. Accepts only
/// `0 < t < tmax`. Edge functions that round to exactly zero are redone in f64, as pbrt-v3
/// does, so that edges shared by two triangles are hit by exactly one or both, never neither.
#[inline(always)]
fn intersect_tri(r: &PreparedRay, v: &[Vec3; 3], tmax: f32) -> Option<TriHit> {
    let p0 = v[0] - r.o;
    let p1 = v[1] - r.o;
    let p2 = v[2] - r.o;
    let (p0z, p1z, p2z) = (p0[r.kz], p1[r.kz], p2[r.kz]);
    let p0x = p0[r.kx] + r.sx * p0z;
    let p0y = p0[r.ky] + r.sy * p0z;
    let p1x = p1[r.kx] + r.sx * p1z;
    let p1y = p1[r.ky] + r.sy * p1z;
    let p2x = p2[r.kx] + r.sx * p2z;
    let p2y = p2[r.ky] + r.sy * p2z;
    let mut e0 = p1x * p2y - p1y * p2x;
    let mut e1 = p2x * p0y - p2y * p0x;
    let mut e2 = p0x * p1y - p0y * p1x;
    if e0 == 0.0 || e1 == 0.0 || e2 == 0.0 {
        e0 = (p1x as f64 * p2y as f64 - p1y as f64 * p2x as f64) as f32;
        e1 = (p2x as f64 * p0y as f64 - p2y as f64 * p0x as f64) as f32;
        e2 = (p0x as f64 * p1y as f64 - p0y as f64 * p1x as f64) as f32;
    }
    if (e0 < 0.0 || e1 < 0.0 || e2 < 0.0) && (e0 > 0.0 || e1 > 0.0 || e2 > 0.0) {
        return None;
    }
    let det = e0 + e1 + e2;
    if det == 0.0 {
        return None;
    }
    let t_scaled = (e0 * p0z + e1 * p1z + e2 * p2z) * r.sz;
    let inv = 1.0 / det;
    let t = t_scaled * inv;
    if !(t > 0.0 && t < tmax) {
        return None;
    }
    Some(TriHit { t, b: [e0 * inv, e1 * inv, e2 * inv] })
}

/// Near and far planes of a slab for a ray going in the negative (`neg`) direction or not.
#[inline(always)]
fn pick<'a>(lo: &'a [u8; 8], hi: &'a [u8; 8], neg: bool) -> (&'a [u8; 8], &'a [u8; 8]) {
    if neg { (hi, lo) } else { (lo, hi) }
}

/// Which children of `node` the ray enters within `(0, tmax)`: obvhs' hit-mask layout
/// (inner children in the top byte, leaf primitive bits below). The slab exit distance is
/// widened by a few ulps so that rounding never culls a box the ray grazes.
#[inline(always)]
fn node_hits(node: &CwBvhNode, r: &PreparedRay, oct_inv4: u32, tmax: f32) -> u32 {
    let ext = node.compute_extent();
    let adj_inv = ext * r.inv_d;
    let adj_o = (Vec3A::from(node.p) - r.o_a) * r.inv_d;
    let (child_bits8, bit_index8) = node.get_child_and_index_bits(oct_inv4);
    let (xn, xf) = pick(&node.child_min_x, &node.child_max_x, r.neg[0]);
    let (yn, yf) = pick(&node.child_min_y, &node.child_max_y, r.neg[1]);
    let (zn, zf) = pick(&node.child_min_z, &node.child_max_z, r.neg[2]);
    let hits = slab_mask(
        [xn, xf, yn, yf, zn, zf],
        [adj_inv.x, adj_inv.y, adj_inv.z],
        [adj_o.x, adj_o.y, adj_o.z],
        tmax,
    );
    let mut mask = 0u32;
    for c in 0..8 {
        if hits & (1 << c) != 0 {
            let bits = ((child_bits8 >> (c * 8)) as u32) & 0xff;
            let idx = ((bit_index8 >> (c * 8)) as u32) & 0xff;
            mask |= bits << idx;
        }
    }
    mask
}

const WIDEN: f32 = 1.0 + 8.0 * f32::EPSILON;

/// Bit c set when child c's quantised box [near, far] planes give an entry <= exit.
#[cfg(target_arch = "x86_64")]
#[inline(always)]
fn slab_mask(q: [&[u8; 8]; 6], inv: [f32; 3], o: [f32; 3], tmax: f32) -> u32 {
    use std::arch::x86_64::*;
    // SAFETY: SSE2 is part of the x86_64 baseline; all loads are from fixed-size arrays.
    unsafe {
        #[inline(always)]
        unsafe fn load4(v: &[u8; 8], i: usize) -> __m128 {
            let w = u32::from_le_bytes([v[4 * i], v[4 * i + 1], v[4 * i + 2], v[4 * i + 3]]);
            let b = _mm_cvtsi32_si128(w as i32);
            let z = _mm_setzero_si128();
            _mm_cvtepi32_ps(_mm_unpacklo_epi16(_mm_unpacklo_epi8(b, z), z))
        }
        let mut out = 0u32;
        let zero = _mm_setzero_ps();
        let tm = _mm_set1_ps(tmax);
        let widen = _mm_set1_ps(WIDEN);
        for i in 0..2 {
            let mut t0 = zero;
            let mut t1 = tm;
            for a in 0..3 {
                let s = _mm_set1_ps(inv[a]);
                let b = _mm_set1_ps(o[a]);
                let n = _mm_add_ps(_mm_mul_ps(load4(q[2 * a], i), s), b);
                let f = _mm_add_ps(_mm_mul_ps(load4(q[2 * a + 1], i), s), b);
                t0 = _mm_max_ps(t0, n);
                t1 = _mm_min_ps(t1, _mm_mul_ps(f, widen));
            }
            out |= (_mm_movemask_ps(_mm_cmple_ps(t0, t1)) as u32) << (4 * i);
        }
        out
    }
}

#[cfg(not(target_arch = "x86_64"))]
#[inline(always)]
fn slab_mask(q: [&[u8; 8]; 6], inv: [f32; 3], o: [f32; 3], tmax: f32) -> u32 {
    let mut out = 0;
    for c in 0..8 {
        let mut t0 = 0.0f32;
        let mut t1 = tmax;
        for a in 0..3 {
            t0 = t0.max(q[2 * a][c] as f32 * inv[a] + o[a]);
            t1 = t1.min((q[2 * a + 1][c] as f32 * inv[a] + o[a]) * WIDEN);
        }
        if t0 <= t1 {
            out |= 1 << c;
        }
    }
    out
}

/// The box of every valid triangle of the scene, in mesh order, and where it came from: the
/// builders' input. Each mesh's part is written on a parallel task, in place
/// ([`crate::parallel::par_concat`]), which is quicker than collecting and unzipping them
/// where a scene has many meshes.
fn gather(scene: &Scene) -> (Vec<Aabb>, Vec<PrimRef>) {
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
fn vertices(m: &Mesh, idx: [u32; 3]) -> [Vec3; 3] {
    idx.map(|i| m.p.get(i as usize).copied().unwrap_or(Vec3::NAN))
}

impl CwBvhAccel {
    /// Builds with the default, [`BuildQuality::Auto`].
    pub fn build(scene: &Scene) -> CwBvhAccel {
        Self::build_with(scene, BuildQuality::Auto)
    }

    pub fn build_with(scene: &Scene, quality: BuildQuality) -> CwBvhAccel {
        let (boxes, refs) = gather(scene);
        let builder = quality.resolve(&boxes);
        let bvh = if boxes.is_empty() { CwBvh::default() } else { build_tree(builder, &boxes) };
        drop(boxes);
        let (tris, prims): (Vec<[Vec3; 3]>, Vec<PrimRef>) = bvh
            .primitive_indices
            .par_iter()
            .map(|&i| {
                let r = refs[i as usize];
                let m = &scene.meshes[r.mesh as usize];
                (vertices(m, m.indices[r.tri as usize]), r)
            })
            .unzip();
        let any_alpha = scene.meshes.iter().any(|m| m.alpha.is_some());
        CwBvhAccel {
            bvh,
            tris,
            prims,
            meshes: scene.meshes.clone(),
            float_textures: scene.float_textures.clone(),
            any_alpha,
            builder,
        }
    }

    /// Wide nodes in the tree.
    pub fn node_count(&self) -> usize {
        self.bvh.nodes.len()
    }

    /// The builder that made the tree (`Auto` resolved).
    pub fn builder(&self) -> BuildQuality {
        self.builder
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

    /// pbrt-v3 alpha test: a hit on a cut-out mesh where alpha evaluates to 0 is no hit.
    #[inline]
    fn alpha_rejects(&self, prim: u32, h: &TriHit) -> bool {
        if !self.any_alpha {
            return false;
        }
        let r = self.prims[prim as usize];
        let Some(a) = self.meshes[r.mesh as usize].alpha else { return false };
        let uv = self.uvs(prim);
        let v = &self.tris[prim as usize];
        let at = TexCoord { uv: blend(uv, h.b), p: blend(*v, h.b) };
        eval_float(&self.float_textures, &TexRef::Id(a), &at) == 0.0
    }

    /// Closest hit: primitive and triangle hit.
    #[inline]
    fn closest(&self, ray: &Ray) -> Option<(u32, TriHit)> {
        if !valid(ray) || self.tris.is_empty() {
            return None;
        }
        let pr = PreparedRay::new(ray);
        let mut tmax = ray.tmax;
        let mut best: Option<(u32, TriHit)> = None;
        let mut state = self.bvh.new_traversal(Vec3A::from(ray.d));
        let mut node;
        obvhs::traverse!(self.bvh, node, state, node_hits(node, &pr, state.oct_inv4, tmax), {
            let prim = state.primitive_id;
            if let Some(h) = intersect_tri(&pr, &self.tris[prim as usize], tmax) {
                if !self.alpha_rejects(prim, &h) {
                    tmax = h.t;
                    best = Some((prim, h));
                }
            }
        });
        best
    }
}

#[inline(always)]
fn valid(r: &Ray) -> bool {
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

impl Accel for CwBvhAccel {
    /// pbrt-v3 triangle.cpp semantics: `ng` = normalize((p0 - p2) x (p1 - p2)), negated when
    /// the mesh's `flip_normal`; with per-vertex normals, `ns` is their barycentric blend
    /// (normalised; `ng` if it vanishes) and `ng` is turned to `ns`'s side.
    fn intersect(&self, ray: &Ray) -> Option<Hit> {
        let (prim, h) = self.closest(ray)?;
        let r = self.prims[prim as usize];
        let m = &self.meshes[r.mesh as usize];
        let [p0, p1, p2] = self.tris[prim as usize];
        let uv = self.uvs(prim);
        let p = blend([p0, p1, p2], h.b);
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
            let s = blend(i.map(|k| n[k as usize]), h.b);
            if s.length_squared() > 0.0 {
                ns = s.normalize();
                ng = faceforward(ng, ns);
            }
        }
        Some(Hit {
            t: h.t,
            p,
            ng,
            ns,
            uv: blend(uv, h.b),
            dpdu,
            dpdv,
            material: m.material,
            area_light: m.area_light,
            prim,
        })
    }

    fn occluded(&self, ray: &Ray) -> bool {
        if !valid(ray) || self.tris.is_empty() {
            return false;
        }
        let pr = PreparedRay::new(ray);
        let tmax = ray.tmax;
        let mut hit = false;
        let mut state = self.bvh.new_traversal(Vec3A::from(ray.d));
        let mut node;
        // A labelled block: a plain `break` would only leave the macro's inner loop.
        'search: {
            obvhs::traverse!(self.bvh, node, state, node_hits(node, &pr, state.oct_inv4, tmax), {
                let prim = state.primitive_id;
                if let Some(h) = intersect_tri(&pr, &self.tris[prim as usize], tmax) {
                    if !self.alpha_rejects(prim, &h) {
                        hit = true;
                        break 'search;
                    }
                }
            });
        }
        hit
    }

    fn triangle_count(&self) -> usize {
        self.tris.len()
    }

    /// The triangle's data; `ng` is oriented as [`Accel::intersect`] orients it at the
    /// triangle's centre (with vertex normals: turned to their sum's side).
    fn triangle(&self, prim: u32) -> TriangleData {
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
