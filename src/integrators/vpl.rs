//! `vpl`: instant radiosity with the exact (brute-force) VPL sum: every VPL with one shadow
//! ray at every camera shading point. The reference for `pbgi` and `bidir`; its parameters
//! are the VPL pipeline's ([`super::pipeline`]).

use super::pipeline::{self, Gather, GatherContext, VplSettings};
use super::{IntegratorInfo, RenderContext};
use crate::diag::{Diagnostics, Result};
use crate::film::Film;
use crate::geometry::Rgb;
use crate::scene::ParamSet;
use crate::stats::{PartialRender, RenderStats};
use rayon::prelude::*;

pub static INFO: IntegratorInfo = IntegratorInfo {
    name: "vpl",
    description: "VPLs / virtual spherical lights, exact sum with one shadow ray per VPL and shading point",
    params: &[pipeline::PARAMS],
    create,
    vpl_gather: Some(|p, d| Ok((VplSettings::from_params(p, "vpl", d)?, Box::new(ExactSum)))),
};

crate::stat!(pub VPL_EVALUATIONS = "vpl/evaluations", Count, "VPL-point pairs with G > 0 (one shadow ray each)");

/// The `vpl` integrator (public so tests and `compare` can build one directly).
#[derive(Clone, Debug)]
pub struct VplIntegrator {
    pub settings: VplSettings,
}

fn create(params: &ParamSet, diags: &mut Diagnostics) -> Result<Box<dyn super::Integrator>> {
    Ok(Box::new(VplIntegrator { settings: VplSettings::from_params(params, "vpl", diags)? }))
}

/// The exact sum as a gather step: [`crate::vpl::brute::shade_point`] at every point, in
/// parallel. A signal ([`crate::interrupt`], checked at every point) stops it: the points
/// from the first one not gathered on are left black and `stats.partial` says how many of
/// them (in camera order) were gathered.
pub struct ExactSum;

impl Gather for ExactSum {
    fn gather(&self, g: &GatherContext, stats: &mut RenderStats) -> Result<Vec<Rgb>> {
        let _stoppable = crate::interrupt::cooperate();
        let res: Vec<Option<(Rgb, u64)>> = (0..g.points.len())
            .into_par_iter()
            .with_min_len(16)
            .map(|i| crate::interrupt::requested().is_none().then(|| crate::vpl::brute::shade_point(g.accel, g.points, i, g.vpls, g.deltas, g.eval)))
            .collect();
        let rays: u64 = res.iter().flatten().map(|r| r.1).sum();
        stats.rays.shadow += rays;
        stats.counters.set(&VPL_EVALUATIONS, rays as f64);
        let done = res.iter().position(Option::is_none).unwrap_or(res.len());
        if done < res.len() {
            let fraction = done as f64 / res.len() as f64;
            stats.partial = Some(PartialRender { fraction, spp: 0, spp_max: 0, order: "rows" });
        }
        Ok(res.into_iter().map(|r| r.map_or(Rgb::ZERO, |r| r.0)).collect())
    }
}

impl super::Integrator for VplIntegrator {
    fn render(&self, ctx: &RenderContext, film: &mut Film, stats: &mut RenderStats) -> Result<()> {
        let s = &self.settings;
        let mut inputs = pipeline::prepare(ctx, s, film, stats)?;
        let mut l = pipeline::gather_in_place(ctx, &mut inputs, &ExactSum, stats)?;
        let Some(p) = stats.partial else {
            pipeline::finish(ctx, s, &inputs, l, film, stats);
            return Ok(());
        };
        // Stopped: the rows whose every point was gathered are splatted, nothing below.
        let n = inputs.hits.points.len();
        let done = (p.fraction * n as f64).round() as usize;
        let row = if done < n { inputs.hits.points.p_film[done].y.floor() } else { f32::INFINITY };
        let total = inputs.hits.camera_samples;
        inputs.hits = inputs.hits.rows_before(row);
        l.truncate(inputs.hits.points.len());
        let s = VplSettings { error_points: 0, ..s.clone() };
        pipeline::finish(ctx, &s, &inputs, l, film, stats);
        let fraction = inputs.hits.camera_samples as f64 / total.max(1) as f64;
        stats.partial = Some(PartialRender { fraction, spp: 0, spp_max: ctx.sampler.spp, order: "rows" });
        Ok(())
    }
}
