//! `bicluster render SCENE` (also `bicluster SCENE.pbrt`): pbrt-v3's command line, plus
//! bicluster's integrator selection, parameter overrides, seeds and statistics.
//!
//! Output files: the image goes to `--outfile`, else to the Film's `filename` (relative to
//! the working directory, as pbrt-v3); `--png` adds an sRGB PNG beside an EXR/PFM;
//! `--stats` writes JSON. Every file written is printed, and replacing an existing file is
//! said so.

use crate::accel::Accel;
use crate::camera::Camera;
use crate::diag::{Diagnostics, Error, Result};
use crate::film::grid::{parse_tile, FrameGrid};
use crate::film::{Film, Filter, Image, ImageMetadata};
use crate::integrators::{self, RenderContext};
use crate::sampling::{SamplerKind, SamplerSettings};
use crate::scene::{ParamSet, Scene};
use crate::stats::{Progress, RenderStats, StageTimer};
use std::path::{Path, PathBuf};
use std::time::Instant;

#[derive(clap::Args, Debug, Default, Clone)]
pub struct RenderArgs {
    /// The pbrt-v3 scene file (.pbrt or .pbrt.gz).
    pub scene: PathBuf,
    /// Image file (.exr, .pfm or .png); default: the Film's "filename".
    #[arg(long)]
    pub outfile: Option<PathBuf>,
    /// Worker threads (0 = one per core).
    #[arg(long, default_value_t = 0)]
    pub nthreads: usize,
    /// Crop window in NDC: x0 x1 y0 y1 (or one argument "x0,x1,y0,y1").
    #[arg(long, num_args = 1..=4, value_name = "X0 X1 Y0 Y1", allow_negative_numbers = true)]
    pub cropwindow: Option<Vec<String>>,
    /// Render tile I (from 0) of N: one rectangle of a grid of N covering the frame, with
    /// every sample that reaches it through the filter (`bicluster merge` joins the tiles).
    #[arg(long, value_name = "I/N", conflicts_with = "cropwindow")]
    pub tile: Option<String>,
    /// Light the frame with the VPL set in FILE (from `bicluster vpls`) instead of generating
    /// one; refused unless it was generated for this scene with these parameters and seed.
    #[arg(long, value_name = "FILE")]
    pub vpls: Option<PathBuf>,
    /// pbrt-v3's quick render: a quarter of the resolution on each axis and 1 sample per pixel.
    #[arg(long)]
    pub quick: bool,
    /// No progress bar and no summary.
    #[arg(long)]
    pub quiet: bool,
    /// Integrator (see `bicluster integrators`); default: the scene's.
    #[arg(long)]
    pub integrator: Option<String>,
    /// Override an integrator parameter: "integer maxdepth=2" or maxdepth=2 (repeatable).
    #[arg(long = "set", value_name = "NAME=VALUE")]
    pub set: Vec<String>,
    /// Samples per pixel (overrides the Sampler's pixelsamples).
    #[arg(long)]
    pub spp: Option<u32>,
    /// Seed of every random stream.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Film resolution WxH (overrides the Film's).
    #[arg(long, conflicts_with = "scale")]
    pub resolution: Option<String>,
    /// Scale the Film's resolution by F.
    #[arg(long)]
    pub scale: Option<f32>,
    /// Write render statistics as JSON.
    #[arg(long, value_name = "FILE.json")]
    pub stats: Option<PathBuf>,
    /// Treat every warning as an error.
    #[arg(long)]
    pub strict: bool,
    /// Also write an sRGB PNG beside the EXR/PFM.
    #[arg(long)]
    pub png: bool,
}

/// A finished render (before files are written).
pub struct Rendered {
    pub image: Image,
    pub stats: RenderStats,
    pub metadata: ImageMetadata,
    /// The Film's filename (the default output).
    pub film_filename: String,
}

fn parse_crop(v: &[String]) -> Result<[f32; 4]> {
    let parts: Vec<&str> = if v.len() == 1 { v[0].split(',').map(str::trim).collect() } else { v.iter().map(String::as_str).collect() };
    if parts.len() != 4 {
        return Err(Error::new("--cropwindow needs four values: x0 x1 y0 y1"));
    }
    let mut c = [0.0f32; 4];
    for (i, p) in parts.iter().enumerate() {
        c[i] = p.parse().map_err(|_| Error::new(format!("--cropwindow: \"{}\" is not a number", p)))?;
    }
    if !(c.iter().all(|x| (0.0..=1.0).contains(x)) && c[0] < c[1] && c[2] < c[3]) {
        return Err(Error::new(format!("--cropwindow {:?}: need 0 <= x0 < x1 <= 1 and 0 <= y0 < y1 <= 1", c)));
    }
    Ok(c)
}

