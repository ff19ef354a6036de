//! Running a suite: scenes loaded once, VPLs and shading points prepared once per
//! generation group and handed to every contender of the group, gathers repeated
//! interleaved, errors measured, renders and heatmaps written, `results.json` and
//! `results.csv` rewritten after every group (so an interrupted run keeps what it finished).
//!
//! Work units, in the order they run, for each scene, resolution and spp:
//! - one *group* per distinct VPL-generation setting ([`generation_key`]) among the VPL
//!   contenders: `pipeline::prepare` once (its time is the group's "setup"), the exact VPL sum
//!   at the error points once, the `[reference]` image once, then every contender's gather
//!   `repetitions` times in the order A B C A B C ..., then each contender's `finish` (direct
//!   light, splat: its own time) from its first gather;
//! - one group of the non-VPL contenders (path, direct): each renders the whole image
//!   `repetitions` times, interleaved the same way;
//! - after the scene's resolution, the `match_time` contenders, with the spp that makes
//!   their CPU time ([`Record::cpu_total`]) that of the contender they match (a least-squares line t = a + b·spp through
//!   the ladder of the same integrator, else a 1-spp calibration render).
//!
//! A finished record is kept (`--resume`, the default) when its key (scene, resolution, spp,
//! contender) and its configuration hash (files, parameters, settings) are unchanged.

use super::records::{config_hash, cpu_model, git_commit, median, read_loadavg, read_results, save_results, utc, EarlierRun, ExactError, ImageError, Record, Results, RunInfo};
use super::suite::{CameraOverride, Contender, Images, Scene as SceneSpec, Suite};
use crate::stats::process_cpu_seconds as cpu_seconds;
use crate::accel::Accel;
use crate::camera::Camera;
use crate::diag::{Diagnostics, Error, Result};
use crate::film::{Film, Filter, Image};
use crate::integrators::pipeline::{self, Direct, Gather, VplInputs, VplSettings};
use crate::integrators::{self, RenderContext};
use crate::metrics::{self, FlipSettings};
use crate::sampling::{SamplerKind, SamplerSettings};
use crate::scene::{ParamSet, Scene};
use crate::stats::{Progress, RenderStats};
use std::path::{Path, PathBuf};
use std::time::Instant;

pub struct Options {
    pub out: PathBuf,
    pub fresh: bool,
    pub quiet: bool,
    pub command: String,
    /// The ray backend (`--accel`).
    pub accel: crate::accel::Backend,
}

/// The part of a VPL contender's settings that decides its VPLs and shading points (and the
/// exact sum's evaluation): contenders with equal keys share one `prepare`.
pub fn generation_key(s: &VplSettings) -> String {
    // Unresolved (`auto`) settings are their own group: the scene decides them in `prepare`.
    let emitters = if matches!(s.direct, Direct::Vpl | Direct::Auto) { format!("{:?} {:?}", s.direct, s.direct_vpls) } else { "0".into() };
    format!("{:?} emitters={} {:?} {:?}", s.vpl, emitters, s.strategy, s.eval)
}

fn slug(s: &str) -> String {
    let mut o = String::new();
    for c in s.chars() {
        if c.is_ascii_alphanumeric() || c == '.' || c == '-' {
            o.push(c);
        } else if !o.ends_with('_') {
            o.push('_');
        }
    }
    o.trim_matches('_').to_string()
}

/// A loaded scene with its accelerator.
struct Loaded {
    scene: Scene,
    accel: Box<dyn Accel>,
    /// The scene file's camera (a scene's camera overrides start from it).
    camera0: crate::scene::CameraDesc,
}

/// One contender at one scene, resolution and spp, ready to run.
struct Item<'s> {
    contender: &'s Contender,
    spp: u32,
    key: String,
    config: String,
    params: ParamSet,
    parameters: Vec<String>,
    matched: Option<String>,
}

/// The progress bar over the whole suite: units are estimated work (see `cost_*`).
struct Bar {
    bar: Option<indicatif::ProgressBar>,
    quiet: bool,
}

impl Bar {
    fn new(total: u64, quiet: bool) -> Bar {
        use std::io::IsTerminal;
        if quiet || !std::io::stderr().is_terminal() {
            return Bar { bar: None, quiet };
        }
        let b = indicatif::ProgressBar::new(total.max(1));
        if let Ok(style) = indicatif::ProgressStyle::with_template("{msg:40!} [{bar:30}] {percent:>3}% {elapsed_precise} ETA {eta_precise}") {
            b.set_style(style.progress_chars("=> "));
        }
        Bar { bar: Some(b), quiet }
    }
    fn message(&self, m: &str) {
        if let Some(b) = &self.bar {
            b.set_message(m.to_string());
        }
    }
    fn inc(&self, n: u64) {
        if let Some(b) = &self.bar {
            b.inc(n);
        }
    }
    fn println(&self, m: &str) {
        match &self.bar {
            Some(b) => b.println(m),
            None if !self.quiet => eprintln!("{}", m),
            None => {}
        }
    }
    fn finish(&self) {
        if let Some(b) = &self.bar {
            b.finish_and_clear();
        }
    }
}

