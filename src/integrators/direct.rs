//! `direct`: pbrt-v3's `directlighting` for Lambertian surfaces: emission plus direct
//! light at the first hit. (pbrt-v3's `maxdepth` only limits specular recursion, which
//! Lambertian scenes never take, so it is accepted and has no effect.)
//!
//! Parameters: [`PARAMS`] (`strategy=all`: one light sample and one BSDF sample for every
//! light, with MIS; `one`: one light chosen by power, which is `path` with maxdepth 1).
//!
//! Simplification: pbrt-v3 takes `nsamples` light samples per area light; bicluster takes
//! one per light per camera sample (raise the pixel samples instead).

use super::path::PathIntegrator;
use super::surface::lambertian_at;
use super::{IntegratorInfo, ParamDoc, RenderContext};
use crate::diag::{Diagnostics, Result};
use crate::film::Film;
use crate::geometry::{offset_ray_origin, Ray, Rgb};
use crate::lights::{LightStrategy, SceneLights};
use crate::sampling::warp::power_heuristic;
use crate::sampling::Sampler;
use crate::scene::{Light, ParamSet};
use crate::stats::{RayCounts, RenderStats, StageTimer};

pub static PARAMS: &[ParamDoc] = &[
    ParamDoc { name: "strategy", ty: "string", default: "all", doc: "all: sample every light; one: one light chosen by power" },
    ParamDoc { name: "maxdepth", ty: "integer", default: "5", doc: "specular recursion depth (no effect for Lambertian surfaces)" },
];

pub static INFO: IntegratorInfo = IntegratorInfo {
    name: "direct",
    description: "emission + direct lighting at the first hit (pbrt-v3's `directlighting`)",
    params: &[PARAMS],
    create,
    vpl_gather: None,
};

fn create(params: &ParamSet, diags: &mut Diagnostics) -> Result<Box<dyn super::Integrator>> {
    let _ = diags;
    let p = super::Params::new(params, "direct");
    p.int(&PARAMS[1], 0, i32::MAX as i64)?;
    match p.option(&PARAMS[0], &[("all", true), ("one", false)])? {
        true => Ok(Box::new(DirectAll)),
        false => Ok(Box::new(PathIntegrator { max_depth: 1, rr_threshold: 1.0, strategy: LightStrategy::Power })),
    }
}

/// pbrt-v3's UniformSampleAllLights with one sample per light.
pub struct DirectAll;

impl super::Integrator for DirectAll {
    fn render(&self, ctx: &RenderContext, film: &mut Film, stats: &mut RenderStats) -> Result<()> {
        let t = StageTimer::start("preprocess");
        let lights = SceneLights::new(ctx.scene, ctx.accel, LightStrategy::Power);
        // Light indices: emitting triangles first, then Scene::lights in order.
        let n_tri = lights.len() - ctx.scene.lights.len();
        let infinite: Vec<bool> = (0..lights.len())
            .map(|i| i >= n_tri && matches!(ctx.scene.lights[i - n_tri], Light::Infinite { .. }))
            .collect();
        let inf_pmf: f32 = (0..lights.len()).filter(|&i| infinite[i]).map(|i| lights.choose_pmf(i as u32)).sum();
        stats.stages.push(t.finish());
        super::render_camera_samples(ctx, film, stats, |ray, sampler, counts| li_all(ctx, &lights, &infinite, inf_pmf, ray, sampler, counts));
        Ok(())
    }
}

fn li_all(
    ctx: &RenderContext,
    lights: &SceneLights,
    infinite: &[bool],
    inf_pmf: f32,
    ray: &Ray,
    sampler: &mut Sampler,
    counts: &mut RayCounts,
) -> Rgb {
    let accel = ctx.accel;
    let Some(hit) = accel.intersect(ray) else { return lights.le_escape(ray.d) };
    let wo = -ray.d;
    let mut l = lights.le_area(&hit, wo);
    let Some(bsdf) = lambertian_at(ctx.scene, &hit) else { return l };
    for light in 0..lights.len() as u32 {
        let u_light = sampler.get_2d();
        let u_bsdf = sampler.get_2d();
        let mut delta = lights.is_delta(light);
        if let Some(ls) = lights.sample_li(light, hit.p, u_light) {
            delta = ls.is_delta;
            let f = bsdf.f(wo, ls.wi) * ls.wi.dot(bsdf.ns()).abs();
            if f.max_element() > 0.0 {
                counts.shadow += 1;
                if !accel.occluded(&ls.shadow_ray(hit.p, hit.ng)) {
                    let w = if ls.is_delta { 1.0 } else { power_heuristic(1.0, ls.pdf, 1.0, bsdf.pdf(wo, ls.wi)) };
                    l += f * ls.li * (w / ls.pdf);
                }
            }
        }
        if delta {
            continue;
        }
        // BSDF sample, counted only where it reaches this light.
        let Some((wi, f, pdf)) = bsdf.sample(wo, u_bsdf) else { continue };
        let fc = f * wi.dot(bsdf.ns()).abs();
        counts.bounce += 1;
        match accel.intersect(&Ray::new(offset_ray_origin(hit.p, hit.ng, wi), wi)) {
            Some(h2) if h2.area_light.is_some() && lights.light_of_area_hit(&h2) == light => {
                let le = lights.le_area(&h2, -wi);
                if le.max_element() > 0.0 {
                    let w = power_heuristic(1.0, pdf, 1.0, lights.pdf_li_area(hit.p, &h2));
                    l += fc * le * (w / pdf);
                }
            }
            None if infinite[light as usize] => {
                // The per-light density of an escaped direction: the combined infinite-light
                // density without the choice pmfs. Exact for one infinite light or for
                // constant ones (all have density 1/4pi).
                let pdf_l = if inf_pmf > 0.0 { lights.pdf_li_escape(wi) / inf_pmf } else { 0.0 };
                let n_inf = infinite.iter().filter(|&&b| b).count() as f32;
                // le_escape sums all infinite lights; this light's share for constant lights.
                let le = lights.le_escape(wi) / n_inf;
                let w = power_heuristic(1.0, pdf, 1.0, pdf_l);
                l += fc * le * (w / pdf);
            }
            _ => {}
        }
    }
    l
}
