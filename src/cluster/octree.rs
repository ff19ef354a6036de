//! Generic, parallel, deterministic point octree.
//!
//! Built for bicluster's two hierarchies (Jarabo et al. 2015, Section 4.1): the light tree T_L over
//! VPL positions and the shading tree T_E over camera shading points. The octree only knows points;
//! callers attach their own per-node data (SH lobes, power, normal cones, ...) as arrays indexed by
//! node id, computed with [`Octree::fold_up`] (bottom-up, level by level, in parallel): the one
//! bottom-up pass of both trees and of the octree's own boxes.
//!
//! # Construction
//! * The root cell is the bounding **cube** of all finite points: centred on their AABB, side = the
//!   AABB's longest extent (1 if all points coincide). Cells at cell level `l` are cubes of side
//!   `cube_size / 2^l`.
//! * Every point gets a 63-bit Morton code (21 bits per axis, quantised in the root cube, in f64).
//!   `(code, item index)` pairs are sorted, so the order is total and independent of threads.
//! * Top-down, level by level: a node with more than `leafsize` items splits its contiguous sorted
//!   range by the next 3-bit Morton digit (children found by `partition_point`); only non-empty
//!   octants become children, in octant order (`x<<2 | y<<1 | z`).
//! * **Coincident points / depth cap.** A node with more than `leafsize` items whose items all share
//!   one Morton code (always the case at the 21-level cap; also e.g. 10 k VPLs at one point) is split
//!   **by count**: its range is first re-sorted once by a *local* Morton code computed in the tight
//!   bounding cube of its own items (index as tie-break; pure index order if they truly coincide),
//!   then cut into `k = min(8, ceil(len / leafsize))` children of equal index ranges, recursively.
//!   Such children have [`NodeKind::CountSplit`] and the same cell as the parent. Hence every leaf
//!   holds `1..=leafsize` items, no node is empty, and a count-split subtree over `m` items has depth
//!   `ceil(log8(m / leafsize))` (+1 at most) — no infinite recursion and no node explosion.
//! * **Non-finite positions** (any NaN/±inf coordinate) are *not inserted*: they are listed, in
//!   increasing index order, in [`Octree::skipped`]; `order` contains only finite items. If no
//!   finite point remains the tree is empty. Nothing panics or hangs on such input.
//! * **Zero points** give an empty tree: no nodes, no levels, [`Octree::root`] is `None`.
//!   One point gives a single leaf root.
//!
//! # Layout
//! Nodes are stored in breadth-first order in one `Vec<Node>`, root at 0; the children of a node are
//! contiguous (`first_child .. first_child + child_count`) and lie in the next level; the children of
//! consecutive nodes of a level are consecutive. `levels()[d]` is the node-id range of depth `d`.
//! `order()[i]` is the original index of the item at tree position `i`; node `n` owns tree positions
//! `n.start .. n.end`, and the children's ranges partition the parent's range in order.
//!
//! # Per-node geometry
//! `aabbs()[n]`: the tight AABB of the node's items (exact f32 min/max). `spheres()[n]`: centre = the
//! AABB centre (rounded to f32), radius = the maximum distance from that centre to the node's items,
//! computed from the items in f64 and rounded *up* to f32 (so it contains every item; 0 for
//! coincident items). Cost: O(n · depth), parallel. (A radius beyond f32::MAX — only for finite
//! inputs of magnitude ~1e38 — becomes +inf; quantisation and AABBs stay finite.)
//!
//! # Determinism
//! All parallel reductions are exact (min/max) and all per-node work is a function of fixed data, so
//! the whole structure is bit-identical at any rayon thread count.
//!
//! # Memory
//! `size_of::<Node>() == 16`. Per node the tree stores `Node` (16) + parent (4) + `Sphere` (16) +
//! `Bounds3` (24) = [`BYTES_PER_NODE`] = 60 bytes, plus 4 bytes per item for `order`. Build temporaries: 16 bytes per item for
//! the sorted `(code, index)` keys, then 12 bytes per item for positions in tree order.

use crate::geometry::Bounds3;
use crate::morton::{self, digit, BITS as MORTON_BITS};
use glam::{DVec3, Vec3};
use rayon::prelude::*;
use std::ops::Range;

/// Marker for "no node" (the root's parent, a leaf's `first_child`).
pub const NONE: u32 = u32::MAX;
/// Bytes the tree holds per node: `Node`, parent, `Sphere`, `Bounds3`.
pub const BYTES_PER_NODE: u64 = (std::mem::size_of::<Node>() + 4 + std::mem::size_of::<Sphere>() + std::mem::size_of::<Bounds3>()) as u64;
/// Bytes the tree holds per item (`order`).
pub const BYTES_PER_ITEM: u64 = 4;

const GRID: f64 = (1u64 << MORTON_BITS) as f64;
/// Ranges longer than this are reduced with nested parallelism.
const PAR_RANGE: usize = 1 << 15;
const PAR_CHUNK: usize = 1 << 13;

/// How a node came to be.
#[repr(u8)]
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum NodeKind {
    /// An octant of its parent's cell (or the root): all its items lie in its cell.
    Spatial = 0,
    /// One of up to 8 equal index ranges of a parent whose items all share one Morton code. Its
    /// `level` (and cell) is its parent's.
    CountSplit = 1,
}

/// One octree node: 16 bytes.
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct Node {
    /// First tree position (index into [`Octree::order`]).
    pub start: u32,
    /// One past the last tree position; `start < end` always.
    pub end: u32,
    /// Id of the first child, [`NONE`] for a leaf.
    pub first_child: u32,
    /// Number of children (0 for a leaf, 1..=8 otherwise; >= 2 for count splits).
    pub child_count: u8,
    /// Depth in the tree (root 0); equals the index of its entry in [`Octree::levels`].
    pub depth: u8,
    /// Cell level: the node's cell is a cube of side `cube_size / 2^level`.
    pub level: u8,
    /// Spatial octant or count split.
    pub kind: NodeKind,
}

