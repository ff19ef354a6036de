//! Repeated warnings are reported once, with a count and the first location
//! (`diag::group_repeats`): what "one kind" means, and the 10,000-curve hair scene through
//! the library (at several thread counts) and through `bicluster info` and `render`, with and
//! without `--strict`. The scene is generated into a temporary directory.

use bicluster::diag::{group_repeats, Diagnostics, FileLoc, Warning};
use bicluster::scene::{load_scene, LoadOptions};
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::Arc;

const CURVES: usize = 10_000;
/// The lines before the first curve in `hair_scene` (its first `Shape "curve"` is on the next).
const HEADER_LINES: usize = 7;

fn at(line: u32) -> Option<FileLoc> {
    Some(FileLoc::new(Arc::from("s.pbrt"), line, 1))
}

/// A small scene with `CURVES` curve shapes between two triangles (pbrt-v3's hair scenes are
/// made of such lines), written to `dir/hair.pbrt`.
fn hair_scene(dir: &Path) -> PathBuf {
    let mut s = String::from(
        "Film \"image\" \"integer xresolution\" [8] \"integer yresolution\" [8]\n\
         Sampler \"random\" \"integer pixelsamples\" [1]\n\
         Camera \"perspective\"\n\
         WorldBegin\n\
         LightSource \"point\" \"rgb I\" [1 1 1]\n\
         Translate 0 0 5\n\
         Shape \"trianglemesh\" \"integer indices\" [0 1 2] \"point P\" [0 0 0 1 0 0 0 1 0]\n",
    );
    assert_eq!(s.lines().count(), HEADER_LINES);
    for i in 0..CURVES {
        let x = i as f32 * 1e-3;
        s.push_str(&format!(
            "Shape \"curve\" \"point P\" [{x} 0 0 {x} 0.3 0 {x} 0.6 0 {x} 1 0] \"float width\" [0.01] \"string type\" \"flat\"\n"
        ));
    }
    s.push_str("Shape \"trianglemesh\" \"integer indices\" [0 1 2] \"point P\" [0 0 1 1 0 1 0 1 1]\nWorldEnd\n");
    let p = dir.join("hair.pbrt");
    std::fs::write(&p, s).unwrap();
    p
}

fn first_curve_loc(scene: &Path) -> String {
    format!("{}:{}:1", scene.display(), HEADER_LINES + 1)
}

fn bin(args: &[&str]) -> (Option<i32>, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_bicluster")).args(args).output().unwrap();
    (out.status.code(), String::from_utf8_lossy(&out.stdout).into_owned(), String::from_utf8_lossy(&out.stderr).into_owned())
}

fn warning_lines(stderr: &str) -> Vec<&str> {
    stderr.lines().filter(|l| l.contains("warning:")).collect()
}

#[test]
fn one_kind_is_the_message_or_an_explicit_key() {
    let mut d = Diagnostics::new(false);
    // The same message at three places: one kind, reported at the first.
    for line in [3, 7, 9] {
        d.warn(at(line).as_ref(), "shape \"curve\" not supported, skipped").unwrap();
    }
    // Messages that differ by a name are different kinds...
    d.warn(at(4).as_ref(), "named material \"a\" unknown: the current material stays").unwrap();
    d.warn(at(5).as_ref(), "named material \"b\" unknown: the current material stays").unwrap();
    d.warn(at(6).as_ref(), "named material \"a\" unknown: the current material stays").unwrap();
    // ...unless the call site says they are one (counts that vary, not what is wrong).
    d.warn_kind(at(8).as_ref(), "trianglemesh: N count", "trianglemesh: 3 \"N\"s for 4 vertices: discarding them").unwrap();
    d.warn_kind(at(10).as_ref(), "trianglemesh: N count", "trianglemesh: 5 \"N\"s for 9 vertices: discarding them").unwrap();
    // A key never merges with a message that happens to equal it; unlocated warnings group too.
    d.warn(at(11).as_ref(), "trianglemesh: N count").unwrap();
    d.warn(None, "no WorldBegin: the scene is empty").unwrap();
    d.warn(None, "no WorldBegin: the scene is empty").unwrap();
    assert_eq!(d.warnings.len(), 11, "every occurrence is kept; grouping is for reporting");
    let got: Vec<String> = d.grouped().iter().map(|r| r.to_string()).collect();
    assert_eq!(
        got,
        [
            "s.pbrt:3:1: warning: shape \"curve\" not supported, skipped (and 2 more like it)",
            "s.pbrt:4:1: warning: named material \"a\" unknown: the current material stays (and 1 more like it)",
            "s.pbrt:5:1: warning: named material \"b\" unknown: the current material stays",
            "s.pbrt:8:1: warning: trianglemesh: 3 \"N\"s for 4 vertices: discarding them (and 1 more like it)",
            "s.pbrt:11:1: warning: trianglemesh: N count",
            "warning: no WorldBegin: the scene is empty (and 1 more like it)",
        ]
    );
    let counts: Vec<usize> = d.grouped().iter().map(|r| r.count).collect();
    assert_eq!(counts, [3, 2, 1, 2, 1, 2]);
    // Under --strict the first warning of any kind is the error, as before.
    let mut s = Diagnostics::new(true);
    let e = s.warn_kind(at(8).as_ref(), "trianglemesh: N count", "trianglemesh: 3 \"N\"s for 4 vertices").unwrap_err();
    assert_eq!(e.message, "trianglemesh: 3 \"N\"s for 4 vertices");
    assert!(s.warnings.is_empty());
}

