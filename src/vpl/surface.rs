//! The paper's VPLs: surfaces sampled uniformly by area (stratified over the triangle CDF),
//! each sample a Lambertian VPL carrying the flux it reflects of the direct irradiance.
//!
//! Irradiance estimator: `light_samples` samples per point, each choosing a light with the
//! scene's light strategy and sampling it once with one shadow ray (unbiased: E[Φ] is the
//! exact reflected flux). A surface lit from both sides gives up to two VPLs, one per side.

use super::rng::{par_chunks_ordered_multi, Rng};
use super::{Vpl, VplParams};
use crate::lights::barycentrics;
use crate::scene::materials::{albedo, never_reflects};
use crate::accel::Accel;
use crate::geometry::Rgb;
use crate::lights::SceneLights;
use crate::sampling::Distribution1D;
use crate::sampling::warp::uniform_triangle;
use crate::scene::Scene;
use std::sync::atomic::{AtomicU64, Ordering};

pub(super) fn generate(scene: &Scene, accel: &dyn Accel, lights: &SceneLights, p: &VplParams) -> (Vec<Vpl>, u64) {
    let n = p.count;
    let prims: Vec<u32> = (0..accel.triangle_count() as u32).filter(|&i| !never_reflects(scene, accel.triangle(i).material)).collect();
    let areas: Vec<f32> = prims.iter().map(|&i| accel.triangle(i).area).collect();
    let a_total: f64 = areas.iter().map(|&a| a as f64).sum();
    if n == 0 || prims.is_empty() || lights.is_empty() || !(a_total > 0.0) {
        return (Vec::new(), 0);
    }
    let dist = Distribution1D::new(&areas);
    let m = p.light_samples.max(1);
    let share = (a_total / n as f64) as f32;
    let rays = AtomicU64::new(0);
    let vpls = par_chunks_ordered_multi(n, |i, out| {
        let mut r = Rng::new(p.seed, i as u64);
        // Stratified over the area CDF: sample i lands in the i-th N-quantile of area.
        let u = ((i as f64 + r.f32() as f64) / n as f64) as f32;
        let (k, _, _) = dist.sample_discrete(u);
        let t = accel.triangle(prims[k]);
        let b = barycentrics(uniform_triangle(r.v2()));
        let (x, ns) = (t.point(b), t.shading_normal(b));
        let rho = albedo(scene, t.material, t.uv_at(b), x);
        let mut e = [Rgb::ZERO; 2]; // front (ng side), back
        let mut nrays = 0;
        for _ in 0..m {
            let uc = r.f32();
            let ul = r.v2();
            if rho.max_element() <= 0.0 {
                continue;
            }
            let Some((l, pmf)) = lights.choose(uc) else { continue };
            let Some(s) = lights.sample_li(l, x, ul) else { continue };
            let side = if s.wi.dot(t.ng) > 0.0 { 0 } else { 1 };
            let nside = if side == 0 { ns } else { -ns };
            let cos = s.wi.dot(nside);
            if cos <= 0.0 {
                continue;
            }
            nrays += 1;
            if accel.occluded(&s.shadow_ray(x, t.ng)) {
                continue;
            }
            e[side] += s.li * (cos / (s.pdf * pmf * m as f32));
        }
        rays.fetch_add(nrays, Ordering::Relaxed);
        for (side, e) in e.iter().enumerate() {
            let phi = rho * *e * share;
            if phi.max_element() > 0.0 && phi.is_finite() {
                out.push(Vpl { position: x, normal: if side == 0 { ns } else { -ns }, power: phi, radius: 0.0, area: share });
            }
        }
    });
    (vpls, rays.into_inner())
}
