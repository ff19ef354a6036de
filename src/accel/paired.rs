//! PLOC over pairs of triangles: the PLOC build of [`super::collapse`] with half the input.
//!
//! Why: on scenes with many large triangles (where the binned builder's trees are worse, see
//! [`super::policy::choose_builder`]) the PLOC build, its reinsertion and the collapse are
//! most of the load. Small triangles that are neighbours in Morton order are paired first
//! (the leaves of a binary radix tree over their Morton codes with at most two triangles
//! each), and PLOC clusters the pairs; a pair is one binary leaf, which the SAH-optimal
//! collapse may still merge with its neighbours into a three-triangle leaf slot. Large
//! triangles (box diagonal above 1% of the scene's) stay single: paired with a neighbour they
//! would inflate its box. The trees trace as well as plain PLOC's, and every stage of the
//! build has half the input.
//!
//! Below [`super::policy::MIN_PAIRED`] triangles the accelerator builds plain PLOC: the
//! build takes tens of milliseconds there, and pairs cost a few percent more work per ray.
//! (Figures: MEASUREMENTS.md.)

use super::collapse::{collapse, ploc_bvh2};
use super::policy::large_triangle_limit;
use glam::Vec3A;
use obvhs::aabb::Aabb;
use obvhs::cwbvh::CwBvh;
use obvhs::BvhBuildParams;
use rayon::prelude::*;

/// Builds a CWBVH over the triangles' `boxes` (non-empty); `primitive_indices` index `boxes`.
pub(super) fn build_cwbvh(boxes: &[Aabb], params: BvhBuildParams) -> CwBvh {
    let scene = boxes.par_iter().copied().reduce(Aabb::empty, |a, b| a.union(&b));
    let limit = large_triangle_limit(&scene);
    // Sort keys: the Morton code of each small triangle's centroid above its index (unique
    // keys, so the order is the same at any thread count). Large triangles stay single.
    let index_bits = u64::BITS - (boxes.len() as u64).leading_zeros();
    let axis_bits = (u64::BITS - index_bits) / 3;
    let cells = ((1u32 << axis_bits) - 1) as f32;
    let scale = Vec3A::splat(cells) / scene.diagonal().max(Vec3A::splat(f32::MIN_POSITIVE));
    let is_large = |b: &Aabb| b.diagonal().length() > limit;
    let mut keys: Vec<u64> = boxes
        .par_iter()
        .enumerate()
        .filter(|(_, b)| !is_large(b))
        .map(|(i, b)| morton(((b.center() - scene.min) * scale).into(), cells) << index_bits | i as u64)
        .collect();
    keys.par_sort_unstable();
    let large = boxes.par_iter().enumerate().filter(|(_, b)| is_large(b)).map(|(i, _)| i as u64);
    let small = keys.len();
    keys.par_extend(large);
    let mut groups = pairs(&keys[..small], index_bits, 0);
    groups.extend((small..keys.len()).map(|i| (i as u32, 1u32)));
    let tri = |k: u64| (k & ((1 << index_bits) - 1)) as u32;

    let group_boxes: Vec<Aabb> = groups
        .par_iter()
        .map(|&(start, len)| {
            keys[start as usize..(start + len) as usize].iter().fold(Aabb::empty(), |a, &k| a.union(&boxes[tri(k) as usize]))
        })
        .collect();
    let mut bvh2 = ploc_bvh2(&group_boxes, params);

    // Each leaf (one group) becomes a leaf of the group's triangles, in node order.
    let mut prims = Vec::with_capacity(boxes.len());
    for node in bvh2.nodes.iter_mut().filter(|n| n.prim_count > 0) {
        debug_assert_eq!(node.prim_count, 1);
        let (start, len) = groups[bvh2.primitive_indices[node.first_index as usize] as usize];
        node.first_index = prims.len() as u32;
        node.prim_count = len;
        prims.extend(keys[start as usize..(start + len) as usize].iter().map(|&k| tri(k)));
    }
    bvh2.primitive_indices = prims;
    collapse(&bvh2)
}