const _: () = assert!(std::mem::size_of::<Node>() == 16);

impl Node {
    /// Number of items.
    #[inline]
    pub fn len(&self) -> usize {
        (self.end - self.start) as usize
    }
    /// Never true for a stored node; present for API completeness.
    #[inline]
    pub fn is_empty(&self) -> bool {
        self.end == self.start
    }
    #[inline]
    pub fn is_leaf(&self) -> bool {
        self.child_count == 0
    }
    /// Tree positions `start..end` (index range into [`Octree::order`]).
    #[inline]
    pub fn range(&self) -> Range<usize> {
        self.start as usize..self.end as usize
    }
    /// Child node ids (empty for a leaf).
    #[inline]
    pub fn children(&self) -> Range<u32> {
        if self.child_count == 0 {
            0..0
        } else {
            self.first_child..self.first_child + self.child_count as u32
        }
    }
}

/// Bounding sphere: 16 bytes.
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Sphere {
    pub center: Vec3,
    pub radius: f32,
}

/// Summary statistics, see [`Octree::stats`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct OctreeStats {
    /// Items in the tree (finite positions).
    pub items: usize,
    /// Non-finite positions left out.
    pub skipped: usize,
    pub nodes: usize,
    pub leaves: usize,
    /// Maximum node depth (root 0); 0 for an empty tree.
    pub depth: usize,
    pub max_leaf_items: usize,
    /// Nodes of kind [`NodeKind::CountSplit`].
    pub count_split_nodes: usize,
    /// Internal nodes with exactly one child (all items in one octant).
    pub single_child_nodes: usize,
    /// Heap bytes of all arrays held by the tree (nodes, parents, spheres, aabbs, levels, order,
    /// skipped).
    pub bytes: usize,
}

/// The octree. See the crate documentation for the construction rules and guarantees.
#[derive(Clone, Debug, PartialEq)]
pub struct Octree {
    nodes: Vec<Node>,
    parents: Vec<u32>,
    levels: Vec<Range<u32>>,
    order: Vec<u32>,
    spheres: Vec<Sphere>,
    aabbs: Vec<Bounds3>,
    skipped: Vec<u32>,
    input_len: usize,
    leafsize: usize,
    cube_min: DVec3,
    cube_size: f64,
}

/// Maps points into the 2^21 grid of a cube.
#[derive(Clone, Copy, Debug)]
struct Quantizer {
    min: DVec3,
    size: f64,
    scale: f64,
}

impl Quantizer {
    /// The bounding cube of the box `[lo, hi]` (finite): centred, side = longest extent (1 if 0).
    fn cube_of(lo: Vec3, hi: Vec3) -> Quantizer {
        let (lo, hi) = (lo.as_dvec3(), hi.as_dvec3());
        let ext = (hi - lo).max_element();
        let size = if ext > 0.0 { ext } else { 1.0 };
        let center = (lo + hi) * 0.5;
        Quantizer { min: center - DVec3::splat(size * 0.5), size, scale: GRID / size }
    }

    /// Grid cell of a finite point, clamped into the grid.
    #[inline]
    fn cell(&self, p: Vec3) -> [u32; 3] {
        let q = (p.as_dvec3() - self.min) * self.scale;
        let f = |v: f64| v.floor().clamp(0.0, GRID - 1.0) as u32;
        [f(q.x), f(q.y), f(q.z)]
    }

    #[inline]
    fn code(&self, p: Vec3) -> u64 {
        let [x, y, z] = self.cell(p);
        morton::encode(x, y, z)
    }
}

/// Smallest f32 >= x (x >= 0, finite or not).
#[inline]
fn round_up_f32(x: f64) -> f32 {
    let r = x as f32;
    if (r as f64) < x { r.next_up() } else { r }
}

/// Maximum squared distance (f64) from `c` to the points.
fn max_dist2(pts: &[Vec3], c: DVec3) -> f64 {
    let d2 = |p: &Vec3| {
        let d = p.as_dvec3() - c;
        d.dot(d)
    };
    if pts.len() > PAR_RANGE {
        pts.par_chunks(PAR_CHUNK)
            .map(|ch| ch.iter().map(d2).fold(0.0, f64::max))
            .reduce(|| 0.0, f64::max)
    } else {
        pts.iter().map(d2).fold(0.0, f64::max)
    }
}

fn bounds_of(pts: &[Vec3]) -> Bounds3 {
    if pts.len() > PAR_RANGE {
        pts.par_chunks(PAR_CHUNK).map(Bounds3::from_points).reduce(|| Bounds3::EMPTY, Bounds3::union)
    } else {
        Bounds3::from_points(pts)
    }
}

/// Children of one node, as consecutive boundaries `bounds[0..=count]`.
struct Split {
    bounds: [u32; 9],
    count: u8,
    child_level: u8,
    kind: NodeKind,
}

