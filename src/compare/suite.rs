//! A comparison suite: what `bicluster compare SUITE.toml` runs, read from TOML.
//!
//! ```toml
//! name = "table1"              # report folder compare/reports/<name>/ (default: the file stem)
//! title = "..."                # the report's heading (default: the name)
//! description = "..."          # a paragraph at the top of the report (Markdown-free text)
//!
//! [settings]                   # defaults of every scene (a scene may override each key)
//! resolution = ["256x256"]     # "WxH" or a list of them (a scaling study)
//! spp = [2]                    # an integer or a list
//! repetitions = 3              # gathers (renders) per contender, interleaved A B A B ...
//! errorpoints = 4096           # points where VPL contenders are compared with the exact sum (0 = off)
//! seed = 0                     # sampler seed (--seed)
//! threads = 0                  # worker threads (0 = one per core)
//! set = ["nvpls=100000"]       # parameters of every contender whose integrator has them
//!                              # (nvpls goes to vpl, pbgi, bidir, not to path), before its own
//! crop = [0.0, 1.0, 0.0, 1.0]  # optional crop window (NDC x0 x1 y0 y1, as --cropwindow)
//! camera = ["views=4x4", "baseline=0.05"]  # optional camera overrides: views=NxM, baseline,
//!                              # convergence (as render's --views, --baseline, --convergence),
//!                              # lensradius, focaldistance (pbrt-v3's thin lens)
//! images = "all"               # renders the report shows: "all", "none" or one "WxH"
//! image_max = 512              # renders wider or taller are box-filtered down for the report
//!
//! [[scene]]
//! file = "${BICLUSTER_SCENES}/sibenik/sibenik.pbrt"   # relative to this file, or absolute
//! name = "sibenik"             # default: the file's stem
//! reference = "${BICLUSTER_REFERENCES}/sibenik/d2.pfm" # optional reference image
//! set = ["lightsamples=2"]     # optional: parameters of every contender on this scene
//! # and any [settings] key (resolution, spp, crop, errorpoints, ...)
//!
//! [[contender]]
//! name = "pbgi"                # default: the integrator's name
//! integrator = "pbgi"
//! set = ["epsl=0.01"]          # --set strings, after the suite's and the scene's
//! spp = [1, 2, 4]              # optional: its own spp list (a path tracer's ladder)
//! match_time = "bidir"         # optional: spp chosen so its time matches that contender's
//!
//! [[sweep]]                    # one contender per value: "<name> <param>=<value>"
//! name = "bidir"
//! integrator = "bidir"
//! set = ["epsetilde=0.0001"]
//! param = "epsl"
//! values = [0.005, 0.01, 0.02]
//!
//! [reference]                  # optional: a reference image rendered on the same VPLs and
//! integrator = "vpl"           # shading points (only VPL integrators), for relMSE and FLIP
//! set = []
//!
//! [report]                     # optional analyses (see compare::report)
//! speedup = { baseline = "pbgi", contender = "bidir" }
//! scaling = true
//! pareto = { targets = [0.01, 0.02, 0.05] }
//! equal_time = { vpl = "bidir", path = "path" }
//!
//! [quick]                      # used with --quick: its settings replace [settings]' key
//! settings = { resolution = ["64x64"], repetitions = 1 }   # by key, any other key
//!                              # ([[quick.scene]], [[quick.contender]], ...) replaces the file's
//! ```
//!
//! `${BICLUSTER_SCENES}` and `${BICLUSTER_REFERENCES}` are the environment variables when set
//! (relative to the working directory), else the first `shared/scenes` (`shared/references`)
//! found beside the suite's folder or one of its ancestors (the layout `../shared` beside the
//! clone), else the build's `../shared`. Any other `${VAR}` is the variable (an error if unset).

use crate::diag::{Error, FileLoc, Result};
use crate::film::parse_resolution;
use crate::integrators::IntegratorInfo;
use serde::Deserialize;
use std::ops::Range;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use toml::Spanned;

