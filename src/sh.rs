//! Real spherical harmonics (SH) for bicluster's VPL clusters and shading-point clusters.
//!
//! What the renderer stores as SH (see the paper notes, "Spherical harmonics"):
//! * light-tree nodes: sums of clamped-cosine lobes, a_s⟨n_s,ω⟩⁺ (projected area) and
//!   Φ_s/π⟨n_s,ω⟩⁺ (intensity, one set per colour) — each lobe is [`clamped_cosine`] times
//!   its weight, read back as [`dot`] (or [`dot9`]) with the basis [`eval_basis`]
//!   ([`eval_basis_order2`]) toward ω;
//! * shading-tree nodes (`bidir`'s `shading=sh`): incoming radiance as a sum of deltas,
//!   [`add_radiance_delta`], read as irradiance about a normal with [`irradiance`] (cosine
//!   convolution);
//! * both optionally windowed against ringing ([`Window`], [`apply_window`]).
//!
//! # Convention
//! Real, orthonormal on the unit sphere (∫ Y_i Y_j dω = δ_ij), orders `L = 0..=MAX_ORDER` (4),
//! `num_coeffs(L) = (L+1)²` coefficients, band `l`, index `l(l+1)+m`, `-l ≤ m ≤ l`.
//! With θ the polar angle from +z and φ the azimuth from +x toward +y:
//! `Y_l0 = N_l0 P_l^0(cos θ)`, `Y_lm = √2 N_lm P_l^m(cos θ) cos(mφ)` and
//! `Y_l,−m = √2 N_lm P_l^m(cos θ) sin(mφ)` for m > 0, `N_lm = √((2l+1)/(4π) (l−m)!/(l+m)!)`,
//! and the associated Legendre functions P_l^m are taken WITHOUT the Condon–Shortley phase
//! (−1)^m. Hence every Cartesian polynomial below has a positive constant:
//! `Y_1,−1 = K y, Y_1,0 = K z, Y_1,1 = K x` with `K = √(3/4π)`. (Tables that include the phase,
//! e.g. Sloan's "Stupid SH tricks", differ in the sign of every odd-|m| function; stored
//! coefficients are only interchangeable after flipping those.) Nothing here depends on the
//! choice except the stored numbers: projection and evaluation use the same functions.
//!
//! Directions must be unit vectors (not checked in release builds): the polynomials use
//! x²+y²+z² = 1 to drop terms (e.g. `Y_20 ∝ 3z²−1`), which is only valid on the sphere.
//!
//! Storage: a coefficient set is a plain `[f32]` of length `num_coeffs(order)`; the renderer keeps
//! many in flat `Vec<f32>` with that stride. The functions take slices and touch only the
//! first `num_coeffs(order)` entries.

use glam::Vec3;
use std::f32::consts::PI;

/// Highest supported SH order (band index). Order 2 (9 coefficients) is the renderer's default.
pub const MAX_ORDER: usize = 4;
/// Coefficients at `MAX_ORDER`: the capacity of any scratch buffer.
pub const MAX_COEFFS: usize = num_coeffs(MAX_ORDER);

/// Number of coefficients of an order-`order` expansion, (order+1)².
#[inline]
pub const fn num_coeffs(order: usize) -> usize {
    (order + 1) * (order + 1)
}

/// Band l of each flat index (per-band scalings — windowing — use it).
const BAND: [usize; MAX_COEFFS] = {
    let mut t = [0usize; MAX_COEFFS];
    let mut i = 0;
    while i < MAX_COEFFS {
        let mut l = 0;
        while (l + 1) * (l + 1) <= i {
            l += 1;
        }
        t[i] = l;
        i += 1;
    }
    t
};

// ---------------------------------------------------------------------------------------------
// Basis
// ---------------------------------------------------------------------------------------------

// Normalisation constants of the Cartesian forms (N_lm times the integer factors of P_l^m, as the
// nearest f32; the orthonormality test and a trig-based reference check them to 1e-5).
const K00: f32 = 0.282_094_8; // 1/(2√π)
const K1: f32 = 0.488_602_52; // √(3/4π)
const K2A: f32 = 1.092_548_5; // ½√(15/π)      xy, yz, xz
const K20: f32 = 0.315_391_57; // ¼√(5/π)       3z²−1
const K22: f32 = 0.546_274_24; // ¼√(15/π)      x²−y²
const K33: f32 = 0.590_043_6; // ¼√(35/2π)     y(3x²−y²), x(x²−3y²)
const K32N: f32 = 2.890_611_4; // ½√(105/π)    xyz
const K31: f32 = 0.457_045_8; // ¼√(21/2π)     y(5z²−1), x(5z²−1)
const K30: f32 = 0.373_176_34; // ¼√(7/π)       z(5z²−3)
const K32: f32 = 1.445_305_7; // ¼√(105/π)     z(x²−y²)
const K44N: f32 = 2.503_342_9; // ¾√(35/π)     xy(x²−y²)
const K43: f32 = 1.770_130_8; // ¾√(35/2π)     yz(3x²−y²), xz(x²−3y²)
const K42N: f32 = 0.946_174_7; // ¾√(5/π)      xy(7z²−1)
const K41: f32 = 0.669_046_5; // ¾√(5/2π)      yz(7z²−3), xz(7z²−3)
const K40: f32 = 0.105_785_55; // (3/16)√(1/π)  35z⁴−30z²+3
const K42: f32 = 0.473_087_34; // (3/8)√(5/π)   (x²−y²)(7z²−1)
const K44: f32 = 0.625_835_7; // (3/16)√(35/π) x⁴−6x²y²+y⁴

/// All nine order-2 basis functions at a unit direction. The hot path: straight-line code,
/// 15 multiplies, no branches, no trig.
#[inline(always)]
pub fn eval_basis_order2(dir: Vec3) -> [f32; 9] {
    let (x, y, z) = (dir.x, dir.y, dir.z);
    [
        K00,
        K1 * y,
        K1 * z,
        K1 * x,
        K2A * (x * y),
        K2A * (y * z),
        K20 * (3.0 * z * z - 1.0),
        K2A * (x * z),
        K22 * (x * x - y * y),
    ]
}

#[inline(always)]
fn band3(x: f32, y: f32, z: f32) -> [f32; 7] {
    let (x2, y2, z2) = (x * x, y * y, z * z);
    let a = 5.0 * z2 - 1.0;
    [
        K33 * y * (3.0 * x2 - y2),
        K32N * x * y * z,
        K31 * y * a,
        K30 * z * (5.0 * z2 - 3.0),
        K31 * x * a,
        K32 * z * (x2 - y2),
        K33 * x * (x2 - 3.0 * y2),
    ]
}