#[test]
fn counts_print_with_thousands_separators() {
    let w = Warning::new(at(1), "x");
    let many = vec![w; 1_234_568];
    let g = group_repeats(&many);
    assert_eq!(g.len(), 1);
    assert_eq!(g[0].to_string(), "s.pbrt:1:1: warning: x (and 1,234,567 more like it)");
    for (n, more) in [(2, "1"), (1000, "999"), (1001, "1,000"), (10_000, "9,999"), (1_000_001, "1,000,000")] {
        assert_eq!(group_repeats(&many[..n])[0].to_string(), format!("s.pbrt:1:1: warning: x (and {} more like it)", more));
    }
    assert!(group_repeats(&[]).is_empty());
}

/// The shapes are created in parallel, each with its own warnings, and merged in file order:
/// the grouped report is the same at any thread count and names the first curve.
#[test]
fn hair_scene_groups_to_one_warning_at_any_thread_count() {
    let dir = tempfile::tempdir().unwrap();
    let scene = hair_scene(dir.path());
    let mut reports = Vec::new();
    for threads in [1, 2, 3] {
        let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
        let s = pool.install(|| load_scene(&scene, &LoadOptions::default()).unwrap());
        assert_eq!(s.warnings.len(), CURVES);
        assert_eq!(s.meshes.len(), 2, "the triangles either side of the curves are kept");
        let g: Vec<(String, usize)> = group_repeats(&s.warnings).iter().map(|r| (r.to_string(), r.count)).collect();
        reports.push(g);
    }
    assert_eq!(reports[0], reports[1]);
    assert_eq!(reports[0], reports[2]);
    let want = format!("{}: warning: shape \"curve\" not supported, skipped (and 9,999 more like it)", first_curve_loc(&scene));
    assert_eq!(reports[0], [(want, CURVES)]);
}

#[test]
fn info_prints_one_line_for_ten_thousand_curves() {
    let dir = tempfile::tempdir().unwrap();
    let scene = hair_scene(dir.path());
    let path = scene.to_str().unwrap();
    let want = format!("{}: warning: shape \"curve\" not supported, skipped (and 9,999 more like it)", first_curve_loc(&scene));

    let (code, stdout, stderr) = bin(&["info", path]);
    assert_eq!(code, Some(0), "{}", stderr);
    assert_eq!(warning_lines(&stderr), [want.as_str()], "{}", stderr);
    assert!(stdout.contains("warnings       10000 (1 kind)"), "{}", stdout);

    // JSON: the deduplicated list and the total.
    let (code, stdout, stderr) = bin(&["info", "--json", path]);
    assert_eq!(code, Some(0), "{}", stderr);
    assert!(warning_lines(&stderr).is_empty(), "{}", stderr);
    let j: serde_json::Value = serde_json::from_str(&stdout).unwrap();
    assert_eq!(j["warnings"], serde_json::json!([want]));
    assert_eq!(j["warnings_total"].as_u64(), Some(CURVES as u64));

    // --strict: the first curve is the error, nothing else is reported.
    let (code, _, stderr) = bin(&["info", "--strict", path]);
    assert_ne!(code, Some(0));
    let errors: Vec<&str> = stderr.lines().filter(|l| l.contains("error:")).collect();
    assert_eq!(errors, [format!("{}: error: shape \"curve\" not supported, skipped", first_curve_loc(&scene)).as_str()], "{}", stderr);
    assert!(warning_lines(&stderr).is_empty(), "{}", stderr);
}

#[test]
fn render_prints_one_line_for_ten_thousand_curves() {
    let dir = tempfile::tempdir().unwrap();
    let scene = hair_scene(dir.path());
    let out = dir.path().join("hair.pfm");
    let args = |strict: bool| {
        let mut a = vec![scene.to_str().unwrap(), "--spp", "1", "--quiet", "--outfile", out.to_str().unwrap()];
        if strict {
            a.push("--strict");
        }
        a.into_iter().map(String::from).collect::<Vec<_>>()
    };
    let run = |strict: bool| {
        let a = args(strict);
        bin(&a.iter().map(String::as_str).collect::<Vec<_>>())
    };
    let (code, _, stderr) = run(false);
    assert_eq!(code, Some(0), "{}", stderr);
    let want = format!("{}: warning: shape \"curve\" not supported, skipped (and 9,999 more like it)", first_curve_loc(&scene));
    assert_eq!(warning_lines(&stderr), [want.as_str()], "{}", stderr);
    assert!(out.exists());
    std::fs::remove_file(&out).unwrap();
    let (code, _, stderr) = run(true);
    assert_ne!(code, Some(0));
    assert!(stderr.starts_with(&format!("{}: error: shape \"curve\" not supported", first_curve_loc(&scene))), "{}", stderr);
    assert!(!out.exists(), "no image under --strict");
}
