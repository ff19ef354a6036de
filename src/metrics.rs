//! Image difference metrics: the numbers `bicluster diff` prints, the regression images and
//! (later) the compare suites gate on. One call, [`difference`], compares a test image A with
//! a reference B of the same size and returns every metric ([`Metrics`]) and the per-pixel
//! FLIP map (for [`Difference::heatmap`]).
//!
//! Definitions (sums over the compared pixels i and channels c = R, G, B, in f64; N = 3 × the
//! number of compared pixels):
//! - `mse` = Σ (a−b)² / N, `rmse` = √mse, `mae` = Σ |a−b| / N, `max_abs` = max |a−b|;
//! - `relmse` = Σ (a−b)² / (b² + ε) / N with ε = [`RELMSE_EPSILON`] = 1e-2: the usual relative
//!   MSE with B the reference (ε keeps black reference pixels from dominating);
//! - `mean_diff` = mean(a) − mean(b) per channel (signed); `rel_mean_diff` = the same divided
//!   by |mean(b)| (floored at 1e-10), per channel: the energy change against the reference;
//! - `flip`, `flip_max`: mean and maximum of the LDR-FLIP map (Andersson et al. 2020,
//!   "FLIP: A Difference Evaluator for Alternating Images"), computed by NVIDIA's reference C++
//!   code through the `nv-flip` crate, B as the reference, at [`FlipSettings::ppd`] pixels per
//!   degree (67 by default: 0.7 m from a 0.7 m wide 4K screen, FLIP's default). LDR-FLIP takes
//!   8-bit sRGB display images, so each image is first tone mapped at exposure 0 (scale 1) by
//!   [`ToneMap`] (ACES by default, with FLIP's own curve), clamped to [0, 1], sRGB encoded and
//!   rounded to 8 bits. Differences below one 8-bit step of the display image therefore do
//!   not reach FLIP; the other metrics see every bit.
//!
//! Non-finite values: a pixel with a NaN or ±Inf channel in A or in B is excluded from every
//! metric (counted per image in [`NonFinite`], in total in `pixels_excluded`). FLIP is a
//! spatial filter, so an excluded pixel is given the same colour in both images (A's or B's
//! finite value, else black) before filtering and is left out of the pooled mean and max;
//! nothing non-finite is propagated.

use crate::film::Image;
use crate::geometry::Rgb;
use serde::Serialize;
use std::fmt;
use std::path::Path;

/// ε of the relative MSE: (a−b)² / (b² + ε).
pub const RELMSE_EPSILON: f64 = 1e-2;

/// FLIP's default observer: 67 pixels per degree of visual angle.
pub const DEFAULT_PPD: f32 = nv_flip::DEFAULT_PIXELS_PER_DEGREE;

/// The colour [`Difference::heatmap`] gives excluded (non-finite) pixels: cyan, which the
/// magma map never reaches.
pub const EXCLUDED_COLOUR: [u8; 3] = [0, 255, 255];

/// How a linear HDR value becomes a display value in [0, 1] before LDR-FLIP (exposure 0).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum ToneMap {
    /// FLIP's ACES curve: Narkowicz's fit of the ACES filmic curve applied to 0.6·x (FLIP's
    /// pre-exposure cancellation), y = 0.6x(2.51·0.6x + 0.03) / (0.6x(2.43·0.6x + 0.59) + 0.14).
    Aces,
    /// Reinhard: y = x / (1 + x).
    Reinhard,
    /// None: y = x clamped to [0, 1] (what `render --png` writes; right for LDR inputs).
    Clamp,
}

