//! `bicluster diff A B`: every metric of [`crate::metrics`] for test image A against reference
//! image B (EXR, PFM or PNG; PNG is decoded from sRGB to linear), optionally gated.
//!
//! Exit codes: 0 = compared (and every `--fail-above` gate passed), 1 = a gate failed (each
//! failing gate is named on stderr), 2 = usage or I/O error (bad arguments, unreadable
//! file, different sizes, nothing finite to compare). Results go to stdout (text, or one JSON
//! object with `--json`), messages to stderr.
//!
//! `--crop X0 X1 Y0 Y1` is in pixels, half-open: columns X0..X1-1 and rows Y0..Y1-1, row 0 at
//! the top (as the EXR and PNG show it), 0 <= X0 < X1 <= width and 0 <= Y0 < Y1 <= height.
//! Every metric, FLIP included, is then computed on the cropped images as if they were whole
//! (FLIP's filters see no pixel outside the crop), and the heatmap is of the crop.

use crate::diag::{Error, Result};
use crate::film::image::ImageFormat;
use crate::film::Image;
use crate::metrics::{self, FlipSettings, Gate, GateResult, Metrics, NonFinite, ToneMap};
use serde::Serialize;
use std::path::{Path, PathBuf};

#[derive(clap::Args, Debug, Default, Clone)]
pub struct DiffArgs {
    /// The test image (.exr, .pfm or .png).
    pub a: PathBuf,
    /// The reference image (.exr, .pfm or .png): relMSE and FLIP take B as the reference.
    pub b: PathBuf,
    /// Print one JSON object (every metric, sizes, NaN/Inf counts, gates) instead of text.
    #[arg(long)]
    pub json: bool,
    /// Write the FLIP map as a PNG in FLIP's magma colour map (excluded pixels cyan).
    #[arg(long, value_name = "OUT.png")]
    pub heatmap: Option<PathBuf>,
    /// Compare only pixels X0..X1-1, rows Y0..Y1-1 (pixels, row 0 at the top; or one
    /// argument "x0,x1,y0,y1").
    #[arg(long, num_args = 1..=4, value_name = "X0 X1 Y0 Y1")]
    pub crop: Option<Vec<String>>,
    /// Exit with code 1 if METRIC is above VALUE (repeatable), e.g. relmse=0.01 or flip=0.05.
    #[arg(long = "fail-above", value_name = "METRIC=VALUE")]
    pub fail_above: Vec<String>,
    /// Tone map before FLIP, at exposure 0: aces (FLIP's curve), reinhard or clamp.
    /// Default: clamp when both images are PNG (already display images), else aces.
    #[arg(long)]
    pub tonemap: Option<String>,
    /// FLIP's pixels per degree of visual angle.
    #[arg(long, default_value_t = metrics::DEFAULT_PPD)]
    pub ppd: f32,
}

/// Exit code: every gate passed.
pub const EXIT_OK: i32 = 0;
/// Exit code: a `--fail-above` gate failed.
pub const EXIT_GATE_FAILED: i32 = 1;
/// Exit code: usage or I/O error.
pub const EXIT_ERROR: i32 = 2;

/// One input as the JSON output describes it.
#[derive(Serialize)]
struct InputReport {
    path: String,
    /// The file's size (before any crop).
    width: usize,
    height: usize,
    /// Counted in the compared region (the crop, if any).
    nan_pixels: u64,
    inf_pixels: u64,
}

#[derive(Serialize)]
struct Report<'a> {
    a: InputReport,
    b: InputReport,
    /// [x0, x1, y0, y1] in pixels, half-open; null = the whole image.
    crop: Option<[usize; 4]>,
    relmse_epsilon: f64,
    metrics: &'a Metrics,
    gates: &'a [GateResult],
    passed: bool,
}

fn parse_crop(v: &[String]) -> Result<[usize; 4]> {
    let parts: Vec<&str> = if v.len() == 1 { v[0].split(',').map(str::trim).collect() } else { v.iter().map(String::as_str).collect() };
    if parts.len() != 4 {
        return Err(Error::new("--crop needs four pixel values: x0 x1 y0 y1"));
    }
    let mut c = [0usize; 4];
    for (i, p) in parts.iter().enumerate() {
        c[i] = p.parse().map_err(|_| Error::new(format!("--crop: \"{}\" is not a pixel coordinate (a whole number >= 0)", p)))?;
    }
    if !(c[0] < c[1] && c[2] < c[3]) {
        return Err(Error::new(format!("--crop {} {} {} {}: need x0 < x1 and y0 < y1 (pixels, half-open)", c[0], c[1], c[2], c[3])));
    }
    Ok(c)
}

