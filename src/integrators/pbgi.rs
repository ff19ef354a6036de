//! `pbgi`: point-based global illumination (Christensen 2008) with the visibility of the
//! paper's Section 4, the baseline of its Table 1. For every shading point x, an adaptive
//! cut through the light tree: from the root, a node is accepted as one cluster when
//!
//!   Ω = A(ω)/d² < εL  and  Ω̃ = π r²/d² < ε̃L  (and x lies outside its bounding sphere),
//!
//! otherwise its children are visited; a leaf that is not accepted is evaluated VPL by VPL,
//! exactly as `vpl` does. Nodes wholly behind x's tangent plane or whose VPLs all face away
//! from x are culled (conservatively: culling never drops light the exact sum would count).
//! An accepted cluster adds ρ/π · I(ω)/d² · ⟨n_x, −ω⟩⁺ · V, with ω and d from the cluster's
//! power-weighted centroid, and V one shadow ray (see [`Visibility`]). The comparisons are
//! strict, so ε = 0 evaluates every VPL exactly.
//!
//! Under `direct=vpl` point and spot lights are members of the light tree
//! ([`crate::vpl::delta`]): a point light is clustered like a VPL (its isotropic intensity is
//! exact in a cluster's I(ω)), a node holding a spot light is always refined, so a spot is
//! evaluated exactly at its leaf.
//!
//! | parameter | type | default | meaning |
//! |---|---|---|---|
//! | epsl | float | 0.01 | εL: largest solid angle A(ω)/d² of an accepted cluster |
//! | epsltilde | float | 0.1 | ε̃L: largest solid angle π r²/d² of its bounding sphere |
//! | leafsize | integer | 8 | most VPLs in a light-tree leaf |
//! | shorder | integer | 2 | SH order of A(ω) and I(ω) (0..4; 2 = nine coefficients) |
//! | shwindow | string | none | SH ringing reduction: none, hanning, lanczos |
//! | lobes | string | hybrid | cluster lobes: hybrid (the exact sum of cosine lobes where the normal cone lies within 90° of its axis, SH elsewhere) or sh (SH everywhere, as the paper) |
//! | visibility | string | stochastic | cluster visibility: stochastic, centre, none (see [`Visibility`]) |
//!
//! plus every parameter of the VPL pipeline ([`super::pipeline`]), `errorpoints` among them.

use super::pipeline::{self, Gather, GatherContext, VplSettings};
use super::{IntegratorInfo, ParamDoc, Params, RenderContext};
use crate::accel::Accel;
use crate::cluster::light_tree::{LightTree, LightTreeParams};
use crate::diag::{Diagnostics, Result};
use crate::film::Film;
use crate::geometry::{shadow_ray, Rgb, Vec3};
use crate::sampling::rng::hash_words;
use crate::scene::ParamSet;
use crate::shading_points::ShadingPoints;
use crate::sh::Window;
use crate::stats::{RenderStats, Summary};
use crate::vpl::rng::Rng;
use crate::vpl::vsl::{self, VplEval};
use rayon::prelude::*;
use std::f32::consts::PI;

pub static PARAMS: &[ParamDoc] = &[
    ParamDoc { name: "epsl", ty: "float", default: "0.01", doc: "epsL: largest solid angle A(w)/d^2 of an accepted light cluster" },
    ParamDoc { name: "epsltilde", ty: "float", default: "0.1", doc: "epsL~: largest solid angle pi r^2/d^2 of its bounding sphere" },
    ParamDoc { name: "leafsize", ty: "integer", default: "8", doc: "most VPLs in a light-tree leaf" },
    ParamDoc { name: "shorder", ty: "integer", default: "2", doc: "SH order of A(w) and I(w), 0..4 (2 = nine coefficients)" },
    ParamDoc { name: "shwindow", ty: "string", default: "none", doc: "SH ringing reduction: none, hanning, lanczos" },
    ParamDoc { name: "lobes", ty: "string", default: "hybrid", doc: "cluster lobes: hybrid (exact where the normal cone is on one side of the horizon, SH elsewhere) or sh (SH everywhere, as the paper)" },
    ParamDoc { name: "visibility", ty: "string", default: "stochastic", doc: "cluster visibility: stochastic (a VPL drawn by its contribution), centre (the centroid), none" },
];

