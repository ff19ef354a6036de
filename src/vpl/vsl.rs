//! How a VPL lights a diffuse receiver: classic point lights, pbrt-v2 igi's clamped
//! geometry term, or virtual spherical lights (Hašan et al. 2009).
//!
//! With the power convention of [`super`] the radiance reflected at x (albedo ρx) from one
//! VPL of power Φ is `ρx/π · Φ/π · G · V`, and only G differs between the modes:
//! - `Point`:   G = cos⁺θy · cos⁺θx / d²
//! - `Clamped`: G = min(point G, glimit) (pbrt-v2's `glimit`): bounded, loses energy near corners.
//! - `Vsl`:     the VPL's flux spread over a sphere of radius r. For a diffuse receiver the
//!   sphere's contribution is its (uniform) radiance times the cosine-weighted solid angle of
//!   the sphere above x's horizon, a closed form (the sphere-light illuminance of Snyder 1996):
//!   G = cos⁺θy · C(θx, α) / (π r²), with sin²α = min(1, r²/d²) and C the integral of
//!   cos⁺ over the cone of half-angle α around the direction to the VPL. For d ≫ r this is
//!   the point G; for d ≤ r it is bounded by cos⁺θy / r². The emitter cosine is evaluated at
//!   the sphere's centre (it varies slowly compared to 1/d², and keeps VPLs one-sided).

use crate::geometry::{Rgb, Vec3};
use std::f32::consts::{FRAC_1_PI, PI};

#[derive(Clone, Copy, Debug, PartialEq)]
pub enum VplEval {
    Point,
    Clamped { glimit: f32 },
    Vsl,
}

/// The integral of cos⁺ (angle to the receiver normal) over a cone of directions of
/// half-angle α (given as sin²α) whose axis makes cos θ with the normal. Handles cones
/// that cross the horizon. At sin²α = 1 (inside the sphere) it is π · (1 + cos θ)/2 … the
/// visible half: we return the whole hemisphere's π, since the sphere surrounds x.
pub fn cap_cosine_integral(cos_theta: f32, sin2_alpha: f32) -> f32 {
    let s2 = sin2_alpha.clamp(0.0, 1.0);
    if s2 >= 1.0 {
        return PI;
    }
    let c = cos_theta.clamp(-1.0, 1.0);
    if c * c > s2 {
        // Wholly above or below the horizon.
        return PI * s2 * c.max(0.0);
    }
    let sin_t = (1.0 - c * c).max(0.0).sqrt();
    let x = (1.0 / s2 - 1.0).max(0.0).sqrt();
    if sin_t <= 0.0 {
        return PI * s2 * c.max(0.0);
    }
    let y = (-x * (c / sin_t)).clamp(-1.0, 1.0);
    let sqy = sin_t * (1.0 - y * y).max(0.0).sqrt();
    let v = (c * y.acos() - x * sqy) * s2 + (sqy / x).atan();
    v.max(0.0)
}

/// G for a VPL at y (normal ny, VSL radius r) seen from a receiver at x (normal nx).
#[inline]
pub fn geometry(mode: VplEval, x: Vec3, nx: Vec3, y: Vec3, ny: Vec3, r: f32) -> f32 {
    let d = y - x;
    let d2 = d.length_squared();
    if !(d2 > 0.0) {
        return 0.0;
    }
    let inv_d = 1.0 / d2.sqrt();
    let w = d * inv_d;
    let cos_y = -ny.dot(w);
    if cos_y <= 0.0 {
        return 0.0;
    }
    let cos_x = nx.dot(w);
    match mode {
        VplEval::Point => cos_x.max(0.0) * cos_y / d2,
        VplEval::Clamped { glimit } => {
            let g = cos_x.max(0.0) * cos_y / d2;
            if glimit > 0.0 { g.min(glimit) } else { g }
        }
        VplEval::Vsl => {
            if !(r > 0.0) {
                return cos_x.max(0.0) * cos_y / d2;
            }
            let r2 = r * r;
            cos_y * cap_cosine_integral(cos_x, r2 / d2) / (PI * r2)
        }
    }
}

