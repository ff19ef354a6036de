//! Bounding cones of unit directions (normals of a cluster's VPLs or shading points): an axis
//! and a half-angle θ such that every direction lies within θ of the axis. Used to cull light
//! clusters that face away from a receiver and, in the shading tree, as the paper's normal
//! cone criterion θ(c_E) < α.

use crate::geometry::Vec3;
use std::f32::consts::PI;

#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Cone {
    pub axis: Vec3,
    /// Half-angle in radians, in [0, π]; π bounds every direction.
    pub theta: f32,
    /// sin θ and cos θ, so that the hot tests below are dot products.
    sin: f32,
    cos: f32,
}

/// Margin of the tests in dot-product units (about 1e-4 radians near a horizon): float
/// rounding of the cones stays on the conservative side.
const MARGIN: f32 = 1e-4;

impl Default for Cone {
    fn default() -> Self {
        Cone::ALL
    }
}

impl Cone {
    /// The cone that bounds everything.
    pub const ALL: Cone = Cone { axis: Vec3::Z, theta: PI, sin: 0.0, cos: -1.0 };

    /// The cone of one direction (θ = 0): a receiving point's normal.
    #[inline]
    pub fn single(axis: Vec3) -> Cone {
        Cone { axis, theta: 0.0, sin: 0.0, cos: 1.0 }
    }

    pub fn new(axis: Vec3, theta: f32) -> Cone {
        // Identical directions give an angle of float rounding (~1e-7) to their normalised
        // mean: call that 0, so that coplanar points pass a normal-cone test at α = 0.
        let theta = if theta < 1e-6 { 0.0 } else { theta.min(PI) };
        Cone { axis, theta, sin: theta.sin(), cos: theta.cos() }
    }

    /// A cone around the normalised mean of `dirs` (unit vectors) that holds all of them.
    pub fn of(dirs: impl Iterator<Item = Vec3> + Clone) -> Cone {
        let sum: Vec3 = dirs.clone().sum();
        let axis = sum.normalize_or_zero();
        if axis == Vec3::ZERO {
            return Cone::ALL;
        }
        Cone::new(axis, dirs.map(|d| angle(axis, d)).fold(0.0, f32::max))
    }

    /// A cone holding the cones `parts` (around the normalised sum of their axes, weighted by
    /// `weights`, which may be e.g. item counts).
    pub fn union(parts: &[(Cone, f32)]) -> Cone {
        let sum: Vec3 = parts.iter().map(|(c, w)| c.axis * *w).sum();
        let axis = sum.normalize_or_zero();
        if axis == Vec3::ZERO {
            return Cone::ALL;
        }
        Cone::new(axis, parts.iter().map(|(c, _)| angle(axis, c.axis) + c.theta).fold(0.0, f32::max))
    }

    /// True if every direction of the cone has a positive dot product with the unit `w`
    /// (θ + angle(axis, w) < 90°).
    #[inline]
    pub fn all_above(&self, w: Vec3) -> bool {
        self.cos > 0.0 && self.axis.dot(w) > self.sin + MARGIN
    }

    /// True if every direction of the cone has a negative dot product with the unit `w`.
    #[inline]
    pub fn all_below(&self, w: Vec3) -> bool {
        self.cos > 0.0 && self.axis.dot(w) < -(self.sin + MARGIN)
    }

    /// True if every direction of the cone has a non-positive dot product with every unit
    /// direction within the angle asin(`sin_spread`) of the unit `w`: every emitter of the
    /// cluster faces away from a receiver seen along `w` (or, for a receiver's normal cone,
    /// everything in that spread is behind every normal).
    #[inline]
    pub fn all_face_away(&self, w: Vec3, sin_spread: f32) -> bool {
        let ss = sin_spread.clamp(0.0, 1.0);
        let cs = (1.0 - ss * ss).sqrt();
        // β = θ + spread must stay below 90°, and then angle(axis, w) > 90° + β.
        let (sin_b, cos_b) = (self.sin * cs + self.cos * ss, self.cos * cs - self.sin * ss);
        cos_b > 0.0 && self.axis.dot(w) < -(sin_b + MARGIN)
    }

    /// An upper bound of ⟨m, v⟩⁺ over every m in the cone and every unit v within the
    /// half-angle asin(`sin_spread`) of the unit `w`: the cosine of the smallest angle
    /// between the two cones (1 where they overlap, or where the spread reaches 90°), loose
    /// by [`MARGIN`] radians for rounding.
    #[inline]
    pub fn max_cos(&self, w: Vec3, sin_spread: f32) -> f32 {
        if !(sin_spread < 1.0) {
            return 1.0;
        }
        let gap = angle(self.axis, w) - self.theta - sin_spread.max(0.0).asin() - MARGIN;
        if gap <= 0.0 {
            1.0
        } else if gap >= std::f32::consts::FRAC_PI_2 {
            0.0
        } else {
            gap.cos()
        }
    }
}

