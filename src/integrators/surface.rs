//! The Lambertian BSDF at a hit, as pbrt-v3 evaluates a `matte` material:
//! - `f(wo, wi) = Kd / pi` when `wo` and `wi` lie on the same side of the *geometric*
//!   normal (pbrt-v3's BSDF::f reflect test), else 0;
//! - sampling is cosine-weighted about the *shading* normal, mirrored to `wo`'s side, with
//!   `pdf = |cos_s(wi)| / pi` when `wi` is in `wo`'s shading hemisphere (SameHemisphere);
//! - the cosine of the rendering equation is `|wi . ns|` (shading normal).
//!
//! Kd is `scene::materials::albedo` (clamped at 0, as pbrt-v3's Spectrum::Clamp), the
//! shading normal from the mesh and the bump map.

use crate::accel::Hit;
use crate::geometry::{Frame, Rgb, Vec2, Vec3};
use crate::sampling::warp::cosine_hemisphere;
use crate::scene::Scene;
use std::f32::consts::FRAC_1_PI;

#[derive(Clone, Copy, Debug)]
pub struct Lambertian {
    /// Kd / pi.
    pub f: Rgb,
    pub kd: Rgb,
    pub ng: Vec3,
    pub frame: Frame,
}

/// The BSDF at `hit`, or `None` when the surface has no diffuse part (pbrt-v3: a BSDF
/// with no components; the path ends there).
#[inline]
pub fn lambertian_at(scene: &Scene, hit: &Hit) -> Option<Lambertian> {
    let m = scene.materials.get(hit.material as usize)?;
    if m.black {
        return None;
    }
    let kd = crate::scene::materials::albedo(scene, hit.material, hit.uv, hit.p);
    if !(kd.max_element() > 0.0) {
        return None;
    }
    let ns = match m.bump {
        Some(b) => crate::scene::materials::bump_shading_normal(&scene.float_textures, b, hit.p, hit.ns, hit.dpdu, hit.dpdv, hit.uv),
        None => hit.ns,
    };
    Some(Lambertian { f: kd * FRAC_1_PI, kd, ng: hit.ng, frame: Frame::from_normal(ns) })
}

impl Lambertian {
    #[inline]
    pub fn ns(&self) -> Vec3 {
        self.frame.n
    }

    /// BSDF value (geometric-normal reflection test, as pbrt-v3).
    #[inline]
    pub fn f(&self, wo: Vec3, wi: Vec3) -> Rgb {
        if wo.dot(self.ng) * wi.dot(self.ng) > 0.0 { self.f } else { Rgb::ZERO }
    }

    /// Solid-angle density of sampling `wi` given `wo`.
    #[inline]
    pub fn pdf(&self, wo: Vec3, wi: Vec3) -> f32 {
        let (co, ci) = (wo.dot(self.frame.n), wi.dot(self.frame.n));
        if co * ci > 0.0 { ci.abs() * FRAC_1_PI } else { 0.0 }
    }

    /// Samples `wi`: returns (wi, f, pdf); `None` if the sample carries nothing.
    #[inline]
    pub fn sample(&self, wo: Vec3, u: Vec2) -> Option<(Vec3, Rgb, f32)> {
        let mut w = cosine_hemisphere(u);
        let co = wo.dot(self.frame.n);
        if co == 0.0 {
            return None;
        }
        if co < 0.0 {
            w.z = -w.z;
        }
        let pdf = w.z.abs() * FRAC_1_PI;
        if !(pdf > 0.0) {
            return None;
        }
        let wi = self.frame.to_world(w);
        let f = self.f(wo, wi);
        if f == Rgb::ZERO {
            return None;
        }
        Some((wi, f, pdf))
    }
}
