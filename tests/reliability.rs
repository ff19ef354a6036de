//! Reliability (issue 38): readers bounded by their input and the memory budget, outputs
//! checked before the work and written whole, a full disk, interrupts (a render, a suite and
//! its resume), every fuzz finding as a regression. Self-contained: the scenes are the bundled
//! `pbrt-scenes/` and files written here.

use bicluster::memory::MemoryBudget;
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::Duration;

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_bicluster"))
}

fn bundled(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("pbrt-scenes").join(name)
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// Files in `dir` (names), sorted.
fn files(dir: &Path) -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(dir).unwrap().flatten().map(|e| e.file_name().to_string_lossy().into_owned()).collect();
    v.sort();
    v
}

/// A budget nothing fits in: every claim is refused by it, before any allocation.
fn tiny() -> MemoryBudget {
    MemoryBudget::flag(1)
}

// ---------------------------------------------------------------------------------------
// Allocation bounded by the input (item 2): one test per reader and claim.

fn ply_bytes(vertices: u64, faces: u64, body: usize) -> Vec<u8> {
    let mut b = format!(
        "ply\nformat binary_little_endian 1.0\nelement vertex {vertices}\nproperty float x\nproperty float y\nproperty float z\nelement face {faces}\nproperty list uchar int vertex_indices\nend_header\n"
    )
    .into_bytes();
    b.resize(b.len() + body, 0);
    b
}

#[test]
fn ply_counts_are_checked_against_the_bytes_and_the_budget() {
    use bicluster::scene::shapes::ply_mesh_from_bytes;
    let e = ply_mesh_from_bytes(&ply_bytes(1 << 31, 1, 200), "lie.ply", &MemoryBudget::unlimited()).unwrap_err();
    assert!(e.contains("more data than the file holds"), "{e}");
    // Counts the bytes could hold, but the budget cannot.
    let e = ply_mesh_from_bytes(&ply_bytes(1000, 10, 1000 * 12 + 10 * 13), "big.ply", &tiny()).unwrap_err();
    assert!(e.contains("1000 vertices and 10 faces") && e.contains("--max-memory"), "{e}");
}

/// A PNG whose header claims `w` x `h` (its IDAT a bare zlib header): only the header is real.
fn png_header(w: u32, h: u32) -> Vec<u8> {
    let mut v = b"\x89PNG\r\n\x1a\n".to_vec();
    let mut ihdr = b"IHDR".to_vec();
    ihdr.extend_from_slice(&w.to_be_bytes());
    ihdr.extend_from_slice(&h.to_be_bytes());
    ihdr.extend_from_slice(&[8, 2, 0, 0, 0]);
    v.extend_from_slice(&13u32.to_be_bytes());
    v.extend_from_slice(&ihdr);
    v.extend_from_slice(&crc32(&ihdr).to_be_bytes());
    let idat = b"IDAT\x78\x9c";
    v.extend_from_slice(&2u32.to_be_bytes());
    v.extend_from_slice(idat);
    v.extend_from_slice(&crc32(idat).to_be_bytes());
    v.extend_from_slice(&0u32.to_be_bytes());
    v.extend_from_slice(b"IEND");
    v.extend_from_slice(&crc32(b"IEND").to_be_bytes());
    v
}

fn crc32(b: &[u8]) -> u32 {
    let mut c = !0u32;
    for &x in b {
        c ^= x as u32;
        for _ in 0..8 {
            c = if c & 1 != 0 { 0xedb8_8320 ^ (c >> 1) } else { c >> 1 };
        }
    }
    !c
}

