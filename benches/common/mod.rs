//! What the benchmarks share: CPU time as a criterion measurement. On the shared,
//! oversubscribed build machine the CPU-time figure says what the code costs; wall time says
//! what a run happened to get.
#![allow(dead_code)]

use criterion::measurement::{Measurement, ValueFormatter, WallTime};

/// CPU time of one clock (`libc::CLOCK_THREAD_CPUTIME_ID`: the calling thread, where criterion
/// runs a serial routine; `libc::CLOCK_PROCESS_CPUTIME_ID`: every thread, for parallel work),
/// in nanoseconds.
pub struct CpuTime(pub libc::clockid_t);

pub const THREAD_CPU: CpuTime = CpuTime(libc::CLOCK_THREAD_CPUTIME_ID);
pub const PROCESS_CPU: CpuTime = CpuTime(libc::CLOCK_PROCESS_CPUTIME_ID);

impl CpuTime {
    pub fn now_ns(&self) -> u64 {
        let mut ts = libc::timespec { tv_sec: 0, tv_nsec: 0 };
        // SAFETY: clock_gettime writes one timespec through a valid pointer.
        let r = unsafe { libc::clock_gettime(self.0, &mut ts) };
        assert_eq!(r, 0, "clock_gettime({})", self.0);
        ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64
    }
}

static WALL: WallTime = WallTime;

impl Measurement for CpuTime {
    type Intermediate = u64;
    type Value = u64;
    fn start(&self) -> u64 {
        self.now_ns()
    }
    fn end(&self, i: u64) -> u64 {
        self.now_ns() - i
    }
    fn add(&self, a: &u64, b: &u64) -> u64 {
        a + b
    }
    fn zero(&self) -> u64 {
        0
    }
    fn to_f64(&self, v: &u64) -> f64 {
        *v as f64
    }
    // Nanoseconds, as wall time's are: reuse its formatting (ms, MiB/s).
    fn formatter(&self) -> &dyn ValueFormatter {
        WALL.formatter()
    }
}
