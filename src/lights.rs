//! Render-side lights: every emitter of a scene behind one index space, with light
//! selection, incident-radiance sampling (`sample_li`), emission sampling (`sample_le`) and
//! the densities that multiple importance sampling needs.
//!
//! Light indices: first every emitting triangle (in accelerator order), then
//! `Scene::lights` in order. Conventions follow pbrt-v3 with two documented exceptions:
//! - `power` is the flux that `sample_le` actually emits (so light tracing and VPL
//!   generation stay consistent): for a spot light the exact integral of pbrt-v3's falloff
//!   (pbrt-v3 uses an approximation), for an infinite light `pi r^2 * integral of L over the
//!   sphere` (pbrt-v3 reports `pi r^2 * L_avg`, which ignores the solid angle).
//! - `sample_li` returns `None` when the sample carries no radiance (back of a one-sided
//!   emitter, outside a spot cone, zero pdf), so callers never see zero-pdf samples.

use crate::accel::{Accel, Hit, TriangleData};
use crate::geometry::{Frame, Mat4, Ray, Rgb, Vec2, Vec3};
use crate::sampling::{Distribution1D, Distribution2D};
use crate::sampling::warp::{concentric_disk, cosine_hemisphere, uniform_cone, uniform_sphere, uniform_triangle};
use crate::scene::textures::TexImage;
use crate::scene::{Light, Scene, WrapMode};
use std::f32::consts::PI;
use std::sync::Arc;

/// How `choose` picks a light.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum LightStrategy {
    Uniform,
    /// Proportional to the luminance of `power` (pbrt-v3's "power").
    Power,
}

/// A sample of incident radiance at a point from one light.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LiSample {
    pub li: Rgb,
    /// Unit direction from the receiver toward the light.
    pub wi: Vec3,
    /// Solid-angle density of `wi` (1 for delta lights), excluding the choice pmf.
    pub pdf: f32,
    /// The sampled point on the light (for distant and infinite lights, a point far along `wi`).
    pub p_light: Vec3,
    /// Surface normal at `p_light` (zero for point and spot lights, `-wi` for distant and infinite).
    pub n_light: Vec3,
    /// Distance from the receiver to `p_light`; `f32::INFINITY` for distant and infinite
    /// lights (a shadow ray then tests the whole half-line).
    pub dist: f32,
    /// Delta in direction or position (point, spot, distant): no MIS with BSDF sampling.
    pub is_delta: bool,
}

impl LiSample {
    /// The shadow ray from a receiver at `p` (geometric normal `ng`) to this sample: a
    /// segment that stops just short of the light, or a half-line for lights at infinity.
    #[inline]
    pub fn shadow_ray(&self, p: Vec3, ng: Vec3) -> Ray {
        if self.dist.is_finite() {
            crate::geometry::shadow_ray(p, ng, self.p_light, Vec3::ZERO)
        } else {
            Ray::new(crate::geometry::offset_ray_origin(p, ng, self.wi), self.wi)
        }
    }
}

/// A sampled emitted ray (light tracing, VPL generation).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LeSample {
    /// Origin on the light, unit direction.
    pub ray: Ray,
    /// Normal at the origin; zero for delta-position lights (point, spot).
    pub n: Vec3,
    /// `Le * |cos| / (pdf_pos * pdf_dir * pmf)`: the flux the particle carries.
    pub beta: Rgb,
}

/// pbrt-v3's RGBSpectrum::y() (one definition, shared with the textures).
pub use crate::scene::textures::luminance;

enum Kind {
    /// An emitting triangle: the radiance of its area light, and its data (kept: sampling
    /// reads it for every light sample).
    Tri { l: Rgb, two_sided: bool, tri: TriangleData },
    Point { pos: Vec3, intensity: Rgb },
    Spot { pos: Vec3, frame: Frame, intensity: Rgb, cos_total: f32, cos_start: f32 },
    Distant { w: Vec3, l: Rgb },
    Infinite(Box<Infinite>),
}

struct Infinite {
    radiance: Rgb,
    map: Option<(Arc<TexImage>, Distribution2D)>,
    light_to_world: Mat4,
    world_to_light: Mat4,
}

