//! The light cut: how a light cluster is judged, culled and made visible at a receiver, the
//! one piece `pbgi` and `bidir` are made of (Sections 3 and 4 of the paper).
//!
//! A receiver is a shading point (radius 0, a cone of one normal) or, for `bidir`, a shading
//! cluster (the shading tree's sphere, normal cone and box). [`classify`] decides the fate of
//! a pair (light node, receiver) with, d between the nodes' centres and ω from the light
//! node's power-weighted centroid:
//!
//!   Ω = A(ω)/d² < εL,  Ω̃_L = π r_L²/d² < ε̃L  and, for a shading cluster only,
//!   Ω̃_E = π r_E²/d² < ε̃E  and  θ(c_E) ≤ α
//!
//! (θ ≤ α rather than <, so that α = 0 still clusters coplanar points). A pair that passes
//! terminates: the cluster's irradiance at normal incidence I(ω)/d², from direction −ω. A
//! point weighs it by its exact cosine; a shading cluster, under the horizon rule
//! (`hybrid`), terminates only where −ω lies above every normal of its cone (below every
//! one it adds nothing; across some, only its points can tell: refine the receiver). A pair
//! that fails refines one side: at a point always the light node (a leaf is then evaluated
//! VPL by VPL, as the exact sum does: [`leaf_exact`]); at a shading cluster the side of
//! Eq. 7–8, h_L = max(Ω/εL, Ω̃_L/ε̃L) against h_E = Ω̃_E/ε̃E (∞ if θ > α), the light side if
//! h_L > h_E, never a light leaf. Where the two spheres overlap Ω is undefined and Ω̃_L stands
//! in for it in h_L. A node holding a spot light is never accepted.
//!
//! Every comparison is strict, so a threshold of 0 never clusters: at ε = 0 the cut is the
//! exact sum. With one-point shading leaves and ε̃E = 0 no shading cluster terminates a pair,
//! every point runs [`cut_from`] itself, and `bidir` is `pbgi` by construction.
//!
//! Culling ([`culled`]) is conservative: a light node is dropped only where it adds exactly
//! nothing: wholly behind every tangent plane of the receiver's normals, every VPL facing
//! away from the receiver, or grazing it (a receiver on the VPLs' own plane). One test for
//! both kinds of receiver: a point is the cone of its normal with θ = 0, for which the
//! normal-cone test is its tangent plane's (tested so, exactly and without a root).
//!
//! A terminated cluster's visibility V is one shadow ray ([`visible`]) drawn from the stream
//! [`visibility_rng`] keyed by (receiver, light node): the one key scheme of both integrators.
//!
//! `error=E` (beyond the paper, [`ErrorBound`]) replaces the solid-angle tests by Lightcuts'
//! criterion: [`bound`] is an upper bound of the irradiance a light node's VPLs give any point
//! of the receiver (power × cosine bounds from the two cones × 1/d_min², the VSL's cap), and a
//! point's cut ([`cut_from`]) refines the node of the largest bound until that bound is below
//! E × the running total of its estimates. An accepted estimate is clamped to its bound, so
//! its error is at most the bound; the sum of a point's errors is not bounded by E (they add,
//! and mostly cancel). `bidir`'s pairs use the same bound over the whole shading cluster
//! (`integrators::bidir`).

use super::cone::Cone;
use super::light_tree::{LightTree, LightTreeParams};
use super::octree::Sphere;
use crate::accel::Accel;
use crate::lights::luminance;
use crate::geometry::{shadow_ray, Bounds3, Rgb, SurfacePoint, Vec3};
use crate::sampling::rng::hash_words;
use crate::vpl::brute;
use crate::sampling::rng::Rng;
use crate::vpl::vsl::VplEval;
use std::cell::RefCell;
use std::collections::BinaryHeap;
use std::f32::consts::{FRAC_1_PI, PI};

