//! `vpl`: instant radiosity with the exact (brute-force) VPL sum: every VPL with one shadow
//! ray at every camera shading point. The reference for `pbgi` and `bidir`.
//!
//! | parameter | type | default | meaning |
//! |---|---|---|---|
//! | nvpls | integer | 100000 | surface mode: surface samples (VPLs); lighttrace: light paths |
//! | mode | string | surface | `surface` (the paper's: surfaces sampled by area, direct irradiance at each) or `lighttrace` (Keller's particles) |
//! | maxdepth | integer | 1 | lighttrace: deepest bounce that deposits VPLs (1 = one indirect bounce) |
//! | lightsamples | integer | 1 | surface mode: light samples (shadow rays) per VPL |
//! | vslk | integer | 8 | k of the k-nearest-VPL distance that sets each VSL radius |
//! | vslradius | float | 1 | VSL radius scale (× k-NN distance); 0 = point lights |
//! | clamp | float | 0 | pbrt-v2 igi's `glimit` on G = cos cos / d² (point lights); 0 = off (use VSLs) |
//! | direct | string | sampled | `sampled` (light sampling at each shading point), `vpl` (area lights become VPLs too; other lights stay sampled), `none` (indirect only) |
//! | directsamples | integer | 1 | light samples per shading point for `direct=sampled` |
//! | directvpls | integer | nvpls | emitter VPLs for `direct=vpl` |
//! | seed | integer | 0 | VPL seed, mixed with the sampler seed (`--seed`) |
//! | lightsamplestrategy | string | power | light choice: uniform, power (spatial = power) |
//!
//! Emission seen directly by the camera is always added; `direct` only chooses how light
//! reaches the shading points on its first bounce.

use super::{IntegratorInfo, ParamDoc, RenderContext};
use crate::diag::{Diagnostics, Error, Result};
use crate::film::Film;
use crate::geometry::Rgb;
use crate::lights::{LightStrategy, SceneLights};
use crate::scene::ParamSet;
use crate::shading_points::ShadingPoints;
use crate::stats::{RenderStats, StageTimer};
use crate::vpl::rng::Rng;
use crate::vpl::vsl::VplEval;
use crate::vpl::{VplMode, VplParams};
use rayon::prelude::*;

pub static PARAMS: &[ParamDoc] = &[
    ParamDoc { name: "nvpls", ty: "integer", default: "100000", doc: "surface mode: surface samples (VPLs); lighttrace: light paths" },
    ParamDoc { name: "mode", ty: "string", default: "surface", doc: "surface (sample surfaces by area) or lighttrace (particles from the lights)" },
    ParamDoc { name: "maxdepth", ty: "integer", default: "1", doc: "lighttrace: deepest bounce depositing VPLs (1 = one indirect bounce)" },
    ParamDoc { name: "lightsamples", ty: "integer", default: "1", doc: "surface mode: light samples (shadow rays) per VPL" },
    ParamDoc { name: "vslk", ty: "integer", default: "8", doc: "k of the k-nearest-VPL distance setting each VSL radius" },
    ParamDoc { name: "vslradius", ty: "float", default: "1", doc: "VSL radius scale (x k-NN distance); 0 = point lights" },
    ParamDoc { name: "clamp", ty: "float", default: "0", doc: "glimit on G = cos cos / d^2 with point lights (pbrt-v2 igi); 0 = off" },
    ParamDoc { name: "direct", ty: "string", default: "sampled", doc: "sampled (light sampling), vpl (area lights as VPLs), none (indirect only)" },
    ParamDoc { name: "directsamples", ty: "integer", default: "1", doc: "light samples per shading point for direct=sampled" },
    ParamDoc { name: "directvpls", ty: "integer", default: "nvpls", doc: "emitter VPLs for direct=vpl" },
    ParamDoc { name: "seed", ty: "integer", default: "0", doc: "VPL seed, mixed with the sampler seed" },
    ParamDoc { name: "lightsamplestrategy", ty: "string", default: "power", doc: "light choice: uniform, power (spatial = power)" },
];

