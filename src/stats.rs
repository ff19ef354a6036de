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

/// CPU time of this process so far (user + system, every thread), in seconds (Linux
/// `getrusage`; 0 where it cannot be read, so that a difference of two reads is 0 and the
/// callers' "no CPU time: use the wall time" fallbacks apply, and a JSON record never holds
/// NaN). Beside wall time because the machines are shared: a stage's CPU time barely moves
/// when another process takes a core, its wall time doubles. The one CPU-time helper: the
/// stages, `compare` and the benchmarks all read this.
pub fn process_cpu_seconds() -> f64 {
    #[cfg(target_os = "linux")]
    {
        // SAFETY: getrusage writes one rusage into the zeroed struct it is given.
        let mut u: libc::rusage = unsafe { std::mem::zeroed() };
        if unsafe { libc::getrusage(libc::RUSAGE_SELF, &mut u) } == 0 {
            let t = |v: libc::timeval| v.tv_sec as f64 + v.tv_usec as f64 * 1e-6;
            return t(u.ru_utime) + t(u.ru_stime);
        }
    }
    0.0
}

/// Time and peak memory of one stage (loading, rendering, output).
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize)]
pub struct StageTiming {
    pub stage: String,
    pub seconds: f64,
    /// Process CPU time (all threads) spent in the stage.
    pub cpu_seconds: f64,
    pub peak_rss_bytes: u64,
}

/// Times one stage: `let t = StageTimer::start("parse"); ...; timings.push(t.finish());`
pub struct StageTimer {
    stage: &'static str,
    start: Instant,
    cpu_start: f64,
}

