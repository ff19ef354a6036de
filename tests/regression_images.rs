//! Regression images: small renders of the bundled scenes (`pbrt-scenes/`) compared with
//! stored images in `tests/data/regression/` (float32 EXR, ZIP-compressed, 64x64).
//!
//! Each case is rendered at 64x64 with seed 0 and compared with its stored image by
//! `bicluster::metrics` against three tolerances: relative MSE (ε 1e-2), mean LDR-FLIP, and
//! the relative difference of the image mean (`rel_mean_diff`, largest over R, G, B). The
//! same code and seed reproduce the stored image bit for bit (the test prints whether they
//! did), but the comparison is a tolerance, so that harmless changes pass: a float
//! reordering, or even a change that draws different random numbers. The tolerances are
//! therefore set from measured seed-to-seed noise:
//! `cargo test --test regression_images -- --ignored --nocapture` renders seeds 1..=8 of
//! every case against seed 0 and prints the largest value of each metric; each tolerance is
//! that value times MARGIN (2), and the measured values are written in CASES.
//!
//! A real regression still fails. relMSE and FLIP catch structural changes (a missing light
//! or object, a shifted image, blotches); an energy change of a few percent hides in their
//! noise (a 2% brighter path image moves relMSE by 1e-4 against 3e-3 of noise), so the
//! mean is gated too. `two_percent_brighter_fails` checks, as a test of the test, that the
//! render scaled by 1 ± `energy_step` fails its gate: 2% for every case but
//! cornell-sphere-vpl, whose 400 VPLs make the image mean itself vary by 0.8% from seed to
//! seed (it is the VPL set: more camera samples, VSL radii or clamping do not change it), so
//! that its tolerance is 3.5% and its step 5%. `another_seed_passes` checks that seed 1
//! passes every gate.
//!
//! On failure the render and its FLIP heatmap are written to `target/regression/` (the
//! panic message gives the paths). After an intended change, `BLESS=1 cargo test --test
//! regression_images` rewrites the stored images whose pixels changed. The `vpl` cases
//! follow the VPL pipeline, so a change there can mean re-blessing them (and, if its noise
//! changes, measuring again).

use bicluster::accel::cwbvh::CwBvhAccel;
use bicluster::cli::render::{render_scene, RenderArgs};
use bicluster::diag::Diagnostics;
use bicluster::film::Image;
use bicluster::metrics::{self, FlipSettings, Gate, Metrics};
use bicluster::scene::{load_scene, LoadOptions};
use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::sync::{Mutex, OnceLock};

/// Tolerance = MARGIN x the largest seed-to-seed value measured over 8 seeds.
const MARGIN: f64 = 2.0;

#[derive(Clone, Copy)]
struct Case {
    name: &'static str,
    scene: &'static str,
    integrator: &'static str,
    sets: &'static [&'static str],
    spp: u32,
    /// The brightness change (relative) the gate must catch; see `two_percent_brighter_fails`.
    energy_step: f64,
    /// Largest relMSE, mean FLIP and |relative mean difference| of seeds 1..=8 against seed 0,
    /// as measured (the tolerances are MARGIN times these).
    noise: [f64; 3],
}

const CASES: &[Case] = &[
    // Measured (largest over seeds 1..=8 against seed 0): relmse, mean FLIP, |relative mean difference|.
    Case { name: "cornell-sphere-path", scene: "cornell-sphere.pbrt", integrator: "path", sets: &[], spp: 16, energy_step: 0.02, noise: [2.937e-3, 4.911e-2, 4.578e-3] },
    Case { name: "cornell-sphere-direct", scene: "cornell-sphere.pbrt", integrator: "direct", sets: &[], spp: 16, energy_step: 0.02, noise: [7.248e-4, 1.153e-2, 3.399e-3] },
    // 400 surface VPLs: the image mean itself varies by 0.8% (relative sd over 9 seeds), up
    // to 1.75% between two seeds, so its energy tolerance is 3.5% and the step it must catch
    // 5% (more VPLs barely help: 1,600 give 0.55% at 4x the time; furnace-vpl covers 2%).
    Case { name: "cornell-sphere-vpl", scene: "cornell-sphere.pbrt", integrator: "vpl", sets: &["nvpls=400"], spp: 4, energy_step: 0.05, noise: [9.521e-3, 7.598e-2, 1.753e-2] },
    Case { name: "furnace-path", scene: "furnace.pbrt", integrator: "path", sets: &[], spp: 4, energy_step: 0.02, noise: [3.437e-5, 1.181e-3, 9.032e-5] },
    Case { name: "furnace-vpl", scene: "furnace.pbrt", integrator: "vpl", sets: &["nvpls=200"], spp: 1, energy_step: 0.02, noise: [1.621e-4, 1.933e-2, 2.745e-3] },
    // bidir at its defaults with the emitter VPLs of a small far light in the light tree: the
    // post's shadow edge crosses shading clusters (issue 35). `shared_direct_pairs_fail` checks
    // that the blocks of one shadow ray a pair would fail this gate.
    Case { name: "shadow-edge-bidir", scene: "shadow-edge.pbrt", integrator: "bidir", sets: SHADOW_EDGE_SETS, spp: 16, energy_step: 0.02, noise: [5.398e-4, 1.347e-2, 4.016e-3] },
];

