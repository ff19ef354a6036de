//! The exact many-lights sum: every VPL with one shadow ray at every shading point (the
//! reference the clustering integrators are measured against). Parallel over shading points;
//! each point sums its VPLs in index order, then the point and spot lights ([`super::delta`],
//! `direct=vpl`) in light order, so the result does not depend on the threads.

use super::vsl::{geometry, radiance, VplEval};
use crate::geometry::shadow_ray;
use super::delta::DeltaLight;
use super::VplSet;
use crate::accel::Accel;
use crate::geometry::Rgb;
use crate::shading_points::ShadingPoints;
use rayon::prelude::*;

/// Radiance reflected toward the camera at every shading point from the VPLs and the point
/// and spot lights `deltas`, and the number of shadow rays traced (pairs with G = 0 cast
/// none).
pub fn shade(accel: &dyn Accel, pts: &ShadingPoints, vpls: &VplSet, deltas: &[DeltaLight], eval: VplEval) -> (Vec<Rgb>, u64) {
    let res: Vec<(Rgb, u64)> = (0..pts.len())
        .into_par_iter()
        .with_min_len(16)
        .map(|i| shade_point(accel, pts, i, vpls, deltas, eval))
        .collect();
    let rays = res.iter().map(|r| r.1).sum();
    (res.into_iter().map(|r| r.0).collect(), rays)
}

/// The VPL and delta-light sum at shading point `i`.
#[inline]
pub fn shade_point(accel: &dyn Accel, pts: &ShadingPoints, i: usize, vpls: &VplSet, deltas: &[DeltaLight], eval: VplEval) -> (Rgb, u64) {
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
    for d in deltas {
        let Some(t) = d.term(x, n, ng) else { continue };
        rays += 1;
        if !accel.occluded(&d.shadow_ray(x, ng)) {
            sum += t;
        }
    }
    (radiance(pts.albedo[i], sum, 1.0), rays)
}
