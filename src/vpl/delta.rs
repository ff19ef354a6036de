//! Point and spot lights as members of the light tree (`direct=vpl`): lights with a position
//! but no area, each with its own intensity profile I(ω) instead of a VPL's Lambertian lobe.
//!
//! - A point light's I(ω) = I is isotropic: exact at SH order 0 (I·√(4π)·Y₀₀), and its
//!   projected area A(ω) is 0, so it can be summed into a cluster's I(ω) without error (the
//!   light tree keeps that sum as a separate isotropic term, exact under hybrid lobes too);
//!   only its position is approximated by the cluster's centroid, as every member's is.
//! - A spot light's falloff (pbrt-v3: 1 inside the inner cone, δ⁴ between the cones, 0
//!   outside) has no order-2 SH: a light-tree node holding a spot is never accepted as a
//!   cluster, so every spot is evaluated here, exactly, at every receiver its leaf reaches.
//!
//! They are scene lights, not samples: not part of the VPL set or its file, rebuilt from the
//! scene (in light order) by every render. Evaluated as `direct=sampled` evaluates a delta
//! light (the same tests of the receiver's shading and geometric normals, the same shadow
//! ray), so the tree route and light sampling agree to noise.

use crate::geometry::{shadow_ray, Ray, Rgb, Vec3};
use crate::lights::{spot_falloff, SceneLights};

/// A spot light's cone (pbrt-v3's `coneangle` and `conedeltaangle` as cosines).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SpotCone {
    /// Unit direction of the spot's axis.
    pub axis: Vec3,
    /// cos of the total width: no light beyond it.
    pub cos_total: f32,
    /// cos of where the falloff starts: full intensity within it.
    pub cos_start: f32,
}

/// A point or spot light.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DeltaLight {
    pub position: Vec3,
    /// I (W/sr) on the axis (everywhere for a point light).
    pub intensity: Rgb,
    /// The emitted flux (`SceneLights::power`): its weight in the tree's centroids and draws.
    pub flux: Rgb,
    /// `None` for a point light.
    pub spot: Option<SpotCone>,
}

impl DeltaLight {
    /// I(ω) toward the unit direction `w` leaving the light.
    #[inline]
    pub fn intensity_toward(&self, w: Vec3) -> Rgb {
        match &self.spot {
            None => self.intensity,
            Some(c) => self.intensity * spot_falloff(c.axis.dot(w), c.cos_total, c.cos_start),
        }
    }

    /// The irradiance I(ω) cos θx / d² the light gives a receiver x (shading normal `ns`,
    /// geometric normal `ng`), in the units of [`crate::vpl::vsl::irradiance`]. `None` where it
    /// adds nothing (below either horizon, outside a spot's cone): no shadow ray is due there.
    #[inline]
    pub fn term(&self, x: Vec3, ns: Vec3, ng: Vec3) -> Option<Rgb> {
        let d = self.position - x;
        let d2 = d.length_squared();
        if !(d2 > 0.0) {
            return None;
        }
        let wi = d / d2.sqrt();
        let cos = wi.dot(ns);
        if cos <= 0.0 || wi.dot(ng) <= 0.0 {
            return None;
        }
        let i = self.intensity_toward(-wi);
        if !(i.max_element() > 0.0) {
            return None;
        }
        Some(i * (cos / d2))
    }

    /// The shadow ray from a receiver at x (geometric normal `ng`) to the light.
    #[inline]
    pub fn shadow_ray(&self, x: Vec3, ng: Vec3) -> Ray {
        shadow_ray(x, ng, self.position, Vec3::ZERO)
    }
}

/// The point and spot lights of a scene, in light order.
pub fn delta_lights(lights: &SceneLights) -> Vec<DeltaLight> {
    (0..lights.len() as u32)
        .filter_map(|i| {
            let (position, intensity, spot) = lights.point_or_spot(i)?;
            let spot = spot.map(|(axis, cos_total, cos_start)| SpotCone { axis, cos_total, cos_start });
            Some(DeltaLight { position, intensity, flux: lights.power(i), spot })
        })
        .filter(|d| d.intensity.max_element() > 0.0)
        .collect()
}