/// All lights of a scene, built once per render.
pub struct SceneLights<'a> {
    /// The accelerator whose primitive indices `tri_lights` holds: borrowed so that the
    /// lights cannot outlive it (its triangles are copied into `kinds`, so never read).
    #[allow(dead_code)]
    accel: &'a dyn Accel,
    kinds: Vec<Kind>,
    power: Vec<Rgb>,
    choose: Distribution1D,
    /// Emitting triangles, sorted by prim: (prim, light index).
    tri_lights: Vec<(u32, u32)>,
    infinite: Vec<u32>,
    /// Scene bounding sphere (distant and infinite lights).
    center: Vec3,
    radius: f32,
}

impl<'a> SceneLights<'a> {
    pub fn new(scene: &Scene, accel: &'a dyn Accel, strategy: LightStrategy) -> Self {
        let (center, radius) = if scene.bounds.is_empty() {
            (Vec3::ZERO, 1.0)
        } else {
            let r = scene.bounds.diagonal().length() * 0.5;
            (scene.bounds.center(), if r > 0.0 { r } else { 1.0 })
        };
        let mut kinds = Vec::new();
        let mut tri_lights = Vec::new();
        for prim in 0..accel.triangle_count() as u32 {
            let t = accel.triangle(prim);
            if let Some(al) = t.area_light.and_then(|i| scene.area_lights.get(i as usize)) {
                if al.l.max_element() > 0.0 && t.area > 0.0 {
                    tri_lights.push((prim, kinds.len() as u32));
                    kinds.push(Kind::Tri { l: al.l, two_sided: al.two_sided, tri: t });
                }
            }
        }
        let mut infinite = Vec::new();
        for light in &scene.lights {
            let k = match light {
                Light::Point { pos, intensity } => Kind::Point { pos: *pos, intensity: *intensity },
                Light::Spot { pos, dir, intensity, cos_total_width, cos_falloff_start } => Kind::Spot {
                    pos: *pos,
                    frame: Frame::from_normal(dir.normalize_or(Vec3::Z)),
                    intensity: *intensity,
                    cos_total: *cos_total_width,
                    cos_start: cos_falloff_start.max(*cos_total_width),
                },
                Light::Distant { dir_to_light, radiance } => {
                    Kind::Distant { w: dir_to_light.normalize_or(Vec3::Z), l: *radiance }
                }
                Light::Infinite { radiance, map, light_to_world } => {
                    infinite.push(kinds.len() as u32);
                    let map = map.as_ref().filter(|m| m.width > 0 && m.height > 0).map(|m| {
                        let (w, h) = (m.width as usize, m.height as usize);
                        let mut f = Vec::with_capacity(w * h);
                        for v in 0..h {
                            let sin_theta = (PI * (v as f32 + 0.5) / h as f32).sin();
                            for u in 0..w {
                                f.push(luminance(m.texels[v * w + u]).max(0.0) * sin_theta);
                            }
                        }
                        // Le is a bilinear lookup, so it can be non-zero in a texel whose own
                        // value is zero; a small floor keeps the pdf positive wherever Le is.
                        let avg = f.iter().map(|&x| x as f64).sum::<f64>() / f.len() as f64;
                        let floor = (avg * 1e-3) as f32;
                        for x in &mut f {
                            *x += floor;
                        }
                        (m.clone(), Distribution2D::new(&f, w, h))
                    });
                    Kind::Infinite(Box::new(Infinite {
                        radiance: *radiance,
                        map,
                        light_to_world: *light_to_world,
                        world_to_light: light_to_world.inverse(),
                    }))
                }
            };
            kinds.push(k);
        }
        let mut me = SceneLights {
            accel,
            kinds,
            power: Vec::new(),
            choose: Distribution1D::new(&[]),
            tri_lights,
            infinite,
            center,
            radius,
        };
        me.power = (0..me.kinds.len() as u32).map(|i| me.compute_power(i)).collect();
        let weights: Vec<f32> = match strategy {
            LightStrategy::Uniform => vec![1.0; me.kinds.len()],
            LightStrategy::Power => me.power.iter().map(|p| luminance(*p).max(0.0)).collect(),
        };
        me.choose = Distribution1D::new(&weights);
        me
    }

