//! `path`: unidirectional path tracing of Lambertian surfaces with next-event estimation and
//! multiple importance sampling (power heuristic) for area and infinite lights.
//!
//! Parameters: [`PARAMS`], pbrt-v3's (`maxdepth` in pbrt-v3's meaning; Russian roulette
//! after bounce 3 when max(β) < `rrthreshold`, with q = max(0.05, 1 − max(β)); `spatial`, pbrt-v3's
//! default light strategy, is served by `power`).
//!
//! Estimator: pbrt-v3's, except that the BSDF-sampled ray used for MIS of the light sample
//! is the path's continuation ray (as pbrt-v4 does) instead of an extra ray per bounce, and
//! the light-sample MIS weight includes the light-choice probability. Both estimate the
//! same integral; this one traces about a third fewer rays.

use super::surface::lambertian_at;
use super::{IntegratorInfo, ParamDoc, RenderContext};
use crate::diag::{Diagnostics, Result};
use crate::film::Film;
use crate::geometry::{offset_ray_origin, Ray, Rgb, Vec3};
use crate::lights::{LightStrategy, SceneLights};
use crate::sampling::warp::power_heuristic;
use crate::sampling::Sampler;
use crate::scene::ParamSet;
use crate::stats::{RayCounts, RenderStats, StageTimer};

pub static PARAMS: &[ParamDoc] = &[
    ParamDoc { name: "maxdepth", ty: "integer", default: "5", doc: "maximum path depth: 1 = emission + direct, 2 = + one indirect bounce" },
    ParamDoc { name: "rrthreshold", ty: "float", default: "1", doc: "Russian roulette after bounce 3 when the path throughput's largest component is below this (0 = none)" },
    ParamDoc { name: "lightsamplestrategy", ty: "string", default: "spatial", doc: "light selection: uniform, power (spatial is served by power)" },
];

pub static INFO: IntegratorInfo = IntegratorInfo {
    name: "path",
    description: "Lambertian path tracer with next-event estimation and MIS (pbrt-v3's `path`)",
    params: &[PARAMS],
    create,
    vpl_gather: None,
};

fn create(params: &ParamSet, diags: &mut Diagnostics) -> Result<Box<dyn super::Integrator>> {
    Ok(Box::new(PathIntegrator::from_params(params, diags)?))
}

#[derive(Clone, Debug)]
pub struct PathIntegrator {
    pub max_depth: u32,
    pub rr_threshold: f32,
    pub strategy: LightStrategy,
}

impl PathIntegrator {
    pub fn from_params(params: &ParamSet, diags: &mut Diagnostics) -> Result<Self> {
        let p = super::Params::new(params, "path");
        let max_depth = p.int(&PARAMS[0], 0, i32::MAX as i64)? as u32;
        let rr_threshold = p.float(&PARAMS[1], 0.0, f32::MAX)?;
        let strategy = p.light_strategy(PARAMS[2].default, diags)?;
        Ok(PathIntegrator { max_depth, rr_threshold, strategy })
    }
}

impl super::Integrator for PathIntegrator {
    fn render(&self, ctx: &RenderContext, film: &mut Film, stats: &mut RenderStats) -> Result<()> {
        let t = StageTimer::start("preprocess");
        let lights = SceneLights::new(ctx.scene, ctx.accel, self.strategy);
        stats.stages.push(t.finish());
        super::render_camera_samples(ctx, film, stats, |ray, sampler, counts| self.li(ctx, &lights, ray, sampler, counts));
        Ok(())
    }
}

impl PathIntegrator {
    /// Radiance along a camera ray.
    pub fn li(&self, ctx: &RenderContext, lights: &SceneLights, camera_ray: &Ray, sampler: &mut Sampler, counts: &mut RayCounts) -> Rgb {
        let scene = ctx.scene;
        let accel = ctx.accel;
        let mut l = Rgb::ZERO;
        let mut beta = Rgb::ONE;
        let mut ray = *camera_ray;
        // Where the last bounce left from and the BSDF density of its direction (for MIS
        // of emission found by BSDF sampling); None for the camera ray.
        let mut prev: Option<(Vec3, f32)> = None;
        let mut depth = 0u32;
        loop {
            if prev.is_some() {
                counts.bounce += 1;
            }
            let Some(hit) = accel.intersect(&ray) else {
                let le = lights.le_escape(ray.d);
                if le.max_element() > 0.0 {
                    let w = match prev {
                        None => 1.0,
                        Some((_, bsdf_pdf)) => power_heuristic(1.0, bsdf_pdf, 1.0, lights.pdf_li_escape(ray.d)),
                    };
                    l += beta * le * w;
                }
                break;
            };
            let wo = -ray.d;
            if hit.area_light.is_some() {
                let le = lights.le_area(&hit, wo);
                if le.max_element() > 0.0 {
                    let w = match prev {
                        None => 1.0,
                        Some((p_prev, bsdf_pdf)) => {
                            let light = lights.light_of_area_hit(&hit);
                            let pdf_l = lights.choose_pmf(light) * lights.pdf_li_area(p_prev, &hit);
                            power_heuristic(1.0, bsdf_pdf, 1.0, pdf_l)
                        }
                    };
                    l += beta * le * w;
                }
            }
            if depth >= self.max_depth {
                break;
            }
            let Some(bsdf) = lambertian_at(scene, &hit) else { break };

            // Next-event estimation: one light, one sample.
            let u_choose = sampler.get_1d();
            let u_light = sampler.get_2d();
            if let Some((light, pmf)) = lights.choose(u_choose) {
                if let Some(ls) = lights.sample_li(light, hit.p, u_light) {
                    let f = bsdf.f(wo, ls.wi) * ls.wi.dot(bsdf.ns()).abs();
                    if f.max_element() > 0.0 {
                        counts.shadow += 1;
                        if !accel.occluded(&ls.shadow_ray(hit.p, hit.ng)) {
                            let pdf_l = pmf * ls.pdf;
                            let w = if ls.is_delta { 1.0 } else { power_heuristic(1.0, pdf_l, 1.0, bsdf.pdf(wo, ls.wi)) };
                            l += beta * f * ls.li * (w / pdf_l);
                        }
                    }
                }
            }

            // Continue the path by sampling the BSDF.
            let Some((wi, f, pdf)) = bsdf.sample(wo, sampler.get_2d()) else { break };
            beta *= f * (wi.dot(bsdf.ns()).abs() / pdf);
            if !beta.is_finite() || beta.max_element() <= 0.0 {
                break;
            }
            prev = Some((hit.p, pdf));
            ray = Ray::new(offset_ray_origin(hit.p, hit.ng, wi), wi);
            // pbrt-v3: roulette once more than three bounces are done.
            let m = beta.max_element();
            if m < self.rr_threshold && depth > 3 {
                let q = (1.0 - m).max(0.05);
                if sampler.get_1d() < q {
                    break;
                }
                beta /= 1.0 - q;
            }
            depth += 1;
        }
        l
    }
}