fn split_node(n: &Node, keys: &[(u64, u32)], leafsize: usize) -> Split {
    let mut s = Split { bounds: [0; 9], count: 0, child_level: n.level, kind: NodeKind::CountSplit };
    let len = n.len();
    if len <= leafsize {
        return s;
    }
    let (start, end) = (n.start as usize, n.end as usize);
    let (first, last) = (keys[start].0, keys[end - 1].0);
    s.bounds[0] = n.start;
    if n.kind == NodeKind::CountSplit || first == last {
        let k = len.div_ceil(leafsize).min(8);
        for i in 1..=k {
            s.bounds[i] = (start + i * len / k) as u32;
        }
        s.count = k as u8;
        return s;
    }
    // Items differ in their codes, so they differ at some digit >= n.level (they share the first
    // n.level digits): split at digit n.level.
    let j = n.level as u32;
    debug_assert!(j < MORTON_BITS && j >= n.level as u32);
    let slice = &keys[start..end];
    let mut prev = 0usize;
    let mut c = 0usize;
    for d in 0..8u64 {
        let e = if d == 7 {
            len
        } else {
            prev + slice[prev..].partition_point(|k| digit(k.0, j) <= d)
        };
        if e > prev {
            c += 1;
            s.bounds[c] = (start + e) as u32;
            prev = e;
        }
    }
    s.count = c as u8;
    s.child_level = (j + 1) as u8;
    s.kind = NodeKind::Spatial;
    s
}

/// Re-sorts a range whose items share one global code by a local Morton code in the tight cube of
/// its own items (index tie-break). Codes stay (they are all equal).
fn local_sort(s: &mut [(u64, u32)], positions: &[Vec3]) {
    let b = s.iter().fold(Bounds3::EMPTY, |b, k| b.union_point(positions[k.1 as usize]));
    let q = Quantizer::cube_of(b.min, b.max);
    let mut loc: Vec<(u64, u32)> =
        s.iter().map(|&(_, i)| (q.code(positions[i as usize]), i)).collect();
    if loc.len() > PAR_RANGE {
        loc.par_sort_unstable();
    } else {
        loc.sort_unstable();
    }
    for (dst, src) in s.iter_mut().zip(loc) {
        dst.1 = src.1;
    }
}

/// Splits `data` into the disjoint, increasing sub-ranges `ranges`.
fn disjoint_mut<'a, T>(mut data: &'a mut [T], ranges: &[Range<usize>]) -> Vec<&'a mut [T]> {
    let mut out = Vec::with_capacity(ranges.len());
    let mut offset = 0;
    for r in ranges {
        let (_, tail) = std::mem::take(&mut data).split_at_mut(r.start - offset);
        let (mid, rest) = tail.split_at_mut(r.len());
        out.push(mid);
        data = rest;
        offset = r.end;
    }
    out
}

/// The nodes, parents and levels over the sorted `keys`, level by level: each node with more
/// than `leafsize` items split by its next Morton digit (or by count where its items share a
/// code, their range first re-sorted by a local code).
fn topology(keys: &mut [(u64, u32)], positions: &[Vec3], leafsize: usize) -> (Vec<Node>, Vec<u32>, Vec<Range<u32>>) {
    let mut nodes = vec![Node {
        start: 0,
        end: keys.len() as u32,
        first_child: NONE,
        child_count: 0,
        depth: 0,
        level: 0,
        kind: NodeKind::Spatial,
    }];
    let mut parents = vec![NONE];
    let mut levels: Vec<Range<u32>> = Vec::new();
    let mut cur = 0..1usize;
    loop {
        levels.push(cur.start as u32..cur.end as u32);
        let depth = levels.len() - 1;
        assert!(depth < u8::MAX as usize, "Octree: depth overflow");

        // Roots of count-split subtrees: re-sort their ranges spatially once.
        let roots: Vec<Range<usize>> = nodes[cur.clone()]
            .par_iter()
            .filter(|n| {
                n.kind == NodeKind::Spatial
                    && n.len() > leafsize
                    && keys[n.start as usize].0 == keys[n.end as usize - 1].0
            })
            .map(|n| n.range())
            .collect();
        if !roots.is_empty() {
            disjoint_mut(keys, &roots)
                .into_par_iter()
                .for_each(|s| local_sort(s, positions));
        }

        let splits: Vec<Split> = nodes[cur.clone()]
            .par_iter()
            .map(|n| split_node(n, keys, leafsize))
            .collect();
        let next = nodes.len();
        for (k, s) in splits.iter().enumerate() {
            if s.count == 0 {
                continue;
            }
            let id = cur.start + k;
            nodes[id].first_child = nodes.len() as u32;
            nodes[id].child_count = s.count;
            for c in 0..s.count as usize {
                nodes.push(Node {
                    start: s.bounds[c],
                    end: s.bounds[c + 1],
                    first_child: NONE,
                    child_count: 0,
                    depth: depth as u8 + 1,
                    level: s.child_level,
                    kind: s.kind,
                });
                parents.push(id as u32);
            }
        }
        if nodes.len() == next {
            break;
        }
        cur = next..nodes.len();
    }
    (nodes, parents, levels)
}