/// Estimated work of one VPL gather over `points` points (units: one clustered point).
fn cost_gather(points: u64) -> u64 {
    points.max(1)
}
/// The exact sum at `k` points over `vpls` VPLs, in clustered points: one exact point costs
/// about as much as vpls / 4500 clustered ones (MEASUREMENTS.md, "compare suites").
fn cost_exact(k: u64, vpls: u64) -> u64 {
    (k * vpls / 4500).max(1)
}
/// A path-traced camera sample against a clustered point: about 1/300.
fn cost_path(samples: u64) -> u64 {
    (samples / 300).max(1)
}

fn nominal_vpls(params: &[String]) -> u64 {
    params.iter().rev().find_map(|p| p.strip_prefix("nvpls=").and_then(|v| v.trim().parse().ok())).unwrap_or(100_000)
}

impl<'s> Item<'s> {
    fn new(suite: &Suite, sc: &SceneSpec, scene: &Scene, c: &'s Contender, res: (u32, u32), spp: u32, matched: Option<String>) -> Result<Item<'s>> {
        let mut params =
            if integrators::from_scene_name(&scene.integrator.name, None, &mut Diagnostics::new(false)).ok() == Some(c.integrator.name) {
                scene.integrator.params.clone()
            } else {
                ParamSet::default()
            };
        let parameters = sc.parameters(c.integrator, &c.set);
        for s in &parameters {
            integrators::apply_set(c.integrator, &mut params, s)?;
        }
        // An equal-time render is known by what it matches: its spp is chosen at run time.
        let key = match &matched {
            Some(m) => format!("{}|{}x{}|{}|match {}", sc.name, res.0, res.1, c.name, m),
            None => format!("{}|{}x{}|{}spp|{}", sc.name, res.0, res.1, spp, c.name),
        };
        let config = config_hash(&config_text(suite, sc, c.integrator.name, &parameters, &key));
        Ok(Item { contender: c, spp, key, config, params, parameters, matched })
    }
}

/// What a record's configuration hash covers: the program version, the scene file, crop,
/// seed, repetitions, error points, integrator, parameters, references, threads, the
/// record's key, and camera overrides (none hashes as before they existed, so reports resume).
pub fn config_text(suite: &Suite, sc: &SceneSpec, integrator: &str, parameters: &[String], key: &str) -> String {
    let reference = suite.reference.as_ref().map(|r| format!("{:?}", r)).unwrap_or_default();
    format!(
        "{}|{}|{:?}|{}|{}|{}|{}|{:?}|{}|{:?}|{}|{}{}",
        env!("CARGO_PKG_VERSION"),
        sc.file.display(),
        sc.crop,
        sc.seed,
        sc.repetitions,
        sc.errorpoints,
        integrator,
        parameters,
        reference,
        sc.reference,
        suite.threads,
        key,
        if sc.camera.is_empty() { String::new() } else { format!("|{:?}", sc.camera) }
    )
}

/// The render set-up of one scene at one resolution and spp.
struct Frame<'a> {
    camera: Camera,
    /// Every view's camera (one for a single-view camera; `camera` is the first).
    cameras: Vec<Camera>,
    film: Film,
    sampler: SamplerSettings,
    scene: &'a Scene,
    accel: &'a dyn Accel,
    threads: usize,
}

impl<'a> Frame<'a> {
    fn ctx<'b>(&'b self, progress: &'b Progress) -> RenderContext<'b> {
        RenderContext { scene: self.scene, accel: self.accel, camera: &self.camera, sampler: self.sampler, threads: self.threads, progress, vpls: None, budget: crate::memory::MemoryBudget::unlimited() }
    }
    fn fresh_film(&self) -> Film {
        Film::new(&self.scene.film, Filter::new(&self.scene.filter))
    }
    fn fresh_films(&self) -> Vec<Film> {
        vec![self.fresh_film(); self.cameras.len()]
    }
    /// One film per view, each view's reconstruction in its own film.
    fn views(&self) -> Vec<(&Camera, &Film)> {
        self.cameras.iter().map(|c| (c, &self.film)).collect()
    }
    /// The image of a render into [`fresh_films`](Self::fresh_films): the view, or the
    /// mosaic of the views.
    fn image(&self, films: &[Film]) -> Image {
        match self.scene.camera.multiview {
            Some(mv) if films.len() > 1 => crate::cli::render::mosaic(&films.iter().map(Film::image).collect::<Vec<_>>(), mv.cols as usize),
            _ => films[0].image(),
        }
    }
}

fn frame<'a>(l: &'a mut Loaded, sc: &SceneSpec, res: (u32, u32), spp: u32, threads: usize, diags: &mut Diagnostics) -> Result<Frame<'a>> {
    l.scene.film.xres = res.0;
    l.scene.film.yres = res.1;
    if let Some(c) = sc.crop {
        l.scene.film.crop_window = c;
    }
    let kind = SamplerKind::from_pbrt_name(&l.scene.sampler.name, None, diags)?;
    let sampler = SamplerSettings { kind, spp, seed: sc.seed };
    l.scene.camera = l.camera0.clone();
    CameraOverride::apply(&sc.camera, &mut l.scene.camera).map_err(|m| Error::new(format!("{}: {}", sc.name, m)))?;
    let cameras: Vec<Camera> =
        crate::camera::view_descs(&l.scene.camera, &l.scene.film)?.iter().map(|d| Camera::new(d, &l.scene.film)).collect::<Result<_>>()?;
    let camera = cameras[0].clone();
    let film = Film::new(&l.scene.film, Filter::new(&l.scene.filter));
    if film.pixel_bounds.is_empty() {
        return Err(Error::new(format!("{}: the crop window contains no pixels", sc.name)));
    }
    Ok(Frame { camera, cameras, film, sampler, scene: &l.scene, accel: &*l.accel, threads })
}

