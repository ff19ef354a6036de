//! `pbgi`: point-based global illumination (Christensen 2008) with the visibility of the
//! paper's Section 4, the baseline of its Table 1: for every shading point, one light cut
//! through the light tree ([`crate::cluster::cut`]: a node is accepted as one cluster when
//! A(ω)/d² < εL and π r²/d² < ε̃L, with x outside its bounding sphere; otherwise its children
//! are visited, and a leaf that is not accepted is evaluated VPL by VPL as `vpl` does). An
//! accepted cluster adds ρ/π · I(ω)/d² · ⟨n_x, −ω⟩⁺ · V, with ω and d from the cluster's
//! power-weighted centroid and V one shadow ray. The comparisons are strict, so ε = 0
//! evaluates every VPL exactly.
//!
//! Under `direct=vpl` point and spot lights are members of the light tree
//! ([`crate::vpl::delta`]): a point light is clustered like a VPL (its isotropic intensity is
//! exact in a cluster's I(ω)), a node holding a spot light is always refined.
//!
//! Under `error=E` the cut is Lightcuts': a priority queue by bound, refined until the largest
//! bound is below E × the running total ([`crate::cluster::cut`]'s module notes).
//!
//! Parameters: [`PARAMS`] (the light cut's, which `bidir` shares) and the VPL pipeline's
//! ([`super::pipeline::PARAMS`]); `bicluster integrators` lists them.

use super::pipeline::{self, Gather, GatherContext, VplSettings};
use super::{IntegratorInfo, ParamDoc, Params, RenderContext};
use crate::cluster::cut::{self, CutCounts, CutSettings, ErrorBound, ShadingCriteria, Visibility};
use crate::accel::Accel;
use crate::cluster::light_tree::{LightTree, LightTreeParams};
use crate::diag::{Diagnostics, Result};
use crate::film::Film;
use crate::geometry::Rgb;
use crate::scene::ParamSet;
use crate::shading_points::ShadingPoints;
use crate::sh::Window;
use crate::stats::{RenderStats, Summary};
use crate::vpl::vsl::{self, VplEval};
use rayon::prelude::*;

pub const EPSL: ParamDoc = ParamDoc { name: "epsl", ty: "float", default: "0.01", doc: "epsL: largest solid angle A(w)/d^2 of an accepted light cluster" };
pub const EPSLTILDE: ParamDoc = ParamDoc { name: "epsltilde", ty: "float", default: "0.1", doc: "epsL~: largest solid angle pi r^2/d^2 of its bounding sphere" };
pub const LEAFSIZE: ParamDoc = ParamDoc { name: "leafsize", ty: "integer", default: "8", doc: "most VPLs in a light-tree leaf" };
pub const SHORDER: ParamDoc = ParamDoc { name: "shorder", ty: "integer", default: "2", doc: "SH order of A(w) and I(w), 0..4 (2 = nine coefficients)" };
pub const SHWINDOW: ParamDoc = ParamDoc { name: "shwindow", ty: "string", default: "none", doc: "SH ringing reduction: none, hanning, lanczos" };
pub const LOBES: ParamDoc = ParamDoc { name: "lobes", ty: "string", default: "hybrid", doc: "cluster lobes: hybrid (exact where the normal cone is on one side of the horizon, SH elsewhere) or sh (SH everywhere, as the paper)" };
pub const VISIBILITY: ParamDoc = ParamDoc { name: "visibility", ty: "string", default: "stochastic", doc: "cluster visibility: stochastic (a VPL drawn by its contribution), centre (the centroid), none" };

pub const ERROR: ParamDoc = ParamDoc { name: "error", ty: "float", default: "none", doc: "the error-bounded cut (Lightcuts' criterion, beyond the paper): accept a cluster where an upper bound of its irradiance is below error x the receiver's running total, in place of epsl and epsltilde (bidir's epsetilde and alpha still apply); e.g. 0.02" };
pub const MAXCUT: ParamDoc = ParamDoc { name: "maxcut", ty: "integer", default: "0", doc: "under error: most clusters one point's cut adds, a cost cap as Lightcuts' 1000 (a point in shadow has a small total and may refine to every VPL; past the cap its error exceeds error); 0 for none, the default; not applied at error=0" };

/// The light cut's parameters (`bidir` lists them too).
pub static PARAMS: &[ParamDoc] = &[EPSL, EPSLTILDE, LEAFSIZE, SHORDER, SHWINDOW, LOBES, VISIBILITY, ERROR, MAXCUT];

pub static INFO: IntegratorInfo = IntegratorInfo {
    name: "pbgi",
    description: "light clustering per shading point (PBGI with SH clusters and stochastic visibility; the paper's baseline)",
    params: &[PARAMS, pipeline::PARAMS],
    create,
    vpl_gather: Some(|p, d| {
        let cut = cut_settings(&Params::new(p, "pbgi"), ShadingCriteria::POINTS_ONLY)?;
        Ok((VplSettings::from_params(p, "pbgi", d)?, Box::new(LightCuts(cut))))
    }),
};

