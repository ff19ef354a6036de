//! The exact many-lights sum: every VPL with one shadow ray at every shading point (the
//! reference the clustering integrators are measured against). Parallel over shading points;
//! each point sums its VPLs in index order, so the result does not depend on the threads.

use super::vsl::{geometry, radiance, VplEval};
use crate::geometry::shadow_ray;
use super::VplSet;
use crate::accel::Accel;
use crate::geometry::Rgb;
use crate::shading_points::ShadingPoints;
use rayon::prelude::*;

/// Indirect radiance reflected toward the camera at every shading point, and the number of
/// shadow rays traced (pairs with G = 0 cast none).
pub fn shade(accel: &dyn Accel, pts: &ShadingPoints, vpls: &VplSet, eval: VplEval) -> (Vec<Rgb>, u64) {
    let res: Vec<(Rgb, u64)> = (0..pts.len())
        .into_par_iter()
        .with_min_len(16)
        .map(|i| shade_point(accel, pts, i, vpls, eval))
        .collect();
    let rays = res.iter().map(|r| r.1).sum();
    (res.into_iter().map(|r| r.0).collect(), rays)
}

/// The VPL sum at shading point `i`.
#[inline]
pub fn shade_point(accel: &dyn Accel, pts: &ShadingPoints, i: usize, vpls: &VplSet, eval: VplEval) -> (Rgb, u64) {
    let (x, n, ng) = (pts.position[i], pts.normal[i], pts.ng[i]);
    let mut sum = Rgb::ZERO;
    let mut rays = 0;
    for j in 0..vpls.len() {
        let (y, ny) = (vpls.position[j], vpls.normal[j]);
        let g = geometry(eval, x, n, y, ny, vpls.radius[j]);
        if !(g > 0.0) {
            continue;
        }
        rays += 1;
        if accel.occluded(&shadow_ray(x, ng, y, ny)) {
            continue;
        }
        sum += vpls.power[j] * g;
    }
    (radiance(pts.albedo[i], sum, 1.0), rays)
}