/// The irradiance one VPL of flux Φ gives a receiver, from its G: E = Φ/π · G.
///
/// The units every gather sums in (the exact sum, a cut's leaves and clusters, bidir's
/// shading clusters), so that one function, [`reflected`], turns any of them into radiance. A
/// VPL's intensity toward the receiver is I = Φ/π ⟨n_s, ω⟩⁺ (W/sr), so E = I/d² ⟨n_x, −ω⟩⁺ =
/// Φ/π · G with G = ⟨n_s, ω⟩⁺⟨n_x, −ω⟩⁺/d² (or its clamped or spherical form, [`geometry`]). A
/// cluster's E is the same with I_c(ω) = Σ Φ_s/π ⟨n_s, ω⟩⁺, and a point or spot light's with
/// its own I(ω).
#[inline]
pub fn irradiance(power: Rgb, g: f32) -> Rgb {
    power * (g * FRAC_1_PI)
}

/// The radiance a Lambertian receiver of albedo ρ reflects under irradiance E: ρ/π · E (the
/// BRDF ρ/π times the cosine-weighted incoming radiance, which E is). With [`irradiance`],
/// one VPL gives ρ/π · Φ/π · G, the convention of [`super`]'s module notes.
#[inline]
pub fn reflected(albedo: Rgb, e: Rgb) -> Rgb {
    albedo * e * FRAC_1_PI
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sampling::rng::Rng;

    /// Monte Carlo integral of cos⁺ over the cone (uniform cone sampling).
    fn mc(cos_theta: f32, sin2: f32) -> f64 {
        let cos_a = (1.0 - sin2).sqrt();
        let n = Vec3::new((1.0 - cos_theta * cos_theta).sqrt(), 0.0, cos_theta);
        let mut r = Rng::new(3, 0);
        let m = 400_000;
        let mut s = 0.0f64;
        for _ in 0..m {
            let w = crate::sampling::warp::uniform_cone(r.v2(), cos_a);
            s += w.dot(n).max(0.0) as f64;
        }
        s / m as f64 * 2.0 * std::f64::consts::PI * (1.0 - cos_a as f64)
    }

    #[test]
    fn cap_integral_matches_monte_carlo() {
        for &(c, s2) in &[(1.0, 0.3), (0.8, 0.1), (0.2, 0.3), (0.0, 0.5), (-0.3, 0.5), (-0.9, 0.1), (0.5, 0.99)] {
            let exact = cap_cosine_integral(c, s2) as f64;
            let est = mc(c, s2);
            // 400k uniform samples of a bounded integrand: relative noise well under 0.5%.
            assert!((exact - est).abs() <= 0.005 * est.max(0.01), "cos {c} sin2 {s2}: {exact} vs {est}");
        }
    }

    #[test]
    fn vsl_tends_to_point_and_is_bounded() {
        let x = Vec3::ZERO;
        let nx = Vec3::Z;
        let ny = Vec3::new(0.3, 0.0, -1.0).normalize();
        let y = Vec3::new(0.5, 0.2, 10.0);
        let gp = geometry(VplEval::Point, x, nx, y, ny, 0.0);
        let gv = geometry(VplEval::Vsl, x, nx, y, ny, 0.01);
        assert!((gp - gv).abs() < 1e-4 * gp);
        // Very close: the point G explodes, the VSL one stays below cos_y / r^2.
        let y2 = Vec3::new(0.0, 0.0, 1e-3);
        let gv = geometry(VplEval::Vsl, x, nx, y2, -Vec3::Z, 0.1);
        assert!(gv <= 1.0 / 0.01 + 1e-3 && gv > 0.0);
        assert!(geometry(VplEval::Clamped { glimit: 5.0 }, x, nx, y2, -Vec3::Z, 0.0) == 5.0);
    }
}