impl ToneMap {
    pub const NAMES: &'static [&'static str] = &["aces", "reinhard", "clamp"];

    pub fn from_name(name: &str) -> Option<ToneMap> {
        match name.to_ascii_lowercase().as_str() {
            "aces" => Some(ToneMap::Aces),
            "reinhard" => Some(ToneMap::Reinhard),
            "clamp" | "none" => Some(ToneMap::Clamp),
            _ => None,
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            ToneMap::Aces => "aces",
            ToneMap::Reinhard => "reinhard",
            ToneMap::Clamp => "clamp",
        }
    }

    /// The display value in [0, 1] of a linear value (negative values and NaN give 0).
    pub fn apply(self, x: f32) -> f32 {
        let x = if x.is_nan() { 0.0 } else { x.max(0.0) };
        let y = match self {
            ToneMap::Aces => {
                if x.is_infinite() {
                    2.51 / 2.43
                } else {
                    let x = 0.6 * x;
                    x * (2.51 * x + 0.03) / (x * (2.43 * x + 0.59) + 0.14)
                }
            }
            ToneMap::Reinhard => {
                if x.is_infinite() {
                    1.0
                } else {
                    x / (1.0 + x)
                }
            }
            ToneMap::Clamp => x,
        };
        y.clamp(0.0, 1.0)
    }

    /// The 8-bit sRGB display colour FLIP is given for a linear RGB value.
    pub fn display_u8(self, c: Rgb) -> [u8; 3] {
        let q = |v: f32| (crate::film::image::linear_to_srgb(self.apply(v)) * 255.0 + 0.5).clamp(0.0, 255.0) as u8;
        [q(c.x), q(c.y), q(c.z)]
    }
}

/// How FLIP sees the images.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct FlipSettings {
    /// Pixels per degree of visual angle (FLIP's observer).
    pub ppd: f32,
    /// Tone map at exposure 0 before the 8-bit sRGB encoding.
    pub tonemap: ToneMap,
}

impl Default for FlipSettings {
    fn default() -> Self {
        FlipSettings { ppd: DEFAULT_PPD, tonemap: ToneMap::Aces }
    }
}

/// Pixels of one image with a NaN channel, and with an infinite channel (and no NaN).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize)]
pub struct NonFinite {
    pub nan_pixels: u64,
    pub inf_pixels: u64,
}

impl NonFinite {
    pub fn of(image: &Image) -> NonFinite {
        let mut n = NonFinite::default();
        for p in &image.pixels {
            if p.is_nan() {
                n.nan_pixels += 1;
            } else if !p.is_finite() {
                n.inf_pixels += 1;
            }
        }
        n
    }
    pub fn total(&self) -> u64 {
        self.nan_pixels + self.inf_pixels
    }
}

/// Every metric of A (test) against B (reference). See the module documentation.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Metrics {
    pub width: usize,
    pub height: usize,
    /// Pixels finite in both images (the metrics' population).
    pub pixels_compared: u64,
    /// Pixels non-finite in A or in B.
    pub pixels_excluded: u64,
    pub nonfinite_a: NonFinite,
    pub nonfinite_b: NonFinite,
    pub mse: f64,
    pub rmse: f64,
    pub relmse: f64,
    pub mae: f64,
    pub max_abs: f64,
    /// mean(a) − mean(b) per channel, signed.
    pub mean_diff: [f64; 3],
    /// (mean(a) − mean(b)) / |mean(b)| per channel, signed.
    pub rel_mean_diff: [f64; 3],
    pub mean_a: [f64; 3],
    pub mean_b: [f64; 3],
    /// Mean of the LDR-FLIP map over the compared pixels.
    pub flip: f64,
    /// Maximum of the LDR-FLIP map over the compared pixels.
    pub flip_max: f64,
    pub flip_settings: FlipSettings,
}

/// The metrics a gate ([`Gate`]) can name, with what each is.
pub const METRICS: &[(&str, &str)] = &[
    ("mse", "mean squared error"),
    ("rmse", "root mean squared error"),
    ("relmse", "relative MSE, (a-b)^2 / (b^2 + 1e-2)"),
    ("mae", "mean absolute error"),
    ("max_abs", "largest absolute error"),
    ("mean_diff_r", "|mean(a) - mean(b)|, red"),
    ("mean_diff_g", "|mean(a) - mean(b)|, green"),
    ("mean_diff_b", "|mean(a) - mean(b)|, blue"),
    ("rel_mean_diff", "largest |mean(a) - mean(b)| / |mean(b)| over the channels"),
    ("flip", "mean LDR-FLIP"),
    ("flip_max", "largest LDR-FLIP"),
    ("nonfinite", "pixels excluded as NaN or Inf in either image"),
];

