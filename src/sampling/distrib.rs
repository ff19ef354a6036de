//! Piecewise-constant 1D and 2D distributions (pbrt-v3's Distribution1D/2D): light selection
//! by power, area-proportional triangle choice for VPLs, environment-map importance sampling.

use crate::geometry::Vec2;

const ONE_MINUS_EPS: f32 = 1.0 - f32::EPSILON / 2.0;

/// A piecewise-constant density on [0,1) with `func.len()` equal pieces. The cdf is kept in
/// f64 so that millions of pieces (the triangles of a scene) keep a monotone cdf and their
/// share of it.
#[derive(Clone, Debug)]
pub struct Distribution1D {
    func: Vec<f32>,
    /// cdf[0] = 0, cdf[n] = 1.
    cdf: Vec<f64>,
    func_int: f64,
}

impl Distribution1D {
    /// Negative or non-finite values count as 0. An all-zero (or empty) function becomes
    /// uniform (as in pbrt-v3), so sampling never fails; `func_int()` still reports 0.
    pub fn new(f: &[f32]) -> Self {
        let n = f.len().max(1);
        let func: Vec<f32> = (0..n).map(|i| f.get(i).copied().filter(|v| v.is_finite() && *v > 0.0).unwrap_or(0.0)).collect();
        let mut cdf = Vec::with_capacity(n + 1);
        cdf.push(0.0f64);
        let mut acc = 0.0f64;
        for &x in &func {
            acc += x as f64 / n as f64;
            cdf.push(acc);
        }
        let func_int = acc;
        if func_int > 0.0 {
            for c in &mut cdf {
                *c /= func_int;
            }
        } else {
            for (i, c) in cdf.iter_mut().enumerate() {
                *c = i as f64 / n as f64;
            }
        }
        cdf[n] = 1.0;
        Distribution1D { func, cdf, func_int }
    }

    pub fn count(&self) -> usize {
        self.func.len()
    }
    /// Integral of the function over [0,1).
    pub fn func_int(&self) -> f64 {
        self.func_int
    }

    /// The piece `u` falls in: the largest i with cdf[i] <= u, so zero-width pieces are never
    /// returned for u < 1.
    fn find(&self, u: f64) -> usize {
        // partition_point gives the first index with cdf > u.
        let i = self.cdf.partition_point(|&c| c <= u);
        i.clamp(1, self.func.len()) - 1
    }

    /// Samples a discrete piece: (index, probability of that piece, u remapped into [0,1)).
    pub fn sample_discrete(&self, u: f32) -> (usize, f32, f32) {
        let i = self.find(u as f64);
        let (c0, c1) = (self.cdf[i], self.cdf[i + 1]);
        let w = c1 - c0;
        let ur = if w > 0.0 { ((u as f64 - c0) / w).clamp(0.0, 1.0) as f32 } else { 0.0 };
        (i, w as f32, ur.min(ONE_MINUS_EPS))
    }

    pub fn discrete_pmf(&self, i: usize) -> f32 {
        if i >= self.func.len() {
            return 0.0;
        }
        (self.cdf[i + 1] - self.cdf[i]) as f32
    }

    /// Samples x in [0,1): (x, density at x, piece index).
    pub fn sample_continuous(&self, u: f32) -> (f32, f32, usize) {
        let (i, pmf, ur) = self.sample_discrete(u);
        let n = self.func.len() as f32;
        let x = ((i as f32 + ur) / n).min(ONE_MINUS_EPS);
        (x, pmf * n, i)
    }

    /// Density at x in [0,1) (as `sample_continuous` returns it).
    pub fn pdf(&self, x: f32) -> f32 {
        let n = self.func.len();
        let i = ((x * n as f32) as usize).min(n - 1);
        self.discrete_pmf(i) * n as f32
    }
}

/// A piecewise-constant density on [0,1)^2: a marginal over rows (v) and a conditional per row.
#[derive(Clone, Debug)]
pub struct Distribution2D {
    conditional: Vec<Distribution1D>,
    marginal: Distribution1D,
}

