//! CWBVH construction: obvhs builds the binary BVH (PLOC plus reinsertion, in parallel),
//! and this module collapses it into obvhs' compressed 8-wide node format, in parallel.
//!
//! Why our own collapse: obvhs' BVH2-to-CWBVH conversion is single-threaded and took half
//! of the build on large scenes (0.15 of 0.31 s on the San Miguel subset's 443 k
//! triangles). This one computes the same thing, the SAH-optimal collapse of Ylitie, Karras
//! and Laine (2017, section 3: per binary node, the cost of the subtree spread over 1..7 wide
//! children, a leaf slot holding at most three triangles), bottom-up on parallel tasks; then
//! lays the wide nodes out top-down, the top levels' subtrees again on parallel tasks, in a
//! fixed order, so the result does not depend on the thread count. Children go into the
//! slots that make front-to-back order cheap for obvhs' traversal. The test
//! `matches_obvhs_conversion` checks that both give the same node count and node areas.
//! (A greedy collapse that opens the largest child was tried first: 5 to 10% fewer rays
//! per second on San Miguel.)

use glam::Vec3A;
use obvhs::aabb::Aabb;
use obvhs::bvh2::node::Bvh2Node;
use obvhs::bvh2::reinsertion::ReinsertionOptimizer;
use obvhs::bvh2::Bvh2;
use obvhs::cwbvh::node::CwBvhNode;
use obvhs::cwbvh::CwBvh;
use obvhs::ploc::PlocBuilder;
use obvhs::triangle::Triangle;
use obvhs::BvhBuildParams;
use rayon::prelude::*;
use std::sync::atomic::{AtomicU32, Ordering::Relaxed};

/// Most triangles in one leaf slot (the node format's limit).
const MAX_LEAF: u32 = 3;
/// Levels of wide nodes whose subtrees are collapsed on parallel tasks (up to 8^2 tasks).
const PAR_LEVELS: u32 = 2;
/// `1 / 255`: child boxes are quantised to 8 bits per plane.
const DENOM: f32 = 1.0 / 255.0;

/// Builds a CWBVH over `tris` (non-empty); `primitive_indices` index `tris`.
pub fn build_cwbvh(tris: &[Triangle], params: BvhBuildParams) -> CwBvh {
    let mut bvh2 = PlocBuilder::with_capacity(tris.len()).build(
        params.ploc_search_distance,
        tris,
        (0..tris.len() as u32).collect(),
        params.sort_precision,
        params.search_depth_threshold,
    );
    ReinsertionOptimizer::default().run(&mut bvh2, params.reinsertion_batch_ratio, None);
    collapse(&bvh2)
}