    pub fn len(&self) -> usize {
        self.kinds.len()
    }
    pub fn is_empty(&self) -> bool {
        self.kinds.is_empty()
    }
    /// Picks a light; `None` if the scene has none.
    pub fn choose(&self, u: f32) -> Option<(u32, f32)> {
        if self.kinds.is_empty() {
            return None;
        }
        let (i, pmf, _) = self.choose.sample_discrete(u);
        Some((i as u32, pmf))
    }
    pub fn choose_pmf(&self, light: u32) -> f32 {
        if (light as usize) < self.kinds.len() { self.choose.discrete_pmf(light as usize) } else { 0.0 }
    }
    /// True for point, spot and distant lights.
    pub fn is_delta(&self, light: u32) -> bool {
        matches!(self.kinds[light as usize], Kind::Point { .. } | Kind::Spot { .. } | Kind::Distant { .. })
    }
    /// A point or spot light's position, intensity I (W/sr) and, for a spot, its axis and
    /// pbrt-v3's cosines of the total width and of the falloff start; `None` for other lights.
    pub fn point_or_spot(&self, light: u32) -> Option<(Vec3, Rgb, Option<(Vec3, f32, f32)>)> {
        match &self.kinds[light as usize] {
            Kind::Point { pos, intensity } => Some((*pos, *intensity, None)),
            Kind::Spot { pos, frame, intensity, cos_total, cos_start } => Some((*pos, *intensity, Some((frame.n, *cos_total, *cos_start)))),
            _ => None,
        }
    }
    /// The emitting surface area of an area light (both sides of a two-sided one); 0 for
    /// other lights.
    pub fn emitting_area(&self, light: u32) -> f32 {
        match &self.kinds[light as usize] {
            Kind::Tri { tri, two_sided, .. } => tri.area * if *two_sided { 2.0 } else { 1.0 },
            _ => 0.0,
        }
    }
    /// Total emitted flux (see the module notes).
    pub fn power(&self, light: u32) -> Rgb {
        self.power[light as usize]
    }

    fn compute_power(&self, light: u32) -> Rgb {
        let r2 = self.radius * self.radius;
        match &self.kinds[light as usize] {
            Kind::Tri { tri, l, two_sided, .. } => {
                *l * tri.area * PI * if *two_sided { 2.0 } else { 1.0 }
            }
            Kind::Point { intensity, .. } => *intensity * 4.0 * PI,
            Kind::Spot { intensity, cos_total, cos_start, .. } => {
                // Exact integral of the falloff delta^4 over the cone.
                *intensity * 2.0 * PI * ((1.0 - cos_start) + (cos_start - cos_total) / 5.0)
            }
            Kind::Distant { l, .. } => *l * PI * r2,
            Kind::Infinite(inf) => {
                let integral = match &inf.map {
                    None => Rgb::ONE * 4.0 * PI,
                    Some((img, _)) => {
                        // Integral over the sphere of the texels (dOmega = 2 pi^2 sin(theta) du dv).
                        let (w, h) = (img.width as usize, img.height as usize);
                        let mut s = glam::DVec3::ZERO;
                        for v in 0..h {
                            let sin_t = (std::f64::consts::PI * (v as f64 + 0.5) / h as f64).sin();
                            for u in 0..w {
                                s += img.texels[v * w + u].as_dvec3() * sin_t;
                            }
                        }
                        (s * (2.0 * std::f64::consts::PI * std::f64::consts::PI) / (w * h) as f64).as_vec3()
                    }
                };
                inf.radiance * integral * PI * r2
            }
        }
    }

    /// Index of the light of an emitting triangle hit (`u32::MAX` if it is not one).
    pub fn light_of_area_hit(&self, hit: &Hit) -> u32 {
        match self.tri_lights.binary_search_by_key(&hit.prim, |&(p, _)| p) {
            Ok(i) => self.tri_lights[i].1,
            Err(_) => u32::MAX,
        }
    }

    /// Radiance emitted by the surface at `hit` toward `wo` (unit, pointing away from the surface).
    pub fn le_area(&self, hit: &Hit, wo: Vec3) -> Rgb {
        let i = self.light_of_area_hit(hit);
        if i == u32::MAX {
            return Rgb::ZERO;
        }
        match &self.kinds[i as usize] {
            Kind::Tri { l, two_sided, .. } if *two_sided || hit.ng.dot(wo) > 0.0 => *l,
            _ => Rgb::ZERO,
        }
    }

