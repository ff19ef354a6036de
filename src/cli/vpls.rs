//! `bicluster vpls SCENE --out FILE`: generates a frame's VPL set once and writes it as a VPL
//! file ([`crate::vpl::file`]), for `render --vpls FILE` to reuse in every tile.
//!
//! The set is the one `render` would generate with the same integrator parameters (scene
//! file, then `--set`) and `--seed`: the same pipeline function makes it
//! ([`crate::integrators::pipeline::generate_vpls`]). The integrator is `--integrator`, else
//! the scene's when it is a VPL integrator, else `bidir`, so that by default the file holds
//! what the clustered integrators' defaults need (the emitter VPLs of `direct=auto`); only
//! the VPL parameters matter (`bicluster integrators` lists them), the others are accepted so
//! that one `--set` list serves both commands. `render --vpls` takes the generator's
//! parameters and seeds from the file (`VplSettings::adopting`).

use crate::diag::{Diagnostics, Error, Result};
use crate::integrators::pipeline;
use crate::lights::SceneLights;
use crate::stats::StageTimer;
use std::path::PathBuf;
use std::time::Instant;

#[derive(clap::Args, Debug, Default, Clone)]
pub struct VplsArgs {
    /// The pbrt-v3 scene file.
    pub scene: PathBuf,
    /// The VPL file to write.
    #[arg(long, value_name = "FILE")]
    pub out: PathBuf,
    /// Integrator whose parameters apply (vpl, pbgi or bidir); default: the scene's if it is
    /// one of them, else bidir (the clustered integrators' defaults).
    #[arg(long)]
    pub integrator: Option<String>,
    /// Override an integrator parameter, as for `render` (repeatable).
    #[arg(long = "set", value_name = "NAME=VALUE")]
    pub set: Vec<String>,
    /// Seed, as `render --seed` (mixed with the integrator's `seed`).
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Worker threads (0 = one per core).
    #[arg(long, default_value_t = 0)]
    pub nthreads: usize,
    /// Treat every warning as an error.
    #[arg(long)]
    pub strict: bool,
    /// No summary.
    #[arg(long)]
    pub quiet: bool,
    /// Ray backend: native, embree or auto (as `render --accel`). The VPL file's scene hash
    /// covers the triangles in the backend's order, so render with the same backend.
    #[arg(long, default_value = "auto", value_parser = crate::accel::Backend::parse)]
    pub accel: crate::accel::Backend,
}

pub fn run(args: VplsArgs) -> Result<i32> {
    // The output before the scene is read: generating a million VPLs to fail at the end
    // would waste the work.
    crate::outfile::check_writable(&args.out)?;
    let mut diags = Diagnostics::new(args.strict);
    let mut scene = crate::scene::load_scene(&args.scene, &crate::scene::LoadOptions { strict: args.strict })?;
    for w in crate::diag::group_repeats(&scene.warnings) {
        eprintln!("{}", w);
    }
    let t = StageTimer::start("bvh");
    let accel = crate::accel::build(&scene, args.accel, crate::accel::policy::BuildQuality::Auto)?;
    scene.timings.push(t.finish());

    let integrator = match args.integrator.as_deref() {
        Some(n) => Some(n),
        None => {
            let own = crate::integrators::from_scene_name(&scene.integrator.name, None, &mut Diagnostics::new(false)).ok();
            match own.and_then(|n| crate::integrators::lookup(n).ok()) {
                Some(i) if i.vpl_gather.is_some() => None,
                _ => Some("bidir"),
            }
        }
    };
    let (info, params) = super::render::resolve_integrator(&scene, integrator, &args.set, &mut diags)?;
    let gather = info
        .vpl_gather
        .ok_or_else(|| Error::new(format!("integrator \"{}\" uses no VPLs (use vpl, pbgi or bidir)", info.name)))?;
    let (settings, _) = gather(&params, &mut diags)?;
    params.report_unused(&format!("Integrator \"{}\"", info.name), &mut diags)?;
    for w in diags.grouped() {
        eprintln!("{}", w);
    }

    let threads = if args.nthreads == 0 { std::thread::available_parallelism().map_or(1, |n| n.get()) } else { args.nthreads };
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .map_err(|e| Error::new(format!("cannot start {} threads: {}", threads, e)))?;
    let start = Instant::now();
    let (generated, scene_hash, settings) = pool.install(|| -> Result<_> {
        let lights = SceneLights::new(&scene, &*accel, settings.strategy);
        // `direct=auto` and the emitter count decided as `render` decides them.
        let settings = settings.for_lights(&lights);
        let g = pipeline::generate_vpls(&scene, &*accel, &lights, &settings, args.seed)?;
        Ok((g, crate::fingerprint::scene_hash(&scene, &*accel), settings))
    })?;
    let seconds = start.elapsed().as_secs_f64();
    let provenance = crate::vpl::Provenance {
        scene_hash,
        generator: settings.generator(args.seed),
        emitters: generated.emitters as u64,
    };
    let existed = args.out.exists();
    generated.set.save(&args.out, &provenance)?;
    if !args.quiet {
        let bytes = std::fs::metadata(&args.out).map(|m| m.len()).unwrap_or(0);
        eprintln!(
            "wrote {}{}: {} VPLs ({} emitter), {:.1} MB, scene {}, generated in {:.2} s ({})",
            args.out.display(),
            if existed { " (replaced the existing file)" } else { "" },
            generated.set.len(),
            generated.emitters,
            bytes as f64 / 1e6,
            crate::fingerprint::hex(scene_hash),
            seconds,
            provenance.generator.iter().map(|(k, v)| format!("{k}={v}")).collect::<Vec<_>>().join(" ")
        );
    }
    Ok(0)
}
