//! The paper's VPLs: surfaces sampled uniformly by area (stratified over the triangle CDF),
//! each sample a Lambertian VPL carrying the flux it reflects of the direct irradiance;
//! `nvpls` counts VPLs, as in the paper ("100 k VPLs"), not samples.
//!
//! Irradiance estimator: `light_samples` samples per point, each choosing a light with the
//! scene's light strategy and sampling it once with one shadow ray, combined by multiple
//! importance sampling (power heuristic) with as many cosine-weighted rays per side that
//! count the emission they hit (unbiased: E[Φ] is the exact reflected flux; the cosine
//! rays bound the estimate where light sampling alone has unbounded variance, at surfaces
//! touching an emitter). A surface lit from both sides gives up to two VPLs, one per side.

use crate::parallel::par_chunks_ordered_multi;
use crate::sampling::rng::Rng;
use super::{Vpl, VplParams};
use crate::lights::barycentrics;
use crate::scene::materials::{albedo, never_reflects};
use crate::accel::Accel;
use crate::geometry::{offset_ray_origin, Frame, Ray, Rgb};
use crate::sampling::warp::{cosine_hemisphere, power_heuristic};
use std::f32::consts::FRAC_1_PI;
use crate::lights::SceneLights;
use crate::sampling::Distribution1D;
use crate::sampling::warp::uniform_triangle;
use crate::scene::Scene;
use std::sync::atomic::{AtomicU64, Ordering};

/// Most surface samples drawn per VPL asked for: a scene that lights less than 1/64 of its
/// surface gets fewer VPLs than `nvpls` rather than an unbounded sample count.
const MAX_SAMPLES_PER_VPL: usize = 64;

/// Exactly `p.count` lit VPLs (fewer only when the scene's lit fraction is below
/// 1/[`MAX_SAMPLES_PER_VPL`]): a pilot of at most 8192 samples estimates the fraction of
/// samples that yield a VPL, the full stratified draw takes enough samples for the count
/// with a 4% margin (again if it still falls short), and the VPLs beyond the count are
/// thinned by systematic sampling in sample order (spatially stratified too), their power
/// and area scaled up by the ratio so that the estimator stays unbiased. Returns the VPLs,
/// the shadow rays and the samples of the final draw; deterministic (every step depends on
/// the seed only).
pub(super) fn generate(scene: &Scene, accel: &dyn Accel, lights: &SceneLights, p: &VplParams) -> (Vec<Vpl>, u64, u64) {
    let target = p.count;
    if target == 0 {
        return (Vec::new(), 0, 0);
    }
    let max_samples = target.saturating_mul(MAX_SAMPLES_PER_VPL).min(super::MAX_VPLS * 4);
    let (pilot, mut rays) = draw(scene, accel, lights, p, target.min(8192));
    if pilot.is_empty() {
        return (pilot, rays, 0);
    }
    let mut n = target;
    if pilot.len() < target.min(8192) {
        n = ((target as f64 * target.min(8192) as f64 / pilot.len() as f64) * 1.04).ceil() as usize;
    }
    let mut vpls;
    loop {
        n = n.min(max_samples);
        let (v, r) = draw(scene, accel, lights, p, n);
        rays += r;
        vpls = v;
        if vpls.len() >= target || n == max_samples || vpls.is_empty() {
            break;
        }
        n = ((n as f64 * target as f64 / vpls.len() as f64) * 1.04).ceil() as usize;
    }
    if vpls.len() > target {
        let m = vpls.len();
        let scale = m as f32 / target as f32;
        let u = Rng::new(p.seed ^ 0x7417_5eed, 0).f32() as f64;
        vpls = (0..target)
            .map(|k| {
                let mut v = vpls[(((k as f64 + u) * m as f64 / target as f64) as usize).min(m - 1)];
                v.power *= scale;
                v.area *= scale;
                v
            })
            .collect();
    }
    (vpls, rays, n as u64)
}

/// `n` surface samples stratified over the area CDF: the VPLs they yield and the shadow rays.
fn draw(scene: &Scene, accel: &dyn Accel, lights: &SceneLights, p: &VplParams, n: usize) -> (Vec<Vpl>, u64) {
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
            // MIS with the cosine samples below (power heuristic, one sample each).
            let pdf_l = s.pdf * pmf;
            let w = if s.is_delta { 1.0 } else { power_heuristic(1.0, pdf_l, 1.0, cos * FRAC_1_PI) };
            e[side] += s.li * (cos * w / (pdf_l * m as f32));
        }
        // The second strategy: per side, one cosine-weighted direction per light sample,
        // counting the emission it finds (bounded where light sampling is not: a receiver
        // touching a small emitter, e.g. the stone around Sibenik's rose-window glass).
        for side in 0..2 {
            if rho.max_element() <= 0.0 || lights.is_empty() {
                break;
            }
            let (nside, ngside) = if side == 0 { (ns, t.ng) } else { (-ns, -t.ng) };
            let frame = Frame::from_normal(nside);
            for _ in 0..m {
                let d = frame.to_world(cosine_hemisphere(r.v2()));
                let cos = d.dot(nside);
                if !(cos > 0.0) || d.dot(ngside) <= 0.0 {
                    continue;
                }
                let pdf_b = cos * FRAC_1_PI;
                nrays += 1;
                let ray = Ray::new(offset_ray_origin(x, t.ng, d), d);
                let (le, pdf_l) = match accel.intersect(&ray) {
                    None => (lights.le_escape(d), lights.pdf_li_escape(d)),
                    Some(hit) => {
                        if hit.area_light.is_none() {
                            continue;
                        }
                        let le = lights.le_area(&hit, -d);
                        if !(le.max_element() > 0.0) {
                            continue;
                        }
                        let l = lights.light_of_area_hit(&hit);
                        (le, lights.choose_pmf(l) * lights.pdf_li_area(x, &hit))
                    }
                };
                if !(le.max_element() > 0.0) {
                    continue;
                }
                let w = power_heuristic(1.0, pdf_b, 1.0, pdf_l);
                e[side] += le * (cos * w / (pdf_b * m as f32));
            }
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
