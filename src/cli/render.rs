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
    /// Seed of every random stream (default 0; with --vpls, the VPL file's).
    #[arg(long)]
    pub seed: Option<u64>,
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
    /// A light field of COLSxROWS views (overrides the scene's multi-view camera; 1x1 = a
    /// single view): one shading-point set, one image per view.
    #[arg(long, value_name = "NxM")]
    pub views: Option<String>,
    /// Distance between neighbouring views (scene units) of --views or the scene's
    /// multi-view camera.
    #[arg(long, value_name = "B")]
    pub baseline: Option<f32>,
    /// Zero-disparity distance of a multi-view camera's views (default: the scene's, else
    /// the thin lens' focaldistance, else parallel views).
    #[arg(long, value_name = "D")]
    pub convergence: Option<f32>,
    /// Memory budget (e.g. 16G, 512M; default: the machine's memory), checked before the
    /// large allocations (shading points, shading tree, accumulators).
    #[arg(long, value_name = "SIZE")]
    pub max_memory: Option<String>,
    /// Ray backend: native (the own BVH), embree (built with the `embree` feature) or auto
    /// (embree where compiled in).
    #[arg(long, default_value = "auto", value_parser = crate::accel::Backend::parse)]
    pub accel: crate::accel::Backend,
}

/// A finished render (before files are written).
pub struct Rendered {
    /// The image; for a multi-view camera the mosaic of every view (row-major, view (0, 0)
    /// top left).
    pub image: Image,
    /// A multi-view camera's views, row-major (empty for a single view).
    pub views: Vec<Image>,
    /// The multi-view camera (None for a single view).
    pub multiview: Option<crate::scene::MultiView>,
    pub stats: RenderStats,
    pub metadata: ImageMetadata,
    /// The Film's filename (the default output).
    pub film_filename: String,
    /// A render stopped by a signal: what `image` holds (None: it is complete).
    pub partial: Option<crate::stats::PartialRender>,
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

    apply_multiview_args(scene, args)?;
    let multiview = scene.camera.multiview;
    if multiview.is_some() && args.tile.is_some() {
        return Err(Error::new("--tile: not available with a multi-view camera (render a crop window of every view, or the views as separate frames)"));
    }
    if multiview.is_some() && args.vpls.is_some() && info.vpl_gather.is_none() {
        return Err(Error::new(format!("--vpls: integrator \"{}\" uses no VPLs (use vpl, pbgi or bidir)", name)));
    }
    let budget = match &args.max_memory {
        Some(m) => crate::memory::MemoryBudget::flag(crate::memory::parse_bytes(m).map_err(|e| Error::new(format!("--max-memory {e}")))?),
        None => crate::memory::MemoryBudget::machine(),
    };

    // What identifies the frame: the scene (what VPLs depend on) and the view.
    let t = StageTimer::start("scene hash");
    let scene_hash = crate::fingerprint::scene_hash(scene, accel);
    let hash_stage = t.finish();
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

    // The seed: --seed, else the VPL file's (its set is a frame rendered with that seed).
    let seed = args.seed.or_else(|| shared.as_ref().and_then(|(v, _)| v.header.provenance.sampler_seed())).unwrap_or(0);
    let kind = SamplerKind::from_pbrt_name(&scene.sampler.name, None, diags)?;
    let sampler = SamplerSettings { kind, spp, seed };
    let cameras: Vec<Camera> =
        crate::camera::view_descs(&scene.camera, &scene.film)?.iter().map(|d| Camera::new(d, &scene.film)).collect::<Result<_>>()?;
    let camera = &cameras[0];
    let film_bytes = crate::film::film_bytes(&scene.film) * cameras.len() as u64;
    budget.check(&format!("the films of {} views", cameras.len()), film_bytes, crate::integrators::pipeline::POINT_KNOBS)?;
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