fn check_crop(c: [usize; 4], w: usize, h: usize) -> Result<()> {
    if c[1] > w || c[3] > h {
        return Err(Error::new(format!(
            "--crop {} {} {} {} is outside the {}x{} images: need x1 <= {} and y1 <= {}",
            c[0], c[1], c[2], c[3], w, h, w, h
        )));
    }
    Ok(())
}

fn read(path: &Path) -> Result<Image> {
    if !path.exists() {
        return Err(Error::new(format!("{}: no such file", path.display())));
    }
    Image::read(path)
}

/// A number in the text report: 0 as "0", else 6 significant digits.
fn num(v: f64) -> String {
    if v == 0.0 {
        "0".into()
    } else if (1e-3..1e4).contains(&v.abs()) {
        format!("{:.6}", v)
    } else {
        format!("{:.5e}", v)
    }
}

fn signed(v: f64) -> String {
    if v > 0.0 {
        format!("+{}", num(v))
    } else {
        num(v)
    }
}

fn input_line(name: &str, path: &Path, size: (usize, usize), n: &NonFinite) -> String {
    format!("{}: {} ({}x{}; NaN pixels {}, Inf pixels {})", name, path.display(), size.0, size.1, n.nan_pixels, n.inf_pixels)
}

/// The text report (stdout).
fn text(args: &DiffArgs, size: (usize, usize), crop: Option<[usize; 4]>, m: &Metrics, gates: &[GateResult]) -> String {
    let mut s = String::new();
    s += &input_line("A", &args.a, size, &m.nonfinite_a);
    s += "\n";
    s += &input_line("B (reference)", &args.b, size, &m.nonfinite_b);
    s += "\n";
    if let Some(c) = crop {
        s += &format!("crop: x {}..{}, y {}..{} ({}x{} pixels; NaN/Inf counted in the crop)\n", c[0], c[1], c[2], c[3], m.width, m.height);
    }
    s += &format!("compared {} pixels, excluded {} (NaN or Inf in A or B)\n", m.pixels_compared, m.pixels_excluded);
    let rows: [(&str, String); 11] = [
        ("mse", num(m.mse)),
        ("rmse", num(m.rmse)),
        ("relmse", format!("{}  (eps {})", num(m.relmse), metrics::RELMSE_EPSILON)),
        ("mae", num(m.mae)),
        ("max_abs", num(m.max_abs)),
        ("mean_diff", format!("R {}  G {}  B {}  (mean A - mean B)", signed(m.mean_diff[0]), signed(m.mean_diff[1]), signed(m.mean_diff[2]))),
        (
            "rel_mean_diff",
            format!("R {}  G {}  B {}", signed(m.rel_mean_diff[0]), signed(m.rel_mean_diff[1]), signed(m.rel_mean_diff[2])),
        ),
        ("mean A", format!("R {}  G {}  B {}", num(m.mean_a[0]), num(m.mean_a[1]), num(m.mean_a[2]))),
        ("mean B", format!("R {}  G {}  B {}", num(m.mean_b[0]), num(m.mean_b[1]), num(m.mean_b[2]))),
        ("flip", format!("{}  (mean)", num(m.flip))),
        ("flip_max", num(m.flip_max)),
    ];
    for (k, v) in rows {
        s += &format!("{:<14} {}\n", k, v);
    }
    s += &format!(
        "FLIP: LDR-FLIP at {} pixels/degree on 8-bit sRGB images tone mapped by {} at exposure 0\n",
        m.flip_settings.ppd,
        m.flip_settings.tonemap.name()
    );
    for g in gates {
        s += &format!("gate {} <= {}: {} ({})\n", g.metric, num(g.limit), if g.passed { "passed" } else { "FAILED" }, num(g.value));
    }
    s
}

