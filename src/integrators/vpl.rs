//! `vpl`: instant radiosity with the exact (brute-force) VPL sum: every VPL with one shadow
//! ray at every camera shading point. The reference for `pbgi` and `bidir`; its parameters
//! are the VPL pipeline's ([`super::pipeline`]).

use super::pipeline::{self, Gather, GatherContext, VplSettings};
use super::{IntegratorInfo, RenderContext};
use crate::diag::{Diagnostics, Result};
use crate::film::Film;
use crate::geometry::Rgb;
use crate::scene::ParamSet;
use crate::stats::RenderStats;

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

/// The exact sum as a gather step.
pub struct ExactSum;

impl Gather for ExactSum {
    fn gather(&self, g: &GatherContext, stats: &mut RenderStats) -> Result<Vec<Rgb>> {
        let (l, rays) = crate::vpl::brute::shade(g.accel, g.points, g.vpls, g.deltas, g.eval);
        stats.rays.shadow += rays;
        stats.counters.set(&VPL_EVALUATIONS, rays as f64);
        Ok(l)
    }
}

impl super::Integrator for VplIntegrator {
    fn render(&self, ctx: &RenderContext, film: &mut Film, stats: &mut RenderStats) -> Result<()> {
        pipeline::render(ctx, &self.settings, &ExactSum, film, stats)
    }
}
