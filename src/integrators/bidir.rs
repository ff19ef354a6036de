//! `bidir`: bidirectional clustering (the paper's Section 4). Both the VPLs (light tree T_L)
//! and the camera's shading points (shading tree T_E) are clustered, and one adaptive cut
//! runs through their combined hierarchy of pairs (c_L, c_E), starting at the two roots.
//! Each pair's fate (terminate, cull, refine the light or the shading side by Eq. 7–8) is
//! [`crate::cluster::cut::classify`]'s, the same function `pbgi` cuts with; this file holds
//! the pair recursion over the shading tree and the incoming light it accumulates. Refining
//! a shading leaf hands the light nodes to each of its points, where the cut continues as
//! `pbgi`'s ([`crate::cluster::cut::cut_from`]), so with ε̃E = 0 and a shading leaf size of
//! 1 `bidir` is `pbgi`, and with every ε = 0 it is the exact sum.
//!
//! A terminated pair adds the cluster's incoming irradiance (Eq. 9) to c_E: I(ω)/d² · V
//! arriving from the light cluster's direction; V is one shadow ray from a random point of
//! c_E to a VPL of c_L drawn by its contribution there. Every point then sums what its
//! ancestors received, weighted by the cosine about its own normal, and adds its own
//! per-point cut. With `shading=hybrid` (the default) a pair terminates only where its
//! direction lies above every normal of c_E's cone, and the delta is kept as a vector (its
//! cosine-weighted sum is then exact: E = n·Σ w s); `shading=sh`, the paper's, stores it as
//! SH of the incoming direction per colour, convolved with the cosine at each point.
//!
//! Parallel and deterministic: a pair writes only into c_E's subtree, so the shading subtrees
//! are independent tasks; the output is written in tree order (a subtree is one contiguous
//! range) and random numbers are keyed by the receiver and the light node, never by the
//! thread. The accumulated incoming light travels down the recursion by value (no per-node
//! storage).
//!
//! Under `error=E` a shading cluster judges its pairs by [`crate::cluster::cut::bound`] over
//! the whole cluster, against E × the least coarse total of its points (a first pass: each
//! point's error-bounded cut at E = 0.25, at most 32 clusters); the larger sphere of a pair
//! is refined, and a pair terminates only where every VPL faces every point and lies above
//! its horizon. ε̃E and α still bound the shading clusters: the bound covers a pair's
//! unoccluded light, not its one shared shadow ray, whose error is the same at every pair of
//! a cluster that straddles an occluder (measured: without them the conference room's
//! `rel_rmse` was 1.44 at E = 0.02, 0.026 with them; MEASUREMENTS.md). ε̃E = 0 is `pbgi`.
//!
//! Parameters: [`PARAMS`], `pbgi`'s light-cut parameters ([`super::pbgi::PARAMS`]) and the
//! VPL pipeline's; `bicluster integrators` lists them.

use super::pbgi;
use super::pipeline::{self, Gather, GatherContext, VplSettings};
use super::{IntegratorInfo, ParamDoc, Params, RenderContext};
use crate::cluster::cone::Cone;
use crate::cluster::cut::{self, CutSettings, DirectPairs, ErrorBound, Fate, Receiver, ShadingCriteria, Visibility};
use crate::cluster::light_tree::LightTree;
use crate::cluster::shading_tree::ShadingTree;
use crate::diag::{Diagnostics, Result};
use crate::film::Film;
use crate::geometry::{Rgb, Vec3};
use crate::scene::ParamSet;
use crate::sh;
use crate::stats::{RenderStats, Summary};
use crate::vpl::vsl::{self, VplEval};
use std::f32::consts::PI;

