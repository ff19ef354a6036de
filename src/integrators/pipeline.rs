//! The VPL pipeline shared by `vpl`, `pbgi` and `bidir`, so that they differ only in their
//! gather step:
//!
//! ```text
//! prepare:  SceneLights → VPLs (+ emitter VPLs with direct=vpl) → camera hits (shading points)
//! gather:   the integrator's own (exact sum, light cut, bidirectional cut) → radiance per point
//! finish:   + sampled direct light → errorpoints (vs the exact sum) → splat into the film
//! ```
//!
//! `compare` calls [`prepare`] once and hands the same [`VplInputs`] to every contender.
//!
//! Parameters: [`PARAMS`] (`bicluster integrators` lists them with their defaults).
//!
//! Emission seen directly by the camera is always added; `direct` only chooses how light
//! reaches the shading points on its first bounce.

use super::{Params, ParamDoc, RenderContext};
use crate::accel::Accel;
use crate::cluster::light_tree::{DirectLights, LightTree, LightTreeParams};
use crate::camera::Camera;
use crate::diag::{Diagnostics, Result};
use crate::film::Film;
use crate::geometry::Rgb;
use crate::lights::{luminance, LightStrategy, SceneLights};
use crate::scene::ParamSet;
use crate::shading_points::{CameraHits, ShadingPoints};
use crate::stats::{ErrorVsExact, Progress, RelErrors, RenderStats, StageTimer};
use crate::sampling::rng::Rng;
use crate::vpl::delta::DeltaLight;
use crate::vpl::vsl::VplEval;
use crate::vpl::{VplMode, VplParams, VplSet};
use rayon::prelude::*;

pub const NVPLS: ParamDoc = ParamDoc { name: "nvpls", ty: "integer", default: "100000", doc: "surface mode: VPLs (as many samples as that takes); lighttrace: light paths" };
pub const MODE: ParamDoc = ParamDoc { name: "mode", ty: "string", default: "surface", doc: "surface (sample surfaces by area) or lighttrace (particles from the lights)" };
pub const MAXDEPTH: ParamDoc = ParamDoc { name: "maxdepth", ty: "integer", default: "1", doc: "lighttrace: deepest bounce depositing VPLs (1 = one indirect bounce; at most 64)" };
pub const LIGHTSAMPLES: ParamDoc = ParamDoc { name: "lightsamples", ty: "integer", default: "1", doc: "surface mode: light samples (shadow rays) per VPL (at most 1024)" };
pub const VSLK: ParamDoc = ParamDoc { name: "vslk", ty: "integer", default: "8", doc: "k of the k-nearest-VPL distance setting each VSL radius (at most 256)" };
pub const VSLRADIUS: ParamDoc = ParamDoc { name: "vslradius", ty: "float", default: "1", doc: "VSL radius scale (x k-NN distance); 0 = point lights" };
pub const CLAMP: ParamDoc = ParamDoc { name: "clamp", ty: "float", default: "0", doc: "glimit on G = cos cos / d^2 with point lights (pbrt-v2 igi); 0 = off" };
pub const DIRECT: ParamDoc = ParamDoc { name: "direct", ty: "string", default: "pbgi, bidir: auto; vpl: sampled", doc: "sampled (directsamples light samples per shading point, 1 shadow ray each), vpl (area lights as emitter VPLs, point and spot lights as light-tree members with their own intensity profile; clustered with the indirect VPLs by pbgi and bidir (point lights cluster, spot lights are always evaluated exactly), summed exactly by vpl: 1 shadow ray per emitter VPL or light and point; distant lights exact, 1 shadow ray each per point (up to 64, else sampled); infinite lights sampled), none (indirect only), auto (vpl unless the only lights are infinite ones). Measured time and error of each: MEASUREMENTS.md, Emitter VPLs" };
pub const DIRECTSAMPLES: ParamDoc = ParamDoc { name: "directsamples", ty: "integer", default: "1", doc: "light samples per shading point for the sampled lights (at most 4096)" };
pub const DIRECTVPLS: ParamDoc = ParamDoc { name: "directvpls", ty: "integer", default: "auto", doc: "emitter VPLs for direct=vpl; auto (not given): max(65536, 4 per emitting triangle side), at most 4 M" };
pub const SEED: ParamDoc = ParamDoc { name: "seed", ty: "integer", default: "0", doc: "VPL seed, mixed with the sampler seed" };
pub const LIGHTSAMPLESTRATEGY: ParamDoc = ParamDoc { name: "lightsamplestrategy", ty: "string", default: "power", doc: "light choice: uniform, power (spatial = power)" };
pub const ERRORPOINTS: ParamDoc = ParamDoc { name: "errorpoints", ty: "integer", default: "0", doc: "shading points where the result is compared with the exact VPL sum (0 = off)" };

/// The VPL pipeline's parameters, shared by `vpl`, `pbgi` and `bidir`.
pub static PARAMS: &[ParamDoc] = &[NVPLS, MODE, MAXDEPTH, LIGHTSAMPLES, VSLK, VSLRADIUS, CLAMP, DIRECT, DIRECTSAMPLES, DIRECTVPLS, SEED, LIGHTSAMPLESTRATEGY, ERRORPOINTS];