impl Metrics {
    /// The value a gate compares: the metric itself, or for the signed mean differences
    /// their absolute value. `None` for an unknown name (see [`METRICS`]).
    pub fn value(&self, name: &str) -> Option<f64> {
        Some(match name {
            "mse" => self.mse,
            "rmse" => self.rmse,
            "relmse" => self.relmse,
            "mae" => self.mae,
            "max_abs" => self.max_abs,
            "mean_diff_r" => self.mean_diff[0].abs(),
            "mean_diff_g" => self.mean_diff[1].abs(),
            "mean_diff_b" => self.mean_diff[2].abs(),
            "rel_mean_diff" => self.rel_mean_diff.iter().fold(0.0f64, |m, v| m.max(v.abs())),
            "flip" => self.flip,
            "flip_max" => self.flip_max,
            "nonfinite" => self.pixels_excluded as f64,
            _ => return None,
        })
    }
}

/// Why two images cannot be compared.
#[derive(Clone, Debug, PartialEq)]
pub enum DiffError {
    /// A and B differ in size: (width, height) of each.
    SizeMismatch { a: (usize, usize), b: (usize, usize) },
    /// The images have no pixel, or no pixel that is finite in both.
    NothingToCompare { pixels: usize, excluded: u64 },
}

impl fmt::Display for DiffError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            DiffError::SizeMismatch { a, b } => {
                write!(f, "images differ in size: A is {}x{}, B is {}x{}", a.0, a.1, b.0, b.1)
            }
            DiffError::NothingToCompare { pixels: 0, .. } => write!(f, "the images have no pixels"),
            DiffError::NothingToCompare { pixels, excluded } => {
                write!(f, "no pixel to compare: all {} pixels are NaN or Inf in A or B ({} excluded)", pixels, excluded)
            }
        }
    }
}

impl std::error::Error for DiffError {}

/// The result of [`difference`]: the metrics and the per-pixel FLIP map.
#[derive(Clone, Debug)]
pub struct Difference {
    pub metrics: Metrics,
    /// LDR-FLIP per pixel, rows top to bottom (excluded pixels hold 0 here; see `compared`).
    pub flip_map: Vec<f32>,
    /// Per pixel: finite in both images (part of the metrics).
    pub compared: Vec<bool>,
}

/// Compares test image `a` with reference `b` (same size). See the module documentation.
pub fn difference(a: &Image, b: &Image, flip: &FlipSettings) -> Result<Difference, DiffError> {
    if (a.width, a.height) != (b.width, b.height) {
        return Err(DiffError::SizeMismatch { a: (a.width, a.height), b: (b.width, b.height) });
    }
    let n = a.pixels.len();
    let compared: Vec<bool> = a.pixels.iter().zip(&b.pixels).map(|(p, q)| p.is_finite() && q.is_finite()).collect();
    let count = compared.iter().filter(|&&c| c).count() as u64;
    let excluded = n as u64 - count;
    if count == 0 {
        return Err(DiffError::NothingToCompare { pixels: n, excluded });
    }

    let (mut se, mut rel, mut ae, mut max_abs) = (0.0f64, 0.0f64, 0.0f64, 0.0f64);
    let (mut sa, mut sb) = ([0.0f64; 3], [0.0f64; 3]);
    for i in (0..n).filter(|&i| compared[i]) {
        let (p, q) = (a.pixels[i], b.pixels[i]);
        for c in 0..3 {
            let (x, y) = (p[c] as f64, q[c] as f64);
            let d = x - y;
            se += d * d;
            rel += d * d / (y * y + RELMSE_EPSILON);
            ae += d.abs();
            max_abs = max_abs.max(d.abs());
            sa[c] += x;
            sb[c] += y;
        }
    }
    let values = 3.0 * count as f64;
    let mean_a = sa.map(|s| s / count as f64);
    let mean_b = sb.map(|s| s / count as f64);
    let mean_diff = [0, 1, 2].map(|c| mean_a[c] - mean_b[c]);
    let rel_mean_diff = [0, 1, 2].map(|c| if mean_diff[c] == 0.0 { 0.0 } else { mean_diff[c] / mean_b[c].abs().max(1e-10) });

    let flip_map = flip_map(a, b, &compared, flip);
    let (mut fsum, mut fmax) = (0.0f64, 0.0f64);
    for i in (0..n).filter(|&i| compared[i]) {
        fsum += flip_map[i] as f64;
        fmax = fmax.max(flip_map[i] as f64);
    }
    let mse = se / values;
    let metrics = Metrics {
        width: a.width,
        height: a.height,
        pixels_compared: count,
        pixels_excluded: excluded,
        nonfinite_a: NonFinite::of(a),
        nonfinite_b: NonFinite::of(b),
        mse,
        rmse: mse.sqrt(),
        relmse: rel / values,
        mae: ae / values,
        max_abs,
        mean_diff,
        rel_mean_diff,
        mean_a,
        mean_b,
        flip: fsum / count as f64,
        flip_max: fmax,
        flip_settings: *flip,
    };
    let flip_map = flip_map.iter().zip(&compared).map(|(&v, &c)| if c { v } else { 0.0 }).collect();
    Ok(Difference { metrics, flip_map, compared })
}

