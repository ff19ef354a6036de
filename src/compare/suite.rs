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
//! set = ["nvpls=100000"]       # parameters of every contender, before its own
//! crop = [0.0, 1.0, 0.0, 1.0]  # optional crop window (NDC x0 x1 y0 y1, as --cropwindow)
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
//! [quick]                      # merged over the file with --quick: tables key by key,
//! settings = { resolution = ["64x64"], repetitions = 1 }   # other values replaced
//! ```
//!
//! `${BICLUSTER_SCENES}` and `${BICLUSTER_REFERENCES}` are the environment variables when set
//! (relative to the working directory), else the first `shared/scenes` (`shared/references`)
//! found beside the suite's folder or one of its ancestors (the layout `../shared` beside the
//! clone), else the build's `../shared`. Any other `${VAR}` is the variable (an error if unset).

use crate::diag::{Error, Result};
use serde::Deserialize;
use std::path::{Path, PathBuf};

#[derive(Clone, Debug, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct SuiteFile {
    pub name: Option<String>,
    pub title: Option<String>,
    pub description: Option<String>,
    #[serde(default)]
    pub settings: Settings,
    #[serde(default, rename = "scene")]
    pub scenes: Vec<SceneSpec>,
    #[serde(default, rename = "contender")]
    pub contenders: Vec<ContenderSpec>,
    #[serde(default, rename = "sweep")]
    pub sweeps: Vec<SweepSpec>,
    pub reference: Option<ReferenceSpec>,
    #[serde(default)]
    pub report: ReportSpec,
    /// Overrides merged in by `--quick` (checked only as TOML here).
    pub quick: Option<toml::Table>,
}

/// One number or a list of them.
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

/// Run settings; every field optional so that a scene can override some of them.
#[derive(Clone, Debug, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct Settings {
    pub resolution: Option<OneOrMany<String>>,
    pub spp: Option<OneOrMany<u32>>,
    pub repetitions: Option<u32>,
    pub errorpoints: Option<usize>,
    pub seed: Option<u64>,
    pub threads: Option<usize>,
    #[serde(default)]
    pub set: Vec<String>,
    pub crop: Option<[f32; 4]>,
    pub images: Option<String>,
    pub image_max: Option<usize>,
}

#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SceneSpec {
    pub file: String,
    pub name: Option<String>,
    pub reference: Option<String>,
    // A scene's overrides of [`Settings`].
    pub resolution: Option<OneOrMany<String>>,
    pub spp: Option<OneOrMany<u32>>,
    pub repetitions: Option<u32>,
    pub errorpoints: Option<usize>,
    pub seed: Option<u64>,
    #[serde(default)]
    pub set: Vec<String>,
    pub crop: Option<[f32; 4]>,
}

#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ContenderSpec {
    pub name: Option<String>,
    pub integrator: String,
    #[serde(default)]
    pub set: Vec<String>,
    pub spp: Option<OneOrMany<u32>>,
    pub match_time: Option<String>,
}

#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SweepSpec {
    pub name: Option<String>,
    pub integrator: String,
    #[serde(default)]
    pub set: Vec<String>,
    pub param: String,
    pub values: Vec<toml::Value>,
}

#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ReferenceSpec {
    pub integrator: String,
    #[serde(default)]
    pub set: Vec<String>,
}

#[derive(Clone, Debug, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct ReportSpec {
    pub speedup: Option<SpeedupSpec>,
    #[serde(default)]
    pub scaling: bool,
    pub pareto: Option<ParetoSpec>,
    pub equal_time: Option<EqualTimeSpec>,
}

#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SpeedupSpec {
    pub baseline: String,
    pub contender: String,
}

#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ParetoSpec {
    pub targets: Vec<f64>,
}

#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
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
    pub integrator: &'static crate::integrators::IntegratorInfo,
    /// The contender's own `--set` strings (the suite's and the scene's come first).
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
    pub set: Vec<String>,
    pub crop: Option<[f32; 4]>,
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