/// How an accepted cluster's visibility V is estimated.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Visibility {
    /// One shadow ray to a VPL of the cluster drawn in proportion to its estimated
    /// contribution at the receiver (`LightTree::sample_vpl_toward`), with random numbers
    /// keyed by (receiver, node): the paper's stochastic visibility "along the projected
    /// solid angle" (no banding, Figure 5).
    Stochastic,
    /// One shadow ray to the cluster's centroid: deterministic, shows the paper's banding.
    Centre,
    /// No shadow rays at all, for clusters and leaf VPLs alike (the cost of visibility).
    None,
}

/// The criteria a shading cluster must meet to receive a light cluster (`bidir`'s).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ShadingCriteria {
    /// ε̃E: largest solid angle π r_E²/d² of the shading cluster seen from the light cluster.
    pub epsetilde: f32,
    /// α: largest half-angle (radians) of the shading cluster's normal cone.
    pub alpha: f32,
    /// The horizon rule: terminate only light above every normal of the cone (its cosine
    /// sum is then exact); otherwise the paper's SH of the incoming light (`shading=sh`).
    pub hybrid: bool,
    /// What a shading cluster does with a light node that holds direct light.
    pub direct: DirectPairs,
}

/// How a shading cluster receives a light node holding direct light (emitter VPLs, point
/// and spot lights), whose shadows are sharp: one visibility ray shared by the cluster's
/// points draws a shadow edge through it as the cluster's square outline.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum DirectPairs {
    /// As any pair: one shared visibility ray (the paper's).
    Shared,
    /// Handed to the cluster's points, each of which cuts it as `pbgi` does.
    Points,
    /// Terminated where `n` probe rays from points spread over the cluster agree (all see
    /// the light sample, or none does), handed to the points where they disagree.
    Probes(u32),
}

impl ShadingCriteria {
    /// For a cut whose receivers are points only (`pbgi`): no shading cluster would ever
    /// terminate a pair (ε̃E = 0).
    pub const POINTS_ONLY: ShadingCriteria = ShadingCriteria { epsetilde: 0.0, alpha: 0.0, hybrid: true, direct: DirectPairs::Points };
}

/// The cut's criteria and the light tree they cut.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CutSettings {
    /// εL: largest projected solid angle A(ω)/d² of an accepted cluster.
    pub epsl: f32,
    /// ε̃L: largest solid angle π r²/d² of its bounding sphere.
    pub epsltilde: f32,
    pub tree: LightTreeParams,
    pub visibility: Visibility,
    /// What a shading cluster must meet as a receiver (points ignore it).
    pub shading: ShadingCriteria,
    /// `error=E`: the error-bounded cut in place of εL and ε̃L (ε̃E and α still apply).
    pub error: Option<ErrorBound>,
}

/// The error-bounded cut's settings (Lightcuts' criterion, Walter et al. 2005): a cluster is
/// accepted where an upper bound of its contribution ([`bound`]) is below `error` times the
/// receiver's running estimate of its total irradiance.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ErrorBound {
    /// E: the largest bound of one cluster's error, relative to the receiver's total.
    pub error: f32,
    /// Most clusters and leaves a point's cut adds to its starts before the rest is accepted
    /// as it stands (Lightcuts' cap: a point in full shadow has a total of 0, which no bound
    /// is below; a shading cluster hands the rest to its children); 0 for none. Not applied
    /// at E = 0, which asks for the exact sum.
    pub maxcut: u32,
}

/// A receiver of light: a shading point or a shading cluster.
#[derive(Clone, Copy, Debug)]
pub struct Receiver {
    pub center: Vec3,
    /// 0 for a point.
    pub radius: f32,
    /// The cone of its shading normals (a point's: its normal, θ = 0).
    pub cone: Cone,
    /// Its box, as centre and half extent (a point's: itself, 0).
    pub box_center: Vec3,
    pub box_half: Vec3,
    /// The key of its random streams ([`receiver_key`]).
    pub key: u64,
    /// A single shading point: its cosine is exact, the shading criteria do not apply and
    /// it cannot be refined.
    pub point: bool,
}