crate::stat!(pub VPLS = "vpl/vpls", Count, "VPLs in the set (indirect and emitter)");
crate::stat!(pub VPLS_INDIRECT = "vpl/indirect", Count, "indirect VPLs");
crate::stat!(pub VPL_SAMPLES = "vpl/samples", Count, "surface mode: surface samples of the final draw; lighttrace: light paths");
crate::stat!(pub VPLS_EMITTER = "vpl/emitter", Count, "emitter VPLs (direct=vpl)");
crate::stat!(pub DELTA_LIGHTS = "vpl/point and spot lights", Count, "point and spot lights in the light tree and the exact sum (direct=vpl)");
crate::stat!(pub VPL_POWER = "vpl/total power", Watts, "luminance of the VPLs' total flux");
crate::stat!(pub VPL_GENERATE_SECONDS = "vpl/generate seconds", Seconds, "VPL generation");
crate::stat!(pub VPL_RADIUS_SECONDS = "vpl/radius seconds", Seconds, "VSL radii (k nearest neighbours)");
crate::stat!(pub SHADING_POINTS = "shading points", Count, "diffuse camera hits");
crate::stat!(pub VIEWS = "views", Count, "camera views whose shading points share the set (multi-view cameras)");
crate::stat!(pub ERROR_SECONDS = "errorpoints/seconds", Seconds, "the exact sum at the error points");
crate::stat!(pub ERROR_CPU_SECONDS = "errorpoints/cpu seconds", Seconds, "the exact sum at the error points, process CPU time (all threads): beside the shade stage's, the exact sum's cost per point measured in the same run");

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Direct {
    Sampled,
    Vpl,
    None,
    /// `Vpl` where the scene has an area, point, spot or distant light, else `Sampled` (only
    /// infinite lights): decided by [`VplSettings::for_lights`].
    Auto,
}

/// `directvpls=auto`: emitter VPLs for a scene's area lights. The direct term's cost in the
/// light tree grows with the log of the count (the cut), its build linearly, so the count is
/// generous: at least [`DIRECT_VPLS_MIN`], and [`DIRECT_VPLS_PER_SIDE`] per emitting side so
/// that every triangle of a finely tessellated emitter is stratified too; at most
/// [`DIRECT_VPLS_MAX`]. Figures behind the constants: MEASUREMENTS.md, "Emitter VPLs".
pub fn default_direct_vpls(lights: &SceneLights) -> usize {
    let sides: usize = (0..lights.len() as u32).filter(|&i| lights.is_area(i)).map(|i| if lights.is_two_sided(i) { 2 } else { 1 }).sum();
    (sides * DIRECT_VPLS_PER_SIDE).clamp(DIRECT_VPLS_MIN, DIRECT_VPLS_MAX)
}
pub const DIRECT_VPLS_MIN: usize = 65_536;
pub const DIRECT_VPLS_PER_SIDE: usize = 4;
pub const DIRECT_VPLS_MAX: usize = 4 << 20;

/// The pipeline's settings (public so tests and `compare` can build them directly).
#[derive(Clone, Debug)]
pub struct VplSettings {
    pub vpl: VplParams,
    pub eval: VplEval,
    pub direct: Direct,
    pub direct_samples: u32,
    /// `None`: [`default_direct_vpls`] (`directvpls=auto`).
    pub direct_vpls: Option<usize>,
    pub strategy: LightStrategy,
    pub error_points: usize,
    /// The parameters that decide the VPL set ([`GENERATOR_PARAMS`]) that were given (scene
    /// file or `--set`), not defaulted: a VPL file may decide the others
    /// ([`VplSettings::adopting`]).
    pub explicit: Vec<&'static str>,
}

/// The parameters that decide the VPL set (with the sampler's seed).
pub const GENERATOR_PARAMS: &[&str] = &["mode", "nvpls", "maxdepth", "lightsamples", "vslk", "vslradius", "lightsamplestrategy", "direct", "directvpls", "seed"];

impl VplSettings {
    /// Reads [`PARAMS`] (errors name `integrator` and the parameter's location).
    pub fn from_params(params: &ParamSet, integrator: &'static str, diags: &mut Diagnostics) -> Result<Self> {
        let p = Params::new(params, integrator);
        let max_vpls = crate::vpl::MAX_VPLS as i64;
        let nvpls = p.int(&NVPLS, 0, max_vpls)? as usize;
        let mode = p.option(&MODE, &[("surface", VplMode::Surface), ("lighttrace", VplMode::LightTrace)])?;
        let max_depth = p.int(&MAXDEPTH, 1, 64)? as u32;
        let light_samples = p.int(&LIGHTSAMPLES, 1, 1024)? as u32;
        let vsl_k = p.int(&VSLK, 0, 256)? as usize;
        let vsl_scale = p.float(&VSLRADIUS, 0.0, f32::MAX)?;
        let glimit = p.float(&CLAMP, 0.0, f32::MAX)?;
        // `vpl` is the exact reference: its default stays the unclustered light sampling.
        let direct_default = if integrator == "vpl" { "sampled" } else { "auto" };
        let direct = p.choice(DIRECT.name, direct_default, &[("sampled", Direct::Sampled), ("vpl", Direct::Vpl), ("none", Direct::None), ("auto", Direct::Auto)])?;
        let direct_samples = p.int(&DIRECTSAMPLES, 1, 4096)? as u32;
        // Not given: the rule of `default_direct_vpls`, decided with the scene's lights.
        let direct_vpls = match p.int_in(DIRECTVPLS.name, -1, 0, max_vpls)? {
            -1 => None,
            n => Some(n as usize),
        };
        let seed = p.int(&SEED, i32::MIN as i64, i32::MAX as i64)? as u64;
        let strategy = p.light_strategy(LIGHTSAMPLESTRATEGY.default, diags)?;
        let error_points = p.int(&ERRORPOINTS, 0, 1 << 24)? as usize;
        let eval = if glimit > 0.0 { VplEval::Clamped { glimit } } else { VplEval::Point };
        let s = VplSettings {
            vpl: VplParams { mode, count: nvpls, max_depth, light_samples, seed, vsl_k, vsl_scale },
            eval,
            direct,
            direct_samples,
            direct_vpls,
            strategy,
            error_points,
            explicit: GENERATOR_PARAMS.iter().copied().filter(|n| p.loc(n).is_some()).collect(),
        };
        Ok(VplSettings { eval: s.vpl_eval(), ..s })
    }