/// A render's image, reduced for the report by an integer box filter when larger than `max`.
fn display_copy(im: &Image, max: usize) -> Image {
    let f = im.width.max(im.height).div_ceil(max).max(1);
    if f == 1 {
        return im.clone();
    }
    let (w, h) = (im.width / f, im.height / f);
    let mut out = Image::new(w.max(1), h.max(1));
    for y in 0..out.height {
        for x in 0..out.width {
            let mut s = crate::geometry::Rgb::ZERO;
            for dy in 0..f {
                for dx in 0..f {
                    s += im.get((x * f + dx).min(im.width - 1), (y * f + dy).min(im.height - 1));
                }
            }
            out.pixels[y * out.width + x] = s / (f * f) as f32;
        }
    }
    out
}

/// Writes the heatmap of `diff` reduced like [`display_copy`] (max over each block, so that
/// isolated differences stay visible).
fn write_heatmap(d: &metrics::Difference, max: usize, path: &Path) -> Result<()> {
    let (w, h) = (d.metrics.width, d.metrics.height);
    let f = w.max(h).div_ceil(max).max(1);
    if f == 1 {
        return crate::outfile::write_atomically(path, |tmp| d.write_heatmap(tmp));
    }
    let (ow, oh) = ((w / f).max(1), (h / f).max(1));
    let lut = metrics::magma();
    let mut buf = Vec::with_capacity(ow * oh * 3);
    for y in 0..oh {
        for x in 0..ow {
            let mut m = 0.0f32;
            for dy in 0..f {
                for dx in 0..f {
                    let (px, py) = ((x * f + dx).min(w - 1), (y * f + dy).min(h - 1));
                    m = m.max(d.flip_map[py * w + px]);
                }
            }
            buf.extend(lut[((m.clamp(0.0, 1.0) * 255.0).round() as usize).min(255)]);
        }
    }
    crate::outfile::write_atomically(path, |tmp| image::save_buffer(tmp, &buf, ow as u32, oh as u32, image::ColorType::Rgb8).map_err(|e| Error::new(format!("{}: {}", path.display(), e))))
}

fn shows(suite: &Suite, res: (u32, u32)) -> bool {
    match suite.images {
        Images::All => true,
        Images::None => false,
        Images::Resolution(w, h) => (w, h) == res,
    }
}

/// A reference image at the render's size: the file, cropped like the film when the file is
/// the whole frame.
fn reference_image(path: &Path, film: &Film, full: (u32, u32)) -> Result<Image> {
    let im = Image::read(path)?;
    let (w, h) = (film.pixel_bounds.width() as usize, film.pixel_bounds.height() as usize);
    if (im.width, im.height) == (w, h) {
        return Ok(im);
    }
    if (im.width, im.height) == (full.0 as usize, full.1 as usize) {
        let b = film.pixel_bounds;
        return Ok(im.crop(b.min[0] as usize, b.min[1] as usize, w, h));
    }
    Err(Error::new(format!(
        "{}: reference is {}x{}, the render {}x{} (render the scene file that made the reference, at its resolution)",
        path.display(),
        im.width,
        im.height,
        w,
        h
    )))
}

/// What a finished contender hands to [`record`].
struct Outcome {
    image: Image,
    stats: RenderStats,
    setup: f64,
    setup_cpu: f64,
    gathers: Vec<f64>,
    gathers_cpu: Vec<f64>,
    finish: f64,
    finish_cpu: f64,
    exact_error: Option<ExactError>,
    group: String,
    vpls: u64,
    shading_points: u64,
}

struct Ctx<'a> {
    suite: &'a Suite,
    opts: &'a Options,
    bar: &'a Bar,
    results: Results,
    /// Items skipped because an earlier run finished them.
    kept: usize,
}