impl Receiver {
    /// A shading point.
    #[inline]
    pub fn point(at: &SurfacePoint, key: u64) -> Receiver {
        Receiver { center: at.p, radius: 0.0, cone: Cone::single(at.n), box_center: at.p, box_half: Vec3::ZERO, key, point: true }
    }

    /// A shading cluster of points within `sphere` and `bounds` whose normals lie in `cone`.
    #[inline]
    pub fn cluster(sphere: Sphere, cone: Cone, bounds: Bounds3, key: u64) -> Receiver {
        Receiver { center: sphere.center, radius: sphere.radius, cone, box_center: bounds.center(), box_half: bounds.half_extent(), key, point: false }
    }
}

/// The key of a receiver's random streams: the sample key of its (first) shading point and
/// its level, 0 for a point, a shading cluster's depth + 1 (clusters that share a first point
/// are a chain of ancestors, distinct in depth). From the sample key, not a tree index, so a
/// point draws the same numbers whatever crop or tile holds it.
#[inline]
pub fn receiver_key(seed: u64, sample_key: u64, level: u32) -> u64 {
    hash_words(&[seed, sample_key, level as u64])
}

/// The fate of a pair (light node, receiver).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Fate {
    /// Accepted: irradiance at normal incidence `e` = I(ω)/d² arriving from the unit
    /// direction `dir` (toward the light cluster), before the receiver's cosine and V.
    Terminate { dir: Vec3, e: Rgb },
    /// Adds nothing to any point of the receiver.
    Culled,
    /// Open the light node (at a point: a leaf is then evaluated exactly).
    RefineLight,
    /// Open the receiver (a shading cluster).
    RefineReceiver,
}

/// x / ε, ∞ for ε = 0 (a zero threshold can never be met).
#[inline]
fn ratio(x: f32, eps: f32) -> f32 {
    if eps > 0.0 { x / eps } else { f32::INFINITY }
}

/// True if light node `n` adds nothing to any point of receiver `r` (see the module notes).
#[inline]
pub fn culled(tree: &LightTree, n: u32, r: &Receiver) -> bool {
    let s = tree.sphere(n);
    let u = s.center - r.center;
    // Behind every tangent plane of the receiver's normals, the VSL spheres included. For a
    // point (a cone of θ = 0) that is its own tangent plane, tested without a root.
    let reach = s.radius + tree.vsl_radius(n) + r.radius;
    if r.point && r.cone.axis.dot(u) < -reach {
        return true;
    }
    let d = u.length();
    if !r.point && d > reach && r.cone.all_face_away(u / d, reach / d) {
        return true;
    }
    // Point and spot lights face every way the cone knows of.
    if tree.has_delta(n) {
        return false;
    }
    let spread = s.radius + r.radius;
    if !(d > spread) {
        return false;
    }
    tree.cone(n).all_face_away(-u / d, spread / d) || tree.grazes(n, r.box_center, r.box_half)
}