/// The angle between two unit vectors, robust near 0 and π.
#[inline]
pub fn angle(a: Vec3, b: Vec3) -> f32 {
    // atan2(|a×b|, a·b) keeps precision where acos does not.
    a.cross(b).length().atan2(a.dot(b))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cones_hold_their_directions() {
        let dirs = [Vec3::Z, Vec3::new(0.3, 0.0, 1.0).normalize(), Vec3::new(0.0, -0.4, 1.0).normalize()];
        let c = Cone::of(dirs.iter().copied());
        for d in dirs {
            assert!(angle(c.axis, d) <= c.theta + 1e-6);
        }
        assert!(c.theta < 0.5);
        let u = Cone::union(&[(c, 3.0), (Cone::new(Vec3::X, 0.1), 1.0)]);
        for d in dirs.iter().copied().chain([Vec3::X]) {
            assert!(angle(u.axis, d) <= u.theta + 1e-6);
        }
        // Opposite directions: the axis vanishes, the cone is everything.
        assert_eq!(Cone::of([Vec3::X, -Vec3::X].into_iter()), Cone::ALL);
        assert!((angle(Vec3::X, -Vec3::X) - PI).abs() < 1e-6 && angle(Vec3::X, Vec3::X) == 0.0);
    }

    #[test]
    fn facing_away_is_conservative() {
        let c = Cone::new(Vec3::Z, 0.2);
        assert!(c.all_face_away(-Vec3::Z, 0.0));
        assert!(!c.all_face_away(Vec3::X, 0.0));
        // Just beyond 90° + θ: away; within the spread: not.
        let w = Vec3::new(0.0, (0.5 * PI + 0.3f32).sin(), (0.5 * PI + 0.3f32).cos());
        assert!(c.all_face_away(w, 0.0));
        assert!(!c.all_face_away(w, 0.2f32.sin()));
        assert!(!Cone::ALL.all_face_away(-Vec3::Z, 0.0));
        // Above / below every horizon.
        let up = Vec3::new(0.0, 0.3f32.sin(), 0.3f32.cos());
        assert!(c.all_above(Vec3::Z) && c.all_above(up) && !c.all_above(Vec3::new(0.0, 1.5f32.sin(), 1.5f32.cos())));
        assert!(c.all_below(-up) && !c.all_below(Vec3::X));
        assert!(!Cone::ALL.all_above(Vec3::Z) && !Cone::ALL.all_below(Vec3::Z));
        // Brute force: random cones and directions, the tests never claim what is false.
        let mut r = crate::sampling::rng::Rng::new(9, 0);
        let mut dir = || Vec3::new(r.f32() - 0.5, r.f32() - 0.5, r.f32() - 0.5).normalize_or(Vec3::Z);
        let mut r2 = crate::sampling::rng::Rng::new(10, 0);
        // A direction of the local frame about +z, turned to the frame about `a`.
        let frame = |a: Vec3, d: Vec3| {
            let (t, b) = a.any_orthonormal_pair();
            t * d.x + b * d.y + a * d.z
        };
        for _ in 0..2000 {
            let (axis, w, theta) = (dir(), dir(), 1.2 * (dir().x + 0.5));
            let c = Cone::new(axis, theta);
            let a = angle(axis, w);
            if c.all_above(w) {
                assert!(a + c.theta < 0.5 * PI);
            }
            if c.all_below(w) {
                assert!(a - c.theta > 0.5 * PI);
            }
            if c.all_face_away(w, 0.1) {
                assert!(a > 0.5 * PI + c.theta + 0.1f32.asin());
            }
            // max_cos bounds the cosine of every pair of directions of the two cones.
            let spread = 0.15 * (dir().y + 1.0);
            let bound = c.max_cos(w, spread);
            for _ in 0..8 {
                let m = crate::sampling::warp::uniform_cone(r2.v2(), c.theta.min(PI).cos());
                let v = crate::sampling::warp::uniform_cone(r2.v2(), (1.0 - spread * spread).sqrt());
                let (m, v) = (frame(axis, m), frame(w, v));
                assert!(m.dot(v).max(0.0) <= bound + 1e-5, "{m} {v} {bound}");
            }
        }
    }
}