    /// Solid-angle density with which `sample_li` of the triangle hit at `hit` picks the
    /// direction from `p_ref` to `hit.p` (excluding the choice pmf).
    pub fn pdf_li_area(&self, p_ref: Vec3, hit: &Hit) -> f32 {
        let i = self.light_of_area_hit(hit);
        if i == u32::MAX {
            return 0.0;
        }
        let Kind::Tri { tri, .. } = &self.kinds[i as usize] else { return 0.0 };
        let area = tri.area;
        let d = hit.p - p_ref;
        let d2 = d.length_squared();
        if d2 == 0.0 {
            return 0.0;
        }
        let cos = hit.ng.dot(d).abs() / d2.sqrt();
        if cos == 0.0 {
            return 0.0;
        }
        d2 / (cos * area)
    }

    /// Radiance arriving along a ray that leaves the scene in direction `dir` (sum of infinite lights).
    pub fn le_escape(&self, dir: Vec3) -> Rgb {
        self.infinite.iter().map(|&i| self.infinite_le(i, dir)).sum()
    }

    /// Combined solid-angle density with which light selection plus `sample_li` pick `dir`
    /// from the infinite lights: `sum_i choose_pmf(i) * pdf_i(dir)`. Unlike `pdf_li_area`
    /// this INCLUDES the choice pmf (an escaped ray names no single light).
    pub fn pdf_li_escape(&self, dir: Vec3) -> f32 {
        self.infinite.iter().map(|&i| self.choose_pmf(i) * self.infinite_pdf(i, dir)).sum()
    }

    fn infinite_le(&self, light: u32, dir: Vec3) -> Rgb {
        let Kind::Infinite(inf) = &self.kinds[light as usize] else { return Rgb::ZERO };
        match &inf.map {
            None => inf.radiance,
            Some((img, _)) => {
                let wl = inf.world_to_light.transform_vector3(dir).normalize_or_zero();
                // Environment maps are not flipped (pbrt-v3's infinite light looks v up from the top row).
                inf.radiance * img.bilerp_top_down(dir_to_uv(wl), WrapMode::Repeat)
            }
        }
    }

    fn infinite_pdf(&self, light: u32, dir: Vec3) -> f32 {
        let Kind::Infinite(inf) = &self.kinds[light as usize] else { return 0.0 };
        match &inf.map {
            None => 1.0 / (4.0 * PI),
            Some((_, dist)) => {
                let wl = inf.world_to_light.transform_vector3(dir).normalize_or_zero();
                let uv = dir_to_uv(wl);
                let sin_t = (uv.y * PI).sin();
                if sin_t <= 0.0 { 0.0 } else { dist.pdf(uv) / (2.0 * PI * PI * sin_t) }
            }
        }
    }

    /// Samples a direction (infinite lights): returns (light-space uv, world dir, pdf).
    fn infinite_sample_dir(&self, inf: &Infinite, u: Vec2) -> Option<(Vec3, f32)> {
        match &inf.map {
            None => Some((uniform_sphere(u), 1.0 / (4.0 * PI))),
            Some((_, dist)) => {
                let (uv, map_pdf) = dist.sample_continuous(u);
                let (theta, phi) = (uv.y * PI, uv.x * 2.0 * PI);
                let sin_t = theta.sin();
                if sin_t <= 0.0 || map_pdf <= 0.0 {
                    return None;
                }
                let wl = Vec3::new(sin_t * phi.cos(), sin_t * phi.sin(), theta.cos());
                let w = inf.light_to_world.transform_vector3(wl).normalize_or_zero();
                if w == Vec3::ZERO {
                    return None;
                }
                Some((w, map_pdf / (2.0 * PI * PI * sin_t)))
            }
        }
    }