/// The Morton code ([`crate::morton`]) of the cell coordinates `q`, each clamped to
/// `0..=cells` (at most 21 bits; x highest).
fn morton(q: [f32; 3], cells: f32) -> u64 {
    let c = |v: f32| v.clamp(0.0, cells) as u32;
    crate::morton::encode(c(q[0]), c(q[1]), c(q[2]))
}

/// The leaves of the binary radix tree over the sorted `keys` (codes above `index_bits`;
/// the first key lies at `offset` in the full list) that hold at most two keys, as (start,
/// length). A range splits at the highest bit in which its first and last codes differ, or
/// in the middle where they are equal.
fn pairs(keys: &[u64], index_bits: u32, offset: usize) -> Vec<(u32, u32)> {
    let n = keys.len();
    if n <= 2 {
        return if n > 0 { vec![(offset as u32, n as u32)] } else { Vec::new() };
    }
    let (first, last) = (keys[0] >> index_bits, keys[n - 1] >> index_bits);
    let mid = if first == last {
        n / 2
    } else {
        let bit = 63 - (first ^ last).leading_zeros();
        // The first code with that bit set (the codes share every higher bit).
        let cut = (first >> bit | 1) << bit;
        keys.partition_point(|&k| k >> index_bits < cut)
    };
    let (l, r) = keys.split_at(mid);
    let (mut a, b) = if n >= 1 << 15 {
        rayon::join(|| pairs(l, index_bits, offset), || pairs(r, index_bits, offset + mid))
    } else {
        (pairs(l, index_bits, offset), pairs(r, index_bits, offset + mid))
    };
    a.extend(b);
    a
}

#[cfg(test)]
mod tests {
    use super::super::wide::testing::{assert_thread_count_independent, boxes, check, grid};
    use super::*;

    #[test]
    fn morton_interleaves_x_highest() {
        let max = ((1 << 21) - 1) as f32;
        assert_eq!(morton([1.0, 0.0, 0.0], max), 0b100);
        assert_eq!(morton([0.0, 1.0, 0.0], max), 0b010);
        assert_eq!(morton([0.0, 0.0, 1.0], max), 0b001);
        assert_eq!(morton([3.0, 0.0, 1.0], max), 0b100_101);
        assert_eq!(morton([max; 3], max), (1u64 << 63) - 1);
        assert_eq!(morton([-5.0, f32::NAN, 1e30], 15.0), morton([0.0, 0.0, 15.0], 15.0));
        assert_eq!(morton([15.0; 3], 15.0), (1 << 12) - 1);
    }

    /// Every key lands in exactly one group of one or two, in order; equal codes split in the
    /// middle; keys that differ in a high bit are never paired across it.
    #[test]
    fn radix_tree_leaves_are_pairs() {
        // Codes above 4 index bits.
        let keys: Vec<u64> = [0u64, 1, 2, 3, 3, 3, 8, 9, 1 << 40].iter().enumerate().map(|(i, &c)| c << 4 | i as u64).collect();
        assert_eq!(pairs(&keys, 4, 0), [(0, 2), (2, 1), (3, 1), (4, 2), (6, 2), (8, 1)]);
        assert_eq!(pairs(&keys[6..], 4, 6), [(6, 2), (8, 1)]);
        assert!(pairs(&keys[..0], 4, 0).is_empty());
    }

    #[test]
    fn paired_build_is_complete_and_encloses() {
        let p = BvhBuildParams::medium_build();
        // Below and above MIN_PAIRED; the second with a fifth of its triangles large.
        check(&grid(1000), &build_cwbvh(&boxes(&grid(1000)), p), true);
        let mut tris = grid(120_000);
        for t in tris.iter_mut().step_by(5) {
            t.v1 = t.v0 + Vec3A::new(25.0, 0.0, 0.0);
        }
        check(&tris, &build_cwbvh(&boxes(&tris), p), true);
    }

    #[test]
    fn paired_build_is_thread_count_independent() {
        let b = boxes(&grid(120_000));
        assert_thread_count_independent(|| build_cwbvh(&b, BvhBuildParams::medium_build()));
    }
}