/// Applies the command line's film, sampler and integrator overrides to a loaded scene,
/// and renders it. Does not write files.
pub fn render_scene(scene: &mut Scene, accel: &dyn Accel, args: &RenderArgs, diags: &mut Diagnostics) -> Result<Rendered> {
    // Film overrides.
    if let Some(r) = &args.resolution {
        let (w, h) = crate::film::parse_resolution(r).map_err(|m| Error::new(format!("--resolution {m}")))?;
        scene.film.xres = w;
        scene.film.yres = h;
    }
    if let Some(f) = args.scale {
        if !(f.is_finite() && f > 0.0) {
            return Err(Error::new(format!("--scale {} must be positive", f)));
        }
        scene.film.xres = ((scene.film.xres as f32 * f).round() as u32).clamp(1, 1 << 16);
        scene.film.yres = ((scene.film.yres as f32 * f).round() as u32).clamp(1, 1 << 16);
    }
    let mut spp = args.spp.unwrap_or(scene.sampler.pixel_samples);
    if args.quick {
        scene.film.xres = (scene.film.xres / 4).max(1);
        scene.film.yres = (scene.film.yres / 4).max(1);
        spp = 1;
    }
    if spp == 0 {
        return Err(Error::new("samples per pixel must be at least 1"));
    }
    if let Some(c) = &args.cropwindow {
        scene.film.crop_window = parse_crop(c)?;
    }

    let (info, params) = resolve_integrator(scene, args.integrator.as_deref(), &args.set, diags)?;
    let name = info.name;
    let integrator = (info.create)(&params, diags)?;
    params.report_unused(&format!("Integrator \"{}\"", name), diags)?;

    let kind = SamplerKind::from_pbrt_name(&scene.sampler.name, None, diags)?;
    let sampler = SamplerSettings { kind, spp, seed: args.seed };
    let camera = Camera::new(&scene.camera, &scene.film)?;
    let mut film = Film::new(&scene.film, Filter::new(&scene.filter));
    let mut tile = None;
    if let Some(t) = &args.tile {
        let (i, n) = parse_tile(t).map_err(Error::new)?;
        let grid = FrameGrid::new(scene.film.xres, scene.film.yres, n).map_err(|e| Error::new(format!("--tile {t}: {e}")))?;
        // Tiles cover the whole frame: merging them must give the frame, whatever the file's crop.
        if scene.film.crop_window != [0.0, 1.0, 0.0, 1.0] {
            diags.warn(None, format!("--tile {t}: the scene's crop window {:?} is ignored (tiles cover the whole frame)", scene.film.crop_window))?;
        }
        film = film.with_pixel_bounds(grid.tile(i));
        tile = Some((i, grid));
    }
    if film.pixel_bounds.is_empty() {
        return Err(Error::new("the crop window contains no pixels"));
    }

    // What identifies the frame: the scene (what VPLs depend on) and the view.
    let t = StageTimer::start("scene hash");
    let scene_hash = crate::fingerprint::scene_hash(scene, accel);
    let hash_stage = t.finish();
    let view_hash = crate::fingerprint::view_hash(&scene.camera, &scene.filter, film.full_resolution, film.scale);

    // A shared VPL set.
    let shared = match &args.vpls {
        None => None,
        Some(path) => {
            if info.vpl_gather.is_none() {
                return Err(Error::new(format!("--vpls: integrator \"{}\" uses no VPLs (use vpl, pbgi or bidir)", name)));
            }
            let t = StageTimer::start("vpl file");
            let (header, set) = crate::vpl::VplSet::load(path)?;
            let timing = t.finish();
            Some((crate::integrators::pipeline::SharedVpls { path: path.display().to_string(), header, set, scene_hash }, timing))
        }
    };

    let threads = if args.nthreads == 0 { std::thread::available_parallelism().map_or(1, |n| n.get()) } else { args.nthreads };
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .map_err(|e| Error::new(format!("cannot start {} threads: {}", threads, e)))?;

    let mut stats = RenderStats {
        scene: args.scene.display().to_string(),
        integrator: name.to_string(),
        parameters: params.iter().map(|p| (p.name.clone(), format_values(&p.values))).collect(),
        sampler: kind.name().to_string(),
        spp,
        seed: args.seed,
        threads,
        resolution: [scene.film.xres, scene.film.yres],
        pixel_bounds: [film.pixel_bounds.min[0], film.pixel_bounds.max[0], film.pixel_bounds.min[1], film.pixel_bounds.max[1]],
        stages: scene.timings.clone(),
        ..Default::default()
    };
    stats.stages.push(hash_stage);
    if let Some((_, timing)) = &shared {
        stats.stages.push(timing.clone());
    }

    let progress_placeholder = Progress::hidden();
    let ctx0 = RenderContext { scene, accel, camera: &camera, sampler, threads, progress: &progress_placeholder, vpls: shared.as_ref().map(|s| &s.0) };
    let total = integrator.progress_total(&ctx0, &film);
    let progress = Progress::new(total, name, args.quiet);
    let ctx = RenderContext { progress: &progress, ..ctx0 };
    let t = StageTimer::start("render");
    let start = Instant::now();
    pool.install(|| integrator.render(&ctx, &mut film, &mut stats))?;
    let render_seconds = start.elapsed().as_secs_f64();
    progress.finish();
    // "render" excludes the integrator's own preprocess stage.
    let mut timing = t.finish();
    timing.seconds = (render_seconds - stats.stage_seconds("preprocess")).max(0.0);
    timing.cpu_seconds = (timing.cpu_seconds - stats.stages.iter().filter(|s| s.stage == "preprocess").map(|s| s.cpu_seconds).sum::<f64>()).max(0.0);
    stats.stages.push(timing);
    stats.rejected_samples += film.rejected_samples;
    stats.peak_rss_bytes = crate::stats::peak_rss_bytes();

    let image = film.image();
    let pb = film.pixel_bounds;
    let mut metadata: ImageMetadata = vec![
        (meta::INTEGRATOR.into(), name.into()),
        (meta::PARAMETERS.into(), stats.parameters.iter().map(|(k, v)| format!("{}={}", k, v)).collect::<Vec<_>>().join(" ")),
        (meta::SAMPLER.into(), kind.name().into()),
        (meta::SPP.into(), spp.to_string()),
        (meta::SEED.into(), args.seed.to_string()),
        (meta::RENDER_TIME.into(), format!("{:.3}", render_seconds)),
        ("bicluster.scene".into(), args.scene.display().to_string()),
        ("bicluster.cropPixelBounds".into(), format!("{:?}", stats.pixel_bounds)),
        ("bicluster.stats".into(), stats.summary()),
        (meta::PIXEL_WINDOW.into(), format!("{} {} {} {}", pb.min[0], pb.max[0], pb.min[1], pb.max[1])),
        (meta::FULL_RESOLUTION.into(), format!("{}x{}", film.full_resolution[0], film.full_resolution[1])),
        (meta::SCENE_HASH.into(), crate::fingerprint::hex(scene_hash)),
        (meta::VIEW_HASH.into(), crate::fingerprint::hex(view_hash)),
    ];
    if let Some((i, grid)) = tile {
        metadata.push((meta::TILE.into(), format!("{}/{}", i, grid.count())));
        metadata.push((meta::TILE_GRID.into(), format!("{}x{}", grid.cols, grid.rows)));
    }
    if let Some(v) = &stats.vpl_set {
        metadata.push((meta::VPL_SET.into(), v.clone()));
    }
    if let Some((sv, _)) = &shared {
        metadata.push((meta::VPL_FILE.into(), sv.path.clone()));
    }
    Ok(Rendered { image, stats, metadata, film_filename: scene.film.filename.clone() })
}

