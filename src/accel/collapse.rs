//! CWBVH construction: obvhs builds the binary BVH (PLOC plus reinsertion, in parallel),
//! and this module collapses it into obvhs' compressed 8-wide node format, in parallel.
//!
//! Why our own collapse: obvhs' BVH2-to-CWBVH conversion is single-threaded and was half of
//! the build on large scenes. This one computes the same thing, the SAH-optimal collapse of Ylitie, Karras
//! and Laine (2017, section 3: per binary node, the cost of the subtree spread over 1..7 wide
//! children, a leaf slot holding at most three triangles), bottom-up on parallel tasks; then
//! [`super::wide::layout`] lays the wide nodes out top-down, the top levels' subtrees again
//! on parallel tasks, in a fixed order, so the result does not depend on the thread count.
//! Children go into the slots that make front-to-back order cheap for obvhs' traversal. The test
//! `matches_obvhs_conversion` checks that both give the same node count and node areas.
//! SAH-optimal rather than greedy (opening the largest child): the greedy trees traced
//! slower.

use obvhs::aabb::Aabb;
use obvhs::bvh2::node::Bvh2Node;
use obvhs::bvh2::reinsertion::ReinsertionOptimizer;
use obvhs::bvh2::Bvh2;
use obvhs::cwbvh::CwBvh;
use obvhs::ploc::PlocBuilder;
use obvhs::{Boundable, BvhBuildParams};
use super::wide::{layout, quantise, set_internal, set_leaf, Internal, Wide, WideSource};
use std::sync::atomic::{AtomicU32, Ordering::Relaxed};

/// Most triangles in one leaf slot (the node format's limit).
const MAX_LEAF: u32 = 3;
/// Levels of wide nodes whose subtrees are collapsed on parallel tasks (up to 8^2 tasks).
const PAR_LEVELS: u32 = 2;

/// Builds a CWBVH over the primitive `boxes` (non-empty); `primitive_indices` index `boxes`.
pub(super) fn build_cwbvh(boxes: &[Aabb], params: BvhBuildParams) -> CwBvh {
    collapse(&ploc_bvh2(boxes, params))
}

/// obvhs' PLOC build over `prims` (one leaf each, ids their indices) and its reinsertion
/// pass, with `params`' settings.
pub(super) fn ploc_bvh2<T: Boundable>(prims: &[T], params: BvhBuildParams) -> Bvh2 {
    let mut bvh2 = PlocBuilder::with_capacity(prims.len()).build(
        params.ploc_search_distance,
        prims,
        (0..prims.len() as u32).collect(),
        params.sort_precision,
        params.search_depth_threshold,
    );
    ReinsertionOptimizer::default().run(&mut bvh2, params.reinsertion_batch_ratio, None);
    bvh2
}

/// Collapses a binary BVH into a CWBVH whose `primitive_indices` are the BVH2's primitive ids.
pub(super) fn collapse(bvh2: &Bvh2) -> CwBvh {
    let Some(root) = bvh2.nodes.first() else {
        return CwBvh::default();
    };
    let cost = (0..bvh2.nodes.len()).map(|_| Default::default()).collect();
    let c = Collapser { bvh2, cost };
    c.fill_cost(0, 0);
    let (nodes, primitive_indices) = layout(&c, 0, PAR_LEVELS);
    CwBvh { nodes, primitive_indices, total_aabb: root.aabb, exact_node_aabbs: None, uses_spatial_splits: false }
}

struct Collapser<'a> {
    bvh2: &'a Bvh2,
    /// `cost[n][i - 1]`: SAH cost of binary node n's subtree spread over at most i wide
    /// children (i = 1..7), as f32 bits; `cost[n][7]`: its primitive count, capped at
    /// 255. Atomics only so that parallel tasks can fill disjoint entries; every entry is
    /// written once, before any read of it.
    cost: Vec<[AtomicU32; 8]>,
}

/// Cost of a wide node relative to a primitive test (Ylitie et al.'s c_node = 1, c_prim = 0.3).
const PRIM_COST: f32 = 0.3;
/// Binary levels of the cost pass run as parallel tasks (2^10 tasks at most).
const PAR_COST_DEPTH: u32 = 10;

