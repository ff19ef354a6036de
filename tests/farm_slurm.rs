//! farm/slurm/ on a real (single-node) Slurm: starts munge, slurmctld and slurmd from
//! Debian's packages (`farm/slurm/testcluster.sh`), submits a 4-tile pbgi frame of the
//! shared Cornell box with `farm/slurm/submit.sh` (VPL job, a 4-task array after it, the merge
//! after the array), waits for it with a bounded timeout, and compares the merged frame with
//! a single-process render bit for bit. Every daemon it started is stopped, pass or fail.
//!
//! Where Slurm cannot start (not root, packages missing, ports taken), the test fails with
//! the reason under `BICLUSTER_REQUIRE_DATA=1` (CI, whose `.ci/run` installs the packages)
//! and is skipped with the reason otherwise.

use bicluster::film::Image;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Instant;

fn slurm_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("farm").join("slurm")
}

/// Stops the test cluster when the test ends, however it ends.
struct Cluster {
    dir: PathBuf,
}

impl Drop for Cluster {
    fn drop(&mut self) {
        let _ = Command::new(slurm_dir().join("testcluster.sh")).arg("stop").arg(&self.dir).status();
    }
}

fn skip_or_fail(why: &str) {
    if bicluster::testdata::require_data() {
        panic!("Slurm cannot start here and BICLUSTER_REQUIRE_DATA is set: {why}");
    }
    let _ = std::io::stderr().write_all(format!("skipped: Slurm cannot start here: {why} [slurm_job_array_frame_equals_single_render]\n").as_bytes());
}

#[test]
fn slurm_job_array_frame_equals_single_render() {
    let Some(scene) = bicluster::testdata::scene("cornell-box/cornell-box.pbrt") else { return };
    let start = Instant::now();
    let work = tempfile::tempdir().unwrap();
    let cdir = work.path().join("cluster");
    let out = Command::new(slurm_dir().join("testcluster.sh")).arg("start").arg(&cdir).output().unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr).to_string();
    let _cluster = Cluster { dir: cdir.clone() };
    match out.status.code() {
        Some(0) => {}
        Some(3) => return skip_or_fail(stderr.trim()),
        _ => panic!("testcluster.sh start failed ({}):\n{stderr}", out.status),
    }
    let conf = cdir.join("slurm.conf");
    let started = start.elapsed().as_secs_f64();

    let bin = env!("CARGO_BIN_EXE_bicluster");
    let frame = work.path().join("frame.exr");
    // 48x48 at 2 spp over 3000 VPLs: seconds per tile, and every tile's samples reach
    // across its edges through the triangle filter.
    let params = ["--set", "nvpls=3000", "--seed", "7", "--spp", "2", "--resolution", "48x48"];
    let submit = Command::new(slurm_dir().join("submit.sh"))
        .env("SLURM_CONF", &conf)
        .args(["--tiles", "4", "--integrator", "pbgi", "--wait", "90", "--bicluster", bin, "--out"])
        .arg(&frame)
        .args(params)
        .arg(&scene)
        .output()
        .unwrap();
    let log = format!("{}{}", String::from_utf8_lossy(&submit.stdout), String::from_utf8_lossy(&submit.stderr));
    assert!(submit.status.success(), "the Slurm frame failed:\n{log}");
    let farm_seconds = start.elapsed().as_secs_f64() - started;

    // Two threads here, one in each Slurm task (no --cpus): the frame may not depend on either.
    let single = work.path().join("single.exr");
    let r = Command::new(bin)
        .arg(&scene)
        .args(["--integrator", "pbgi", "--quiet", "--nthreads", "2", "--outfile"])
        .arg(&single)
        .args(params)
        .output()
        .unwrap();
    assert!(r.status.success(), "single render failed:\n{}", String::from_utf8_lossy(&r.stderr));
    let (a, b) = (Image::read(&frame).unwrap(), Image::read(&single).unwrap());
    assert_eq!((a.width, a.height), (48, 48));
    assert!(b.mean()[0] > 0.0, "the single render is black");
    let differ = a.pixels.iter().zip(&b.pixels).filter(|(x, y)| x.to_array().map(f32::to_bits) != y.to_array().map(f32::to_bits)).count();
    assert_eq!(differ, 0, "{differ} pixels of the Slurm frame differ from the single render\n{log}");
    // Each tile ran as its own array task, after the VPL job.
    let logs: Vec<String> = std::fs::read_dir(work.path().join("frame.farm/logs")).unwrap().map(|e| e.unwrap().file_name().to_string_lossy().into_owned()).collect();
    assert_eq!(logs.iter().filter(|n| n.starts_with("tile-")).count(), 4, "{logs:?}");
    assert_eq!(logs.iter().filter(|n| n.starts_with("vpls-")).count(), 1, "{logs:?}");
    eprintln!("slurm: cluster up in {started:.1} s, frame submitted and done in {farm_seconds:.1} s");
}