#[inline(always)]
fn band4(x: f32, y: f32, z: f32) -> [f32; 9] {
    let (x2, y2, z2) = (x * x, y * y, z * z);
    let a = 7.0 * z2 - 1.0;
    let b = 7.0 * z2 - 3.0;
    let xy = x * y;
    let d = x2 - y2;
    [
        K44N * xy * d,
        K43 * y * z * (3.0 * x2 - y2),
        K42N * xy * a,
        K41 * y * z * b,
        K40 * (35.0 * z2 * z2 - 30.0 * z2 + 3.0),
        K41 * x * z * b,
        K42 * d * a,
        K43 * x * z * (x2 - 3.0 * y2),
        K44 * (x2 * x2 - 6.0 * x2 * y2 + y2 * y2),
    ]
}

/// Writes the `num_coeffs(order)` basis values at unit `dir` into `out[..num_coeffs(order)]`.
/// Lower orders are prefixes of higher ones (same index layout), so one evaluation at a high
/// order serves every lower-order set. Panics if `order > MAX_ORDER` or `out` is too short.
#[inline]
pub fn eval_basis(order: usize, dir: Vec3, out: &mut [f32]) {
    assert!(order <= MAX_ORDER, "SH order {order} > MAX_ORDER");
    let n = num_coeffs(order);
    let out = &mut out[..n];
    let b2 = eval_basis_order2(dir);
    if order <= 2 {
        out.copy_from_slice(&b2[..n]);
        return;
    }
    out[..9].copy_from_slice(&b2);
    out[9..16].copy_from_slice(&band3(dir.x, dir.y, dir.z));
    if order == 4 {
        out[16..25].copy_from_slice(&band4(dir.x, dir.y, dir.z));
    }
}

// ---------------------------------------------------------------------------------------------
// Evaluation
// ---------------------------------------------------------------------------------------------

/// Σ basis_i · coeffs_i over the common prefix: the value of the represented function at the
/// direction the basis was evaluated at. Taking the common prefix lets a basis evaluated at a
/// higher order be reused for a lower-order set.
#[inline]
pub fn dot(basis: &[f32], coeffs: &[f32]) -> f32 {
    basis.iter().zip(coeffs).map(|(b, c)| b * c).sum()
}

/// Fixed-size order-2 dot product (fully unrolled, no bounds checks).
#[inline(always)]
pub fn dot9(a: &[f32; 9], b: &[f32; 9]) -> f32 {
    // Pairwise grouping shortens the dependency chain (4 independent partial sums).
    (a[0] * b[0] + a[1] * b[1] + a[2] * b[2])
        + (a[3] * b[3] + a[4] * b[4])
        + (a[5] * b[5] + a[6] * b[6])
        + (a[7] * b[7] + a[8] * b[8])
}

// ---------------------------------------------------------------------------------------------
// Zonal harmonics and the clamped cosine
// ---------------------------------------------------------------------------------------------

/// Zonal coefficients f_l of the clamped cosine max(cos θ, 0) about +z (the only non-zero
/// coefficients are m = 0): f_l = 2π N_l0 ∫₀¹ t P_l(t) dt, with ∫₀¹ t P_l = 1/2, 1/3, 1/8, 0, −1/48:
/// f_0 = √π/2, f_1 = √(π/3), f_2 = √(5π)/8, f_3 = 0, f_4 = −√(9π)/48 = −√π/16.
/// (Verified by quadrature in the tests.)
#[cfg(test)]
const CLAMPED_COSINE_ZH: [f32; MAX_ORDER + 1] =
    [0.886_226_95, 1.023_326_8, 0.495_415_93, 0.0, -0.110_778_37];

/// √(4π/(2l+1)): the factor that turns zonal coefficients z_l into those of the same profile
/// rotated to an axis n, c_lm = √(4π/(2l+1)) z_l Y_lm(n) (addition theorem).
#[cfg(test)]
const ZONAL_ROTATION: [f32; MAX_ORDER + 1] = [
    3.544_907_8,
    2.046_653_5,
    1.585_331,
    1.339_849_1,
    1.181_635_9,
];

/// Cosine-convolution kernel Â_l = √(4π/(2l+1)) f_l = 2π ∫₀¹ t P_l(t) dt:
/// π, 2π/3, π/4, 0, −π/24 (Ramamoorthi & Hanrahan 2001 for l ≤ 2; verified by quadrature).
/// Note Â_l Y_lm(n) is also the projection of max(⟨n,ω⟩,0) itself, which is why the same
/// table serves both [`clamped_cosine`] and [`irradiance`].
const COSINE_KERNEL: [f32; MAX_ORDER + 1] = [PI, 2.0 * PI / 3.0, PI / 4.0, 0.0, -PI / 24.0];

// Â_l folded into the order-2 basis constants so a lobe costs one basis evaluation.
const C00: f32 = PI * K00; // = f_0 = √π/2
const C1: f32 = (2.0 * PI / 3.0) * K1;
const C2A: f32 = (PI / 4.0) * K2A;
const C20: f32 = (PI / 4.0) * K20;
const C22: f32 = (PI / 4.0) * K22;

/// SH projection of max(⟨axis, ω⟩, 0) at order 2: `Â_l Y_lm(axis)`.
#[inline(always)]
fn clamped_cosine_order2(axis: Vec3) -> [f32; 9] {
    let (x, y, z) = (axis.x, axis.y, axis.z);
    [
        C00,
        C1 * y,
        C1 * z,
        C1 * x,
        C2A * (x * y),
        C2A * (y * z),
        C20 * (3.0 * z * z - 1.0),
        C2A * (x * z),
        C22 * (x * x - y * y),
    ]
}

/// SH projection of max(⟨axis, ω⟩, 0) into `out[..num_coeffs(order)]`. Band 3 is written as
/// exact zeros (f_3 = 0) without evaluating it.
#[inline]
pub fn clamped_cosine(order: usize, axis: Vec3, out: &mut [f32]) {
    assert!(order <= MAX_ORDER, "SH order {order} > MAX_ORDER");
    let n = num_coeffs(order);
    let out = &mut out[..n];
    let c2 = clamped_cosine_order2(axis);
    if order <= 2 {
        out.copy_from_slice(&c2[..n]);
        return;
    }
    out[..9].copy_from_slice(&c2);
    out[9..16].fill(0.0);
    if order == 4 {
        let b4 = band4(axis.x, axis.y, axis.z);
        for (o, b) in out[16..25].iter_mut().zip(b4) {
            *o = COSINE_KERNEL[4] * b;
        }
    }
}

// ---------------------------------------------------------------------------------------------
// Radiance and irradiance (shading-point clusters)
// ---------------------------------------------------------------------------------------------

