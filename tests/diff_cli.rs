//! `bicluster diff` end to end (the binary on files it is given) and `bicluster::metrics`
//! against values derived by hand.
//!
//! Tolerances: the images are built from dyadic values (k/8, k/16, ...) and offsets (1/8,
//! 1/4, -1/16), so every a - b is exact in f32 and the metrics are exact up to the f64 sums:
//! they are checked to 1e-12 (relative). FLIP is checked against a closed form (below) to
//! 1e-4, the reference code's f32 arithmetic.
//!
//! FLIP reference values: on two uniform images FLIP's spatial filters (normalised) change
//! nothing and its feature (edge and point) detectors find nothing, so LDR-FLIP reduces to
//! its colour pipeline (Andersson et al. 2020, sec. 4): linear RGB -> CIELAB -> Hunt-adjusted
//! (a, b scaled by L/100) -> HyAB distance -> raised to q_c = 0.7 -> mapped to [0, 1] with
//! p_c = 0.4, p_t = 0.95 against the largest distance in the gamut (green to blue). That is
//! computed independently here (`flip_uniform`) and compared with the crate's map.

use bicluster::film::Image;
use bicluster::geometry::Rgb;
use bicluster::metrics::{self, FlipSettings, ToneMap};
use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::Command;

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_bicluster"))
}

struct Out {
    code: i32,
    stdout: String,
    stderr: String,
}

fn diff(args: &[&dyn AsRef<std::ffi::OsStr>]) -> Out {
    let mut c = bin();
    c.arg("diff");
    for a in args {
        c.arg(a);
    }
    let o = c.output().unwrap();
    Out { code: o.status.code().unwrap_or(-1), stdout: String::from_utf8_lossy(&o.stdout).into(), stderr: String::from_utf8_lossy(&o.stderr).into() }
}

fn json(o: &Out) -> Value {
    serde_json::from_str(&o.stdout).unwrap_or_else(|e| panic!("not JSON ({}): {}\nstderr: {}", e, o.stdout, o.stderr))
}

/// A reference image of dyadic values.
fn pattern(w: usize, h: usize) -> Image {
    let mut im = Image::new(w, h);
    for y in 0..h {
        for x in 0..w {
            im.pixels[y * w + x] = Rgb::new((x % 8) as f32 / 8.0, (y % 4) as f32 / 4.0 + 0.5, ((x + y) % 16) as f32 / 16.0 + 0.25);
        }
    }
    im
}

const OFFSET: [f32; 3] = [0.125, 0.25, -0.0625];

fn offset(im: &Image) -> Image {
    let mut o = im.clone();
    for p in &mut o.pixels {
        *p += Rgb::from(OFFSET);
    }
    o
}

fn write(dir: &Path, name: &str, im: &Image) -> PathBuf {
    let p = dir.join(name);
    im.write(&p, &vec![]).unwrap();
    p
}

fn close(got: f64, want: f64, what: &str) {
    assert!((got - want).abs() <= 1e-12 * want.abs().max(1e-300) || got == want, "{}: got {} want {}", what, got, want);
}

fn metric(js: &Value, name: &str) -> f64 {
    js["metrics"][name].as_f64().unwrap_or_else(|| panic!("metric {} missing in {}", name, js))
}

/// Exact metrics of `offset(b)` against `b`, over the pixels of `b` that `keep` says.
fn expected_offset_metrics(b: &Image, keep: impl Fn(usize) -> bool) -> [f64; 5] {
    let (mut se, mut rel, mut ae, mut n) = (0.0f64, 0.0f64, 0.0f64, 0.0f64);
    for (_, p) in b.pixels.iter().enumerate().filter(|(i, _)| keep(*i)) {
        for c in 0..3 {
            let d = OFFSET[c] as f64;
            let y = p[c] as f64;
            se += d * d;
            rel += d * d / (y * y + 0.01);
            ae += d.abs();
            n += 1.0;
        }
    }
    [se / n, (se / n).sqrt(), rel / n, ae / n, 0.25]
}