/// The integrator a command line asks for (`--integrator`, else the scene's) and its
/// parameters: the scene file's (when it names that integrator), then every `--set`.
pub fn resolve_integrator(
    scene: &Scene,
    integrator: Option<&str>,
    set: &[String],
    diags: &mut Diagnostics,
) -> Result<(&'static integrators::IntegratorInfo, ParamSet)> {
    let scene_name = integrators::from_scene_name(&scene.integrator.name, scene.integrator.loc.as_ref(), diags)?;
    let name: &str = match integrator {
        Some(n) => integrators::lookup(n)?.name,
        None => scene_name,
    };
    let info = integrators::lookup(name)?;
    let mut params: ParamSet = if name == scene_name { scene.integrator.params.clone() } else { ParamSet::default() };
    for s in set {
        integrators::apply_set(info, &mut params, s)?;
    }
    Ok((info, params))
}

/// The EXR header attributes that identify a frame and a tile's place in it (`merge`
/// reads them).
pub mod meta {
    /// The pixels of this image in the frame: "x0 x1 y0 y1", half-open, row 0 at the top.
    pub const PIXEL_WINDOW: &str = "bicluster.pixelWindow";
    /// The frame's full resolution, "WxH".
    pub const FULL_RESOLUTION: &str = "bicluster.fullResolution";
    /// `fingerprint::scene_hash`, 16 hex digits.
    pub const SCENE_HASH: &str = "bicluster.sceneHash";
    /// `fingerprint::view_hash` (camera, filter, resolution, film scale).
    pub const VIEW_HASH: &str = "bicluster.viewHash";
    /// "I/N" for `render --tile I/N`.
    pub const TILE: &str = "bicluster.tile";
    /// The tile grid, "COLSxROWS".
    pub const TILE_GRID: &str = "bicluster.tileGrid";
    /// VPL integrators: the checksum of the VPL set (`VplSet::checksum`).
    pub const VPL_SET: &str = "bicluster.vplSet";
    /// With `--vpls`: the VPL file read (informative).
    pub const VPL_FILE: &str = "bicluster.vplFile";
    pub const INTEGRATOR: &str = "bicluster.integrator";
    pub const PARAMETERS: &str = "bicluster.parameters";
    pub const SAMPLER: &str = "bicluster.sampler";
    pub const SPP: &str = "bicluster.spp";
    pub const SEED: &str = "bicluster.seed";
    pub const RENDER_TIME: &str = "bicluster.renderTime";
}

