//! `bidir`: bidirectional clustering (the paper's Section 4). Both the VPLs (light tree T_L)
//! and the camera's shading points (shading tree T_E) are clustered, and one adaptive cut
//! runs through their combined hierarchy of pairs (c_L, c_E), starting at the two roots.
//!
//! A pair terminates when, with d between the nodes' centres,
//!
//!   Ω = A(ω)/d² < εL,  Ω̃_L = π r_L²/d² < ε̃L,  Ω̃_E = π r_E²/d² < ε̃E  and  θ(c_E) ≤ α
//!
//! (θ ≤ α rather than <, so that α = 0 still clusters coplanar points). Otherwise one side is
//! refined by Eq. 7–8: h_L = max(Ω/εL, Ω̃_L/ε̃L), h_E = ∞ if θ(c_E) > α else Ω̃_E/ε̃E; the
//! light node if h_L > h_E, the shading node otherwise (a threshold of 0 makes its ratio ∞).
//! Where the two spheres overlap, Ω has no meaning and Ω̃_L stands in for it in h_L. A light
//! leaf is never refined: the shading side is. Refining a shading leaf hands the
//! light node to each of its points, where the cut continues exactly as `pbgi`'s (exact
//! cosine, same criteria, same visibility keys), so with ε̃E = 0 and a shading leaf size of 1
//! `bidir` is `pbgi`, and with every ε = 0 it is the exact sum.
//!
//! A terminated pair adds the cluster's incoming radiance (Eq. 9) to c_E: irradiance
//! I(ω)/d² · V arriving from the light cluster's direction, stored per colour as SH of the
//! incoming direction; V is one shadow ray from a random point of c_E to a VPL of c_L drawn
//! by its contribution there. Every point then sums what its ancestors received, convolves it
//! with the cosine about its own normal, and adds its own per-point cut. That is `shading=sh`,
//! the paper's. With `shading=hybrid` (the default) a pair terminates only if its direction
//! lies above the horizon of every normal of c_E's cone, and the delta is kept as a vector
//! (its cosine-weighted sum is then exact: E = n·Σ w s); below every horizon it is dropped (it
//! adds exactly 0); across some horizon the shading side is refined. The order-2 SH of a delta
//! is 17/16 of the cosine head-on and 3/32 of the weight at the horizon, where the cosine is 0:
//! on the Cornell box (512² crop, 100 k VPLs, no visibility) that biased bidir by +1.2%.
//!
//! Parallel and deterministic: a pair writes only into c_E's subtree, so the shading subtrees
//! are independent tasks; the output is written in tree order (a subtree is one contiguous
//! range) and random numbers are keyed by the pair, never by the thread. The accumulated SH
//! travels down the recursion by value (no per-node storage).
//!
//! | parameter | type | default | meaning |
//! |---|---|---|---|
//! | epsetilde | float | 0.0001 | ε̃E: largest solid angle π r_E²/d² of a shading cluster seen from the light cluster |
//! | alpha | float | 0.1 | α: largest normal-cone half-angle (radians) of a shading cluster |
//! | shadingleafsize | integer | leafsize | most points in a shading-tree leaf |
//! | shading | string | hybrid | shading clusters' incoming light: hybrid or sh (see above) |
//!
//! Point and spot lights (`direct=vpl`) are light-tree members as in `pbgi`: point lights
//! cluster, a node holding a spot light is never a terminated pair's light side.
//!
//! plus `pbgi`'s light-cut parameters (epsl, epsltilde, leafsize, shorder, shwindow, lobes,
//! visibility) and the VPL pipeline's.

use super::pbgi::{self, cut_from, point_key, CutSettings, Receiver, Visibility};
use super::pipeline::{self, Gather, GatherContext, VplSettings};
use super::{IntegratorInfo, ParamDoc, Params, RenderContext};
use crate::cluster::cone::Cone;
use crate::cluster::light_tree::LightTree;
use crate::cluster::shading_tree::ShadingTree;
use crate::diag::{Diagnostics, Result};
use crate::film::Film;
use crate::geometry::{shadow_ray, Rgb, Vec3};
use crate::sampling::rng::hash_words;
use crate::scene::ParamSet;
use crate::sh;
use crate::stats::{RenderStats, Summary};
use crate::vpl::rng::Rng;
use crate::vpl::vsl::{self, VplEval};
use std::f32::consts::PI;

