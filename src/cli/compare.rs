//! `bicluster compare SUITE.toml [--quick] [--out DIR] [--resume|--fresh]`: runs a comparison
//! suite (see `crate::compare::suite` for the schema) and writes its reports.
//!
//! Output goes to `--out`, default `compare/reports/<suite name>/` beside the suite file's
//! folder (`<suite dir>/reports/<name>/`), with `-quick` appended to the name under
//! `--quick`. Finished records are kept and skipped (`--resume`, the default); `--fresh`
//! deletes the earlier results and renders first.

use crate::compare::{self, Options, Suite};
use crate::diag::Result;
use std::path::PathBuf;

#[derive(clap::Args, Debug, Default, Clone)]
pub struct CompareArgs {
    /// The suite (TOML).
    pub suite: PathBuf,
    /// Run the suite's [quick] variant (its overrides merged over the file).
    #[arg(long)]
    pub quick: bool,
    /// Output folder (default: <suite dir>/reports/<name>[-quick]).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Keep finished records and skip their work (the default).
    #[arg(long, conflicts_with = "fresh")]
    pub resume: bool,
    /// Discard earlier results and renders first.
    #[arg(long)]
    pub fresh: bool,
    /// No progress bar and no per-record lines.
    #[arg(long)]
    pub quiet: bool,
    /// Only rewrite the reports from results.json (no rendering).
    #[arg(long, conflicts_with = "fresh")]
    pub report_only: bool,
    /// Ray backend: native (the own BVH), embree (built with the `embree` feature) or auto
    /// (embree where compiled in).
    #[arg(long, default_value = "auto", value_parser = crate::accel::Backend::parse)]
    pub accel: crate::accel::Backend,
}

pub fn run(args: CompareArgs) -> Result<i32> {
    let suite = Suite::load(&args.suite, args.quick)?;
    let out = args.out.clone().unwrap_or_else(|| {
        let dir = args.suite.parent().filter(|p| !p.as_os_str().is_empty()).map(PathBuf::from).unwrap_or_else(|| PathBuf::from("."));
        dir.join("reports").join(if args.quick { format!("{}-quick", suite.name) } else { suite.name.clone() })
    });
    let mut command = format!("bicluster compare {}", args.suite.display());
    if args.quick {
        command += " --quick";
    }
    if let Some(o) = &args.out {
        command += &format!(" --out {}", o.display());
    }
    if args.accel != crate::accel::Backend::Auto {
        command += &format!(" --accel {}", args.accel.name());
    }
    let opts = Options { out: out.clone(), fresh: args.fresh, quiet: args.quiet, command, accel: args.accel };
    if args.report_only {
        let res = compare::records::read_results(&out)?.ok_or_else(|| crate::diag::Error::new(format!("{}: no results.json to report", out.display())))?;
        compare::report::write(&suite, &res, &out)?;
    } else {
        let res = compare::run_and_report(&suite, &opts)?;
        if !args.quiet {
            eprintln!("{} records in {:.1} s", res.records.len(), res.wall_seconds);
        }
    }
    if !args.quiet {
        eprintln!("wrote {}", out.join("report.html").display());
    }
    Ok(0)
}
