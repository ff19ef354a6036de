//! Extremes a scene can hit (issue 38, item 5), on the bundled Cornell box with two spheres:
//! emitters of radiance 1e-30 and 1e30 give the image scaled by that factor, with no Inf or
//! NaN; the whole scene (world and camera) scaled by 1e-7 or 1e7 renders the same image;
//! a NaN among a scene's numbers is an error at its file:line:col.

use bicluster::accel::cwbvh::CwBvhAccel;
use bicluster::cli::render::{render_scene, RenderArgs};
use bicluster::diag::Diagnostics;
use bicluster::film::Image;
use std::path::Path;

fn bundled_text() -> String {
    std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/pbrt-scenes/cornell-sphere.pbrt")).unwrap()
}

/// Renders scene text (written to a file in `dir`) small, with one seed.
fn render(dir: &Path, text: &str, integrator: &str, sets: &[&str]) -> Image {
    let p = dir.join(format!("s{}.pbrt", text.len()));
    std::fs::write(&p, text).unwrap();
    let mut scene = bicluster::scene::load_scene(&p, &Default::default()).expect("loads");
    let accel = CwBvhAccel::build(&scene);
    let args = RenderArgs {
        scene: p.clone(),
        integrator: Some(integrator.into()),
        set: sets.iter().map(|s| s.to_string()).collect(),
        spp: Some(2),
        seed: Some(5),
        resolution: Some("24x24".into()),
        quiet: true,
        nthreads: 2,
        ..Default::default()
    };
    render_scene(&mut scene, &accel, &args, &mut Diagnostics::new(false)).expect("renders").image
}

/// The mean over pixels and channels of |a/ka − b| / (|b| + 1e-3·mean(b)), and the largest.
fn relative(a: &Image, ka: f64, b: &Image) -> (f64, f64) {
    let mb = b.mean().iter().sum::<f64>() / 3.0;
    let (mut sum, mut max, mut n) = (0.0, 0.0f64, 0.0);
    for (p, q) in a.pixels.iter().zip(&b.pixels) {
        for c in 0..3 {
            let (x, y) = (p[c] as f64 / ka, q[c] as f64);
            let r = (x - y).abs() / (y.abs() + 1e-3 * mb);
            sum += r;
            max = max.max(r);
            n += 1.0;
        }
    }
    (sum / n, max)
}

const CASES: &[(&str, &[&str])] = &[
    ("path", &["maxdepth=3"]),
    ("direct", &[]),
    ("vpl", &["nvpls=2000"]),
    ("pbgi", &["nvpls=2000"]),
    ("bidir", &["nvpls=2000"]),
];

#[test]
fn emitters_of_1e_minus_30_and_1e30_scale_the_image() {
    let dir = tempfile::tempdir().unwrap();
    let base = bundled_text();
    assert!(base.contains("\"rgb L\" [ 17 12 4 ]"));
    for (integrator, sets) in CASES {
        let one = render(dir.path(), &base, integrator, sets);
        assert!(one.mean()[0] > 0.0);
        for k in [1e-30f64, 1e30] {
            let text = base.replace("\"rgb L\" [ 17 12 4 ]", &format!("\"rgb L\" [ {:e} {:e} {:e} ]", 17.0 * k, 12.0 * k, 4.0 * k));
            let im = render(dir.path(), &text, integrator, sets);
            assert!(im.pixels.iter().all(|p| p.is_finite()), "{integrator} at {k:e}: Inf or NaN in the image");
            let (mean, max) = relative(&im, k, &one);
            eprintln!("{integrator} emission x{k:e}: relative difference mean {mean:.2e}, max {max:.2e}");
            // The same samples and decisions at any scale (every choice is relative: light
            // powers, cut thresholds on solid angles); what differs is rounding, as each of
            // the ~20 products of a pixel rounds a value 1e±30 times larger (~1e-7 each).
            assert!(mean < 1e-5 && max < 1e-3, "{integrator} at {k:e}: mean {mean:e}, max {max:e}");
        }
    }
}

/// The scene with its world scaled by `s` and its camera by the inverse, so that every
/// camera ray sees what it saw.
fn scaled(base: &str, s: f64) -> String {
    let inv = 1.0 / s;
    base.replacen("Camera \"perspective\"", &format!("Scale {inv:e} {inv:e} {inv:e}\nCamera \"perspective\""), 1).replacen("WorldBegin", &format!("WorldBegin\n  Scale {s:e} {s:e} {s:e}"), 1)
}

#[test]
fn a_scene_scaled_by_1e_minus_7_or_1e7_renders_the_same_image() {
    let dir = tempfile::tempdir().unwrap();
    let base = bundled_text();
    for (integrator, sets) in CASES {
        let one = render(dir.path(), &base, integrator, sets);
        for s in [1e-7f64, 1e7] {
            let im = render(dir.path(), &scaled(&base, s), integrator, sets);
            assert!(im.pixels.iter().all(|p| p.is_finite()), "{integrator} at scale {s:e}: Inf or NaN");
            let (mean, max) = relative(&im, 1.0, &one);
            eprintln!("{integrator} scene x{s:e}: relative difference mean {mean:.2e}, max {max:.2e}");
            // Not bit for bit: positions and areas round differently at another scale, so a
            // ray grazing an edge may hit at one scale and miss at the other, and a VPL sample
            // near a boundary of the area CDF lands on the neighbouring triangle (a few of
            // the 2000 VPLs move: VPL noise, about half a percent of the mean here; the figures
            // are in MEASUREMENTS.md). A unit error (a factor of the scale) would be 100% or more.
            assert!(mean < 0.02, "{integrator} at scale {s:e}: mean relative difference {mean}");
        }
    }
}

#[test]
fn a_nan_in_a_scene_is_an_error_at_its_position() {
    let dir = tempfile::tempdir().unwrap();
    for (bad, col) in [("nan", 33), ("-inf", 33), ("1e999", 33)] {
        let p = dir.path().join("nan.pbrt");
        std::fs::write(&p, format!("WorldBegin\nShape \"sphere\" \"float radius\" [ {bad} ]\nWorldEnd\n")).unwrap();
        let e = bicluster::scene::load_scene(&p, &Default::default()).unwrap_err();
        let loc = e.loc.clone().expect("located");
        assert_eq!((loc.line, loc.col), (2, col), "{bad}: {e}");
        assert!(e.to_string().contains(&format!("nan.pbrt:2:{col}")), "{e}");
    }
}