pub static INFO: IntegratorInfo = IntegratorInfo {
    name: "vpl",
    description: "VPLs / virtual spherical lights, exact sum with one shadow ray per VPL and shading point",
    params: PARAMS,
    create,
};

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Direct {
    Sampled,
    Vpl,
    None,
}

/// The `vpl` integrator's settings (public so tests and `compare` can build one directly).
#[derive(Clone, Debug)]
pub struct VplIntegrator {
    pub vpl: VplParams,
    pub eval: VplEval,
    pub direct: Direct,
    pub direct_samples: u32,
    pub direct_vpls: usize,
    pub strategy: LightStrategy,
}

fn create(params: &ParamSet, diags: &mut Diagnostics) -> Result<Box<dyn super::Integrator>> {
    Ok(Box::new(VplIntegrator::from_params(params, diags)?))
}

impl VplIntegrator {
    pub fn from_params(params: &ParamSet, diags: &mut Diagnostics) -> Result<Self> {
        let at = |msg: String| match params.iter().next() {
            Some(p) => Error::at(&p.loc, msg),
            None => Error::new(msg),
        };
        let nvpls = super::int_param_at_least(params, "nvpls", 100_000, 0)? as usize;
        if nvpls > crate::vpl::MAX_VPLS {
            return Err(at(format!("vpl: nvpls {} exceeds the limit {}", nvpls, crate::vpl::MAX_VPLS)));
        }
        let mode_s = params.string("mode", "surface")?;
        let mode = VplMode::parse(&mode_s).ok_or_else(|| at(format!("vpl: mode \"{}\" unknown (surface, lighttrace)", mode_s)))?;
        let max_depth = super::int_param_at_least(params, "maxdepth", 1, 1)?.min(64) as u32;
        let light_samples = super::int_param_at_least(params, "lightsamples", 1, 1)?.min(1024) as u32;
        let vsl_k = super::int_param_at_least(params, "vslk", 8, 0)?.min(256) as usize;
        let vsl_scale = params.float("vslradius", 1.0)?;
        let glimit = params.float("clamp", 0.0)?;
        if !(vsl_scale >= 0.0 && vsl_scale.is_finite()) || !(glimit >= 0.0 && glimit.is_finite()) {
            return Err(at("vpl: vslradius and clamp must be finite and >= 0".to_string()));
        }
        let direct_s = params.string("direct", "sampled")?;
        let direct = match direct_s.as_str() {
            "sampled" => Direct::Sampled,
            "vpl" => Direct::Vpl,
            "none" => Direct::None,
            s => return Err(at(format!("vpl: direct \"{}\" unknown (sampled, vpl, none)", s))),
        };
        let direct_samples = super::int_param_at_least(params, "directsamples", 1, 1)?.min(4096) as u32;
        let direct_vpls = super::int_param_at_least(params, "directvpls", nvpls.min(i32::MAX as usize) as i32, 0)? as usize;
        if direct_vpls > crate::vpl::MAX_VPLS {
            return Err(at(format!("vpl: directvpls {} exceeds the limit {}", direct_vpls, crate::vpl::MAX_VPLS)));
        }
        let seed = params.int("seed", 0)? as i64 as u64;
        let strategy = super::light_strategy(params, "power", diags)?;
        let eval = if glimit > 0.0 {
            VplEval::Clamped { glimit }
        } else if vsl_scale > 0.0 && vsl_k > 0 {
            VplEval::Vsl
        } else {
            VplEval::Point
        };
        Ok(VplIntegrator {
            vpl: VplParams { mode, count: nvpls, max_depth, light_samples, seed, vsl_k, vsl_scale },
            eval,
            direct,
            direct_samples,
            direct_vpls,
            strategy,
        })
    }
}