pub static PARAMS: &[ParamDoc] = &[
    ParamDoc { name: "epsetilde", ty: "float", default: "0.0001", doc: "epsE~: largest solid angle pi r_E^2/d^2 of a shading cluster" },
    ParamDoc { name: "alpha", ty: "float", default: "0.1", doc: "largest normal-cone half-angle (radians) of a shading cluster" },
    ParamDoc { name: "shadingleafsize", ty: "integer", default: "leafsize", doc: "most points in a shading-tree leaf" },
    ParamDoc { name: "shading", ty: "string", default: "hybrid", doc: "shading clusters' incoming light: hybrid (exact vector above every horizon, SH near it) or sh (SH only, as the paper)" },
];

pub static INFO: IntegratorInfo = IntegratorInfo {
    name: "bidir",
    description: "bidirectional clustering of VPLs and shading points (the paper's method)",
    params: &[PARAMS, pbgi::PARAMS, pipeline::PARAMS],
    create,
    vpl_gather: Some(|p, d| {
        let b = BidirSettings::from_params(&Params::new(p, "bidir"))?;
        Ok((VplSettings::from_params(p, "bidir", d)?, Box::new(Bidirectional(b))))
    }),
};

crate::stat!(pub CUT_SIZE = "bidir/equivalent cut size", Count, "terminated pairs over a point's shading clusters plus its own cut, per shading point");
crate::stat!(pub PAIRS = "bidir/terminated pairs", Count, "pairs (c_L, c_E) terminated at a shading cluster");
crate::stat!(pub POINT_CUT_CLUSTERS = "bidir/point clusters", Count, "light clusters evaluated at single points");
crate::stat!(pub POINT_CUT_LEAVES = "bidir/leaf-leaf pairs", Count, "VPLs evaluated exactly at single points");
crate::stat!(pub CULLED = "bidir/culled pairs", Count, "pairs culled (behind every normal of c_E, or facing away)");
crate::stat!(pub PAIRS_BY_LIGHT_LEVEL = "bidir/terminated pairs by light level", Count, "terminated pairs per light-tree depth (array)");
crate::stat!(pub PAIRS_BY_SHADING_LEVEL = "bidir/terminated pairs by shading level", Count, "terminated pairs per shading-tree depth (array)");
crate::stat!(pub SHADING_NODES = "shading tree/nodes", Count, "shading-tree nodes");
crate::stat!(pub SHADING_DEPTH = "shading tree/depth", Count, "shading-tree depth");
crate::stat!(pub SHADING_BYTES = "shading tree/bytes", Bytes, "shading tree with its tree-order copies of the points");
crate::stat!(pub SHADING_SECONDS = "shading tree/seconds", Seconds, "shading-tree build (part of the shade stage)");

#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BidirSettings {
    pub cut: CutSettings,
    pub epsetilde: f32,
    pub alpha: f32,
    pub shading_leafsize: usize,
    pub hybrid: bool,
}

impl BidirSettings {
    pub fn from_params(p: &Params) -> Result<Self> {
        let cut = CutSettings::from_params(p)?;
        let epsetilde = p.float_in("epsetilde", 1e-4, 0.0, f32::MAX)?;
        let alpha = p.float_in("alpha", 0.1, 0.0, PI)?;
        let shading_leafsize = p.int_in("shadingleafsize", cut.tree.leafsize as i64, 1, 1 << 16)? as usize;
        let hybrid = p.choice("shading", "hybrid", &[("hybrid", true), ("sh", false)])?;
        Ok(BidirSettings { cut, epsetilde, alpha, shading_leafsize, hybrid })
    }
}

/// The `bidir` integrator (public so tests and `compare` can build one directly).
#[derive(Clone, Debug)]
pub struct BidirIntegrator {
    pub settings: VplSettings,
    pub bidir: BidirSettings,
}