    let view_hash = crate::fingerprint::view_hash(&scene.camera, &scene.filter, film.full_resolution, film.scale);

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
        seed,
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
    let ctx0 = RenderContext { scene, accel, camera, sampler, threads, progress: &progress_placeholder, vpls: shared.as_ref().map(|s| &s.0), budget };
    let total = integrator.progress_total(&ctx0, &film) * cameras.len() as u64;
    let progress = Progress::new(total, name, args.quiet);
    let ctx = RenderContext { progress: &progress, ..ctx0 };
    let t = StageTimer::start("render");
    let start = Instant::now();
    let mut view_films: Vec<Film> = Vec::new();
    if cameras.len() == 1 {
        pool.install(|| integrator.render(&ctx, &mut film, &mut stats))?;
    } else {
        view_films = vec![film.clone(); cameras.len()];
        match info.vpl_gather {
            // One shading-point set over every view: one gather (one shading tree for bidir).
            Some(make) => {
                let (settings, gather) = make(&params, diags)?;
                pool.install(|| integrators::pipeline::render_views(&ctx, &settings, &*gather, &cameras, &mut view_films, &mut stats))?;
            }
            // Per-sample integrators have nothing to share: each view is its own frame.
            None => {
                for (cam, f) in cameras.iter().zip(view_films.iter_mut()) {
                    let cv = RenderContext { camera: cam, ..ctx };
                    pool.install(|| integrator.render(&cv, f, &mut stats))?;
                }
            }
        }
    }
    let render_seconds = start.elapsed().as_secs_f64();
    progress.finish();
    // Stopped by a signal: a per-sample or exact-sum render of one view keeps what it
    // finished (`stats.partial`); anything else has nothing whole to keep.
    let partial = match crate::interrupt::requested() {
        None => None,
        Some(sig) => match stats.partial {
            Some(p) if cameras.len() == 1 => Some(p),
            _ => return Err(crate::interrupt::stopped(sig, "nothing written (only a single-view path, direct or vpl render keeps a partial image)")),
        },
    };
    // "render" excludes the integrator's own preprocess stage.
    let mut timing = t.finish();
    timing.seconds = (render_seconds - stats.stage_seconds("preprocess")).max(0.0);
    timing.cpu_seconds = (timing.cpu_seconds - stats.stages.iter().filter(|s| s.stage == "preprocess").map(|s| s.cpu_seconds).sum::<f64>()).max(0.0);
    stats.stages.push(timing);
    stats.rejected_samples += film.rejected_samples + view_films.iter().map(|f| f.rejected_samples).sum::<u64>();
    stats.peak_rss_bytes = crate::stats::peak_rss_bytes();