    /// How the VPLs are evaluated: `clamp` (glimit) if set, else virtual spherical lights
    /// where the set has radii (`vslk` and `vslradius` above 0), else point lights.
    fn vpl_eval(&self) -> VplEval {
        match self.eval {
            VplEval::Clamped { glimit } if glimit > 0.0 => self.eval,
            _ if self.vpl.vsl_scale > 0.0 && self.vpl.vsl_k > 0 => VplEval::Vsl,
            _ => VplEval::Point,
        }
    }

    /// These settings with what decides the VPL set taken from a VPL file's `provenance`
    /// (`render --vpls`): every generator parameter the render did not give explicitly is the
    /// file's; one it gave is kept, and if it differs from the file's the render is refused,
    /// naming each such parameter with both values. The file's emitter VPLs decide `direct`
    /// (`vpl` with their count; `sampled` where it has none) unless `direct` was given.
    pub fn adopting(&self, provenance: &crate::vpl::Provenance) -> std::result::Result<VplSettings, Vec<String>> {
        let file = |k: &str| provenance.generator.iter().find(|(n, _)| n == k).map(|(_, v)| v.as_str());
        let mut s = self.clone();
        let mut conflicts = Vec::new();
        let given = |k: &str| self.explicit.contains(&k);
        let mut take = |k: &'static str, here: String, set: &mut dyn FnMut(&str) -> bool| {
            let Some(f) = file(k) else { return };
            if given(k) {
                if f != here {
                    conflicts.push(format!("{k} = {f} in the file, {here} here"));
                }
            } else if !set(f) {
                conflicts.push(format!("{k} = {f} in the file is not a valid value"));
            }
        };
        let v = self.vpl.clone();
        let mode = |m: VplMode| if m == VplMode::Surface { "surface" } else { "lighttrace" };
        take("mode", mode(v.mode).into(), &mut |f| VplMode::parse(f).map(|m| s.vpl.mode = m).is_some());
        take("nvpls", v.count.to_string(), &mut |f| f.parse().map(|n| s.vpl.count = n).is_ok());
        take("maxdepth", v.max_depth.to_string(), &mut |f| f.parse().map(|n| s.vpl.max_depth = n).is_ok());
        take("lightsamples", v.light_samples.to_string(), &mut |f| f.parse().map(|n| s.vpl.light_samples = n).is_ok());
        take("vslk", v.vsl_k.to_string(), &mut |f| f.parse().map(|n| s.vpl.vsl_k = n).is_ok());
        take("vslradius", format!("{:?}", v.vsl_scale), &mut |f| f.parse().map(|x| s.vpl.vsl_scale = x).is_ok());
        take("lightsamplestrategy", format!("{:?}", self.strategy).to_lowercase(), &mut |f| {
            let strategy = match f {
                "power" => LightStrategy::Power,
                "uniform" => LightStrategy::Uniform,
                _ => return false,
            };
            s.strategy = strategy;
            true
        });
        take("seed", (v.seed as i64).to_string(), &mut |f| f.parse::<i64>().map(|n| s.vpl.seed = n as u64).is_ok());
        // The emitter VPLs: `direct` and `directvpls`.
        let emitters = provenance.emitters as usize;
        let from_file = if emitters > 0 { Direct::Vpl } else { Direct::Sampled };
        match (given("direct"), self.direct) {
            (true, Direct::Vpl) if emitters == 0 => conflicts.push("direct = vpl here, but the file has no emitter VPLs".into()),
            (true, Direct::Sampled | Direct::None) if emitters > 0 => conflicts.push(format!("direct = {} here, but the file holds {emitters} emitter VPLs (direct=vpl)", if self.direct == Direct::None { "none" } else { "sampled" })),
            // Given as sampled or none without emitter VPLs, or vpl with them: as given.
            (true, Direct::Sampled | Direct::None | Direct::Vpl) => {}
            // Not given, or `auto`: the file decides.
            _ => s.direct = from_file,
        }
        if emitters > 0 {
            match self.direct_vpls {
                Some(n) if given("directvpls") && n != emitters => conflicts.push(format!("directvpls = {n} here, {emitters} emitter VPLs in the file")),
                _ => s.direct_vpls = Some(emitters),
            }
        }
        s.eval = s.vpl_eval();
        if conflicts.is_empty() { Ok(s) } else { Err(conflicts) }
    }
}

impl VplSettings {
    /// These settings for a scene with `lights`: `direct=auto` and `directvpls=auto`
    /// decided (idempotent).
    pub fn for_lights(&self, lights: &SceneLights) -> VplSettings {
        let mut s = self.clone();
        if s.direct == Direct::Auto {
            // Area lights become emitter VPLs, point and spot lights light-tree members,
            // distant lights are evaluated exactly (`direct_sampled`): only infinite lights
            // are left to sampling.
            let any = (0..lights.len() as u32).any(|i| lights.is_area(i) || lights.is_delta(i));
            s.direct = if any { Direct::Vpl } else { Direct::Sampled };
        }
        if s.direct_vpls.is_none() {
            s.direct_vpls = Some(default_direct_vpls(lights));
        }
        s
    }

    /// The emitter VPL count of resolved settings (0 unless `direct=vpl`).
    pub fn emitter_count(&self) -> usize {
        if self.direct == Direct::Vpl { self.direct_vpls.unwrap_or(0) } else { 0 }
    }

    /// The parameters and seeds that decide the VPL set, as (name, value) in a fixed order:
    /// what a VPL file records and `render --vpls` requires to be its own. Only those that
    /// change the set are listed (`maxdepth` for light tracing, `lightsamples` for surface
    /// sampling; the emitter VPL count only with `direct=vpl`); `sampler_seed` is `--seed`.
    /// Call it on settings resolved by [`VplSettings::for_lights`].
    pub fn generator(&self, sampler_seed: u64) -> Vec<(String, String)> {
        let v = &self.vpl;
        let mut g: Vec<(&str, String)> = Vec::new();
        match v.mode {
            VplMode::Surface => {
                g.push(("mode", "surface".into()));
                g.push(("nvpls", v.count.to_string()));
                g.push(("lightsamples", v.light_samples.to_string()));
            }
            VplMode::LightTrace => {
                g.push(("mode", "lighttrace".into()));
                g.push(("nvpls", v.count.to_string()));
                g.push(("maxdepth", v.max_depth.to_string()));
            }
        }
        g.push(("vslk", v.vsl_k.to_string()));
        g.push(("vslradius", format!("{:?}", v.vsl_scale)));
        g.push(("lightsamplestrategy", format!("{:?}", self.strategy).to_lowercase()));
        g.push(("emittervpls", self.emitter_count().to_string()));
        g.push(("seed", (v.seed as i64).to_string()));
        g.push(("samplerseed", sampler_seed.to_string()));
        g.into_iter().map(|(k, v)| (k.to_string(), v)).collect()
    }