/// Adds a radiance delta: `coeffs_lm += weight · Y_lm(dir_toward_source)`.
///
/// Sign convention: `dir_toward_source` is the unit vector FROM the receiver TOWARD where the
/// light comes from, i.e. −ω when ω is the travel direction (from the light cluster to the
/// shading cluster). Then [`irradiance`] about a normal n approximates
/// Σ weight · max(⟨n, dir_toward_source⟩, 0). `weight` is the irradiance the delta would deliver
/// at normal incidence (e.g. I_c(ω)/d² · V for one channel).
#[inline]
pub fn add_radiance_delta(order: usize, dir_toward_source: Vec3, weight: f32, coeffs: &mut [f32]) {
    let mut b = [0.0; MAX_COEFFS];
    eval_basis(order, dir_toward_source, &mut b);
    for (c, x) in coeffs[..num_coeffs(order)].iter_mut().zip(b) {
        *c += weight * x;
    }
}

/// Irradiance about unit `normal` of an SH radiance field:
/// E(n) = ∫ L(ω) max(⟨n,ω⟩,0) dω = Σ Â_l L_lm Y_lm(n) (Funk–Hecke). Computed as the dot product
/// of L with the clamped-cosine projection about n — the same numbers. Not clamped.
#[inline]
pub fn irradiance(order: usize, radiance: &[f32], normal: Vec3) -> f32 {
    if order == 2 {
        return dot9(&clamped_cosine_order2(normal), radiance[..9].try_into().unwrap());
    }
    let mut c = [0.0; MAX_COEFFS];
    clamped_cosine(order, normal, &mut c);
    let n = num_coeffs(order);
    dot(&c[..n], &radiance[..n])
}

// ---------------------------------------------------------------------------------------------
// Windowing (optional ringing reduction; off by default)
// ---------------------------------------------------------------------------------------------

/// Per-band window σ_l applied as c_lm ← σ_l c_lm. Truncation makes reconstructions of kinked
/// functions (clamped cosines, deltas) ring: values overshoot and go negative below the horizon.
/// Tapering the higher bands reduces the ringing but blurs the lobe (smaller peak, more leakage
/// around the horizon). σ_0 = 1 always, so integrals (total flux, mean area) are preserved.
///
/// `width` is where the taper reaches zero (in bands). The textbook choice width = L+1 tapers too
/// hard at order 2: for the clamped cosine it makes the back lobe MORE negative (−0.047 vs −0.040,
/// measured in the tests), so [`Window::hanning`]/[`Window::lanczos`] use width = L+2, which
/// roughly halves the negative lobe at orders 2 and 4.
///
/// Apply a window once per product: either to the stored coefficients or to the kernel, not both.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub enum Window {
    /// σ_l = 1 (the default: no windowing).
    #[default]
    None,
    /// σ_l = (1 + cos(π l / width)) / 2 for l < width, else 0.
    Hanning { width: f32 },
    /// σ_l = sinc(l / width) = sin(π l / width) / (π l / width) for l < width, else 0.
    Lanczos { width: f32 },
}

impl Window {
    /// Hanning with width = order + 2 (see the type's docs for why not order + 1).
    pub fn hanning(order: usize) -> Self {
        Window::Hanning {
            width: order as f32 + 2.0,
        }
    }

    /// Lanczos with width = order + 2.
    pub fn lanczos(order: usize) -> Self {
        Window::Lanczos {
            width: order as f32 + 2.0,
        }
    }

    /// σ_l for band l.
    pub fn factor(self, l: usize) -> f32 {
        let l = l as f32;
        match self {
            Window::None => 1.0,
            Window::Hanning { width } if l < width => 0.5 * (1.0 + (PI * l / width).cos()),
            Window::Lanczos { width } if l < width => {
                if l == 0.0 {
                    1.0
                } else {
                    let x = PI * l / width;
                    x.sin() / x
                }
            }
            _ => 0.0,
        }
    }
}

/// σ_l for l = 0..=MAX_ORDER (precompute once; multiply coefficients by `table[BAND[i]]`).
fn window_factors(window: Window) -> [f32; MAX_ORDER + 1] {
    std::array::from_fn(|l| window.factor(l))
}

/// Applies `window` in place to `coeffs[..num_coeffs(order)]`.
pub fn apply_window(order: usize, window: Window, coeffs: &mut [f32]) {
    if window == Window::None {
        return;
    }
    let s = window_factors(window);
    for (i, c) in coeffs[..num_coeffs(order)].iter_mut().enumerate() {
        *c *= s[BAND[i]];
    }
}

// ---------------------------------------------------------------------------------------------
// Tests
// ---------------------------------------------------------------------------------------------

#[cfg(test)]
#[allow(clippy::needless_range_loop)] // index loops over parallel arrays read clearer in tests
mod tests {
    use super::*;
    use std::f64::consts::PI as PI64;

    // ---- deterministic helpers (f64 references, independent of the code under test) ----------

    /// The renderer's random stream, with f64 draws to scatter test directions.
    struct Rng(crate::sampling::rng::Rng);
    impl Rng {
        fn seeded(seed: u64) -> Rng {
            Rng(crate::sampling::rng::Rng::new(seed, 0))
        }
        fn next_u64(&mut self) -> u64 {
            self.0.next_u64()
        }
        fn unit(&mut self) -> f64 {
            (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
        }
        fn dir(&mut self) -> [f64; 3] {
            let z = 2.0 * self.unit() - 1.0;
            let p = 2.0 * PI64 * self.unit();
            let r = (1.0 - z * z).max(0.0).sqrt();
            [r * p.cos(), r * p.sin(), z]
        }
    }

    // The operations the renderer composes from the kept API, as the tests use them.
    fn index(l: usize, m: i32) -> usize {
        ((l * (l + 1)) as i32 + m) as usize
    }
    fn eval_basis_all(dir: Vec3) -> [f32; MAX_COEFFS] {
        let mut out = [0.0; MAX_COEFFS];
        eval_basis(MAX_ORDER, dir, &mut out);
        out
    }
    fn eval(order: usize, coeffs: &[f32], dir: Vec3) -> f32 {
        let n = num_coeffs(order);
        dot(&eval_basis_all(dir)[..n], &coeffs[..n])
    }
    fn add_clamped_cosine(order: usize, axis: Vec3, weight: f32, coeffs: &mut [f32]) {
        let mut c = [0.0; MAX_COEFFS];
        clamped_cosine(order, axis, &mut c);
        for (o, x) in coeffs[..num_coeffs(order)].iter_mut().zip(c) {
            *o += weight * x;
        }
    }
    /// `weight · z_l` rotated to `axis` by the addition theorem, c_lm = √(4π/(2l+1)) z_l Y_lm:
    /// an independent route to a zonal profile's projection.
    fn add_zonal(order: usize, axis: Vec3, zonal: &[f32], weight: f32, coeffs: &mut [f32]) {
        let b = eval_basis_all(axis);
        for i in 0..num_coeffs(order) {
            let l = BAND[i];
            coeffs[i] += weight * ZONAL_ROTATION[l] * zonal[l] * b[i];
        }
    }

