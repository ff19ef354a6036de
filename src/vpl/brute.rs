//! The exact many-lights sum: every VPL with one shadow ray at every shading point (the
//! reference the clustering integrators are measured against). Parallel over shading points;
//! each point sums its VPLs in index order, then the point and spot lights ([`super::delta`],
//! `direct=vpl`) in light order, so the result does not depend on the threads.
//!
//! [`vpl_term`] and [`delta_term`] are the one exact evaluation of a light: the light cut's
//! leaves (`cluster::cut`) call them too, so a cut of single VPLs is this sum.

use super::delta::DeltaLight;
use super::vsl::{geometry, irradiance, reflected, VplEval};
use super::VplSet;
use crate::accel::Accel;
use crate::geometry::{shadow_ray, Rgb, SurfacePoint};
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

/// The VPL and delta-light sum at shading point `i`: its reflected radiance and shadow rays.
#[inline]
pub fn shade_point(accel: &dyn Accel, pts: &ShadingPoints, i: usize, vpls: &VplSet, deltas: &[DeltaLight], eval: VplEval) -> (Rgb, u64) {
    let at = pts.surface(i);
    let mut e = Rgb::ZERO;
    let mut rays = 0u32;
    for s in 0..vpls.len() {
        e += vpl_term(accel, eval, &at, vpls, s, true, &mut rays);
    }
    for d in deltas {
        e += delta_term(accel, &at, d, true, &mut rays);
    }
    (reflected(pts.albedo[i], e), rays as u64)
}

/// The irradiance VPL `s` of `vpls` gives the point `at`, occluded or not by one shadow ray
/// (traced only where G > 0, and only if `shadows`; counted in `rays`).
#[inline(always)]
pub fn vpl_term(accel: &dyn Accel, eval: VplEval, at: &SurfacePoint, vpls: &VplSet, s: usize, shadows: bool, rays: &mut u32) -> Rgb {
    let (y, ny) = (vpls.position[s], vpls.normal[s]);
    let g = geometry(eval, at.p, at.n, y, ny, vpls.radius[s]);
    if !(g > 0.0) {
        return Rgb::ZERO;
    }
    if shadows {
        *rays += 1;
        if accel.occluded(&shadow_ray(at.p, at.ng, y, ny)) {
            return Rgb::ZERO;
        }
    }
    irradiance(vpls.power[s], g)
}

/// The irradiance the point or spot light `d` gives the point `at` ([`DeltaLight::term`]),
/// with one shadow ray where it is above 0 (if `shadows`; counted in `rays`).
#[inline]
pub fn delta_term(accel: &dyn Accel, at: &SurfacePoint, d: &DeltaLight, shadows: bool, rays: &mut u32) -> Rgb {
    let Some(e) = d.term(at.p, at.n, at.ng) else { return Rgb::ZERO };
    if shadows {
        *rays += 1;
        if accel.occluded(&d.shadow_ray(at.p, at.ng)) {
            return Rgb::ZERO;
        }
    }
    e
}
