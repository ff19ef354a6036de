//! The light tree T_L (Section 4.1): an octree over the VPLs whose every node is a light
//! cluster with
//! - its bounding sphere (the octree's) and a power-weighted centroid, the point from which
//!   the cluster is seen (ω and d of its evaluation);
//! - total power, the largest VSL radius (for conservative culling) and a bounding cone of
//!   its VPL normals, with how far its VPLs reach below the centroid's plane across the
//!   cone's axis (`plane_depth`): a receiver on a flat cluster's own plane sees every VPL of
//!   it at an emitter cosine of 0 and culls it ([`LightTree::grazes`]), which the
//!   cone-and-sphere bound cannot tell (without it, most of a point's cut was its own wall);
//! - the projected area A(ω) = Σ a_s ⟨n_s, ω⟩⁺ and the intensity I(ω) = Σ Φ_s/π ⟨n_s, ω⟩⁺
//!   per colour toward a direction ω leaving the cluster, exactly (the lobe vectors Σ a_s n_s,
//!   Σ Φ_s/π n_s) where every normal of the cone is on one side of ω's horizon, and as
//!   spherical harmonics elsewhere ([`LightTree::lobe`] decides, once for all three uses).
//!
//! A node's data is built as one [`LightBounds`] (bounds, cone, power, lobes, with union, in
//! the spirit of pbrt-v4's `LightBounds`) bottom-up by [`Octree::fold_up`], then kept as
//! the record a cut reads (`LightNode`, two cache lines), its sums (`NodeSums`) and its SH
//! coefficients (`ShSet` names the four sets of each node's row).
//!
//! The VPLs are in tree order so that a node's VPLs are one contiguous range: a copy
//! ([`LightTree::build`]), or the caller's own set reordered ([`LightTree::build_in_place`],
//! which the render pipeline uses so that the largest VPL sets are held once).
//!
//! Point and spot lights (`direct=vpl`, [`crate::vpl::delta`]) are rows of the tree too
//! (position, flux; normal, radius and area 0), listed in `delta_rows`. They stay out of the
//! Lambertian sums (A, the SH and lobe vectors, the normal cone): a point light's isotropic
//! intensity is summed per node into `iso`, added to I(ω) wherever it is evaluated (exact:
//! an isotropic lobe is SH order 0, and A(ω) = 0); a node holding a spot light is never a
//! cluster ([`LightTree::has_spot`]), so each spot is evaluated exactly at its leaf. Nodes
//! holding either are never culled by their normal cone, which bounds only the VPLs.
//! The cluster's irradiance at a receiver x is `I(ω)/d² · ⟨n_x, −ω⟩⁺` (see
//! `../shared/paper/NOTES.md`); leaves are evaluated VPL by VPL as the exact sum does.

use super::cone::Cone;
use super::octree::{Octree, Sphere};
use crate::geometry::{Rgb, Vec3};
use crate::lights::luminance;
use crate::sh;
use crate::vpl::delta::DeltaLight;
use crate::sampling::rng::Rng;
use crate::vpl::{Vpl, VplSet};
use glam::DVec3;
use rayon::prelude::*;
use std::borrow::Cow;
use std::f32::consts::{FRAC_1_PI, PI};
use std::ops::Range;

#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LightTreeParams {
    /// Most VPLs in a leaf (the paper: 8).
    pub leafsize: usize,
    /// SH order of A(ω) and I(ω) (the paper: 2, nine coefficients).
    pub sh_order: usize,
    /// Ringing reduction applied to every node's SH.
    pub window: sh::Window,
    /// Evaluate A(ω) and I(ω) exactly where the normal cone lies wholly on one side of ω's
    /// horizon (there the sum of clamped cosines is linear in ω); SH only within the band.
    pub exact_lobes: bool,
}

impl Default for LightTreeParams {
    fn default() -> Self {
        LightTreeParams { leafsize: 8, sh_order: 2, window: sh::Window::None, exact_lobes: true }
    }
}

/// The direct lights among a light tree's rows: the last `emitters` VPLs of the set stand for
/// emitters (`direct=vpl`), and the point and spot lights `deltas` join as rows. A node that
/// holds any of them is marked ([`LightTree::has_direct`]): its light casts the scene's sharp
/// shadows.
#[derive(Clone, Copy, Debug, Default)]
pub struct DirectLights<'a> {
    pub emitters: usize,
    pub deltas: &'a [DeltaLight],
}

pub struct LightTree<'v> {
    pub params: LightTreeParams,
    pub octree: Octree,
    /// The VPLs in tree order: node `n` owns rows [`LightTree::rows`]`(n)`. Borrowed when
    /// built in place, a copy otherwise.
    pub vpls: Cow<'v, VplSet>,
    /// Per node, what the cut traversals and [`LightTree::sample_vpl_toward`] read of it.
    nodes: Vec<LightNode>,
    /// Per node, its sums.
    sums: Vec<NodeSums>,
    /// Per node, the four SH sets of [`ShSet`], `num_coeffs(order)` coefficients each.
    sh: Vec<f32>,
    /// Tree-order rows that are point or spot lights (ascending), and those lights.
    delta_rows: Vec<u32>,
    deltas: Vec<DeltaLight>,
    /// The sides of the nodes flagged [`TWO_SIDED`], and per node its index there (a lookup of
    /// the descent's hot loop: one load, no search).
    two_sided: Vec<Sides>,
    side_index: Vec<u32>,
}

/// The two sides of a node whose VPLs face two opposite ways (a two-sided emitter, a thin wall
/// lit from both sides): its cone is two-sided, but each side's normals lie within a cone of
/// their own, so toward ω wholly above or below each side's horizon the sum of clamped cosines
/// is each side's lobe vector or 0, exactly, where the node's SH of |cos| would overshoot.
#[derive(Clone, Copy, Debug)]
struct Sides {
    cones: [Cone; 2],
    /// Per side: Σ a_s n_s and Σ Φ_s/π n_s per colour.
    area: [Vec3; 2],
    lobes: [[Vec3; 3]; 2],
}

/// A row belongs to a side of a two-sided node when its normal is within 60° of the side's
/// direction (|n · axis| ≥ 0.5): the test that ends the search early in the nodes that are not.
const SIDE_COS: f32 = 0.5;

/// What a cut traversal reads of a node, packed in two cache lines (a node's children are
/// contiguous, so a refined node's children are one run of memory): the first line decides
/// culling, the bounding-sphere test and refinement; the second holds the exact-lobe area
/// and the luminous intensity Y(I(ω)) that the visibility descent weighs children by,
/// evaluated as [`LightTree::intensity`] evaluates I(ω).
#[derive(Clone, Copy, Debug)]
#[repr(C, align(64))]
struct LightNode {
    sphere: Sphere,
    cone: Cone,
    /// The power-weighted centroid: where the cluster is seen from.
    centroid: Vec3,
    /// The largest VSL radius of the node's VPLs.
    vsl_radius: f32,
    first_child: u32,
    child_count: u8,
    /// [`SINGLE`], [`DELTA`], [`SPOT`].
    flags: u8,
    /// Σ Y(Φ_s)/π n_s: the exact intensity where the cone is wholly on one side of ω.
    y_lobe: Vec3,
    /// Y of the order-2 SH of I(ω) (zero for other orders, which take the general path).
    y_sh: [f32; 9],
    /// Σ a_s n_s: the exact A(ω) where the cone is wholly above ω's horizon.
    area_lobe: Vec3,
    /// max over the node's VPLs y of axis · (centroid − y) (axis: the cone's; ∞ for a cone of
    /// 90° or more): how far below the centroid's plane the VPLs reach, for [`LightTree::grazes`].
    plane_depth: f32,
}