/// The file as written. Values that are checked after parsing keep their span, so that
/// every error points at `file:line:col`.
#[derive(Clone, Debug, Deserialize, Default)]
#[serde(deny_unknown_fields)]
struct SuiteFile {
    name: Option<Spanned<String>>,
    title: Option<String>,
    description: Option<String>,
    settings: Option<Settings>,
    #[serde(rename = "scene")]
    scenes: Option<Vec<SceneSpec>>,
    #[serde(rename = "contender")]
    contenders: Option<Vec<ContenderSpec>>,
    #[serde(rename = "sweep")]
    sweeps: Option<Vec<SweepSpec>>,
    reference: Option<ReferenceSpec>,
    report: Option<ReportFile>,
    /// Overrides merged in by `--quick`: `settings` key by key, every other key replaced.
    quick: Option<Spanned<Box<SuiteFile>>>,
}

/// One value or a list of them.
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(untagged)]
pub enum OneOrMany<T> {
    One(T),
    Many(Vec<T>),
}

impl<T: Clone> OneOrMany<T> {
    pub fn to_vec(&self) -> Vec<T> {
        match self {
            OneOrMany::One(v) => vec![v.clone()],
            OneOrMany::Many(v) => v.clone(),
        }
    }
}

/// Run settings, in `[settings]` and (all but the report's) in each `[[scene]]`.
#[derive(Clone, Debug, Deserialize, Default)]
#[serde(deny_unknown_fields)]
struct Settings {
    resolution: Option<Spanned<OneOrMany<String>>>,
    spp: Option<Spanned<OneOrMany<u32>>>,
    repetitions: Option<Spanned<u32>>,
    errorpoints: Option<usize>,
    seed: Option<u64>,
    threads: Option<usize>,
    set: Option<Vec<Spanned<String>>>,
    crop: Option<Spanned<[f32; 4]>>,
    camera: Option<Vec<Spanned<String>>>,
    images: Option<Spanned<String>>,
    image_max: Option<usize>,
}

impl Settings {
    /// `over`'s keys replace ours.
    fn merge(&mut self, over: &Settings) {
        macro_rules! take {
            ($($f:ident),*) => {$(if over.$f.is_some() { self.$f = over.$f.clone(); })*};
        }
        take!(resolution, spp, repetitions, errorpoints, seed, threads, set, crop, camera, images, image_max);
    }
}

#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct SceneSpec {
    file: Spanned<String>,
    name: Option<Spanned<String>>,
    reference: Option<Spanned<String>>,
    resolution: Option<Spanned<OneOrMany<String>>>,
    spp: Option<Spanned<OneOrMany<u32>>>,
    repetitions: Option<Spanned<u32>>,
    errorpoints: Option<usize>,
    seed: Option<u64>,
    set: Option<Vec<Spanned<String>>>,
    crop: Option<Spanned<[f32; 4]>>,
    camera: Option<Vec<Spanned<String>>>,
}

#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct ContenderSpec {
    name: Option<Spanned<String>>,
    integrator: Spanned<String>,
    #[serde(default)]
    set: Vec<Spanned<String>>,
    spp: Option<Spanned<OneOrMany<u32>>>,
    match_time: Option<Spanned<String>>,
}

#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct SweepSpec {
    name: Option<Spanned<String>>,
    integrator: Spanned<String>,
    #[serde(default)]
    set: Vec<Spanned<String>>,
    param: Spanned<String>,
    values: Spanned<Vec<toml::Value>>,
}

#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct ReferenceSpec {
    integrator: Spanned<String>,
    #[serde(default)]
    set: Vec<Spanned<String>>,
}

#[derive(Clone, Debug, Deserialize, Default)]
#[serde(deny_unknown_fields)]
struct ReportFile {
    speedup: Option<Spanned<PairFile>>,
    #[serde(default)]
    scaling: bool,
    pareto: Option<ParetoSpec>,
    equal_time: Option<Spanned<EqualTimeFile>>,
}

#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct PairFile {
    baseline: String,
    contender: String,
}

#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct EqualTimeFile {
    vpl: String,
    path: String,
}

/// The analyses of the report (see `compare::report`).
#[derive(Clone, Debug, Default)]
pub struct ReportSpec {
    pub speedup: Option<SpeedupSpec>,
    pub scaling: bool,
    pub pareto: Option<ParetoSpec>,
    pub equal_time: Option<EqualTimeSpec>,
}

#[derive(Clone, Debug)]
pub struct SpeedupSpec {
    pub baseline: String,
    pub contender: String,
}

#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ParetoSpec {
    pub targets: Vec<f64>,
}

#[derive(Clone, Debug)]
pub struct EqualTimeSpec {
    /// The VPL contender.
    pub vpl: String,
    /// The path tracer's ladder contender (its spp list).
    pub path: String,
}