#[test]
fn identical_images_give_zero_and_pass_rmse_zero() {
    let dir = tempfile::tempdir().unwrap();
    let a = write(dir.path(), "a.exr", &pattern(40, 24));
    let o = diff(&[&a, &a, &"--json", &"--fail-above", &"rmse=0", &"--fail-above", &"flip=0"]);
    assert_eq!(o.code, 0, "{}", o.stderr);
    let js = json(&o);
    for m in ["mse", "rmse", "relmse", "mae", "max_abs", "flip", "flip_max"] {
        assert_eq!(metric(&js, m), 0.0, "{}", m);
    }
    for c in 0..3 {
        assert_eq!(js["metrics"]["mean_diff"][c].as_f64(), Some(0.0));
    }
    assert_eq!(js["passed"], Value::Bool(true));
    assert_eq!(js["gates"][0]["metric"], "rmse");
    assert_eq!(js["a"]["width"].as_u64(), Some(40));
    assert_eq!(js["a"]["height"].as_u64(), Some(24));
    assert_eq!(js["metrics"]["pixels_compared"].as_u64(), Some(40 * 24));
    // The text form says the same.
    let t = diff(&[&a, &a, &"--fail-above", &"rmse=0"]);
    assert_eq!(t.code, 0, "{}", t.stderr);
    assert!(t.stdout.contains("gate rmse <= 0: passed (0)"), "{}", t.stdout);
}

#[test]
fn constant_offset_gives_exact_metrics() {
    let dir = tempfile::tempdir().unwrap();
    let b = pattern(32, 16);
    let (pa, pb) = (write(dir.path(), "a.exr", &offset(&b)), write(dir.path(), "b.exr", &b));
    let o = diff(&[&pa, &pb, &"--json"]);
    assert_eq!(o.code, 0, "{}", o.stderr);
    let js = json(&o);
    let [mse, rmse, relmse, mae, max_abs] = expected_offset_metrics(&b, |_| true);
    // (1/64 + 1/16 + 1/256) / 3 exactly.
    assert_eq!(mse, (0.015625 + 0.0625 + 0.00390625) / 3.0);
    close(metric(&js, "mse"), mse, "mse");
    close(metric(&js, "rmse"), rmse, "rmse");
    close(metric(&js, "relmse"), relmse, "relmse");
    close(metric(&js, "mae"), mae, "mae");
    close(metric(&js, "max_abs"), max_abs, "max_abs");
    for c in 0..3 {
        close(js["metrics"]["mean_diff"][c].as_f64().unwrap(), OFFSET[c] as f64, "mean_diff");
    }
    assert!(metric(&js, "flip") > 0.0);
    // Swapped, the mean difference changes sign and relMSE (B is the reference) changes.
    let s = json(&diff(&[&pb, &pa, &"--json"]));
    close(s["metrics"]["mean_diff"][0].as_f64().unwrap(), -0.125, "mean_diff swapped");
    close(metric(&s, "mse"), mse, "mse swapped");
    let mut rel_swapped = 0.0;
    for p in &offset(&b).pixels {
        for c in 0..3 {
            rel_swapped += (OFFSET[c] as f64).powi(2) / ((p[c] as f64).powi(2) + 0.01);
        }
    }
    rel_swapped /= 3.0 * b.pixels.len() as f64;
    close(metric(&s, "relmse"), rel_swapped, "relmse against the other reference");
    assert!((rel_swapped - relmse).abs() > 1e-3 * relmse);
}

#[test]
fn different_sizes_are_refused_naming_both() {
    let dir = tempfile::tempdir().unwrap();
    let a = write(dir.path(), "a.pfm", &pattern(64, 32));
    let b = write(dir.path(), "b.exr", &pattern(32, 64));
    let o = diff(&[&a, &b]);
    assert_eq!(o.code, 2, "{}", o.stderr);
    assert!(o.stderr.contains("64x32") && o.stderr.contains("32x64") && o.stderr.contains("different sizes"), "{}", o.stderr);
    assert!(o.stdout.is_empty());
}

