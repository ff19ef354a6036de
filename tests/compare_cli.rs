//! `bicluster compare` end to end on the bundled `pbrt-scenes/cornell-sphere.pbrt` (no data
//! pack needed): a tiny suite into a temporary folder; every output exists and parses; the
//! contenders share their VPLs and shading points; `vpl` measured against its own exact sum
//! and against a `bicluster render` of the same settings has error 0; resume keeps finished
//! records and redoes a removed one; a bad suite fails with its `file:line:col`.

use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::Command;

fn scene() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("pbrt-scenes/cornell-sphere.pbrt")
}

struct Out {
    code: i32,
    stderr: String,
}

fn bicluster(args: &[&str], dir: &Path) -> Out {
    let o = Command::new(env!("CARGO_BIN_EXE_bicluster")).args(args).current_dir(dir).output().unwrap();
    Out { code: o.status.code().unwrap_or(-1), stderr: String::from_utf8_lossy(&o.stderr).into() }
}

const RES: &str = "24x24";

fn suite_text(reference: &Path, crop_reference: &Path) -> String {
    format!(
        r#"
name = "tiny"
[settings]
resolution = "{RES}"
spp = 1
repetitions = 2
errorpoints = 64
# direct=sampled: one VPL set for vpl, pbgi and bidir (pbgi and bidir default to direct=vpl).
set = ["nvpls=300", "direct=sampled"]
[[scene]]
file = "{scene}"
name = "with-image"
reference = "{reference}"
[[scene]]
file = "{scene}"
name = "with-vpl"
[[scene]]
file = "{scene}"
name = "cropped"
reference = "{crop_reference}"
crop = [0.25, 0.75, 0.5, 1.0]
[[scene]]
file = "{scene}"
name = "cropped-from-full"
reference = "{reference}"
crop = [0.25, 0.75, 0.5, 1.0]
[[contender]]
integrator = "vpl"
[[contender]]
integrator = "pbgi"
[[contender]]
integrator = "bidir"
set = ["epsetilde=0.001"]
[[contender]]
integrator = "path"
set = ["maxdepth=2"]
spp = [1, 2]
[[contender]]
name = "path-eq"
integrator = "path"
set = ["maxdepth=2"]
match_time = "bidir"
[reference]
integrator = "vpl"
[report]
speedup = {{ baseline = "pbgi", contender = "bidir" }}
scaling = true
pareto = {{ targets = [0.05] }}
equal_time = {{ vpl = "bidir", path = "path" }}
"#,
        scene = scene().display(),
        reference = reference.display(),
        crop_reference = crop_reference.display()
    )
}

fn results(out: &Path) -> Value {
    let text = std::fs::read_to_string(out.join("results.json")).expect("results.json");
    serde_json::from_str(&text).expect("results.json parses")
}

fn record<'a>(r: &'a Value, scene: &str, contender: &str, spp: u64) -> &'a Value {
    r["records"]
        .as_array()
        .unwrap()
        .iter()
        .find(|x| x["scene"] == scene && x["contender"] == contender && x["spp"] == spp)
        .unwrap_or_else(|| panic!("no record {} {} {} spp", scene, contender, spp))
}

fn timings(r: &Value) -> Vec<(String, Value)> {
    r["records"].as_array().unwrap().iter().map(|x| (x["key"].as_str().unwrap().to_string(), x["gather_seconds"].clone())).collect()
}