#[test]
fn image_sizes_are_checked_in_every_format() {
    use bicluster::scene::TexImage;
    let none = MemoryBudget::unlimited();
    // PNG: 65,536² pixels in 57 bytes.
    let e = TexImage::decode(&png_header(65536, 65536), "png", &none).unwrap_err();
    assert!(e.contains("65536x65536"), "{e}");
    // ... and a plausible size over the budget.
    let e = TexImage::decode(&png_header(64, 64), "png", &tiny()).unwrap_err();
    assert!(e.contains("64x64") && e.contains("--max-memory"), "{e}");
    // PFM: the pixels must be there, and fit.
    let e = TexImage::decode(b"PF\n100000 100000\n-1\n\0\0\0\0", "pfm", &none).unwrap_err();
    assert!(e.contains("expected"), "{e}");
    let mut pfm = b"PF\n4 4\n-1\n".to_vec();
    pfm.resize(pfm.len() + 4 * 4 * 12, 0);
    let e = TexImage::decode(&pfm, "pfm", &tiny()).unwrap_err();
    assert!(e.contains("4x4") && e.contains("--max-memory"), "{e}");
    // TGA: an uncompressed 30000² claim in an 18-byte header.
    let mut tga = vec![0u8, 0, 2, 0, 0, 0, 0, 0, 0, 0, 0, 0];
    tga.extend_from_slice(&30000u16.to_le_bytes());
    tga.extend_from_slice(&30000u16.to_le_bytes());
    tga.extend_from_slice(&[24, 0]);
    let e = TexImage::decode(&tga, "tga", &none).unwrap_err();
    assert!(e.contains("30000x30000"), "{e}");
    // EXR: a real file read under a budget it does not fit.
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("a.exr");
    bicluster::film::Image::new(32, 16).write(&p, &vec![]).unwrap();
    let bytes = std::fs::read(&p).unwrap();
    assert!(TexImage::decode(&bytes, "exr", &none).is_ok());
    let e = TexImage::decode(&bytes, "exr", &tiny()).unwrap_err();
    assert!(e.contains("32x16") && e.contains("--max-memory"), "{e}");
    // JPEG: 12x65285 pixels from 1166 bytes (2017x) took the texture fuzzer past its timeout
    // on the loaded machine; such a claim is now refused as corrupt (over 1100x).
    let jpeg = std::fs::read(Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/fuzz/texture/timeout-jpeg-12x65285-in-1166-bytes")).unwrap();
    let e = TexImage::decode(&jpeg[1..], "jpg", &none).unwrap_err();
    assert!(e.contains("12x65285") && e.contains("corrupt or truncated"), "{e}");
    // HDR: a 20000² claim with no pixels.
    let e = TexImage::decode(b"#?RADIANCE\nFORMAT=32-bit_rle_rgbe\n\n-Y 20000 +X 20000\n", "hdr", &none).unwrap_err();
    assert!(e.contains("20000x20000"), "{e}");
}

#[test]
fn a_scene_texture_refusal_names_the_file_and_the_claim() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("huge.png"), png_header(65536, 65536)).unwrap();
    let scene = dir.path().join("s.pbrt");
    std::fs::write(
        &scene,
        "WorldBegin\nTexture \"t\" \"spectrum\" \"imagemap\" \"string filename\" \"huge.png\"\nMaterial \"matte\" \"texture Kd\" \"t\"\nShape \"sphere\"\nWorldEnd\n",
    )
    .unwrap();
    let o = bin().arg("info").arg(&scene).output().unwrap();
    let e = stderr(&o);
    assert!(!o.status.success());
    assert!(e.contains("s.pbrt:2:") && e.contains("huge.png") && e.contains("65536x65536"), "{e}");
}

#[test]
fn a_vpl_file_count_is_checked_against_the_bytes_and_the_budget() {
    use bicluster::vpl::{Provenance, Vpl, VplSet};
    let mut set = VplSet::default();
    for i in 0..10 {
        set.push(Vpl { position: bicluster::geometry::Vec3::splat(i as f32), normal: bicluster::geometry::Vec3::Y, power: bicluster::geometry::Rgb::ONE, radius: 0.0, area: 1.0 });
    }
    let prov = Provenance { scene_hash: 1, generator: vec![("nvpls".into(), "10".into())], emitters: 0 };
    let mut bytes = Vec::new();
    set.write_to(&mut bytes, &prov).unwrap();
    assert_eq!(VplSet::read_within(&mut &bytes[..], &MemoryBudget::unlimited()).unwrap().1.len(), 10);
    let e = VplSet::read_within(&mut &bytes[..], &tiny()).unwrap_err();
    assert!(e.message.contains("10 VPLs") && e.message.contains("--max-memory"), "{}", e.message);
    let e = VplSet::read_within(&mut &bytes[..bytes.len() - 44], &MemoryBudget::unlimited()).unwrap_err();
    assert!(e.message.contains("truncated"), "{}", e.message);
}