pub const EPSETILDE: ParamDoc = ParamDoc { name: "epsetilde", ty: "float", default: "0.0001", doc: "epsE~: largest solid angle pi r_E^2/d^2 of a shading cluster" };
pub const ALPHA: ParamDoc = ParamDoc { name: "alpha", ty: "float", default: "0.1", doc: "largest normal-cone half-angle (radians) of a shading cluster" };
/// Its default is `leafsize`'s value.
pub const SHADINGLEAFSIZE: ParamDoc = ParamDoc { name: "shadingleafsize", ty: "integer", default: "leafsize", doc: "most points in a shading-tree leaf" };
pub const DIRECTPAIRS: ParamDoc = ParamDoc { name: "directpairs", ty: "string", default: "probes", doc: "a shading cluster and a light node holding direct light (emitter VPLs, point and spot lights): probes (shared where 16 probe rays from the cluster's points agree, else its points cut it), points (each point cuts it, as pbgi: no shared shadow ray across a shadow edge), shared (one shadow ray a pair, the paper's)" };
pub const SHADING: ParamDoc = ParamDoc { name: "shading", ty: "string", default: "hybrid", doc: "shading clusters' incoming light: hybrid (exact vector above every horizon, SH near it) or sh (SH only, as the paper)" };

pub static PARAMS: &[ParamDoc] = &[EPSETILDE, ALPHA, SHADINGLEAFSIZE, SHADING, DIRECTPAIRS];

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
    /// The cut, with the shading clusters' criteria ([`CutSettings::shading`]).
    pub cut: CutSettings,
    pub shading_leafsize: usize,
}

impl BidirSettings {
    pub fn from_params(p: &Params) -> Result<Self> {
        let epsetilde = p.float(&EPSETILDE, 0.0, f32::MAX)?;
        let alpha = p.float(&ALPHA, 0.0, PI)?;
        let hybrid = p.option(&SHADING, &[("hybrid", true), ("sh", false)])?;
        let direct = p.option(&DIRECTPAIRS, &[("points", DirectPairs::Points), ("probes", DirectPairs::Probes(PROBES)), ("shared", DirectPairs::Shared)])?;
        let cut = pbgi::cut_settings(p, ShadingCriteria { epsetilde, alpha, hybrid, direct })?;
        let shading_leafsize = p.int_in(SHADINGLEAFSIZE.name, cut.tree.leafsize as i64, 1, 1 << 16)? as usize;
        Ok(BidirSettings { cut, shading_leafsize })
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

/// Probe rays of `directpairs=probes`.
const PROBES: u32 = 16;

/// Marks a light node in a shading node's work list that only its points may evaluate (its
/// probes disagreed above them): it is passed down as it is, never paired again.
const FOR_POINTS: u32 = 1 << 31;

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
            // `classify` terminates only deltas above every horizon of the cone in this mode.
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

struct Traversal<'a> {
    lt: &'a LightTree<'a>,
    st: &'a ShadingTree,
    cut: CutSettings,
    g: &'a GatherContext<'a>,
    eval: VplEval,
    order: usize,
    /// `error=E`: per point in tree order, the luminance of a coarse estimate of its total
    /// irradiance ([`coarse_totals`]); a shading cluster's pairs are measured against its
    /// points' least.
    floor: Vec<f32>,
}

/// The coarse pass of `error=E`: each point's error-bounded cut at a loose error and a small
/// cap, whose total stands for the point's own when a shading cluster judges a pair (the
/// cluster's dimmest point decides, so that a shadowed point in a lit cluster is not measured
/// against its neighbours' light).
const COARSE: ErrorBound = ErrorBound { error: 0.25, maxcut: 32 };

/// The level of the coarse pass's random streams (a point's own cut has level 0, its
/// clusters their depth + 1).
const COARSE_LEVEL: u32 = 1 << 30;

/// The coarse totals of [`COARSE`], per point of `st` in tree order.
fn coarse_totals(lt: &LightTree, st: &ShadingTree, cut: &CutSettings, g: &GatherContext) -> Vec<f32> {
    use rayon::prelude::*;
    let coarse = CutSettings { error: Some(COARSE), ..*cut };
    (0..st.order.len())
        .into_par_iter()
        .with_min_len(64)
        .map_init(Vec::new, |stack, k| {
            let i = st.order[k] as usize;
            let key = cut::receiver_key(g.seed, g.points.key[i], COARSE_LEVEL);
            let root = lt.root().expect("a light tree with a root");
            crate::lights::luminance(cut::cut_from(lt, &coarse, g.eval, g.accel, &st.surface(k), key, &[root], Rgb::ZERO, stack).0)
        })
        .collect()
}

impl Traversal<'_> {
    /// Shading node `e` as a receiver.
    fn receiver(&self, e: u32) -> Receiver {
        let first = self.st.order[self.st.octree.node(e).start as usize] as usize;
        let key = cut::receiver_key(self.g.seed, self.g.points.key[first], self.st.octree.node(e).depth as u32 + 1);
        Receiver::cluster(self.st.sphere(e), self.st.cone[e as usize], self.st.octree.aabbs()[e as usize], key)
    }