pub static INFO: IntegratorInfo = IntegratorInfo {
    name: "pbgi",
    description: "light clustering per shading point (PBGI with SH clusters and stochastic visibility; the paper's baseline)",
    params: &[PARAMS, pipeline::PARAMS],
    create,
    vpl_gather: Some(|p, d| {
        let cut = CutSettings::from_params(&Params::new(p, "pbgi"))?;
        Ok((VplSettings::from_params(p, "pbgi", d)?, Box::new(LightCuts(cut))))
    }),
};

crate::stat!(pub CUT_SIZE = "pbgi/cut size", Count, "clusters and leaf VPLs evaluated per shading point");
crate::stat!(pub CLUSTER_EVALS = "pbgi/cluster evaluations", Count, "accepted clusters, summed over shading points");
crate::stat!(pub LEAF_EVALS = "pbgi/leaf evaluations", Count, "VPLs evaluated exactly, summed over shading points");
crate::stat!(pub CULLED = "pbgi/culled nodes", Count, "nodes behind the tangent plane or facing away");
crate::stat!(pub TREE_NODES = "light tree/nodes", Count, "light-tree nodes");
crate::stat!(pub TREE_DEPTH = "light tree/depth", Count, "light-tree depth");
crate::stat!(pub TREE_BYTES = "light tree/bytes", Bytes, "light tree (with its VPL copy if it keeps one, not if built in the VPL set)");
crate::stat!(pub TREE_SECONDS = "light tree/seconds", Seconds, "light-tree build (part of the shade stage)");

/// How an accepted cluster's visibility V is estimated.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Visibility {
    /// One shadow ray to a VPL of the cluster drawn in proportion to its estimated
    /// contribution at the receiver (`LightTree::sample_vpl_toward`), with random numbers
    /// keyed by (seed, shading point, node): the paper's stochastic visibility "along the
    /// projected solid angle" (no banding, Figure 5).
    Stochastic,
    /// One shadow ray to the cluster's centroid: deterministic, shows the paper's banding.
    Centre,
    /// No shadow rays at all, for clusters and leaf VPLs alike (the cost of visibility).
    None,
}

/// The light-cut settings `pbgi` and `bidir` share.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CutSettings {
    pub epsl: f32,
    pub epsltilde: f32,
    pub tree: LightTreeParams,
    pub visibility: Visibility,
}

impl CutSettings {
    pub fn from_params(p: &Params) -> Result<Self> {
        let epsl = p.float_in("epsl", 0.01, 0.0, f32::MAX)?;
        let epsltilde = p.float_in("epsltilde", 0.1, 0.0, f32::MAX)?;
        let leafsize = p.int_in("leafsize", 8, 1, 1 << 16)? as usize;
        let sh_order = p.int_in("shorder", 2, 0, crate::sh::MAX_ORDER as i64)? as usize;
        let window = match p.choice("shwindow", "none", &[("none", 0), ("hanning", 1), ("lanczos", 2)])? {
            1 => Window::hanning(sh_order),
            2 => Window::lanczos(sh_order),
            _ => Window::None,
        };
        let exact_lobes = p.choice("lobes", "hybrid", &[("hybrid", true), ("sh", false)])?;
        let visibility = p.choice("visibility", "stochastic", &[("stochastic", Visibility::Stochastic), ("centre", Visibility::Centre), ("center", Visibility::Centre), ("none", Visibility::None)])?;
        Ok(CutSettings { epsl, epsltilde, tree: LightTreeParams { leafsize, sh_order, window, exact_lobes }, visibility })
    }
}