    fn v3(d: [f64; 3]) -> Vec3 {
        Vec3::new(d[0] as f32, d[1] as f32, d[2] as f32)
    }
    fn dot3(a: [f64; 3], b: [f64; 3]) -> f64 {
        a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
    }
    fn normalize(a: [f64; 3]) -> [f64; 3] {
        let l = dot3(a, a).sqrt();
        [a[0] / l, a[1] / l, a[2] / l]
    }

    /// Legendre polynomial P_l(t) by the three-term recurrence.
    fn legendre(l: usize, t: f64) -> f64 {
        let (mut p0, mut p1) = (1.0, t);
        if l == 0 {
            return 1.0;
        }
        for k in 1..l {
            let k = k as f64;
            let p2 = ((2.0 * k + 1.0) * t * p1 - k * p0) / (k + 1.0);
            p0 = p1;
            p1 = p2;
        }
        p1
    }

    /// Associated Legendre P_l^m (m ≥ 0) WITHOUT the Condon–Shortley phase, by recurrence.
    fn assoc_legendre(l: usize, m: usize, t: f64) -> f64 {
        let s = (1.0 - t * t).max(0.0).sqrt();
        let mut pmm = 1.0;
        for k in 0..m {
            pmm *= (2 * k + 1) as f64 * s; // (2m−1)!! s^m
        }
        if l == m {
            return pmm;
        }
        let mut pm1 = t * (2 * m + 1) as f64 * pmm;
        if l == m + 1 {
            return pm1;
        }
        let mut pm0 = pmm;
        for ll in m + 2..=l {
            let p = ((2 * ll - 1) as f64 * t * pm1 - (ll + m - 1) as f64 * pm0) / (ll - m) as f64;
            pm0 = pm1;
            pm1 = p;
        }
        pm1
    }

    fn factorial(n: usize) -> f64 {
        (1..=n).map(|k| k as f64).product()
    }

    /// Reference real SH from the trig definition in the module docs (f64).
    fn ref_sh(l: usize, m: i32, d: [f64; 3]) -> f64 {
        let am = m.unsigned_abs() as usize;
        let phi = d[1].atan2(d[0]);
        let n = ((2 * l + 1) as f64 / (4.0 * PI64) * factorial(l - am) / factorial(l + am)).sqrt();
        let p = assoc_legendre(l, am, d[2]);
        match m {
            0 => n * p,
            m if m > 0 => 2f64.sqrt() * n * p * (am as f64 * phi).cos(),
            _ => 2f64.sqrt() * n * p * (am as f64 * phi).sin(),
        }
    }

    /// Gauss–Legendre nodes/weights on [−1, 1] (Newton on P_n); exact for degree ≤ 2n−1.
    fn gauss_legendre(n: usize) -> Vec<(f64, f64)> {
        (0..n)
            .map(|i| {
                let mut x = (PI64 * (i as f64 + 0.75) / (n as f64 + 0.5)).cos();
                for _ in 0..100 {
                    let p = legendre(n, x);
                    let pm = legendre(n - 1, x);
                    let dp = n as f64 * (x * p - pm) / (x * x - 1.0);
                    let dx = p / dp;
                    x -= dx;
                    if dx.abs() < 1e-15 {
                        break;
                    }
                }
                let p = legendre(n, x);
                let pm = legendre(n - 1, x);
                let dp = n as f64 * (x * p - pm) / (x * x - 1.0);
                (x, 2.0 / ((1.0 - x * x) * dp * dp))
            })
            .collect()
    }

    /// Orthonormal tangent frame (t, b) with t × b = axis.
    fn frame(a: [f64; 3]) -> ([f64; 3], [f64; 3]) {
        let helper = if a[2].abs() < 0.9 {
            [0.0, 0.0, 1.0]
        } else {
            [1.0, 0.0, 0.0]
        };
        let c = |u: [f64; 3], v: [f64; 3]| {
            [
                u[1] * v[2] - u[2] * v[1],
                u[2] * v[0] - u[0] * v[2],
                u[0] * v[1] - u[1] * v[0],
            ]
        };
        let t = normalize(c(helper, a));
        let b = c(a, t);
        (t, b)
    }

    /// Product rule on the sphere region cos θ' ∈ [lo, 1] about `axis`: Gauss–Legendre(nz) in
    /// cos θ' × midpoint(nphi) in φ. For a polynomial of degree D in (x, y, z) it is exact when
    /// 2·nz − 1 ≥ D and nphi > D (φ-Fourier modes |k| ≤ D integrate exactly on nphi points).
    fn cap_rule(axis: [f64; 3], lo: f64, nz: usize, nphi: usize) -> Vec<([f64; 3], f64)> {
        let (t, b) = frame(axis);
        let mut out = Vec::with_capacity(nz * nphi);
        for (x, w) in gauss_legendre(nz) {
            let c = lo + (x + 1.0) * 0.5 * (1.0 - lo);
            let wz = w * 0.5 * (1.0 - lo);
            let s = (1.0 - c * c).max(0.0).sqrt();
            for j in 0..nphi {
                let p = 2.0 * PI64 * (j as f64 + 0.5) / nphi as f64;
                let (u, v) = (s * p.cos(), s * p.sin());
                let d = [
                    u * t[0] + v * b[0] + c * axis[0],
                    u * t[1] + v * b[1] + c * axis[1],
                    u * t[2] + v * b[2] + c * axis[2],
                ];
                out.push((d, wz * 2.0 * PI64 / nphi as f64));
            }
        }
        out
    }
    fn sphere_rule(nz: usize, nphi: usize) -> Vec<([f64; 3], f64)> {
        cap_rule([0.0, 0.0, 1.0], -1.0, nz, nphi)
    }

    /// Exact Â_l in f64 (2π ∫₀¹ t P_l).
    const A_EXACT: [f64; 5] = [PI64, 2.0 * PI64 / 3.0, PI64 / 4.0, 0.0, -PI64 / 24.0];

    /// The order-L truncated series of max(t, 0): Σ_l Â_l (2l+1)/(4π) P_l(t). (Addition theorem:
    /// Σ_m Y_lm(n) Y_lm(ω) = (2l+1)/(4π) P_l(⟨n,ω⟩).)
    fn truncated_cosine(order: usize, t: f64) -> f64 {
        (0..=order)
            .map(|l| A_EXACT[l] * (2 * l + 1) as f64 / (4.0 * PI64) * legendre(l, t))
            .sum()
    }