fn create(params: &ParamSet, diags: &mut Diagnostics) -> Result<Box<dyn super::Integrator>> {
    let bidir = BidirSettings::from_params(&Params::new(params, "bidir"))?;
    Ok(Box::new(BidirIntegrator { settings: VplSettings::from_params(params, "bidir", diags)?, bidir }))
}

impl super::Integrator for BidirIntegrator {
    fn render(&self, ctx: &RenderContext, film: &mut Film, stats: &mut RenderStats) -> Result<()> {
        pipeline::render(ctx, &self.settings, &Bidirectional(self.bidir), film, stats)
    }
}

/// `bidir`'s gather.
pub struct Bidirectional(pub BidirSettings);

/// Per shading point: the result in camera order and the output in tree order (12 + 12)
/// and the cut size (4).
const ACCUMULATOR_BYTES_PER_POINT: u64 = 28;

/// Most levels counted per tree in the statistics.
const LEVELS: usize = 32;

/// What a subtree's traversal cost.
#[derive(Clone, Debug, Default)]
struct Counts {
    pairs: u64,
    culled: u64,
    point_clusters: u64,
    point_leaves: u64,
    rays: u64,
    by_light_level: [u64; LEVELS],
    by_shading_level: [u64; LEVELS],
}

impl Counts {
    fn merge(&mut self, o: &Counts) {
        self.pairs += o.pairs;
        self.culled += o.culled;
        self.point_clusters += o.point_clusters;
        self.point_leaves += o.point_leaves;
        self.rays += o.rays;
        for (a, b) in self.by_light_level.iter_mut().zip(&o.by_light_level) {
            *a += b;
        }
        for (a, b) in self.by_shading_level.iter_mut().zip(&o.by_shading_level) {
            *a += b;
        }
    }
}

/// Incoming light of a shading cluster and its ancestors, per colour: a vector part (deltas
/// above every normal's horizon) and an SH part.
#[derive(Clone, Copy)]
struct Incoming {
    vector: [Vec3; 3],
    sh: [[f32; sh::MAX_COEFFS]; 3],
    /// Terminated pairs over the path from the root (for the equivalent cut size).
    pairs: u32,
}

impl Incoming {
    const ZERO: Incoming = Incoming { vector: [Vec3::ZERO; 3], sh: [[0.0; sh::MAX_COEFFS]; 3], pairs: 0 };

    /// Adds irradiance `w` (per colour) arriving from direction `s` (unit, toward the source)
    /// at a cluster whose normals lie in `cone`.
    #[inline]
    fn add(&mut self, s: Vec3, w: Rgb, cone: Cone, order: usize, hybrid: bool) {
        if hybrid {
            // `pair` terminates only deltas above every horizon of the cone in this mode.
            debug_assert!(cone.all_above(s));
            for c in 0..3 {
                self.vector[c] += s * w[c];
            }
            return;
        }
        for c in 0..3 {
            sh::add_radiance_delta(order, s, w[c], &mut self.sh[c]);
        }
    }

    /// The irradiance about normal `n` (clamped at 0: SH ringing can dip below).
    #[inline]
    fn irradiance(&self, n: Vec3, order: usize) -> Rgb {
        let e = |c: usize| self.vector[c].dot(n) + sh::irradiance(order, &self.sh[c], n);
        Rgb::new(e(0), e(1), e(2)).max(Rgb::ZERO)
    }
}

/// How a pair (c_L, c_E) ends.
enum Pair {
    /// Irradiance `w` from direction `s` (toward the light cluster) at c_E, before visibility.
    Terminate { s: Vec3, w: Rgb },
    /// Adds nothing to any point of c_E.
    Culled,
    RefineLight,
    RefineShading,
}

/// x / ε, ∞ for ε = 0 (a zero threshold can never be met).
#[inline]
fn ratio(x: f32, eps: f32) -> f32 {
    if eps > 0.0 { x / eps } else { f32::INFINITY }
}

