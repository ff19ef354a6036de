//! What every CWBVH builder shares: encoding one wide node in obvhs' compressed format
//! (quantised child boxes, slot order, child metadata) and laying the nodes out in memory.
//!
//! A builder says how to turn one of its nodes into a wide node ([`WideSource::wide`]); the
//! layout puts a node's internal children next to each other (the format addresses them as
//! `child_base_idx + rank`), each child's own subtree after them, and runs the top levels'
//! subtrees on parallel tasks in a fixed order, so the result does not depend on the thread
//! count.

use glam::{BVec4A, Vec3A, Vec4};
use obvhs::aabb::Aabb;
use obvhs::cwbvh::node::CwBvhNode;
use rayon::prelude::*;

/// `1 / 255`: child boxes are quantised to 8 bits per plane.
const DENOM: f32 = 1.0 / 255.0;

/// One wide node before layout (`child_base_idx` and `primitive_base_idx` still 0; leaf
/// offsets relative to where its primitives start), and the builder nodes of its internal
/// children in slot order.
pub(super) struct Wide<N> {
    pub node: CwBvhNode,
    pub internal: Internal<N>,
}

/// Up to eight internal children, without a heap allocation per wide node.
pub(super) struct Internal<N> {
    items: [Option<N>; 8],
    len: usize,
}

impl<N> Internal<N> {
    pub fn new() -> Self {
        Internal { items: std::array::from_fn(|_| None), len: 0 }
    }
    pub fn push(&mut self, n: N) {
        self.items[self.len] = Some(n);
        self.len += 1;
    }
    pub fn len(&self) -> usize {
        self.len
    }
    fn into_iter(self) -> impl Iterator<Item = N> {
        self.items.into_iter().flatten()
    }
}

/// A builder whose nodes can be turned into wide nodes one at a time.
pub(super) trait WideSource: Sync {
    type Node: Send;
    /// The wide node for `n`; its leaf slots' primitive ids are appended to `prims`.
    fn wide(&self, n: Self::Node, prims: &mut Vec<u32>) -> Wide<Self::Node>;
}

/// Nodes and primitive ids of the wide tree rooted at `root`, root first. The subtrees of
/// the first `par` wide levels are built on parallel tasks, each into arrays of its own, and
/// then copied once into place (merging level by level copied the whole tree `par` times).
pub(super) fn layout<S: WideSource>(src: &S, root: S::Node, par: u32) -> (Vec<CwBvhNode>, Vec<u32>) {
    let part = build_part(src, root, par);
    let mut nodes = vec![CwBvhNode::default(); part.nodes];
    let mut prims = vec![0u32; part.prims];
    let (root_slot, rest) = nodes.split_first_mut().expect("a part has a root");
    part.write(root_slot, rest, 1, &mut prims, 0);
    (nodes, prims)
}

/// A built subtree before layout: its size, and either its own arrays (root first, the
/// layout of [`emit`]) or, for the top levels, its root node and its children's parts.
struct Part {
    nodes: usize,
    prims: usize,
    kind: PartKind,
}

enum PartKind {
    Flat(Vec<CwBvhNode>, Vec<u32>),
    Split(CwBvhNode, Vec<u32>, Vec<Part>),
}

fn build_part<S: WideSource>(src: &S, root: S::Node, par: u32) -> Part {
    if par == 0 {
        let mut nodes = vec![CwBvhNode::default()];
        let mut prims = Vec::new();
        emit(src, root, 0, &mut nodes, &mut prims);
        return Part { nodes: nodes.len(), prims: prims.len(), kind: PartKind::Flat(nodes, prims) };
    }
    let mut prims = Vec::new();
    let Wide { node, internal } = src.wide(root, &mut prims);
    let internal: Vec<S::Node> = internal.into_iter().collect();
    let kids: Vec<Part> = internal.into_par_iter().map(|k| build_part(src, k, par - 1)).collect();
    Part {
        nodes: 1 + kids.iter().map(|k| k.nodes).sum::<usize>(),
        prims: prims.len() + kids.iter().map(|k| k.prims).sum::<usize>(),
        kind: PartKind::Split(node, prims, kids),
    }
}

