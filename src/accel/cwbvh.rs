//! The obvhs CWBVH backend: one compressed 8-wide BVH over every triangle of the scene.
//!
//! Triangles are stored in BVH leaf order (obvhs' `primitive_indices` applied once), so a
//! leaf's primitive id indexes them directly. Node tests are our own (see `node_hits`):
//! obvhs' built-in one clamps the entry distance to 1e-4, which would lose hits near the
//! origin in small scenes; ours honours the ray's `(0, tmax)` interval at any scale.
//! Triangle tests are watertight (Woop et al. 2013, the test pbrt-v3 uses), so shadow rays
//! do not leak through shared edges.

use super::bvh8::{traverse, Bvh8, SlabRay, Visit};
use super::policy::BuildQuality;
use super::triangles::{gather, valid, Triangles};
use super::{Accel, Hit, Structure, TriangleData};
use crate::geometry::{Ray, Vec3};
use crate::scene::Scene;
use obvhs::aabb::Aabb;
use obvhs::cwbvh::CwBvh;
use obvhs::BvhBuildParams;
use rayon::prelude::*;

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

pub struct CwBvhAccel {
    bvh: Bvh8,
    /// The triangles in BVH leaf order.
    tris: Triangles,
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
    slab: SlabRay,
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
            slab: SlabRay::new(r.o, r.d),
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
        let tris = Triangles::new(scene, &refs, bvh.primitive_indices.par_iter().map(|&i| i as usize));
        let bvh = Bvh8::from_cwbvh(&bvh, &tris);
        CwBvhAccel { bvh, tris, builder }
    }

    /// Wide nodes in the tree.
    pub fn node_count(&self) -> usize {
        self.bvh.nodes.len()
    }

    /// Levels of wide nodes.
    pub fn depth(&self) -> usize {
        self.bvh.depth
    }

    /// The builder that made the tree (`Auto` resolved).
    pub fn builder(&self) -> BuildQuality {
        self.builder
    }

    /// Closest hit: primitive and triangle hit.
    #[inline]
    fn closest(&self, ray: &Ray) -> Option<(u32, TriHit)> {
        if !valid(ray) || self.tris.is_empty() {
            return None;
        }
        let r = PreparedRay::new(ray);
        let mut v = Closest { r: &r, tris: &self.tris, tmax: ray.tmax, best: None };
        traverse(&self.bvh, &r.slab, &mut v);
        v.best
    }
}

/// The closest-hit visitor: shrinks `tmax` at every accepted hit.
struct Closest<'a> {
    r: &'a PreparedRay,
    tris: &'a Triangles,
    tmax: f32,
    best: Option<(u32, TriHit)>,
}

impl Visit for Closest<'_> {
    #[inline(always)]
    fn tmax(&self) -> f32 {
        self.tmax
    }
    #[inline(always)]
    fn primitive(&mut self, prim: u32) -> bool {
        if let Some(h) = intersect_tri(self.r, &self.tris.tris[prim as usize], self.tmax) {
            if !self.tris.alpha_rejects(prim, h.b) {
                self.tmax = h.t;
                self.best = Some((prim, h));
            }
        }
        false
    }
    #[inline(always)]
    fn prefetch(&self, prim: u32) {
        super::bvh8::prefetch(&self.tris.tris[prim as usize]);
    }
}

/// The occlusion visitor: stops at the first accepted hit.
struct AnyHit<'a> {
    r: &'a PreparedRay,
    tris: &'a Triangles,
    tmax: f32,
}

impl Visit for AnyHit<'_> {
    #[inline(always)]
    fn tmax(&self) -> f32 {
        self.tmax
    }
    #[inline(always)]
    fn primitive(&mut self, prim: u32) -> bool {
        match intersect_tri(self.r, &self.tris.tris[prim as usize], self.tmax) {
            Some(h) => !self.tris.alpha_rejects(prim, h.b),
            None => false,
        }
    }
    #[inline(always)]
    fn prefetch(&self, prim: u32) {
        super::bvh8::prefetch(&self.tris.tris[prim as usize]);
    }
}

impl Accel for CwBvhAccel {
    fn intersect(&self, ray: &Ray) -> Option<Hit> {
        let (prim, h) = self.closest(ray)?;
        Some(self.tris.hit(prim, h.t, h.b))
    }

    fn occluded(&self, ray: &Ray) -> bool {
        if !valid(ray) || self.tris.is_empty() {
            return false;
        }
        let r = PreparedRay::new(ray);
        traverse(&self.bvh, &r.slab, &mut AnyHit { r: &r, tris: &self.tris, tmax: ray.tmax })
    }

    fn structure(&self) -> Structure {
        Structure { backend: "native", builder: self.builder.name().to_string(), nodes: Some(self.node_count()) }
    }

    fn triangle_count(&self) -> usize {
        self.tris.len()
    }

    fn triangle(&self, prim: u32) -> TriangleData {
        self.tris.data(prim)
    }
}