    /// The visibility of the terminated pair (`l`, `e`): one shadow ray from a point of `e`
    /// drawn at random (its first under `visibility=centre`) to light node `l`.
    fn visible(&self, l: u32, e: u32, r: &Receiver, rays: &mut u64) -> bool {
        let vis = self.cut.visibility;
        let range = self.st.octree.node(e).range();
        let mut rng = cut::visibility_rng(r, l);
        let k = if vis == Visibility::Stochastic { (range.start + (rng.f32() * range.len() as f32) as usize).min(range.end - 1) } else { range.start };
        let mut n = 0;
        let v = cut::visible(self.lt, vis, self.g.accel, l, &self.st.surface(k), &mut rng, &mut n);
        *rays += n as u64;
        v
    }

    /// `directpairs=probes`: the agreed visibility of the terminated pair (`l`, `e`) from
    /// `k` points of `e` spread over its tree-order range (one drawn in each of `k` equal
    /// strata: the range is in Morton order, so the strata are spread in space), or `None`
    /// where they disagree.
    fn probed(&self, l: u32, e: u32, r: &Receiver, k: u32, rays: &mut u64) -> Option<bool> {
        let range = self.st.octree.node(e).range();
        let mut rng = cut::visibility_rng(r, l);
        let k = (k as usize).min(range.len()).max(1);
        let mut from = [crate::geometry::SurfacePoint { p: Vec3::ZERO, n: Vec3::Z, ng: Vec3::Z }; PROBES as usize];
        for (j, f) in from.iter_mut().take(k).enumerate() {
            let lo = range.start + j * range.len() / k;
            let hi = range.start + (j + 1) * range.len() / k;
            *f = self.st.surface((lo + (rng.f32() * (hi - lo) as f32) as usize).min(hi - 1));
        }
        let mut n = 0;
        let v = cut::agreed_visibility(self.lt, self.cut.visibility, self.g.accel, l, &from[..k], &mut rng, &mut n);
        *rays += n as u64;
        v
    }

    /// The visibility of the terminated pair (`l`, `e`) of irradiance `w`: one shared ray, or
    /// under `directpairs=probes` for direct light the probes' agreement; `None` where they
    /// disagree (a shadow edge or penumbra in `e`: its points decide).
    fn pair_visibility(&self, l: u32, e: u32, r: &Receiver, w: Rgb, rays: &mut u64) -> Option<bool> {
        match self.cut.shading.direct {
            DirectPairs::Probes(k) if self.lt.has_direct(l) && w.max_element() > 0.0 => self.probed(l, e, r, k, rays),
            _ => Some(w.max_element() > 0.0 && self.visible(l, e, r, rays)),
        }
    }

    /// Records the terminated pair (`l`, shading node at `depth`) and adds its irradiance `w`
    /// from `dir` to `inc` where it is visible.
    #[allow(clippy::too_many_arguments)]
    fn terminate(&self, l: u32, depth: usize, dir: Vec3, w: Rgb, visible: bool, r: &Receiver, inc: &mut Incoming, counts: &mut Counts) {
        counts.pairs += 1;
        inc.pairs += 1;
        counts.by_light_level[(self.lt.depth(l) as usize).min(LEVELS - 1)] += 1;
        counts.by_shading_level[depth.min(LEVELS - 1)] += 1;
        if visible {
            inc.add(dir, w, r.cone, self.order, self.cut.shading.hybrid);
        }
    }