struct Traversal<'a> {
    lt: &'a LightTree<'a>,
    st: &'a ShadingTree,
    s: BidirSettings,
    g: &'a GatherContext<'a>,
    eval: VplEval,
    order: usize,
}

impl Traversal<'_> {
    /// True if light node `l` adds nothing to any point of shading node `e`: behind every
    /// tangent plane of e's cone of normals, or all its VPLs face away from e, or see e's
    /// box at a grazing angle (a shading cluster on the VPLs' own wall).
    #[inline]
    fn culled(&self, l: u32, e: u32) -> bool {
        let (sl, se) = (self.lt.sphere(l), self.st.sphere(e));
        let u = sl.center - se.center;
        let d = u.length();
        let reach = sl.radius + self.lt.vsl_radius(l) + se.radius;
        if !(d > reach) {
            return false;
        }
        let u = u / d;
        if self.st.cone[e as usize].all_face_away(u, reach / d) {
            return true;
        }
        // Point and spot lights face every way the cone knows of.
        if self.lt.has_delta(l) {
            return false;
        }
        if self.lt.cone(l).all_face_away(-u, (sl.radius + se.radius) / d) {
            return true;
        }
        let b = self.st.octree.aabbs()[e as usize];
        self.lt.grazes(l, b.center(), 0.5 * (b.max - b.min))
    }

    fn pair(&self, l: u32, e: u32) -> Pair {
        let c = &self.s.cut;
        let (sl, se) = (self.lt.sphere(l), self.st.sphere(e));
        let d2 = (se.center - sl.center).length_squared();
        let (rl2, re2) = (sl.radius * sl.radius, se.radius * se.radius);
        let overlap = !(d2 > (sl.radius + se.radius) * (sl.radius + se.radius));
        let to = se.center - self.lt.centroid(l);
        let dc2 = to.length_squared();
        let theta_ok = self.st.cone[e as usize].theta <= self.s.alpha;
        let (omega_tl, omega_te) = (PI * rl2 / d2, PI * re2 / d2);
        let (mut omega_l, mut term) = (f32::INFINITY, None);
        // A node holding a spot light is never a cluster (Ω stays ∞: refine it, or at a
        // leaf the shading side, down to the points' exact evaluation).
        if !overlap && dc2 > 0.0 && !self.lt.has_spot(l) {
            let w = to / dc2.sqrt();
            omega_l = self.lt.area(l, w) / dc2;
            if omega_l < c.epsl && omega_tl < c.epsltilde && omega_te < self.s.epsetilde && theta_ok {
                let intensity = self.lt.intensity(l, w);
                let cone = self.st.cone[e as usize];
                term = Some(if !self.s.hybrid || cone.all_above(-w) {
                    Pair::Terminate { s: -w, w: intensity / dc2 }
                } else if cone.all_below(-w) {
                    // Below the horizon of every normal of c_E: it adds exactly nothing.
                    Pair::Culled
                } else {
                    // Across some normals' horizons: only the points can tell (the order-2 SH of
                    // a delta there is 3/32 of its weight where the cosine is 0, a bias).
                    Pair::RefineShading
                });
            }
        }
        if let Some(t) = term {
            return t;
        }
        // Overlapping spheres leave Ω undefined; to choose the side to refine, the bound
        // π r_L²/d² stands in for it (a spot light's node keeps ∞: it is always refined). An
        // infinite Ω here refined the light node down to its leaves against a shading cluster
        // much larger than it, and every point below was handed those leaves.
        let omega_l = if omega_l.is_finite() || self.lt.has_spot(l) || omega_tl.is_nan() { omega_l } else { omega_tl };
        let h_l = ratio(omega_l, c.epsl).max(ratio(omega_tl, c.epsltilde));
        let h_e = if theta_ok { ratio(omega_te, self.s.epsetilde) } else { f32::INFINITY };
        if h_l > h_e && !self.lt.children(l).is_empty() { Pair::RefineLight } else { Pair::RefineShading }
    }

    /// The visibility of a terminated pair: one shadow ray from a point of `e` drawn at
    /// random to a VPL of `l` drawn by its contribution there (keyed by the pair).
    fn visible(&self, l: u32, e: u32, rays: &mut u64) -> bool {
        let vis = self.s.cut.visibility;
        if vis == Visibility::None {
            return true;
        }
        let range = self.st.octree.node(e).range();
        let mut r = Rng::new(hash_words(&[self.g.seed, 0xb1d1_2ec7, e as u64]), l as u64);
        let k = if vis == Visibility::Centre { range.start } else { (range.start + (r.f32() * range.len() as f32) as usize).min(range.end - 1) };
        let (x, nx, ng) = (self.st.position[k], self.st.normal[k], self.st.ng[k]);
        *rays += 1;
        let ray = if vis == Visibility::Centre {
            shadow_ray(x, ng, self.lt.centroid(l), Vec3::ZERO)
        } else {
            let v = self.lt.sample_vpl_toward(l, x, nx, &mut r);
            shadow_ray(x, ng, self.lt.vpls.position[v], self.lt.vpls.normal[v])
        };
        !self.g.accel.occluded(&ray)
    }

    /// Processes shading node `e` with the light nodes `work` paired with it, then its
    /// subtree; writes the reflected radiance of its points (tree order) into `out`.
    fn node(&self, e: u32, work: Vec<u32>, mut inc: Incoming, out: &mut [Rgb], cut_sizes: &mut [u32]) -> Counts {
        let mut counts = Counts::default();
        let node = *self.st.octree.node(e);
        let mut down = Vec::new();
        if node.len() > 1 {
            let cone = self.st.cone[e as usize];
            let mut stack = work;
            stack.reverse();
            while let Some(l) = stack.pop() {
                if self.culled(l, e) {
                    counts.culled += 1;
                    continue;
                }
                match self.pair(l, e) {
                    Pair::Terminate { s, w } => {
                        counts.pairs += 1;
                        inc.pairs += 1;
                        let depth = (self.lt.octree.node(l).depth as usize).min(LEVELS - 1);
                        counts.by_light_level[depth] += 1;
                        counts.by_shading_level[(node.depth as usize).min(LEVELS - 1)] += 1;
                        if w.max_element() > 0.0 && self.visible(l, e, &mut counts.rays) {
                            inc.add(s, w, cone, self.order, self.s.hybrid);
                        }
                    }
                    Pair::RefineLight => {
                        let ch = self.lt.children(l);
                        stack.extend(ch.rev());
                    }
                    Pair::RefineShading => down.push(l),
                    Pair::Culled => counts.culled += 1,
                }
            }
        } else {
            down = work;
        }
        if down.is_empty() && inc.pairs == 0 && node.len() > 1 && !node.is_leaf() {
            // Nothing reaches this subtree: its points reflect no VPL light.
            out.fill(Rgb::ZERO);
            cut_sizes.fill(0);
            return counts;
        }
        if node.is_leaf() || node.len() == 1 {
            let mut stack = Vec::new();
            for (j, k) in node.range().enumerate() {
                let i = self.st.order[k] as usize;
                let p = Receiver { x: self.st.position[k], nx: self.st.normal[k], ngx: self.st.ng[k], key: point_key(self.g.seed, self.g.points, i) };
                let (sum, c) = cut_from(self.lt, &self.s.cut, self.eval, self.g.accel, &p, &down, &mut stack);
                counts.point_clusters += c.clusters as u64;
                counts.point_leaves += c.leaves as u64;
                counts.rays += c.rays as u64;
                let e_in = if inc.pairs > 0 { inc.irradiance(p.nx, self.order) * PI } else { Rgb::ZERO };
                out[j] = vsl::radiance(self.g.points.albedo[i], sum + e_in, 1.0);
                cut_sizes[j] = inc.pairs + c.clusters + c.leaves;
            }
            return counts;
        }
        // Children: their ranges partition this node's, in order.
        let children = node.children();
        let mut parts = Vec::with_capacity(children.len());
        let (mut rest, mut rest_c) = (out, cut_sizes);
        for c in children.clone() {
            let len = self.st.octree.node(c).len();
            let (a, b) = std::mem::take(&mut rest).split_at_mut(len);
            let (ac, bc) = std::mem::take(&mut rest_c).split_at_mut(len);
            parts.push((c, a, ac));
            rest = b;
            rest_c = bc;
        }
        // Large subtrees in parallel, small ones in this task (rayon's overhead).
        let run = |(c, o, cs): (u32, &mut [Rgb], &mut [u32])| self.node(c, down.clone(), inc, o, cs);
        let sub: Vec<Counts> = if node.len() > 2048 {
            use rayon::prelude::*;
            parts.into_par_iter().map(run).collect()
        } else {
            parts.into_iter().map(run).collect()
        };
        for s in &sub {
            counts.merge(s);
        }
        counts
    }
}