const _: () = assert!(std::mem::size_of::<LightNode>() == 128);

/// The node holds one row (evaluated exactly, never as a cluster).
const SINGLE: u8 = 1;
/// The node holds a point or spot light: its cone bounds only its VPLs.
const DELTA: u8 = 2;
/// The node holds a spot light: never a cluster.
const SPOT: u8 = 4;
/// The node holds direct light (an emitter VPL, a point or spot light).
const DIRECT: u8 = 8;
/// The node's VPLs face two opposite ways ([`Sides`]).
const TWO_SIDED: u8 = 16;

/// A node's sums that an accepted cluster and the power draws read.
#[derive(Clone, Copy, Debug, Default)]
struct NodeSums {
    power: Rgb,
    /// Σ I of the node's point lights (W/sr, every direction).
    iso: Rgb,
    /// Σ Φ_s/π n_s per colour: the exact I(ω) where the cone is on one side of ω's horizon.
    lobes: [Vec3; 3],
    /// The smallest VSL radius of the node's VPLs (∞ without VPLs): bounds G (`error=E`).
    vsl_radius_min: f32,
}

/// The four SH sets of a node's row: A(ω), then I(ω) per colour.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[repr(usize)]
pub enum ShSet {
    Area = 0,
    Red = 1,
    Green = 2,
    Blue = 3,
}
const SH_SETS: usize = 4;

/// How a node's lobes toward ω are evaluated: [`LightTree::lobe`].
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Lobe {
    /// Every normal of the cone faces ω: the lobe vectors' projection is exact.
    Exact,
    /// Every normal faces away from ω: exactly 0.
    Zero,
    /// A two-sided node: each side's lobe where ω is above all of that side's normals
    /// (`true`), nothing where below (`false`).
    Sides([bool; 2]),
    /// The cone crosses ω's horizon (or `exact_lobes` is off): the SH.
    Sh,
}

/// The emitter cosine below which [`LightTree::grazes`] drops a node, and its allowance for
/// rounding in ulps of the coordinates.
const GRAZING: f32 = 1e-6;
const PLANE_ROUNDING: f32 = 4.0 * f32::EPSILON;

/// What a node bounds and sums, with union: computed for every node bottom-up and then
/// split into [`LightNode`] and [`NodeSums`].
#[derive(Clone, Copy, Debug, Default)]
struct LightBounds {
    power: Rgb,
    /// Σ Y(Φ) and Σ Y(Φ) y over the members (f64): the power-weighted centroid.
    weight: f64,
    weighted: DVec3,
    cone: Cone,
    /// VPL members (not point or spot lights): the cone's weight in a union.
    vpls: u32,
    vsl_radius: f32,
    vsl_radius_min: f32,
    area_lobe: Vec3,
    lobes: [Vec3; 3],
    iso: Rgb,
    deltas: u32,
    spots: u32,
    /// Members that are direct light (emitter VPLs, point and spot lights).
    direct: u32,
}

impl LightBounds {
    /// The bounds of the tree-order rows `r` (point and spot lights among them by `delta_at`,
    /// emitter VPLs by `emitter`).
    fn of_rows<'a>(v: &VplSet, r: Range<usize>, delta_at: impl Fn(usize) -> Option<&'a DeltaLight>, emitter: impl Fn(usize) -> bool) -> LightBounds {
        let mut b = LightBounds { vsl_radius_min: f32::INFINITY, ..LightBounds::default() };
        for s in r.clone() {
            b.direct += emitter(s) as u32;
            let y = luminance(v.power[s]).max(0.0) as f64;
            b.power += v.power[s];
            b.weight += y;
            b.weighted += v.position[s].as_dvec3() * y;
            b.vsl_radius = b.vsl_radius.max(v.radius[s]);
            if let Some(d) = delta_at(s) {
                // Flux and position only: no area, no Lambertian lobe.
                b.deltas += 1;
                b.direct += 1;
                match d.spot {
                    None => b.iso += d.intensity,
                    Some(_) => b.spots += 1,
                }
                continue;
            }
            b.vpls += 1;
            b.vsl_radius_min = b.vsl_radius_min.min(v.radius[s]);
            b.area_lobe += v.normal[s] * v.area[s];
            for c in 0..3 {
                b.lobes[c] += v.normal[s] * (v.power[s][c] * FRAC_1_PI);
            }
        }
        b.cone = Cone::of(r.filter(|&s| delta_at(s).is_none()).map(|s| v.normal[s]));
        b
    }

    /// The bounds of the union of `parts` (a node's children).
    fn union(parts: &[LightBounds]) -> LightBounds {
        let mut b = LightBounds { vsl_radius_min: f32::INFINITY, ..LightBounds::default() };
        let mut cones = [(Cone::ALL, 0.0f32); 8];
        let mut n_cones = 0;
        for p in parts {
            b.power += p.power;
            b.weight += p.weight;
            b.weighted += p.weighted;
            b.vsl_radius = b.vsl_radius.max(p.vsl_radius);
            b.vsl_radius_min = b.vsl_radius_min.min(p.vsl_radius_min);
            b.area_lobe += p.area_lobe;
            for c in 0..3 {
                b.lobes[c] += p.lobes[c];
            }
            b.iso += p.iso;
            (b.vpls, b.deltas, b.spots, b.direct) = (b.vpls + p.vpls, b.deltas + p.deltas, b.spots + p.spots, b.direct + p.direct);
            // A child of lights only has no normals to bound.
            if p.vpls > 0 {
                cones[n_cones] = (p.cone, p.vpls as f32);
                n_cones += 1;
            }
        }
        b.cone = if n_cones > 0 { Cone::union(&cones[..n_cones]) } else { Cone::ALL };
        b
    }

    /// The power-weighted centroid (`fallback`, the sphere's centre, where the power is 0).
    fn centroid(&self, fallback: Vec3) -> Vec3 {
        if self.weight > 0.0 { (self.weighted / self.weight).as_vec3() } else { fallback }
    }
}

impl LightTree<'static> {
    /// Builds the tree over a tree-order copy of `vpls` and the point and spot lights
    /// `deltas` (see the module notes), whose rows are appended to the copy (non-finite
    /// positions are left out, see `Octree`).
    pub fn build(vpls: &VplSet, direct: DirectLights, params: LightTreeParams) -> LightTree<'static> {
        let deltas = direct.deltas;
        let with_rows;
        let all = if deltas.is_empty() {
            vpls
        } else {
            let mut v = vpls.clone();
            append_delta_rows(&mut v, deltas);
            with_rows = v;
            &with_rows
        };
        let octree = Octree::build(&all.position, params.leafsize);
        let (delta_rows, deltas) = delta_rows(&octree, vpls.len(), deltas);
        let first_emitter = vpls.len() - direct.emitters.min(vpls.len());
        let ordered = all.gather(octree.order());
        LightTree::from_ordered(params, octree, Cow::Owned(ordered), delta_rows, deltas, first_emitter..vpls.len())
    }
}

