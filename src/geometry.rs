//! Small geometric types shared everywhere. Vectors are glam's; colour is linear RGB.

pub use glam::{Mat3, Mat4, Vec2, Vec3, Vec3A, Vec4};

/// Linear RGB (pbrt-v3's RGBSpectrum). A plain Vec3 keeps the arithmetic free.
pub type Rgb = Vec3;

/// A ray segment `o + t d`, `t` in `(0, tmax)`. `d` need not be normalised.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Ray {
    pub o: Vec3,
    pub d: Vec3,
    pub tmax: f32,
}

impl Ray {
    pub fn new(o: Vec3, d: Vec3) -> Self {
        Ray { o, d, tmax: f32::INFINITY }
    }
    pub fn segment(o: Vec3, d: Vec3, tmax: f32) -> Self {
        Ray { o, d, tmax }
    }
    pub fn at(&self, t: f32) -> Vec3 {
        self.o + self.d * t
    }
}

/// Axis-aligned bounds. `Bounds3::EMPTY` unions into anything.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Bounds3 {
    pub min: Vec3,
    pub max: Vec3,
}

impl Default for Bounds3 {
    fn default() -> Self {
        Bounds3::EMPTY
    }
}

impl Bounds3 {
    pub const EMPTY: Bounds3 = Bounds3 { min: Vec3::splat(f32::INFINITY), max: Vec3::splat(f32::NEG_INFINITY) };
    /// The box of a point (zero size).
    #[inline]
    pub fn point(p: Vec3) -> Self {
        Bounds3 { min: p, max: p }
    }
    #[inline]
    pub fn union_point(self, p: Vec3) -> Self {
        Bounds3 { min: self.min.min(p), max: self.max.max(p) }
    }
    #[inline]
    pub fn union(self, b: Bounds3) -> Self {
        Bounds3 { min: self.min.min(b.min), max: self.max.max(b.max) }
    }
    pub fn from_points<'a>(pts: impl IntoIterator<Item = &'a Vec3>) -> Self {
        pts.into_iter().fold(Bounds3::EMPTY, |b, p| b.union_point(*p))
    }
    pub fn is_empty(&self) -> bool {
        self.min.x > self.max.x
    }
    pub fn diagonal(&self) -> Vec3 {
        if self.is_empty() { Vec3::ZERO } else { self.max - self.min }
    }
    /// Centre, computed in f64 and rounded to f32: exactly `min` when `min == max`, and no
    /// overflow for boxes near f32::MAX.
    #[inline]
    pub fn center(&self) -> Vec3 {
        ((self.min.as_dvec3() + self.max.as_dvec3()) * 0.5).as_vec3()
    }
    /// Half the extent along each axis (zero for a point).
    #[inline]
    pub fn half_extent(&self) -> Vec3 {
        0.5 * self.diagonal()
    }
    #[inline]
    pub fn contains(&self, p: Vec3) -> bool {
        p.cmpge(self.min).all() && p.cmple(self.max).all()
    }
}

/// An orthonormal basis with `n` as the local z axis.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Frame {
    pub s: Vec3,
    pub t: Vec3,
    pub n: Vec3,
}

impl Frame {
    /// Builds a frame around a unit normal (Duff et al. 2017, branchless and continuous).
    pub fn from_normal(n: Vec3) -> Self {
        let sign = 1.0f32.copysign(n.z);
        let a = -1.0 / (sign + n.z);
        let b = n.x * n.y * a;
        let s = Vec3::new(1.0 + sign * n.x * n.x * a, sign * b, -sign * n.x);
        let t = Vec3::new(b, sign + n.y * n.y * a, -n.y);
        Frame { s, t, n }
    }
    pub fn to_local(&self, v: Vec3) -> Vec3 {
        Vec3::new(v.dot(self.s), v.dot(self.t), v.dot(self.n))
    }
    pub fn to_world(&self, v: Vec3) -> Vec3 {
        self.s * v.x + self.t * v.y + self.n * v.z
    }
}

/// Does the linear part of `m` change handedness (pbrt-v3's `SwapsHandedness`)?
pub fn swaps_handedness(m: &Mat4) -> bool {
    Mat3::from_mat4(*m).determinant() < 0.0
}

/// Offsets a ray origin along the geometric normal so that it does not re-hit its own
/// surface. The offset scales with the magnitude of the point (float spacing), which keeps
/// scenes at 1e-6 and 1e6 scale working.
pub fn offset_ray_origin(p: Vec3, ng: Vec3, w: Vec3) -> Vec3 {
    // Relative to the point's magnitude: a few hundred ulps of its largest coordinate.
    let scale = (p.abs().max_element() * 3e-5).max(1e-30);
    let off = ng * scale;
    if w.dot(ng) < 0.0 { p - off } else { p + off }
}

/// A receiving surface point: position, shading normal (the cosine) and geometric normal
/// (shadow-ray offsets).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SurfacePoint {
    pub p: Vec3,
    pub n: Vec3,
    pub ng: Vec3,
}

/// The shadow segment between two surface points, offset at both ends along their
/// geometric normals (`ny` zero: the far end is not a surface, e.g. a sampled light point)
/// and stopping just short of the far end, so that neither surface occludes it. The one
/// shadow-ray builder of every integrator and the VPL generator.
#[inline]
pub fn shadow_ray(x: Vec3, ngx: Vec3, y: Vec3, ny: Vec3) -> Ray {
    let d = y - x;
    let o = offset_ray_origin(x, ngx, d);
    let t = offset_ray_origin(y, ny, -d);
    Ray::segment(o, t - o, 1.0 - 1e-4)
}