/// What the report shows of the renders.
#[derive(Clone, Debug, PartialEq)]
pub enum Images {
    All,
    None,
    Resolution(u32, u32),
}

/// One contender, resolved.
#[derive(Clone, Debug)]
pub struct Contender {
    pub name: String,
    pub integrator: &'static IntegratorInfo,
    /// The contender's own `--set` strings (the suite's and the scene's that apply come first).
    pub set: Vec<String>,
    pub spp: Option<Vec<u32>>,
    pub match_time: Option<String>,
    /// For sweeps: the swept parameter and its value.
    pub swept: Option<(String, String)>,
}

/// One scene, resolved: every setting filled in.
#[derive(Clone, Debug)]
pub struct Scene {
    pub name: String,
    pub file: PathBuf,
    pub reference: Option<PathBuf>,
    pub resolutions: Vec<(u32, u32)>,
    pub spp: Vec<u32>,
    pub repetitions: u32,
    pub errorpoints: usize,
    pub seed: u64,
    /// The suite's then the scene's `--set` strings; each goes to the contenders whose
    /// integrator has the parameter ([`applies`]).
    pub set: Vec<String>,
    pub crop: Option<[f32; 4]>,
    /// Camera overrides ([`CameraOverride`]), the scene's replacing the suite's.
    pub camera: Vec<CameraOverride>,
}

/// One `camera = [...]` entry of a suite.
#[derive(Clone, Debug, PartialEq)]
pub enum CameraOverride {
    Views(u32, u32),
    Baseline(f32),
    Convergence(f32),
    LensRadius(f32),
    FocalDistance(f32),
}

impl CameraOverride {
    pub fn parse(s: &str) -> std::result::Result<CameraOverride, String> {
        let (k, v) = s.split_once('=').ok_or_else(|| format!("camera \"{}\": expected NAME=VALUE", s))?;
        let (k, v) = (k.trim(), v.trim());
        let num = || -> std::result::Result<f32, String> {
            match v.parse::<f32>() {
                Ok(x) if x.is_finite() && x >= 0.0 => Ok(x),
                _ => Err(format!("camera \"{}\": {} must be a number >= 0", s, k)),
            }
        };
        Ok(match k {
            "views" => {
                let (c, r) = parse_resolution(v).map_err(|_| format!("camera \"{}\": views=NxM (columns x rows), e.g. views=4x4", s))?;
                if c > 64 || r > 64 {
                    return Err(format!("camera \"{}\": at most 64 views per axis", s));
                }
                CameraOverride::Views(c, r)
            }
            "baseline" => CameraOverride::Baseline(num()?),
            "convergence" => CameraOverride::Convergence(num()?),
            "lensradius" => CameraOverride::LensRadius(num()?),
            "focaldistance" => CameraOverride::FocalDistance(num()?),
            _ => return Err(format!("camera \"{}\": unknown (views, baseline, convergence, lensradius, focaldistance)", s)),
        })
    }

    /// Applies the overrides to a loaded scene's camera, in order (views needs a baseline
    /// among them or in the scene).
    pub fn apply(list: &[CameraOverride], cam: &mut crate::scene::CameraDesc) -> std::result::Result<(), String> {
        use crate::scene::{MultiView, MultiViewKind};
        let mut views = None;
        let mut baseline = None;
        let mut convergence = None;
        for o in list {
            match *o {
                CameraOverride::Views(c, r) => views = Some((c, r)),
                CameraOverride::Baseline(b) => baseline = Some(b),
                CameraOverride::Convergence(d) => convergence = Some(d),
                CameraOverride::LensRadius(r) => cam.lens_radius = r,
                CameraOverride::FocalDistance(f) => cam.focal_distance = f,
            }
        }
        if let Some((cols, rows)) = views {
            cam.multiview = if cols * rows == 1 {
                None
            } else {
                let spacing = baseline.or(cam.multiview.map(|m| m.spacing)).ok_or("camera: views=NxM needs baseline=B")?;
                let conv = cam.multiview.and_then(|m| m.convergence).or((cam.lens_radius > 0.0).then_some(cam.focal_distance));
                Some(MultiView { kind: MultiViewKind::LightField, cols, rows, spacing, convergence: conv })
            };
        }
        if let Some(mv) = &mut cam.multiview {
            if let Some(b) = baseline {
                mv.spacing = b;
            }
            if let Some(d) = convergence {
                mv.convergence = Some(d);
            }
        }
        Ok(())
    }
}

