//! Integrators: one static registry of `{name, description, parameters, create}`, the render
//! context every integrator receives, and the tiled camera-sample driver that per-sample
//! integrators (path, direct) share.
//!
//! Two kinds of integrator fit the one [`Integrator`] trait:
//! - *per camera sample* (`path`, `direct`): `render` calls [`render_camera_samples`] with a
//!   closure computing the radiance of one camera ray; the driver does tiles, threads,
//!   sampler positioning, filtering, progress and ray counts.
//! - *VPL* (`vpl`, `pbgi`, `bidir`): the shared [`pipeline`] generates the VPLs and the
//!   shading points, adds the direct term, measures `errorpoints` and splats into the film;
//!   each integrator supplies only its gather step (a [`pipeline::Gather`]).
//!
//! To add an integrator: write `integrators/<name>.rs` with a `pub static INFO: IntegratorInfo`
//! (parameter table at the top of the file) and add `&<name>::INFO` to [`REGISTRY`].

pub mod bidir;
pub mod direct;
pub mod path;
pub mod pbgi;
pub mod pipeline;
pub mod surface;
pub mod vpl;

use crate::accel::Accel;
use crate::camera::Camera;
use crate::diag::{Diagnostics, Error, FileLoc, Result};
use crate::film::{Bounds2i, Film, FilmTile};
use crate::geometry::{Ray, Rgb};
use crate::parse::ParamValues;
use crate::sampling::{Sampler, SamplerSettings};
use crate::scene::params::ParamType;
use crate::scene::{ParamSet, Scene};
use crate::stats::{Progress, RayCounts, RenderStats};
use rayon::prelude::*;

/// One documented integrator parameter. `ty` is the scene-file type word
/// (`integer`, `float`, `bool`, `string`); `default` is the one statement of its default:
/// the look-ups [`Params::int`], [`Params::float`] and [`Params::option`] read it,
/// `bicluster integrators` prints it and a test holds the README's table to it. A default
/// that is no value of the type (`auto`, another parameter's name) is decided by the code
/// that reads the parameter, which says so.
#[derive(Clone, Copy, Debug)]
pub struct ParamDoc {
    pub name: &'static str,
    pub ty: &'static str,
    pub default: &'static str,
    pub doc: &'static str,
}

/// Creates an integrator from its parameters (scene file + `--set`). Look parameters up in
/// `params` (which marks them used); the caller reports the unused ones.
pub type CreateFn = fn(&ParamSet, &mut Diagnostics) -> Result<Box<dyn Integrator>>;

#[derive(Clone, Copy, Debug)]
pub struct IntegratorInfo {
    pub name: &'static str,
    pub description: &'static str,
    /// Parameter tables: the integrator's own, then any shared ones (the VPL pipeline's).
    pub params: &'static [&'static [ParamDoc]],
    pub create: CreateFn,
    /// VPL integrators only: their pipeline settings and gather step, so that `compare` can
    /// hand one set of VPLs and shading points to several of them.
    pub vpl_gather: Option<GatherFn>,
}

/// Creates a VPL integrator's parts from its parameters (see [`IntegratorInfo::vpl_gather`]).
pub type GatherFn = fn(&ParamSet, &mut Diagnostics) -> Result<(pipeline::VplSettings, Box<dyn pipeline::Gather>)>;

impl ParamDoc {
    /// The default as a value of the parameter's type (a programming error, caught by the
    /// registry's test, if it is none).
    pub fn default_value<T: std::str::FromStr>(&self) -> T {
        self.default.parse().unwrap_or_else(|_| panic!("parameter \"{}\": default \"{}\" is no {}", self.name, self.default, self.ty))
    }
}

impl IntegratorInfo {
    /// Every parameter, own ones first.
    pub fn params(&self) -> impl Iterator<Item = &'static ParamDoc> {
        self.params.iter().flat_map(|t| t.iter())
    }
}

/// Every integrator bicluster has.
pub static REGISTRY: &[&IntegratorInfo] = &[&path::INFO, &direct::INFO, &vpl::INFO, &pbgi::INFO, &bidir::INFO];