impl Octree {
    /// Builds the octree with at most `leafsize` items per leaf (panics if `leafsize == 0` or
    /// if there are `u32::MAX` or more positions). Uses the current rayon pool.
    pub fn build(positions: &[Vec3], leafsize: usize) -> Octree {
        assert!(leafsize >= 1, "Octree: leafsize must be >= 1");
        assert!(positions.len() < u32::MAX as usize, "Octree: too many items for u32 indices");

        let skipped: Vec<u32> = positions
            .par_iter()
            .enumerate()
            .filter(|(_, p)| !p.is_finite())
            .map(|(i, _)| i as u32)
            .collect();
        let bounds = positions
            .par_iter()
            .with_min_len(4096)
            .filter(|p| p.is_finite())
            .fold(|| Bounds3::EMPTY, |b, p| b.union_point(*p))
            .reduce(|| Bounds3::EMPTY, Bounds3::union);

        let mut tree = Octree {
            nodes: Vec::new(),
            parents: Vec::new(),
            levels: Vec::new(),
            order: Vec::new(),
            spheres: Vec::new(),
            aabbs: Vec::new(),
            skipped,
            input_len: positions.len(),
            leafsize,
            cube_min: DVec3::ZERO,
            cube_size: 1.0,
        };
        if tree.skipped.len() == positions.len() {
            return tree;
        }
        // `+ 0.0` turns -0.0 into +0.0: min/max of signed zeros is order-dependent.
        let q = Quantizer::cube_of(bounds.min + 0.0, bounds.max + 0.0);
        tree.cube_min = q.min;
        tree.cube_size = q.size;

        // Morton keys, sorted; (code, index) pairs are unique, so the order is total.
        let mut keys: Vec<(u64, u32)> = positions
            .par_iter()
            .enumerate()
            .filter(|(_, p)| p.is_finite())
            .map(|(i, p)| (q.code(*p), i as u32))
            .collect();
        keys.par_sort_unstable();

        let (nodes, parents, levels) = topology(&mut keys, positions, leafsize);

        let order: Vec<u32> = keys.par_iter().map(|k| k.1).collect();
        drop(keys);
        let pts: Vec<Vec3> = order.par_iter().map(|&i| positions[i as usize]).collect();

        tree.nodes = nodes;
        tree.parents = parents;
        tree.levels = levels;
        // Tight boxes bottom-up.
        let aabbs = tree.fold_up_values(|id| bounds_of(&pts[tree.nodes[id as usize].range()]), |_, ch| ch.iter().fold(Bounds3::EMPTY, |b, c| b.union(*c)));

        // Spheres: exact max distance from the AABB centre to the items (f64, rounded up).
        let spheres: Vec<Sphere> = tree
            .nodes
            .par_iter()
            .zip(aabbs.par_iter())
            .map(|(n, a)| {
                let center = a.center();
                let r = max_dist2(&pts[n.range()], center.as_dvec3()).sqrt();
                Sphere { center, radius: round_up_f32(r * (1.0 + 4.0 * f64::EPSILON)) }
            })
            .collect();

        tree.order = order;
        tree.spheres = spheres;
        tree.aabbs = aabbs;
        tree
    }

