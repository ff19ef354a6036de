//! k-nearest-neighbour distances with an implicit, balanced kd-tree (median splits on the
//! widest axis, stored as a permutation plus one split axis per node). Building and every
//! query are deterministic, so radii do not depend on the thread count.

use crate::geometry::Vec3;
use rayon::prelude::*;

pub struct KdTree<'a> {
    pts: &'a [Vec3],
    /// Permutation of point indices; the node of range [lo, hi) is at (lo + hi) / 2.
    idx: Vec<u32>,
    axis: Vec<u8>,
}

impl<'a> KdTree<'a> {
    pub fn build(pts: &'a [Vec3]) -> Self {
        let mut idx: Vec<u32> = (0..pts.len() as u32).collect();
        let mut axis = vec![0u8; pts.len()];
        build_rec(pts, &mut idx, &mut axis);
        KdTree { pts, idx, axis }
    }

    /// Squared distances of the k nearest points to `q`, skipping point `skip`, sorted
    /// ascending, written into `best` (fewer if the set is smaller).
    pub fn knn(&self, q: Vec3, k: usize, skip: u32, best: &mut Vec<(f32, u32)>) {
        best.clear();
        if k == 0 {
            return;
        }
        self.rec(0, self.idx.len(), q, k, skip, best);
    }

    fn rec(&self, lo: usize, hi: usize, q: Vec3, k: usize, skip: u32, best: &mut Vec<(f32, u32)>) {
        if lo >= hi {
            return;
        }
        let mid = (lo + hi) / 2;
        let pi = self.idx[mid];
        let p = self.pts[pi as usize];
        if pi != skip {
            let d2 = (p - q).length_squared();
            if best.len() < k || d2 < best[best.len() - 1].0 {
                let pos = best.partition_point(|&(d, _)| d <= d2);
                best.insert(pos, (d2, pi));
                best.truncate(k);
            }
        }
        let a = self.axis[mid] as usize;
        let diff = q[a] - p[a];
        let (near, far) = if diff < 0.0 { ((lo, mid), (mid + 1, hi)) } else { ((mid + 1, hi), (lo, mid)) };
        self.rec(near.0, near.1, q, k, skip, best);
        if best.len() < k || diff * diff < best[best.len() - 1].0 {
            self.rec(far.0, far.1, q, k, skip, best);
        }
    }
}

fn build_rec(pts: &[Vec3], idx: &mut [u32], axis: &mut [u8]) {
    let n = idx.len();
    if n <= 1 {
        return;
    }
    let (mut lo, mut hi) = (Vec3::splat(f32::INFINITY), Vec3::splat(f32::NEG_INFINITY));
    for &i in idx.iter() {
        lo = lo.min(pts[i as usize]);
        hi = hi.max(pts[i as usize]);
    }
    let ext = hi - lo;
    let a = if ext.x >= ext.y && ext.x >= ext.z { 0 } else if ext.y >= ext.z { 1 } else { 2 };
    let mid = n / 2;
    // Ties broken by index, so the permutation is a pure function of the input.
    idx.select_nth_unstable_by(mid, |&x, &y| pts[x as usize][a].total_cmp(&pts[y as usize][a]).then(x.cmp(&y)));
    axis[mid] = a as u8;
    let (il, ir) = idx.split_at_mut(mid);
    let (al, ar) = axis.split_at_mut(mid);
    let (ir, ar) = (&mut ir[1..], &mut ar[1..]);
    if n > 20_000 {
        rayon::join(|| build_rec(pts, il, al), || build_rec(pts, ir, ar));
    } else {
        build_rec(pts, il, al);
        build_rec(pts, ir, ar);
    }
}

/// Distance from every point to its k-th nearest other point (to the farthest one if there
/// are fewer than k others).
pub fn kth_neighbour_distance(pts: &[Vec3], k: usize) -> Vec<f32> {
    let tree = KdTree::build(pts);
    // Query in tree order, not input order: consecutive queries are then spatial neighbours
    // and walk the same nodes, which keeps millions of VPLs in cache. Each result depends
    // only on its own query, so the order changes nothing.
    let by_tree: Vec<f32> = tree
        .idx
        .par_iter()
        .map_init(Vec::new, |best, &i| {
            tree.knn(pts[i as usize], k, i, best);
            best.last().map_or(0.0, |&(d2, _)| d2.sqrt())
        })
        .collect();
    let mut out = vec![0.0f32; pts.len()];
    for (&i, d) in tree.idx.iter().zip(by_tree) {
        out[i as usize] = d;
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sampling::rng::Rng;

    #[test]
    fn matches_brute_force() {
        let mut r = Rng::new(5, 0);
        let mut pts: Vec<Vec3> = (0..3000).map(|_| Vec3::new(r.f32(), r.f32() * 0.1, r.f32() * 3.0)).collect();
        pts.push(pts[10]); // a coincident pair
        let k = 5;
        let d = kth_neighbour_distance(&pts, k);
        for i in (0..pts.len()).step_by(37).chain([10, pts.len() - 1]) {
            let mut all: Vec<f32> = (0..pts.len()).filter(|&j| j != i).map(|j| (pts[j] - pts[i]).length()).collect();
            all.sort_by(f32::total_cmp);
            assert!((all[k - 1] - d[i]).abs() <= 1e-6, "point {i}: {} vs {}", d[i], all[k - 1]);
        }
    }
}