/// The fate of the pair (light node `n`, receiver `r`) under `cut` (see the module notes).
#[inline]
pub fn classify(tree: &LightTree, n: u32, r: &Receiver, cut: &CutSettings) -> Fate {
    if culled(tree, n, r) {
        return Fate::Culled;
    }
    let sl = tree.sphere(n);
    let d2 = (r.center - sl.center).length_squared();
    let spot = tree.has_spot(n);
    if r.point {
        // Outside the bounding sphere, π r²/d² < ε̃L (the cheap tests first), then A(ω)/d² < εL.
        if spot || tree.is_single(n) || !(d2 > sl.radius * sl.radius) || !(PI * sl.radius * sl.radius < cut.epsltilde * d2) {
            return Fate::RefineLight;
        }
        let to = r.center - tree.centroid(n);
        let dc2 = to.length_squared();
        if !(dc2 > 0.0) {
            return Fate::RefineLight;
        }
        let w = to / dc2.sqrt();
        // A(ω) first: I(ω) only for an accepted cluster.
        if !(tree.area(n, w) < cut.epsl * dc2) {
            return Fate::RefineLight;
        }
        return Fate::Terminate { dir: -w, e: tree.intensity(n, w) * dc2.recip() };
    }
    let overlap = !(d2 > (sl.radius + r.radius) * (sl.radius + r.radius));
    let omega_tl = PI * sl.radius * sl.radius / d2;
    let to = r.center - tree.centroid(n);
    let dc2 = to.length_squared();
    let sc = &cut.shading;
    let theta_ok = r.cone.theta <= sc.alpha;
    let omega_te = PI * r.radius * r.radius / d2;
    let mut omega_l = f32::INFINITY;
    if !overlap && dc2 > 0.0 && !spot {
        let w = to / dc2.sqrt();
        omega_l = tree.area(n, w) / dc2;
        if omega_l < cut.epsl && omega_tl < cut.epsltilde && omega_te < sc.epsetilde && theta_ok {
            return if sc.direct == DirectPairs::Points && tree.has_direct(n) {
                // Direct light's shadows are for the points to draw.
                Fate::RefineReceiver
            } else if !sc.hybrid || r.cone.all_above(-w) {
                Fate::Terminate { dir: -w, e: tree.intensity(n, w) * dc2.recip() }
            } else if r.cone.all_below(-w) {
                // Below the horizon of every normal: it adds exactly nothing.
                Fate::Culled
            } else {
                // Across some normals' horizons: the order-2 SH of a delta there is 3/32 of
                // its weight where the cosine is 0, a bias; the points can tell.
                Fate::RefineReceiver
            };
        }
    }
    // A spot light's node keeps Ω = ∞: it is always refined.
    let omega_l = if omega_l.is_finite() || spot || omega_tl.is_nan() { omega_l } else { omega_tl };
    let h_l = ratio(omega_l, cut.epsl).max(ratio(omega_tl, cut.epsltilde));
    let h_e = if theta_ok { ratio(omega_te, sc.epsetilde) } else { f32::INFINITY };
    if h_l > h_e && !tree.children(n).is_empty() { Fate::RefineLight } else { Fate::RefineReceiver }
}

/// The stream a cluster's visibility at a receiver draws from: keyed by the receiver and
/// the light node, never by the thread.
#[inline]
pub fn visibility_rng(r: &Receiver, n: u32) -> Rng {
    Rng::new(r.key, n as u64)
}

/// The visibility of light node `n` from the point `at`: one shadow ray to a VPL drawn by
/// its contribution there (`Stochastic`, from `rng`), to its centroid (`Centre`), or none.
#[inline(always)]
pub fn visible(tree: &LightTree, vis: Visibility, accel: &dyn Accel, n: u32, at: &SurfacePoint, rng: &mut Rng, rays: &mut u32) -> bool {
    let (y, ny) = match vis {
        Visibility::None => return true,
        Visibility::Centre => (tree.centroid(n), Vec3::ZERO),
        Visibility::Stochastic => {
            let s = tree.sample_vpl_toward(n, at.p, at.n, rng);
            (tree.vpls.position[s], tree.vpls.normal[s])
        }
    };
    *rays += 1;
    !accel.occluded(&shadow_ray(at.p, at.ng, y, ny))
}

/// The visibility of light node `n` from several points at once (`Probes`): from each point
/// one shadow ray to a light sample of its own (drawn toward it, as [`visible`] draws);
/// `Some(v)` where they all agree, `None` where some see the light and some do not (a shadow
/// edge or a penumbra among them).
pub fn agreed_visibility(tree: &LightTree, vis: Visibility, accel: &dyn Accel, n: u32, from: &[SurfacePoint], rng: &mut Rng, rays: &mut u32) -> Option<bool> {
    let mut seen = None;
    for at in from {
        let v = visible(tree, vis, accel, n, at, rng, rays);
        match seen {
            None => seen = Some(v),
            Some(s) if s != v => return None,
            _ => {}
        }
    }
    seen
}

/// What one point's cut cost.
#[derive(Clone, Copy, Debug, Default)]
pub struct CutCounts {
    pub clusters: u32,
    pub leaves: u32,
    pub culled: u32,
    pub rays: u32,
}