    /// The VPL stream seed: the integrator's `seed` mixed with the sampler's.
    pub fn vpl_seed(&self, sampler_seed: u64) -> u64 {
        crate::sampling::rng::hash_words(&[sampler_seed, self.vpl.seed])
    }
}

/// A VPL set read from a file (`render --vpls`), with the scene hash of the frame it is to
/// light: [`prepare`] uses it instead of generating, after checking that it was generated
/// for this scene with these parameters.
pub struct SharedVpls {
    pub path: String,
    pub header: crate::vpl::FileHeader,
    pub set: VplSet,
    /// [`crate::fingerprint::scene_hash`] of the scene being rendered.
    pub scene_hash: u64,
}

/// A generated VPL set: indirect VPLs, then `emitters` emitter VPLs (`direct=vpl`).
pub struct GeneratedVpls {
    pub set: VplSet,
    pub emitters: usize,
    pub stats: crate::vpl::VplStats,
}

/// Generates a frame's VPLs: [`crate::vpl::generate`] with the pipeline's seed, then the
/// emitter VPLs of `direct=vpl`. What [`prepare`] does, and `bicluster vpls` writes.
pub fn generate_vpls(scene: &crate::scene::Scene, accel: &dyn Accel, lights: &SceneLights, s: &VplSettings, sampler_seed: u64) -> Result<GeneratedVpls> {
    let s = &s.for_lights(lights);
    let mut vp = s.vpl.clone();
    vp.seed = s.vpl_seed(sampler_seed);
    let (mut set, stats) = crate::vpl::generate(scene, accel, lights, &vp)?;
    let mut emitters = 0;
    if s.direct == Direct::Vpl {
        let mut e = crate::vpl::emitter_vpls(lights, s.emitter_count(), vp.seed ^ 0xd1ec7);
        e.compute_radii(vp.vsl_k, vp.vsl_scale, false);
        emitters = e.len();
        set.extend(&e);
    }
    Ok(GeneratedVpls { set, emitters, stats })
}

/// What every gather sees, generated once per frame.
pub struct VplInputs<'a> {
    pub lights: SceneLights<'a>,
    /// Generated, or borrowed from a VPL file (`render --vpls`).
    pub vpls: std::borrow::Cow<'a, VplSet>,
    pub hits: CameraHits,
    /// The VPL seed mixed with the sampler seed: the root of the gathers' random streams.
    pub seed: u64,
    /// How many of `vpls` stand for emitters (`direct=vpl`): the last ones, until
    /// [`gather_in_place`] puts the set into tree order.
    pub emitter_vpls: usize,
    /// The direct-light mode decided for this scene ([`VplSettings::for_lights`]), and how
    /// the VPLs are evaluated (a VPL file may decide both).
    pub direct: Direct,
    pub eval: VplEval,
    /// The scene's point and spot lights under `direct=vpl` (every gather evaluates them
    /// with the VPLs), else none.
    pub deltas: Vec<DeltaLight>,
}

impl VplInputs<'_> {
    /// The direct lights among the VPLs, for the light tree.
    pub fn direct_lights(&self) -> DirectLights<'_> {
        DirectLights { emitters: self.emitter_vpls, deltas: &self.deltas }
    }

    /// Which term a gather returns (and `errorpoints` measures): "indirect+direct" where
    /// emitter VPLs or point and spot lights are gathered with the VPLs.
    pub fn term(&self) -> &'static str {
        if self.emitter_vpls > 0 || !self.deltas.is_empty() { "indirect+direct" } else { "indirect" }
    }
}

/// What a gather step may use.
pub struct GatherContext<'a> {
    pub accel: &'a dyn Accel,
    /// The VPLs (the light tree's, in its order, when there is one).
    pub vpls: &'a VplSet,
    /// The light tree a gather asked for ([`Gather::light_tree`]), built by the pipeline;
    /// `None` for a gather that asked for none.
    pub light_tree: Option<&'a LightTree<'a>>,
    /// Point and spot lights gathered with the VPLs (`direct=vpl`).
    pub deltas: &'a [DeltaLight],
    pub points: &'a ShadingPoints,
    pub eval: VplEval,
    pub seed: u64,
    pub threads: usize,
    pub progress: &'a Progress,
    /// Checked before a gather's large allocations (the shading tree, accumulators).
    pub budget: crate::memory::MemoryBudget,
}

impl<'a> GatherContext<'a> {
    /// The light tree of a gather that asked for one ([`Gather::light_tree`]).
    pub fn tree(&self) -> &'a LightTree<'a> {
        self.light_tree.expect("the pipeline builds the light tree a gather asks for")
    }
}

/// An integrator's part of the pipeline: the light the VPL set reflects at every shading
/// point toward the camera (one entry per point, in point order). Stages and statistics of
/// its own go into `stats`; shadow rays into `stats.rays.shadow`.
pub trait Gather: Sync {
    fn gather(&self, g: &GatherContext, stats: &mut RenderStats) -> Result<Vec<Rgb>>;

    /// The light tree this gather clusters the VPLs with, if any: the pipeline builds it
    /// (in the VPL set's own memory where it can, [`gather_in_place`]) and hands it over
    /// in the context ([`GatherContext::tree`]).
    fn light_tree(&self) -> Option<LightTreeParams> {
        None
    }
}