    /// (max |g_L(t) − max(t,0)|, min g_L(t)) on a 200 001-point grid of t ∈ [−1, 1] (includes
    /// t = 0, ±1 and resolves the interior extrema to ~1e-10 since they are quadratic there).
    /// Every t occurs on the sphere, so these are the extremes over the sphere.
    fn cosine_error_stats(order: usize) -> (f64, f64) {
        let mut err: f64 = 0.0;
        let mut min = f64::MAX;
        for i in 0..=200_000 {
            let t = -1.0 + 2.0 * i as f64 / 200_000.0;
            let g = truncated_cosine(order, t);
            err = err.max((g - t.max(0.0)).abs());
            min = min.min(g);
        }
        (err, min)
    }

    fn test_axes() -> Vec<[f64; 3]> {
        vec![
            [0.0, 0.0, 1.0],
            [0.0, 0.0, -1.0],
            [1.0, 0.0, 0.0],
            [-1.0, 0.0, 0.0],
            [0.0, 1.0, 0.0],
            normalize([0.3, -0.5, 0.81]),
            normalize([-0.7, 0.2, -0.4]),
            normalize([1.0, 1.0, 1.0]),
        ]
    }

    // ---- basis --------------------------------------------------------------------------------

    /// The hand-expanded polynomials equal the trig definition (convention, signs, index layout).
    /// Tolerance 1e-5: f32 evaluation of values ≤ 2.9·|poly| ≤ ~1.3 with ~6 roundings gives
    /// ≲ 1e-6; f32 input rounding of the direction adds ~1e-7 per unit of gradient (≤ ~10).
    #[test]
    fn basis_matches_trig_reference() {
        let mut rng = Rng::seeded(1);
        let mut dirs: Vec<[f64; 3]> = (0..500).map(|_| rng.dir()).collect();
        dirs.extend(test_axes());
        for d in dirs {
            let b = eval_basis_all(v3(d));
            for l in 0..=MAX_ORDER {
                for m in -(l as i32)..=l as i32 {
                    let r = ref_sh(l, m, d);
                    let e = (b[index(l, m)] as f64 - r).abs();
                    assert!(e < 1e-5, "Y_{l},{m} at {d:?}: {} vs {r}", b[index(l, m)]);
                }
            }
        }
        // Spot-check the stated convention: Y_1,-1 ∝ +y, Y_1,0 ∝ +z, Y_1,1 ∝ +x.
        let b = eval_basis_all(Vec3::new(0.6, 0.0, 0.8));
        assert!(b[index(1, 1)] > 0.0 && b[index(1, 0)] > 0.0 && b[index(1, -1)] == 0.0);
    }

    /// ∫ Y_i Y_j dω = δ_ij at every order. The rule GL(6)×12 is exact for degree ≤ 11 and the
    /// products have degree ≤ 8, so the only error is f32 rounding of the basis (~1e-7 relative)
    /// summed over 72 nodes in f64: tolerance 1e-5 is comfortable and catches any wrong constant
    /// (the constants carry 10 digits; a wrong one shifts a diagonal by ≥ 1e-3).
    #[test]
    fn orthonormal_at_every_order() {
        let rule = sphere_rule(6, 12);
        for order in 0..=MAX_ORDER {
            let n = num_coeffs(order);
            let mut g = vec![0.0f64; n * n];
            for &(d, w) in &rule {
                let mut b = [0.0f32; MAX_COEFFS];
                eval_basis(order, v3(d), &mut b);
                for i in 0..n {
                    for j in 0..n {
                        g[i * n + j] += w * b[i] as f64 * b[j] as f64;
                    }
                }
            }
            for i in 0..n {
                for j in 0..n {
                    let want = if i == j { 1.0 } else { 0.0 };
                    assert!(
                        (g[i * n + j] - want).abs() < 1e-5,
                        "order {order} G[{i},{j}]={}",
                        g[i * n + j]
                    );
                }
            }
        }
    }

    /// Lower orders are prefixes of higher ones (the storage relies on it).
    #[test]
    fn lower_orders_are_prefixes() {
        let d = v3(normalize([0.2, -0.9, 0.4]));
        let all = eval_basis_all(d);
        for order in 0..=MAX_ORDER {
            let mut b = [f32::NAN; MAX_COEFFS];
            eval_basis(order, d, &mut b);
            assert_eq!(&b[..num_coeffs(order)], &all[..num_coeffs(order)]);
            assert!(
                b[num_coeffs(order)..].iter().all(|x| x.is_nan()),
                "wrote past the order"
            );
        }
        for i in 0..MAX_COEFFS {
            assert!(num_coeffs(BAND[i]) > i && (BAND[i] == 0 || num_coeffs(BAND[i] - 1) <= i));
        }
        assert_eq!(index(2, -2), 4);
        assert_eq!(index(4, 4), 24);
    }

    // ---- constants ----------------------------------------------------------------------------

    /// f_l = 2π ∫₀¹ t Y_l0(t) dt by GL(8) on [0,1] (exact: integrand degree ≤ 5, so the error
    /// is f64 rounding); compared with the f32 table to 1e-6 (table rounding is ≤ 6e-8 relative)
    /// and with the closed forms; Â_l = √(4π/(2l+1)) f_l against π, 2π/3, π/4, 0, −π/24.
    #[test]
    fn zonal_and_kernel_constants() {
        let gl = gauss_legendre(8);
        let closed = [
            PI64.sqrt() / 2.0,
            (PI64 / 3.0).sqrt(),
            (5.0 * PI64).sqrt() / 8.0,
            0.0,
            -(9.0 * PI64).sqrt() / 48.0,
        ];
        for l in 0..=MAX_ORDER {
            let n_l0 = ((2 * l + 1) as f64 / (4.0 * PI64)).sqrt();
            let f: f64 = gl
                .iter()
                .map(|&(x, w)| {
                    let t = 0.5 * (x + 1.0);
                    0.5 * w * t * n_l0 * legendre(l, t)
                })
                .sum::<f64>()
                * 2.0
                * PI64;
            assert!(
                (f - closed[l]).abs() < 1e-12,
                "f_{l}: quadrature {f} vs closed {}",
                closed[l]
            );
            assert!(
                (CLAMPED_COSINE_ZH[l] as f64 - f).abs() < 1e-6,
                "f_{l} table"
            );
            let rot = (4.0 * PI64 / (2 * l + 1) as f64).sqrt();
            assert!((ZONAL_ROTATION[l] as f64 - rot).abs() < 1e-6);
            let a = rot * f;
            assert!((a - A_EXACT[l]).abs() < 1e-12, "Â_{l} = {a}");
            assert!((COSINE_KERNEL[l] as f64 - a).abs() < 1e-6, "Â_{l} table");
            println!("l={l}: f_l = {f:.10}, Â_l = {a:.10}");
        }
    }