/// The irradiance of leaf `n`'s VPLs (and point and spot lights) at `at`, each evaluated as
/// the exact sum evaluates it ([`brute::vpl_term`], [`brute::delta_term`]).
#[inline]
pub fn leaf_exact(tree: &LightTree, vis: Visibility, eval: VplEval, accel: &dyn Accel, n: u32, at: &SurfacePoint, c: &mut CutCounts) -> Rgb {
    let shadows = vis != Visibility::None;
    let rows = tree.rows(n);
    c.leaves += rows.len() as u32;
    let deltas = tree.has_delta(n);
    let mut e = Rgb::ZERO;
    for s in rows {
        e += match if deltas { tree.delta_at(s) } else { None } {
            Some(d) => brute::delta_term(accel, at, d, shadows, &mut c.rays),
            None => brute::vpl_term(accel, eval, at, &tree.vpls, s, shadows, &mut c.rays),
        };
    }
    e
}

/// The light cut at the shading point `at` (random-stream key `key`) below the light nodes
/// `starts`: its irradiance Σ E·V over clusters and leaf VPLs, and what it cost. `base` is
/// what the point received already (from `bidir`'s shading clusters): the error-bounded cut
/// counts it in the total its bounds are measured against.
pub fn cut_from(tree: &LightTree, cut: &CutSettings, eval: VplEval, accel: &dyn Accel, at: &SurfacePoint, key: u64, starts: &[u32], base: Rgb, stack: &mut Vec<u32>) -> (Rgb, CutCounts) {
    if let Some(eb) = cut.error {
        return bounded_cut_from(tree, cut, eb, eval, accel, at, key, starts, base);
    }
    let r = Receiver::point(at, key);
    let mut c = CutCounts::default();
    let mut sum = Rgb::ZERO;
    stack.clear();
    stack.extend(starts.iter().rev());
    while let Some(n) = stack.pop() {
        match classify(tree, n, &r, cut) {
            Fate::Culled => c.culled += 1,
            Fate::Terminate { dir, e } => {
                c.clusters += 1;
                let e = e * at.n.dot(dir).max(0.0);
                if e.max_element() > 0.0 && visible(tree, cut.visibility, accel, n, at, &mut visibility_rng(&r, n), &mut c.rays) {
                    sum += e;
                }
            }
            Fate::RefineLight | Fate::RefineReceiver => {
                let children = tree.children(n);
                if children.is_empty() {
                    sum += leaf_exact(tree, cut.visibility, eval, accel, n, at, &mut c);
                } else {
                    stack.extend(children);
                }
            }
        }
    }
    (sum, c)
}

/// The light cut of one shading point over the whole tree (nothing for an empty tree).
#[inline]
pub fn cut_at(tree: &LightTree, cut: &CutSettings, eval: VplEval, accel: &dyn Accel, at: &SurfacePoint, key: u64, stack: &mut Vec<u32>) -> (Rgb, CutCounts) {
    match tree.root() {
        Some(root) => cut_from(tree, cut, eval, accel, at, key, &[root], Rgb::ZERO, stack),
        None => (Rgb::ZERO, CutCounts::default()),
    }
}

/// An upper bound, per colour, of the irradiance node `n`'s lights give any point of receiver
/// `r` whose normal lies in its cone, visibility bounded by 1 (`error=E`; ∞ where nothing
/// finite bounds it). Per VPL s (flux Φ_s, normal m in the node's cone, at distance d ≥ d_min
/// = |c_L − c_E| − r_L − r_E): E_s = Φ_s/π · G with G ≤ cos⁺θy · cos⁺θx · k/d², where the
/// cosines are bounded by the cones against the directions between the two spheres
/// ([`Cone::max_cos`]), and k = 1 for a point VPL; a VSL of radius ρ spreads over a cap of
/// half-angle α (sin α = ρ/d) whose cosine integral is at most max cos · 2π(1 − cos α), so
/// k = 2/(1 + cos α) ≤ 2, and G ≤ cos⁺θy/ρ² besides (the hemisphere's π). Point lights add
/// I · cos⁺θx/d_min²; a spot light is never bounded (never a cluster).
pub fn bound(tree: &LightTree, n: u32, r: &Receiver, eval: VplEval) -> Rgb {
    let (b, cos_x) = bound_at_normal_incidence(tree, n, r, eval);
    with_receiving_cosine(b, cos_x)
}