    /// Samples incident radiance at `p` from `light`.
    pub fn sample_li(&self, light: u32, p: Vec3, u: Vec2) -> Option<LiSample> {
        let s = match self.kinds.get(light as usize)? {
            Kind::Tri { tri: t, l, two_sided, .. } => {
                let b = barycentrics(uniform_triangle(u));
                let (pl, n) = (t.point(b), t.emitting_normal(b));
                let d = pl - p;
                let d2 = d.length_squared();
                if !(d2 > 0.0) {
                    return None;
                }
                let dist = d2.sqrt();
                let wi = d / dist;
                let cos_l = -n.dot(wi);
                if cos_l == 0.0 || (!two_sided && cos_l < 0.0) {
                    return None;
                }
                let pdf = d2 / (cos_l.abs() * t.area);
                if !pdf.is_finite() {
                    return None;
                }
                LiSample { li: *l, wi, pdf, p_light: pl, n_light: n, dist, is_delta: false }
            }
            Kind::Point { pos, intensity } => {
                let d = *pos - p;
                let d2 = d.length_squared();
                if !(d2 > 0.0) {
                    return None;
                }
                let dist = d2.sqrt();
                LiSample { li: *intensity / d2, wi: d / dist, pdf: 1.0, p_light: *pos, n_light: Vec3::ZERO, dist, is_delta: true }
            }
            Kind::Spot { pos, frame, intensity, cos_total, cos_start } => {
                let d = *pos - p;
                let d2 = d.length_squared();
                if !(d2 > 0.0) {
                    return None;
                }
                let dist = d2.sqrt();
                let wi = d / dist;
                let f = spot_falloff(frame.n.dot(-wi), *cos_total, *cos_start);
                if f == 0.0 {
                    return None;
                }
                LiSample { li: *intensity * f / d2, wi, pdf: 1.0, p_light: *pos, n_light: Vec3::ZERO, dist, is_delta: true }
            }
            Kind::Distant { w, l } => LiSample {
                li: *l,
                wi: *w,
                pdf: 1.0,
                p_light: p + *w * (2.0 * self.radius + (p - self.center).length()),
                n_light: -*w,
                dist: f32::INFINITY,
                is_delta: true,
            },
            Kind::Infinite(inf) => {
                let (wi, pdf) = self.infinite_sample_dir(inf, u)?;
                let li = self.infinite_le(light, wi);
                if li.max_element() <= 0.0 {
                    return None;
                }
                LiSample {
                    li,
                    wi,
                    pdf,
                    p_light: p + wi * (2.0 * self.radius + (p - self.center).length()),
                    n_light: -wi,
                    dist: f32::INFINITY,
                    is_delta: false,
                }
            }
        };
        if s.li.max_element() <= 0.0 || !(s.pdf > 0.0) { None } else { Some(s) }
    }

    /// Samples an emitted ray: chooses a light with `u_choose`, a position with `u1`, a
    /// direction with `u2`.
    pub fn sample_le(&self, u_choose: f32, u1: Vec2, u2: Vec2) -> Option<LeSample> {
        let (light, pmf) = self.choose(u_choose)?;
        self.sample_le_from(light, pmf, u1, u2)
    }

    /// True for emitting triangles (Lambertian emitters).
    pub fn is_area(&self, light: u32) -> bool {
        matches!(self.kinds.get(light as usize), Some(Kind::Tri { .. }))
    }

    /// True for an area light that emits from both sides.
    pub fn is_two_sided(&self, light: u32) -> bool {
        matches!(self.kinds.get(light as usize), Some(Kind::Tri { two_sided: true, .. }))
    }

    /// A point of area light `light` from `u` by the area-preserving square-to-triangle map
    /// (so equal-area cells of the square are equal-area pieces of the triangle), with its
    /// emitting normal (reversed for the `back` side of a two-sided light); `None` for other
    /// lights.
    pub fn area_point(&self, light: u32, u: Vec2, back: bool) -> Option<(Vec3, Vec3)> {
        let Some(Kind::Tri { tri: t, .. }) = self.kinds.get(light as usize) else { return None };
        let b = barycentrics(uniform_triangle(u));
        let n = t.emitting_normal(b);
        Some((t.point(b), if back { -n } else { n }))
    }

