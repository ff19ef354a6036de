//! The VPL pipeline's two direct-light terms agree: `direct=vpl` (the area lights become
//! emitter VPLs, summed exactly like the indirect ones) against `direct=sampled` (light
//! sampling at each shading point), on the bundled Cornell-style box `cornell-sphere.pbrt`
//! (one quad area light under the ceiling, two spheres).
//!
//! `nvpls=0` leaves out the indirect VPLs, so `direct=none` renders the emission seen by
//! the camera only, and each direct term is the render minus that one (same seed: the same
//! camera samples). Both estimators are unbiased for the same integral, so the image means
//! of the two direct terms must agree within their noise.
//!
//! Noise estimate: 8 seeds (`--seed`, which moves the camera samples, the emitter VPLs and
//! the light samples). Per seed s the difference of the two image means, D_s = mean(vpl_s)
//! − mean(sampled_s) (paired: the same shading points, so the camera noise cancels); the
//! standard error of their average is σ(D)/√8 with σ the sample standard deviation over the
//! seeds. The emitter-VPL error is correlated over the whole image (one VPL set per frame),
//! so per-pixel differences would underestimate it; the spread over seeds does not.

use bicluster::accel::cwbvh::CwBvhAccel;
use bicluster::cli::render::{render_scene, RenderArgs};
use bicluster::diag::Diagnostics;
use bicluster::integrators::pipeline::{VPLS_EMITTER, VPLS_INDIRECT};
use bicluster::scene::{load_scene, LoadOptions, Scene};

const SEEDS: u64 = 8;

fn render(scene: &Scene, accel: &CwBvhAccel, direct: &str, seed: u64) -> [f64; 3] {
    let mut s = scene.clone();
    let args = RenderArgs {
        scene: "cornell-sphere.pbrt".into(),
        integrator: Some("vpl".into()),
        set: vec!["nvpls=0".into(), format!("direct={direct}"), "directvpls=2048".into(), "directsamples=16".into()],
        spp: Some(1),
        seed: Some(seed),
        resolution: Some("48x48".into()),
        quiet: true,
        nthreads: 2,
        ..Default::default()
    };
    let r = render_scene(&mut s, accel, &args, &mut Diagnostics::new(false)).expect("render");
    assert_eq!(r.stats.counter(&VPLS_INDIRECT), 0.0);
    assert_eq!(r.stats.counter(&VPLS_EMITTER), if direct == "vpl" { 2048.0 } else { 0.0 });
    r.image.mean()
}

#[test]
fn direct_vpl_and_direct_sampled_agree_in_the_mean() {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/pbrt-scenes/cornell-sphere.pbrt");
    let scene = load_scene(path.as_ref(), &LoadOptions::default()).expect("bundled scene loads");
    let accel = CwBvhAccel::build(&scene);
    let mut mean_v = [0.0f64; 3];
    let mut mean_s = [0.0f64; 3];
    let mut diffs: Vec<[f64; 3]> = Vec::new();
    for seed in 0..SEEDS {
        let none = render(&scene, &accel, "none", seed);
        let v = render(&scene, &accel, "vpl", seed);
        let s = render(&scene, &accel, "sampled", seed);
        let dv: [f64; 3] = [0, 1, 2].map(|c| v[c] - none[c]);
        let ds: [f64; 3] = [0, 1, 2].map(|c| s[c] - none[c]);
        for c in 0..3 {
            mean_v[c] += dv[c] / SEEDS as f64;
            mean_s[c] += ds[c] / SEEDS as f64;
        }
        diffs.push([0, 1, 2].map(|c| dv[c] - ds[c]));
    }
    let n = SEEDS as f64;
    for c in 0..3 {
        let d = diffs.iter().map(|x| x[c]).sum::<f64>() / n;
        let var = diffs.iter().map(|x| (x[c] - d).powi(2)).sum::<f64>() / (n - 1.0);
        let se = (var / n).sqrt();
        let rel = d / mean_s[c];
        eprintln!(
            "channel {c}: direct term vpl {:.5}, sampled {:.5}; difference {d:+.6} ({:+.3}%), standard error {se:.6} ({:.3}%)",
            mean_v[c],
            mean_s[c],
            rel * 100.0,
            se / mean_s[c] * 100.0
        );
        assert!(mean_s[c] > 0.01, "a direct term to compare");
        // Within 4 standard errors (7 degrees of freedom: a 0.5% chance for two unbiased
        // estimators; fixed seeds make the outcome deterministic), and the noise itself
        // small enough that this means something: below 0.5% of the term, so that the
        // difference is also within 2% of it. Measured: differences +0.03%, +0.04%, +0.04%
        // of the term (0.5, 0.6, 0.7 standard errors), standard errors 0.06-0.07%.
        assert!(se <= 0.005 * mean_s[c], "channel {c}: too noisy to compare (se {:.3}%)", se / mean_s[c] * 100.0);
        assert!(d.abs() <= 4.0 * se, "channel {c}: direct terms differ by {d:+.6} = {:.1} standard errors", d / se);
    }
}