/// A bound at normal incidence times the bound of the receiving cosine ([`bound`]); ∞ · 0
/// (a receiver inside the node and facing away) is ∞, not NaN.
#[inline]
pub fn with_receiving_cosine(b: Rgb, cos_x: f32) -> Rgb {
    let b = b * cos_x;
    Rgb::new(nan_inf(b.x), nan_inf(b.y), nan_inf(b.z))
}

/// [`bound`] as its two factors: the bound with the receiving cosine taken as 1 (what bounds
/// a cluster's irradiance at normal incidence, before each point's own cosine), and the
/// bound of that cosine.
pub fn bound_at_normal_incidence(tree: &LightTree, n: u32, r: &Receiver, eval: VplEval) -> (Rgb, f32) {
    let s = tree.sphere(n);
    let u = s.center - r.center;
    let dist = u.length();
    if tree.has_spot(n) || !dist.is_finite() {
        return (Rgb::splat(f32::INFINITY), 1.0);
    }
    let d_min = dist - s.radius - r.radius;
    let rv = tree.vsl_radius(n);
    let w = if dist > 0.0 { u / dist } else { Vec3::Z };
    let spread = |extra: f32| if dist > 0.0 { (s.radius + r.radius + extra) / dist } else { 1.0 };
    // The receiving cosine toward any point of a VSL sphere; the emitting one at the centres.
    let cos_x = r.cone.max_cos(w, spread(rv));
    let cos_y = tree.cone(n).max_cos(-w, spread(0.0));
    let inv_d2 = if d_min > 0.0 { (d_min * d_min).recip() } else { f32::INFINITY };
    // G over the receiving cosine (its bound is the second factor; the VSL's own cap, which
    // holds whatever the cosine, is divided by it and so stays a bound of the product).
    let g = match eval {
        VplEval::Point => cos_y * inv_d2,
        VplEval::Clamped { glimit } if glimit > 0.0 && cos_x > 0.0 => (cos_y * inv_d2).min(glimit / cos_x),
        VplEval::Clamped { .. } => cos_y * inv_d2,
        VplEval::Vsl => {
            let s2 = if d_min > 0.0 { (rv * rv * inv_d2).min(1.0) } else { 1.0 };
            let k = 2.0 / (1.0 + (1.0 - s2).sqrt());
            let rmin = tree.vsl_radius_min(n);
            let cap = if rmin > 0.0 && cos_x > 0.0 { (rmin * rmin * cos_x).recip() } else { f32::INFINITY };
            cos_y * (k * inv_d2).min(cap)
        }
    };
    let iso = tree.iso(n);
    let delta = if iso.max_element() > 0.0 { iso * inv_d2 } else { Rgb::ZERO };
    // 0 · ∞ (a light facing away, a receiver inside): the bound is ∞, not NaN.
    let b = tree.power(n) * (FRAC_1_PI * g) + delta;
    (Rgb::new(nan_inf(b.x), nan_inf(b.y), nan_inf(b.z)), cos_x)
}

#[inline]
fn nan_inf(x: f32) -> f32 {
    if x.is_nan() { f32::INFINITY } else { x }
}

/// The value of light node `n` at receiver `r` as one cluster: I(ω)/d² from its centroid and
/// the direction toward it (None where the receiver is at the centroid or the node holds a
/// spot light).
#[inline]
pub fn cluster_value(tree: &LightTree, n: u32, r: &Receiver) -> Option<(Vec3, Rgb)> {
    if tree.has_spot(n) {
        return None;
    }
    let to = r.center - tree.centroid(n);
    let dc2 = to.length_squared();
    if !(dc2 > 0.0) || !dc2.is_finite() {
        return None;
    }
    let w = to / dc2.sqrt();
    Some((-w, tree.intensity(n, w) * dc2.recip()))
}

