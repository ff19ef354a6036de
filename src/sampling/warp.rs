//! Warping functions from [0,1)^2 to shapes, with their densities (pbrt-v3, chapter 13).

use crate::geometry::{Vec2, Vec3};
use std::f32::consts::{FRAC_PI_2, FRAC_PI_4, PI};

/// Shirley–Chiu concentric map of the square onto the unit disk (area preserving).
#[inline]
pub fn concentric_disk(u: Vec2) -> Vec2 {
    let o = 2.0 * u - Vec2::ONE;
    if o.x == 0.0 && o.y == 0.0 {
        return Vec2::ZERO;
    }
    let (r, theta) = if o.x.abs() > o.y.abs() {
        (o.x, FRAC_PI_4 * (o.y / o.x))
    } else {
        (o.y, FRAC_PI_2 - FRAC_PI_4 * (o.x / o.y))
    };
    let (s, c) = theta.sin_cos();
    Vec2::new(r * c, r * s)
}

/// Cosine-weighted direction about +z (Malley's method); pdf = cos(theta) / pi.
#[inline]
pub fn cosine_hemisphere(u: Vec2) -> Vec3 {
    let d = concentric_disk(u);
    let z = (1.0 - d.x * d.x - d.y * d.y).max(0.0).sqrt();
    Vec3::new(d.x, d.y, z)
}

#[inline]
pub fn cosine_hemisphere_pdf(cos_theta: f32) -> f32 {
    cos_theta.max(0.0) * std::f32::consts::FRAC_1_PI
}

/// Uniform direction on the unit sphere; pdf = 1 / (4 pi).
#[inline]
pub fn uniform_sphere(u: Vec2) -> Vec3 {
    let z = 1.0 - 2.0 * u.x;
    let r = (1.0 - z * z).max(0.0).sqrt();
    let (s, c) = (2.0 * PI * u.y).sin_cos();
    Vec3::new(r * c, r * s, z)
}

pub const UNIFORM_SPHERE_PDF: f32 = 1.0 / (4.0 * PI);

/// Uniform direction on the hemisphere about +z; pdf = 1 / (2 pi).
#[inline]
pub fn uniform_hemisphere(u: Vec2) -> Vec3 {
    let z = u.x;
    let r = (1.0 - z * z).max(0.0).sqrt();
    let (s, c) = (2.0 * PI * u.y).sin_cos();
    Vec3::new(r * c, r * s, z)
}

pub const UNIFORM_HEMISPHERE_PDF: f32 = 1.0 / (2.0 * PI);

/// Uniform direction in the cone about +z with half-angle acos(cos_max).
#[inline]
pub fn uniform_cone(u: Vec2, cos_max: f32) -> Vec3 {
    let cos_t = (1.0 - u.x) + u.x * cos_max;
    let sin_t = (1.0 - cos_t * cos_t).max(0.0).sqrt();
    let (s, c) = (2.0 * PI * u.y).sin_cos();
    Vec3::new(c * sin_t, s * sin_t, cos_t)
}

#[inline]
pub fn uniform_cone_pdf(cos_max: f32) -> f32 {
    1.0 / (2.0 * PI * (1.0 - cos_max))
}

/// Uniform barycentrics (b0, b1) on a triangle (pbrt-v3's square-root map); b2 = 1 - b0 - b1.
#[inline]
pub fn uniform_triangle(u: Vec2) -> Vec2 {
    let su0 = u.x.sqrt();
    Vec2::new(1.0 - su0, u.y * su0)
}

/// Veach's power heuristic with beta = 2.
#[inline]
pub fn power_heuristic(nf: f32, f_pdf: f32, ng: f32, g_pdf: f32) -> f32 {
    let f = nf * f_pdf;
    let g = ng * g_pdf;
    if f.is_infinite() {
        return 1.0;
    }
    let d = f * f + g * g;
    if d == 0.0 { 0.0 } else { f * f / d }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sampling::sobol::owen_2d;

    fn pts(n: u32) -> impl Iterator<Item = Vec2> {
        (0..n).map(|i| Vec2::from(owen_2d(i, 5)))
    }

    #[test]
    fn disk_points_are_in_disk_and_area_uniform() {
        // Fraction inside radius 0.5 should be 1/4; with 4096 stratified points the error
        // is far below 1%.
        let n = 4096;
        let mut inside = 0;
        for u in pts(n) {
            let d = concentric_disk(u);
            assert!(d.length() <= 1.0 + 1e-6);
            if d.length() < 0.5 {
                inside += 1;
            }
        }
        assert!((inside as f32 / n as f32 - 0.25).abs() < 0.01);
    }

    #[test]
    fn cosine_hemisphere_moments() {
        // E[cos theta] under pdf cos/pi is 2/3; E[x] = 0.
        let n = 1 << 14;
        let (mut c, mut x) = (0.0f64, 0.0f64);
        for u in pts(n) {
            let w = cosine_hemisphere(u);
            assert!((w.length() - 1.0).abs() < 1e-5 && w.z >= 0.0);
            c += w.z as f64;
            x += w.x as f64;
        }
        assert!((c / n as f64 - 2.0 / 3.0).abs() < 2e-3);
        assert!((x / n as f64).abs() < 2e-3);
    }

    #[test]
    fn sphere_and_cone_are_uniform() {
        let n = 1 << 14;
        let mut up = 0;
        for u in pts(n) {
            let w = uniform_sphere(u);
            assert!((w.length() - 1.0).abs() < 1e-5);
            if w.z > 0.5 {
                up += 1;
            }
            let c = uniform_cone(u, 0.8);
            assert!(c.z >= 0.8 - 1e-6);
        }
        // Cap z > 0.5 holds a quarter of the sphere's area.
        assert!((up as f32 / n as f32 - 0.25).abs() < 0.005);
    }

    #[test]
    fn triangle_barycentrics_are_uniform() {
        let n = 1 << 14;
        let mut m = Vec2::ZERO;
        for u in pts(n) {
            let b = uniform_triangle(u);
            assert!(b.x >= 0.0 && b.y >= 0.0 && b.x + b.y <= 1.0 + 1e-6);
            m += b;
        }
        // The centroid has barycentrics (1/3, 1/3).
        m /= n as f32;
        assert!((m - Vec2::splat(1.0 / 3.0)).abs().max_element() < 2e-3);
    }
}