    let views: Vec<Image> = view_films.iter().map(Film::image).collect();
    let image = match multiview {
        Some(mv) if !views.is_empty() => mosaic(&views, mv.cols as usize),
        _ => film.image(),
    };
    let pb = film.pixel_bounds;
    let mut metadata: ImageMetadata = vec![
        (meta::INTEGRATOR.into(), name.into()),
        (meta::PARAMETERS.into(), stats.parameters.iter().map(|(k, v)| format!("{}={}", k, v)).collect::<Vec<_>>().join(" ")),
        (meta::SAMPLER.into(), kind.name().into()),
        (meta::SPP.into(), spp.to_string()),
        (meta::SEED.into(), seed.to_string()),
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
    if let Some(mv) = multiview {
        metadata.push((meta::VIEWS.into(), format!("{}x{}", mv.cols, mv.rows)));
        metadata.push((meta::VIEW_SPACING.into(), format!("{}", mv.spacing)));
        metadata.push((meta::CONVERGENCE.into(), mv.convergence.map_or("parallel".into(), |c| c.to_string())));
    }
    if let Some((sv, _)) = &shared {
        metadata.push((meta::VPL_FILE.into(), sv.path.clone()));
    }
    if let Some(p) = &partial {
        metadata.push((meta::PARTIAL_FRACTION.into(), format!("{:.6}", p.fraction)));
        metadata.push((meta::PARTIAL_SPP.into(), p.spp.to_string()));
        metadata.push((meta::PARTIAL_SPP_MAX.into(), p.spp_max.to_string()));
        metadata.push((meta::PARTIAL_ORDER.into(), p.order.to_string()));
    }
    Ok(Rendered { image, views, multiview, stats, metadata, film_filename: scene.film.filename.clone(), partial })
}

/// `--views`, `--baseline` and `--convergence` applied to the scene's camera.
fn apply_multiview_args(scene: &mut Scene, args: &RenderArgs) -> Result<()> {
    use crate::scene::{MultiView, MultiViewKind};
    if let Some(v) = &args.views {
        let (cols, rows) = crate::film::parse_resolution(v).map_err(|m| Error::new(format!("--views {}", m.replace("pixels", "views").replace("640x480", "4x4"))))?;
        let max = crate::scene::builder::MAX_VIEWS_PER_AXIS;
        if cols > max || rows > max {
            return Err(Error::new(format!("--views {v}: at most {max} views per axis")));
        }
        let old = scene.camera.multiview;
        scene.camera.multiview = if cols * rows == 1 {
            None
        } else {
            let spacing = match (args.baseline, old) {
                (Some(b), _) => b,
                (None, Some(o)) => o.spacing,
                (None, None) => return Err(Error::new(format!("--views {v}: give the distance between views with --baseline B"))),
            };
            let convergence = match old {
                Some(o) => o.convergence,
                None if scene.camera.lens_radius > 0.0 => Some(scene.camera.focal_distance),
                None => None,
            };
            let kind = if (cols, rows) == (2, 1) && old.is_some_and(|o| o.kind == MultiViewKind::Stereo) { MultiViewKind::Stereo } else { MultiViewKind::LightField };
            Some(MultiView { kind, cols, rows, spacing, convergence })
        };
    }
    if args.views.is_none() && (args.baseline.is_some() || args.convergence.is_some()) && scene.camera.multiview.is_none() {
        return Err(Error::new("--baseline/--convergence: the scene's camera has one view (add --views NxM)"));
    }
    if let Some(mv) = &mut scene.camera.multiview {
        if let Some(b) = args.baseline {
            mv.spacing = b;
        }
        if let Some(c) = args.convergence {
            mv.convergence = Some(c);
        }
        if !(mv.spacing.is_finite() && mv.spacing >= 0.0) {
            return Err(Error::new(format!("--baseline {}: must be finite and >= 0", mv.spacing)));
        }
        if mv.convergence.is_some_and(|c| !(c.is_finite() && c > 0.0)) {
            return Err(Error::new(format!("--convergence {:?}: must be positive", mv.convergence.unwrap())));
        }
        if scene.camera.projection == crate::scene::Projection::Orthographic {
            return Err(Error::new("multi-view cameras need the perspective camera"));
        }
    }
    Ok(())
}

/// The views tiled row-major, `cols` to a row (all views have one size).
pub fn mosaic(views: &[Image], cols: usize) -> Image {
    let (w, h) = (views[0].width, views[0].height);
    let rows = views.len().div_ceil(cols);
    let mut m = Image::new(w * cols, h * rows);
    for (v, im) in views.iter().enumerate() {
        let (r, c) = (v / cols, v % cols);
        for y in 0..h {
            let dst = (r * h + y) * m.width + c * w;
            m.pixels[dst..dst + w].copy_from_slice(&im.pixels[y * w..(y + 1) * w]);
        }
    }
    m
}

/// The files a multi-view render writes beside `outfile` (NAME.ext): every view as
/// `NAME_v{row}_{col}.exr`, and for a light field the sub-aperture images as the 4D light
/// field benchmark of Honauer et al. (HCI) lays them out: `NAME_lf/input_Cam{k:03}.png`,
/// k = row * cols + col, with `parameters.cfg`.
pub fn view_path(outfile: &Path, row: u32, col: u32) -> PathBuf {
    let stem = outfile.file_stem().map_or("pbrt".into(), |s| s.to_string_lossy().into_owned());
    outfile.with_file_name(format!("{stem}_v{row}_{col}.exr"))
}

fn lightfield_dir(outfile: &Path) -> PathBuf {
    let stem = outfile.file_stem().map_or("pbrt".into(), |s| s.to_string_lossy().into_owned());
    outfile.with_file_name(format!("{stem}_lf"))
}

/// HCI's parameters.cfg for a light field: what bicluster knows of it (resolution, views,
/// baseline, focus distance, field of view).
fn hci_parameters(mv: &crate::scene::MultiView, w: usize, h: usize, fov_deg: Option<f32>) -> String {
    let mut s = String::new();
    s.push_str("# written by bicluster: the light field's sub-aperture images input_CamNNN.png,\n");
    s.push_str("# NNN = row * num_cams_x + col, row 0 on top, col 0 on the left; scene units for lengths.\n");
    s.push_str("[intrinsics]\n");
    s.push_str(&format!("image_resolution_x_px = {w}\nimage_resolution_y_px = {h}\n"));
    if let Some(f) = fov_deg {
        s.push_str(&format!("fov_deg = {f}\n"));
    }
    s.push_str("\n[extrinsics]\n");
    s.push_str(&format!("num_cams_x = {}\nnum_cams_y = {}\nbaseline = {}\n", mv.cols, mv.rows, mv.spacing));
    match mv.convergence {
        Some(c) => s.push_str(&format!("focus_distance = {c}\n")),
        None => s.push_str("focus_distance = inf\n"),
    }
    s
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
    /// A multi-view camera's grid, "COLSxROWS".
    pub const VIEWS: &str = "bicluster.views";
    /// The distance between neighbouring views.
    pub const VIEW_SPACING: &str = "bicluster.viewSpacing";
    /// The views' zero-disparity distance, or "parallel".
    pub const CONVERGENCE: &str = "bicluster.convergence";
    /// A view file's place in the grid, "ROW COL".
    pub const VIEW: &str = "bicluster.view";
    pub const INTEGRATOR: &str = "bicluster.integrator";
    pub const PARAMETERS: &str = "bicluster.parameters";
    pub const SAMPLER: &str = "bicluster.sampler";
    pub const SPP: &str = "bicluster.spp";
    pub const SEED: &str = "bicluster.seed";
    pub const RENDER_TIME: &str = "bicluster.renderTime";
    /// A render stopped by a signal (`NAME.partial.EXT`): the camera samples finished over
    /// all of them, "0.437500".
    pub const PARTIAL_FRACTION: &str = "bicluster.partial.fraction";
    /// ... the samples per pixel every pixel has ...
    pub const PARTIAL_SPP: &str = "bicluster.partial.spp";
    /// ... the samples per pixel the most advanced pixels have ...
    pub const PARTIAL_SPP_MAX: &str = "bicluster.partial.sppMax";
    /// ... and the order of the work: "sample passes" (path, direct) or "rows" (vpl: the
    /// finished rows have every sample, the rest none).
    pub const PARTIAL_ORDER: &str = "bicluster.partial.order";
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

/// Writes `path` whole or not at all ([`crate::outfile`]) and says so.
fn write_file(path: &Path, quiet: bool, write: impl FnOnce(&Path) -> Result<()>) -> Result<()> {
    let existed = path.exists();
    crate::outfile::write_atomically(path, write)?;
    announce(path, existed, quiet);
    Ok(())
}

/// The name a stopped render's image goes to: `NAME.partial.EXT` beside `NAME.EXT`.
pub fn partial_image_path(outfile: &Path) -> PathBuf {
    let stem = outfile.file_stem().map_or("pbrt".into(), |s| s.to_string_lossy().into_owned());
    let ext = outfile.extension().map_or("exr".into(), |e| e.to_string_lossy().into_owned());
    outfile.with_file_name(format!("{stem}.partial.{ext}"))
}

/// The checks of an output image before the work: a known extension, and a directory in
/// which the file (and the PNG beside it) can be written.
fn check_output(outfile: &Path, png: bool) -> Result<()> {
    crate::film::image::ImageFormat::from_path(outfile)?;
    crate::outfile::check_writable(outfile)?;
    if png {
        crate::outfile::check_writable(&outfile.with_extension("png"))?;
    }
    Ok(())
}

pub fn run(args: RenderArgs) -> Result<i32> {
    let scene_path = args.scene.clone();
    // The readers' budget (textures, PLY meshes, the VPL file) before any is read.
    if let Some(m) = &args.max_memory {
        crate::memory::MemoryBudget::flag(crate::memory::parse_bytes(m).map_err(|e| Error::new(format!("--max-memory {e}")))?).set_process();
    }
    // Output checked before the scene is read: an hour's render must not fail at the end.
    if let Some(o) = &args.outfile {
        check_output(o, args.png)?;
    }
    if let Some(sp) = &args.stats {
        crate::outfile::check_writable(sp)?;
    }
    let mut diags = Diagnostics::new(args.strict);
    let mut scene = crate::scene::load_scene(&scene_path, &crate::scene::LoadOptions { strict: args.strict })?;
    // Repeats of one kind once, with their count (10,000 unsupported curves: one line).
    for w in crate::diag::group_repeats(&scene.warnings) {
        eprintln!("{}", w);
    }
    let outfile = args.outfile.clone().unwrap_or_else(|| PathBuf::from(if scene.film.filename.is_empty() { "pbrt.exr" } else { &scene.film.filename }));
    if args.outfile.is_none() {
        check_output(&outfile, args.png)?;
    }
    let t = StageTimer::start("bvh");
    let accel = crate::accel::build(&scene, args.accel, crate::accel::policy::BuildQuality::Auto)?;
    scene.timings.push(t.finish());

    let rendered = render_scene(&mut scene, &*accel, &args, &mut diags)?;
    for w in diags.grouped() {
        eprintln!("{}", w);
    }
    let fov = match scene.camera.projection {
        crate::scene::Projection::Perspective { fov_deg } => Some(fov_deg),
        _ => None,
    };
    let Rendered { image, views, multiview, mut stats, metadata, partial, .. } = rendered;

    let t = StageTimer::start("output");
    let format = crate::film::image::ImageFormat::from_path(&outfile)?;
    if let Some(p) = partial {
        // Stopped by a signal: what was finished, under a name of its own (the previous
        // complete image, if any, stays).
        let path = partial_image_path(&outfile);
        write_file(&path, true, |tmp| image.write(tmp, &metadata))?;
        let sig = crate::interrupt::requested().unwrap_or(crate::interrupt::SIGINT);
        let what = if p.order == "rows" {
            format!("{:.2}% of the camera samples: the rows above, at {} spp", 100.0 * p.fraction, p.spp_max)
        } else {
            format!("{:.2}% of the camera samples: every pixel at {} spp or more, up to {}", 100.0 * p.fraction, p.spp, p.spp_max)
        };
        return Err(crate::interrupt::stopped(sig, &format!("wrote {} ({what})", path.display())));
    }
    // Written under a temporary name and renamed: `merge` never sees half a tile.
    write_file(&outfile, args.quiet, |p| image.write(p, &metadata))?;
    if (args.png || multiview.is_some()) && format != crate::film::image::ImageFormat::Png {
        let png = outfile.with_extension("png");
        write_file(&png, args.quiet, |p| image.write_png(p))?;
    }
    if let Some(mv) = multiview {
        for (v, im) in views.iter().enumerate() {
            let (row, col) = (v as u32 / mv.cols, v as u32 % mv.cols);
            let mut md = metadata.clone();
            md.push((meta::VIEW.into(), format!("{row} {col}")));
            write_file(&view_path(&outfile, row, col), args.quiet, |p| im.write(p, &md))?;
        }
        if mv.kind == crate::scene::MultiViewKind::LightField {
            let dir = lightfield_dir(&outfile);
            crate::outfile::create_dir(&dir)?;
            for (v, im) in views.iter().enumerate() {
                crate::outfile::write_atomically(&dir.join(format!("input_Cam{v:03}.png")), |p| im.write_png(p))?;
            }
            let text = hci_parameters(&mv, views[0].width, views[0].height, fov);
            crate::outfile::write_bytes(&dir.join("parameters.cfg"), text.as_bytes())?;
            if !args.quiet {
                eprintln!("wrote {} ({} sub-aperture images and parameters.cfg)", dir.display(), views.len());
            }
        }
    }
    stats.stages.push(t.finish());
    stats.peak_rss_bytes = crate::stats::peak_rss_bytes();
    if let Some(sp) = &args.stats {
        let json = stats.to_json();
        write_file(sp, args.quiet, |p| std::fs::write(p, json).map_err(|e| Error::new(format!("{}: cannot write: {}", sp.display(), e))))?;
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