    /// True if every VPL of light node `l` lies above the tangent plane of every point of `r`
    /// and faces it (the two spheres and cones; the VSL spheres included).
    fn faces(&self, l: u32, r: &Receiver) -> bool {
        let s = self.lt.sphere(l);
        let u = s.center - r.center;
        let d = u.length();
        let reach = s.radius + r.radius + self.lt.vsl_radius(l);
        if !(d > reach) {
            return false;
        }
        let (w, ss) = (u / d, reach / d);
        r.cone.all_face_away(-w, ss) && self.lt.cone(l).all_face_away(w, ss)
    }

    /// `error=E` at shading node `e` (depth `depth`): Lightcuts' criterion over pairs. Every
    /// light node of `work` enters a queue with its bound over the whole cluster
    /// ([`cut::bound`]); the pair of the largest bound is refined until that bound is below
    /// E × the floor, the least coarse total of `e`'s points ([`coarse_totals`]). The larger
    /// of the two spheres is refined: the light node's children join the queue, or the pair
    /// goes to `e`'s children (`down`), where it is judged again (a light leaf always goes
    /// down; past `maxcut` every pair does). What remains terminates where every VPL faces
    /// every point ([`Traversal::faces`]) and under the rules of a terminated pair: ε̃E,
    /// the horizon rule and `directpairs`, with one shadow ray (or the probes) each.
    fn bounded_pairs(&self, e: u32, depth: usize, work: Vec<u32>, inc: &mut Incoming, down: &mut Vec<u32>, counts: &mut Counts) {
        let eb = self.cut.error.expect("error-bounded cut");
        let r = self.receiver(e);
        let sc = self.cut.shading;
        if !(sc.epsetilde > 0.0) || r.cone.theta > sc.alpha {
            // No pair can terminate here: its points (or children) judge them all.
            *down = work;
            return;
        }
        let range = self.st.octree.node(e).range();
        let floor = self.floor[range].iter().fold(f32::INFINITY, |a, &b| a.min(b));
        let mut q = std::collections::BinaryHeap::with_capacity(work.len() * 2);
        // Bounds only: a pair's value and shadow ray are for the pairs that terminate.
        let push = |q: &mut std::collections::BinaryHeap<cut::Entry>, l: u32, counts: &mut Counts| {
            if cut::culled(self.lt, l, &r) {
                counts.culled += 1;
                return;
            }
            let (b, cos_x) = cut::bound_at_normal_incidence(self.lt, l, &r, self.eval);
            q.push(cut::Entry { key: crate::lights::luminance(cut::with_receiving_cosine(b, cos_x)), node: l, value: b, slot: 0 });
        };
        for l in work {
            if l & FOR_POINTS != 0 {
                down.push(l);
            } else {
                push(&mut q, l, counts);
            }
        }
        // The cap ends the light side's refinement; what is still above E × floor then goes
        // to the children (at a point it would be accepted).
        let cap = if eb.error > 0.0 && eb.maxcut > 0 { q.len().max(1) + eb.maxcut as usize - 1 } else { usize::MAX };
        while let Some(&top) = q.peek() {
            if top.key < eb.error * floor {
                break;
            }
            q.pop();
            let children = self.lt.children(top.node);
            if q.len() < cap && !children.is_empty() && self.lt.sphere(top.node).radius >= r.radius {
                for c in children {
                    push(&mut q, c, counts);
                }
            } else {
                down.push(top.node);
            }
        }
        // Accepted: in node order, so that the sums do not depend on the queue's layout.
        let mut accepted = q.into_vec();
        accepted.sort_unstable_by_key(|a| a.node);
        for a in accepted {
            let l = a.node;
            let Some((dir, w)) = cut::cluster_value(self.lt, l, &r) else {
                down.push(l);
                continue;
            };
            let d2 = (r.center - self.lt.sphere(l).center).length_squared();
            if !(PI * r.radius * r.radius < sc.epsetilde * d2) {
                down.push(l);
                continue;
            }
            // The bound admits any pair whose bound is small, but the cluster's value (one
            // direction, one shadow ray) holds best where every VPL faces every point and lies
            // above its horizon: the others go to the points, whose cuts see each horizon.
            if !self.faces(l, &r) {
                down.push(l);
                continue;
            }
            // `faces` holds every VPL above every horizon; the cone's own test guards the
            // vector sum's assumption at its margin.
            if sc.hybrid && !r.cone.all_above(dir) {
                down.push(l);
                continue;
            }
            // Clamped to the bound at normal incidence: each point's cosine follows.
            let w = w.min(a.value);
            if sc.direct == DirectPairs::Points && self.lt.has_direct(l) {
                down.push(l);
                continue;
            }
            match self.pair_visibility(l, e, &r, w, &mut counts.rays) {
                Some(visible) => self.terminate(l, depth, dir, w, visible, &r, inc, counts),
                None => down.push(l | FOR_POINTS),
            }
        }
    }