#[test]
fn nan_and_inf_pixels_are_counted_and_excluded() {
    let dir = tempfile::tempdir().unwrap();
    let b = pattern(32, 16);
    let mut a = offset(&b);
    let mut bb = b.clone();
    // A: 3 NaN pixels (one with NaN and Inf: counts as NaN), 2 Inf pixels; B: 1 NaN, 1 -Inf,
    // one of them on a pixel A already excludes.
    let a_nan = [3usize, 77, 200];
    let a_inf = [10usize, 300];
    a.pixels[3].x = f32::NAN;
    a.pixels[77].y = f32::NAN;
    a.pixels[200] = Rgb::new(f32::NAN, f32::INFINITY, 0.0);
    a.pixels[10].z = f32::INFINITY;
    a.pixels[300] = Rgb::splat(f32::NEG_INFINITY);
    bb.pixels[77].z = f32::NAN;
    bb.pixels[400].x = f32::NEG_INFINITY;
    let excluded: Vec<usize> = a_nan.iter().chain(&a_inf).copied().chain([400]).collect();
    let (pa, pb) = (write(dir.path(), "a.exr", &a), write(dir.path(), "b.pfm", &bb));
    let o = diff(&[&pa, &pb, &"--json"]);
    assert_eq!(o.code, 0, "{}", o.stderr);
    let js = json(&o);
    // Nothing non-finite reaches the output (serde_json would write it as null).
    let m = js["metrics"].to_string();
    assert!(!m.contains("null") && !o.stdout.contains("NaN"), "{}", o.stdout);
    assert_eq!(js["a"]["nan_pixels"].as_u64(), Some(3));
    assert_eq!(js["a"]["inf_pixels"].as_u64(), Some(2));
    assert_eq!(js["b"]["nan_pixels"].as_u64(), Some(1));
    assert_eq!(js["b"]["inf_pixels"].as_u64(), Some(1));
    assert_eq!(js["metrics"]["pixels_excluded"].as_u64(), Some(6));
    assert_eq!(js["metrics"]["pixels_compared"].as_u64(), Some(32 * 16 - 6));
    let [mse, rmse, relmse, mae, max_abs] = expected_offset_metrics(&b, |i| !excluded.contains(&i));
    close(metric(&js, "mse"), mse, "mse");
    close(metric(&js, "rmse"), rmse, "rmse");
    close(metric(&js, "relmse"), relmse, "relmse");
    close(metric(&js, "mae"), mae, "mae");
    close(metric(&js, "max_abs"), max_abs, "max_abs");
    for c in 0..3 {
        close(js["metrics"]["mean_diff"][c].as_f64().unwrap(), OFFSET[c] as f64, "mean_diff");
    }
    let f = metric(&js, "flip");
    assert!(f.is_finite() && f > 0.0 && metric(&js, "flip_max") <= 1.0);

    // Where the images agree except for the non-finite pixels, every metric is 0: the
    // excluded pixels get one colour in both images, so not even FLIP's filters see them.
    let mut same = b.clone();
    for &i in &excluded[..5] {
        same.pixels[i] = a.pixels[i];
    }
    let ps = write(dir.path(), "same.exr", &same);
    let pbb = write(dir.path(), "b.exr", &b);
    let heat = dir.path().join("heat.png");
    let js = json(&diff(&[&ps, &pbb, &"--json", &"--heatmap", &heat]));
    for m in ["mse", "relmse", "max_abs", "flip", "flip_max"] {
        assert_eq!(metric(&js, m), 0.0, "{}", m);
    }
    assert_eq!(js["metrics"]["pixels_excluded"].as_u64(), Some(5));
    // The heatmap: magma's black where equal, cyan where excluded.
    let h = image::open(&heat).unwrap().into_rgb8();
    assert_eq!(h.dimensions(), (32, 16));
    for (i, p) in h.pixels().enumerate() {
        let want = if excluded[..5].contains(&i) { metrics::EXCLUDED_COLOUR } else { metrics::magma()[0] };
        assert_eq!(p.0, want, "pixel {}", i);
    }
    // A gate can ask for no NaN/Inf at all.
    let o = diff(&[&ps, &pbb, &"--fail-above", &"nonfinite=0"]);
    assert_eq!(o.code, 1, "{}", o.stderr);
    assert!(o.stderr.contains("nonfinite"), "{}", o.stderr);
}