impl Distribution2D {
    /// `f` is row-major, `nu` values per row, `nv` rows; missing values count as 0.
    pub fn new(f: &[f32], nu: usize, nv: usize) -> Self {
        let nu = nu.max(1);
        let nv = nv.max(1);
        let conditional: Vec<Distribution1D> = (0..nv)
            .map(|v| {
                let row: Vec<f32> = (0..nu).map(|u| f.get(v * nu + u).copied().unwrap_or(0.0)).collect();
                Distribution1D::new(&row)
            })
            .collect();
        let marg: Vec<f32> = conditional.iter().map(|c| c.func_int() as f32).collect();
        Distribution2D { marginal: Distribution1D::new(&marg), conditional }
    }

    /// Samples (u, v) in [0,1)^2 with its density over the unit square.
    pub fn sample_continuous(&self, u: Vec2) -> (Vec2, f32) {
        let (y, pdf_v, v) = self.marginal.sample_continuous(u.y);
        let (x, pdf_u, _) = self.conditional[v].sample_continuous(u.x);
        (Vec2::new(x, y), pdf_u * pdf_v)
    }

    pub fn pdf(&self, p: Vec2) -> f32 {
        let nv = self.conditional.len();
        let v = ((p.y * nv as f32) as usize).min(nv - 1);
        self.marginal.pdf(p.y) * self.conditional[v].pdf(p.x)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn discrete_matches_weights_and_skips_zeros() {
        let d = Distribution1D::new(&[1.0, 0.0, 3.0, 0.0]);
        assert!((d.discrete_pmf(0) - 0.25).abs() < 1e-6);
        assert_eq!(d.discrete_pmf(1), 0.0);
        assert!((d.discrete_pmf(2) - 0.75).abs() < 1e-6);
        let mut counts = [0u32; 4];
        for i in 0..1000 {
            let (k, p, du) = d.sample_discrete((i as f32 + 0.5) / 1000.0);
            assert!(p > 0.0 && (0.0..1.0).contains(&du));
            counts[k] += 1;
        }
        assert_eq!(counts, [250, 0, 750, 0]);
        // u exactly at a boundary and at the ends.
        assert_eq!(d.sample_discrete(0.0).0, 0);
        assert_eq!(d.sample_discrete(0.2499).0, 0);
        assert_eq!(d.sample_discrete(0.25).0, 2);
        assert_eq!(d.sample_discrete(1.0 - 1e-7).0, 2);
        assert_eq!(d.sample_discrete(0.9999999).0, 2);
        let (x, pdf, _) = d.sample_continuous(0.5);
        assert!((d.pdf(x) - pdf).abs() < 1e-5);
    }

    #[test]
    fn continuous_pdf_integrates_to_one() {
        let d = Distribution1D::new(&[0.5, 2.0, 1.0, 0.0, 4.0]);
        let n = 10_000;
        let s: f32 = (0..n).map(|i| d.pdf((i as f32 + 0.5) / n as f32)).sum::<f32>() / n as f32;
        assert!((s - 1.0).abs() < 1e-3);
        for i in 0..100 {
            let (x, pdf, _) = d.sample_continuous(i as f32 / 100.0);
            assert!((pdf - d.pdf(x)).abs() < 1e-3 * pdf.max(1.0));
        }
    }

    #[test]
    fn all_zero_is_uniform() {
        let d = Distribution1D::new(&[0.0, 0.0]);
        assert_eq!(d.func_int(), 0.0);
        assert!((d.discrete_pmf(0) - 0.5).abs() < 1e-6);
        assert!((d.discrete_pmf(1) - 0.5).abs() < 1e-6);
        assert_eq!(d.sample_discrete(0.7).0, 1);
    }

    #[test]
    fn two_d_density_consistent() {
        let f = [1.0, 2.0, 3.0, 4.0, 0.0, 6.0];
        let d = Distribution2D::new(&f, 3, 2);
        for i in 0..50 {
            let u = Vec2::new((i as f32 * 0.137) % 1.0, (i as f32 * 0.731) % 1.0);
            let (p, pdf) = d.sample_continuous(u);
            assert!((pdf - d.pdf(p)).abs() < 1e-3 * pdf);
        }
    }
}
