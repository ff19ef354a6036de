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
}

impl Cone {
    /// The cone that bounds everything.
    pub const ALL: Cone = Cone { axis: Vec3::Z, theta: PI };

    /// A cone around the normalised mean of `dirs` (unit vectors) that holds all of them.
    pub fn of(dirs: impl Iterator<Item = Vec3> + Clone) -> Cone {
        let sum: Vec3 = dirs.clone().sum();
        let axis = sum.normalize_or_zero();
        if axis == Vec3::ZERO {
            return Cone::ALL;
        }
        let theta = dirs.map(|d| angle(axis, d)).fold(0.0, f32::max);
        // Identical directions give an angle of float rounding (~1e-7) to their normalised
        // mean: call that 0, so that coplanar points pass a normal-cone test at α = 0.
        Cone { axis, theta: if theta < 1e-6 { 0.0 } else { theta } }
    }

    /// A cone holding the cones `parts` (around the normalised sum of their axes, weighted by
    /// `weights`, which may be e.g. item counts).
    pub fn union(parts: &[(Cone, f32)]) -> Cone {
        let sum: Vec3 = parts.iter().map(|(c, w)| c.axis * *w).sum();
        let axis = sum.normalize_or_zero();
        if axis == Vec3::ZERO {
            return Cone::ALL;
        }
        let theta = parts.iter().map(|(c, _)| angle(axis, c.axis) + c.theta).fold(0.0, f32::max).min(PI);
        Cone { axis, theta: if theta < 1e-6 { 0.0 } else { theta } }
    }

    /// True if no direction of the cone makes an angle below 90° with any direction within
    /// `spread` (radians) of the unit direction `w`, i.e. `⟨n, w'⟩ ≤ 0` for all of them:
    /// every emitter of the cluster faces away from a receiver seen along `w`.
    #[inline]
    pub fn all_face_away(&self, w: Vec3, spread: f32) -> bool {
        // A small margin keeps float rounding of the angles on the conservative side.
        angle(self.axis, w) > 0.5 * PI + self.theta + spread + 1e-4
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
        let u = Cone::union(&[(c, 3.0), (Cone { axis: Vec3::X, theta: 0.1 }, 1.0)]);
        for d in dirs.iter().copied().chain([Vec3::X]) {
            assert!(angle(u.axis, d) <= u.theta + 1e-6);
        }
        // Opposite directions: the axis vanishes, the cone is everything.
        assert_eq!(Cone::of([Vec3::X, -Vec3::X].into_iter()), Cone::ALL);
        assert!((angle(Vec3::X, -Vec3::X) - PI).abs() < 1e-6 && angle(Vec3::X, Vec3::X) == 0.0);
    }

    #[test]
    fn facing_away_is_conservative() {
        let c = Cone { axis: Vec3::Z, theta: 0.2 };
        assert!(c.all_face_away(-Vec3::Z, 0.0));
        assert!(!c.all_face_away(Vec3::X, 0.0));
        // Just beyond 90° + θ: away; within the spread: not.
        let w = Vec3::new(0.0, (0.5 * PI + 0.3f32).sin(), (0.5 * PI + 0.3f32).cos());
        assert!(c.all_face_away(w, 0.0));
        assert!(!c.all_face_away(w, 0.2));
        assert!(!Cone::ALL.all_face_away(-Vec3::Z, 0.0));
    }
}
