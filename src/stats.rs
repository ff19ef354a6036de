//! Statistics shared by every stage: wall time and peak memory per stage. Render statistics
//! (rays by kind, integrator counters) are added by the render pipeline.

use std::time::Instant;

/// Peak resident set size of this process so far, in bytes (Linux `VmHWM`; 0 elsewhere).
pub fn peak_rss_bytes() -> u64 {
    let Ok(s) = std::fs::read_to_string("/proc/self/status") else { return 0 };
    s.lines()
        .find_map(|l| l.strip_prefix("VmHWM:"))
        .and_then(|v| v.trim().trim_end_matches("kB").trim().parse::<u64>().ok())
        .map_or(0, |kb| kb * 1024)
}

/// Time and peak memory of one stage (loading, rendering, output).
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize)]
pub struct StageTiming {
    pub stage: String,
    pub seconds: f64,
    pub peak_rss_bytes: u64,
}

/// Times one stage: `let t = StageTimer::start("parse"); ...; timings.push(t.finish());`
pub struct StageTimer {
    stage: &'static str,
    start: Instant,
}

impl StageTimer {
    pub fn start(stage: &'static str) -> Self {
        StageTimer { stage, start: Instant::now() }
    }
    pub fn finish(self) -> StageTiming {
        StageTiming {
            stage: self.stage.to_string(),
            seconds: self.start.elapsed().as_secs_f64(),
            peak_rss_bytes: peak_rss_bytes(),
        }
    }
}

/// Rays traced, by kind. Each worker counts into its own copy; copies are summed when
/// tiles are merged, so counting needs no atomics.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize)]
pub struct RayCounts {
    pub camera: u64,
    /// Occlusion rays toward light samples.
    pub shadow: u64,
    /// Closest-hit rays after the camera ray (BSDF-sampled continuations).
    pub bounce: u64,
}

impl RayCounts {
    pub fn add(&mut self, o: &RayCounts) {
        self.camera += o.camera;
        self.shadow += o.shadow;
        self.bounce += o.bounce;
    }
    pub fn total(&self) -> u64 {
        self.camera + self.shadow + self.bounce
    }
}

/// Everything a render reports with `--stats FILE.json` (and summarises in the EXR header).
#[derive(Clone, Debug, Default, serde::Serialize)]
pub struct RenderStats {
    pub scene: String,
    pub integrator: String,
    pub parameters: Vec<(String, String)>,
    pub sampler: String,
    pub spp: u32,
    pub seed: u64,
    pub threads: usize,
    pub resolution: [u32; 2],
    /// Crop window pixel bounds [x0, x1) x [y0, y1).
    pub pixel_bounds: [i32; 4],
    /// Stages in order: parse, build, bvh, preprocess, render, output (and any an
    /// integrator adds).
    pub stages: Vec<StageTiming>,
    pub rays: RayCounts,
    pub camera_samples: u64,
    /// Samples dropped because their radiance was NaN, infinite or negative.
    pub rejected_samples: u64,
    /// Integrator-specific counters (VPL counts, cut sizes, ...).
    pub counters: Vec<(String, f64)>,
    pub peak_rss_bytes: u64,
}

impl RenderStats {
    pub fn stage_seconds(&self, stage: &str) -> f64 {
        self.stages.iter().filter(|s| s.stage == stage).map(|s| s.seconds).sum()
    }
    pub fn to_json(&self) -> String {
        serde_json::to_string_pretty(self).unwrap_or_else(|_| "{}".to_string())
    }
    /// A one-line summary for image metadata and the terminal.
    pub fn summary(&self) -> String {
        let render = self.stage_seconds("render");
        let rate = if render > 0.0 { self.camera_samples as f64 / render / 1e6 } else { 0.0 };
        let stages: Vec<String> = self.stages.iter().map(|s| format!("{} {:.3}s", s.stage, s.seconds)).collect();
        format!(
            "{}; rays camera {} shadow {} bounce {}; {:.3} M camera samples/s; peak {:.1} MiB",
            stages.join(", "),
            self.rays.camera,
            self.rays.shadow,
            self.rays.bounce,
            rate,
            self.peak_rss_bytes as f64 / (1024.0 * 1024.0)
        )
    }
}

/// A progress bar with ETA on stderr; hidden when quiet or when stderr is not a terminal.
pub struct Progress {
    bar: Option<indicatif::ProgressBar>,
}

impl Progress {
    pub fn hidden() -> Progress {
        Progress { bar: None }
    }
    pub fn new(total: u64, message: &str, quiet: bool) -> Progress {
        use std::io::IsTerminal;
        if quiet || !std::io::stderr().is_terminal() {
            return Progress::hidden();
        }
        let bar = indicatif::ProgressBar::new(total);
        if let Ok(style) = indicatif::ProgressStyle::with_template("{msg} [{bar:40}] {percent:>3}% {elapsed_precise} ETA {eta_precise}") {
            bar.set_style(style.progress_chars("=> "));
        }
        bar.set_message(message.to_string());
        Progress { bar: Some(bar) }
    }
    #[inline]
    pub fn inc(&self, n: u64) {
        if let Some(b) = &self.bar {
            b.inc(n);
        }
    }
    pub fn finish(&self) {
        if let Some(b) = &self.bar {
            b.finish_and_clear();
        }
    }
}