impl Ctx<'_> {
    fn done(&self, item: &Item) -> bool {
        self.results.records.iter().any(|r| r.key == item.key && r.config == item.config)
    }

    fn img_path(&self, name: &str) -> (PathBuf, String) {
        let rel = format!("img/{}", name);
        (self.opts.out.join(&rel), rel)
    }

    /// Makes the record of one finished item: image metrics and files.
    #[allow(clippy::too_many_arguments)]
    fn record(
        &mut self,
        sc: &SceneSpec,
        res: (u32, u32),
        item: &Item,
        o: Outcome,
        reference: Option<(&Image, &str)>,
        against: Option<(&Image, &str)>,
    ) -> Result<Record> {
        let stem = slug(&format!("{}-{}x{}-{}spp-{}", sc.name, res.0, res.1, item.spp, item.contender.name))
            + &item.matched.as_ref().map(|m| format!("-match-{}", slug(m))).unwrap_or_default();
        let show = shows(self.suite, res);
        let flip = FlipSettings::default();
        let mut image_error = None;
        let (mut heatmap_png, mut heatmap_against, mut reference_png) = (None, None, None);
        if let Some((r, what)) = reference {
            let d = metrics::difference(&o.image, r, &flip).map_err(|e| Error::new(format!("{} against {}: {}", item.key, what, e)))?;
            let m = &d.metrics;
            let rmd = m.rel_mean_diff.iter().copied().fold(0.0f64, |a, v| if v.abs() > a.abs() { v } else { a });
            image_error = Some(ImageError { reference: what.to_string(), relmse: m.relmse, rmse: m.rmse, flip: m.flip, rel_mean_diff: rmd });
            if show {
                let (p, rel) = self.img_path(&format!("{}-flip.png", stem));
                write_heatmap(&d, self.suite.image_max, &p)?;
                heatmap_png = Some(rel);
                heatmap_against = Some(what.to_string());
                let (p, rel) = self.img_path(&slug(&format!("{}-{}x{}-{}spp-reference", sc.name, res.0, res.1, item.spp)));
                let p = p.with_extension("png");
                if !p.exists() {
                    crate::outfile::write_atomically(&p, |tmp| display_copy(r, self.suite.image_max).write_png(tmp))?;
                }
                reference_png = Some(rel + ".png");
            }
        } else if let Some((a, what)) = against {
            if show {
                if let Ok(d) = metrics::difference(&o.image, a, &flip) {
                    let (p, rel) = self.img_path(&format!("{}-flip.png", stem));
                    write_heatmap(&d, self.suite.image_max, &p)?;
                    heatmap_png = Some(rel);
                    heatmap_against = Some(what.to_string());
                }
            }
        }
        let mut render_png = None;
        if show {
            let (p, rel) = self.img_path(&format!("{}.png", stem));
            crate::outfile::write_atomically(&p, |tmp| display_copy(&o.image, self.suite.image_max).write_png(tmp))?;
            render_png = Some(rel);
        }
        let gm = median(&o.gathers);
        let counters = serde_json::to_value(&o.stats.counters).unwrap_or(serde_json::Value::Null);
        Ok(Record {
            key: item.key.clone(),
            config: item.config.clone(),
            scene: sc.name.clone(),
            width: res.0,
            height: res.1,
            spp: item.spp,
            crop: sc.crop,
            contender: item.contender.name.clone(),
            integrator: item.contender.integrator.name.to_string(),
            parameters: item.parameters.clone(),
            swept: item.contender.swept.clone(),
            matched: item.matched.clone(),
            group: o.group,
            shading_points: o.shading_points,
            camera_samples: o.stats.camera_samples,
            vpls: o.vpls,
            repetitions: o.gathers.len() as u32,
            setup_seconds: o.setup,
            gather_min: o.gathers.iter().copied().fold(f64::INFINITY, f64::min),
            gather_max: o.gathers.iter().copied().fold(0.0, f64::max),
            gather_median: gm,
            gather_seconds: o.gathers,
            gather_cpu_median: median(&o.gathers_cpu),
            gather_cpu_seconds: o.gathers_cpu,
            finish_seconds: o.finish,
            total_seconds: o.setup + gm + o.finish,
            setup_cpu_seconds: o.setup_cpu,
            finish_cpu_seconds: o.finish_cpu,
            shadow_rays: o.stats.rays.shadow,
            counters,
            error_vs_exact: o.exact_error,
            image_error,
            render_png,
            heatmap_png,
            heatmap_against,
            reference_png,
        })
    }

    fn store(&mut self, recs: Vec<Record>) -> Result<()> {
        for r in recs {
            self.results.records.retain(|x| x.key != r.key);
            self.results.records.push(r);
        }
        save_results(&self.opts.out, &self.results)
    }
}