    /// All nodes, breadth-first, root at 0.
    pub fn nodes(&self) -> &[Node] {
        &self.nodes
    }
    pub fn node(&self, id: u32) -> &Node {
        &self.nodes[id as usize]
    }
    /// Parent id per node ([`NONE`] for the root).
    pub fn parents(&self) -> &[u32] {
        &self.parents
    }
    /// Node-id range per depth.
    pub fn levels(&self) -> &[Range<u32>] {
        &self.levels
    }
    /// Tree position -> original item index (finite items only).
    pub fn order(&self) -> &[u32] {
        &self.order
    }
    /// Original indices of the node's items, in tree order.
    pub fn items(&self, id: u32) -> &[u32] {
        &self.order[self.nodes[id as usize].range()]
    }
    pub fn spheres(&self) -> &[Sphere] {
        &self.spheres
    }
    pub fn aabbs(&self) -> &[Bounds3] {
        &self.aabbs
    }
    /// Original indices of the non-finite positions that were left out, increasing.
    pub fn skipped(&self) -> &[u32] {
        &self.skipped
    }
    pub fn leafsize(&self) -> usize {
        self.leafsize
    }
    /// Root id (0), or `None` for an empty tree.
    pub fn root(&self) -> Option<u32> {
        (!self.nodes.is_empty()).then_some(0)
    }
    /// Number of items in the tree.
    pub fn len(&self) -> usize {
        self.order.len()
    }
    pub fn is_empty(&self) -> bool {
        self.order.is_empty()
    }
    /// Number of positions given to the build (including skipped ones).
    pub fn input_len(&self) -> usize {
        self.input_len
    }
    pub fn num_nodes(&self) -> usize {
        self.nodes.len()
    }
    /// Ids of all leaves, increasing.
    pub fn leaves(&self) -> impl Iterator<Item = u32> + '_ {
        self.nodes.iter().enumerate().filter(|(_, n)| n.is_leaf()).map(|(i, _)| i as u32)
    }

    /// Per-node values bottom-up, level by level (deepest first), each level in parallel: node
    /// `id` owns `out[id * stride..(id + 1) * stride]`, written by `leaf(id, slot)` for a leaf
    /// and by `inner(id, children, slot)` otherwise, where `children` are the slots of its
    /// children, already computed (children are contiguous, so theirs is one slice). The one
    /// bottom-up pass of the trees. Deterministic if the closures are.
    pub fn fold_up<T: Send + Sync>(
        &self,
        out: &mut [T],
        stride: usize,
        leaf: impl Fn(u32, &mut [T]) + Sync,
        inner: impl Fn(u32, &[T], &mut [T]) + Sync,
    ) {
        assert_eq!(out.len(), self.nodes.len() * stride, "one slot of `stride` values per node");
        if stride == 0 {
            return;
        }
        for r in self.levels.iter().rev() {
            let (head, below) = out.split_at_mut(r.end as usize * stride);
            let base = r.end as usize;
            head[r.start as usize * stride..]
                .par_chunks_mut(stride)
                .with_min_len(64)
                .zip(r.start..r.end)
                .for_each(|(slot, id)| {
                    let n = &self.nodes[id as usize];
                    if n.is_leaf() {
                        leaf(id, slot);
                    } else {
                        let f = (n.first_child as usize - base) * stride;
                        inner(id, &below[f..f + n.child_count as usize * stride], slot);
                    }
                });
        }
    }

    /// [`Octree::fold_up`] of one value a node: `leaf(id)`, `inner(id, children's values)`.
    pub fn fold_up_values<T: Send + Sync + Clone + Default>(&self, leaf: impl Fn(u32) -> T + Sync, inner: impl Fn(u32, &[T]) -> T + Sync) -> Vec<T> {
        let mut out = vec![T::default(); self.nodes.len()];
        self.fold_up(&mut out, 1, |id, s| s[0] = leaf(id), |id, ch, s| s[0] = inner(id, ch));
        out
    }

    /// Counts and memory.
    pub fn stats(&self) -> OctreeStats {
        use std::mem::size_of;
        let nn = self.nodes.len();
        let bytes = nn * BYTES_PER_NODE as usize
            + self.levels.len() * size_of::<Range<u32>>()
            + (self.order.len() + self.skipped.len()) * BYTES_PER_ITEM as usize;
        let mut leaves = 0;
        let mut max_leaf_items = 0;
        let mut count_split_nodes = 0;
        let mut single_child_nodes = 0;
        for n in &self.nodes {
            if n.is_leaf() {
                leaves += 1;
                max_leaf_items = max_leaf_items.max(n.len());
            }
            if n.child_count == 1 {
                single_child_nodes += 1;
            }
            if n.kind == NodeKind::CountSplit {
                count_split_nodes += 1;
            }
        }
        OctreeStats {
            items: self.order.len(),
            skipped: self.skipped.len(),
            nodes: nn,
            leaves,
            depth: self.levels.len().saturating_sub(1),
            max_leaf_items,
            count_split_nodes,
            single_child_nodes,
            bytes,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;
    use crate::sampling::rng::Rng;

    fn vec3(r: &mut Rng) -> Vec3 {
        Vec3::new(r.f32(), r.f32(), r.f32())
    }
    fn below(r: &mut Rng, n: usize) -> usize {
        (r.next_u64() % n as u64) as usize
    }

    fn uniform(n: usize, seed: u64) -> Vec<Vec3> {
        let mut r = Rng::new(seed, 0);
        (0..n).map(|_| vec3(&mut r)).collect()
    }

    /// The Morton code the build gives to a finite position (clamped into the root cube).
    fn code_of(t: &Octree, p: Vec3) -> u64 {
        Quantizer { min: t.cube_min, size: t.cube_size, scale: GRID / t.cube_size }.code(p)
    }

    /// The cubic cell (min corner, side) of node `id`, in f64, from its first item's code
    /// prefix (a count-split node has its parent's cell).
    fn cell(t: &Octree, id: u32, positions: &[Vec3]) -> (DVec3, f64) {
        let n = &t.nodes[id as usize];
        let code = code_of(t, positions[t.order[n.start as usize] as usize]);
        let l = n.level as u32;
        let prefix = if l == 0 { 0 } else { code >> (3 * (MORTON_BITS - l)) };
        let side = t.cube_size / (1u64 << l) as f64;
        let (x, y, z) = (morton::compact3(prefix >> 2), morton::compact3(prefix >> 1), morton::compact3(prefix));
        (t.cube_min + DVec3::new(x as f64, y as f64, z as f64) * side, side)
    }

    /// Node `id`'s cell, box and sphere against its items (tolerances: [`check`]'s).
    fn check_geometry(t: &Octree, pos: &[Vec3], id: u32) {
    // Cell check in f64 (cell computed independently from the code prefix).
    let (cmin, side) = cell(t, id, pos);
    let (qmin, qsize) = (t.cube_min, t.cube_size);
    // Tolerance: quantisation and cell corners are both f64; allow 1e-9 of the cube side.
    let tol = qsize * 1e-9;
    for &i in t.items(id) {
        let p = pos[i as usize].as_dvec3();
        let clamped = p.clamp(qmin, qmin + DVec3::splat(qsize));
        assert!(
            (clamped - cmin).min_element() >= -tol
                && (cmin + DVec3::splat(side) - clamped).min_element() >= -tol,
            "item {i} outside cell of node {id}"
        );
    }

    // Geometry.
    let items: Vec<Vec3> = t.items(id).iter().map(|&i| pos[i as usize]).collect();
    let a = t.aabbs()[id as usize];
    assert_eq!(a, Bounds3::from_points(&items), "box of {id} not tight");
    let s = t.spheres()[id as usize];
    assert_eq!(s.center, a.center());
    assert!(a.contains(s.center));
    let mut maxd = 0.0f64;
    for p in &items {
        let d = (p.as_dvec3() - s.center.as_dvec3()).length();
        maxd = maxd.max(d);
        assert!(d <= s.radius as f64, "item at {d} outside sphere r={} (node {id})", s.radius);
        let d32 = (*p - s.center).length();
        // (skipped where f32 squares overflow, e.g. the 1e30-scale test)
        if d32.is_finite() {
            assert!(d32 <= s.radius * (1.0 + 4.0 * f32::EPSILON), "f32 containment");
        }
    }
    assert!(s.radius as f64 <= maxd * (1.0 + 1.0 / (1u64 << 22) as f64), "radius not tight");
    if a.min == a.max {
        assert_eq!(s.radius, 0.0);
    }
    }

    /// Checks every structural and geometric invariant; returns the stats.
    ///
    /// Tolerances: sphere containment is checked twice — exactly in f64 (the build computes the
    /// radius in f64 and rounds it *up* to f32, so `|p - c|_f64 <= r` must hold with no slack) and
    /// in f32 arithmetic with a relative slack of 4·f32::EPSILON (what a caller computing
    /// `(p - c).length()` in f32 may lose to rounding). Tightness: the radius may exceed the true
    /// max distance only by the f32 round-up, i.e. `r <= maxdist·(1 + 2^-22)`. AABBs are exact.
    fn check(t: &Octree, pos: &[Vec3]) -> OctreeStats {
        let ls = t.leafsize();
        let nodes = t.nodes();
        let st = t.stats();
        // Items: exactly the finite positions, each once; skipped = the non-finite ones.
        let finite: Vec<u32> =
            (0..pos.len() as u32).filter(|&i| pos[i as usize].is_finite()).collect();
        let nonfinite: Vec<u32> =
            (0..pos.len() as u32).filter(|&i| !pos[i as usize].is_finite()).collect();
        assert_eq!(t.skipped(), &nonfinite[..]);
        let mut sorted = t.order().to_vec();
        sorted.sort_unstable();
        assert_eq!(sorted, finite, "order is not a permutation of the finite items");
        assert_eq!(t.input_len(), pos.len());
        if finite.is_empty() {
            assert!(nodes.is_empty() && t.levels().is_empty() && t.root().is_none());
            assert_eq!(st.nodes, 0);
            return st;
        }
        assert_eq!(t.root(), Some(0));
        assert_eq!(t.parents().len(), nodes.len());
        assert_eq!(t.spheres().len(), nodes.len());
        assert_eq!(t.aabbs().len(), nodes.len());
        let root = nodes[0];
        assert_eq!((root.start, root.end as usize, root.level), (0, finite.len(), 0));
        assert_eq!(t.parents()[0], NONE);

        // Levels: contiguous cover of 0..nodes, depth matches; BFS child pointers.
        let lv = t.levels();
        assert_eq!(lv[0], 0..1);
        for w in lv.windows(2) {
            assert_eq!(w[0].end, w[1].start);
            assert!(w[1].start < w[1].end);
        }
        assert_eq!(lv.last().unwrap().end as usize, nodes.len());
        for (d, r) in lv.iter().enumerate() {
            let mut next_child = lv.get(d + 1).map_or(NONE, |r| r.start);
            for id in r.clone() {
                let n = nodes[id as usize];
                assert_eq!(n.depth as usize, d);
                if !n.is_leaf() {
                    assert_eq!(n.first_child, next_child, "children not in BFS order");
                    next_child += n.child_count as u32;
                }
            }
            if let Some(nr) = lv.get(d + 1) {
                assert_eq!(next_child, nr.end, "level {} children do not fill level {}", d, d + 1);
            }
        }

        let mut covered = vec![0u8; finite.len()];
        let codes: Vec<u64> = t.order().iter().map(|&i| code_of(t, pos[i as usize])).collect();
        for (id, n) in nodes.iter().enumerate() {
            assert!(n.start < n.end, "empty node {id}");
            if n.is_leaf() {
                assert_eq!(n.first_child, NONE);
                assert!(n.len() <= ls, "leaf {id} holds {} > {ls}", n.len());
                for p in n.range() {
                    covered[p] += 1;
                }
            } else {
                assert!(n.len() > ls, "internal node {id} with <= leafsize items");
                assert!((1..=8).contains(&n.child_count));
                if n.kind == NodeKind::CountSplit {
                    assert!(n.child_count >= 2);
                }
                let ch: Vec<Node> = n.children().map(|c| nodes[c as usize]).collect();
                assert_eq!(ch[0].start, n.start);
                assert_eq!(ch.last().unwrap().end, n.end);
                for w in ch.windows(2) {
                    assert_eq!(w[0].end, w[1].start, "children do not partition parent");
                }
                for c in n.children() {
                    assert_eq!(t.parents()[c as usize] as usize, id);
                    let cn = nodes[c as usize];
                    match cn.kind {
                        NodeKind::CountSplit => assert_eq!(cn.level, n.level),
                        NodeKind::Spatial => {
                            assert_eq!(n.kind, NodeKind::Spatial);
                            assert_eq!(cn.level, n.level + 1);
                        }
                    }
                }
                // Spatial siblings are distinct octants in increasing order.
                if ch[0].kind == NodeKind::Spatial {
                    let l = ch[0].level as u32;
                    let oct: Vec<u64> = ch.iter().map(|c| digit(codes[c.start as usize], l - 1)).collect();
                    assert!(oct.windows(2).all(|w| w[0] < w[1]));
                }
            }
            // Spatial property: all items share the first `level` digits; count-split subtrees
            // share the whole code.
            let pre = |c: u64| if n.level == 0 { 0 } else { c >> (3 * (MORTON_BITS - n.level as u32)) };
            let c0 = codes[n.start as usize];
            for p in n.range() {
                assert_eq!(pre(codes[p]), pre(c0), "node {id} items outside its cell");
                if n.kind == NodeKind::CountSplit {
                    assert_eq!(codes[p], c0);
                }
            }
            check_geometry(t, pos, id as u32);
        }
        assert!(covered.iter().all(|&c| c == 1), "a position is in more than one leaf");
        assert_eq!(st.nodes, nodes.len());
        assert_eq!(st.leaves, t.leaves().count());
        assert!(st.max_leaf_items <= ls);
        st
    }

    #[test]
    fn node_is_16_bytes() {
        assert_eq!(std::mem::size_of::<Node>(), 16);
        assert_eq!(std::mem::size_of::<Sphere>(), 16);
        assert_eq!(BYTES_PER_NODE, 60);
    }

    #[test]
    fn empty_and_single() {
        let t = Octree::build(&[], 8);
        check(&t, &[]);
        assert!(t.root().is_none() && t.is_empty());
        assert_eq!(t.stats().nodes, 0);
        assert!(t.fold_up_values(|_| 1usize, |_, c| c.iter().sum()).is_empty());

        let p = [Vec3::new(1.0, -2.0, 3.0)];
        let t = Octree::build(&p, 8);
        check(&t, &p);
        assert_eq!(t.num_nodes(), 1);
        assert!(t.node(0).is_leaf());
        assert_eq!(t.spheres()[0], Sphere { center: p[0], radius: 0.0 });
        let t = Octree::build(&p, 1);
        check(&t, &p);
        assert_eq!(t.num_nodes(), 1);
    }

    #[test]
    #[should_panic]
    fn leafsize_zero_panics() {
        Octree::build(&[Vec3::ZERO], 0);
    }

    #[test]
    fn uniform_basic() {
        for &ls in &[1usize, 2, 8, 33] {
            let p = uniform(20_000, 7 + ls as u64);
            let t = Octree::build(&p, ls);
            let st = check(&t, &p);
            assert_eq!(st.count_split_nodes, 0); // distinct random points never share a code
        }
    }

    #[test]
    fn coincident_10k() {
        let p = vec![Vec3::new(0.25, -7.0, 1e3); 10_000];
        for &ls in &[8usize, 1] {
            let t = Octree::build(&p, ls);
            let st = check(&t, &p);
            // Count split: ceil(log8(10000/ls)) levels below the root, +1 allowed for rounding.
            let bound = ((10_000.0 / ls as f64).ln() / 8f64.ln()).ceil() as usize + 1;
            assert!(st.depth <= bound, "depth {} > {bound}", st.depth);
            assert!(st.max_leaf_items <= ls);
            assert!(t.spheres().iter().all(|s| s.radius == 0.0 && s.center == p[0]));
            // No explosion: every internal node has >= 2 children, so nodes < 2·leaves.
            assert!(st.nodes < 2 * st.leaves);
            assert_eq!(st.single_child_nodes, 0);
            // Coincident items keep index order (local codes all 0).
            assert_eq!(t.order(), &(0..10_000u32).collect::<Vec<_>>()[..]);
        }
    }

    #[test]
    fn duplicates_leafsize_one() {
        let mut r = Rng::new(3, 0);
        let base = uniform(50, 4);
        let p: Vec<Vec3> = (0..2_000).map(|_| base[below(&mut r, base.len())]).collect();
        let t = Octree::build(&p, 1);
        let st = check(&t, &p);
        assert_eq!(st.leaves, p.len());
        assert!(st.count_split_nodes > 0);
        // Count splits of duplicates: radius 0 in every count-split node.
        for (id, n) in t.nodes().iter().enumerate() {
            if n.kind == NodeKind::CountSplit {
                assert_eq!(t.spheres()[id].radius, 0.0);
            }
        }
    }

    #[test]
    fn plane_and_line() {
        let mut r = Rng::new(5, 0);
        let plane: Vec<Vec3> = (0..30_000).map(|_| Vec3::new(r.f32() * 4.0 - 2.0, r.f32(), 0.5)).collect();
        let st = check(&Octree::build(&plane, 8), &plane);
        assert!(st.depth <= 12);
        let line: Vec<Vec3> = (0..30_000).map(|_| Vec3::new(1.0, r.f32() * 1e3, -3.0)).collect();
        let t = Octree::build(&line, 8);
        let st = check(&t, &line);
        assert!(st.depth <= 16);
        // A line: at most 2 octants per split.
        assert!(t.nodes().iter().all(|n| n.child_count <= 2));
    }

    #[test]
    fn two_far_clusters() {
        // Cluster A at the origin with 1e-6 spacing (below the 1e6/2^21 ≈ 0.48 grid resolution);
        // cluster B at 1e6, where f32 cannot represent 1e-6 offsets (its points coincide).
        let mut p = Vec::new();
        for i in 0..10 {
            for j in 0..10 {
                for k in 0..10 {
                    let o = Vec3::new(i as f32, j as f32, k as f32) * 1e-6;
                    p.push(o);
                    p.push(Vec3::new(1e6, 0.0, 0.0) + o);
                }
            }
        }
        let t = Octree::build(&p, 8);
        let st = check(&t, &p);
        assert!(st.depth <= 6, "depth {}", st.depth);
        assert!(st.count_split_nodes > 0);
        // The local Morton re-sort keeps count-split leaves spatially compact: the mean leaf
        // radius in cluster A is well below the cluster's radius (≈ 7.8e-6).
        let (mut sum, mut cnt) = (0.0f64, 0);
        for l in t.leaves() {
            let s = t.spheres()[l as usize];
            if s.center.x < 1.0 {
                sum += s.radius as f64;
                cnt += 1;
            }
        }
        assert!(cnt >= 125);
        assert!(sum / (cnt as f64) < 0.5 * 7.8e-6, "mean leaf radius {}", sum / cnt as f64);
    }

    #[test]
    fn extreme_scales() {
        for &s in &[1e-6f32, 1e6, 1e30, 1e-30] {
            let p: Vec<Vec3> = uniform(5_000, 11).iter().map(|v| (*v - 0.5) * s).collect();
            check(&Octree::build(&p, 8), &p);
        }
        // Large offset: f32 spacing 0.0625 at 1e6 creates many duplicates.
        let p: Vec<Vec3> = uniform(5_000, 12).iter().map(|v| *v + Vec3::splat(1e6)).collect();
        check(&Octree::build(&p, 8), &p);
        // Huge spread: the extent (≈6.8e38) overflows f32 but not the f64 quantiser.
        let p = vec![Vec3::splat(-3.4e38), Vec3::splat(3.4e38), Vec3::ZERO, Vec3::ONE];
        let t = Octree::build(&p, 1);
        let st = t.stats();
        assert_eq!(st.leaves, 4);
        assert!(t.aabbs().iter().all(|a| a.min.is_finite() && a.max.is_finite()));
    }

    #[test]
    fn non_finite_are_skipped() {
        let mut p = uniform(1_000, 13);
        p[3] = Vec3::new(f32::NAN, 0.0, 0.0);
        p[10] = Vec3::splat(f32::INFINITY);
        p[999] = Vec3::new(0.0, f32::NEG_INFINITY, 0.5);
        let t = Octree::build(&p, 8);
        check(&t, &p);
        assert_eq!(t.skipped(), &[3, 10, 999]);
        assert_eq!(t.len(), 997);
        assert!(t.spheres().iter().all(|s| s.center.is_finite() && s.radius.is_finite()));
        let all_bad = vec![Vec3::NAN; 5];
        let t = Octree::build(&all_bad, 8);
        check(&t, &all_bad);
        assert!(t.root().is_none());
        assert_eq!(t.skipped().len(), 5);
    }

    #[test]
    fn fold_up_sums_children_and_strides() {
        let p = uniform(30_000, 21);
        let t = Octree::build(&p, 8);
        let counts = t.fold_up_values(|id| t.node(id).len(), |_, c| c.iter().sum());
        let sums = t.fold_up_values(|id| t.items(id).iter().map(|&i| i as u64).sum::<u64>(), |_, c| c.iter().sum());
        for (id, n) in t.nodes().iter().enumerate() {
            assert_eq!(counts[id], n.len());
            assert_eq!(sums[id], t.items(id as u32).iter().map(|&i| i as u64).sum::<u64>());
        }
        // Boxes recomputed by the fold equal the stored ones.
        let boxes = t.fold_up_values(
            |id| Bounds3::from_points(t.items(id).iter().map(|&i| &p[i as usize])),
            |_, c| c.iter().fold(Bounds3::EMPTY, |a, b| a.union(*b)),
        );
        assert_eq!(boxes, t.aabbs());
        // A stride of 3: each node's slot holds (count, id, the sum of its children's ids).
        let mut out = vec![0u64; 3 * t.num_nodes()];
        t.fold_up(
            &mut out,
            3,
            |id, s| s.copy_from_slice(&[t.node(id).len() as u64, id as u64, 0]),
            |id, ch, s| {
                let c: Vec<&[u64]> = ch.chunks(3).collect();
                s.copy_from_slice(&[c.iter().map(|x| x[0]).sum(), id as u64, c.iter().map(|x| x[1]).sum()]);
            },
        );
        for (id, n) in t.nodes().iter().enumerate() {
            assert_eq!(&out[3 * id..3 * id + 2], &[n.len() as u64, id as u64]);
            assert_eq!(out[3 * id + 2], n.children().map(|c| c as u64).sum::<u64>());
        }
    }

    fn mixed(n: usize, seed: u64) -> Vec<Vec3> {
        let mut r = Rng::new(seed, 0);
        let mut p: Vec<Vec3> = Vec::with_capacity(n);
        for i in 0..n {
            p.push(match i % 5 {
                0 | 1 => vec3(&mut r),
                2 => Vec3::new(r.f32(), r.f32(), 0.0), // a plane
                3 => Vec3::splat(0.125),               // a pile of coincident points
                _ => {
                    let j = below(&mut r, i);
                    p[j] // duplicate of an earlier point
                }
            });
        }
        p
    }

    fn bits(t: &Octree) -> Vec<u32> {
        t.spheres()
            .iter()
            .flat_map(|s| [s.center.x, s.center.y, s.center.z, s.radius])
            .chain(t.aabbs().iter().flat_map(|a| a.min.to_array().into_iter().chain(a.max.to_array())))
            .map(f32::to_bits)
            .collect()
    }

    #[test]
    fn thread_count_independent() {
        let p = mixed(300_000, 31);
        let pool = |k| rayon::ThreadPoolBuilder::new().num_threads(k).build().unwrap();
        let trees: Vec<Octree> = [1usize, 2, 3].iter().map(|&k| pool(k).install(|| Octree::build(&p, 8))).collect();
        let st = check(&trees[0], &p);
        assert!(st.count_split_nodes > 0);
        for t in &trees[1..] {
            assert!(t == &trees[0], "tree differs between thread counts");
            assert_eq!(bits(t), bits(&trees[0]));
            assert_eq!(t.stats(), trees[0].stats());
        }
        // fold_up is deterministic too.
        let f = |t: &Octree| t.fold_up_values(|id| t.items(id).iter().map(|&i| p[i as usize].x as f64).sum::<f64>(), |_, c| c.iter().sum());
        let (a, b) = (pool(1).install(|| f(&trees[0])), pool(3).install(|| f(&trees[0])));
        assert_eq!(a.iter().map(|x| x.to_bits()).collect::<Vec<_>>(), b.iter().map(|x| x.to_bits()).collect::<Vec<_>>());
    }

    #[test]
    fn seeded_random_sets() {
        for seed in 0..40u64 {
            let mut r = Rng::new(seed, 1);
            let n = below(&mut r, 3_000);
            let ls = 1 + below(&mut r, 12);
            let p = mixed(n, seed);
            check(&Octree::build(&p, ls), &p);
        }
    }

    fn coord() -> impl Strategy<Value = f32> {
        prop_oneof![
            // A few fixed values: many exact duplicates and coincident coordinates.
            prop::sample::select(vec![0.0f32, -0.0, 1.0, -1.0, 0.5, 1e-7, 3.0]),
            -10.0f32..10.0,
            -1e-6f32..1e-6,
            (-1e6f32..1e6),
        ]
    }

    proptest! {
        #![proptest_config(ProptestConfig { cases: 200, ..ProptestConfig::default() })]
        #[test]
        fn prop_invariants(
            pts in prop::collection::vec((coord(), coord(), coord()), 0..300),
            dup in prop::collection::vec(any::<prop::sample::Index>(), 0..100),
            ls in 1usize..10,
        ) {
            let mut p: Vec<Vec3> = pts.iter().map(|&(x, y, z)| Vec3::new(x, y, z)).collect();
            if !p.is_empty() {
                let extra: Vec<Vec3> = dup.iter().map(|i| p[i.index(p.len())]).collect();
                p.extend(extra);
            }
            let t = Octree::build(&p, ls);
            check(&t, &p);
        }
    }
}