#[test]
fn compare_runs_reports_and_resumes() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    // The reference image: the same vpl render through `render`.
    let reference = dir.join("vpl.pfm");
    let o = bicluster(
        &["render", scene().to_str().unwrap(), "--integrator", "vpl", "--set", "nvpls=300", "--spp", "1", "--resolution", RES, "--quiet", "--outfile", reference.to_str().unwrap()],
        dir,
    );
    assert_eq!(o.code, 0, "{}", o.stderr);
    let crop_reference = dir.join("vpl-crop.pfm");
    let o = bicluster(
        &[
            "render", scene().to_str().unwrap(), "--integrator", "vpl", "--set", "nvpls=300", "--spp", "1", "--resolution", RES, "--quiet",
            "--cropwindow", "0.25", "0.75", "0.5", "1.0", "--outfile", crop_reference.to_str().unwrap(),
        ],
        dir,
    );
    assert_eq!(o.code, 0, "{}", o.stderr);
    let suite = dir.join("tiny.toml");
    std::fs::write(&suite, suite_text(&reference, &crop_reference)).unwrap();
    let out = dir.join("out");
    let o = bicluster(&["compare", suite.to_str().unwrap(), "--out", out.to_str().unwrap()], dir);
    assert_eq!(o.code, 0, "{}", o.stderr);

    let r = results(&out);
    // 4 scenes x (vpl, pbgi, bidir, path 1 spp, path 2 spp, path-eq).
    assert_eq!(r["records"].as_array().unwrap().len(), 24, "{}", o.stderr);
    // A crop window is `render --cropwindow`'s, and that part of the whole frame (checked
    // below: vpl against either reference is exact), with fewer shading points (a quarter
    // of the pixels, plus the filter's margin).
    let (c, w) = (record(&r, "cropped", "vpl", 1), record(&r, "with-image", "vpl", 1));
    let (cp, wp) = (c["shading_points"].as_f64().unwrap(), w["shading_points"].as_f64().unwrap());
    assert!(cp > 0.1 * wp && cp < 0.5 * wp, "{} of {} points", cp, wp);
    let f = record(&r, "cropped-from-full", "vpl", 1);
    assert_eq!(f["shading_points"], c["shading_points"]);
    for scene in ["with-image", "with-vpl", "cropped", "cropped-from-full"] {
        let v = record(&r, scene, "vpl", 1);
        assert_eq!(v["error_vs_exact"]["rel_rmse"].as_f64(), Some(0.0), "vpl against its own exact sum");
        assert_eq!(v["error_vs_exact"]["max_rel"].as_f64(), Some(0.0));
        assert_eq!(v["image_error"]["relmse"].as_f64(), Some(0.0), "{}: vpl against its reference", scene);
        assert_eq!(v["image_error"]["flip"].as_f64(), Some(0.0));
        assert_eq!(v["gather_seconds"].as_array().unwrap().len(), 2);
        let (lo, med, hi) = (v["gather_min"].as_f64().unwrap(), v["gather_median"].as_f64().unwrap(), v["gather_max"].as_f64().unwrap());
        assert!(lo <= med && med <= hi);
        let cpu = v["gather_cpu_seconds"].as_array().unwrap();
        assert_eq!(cpu.len(), 2);
        assert!(cpu.iter().all(|c| c.as_f64().is_some_and(|c| c.is_finite() && c >= 0.0)), "{:?}", cpu);
        for c in ["pbgi", "bidir"] {
            let x = record(&r, scene, c, 1);
            // One set of VPLs and shading points for every VPL contender.
            assert_eq!(x["group"], v["group"]);
            assert_eq!(x["vpls"], v["vpls"]);
            assert_eq!(x["shading_points"], v["shading_points"]);
            assert_eq!(x["setup_seconds"], v["setup_seconds"]);
            let e = x["error_vs_exact"]["rel_rmse"].as_f64().unwrap();
            assert!(e.is_finite() && (0.0..0.5).contains(&e), "{} rel_rmse {}", c, e);
            assert_eq!(x["error_vs_exact"]["points"].as_u64(), Some(64));
        }
        assert!(v["vpls"].as_u64().unwrap() > 100);
        assert!(v["shading_points"].as_u64().unwrap() > 0);
        let p = record(&r, scene, "path", 2);
        assert!(p["error_vs_exact"].is_null());
        if scene != "with-vpl" {
            assert!(p["image_error"]["relmse"].as_f64().unwrap() > 0.0);
        }
        let m = r["records"].as_array().unwrap().iter().find(|x| x["scene"] == scene && x["contender"] == "path-eq").unwrap();
        assert_eq!(m["matched"], "bidir 1 spp");
        assert!(m["spp"].as_u64().unwrap() >= 1);
    }
    // The files every record names, the plots, the reports.
    for x in r["records"].as_array().unwrap() {
        // Renders always; a heatmap and the reference beside it where there is a reference
        // (the path tracer on the scene without an image has none: `[reference]` is a VPL
        // render on the VPL contenders' inputs).
        let with_ref = !x["image_error"].is_null();
        assert_eq!(with_ref, !(x["scene"] == "with-vpl" && x["integrator"] == "path"), "{}", x["key"]);
        let files: &[&str] = if with_ref { &["render_png", "heatmap_png", "reference_png"] } else { &["render_png"] };
        for &f in files {
            let rel = x[f].as_str().unwrap_or_else(|| panic!("{} of {}", f, x["key"]));
            let im = image::open(out.join(rel)).unwrap_or_else(|e| panic!("{}: {}", rel, e));
            assert!(im.width() > 0);
        }
    }
    // The equal-time plots are per frame (scene, size, the VPL contender's spp).
    let eq: Vec<String> = std::fs::read_dir(out.join("plots"))
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n.starts_with("equal-time-with-image-") && n.ends_with("-1spp-relmse.svg"))
        .map(|n| n.trim_end_matches(".svg").to_string())
        .collect();
    assert_eq!(eq.len(), 1, "{:?}", eq);
    for p in ["speedup", "scaling-with-image", "pareto-with-vpl", eq[0].as_str()] {
        let svg = std::fs::read_to_string(out.join(format!("plots/{}.svg", p))).unwrap();
        assert!(svg.starts_with("<svg") || svg.starts_with("<?xml"), "{}", p);
        image::open(out.join(format!("plots/{}.png", p))).unwrap();
    }
    let csv = std::fs::read_to_string(out.join("results.csv")).unwrap();
    let lines: Vec<&str> = csv.lines().collect();
    assert_eq!(lines.len(), 25);
    let cols = lines[0].split(',').count();
    assert!(lines.iter().all(|l| l.split(',').count() == cols), "{}", csv);
    let html = std::fs::read_to_string(out.join("report.html")).unwrap();
    assert!(html.contains("<svg") && html.contains("data:image/png;base64,") && html.contains("class=\"viewer\""));
    assert!(!html.contains("src=\"img/") && !html.contains("src=\"plots/"), "report.html must be self-contained");
    let md = std::fs::read_to_string(out.join("report.md")).unwrap();
    for part in md.split("](").skip(1) {
        let rel = &part[..part.find(')').unwrap()];
        assert!(out.join(rel).is_file(), "report.md links a missing {}", rel);
    }

    // Resume: nothing is redone.
    let before = timings(&r);
    let o = bicluster(&["compare", suite.to_str().unwrap(), "--out", out.to_str().unwrap()], dir);
    assert_eq!(o.code, 0, "{}", o.stderr);
    assert!(o.stderr.contains("kept 24 finished records"), "{}", o.stderr);
    assert_eq!(timings(&results(&out)), before);
    // The kept records' invocation is named in the results and the report, not replaced.
    assert_eq!(results(&out)["earlier_runs"].as_array().map(|a| a.len()), Some(1));
    assert_eq!(results(&out)["earlier_runs"][0]["run"], r["run"]);
    assert_eq!(results(&out)["earlier_runs"][0]["records"], 24);
    assert!(std::fs::read_to_string(out.join("report.md")).unwrap().contains("Resumed: this invocation kept"));

    // An interrupted run: one record missing is the only one redone.
    let mut r2 = results(&out);
    let gone = r2["records"].as_array_mut().unwrap().remove(2);
    std::fs::write(out.join("results.json"), serde_json::to_string(&r2).unwrap()).unwrap();
    let o = bicluster(&["compare", suite.to_str().unwrap(), "--out", out.to_str().unwrap()], dir);
    assert_eq!(o.code, 0, "{}", o.stderr);
    assert!(o.stderr.contains("kept 23 finished records"), "{}", o.stderr);
    assert_eq!(results(&out)["earlier_runs"].as_array().map(|a| a.len()), Some(2));
    let after = timings(&results(&out));
    assert_eq!(after.len(), 24);
    for (k, t) in &after {
        let old = before.iter().find(|b| &b.0 == k).unwrap();
        if k == gone["key"].as_str().unwrap() {
            assert_ne!(&old.1, t, "{} was redone", k);
        } else {
            assert_eq!(&old.1, t, "{} was kept", k);
        }
    }
}