/// The VPLs and the shading points of a frame, timed as stages "preprocess", "vpls" and
/// "shading points". The VPLs are generated ([`generate_vpls`]), or taken from
/// `ctx.vpls` when it was checked to come from this scene and these parameters; their
/// checksum goes to `stats.vpl_checksum` either way (tiles of one frame must agree on it).
pub fn prepare<'a>(ctx: &RenderContext<'a>, s: &VplSettings, film: &Film, stats: &mut RenderStats) -> Result<VplInputs<'a>> {
    prepare_views(ctx, s, &[(ctx.camera, film)], stats)
}

/// What to turn down when the shading points do not fit.
pub const POINT_KNOBS: &str = "fewer views (--views), a lower resolution (--resolution, --scale), fewer samples per pixel (--spp) or a crop window";

/// [`prepare`] for several views (a multi-view camera: each view's camera and film): every
/// view's shading points go into the one set, so a gather sees them all at once (one
/// shading tree for `bidir`).
pub fn prepare_views<'a>(ctx: &RenderContext<'a>, s: &VplSettings, views: &[(&Camera, &Film)], stats: &mut RenderStats) -> Result<VplInputs<'a>> {
    // Every camera sample becomes a shading point at most: refuse before tracing any.
    let samples: u64 = views.iter().map(|(_, f)| f.sample_bounds().area()).sum::<u64>() * ctx.sampler.spp as u64;
    let bytes = samples * crate::shading_points::BYTES_PER_POINT.max(crate::shading_points::BYTES_PER_OTHER);
    stats.memory.push(("shading points (bound)".into(), bytes));
    stats.memory.bytes_per_shading_point = crate::shading_points::BYTES_PER_POINT;
    stats.memory.budget_bytes = if ctx.budget.limit == u64::MAX { 0 } else { ctx.budget.limit };
    ctx.budget.check(&format!("{} camera samples ({} views) as shading points", samples, views.len()), bytes, POINT_KNOBS)?;
    let t = StageTimer::start("preprocess");
    // A VPL file decides the set: its generator parameters replace those not given here.
    let adopted = match ctx.vpls {
        Some(shared) => s.adopting(&shared.header.provenance).map_err(|d| crate::diag::Error::new(format!("{}: this VPL set does not fit this render: {}", shared.path, d.join("; "))))?,
        None => s.clone(),
    };
    let sampler_seed = ctx.sampler.seed;
    let lights = SceneLights::new(ctx.scene, ctx.accel, adopted.strategy);
    let s = &adopted.for_lights(&lights);
    stats.stages.push(t.finish());

    let t = StageTimer::start("vpls");
    let seed = s.vpl_seed(sampler_seed);
    let (vpls, emitter_vpls) = match ctx.vpls {
        Some(shared) => {
            // What remains to refuse: another scene (and, as a check, any generator parameter
            // the adoption left different).
            let d = shared.header.provenance.differences(shared.scene_hash, &s.generator(sampler_seed));
            if !d.is_empty() {
                return Err(crate::diag::Error::new(format!(
                    "{}: this VPL set was not generated for this render: {}",
                    shared.path,
                    d.join("; ")
                )));
            }
            let c = &mut stats.counters;
            c.set(&VPLS_INDIRECT, (shared.set.len() as u64 - shared.header.provenance.emitters) as f64);
            (std::borrow::Cow::Borrowed(&shared.set), shared.header.provenance.emitters as usize)
        }
        None => {
            let g = generate_vpls(ctx.scene, ctx.accel, &lights, s, ctx.sampler.seed)?;
            stats.rays.shadow += g.stats.shadow_rays;
            stats.rays.bounce += g.stats.path_rays;
            let c = &mut stats.counters;
            c.set(&VPLS_INDIRECT, g.stats.count as f64);
            c.set(&VPL_SAMPLES, g.stats.samples as f64);
            c.set(&VPL_GENERATE_SECONDS, g.stats.seconds_generate);
            c.set(&VPL_RADIUS_SECONDS, g.stats.seconds_radius);
            (std::borrow::Cow::Owned(g.set), g.emitters)
        }
    };
    stats.memory.push(("VPL set".into(), vpls.len() as u64 * crate::vpl::VPL_BYTES as u64));
    stats.stages.push(t.finish());
    let c = &mut stats.counters;
    c.set(&VPLS, vpls.len() as f64);
    c.set(&VPLS_EMITTER, emitter_vpls as f64);
    let tp = vpls.total_power();
    c.set(&VPL_POWER, luminance(Rgb::new(tp[0] as f32, tp[1] as f32, tp[2] as f32)) as f64);
    stats.vpl_set = Some(crate::fingerprint::hex(match ctx.vpls {
        Some(shared) => shared.header.body_checksum,
        None => vpls.checksum(),
    }));

    let t = StageTimer::start("shading points");
    let (hits, camera_rays) = CameraHits::generate_views(ctx.scene, ctx.accel, &lights, views, &ctx.sampler);
    stats.rays.camera += camera_rays;
    stats.camera_samples += hits.camera_samples;
    stats.counters.set(&SHADING_POINTS, hits.points.len() as f64);
    stats.counters.set(&VIEWS, views.len() as f64);
    stats.memory.push(("shading points".into(), hits.points.len() as u64 * crate::shading_points::BYTES_PER_POINT));
    stats.memory.push(("other camera samples".into(), hits.others.len() as u64 * crate::shading_points::BYTES_PER_OTHER));
    stats.stages.push(t.finish());
    // Point and spot lights join the VPLs under direct=vpl; `finish` leaves them out.
    let deltas = if s.direct == Direct::Vpl { crate::vpl::delta::delta_lights(&lights) } else { Vec::new() };
    stats.counters.set(&DELTA_LIGHTS, deltas.len() as f64);
    Ok(VplInputs { lights, vpls, hits, seed, emitter_vpls, direct: s.direct, eval: s.eval, deltas })
}