impl Scene {
    /// This scene's shared parameters that `info` takes, then `own`.
    pub fn parameters(&self, info: &IntegratorInfo, own: &[String]) -> Vec<String> {
        self.set.iter().filter(|s| applies(info, s)).chain(own).cloned().collect()
    }
}

/// A suite, resolved and checked.
#[derive(Clone, Debug)]
pub struct Suite {
    pub name: String,
    pub title: String,
    pub description: String,
    pub path: PathBuf,
    pub quick: bool,
    pub threads: usize,
    pub images: Images,
    pub image_max: usize,
    pub scenes: Vec<Scene>,
    pub contenders: Vec<Contender>,
    pub reference: Option<(String, Vec<String>)>,
    pub report: ReportSpec,
}

/// Whether the `--set` string `set` names a parameter of `info` (a suite's or a scene's
/// parameters go only to the integrators that have them: `nvpls` is not the path tracer's).
pub fn applies(info: &IntegratorInfo, set: &str) -> bool {
    let lhs = set.split_once('=').map_or(set, |p| p.0);
    match lhs.split_whitespace().last() {
        Some(name) => info.params().any(|p| p.name == name),
        None => false,
    }
}

fn find_shared(suite_dir: &Path, what: &str) -> PathBuf {
    let abs = suite_dir.canonicalize().unwrap_or_else(|_| suite_dir.to_path_buf());
    for a in abs.ancestors() {
        let p = a.join("shared").join(what);
        if p.is_dir() {
            return p;
        }
    }
    PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../shared")).join(what)
}

/// Expands `${VAR}` in `s` (see the module documentation).
pub fn expand(s: &str, suite_dir: &Path) -> std::result::Result<String, String> {
    let mut out = String::new();
    let mut rest = s;
    while let Some(i) = rest.find("${") {
        out += &rest[..i];
        let after = &rest[i + 2..];
        let j = after.find('}').ok_or_else(|| format!("\"{}\": unclosed ${{", s))?;
        let var = &after[..j];
        let value = match std::env::var(var) {
            Ok(v) if !v.is_empty() => v,
            _ => match var {
                "BICLUSTER_SCENES" => find_shared(suite_dir, "scenes").display().to_string(),
                "BICLUSTER_REFERENCES" => find_shared(suite_dir, "references").display().to_string(),
                _ => return Err(format!("\"{}\": environment variable {} is not set", s, var)),
            },
        };
        out += &value;
        rest = &after[j + 1..];
    }
    out += rest;
    Ok(out)
}

fn value_string(v: &toml::Value) -> String {
    match v {
        toml::Value::String(s) => s.clone(),
        other => other.to_string(),
    }
}

/// The suite's text, for locating its spans.
struct Src<'a> {
    file: Arc<str>,
    text: &'a str,
    dir: PathBuf,
}

impl Src<'_> {
    fn loc(&self, span: Range<usize>) -> FileLoc {
        let at = span.start.min(self.text.len());
        let before = &self.text[..at];
        let line = before.matches('\n').count() as u32 + 1;
        let col = before.rsplit('\n').next().map_or(0, |l| l.chars().count()) as u32 + 1;
        FileLoc::new(self.file.clone(), line, col)
    }
    fn err<T>(&self, span: Range<usize>, msg: impl Into<String>) -> Result<T> {
        Err(Error::at(&self.loc(span), msg))
    }
    /// An error without a span of its own: at the file's start.
    fn whole<T>(&self, msg: impl Into<String>) -> Result<T> {
        self.err(0..0, msg)
    }
    fn path(&self, s: &Spanned<String>) -> Result<PathBuf> {
        let p = PathBuf::from(expand(s.get_ref(), &self.dir).or_else(|m| self.err(s.span(), m))?);
        Ok(if p.is_absolute() { p } else { self.dir.join(p) })
    }
    fn integrator(&self, s: &Spanned<String>) -> Result<&'static IntegratorInfo> {
        crate::integrators::lookup(s.get_ref()).or_else(|e| self.err(s.span(), e.message))
    }
}

fn spp_list(src: &Src, v: &Spanned<OneOrMany<u32>>) -> Result<Vec<u32>> {
    let l = v.get_ref().to_vec();
    if l.is_empty() || l.contains(&0) {
        return src.err(v.span(), "spp must be at least 1");
    }
    Ok(l)
}

