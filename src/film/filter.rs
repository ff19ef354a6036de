//! pbrt-v3's reconstruction filters. `radius` is pbrt-v3's `xwidth`/`ywidth` (a half-width).
//! Weights are evaluated exactly (pbrt-v3 tabulates them at 16x16 points per quadrant; the
//! difference is a small change of filter shape, not of the image mean).

use crate::geometry::Vec2;
use crate::scene::{FilterDesc, FilterKind};

#[derive(Clone, Debug, PartialEq)]
pub struct Filter {
    kind: FilterKind,
    pub radius: Vec2,
    /// Gaussian: exp(-alpha r^2) per axis, subtracted so the filter reaches 0 at the radius.
    exp_r: Vec2,
}

impl Filter {
    pub fn new(desc: &FilterDesc) -> Filter {
        let radius = Vec2::new(desc.xwidth.max(1e-4), desc.ywidth.max(1e-4));
        let exp_r = match desc.kind {
            FilterKind::Gaussian { alpha } => Vec2::new((-alpha * radius.x * radius.x).exp(), (-alpha * radius.y * radius.y).exp()),
            _ => Vec2::ZERO,
        };
        Filter { kind: desc.kind.clone(), radius, exp_r }
    }

    pub fn box_filter(radius: f32) -> Filter {
        Filter::new(&FilterDesc { kind: FilterKind::Box, xwidth: radius, ywidth: radius })
    }

    /// The weight at offset `p` from the sample (in pixels); 0 outside the radius.
    #[inline]
    pub fn eval(&self, p: Vec2) -> f32 {
        if p.x.abs() > self.radius.x || p.y.abs() > self.radius.y {
            return 0.0;
        }
        match self.kind {
            FilterKind::Box => 1.0,
            FilterKind::Triangle => (self.radius.x - p.x.abs()).max(0.0) * (self.radius.y - p.y.abs()).max(0.0),
            FilterKind::Gaussian { alpha } => {
                ((-alpha * p.x * p.x).exp() - self.exp_r.x).max(0.0) * ((-alpha * p.y * p.y).exp() - self.exp_r.y).max(0.0)
            }
            FilterKind::Mitchell { b, c } => mitchell_1d(p.x / self.radius.x, b, c) * mitchell_1d(p.y / self.radius.y, b, c),
            FilterKind::Sinc { tau } => windowed_sinc(p.x, self.radius.x, tau) * windowed_sinc(p.y, self.radius.y, tau),
        }
    }
}

/// Mitchell–Netravali on x in [-1, 1] (pbrt-v3 scales |2x| into [0, 2]).
fn mitchell_1d(x: f32, b: f32, c: f32) -> f32 {
    let x = (2.0 * x).abs();
    if x > 2.0 {
        0.0
    } else if x > 1.0 {
        ((-b - 6.0 * c) * x * x * x + (6.0 * b + 30.0 * c) * x * x + (-12.0 * b - 48.0 * c) * x + (8.0 * b + 24.0 * c)) * (1.0 / 6.0)
    } else {
        ((12.0 - 9.0 * b - 6.0 * c) * x * x * x + (-18.0 + 12.0 * b + 6.0 * c) * x * x + (6.0 - 2.0 * b)) * (1.0 / 6.0)
    }
}

fn sinc(x: f32) -> f32 {
    let x = x.abs();
    if x < 1e-5 {
        return 1.0;
    }
    let px = std::f32::consts::PI * x;
    px.sin() / px
}

/// pbrt-v3's Lanczos-windowed sinc.
fn windowed_sinc(x: f32, radius: f32, tau: f32) -> f32 {
    if x.abs() > radius {
        return 0.0;
    }
    sinc(x) * sinc(x / tau)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn f(kind: FilterKind, r: f32) -> Filter {
        Filter::new(&FilterDesc { kind, xwidth: r, ywidth: r })
    }

    #[test]
    fn shapes() {
        let t = f(FilterKind::Triangle, 2.0);
        assert_eq!(t.eval(Vec2::ZERO), 4.0);
        assert_eq!(t.eval(Vec2::new(1.0, 0.0)), 2.0);
        assert_eq!(t.eval(Vec2::new(2.5, 0.0)), 0.0);
        let g = f(FilterKind::Gaussian { alpha: 2.0 }, 1.5);
        assert!(g.eval(Vec2::new(1.5, 0.0)).abs() < 1e-6);
        assert!(g.eval(Vec2::ZERO) > g.eval(Vec2::new(0.5, 0.5)));
        // Mitchell B = C = 1/3 at 0: (6 - 2B)/6 per axis.
        let m = f(FilterKind::Mitchell { b: 1.0 / 3.0, c: 1.0 / 3.0 }, 2.0);
        let m0 = (6.0 - 2.0 / 3.0) / 6.0;
        assert!((m.eval(Vec2::ZERO) - m0 * m0).abs() < 1e-6);
        assert!(m.eval(Vec2::new(2.0, 0.0)).abs() < 1e-6);
        let s = f(FilterKind::Sinc { tau: 3.0 }, 4.0);
        assert!((s.eval(Vec2::ZERO) - 1.0).abs() < 1e-6);
        assert!(s.eval(Vec2::new(1.0, 0.0)).abs() < 1e-6);
        assert_eq!(f(FilterKind::Box, 0.5).eval(Vec2::new(0.49, -0.3)), 1.0);
    }
}
