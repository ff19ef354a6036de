//! `bicluster compare SUITE.toml`: runs a suite of contenders (integrator + parameters) over
//! scenes, resolutions and spp, with the VPLs and shading points of each frame generated once
//! and shared by every VPL contender whose generation parameters match, and writes
//! `results.json`, `results.csv`, `report.html`, `report.md`, renders, heatmaps and plots.
//!
//! - [`suite`]: the TOML schema (and `[quick]`), resolved into a [`suite::Suite`];
//! - [`run`]: execution (groups, interleaved repetitions, errors, resume);
//! - [`report`]: the analyses and the two reports; [`plot`]: SVG plots and their PNGs.

pub mod plot;
pub mod records;
pub mod report;
pub mod run;
pub mod suite;

pub use records::{Record, Results};
pub use run::Options;
pub use suite::Suite;

/// Runs `suite` into `opts.out` and writes its reports.
pub fn run_and_report(suite: &Suite, opts: &Options) -> crate::diag::Result<Results> {
    let res = run::run(suite, opts);
    // Whatever finished is reported, also when a later item failed.
    let partial = match &res {
        Ok(r) => r.clone(),
        Err(_) => records::load_results(&opts.out).unwrap_or_default(),
    };
    if !partial.records.is_empty() {
        report::write(suite, &partial, &opts.out)?;
    }
    res
}
