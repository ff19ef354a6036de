//! `bicluster info --json` on every main scene of the shared pack: exit 0, no warnings, and
//! pbrt-v3's "Triangles per triangle mesh" count from scenes.tsv (an exact integer: no tolerance).

use std::process::Command;

fn info(args: &[&str]) -> (i32, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_bicluster")).arg("info").args(args).output().unwrap();
    (out.status.code().unwrap_or(-1), String::from_utf8_lossy(&out.stdout).into_owned(), String::from_utf8_lossy(&out.stderr).into_owned())
}

#[test]
fn mesh_triangles_match_pbrt_v3() {
    let Some(scenes) = bicluster::testdata::scenes() else { return };
    let tsv = std::fs::read_to_string(scenes.join("scenes.tsv")).unwrap();
    let mut n = 0;
    for line in tsv.lines().filter(|l| !l.starts_with('#') && !l.trim().is_empty()) {
        let (file, count) = line.split_once('\t').unwrap();
        let want: u64 = count.trim().parse().unwrap();
        let path = scenes.join(file);
        let (code, stdout, stderr) = info(&["--json", path.to_str().unwrap()]);
        assert_eq!(code, 0, "{}: {}", file, stderr);
        let j: serde_json::Value = serde_json::from_str(&stdout).unwrap_or_else(|e| panic!("{}: {}: {}", file, e, stdout));
        assert_eq!(j["mesh_triangles"].as_u64(), Some(want), "{}", file);
        for key in ["triangles", "instances", "lights"] {
            assert!(j[key].is_u64(), "{}: key {} missing", file, key);
        }
        let stages: Vec<&str> = j["timings"].as_array().unwrap().iter().map(|t| t["stage"].as_str().unwrap()).collect();
        assert_eq!(stages, ["parse", "build", "bvh"]);
        assert!(j["timings"][2]["peak_rss_bytes"].as_u64().unwrap() > 0);
        // `--bvh auto` builds binned only where at most 1% of the triangles are large (San
        // Miguel and the bunny; the shares are in MEASUREMENTS.md).
        // Elsewhere PLOC, over pairs from 100 k triangles on (the conference room).
        let want = if file.contains("sanmiguel") || file.contains("bunny") {
            "binned"
        } else if file.contains("conference") {
            "paired"
        } else {
            "medium"
        };
        assert_eq!(j["bvh_builder"].as_str(), Some(want), "{}", file);
        assert!(j["bvh_nodes"].as_u64().unwrap() > 0, "{}", file);
        // The pack's scenes load in pbrt-v3 without any warning; ours only name the
        // documented material reductions (San Miguel's translucent and plastic).
        for w in j["warnings"].as_array().unwrap() {
            assert!(w.as_str().unwrap().contains("reduced to"), "{}: unexpected warning {}", file, w);
        }
        n += 1;
    }
    assert_eq!(n, 7);
    // Per-scene figures that the README gives besides the mesh triangles.
    let (_, out, _) = info(&["--json", scenes.join("sanmiguel/sanmiguel-staged.pbrt").to_str().unwrap()]);
    let j: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert_eq!(j["instances"].as_u64(), Some(55_263));
    assert_eq!(j["objects"].as_u64(), Some(6));
    let (_, out, _) = info(&["--json", scenes.join("sibenik/sibenik.pbrt").to_str().unwrap()]);
    let j: serde_json::Value = serde_json::from_str(&out).unwrap();
    // 1,041 emissive rose-window triangles + 2 sphere lights.
    assert_eq!(j["lights"].as_u64(), Some(1_043));
}

#[test]
fn strict_and_errors_exit_non_zero() {
    let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/data/scene");
    let (code, _, stderr) = info(&["--strict", &format!("{}/ok/unknown_named_material.pbrt", dir)]);
    assert_ne!(code, 0);
    assert!(stderr.contains("unknown_named_material.pbrt:4:1: error: named material \"never-made\""), "{}", stderr);
    let (code, _, stderr) = info(&[&format!("{}/err/missing_ply.pbrt", dir)]);
    assert_ne!(code, 0);
    assert!(stderr.contains("error: plymesh"), "{}", stderr);
    // Without --strict the same warning leaves exit 0 and is listed in the JSON.
    let (code, out, _) = info(&["--json", &format!("{}/ok/unknown_named_material.pbrt", dir)]);
    assert_eq!(code, 0);
    let j: serde_json::Value = serde_json::from_str(&out).unwrap();
    let w = j["warnings"][0].as_str().unwrap();
    assert!(w.ends_with("unknown_named_material.pbrt:4:1: warning: named material \"never-made\" unknown: the current material stays"), "{}", w);
}