impl Suite {
    /// Reads and checks the suite at `path`; `quick` merges its `[quick]` table first.
    pub fn load(path: &Path, quick: bool) -> Result<Suite> {
        let text = std::fs::read_to_string(path).map_err(|e| Error::new(format!("{}: {}", path.display(), e)))?;
        Self::from_str(&text, path, quick)
    }

    pub fn from_str(text: &str, path: &Path, quick: bool) -> Result<Suite> {
        let dir = path.parent().map(Path::to_path_buf).unwrap_or_default();
        let dir = if dir.as_os_str().is_empty() { PathBuf::from(".") } else { dir };
        let src = Src { file: Arc::from(path.display().to_string()), text, dir };
        let mut file: SuiteFile = match toml::from_str(text) {
            Ok(f) => f,
            Err(e) => return src.err(e.span().unwrap_or(0..0), e.message().trim().to_string()),
        };
        if let Some(q) = file.quick.take() {
            let q = q.into_inner();
            if q.quick.is_some() {
                return src.err(q.quick.as_ref().map_or(0..0, |x| x.span()), "[quick] inside [quick]");
            }
            if quick {
                let q = *q;
                if let Some(s) = &q.settings {
                    file.settings.get_or_insert_with(Settings::default).merge(s);
                }
                macro_rules! replace {
                    ($($f:ident),*) => {$(if q.$f.is_some() { file.$f = q.$f; })*};
                }
                replace!(name, title, description, scenes, contenders, sweeps, reference, report);
            }
        }
        let name = match &file.name {
            Some(n) => {
                let v = n.get_ref();
                if v.is_empty() || !v.chars().all(|c| c.is_ascii_alphanumeric() || c == '-' || c == '_') {
                    return src.err(n.span(), format!("name \"{}\": use letters, digits, '-' and '_'", v));
                }
                v.clone()
            }
            None => path.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_else(|| "suite".into()),
        };
        let s = file.settings.clone().unwrap_or_default();
        let resolutions = |r: &Spanned<OneOrMany<String>>| -> Result<Vec<(u32, u32)>> {
            let l: Vec<(u32, u32)> = r.get_ref().to_vec().iter().map(|x| parse_resolution(x).map_err(|m| format!("resolution {m}"))).collect::<std::result::Result<_, _>>().or_else(|m| src.err(r.span(), m))?;
            if l.is_empty() {
                return src.err(r.span(), "no resolution");
            }
            Ok(l)
        };
        let images = match &s.images {
            None => Images::All,
            Some(i) => match i.get_ref().as_str() {
                "all" => Images::All,
                "none" => Images::None,
                r => {
                    let (w, h) = parse_resolution(r).or_else(|m| src.err(i.span(), format!("images: \"all\", \"none\" or WxH: {}", m)))?;
                    Images::Resolution(w, h)
                }
            },
        };
        let crop_ok = |c: &Spanned<[f32; 4]>| -> Result<[f32; 4]> {
            let v = *c.get_ref();
            if !(v.iter().all(|x| (0.0..=1.0).contains(x)) && v[0] < v[1] && v[2] < v[3]) {
                return src.err(c.span(), format!("crop {:?}: need 0 <= x0 < x1 <= 1 and 0 <= y0 < y1 <= 1", v));
            }
            Ok(v)
        };
        let scene_specs = match &file.scenes {
            Some(v) if !v.is_empty() => v.clone(),
            _ => return src.whole("no [[scene]]"),
        };
        let mut scenes = Vec::new();
        let mut all_sets: Vec<&Spanned<String>> = s.set.iter().flatten().collect();
        for sc in &scene_specs {
            let f = src.path(&sc.file)?;
            if !f.is_file() {
                return src.err(sc.file.span(), format!("scene file {} not found", f.display()));
            }
            let name = match &sc.name {
                Some(n) => n.get_ref().clone(),
                None => f.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default(),
            };
            if scenes.iter().any(|x: &Scene| x.name == name) {
                let span = sc.name.as_ref().map_or(sc.file.span(), |n| n.span());
                return src.err(span, format!("a second scene named \"{}\" (give it a name = ...)", name));
            }
            let spp = match sc.spp.as_ref().or(s.spp.as_ref()) {
                Some(v) => spp_list(&src, v)?,
                None => vec![1],
            };
            let res = match sc.resolution.as_ref().or(s.resolution.as_ref()) {
                Some(r) => resolutions(r)?,
                None => vec![(256, 256)],
            };
            let crop = sc.crop.as_ref().or(s.crop.as_ref()).map(crop_ok).transpose()?;
            let camera = sc
                .camera
                .as_ref()
                .or(s.camera.as_ref())
                .into_iter()
                .flatten()
                .map(|c| CameraOverride::parse(c.get_ref()).or_else(|m| src.err(c.span(), m)))
                .collect::<Result<Vec<_>>>()?;
            let reference = match &sc.reference {
                Some(r) => {
                    let p = src.path(r)?;
                    if !p.is_file() {
                        return src.err(r.span(), format!("reference image {} not found", p.display()));
                    }
                    Some(p)
                }
                None => None,
            };
            let repetitions = match sc.repetitions.as_ref().or(s.repetitions.as_ref()) {
                Some(r) if *r.get_ref() == 0 => return src.err(r.span(), "repetitions must be at least 1"),
                Some(r) => *r.get_ref(),
                None => 1,
            };
            all_sets.extend(sc.set.iter().flatten());
            scenes.push(Scene {
                name,
                file: f,
                reference,
                resolutions: res,
                spp,
                repetitions,
                errorpoints: sc.errorpoints.or(s.errorpoints).unwrap_or(4096),
                seed: sc.seed.or(s.seed).unwrap_or(0),
                set: s.set.iter().flatten().chain(sc.set.iter().flatten()).map(|x| x.get_ref().clone()).collect(),
                crop,
                camera,
            });
        }

        // Each `--set` string is checked against its integrator now, not an hour into the run.
        let check_set = |info: &'static IntegratorInfo, st: &Spanned<String>| -> Result<()> {
            let mut ps = crate::scene::ParamSet::default();
            crate::integrators::apply_set(info, &mut ps, st.get_ref()).or_else(|e| src.err(st.span(), e.message))
        };
        let mut contenders: Vec<(Contender, Range<usize>)> = Vec::new();
        for c in file.contenders.iter().flatten() {
            let info = src.integrator(&c.integrator)?;
            for st in &c.set {
                check_set(info, st)?;
            }
            let span = c.name.as_ref().map_or(c.integrator.span(), |n| n.span());
            contenders.push((
                Contender {
                    name: c.name.as_ref().map_or_else(|| info.name.to_string(), |n| n.get_ref().clone()),
                    integrator: info,
                    set: c.set.iter().map(|x| x.get_ref().clone()).collect(),
                    spp: c.spp.as_ref().map(|v| spp_list(&src, v)).transpose()?,
                    match_time: c.match_time.as_ref().map(|m| m.get_ref().clone()),
                    swept: None,
                },
                span,
            ));
        }
        for sw in file.sweeps.iter().flatten() {
            let info = src.integrator(&sw.integrator)?;
            for st in &sw.set {
                check_set(info, st)?;
            }
            if sw.values.get_ref().is_empty() {
                return src.err(sw.values.span(), "no values to sweep");
            }
            let base = sw.name.as_ref().map_or_else(|| info.name.to_string(), |n| n.get_ref().clone());
            for v in sw.values.get_ref() {
                let v = value_string(v);
                let one = format!("{}={}", sw.param.get_ref(), v);
                check_set(info, &Spanned::new(sw.values.span(), one.clone())).or_else(|e| src.err(sw.param.span(), e.message))?;
                let mut set: Vec<String> = sw.set.iter().map(|x| x.get_ref().clone()).collect();
                set.push(one);
                contenders.push((
                    Contender {
                        name: format!("{} {}={}", base, sw.param.get_ref(), v),
                        integrator: info,
                        set,
                        spp: None,
                        match_time: None,
                        swept: Some((sw.param.get_ref().clone(), v)),
                    },
                    sw.values.span(),
                ));
            }
        }
        if contenders.is_empty() {
            return src.whole("no [[contender]] or [[sweep]]");
        }
        // A sweep value equal to a plain contender's name is the same contender: run once.
        let mut seen = std::collections::HashSet::new();
        contenders.retain(|c| seen.insert(c.0.name.clone()));
        for (c, span) in &contenders {
            if let Some(m) = &c.match_time {
                if c.integrator.vpl_gather.is_some() {
                    return src.err(span.clone(), format!("contender \"{}\": match_time is for per-sample integrators (path, direct), whose spp sets their time", c.name));
                }
                if !contenders.iter().any(|o| &o.0.name == m && o.0.match_time.is_none()) {
                    return src.err(span.clone(), format!("contender \"{}\": match_time \"{}\" names no contender without match_time", c.name, m));
                }
            }
        }
        let reference = match &file.reference {
            Some(r) => {
                let info = src.integrator(&r.integrator)?;
                if info.vpl_gather.is_none() {
                    return src.err(r.integrator.span(), format!("integrator \"{}\" is not a VPL integrator (for an image, give a scene's reference = \"file\")", info.name));
                }
                for st in &r.set {
                    check_set(info, st)?;
                }
                Some((info.name.to_string(), r.set.iter().map(|x| x.get_ref().clone()).collect()))
            }
            None => None,
        };
        // The suite's and scenes' parameters must each reach some contender.
        for st in all_sets {
            let takers: Vec<&'static IntegratorInfo> = contenders.iter().map(|c| c.0.integrator).filter(|i| applies(i, st.get_ref())).collect();
            match takers.first() {
                Some(info) => check_set(info, st)?,
                None => {
                    check_set(contenders[0].0.integrator, st)?;
                    return src.err(st.span(), format!("\"{}\": no contender's integrator has this parameter", st.get_ref()));
                }
            }
        }
        // Values out of range are the integrators' to find: create each contender once per
        // scene with everything it will be given.
        for (c, span) in &contenders {
            for sc in &scenes {
                let mut ps = crate::scene::ParamSet::default();
                for st in sc.parameters(c.integrator, &c.set) {
                    crate::integrators::apply_set(c.integrator, &mut ps, &st).or_else(|e| src.err(span.clone(), e.message))?;
                }
                (c.integrator.create)(&ps, &mut crate::diag::Diagnostics::new(false))
                    .or_else(|e| src.err(span.clone(), format!("contender \"{}\" on scene \"{}\": {}", c.name, sc.name, e.message)))?;
            }
        }
        let contenders: Vec<Contender> = contenders.into_iter().map(|c| c.0).collect();
        let rf = file.report.clone().unwrap_or_default();
        let named = |n: &str| contenders.iter().any(|c| c.name == n);
        let speedup = match &rf.speedup {
            Some(p) => {
                for n in [&p.get_ref().baseline, &p.get_ref().contender] {
                    if !named(n) {
                        return src.err(p.span(), format!("speedup: no contender named \"{}\"", n));
                    }
                }
                Some(SpeedupSpec { baseline: p.get_ref().baseline.clone(), contender: p.get_ref().contender.clone() })
            }
            None => None,
        };
        let equal_time = match &rf.equal_time {
            Some(p) => {
                for n in [&p.get_ref().vpl, &p.get_ref().path] {
                    if !named(n) {
                        return src.err(p.span(), format!("equal_time: no contender named \"{}\"", n));
                    }
                }
                Some(EqualTimeSpec { vpl: p.get_ref().vpl.clone(), path: p.get_ref().path.clone() })
            }
            None => None,
        };
        Ok(Suite {
            title: file.title.clone().unwrap_or_else(|| name.clone()),
            description: file.description.clone().unwrap_or_default(),
            name,
            path: path.to_path_buf(),
            quick,
            threads: s.threads.unwrap_or(0),
            images,
            image_max: s.image_max.unwrap_or(512).max(16),
            scenes,
            contenders,
            reference,
            report: ReportSpec { speedup, scaling: rf.scaling, pareto: rf.pareto.clone(), equal_time },
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const SUITE: &str = r#"
        name = "t"
        [settings]
        resolution = "32x16"
        spp = [1, 2]
        set = ["nvpls=100"]
        [[scene]]
        file = "a/b.pbrt"
        [[scene]]
        file = "c.pbrt"
        name = "c"
        resolution = ["8x8", "16x16"]
        [[contender]]
        integrator = "pbgi"
        [[contender]]
        integrator = "path"
        set = ["maxdepth=2"]
        [[sweep]]
        integrator = "bidir"
        param = "epsl"
        values = [0.01, 0.02]
        [quick.settings]
        spp = 1
        [[quick.scene]]
        file = "c.pbrt"
    "#;

    fn dir() -> tempfile::TempDir {
        let d = tempfile::tempdir().unwrap();
        std::fs::create_dir(d.path().join("a")).unwrap();
        for f in ["a/b.pbrt", "c.pbrt"] {
            std::fs::write(d.path().join(f), "").unwrap();
        }
        d
    }

    #[test]
    fn parses_expands_and_merges_quick() {
        let d = dir();
        let path = d.path().join("suite.toml");
        let s = Suite::from_str(SUITE, &path, false).unwrap();
        assert_eq!(s.scenes.len(), 2);
        assert_eq!(s.scenes[0].file, d.path().join("a/b.pbrt"));
        assert_eq!(s.scenes[0].name, "b");
        assert_eq!(s.scenes[0].resolutions, vec![(32, 16)]);
        assert_eq!(s.scenes[1].resolutions, vec![(8, 8), (16, 16)]);
        assert_eq!(s.scenes[0].spp, vec![1, 2]);
        let names: Vec<&str> = s.contenders.iter().map(|c| c.name.as_str()).collect();
        assert_eq!(names, ["pbgi", "path", "bidir epsl=0.01", "bidir epsl=0.02"]);
        assert_eq!(s.contenders[3].set, vec!["epsl=0.02".to_string()]);
        // The suite's nvpls goes to the VPL integrators only.
        assert_eq!(s.scenes[0].parameters(s.contenders[0].integrator, &s.contenders[0].set), vec!["nvpls=100".to_string()]);
        assert_eq!(s.scenes[0].parameters(s.contenders[1].integrator, &s.contenders[1].set), vec!["maxdepth=2".to_string()]);
        let q = Suite::from_str(SUITE, &path, true).unwrap();
        assert_eq!(q.scenes.len(), 1);
        assert_eq!(q.scenes[0].spp, vec![1]);
        assert_eq!(q.scenes[0].resolutions, vec![(32, 16)]);
    }

    /// Every error names the file, line and column of what is wrong.
    #[test]
    fn errors_are_located() {
        let d = dir();
        let path = d.path().join("s.toml");
        let at = |text: &str| {
            let e = Suite::from_str(text, &path, false).unwrap_err();
            let loc = e.loc.clone().expect("located");
            assert_eq!(&*loc.file, path.display().to_string());
            (loc.line, loc.col, e.message)
        };
        let bad = SUITE.replace("integrator = \"pbgi\"", "integrator = \"pbgi\"\n        set = [\"bogus=1\"]");
        let (l, c, m) = at(&bad);
        assert!(m.contains("bogus"), "{}", m);
        assert_eq!((l, c), (15, 16));
        let (l, _, m) = at(&SUITE.replace("\"pbgi\"", "\"pbgj\""));
        assert!(m.contains("pbgj"), "{}", m);
        assert_eq!(l, 14);
        let (l, c, m) = at("colour = 1\n");
        assert!(m.contains("colour"), "{}", m);
        assert_eq!((l, c), (1, 1));
        let (l, _, m) = at(&SUITE.replace("\"32x16\"", "\"32by16\""));
        assert!(m.contains("32by16"), "{}", m);
        assert_eq!(l, 4);
        let (l, _, m) = at(&SUITE.replace("\"a/b.pbrt\"", "\"a/missing.pbrt\""));
        assert!(m.contains("not found"), "{}", m);
        assert_eq!(l, 8);
        let (l, _, m) = at(&SUITE.replace("spp = [1, 2]", "spp = [1, 0]"));
        assert!(m.contains("at least 1"), "{}", m);
        assert_eq!(l, 5);
        let (l, _, m) = at(&SUITE.replace("nvpls=100", "nopes=100"));
        assert!(m.contains("nopes"), "{}", m);
        assert_eq!(l, 6);
        let (_, _, m) = at("[[scene]]\nfile='c.pbrt'\n");
        assert!(m.contains("no [[contender]]"), "{}", m);
        let (l, _, m) = at(&SUITE.replace("values = [0.01, 0.02]", "values = [0.01, -2.0]"));
        assert!(m.contains("epsl"), "{}", m);
        assert_eq!(l, 21);
        std::env::set_var("BICLUSTER_TEST_EXPAND", "/e");
        assert_eq!(expand("${BICLUSTER_TEST_EXPAND}/x", Path::new(".")).unwrap(), "/e/x");
        assert!(expand("${BICLUSTER_NOT_SET_ANYWHERE}", Path::new(".")).is_err());
    }
}
