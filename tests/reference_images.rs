//! `path` against pbrt-v3's reference images (`<scene>/d{1,2,5}.pfm` in BICLUSTER_REFERENCES, see `bicluster::testdata`;
//! 1024-4096 spp Sobol), rendering the exact files that made them (zz-ref-d{1,2,5}.pbrt) at
//! their resolution with few samples.
//!
//! Two renders A and B with different seeds, n samples each (per scene, see SCENES).
//! - Image means: |mean((A+B)/2) - mean(R)| / mean(R) <= 1% per channel. The standard error
//!   of our mean is estimated from the data, s = sqrt(sum_i (A_i - B_i)^2 / 4) / P (pixels i,
//!   P of them: var((A+B)/2) = var(A)/2 = E[(A-B)^2]/4 per pixel); the test also asserts
//!   s <= 0.35% of the mean, so that 1% is nearly 3 standard errors and a 1% bias cannot
//!   hide in the noise.
//! - Per pixel: with sigma_i^2 the per-sample variance, E[(A_i - R_i)^2] = sigma_i^2 (1/n +
//!   1/N) (n = SPP, N = the reference's spp) and E[(A_i - B_i)^2] = 2 sigma_i^2 / n. So the
//!   ratio  Q = sum_i w_i (A_i - R_i)^2 / sum_i w_i (A_i - B_i)^2 (1 + n/N) / 2  is 1 when
//!   the error is only noise; w_i = 1 / (R_i^2 + 0.01) makes it a relative MSE (0.01 keeps
//!   dark pixels from dominating). With thousands of pixels Q's own noise is a few percent,
//!   but fireflies make the tails heavy, so we allow Q <= 1.5; a systematic per-pixel error
//!   (a shifted image, wrong filter, wrong camera mapping) of a few percent gives Q >> 2 at
//!   these noise levels.

use bicluster::accel::cwbvh::CwBvhAccel;
use bicluster::cli::render::{render_scene, RenderArgs};
use bicluster::diag::Diagnostics;
use bicluster::film::Image;
use bicluster::scene::{load_scene, LoadOptions};
use bicluster::testdata;

/// (scene, reference spp from references/README.md, our spp per seed). Our spp is chosen
/// per scene so that the standard error of the image mean is at most 0.35% (measured: at 16
/// spp per seed sponza's is ~0.8% and sibenik's ~1.4%: many small emitters and a sky light
/// seen through small openings give heavy-tailed pixels).
const SCENES: &[(&str, u32, u32)] = &[
    ("cornell-box", 4096, 16),
    ("bunny", 2048, 16),
    ("sponza", 2048, 128),
    ("sibenik", 1024, 320),
    ("conference", 1024, 16),
    ("sanmiguel", 1024, 32),
    ("room", 2048, 16),
];

fn render(scene: &str, depth: u32, seed: u64, spp: u32) -> Image {
    let path = testdata::scene(&format!("{}/zz-ref-d{}.pbrt", scene, depth)).expect("scene pack checked in run");
    let mut s = load_scene(&path, &LoadOptions::default()).unwrap_or_else(|e| panic!("{}: {}", path.display(), e));
    let accel = CwBvhAccel::build(&s);
    let args = RenderArgs { scene: path, spp: Some(spp), seed: Some(seed), quiet: true, nthreads: 2, ..Default::default() };
    render_scene(&mut s, &accel, &args, &mut Diagnostics::new(false)).expect("render").image
}

fn check(scene: &str, ref_spp: u32, spp: u32, depth: u32) -> Result<String, String> {
    let r = testdata::reference(&format!("{}/d{}.pfm", scene, depth)).expect("references checked in run");
    let r = Image::read(&r).map_err(|e| e.to_string())?;
    let a = render(scene, depth, 0, spp);
    let b = render(scene, depth, 1, spp);
    if (a.width, a.height) != (r.width, r.height) {
        return Err(format!("size {}x{} vs reference {}x{}", a.width, a.height, r.width, r.height));
    }
    let p = r.pixels.len() as f64;
    let ratio = 1.0 + spp as f64 / ref_spp as f64;
    let mut report = String::new();
    let mut errors = Vec::new();
    let (mut num, mut den) = (0.0f64, 0.0f64);
    for c in 0..3 {
        let (mut ma, mut mr, mut d2) = (0.0f64, 0.0f64, 0.0f64);
        for i in 0..r.pixels.len() {
            let (av, bv, rv) = (a.pixels[i][c] as f64, b.pixels[i][c] as f64, r.pixels[i][c] as f64);
            ma += (av + bv) * 0.5;
            mr += rv;
            d2 += (av - bv) * (av - bv);
            let w = 1.0 / (rv * rv + 0.01);
            num += w * (av - rv) * (av - rv);
            den += w * (av - bv) * (av - bv) * ratio * 0.5;
        }
        let (ma, mr) = (ma / p, mr / p);
        let se = (d2 / 4.0).sqrt() / p;
        let rel = (ma - mr) / mr;
        report += &format!(" c{} mean {:.4} ref {:.4} rel {:+.4} se {:.4};", c, ma, mr, rel, se / mr);
        if rel.abs() > 0.01 {
            errors.push(format!("channel {} mean off by {:.2}%", c, rel * 100.0));
        }
        if se / mr > 0.0035 {
            errors.push(format!("channel {}: too noisy to test the mean (se {:.3}%)", c, se / mr * 100.0));
        }
    }
    let q = num / den;
    report += &format!(" Q {:.3}", q);
    if !(q <= 1.5) {
        errors.push(format!("per-pixel relative MSE {:.3}x the noise level", q));
    }
    if errors.is_empty() { Ok(report) } else { Err(format!("{}: {}", errors.join("; "), report)) }
}

fn run(depth: u32) {
    if testdata::scenes().is_none() || testdata::references().is_none() {
        return;
    }
    let mut failures = Vec::new();
    for &(scene, ref_spp, spp) in SCENES {
        match check(scene, ref_spp, spp, depth) {
            Ok(rep) => eprintln!("{} d{}:{}", scene, depth, rep),
            Err(e) => failures.push(format!("{} d{}: {}", scene, depth, e)),
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

#[test]
fn path_matches_pbrt_v3_depth_1() {
    run(1);
}

#[test]
fn path_matches_pbrt_v3_depth_2() {
    run(2);
}

#[test]
fn path_matches_pbrt_v3_depth_5() {
    run(5);
}