impl Part {
    /// Writes this subtree: its root into `root`, its other nodes at global indices `b..`
    /// (into `rest`), its primitive ids at `pb..` (into `prims`). The format
    /// wants a node's internal children consecutive: a split part puts its root, then its
    /// children's roots, then each child's other nodes.
    fn write(self, root: &mut CwBvhNode, rest: &mut [CwBvhNode], b: usize, prims: &mut [u32], pb: usize) {
        match self.kind {
            PartKind::Flat(nodes, ids) => {
                // Local index j >= 1 moves to b + j - 1 (0 is the root).
                let remap = |n: &CwBvhNode| {
                    let mut n = *n;
                    n.child_base_idx = (b + (n.child_base_idx as usize).max(1) - 1) as u32;
                    n.primitive_base_idx += pb as u32;
                    n
                };
                *root = remap(&nodes[0]);
                for (d, n) in rest.iter_mut().zip(&nodes[1..]) {
                    *d = remap(n);
                }
                prims.copy_from_slice(&ids);
            }
            PartKind::Split(mut node, ids, kids) => {
                let m = kids.len();
                node.child_base_idx = b as u32;
                node.primitive_base_idx = pb as u32;
                *root = node;
                let (own, mut kid_prims) = prims.split_at_mut(ids.len());
                own.copy_from_slice(&ids);
                let (kid_roots, mut kid_rest) = rest.split_at_mut(m);
                let mut jobs = Vec::with_capacity(m);
                let (mut next_b, mut next_pb) = (b + m, pb + ids.len());
                for (k, slot) in kids.into_iter().zip(kid_roots.iter_mut()) {
                    let (kr, tail) = std::mem::take(&mut kid_rest).split_at_mut(k.nodes - 1);
                    let (kp, ptail) = std::mem::take(&mut kid_prims).split_at_mut(k.prims);
                    (kid_rest, kid_prims) = (tail, ptail);
                    let (kb, kpb) = (next_b, next_pb);
                    next_b += k.nodes - 1;
                    next_pb += k.prims;
                    jobs.push((k, slot, kr, kb, kp, kpb));
                }
                jobs.into_par_iter().for_each(|(k, slot, kr, kb, kp, kpb)| k.write(slot, kr, kb, kp, kpb));
            }
        }
    }
}

/// Sequential layout of builder node `n` into `nodes[at]` and what lies below it.
fn emit<S: WideSource>(src: &S, n: S::Node, at: usize, nodes: &mut Vec<CwBvhNode>, prims: &mut Vec<u32>) {
    let start = prims.len() as u32;
    let Wide { mut node, internal } = src.wide(n, prims);
    node.primitive_base_idx = start;
    let base = nodes.len();
    node.child_base_idx = base as u32;
    nodes[at] = node;
    nodes.resize(base + internal.len(), CwBvhNode::default());
    for (o, k) in internal.into_iter().enumerate() {
        emit(src, k, base + o, nodes, prims);
    }
}

/// A wide node over `parent` with the (at most 8) child `boxes` quantised into it, and which
/// child takes each slot (`u8::MAX`: empty). Metadata is left to [`set_leaf`] and
/// [`set_internal`], which the caller applies in slot order.
///
/// `all_leaves`: every child is a leaf slot. The slot order only decides in which order the
/// traversal visits internal children (a node's hit leaves are all tested), so such children
/// keep their given order (the majority of a large scene's nodes).
pub(super) fn quantise(parent: &Aabb, boxes: &[Aabb], all_leaves: bool) -> (CwBvhNode, [u8; 8]) {
    let by_slot = if all_leaves {
        std::array::from_fn(|s| if s < boxes.len() { s as u8 } else { u8::MAX })
    } else {
        order_slots(boxes, parent)
    };
    let mut node = CwBvhNode { p: parent.min.into(), ..Default::default() };
    let e = pow2_ceil(((parent.max - parent.min).max(Vec3A::splat(1e-20)) * DENOM).into());
    let rcp_e = Vec3A::from(e.map(|x| 1.0 / x));
    node.e = [0, 1, 2].map(|a| (e[a].to_bits() >> 23) as u8);
    for (s, &j) in by_slot.iter().enumerate() {
        if j == u8::MAX {
            continue;
        }
        let b = &boxes[j as usize];
        let lo = ((b.min - parent.min) * rcp_e).floor().clamp(Vec3A::ZERO, Vec3A::splat(255.0));
        let hi = ((b.max - parent.min) * rcp_e).ceil().clamp(Vec3A::ZERO, Vec3A::splat(255.0));
        node.child_min_x[s] = lo.x as u8;
        node.child_min_y[s] = lo.y as u8;
        node.child_min_z[s] = lo.z as u8;
        node.child_max_x[s] = hi.x as u8;
        node.child_max_y[s] = hi.y as u8;
        node.child_max_z[s] = hi.z as u8;
    }
    (node, by_slot)
}