fn format_values(v: &crate::parse::ParamValues) -> String {
    use crate::parse::ParamValues;
    match v {
        ParamValues::Numbers(n) => n.iter().map(|x| x.to_string()).collect::<Vec<_>>().join(","),
        ParamValues::Strings(s) => s.join(","),
        ParamValues::Bools(b) => b.iter().map(|x| x.to_string()).collect::<Vec<_>>().join(","),
    }
}

fn announce(path: &Path, existed: bool, quiet: bool) {
    if !quiet {
        if existed {
            eprintln!("wrote {} (replaced the existing file)", path.display());
        } else {
            eprintln!("wrote {}", path.display());
        }
    }
}

fn write_file(path: &Path, quiet: bool, write: impl FnOnce(&Path) -> Result<()>) -> Result<()> {
    let existed = path.exists();
    write(path)?;
    announce(path, existed, quiet);
    Ok(())
}

pub fn run(args: RenderArgs) -> Result<i32> {
    let scene_path = args.scene.clone();
    let mut diags = Diagnostics::new(args.strict);
    let mut scene = crate::scene::load_scene(&scene_path, &crate::scene::LoadOptions { strict: args.strict })?;
    // Repeats of one kind once, with their count (10,000 unsupported curves: one line).
    for w in crate::diag::group_repeats(&scene.warnings) {
        eprintln!("{}", w);
    }
    let t = StageTimer::start("bvh");
    let accel = crate::accel::cwbvh::CwBvhAccel::build(&scene);
    scene.timings.push(t.finish());

    let out = args.outfile.clone();
    let rendered = render_scene(&mut scene, &accel, &args, &mut diags)?;
    for w in diags.grouped() {
        eprintln!("{}", w);
    }
    let Rendered { image, mut stats, metadata, film_filename } = rendered;

    let t = StageTimer::start("output");
    let outfile = out.unwrap_or_else(|| PathBuf::from(if film_filename.is_empty() { "pbrt.exr" } else { &film_filename }));
    let format = crate::film::image::ImageFormat::from_path(&outfile)?;
    // Written under a temporary name and renamed: `merge` never sees half a tile.
    write_file(&outfile, args.quiet, |p| crate::outfile::write_atomically(p, |tmp| image.write(tmp, &metadata)))?;
    if args.png && format != crate::film::image::ImageFormat::Png {
        let png = outfile.with_extension("png");
        write_file(&png, args.quiet, |p| image.write_png(p))?;
    }
    stats.stages.push(t.finish());
    stats.peak_rss_bytes = crate::stats::peak_rss_bytes();
    if let Some(sp) = &args.stats {
        let json = stats.to_json();
        write_file(sp, args.quiet, |p| std::fs::write(p, json).map_err(|e| Error::new(format!("{}: {}", p.display(), e))))?;
    }
    if !args.quiet {
        eprintln!("{}", stats.summary());
    }
    Ok(0)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn crop_and_resolution_parse() {
        assert_eq!(parse_crop(&["0.25,0.5,0,1".into()]).unwrap(), [0.25, 0.5, 0.0, 1.0]);
        assert_eq!(parse_crop(&["0".into(), "1".into(), "0.5".into(), "1".into()]).unwrap(), [0.0, 1.0, 0.5, 1.0]);
        assert!(parse_crop(&["0.5,0.25,0,1".into()]).is_err());
        assert!(parse_crop(&["0,1,0".into()]).is_err());
        assert_eq!(crate::film::parse_resolution("640x480").unwrap(), (640, 480));
        assert!(crate::film::parse_resolution("640").is_err());
        assert!(crate::film::parse_resolution("0x5").is_err());
    }
}