#[test]
fn fail_above_exits_one_naming_the_metric() {
    let dir = tempfile::tempdir().unwrap();
    let b = pattern(16, 16);
    let (pa, pb) = (write(dir.path(), "a.exr", &offset(&b)), write(dir.path(), "b.exr", &b));
    // rmse is about 0.165: the rmse gate fails, the max_abs one (0.25 <= 0.3) passes.
    let o = diff(&[&pa, &pb, &"--fail-above", &"rmse=0.1", &"--fail-above", &"max_abs=0.3"]);
    assert_eq!(o.code, 1, "{}", o.stderr);
    assert!(o.stderr.contains("gate failed: rmse"), "{}", o.stderr);
    assert!(!o.stderr.contains("max_abs"), "{}", o.stderr);
    assert!(o.stdout.contains("gate rmse <= 0.100000: FAILED"), "{}", o.stdout);
    let js = json(&diff(&[&pa, &pb, &"--json", &"--fail-above", &"mean_diff_b=0.01"]));
    assert_eq!(js["passed"], Value::Bool(false));
    assert_eq!(js["gates"][0]["value"].as_f64(), Some(0.0625), "the signed mean difference is gated by its size");
    let o = diff(&[&pa, &pb, &"--fail-above", &"rmse=1", &"--fail-above", &"flip=1"]);
    assert_eq!(o.code, 0, "{}", o.stderr);
}

#[test]
fn usage_errors_exit_two() {
    let dir = tempfile::tempdir().unwrap();
    let a = write(dir.path(), "a.exr", &pattern(16, 8));
    let run = |args: &[&dyn AsRef<std::ffi::OsStr>]| {
        let mut v: Vec<&dyn AsRef<std::ffi::OsStr>> = vec![&a, &a];
        v.extend_from_slice(args);
        diff(&v)
    };
    let o = run(&[&"--fail-above", &"psnr=30"]);
    assert_eq!(o.code, 2);
    assert!(o.stderr.contains("unknown metric \"psnr\"") && o.stderr.contains("relmse") && o.stderr.contains("flip_max"), "{}", o.stderr);
    for bad in [&["--fail-above", "rmse"][..], &["--fail-above", "rmse=abc"], &["--crop", "0", "17", "0", "8"], &["--crop", "4", "2", "0", "8"], &["--crop", "0.1,0.5,0,1"], &["--heatmap", "h.exr"], &["--tonemap", "filmic"], &["--ppd", "0"], &["--bogus"]] {
        let v: Vec<&dyn AsRef<std::ffi::OsStr>> = bad.iter().map(|s| s as &dyn AsRef<std::ffi::OsStr>).collect();
        let o = run(&v);
        assert_eq!(o.code, 2, "{:?}: {}", bad, o.stderr);
        assert!(!o.stderr.is_empty());
    }
    let o = run(&[&"--crop", &"0", &"17", &"0", &"8"]);
    assert!(o.stderr.contains("16x8"), "{}", o.stderr);
    let o = diff(&[&a, &dir.path().join("missing.exr")]);
    assert_eq!(o.code, 2);
    assert!(o.stderr.contains("missing.exr"), "{}", o.stderr);
    let bad = dir.path().join("bad.pfm");
    std::fs::write(&bad, b"PF\n2 2\n-1\n").unwrap();
    assert_eq!(diff(&[&a, &bad]).code, 2);
    let o = bin().arg("diff").arg(&a).output().unwrap();
    assert_eq!(o.status.code(), Some(2), "a missing argument is a usage error");
}