    /// `sample_le` for a given light, chosen with probability `pmf` by the caller.
    pub fn sample_le_from(&self, light: u32, pmf: f32, u1: Vec2, u2: Vec2) -> Option<LeSample> {
        if !(pmf > 0.0) {
            return None;
        }
        let s = match self.kinds.get(light as usize)? {
            Kind::Tri { tri: t, l, two_sided, .. } => {
                let b = barycentrics(uniform_triangle(u1));
                let (pl, n) = (t.point(b), t.emitting_normal(b));
                let (mut u2, mut side, mut dir_factor) = (u2, 1.0, 1.0);
                if *two_sided {
                    // Pick a hemisphere with u2.x, then reuse it; the density halves.
                    if u2.x < 0.5 {
                        u2.x = (u2.x * 2.0).min(ONE_MINUS_EPS);
                    } else {
                        u2.x = ((u2.x - 0.5) * 2.0).min(ONE_MINUS_EPS);
                        side = -1.0;
                    }
                    dir_factor = 2.0;
                }
                let ns = n * side;
                let wl = cosine_hemisphere(u2);
                let d = Frame::from_normal(ns).to_world(wl);
                // Le cos / (pdf_pos pdf_dir) with pdf_pos = 1/A, pdf_dir = cos/(pi * dir_factor).
                let beta = *l * (PI * t.area * dir_factor / pmf);
                if !(wl.z > 0.0) {
                    return None;
                }
                // Offset like every ray leaving a surface: from the exact surface point a
                // particle re-hits its own emitter at t ~ 0 (a fifth of them on the Cornell box).
                LeSample { ray: Ray::new(crate::geometry::offset_ray_origin(pl, t.ng, d), d), n: ns, beta }
            }
            Kind::Point { pos, intensity } => {
                LeSample { ray: Ray::new(*pos, uniform_sphere(u1)), n: Vec3::ZERO, beta: *intensity * (4.0 * PI / pmf) }
            }
            Kind::Spot { pos, frame, intensity, cos_total, cos_start } => {
                let wl = uniform_cone(u1, *cos_total);
                let pdf = 1.0 / (2.0 * PI * (1.0 - cos_total));
                let f = spot_falloff(wl.z, *cos_total, *cos_start);
                LeSample { ray: Ray::new(*pos, frame.to_world(wl)), n: Vec3::ZERO, beta: *intensity * (f / (pdf * pmf)) }
            }
            Kind::Distant { w, l } => {
                let fr = Frame::from_normal(*w);
                let dsk = concentric_disk(u1);
                let o = self.center + (*w + fr.s * dsk.x + fr.t * dsk.y) * self.radius;
                let area = PI * self.radius * self.radius;
                LeSample { ray: Ray::new(o, -*w), n: -*w, beta: *l * (area / pmf) }
            }
            Kind::Infinite(inf) => {
                let (wi, pdf_dir) = self.infinite_sample_dir(inf, u1)?;
                let fr = Frame::from_normal(wi);
                let dsk = concentric_disk(u2);
                let o = self.center + (wi + fr.s * dsk.x + fr.t * dsk.y) * self.radius;
                let area = PI * self.radius * self.radius;
                let le = self.infinite_le(light, wi);
                LeSample { ray: Ray::new(o, -wi), n: -wi, beta: le * (area / (pdf_dir * pmf)) }
            }
        };
        if s.beta.max_element() <= 0.0 || !s.beta.is_finite() { None } else { Some(s) }
    }
}

const ONE_MINUS_EPS: f32 = 1.0 - f32::EPSILON / 2.0;

/// The three barycentrics of a uniform triangle sample (b0, b1).
#[inline]
pub fn barycentrics(b: Vec2) -> [f32; 3] {
    [b.x, b.y, 1.0 - b.x - b.y]
}

/// pbrt-v3's spot falloff: 0 outside the cone, 1 inside the inner cone, delta^4 between.
pub fn spot_falloff(cos_theta: f32, cos_total: f32, cos_start: f32) -> f32 {
    if cos_theta < cos_total {
        0.0
    } else if cos_theta >= cos_start {
        1.0
    } else {
        let d = (cos_theta - cos_total) / (cos_start - cos_total);
        (d * d) * (d * d)
    }
}

/// pbrt-v3's (phi / 2pi, theta / pi) for a light-space unit direction.
fn dir_to_uv(w: Vec3) -> Vec2 {
    let theta = w.z.clamp(-1.0, 1.0).acos();
    let mut phi = w.y.atan2(w.x);
    if phi < 0.0 {
        phi += 2.0 * PI;
    }
    Vec2::new(phi / (2.0 * PI), theta / PI)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn uv_mapping_round_trip() {
        for &w in &[Vec3::new(0.3, -0.5, 0.81), Vec3::new(-0.9, 0.1, -0.2), Vec3::new(0.0, 0.7, 0.7)] {
            let w = w.normalize();
            let uv = dir_to_uv(w);
            let (theta, phi) = (uv.y * PI, uv.x * 2.0 * PI);
            let b = Vec3::new(theta.sin() * phi.cos(), theta.sin() * phi.sin(), theta.cos());
            assert!((b - w).length() < 1e-5);
        }
    }
}
