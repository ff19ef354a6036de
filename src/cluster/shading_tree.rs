//! The shading-point tree T_E (Section 4.1): the octree over the camera's shading points,
//! each node with its bounding sphere (the octree's) and the bounding cone of its points'
//! shading normals (axis, half-angle θ, the paper's normal-cone criterion θ(c_E) ≤ α).
//!
//! The points a traversal reads (position, normals) are copied into tree order, so that a
//! node's points, and a whole subtree's, are one contiguous range; `order` maps a tree
//! position back to the point's index in camera order.

use super::cone::Cone;
use super::octree::{self, Octree, Sphere};
use crate::geometry::{SurfacePoint, Vec3};
use crate::shading_points::ShadingPoints;
use rayon::prelude::*;

pub struct ShadingTree {
    pub octree: Octree,
    /// Tree order → camera order.
    pub order: Vec<u32>,
    pub position: Vec<Vec3>,
    pub normal: Vec<Vec3>,
    pub ng: Vec<Vec3>,
    /// Normal cone per node.
    pub cone: Vec<Cone>,
}

/// Bytes per shading-tree node: the octree's (node, parent, sphere, box) and the cone.
pub const BYTES_PER_NODE: u64 = octree::BYTES_PER_NODE + std::mem::size_of::<Cone>() as u64;
/// Bytes per point the tree holds: the octree's order and ours, and the tree-order copies of
/// position, shading and geometric normal.
pub const BYTES_PER_TREE_POINT: u64 = octree::BYTES_PER_ITEM + 4 + 3 * std::mem::size_of::<Vec3>() as u64;
/// Bytes per point the build needs on top, freed when it ends: the sorted (Morton code,
/// index) keys (16) and the positions in tree order (12).
pub const BUILD_BYTES_PER_POINT: u64 = 28;

/// What building the tree over `n` points with leaves of `leafsize` will allocate: the
/// points' share exactly, the nodes estimated as `NODES_PER_LEAF_SLOT` n / leafsize (an
/// octree's node count depends on the points' layout).
pub fn estimate_bytes(n: usize, leafsize: usize) -> u64 {
    let nodes = (n as u64 * NODES_PER_LEAF_SLOT).div_ceil(leafsize.max(1) as u64);
    n as u64 * (BYTES_PER_TREE_POINT + BUILD_BYTES_PER_POINT) + nodes * BYTES_PER_NODE
}

/// The estimate's nodes per point times the leaf size: an upper estimate, not a bound (the
/// plain octree's leaves hold 1 to leafsize points; the measured ratio is in
/// MEASUREMENTS.md, "Multi-view and memory").
pub const NODES_PER_LEAF_SLOT: u64 = 4;

impl ShadingTree {
    pub fn build(pts: &ShadingPoints, leafsize: usize) -> ShadingTree {
        let octree = Octree::build(&pts.position, leafsize);
        let order = octree.order().to_vec();
        let take = |col: &[Vec3]| -> Vec<Vec3> { order.par_iter().map(|&i| col[i as usize]).collect() };
        let (position, normal, ng) = (take(&pts.position), take(&pts.normal), take(&pts.ng));
        let cone = octree.fold_up_values(
            |id| Cone::of(normal[octree.node(id).range()].iter().copied()),
            |id, ch| {
                let parts: Vec<(Cone, f32)> = octree.node(id).children().zip(ch).map(|(c, &k)| (k, octree.node(c).len() as f32)).collect();
                Cone::union(&parts)
            },
        );
        ShadingTree { octree, order, position, normal, ng, cone }
    }

    /// Tree position `k` as a receiving surface point.
    #[inline]
    pub fn surface(&self, k: usize) -> SurfacePoint {
        SurfacePoint { p: self.position[k], n: self.normal[k], ng: self.ng[k] }
    }

    pub fn root(&self) -> Option<u32> {
        self.octree.root()
    }
    pub fn sphere(&self, n: u32) -> Sphere {
        self.octree.spheres()[n as usize]
    }
    /// Bytes of the tree and its tree-order copies.
    pub fn bytes(&self) -> u64 {
        let n = self.octree.num_nodes() as u64;
        self.octree.stats().bytes as u64 + n * std::mem::size_of::<Cone>() as u64 + self.order.len() as u64 * (BYTES_PER_TREE_POINT - octree::BYTES_PER_ITEM)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::shading_points::ShadingPoint;
    use crate::geometry::{Rgb, Vec2};

    #[test]
    fn cones_hold_normals_and_order_maps_back() {
        let pts: ShadingPoints = (0..3000)
            .map(|i| {
                let t = i as f32 * 0.01;
                let n = Vec3::new(t.sin() * 0.3, 0.0, 1.0).normalize();
                ShadingPoint { position: Vec3::new(t.cos() * t, t.sin() * t, 0.1 * t), normal: n, ng: n, albedo: Rgb::ONE, wo: n, weight: 1.0, p_film: Vec2::ZERO, emitted: Rgb::ZERO, key: 0 }
            })
            .collect();
        let t = ShadingTree::build(&pts, 8);
        for id in 0..t.octree.num_nodes() as u32 {
            let c = t.cone[id as usize];
            for k in t.octree.node(id).range() {
                assert!(super::super::cone::angle(c.axis, t.normal[k]) <= c.theta + 1e-4);
                assert_eq!(t.position[k], pts.position[t.order[k] as usize]);
            }
        }
        // A flat patch: one normal, θ exactly 0 (the α = 0 criterion still clusters it).
        let flat: ShadingPoints = (0..100)
            .map(|i| ShadingPoint { position: Vec3::new(i as f32 * 0.37 % 1.0, i as f32 * 0.13 % 1.0, 0.0), normal: Vec3::Z, ng: Vec3::Z, albedo: Rgb::ONE, wo: Vec3::Z, weight: 1.0, p_film: Vec2::ZERO, emitted: Rgb::ZERO, key: 0 })
            .collect();
        let f = ShadingTree::build(&flat, 8);
        assert!(f.cone.iter().all(|c| c.theta == 0.0));
    }
}