/// Runs `suite`, writing into `opts.out`; returns the results (every record, resumed ones
/// included).
pub fn run(suite: &Suite, opts: &Options) -> Result<Results> {
    let img = opts.out.join("img");
    if opts.fresh {
        for f in ["results.json", "results.csv"] {
            let _ = std::fs::remove_file(opts.out.join(f));
        }
        let _ = std::fs::remove_dir_all(&img);
    }
    // The output folder before any scene is read: a suite must not fail at its first write.
    crate::outfile::create_dir(&img)?;
    let start = Instant::now();
    let earlier = if opts.fresh { None } else { read_results(&opts.out)? };
    let threads = if suite.threads == 0 { std::thread::available_parallelism().map_or(1, |n| n.get()) } else { suite.threads };
    let now = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map_or(0, |d| d.as_secs());
    let suite_dir = suite.path.parent().filter(|p| !p.as_os_str().is_empty()).unwrap_or(Path::new("."));
    let run_info = RunInfo {
        bicluster_version: env!("CARGO_PKG_VERSION").to_string(),
        // The suite's repository, else the one this binary was built from.
        git_commit: Some(git_commit(suite_dir)).filter(|c| !c.is_empty()).unwrap_or_else(|| git_commit(Path::new(env!("CARGO_MANIFEST_DIR")))),
        cpu: cpu_model(),
        cores: std::thread::available_parallelism().map_or(1, |n| n.get()),
        threads,
        started_utc: utc(now),
        load_average_start: read_loadavg(),
        load_average_end: String::new(),
        command: opts.command.clone(),
    };
    let (mut records, earlier_runs) = match earlier {
        Some(r) => {
            let mut runs = r.earlier_runs;
            runs.push(EarlierRun { run: r.run, wall_seconds: r.wall_seconds, records: r.records.len() });
            (r.records, runs)
        }
        None => (Vec::new(), Vec::new()),
    };
    if records.iter().any(|r| !suite.scenes.iter().any(|s| s.name == r.scene)) {
        // Records of scenes no longer in the suite (a quick run's, say) are dropped.
        records.retain(|r| suite.scenes.iter().any(|s| s.name == r.scene));
    }
    let results = Results { suite: suite.name.clone(), title: suite.title.clone(), quick: suite.quick, run: run_info, wall_seconds: 0.0, earlier_runs, records };

    // Estimated work for the bar, before loading anything (match_time items counted once).
    let mut total = 0u64;
    let mut planned = 0usize;
    for sc in &suite.scenes {
        for &res in &sc.resolutions {
            for c in &suite.contenders {
                for spp in c.spp.clone().unwrap_or_else(|| sc.spp.clone()) {
                    let samples = res.0 as u64 * res.1 as u64 * spp as u64;
                    let params = sc.parameters(c.integrator, &c.set);
                    total += sc.repetitions as u64
                        * if c.integrator.vpl_gather.is_some() { cost_gather(samples) } else { cost_path(samples) };
                    if c.integrator.vpl_gather.is_some() && sc.errorpoints > 0 {
                        total += cost_exact(sc.errorpoints as u64, nominal_vpls(&params)) / 2;
                    }
                    planned += 1;
                }
            }
        }
    }
    let bar = Bar::new(total, opts.quiet);
    bar.println(&format!("compare {}: {} scenes, {} contenders, about {} runs -> {}", suite.name, suite.scenes.len(), suite.contenders.len(), planned, opts.out.display()));
    let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().map_err(|e| Error::new(format!("cannot start {} threads: {}", threads, e)))?;
    let mut cx = Ctx { suite, opts, bar: &bar, results, kept: 0 };
    let r = pool.install(|| run_scenes(&mut cx, threads));
    bar.finish();
    if cx.kept > 0 && !opts.quiet {
        eprintln!("kept {} finished records of an earlier run (--fresh to redo them)", cx.kept);
    }
    cx.results.wall_seconds = start.elapsed().as_secs_f64();
    if cx.kept == 0 {
        // Every earlier record was redone or dropped: none of those runs is in these results.
        cx.results.earlier_runs.clear();
    }
    cx.results.run.load_average_end = read_loadavg();
    // Keep the suite's record order: scene, resolution, spp, contender.
    let order = |r: &Record| {
        let s = suite.scenes.iter().position(|s| s.name == r.scene).unwrap_or(usize::MAX);
        let c = suite.contenders.iter().position(|c| c.name == r.contender).unwrap_or(usize::MAX);
        (s, r.width as u64 * r.height as u64, r.spp, c, r.matched.clone())
    };
    cx.results.records.sort_by_key(order);
    save_results(&opts.out, &cx.results)?;
    r?;
    Ok(cx.results)
}

fn run_scenes(cx: &mut Ctx, threads: usize) -> Result<()> {
    let suite = cx.suite;
    for sc in &suite.scenes {
        // Every item of the scene, to skip loading a scene whose items are all done.
        let mut loaded: Option<Loaded> = None;
        for &res in &sc.resolutions {
            let spps: Vec<u32> = {
                let mut v: Vec<u32> = suite.contenders.iter().filter(|c| c.match_time.is_none()).flat_map(|c| c.spp.clone().unwrap_or_else(|| sc.spp.clone())).collect();
                v.sort_unstable();
                v.dedup();
                v
            };
            for spp in spps {
                let contenders: Vec<&Contender> = suite
                    .contenders
                    .iter()
                    .filter(|c| c.match_time.is_none() && c.spp.as_ref().unwrap_or(&sc.spp).contains(&spp))
                    .collect();
                if contenders.is_empty() {
                    continue;
                }
                let l = load(&mut loaded, sc, cx.bar, cx.opts.accel)?;
                let items: Vec<Item> = contenders.iter().map(|c| Item::new(suite, sc, &l.scene, c, res, spp, None)).collect::<Result<_>>()?;
                let n = items.len();
                let keys = group_keys(&items)?;
                let todo: Vec<Item> = items.into_iter().filter(|i| !cx.done(i)).collect();
                cx.kept += n - todo.len();
                if todo.is_empty() {
                    continue;
                }
                run_block(cx, sc, l, res, spp, todo, &keys, threads)?;
            }
            // Equal-time contenders, after what they match.
            for c in suite.contenders.iter().filter(|c| c.match_time.is_some()) {
                let target = c.match_time.as_deref().unwrap_or_default();
                let targets: Vec<(u32, f64)> = cx
                    .results
                    .records
                    .iter()
                    .filter(|r| r.scene == sc.name && (r.width, r.height) == res && r.contender == target && r.matched.is_none())
                    .map(|r| (r.spp, r.cpu_total()))
                    .collect();
                for (tspp, tsec) in targets {
                    let l = load(&mut loaded, sc, cx.bar, cx.opts.accel)?;
                    let label = format!("{} {} spp", target, tspp);
                    if cx.done(&Item::new(suite, sc, &l.scene, c, res, 0, Some(label.clone()))?) {
                        cx.kept += 1;
                        continue;
                    }
                    // Calibrate from the same integrator's ladder, else a 1-spp render.
                    let ladder: Vec<(f64, f64)> = cx
                        .results
                        .records
                        .iter()
                        .filter(|r| r.scene == sc.name && (r.width, r.height) == res && r.integrator == c.integrator.name && r.matched.is_none())
                        .map(|r| (r.spp as f64, r.cpu_total()))
                        .collect();
                    let spp = match fit_line(&ladder) {
                        Some((a, b)) if b > 0.0 => ((tsec - a) / b).round().max(1.0) as u32,
                        _ => {
                            let probe = Item::new(suite, sc, &l.scene, c, res, 1, Some(format!("{} (calibration)", label)))?;
                            let mut d = Diagnostics::new(false);
                            let f = frame(l, sc, res, 1, threads, &mut d)?;
                            let c0 = cpu_seconds();
                            let ig = (c.integrator.create)(&probe.params, &mut d)?;
                            let mut film = f.fresh_film();
                            let hidden = Progress::hidden();
                            ig.render(&f.ctx(&hidden), &mut film, &mut RenderStats::default())?;
                            (tsec / (cpu_seconds() - c0).max(1e-6)).round().max(1.0) as u32
                        }
                    };
                    let item = Item::new(suite, sc, &l.scene, c, res, spp, Some(label))?;
                    let keys = group_keys(std::slice::from_ref(&item))?;
                    run_block(cx, sc, l, res, spp, vec![item], &keys, threads)?;
                }
            }
        }
    }
    Ok(())
}