/// The least power of two at or above each (positive, normal) value: the quantisation step,
/// so that 255 steps cover the parent's extent. Exact from the bits (`log2().ceil().exp2()`
/// rounds just above a power of two down to it at large exponents, and cost six libm calls
/// per node).
fn pow2_ceil(x: [f32; 3]) -> [f32; 3] {
    x.map(|v| {
        let b = v.to_bits();
        f32::from_bits(if b & 0x007f_ffff == 0 { b } else { (b & 0x7f80_0000) + 0x0080_0000 })
    })
}

/// Slot `s` holds `count` (1..=3) primitives starting `offset` (< 32) after the node's first.
pub(super) fn set_leaf(node: &mut CwBvhNode, s: usize, offset: usize, count: usize) {
    debug_assert!(offset < 32 && (1..=3).contains(&count));
    // Low 5 bits the offset, high 3 bits the count in unary.
    node.child_meta[s] = offset as u8 | (((1u8 << count) - 1) << 5);
}

/// Slot `s` holds an internal child (the next one after those of lower slots).
pub(super) fn set_internal(node: &mut CwBvhNode, s: usize) {
    node.imask |= 1 << s;
    node.child_meta[s] = (24 + s as u8) | 0b0010_0000;
}

/// Which child takes each slot (`u8::MAX`: empty). The traversal visits slot `s ^ octant`
/// first, so a child lying towards the corner direction of slot s should take it (bit 2:
/// -x, bit 1: -y, bit 0: -z). Greedy matching on the child centres' offsets, as in Ylitie
/// et al. 2017: the cheapest free (child, slot) pair first, the first of equals in (child,
/// slot) order.
fn order_slots(boxes: &[Aabb], parent: &Aabb) -> [u8; 8] {
    // cost[2c + h]: child c's costs for slots 4h..4h + 3. Non-finite costs (degenerate
    // boxes) become f32::MAX, so that every child still gets a free slot; taken children and
    // slots become +inf. This runs once per wide node, so it is vectorised and written for
    // latency: minima and masks are reduced as trees, and taken slots are cleared with whole
    // vector selects (clearing single lanes stalled every reload on store forwarding, and a
    // copied array became a memcpy call: 620 ns per node of 8 children, against 340 now).
    let p = parent.center();
    let mut cost = [Vec4::INFINITY; 16];
    for (c, b) in boxes.iter().enumerate() {
        let v = b.center() - p;
        let (x, y, z) = (Vec4::splat(v.x), Vec4::splat(v.y), Vec4::splat(v.z));
        // Slots 0..3 have +x; slot bits 1 and 0 flip y and z.
        let yz = y * Vec4::new(1.0, 1.0, -1.0, -1.0) + z * Vec4::new(1.0, -1.0, 1.0, -1.0);
        for (h, sx) in [(0, x), (1, -x)] {
            let row = sx + yz;
            cost[2 * c + h] = Vec4::select(row.is_finite_mask(), row, Vec4::splat(f32::MAX));
        }
    }
    const LANE: [BVec4A; 4] = [
        BVec4A::new(true, false, false, false),
        BVec4A::new(false, true, false, false),
        BVec4A::new(false, false, true, false),
        BVec4A::new(false, false, false, true),
    ];
    let mut by_slot = [u8::MAX; 8];
    for _ in 0..boxes.len() {
        let v: [Vec4; 8] = std::array::from_fn(|i| cost[i].min(cost[i + 8]));
        let v: [Vec4; 4] = std::array::from_fn(|i| v[i].min(v[i + 4]));
        let m = Vec4::splat(v[0].min(v[2]).min(v[1].min(v[3])).min_element());
        // Bit 8c + s of the mask: child c in slot s costs the minimum; the lowest wins.
        let bits: [u64; 16] = std::array::from_fn(|i| (cost[i].cmpeq(m).bitmask() as u64) << (4 * i));
        let bits: [u64; 4] = std::array::from_fn(|i| bits[4 * i] | bits[4 * i + 1] | bits[4 * i + 2] | bits[4 * i + 3]);
        let bits = (bits[0] | bits[1]) | (bits[2] | bits[3]);
        let best = bits.trailing_zeros() as usize;
        let (c, s) = (best / 8, best % 8);
        by_slot[s] = c as u8;
        cost[2 * c] = Vec4::INFINITY;
        cost[2 * c + 1] = Vec4::INFINITY;
        for row in 0..8 {
            let v = &mut cost[2 * row + s / 4];
            *v = Vec4::select(LANE[s % 4], Vec4::INFINITY, *v);
        }
    }
    by_slot
}