#[test]
fn pfm_and_exr_of_one_image_agree() {
    let dir = tempfile::tempdir().unwrap();
    let b = pattern(24, 20);
    let mut a = offset(&b);
    a.pixels[5].x = 3.7; // something that is not dyadic, and above 1
    let via = |ea: &str, eb: &str| {
        let pa = write(dir.path(), &format!("a.{}", ea), &a);
        let pb = write(dir.path(), &format!("b.{}", eb), &b);
        let mut js = json(&diff(&[&pa, &pb, &"--json"]));
        js["a"]["path"] = Value::Null;
        js["b"]["path"] = Value::Null;
        js
    };
    let e = via("exr", "exr");
    assert_eq!(via("pfm", "pfm"), e);
    assert_eq!(via("pfm", "exr"), e);
    assert_eq!(via("exr", "pfm"), e);
}

#[test]
fn crop_compares_the_region_only() {
    let dir = tempfile::tempdir().unwrap();
    let b = pattern(32, 16);
    let mut a = b.clone();
    // A differs from B only outside x 8..20, y 2..10 ...
    for y in 0..16 {
        for x in 0..32 {
            if !((8..20).contains(&x) && (2..10).contains(&y)) {
                a.pixels[y * 32 + x] += Rgb::splat(0.5);
            }
        }
    }
    let (pa, pb) = (write(dir.path(), "a.exr", &a), write(dir.path(), "b.exr", &b));
    let js = json(&diff(&[&pa, &pb, &"--json", &"--crop", &"8", &"20", &"2", &"10"]));
    assert_eq!(js["metrics"]["width"].as_u64(), Some(12));
    assert_eq!(js["metrics"]["height"].as_u64(), Some(8));
    assert_eq!(js["crop"], serde_json::json!([8, 20, 2, 10]));
    for m in ["mse", "max_abs", "flip"] {
        assert_eq!(metric(&js, m), 0.0, "{}", m);
    }
    // ... and one pixel column wider the difference shows.
    let js = json(&diff(&[&pa, &pb, &"--json", &"--crop", &"7,20,2,10"]));
    close(metric(&js, "max_abs"), 0.5, "max_abs");
    close(metric(&js, "mse"), 0.25 * 8.0 / (13.0 * 8.0), "mse");
}

#[test]
fn png_is_read_as_srgb() {
    let dir = tempfile::tempdir().unwrap();
    // sRGB 0, 128/255 and 255/255 are linear 0, 0.2158605 and 1.
    let mut lin = Image::new(3, 1);
    lin.pixels = vec![Rgb::ZERO, Rgb::splat(0.215_860_5), Rgb::ONE];
    let png = write(dir.path(), "a.png", &lin);
    let back = Image::read(&png).unwrap();
    for (p, q) in back.pixels.iter().zip(&lin.pixels) {
        assert!((*p - *q).abs().max_element() < 1e-6, "{:?} vs {:?}", p, q);
    }
    let exr = write(dir.path(), "a.exr", &lin);
    let js = json(&diff(&[&png, &exr, &"--json"]));
    assert!(metric(&js, "max_abs") < 1e-6 && metric(&js, "flip") == 0.0, "{}", js);
}

// ---- FLIP against its closed form on uniform images ----

fn srgb_to_linear(v: f64) -> f64 {
    if v <= 0.04045 {
        v / 12.92
    } else {
        ((v + 0.055) / 1.055).powf(2.4)
    }
}

/// Hunt-adjusted CIELAB of a linear sRGB colour (D65 white = the image of RGB (1, 1, 1)).
fn hunt_lab(c: [f64; 3]) -> [f64; 3] {
    const M: [[f64; 3]; 3] = [[0.4124564, 0.3575761, 0.1804375], [0.2126729, 0.7151522, 0.0721750], [0.0193339, 0.1191920, 0.9503041]];
    let xyz = |c: [f64; 3]| [0, 1, 2].map(|r| M[r][0] * c[0] + M[r][1] * c[1] + M[r][2] * c[2]);
    let (v, w) = (xyz(c), xyz([1.0; 3]));
    let d = 6.0f64 / 29.0;
    let f = |t: f64| if t > d * d * d { t.cbrt() } else { t / (3.0 * d * d) + 4.0 / 29.0 };
    let (fx, fy, fz) = (f(v[0] / w[0]), f(v[1] / w[1]), f(v[2] / w[2]));
    let l = 116.0 * fy - 16.0;
    [l, 0.01 * l * 500.0 * (fx - fy), 0.01 * l * 200.0 * (fy - fz)]
}