#[test]
fn a_tile_window_is_checked_against_its_pixels_before_they_are_decoded() {
    use bicluster::cli::render::meta;
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("t.exr");
    let md = vec![(meta::PIXEL_WINDOW.to_string(), "0 4000 0 4000".to_string())];
    bicluster::film::Image::new(8, 8).write(&p, &md).unwrap();
    let Err(e) = bicluster::cli::merge::read_tile(&p) else { panic!("a window of another size is refused") };
    assert!(e.message.contains("8x8") && e.message.contains("4000x4000") && e.message.contains("t.exr"), "{}", e.message);
    let bytes = std::fs::read(&p).unwrap();
    let Err(e) = bicluster::cli::merge::parse_tile(&bytes, &p, &tiny()) else { panic!("over the budget") };
    assert!(e.message.contains("--max-memory"), "{}", e.message);
}

#[test]
fn a_trianglemesh_index_list_is_checked_against_its_points() {
    let dir = tempfile::tempdir().unwrap();
    let scene = dir.path().join("m.pbrt");
    std::fs::write(&scene, "WorldBegin\nShape \"trianglemesh\" \"integer indices\" [0 1 4000000000]\n  \"point P\" [0 0 0 1 0 0 0 1 0]\nWorldEnd\n").unwrap();
    let o = bin().arg("info").arg(&scene).output().unwrap();
    assert!(!o.status.success());
    assert!(stderr(&o).contains("m.pbrt:2:"), "{}", stderr(&o));
}

// ---------------------------------------------------------------------------------------
// Output checked before the work, written whole (item 3).

#[test]
fn outputs_are_checked_before_the_scene_is_read() {
    let dir = tempfile::tempdir().unwrap();
    // The scene cannot be parsed: an output error proves the output was checked first.
    let scene = dir.path().join("broken.pbrt");
    std::fs::write(&scene, "WorldBegin\nShape \"sphere\" \"float radius\" [ oops\n").unwrap();
    let missing = dir.path().join("missing/x.exr");
    for (args, want) in [
        (vec!["--outfile".to_string(), missing.display().to_string()], "does not exist"),
        (vec!["--outfile".to_string(), dir.path().join("x.tif").display().to_string()], "unsupported image extension"),
        (vec!["--stats".to_string(), missing.with_extension("json").display().to_string()], "does not exist"),
    ] {
        let o = bin().arg("render").arg(&scene).args(&args).output().unwrap();
        let e = stderr(&o);
        assert!(!o.status.success() && e.contains(want) && !e.contains("broken.pbrt:"), "{args:?}: {e}");
    }
    let o = bin().arg("vpls").arg(&scene).arg("--out").arg(&missing).output().unwrap();
    assert!(!o.status.success() && stderr(&o).contains("does not exist"), "{}", stderr(&o));
    std::fs::write(dir.path().join("file"), "").unwrap();
    let suite = dir.path().join("s.toml");
    std::fs::write(&suite, format!("[[scene]]\nfile = \"{}\"\n[[contender]]\nintegrator = \"path\"\n", bundled("cornell-sphere.pbrt").display())).unwrap();
    let o = bin().arg("compare").arg(&suite).arg("--out").arg(dir.path().join("file/out")).output().unwrap();
    assert!(!o.status.success() && stderr(&o).contains("file/out"), "{}", stderr(&o));
    assert!(!dir.path().join("missing").exists());
}

/// A tmpfs of `kib` KiB mounted at a new directory, unmounted on drop.
struct SmallDisk(tempfile::TempDir);