/// Merges `over` into `base`: tables key by key (recursively), anything else replaced.
pub fn merge(base: &mut toml::Table, over: &toml::Table) {
    for (k, v) in over {
        match (base.get_mut(k), v) {
            (Some(toml::Value::Table(b)), toml::Value::Table(o)) => merge(b, o),
            _ => {
                base.insert(k.clone(), v.clone());
            }
        }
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
pub fn expand(s: &str, suite_dir: &Path) -> Result<String> {
    let mut out = String::new();
    let mut rest = s;
    while let Some(i) = rest.find("${") {
        out += &rest[..i];
        let after = &rest[i + 2..];
        let j = after.find('}').ok_or_else(|| Error::new(format!("\"{}\": unclosed ${{", s)))?;
        let var = &after[..j];
        let value = match std::env::var(var) {
            Ok(v) if !v.is_empty() => v,
            _ => match var {
                "BICLUSTER_SCENES" => find_shared(suite_dir, "scenes").display().to_string(),
                "BICLUSTER_REFERENCES" => find_shared(suite_dir, "references").display().to_string(),
                _ => return Err(Error::new(format!("\"{}\": environment variable {} is not set", s, var))),
            },
        };
        out += &value;
        rest = &after[j + 1..];
    }
    out += rest;
    Ok(out)
}

fn resolve_path(s: &str, suite_dir: &Path) -> Result<PathBuf> {
    let p = PathBuf::from(expand(s, suite_dir)?);
    Ok(if p.is_absolute() { p } else { suite_dir.join(p) })
}

pub fn parse_resolution(s: &str) -> Result<(u32, u32)> {
    let bad = || Error::new(format!("resolution \"{}\": expected WxH, e.g. 256x256", s));
    let (w, h) = s.split_once(['x', 'X']).ok_or_else(bad)?;
    let w: u32 = w.trim().parse().map_err(|_| bad())?;
    let h: u32 = h.trim().parse().map_err(|_| bad())?;
    if w == 0 || h == 0 || w > 1 << 16 || h > 1 << 16 {
        return Err(bad());
    }
    Ok((w, h))
}

fn value_string(v: &toml::Value) -> String {
    match v {
        toml::Value::String(s) => s.clone(),
        other => other.to_string(),
    }
}

impl Suite {
    /// Reads and checks the suite at `path`; `quick` merges its `[quick]` table first.
    pub fn load(path: &Path, quick: bool) -> Result<Suite> {
        let text = std::fs::read_to_string(path).map_err(|e| Error::new(format!("{}: {}", path.display(), e)))?;
        Self::from_str(&text, path, quick)
    }

    pub fn from_str(text: &str, path: &Path, quick: bool) -> Result<Suite> {
        let at = |e: String| Error::new(format!("{}: {}", path.display(), e));
        let mut table: toml::Table = toml::from_str(text).map_err(|e| at(e.to_string()))?;
        if quick {
            match table.get("quick").cloned() {
                Some(toml::Value::Table(q)) => merge(&mut table, &q),
                Some(_) => return Err(at("[quick] must be a table".into())),
                None => {}
            }
        }
        let file: SuiteFile = toml::Value::Table(table).try_into().map_err(|e: toml::de::Error| at(e.to_string()))?;
        let dir = path.parent().map(Path::to_path_buf).unwrap_or_default();
        let dir = if dir.as_os_str().is_empty() { PathBuf::from(".") } else { dir };
        let name = file
            .name
            .clone()
            .unwrap_or_else(|| path.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_else(|| "suite".into()));
        if name.is_empty() || !name.chars().all(|c| c.is_ascii_alphanumeric() || c == '-' || c == '_') {
            return Err(at(format!("name \"{}\": use letters, digits, '-' and '_'", name)));
        }
        let s = &file.settings;
        let resolutions = |r: &Option<OneOrMany<String>>| -> Result<Vec<(u32, u32)>> {
            r.as_ref().map_or(Ok(vec![(256, 256)]), |r| r.to_vec().iter().map(|s| parse_resolution(s)).collect())
        };
        let images = match s.images.as_deref().unwrap_or("all") {
            "all" => Images::All,
            "none" => Images::None,
            r => {
                let (w, h) = parse_resolution(r).map_err(|e| at(format!("settings.images: {}", e.message)))?;
                Images::Resolution(w, h)
            }
        };
        if file.scenes.is_empty() {
            return Err(at("no [[scene]]".into()));
        }
        let mut scenes = Vec::new();
        for sc in &file.scenes {
            let f = resolve_path(&sc.file, &dir)?;
            let name = sc.name.clone().unwrap_or_else(|| f.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default());
            let o = sc;
            let spp = o.spp.as_ref().or(s.spp.as_ref()).map_or(vec![1], |v| v.to_vec());
            if spp.is_empty() || spp.contains(&0) {
                return Err(at(format!("scene \"{}\": spp must be at least 1", name)));
            }
            let res = resolutions(if o.resolution.is_some() { &o.resolution } else { &s.resolution }).map_err(|e| at(e.message))?;
            if res.is_empty() {
                return Err(at(format!("scene \"{}\": no resolution", name)));
            }
            let crop = o.crop.or(s.crop);
            if let Some(c) = crop {
                if !(c.iter().all(|x| (0.0..=1.0).contains(x)) && c[0] < c[1] && c[2] < c[3]) {
                    return Err(at(format!("scene \"{}\": crop {:?}: need 0 <= x0 < x1 <= 1 and 0 <= y0 < y1 <= 1", name, c)));
                }
            }
            scenes.push(Scene {
                name,
                file: f,
                reference: sc.reference.as_ref().map(|r| resolve_path(r, &dir)).transpose()?,
                resolutions: res,
                spp,
                repetitions: o.repetitions.or(s.repetitions).unwrap_or(1).max(1),
                errorpoints: o.errorpoints.or(s.errorpoints).unwrap_or(4096),
                seed: o.seed.or(s.seed).unwrap_or(0),
                set: s.set.iter().chain(&o.set).cloned().collect(),
                crop,
            });
        }
        let mut names: Vec<&str> = scenes.iter().map(|s| s.name.as_str()).collect();
        names.sort();
        if names.windows(2).any(|w| w[0] == w[1]) {
            return Err(at("two scenes have the same name (give them a name = ...)".into()));
        }

        let mut contenders = Vec::new();
        for c in &file.contenders {
            let info = crate::integrators::lookup(&c.integrator).map_err(|e| at(e.message))?;
            contenders.push(Contender {
                name: c.name.clone().unwrap_or_else(|| info.name.to_string()),
                integrator: info,
                set: c.set.clone(),
                spp: c.spp.as_ref().map(|v| v.to_vec()),
                match_time: c.match_time.clone(),
                swept: None,
            });
        }
        for sw in &file.sweeps {
            let info = crate::integrators::lookup(&sw.integrator).map_err(|e| at(e.message))?;
            let base = sw.name.clone().unwrap_or_else(|| info.name.to_string());
            for v in &sw.values {
                let v = value_string(v);
                let mut set = sw.set.clone();
                set.push(format!("{}={}", sw.param, v));
                contenders.push(Contender {
                    name: format!("{} {}={}", base, sw.param, v),
                    integrator: info,
                    set,
                    spp: None,
                    match_time: None,
                    swept: Some((sw.param.clone(), v)),
                });
            }
        }
        if contenders.is_empty() {
            return Err(at("no [[contender]] or [[sweep]]".into()));
        }
        // The same contender twice (a sweep value equal to a plain contender) is run once.
        let mut seen = std::collections::HashSet::new();
        contenders.retain(|c| seen.insert(c.name.clone()));
        for c in &contenders {
            if let Some(m) = &c.match_time {
                if !contenders.iter().any(|o| &o.name == m && o.match_time.is_none()) {
                    return Err(at(format!("contender \"{}\": match_time \"{}\" names no contender without match_time", c.name, m)));
                }
            }
            // Check every parameter string now, not an hour into the run.
            let mut ps = crate::scene::ParamSet::default();
            for sc in &scenes {
                for st in sc.set.iter().chain(&c.set) {
                    crate::integrators::apply_set(c.integrator, &mut ps, st).map_err(|e| at(format!("contender \"{}\": {}", c.name, e.message)))?;
                }
            }
        }
        let reference = match &file.reference {
            Some(r) => {
                let info = crate::integrators::lookup(&r.integrator).map_err(|e| at(e.message))?;
                if info.vpl_gather.is_none() {
                    return Err(at(format!("[reference] integrator \"{}\" is not a VPL integrator (use a scene's reference image instead)", r.integrator)));
                }
                Some((info.name.to_string(), r.set.clone()))
            }
            None => None,
        };
        let check = |n: &str, what: &str| -> Result<()> {
            if contenders.iter().any(|c| c.name == n) {
                Ok(())
            } else {
                Err(at(format!("[report] {}: no contender named \"{}\"", what, n)))
            }
        };
        if let Some(sp) = &file.report.speedup {
            check(&sp.baseline, "speedup.baseline")?;
            check(&sp.contender, "speedup.contender")?;
        }
        if let Some(et) = &file.report.equal_time {
            check(&et.vpl, "equal_time.vpl")?;
            check(&et.path, "equal_time.path")?;
        }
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
            report: file.report,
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
        file = "/abs/c.pbrt"
        name = "c"
        resolution = ["8x8", "16x16"]
        [[contender]]
        integrator = "pbgi"
        [[sweep]]
        integrator = "bidir"
        param = "epsl"
        values = [0.01, 0.02]
        [quick.settings]
        spp = 1
        [[quick.scene]]
        file = "q.pbrt"
    "#;

    #[test]
    fn parses_expands_and_merges_quick() {
        let s = Suite::from_str(SUITE, Path::new("/x/suite.toml"), false).unwrap();
        assert_eq!(s.scenes.len(), 2);
        assert_eq!(s.scenes[0].file, PathBuf::from("/x/a/b.pbrt"));
        assert_eq!(s.scenes[0].name, "b");
        assert_eq!(s.scenes[0].resolutions, vec![(32, 16)]);
        assert_eq!(s.scenes[1].resolutions, vec![(8, 8), (16, 16)]);
        assert_eq!(s.scenes[0].spp, vec![1, 2]);
        let names: Vec<&str> = s.contenders.iter().map(|c| c.name.as_str()).collect();
        assert_eq!(names, ["pbgi", "bidir epsl=0.01", "bidir epsl=0.02"]);
        assert_eq!(s.contenders[2].set, vec!["epsl=0.02".to_string()]);
        let q = Suite::from_str(SUITE, Path::new("/x/suite.toml"), true).unwrap();
        assert_eq!(q.scenes.len(), 1);
        assert_eq!(q.scenes[0].spp, vec![1]);
        assert_eq!(q.scenes[0].resolutions, vec![(32, 16)]);
    }

    #[test]
    fn errors_name_the_problem() {
        let bad = SUITE.replace("integrator = \"pbgi\"", "integrator = \"pbgi\"\nset = [\"bogus=1\"]");
        let e = Suite::from_str(&bad, Path::new("s.toml"), false).unwrap_err();
        assert!(e.message.contains("bogus"), "{}", e.message);
        let e = Suite::from_str("[[scene]]\nfile='a'\n", Path::new("s.toml"), false).unwrap_err();
        assert!(e.message.contains("no [[contender]]"), "{}", e.message);
        let e = Suite::from_str("colour = 1", Path::new("s.toml"), false).unwrap_err();
        assert!(e.message.contains("colour"), "{}", e.message);
        std::env::set_var("BICLUSTER_TEST_EXPAND", "/e");
        assert_eq!(expand("${BICLUSTER_TEST_EXPAND}/x", Path::new(".")).unwrap(), "/e/x");
        assert!(expand("${BICLUSTER_NOT_SET_ANYWHERE}", Path::new(".")).is_err());
    }
}