const SHADOW_EDGE_SETS: &[&str] = &["nvpls=500", "directvpls=4096"];


const RESOLUTION: &str = "64x64";

impl Case {
    fn gates(&self) -> [Gate; 3] {
        let [r, f, m] = self.noise.map(|v| v * MARGIN);
        [Gate { metric: "relmse", limit: r }, Gate { metric: "flip", limit: f }, Gate { metric: "rel_mean_diff", limit: m }]
    }

    fn stored(&self) -> PathBuf {
        Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/regression").join(format!("{}.exr", self.name))
    }

    fn render_uncached(&self, seed: u64) -> Image {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("pbrt-scenes").join(self.scene);
        let mut scene = load_scene(&path, &LoadOptions::default()).unwrap_or_else(|e| panic!("{}: {}", path.display(), e));
        let accel = CwBvhAccel::build(&scene);
        let args = RenderArgs {
            scene: path,
            integrator: Some(self.integrator.into()),
            set: self.sets.iter().map(|s| s.to_string()).collect(),
            spp: Some(self.spp),
            seed: Some(seed),
            resolution: Some(RESOLUTION.into()),
            quiet: true,
            nthreads: 2,
            ..Default::default()
        };
        render_scene(&mut scene, &accel, &args, &mut Diagnostics::new(false)).unwrap_or_else(|e| panic!("{}: {}", self.name, e)).image
    }