crate::stat!(pub CUT_SIZE = "pbgi/cut size", Count, "clusters and leaf VPLs evaluated per shading point");
crate::stat!(pub CLUSTER_EVALS = "pbgi/cluster evaluations", Count, "accepted clusters, summed over shading points");
crate::stat!(pub LEAF_EVALS = "pbgi/leaf evaluations", Count, "VPLs evaluated exactly, summed over shading points");
crate::stat!(pub CULLED = "pbgi/culled nodes", Count, "nodes behind the tangent plane or facing away");

/// The light cut's settings from [`PARAMS`], with the shading clusters' criteria `shading`
/// (`bidir`'s; [`ShadingCriteria::POINTS_ONLY`] for a cut of points alone).
pub fn cut_settings(p: &Params, shading: ShadingCriteria) -> Result<CutSettings> {
    let epsl = p.float(&EPSL, 0.0, f32::MAX)?;
    let epsltilde = p.float(&EPSLTILDE, 0.0, f32::MAX)?;
    let leafsize = p.int(&LEAFSIZE, 1, 1 << 16)? as usize;
    let sh_order = p.int(&SHORDER, 0, crate::sh::MAX_ORDER as i64)? as usize;
    let window = match p.option(&SHWINDOW, &[("none", 0), ("hanning", 1), ("lanczos", 2)])? {
        1 => Window::hanning(sh_order),
        2 => Window::lanczos(sh_order),
        _ => Window::None,
    };
    let exact_lobes = p.option(&LOBES, &[("hybrid", true), ("sh", false)])?;
    let visibility = p.option(&VISIBILITY, &[("stochastic", Visibility::Stochastic), ("centre", Visibility::Centre), ("center", Visibility::Centre), ("none", Visibility::None)])?;
    let maxcut = p.int(&MAXCUT, 0, u32::MAX as i64)? as u32;
    let error = match p.loc(ERROR.name) {
        None => None,
        Some(_) => Some(ErrorBound { error: p.float_in(ERROR.name, 0.0, 0.0, f32::MAX)?, maxcut }),
    };
    Ok(CutSettings { epsl, epsltilde, tree: LightTreeParams { leafsize, sh_order, window, exact_lobes }, visibility, shading, error })
}

/// The `pbgi` integrator (public so tests and `compare` can build one directly).
#[derive(Clone, Debug)]
pub struct PbgiIntegrator {
    pub settings: VplSettings,
    pub cut: CutSettings,
}

fn create(params: &ParamSet, diags: &mut Diagnostics) -> Result<Box<dyn super::Integrator>> {
    let cut = cut_settings(&Params::new(params, "pbgi"), ShadingCriteria::POINTS_ONLY)?;
    Ok(Box::new(PbgiIntegrator { settings: VplSettings::from_params(params, "pbgi", diags)?, cut }))
}

impl super::Integrator for PbgiIntegrator {
    fn render(&self, ctx: &RenderContext, film: &mut Film, stats: &mut RenderStats) -> Result<()> {
        pipeline::render(ctx, &self.settings, &LightCuts(self.cut), film, stats)
    }
}

/// `pbgi`'s gather: one light cut per shading point.
pub struct LightCuts(pub CutSettings);

impl Gather for LightCuts {
    fn gather(&self, g: &GatherContext, stats: &mut RenderStats) -> Result<Vec<Rgb>> {
        let tree = g.tree();
        let res: Vec<(Rgb, CutCounts)> = (0..g.points.len())
            .into_par_iter()
            .with_min_len(64)
            .map_init(Vec::new, |stack, i| {
                let (e, c) = cut_at_point(tree, &self.0, g.eval, g.accel, g.points, i, g.seed, stack);
                (vsl::reflected(g.points.albedo[i], e), c)
            })
            .collect();
        record_cut_counts(res.iter().map(|r| r.1), stats);
        Ok(res.into_iter().map(|r| r.0).collect())
    }

    fn light_tree(&self) -> Option<LightTreeParams> {
        Some(self.0.tree)
    }
}

/// `pbgi` at shading point `i` of `pts`: the light cut over the whole tree, its irradiance
/// and what it cost.
pub fn cut_at_point(tree: &LightTree, cut: &CutSettings, eval: VplEval, accel: &dyn Accel, pts: &ShadingPoints, i: usize, seed: u64, stack: &mut Vec<u32>) -> (Rgb, CutCounts) {
    cut::cut_at(tree, cut, eval, accel, &pts.surface(i), cut::receiver_key(seed, pts.key[i], 0), stack)
}

/// The statistics of one cut per point.
fn record_cut_counts(counts: impl ExactSizeIterator<Item = CutCounts>, stats: &mut RenderStats) {
    let mut cut: Vec<u32> = Vec::with_capacity(counts.len());
    let (mut clusters, mut leaves, mut culled, mut rays) = (0u64, 0u64, 0u64, 0u64);
    for c in counts {
        cut.push(c.clusters + c.leaves);
        clusters += c.clusters as u64;
        leaves += c.leaves as u64;
        culled += c.culled as u64;
        rays += c.rays as u64;
    }
    stats.rays.shadow += rays;
    stats.counters.set_summary(&CUT_SIZE, Summary::of_counts(&mut cut));
    stats.counters.set(&CLUSTER_EVALS, clusters as f64);
    stats.counters.set(&LEAF_EVALS, leaves as f64);
    stats.counters.set(&CULLED, culled as f64);
}