impl StageTimer {
    pub fn start(stage: &'static str) -> Self {
        StageTimer { stage, start: Instant::now(), cpu_start: process_cpu_seconds() }
    }
    pub fn finish(self) -> StageTiming {
        StageTiming {
            stage: self.stage.to_string(),
            seconds: self.start.elapsed().as_secs_f64(),
            cpu_seconds: (process_cpu_seconds() - self.cpu_start).max(0.0),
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
    /// Closest-hit rays other than camera rays (BSDF-sampled continuations, light paths).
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

/// A statistic, declared once with [`stat!`] where it is counted (as pbrt-v4's
/// `STAT_COUNTER`): its name in `--stats` JSON, its unit and its meaning. Statistics are
/// recorded by reference to the declaration, so a misspelt name cannot start a new one.
#[derive(Debug)]
pub struct Stat {
    pub name: &'static str,
    pub unit: Unit,
    pub doc: &'static str,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
pub enum Unit {
    Count,
    Seconds,
    Bytes,
    /// Luminance of a flux (pbrt-v3's y() of an RGB power).
    Watts,
    Ratio,
}

/// Declares a [`Stat`]: `stat!(pub VPLS = "vpl/vpls", Count, "VPLs in the set");`
#[macro_export]
macro_rules! stat {
    ($vis:vis $id:ident = $name:literal, $unit:ident, $doc:literal) => {
        #[doc = $doc]
        $vis static $id: $crate::stats::Stat = $crate::stats::Stat { name: $name, unit: $crate::stats::Unit::$unit, doc: $doc };
    };
}

/// A distribution in brief (e.g. the cut size per shading point).
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize)]
pub struct Summary {
    pub count: u64,
    pub mean: f64,
    pub p50: f64,
    pub p99: f64,
    pub max: f64,
}

impl Summary {
    /// The summary of counts (sorted in place), e.g. one per shading point.
    pub fn of_counts(values: &mut [u32]) -> Summary {
        if values.is_empty() {
            return Summary::default();
        }
        values.sort_unstable();
        let n = values.len();
        let rank = |q: f64| values[((q * n as f64).ceil() as usize).clamp(1, n) - 1] as f64;
        let sum: f64 = values.iter().map(|&v| v as f64).sum();
        Summary { count: n as u64, mean: sum / n as f64, p50: rank(0.5), p99: rank(0.99), max: values[n - 1] as f64 }
    }
    /// The summary of `values` (sorted in place; nearest-rank percentiles).
    pub fn of(values: &mut [f64]) -> Summary {
        if values.is_empty() {
            return Summary::default();
        }
        values.sort_by(f64::total_cmp);
        let n = values.len();
        let rank = |q: f64| values[((q * n as f64).ceil() as usize).clamp(1, n) - 1];
        Summary { count: n as u64, mean: values.iter().sum::<f64>() / n as f64, p50: rank(0.5), p99: rank(0.99), max: values[n - 1] }
    }
}

#[derive(Clone, Debug, PartialEq, serde::Serialize)]
#[serde(untagged)]
pub enum StatValue {
    Number(f64),
    Summary(Summary),
    /// One number per level, bucket, ...
    List(Vec<f64>),
}

/// Recorded statistics in the order they were first recorded.
#[derive(Clone, Debug, Default)]
pub struct Counters(Vec<(&'static Stat, StatValue)>);

impl Counters {
    fn slot(&mut self, s: &'static Stat) -> &mut StatValue {
        let i = match self.0.iter().position(|(d, _)| std::ptr::eq(*d, s)) {
            Some(i) => i,
            None => {
                debug_assert!(self.0.iter().all(|(d, _)| d.name != s.name), "two statistics named {}", s.name);
                self.0.push((s, StatValue::Number(0.0)));
                self.0.len() - 1
            }
        };
        &mut self.0[i].1
    }
    /// Sets a value (replacing an earlier one).
    pub fn set(&mut self, s: &'static Stat, v: f64) {
        *self.slot(s) = StatValue::Number(v);
    }
    /// Adds to a value (0 if unset).
    pub fn add(&mut self, s: &'static Stat, v: f64) {
        let slot = self.slot(s);
        let old = match slot {
            StatValue::Number(x) => *x,
            _ => 0.0,
        };
        *slot = StatValue::Number(old + v);
    }
    pub fn set_summary(&mut self, s: &'static Stat, v: Summary) {
        *self.slot(s) = StatValue::Summary(v);
    }
    pub fn set_list(&mut self, s: &'static Stat, v: Vec<f64>) {
        *self.slot(s) = StatValue::List(v);
    }
    pub fn get(&self, s: &'static Stat) -> Option<&StatValue> {
        self.0.iter().find(|(d, _)| std::ptr::eq(*d, s)).map(|(_, v)| v)
    }
    /// The number recorded for `s` (a summary's mean, a list's sum).
    pub fn number(&self, s: &'static Stat) -> Option<f64> {
        self.get(s).map(|v| match v {
            StatValue::Number(x) => *x,
            StatValue::Summary(m) => m.mean,
            StatValue::List(l) => l.iter().sum(),
        })
    }
    pub fn iter(&self) -> impl Iterator<Item = (&'static Stat, &StatValue)> + '_ {
        self.0.iter().map(|(d, v)| (*d, v))
    }
}

impl serde::Serialize for Counters {
    fn serialize<S: serde::Serializer>(&self, ser: S) -> Result<S::Ok, S::Error> {
        use serde::ser::SerializeMap;
        let mut m = ser.serialize_map(Some(self.0.len()))?;
        for (d, v) in &self.0 {
            m.serialize_entry(d.name, v)?;
        }
        m.end()
    }
}

/// An approximation's error against the exact VPL sum at `points` shading points drawn
/// with a fixed seed (`errorpoints`): per-point relative errors of the luminance of the
/// gathered (VPL) term. `mean_rel` is the relative difference of the sums.
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize)]
pub struct ErrorVsExact {
    pub points: u64,
    pub rel_rmse: f64,
    pub mean_rel: f64,
    pub max_rel: f64,
    /// Which term was compared: "indirect", or "indirect+direct" when emitter VPLs are in the set.
    pub term: &'static str,
    /// The same figures of the outgoing radiance, what the camera sees at the point: its
    /// emission, the gathered term and the sampled direct light (the last two as the exact
    /// reference has them too), so that a dark gathered term under a bright direct one
    /// weighs as little as the pixel shows.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub outgoing: Option<RelErrors>,
}

/// Relative-error figures of one quantity (see [`ErrorVsExact`]).
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct RelErrors {
    pub rel_rmse: f64,
    pub mean_rel: f64,
    pub max_rel: f64,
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
    /// Integrator-specific statistics (VPL counts, cut sizes, ...), by declaration.
    pub counters: Counters,
    /// The approximating integrators' error against the exact VPL sum (`errorpoints`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub error_vs_exact: Option<ErrorVsExact>,
    /// VPL integrators: the checksum of the VPL set that lit the frame (16 hex digits,
    /// `VplSet::checksum`), generated or read from a VPL file.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub vpl_set: Option<String>,
    pub peak_rss_bytes: u64,
    /// The large allocations (what they hold and their bytes) and the per-record sizes.
    pub memory: MemoryStats,
    /// Set by an integrator that stopped at a signal with part of its work in the film
    /// (`crate::interrupt`): what the film holds.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub partial: Option<PartialRender>,
}

/// What an interrupted render finished.
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize)]
pub struct PartialRender {
    /// Camera samples finished over those of the whole render.
    pub fraction: f64,
    /// Samples per pixel that every pixel has.
    pub spp: u32,
    /// Samples per pixel that the most advanced pixels have (the rest have `spp`).
    pub spp_max: u32,
    /// How the work was ordered: "sample passes" (every pixel gains samples pass after
    /// pass) or "rows" (finished rows have every sample, the rest none).
    pub order: &'static str,
}

/// `--stats` memory: the render's large allocations, in the order they were made, with the
/// bytes of one shading point and of one shading-tree node (the per-stage peak resident
/// sets are in `stages`).
#[derive(Clone, Debug, Default, serde::Serialize)]
pub struct MemoryStats {
    /// The budget checked (`--max-memory`, default the machine's memory; 0 = none).
    pub budget_bytes: u64,
    /// Bytes per shading point in the shading-point set.
    pub bytes_per_shading_point: u64,
    /// Bytes per shading-tree node (`bidir`), and per point of the tree's copies.
    pub bytes_per_shading_node: u64,
    pub bytes_per_shading_tree_point: u64,
    pub allocations: Vec<MemoryItem>,
}

#[derive(Clone, Debug, Default, serde::Serialize)]
pub struct MemoryItem {
    pub what: String,
    pub bytes: u64,
}

impl MemoryStats {
    pub fn push(&mut self, (what, bytes): (String, u64)) {
        self.allocations.push(MemoryItem { what, bytes });
    }
}

impl RenderStats {
    pub fn stage_seconds(&self, stage: &str) -> f64 {
        self.stages.iter().filter(|s| s.stage == stage).map(|s| s.seconds).sum()
    }
    /// The number of integrator statistic `s`, 0 if it was not recorded.
    pub fn counter(&self, s: &'static Stat) -> f64 {
        self.counters.number(s).unwrap_or(0.0)
    }
    pub fn to_json(&self) -> String {
        serde_json::to_string_pretty(self).unwrap_or_else(|_| "{}".to_string())
    }
    /// A one-line summary for image metadata and the terminal.
    pub fn summary(&self) -> String {
        let render = self.stage_seconds("render");
        let rate = if render > 0.0 { self.camera_samples as f64 / render / 1e6 } else { 0.0 };
        let stages: Vec<String> = self.stages.iter().map(|s| format!("{} {:.3}s", s.stage, s.seconds)).collect();
        let err = match &self.error_vs_exact {
            Some(e) => {
                let out = e.outgoing.map_or(String::new(), |o| format!("; outgoing rel_rmse {:.4} mean_rel {:+.4} max_rel {:.4}", o.rel_rmse, o.mean_rel, o.max_rel));
                format!("; error vs exact ({} points, {}): rel_rmse {:.4} mean_rel {:+.4} max_rel {:.4}{}", e.points, e.term, e.rel_rmse, e.mean_rel, e.max_rel, out)
            }
            None => String::new(),
        };
        format!(
            "{}; rays camera {} shadow {} bounce {}; {:.3} M camera samples/s; peak {:.1} MiB{}",
            stages.join(", "),
            self.rays.camera,
            self.rays.shadow,
            self.rays.bounce,
            rate,
            self.peak_rss_bytes as f64 / (1024.0 * 1024.0),
            err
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

#[cfg(test)]
mod tests {
    use super::*;
    crate::stat!(A = "test/a", Count, "a counter");
    crate::stat!(B = "test/b", Seconds, "a time");

    #[test]
    fn counters_by_declaration() {
        let mut c = Counters::default();
        c.add(&A, 2.0);
        c.set(&B, 0.5);
        c.add(&A, 3.0);
        assert_eq!(c.number(&A), Some(5.0));
        assert_eq!(serde_json::to_string(&c).unwrap(), r#"{"test/a":5.0,"test/b":0.5}"#);
        let s = Summary::of(&mut [3.0, 1.0, 2.0, 10.0]);
        assert_eq!((s.count, s.mean, s.p50, s.max), (4, 4.0, 2.0, 10.0));
        assert_eq!(Summary::of(&mut []), Summary::default());
    }
}