/// Test helpers shared by the builders' tests.
#[cfg(test)]
pub(super) mod testing {
    use glam::Vec3A;
    use obvhs::cwbvh::node::CwBvhNode;
    use obvhs::cwbvh::CwBvh;
    use obvhs::triangle::Triangle;

    /// The builders' input: each triangle's box.
    pub fn boxes(tris: &[Triangle]) -> Vec<obvhs::aabb::Aabb> {
        tris.iter().map(Triangle::aabb).collect()
    }

    /// Small triangles on a few wavy layers: enough for several parallel levels.
    pub fn grid(n: usize) -> Vec<Triangle> {
        (0..n)
            .map(|i| {
                let x = (i % 300) as f32 * 0.1;
                let y = ((i / 300) % 300) as f32 * 0.1;
                let z = (i / 90_000) as f32 * 0.37 + (x * 3.1).sin() * 0.05;
                let v0 = Vec3A::new(x, y, z);
                Triangle { v0, v1: v0 + Vec3A::new(0.08, 0.0, 0.01), v2: v0 + Vec3A::new(0.0, 0.08, 0.02) }
            })
            .collect()
    }

    /// The quantisation step of node `n` on each axis (its `e` exponents decoded).
    pub fn step(n: &CwBvhNode) -> Vec3A {
        Vec3A::from([0, 1, 2].map(|a| f32::from_bits((n.e[a] as u32) << 23)))
    }

    /// Builds with `build` at 1, 2 and 3 threads and asserts that the trees are identical.
    pub fn assert_thread_count_independent(build: impl Fn() -> CwBvh + Sync) {
        let at = |n| rayon::ThreadPoolBuilder::new().num_threads(n).build().unwrap().install(&build);
        let a = at(1);
        for n in [2, 3] {
            let b = at(n);
            assert!(a.nodes == b.nodes && a.primitive_indices == b.primitive_indices, "{n} threads");
        }
    }