/// The `pbgi` integrator (public so tests and `compare` can build one directly).
#[derive(Clone, Debug)]
pub struct PbgiIntegrator {
    pub settings: VplSettings,
    pub cut: CutSettings,
}

fn create(params: &ParamSet, diags: &mut Diagnostics) -> Result<Box<dyn super::Integrator>> {
    let cut = CutSettings::from_params(&Params::new(params, "pbgi"))?;
    Ok(Box::new(PbgiIntegrator { settings: VplSettings::from_params(params, "pbgi", diags)?, cut }))
}

impl super::Integrator for PbgiIntegrator {
    fn render(&self, ctx: &RenderContext, film: &mut Film, stats: &mut RenderStats) -> Result<()> {
        pipeline::render(ctx, &self.settings, &LightCuts(self.cut), film, stats)
    }
}

/// The light-tree build (a tree-order copy of `vpls`, with the point and spot lights
/// `deltas`) with its statistics, shared by `pbgi` and `bidir`.
pub fn build_light_tree(vpls: &crate::vpl::VplSet, deltas: &[crate::vpl::delta::DeltaLight], p: LightTreeParams, stats: &mut RenderStats) -> LightTree<'static> {
    let t = std::time::Instant::now();
    let tree = LightTree::build_with_deltas(vpls, deltas, p);
    tree_stats(&tree, t, stats);
    tree
}

/// [`build_light_tree`] in the set's own memory ([`LightTree::build_in_place`]; no point
/// or spot lights).
pub fn build_light_tree_in_place<'v>(vpls: &'v mut crate::vpl::VplSet, p: LightTreeParams, stats: &mut RenderStats) -> LightTree<'v> {
    let t = std::time::Instant::now();
    let tree = LightTree::build_in_place(vpls, p);
    tree_stats(&tree, t, stats);
    tree
}

/// The tree a gather clusters with: the pipeline's ([`pipeline::gather_in_place`]) or, if
/// it built none, one built here into `slot`.
pub fn light_tree_for<'g>(g: &'g GatherContext, p: LightTreeParams, stats: &mut RenderStats, slot: &'g mut Option<LightTree<'static>>) -> &'g LightTree<'g> {
    match g.light_tree {
        Some(t) => {
            assert_eq!(t.params, p, "the pipeline's light tree was built with this gather's parameters");
            t
        }
        None => slot.insert(build_light_tree(g.vpls, g.deltas, p, stats)),
    }
}

fn tree_stats(tree: &LightTree, t: std::time::Instant, stats: &mut RenderStats) {
    let s = tree.octree.stats();
    stats.counters.set(&TREE_SECONDS, t.elapsed().as_secs_f64());
    stats.counters.set(&TREE_NODES, s.nodes as f64);
    stats.counters.set(&TREE_DEPTH, s.depth as f64);
    stats.counters.set(&TREE_BYTES, tree.bytes() as f64);
    stats.memory.push(("light tree".into(), tree.bytes()));
}

/// `pbgi`'s gather: one light cut per shading point.
pub struct LightCuts(pub CutSettings);

/// What one shading point's cut cost.
#[derive(Clone, Copy, Debug, Default)]
pub struct CutCounts {
    pub clusters: u32,
    pub leaves: u32,
    pub culled: u32,
    pub rays: u32,
}