fn hyab(p: [f64; 3], q: [f64; 3]) -> f64 {
    (p[0] - q[0]).abs() + ((p[1] - q[1]).powi(2) + (p[2] - q[2]).powi(2)).sqrt()
}

/// LDR-FLIP between two uniform images of 8-bit sRGB colours `a` and `b`.
fn flip_uniform(a: [u8; 3], b: [u8; 3]) -> f64 {
    let lin = |c: [u8; 3]| c.map(|v| srgb_to_linear(v as f64 / 255.0));
    let (qc, pc, pt) = (0.7, 0.4, 0.95);
    let cmax = hyab(hunt_lab([0.0, 1.0, 0.0]), hunt_lab([0.0, 0.0, 1.0])).powf(qc);
    let e = hyab(hunt_lab(lin(a)), hunt_lab(lin(b))).powf(qc);
    if e < pc * cmax {
        pt / (pc * cmax) * e
    } else {
        pt + (e - pc * cmax) / (cmax - pc * cmax) * (1.0 - pt)
    }
}

fn uniform(c: [u8; 3]) -> Image {
    let lin = Rgb::from(c.map(|v| srgb_to_linear(v as f64 / 255.0) as f32));
    Image { width: 24, height: 16, pixels: vec![lin; 24 * 16] }
}

#[test]
fn flip_of_uniform_images_matches_the_closed_form() {
    let s = FlipSettings { tonemap: ToneMap::Clamp, ..Default::default() };
    let white = uniform([255; 3]);
    let black = uniform([0; 3]);
    assert_eq!(metrics::difference(&white, &white, &s).unwrap().metrics.flip, 0.0);
    let bw = metrics::difference(&black, &white, &s).unwrap().metrics;
    // Black against white: HyAB 100, 100^0.7 = 25.1 against c_max = 41.3: 0.9674.
    let want = flip_uniform([0; 3], [255; 3]);
    assert!((want - 0.96739).abs() < 1e-4, "{}", want);
    assert!((bw.flip - want).abs() < 1e-4 && (bw.flip_max - want).abs() < 1e-4, "{} vs {}", bw.flip, want);
    for (a, b) in [([255, 0, 0], [0, 255, 0]), ([0, 0, 0], [128, 128, 128]), ([10, 200, 30], [40, 50, 250]), ([100, 100, 100], [104, 100, 96]), ([20, 20, 20], [24, 24, 24])] {
        let got = metrics::difference(&uniform(a), &uniform(b), &s).unwrap().metrics.flip;
        let want = flip_uniform(a, b);
        assert!((got - want).abs() < 1e-4, "{:?} vs {:?}: FLIP {} closed form {}", a, b, got, want);
    }
    // Through the command line: two PNGs are compared as display images (no tone map).
    let dir = tempfile::tempdir().unwrap();
    let (pb, pw) = (write(dir.path(), "black.png", &black), write(dir.path(), "white.png", &white));
    let js = json(&diff(&[&pb, &pw, &"--json"]));
    assert_eq!(js["metrics"]["flip_settings"]["tonemap"], "clamp");
    assert!((metric(&js, "flip") - want).abs() < 1e-4, "{}", js);
    // HDR black against a white far above 1: ACES maps it to (nearly) display white.
    let bright = Image { width: 24, height: 16, pixels: vec![Rgb::splat(100.0); 24 * 16] };
    let js = json(&diff(&[&write(dir.path(), "black.exr", &black), &write(dir.path(), "bright.exr", &bright), &"--json"]));
    assert_eq!(js["metrics"]["flip_settings"]["tonemap"], "aces");
    assert!((metric(&js, "flip") - want).abs() < 1e-3, "{}", js);
}