/// One entry of an error-bounded cut: a light node, the luminance of its bound (the queue's
/// order) and what the cut keeps of it: `bidir`'s pairs its bound at normal incidence in
/// `value` (the clamp of a terminated pair), a point's cut the `slot` of its estimate.
#[derive(Clone, Copy, Debug)]
pub struct Entry {
    pub key: f32,
    pub node: u32,
    pub value: Rgb,
    /// A point's cut: the node's slot (its estimate and whether its ray is traced).
    pub slot: u32,
}

/// A point's cut: what is known of one queued node (see `bounded_cut_from`).
#[derive(Clone, Copy, Debug)]
struct Slot {
    value: Rgb,
    node: u32,
    state: SlotState,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum SlotState {
    /// The unoccluded estimate: its shadow ray not yet traced.
    Pending,
    /// The estimate with its visibility.
    Traced,
    /// Popped and refined: out of the cut.
    Refined,
}

impl PartialEq for Entry {
    fn eq(&self, o: &Self) -> bool {
        self.cmp(o) == std::cmp::Ordering::Equal
    }
}
impl Eq for Entry {}
impl PartialOrd for Entry {
    fn partial_cmp(&self, o: &Self) -> Option<std::cmp::Ordering> {
        Some(self.cmp(o))
    }
}
impl Ord for Entry {
    /// By bound, then node (the same order on every thread: determinism).
    fn cmp(&self, o: &Self) -> std::cmp::Ordering {
        self.key.total_cmp(&o.key).then(o.node.cmp(&self.node))
    }
}

thread_local! {
    /// Each thread's queue of the error-bounded cut (reused: no allocation per point).
    static QUEUE: RefCell<(BinaryHeap<Entry>, Vec<Slot>, Vec<u32>)> = RefCell::new((BinaryHeap::new(), Vec::new(), Vec::new()));
}

/// Half-angle below which a light node's cone counts as narrow for [`horizon_sh`].
pub const NARROW_CONE: f32 = std::f32::consts::FRAC_PI_6;

/// Whether node `n`'s value toward `w` (unit, from the node to the receiver) would be the
/// order-2 SH of a narrow cone crossing ω's horizon: there the SH of clamped cosines gives
/// up to 3/32 of their peak where the exact value is near 0, an error of one sign that the
/// error-bounded cut does not accept: such a node is refined, a leaf evaluated exactly.
/// Sibenik's sphere lights were +1.8% brighter without it (MEASUREMENTS.md, "Error-bounded
/// cut"); wider cones' SH errs both ways.
#[inline]
pub fn horizon_sh(tree: &LightTree, n: u32, w: Vec3) -> bool {
    tree.cone(n).theta < NARROW_CONE && tree.sh_toward(n, w)
}

/// The error-bounded light cut (Lightcuts) at the point `at` below `starts`: every node enters
/// a queue with its bound and its estimate (I(ω)/d² · cos⁺ · V, V one shadow ray, clamped to
/// its bound so that its error is bounded by it); the node of the largest bound is refined
/// (a leaf evaluated exactly) until that bound is below E × the total, the running sum of
/// the estimates plus `base`, or the cut holds `maxcut` entries. A node whose value would
/// be an SH across its narrow cone's horizon ([`horizon_sh`]) is always refined. What a node
/// costs: its bound and its value; its shadow ray only if it is still queued when the cut
/// would stop (below).
fn bounded_cut_from(tree: &LightTree, cut: &CutSettings, eb: ErrorBound, eval: VplEval, accel: &dyn Accel, at: &SurfacePoint, key: u64, starts: &[u32], base: Rgb) -> (Rgb, CutCounts) {
    let r = Receiver::point(at, key);
    let mut c = CutCounts::default();
    let mut exact = Rgb::ZERO;
    // The total is `known` (base, leaves, nodes whose shadow ray is traced) plus `pending`,
    // the unoccluded estimates of the nodes not yet traced: an upper bound of the total. The
    // order of refinement is by bound alone, so a node's ray is traced only when the cut
    // would stop (then every pending node is traced and the test made again on the known
    // total) or at the end: the nodes refined in between never cost a ray, and the cut is
    // the one an eager trace of every node gives.
    let mut known = base;
    let mut pending = Rgb::ZERO;
    QUEUE.with(|q| {
        let (q, slots, waiting) = &mut *q.borrow_mut();
        q.clear();
        slots.clear();
        waiting.clear();
        // A slot's value: its estimate, with its visibility once traced.
        let trace = |slot: &mut Slot, n: u32, c: &mut CutCounts| {
            if slot.state == SlotState::Pending {
                slot.state = SlotState::Traced;
                if !visible(tree, cut.visibility, accel, n, at, &mut visibility_rng(&r, n), &mut c.rays) {
                    slot.value = Rgb::ZERO;
                }
            }
        };
        let push = |q: &mut BinaryHeap<Entry>, slots: &mut Vec<Slot>, waiting: &mut Vec<u32>, n: u32, pending: &mut Rgb, c: &mut CutCounts| {
            if culled(tree, n, &r) {
                c.culled += 1;
                return;
            }
            let b = bound(tree, n, &r, eval);
            let mut est = Rgb::ZERO;
            let mut key = luminance(b);
            if let Some((dir, e)) = cluster_value(tree, n, &r) {
                if horizon_sh(tree, n, -dir) {
                    key = f32::INFINITY;
                }
                est = (e * at.n.dot(dir).max(0.0)).min(b);
            }
            let slot = slots.len() as u32;
            if est.max_element() > 0.0 {
                *pending += est;
                waiting.push(slot);
                slots.push(Slot { value: est, node: n, state: SlotState::Pending });
            } else {
                slots.push(Slot { value: Rgb::ZERO, node: n, state: SlotState::Traced });
            }
            q.push(Entry { key, node: n, value: Rgb::ZERO, slot });
        };
        for &n in starts {
            push(q, slots, waiting, n, &mut pending, &mut c);
        }
        // The cap bounds what this cut adds to its starts (bidir hands a point many).
        let cap = if eb.error > 0.0 && eb.maxcut > 0 { q.len().max(1) + eb.maxcut as usize - 1 } else { usize::MAX };
        while let Some(&top) = q.peek() {
            if q.len() + c.leaves as usize >= cap {
                break;
            }
            if top.key < eb.error * luminance(known + pending) {
                if waiting.is_empty() {
                    break;
                }
                for s in waiting.drain(..) {
                    let slot = &mut slots[s as usize];
                    let n = slot.node;
                    if slot.state == SlotState::Pending {
                        trace(slot, n, &mut c);
                        known += slot.value;
                    }
                }
                pending = Rgb::ZERO;
                if top.key < eb.error * luminance(known) {
                    break;
                }
            }
            q.pop();
            let slot = &mut slots[top.slot as usize];
            match slot.state {
                SlotState::Traced => known -= slot.value,
                SlotState::Pending => pending = (pending - slot.value).max(Rgb::ZERO),
                SlotState::Refined => unreachable!("a node is popped once"),
            }
            slot.state = SlotState::Refined;
            let children = tree.children(top.node);
            if children.is_empty() {
                let e = leaf_exact(tree, cut.visibility, eval, accel, top.node, at, &mut c);
                exact += e;
                known += e;
            } else {
                for ch in children {
                    push(q, slots, waiting, ch, &mut pending, &mut c);
                }
            }
        }
        c.clusters = q.len() as u32;
        let mut accepted = Rgb::ZERO;
        for e in q.drain() {
            let slot = &mut slots[e.slot as usize];
            trace(slot, e.node, &mut c);
            accepted += slot.value;
        }
        (exact + accepted, c)
    })
}