/// Appends a row for each point or spot light to `v` (position, flux; normal, radius and area
/// 0: inert in every Lambertian sum).
fn append_delta_rows(v: &mut VplSet, deltas: &[DeltaLight]) {
    for d in deltas {
        v.push(Vpl { position: d.position, normal: Vec3::ZERO, power: d.flux, radius: 0.0, area: 0.0 });
    }
}

/// The tree-order rows of the lights `deltas` appended after `nv` VPLs, and the lights in
/// that order.
fn delta_rows(octree: &Octree, nv: usize, deltas: &[DeltaLight]) -> (Vec<u32>, Vec<DeltaLight>) {
    if deltas.is_empty() {
        return (Vec::new(), Vec::new());
    }
    octree.order().iter().enumerate().filter(|(_, &o)| o as usize >= nv).map(|(k, &o)| (k as u32, deltas[o as usize - nv])).unzip()
}

impl<'v> LightTree<'v> {
    /// [`LightTree::build`] without the copy: the point and spot lights are appended to `vpls`
    /// as rows, and `vpls` is put into tree order (losing any non-finite position) before the
    /// node data are allocated; the tree borrows it, so a large set is held once. The same
    /// tree, bit for bit, as `build` of the original. [`LightTree::delta_rows`] says which rows
    /// to remove ([`VplSet::remove_rows`]) once the tree is dropped.
    pub fn build_in_place(vpls: &'v mut VplSet, direct: DirectLights, params: LightTreeParams) -> LightTree<'v> {
        let nv = vpls.len();
        append_delta_rows(vpls, direct.deltas);
        let octree = Octree::build(&vpls.position, params.leafsize);
        let (delta_rows, deltas) = delta_rows(&octree, nv, direct.deltas);
        *vpls = vpls.gather(octree.order());
        LightTree::from_ordered(params, octree, Cow::Borrowed(&*vpls), delta_rows, deltas, nv - direct.emitters.min(nv)..nv)
    }

    /// The node data over `vpls`, already in `octree`'s order (with the point and spot
    /// lights at tree-order rows `delta_rows`, and the emitter VPLs those whose index before
    /// the reordering lies in `emitters`).
    fn from_ordered(params: LightTreeParams, octree: Octree, vpls: Cow<'v, VplSet>, delta_rows: Vec<u32>, deltas: Vec<DeltaLight>, emitters: Range<usize>) -> LightTree<'v> {
        assert!(params.sh_order <= sh::MAX_ORDER && params.leafsize >= 1);
        let mut t = LightTree { params, octree, vpls, nodes: Vec::new(), sums: Vec::new(), sh: Vec::new(), delta_rows, deltas, two_sided: Vec::new(), side_index: Vec::new() };
        let order = t.octree.order();
        let emitter = |s: usize| emitters.contains(&(order[s] as usize));
        let bounds = t.octree.fold_up_values(|id| LightBounds::of_rows(&t.vpls, t.octree.node(id).range(), |s| t.delta_at(s), emitter), |_, ch| LightBounds::union(ch));
        t.sh = t.sh_sums();
        let mut nodes: Vec<LightNode> = (0..t.octree.num_nodes()).into_par_iter().with_min_len(256).map(|i| t.node_record(i, &bounds[i])).collect();
        if params.exact_lobes {
            let sides: Vec<(u32, Sides)> = (0..nodes.len()).into_par_iter().with_min_len(256).filter_map(|i| t.sides(i as u32, &bounds[i]).map(|d| (i as u32, d))).collect();
            if !sides.is_empty() {
                t.side_index = vec![u32::MAX; nodes.len()];
                for (k, &(i, _)) in sides.iter().enumerate() {
                    nodes[i as usize].flags |= TWO_SIDED;
                    t.side_index[i as usize] = k as u32;
                }
                t.two_sided = sides.into_iter().map(|e| e.1).collect();
            }
        }
        t.sums = bounds.iter().map(|b| NodeSums { power: b.power, iso: b.iso, lobes: b.lobes, vsl_radius_min: b.vsl_radius_min }).collect();
        t.nodes = nodes;
        t
    }

    /// Every node's SH sets bottom-up: a leaf's are the sums of its VPLs' clamped-cosine
    /// lobes (windowed), a parent's the sums of its children's.
    fn sh_sums(&self) -> Vec<f32> {
        let (order, window) = (self.params.sh_order, self.params.window);
        let nc = sh::num_coeffs(order);
        let mut out = vec![0.0f32; self.octree.num_nodes() * SH_SETS * nc];
        let v = &self.vpls;
        self.octree.fold_up(
            &mut out,
            SH_SETS * nc,
            |id, slot| {
                let mut lobe = [0.0f32; sh::MAX_COEFFS];
                for s in self.octree.node(id).range().filter(|&s| self.delta_at(s).is_none()) {
                    sh::clamped_cosine(order, v.normal[s], &mut lobe);
                    let w = [v.area[s], v.power[s].x * FRAC_1_PI, v.power[s].y * FRAC_1_PI, v.power[s].z * FRAC_1_PI];
                    for (k, wk) in w.iter().enumerate() {
                        for i in 0..nc {
                            slot[k * nc + i] += wk * lobe[i];
                        }
                    }
                }
                for set in slot.chunks_mut(nc) {
                    sh::apply_window(order, window, set);
                }
            },
            |_, children, slot| {
                for c in children.chunks(slot.len()) {
                    for (o, x) in slot.iter_mut().zip(c) {
                        *o += x;
                    }
                }
            },
        );
        out
    }

    /// The record a cut reads of node `i`, from its bounds.
    fn node_record(&self, i: usize, b: &LightBounds) -> LightNode {
        let node = self.octree.node(i as u32);
        let sphere = self.octree.spheres()[i];
        let centroid = b.centroid(sphere.center);
        let lum = |k: usize| luminance(Rgb::new(b.lobes[0][k], b.lobes[1][k], b.lobes[2][k]));
        let mut y_sh = [0.0f32; 9];
        if self.params.sh_order == 2 {
            let (r, g, bl) = (self.sh_set(i as u32, ShSet::Red), self.sh_set(i as u32, ShSet::Green), self.sh_set(i as u32, ShSet::Blue));
            for (k, y) in y_sh.iter_mut().enumerate() {
                *y = luminance(Rgb::new(r[k], g[k], bl[k]));
            }
        }
        let flags = (if node.len() == 1 { SINGLE } else { 0 }) | (if b.deltas > 0 { DELTA } else { 0 }) | (if b.spots > 0 { SPOT } else { 0 }) | (if b.direct > 0 { DIRECT } else { 0 });
        LightNode {
            sphere,
            cone: b.cone,
            centroid,
            vsl_radius: b.vsl_radius,
            first_child: node.first_child,
            child_count: node.child_count,
            flags,
            y_lobe: Vec3::new(lum(0), lum(1), lum(2)),
            y_sh,
            area_lobe: b.area_lobe,
            plane_depth: self.plane_depth(node.range(), centroid, b.cone),
        }
    }

    /// The two sides of node `i` (bounds `b`) when its VPLs face two opposite ways, each side
    /// within a cone narrower than 90°; `None` otherwise (found early in most nodes: the first
    /// normal that is neither side's).
    fn sides(&self, i: u32, b: &LightBounds) -> Option<Sides> {
        if b.cone.theta < 0.5 * PI || b.vpls < 2 || b.spots > 0 {
            return None;
        }
        let v = &self.vpls;
        let rows = || self.rows(i).filter(|&s| self.delta_at(s).is_none() && v.normal[s] != Vec3::ZERO);
        let axis = v.normal[rows().next()?];
        let mut d = Sides { cones: [Cone::ALL; 2], area: [Vec3::ZERO; 2], lobes: [[Vec3::ZERO; 3]; 2] };
        let mut count = [0u32; 2];
        for s in rows() {
            let c = v.normal[s].dot(axis);
            if c.abs() < SIDE_COS {
                return None;
            }
            let k = (c < 0.0) as usize;
            count[k] += 1;
            d.area[k] += v.normal[s] * v.area[s];
            for c in 0..3 {
                d.lobes[k][c] += v.normal[s] * (v.power[s][c] * FRAC_1_PI);
            }
        }
        if count.contains(&0) {
            return None;
        }
        for k in 0..2 {
            d.cones[k] = Cone::of(rows().filter(|&s| (v.normal[s].dot(axis) < 0.0) == (k == 1)).map(|s| v.normal[s]));
        }
        if d.cones.iter().any(|c| c.theta >= 0.5 * PI) {
            return None;
        }
        Some(d)
    }

    /// The sides of a node flagged [`TWO_SIDED`].
    fn sides_of(&self, n: u32) -> &Sides {
        &self.two_sided[self.side_index[n as usize] as usize]
    }

    /// max over the VPL rows `r` of axis · (centroid − y): how far below the centroid's plane
    /// (normal: the cone's axis) the node's VPLs reach.
    fn plane_depth(&self, r: Range<usize>, centroid: Vec3, cone: Cone) -> f32 {
        if cone.theta >= 0.5 * PI {
            return f32::INFINITY;
        }
        let v = &self.vpls;
        r.filter(|&s| self.delta_at(s).is_none()).map(|s| cone.axis.dot(centroid - v.position[s])).fold(f32::NEG_INFINITY, f32::max)
    }

    /// True if every VPL of node `n` sees every receiver in the box `bc ± half` at most [`GRAZING`]
    /// above its own tangent plane (or from behind it): what the node adds there is at most
    /// that cosine of a head-on VPL's, where the exact sum's own terms are rounding. Catches
    /// what the cone-and-sphere test cannot: receivers in the plane of a flat cluster (their
    /// own wall), whose emitter cosines are all 0. A point is the box `x ± 0`.
    #[inline]
    pub fn grazes(&self, n: u32, bc: Vec3, half: Vec3) -> bool {
        let c = &self.nodes[n as usize];
        let (s, h) = (c.sphere, half.length());
        let gap = (bc - s.center).length() - s.radius - h;
        if !(gap > 0.0) || !c.plane_depth.is_finite() {
            return false;
        }
        // For each VPL y (normal m within θ of the axis a) and receiver x in the box:
        // m·(x − y) ≤ a·(x − y) + |m − a| |x − y|, with a·(x − y) ≤ a·(bc − centroid) + |a|·half
        // + plane_depth and |x − y| ≤ gap + 2 (r + |half|); and |x − y| ≥ gap.
        let a = c.cone.axis;
        let spread = 2.0 * (0.5 * c.cone.theta).sin() * (gap + 2.0 * (s.radius + h));
        // The slack absorbs the positions' rounding (a receiver on the cluster's own plane is
        // off it by a few ulps of its coordinates).
        let slack = PLANE_ROUNDING * bc.abs().max(c.centroid.abs()).max_element();
        a.dot(bc - c.centroid) + a.abs().dot(half) + c.plane_depth + spread <= slack + GRAZING * gap
    }

    /// The point or spot light at tree-order row `s`, if it is one.
    #[inline]
    pub fn delta_at(&self, s: usize) -> Option<&DeltaLight> {
        if self.delta_rows.is_empty() {
            return None;
        }
        self.delta_rows.binary_search(&(s as u32)).ok().map(|k| &self.deltas[k])
    }
    /// The tree-order rows that are point or spot lights, ascending.
    pub fn delta_rows(&self) -> &[u32] {
        &self.delta_rows
    }
    /// True if node `n` holds a point or spot light (its normal cone bounds only its VPLs).
    #[inline]
    pub fn has_delta(&self, n: u32) -> bool {
        self.nodes[n as usize].flags & DELTA != 0
    }
    /// True if node `n` holds a spot light: it must not be accepted as a cluster (no SH
    /// lobe represents a spot's falloff).
    #[inline]
    pub fn has_spot(&self, n: u32) -> bool {
        self.nodes[n as usize].flags & SPOT != 0
    }
    /// True if node `n` holds direct light: an emitter VPL, a point or a spot light
    /// ([`DirectLights`]).
    #[inline]
    pub fn has_direct(&self, n: u32) -> bool {
        self.nodes[n as usize].flags & DIRECT != 0
    }
    /// True if node `n` holds a single row.
    #[inline]
    pub fn is_single(&self, n: u32) -> bool {
        self.nodes[n as usize].flags & SINGLE != 0
    }
    /// Σ I of node `n`'s point lights (isotropic, W/sr).
    #[inline]
    pub fn iso(&self, n: u32) -> Rgb {
        self.sums[n as usize].iso
    }
    /// The total power of node `n` (VPLs and point and spot lights).
    #[inline]
    pub fn power(&self, n: u32) -> Rgb {
        self.sums[n as usize].power
    }

    pub fn root(&self) -> Option<u32> {
        self.octree.root()
    }
    #[inline]
    pub fn sphere(&self, n: u32) -> Sphere {
        self.nodes[n as usize].sphere
    }
    /// The power-weighted centroid of node `n`: where the cluster is seen from.
    #[inline]
    pub fn centroid(&self, n: u32) -> Vec3 {
        self.nodes[n as usize].centroid
    }
    /// The bounding cone of node `n`'s VPL normals.
    #[inline]
    pub fn cone(&self, n: u32) -> Cone {
        self.nodes[n as usize].cone
    }
    /// The largest VSL radius of node `n`'s VPLs.
    #[inline]
    pub fn vsl_radius(&self, n: u32) -> f32 {
        self.nodes[n as usize].vsl_radius
    }
    /// The smallest VSL radius of node `n`'s VPLs (∞ for a node of point and spot lights).
    #[inline]
    pub fn vsl_radius_min(&self, n: u32) -> f32 {
        self.sums[n as usize].vsl_radius_min
    }
    /// The children of node `n` (empty for a leaf).
    #[inline]
    pub fn children(&self, n: u32) -> Range<u32> {
        let c = &self.nodes[n as usize];
        c.first_child..c.first_child + c.child_count as u32
    }
    /// The tree-order rows of `vpls` that node `n` holds.
    #[inline]
    pub fn rows(&self, n: u32) -> Range<usize> {
        self.octree.node(n).range()
    }
    /// The depth of node `n` (root 0).
    #[inline]
    pub fn depth(&self, n: u32) -> u32 {
        self.octree.node(n).depth as u32
    }
    /// Every SH set of node `n`, in [`ShSet`] order.
    pub fn sh_row(&self, n: u32) -> &[f32] {
        let w = SH_SETS * sh::num_coeffs(self.params.sh_order);
        &self.sh[n as usize * w..(n as usize + 1) * w]
    }
    /// SH set `set` of node `n` (`num_coeffs(order)` coefficients).
    pub fn sh_set(&self, n: u32, set: ShSet) -> &[f32] {
        let nc = sh::num_coeffs(self.params.sh_order);
        let at = (n as usize * SH_SETS + set as usize) * nc;
        &self.sh[at..at + nc]
    }

    /// How node `n`'s lobes toward the unit direction `w` are evaluated: the one lookup
    /// order of A(ω), I(ω) and the descent's weights.
    #[inline]
    fn lobe(&self, n: u32, w: Vec3) -> Lobe {
        self.lobe_with(n, w, true)
    }

    /// Whether node `n`'s intensity toward `w` is its SH (its cone crosses ω's horizon and no
    /// exact lobe applies): an approximation whose error has one sign near the horizon.
    #[inline]
    pub fn sh_toward(&self, n: u32, w: Vec3) -> bool {
        matches!(self.lobe(n, w), Lobe::Sh)
    }

    /// [`LightTree::lobe`], with a two-sided node's sides (`sides`) or without (its SH where the
    /// cone crosses ω's horizon: the descent's weights, which choose a shadow ray's VPL and not
    /// the value, and read nothing outside the node's record).
    #[inline]
    fn lobe_with(&self, n: u32, w: Vec3, sides: bool) -> Lobe {
        let c = &self.nodes[n as usize];
        if self.params.exact_lobes {
            if c.cone.all_above(w) {
                return Lobe::Exact;
            }
            if c.cone.all_below(w) {
                return Lobe::Zero;
            }
            if sides && c.flags & TWO_SIDED != 0 {
                let d = self.sides_of(n);
                let side = |k: usize| if d.cones[k].all_above(w) { Some(true) } else if d.cones[k].all_below(w) { Some(false) } else { None };
                if let (Some(a), Some(b)) = (side(0), side(1)) {
                    return Lobe::Sides([a, b]);
                }
            }
        }
        Lobe::Sh
    }

    /// Σ over the sides `on` of `f(side)`: a two-sided node's exact value.
    #[inline]
    fn on_sides<T: std::ops::Add<Output = T>>(&self, n: u32, on: [bool; 2], zero: T, f: impl Fn(&Sides, usize) -> T) -> T {
        let d = self.sides_of(n);
        (0..2).filter(|&k| on[k]).fold(zero, |a, k| a + f(d, k))
    }

    /// SH set `set` of node `n` toward the unit direction `w`.
    #[inline]
    fn sh_at(&self, n: u32, set: ShSet, w: Vec3) -> f32 {
        let c = self.sh_set(n, set);
        if self.params.sh_order == 2 {
            sh::dot9(&sh::eval_basis_order2(w), c.try_into().unwrap())
        } else {
            let mut b = [0.0f32; sh::MAX_COEFFS];
            sh::eval_basis(self.params.sh_order, w, &mut b);
            sh::dot(&b[..c.len()], c)
        }
    }

    /// SH sets [`ShSet::Red`], [`ShSet::Green`], [`ShSet::Blue`] of node `n` toward `w`.
    #[inline]
    fn sh_rgb(&self, n: u32, w: Vec3) -> Rgb {
        let set = |s| self.sh_set(n, s);
        let (r, g, b) = (set(ShSet::Red), set(ShSet::Green), set(ShSet::Blue));
        if self.params.sh_order == 2 {
            let y = sh::eval_basis_order2(w);
            let d = |c: &[f32]| sh::dot9(&y, c.try_into().unwrap());
            Rgb::new(d(r), d(g), d(b))
        } else {
            let mut y = [0.0f32; sh::MAX_COEFFS];
            sh::eval_basis(self.params.sh_order, w, &mut y);
            let y = &y[..r.len()];
            Rgb::new(sh::dot(y, r), sh::dot(y, g), sh::dot(y, b))
        }
    }

    /// A(ω) and I(ω) (RGB) of node `n` toward the unit direction `w` (leaving the cluster),
    /// clamped at 0 (SH ringing can go negative); I(ω) includes the point lights' `iso`
    /// (not a spot's falloff: see [`LightTree::has_spot`]).
    #[inline]
    pub fn area_and_intensity(&self, n: u32, w: Vec3) -> (f32, Rgb) {
        (self.area(n, w), self.intensity(n, w))
    }

    /// A(ω) of node `n`: what the εL test needs.
    #[inline]
    pub fn area(&self, n: u32, w: Vec3) -> f32 {
        let c = &self.nodes[n as usize];
        match self.lobe(n, w) {
            Lobe::Exact => c.area_lobe.dot(w).max(0.0),
            Lobe::Zero => 0.0,
            Lobe::Sides(on) => self.on_sides(n, on, 0.0, |d, k| d.area[k].dot(w).max(0.0)),
            Lobe::Sh => self.sh_at(n, ShSet::Area, w).max(0.0),
        }
    }

    /// I(ω) (RGB) of node `n`, the point lights' `iso` included.
    #[inline]
    pub fn intensity(&self, n: u32, w: Vec3) -> Rgb {
        self.vpl_intensity(n, w) + self.iso(n)
    }

    /// I(ω) of node `n`'s VPLs alone.
    #[inline]
    fn vpl_intensity(&self, n: u32, w: Vec3) -> Rgb {
        match self.lobe(n, w) {
            Lobe::Exact => {
                let l = &self.sums[n as usize].lobes;
                Rgb::new(l[0].dot(w), l[1].dot(w), l[2].dot(w)).max(Rgb::ZERO)
            }
            Lobe::Zero => Rgb::ZERO,
            Lobe::Sides(on) => self.on_sides(n, on, Rgb::ZERO, |d, k| Rgb::new(d.lobes[k][0].dot(w), d.lobes[k][1].dot(w), d.lobes[k][2].dot(w)).max(Rgb::ZERO)),
            Lobe::Sh => self.sh_rgb(n, w).max(Rgb::ZERO),
        }
    }

    /// The descent's weight of node `n` at receiver `x`: Y(I(ω))/d² from its centroid, clamped
    /// at 0 (Y(Φ) where x is the centroid). The receiver's cosine is left to the leaves: a
    /// bound of it per child cost more than it gained (MEASUREMENTS.md, "Emitter VPLs").
    #[inline]
    fn sampling_weight(&self, n: u32, x: Vec3) -> f32 {
        let c = &self.nodes[n as usize];
        let d = x - c.centroid;
        let d2 = d.length_squared();
        if !(d2 > 0.0) {
            return luminance(self.power(n));
        }
        let w = d / d2.sqrt();
        let y = match self.lobe_with(n, w, false) {
            Lobe::Exact => c.y_lobe.dot(w),
            Lobe::Zero => 0.0,
            Lobe::Sides(_) => unreachable!("lobe_with without sides"),
            Lobe::Sh if self.params.sh_order == 2 => sh::dot9(&sh::eval_basis_order2(w), &c.y_sh),
            Lobe::Sh => luminance(self.vpl_intensity(n, w)),
        };
        // Only a node holding point lights has an isotropic term (and reads its sums for it).
        let iso = if c.flags & DELTA != 0 { luminance(self.iso(n)) } else { 0.0 };
        (iso + y).max(0.0) / d2
    }

    /// A VPL of node `n` drawn in proportion to its power (luminance), descending the tree
    /// with the random stream `r`: the end point of a cluster's stochastic shadow ray.
    pub fn sample_vpl(&self, mut n: u32, r: &mut Rng) -> usize {
        loop {
            let ch = self.children(n);
            if ch.is_empty() {
                let range = self.rows(n);
                return pick(range.clone().map(|s| luminance(self.vpls.power[s])), r.f32()).map_or(range.start, |k| range.start + k);
            }
            let k = pick(ch.clone().map(|c| luminance(self.power(c))), r.f32()).unwrap_or(0);
            n = ch.start + k as u32;
        }
    }

    /// A VPL of node `n` drawn in proportion to its estimated contribution at a receiver at
    /// `x` with normal `nx`: each level chooses a child by Y(I_c(ω))/d² from the child's
    /// centroid (one packed record a child, luminance only), the leaf a VPL by
    /// Y(Φ_s) ⟨n_s, ω⟩⁺ ⟨n_x, −ω⟩⁺/d². The end point of a cluster's stochastic shadow ray:
    /// weighting by contribution, not power, keeps VPLs that face away from x, or lie below
    /// x's horizon (behind x's own surface, so their rays are blocked there), from deciding
    /// the cluster's visibility. A leaf whose VPLs all weigh 0 (reached through its estimate,
    /// which knows nothing of x's normal) sends the descent back to draw among its parent's
    /// other children; after [`DESCENT_DEAD_ENDS`] such leaves, or if no VPL of `n` weighs
    /// more than 0, power decides.
    pub fn sample_vpl_toward(&self, n: u32, x: Vec3, nx: Vec3, r: &mut Rng) -> usize {
        let mut dead_ends = 0;
        self.descend(n, x, nx, r, &mut dead_ends).unwrap_or_else(|| self.sample_vpl(n, r))
    }

    /// One (backtracking) descent of [`LightTree::sample_vpl_toward`] below `n`: `None` if
    /// every leaf tried weighs 0 or the dead-end budget is spent.
    fn descend(&self, n: u32, x: Vec3, nx: Vec3, r: &mut Rng, dead_ends: &mut u32) -> Option<usize> {
        let ch = self.children(n);
        if ch.is_empty() {
            let v = &self.vpls;
            let range = self.rows(n);
            // π Y(I(ω))/d² ⟨n_x, −ω⟩⁺: Y(Φ_s) ⟨n_s, ω⟩⁺ ⟨n_x, −ω⟩⁺/d² for a VPL.
            let weight = |s: usize| {
                let d = x - v.position[s];
                let d2 = d.length_squared();
                if !(d2 > 0.0) {
                    return 0.0;
                }
                let w = d / d2.sqrt();
                let cos_x = (-nx.dot(w)).max(0.0);
                match self.delta_at(s) {
                    Some(l) => PI * luminance(l.intensity_toward(w)) * cos_x / d2,
                    None => luminance(v.power[s]) * v.normal[s].dot(w).max(0.0) * cos_x / d2,
                }
            };
            // On the stack for the usual leaf sizes: the descent runs once per shadow ray.
            let mut buf = [0.0f32; 16];
            let mut heap = Vec::new();
            let w: &mut [f32] = if range.len() <= buf.len() {
                &mut buf[..range.len()]
            } else {
                heap.resize(range.len(), 0.0);
                &mut heap
            };
            for (wi, s) in w.iter_mut().zip(range.clone()) {
                *wi = weight(s);
            }
            if !w.iter().any(|&x| x > 0.0) {
                *dead_ends += 1;
                return None;
            }
            return Some(range.start + pick(w.iter().copied(), r.f32()).unwrap_or(0));
        }
        let mut w = [0.0f32; 8];
        let w = &mut w[..ch.len()];
        for (wi, c) in w.iter_mut().zip(ch.clone()) {
            *wi = self.sampling_weight(c, x);
        }
        if !w.iter().any(|&x| x > 0.0) {
            for (wi, c) in w.iter_mut().zip(ch.clone()) {
                *wi = luminance(self.power(c));
            }
        }
        while *dead_ends < DESCENT_DEAD_ENDS && w.iter().any(|&x| x > 0.0) {
            let k = pick(w.iter().copied(), r.f32()).unwrap_or(0);
            if let Some(s) = self.descend(ch.start + k as u32, x, nx, r, dead_ends) {
                return Some(s);
            }
            w[k] = 0.0;
        }
        None
    }

    /// Bytes of the tree: octree, per-node data and, when it holds a copy
    /// ([`LightTree::build`]), its VPLs in tree order. Built in place, the VPLs are the
    /// caller's set and not counted here.
    pub fn bytes(&self) -> u64 {
        let n = self.octree.num_nodes() as u64;
        let per_node = (std::mem::size_of::<LightNode>() + std::mem::size_of::<NodeSums>() + SH_SETS * sh::num_coeffs(self.params.sh_order) * 4) as u64;
        let copy = match &self.vpls {
            Cow::Owned(v) => v.len() as u64 * crate::vpl::VPL_BYTES as u64,
            Cow::Borrowed(_) => 0,
        };
        let deltas = (self.delta_rows.len() * 4 + self.deltas.len() * std::mem::size_of::<DeltaLight>()) as u64;
        let sides = (self.two_sided.len() * std::mem::size_of::<Sides>() + self.side_index.len() * 4) as u64;
        self.octree.stats().bytes as u64 + n * per_node + copy + deltas + sides
    }

    /// How many nodes are two-sided ([`Sides`]).
    pub fn two_sided_nodes(&self) -> usize {
        self.two_sided.len()
    }
}

/// Leaves whose VPLs all weigh 0 that one descent of [`LightTree::sample_vpl_toward`] may
/// meet before power decides: bounds its cost where a cluster's estimate is above 0 but
/// none of its VPLs reach the receiver.
pub const DESCENT_DEAD_ENDS: u32 = 8;

/// The index drawn from non-negative weights by `u` in [0, 1) (uniform if all are 0); `None`
/// for no weights.
fn pick(w: impl Iterator<Item = f32> + Clone, u: f32) -> Option<usize> {
    let (total, n) = w.clone().fold((0.0f32, 0usize), |(t, n), x| (t + x.max(0.0), n + 1));
    if n == 0 {
        return None;
    }
    if !(total > 0.0) {
        return Some(((u * n as f32) as usize).min(n - 1));
    }
    let target = u * total;
    let mut acc = 0.0;
    let mut last = 0;
    for (i, x) in w.enumerate() {
        let x = x.max(0.0);
        if x > 0.0 {
            last = i;
        }
        acc += x;
        if target < acc {
            return Some(i);
        }
    }
    Some(last)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::vpl::Vpl;

    fn random_vpls(n: usize, seed: u64) -> VplSet {
        (0..n)
            .map(|i| {
                let mut r = Rng::new(seed, i as u64);
                let p = Vec3::new(r.f32(), r.f32(), r.f32()) * 10.0;
                let nrm = Vec3::new(r.f32() - 0.5, r.f32() - 0.5, r.f32() - 0.5).normalize_or(Vec3::Z);
                Vpl { position: p, normal: nrm, power: Rgb::new(r.f32(), r.f32(), r.f32()), radius: 0.1 * r.f32(), area: 0.01 + r.f32() }
            })
            .collect()
    }

    #[test]
    fn node_sums_equal_the_vpl_sets() {
        let v = random_vpls(5000, 1);
        let t = LightTree::build(&v, DirectLights::default(), LightTreeParams::default());
        let root = t.root().unwrap();
        let tp = v.total_power();
        let p = t.power(root);
        for c in 0..3 {
            // f32 sums of 5000 values in two orders: 1e-4 relative.
            assert!((p[c] as f64 - tp[c]).abs() <= 1e-4 * tp[c], "{p:?} vs {tp:?}");
        }
        // The mean of A(ω) over the sphere, c_00 · Y_00, is Σ a_s / 4 (a one-sided flat
        // piece's projected area averages a/4 over all directions).
        let a00 = t.sh_set(root, ShSet::Area)[0] * sh::eval_basis_order2(Vec3::Z)[0];
        let total_area = v.total_area() as f32;
        assert!((a00 - total_area / 4.0).abs() <= 1e-3 * total_area, "{a00} vs {}", total_area / 4.0);
        // Every node: spheres hold their VPLs, cones their normals, VSL radius the max.
        for id in 0..t.octree.num_nodes() as u32 {
            let node = t.octree.node(id);
            let s = t.sphere(id);
            for k in node.range() {
                assert!((t.vpls.position[k] - s.center).length() <= s.radius * (1.0 + 1e-5) + 1e-6);
                assert!(super::super::cone::angle(t.cone(id).axis, t.vpls.normal[k]) <= t.cone(id).theta + 1e-4);
                assert!(t.vpls.radius[k] <= t.vsl_radius(id));
            }
        }
        // The VPLs in tree order are a permutation of the input.
        assert_eq!(t.vpls.len(), v.len());
    }

    #[test]
    fn the_descent_rarely_ends_below_the_receivers_horizon_when_light_is_above_it() {
        // VPLs facing +y on the plane y = 0, spread over x in [-1, 1]; a receiver at the
        // origin's side, x = 0, y = 0.1, with its normal +x: half the VPLs (x < 0) are behind
        // it, and clusters beside it straddle its horizon: the adversarial case, where the
        // dead-end budget is often spent and power decides. Drawn by power, half the draws
        // end behind it; the receiver-aware descent must stay below 60% of that (the counts
        // measured, and what a larger dead-end budget costs: MEASUREMENTS.md, "Emitter VPLs").
        let v: VplSet = (0..400)
            .map(|i| {
                let mut r = Rng::new(31, i);
                let p = Vec3::new(2.0 * r.f32() - 1.0, -0.05 * r.f32(), 2.0 * r.f32() - 1.0);
                Vpl { position: p, normal: Vec3::Y, power: Rgb::ONE, radius: 0.0, area: 0.01 }
            })
            .collect();
        let t = LightTree::build(&v, DirectLights::default(), LightTreeParams::default());
        let root = t.root().unwrap();
        let (x, nx) = (Vec3::new(0.0, 0.1, 0.0), Vec3::X);
        let behind = (0..2000).filter(|&k| t.vpls.position[t.sample_vpl_toward(root, x, nx, &mut Rng::new(32, k))].x <= 0.0).count();
        let by_power = (0..2000).filter(|&k| t.vpls.position[t.sample_vpl(root, &mut Rng::new(32, k))].x <= 0.0).count();
        assert!(behind * 10 <= by_power * 6, "{behind} of 2,000 draws behind the receiver (by power: {by_power})");
        // Facing away from every VPL (normal +y, all of them below): power decides, no panic.
        let s = t.sample_vpl_toward(root, Vec3::new(0.0, 0.1, 0.0) + Vec3::Y, Vec3::Y, &mut Rng::new(33, 0));
        assert!(s < t.vpls.len());
    }

    /// VPLs on a plane (tilted, 500 units from the origin, so coordinates round as a real
    /// scene's do), some bent by up to 0.3 rad: `grazes` never drops a node holding a VPL
    /// that sees a receiver in the box more than GRAZING plus rounding above its plane
    /// (brute force over random nodes, boxes and receivers), and on the VPLs' own plane it
    /// drops nearly every flat node not overlapping the receiver.
    #[test]
    fn grazing_culls_a_receiver_on_the_vpls_own_plane_and_nothing_that_sees_it() {
        let n = Vec3::new(0.3, 1.0, -0.2).normalize();
        let (u, w) = n.any_orthonormal_pair();
        let origin = Vec3::new(500.0, 20.0, -300.0);
        let v: VplSet = (0..4000)
            .map(|i| {
                let mut r = Rng::new(41, i);
                let p = origin + u * (200.0 * r.f32() - 100.0) + w * (200.0 * r.f32() - 100.0);
                // A quarter of the VPLs (x > 550) bent: their nodes' cones are not flat.
                let m = if p.x > 550.0 { (n + 0.3 * r.f32() * u).normalize() } else { n };
                Vpl { position: p, normal: m, power: Rgb::ONE, radius: 0.0, area: 1.0 }
            })
            .collect();
        let t = LightTree::build(&v, DirectLights::default(), LightTreeParams::default());
        let nodes = t.octree.num_nodes() as u32;
        let mut r = Rng::new(42, 0);
        let mut culled = 0;
        for k in 0..20_000 {
            let id = (r.f32() * nodes as f32) as u32 % nodes;
            // A receiver box near the plane (at heights from -1 to 3), sometimes a point.
            let c = origin + u * (300.0 * r.f32() - 150.0) + w * (300.0 * r.f32() - 150.0) + n * (4.0 * r.f32() - 1.0);
            let half = if k % 2 == 0 { Vec3::ZERO } else { Vec3::new(r.f32(), r.f32(), r.f32()) * 2.0 };
            if !t.grazes(id, c, half) {
                continue;
            }
            culled += 1;
            for _ in 0..8 {
                let x = c + half * Vec3::new(2.0 * r.f32() - 1.0, 2.0 * r.f32() - 1.0, 2.0 * r.f32() - 1.0);
                for s in t.octree.node(id).range() {
                    let d = x - t.vpls.position[s];
                    let slack = PLANE_ROUNDING * x.abs().max(t.vpls.position[s].abs()).max_element();
                    // 4 × the slack: the node's centroid and depth round too.
                    assert!(t.vpls.normal[s].dot(d) <= GRAZING * d.length() + 4.0 * slack, "node {id}: VPL {s} sees {x} at cos {}", t.vpls.normal[s].dot(d) / d.length());
                }
            }
        }
        assert!(culled > 1000, "{culled} culled: the test exercises the bound");
        // A receiver on the plane, outside the bent quarter: every flat node whose sphere
        // keeps clear of it grazes (they add exactly nothing to the exact sum, up to rounding).
        let x = origin - u * 60.0 - w * 60.0;
        let (mut flat, mut dropped) = (0, 0);
        for id in 0..nodes {
            let s = t.sphere(id);
            if t.cone(id).theta == 0.0 && (x - s.center).length() > 1.01 * s.radius {
                flat += 1;
                dropped += t.grazes(id, x, Vec3::ZERO) as u32;
            }
        }
        assert!(flat > 100 && dropped * 100 >= flat * 95, "{dropped} of {flat} flat nodes dropped");
    }

    #[test]
    fn intensity_of_a_single_vpl_is_its_truncated_lobe() {
        let v: VplSet = [Vpl { position: Vec3::ZERO, normal: Vec3::Z, power: Rgb::new(3.0, 2.0, 1.0), radius: 0.0, area: 2.0 }].into_iter().collect();
        let t = LightTree::build(&v, DirectLights::default(), LightTreeParams { sh_order: 4, ..Default::default() });
        let (a, i) = t.area_and_intensity(0, Vec3::Z);
        // Order 4 at the axis: the truncated clamped-cosine series is 0.969 (sh tests), so
        // both are within 4% of the exact a·1 and Φ/π·1.
        assert!((a - 2.0).abs() < 0.04 * 2.0, "{a}");
        assert!((i.x - 3.0 * FRAC_1_PI).abs() < 0.04 * 3.0 * FRAC_1_PI);
        // Behind the VPL the exact lobe is 0 and the clamp keeps ringing from going negative.
        let (a, i) = t.area_and_intensity(0, -Vec3::Z);
        assert!((0.0..0.05).contains(&a) && i.min_element() >= 0.0);
    }

    #[test]
    fn point_lights_add_their_isotropic_intensity_exactly_and_spots_mark_their_nodes() {
        use crate::vpl::delta::{DeltaLight, SpotCone};
        let v = random_vpls(300, 6);
        let point = |p: Vec3, i: f32| DeltaLight { position: p, intensity: Rgb::splat(i), flux: Rgb::splat(4.0 * PI * i), spot: None };
        let deltas = vec![
            point(Vec3::new(1.0, 2.0, 3.0), 0.5),
            point(Vec3::new(9.0, 1.0, 4.0), 2.0),
            DeltaLight { position: Vec3::splat(5.0), intensity: Rgb::ONE, flux: Rgb::ONE, spot: Some(SpotCone { axis: -Vec3::Y, cos_total: 0.8, cos_start: 0.9 }) },
        ];
        for exact_lobes in [true, false] {
            let p = LightTreeParams { exact_lobes, ..Default::default() };
            let (plain, t) = (LightTree::build(&v, DirectLights::default(), p), LightTree::build(&v, DirectLights { emitters: 0, deltas: &deltas }, p));
            let root = t.root().unwrap();
            assert_eq!(t.vpls.len(), 303);
            assert!(t.has_spot(root) && t.has_delta(root) && t.iso(root) == Rgb::splat(2.5));
            // The VPLs' lobes are the same sums (the lights add no area and no lobe), and
            // I(ω) gains exactly Σ I of the point lights in every direction: an isotropic
            // intensity is SH order 0, kept as its own term so the hybrid path is exact too.
            let pr = plain.root().unwrap();
            for k in 0..50 {
                let mut r = Rng::new(11, k);
                let w = Vec3::new(r.f32() - 0.5, r.f32() - 0.5, r.f32() - 0.5).normalize();
                let ((a0, i0), (a1, i1)) = (plain.area_and_intensity(pr, w), t.area_and_intensity(root, w));
                // f32 sums of 300 lobes in two tree orders: 1e-4 relative.
                assert!((a0 - a1).abs() <= 1e-4 * a0.max(1.0), "{a0} vs {a1}");
                let want = i0 + Rgb::splat(2.5);
                assert!((i1 - want).abs().max_element() <= 1e-4 * want.max_element(), "{i1:?} vs {want:?}");
            }
            // Every node's counts: the spot's ancestors only are marked, the rows are found.
            let spot_row = (0..t.vpls.len()).find(|&s| t.delta_at(s).is_some_and(|d| d.spot.is_some())).unwrap();
            for id in 0..t.octree.num_nodes() as u32 {
                assert_eq!(t.has_spot(id), t.octree.node(id).range().contains(&spot_row));
            }
            assert_eq!((0..t.vpls.len()).filter(|&s| t.delta_at(s).is_some()).count(), 3);
        }
    }

    #[test]
    fn sampling_follows_power() {
        // Two VPLs far apart, power 1 and 3: the second is drawn ~3/4 of the time.
        let mut v = random_vpls(2, 2);
        v.position = vec![Vec3::ZERO, Vec3::splat(100.0)];
        v.power = vec![Rgb::ONE, Rgb::splat(3.0)];
        let t = LightTree::build(&v, DirectLights::default(), LightTreeParams { leafsize: 1, ..Default::default() });
        let hi = t.vpls.power.iter().position(|p| p.x == 3.0).unwrap();
        let n = 20_000;
        let hits = (0..n).filter(|&i| t.sample_vpl(0, &mut Rng::new(5, i)) == hi).count();
        // Binomial(20000, 0.75): sd 0.003; 0.015 is 5 sd.
        assert!((hits as f64 / n as f64 - 0.75).abs() < 0.015, "{hits}");
        assert_eq!(pick([0.0f32, 0.0].into_iter(), 0.9), Some(1));
        assert_eq!(pick(std::iter::empty::<f32>(), 0.5), None);
    }

    #[test]
    fn thread_count_does_not_change_the_tree() {
        let v = random_vpls(20_000, 3);
        let build = |n| rayon::ThreadPoolBuilder::new().num_threads(n).build().unwrap().install(|| LightTree::build(&v, DirectLights::default(), LightTreeParams::default()));
        let (a, b) = (build(1), build(3));
        assert_eq!(a.sh, b.sh);
        assert!((0..a.octree.num_nodes() as u32).all(|id| a.power(id) == b.power(id)));
        assert!((0..a.octree.num_nodes() as u32).all(|id| a.centroid(id) == b.centroid(id)));
        assert_eq!(a.vpls, b.vpls);
    }

    #[test]
    fn coincident_vpls_and_tiny_sets() {
        let mut v = random_vpls(10_000, 4);
        v.position.iter_mut().for_each(|p| *p = Vec3::splat(1.0));
        let t = LightTree::build(&v, DirectLights::default(), LightTreeParams::default());
        assert!(t.octree.stats().depth <= 6);
        assert!((0..t.octree.num_nodes() as u32).all(|id| t.power(id).is_finite()));
        assert!((0..t.octree.num_nodes() as u32).all(|id| (t.centroid(id) - Vec3::splat(1.0)).length() < 1e-5));
        let empty = LightTree::build(&VplSet::default(), DirectLights::default(), LightTreeParams::default());
        assert!(empty.root().is_none());
        let one = LightTree::build(&random_vpls(1, 5), DirectLights::default(), LightTreeParams::default());
        assert_eq!(one.octree.num_nodes(), 1);
    }
}