impl Gather for LightCuts {
    fn gather(&self, g: &GatherContext, stats: &mut RenderStats) -> Result<Vec<Rgb>> {
        let mut slot = None;
        let tree = light_tree_for(g, self.0.tree, stats, &mut slot);
        let n = g.points.len();
        let res: Vec<(Rgb, CutCounts)> = (0..n)
            .into_par_iter()
            .with_min_len(64)
            .map_init(Vec::new, |stack, i| {
                let (sum, c) = cut_at_point(tree, &self.0, g.eval, g.accel, g.points, i, g.seed, stack);
                (vsl::radiance(g.points.albedo[i], sum, 1.0), c)
            })
            .collect();
        let mut cut: Vec<u32> = Vec::with_capacity(n);
        let mut rays = 0u64;
        let (mut clusters, mut leaves, mut culled) = (0u64, 0u64, 0u64);
        for (_, c) in &res {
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
        Ok(res.into_iter().map(|r| r.0).collect())
    }

    fn light_tree(&self) -> Option<LightTreeParams> {
        Some(self.0.tree)
    }
}

/// True if every VPL of node `n` (with its VSL sphere) lies behind the tangent plane of a
/// receiver at x with normal `nx`, or faces away from x, or sees x at a grazing angle
/// ([`LightTree::grazes`]: x on the VPLs' own plane): the node adds nothing. (A point or
/// spot light faces every way the cone knows of: only the plane test applies to it.)
#[inline]
pub fn culled(tree: &LightTree, n: u32, x: Vec3, nx: Vec3) -> bool {
    let s = tree.sphere(n);
    let dc = s.center - x;
    if nx.dot(dc) < -(s.radius + tree.vsl_radius(n)) {
        return true;
    }
    let d2 = dc.length_squared();
    if d2 <= s.radius * s.radius {
        return false;
    }
    let d = d2.sqrt();
    // The directions from the node's VPLs to x lie within asin(r/d) of the centre's.
    !tree.has_delta(n) && (tree.cone(n).all_face_away(-dc / d, s.radius / d) || tree.grazes(n, x, Vec3::ZERO))
}

/// A cluster's contribution at x in the exact sum's units (Σ Φ·G, before ρ/π²), if node `n`
/// passes the light criteria seen from x; `None` if it must be refined. Visibility is not
/// included.
#[inline]
pub fn cluster_term(tree: &LightTree, cut: &CutSettings, n: u32, x: Vec3, nx: Vec3) -> Option<Rgb> {
    if tree.has_spot(n) {
        return None;
    }
    let s = tree.sphere(n);
    let d2 = (s.center - x).length_squared();
    // Inside the bounding sphere no approximation holds; π r²/d² < ε̃L is the cheap test.
    if !(d2 > s.radius * s.radius) || !(PI * s.radius * s.radius < cut.epsltilde * d2) {
        return None;
    }

    let to_x = x - tree.centroid(n);
    let dc2 = to_x.length_squared();
    if !(dc2 > 0.0) {
        return None;
    }
    let w = to_x / dc2.sqrt();
    // A(ω) first: I(ω) only for an accepted cluster.
    if !(tree.area(n, w) < cut.epsl * dc2) {
        return None;
    }
    let intensity = tree.intensity(n, w);
    let cos_x = (-nx.dot(w)).max(0.0);
    // I(ω)/d² · cos_x is irradiance; × π gives the Φ·G units of the exact sum.
    Some(intensity * (PI * cos_x / dc2))
}

/// The cluster's visibility seen from x (shading point `i`): one shadow ray, or 1.
#[inline]
pub fn cluster_visibility(tree: &LightTree, vis: Visibility, accel: &dyn Accel, n: u32, x: Vec3, nx: Vec3, ngx: Vec3, key: u64, rays: &mut u32) -> bool {
    match vis {
        Visibility::None => true,
        Visibility::Centre => {
            *rays += 1;
            !accel.occluded(&shadow_ray(x, ngx, tree.centroid(n), Vec3::ZERO))
        }
        Visibility::Stochastic => {
            let s = tree.sample_vpl_toward(n, x, nx, &mut Rng::new(key, n as u64));
            *rays += 1;
            !accel.occluded(&shadow_ray(x, ngx, tree.vpls.position[s], tree.vpls.normal[s]))
        }
    }
}

/// The VPLs (and point and spot lights) of leaf node `n`, each evaluated as the exact sum
/// does (Σ Φ·G·V).
#[inline]
pub fn leaf_exact(tree: &LightTree, vis: Visibility, eval: VplEval, accel: &dyn Accel, n: u32, x: Vec3, nx: Vec3, ngx: Vec3, c: &mut CutCounts) -> Rgb {
    let v = &tree.vpls;
    let mut sum = Rgb::ZERO;
    let range = tree.octree.node(n).range();
    c.leaves += range.len() as u32;
    let deltas = tree.has_delta(n);
    for s in range {
        if let Some(d) = if deltas { tree.delta_at(s) } else { None } {
            let Some(t) = d.term(x, nx, ngx) else { continue };
            if vis != Visibility::None {
                c.rays += 1;
                if accel.occluded(&d.shadow_ray(x, ngx)) {
                    continue;
                }
            }
            sum += t;
            continue;
        }
        let g = vsl::geometry(eval, x, nx, v.position[s], v.normal[s], v.radius[s]);
        if !(g > 0.0) {
            continue;
        }
        if vis != Visibility::None {
            c.rays += 1;
            if accel.occluded(&shadow_ray(x, ngx, v.position[s], v.normal[s])) {
                continue;
            }
        }
        sum += v.power[s] * g;
    }
    sum
}

/// The random-stream key of shading point `i` (from its camera sample's
/// [`crate::shading_points::sample_key`], so the same in a tile as in the whole frame),
/// shared by every integrator that cuts the light tree at single points, so `pbgi` and
/// `bidir` draw the same visibility samples for the same (point, node).
#[inline]
pub fn point_key(seed: u64, pts: &ShadingPoints, i: usize) -> u64 {
    hash_words(&[seed, pts.key[i]])
}

/// The light cut at shading point `i`: Σ Φ·G·V over its clusters and leaf VPLs.
#[allow(clippy::too_many_arguments)]
pub fn cut_at_point(
    tree: &LightTree,
    cut: &CutSettings,
    eval: VplEval,
    accel: &dyn Accel,
    pts: &ShadingPoints,
    i: usize,
    seed: u64,
    stack: &mut Vec<u32>,
) -> (Rgb, CutCounts) {
    let Some(root) = tree.root() else { return (Rgb::ZERO, CutCounts::default()) };
    let p = Receiver { x: pts.position[i], nx: pts.normal[i], ngx: pts.ng[i], key: point_key(seed, pts, i) };
    cut_from(tree, cut, eval, accel, &p, &[root], stack)
}

/// A single receiving point of a light cut.
#[derive(Clone, Copy, Debug)]
pub struct Receiver {
    pub x: Vec3,
    /// Shading normal.
    pub nx: Vec3,
    /// Geometric normal (shadow-ray offsets).
    pub ngx: Vec3,
    /// [`point_key`] of the point.
    pub key: u64,
}

/// The light cut below the nodes `starts` at receiver `p`: Σ Φ·G·V over its clusters and
/// leaf VPLs, and what it cost.
pub fn cut_from(tree: &LightTree, cut: &CutSettings, eval: VplEval, accel: &dyn Accel, p: &Receiver, starts: &[u32], stack: &mut Vec<u32>) -> (Rgb, CutCounts) {
    let mut c = CutCounts::default();
    let mut sum = Rgb::ZERO;
    let (x, nx, ngx) = (p.x, p.nx, p.ngx);
    stack.clear();
    stack.extend(starts.iter().rev());
    while let Some(n) = stack.pop() {
        if culled(tree, n, x, nx) {
            c.culled += 1;
            continue;
        }
        if !tree.is_single(n) {
            if let Some(l) = cluster_term(tree, cut, n, x, nx) {
                c.clusters += 1;
                if l.max_element() > 0.0 && cluster_visibility(tree, cut.visibility, accel, n, x, nx, ngx, p.key, &mut c.rays) {
                    sum += l;
                }
                continue;
            }
        }
        let children = tree.children(n);
        if children.is_empty() {
            sum += leaf_exact(tree, cut.visibility, eval, accel, n, x, nx, ngx, &mut c);
        } else {
            stack.extend(children);
        }
    }
    (sum, c)
}