impl super::Integrator for VplIntegrator {
    fn render(&self, ctx: &RenderContext, film: &mut Film, stats: &mut RenderStats) -> Result<()> {
        let t = StageTimer::start("preprocess");
        let lights = SceneLights::new(ctx.scene, ctx.accel, self.strategy);
        stats.stages.push(t.finish());

        let t = StageTimer::start("vpls");
        let mut vp = self.vpl.clone();
        vp.seed = crate::sampling::rng::hash_words(&[ctx.sampler.seed, self.vpl.seed]);
        let (mut vpls, vstats) = crate::vpl::generate(ctx.scene, ctx.accel, &lights, &vp)?;
        stats.rays.shadow += vstats.shadow_rays;
        if self.direct == Direct::Vpl {
            let mut e = crate::vpl::emitter_vpls(&lights, self.direct_vpls, vp.seed ^ 0xd1ec7);
            e.compute_radii(vp.vsl_k, vp.vsl_scale);
            vpls.extend(&e);
        }
        stats.stages.push(t.finish());
        stats.counters.push(("vpls".into(), vpls.len() as f64));
        stats.counters.push(("vpl_indirect".into(), vstats.count as f64));
        let tp = vpls.total_power();
        stats.counters.push(("vpl_total_power_y".into(), crate::lights::luminance(Rgb::new(tp[0] as f32, tp[1] as f32, tp[2] as f32)) as f64));
        stats.counters.push(("vpl_generate_seconds".into(), vstats.seconds_generate));
        stats.counters.push(("vpl_radius_seconds".into(), vstats.seconds_radius));

        let t = StageTimer::start("shading points");
        let (pts, camera_rays) = ShadingPoints::generate(ctx.scene, ctx.accel, &lights, ctx.camera, film, &ctx.sampler);
        stats.rays.camera += camera_rays;
        stats.camera_samples += pts.camera_samples;
        stats.counters.push(("shading_points".into(), pts.len() as f64));
        stats.stages.push(t.finish());

        let t = StageTimer::start("shade");
        let (mut l, rays) = crate::vpl::brute::shade(ctx.accel, &pts, &vpls, self.eval);
        stats.rays.shadow += rays;
        stats.counters.push(("vpl_evaluations".into(), rays as f64));
        if self.direct != Direct::None {
            // Lights that VPLs cannot stand for stay sampled under direct=vpl.
            let only_non_area = self.direct == Direct::Vpl;
            let (d, rays) = direct_sampled(ctx, &lights, &pts, self.direct_samples, vp.seed, only_non_area);
            stats.rays.shadow += rays;
            for (a, b) in l.iter_mut().zip(d) {
                *a += b;
            }
        }
        ctx.progress.inc(pts.camera_samples);
        stats.stages.push(t.finish());

        pts.splat(film, &l);
        Ok(())
    }
}

/// Direct light at every shading point by light sampling: `n` samples, each a light chosen
/// by the light strategy and one shadow ray (unbiased for Lambertian receivers). With
/// `only_non_area`, samples that choose an area light contribute nothing (those lights are
/// VPLs then).
pub fn direct_sampled(
    ctx: &RenderContext,
    lights: &SceneLights,
    pts: &ShadingPoints,
    n: u32,
    seed: u64,
    only_non_area: bool,
) -> (Vec<Rgb>, u64) {
    let res: Vec<(Rgb, u64)> = (0..pts.len())
        .into_par_iter()
        .with_min_len(64)
        .map(|i| {
            let mut r = Rng::new(seed ^ 0xd12e_c7, i as u64);
            let (x, ns, ng, rho) = (pts.position[i], pts.normal[i], pts.ng[i], pts.albedo[i]);
            let mut sum = Rgb::ZERO;
            let mut rays = 0;
            for _ in 0..n {
                let (uc, ul) = (r.f32(), r.v2());
                let Some((light, pmf)) = lights.choose(uc) else { break };
                if only_non_area && lights.is_area(light) {
                    continue;
                }
                let Some(ls) = lights.sample_li(light, x, ul) else { continue };
                let cos = ls.wi.dot(ns);
                if cos <= 0.0 || ls.wi.dot(ng) <= 0.0 {
                    continue;
                }
                rays += 1;
                if ctx.accel.occluded(&super::shadow_ray(x, ng, &ls)) {
                    continue;
                }
                sum += ls.li * (cos / (ls.pdf * pmf));
            }
            (rho * sum * (1.0 / (std::f32::consts::PI * n as f32)), rays)
        })
        .collect();
    let rays = res.iter().map(|r| r.1).sum();
    (res.into_iter().map(|r| r.0).collect(), rays)
}