/// Least-squares line y = a + b·x through `pts` (at least two distinct x).
pub fn fit_line(pts: &[(f64, f64)]) -> Option<(f64, f64)> {
    let n = pts.len() as f64;
    if pts.len() < 2 {
        return None;
    }
    let (sx, sy) = pts.iter().fold((0.0, 0.0), |a, p| (a.0 + p.0, a.1 + p.1));
    let (mx, my) = (sx / n, sy / n);
    let sxx: f64 = pts.iter().map(|p| (p.0 - mx) * (p.0 - mx)).sum();
    if sxx <= 0.0 {
        return None;
    }
    let sxy: f64 = pts.iter().map(|p| (p.0 - mx) * (p.1 - my)).sum();
    let b = sxy / sxx;
    Some((my - b * mx, b))
}

fn load<'a>(slot: &'a mut Option<Loaded>, sc: &SceneSpec, bar: &Bar, backend: crate::accel::Backend) -> Result<&'a mut Loaded> {
    if slot.is_none() {
        bar.message(&format!("{}: loading", sc.name));
        let t = Instant::now();
        let scene = crate::scene::load_scene(&sc.file, &crate::scene::LoadOptions { strict: false })?;
        for w in crate::diag::group_repeats(&scene.warnings) {
            bar.println(&format!("{}", w));
        }
        let accel = crate::accel::build(&scene, backend, crate::accel::policy::BuildQuality::Auto)?;
        bar.println(&format!("{}: loaded {} in {:.2} s", sc.name, sc.file.display(), t.elapsed().as_secs_f64()));
        let camera0 = scene.camera.clone();
        *slot = Some(Loaded { scene, accel, camera0 });
    }
    Ok(slot.as_mut().expect("loaded above"))
}

/// A VPL contender ready to gather.
struct VplRun<'i, 's> {
    item: &'i Item<'s>,
    settings: VplSettings,
    gather: Box<dyn Gather>,
}

/// What every work unit of one scene, resolution and spp shares.
struct Block<'f, 'a> {
    sc: &'f SceneSpec,
    f: &'f Frame<'a>,
    ctx: RenderContext<'f>,
    res: (u32, u32),
    spp: u32,
    /// The scene's reference image at the render's size, and its name.
    scene_ref: Option<(Image, String)>,
    /// "scene WxH N spp", for the bar and the group names.
    at: String,
}

/// A signal stops the suite between two measurements: the groups finished so far are in
/// results.json, the one in progress is not recorded.
fn check_stop() -> Result<()> {
    match crate::interrupt::requested() {
        Some(sig) => Err(crate::interrupt::stopped(sig, "stopped; results.json holds the finished groups (run the suite again to resume)")),
        None => Ok(()),
    }
}

/// The generation keys of the VPL contenders among `items`, distinct, in order: a group is
/// named by its key's place here, whichever of its items are left to do (a resumed suite
/// names its groups as an uninterrupted one does).
fn group_keys(items: &[Item]) -> Result<Vec<String>> {
    let mut keys: Vec<String> = Vec::new();
    for item in items {
        if let Some(make) = item.contender.integrator.vpl_gather {
            let key = generation_key(&make(&item.params, &mut Diagnostics::new(false))?.0);
            if !keys.contains(&key) {
                keys.push(key);
            }
        }
    }
    Ok(keys)
}

