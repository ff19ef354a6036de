//! SIGINT and SIGTERM. [`install`] (the command line calls it first) sets a handler that
//! decides by the stage the process is in:
//!
//! - in a stage that can stop and keep what it did (a [`Cooperative`] guard is alive: the
//!   sample loop of `path` and `direct`, the exact sum of `vpl`, every file write of
//!   [`crate::outfile`]), the first signal only raises a flag, which that stage checks
//!   ([`requested`]) at least once per tile or shading point; the command then writes what
//!   it finished and exits with 128 + the signal (130, 143);
//! - anywhere else (parsing, building, VPL generation, the clustered gathers), there is
//!   nothing whole to keep, so the handler prints one line and exits at once with that
//!   status. Files already written are whole (they were written under a temporary name, and
//!   a write in progress defers the signal until it is renamed);
//! - a second signal quits at once, whatever the stage.
//!
//! The handler does only what is async-signal-safe: atomic stores, `write(2)`, `_exit(2)`.

use std::sync::atomic::{AtomicBool, AtomicI32, AtomicU32, Ordering};

/// The first signal received (0: none).
static SIGNAL: AtomicI32 = AtomicI32::new(0);
/// Signals received.
static COUNT: AtomicU32 = AtomicU32::new(0);
/// Live [`Cooperative`] guards.
static COOPERATIVE: AtomicU32 = AtomicU32::new(0);
/// Whether stderr is a terminal (a progress bar may be on the line: start a new one).
static TTY: AtomicBool = AtomicBool::new(false);

pub const SIGINT: i32 = 2;
pub const SIGTERM: i32 = 15;

/// The exit status of a process stopped by signal `sig` (the shell's convention).
pub fn exit_code(sig: i32) -> i32 {
    128 + sig
}

/// "SIGINT", "SIGTERM".
pub fn name(sig: i32) -> &'static str {
    match sig {
        SIGINT => "SIGINT",
        SIGTERM => "SIGTERM",
        _ => "a signal",
    }
}

/// The signal that asked this process to stop, if one did.
pub fn requested() -> Option<i32> {
    match SIGNAL.load(Ordering::SeqCst) {
        0 => None,
        s => Some(s),
    }
}

/// While alive, the first signal only raises the flag ([`requested`]): the holder checks it
/// and stops with what it finished. Nested guards count.
pub struct Cooperative(());

/// Enters a stage that checks [`requested`] itself (see the module doc).
pub fn cooperate() -> Cooperative {
    COOPERATIVE.fetch_add(1, Ordering::SeqCst);
    Cooperative(())
}

impl Drop for Cooperative {
    fn drop(&mut self) {
        COOPERATIVE.fetch_sub(1, Ordering::SeqCst);
    }
}

/// Installs the handler for SIGINT and SIGTERM (a no-op where there is no libc).
pub fn install() {
    #[cfg(target_os = "linux")]
    {
        // SAFETY: isatty only reads the descriptor's state.
        TTY.store(unsafe { libc::isatty(2) } == 1, Ordering::Relaxed);
        for sig in [libc::SIGINT, libc::SIGTERM] {
            // SAFETY: a zeroed sigaction with a handler and an empty mask is valid; the
            // handler below only calls async-signal-safe functions.
            unsafe {
                let mut sa: libc::sigaction = std::mem::zeroed();
                sa.sa_sigaction = handler as extern "C" fn(libc::c_int) as usize;
                sa.sa_flags = libc::SA_RESTART;
                libc::sigemptyset(&mut sa.sa_mask);
                libc::sigaction(sig, &sa, std::ptr::null_mut());
            }
        }
    }
}

#[cfg(target_os = "linux")]
extern "C" fn handler(sig: libc::c_int) {
    let n = COUNT.fetch_add(1, Ordering::SeqCst) + 1;
    let _ = SIGNAL.compare_exchange(0, sig, Ordering::SeqCst, Ordering::SeqCst);
    if n == 1 && COOPERATIVE.load(Ordering::SeqCst) > 0 {
        return;
    }
    let msg: &[u8] = match (n, sig) {
        (1, libc::SIGTERM) => b"bicluster: interrupted by SIGTERM: stopped (this stage keeps nothing; files already written are whole)\n",
        (1, _) => b"bicluster: interrupted by SIGINT: stopped (this stage keeps nothing; files already written are whole)\n",
        (_, libc::SIGTERM) => b"bicluster: second signal (SIGTERM): quit at once\n",
        _ => b"bicluster: second signal (SIGINT): quit at once\n",
    };
    // SAFETY: write(2) and _exit(2) are async-signal-safe; the buffers are static.
    unsafe {
        if TTY.load(Ordering::Relaxed) {
            libc::write(2, b"\n".as_ptr().cast(), 1);
        }
        libc::write(2, msg.as_ptr().cast(), msg.len());
        libc::_exit(exit_code(SIGNAL.load(Ordering::SeqCst)));
    }
}

/// The error a stopped command returns: one line saying what was kept. The command line
/// prints it and exits with [`exit_code`].
pub fn stopped(sig: i32, kept: &str) -> crate::diag::Error {
    crate::diag::Error::new(format!("bicluster: interrupted by {}: {kept}", name(sig)))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn codes_and_names() {
        assert_eq!(exit_code(SIGINT), 130);
        assert_eq!(exit_code(SIGTERM), 143);
        assert_eq!(name(SIGTERM), "SIGTERM");
        assert_eq!(requested(), None, "no signal in the unit tests");
        let g = cooperate();
        assert!(COOPERATIVE.load(Ordering::SeqCst) >= 1);
        drop(g);
    }
}
