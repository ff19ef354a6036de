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

/// Times one stage: `let t = StageTimer::start("parse"); ...; timings.push(t.finish());`
pub struct StageTimer {
    stage: &'static str,
    start: Instant,
}

impl StageTimer {
    pub fn start(stage: &'static str) -> Self {
        StageTimer { stage, start: Instant::now() }
    }
    pub fn finish(self) -> crate::scene::StageTiming {
        crate::scene::StageTiming {
            stage: self.stage.to_string(),
            seconds: self.start.elapsed().as_secs_f64(),
            peak_rss_bytes: peak_rss_bytes(),
        }
    }
}
