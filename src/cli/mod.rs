//! Command line: one file a subcommand. `bicluster SCENE.pbrt` is `bicluster render SCENE.pbrt`.

use clap::{Parser, Subcommand};

pub mod compare;
pub mod diff;
pub mod info;
pub mod integrators;
pub mod merge;
pub mod render;
pub mod vpls;

#[derive(Parser, Debug)]
#[command(name = "bicluster", version, about = "Diffuse global illumination with VPLs and bidirectional clustering, for pbrt-v3 scenes")]
pub struct Cli {
    #[command(subcommand)]
    pub command: Command,
}

#[derive(Subcommand, Debug)]
pub enum Command {
    /// Render a scene (pbrt-v3 style options).
    Render(render::RenderArgs),
    /// Load a scene and print its counts, warnings and loading times.
    Info(info::InfoArgs),
    /// List the integrators with their parameters and defaults.
    Integrators(integrators::IntegratorsArgs),
    /// Compare image A with reference B: MSE, relative MSE, FLIP, ...; exit 1 if a
    /// --fail-above gate fails, 2 on a usage or I/O error.
    Diff(diff::DiffArgs),
    /// Run a comparison suite (TOML): contenders over scenes, resolutions and spp, with
    /// shared VPLs, interleaved repetitions, errors, and HTML/Markdown reports.
    Compare(compare::CompareArgs),
    /// Generate a scene's VPL set once and write it (for `render --vpls`, e.g. every tile
    /// of a frame).
    Vpls(vpls::VplsArgs),
    /// Join the tiles of one frame (`render --tile I/N`) into the whole image, after
    /// checking they come from one render and cover the frame exactly once.
    Merge(merge::MergeArgs),
}

const SUBCOMMANDS: &[&str] = &["render", "info", "integrators", "diff", "compare", "vpls", "merge", "help"];

/// Runs the command line; returns the process exit code. Errors print to stderr.
pub fn main() -> i32 {
    crate::interrupt::install();
    let mut args: Vec<std::ffi::OsString> = std::env::args_os().collect();
    // pbrt-v3 habit: `bicluster scene.pbrt [flags]` renders.
    if let Some(first) = args.get(1).and_then(|a| a.to_str()) {
        if !first.starts_with('-') && !SUBCOMMANDS.contains(&first) {
            args.insert(1, "render".into());
        }
    }
    let cli = match Cli::try_parse_from(args) {
        Ok(c) => c,
        Err(e) => {
            let code = if e.use_stderr() { 2 } else { 0 };
            let _ = e.print();
            return code;
        }
    };
    let result = match cli.command {
        Command::Render(a) => render::run(a),
        Command::Info(a) => info::run(a),
        Command::Integrators(a) => integrators::run(a),
        Command::Diff(a) => diff::run(a),
        Command::Compare(a) => compare::run(a),
        Command::Vpls(a) => vpls::run(a),
        Command::Merge(a) => merge::run(a),
    };
    // A command that stopped at a signal said what it kept; the status is the signal's.
    let stopped = crate::interrupt::requested().map(crate::interrupt::exit_code);
    match result {
        Ok(code) => match crate::interrupt::requested() {
            // The signal came while a file was written (it waits for the rename): the
            // command's files are whole and complete.
            Some(sig) => {
                eprintln!("bicluster: interrupted by {} while writing its files: they are complete", crate::interrupt::name(sig));
                crate::interrupt::exit_code(sig)
            }
            None => code,
        },
        // A stop is no error: its one line says what was kept.
        Err(e) if stopped.is_some() && e.loc.is_none() => {
            eprintln!("{}", e.message);
            stopped.unwrap_or(1)
        }
        Err(e) => {
            eprintln!("{}", e);
            stopped.unwrap_or(1)
        }
    }
}