fn diff(args: &DiffArgs) -> Result<i32> {
    // Arguments first, so that a typo is reported before any file is read.
    let gates: Vec<Gate> = args.fail_above.iter().map(|s| Gate::parse(s).map_err(|e| Error::new(format!("--fail-above {}", e)))).collect::<Result<_>>()?;
    let crop = args.crop.as_deref().map(parse_crop).transpose()?;
    if let Some(h) = &args.heatmap {
        if ImageFormat::from_path(h)? != ImageFormat::Png {
            return Err(Error::new(format!("--heatmap {}: the heatmap is written as PNG (use a .png name)", h.display())));
        }
        crate::outfile::check_writable(h)?;
    }
    if !(args.ppd.is_finite() && args.ppd > 0.0) {
        return Err(Error::new(format!("--ppd {}: must be a positive number", args.ppd)));
    }
    let both_png = [&args.a, &args.b].iter().all(|p| matches!(ImageFormat::from_path(p), Ok(ImageFormat::Png)));
    let tonemap = match &args.tonemap {
        Some(t) => ToneMap::from_name(t).ok_or_else(|| Error::new(format!("--tonemap \"{}\": known tone maps: {}", t, ToneMap::NAMES.join(", "))))?,
        None if both_png => ToneMap::Clamp,
        None => ToneMap::Aces,
    };

    let (a_full, b_full) = (read(&args.a)?, read(&args.b)?);
    if (a_full.width, a_full.height) != (b_full.width, b_full.height) {
        return Err(Error::new(format!(
            "{} is {}x{} but {} is {}x{}: images of different sizes cannot be compared",
            args.a.display(),
            a_full.width,
            a_full.height,
            args.b.display(),
            b_full.width,
            b_full.height
        )));
    }
    let (width, height) = (a_full.width, a_full.height);
    let (a, b) = match crop {
        Some(c) => {
            check_crop(c, a_full.width, a_full.height)?;
            (a_full.crop(c[0], c[2], c[1] - c[0], c[3] - c[2]), b_full.crop(c[0], c[2], c[1] - c[0], c[3] - c[2]))
        }
        None => (a_full, b_full),
    };
    let d = metrics::difference(&a, &b, &FlipSettings { ppd: args.ppd, tonemap }).map_err(|e| Error::new(e.to_string()))?;
    let m = &d.metrics;
    if let Some(h) = &args.heatmap {
        crate::outfile::write_atomically(h, |tmp| d.write_heatmap(tmp))?;
        eprintln!("wrote {}", h.display());
    }
    let results: Vec<GateResult> = gates.iter().map(|g| g.check(m)).collect();
    let passed = results.iter().all(|r| r.passed);
    if args.json {
        let input = |p: &Path, n: &NonFinite| InputReport {
            path: p.display().to_string(),
            width,
            height,
            nan_pixels: n.nan_pixels,
            inf_pixels: n.inf_pixels,
        };
        let report = Report {
            a: input(&args.a, &m.nonfinite_a),
            b: input(&args.b, &m.nonfinite_b),
            crop,
            relmse_epsilon: metrics::RELMSE_EPSILON,
            metrics: m,
            gates: &results,
            passed,
        };
        println!("{}", serde_json::to_string_pretty(&report).expect("the report serialises"));
    } else {
        print!("{}", text(args, (width, height), crop, m, &results));
    }
    for r in results.iter().filter(|r| !r.passed) {
        eprintln!("gate failed: {} = {} is above {}", r.metric, num(r.value), num(r.limit));
    }
    Ok(if passed { EXIT_OK } else { EXIT_GATE_FAILED })
}

/// Runs `diff`; never returns an error: failures print and give [`EXIT_ERROR`].
pub fn run(args: DiffArgs) -> Result<i32> {
    match diff(&args) {
        Ok(code) => Ok(code),
        Err(e) => {
            eprintln!("{}", e);
            Ok(EXIT_ERROR)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn crop_parses_and_validates() {
        assert_eq!(parse_crop(&["0,4,1,3".into()]).unwrap(), [0, 4, 1, 3]);
        assert_eq!(parse_crop(&["2".into(), "5".into(), "0".into(), "1".into()]).unwrap(), [2, 5, 0, 1]);
        assert!(parse_crop(&["4,4,0,1".into()]).is_err());
        assert!(parse_crop(&["0,0.5,0,1".into()]).is_err());
        assert!(parse_crop(&["-1,2,0,1".into()]).is_err());
        assert!(parse_crop(&["0,1,0".into()]).is_err());
        assert!(check_crop([0, 4, 0, 3], 4, 3).is_ok());
        let e = check_crop([0, 5, 0, 3], 4, 3).unwrap_err().to_string();
        assert!(e.contains("4x3"), "{}", e);
    }

    #[test]
    fn numbers_print_readably() {
        assert_eq!(num(0.0), "0");
        assert_eq!(num(0.25), "0.250000");
        assert_eq!(num(1.5e-7), "1.50000e-7");
        assert_eq!(signed(0.5), "+0.500000");
        assert_eq!(signed(-0.5), "-0.500000");
    }
}