/// Least cost of giving `k` wide children to the left subtree (row `cl`) and `j - k` to the
/// right (row `cr`), and that `k`.
fn split_cost(cl: &[f32; 7], cr: &[f32; 7], j: usize) -> (f32, usize) {
    let mut best = (f32::INFINITY, 1);
    for k in 1..j {
        let c = cl[k - 1] + cr[j - k - 1];
        if c < best.0 {
            best = (c, k);
        }
    }
    best
}

impl Collapser<'_> {
    fn node(&self, i: u32) -> &Bvh2Node {
        &self.bvh2.nodes[i as usize]
    }

    fn costs(&self, n: u32) -> [f32; 7] {
        let row = &self.cost[n as usize];
        std::array::from_fn(|i| f32::from_bits(row[i].load(Relaxed)))
    }

    fn cost(&self, n: u32, i: usize) -> f32 {
        f32::from_bits(self.cost[n as usize][i - 1].load(Relaxed))
    }

    /// Cost of spreading node n's two children over `j` wide children, and the split `k`
    /// (left gets k) that achieves it.
    fn distribute(&self, n: u32, j: usize) -> (f32, usize) {
        let l = self.node(n).first_index;
        split_cost(&self.costs(l), &self.costs(l + 1), j)
    }

    /// Primitive count of the subtree at `n`, filling the cost table below it.
    fn fill_cost(&self, n: u32, depth: u32) -> u32 {
        let node = self.node(n);
        let area = node.aabb.half_area();
        let mut c = [f32::INFINITY; 7];
        let prims = if node.prim_count > 0 {
            // A binary leaf is one leaf slot however many children are allowed.
            c = [area * PRIM_COST * node.prim_count as f32; 7];
            node.prim_count
        } else {
            let l = node.first_index;
            let (a, b) = if depth < PAR_COST_DEPTH {
                rayon::join(|| self.fill_cost(l, depth + 1), || self.fill_cost(l + 1, depth + 1))
            } else {
                (self.fill_cost(l, depth + 1), self.fill_cost(l + 1, depth + 1))
            };
            let prims = a + b;
            // The children's rows, read once: this is the hot loop of the pass.
            let (cl, cr) = (self.costs(l), self.costs(l + 1));
            let leaf = if prims <= MAX_LEAF { area * PRIM_COST * prims as f32 } else { f32::INFINITY };
            c[0] = leaf.min(area + split_cost(&cl, &cr, 8).0);
            for i in 2..=7 {
                c[i - 1] = c[i - 2].min(split_cost(&cl, &cr, i).0);
            }
            prims
        };
        let entry = &self.cost[n as usize];
        for (dst, v) in entry.iter().zip(c) {
            dst.store(v.to_bits(), Relaxed);
        }
        entry[7].store(prims.min(255), Relaxed);
        prims
    }

    /// Whether the single wide child at binary node n is a leaf slot: the leaf cost is what
    /// `fill_cost` kept for one child.
    fn is_leaf_slot(&self, n: u32) -> bool {
        let count = self.cost[n as usize][7].load(Relaxed);
        count <= MAX_LEAF && self.cost(n, 1) == self.node(n).aabb.half_area() * PRIM_COST * count as f32
    }

    /// The wide children of binary node n spread over (at most) `j` of them.
    fn expand(&self, n: u32, j: usize, out: &mut [u32; 8], len: &mut usize) {
        let mut j = j;
        // cost(n, j) is the minimum over fewer children or a distribution over exactly j.
        while j > 1 && self.cost(n, j) == self.cost(n, j - 1) {
            j -= 1;
        }
        if j == 1 {
            out[*len] = n;
            *len += 1;
            return;
        }
        let (_, k) = self.distribute(n, j);
        let l = self.node(n).first_index;
        self.expand(l, k, out, len);
        self.expand(l + 1, j - k, out, len);
    }

    /// Appends the primitive ids of the subtree at `i` in tree order.
    fn gather(&self, i: u32, out: &mut Vec<u32>) {
        let n = self.node(i);
        if n.prim_count > 0 {
            let first = n.first_index as usize;
            out.extend_from_slice(&self.bvh2.primitive_indices[first..first + n.prim_count as usize]);
        } else {
            self.gather(n.first_index, out);
            self.gather(n.first_index + 1, out);
        }
    }
}