/// Runs `gather` on prepared inputs (stage "shade"). The inputs are left as they are, so
/// several gathers can share them (`compare`): a light tree the gather asks for is built
/// over a copy of the VPLs.
pub fn gather(ctx: &RenderContext, inputs: &VplInputs, g: &dyn Gather, stats: &mut RenderStats) -> Result<Vec<Rgb>> {
    let t = StageTimer::start("shade");
    let tree = g.light_tree().map(|p| timed_tree_build(stats, || LightTree::build(&inputs.vpls, inputs.direct_lights(), p)));
    let l = run_gather(ctx, inputs.eval, &inputs.hits.points, tree.as_ref().map_or(&inputs.vpls, |t| &t.vpls), tree.as_ref(), &inputs.deltas, inputs.seed, g, stats)?;
    stats.stages.push(t.finish());
    Ok(l)
}

/// [`gather`] for a single gather: a light tree it asks for is built in the generated VPL
/// set's own memory ([`LightTree::build_in_place`], the point and spot lights appended as
/// rows and removed again afterwards), which leaves `inputs.vpls` in tree order, so the set
/// is held once. VPLs borrowed from a file are copied as by [`gather`].
pub fn gather_in_place(ctx: &RenderContext, inputs: &mut VplInputs, g: &dyn Gather, stats: &mut RenderStats) -> Result<Vec<Rgb>> {
    let (Some(p), std::borrow::Cow::Owned(set)) = (g.light_tree(), &mut inputs.vpls) else {
        return gather(ctx, inputs, g, stats);
    };
    let t = StageTimer::start("shade");
    let direct = DirectLights { emitters: inputs.emitter_vpls, deltas: &inputs.deltas };
    let tree = timed_tree_build(stats, || LightTree::build_in_place(set, direct, p));
    let l = run_gather(ctx, inputs.eval, &inputs.hits.points, &tree.vpls, Some(&tree), &inputs.deltas, inputs.seed, g, stats);
    let rows = tree.delta_rows().to_vec();
    drop(tree);
    set.remove_rows(&rows);
    stats.stages.push(t.finish());
    l
}

crate::stat!(pub TREE_NODES = "light tree/nodes", Count, "light-tree nodes");
crate::stat!(pub TREE_DEPTH = "light tree/depth", Count, "light-tree depth");
crate::stat!(pub TREE_BYTES = "light tree/bytes", Bytes, "light tree (with its VPL copy if it keeps one, not if built in the VPL set)");
crate::stat!(pub TREE_SECONDS = "light tree/seconds", Seconds, "light-tree build (part of the shade stage)");
crate::stat!(pub TREE_TWO_SIDED = "light tree/two-sided nodes", Count, "light-tree nodes whose VPLs face two opposite ways, each side a lobe of its own");

/// A light-tree build, timed, with its statistics.
fn timed_tree_build<'v>(stats: &mut RenderStats, build: impl FnOnce() -> LightTree<'v>) -> LightTree<'v> {
    let t = std::time::Instant::now();
    let tree = build();
    let s = tree.octree.stats();
    stats.counters.set(&TREE_SECONDS, t.elapsed().as_secs_f64());
    stats.counters.set(&TREE_NODES, s.nodes as f64);
    stats.counters.set(&TREE_DEPTH, s.depth as f64);
    stats.counters.set(&TREE_BYTES, tree.bytes() as f64);
    stats.counters.set(&TREE_TWO_SIDED, tree.two_sided_nodes() as f64);
    stats.memory.push(("light tree".into(), tree.bytes()));
    tree
}

fn run_gather(ctx: &RenderContext, eval: VplEval, points: &ShadingPoints, vpls: &VplSet, light_tree: Option<&LightTree>, deltas: &[DeltaLight], seed: u64, g: &dyn Gather, stats: &mut RenderStats) -> Result<Vec<Rgb>> {
    let gc = GatherContext {
        accel: ctx.accel,
        vpls,
        light_tree,
        deltas,
        points,
        eval,
        seed,
        threads: ctx.threads,
        progress: ctx.progress,
        budget: ctx.budget,
    };
    let l = g.gather(&gc, stats)?;
    assert_eq!(l.len(), points.len(), "a gather returns one radiance per shading point");
    Ok(l)
}

/// Measures `errorpoints`, adds the sampled direct term and splats every camera sample.
pub fn finish(ctx: &RenderContext, s: &VplSettings, inputs: &VplInputs, l: Vec<Rgb>, film: &mut Film, stats: &mut RenderStats) {
    finish_views(ctx, s, inputs, l, std::slice::from_mut(film), stats)
}

/// [`finish`] for several views: each view's samples go to its own film (`films[view]`).
pub fn finish_views(ctx: &RenderContext, s: &VplSettings, inputs: &VplInputs, l: Vec<Rgb>, films: &mut [Film], stats: &mut RenderStats) {
    let exact = (s.error_points > 0).then(|| {
        let (t, cpu) = (std::time::Instant::now(), crate::stats::process_cpu_seconds());
        let e = exact_at_points(ctx.accel, inputs, s.error_points);
        stats.counters.set(&ERROR_SECONDS, t.elapsed().as_secs_f64());
        stats.counters.set(&ERROR_CPU_SECONDS, (crate::stats::process_cpu_seconds() - cpu).max(0.0));
        e
    });
    finish_measured(ctx, s, inputs, l, exact.as_ref(), films, stats)
}