impl SmallDisk {
    fn mount(kib: u32) -> Result<SmallDisk, String> {
        let d = tempfile::tempdir().map_err(|e| e.to_string())?;
        let o = Command::new("mount").args(["-t", "tmpfs", "-o", &format!("size={kib}k"), "tmpfs"]).arg(d.path()).output().map_err(|e| format!("mount: {e}"))?;
        if !o.status.success() {
            return Err(format!("mount -t tmpfs failed: {}", stderr(&o).trim()));
        }
        Ok(SmallDisk(d))
    }
}

impl Drop for SmallDisk {
    fn drop(&mut self) {
        let _ = Command::new("umount").arg(self.0.path()).status();
    }
}

#[test]
fn a_full_disk_is_an_error_naming_the_file_and_keeps_the_previous_one() {
    let disk = match SmallDisk::mount(64) {
        Ok(d) => d,
        Err(why) => {
            assert!(!bicluster::testdata::require_data(), "{why} and BICLUSTER_REQUIRE_DATA is set");
            eprintln!("skipped: cannot mount a small tmpfs ({why}) [a_full_disk_is_an_error_naming_the_file_and_keeps_the_previous_one]");
            return;
        }
    };
    let out = disk.0.path().join("frame.exr");
    let scene = bundled("cornell-sphere.pbrt");
    let small = bin().arg(&scene).args(["--resolution", "8x8", "--spp", "1", "--quiet"]).arg("--outfile").arg(&out).output().unwrap();
    assert!(small.status.success(), "{}", stderr(&small));
    let before = std::fs::read(&out).unwrap();
    // Noise does not compress: 256² of path tracing at 1 spp is far more than 64 KiB.
    let big = bin().arg(&scene).args(["--resolution", "256x256", "--spp", "1", "--quiet"]).arg("--outfile").arg(&out).output().unwrap();
    let e = stderr(&big);
    assert_eq!(big.status.code(), Some(1), "{e}");
    assert!(e.contains("frame.exr") && e.contains("No space left"), "{e}");
    assert_eq!(std::fs::read(&out).unwrap(), before, "the previous image is kept");
    assert_eq!(files(disk.0.path()), vec!["frame.exr"], "no temporary file left");
}

// ---------------------------------------------------------------------------------------
// Interrupts (item 4).

/// Starts `cmd`, sends `sig` after `wait`, and returns its output.
fn interrupt_after(mut cmd: Command, wait: Duration, sig: i32) -> Output {
    let child = cmd.stdout(Stdio::piped()).stderr(Stdio::piped()).spawn().unwrap();
    std::thread::sleep(wait);
    // SAFETY: kill(2) on the child's pid.
    unsafe { libc::kill(child.id() as i32, sig) };
    child.wait_with_output().unwrap()
}

/// A render interrupted in the stage that keeps its work: tried with longer waits while it
/// was interrupted before reaching it (a loaded machine parses slowly); the output and the
/// directory after it.
fn interrupted_render(dir: &Path, integrator: &str, extra: &[&str], sig: i32) -> (Output, PathBuf) {
    let out = dir.join("cb.exr");
    for k in 0..5 {
        let mut c = bin();
        c.arg(bundled("cornell-sphere.pbrt")).args(["--integrator", integrator, "--quiet"]).args(extra).arg("--outfile").arg(&out);
        let o = interrupt_after(c, Duration::from_millis(500 << k), sig);
        if !stderr(&o).contains("this stage keeps nothing") || integrator == "pbgi" {
            return (o, out);
        }
    }
    panic!("{integrator}: never interrupted in the stage that keeps its work");
}

fn header(path: &Path, key: &str) -> String {
    let md = bicluster::film::image::read_exr_metadata(path).unwrap();
    md.into_iter().find(|(k, _)| k == key).map(|(_, v)| v).unwrap_or_else(|| panic!("no {key} in {}", path.display()))
}