    // ---- clamped cosine -----------------------------------------------------------------------

    /// add_clamped_cosine vs ∫ max(⟨n,ω⟩,0) Y_lm(ω) dω for several axes and every order.
    /// (a) Exact rule: integrate only over the hemisphere about n, where the integrand is the
    ///     polynomial ⟨n,ω⟩ Y_lm (degree ≤ 5): GL(6)×12 on cos θ' ∈ [0,1] is exact. Tolerance 1e-5
    ///     (f32 basis/constants, |c| ≤ 1.03).
    /// (b) Fixed-frame rule blind to the kink: GL(256) in z × 512 in φ over the whole sphere.
    ///     The clamped cosine is only C⁰ along the great circle ⟨n,ω⟩ = 0, so this rule converges
    ///     like O(h²) there, h ≈ 2π/512: the measured max error is printed; tolerance 1e-4 covers
    ///     it with margin (an error in a constant or a sign is ≥ 1e-3).
    #[test]
    fn clamped_cosine_projection_vs_quadrature() {
        let fine = sphere_rule(256, 512);
        let mut worst_fine: f64 = 0.0;
        for axis in test_axes() {
            let exact_rule = cap_rule(axis, 0.0, 6, 12);
            let mut q_exact = [0.0f64; MAX_COEFFS];
            for &(d, w) in &exact_rule {
                let c = dot3(axis, d);
                for l in 0..=MAX_ORDER {
                    for m in -(l as i32)..=l as i32 {
                        q_exact[index(l, m)] += w * c * ref_sh(l, m, d);
                    }
                }
            }
            let mut q_fine = [0.0f64; MAX_COEFFS];
            for &(d, w) in &fine {
                let c = dot3(axis, d).max(0.0);
                if c > 0.0 {
                    let b = eval_basis_all(v3(d));
                    for i in 0..MAX_COEFFS {
                        q_fine[i] += w * c * b[i] as f64;
                    }
                }
            }
            for order in 0..=MAX_ORDER {
                let n = num_coeffs(order);
                let mut c = [0.0f32; MAX_COEFFS];
                add_clamped_cosine(order, v3(axis), 1.0, &mut c);
                // also via the general zonal rotation c_lm = √(4π/(2l+1)) f_l Y_lm(n)
                let mut z = [0.0f32; MAX_COEFFS];
                add_zonal(order, v3(axis), &CLAMPED_COSINE_ZH, 1.0, &mut z);
                for i in 0..n {
                    let ci = c[i] as f64;
                    assert!(
                        (ci - q_exact[i]).abs() < 1e-5,
                        "axis {axis:?} order {order} i {i}: {ci} vs {}",
                        q_exact[i]
                    );
                    assert!(
                        (ci - q_fine[i]).abs() < 1e-4,
                        "axis {axis:?} order {order} i {i}: {ci} vs fine {}",
                        q_fine[i]
                    );
                    assert!((c[i] - z[i]).abs() < 1e-6);
                    worst_fine = worst_fine.max((ci - q_fine[i]).abs());
                }
                assert!(c[n..].iter().all(|&x| x == 0.0), "wrote past the order");
            }
        }
        println!("clamped cosine: max |SH − fine fixed-frame quadrature| = {worst_fine:.2e}");
    }

    /// The reconstruction of a projected clamped cosine is exactly its truncated zonal series
    /// g_L(⟨n,ω⟩) (tolerance 1e-5: f32 coefficients and basis, values ≤ 1.07); reports the
    /// ringing: max |g_L − max(t,0)| and min g_L, which are the extremes over the sphere.
    #[test]
    fn clamped_cosine_reconstruction_is_truncated_series() {
        let mut rng = Rng::seeded(7);
        for axis in test_axes() {
            for order in 0..=MAX_ORDER {
                let mut c = [0.0f32; MAX_COEFFS];
                add_clamped_cosine(order, v3(axis), 1.0, &mut c);
                for _ in 0..200 {
                    let w = rng.dir();
                    let got = eval(order, &c, v3(w)) as f64;
                    let want = truncated_cosine(order, dot3(axis, w));
                    assert!((got - want).abs() < 1e-5, "order {order}: {got} vs {want}");
                }
            }
        }
        for order in 0..=MAX_ORDER {
            let (e, m) = cosine_error_stats(order);
            println!("order {order}: max |approx − max(cos,0)| = {e:.6}, most negative = {m:.6}");
        }
        // Closed forms of the order-2 and order-4 extremes (both maxima at the horizon t = 0):
        // order 2: err 3/32, min −19/480 at t = −8/15; order 4: err 15/256, min −1/32 at t = −1.
        let (e2, m2) = cosine_error_stats(2);
        let (e4, m4) = cosine_error_stats(4);
        assert!((e2 - 3.0 / 32.0).abs() < 1e-9 && (m2 + 19.0 / 480.0).abs() < 1e-8);
        assert!((e4 - 15.0 / 256.0).abs() < 1e-9 && (m4 + 1.0 / 32.0).abs() < 1e-8);
    }

    // ---- irradiance ---------------------------------------------------------------------------

    /// irradiance(L, n) = ∫ L(ω) max(⟨n,ω⟩,0) dω for random SH radiance fields L (coefficients
    /// uniform in [−1,1]; L reconstructed in f64 from the trig reference). Exact hemisphere rule:
    /// L·cos has degree ≤ 5, GL(6)×12 exact → tolerance 2e-5 (f32 kernel × 25 coefficients of
    /// size ≤ 1, each product rounded at ~1e-7 relative; sum magnitude ≤ ~8).
    #[test]
    fn irradiance_convolution_vs_quadrature() {
        let mut rng = Rng::seeded(3);
        for order in 0..=MAX_ORDER {
            let n = num_coeffs(order);
            for _trial in 0..4 {
                let coeffs: Vec<f32> = (0..n).map(|_| (2.0 * rng.unit() - 1.0) as f32).collect();
                let field = |d: [f64; 3]| -> f64 {
                    let mut s = 0.0;
                    for l in 0..=order {
                        for m in -(l as i32)..=l as i32 {
                            s += coeffs[index(l, m)] as f64 * ref_sh(l, m, d);
                        }
                    }
                    s
                };
                let mut normals = test_axes();
                normals.push(rng.dir());
                for nrm in normals {
                    let q: f64 = cap_rule(nrm, 0.0, 6, 12)
                        .iter()
                        .map(|&(d, w)| w * dot3(nrm, d) * field(d))
                        .sum();
                    let e = irradiance(order, &coeffs, v3(nrm)) as f64;
                    assert!((e - q).abs() < 2e-5, "order {order} n {nrm:?}: {e} vs {q}");
                }
            }
        }
    }