/// Collapses a binary BVH into a CWBVH whose `primitive_indices` are the BVH2's primitive ids.
pub fn collapse(bvh2: &Bvh2) -> CwBvh {
    let Some(root) = bvh2.nodes.first() else {
        return CwBvh::default();
    };
    let cost = (0..bvh2.nodes.len()).map(|_| Default::default()).collect();
    let c = Collapser { bvh2, cost };
    c.fill_cost(0, 0);
    let (nodes, primitive_indices) = c.subtree(0, PAR_LEVELS);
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

/// One wide node before layout, and the binary nodes below it that become wide nodes.
struct Wide {
    node: CwBvhNode,
    /// Binary nodes that become internal wide children, in slot order.
    internal: [u32; 8],
    n_internal: usize,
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

    /// The wide node for binary node `i`, with `child_base_idx` and `primitive_base_idx` 0;
    /// leaf-slot primitives are appended to `prims` (offsets in `child_meta` are relative to
    /// where they start).
    fn wide(&self, i: u32, prims: &mut Vec<u32>) -> Wide {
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

        let parent = &root.aabb;
        let mut boxes = [Aabb::empty(); 8];
        for (b, &k) in boxes.iter_mut().zip(kids) {
            *b = self.node(k).aabb;
        }
        let by_slot = order_slots(&boxes[..n], parent);

        let mut node = CwBvhNode { p: parent.min.into(), ..Default::default() };
        let e = ((parent.max - parent.min).max(Vec3A::splat(1e-20)) * DENOM).log2().ceil().exp2();
        let rcp_e = 1.0 / e;
        node.e = [0, 1, 2].map(|a| (e[a].to_bits() >> 23) as u8);
        let mut internal = [0u32; 8];
        let mut n_internal = 0;
        let prim_start = prims.len();
        for (s, &j) in by_slot.iter().enumerate() {
            if j == u8::MAX {
                continue; // empty slot: child_meta stays 0
            }
            let (k, b) = (kids[j as usize], &boxes[j as usize]);
            let lo = ((b.min - parent.min) * rcp_e).floor().clamp(Vec3A::ZERO, Vec3A::splat(255.0));
            let hi = ((b.max - parent.min) * rcp_e).ceil().clamp(Vec3A::ZERO, Vec3A::splat(255.0));
            node.child_min_x[s] = lo.x as u8;
            node.child_min_y[s] = lo.y as u8;
            node.child_min_z[s] = lo.z as u8;
            node.child_max_x[s] = hi.x as u8;
            node.child_max_y[s] = hi.y as u8;
            node.child_max_z[s] = hi.z as u8;
            if self.is_leaf_slot(k) {
                // Leaf slot: low 5 bits the offset in the node's primitive range, high 3 bits
                // the count in unary.
                let offset = prims.len() - prim_start;
                self.gather(k, prims);
                let count = prims.len() - prim_start - offset;
                node.child_meta[s] = offset as u8 | (((1u8 << count) - 1) << 5);
            } else {
                node.imask |= 1 << s;
                node.child_meta[s] = (24 + s as u8) | 0b0010_0000;
                internal[n_internal] = k;
                n_internal += 1;
            }
        }
        Wide { node, internal, n_internal }
    }

    /// Nodes and primitives of the wide subtree at binary node `i`, root first, indices
    /// local to the returned vectors. `par` levels below here run on parallel tasks.
    fn subtree(&self, i: u32, par: u32) -> (Vec<CwBvhNode>, Vec<u32>) {
        if par == 0 {
            let mut nodes = vec![CwBvhNode::default()];
            let mut prims = Vec::new();
            self.emit(i, 0, &mut nodes, &mut prims);
            return (nodes, prims);
        }
        let mut prims = Vec::new();
        let Wide { mut node, internal, n_internal } = self.wide(i, &mut prims);
        let parts: Vec<(Vec<CwBvhNode>, Vec<u32>)> = internal[..n_internal].par_iter().map(|&k| self.subtree(k, par - 1)).collect();
        // Layout: this node, its children's roots (consecutive, as the format requires), then
        // each child's remaining nodes.
        let m = parts.len();
        let mut nodes = Vec::with_capacity(1 + parts.iter().map(|p| p.0.len()).sum::<usize>());
        node.child_base_idx = 1;
        node.primitive_base_idx = 0;
        nodes.push(node);
        let mut bases = Vec::with_capacity(m);
        let mut prim_bases = Vec::with_capacity(m);
        let mut base = 1 + m;
        for (pn, pp) in &parts {
            bases.push(base);
            base += pn.len() - 1;
            prim_bases.push(prims.len() as u32);
            prims.extend_from_slice(pp);
        }
        let remap = |c: usize, n: &CwBvhNode| {
            let mut n = *n;
            // Local index j >= 1 of child c moves to bases[c] + j - 1 (0 is its root).
            n.child_base_idx = (bases[c] + (n.child_base_idx as usize).max(1) - 1) as u32;
            n.primitive_base_idx += prim_bases[c];
            n
        };
        for (c, (pn, _)) in parts.iter().enumerate() {
            nodes.push(remap(c, &pn[0]));
        }
        for (c, (pn, _)) in parts.iter().enumerate() {
            nodes.extend(pn[1..].iter().map(|n| remap(c, n)));
        }
        (nodes, prims)
    }

    /// Sequential collapse of binary node `i` into `nodes[at]` and what lies below it.
    fn emit(&self, i: u32, at: usize, nodes: &mut Vec<CwBvhNode>, prims: &mut Vec<u32>) {
        let start = prims.len() as u32;
        let Wide { mut node, internal, n_internal } = self.wide(i, prims);
        node.primitive_base_idx = start;
        let base = nodes.len();
        node.child_base_idx = base as u32;
        nodes[at] = node;
        nodes.resize(base + n_internal, CwBvhNode::default());
        for (o, &k) in internal[..n_internal].iter().enumerate() {
            self.emit(k, base + o, nodes, prims);
        }
    }
}

/// Which child takes each slot (`u8::MAX`: empty). The traversal visits slot `s ^ octant`
/// first, so a child lying towards the corner direction of slot s should take it (bit 2:
/// -x, bit 1: -y, bit 0: -z). Greedy matching on the child centres' offsets, as in Ylitie
/// et al. 2017.
fn order_slots(boxes: &[Aabb], parent: &Aabb) -> [u8; 8] {
    let p = parent.center();
    let mut cost = [[0.0f32; 8]; 8];
    for (c, b) in boxes.iter().enumerate() {
        let v = b.center() - p;
        for (s, x) in cost[c].iter_mut().enumerate() {
            let sx = if s & 4 != 0 { -v.x } else { v.x };
            let sy = if s & 2 != 0 { -v.y } else { v.y };
            let sz = if s & 1 != 0 { -v.z } else { v.z };
            *x = sx + sy + sz;
        }
    }
    let mut by_slot = [u8::MAX; 8];
    let mut placed = [false; 8];
    for _ in 0..boxes.len() {
        let mut best = (f32::INFINITY, usize::MAX, usize::MAX);
        for (c, row) in cost.iter().enumerate().take(boxes.len()) {
            if placed[c] {
                continue;
            }
            for (s, &x) in row.iter().enumerate() {
                // `best.1 == MAX` also takes NaN costs (degenerate boxes): every child gets a slot.
                if by_slot[s] == u8::MAX && (x < best.0 || best.1 == usize::MAX) {
                    best = (x, c, s);
                }
            }
        }
        placed[best.1] = true;
        by_slot[best.2] = best.1 as u8;
    }
    by_slot
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Small triangles on a few wavy layers: enough for several parallel levels.
    fn grid(n: usize) -> Vec<Triangle> {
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

    /// Walks the wide BVH: every triangle is reached exactly once, every leaf triangle lies
    /// inside its slot's decoded box, every internal child's box lies inside its slot's box,
    /// and internal children sit at `child_base_idx` in slot order.
    fn check(tris: &[Triangle], bvh: &CwBvh, obvhs_validate: bool) {
        let mut seen = vec![0u32; tris.len()];
        // Slack: the decode below rounds in f32; one part in 1e5 of the scene box covers it.
        let eps = Vec3A::splat(1e-5 * (bvh.total_aabb.max - bvh.total_aabb.min).max_element().max(1e-30));
        let mut stack = vec![0usize];
        while let Some(ni) = stack.pop() {
            let n = &bvh.nodes[ni];
            let e = Vec3A::from([0, 1, 2].map(|a| f32::from_bits((n.e[a] as u32) << 23)));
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
                    let ce = Vec3A::from([0, 1, 2].map(|a| f32::from_bits((c.e[a] as u32) << 23)));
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

    /// Same node count and a SAH cost within 0.1% of obvhs' own conversion of the same
    /// binary BVH: both compute Ylitie et al.'s optimal collapse; only ties may differ.
    #[test]
    fn matches_obvhs_conversion() {
        let tris = grid(50_000);
        let p = BvhBuildParams::medium_build();
        let mut bvh2 = PlocBuilder::with_capacity(tris.len()).build(
            p.ploc_search_distance,
            &tris,
            (0..tris.len() as u32).collect(),
            p.sort_precision,
            p.search_depth_threshold,
        );
        ReinsertionOptimizer::default().run(&mut bvh2, p.reinsertion_batch_ratio, None);
        let ours = collapse(&bvh2);
        let theirs = obvhs::cwbvh::bvh2_to_cwbvh::bvh2_to_cwbvh(&bvh2, 3, true, false);
        assert_eq!(ours.nodes.len(), theirs.nodes.len());
        let sah = |b: &CwBvh| -> f64 {
            b.nodes
                .iter()
                .map(|n| {
                    let e = Vec3A::from([0, 1, 2].map(|a| f32::from_bits((n.e[a] as u32) << 23))) * 255.0;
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
            check(&tris, &build_cwbvh(&tris, BvhBuildParams::medium_build()), true);
        }
    }

    #[test]
    fn coincident_triangles() {
        // 5,000 copies of one triangle: every box is the same, slot costs tie.
        let t = Triangle { v0: Vec3A::ZERO, v1: Vec3A::X, v2: Vec3A::Y };
        let tris = vec![t; 5000];
        // PLOC chains identical boxes (binary depth 5,000 here), deeper than obvhs' validation
        // accepts, so only our own walk checks this tree.
        check(&tris, &build_cwbvh(&tris, BvhBuildParams::medium_build()), false);
    }

    #[test]
    fn collapse_is_thread_count_independent() {
        let tris = grid(120_000);
        let build = |n| {
            let pool = rayon::ThreadPoolBuilder::new().num_threads(n).build().unwrap();
            pool.install(|| build_cwbvh(&tris, BvhBuildParams::medium_build()))
        };
        let a = build(1);
        for n in [2, 3] {
            let b = build(n);
            assert!(a.nodes == b.nodes && a.primitive_indices == b.primitive_indices, "{n} threads");
        }
    }
}