    /// The render at `seed`, once per test process: the tests share them (the lock is held
    /// while rendering, so that two tests never render the same case; each render uses both
    /// cores anyway).
    fn render(&self, seed: u64) -> Image {
        static CACHE: OnceLock<Mutex<HashMap<(&'static str, u64), Image>>> = OnceLock::new();
        let mut cache = CACHE.get_or_init(Default::default).lock().unwrap_or_else(|e| e.into_inner());
        cache.entry((self.name, seed)).or_insert_with(|| self.render_uncached(seed)).clone()
    }

    fn metadata(&self) -> Vec<(String, String)> {
        vec![
            ("bicluster.scene".into(), format!("pbrt-scenes/{}", self.scene)),
            ("bicluster.integrator".into(), self.integrator.into()),
            ("bicluster.parameters".into(), self.sets.join(" ")),
            ("bicluster.spp".into(), self.spp.to_string()),
            ("bicluster.seed".into(), "0".into()),
            ("bicluster.resolution".into(), RESOLUTION.into()),
        ]
    }
}

fn compare(test: &Image, reference: &Image) -> metrics::Difference {
    metrics::difference(test, reference, &FlipSettings::default()).unwrap_or_else(|e| panic!("{}", e))
}

/// The gates that fail, as "metric value > limit".
fn failed(case: &Case, m: &Metrics) -> Vec<String> {
    case.gates().iter().map(|g| g.check(m)).filter(|r| !r.passed).map(|r| format!("{} {:.4e} > {:.4e}", r.metric, r.value, r.limit)).collect()
}

fn summary(m: &Metrics) -> String {
    let rel = m.rel_mean_diff.iter().fold(0.0f64, |a, v| a.max(v.abs()));
    format!("relmse {:.3e}, flip {:.4}, |rel mean diff| {:.3e}", m.relmse, m.flip, rel)
}

fn out_dir() -> PathBuf {
    // CARGO_TARGET_TMPDIR is target/tmp.
    Path::new(env!("CARGO_TARGET_TMPDIR")).parent().expect("target dir").join("regression")
}

#[test]
fn renders_match_stored_images() {
    let bless = std::env::var_os("BLESS").is_some();
    let mut failures = Vec::new();
    for case in CASES {
        let got = case.render(0);
        let stored = case.stored();
        let old = Image::read(&stored).ok();
        if bless {
            if old.as_ref() == Some(&got) {
                eprintln!("{}: unchanged", case.name);
            } else {
                std::fs::create_dir_all(stored.parent().unwrap()).unwrap();
                got.write(&stored, &case.metadata()).unwrap();
                eprintln!("{}: blessed {}", case.name, stored.display());
            }
            continue;
        }
        let Some(want) = old else {
            failures.push(format!("{}: cannot read {} (BLESS=1 cargo test --test regression_images writes it)", case.name, stored.display()));
            continue;
        };
        let d = compare(&got, &want);
        let bad = failed(case, &d.metrics);
        let same = got == want;
        eprintln!("{}: {} ({})", case.name, if same { "bit-identical" } else { "differs" }, summary(&d.metrics));
        if !bad.is_empty() {
            let dir = out_dir();
            std::fs::create_dir_all(&dir).unwrap();
            let (exr, heat) = (dir.join(format!("{}.exr", case.name)), dir.join(format!("{}.heatmap.png", case.name)));
            got.write(&exr, &case.metadata()).unwrap();
            d.write_heatmap(&heat).unwrap();
            failures.push(format!(
                "{}: {} against {}; render written to {}, FLIP heatmap to {} (if the change is intended: BLESS=1 cargo test --test regression_images)",
                case.name,
                bad.join(", "),
                stored.display(),
                exr.display(),
                heat.display()
            ));
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

/// A test of the test: the gate passes a different noise realisation ...
#[test]
fn another_seed_passes() {
    for case in CASES {
        let m = compare(&case.render(1), &case.render(0)).metrics;
        let bad = failed(case, &m);
        assert!(bad.is_empty(), "{}: seed 1 against seed 0 fails: {} ({})", case.name, bad.join(", "), summary(&m));
    }
}

/// ... and fails a 2% change of energy (5% for cornell-sphere-vpl, see the top).
#[test]
fn two_percent_brighter_fails() {
    for case in CASES {
        let base = case.render(0);
        for scale in [1.0 + case.energy_step as f32, 1.0 - case.energy_step as f32] {
            let mut scaled = base.clone();
            for p in &mut scaled.pixels {
                *p *= scale;
            }
            let m = compare(&scaled, &base).metrics;
            assert!(!failed(case, &m).is_empty(), "{}: the render x {} passes the gate ({})", case.name, scale, summary(&m));
        }
    }
}

/// ... and fails the shadow edge drawn in blocks: `bidir` with one shadow ray a pair of an
/// emitter cluster and a shading cluster (`directpairs=shared`, the paper's) against the stored
/// default render.
#[test]
fn shared_direct_pairs_fail() {
    let case = CASES.iter().find(|c| c.name == "shadow-edge-bidir").expect("the shadow-edge case");
    let blocky = Case { name: "shadow-edge-bidir-shared", sets: &["nvpls=500", "directvpls=4096", "directpairs=shared"], ..*case };
    let Ok(stored) = Image::read(&case.stored()) else { panic!("cannot read {}", case.stored().display()) };
    let m = compare(&blocky.render(0), &stored).metrics;
    eprintln!("shadow edge, directpairs=shared against the stored default: {}", summary(&m));
    assert!(!failed(case, &m).is_empty(), "the blocky shadow passes the gate ({})", summary(&m));
}

/// Measures the seed-to-seed noise the tolerances come from (prints; never fails):
/// `cargo test --test regression_images -- --ignored --nocapture` (REGRESSION_CASE=text
/// measures only the cases whose name contains it).
#[test]
#[ignore]
fn measure_seed_noise() {
    let only = std::env::var("REGRESSION_CASE").unwrap_or_default();
    for case in CASES.iter().filter(|c| c.name.contains(&only)) {
        let t = std::time::Instant::now();
        let base = case.render_uncached(0);
        let secs = t.elapsed().as_secs_f64();
        let mut worst = [0.0f64; 3];
        let mut means = vec![base.mean()];
        for seed in 1..=8 {
            let r = case.render_uncached(seed);
            means.push(r.mean());
            let m = compare(&r, &base).metrics;
            eprintln!("  {} seed {}: {}", case.name, seed, summary(&m));
            let rel = m.rel_mean_diff.iter().fold(0.0f64, |a, v| a.max(v.abs()));
            for (w, v) in worst.iter_mut().zip([m.relmse, m.flip, rel]) {
                *w = w.max(v);
            }
        }
        // The image mean's own spread: the relative standard deviation over the 9 seeds (largest channel).
        let sd = (0..3)
            .map(|c| {
                let v: Vec<f64> = means.iter().map(|m| m[c]).collect();
                let mu = v.iter().sum::<f64>() / v.len() as f64;
                (v.iter().map(|x| (x - mu).powi(2)).sum::<f64>() / (v.len() - 1) as f64).sqrt() / mu.abs().max(1e-10)
            })
            .fold(0.0f64, f64::max);
        let mut brighter = base.clone();
        for p in &mut brighter.pixels {
            *p *= 1.0 + case.energy_step as f32;
        }
        let m2 = compare(&brighter, &base).metrics;
        eprintln!(
            "{}: render {:.2} s; largest over seeds 1..=8 against seed 0: relmse {:.3e}, flip {:.3e}, |rel mean diff| {:.3e}; \
             relative sd of the mean {:.2e}; x{}: {}",
            case.name,
            secs,
            worst[0],
            worst[1],
            worst[2],
            sd,
            1.0 + case.energy_step,
            summary(&m2)
        );
    }
}