    /// A single delta: add_radiance_delta(dir, 1) then irradiance about n gives the truncated
    /// series g_L(⟨n,dir⟩) of max(⟨n,dir⟩,0) (tolerance 1e-5, as above) — not the exact cosine:
    /// the error is bounded by the ringing measured above (3/32 at order 2, 15/256 at order 4)
    /// and order 4 is closer than order 2.
    #[test]
    fn delta_irradiance_approximates_cosine() {
        let mut rng = Rng::seeded(11);
        let mut worst = [0.0f64; MAX_ORDER + 1];
        for _ in 0..400 {
            let d = rng.dir();
            let nrm = rng.dir();
            let t = dot3(d, nrm);
            for order in 0..=MAX_ORDER {
                let mut l = [0.0f32; MAX_COEFFS];
                add_radiance_delta(order, v3(d), 1.0, &mut l);
                let e = irradiance(order, &l, v3(nrm)) as f64;
                assert!((e - truncated_cosine(order, t)).abs() < 1e-5);
                worst[order] = worst[order].max((e - t.max(0.0)).abs());
            }
        }
        // Exactly at the horizon and head-on, where the order-2 error peaks / is 1/16:
        let mut l = [0.0f32; 9];
        add_radiance_delta(2, Vec3::Z, 1.0, &mut l);
        assert!((irradiance(2, &l, Vec3::X) as f64 - 3.0 / 32.0).abs() < 1e-6);
        assert!((irradiance(2, &l, Vec3::Z) as f64 - 17.0 / 16.0).abs() < 1e-6);
        let (e2, _) = cosine_error_stats(2);
        let (e4, _) = cosine_error_stats(4);
        assert!(worst[2] <= e2 + 1e-5 && worst[4] <= e4 + 1e-5);
        assert!(e4 < e2 && worst[4] < worst[2]);
        println!("delta irradiance, sampled max error per order: {worst:?}");
    }

    // ---- projected area of pieces -------------------------------------------------------------

    /// Splits a disc of radius r into polar cells (rings × sectors); returns their exact areas.
    fn disc_pieces(r: f64, rings: usize, sectors: usize) -> Vec<f64> {
        let mut a = Vec::new();
        for i in 0..rings {
            let (r0, r1) = (
                r * i as f64 / rings as f64,
                r * (i + 1) as f64 / rings as f64,
            );
            for _ in 0..sectors {
                a.push(0.5 * (r1 * r1 - r0 * r0) * 2.0 * PI64 / sectors as f64);
            }
        }
        a
    }

    /// Directions on the great circle through `axis` (covers every t = ⟨axis,ω⟩, incl. 0 and ±1),
    /// plus random ones.
    fn probe_dirs(axis: [f64; 3], rng: &mut Rng) -> Vec<[f64; 3]> {
        let (t, _) = frame(axis);
        let mut v: Vec<[f64; 3]> = (0..=360)
            .map(|k| {
                let a = PI64 * k as f64 / 360.0; // t = cos a from 1 to −1, hits 0 at k = 180
                let (s, c) = a.sin_cos();
                [
                    c * axis[0] + s * t[0],
                    c * axis[1] + s * t[1],
                    c * axis[2] + s * t[2],
                ]
            })
            .collect();
        v.extend((0..300).map(|_| rng.dir()));
        v
    }

    /// One-sided disc of area a: Σ over 16×32 pieces of a_i·max(⟨nd,ω⟩,0) → SH.
    /// vs a·g_L(t): tolerance 1e-4·a (512 f32 accumulations: worst case ~512·6e-8 relative).
    /// vs a·max(t,0): within a·ε_L + 1e-4·a, ε_L the measured ringing; and that bound is attained
    /// (the horizon direction is probed), i.e. the SH area is off by up to 9.4 % of a at order 2.
    /// Two-sided disc (pieces with ±nd): a|t| with odd bands cancelling; vs a(g_L(t)+g_L(−t))
    /// tolerance 1e-4·a, vs a|t| within 2aε_L.
    #[test]
    fn disc_projected_area() {
        let mut rng = Rng::seeded(5);
        let nd = normalize([0.4, 0.7, -0.3]);
        let pieces = disc_pieces(0.5, 16, 32);
        let a: f64 = pieces.iter().sum();
        assert!((a - PI64 * 0.25).abs() < 1e-12);
        for order in 0..=MAX_ORDER {
            let n = num_coeffs(order);
            let (eps, _) = cosine_error_stats(order);
            let mut one = vec![0.0f32; n];
            let mut two = vec![0.0f32; n];
            for &ai in &pieces {
                add_clamped_cosine(order, v3(nd), ai as f32, &mut one);
                add_clamped_cosine(order, v3(nd), ai as f32, &mut two);
                add_clamped_cosine(order, -v3(nd), ai as f32, &mut two);
            }
            let mut worst: f64 = 0.0;
            for w in probe_dirs(nd, &mut rng) {
                let t = dot3(nd, w);
                let s1 = eval(order, &one, v3(w)) as f64;
                let s2 = eval(order, &two, v3(w)) as f64;
                assert!((s1 - a * truncated_cosine(order, t)).abs() < 1e-4 * a);
                assert!((s1 - a * t.max(0.0)).abs() <= a * eps + 1e-4 * a);
                let g2 = truncated_cosine(order, t) + truncated_cosine(order, -t);
                assert!((s2 - a * g2).abs() < 1e-4 * a);
                assert!((s2 - a * t.abs()).abs() <= 2.0 * a * eps + 1e-4 * a);
                worst = worst.max((s1 - a * t.max(0.0)).abs());
            }
            assert!(
                worst > 0.99 * a * eps,
                "bound should be attained at the horizon"
            );
            println!(
                "disc order {order}: max |SH − a·max(cos,0)| / a = {:.4}",
                worst / a
            );
        }
    }