#[test]
fn an_interrupted_path_render_writes_its_finished_passes() {
    let dir = tempfile::tempdir().unwrap();
    let (o, out) = interrupted_render(dir.path(), "path", &["--resolution", "32x32", "--spp", "65536"], libc::SIGINT);
    let e = stderr(&o);
    assert_eq!(o.status.code(), Some(130), "{e}");
    assert_eq!(e.trim().lines().count(), 1, "one line: {e}");
    assert!(e.contains("interrupted by SIGINT") && e.contains("cb.partial.exr"), "{e}");
    assert_eq!(files(dir.path()), vec!["cb.partial.exr"], "no final image, no temporary file");
    let partial = dir.path().join("cb.partial.exr");
    let fraction: f64 = header(&partial, "bicluster.partial.fraction").parse().unwrap();
    let spp: u32 = header(&partial, "bicluster.partial.spp").parse().unwrap();
    let spp_max: u32 = header(&partial, "bicluster.partial.sppMax").parse().unwrap();
    assert!(fraction > 0.0 && fraction < 1.0, "{fraction}");
    // Passes double: every pixel has at least half of the most advanced pixels' samples.
    assert!(spp >= 1 && spp_max <= 2 * spp && spp.is_power_of_two(), "{spp} {spp_max}");
    assert_eq!(header(&partial, "bicluster.partial.order"), "sample passes");
    let im = bicluster::film::Image::read(&partial).unwrap();
    assert!(im.pixels.iter().all(|p| p.is_finite() && p.max_element() > 0.0), "every pixel has samples");
    let _ = out;
}

#[test]
fn an_interrupted_vpl_render_writes_its_finished_rows_and_sigterm_is_143() {
    let dir = tempfile::tempdir().unwrap();
    let (o, _) = interrupted_render(dir.path(), "vpl", &["--resolution", "64x64", "--spp", "16", "--set", "nvpls=100000"], libc::SIGTERM);
    let e = stderr(&o);
    assert_eq!(o.status.code(), Some(143), "{e}");
    assert!(e.contains("interrupted by SIGTERM") && e.contains("cb.partial.exr"), "{e}");
    assert_eq!(files(dir.path()), vec!["cb.partial.exr"]);
    let partial = dir.path().join("cb.partial.exr");
    assert_eq!(header(&partial, "bicluster.partial.order"), "rows");
    assert_eq!(header(&partial, "bicluster.partial.sppMax"), "16");
}

#[test]
fn an_interrupted_clustered_render_stops_at_once_and_writes_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let (o, _) = interrupted_render(dir.path(), "pbgi", &["--resolution", "128x128", "--spp", "16"], libc::SIGINT);
    let e = stderr(&o);
    assert_eq!(o.status.code(), Some(130), "{e}");
    assert_eq!(e.trim().lines().count(), 1, "one line: {e}");
    assert!(e.contains("interrupted by SIGINT"), "{e}");
    assert!(files(dir.path()).is_empty(), "{:?}", files(dir.path()));
}

// ---------------------------------------------------------------------------------------
// A suite stopped and resumed ends as an uninterrupted one.

/// `results.json` records without what varies from run to run (times, loads).
pub fn comparable_records(out: &Path) -> Vec<serde_json::Value> {
    let r: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(out.join("results.json")).unwrap()).unwrap();
    let mut recs = r["records"].as_array().unwrap().clone();
    for rec in &mut recs {
        let o = rec.as_object_mut().unwrap();
        o.retain(|k, _| !(k.contains("seconds") || k.starts_with("gather_") || k == "counters"));
    }
    recs
}

fn suite_file(dir: &Path) -> PathBuf {
    let p = dir.join("resume.toml");
    std::fs::write(
        &p,
        format!(
            "name = \"resume\"\n[settings]\nresolution = [\"16x16\", \"24x24\"]\nspp = [1, 2]\nerrorpoints = 16\nrepetitions = 1\n\
             [[scene]]\nfile = \"{}\"\n\
             [[contender]]\nintegrator = \"vpl\"\nset = [\"nvpls=3000\"]\n\
             [[contender]]\nname = \"pbgi\"\nintegrator = \"pbgi\"\nset = [\"nvpls=3000\"]\n\
             [[contender]]\nintegrator = \"path\"\nset = [\"maxdepth=2\"]\n",
            bundled("cornell-sphere.pbrt").display()
        ),
    )
    .unwrap();
    p
}