    /// Processes shading node `e` with the light nodes `work` paired with it, then its
    /// subtree; writes the reflected radiance of its points (tree order) into `out`.
    fn node(&self, e: u32, work: Vec<u32>, mut inc: Incoming, out: &mut [Rgb], cut_sizes: &mut [u32]) -> Counts {
        let mut counts = Counts::default();
        let node = *self.st.octree.node(e);
        let mut down = Vec::new();
        if node.len() > 1 && self.cut.error.is_some() {
            self.bounded_pairs(e, node.depth as usize, work, &mut inc, &mut down, &mut counts);
        } else if node.len() > 1 {
            let r = self.receiver(e);
            let mut stack = work;
            stack.reverse();
            while let Some(l) = stack.pop() {
                if l & FOR_POINTS != 0 {
                    down.push(l);
                    continue;
                }
                match cut::classify(self.lt, l, &r, &self.cut) {
                    Fate::Terminate { dir, e: w } => match self.pair_visibility(l, e, &r, w, &mut counts.rays) {
                        Some(visible) => self.terminate(l, node.depth as usize, dir, w, visible, &r, &mut inc, &mut counts),
                        None => down.push(l | FOR_POINTS),
                    },
                    Fate::RefineLight => stack.extend(self.lt.children(l).rev()),
                    Fate::RefineReceiver => down.push(l),
                    Fate::Culled => counts.culled += 1,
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
            self.leaf(node.range(), &down, &inc, out, cut_sizes, &mut counts);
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

    /// The points of a shading leaf (tree positions `range`): each runs its own cut below the
    /// light nodes `down` and adds what its ancestors received.
    fn leaf(&self, range: std::ops::Range<usize>, down: &[u32], inc: &Incoming, out: &mut [Rgb], cut_sizes: &mut [u32], counts: &mut Counts) {
        let mut stack = Vec::new();
        let starts: Vec<u32> = down.iter().map(|&l| l & !FOR_POINTS).collect();
        for (j, k) in range.enumerate() {
            let i = self.st.order[k] as usize;
            let at = self.st.surface(k);
            let key = cut::receiver_key(self.g.seed, self.g.points.key[i], 0);
            let e_in = if inc.pairs > 0 { inc.irradiance(at.n, self.order) } else { Rgb::ZERO };
            let (e, c) = cut::cut_from(self.lt, &self.cut, self.eval, self.g.accel, &at, key, &starts, e_in, &mut stack);
            counts.point_clusters += c.clusters as u64;
            counts.point_leaves += c.leaves as u64;
            counts.rays += c.rays as u64;
            out[j] = vsl::reflected(self.g.points.albedo[i], e + e_in);
            cut_sizes[j] = inc.pairs + c.clusters + c.leaves;
        }
    }
}

impl Gather for Bidirectional {
    fn gather(&self, g: &GatherContext, stats: &mut RenderStats) -> Result<Vec<Rgb>> {
        let lt = g.tree();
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
        let floor = if self.0.cut.error.is_some() { coarse_totals(lt, &st, &self.0.cut, g) } else { Vec::new() };
        let tr = Traversal { lt, st: &st, cut: self.0.cut, g, eval: g.eval, order: self.0.cut.tree.sh_order, floor };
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