impl Gather for Bidirectional {
    fn gather(&self, g: &GatherContext, stats: &mut RenderStats) -> Result<Vec<Rgb>> {
        let mut slot = None;
        let lt = pbgi::light_tree_for(g, self.0.cut.tree, stats, &mut slot);
        let n = g.points.len();
        let tree_bytes = crate::cluster::shading_tree::estimate_bytes(n, self.0.shading_leafsize);
        // The tree, then the per-point results, cut sizes and the tree-order output.
        let acc_bytes = n as u64 * ACCUMULATOR_BYTES_PER_POINT;
        let knobs = format!("{} or a larger shadingleafsize", pipeline::POINT_KNOBS);
        g.budget.check(&format!("bidir's shading tree and accumulators over {} shading points", n), tree_bytes + acc_bytes, &knobs)?;
        let t = std::time::Instant::now();
        let st = ShadingTree::build(g.points, self.0.shading_leafsize);
        let s = st.octree.stats();
        stats.counters.set(&SHADING_SECONDS, t.elapsed().as_secs_f64());
        stats.counters.set(&SHADING_NODES, s.nodes as f64);
        stats.counters.set(&SHADING_DEPTH, s.depth as f64);
        stats.counters.set(&SHADING_BYTES, st.bytes() as f64);
        stats.memory.bytes_per_shading_node = crate::cluster::shading_tree::BYTES_PER_NODE;
        stats.memory.bytes_per_shading_tree_point = crate::cluster::shading_tree::BYTES_PER_TREE_POINT;
        stats.memory.push(("shading tree (estimate)".into(), tree_bytes));
        stats.memory.push(("shading tree".into(), st.bytes()));
        stats.memory.push(("bidir accumulators".into(), acc_bytes));
        let mut result = vec![Rgb::ZERO; n];
        let (Some(re), Some(rl)) = (st.root(), lt.root()) else { return Ok(result) };
        let tr = Traversal { lt, st: &st, s: self.0, g, eval: g.eval, order: self.0.cut.tree.sh_order };
        let mut out = vec![Rgb::ZERO; n];
        let mut cut = vec![0u32; n];
        let counts = tr.node(re, vec![rl], Incoming::ZERO, &mut out, &mut cut);
        for (k, &i) in st.order.iter().enumerate() {
            result[i as usize] = out[k];
        }
        stats.rays.shadow += counts.rays;
        stats.counters.set_summary(&CUT_SIZE, Summary::of_counts(&mut cut));
        stats.counters.set(&PAIRS, counts.pairs as f64);
        stats.counters.set(&POINT_CUT_CLUSTERS, counts.point_clusters as f64);
        stats.counters.set(&POINT_CUT_LEAVES, counts.point_leaves as f64);
        stats.counters.set(&CULLED, counts.culled as f64);
        let list = |a: &[u64; LEVELS]| {
            let last = a.iter().rposition(|&x| x > 0).map_or(0, |i| i + 1);
            a[..last].iter().map(|&x| x as f64).collect()
        };
        stats.counters.set_list(&PAIRS_BY_LIGHT_LEVEL, list(&counts.by_light_level));
        stats.counters.set_list(&PAIRS_BY_SHADING_LEVEL, list(&counts.by_shading_level));
        Ok(result)
    }

    fn light_tree(&self) -> Option<crate::cluster::light_tree::LightTreeParams> {
        Some(self.0.cut.tree)
    }
}