#[test]
fn bad_suites_fail_at_their_location() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    let suite = dir.join("bad.toml");
    let text = suite_text(&scene(), &scene()).replace("reference = ", "#").replace("integrator = \"pbgi\"", "integrator = \"pbgi\"\nset = [\"epsl=-1\"]");
    std::fs::write(&suite, &text).unwrap();
    let o = bicluster(&["compare", suite.to_str().unwrap(), "--out", dir.join("out").to_str().unwrap()], dir);
    assert_eq!(o.code, 1, "{}", o.stderr);
    let line = text.lines().position(|l| l.contains("integrator = \"pbgi\"")).unwrap() + 1;
    assert!(o.stderr.contains(&format!("bad.toml:{}:", line)) && o.stderr.contains("epsl"), "{}", o.stderr);
    assert!(!dir.join("out/results.json").exists());
    // An unreadable results.json is neither overwritten nor taken as empty.
    std::fs::write(&suite, suite_text(&scene(), &scene()).replace("reference = ", "#")).unwrap();
    std::fs::create_dir_all(dir.join("out")).unwrap();
    std::fs::write(dir.join("out/results.json"), "{ not json").unwrap();
    let o = bicluster(&["compare", suite.to_str().unwrap(), "--out", dir.join("out").to_str().unwrap()], dir);
    assert_eq!(o.code, 1, "{}", o.stderr);
    assert!(o.stderr.contains("results.json") && o.stderr.contains("--fresh"), "{}", o.stderr);
    assert_eq!(std::fs::read_to_string(dir.join("out/results.json")).unwrap(), "{ not json");
    std::fs::write(&suite, "[settings]\nspp = \"two\"\n").unwrap();
    let o = bicluster(&["compare", suite.to_str().unwrap()], dir);
    assert_eq!(o.code, 1, "{}", o.stderr);
    assert!(o.stderr.contains("bad.toml:2:7"), "{}", o.stderr);
}

/// Every suite committed under `compare/` reads and checks (its scenes and reference images
/// found, its contenders' parameters known), and so does its `--quick` variant: a suite that
/// no longer loads is found here, not when someone runs it for an hour.
#[test]
fn committed_suites_load() {
    let (Some(_), Some(_)) = (bicluster::testdata::scenes(), bicluster::testdata::references()) else { return };
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("compare");
    let mut suites: Vec<PathBuf> = std::fs::read_dir(&dir).unwrap().map(|e| e.unwrap().path()).filter(|p| p.extension().is_some_and(|x| x == "toml")).collect();
    suites.sort();
    assert!(suites.len() >= 10, "the suites were found ({})", suites.len());
    for s in &suites {
        for quick in [false, true] {
            if let Err(e) = bicluster::compare::suite::Suite::load(s, quick) {
                panic!("{} (quick {quick}): {e}", s.display());
            }
        }
    }
}