/// [`finish_views`] measured against an exact sum already made (`compare` makes it once for
/// every contender on the same inputs): `stats.error_vs_exact` from `exact` if given.
pub fn finish_measured(ctx: &RenderContext, s: &VplSettings, inputs: &VplInputs, mut l: Vec<Rgb>, exact: Option<&ExactAtPoints>, films: &mut [Film], stats: &mut RenderStats) {
    let t = StageTimer::start("direct");
    let direct = (inputs.direct != Direct::None).then(|| {
        // Lights that VPLs cannot stand for stay sampled under direct=vpl.
        let vpl_mode = inputs.direct == Direct::Vpl;
        let (d, rays) = direct_sampled(ctx, &inputs.lights, &inputs.hits.points, s.direct_samples, inputs.seed, vpl_mode);
        stats.rays.shadow += rays;
        d
    });
    stats.stages.push(t.finish());
    if let Some(e) = exact {
        stats.error_vs_exact = Some(e.errors(&inputs.hits.points, &l, direct.as_deref(), inputs.term()));
    }
    if let Some(d) = direct {
        for (a, b) in l.iter_mut().zip(d) {
            *a += b;
        }
    }
    ctx.progress.inc(inputs.hits.camera_samples);
    inputs.hits.splat_views(films, &l);
}

/// The whole pipeline with one gather.
pub fn render(ctx: &RenderContext, s: &VplSettings, g: &dyn Gather, film: &mut Film, stats: &mut RenderStats) -> Result<()> {
    let mut inputs = prepare(ctx, s, film, stats)?;
    let l = gather_in_place(ctx, &mut inputs, g, stats)?;
    finish(ctx, s, &inputs, l, film, stats);
    Ok(())
}

/// The whole pipeline over several views (`cameras[v]` renders into `films[v]`), with one
/// gather over all their shading points.
pub fn render_views(ctx: &RenderContext, s: &VplSettings, g: &dyn Gather, cameras: &[Camera], films: &mut [Film], stats: &mut RenderStats) -> Result<()> {
    assert_eq!(cameras.len(), films.len(), "one film per view");
    let views: Vec<(&Camera, &Film)> = cameras.iter().zip(films.iter()).collect();
    let mut inputs = prepare_views(ctx, s, &views, stats)?;
    let l = gather_in_place(ctx, &mut inputs, g, stats)?;
    finish_views(ctx, s, &inputs, l, films, stats);
    Ok(())
}

/// The shading points at which `errorpoints` measures: `k` of `n`, one drawn in each of `k`
/// equal strata of the point order (raster order, so they spread over the image), with a
/// fixed seed so that every integrator is measured at the same points. Distinct and sorted.
pub fn error_point_indices(n: usize, k: usize) -> Vec<u32> {
    if k >= n {
        return (0..n as u32).collect();
    }
    let mut r = Rng::new(0xe770_5eed, 0);
    (0..k).map(|j| (((j as f64 + r.f32() as f64) * n as f64 / k as f64) as usize).min(n - 1) as u32).collect()
}

/// The exact VPL sum at the error points of `inputs` ([`error_point_indices`]): what every
/// gather on those inputs is measured against.
pub struct ExactAtPoints {
    pub idx: Vec<u32>,
    /// Luminance of the exact gathered term at each.
    pub exact: Vec<f64>,
    /// Shadow rays it traced (not the integrator's: they go to no ray count).
    pub rays: u64,
}

/// The exact sum at `k` of `inputs`' shading points.
pub fn exact_at_points(accel: &dyn Accel, inputs: &VplInputs, k: usize) -> ExactAtPoints {
    let pts = &inputs.hits.points;
    let idx = error_point_indices(pts.len(), k);
    let exact: Vec<(f64, u64)> = idx
        .par_iter()
        .map(|&i| {
            let (l, rays) = crate::vpl::brute::shade_point(accel, pts, i as usize, &inputs.vpls, &inputs.deltas, inputs.eval);
            (luminance(l) as f64, rays)
        })
        .collect();
    ExactAtPoints { idx, exact: exact.iter().map(|e| e.0).collect(), rays: exact.iter().map(|e| e.1).sum() }
}

impl ExactAtPoints {
    /// The errors of `gathered` (every point's gathered term) at these points: of the term
    /// itself, and of the outgoing radiance (emission + the term + `direct`, the sampled
    /// direct light both sides share). Per-point relative errors of the luminance; a point
    /// darker than 1% of the mean exact luminance is measured against that 1% (its error is
    /// invisible otherwise and would dominate the statistics).
    pub fn errors(&self, pts: &ShadingPoints, gathered: &[Rgb], direct: Option<&[Rgb]>, term: &'static str) -> ErrorVsExact {
        let y = |c: Rgb| luminance(c) as f64;
        let ap: Vec<f64> = self.idx.iter().map(|&i| y(gathered[i as usize])).collect();
        let shared: Vec<f64> = self.idx.iter().map(|&i| y(pts.emitted[i as usize]) + direct.map_or(0.0, |d| y(d[i as usize]))).collect();
        let out = |v: &[f64]| -> Vec<f64> { v.iter().zip(&shared).map(|(a, b)| a + b).collect() };
        let o = relative_errors(&out(&ap), &out(&self.exact), term);
        ErrorVsExact { outgoing: Some(RelErrors { rel_rmse: o.rel_rmse, mean_rel: o.mean_rel, max_rel: o.max_rel }), ..relative_errors(&ap, &self.exact, term) }
    }
}

/// The error figures of `approx` against `exact` (luminances), as [`ExactAtPoints::errors`] defines them.
pub fn relative_errors(approx: &[f64], exact: &[f64], term: &'static str) -> ErrorVsExact {
    let n = exact.len();
    if n == 0 {
        return ErrorVsExact { term, ..Default::default() };
    }
    let (sa, se): (f64, f64) = (approx.iter().sum(), exact.iter().sum());
    let floor = (0.01 * se / n as f64).max(f64::MIN_POSITIVE);
    let mut sq = 0.0;
    let mut max: f64 = 0.0;
    for (a, e) in approx.iter().zip(exact) {
        let r = (a - e) / e.max(floor);
        sq += r * r;
        max = max.max(r.abs());
    }
    let mean_rel = if se > 0.0 { (sa - se) / se } else if sa > 0.0 { f64::INFINITY } else { 0.0 };
    ErrorVsExact { points: n as u64, rel_rmse: (sq / n as f64).sqrt(), mean_rel, max_rel: max, term, outgoing: None }
}