/// pbrt-v3 integrator names with no bicluster counterpart, and what renders in their place.
pub static STAND_INS: &[(&str, &str)] = &[
    ("bdpt", "path"),
    ("mlt", "path"),
    ("sppm", "path"),
    ("volpath", "path"),
    ("whitted", "path"),
    ("ambientocclusion", "path"),
];

pub fn lookup(name: &str) -> Result<&'static IntegratorInfo> {
    REGISTRY.iter().copied().find(|i| i.name == name).ok_or_else(|| {
        let names: Vec<&str> = REGISTRY.iter().map(|i| i.name).collect();
        Error::new(format!("unknown integrator \"{}\" (available: {})", name, names.join(", ")))
    })
}

/// Maps the scene file's Integrator name to a registry name (pbrt-v3's `directlighting` is
/// `direct`; integrators bicluster lacks are stood in for by `path`, with a warning).
pub fn from_scene_name(name: &str, loc: Option<&FileLoc>, diags: &mut Diagnostics) -> Result<&'static str> {
    if name == "directlighting" {
        return Ok("direct");
    }
    if let Some(i) = REGISTRY.iter().find(|i| i.name == name) {
        return Ok(i.name);
    }
    if let Some((_, to)) = STAND_INS.iter().find(|(from, _)| *from == name) {
        diags.warn(
            loc,
            format!(
                "integrator \"{}\" is not available: rendering with \"{}\" (Lambertian path tracing) instead",
                name, to
            ),
        )?;
        return Ok(to);
    }
    let names: Vec<&str> = REGISTRY.iter().map(|i| i.name).collect();
    Err(Error::at_opt(loc, format!("unknown integrator \"{}\" (available: {}, directlighting)", name, names.join(", "))))
}

/// Where `--set` parameters come from: their errors and warnings are reported here.
pub fn command_line_loc() -> FileLoc {
    FileLoc::new("<command line>".into(), 1, 1)
}

/// Applies one `--set` override to `params`: `"TYPE NAME=VALUE"` (typed as in a scene
/// file) or `"NAME=VALUE"` with the type taken from the integrator's parameter docs.
/// Numbers may be separated by spaces or commas. Errors are at [`command_line_loc`], as
/// those the integrator reports later about the value.
pub fn apply_set(info: &IntegratorInfo, params: &mut ParamSet, arg: &str) -> Result<()> {
    let bad = |m: String| Error::at(&command_line_loc(), format!("--set \"{}\": {}", arg, m));
    let (lhs, value) = arg.split_once('=').ok_or_else(|| bad("expected NAME=VALUE or \"TYPE NAME=VALUE\"".into()))?;
    let lhs: Vec<&str> = lhs.split_whitespace().collect();
    let known = || info.params().map(|p| p.name).collect::<Vec<_>>().join(", ");
    let (ty_word, name) = match lhs.as_slice() {
        [name] => {
            let doc = info
                .params()
                .find(|p| p.name == *name)
                .ok_or_else(|| bad(format!("integrator \"{}\" has no parameter \"{}\" (known: {})", info.name, name, known())))?;
            (doc.ty, *name)
        }
        [ty, name] => (*ty, *name),
        _ => return Err(bad("expected NAME=VALUE or \"TYPE NAME=VALUE\"".into())),
    };
    let ty = ParamType::from_word(ty_word).ok_or_else(|| bad(format!("unknown parameter type \"{}\"", ty_word)))?;
    let value = value.trim();
    let values = match ty {
        ParamType::String => ParamValues::Strings(vec![value.trim_matches('"').to_string()]),
        ParamType::Bool => match value.trim_matches('"') {
            "true" => ParamValues::Bools(vec![true]),
            "false" => ParamValues::Bools(vec![false]),
            v => return Err(bad(format!("\"{}\" is not a bool (true or false)", v))),
        },
        ParamType::Integer | ParamType::Float => {
            let mut v = Vec::new();
            for tok in value.split(|c: char| c == ',' || c.is_whitespace()).filter(|t| !t.is_empty()) {
                let x: f64 = tok.parse().map_err(|_| bad(format!("\"{}\" is not a number", tok)))?;
                if !x.is_finite() || (ty == ParamType::Integer && (x.fract() != 0.0 || x.abs() > i32::MAX as f64)) {
                    return Err(bad(format!("\"{}\" is not a valid {}", tok, ty_word)));
                }
                v.push(x);
            }
            if v.is_empty() {
                return Err(bad("no value".into()));
            }
            ParamValues::Numbers(v)
        }
        _ => return Err(bad(format!("type \"{}\" is not supported on the command line", ty_word))),
    };
    if let Some(doc) = info.params().find(|p| p.name == name) {
        if ParamType::from_word(doc.ty) != Some(ty) {
            return Err(bad(format!("parameter \"{}\" of \"{}\" is a {}", name, info.name, doc.ty)));
        }
    }
    params.set(ty, name, values, command_line_loc());
    Ok(())
}