impl WideSource for Collapser<'_> {
    type Node = u32;

    fn wide(&self, i: u32, prims: &mut Vec<u32>) -> Wide<u32> {
        let root = self.node(i);
        let mut kid = [0u32; 8];
        let mut n = 0usize;
        if root.prim_count > 0 {
            // A one-leaf tree: a wide node with a single leaf slot.
            kid[0] = i;
            n = 1;
        } else {
            let (_, k) = self.distribute(i, 8);
            self.expand(root.first_index, k, &mut kid, &mut n);
            self.expand(root.first_index + 1, 8 - k, &mut kid, &mut n);
        }
        let kids = &kid[..n];
        let mut boxes = [Aabb::empty(); 8];
        for (b, &k) in boxes.iter_mut().zip(kids) {
            *b = self.node(k).aabb;
        }
        let (mut node, by_slot) = quantise(&root.aabb, &boxes[..n], kids.iter().all(|&k| self.is_leaf_slot(k)));
        let mut internal = Internal::new();
        let prim_start = prims.len();
        for (s, &j) in by_slot.iter().enumerate() {
            if j == u8::MAX {
                continue; // empty slot: child_meta stays 0
            }
            let k = kids[j as usize];
            if self.is_leaf_slot(k) {
                let offset = prims.len() - prim_start;
                self.gather(k, prims);
                set_leaf(&mut node, s, offset, prims.len() - prim_start - offset);
            } else {
                set_internal(&mut node, s);
                internal.push(k);
            }
        }
        Wide { node, internal }
    }
}

#[cfg(test)]
mod tests {
    use super::super::wide::testing::{assert_thread_count_independent, boxes, check, grid, step};
    use super::*;
    use glam::Vec3A;
    use obvhs::triangle::Triangle;

    /// Same node count and a SAH cost within 0.1% of obvhs' own conversion of the same
    /// binary BVH: both compute Ylitie et al.'s optimal collapse; only ties may differ.
    #[test]
    fn matches_obvhs_conversion() {
        let bvh2 = ploc_bvh2(&boxes(&grid(50_000)), BvhBuildParams::medium_build());
        let ours = collapse(&bvh2);
        let theirs = obvhs::cwbvh::bvh2_to_cwbvh::bvh2_to_cwbvh(&bvh2, 3, true, false);
        assert_eq!(ours.nodes.len(), theirs.nodes.len());
        let sah = |b: &CwBvh| -> f64 {
            b.nodes
                .iter()
                .map(|n| {
                    let e = step(n) * 255.0;
                    ((e.x * e.y + e.y * e.z + e.z * e.x) as f64).max(0.0)
                })
                .sum()
        };
        let (a, b) = (sah(&ours), sah(&theirs));
        assert!((a - b).abs() <= 1e-3 * b, "node-area sums {a} vs {b}");
    }

    #[test]
    fn collapse_is_complete_and_encloses() {
        for n in [1, 2, 3, 4, 9, 1000, 150_000] {
            let tris = grid(n);
            check(&tris, &build_cwbvh(&boxes(&tris), BvhBuildParams::medium_build()), true);
        }
    }

    #[test]
    fn coincident_triangles() {
        // 5,000 copies of one triangle: every box is the same, slot costs tie.
        let t = Triangle { v0: Vec3A::ZERO, v1: Vec3A::X, v2: Vec3A::Y };
        let tris = vec![t; 5000];
        // PLOC chains identical boxes (binary depth 5,000 here), deeper than obvhs' validation
        // accepts, so only our own walk checks this tree.
        check(&tris, &build_cwbvh(&boxes(&tris), BvhBuildParams::medium_build()), false);
    }

    #[test]
    fn collapse_is_thread_count_independent() {
        let b = boxes(&grid(120_000));
        assert_thread_count_independent(|| build_cwbvh(&b, BvhBuildParams::medium_build()));
    }
}