    /// Curved case: a spherical cap (radius ρ, half-angle 60°, oblique axis) cut into GL(8)×24
    /// pieces with outward normals n_i. The SH sum evaluates to Σ a_i g_L(⟨n_i,ω⟩) (tolerance
    /// 1e-4·A, f32 accumulation) and differs from the direct sum Σ a_i max(⟨n_i,ω⟩,0) by at most
    /// ε_L·A (each piece rings by ≤ ε_L a_i); the measured error is printed (smaller: the pieces'
    /// ringing partly averages out). Full hemisphere: the exact projected area is
    /// πρ²/2·(1 + ⟨axis,ω⟩), which has only bands 0 and 1, so at every order ≥ 1 the SH sum must
    /// reproduce it (the coefficients are GL-exact polynomial integrals over the cap): tolerance
    /// 1e-4·A.
    #[test]
    fn curved_cap_projected_area() {
        let mut rng = Rng::seeded(9);
        let axis = normalize([-0.2, 0.5, 0.6]);
        let rho = 0.3;
        for (lo, label) in [(0.5f64, "60° cap"), (0.0, "hemisphere")] {
            let pieces: Vec<([f64; 3], f64)> = cap_rule(axis, lo, 8, 24)
                .into_iter()
                .map(|(d, w)| (d, w * rho * rho))
                .collect();
            let area: f64 = pieces.iter().map(|p| p.1).sum();
            assert!((area - 2.0 * PI64 * rho * rho * (1.0 - lo)).abs() < 1e-12);
            for order in 0..=MAX_ORDER {
                let (eps, _) = cosine_error_stats(order);
                let mut sh = [0.0f32; MAX_COEFFS];
                for &(nrm, ai) in &pieces {
                    add_clamped_cosine(order, v3(nrm), ai as f32, &mut sh);
                }
                let mut worst: f64 = 0.0;
                for w in probe_dirs(axis, &mut rng) {
                    let got = eval(order, &sh, v3(w)) as f64;
                    let series: f64 = pieces
                        .iter()
                        .map(|&(nr, ai)| ai * truncated_cosine(order, dot3(nr, w)))
                        .sum();
                    let direct: f64 = pieces
                        .iter()
                        .map(|&(nr, ai)| ai * dot3(nr, w).max(0.0))
                        .sum();
                    assert!((got - series).abs() < 1e-4 * area);
                    assert!((got - direct).abs() <= eps * area + 1e-4 * area);
                    worst = worst.max((got - direct).abs());
                    if lo == 0.0 && order >= 1 {
                        let exact = PI64 * rho * rho / 2.0 * (1.0 + dot3(axis, w));
                        assert!((got - exact).abs() < 1e-4 * area, "{got} vs {exact}");
                    }
                }
                println!(
                    "{label} order {order}: max |SH − direct sum| / area = {:.4} (bound {eps:.4})",
                    worst / area
                );
            }
        }
    }

    // ---- windowing ----------------------------------------------------------------------------

    fn windowed_min(order: usize, window: Window) -> (f64, f64) {
        let axis = normalize([0.1, -0.3, 0.9]);
        let mut c = [0.0f32; MAX_COEFFS];
        add_clamped_cosine(order, v3(axis), 1.0, &mut c);
        let band0 = c[0];
        apply_window(order, window, &mut c);
        assert_eq!(c[0], band0, "σ_0 must be 1 (flux preserved)");
        let (t, _) = frame(axis);
        let mut min = f64::MAX;
        let mut peak = 0.0;
        for k in 0..=20_000 {
            let a = PI64 * k as f64 / 20_000.0;
            let (s, co) = a.sin_cos();
            let w = [
                co * axis[0] + s * t[0],
                co * axis[1] + s * t[1],
                co * axis[2] + s * t[2],
            ];
            let v = eval(order, &c, v3(w)) as f64;
            min = min.min(v);
            if k == 0 {
                peak = v;
            }
        }
        (min, peak)
    }

    /// Windowing raises the most negative value of the clamped-cosine reconstruction (by more
    /// than 1e-3, far above the 1e-6 f32 noise of the evaluation) and lowers the peak (blur).
    /// Also pins the documented fact that Hanning with the textbook width L+1 makes order 2
    /// worse, which is why the defaults use L+2.
    #[test]
    fn windowing_reduces_negative_lobe() {
        assert_eq!(window_factors(Window::None), [1.0; 5]);
        assert_eq!(window_factors(Window::default()), [1.0; 5]);
        for order in [2usize, 4] {
            let (m0, p0) = windowed_min(order, Window::None);
            for w in [Window::hanning(order), Window::lanczos(order)] {
                let (m, p) = windowed_min(order, w);
                println!("order {order} {w:?}: min {m0:.4} -> {m:.4}, peak {p0:.4} -> {p:.4}");
                assert!(m > m0 + 1e-3, "{w:?} should reduce the negative lobe");
                assert!(p < p0);
            }
        }
        let (m0, _) = windowed_min(2, Window::None);
        let (mh, _) = windowed_min(2, Window::Hanning { width: 3.0 });
        let (ml, _) = windowed_min(2, Window::Lanczos { width: 3.0 });
        println!("order 2 width 3: Hanning min {mh:.4}, Lanczos min {ml:.4} (none {m0:.4})");
        assert!(mh < m0, "Hanning(L+1) at order 2 deepens the back lobe");
        let s = window_factors(Window::Hanning { width: 3.0 });
        assert!((s[1] - 0.75).abs() < 1e-6 && (s[2] - 0.25).abs() < 1e-6 && s[3] == 0.0);
    }

    // ---- specialisations and helpers ----------------------------------------------------------

    /// Specialised order-2 paths vs the general ones: the basis is the same code (bitwise
    /// equal); sums may associate differently, so 1e-6 relative for dot products.
    #[test]
    fn specialisations_match_general() {
        let mut rng = Rng::seeded(13);
        for _ in 0..200 {
            let d = v3(rng.dir());
            let mut b = [0.0f32; 9];
            eval_basis(2, d, &mut b);
            assert_eq!(b, eval_basis_order2(d));

            let set: [f32; 9] = std::array::from_fn(|_| (2.0 * rng.unit() - 1.0) as f32);
            let by_dot9 = dot9(&b, &set);
            let mut padded = [0.0f32; 25];
            padded[..9].copy_from_slice(&set);
            let generic = eval(4, &padded, d);
            assert!((by_dot9 - dot(&b, &set)).abs() <= 1e-6 * (1.0 + by_dot9.abs()));
            assert!((generic - by_dot9).abs() <= 1e-6 * (1.0 + by_dot9.abs()));

            let axis = v3(rng.dir());
            let w = rng.unit() as f32;
            let (mut one, mut z) = ([0.0f32; 9], [0.0f32; 9]);
            add_clamped_cosine(2, axis, w, &mut one);
            add_zonal(2, axis, &CLAMPED_COSINE_ZH, w, &mut z);
            for i in 0..9 {
                assert!((z[i] - one[i]).abs() < 1e-6);
            }
            let general = irradiance(4, &padded, axis); // band ≥ 3 coefficients are zero
            let order2 = irradiance(2, &set, axis);
            assert!((general - order2).abs() <= 1e-6 * (1.0 + general.abs()));
        }
    }
}