/// Everything an integrator may use. The thread pool is installed by the caller
/// (`rayon::ThreadPool::install`), so `rayon` calls inside `render` use `threads` workers.
pub struct RenderContext<'a> {
    pub scene: &'a Scene,
    pub accel: &'a dyn Accel,
    pub camera: &'a Camera,
    pub sampler: SamplerSettings,
    pub threads: usize,
    pub progress: &'a Progress,
    /// A VPL set read from a file (`render --vpls`), for the VPL integrators to use instead
    /// of generating one (after checking it is this scene's, with these parameters).
    pub vpls: Option<&'a pipeline::SharedVpls>,
    /// Checked before the large allocations (shading points, shading tree, accumulators).
    pub budget: crate::memory::MemoryBudget,
}

pub trait Integrator: Send + Sync {
    /// Renders the crop window of `film`. Adds its rays, samples and any stage timings
    /// ("preprocess", ...) to `stats`; the caller times the whole call as "render".
    fn render(&self, ctx: &RenderContext, film: &mut Film, stats: &mut RenderStats) -> Result<()>;
    /// Work units for the progress bar (default: camera samples of the crop's sample bounds).
    fn progress_total(&self, ctx: &RenderContext, film: &Film) -> u64 {
        film.sample_bounds().area() * ctx.sampler.spp as u64
    }
}

/// Tile edge in pixels for the per-sample driver.
pub const TILE_SIZE: i32 = 16;

/// The per-sample driver: for every pixel of the film's sample bounds and every sample
/// index, positions the sampler, draws the film (2D) and lens (2D) dimensions, generates
/// the camera ray and adds `li(ray, sampler, counts)` through the filter. Tiles run in
/// parallel and are merged in row-major order, so the image is identical for any thread
/// count. Tiles are processed in batches to bound memory.
///
/// The samples are taken in passes over the whole frame ([`sample_passes`]: 1, 1, 2, 4, ...
/// samples a pixel), so that a render stopped by a signal ([`crate::interrupt`]: checked
/// every tile row) has every pixel at the samples of its finished passes; it then records
/// what it finished in `stats.partial` and returns early.
pub fn render_camera_samples<F>(ctx: &RenderContext, film: &mut Film, stats: &mut RenderStats, li: F)
where
    F: Fn(&Ray, &mut Sampler, &mut RayCounts) -> Rgb + Sync,
{
    let _stoppable = crate::interrupt::cooperate();
    let stop = || crate::interrupt::requested().is_some();
    // Tiles anchored at the frame's sample bounds: a crop window's tiles are the frame's,
    // clipped, so its pixels are the frame's bit for bit.
    let tiles = film.sample_bounds().tiles(TILE_SIZE, film.frame_sample_bounds().min);
    let spp = ctx.sampler.spp;
    let filter = film.filter.clone();
    let render_tile = |tb: &Bounds2i, mut tile: FilmTile, pass: std::ops::Range<u32>| -> Option<(FilmTile, RayCounts)> {
        let mut sampler = Sampler::new(&ctx.sampler);
        let mut counts = RayCounts::default();
        for y in tb.min[1]..tb.max[1] {
            if stop() {
                return None;
            }
            for x in tb.min[0]..tb.max[0] {
                for i in pass.clone() {
                    let (p_film, ray) = ctx.camera.pixel_sample_ray(&mut sampler, x, y, i);
                    counts.camera += 1;
                    let l = li(&ray, &mut sampler, &mut counts);
                    tile.add_sample(&filter, p_film, l, 1.0);
                }
            }
            ctx.progress.inc(tb.width() as u64 * pass.len() as u64);
        }
        Some((tile, counts))
    };
    // Enough tiles per batch to keep every worker busy, few enough to bound memory.
    let batch = (ctx.threads.max(1) * 16).max(64);
    let mut results: Vec<Option<(FilmTile, RayCounts)>> = Vec::new();
    let area: u64 = tiles.iter().map(|t| t.area()).sum();
    let (mut done, mut spp_all, mut spp_max) = (0u64, 0u32, 0u32);
    'passes: for pass in sample_passes(spp) {
        for chunk in tiles.chunks(batch) {
            let fresh: Vec<FilmTile> = chunk.iter().map(|tb| film.tile(*tb)).collect();
            chunk.par_iter().zip(fresh.into_par_iter()).map(|(tb, t)| render_tile(tb, t, pass.clone())).collect_into_vec(&mut results);
            for (tb, r) in chunk.iter().zip(results.drain(..)) {
                let Some((tile, counts)) = r else { continue };
                film.merge_tile(tile);
                stats.rays.add(&counts);
                done += tb.area() * pass.len() as u64;
                spp_max = pass.end;
            }
            if stop() {
                break 'passes;
            }
        }
        spp_all = pass.end;
    }
    stats.camera_samples += done;
    if spp_all < spp {
        let fraction = done as f64 / (area * spp as u64).max(1) as f64;
        stats.partial = Some(crate::stats::PartialRender { fraction, spp: spp_all, spp_max: spp_max.max(spp_all), order: "sample passes" });
    }
}

