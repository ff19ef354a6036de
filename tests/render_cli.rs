//! The `render` and `integrators` commands end to end (the binary on real scene files).

use std::path::PathBuf;
use std::process::Command;

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_bicluster"))
}

/// The shared Cornell box, or `None` (a skip) without the scene pack.
fn cornell() -> Option<PathBuf> {
    bicluster::testdata::scene("cornell-box/cornell-box.pbrt")
}

#[test]
fn render_writes_exr_png_and_stats() {
    let Some(cornell) = cornell() else { return };
    let dir = tempfile::tempdir().unwrap();
    let exr = dir.path().join("out.exr");
    let stats = dir.path().join("stats.json");
    let out = bin()
        .args([cornell.to_str().unwrap(), "--quick", "--spp", "2", "--png", "--set", "maxdepth=2", "--seed", "7"])
        .arg("--outfile")
        .arg(&exr)
        .arg("--stats")
        .arg(&stats)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{}", err);
    // Every file written is announced.
    assert!(err.contains("out.exr") && err.contains("out.png") && err.contains("stats.json"), "{}", err);
    let img = bicluster::film::Image::read(&exr).unwrap();
    // --quick quarters each axis of the scene's resolution.
    let full = bicluster::scene::load_scene(&cornell, &Default::default()).unwrap().film;
    assert_eq!((img.width as u32, img.height as u32), ((full.xres / 4).max(1), (full.yres / 4).max(1)));
    assert!(img.pixels.iter().all(|p| p.is_finite()) && img.mean()[0] > 0.0);
    let md = bicluster::film::image::read_exr_metadata(&exr).unwrap();
    let get = |k: &str| md.iter().find(|(n, _)| n == k).map(|(_, v)| v.clone());
    assert_eq!(get("bicluster.integrator").as_deref(), Some("path"));
    assert_eq!(get("bicluster.seed").as_deref(), Some("7"));
    assert!(get("bicluster.parameters").unwrap().contains("maxdepth=2"));
    assert!(dir.path().join("out.png").exists());
    let js: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&stats).unwrap()).unwrap();
    assert!(js["rays"]["camera"].as_u64().unwrap() > 0);
    assert_eq!(js["spp"].as_u64(), Some(1), "--quick means 1 sample per pixel");
    let stages: Vec<String> = js["stages"].as_array().unwrap().iter().map(|s| s["stage"].as_str().unwrap().to_string()).collect();
    for s in ["bvh", "preprocess", "render", "output"] {
        assert!(stages.iter().any(|x| x == s), "stage {} missing in {:?}", s, stages);
    }
}

#[test]
fn thread_count_does_not_change_bytes() {
    let Some(cornell) = cornell() else { return };
    let dir = tempfile::tempdir().unwrap();
    let mut files = Vec::new();
    for t in ["1", "2"] {
        let f = dir.path().join(format!("t{}.pfm", t));
        let out = bin()
            .args([cornell.to_str().unwrap(), "--resolution", "40x30", "--spp", "4", "--quiet", "--nthreads", t, "--cropwindow", "0.1", "0.9", "0.2", "1"])
            .arg("--outfile")
            .arg(&f)
            .output()
            .unwrap();
        assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
        files.push(std::fs::read(&f).unwrap());
    }
    assert_eq!(files[0], files[1]);
    // The crop window: x [ceil(4), ceil(36)) = 32 wide, y [ceil(6), 30) = 24 high.
    assert!(files[0].starts_with(b"PF\n32 24\n"));
}

#[test]
fn bad_arguments_fail_with_messages() {
    let dir = tempfile::tempdir().unwrap();
    let missing = bin().arg(dir.path().join("missing.pbrt")).output().unwrap();
    assert_ne!(missing.status.code(), Some(0));
    let Some(cornell) = cornell() else { return };
    let o = dir.path().join("x.exr");
    let run = |extra: &[&str]| {
        let out = bin().arg(&cornell).args(extra).arg("--outfile").arg(&o).arg("--quiet").output().unwrap();
        (out.status.code(), String::from_utf8_lossy(&out.stderr).to_string())
    };
    let (code, err) = run(&["--integrator", "nope"]);
    assert_ne!(code, Some(0));
    assert!(err.contains("path") && err.contains("direct"), "{}", err);
    let (code, err) = run(&["--set", "maxdepth=two"]);
    assert_ne!(code, Some(0));
    assert!(err.contains("maxdepth"), "{}", err);
    let (code, _) = run(&["--cropwindow", "0.5", "0.2", "0", "1"]);
    assert_ne!(code, Some(0));
    let (code, _) = run(&["--spp", "0"]);
    assert_ne!(code, Some(0));
    assert!(!o.exists(), "no image may be written when the render fails");
}

#[test]
fn integrators_lists_parameters() {
    let out = bin().arg("integrators").output().unwrap();
    assert!(out.status.success());
    let s = String::from_utf8_lossy(&out.stdout);
    assert!(s.contains("path") && s.contains("direct") && s.contains("\"integer maxdepth\" (default 5)"), "{}", s);
}