    /// Walks the wide BVH: every triangle is reached exactly once, every leaf triangle lies
    /// inside its slot's decoded box, every internal child's box lies inside its slot's box,
    /// and internal children sit at `child_base_idx` in slot order.
    pub fn check(tris: &[Triangle], bvh: &CwBvh, obvhs_validate: bool) {
        let mut seen = vec![0u32; tris.len()];
        // Slack: the decode below rounds in f32; one part in 1e5 of the scene box covers it.
        let eps = Vec3A::splat(1e-5 * (bvh.total_aabb.max - bvh.total_aabb.min).max_element().max(1e-30));
        let mut stack = vec![0usize];
        while let Some(ni) = stack.pop() {
            let n = &bvh.nodes[ni];
            let e = step(n);
            let p = Vec3A::from(n.p);
            let mut internal = 0;
            for s in 0..8 {
                let meta = n.child_meta[s];
                if meta == 0 {
                    continue;
                }
                let lo = p + Vec3A::new(n.child_min_x[s] as f32, n.child_min_y[s] as f32, n.child_min_z[s] as f32) * e - eps;
                let hi = p + Vec3A::new(n.child_max_x[s] as f32, n.child_max_y[s] as f32, n.child_max_z[s] as f32) * e + eps;
                if n.imask & (1 << s) != 0 {
                    assert_eq!(meta, (24 + s as u8) | 0b0010_0000);
                    let ci = n.child_base_idx as usize + internal;
                    internal += 1;
                    let c = &bvh.nodes[ci];
                    let ce = step(c);
                    let cmax = Vec3A::from(c.p) + ce * 255.0;
                    // The child's own box (origin, and at least its quantised children) inside ours.
                    assert!(Vec3A::from(c.p).cmpge(lo).all() && Vec3A::from(c.p).cmple(hi).all());
                    assert!(cmax.cmpge(lo).all());
                    stack.push(ci);
                } else {
                    let count = (meta >> 5).count_ones() as usize;
                    assert!((1..=3).contains(&count) && (meta >> 5).trailing_ones() as usize == count);
                    let first = n.primitive_base_idx as usize + (meta & 0x1f) as usize;
                    for j in first..first + count {
                        let id = bvh.primitive_indices[j] as usize;
                        seen[id] += 1;
                        for v in [tris[id].v0, tris[id].v1, tris[id].v2] {
                            assert!(v.cmpge(lo).all() && v.cmple(hi).all(), "vertex {v} outside {lo}..{hi}");
                        }
                    }
                }
            }
        }
        assert!(seen.iter().all(|&c| c == 1), "each triangle reached exactly once");
        assert_eq!(bvh.primitive_indices.len(), tris.len());
        if obvhs_validate {
            // obvhs' own structural validation (it asserts on what it finds wrong).
            bvh.validate(tris, false);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::Rng;

    /// The greedy matching, written plainly: the cheapest free (child, slot) pair, the first
    /// in (child, slot) order among equals; NaN costs count as f32::MAX.
    fn order_slots_plain(boxes: &[Aabb], parent: &Aabb) -> [u8; 8] {
        let p = parent.center();
        let cost = |c: usize, s: usize| {
            let v = boxes[c].center() - p;
            let sign = |bit: usize| if s & bit != 0 { -1.0 } else { 1.0 };
            let x = sign(4) * v.x + (sign(2) * v.y + sign(1) * v.z);
            if x.is_finite() { x } else { f32::MAX }
        };
        let mut by_slot = [u8::MAX; 8];
        let mut taken = [false; 8];
        for _ in 0..boxes.len() {
            let mut best = (f32::INFINITY, 0, 0);
            for (c, _) in taken.iter().enumerate().take(boxes.len()).filter(|(_, t)| !**t) {
                for s in (0..8).filter(|&s| by_slot[s] == u8::MAX) {
                    if cost(c, s) < best.0 {
                        best = (cost(c, s), c, s);
                    }
                }
            }
            by_slot[best.2] = best.1 as u8;
            taken[best.1] = true;
        }
        by_slot
    }

    /// The vectorised matching gives the plain one's slots, ties and degenerate boxes
    /// included (coordinates on a coarse grid make equal costs common).
    #[test]
    fn order_slots_matches_plain_greedy() {
        let mut rng = crate::sampling::rng::Rng::new(5, 0);
        for case in 0..3000 {
            let n = 1 + case % 8;
            let mut boxes: Vec<Aabb> = (0..n)
                .map(|_| {
                    let c = Vec3A::new(rng.random_range(0..4) as f32, rng.random_range(0..4) as f32, rng.random_range(0..4) as f32);
                    Aabb { min: c - 0.5, max: c + 0.5 }
                })
                .collect();
            if case % 7 == 0 {
                boxes[0].min.x = f32::NAN;
            }
            let parent = Aabb { min: Vec3A::splat(-0.5), max: Vec3A::splat(3.5) };
            assert_eq!(order_slots(&boxes, &parent), order_slots_plain(&boxes, &parent), "case {}: {:?}", case, boxes);
        }
    }

    #[test]
    fn quantisation_step_is_the_least_power_of_two_above() {
        let up = |x: f32| f32::from_bits(x.to_bits() + 1);
        assert_eq!(pow2_ceil([1.0, 0.75, 3.0e-23]), [1.0, 1.0, 2f32.powi(-74)]);
        // One ulp above 2^100: log2 would round to exactly 100, and 2^100 would not cover it.
        let big = 2f32.powi(100);
        assert_eq!(pow2_ceil([up(big), big, up(2f32.powi(-60))]), [2f32.powi(101), big, 2f32.powi(-59)]);
    }
}