/// The LDR-FLIP map of test `a` against reference `b` (same size, at least one pixel): both
/// tone mapped and encoded as 8-bit sRGB by `settings.tonemap`. Pixels not `compared` get one
/// colour in both images (A's finite value, else B's, else black).
pub fn flip_map(a: &Image, b: &Image, compared: &[bool], settings: &FlipSettings) -> Vec<f32> {
    assert_eq!((a.width, a.height), (b.width, b.height));
    let n = a.pixels.len();
    let (mut da, mut db) = (Vec::with_capacity(3 * n), Vec::with_capacity(3 * n));
    for i in 0..n {
        let (p, q) = (a.pixels[i], b.pixels[i]);
        let (p, q) = if compared[i] {
            (p, q)
        } else {
            let same = if p.is_finite() {
                p
            } else if q.is_finite() {
                q
            } else {
                Rgb::ZERO
            };
            (same, same)
        };
        da.extend(settings.tonemap.display_u8(p));
        db.extend(settings.tonemap.display_u8(q));
    }
    let (w, h) = (a.width as u32, a.height as u32);
    let reference = nv_flip::FlipImageRgb8::with_data(w, h, &db);
    let test = nv_flip::FlipImageRgb8::with_data(w, h, &da);
    nv_flip::flip(reference, test, settings.ppd).to_vec()
}

/// FLIP's magma colour map, 256 entries (index = round(255 · value)).
pub fn magma() -> Vec<[u8; 3]> {
    nv_flip::magma_lut().to_vec().chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect()
}

impl Difference {
    /// The FLIP map in FLIP's magma colour map (black = no difference, through purple and
    /// orange to pale yellow = 1), as 8-bit RGB rows top to bottom; excluded pixels in
    /// [`EXCLUDED_COLOUR`].
    pub fn heatmap(&self) -> Vec<u8> {
        let lut = magma();
        let mut out = Vec::with_capacity(self.flip_map.len() * 3);
        for (&v, &c) in self.flip_map.iter().zip(&self.compared) {
            let rgb = if c { lut[((v.clamp(0.0, 1.0) * 255.0).round() as usize).min(255)] } else { EXCLUDED_COLOUR };
            out.extend(rgb);
        }
        out
    }

    /// Writes [`Difference::heatmap`] as a PNG.
    pub fn write_heatmap(&self, path: &Path) -> crate::diag::Result<()> {
        let (w, h) = (self.metrics.width as u32, self.metrics.height as u32);
        image::save_buffer(path, &self.heatmap(), w, h, image::ColorType::Rgb8)
            .map_err(|e| crate::diag::Error::new(format!("{}: cannot write heatmap: {}", path.display(), e)))
    }
}

/// One threshold: the comparison fails when the metric's value is above `limit`.
#[derive(Clone, Debug, PartialEq)]
pub struct Gate {
    pub metric: &'static str,
    pub limit: f64,
}

/// A gate checked against a [`Metrics`].
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct GateResult {
    pub metric: &'static str,
    pub limit: f64,
    pub value: f64,
    pub passed: bool,
}