/// Runs the items of one scene, resolution and spp: the VPL groups, then the others.
/// `keys`: the generation keys of every VPL item of the block ([`group_keys`]).
fn run_block(cx: &mut Ctx, sc: &SceneSpec, l: &mut Loaded, res: (u32, u32), spp: u32, todo: Vec<Item>, keys: &[String], threads: usize) -> Result<()> {
    let mut diags = Diagnostics::new(false);
    let f = frame(l, sc, res, spp, threads, &mut diags)?;
    for w in diags.grouped() {
        cx.bar.println(&format!("{}", w));
    }
    let hidden = Progress::hidden();
    let scene_ref = match &sc.reference {
        Some(p) => Some((reference_image(p, &f.film, res)?, p.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default())),
        None => None,
    };
    let b = Block { sc, f: &f, ctx: f.ctx(&hidden), res, spp, scene_ref, at: format!("{} {}x{} {} spp", sc.name, res.0, res.1, spp) };

    // Split into VPL groups (by generation key, first-appearance order) and the rest.
    let mut groups: Vec<(String, Vec<VplRun>)> = Vec::new();
    let mut others: Vec<&Item> = Vec::new();
    for item in &todo {
        let Some(make) = item.contender.integrator.vpl_gather else {
            others.push(item);
            continue;
        };
        let mut d = Diagnostics::new(false);
        let params = item.params.clone();
        let (settings, gather) = make(&params, &mut d)?;
        params.report_unused(&format!("contender \"{}\"", item.contender.name), &mut d)?;
        for w in d.grouped() {
            cx.bar.println(&format!("{}", w));
        }
        let key = generation_key(&settings);
        let run = VplRun { item, settings, gather };
        match groups.iter_mut().find(|g| g.0 == key) {
            Some(g) => g.1.push(run),
            None => groups.push((key, vec![run])),
        }
    }
    for (key, runs) in &groups {
        run_vpl_group(cx, &b, keys.iter().position(|k| k == key).unwrap_or(0), runs)?;
    }
    if !others.is_empty() {
        run_whole_renders(cx, &b, &others)?;
    }
    Ok(())
}

/// The suite's `[reference]` render on a group's inputs, and its name.
fn reference_render(cx: &Ctx, b: &Block, inputs: &VplInputs, first: &Item) -> Result<Option<(Image, String)>> {
    let Some((name, set)) = &cx.suite.reference else { return Ok(None) };
    cx.bar.message(&format!("{}: reference ({})", b.at, name));
    let info = integrators::lookup(name)?;
    let mut params = first.params.clone();
    for s in set {
        integrators::apply_set(info, &mut params, s)?;
    }
    let (mut rs, rg) = (info.vpl_gather.expect("checked in Suite::load"))(&params, &mut Diagnostics::new(false))?;
    rs.error_points = 0;
    let l = pipeline::gather(&b.ctx, inputs, rg.as_ref(), &mut RenderStats::default())?;
    check_stop()?;
    let mut films = b.f.fresh_films();
    pipeline::finish_views(&b.ctx, &rs, inputs, l, &mut films, &mut RenderStats::default());
    Ok(Some((b.f.image(&films), name.clone())))
}

/// One VPL group: `prepare` once (the setup), the exact sum and the reference on its inputs,
/// every contender's gather `repetitions` times interleaved, then each one's finish from its
/// first gather, measured and recorded; the group is stored at once.
fn run_vpl_group(cx: &mut Ctx, b: &Block, gi: usize, runs: &[VplRun]) -> Result<()> {
    let group = format!("{} g{}", b.at, gi);
    cx.bar.message(&format!("{}: VPLs", b.at));
    let s0 = &runs[0].settings;
    let mut prep_stats = RenderStats::default();
    let (t, c) = (Instant::now(), cpu_seconds());
    let inputs = pipeline::prepare_views(&b.ctx, s0, &b.f.views(), &mut prep_stats)?;
    let (setup, setup_cpu) = (t.elapsed().as_secs_f64(), cpu_seconds() - c);
    let n = inputs.hits.points.len();
    let vpls = inputs.vpls.len() as u64;
    let exact = (b.sc.errorpoints > 0).then(|| {
        cx.bar.message(&format!("{}: exact sum at {} points", b.at, b.sc.errorpoints.min(n)));
        let e = pipeline::exact_at_points(b.ctx.accel, &inputs, b.sc.errorpoints);
        cx.bar.inc(cost_exact(b.sc.errorpoints as u64, vpls) / 2);
        e
    });
    let vpl_ref = reference_render(cx, b, &inputs, runs[0].item)?;

    // Gathers, interleaved.
    let reps = b.sc.repetitions as usize;
    let mut outs: Vec<Option<(Vec<crate::geometry::Rgb>, RenderStats)>> = (0..runs.len()).map(|_| None).collect();
    let mut times: Vec<Vec<f64>> = vec![Vec::new(); runs.len()];
    let mut cpu: Vec<Vec<f64>> = vec![Vec::new(); runs.len()];
    for rep in 0..reps {
        for (k, r) in runs.iter().enumerate() {
            cx.bar.message(&format!("{}: {} ({}/{})", b.at, r.item.contender.name, rep + 1, reps));
            let mut st = RenderStats::default();
            let (t, c) = (Instant::now(), cpu_seconds());
            let l = pipeline::gather(&b.ctx, &inputs, r.gather.as_ref(), &mut st)?;
            check_stop()?;
            times[k].push(t.elapsed().as_secs_f64());
            cpu[k].push(cpu_seconds() - c);
            if outs[k].is_none() {
                outs[k] = Some((l, st));
            }
            cx.bar.inc(cost_gather(n as u64));
        }
    }

    // Finish, measure, write.
    let mut first_image: Option<(Image, String)> = None;
    let mut recs = Vec::new();
    for (k, r) in runs.iter().enumerate() {
        let (l, mut st) = outs[k].take().expect("every contender gathered");
        let mut films = b.f.fresh_films();
        let (t, c) = (Instant::now(), cpu_seconds());
        pipeline::finish_measured(&b.ctx, &r.settings, &inputs, l, exact.as_ref(), &mut films, &mut st);
        let (finish, finish_cpu) = (t.elapsed().as_secs_f64(), cpu_seconds() - c);
        let exact_error = st.error_vs_exact.map(|e| ExactError { points: e.points, rel_rmse: e.rel_rmse, mean_rel: e.mean_rel, max_rel: e.max_rel, term: e.term.to_string(), outgoing: e.outgoing });
        for (stat, v) in prep_stats.counters.iter() {
            if let (None, crate::stats::StatValue::Number(x)) = (st.counters.get(stat), v) {
                st.counters.set(stat, *x);
            }
        }
        st.rays.shadow += prep_stats.rays.shadow;
        st.camera_samples = inputs.hits.camera_samples;
        let image = b.f.image(&films);
        let o = Outcome { image, stats: st, setup, setup_cpu, gathers: times[k].clone(), gathers_cpu: cpu[k].clone(), finish, finish_cpu, exact_error, group: group.clone(), vpls, shading_points: n as u64 };
        let reference = b.scene_ref.as_ref().or(vpl_ref.as_ref()).map(|(i, w)| (i, w.as_str()));
        let against = first_image.as_ref().map(|(i, w)| (i, w.as_str()));
        let img = o.image.clone();
        let rec = cx.record(b.sc, b.res, r.item, o, reference, against)?;
        if first_image.is_none() {
            first_image = Some((img, r.item.contender.name.clone()));
        }
        cx.bar.println(&summary_line(&rec));
        recs.push(rec);
    }
    cx.store(recs)
}