#[test]
fn an_interrupted_suite_resumes_to_the_uninterrupted_results() {
    let dir = tempfile::tempdir().unwrap();
    let suite = suite_file(dir.path());
    let (clean, stopped) = (dir.path().join("clean"), dir.path().join("stopped"));
    let o = bin().arg("compare").arg(&suite).arg("--quiet").arg("--out").arg(&clean).output().unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
    // Stopped three times, each run resuming the last (a stop may also land after the end
    // on a fast machine: then the next runs have nothing to do). A kept record is read back
    // and written again at every resume, and a group whose predecessor is kept must keep
    // its name: both once differed (the interrupt soak found them).
    for wait in [800, 1200, 1600] {
        let mut c = bin();
        c.arg("compare").arg(&suite).arg("--quiet").arg("--out").arg(&stopped);
        let o = interrupt_after(c, Duration::from_millis(wait), libc::SIGINT);
        assert!(matches!(o.status.code(), Some(130) | Some(0)), "{}", stderr(&o));
        let left: Vec<String> = files(&stopped).into_iter().filter(|f| f.contains(".tmp-")).collect();
        assert!(left.is_empty(), "temporary files left: {left:?}");
        if o.status.code() == Some(130) {
            assert!(stderr(&o).contains("interrupted by SIGINT"), "{}", stderr(&o));
        }
    }
    let o = bin().arg("compare").arg(&suite).arg("--quiet").arg("--out").arg(&stopped).output().unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(comparable_records(&stopped), comparable_records(&clean));
    assert_eq!(files(&stopped.join("img")), files(&clean.join("img")));
}

// ---------------------------------------------------------------------------------------
// Fuzz findings (tests/data/fuzz/TARGET/*: every input a fuzz run reported, a panic, a
// timeout or a memory limit, replayed: each must be an error or a small result; what each
// was is in MEASUREMENTS.md, "Reliability").

#[test]
fn fuzz_findings_are_errors() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/fuzz");
    let budget = || MemoryBudget::flag(bicluster::memory::current_rss_bytes() + (256 << 20));
    let Ok(targets) = std::fs::read_dir(&root) else { return };
    for t in targets.flatten() {
        for f in std::fs::read_dir(t.path()).unwrap().flatten() {
            let data = std::fs::read(f.path()).unwrap();
            let name = f.path().display().to_string();
            match t.file_name().to_str().unwrap() {
                "ply" => drop(bicluster::scene::shapes::ply_mesh_from_bytes(&data, &name, &budget())),
                "texture" => {
                    let exts = ["png", "tga", "jpg", "hdr", "pfm", "exr", "bmp"];
                    if let Some((&k, file)) = data.split_first() {
                        drop(bicluster::scene::TexImage::decode(file, exts[k as usize % exts.len()], &budget()));
                    }
                }
                "vpl_file" => drop(bicluster::vpl::VplSet::read_within(&mut &data[..], &budget())),
                "tile" => drop(bicluster::cli::merge::parse_tile(&data, &f.path(), &budget())),
                "diff_image" => {
                    use bicluster::film::image::ImageFormat;
                    if let Some((&k, file)) = data.split_first() {
                        drop(bicluster::film::Image::decode(file, [ImageFormat::Pfm, ImageFormat::Exr, ImageFormat::Png][k as usize % 3], &budget()));
                    }
                }
                "suite" => {
                    if let Some((&q, text)) = data.split_first() {
                        if let Ok(text) = std::str::from_utf8(text) {
                            if let Err(e) = bicluster::compare::Suite::from_str(text, Path::new("/nonexistent/fuzz.toml"), q & 1 == 1) {
                                assert!(e.loc.is_some(), "{name}: {e}");
                            }
                        }
                    }
                }
                "parse_str" => {
                    let text = String::from_utf8_lossy(&data);
                    let mut d = bicluster::diag::Diagnostics::new(false);
                    let opts = bicluster::parse::ParseOptions::default();
                    if let Err(e) = bicluster::parse::parse_str(&text, "fuzz.pbrt", Path::new("/nonexistent"), &opts, &mut d) {
                        assert!(e.loc.is_some(), "{name}: {e}");
                    }
                }
                other => panic!("unknown fuzz target folder {other}"),
            }
        }
    }
}