/// The sample-index ranges of the passes of [`render_camera_samples`]: 0..1, 1..2, 2..4,
/// 4..8, ... up to `spp` (each pass as many samples as all before it: a stopped render has
/// at least half of the samples it took in every pixel).
pub fn sample_passes(spp: u32) -> Vec<std::ops::Range<u32>> {
    let mut v = Vec::new();
    let mut a = 0;
    while a < spp {
        let b = (a * 2).max(1).min(spp);
        v.push(a..b);
        a = b;
    }
    v
}

/// An integrator's parameter look-ups: typed, range-checked, and every error or warning at
/// the parameter's own location (the scene file's line, or `<command line>` for `--set`).
/// Values out of range are errors, never silently clamped.
pub struct Params<'a> {
    pub set: &'a ParamSet,
    integrator: &'static str,
}

impl<'a> Params<'a> {
    pub fn new(set: &'a ParamSet, integrator: &'static str) -> Self {
        Params { set, integrator }
    }
    /// Where `name` was given (the last definition wins, as for the look-ups).
    pub fn loc(&self, name: &str) -> Option<&'a FileLoc> {
        self.set.iter().rev().find(|p| p.name == name).map(|p| &p.loc)
    }
    pub fn error(&self, name: &str, msg: impl std::fmt::Display) -> Error {
        Error::at_opt(self.loc(name), format!("{}: parameter \"{}\": {}", self.integrator, name, msg))
    }
    /// An integer in `[min, max]`.
    pub fn int_in(&self, name: &str, default: i64, min: i64, max: i64) -> Result<i64> {
        let v = match self.set.ints(name)? {
            None => return Ok(default),
            Some([v]) => *v,
            Some(v) => return Err(self.error(name, format!("expected one value, found {}", v.len()))),
        };
        if !(v >= min as f64 && v <= max as f64) {
            return Err(self.error(name, format!("{} is out of range [{}, {}]", v, min, max)));
        }
        Ok(v as i64)
    }
    /// A finite float in `[min, max]`.
    pub fn float_in(&self, name: &str, default: f32, min: f32, max: f32) -> Result<f32> {
        let v = self.set.float(name, default)?;
        if !(v.is_finite() && v >= min && v <= max) {
            return Err(self.error(name, format!("{} is out of range [{}, {}]", v, min, max)));
        }
        Ok(v)
    }
    /// The integer parameter `doc` (its default is the doc's), in `[min, max]`.
    pub fn int(&self, doc: &ParamDoc, min: i64, max: i64) -> Result<i64> {
        self.int_in(doc.name, doc.default_value::<i64>(), min, max)
    }
    /// The float parameter `doc` (its default is the doc's), finite and in `[min, max]`.
    pub fn float(&self, doc: &ParamDoc, min: f32, max: f32) -> Result<f32> {
        self.float_in(doc.name, doc.default_value::<f32>(), min, max)
    }
    /// The string parameter `doc` (its default is the doc's), one of the named `options`.
    pub fn option<T: Copy>(&self, doc: &ParamDoc, options: &[(&str, T)]) -> Result<T> {
        self.choice(doc.name, doc.default, options)
    }
    /// One of the named `options`.
    pub fn choice<T: Copy>(&self, name: &str, default: &str, options: &[(&str, T)]) -> Result<T> {
        let s = self.set.string(name, default)?;
        match options.iter().find(|(n, _)| *n == s) {
            Some((_, v)) => Ok(*v),
            None => {
                let names: Vec<&str> = options.iter().map(|(n, _)| *n).collect();
                Err(self.error(name, format!("\"{}\" unknown (one of: {})", s, names.join(", "))))
            }
        }
    }
    /// `lightsamplestrategy` (pbrt-v3's values; `spatial`, pbrt-v3's path default, is served
    /// by `power`, as is an unknown value, with a warning).
    pub fn light_strategy(&self, default: &str, diags: &mut Diagnostics) -> Result<crate::lights::LightStrategy> {
        use crate::lights::LightStrategy;
        let name = "lightsamplestrategy";
        match self.set.string(name, default)?.as_str() {
            "uniform" => Ok(LightStrategy::Uniform),
            "power" | "spatial" => Ok(LightStrategy::Power),
            other => {
                diags.warn(self.loc(name), format!("{}: lightsamplestrategy \"{}\" unknown: using \"power\"", self.integrator, other))?;
                Ok(LightStrategy::Power)
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn scene_names_map() {
        let mut d = Diagnostics::new(false);
        assert_eq!(from_scene_name("path", None, &mut d).unwrap(), "path");
        assert_eq!(from_scene_name("directlighting", None, &mut d).unwrap(), "direct");
        assert!(d.warnings.is_empty());
        assert_eq!(from_scene_name("bdpt", None, &mut d).unwrap(), "path");
        assert_eq!(d.warnings.len(), 1);
        let e = from_scene_name("nope", None, &mut d).unwrap_err();
        assert!(e.message.contains("path") && e.message.contains("direct"));
        assert!(lookup("nope").unwrap_err().message.contains("available: path, direct"));
    }

    #[test]
    fn passes_double_and_cover_every_sample() {
        assert_eq!(sample_passes(1), vec![0..1]);
        assert_eq!(sample_passes(16), vec![0..1, 1..2, 2..4, 4..8, 8..16]);
        assert_eq!(sample_passes(5), vec![0..1, 1..2, 2..4, 4..5]);
        assert!(sample_passes(0).is_empty());
    }

    #[test]
    fn set_overrides() {
        let info = lookup("path").unwrap();
        let mut ps = ParamSet::default();
        apply_set(info, &mut ps, "maxdepth=2").unwrap();
        assert_eq!(ps.int("maxdepth", 5).unwrap(), 2);
        apply_set(info, &mut ps, "integer maxdepth=7").unwrap();
        assert_eq!(ps.int("maxdepth", 5).unwrap(), 7);
        apply_set(info, &mut ps, "rrthreshold=0.5").unwrap();
        assert_eq!(ps.float("rrthreshold", 1.0).unwrap(), 0.5);
        apply_set(info, &mut ps, "lightsamplestrategy=uniform").unwrap();
        assert_eq!(ps.string("lightsamplestrategy", "").unwrap(), "uniform");
        assert!(apply_set(info, &mut ps, "maxdepth=2.5").is_err());
        assert!(apply_set(info, &mut ps, "float maxdepth=2").is_err());
        assert!(apply_set(info, &mut ps, "bogus=1").is_err());
        assert!(apply_set(info, &mut ps, "maxdepth").is_err());
        // A typed parameter the docs do not list is accepted (and later reported unused).
        apply_set(info, &mut ps, "float custom=1, 2").unwrap();
        assert_eq!(ps.floats("custom").unwrap().unwrap(), &[1.0, 2.0]);
    }
}