/// The contenders that are no VPL gather (path, direct): whole renders, interleaved.
fn run_whole_renders(cx: &mut Ctx, b: &Block, others: &[&Item]) -> Result<()> {
    if b.f.cameras.len() > 1 {
        return Err(Error::new(format!("{}: contender \"{}\": multi-view cameras are for the VPL integrators in suites", b.sc.name, others[0].contender.name)));
    }
    let reps = b.sc.repetitions as usize;
    let mut made = Vec::new();
    for it in others {
        let mut d = Diagnostics::new(false);
        let params = it.params.clone();
        let ig = (it.contender.integrator.create)(&params, &mut d)?;
        params.report_unused(&format!("contender \"{}\"", it.contender.name), &mut d)?;
        made.push(ig);
    }
    let mut times: Vec<Vec<f64>> = vec![Vec::new(); others.len()];
    let mut cpu: Vec<Vec<f64>> = vec![Vec::new(); others.len()];
    let mut outs: Vec<Option<(Image, RenderStats)>> = (0..others.len()).map(|_| None).collect();
    for rep in 0..reps {
        for (k, it) in others.iter().enumerate() {
            cx.bar.message(&format!("{}: {} ({}/{})", b.at, it.contender.name, rep + 1, reps));
            let mut film = b.f.fresh_film();
            let mut st = RenderStats::default();
            let (t, c) = (Instant::now(), cpu_seconds());
            made[k].render(&b.ctx, &mut film, &mut st)?;
            check_stop()?;
            times[k].push(t.elapsed().as_secs_f64());
            cpu[k].push(cpu_seconds() - c);
            if outs[k].is_none() {
                outs[k] = Some((film.image(), st));
            }
            cx.bar.inc(cost_path(b.f.film.sample_bounds().area() * b.spp as u64));
        }
    }
    let mut recs = Vec::new();
    for (k, it) in others.iter().enumerate() {
        let (image, st) = outs[k].take().expect("rendered");
        let o = Outcome { image, stats: st, setup: 0.0, setup_cpu: 0.0, gathers: times[k].clone(), gathers_cpu: cpu[k].clone(), finish: 0.0, finish_cpu: 0.0, exact_error: None, group: format!("{} {}", b.at, it.contender.name), vpls: 0, shading_points: 0 };
        let reference = b.scene_ref.as_ref().map(|(i, w)| (i, w.as_str()));
        let rec = cx.record(b.sc, b.res, it, o, reference, None)?;
        cx.bar.println(&summary_line(&rec));
        recs.push(rec);
    }
    cx.store(recs)
}

fn summary_line(r: &Record) -> String {
    let mut s = format!(
        "  {} {}x{} {} spp {:<24} setup {:.3} s, gather {:.3} s [{:.3}-{:.3}], total {:.3} s",
        r.scene, r.width, r.height, r.spp, r.contender, r.setup_seconds, r.gather_median, r.gather_min, r.gather_max, r.total_seconds
    );
    if let Some(e) = &r.error_vs_exact {
        s += &format!(", rel_rmse {:.4}", e.rel_rmse);
    }
    if let Some(i) = &r.image_error {
        s += &format!(", relMSE {:.4} FLIP {:.4} vs {}", i.relmse, i.flip, i.reference);
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn helpers() {
        assert_eq!(median(&[3.0, 1.0, 2.0]), 2.0);
        assert_eq!(median(&[4.0, 1.0, 2.0, 3.0]), 2.5);
        assert_eq!(slug("bidir epsl=0.01"), "bidir_epsl_0.01");
        let (a, b) = fit_line(&[(1.0, 3.0), (2.0, 5.0), (3.0, 7.0)]).unwrap();
        assert!((a - 1.0).abs() < 1e-12 && (b - 2.0).abs() < 1e-12);
        assert!(fit_line(&[(1.0, 1.0)]).is_none());
        assert_eq!(utc(0), "1970-01-01 00:00");
        assert_eq!(utc(951_782_400 + 3600 * 13 + 60 * 7), "2000-02-29 13:07");
    }
}