/// Most distant lights that `direct=vpl` evaluates exactly at every shading point (one
/// shadow ray each); with more, they are sampled like the infinite lights.
pub const DELTA_EXACT_MAX: usize = 64;

/// The direct light of the lights the gather does not hold, at every shading point, and the
/// shadow rays traced. With `vpl_mode` false (`direct=sampled`): `n` samples, each a light
/// chosen by the light strategy and one shadow ray (unbiased for Lambertian receivers). With
/// `vpl_mode` (`direct=vpl`) area lights (emitter VPLs) and point and spot lights (light-tree
/// members, [`crate::vpl::delta`]) are left out; distant lights, if at most
/// [`DELTA_EXACT_MAX`], are evaluated exactly (one direction: no noise), the remaining
/// lights (infinite, or distant ones beyond the limit) are sampled `n` times, chosen among
/// themselves by the strategy's weights.
pub fn direct_sampled(
    ctx: &RenderContext,
    lights: &SceneLights,
    pts: &ShadingPoints,
    n: u32,
    seed: u64,
    vpl_mode: bool,
) -> (Vec<Rgb>, u64) {
    let (exact, sampled): (Vec<u32>, Vec<u32>) = if vpl_mode {
        let rest: Vec<u32> = (0..lights.len() as u32).filter(|&i| !lights.is_area(i) && lights.point_or_spot(i).is_none()).collect();
        let deltas = rest.iter().filter(|&&i| lights.is_delta(i)).count();
        if deltas <= DELTA_EXACT_MAX { rest.iter().partition(|&&i| lights.is_delta(i)) } else { (Vec::new(), rest) }
    } else {
        (Vec::new(), Vec::new())
    };
    // direct=vpl: the sampled lights chosen among themselves with the strategy's weights.
    let dist = crate::sampling::Distribution1D::new(&sampled.iter().map(|&i| lights.choose_pmf(i)).collect::<Vec<f32>>());
    let res: Vec<(Rgb, u64)> = (0..pts.len())
        .into_par_iter()
        .with_min_len(64)
        .map(|i| {
            let mut r = Rng::new(seed ^ 0x00d1_2ec7, pts.key[i]);
            let (x, ns, ng, rho) = (pts.position[i], pts.normal[i], pts.ng[i], pts.albedo[i]);
            let mut rays = 0;
            let lit = |ls: &crate::lights::LiSample, rays: &mut u64| -> Option<f32> {
                let cos = ls.wi.dot(ns);
                if cos <= 0.0 || ls.wi.dot(ng) <= 0.0 {
                    return None;
                }
                *rays += 1;
                if ctx.accel.occluded(&ls.shadow_ray(x, ng)) { None } else { Some(cos) }
            };
            let mut exact_sum = Rgb::ZERO;
            for &light in &exact {
                // A delta light's sample does not depend on the random numbers.
                let Some(ls) = lights.sample_li(light, x, crate::geometry::Vec2::ZERO) else { continue };
                if let Some(cos) = lit(&ls, &mut rays) {
                    exact_sum += ls.li * (cos / ls.pdf);
                }
            }
            let mut sum = Rgb::ZERO;
            if !vpl_mode || !sampled.is_empty() {
                for _ in 0..n {
                    let (uc, ul) = (r.f32(), r.v2());
                    let (light, pmf) = if vpl_mode {
                        let (k, pmf, _) = dist.sample_discrete(uc);
                        (sampled[k], pmf)
                    } else {
                        let Some(c) = lights.choose(uc) else { break };
                        c
                    };
                    if !(pmf > 0.0) {
                        continue;
                    }
                    let Some(ls) = lights.sample_li(light, x, ul) else { continue };
                    if let Some(cos) = lit(&ls, &mut rays) {
                        sum += ls.li * (cos / (ls.pdf * pmf));
                    }
                }
            }
            let l = if exact.is_empty() {
                rho * sum * (1.0 / (std::f32::consts::PI * n as f32))
            } else {
                rho * (sum * (1.0 / n as f32) + exact_sum) * (1.0 / std::f32::consts::PI)
            };
            (l, rays)
        })
        .collect();
    let rays = res.iter().map(|r| r.1).sum();
    (res.into_iter().map(|r| r.0).collect(), rays)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn error_points_are_distinct_spread_and_fixed() {
        let a = error_point_indices(1000, 100);
        assert_eq!(a, error_point_indices(1000, 100));
        assert_eq!(a.len(), 100);
        assert!(a.windows(2).all(|w| w[0] < w[1]));
        for (j, &i) in a.iter().enumerate() {
            assert!((i as usize) / 10 == j, "one point per stratum");
        }
        assert_eq!(error_point_indices(5, 10), vec![0, 1, 2, 3, 4]);
        assert!(error_point_indices(0, 10).is_empty());
    }

    #[test]
    fn relative_error_figures() {
        let e = relative_errors(&[1.1, 0.9, 2.0], &[1.0, 1.0, 2.0], "indirect");
        assert_eq!(e.points, 3);
        assert!((e.mean_rel - 0.0).abs() < 1e-12);
        assert!((e.max_rel - 0.1).abs() < 1e-9);
        assert!((e.rel_rmse - (0.02f64 / 3.0).sqrt()).abs() < 1e-9);
        // Identical: all zero. A dark exact point is measured against 1% of the mean.
        let z = relative_errors(&[0.5, 0.0], &[0.5, 0.0], "indirect");
        assert_eq!((z.rel_rmse, z.mean_rel, z.max_rel), (0.0, 0.0, 0.0));
        let d = relative_errors(&[1.0, 0.0025], &[1.0, 0.0], "indirect");
        assert!((d.max_rel - 0.5).abs() < 1e-9, "{d:?}");
        assert!(relative_errors(&[], &[], "indirect").points == 0);
    }
}