impl Gate {
    /// Parses `METRIC=VALUE` (a name from [`METRICS`], a finite number).
    pub fn parse(s: &str) -> Result<Gate, String> {
        let names = || METRICS.iter().map(|m| m.0).collect::<Vec<_>>().join(", ");
        let (name, value) = s.split_once('=').ok_or_else(|| format!("\"{}\": expected METRIC=VALUE, e.g. rmse=0.01 (metrics: {})", s, names()))?;
        let name = name.trim();
        let metric = METRICS.iter().map(|m| m.0).find(|m| *m == name).ok_or_else(|| format!("unknown metric \"{}\" (known: {})", name, names()))?;
        let limit: f64 = value.trim().parse().map_err(|_| format!("\"{}\": \"{}\" is not a number", s, value.trim()))?;
        if !limit.is_finite() {
            return Err(format!("\"{}\": the limit must be a finite number", s));
        }
        Ok(Gate { metric, limit })
    }

    /// Passes when the value is at most the limit (so `rmse=0` passes identical images).
    pub fn check(&self, m: &Metrics) -> GateResult {
        let value = m.value(self.metric).expect("gate metrics are known");
        GateResult { metric: self.metric, limit: self.limit, value, passed: value <= self.limit }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn constant(w: usize, h: usize, c: Rgb) -> Image {
        Image { width: w, height: h, pixels: vec![c; w * h] }
    }

    #[test]
    fn tone_maps() {
        assert_eq!(ToneMap::Aces.apply(0.0), 0.0);
        // FLIP's curve at x = 1: 0.6(1.506 + 0.03) / (0.6(1.458 + 0.59) + 0.14).
        assert!((ToneMap::Aces.apply(1.0) - 0.9216 / 1.3688).abs() < 1e-5);
        assert_eq!(ToneMap::Aces.apply(f32::INFINITY), 1.0);
        assert_eq!(ToneMap::Aces.apply(f32::NAN), 0.0);
        assert_eq!(ToneMap::Reinhard.apply(1.0), 0.5);
        assert_eq!(ToneMap::Clamp.apply(2.0), 1.0);
        assert_eq!(ToneMap::Clamp.apply(-1.0), 0.0);
        assert_eq!(ToneMap::Clamp.display_u8(Rgb::new(0.0, 1.0, 0.2159)), [0, 255, 128]);
        for n in ToneMap::NAMES {
            assert_eq!(ToneMap::from_name(n).unwrap().name(), *n);
        }
    }

    #[test]
    fn offset_and_sizes() {
        let b = constant(4, 3, Rgb::new(0.5, 0.25, 1.0));
        let a = constant(4, 3, Rgb::new(0.6, 0.25, 0.9));
        let m = difference(&a, &b, &FlipSettings::default()).unwrap().metrics;
        assert!((m.mse - 0.02 / 3.0).abs() < 1e-8);
        assert!((m.mean_diff[0] - 0.1).abs() < 1e-7 && m.mean_diff[1] == 0.0 && (m.mean_diff[2] + 0.1).abs() < 1e-7);
        assert!((m.rel_mean_diff[0] - 0.2).abs() < 1e-6);
        let e = difference(&a, &constant(3, 4, Rgb::ZERO), &FlipSettings::default()).unwrap_err();
        assert_eq!(e.to_string(), "images differ in size: A is 4x3, B is 3x4");
    }

    #[test]
    fn gates_parse_and_check() {
        assert_eq!(Gate::parse("rmse=0.5").unwrap(), Gate { metric: "rmse", limit: 0.5 });
        let e = Gate::parse("psnr=3").unwrap_err();
        assert!(e.contains("unknown metric \"psnr\"") && e.contains("relmse") && e.contains("flip_max"), "{}", e);
        assert!(Gate::parse("rmse").is_err() && Gate::parse("rmse=x").is_err() && Gate::parse("rmse=inf").is_err());
        let im = constant(2, 2, Rgb::splat(0.3));
        let m = difference(&im, &im, &FlipSettings::default()).unwrap().metrics;
        for (name, _) in METRICS {
            assert_eq!(m.value(name), Some(0.0), "{}", name);
        }
        assert!(Gate::parse("rmse=0").unwrap().check(&m).passed);
    }
}
