//! Render-farm scale, end to end on the binary: the VPL file (`bicluster vpls`, `render
//! --vpls`) and its refusals, tiles (`render --tile I/N`) and `merge` with its refusals,
//! and the property the farm rests on: a merged frame of `path`, `direct`, `vpl` or `pbgi` tiles is
//! the single-process frame bit for bit. Runs on the bundled scenes (`pbrt-scenes/`), so it
//! needs no scene pack.

use bicluster::film::image::read_exr_metadata;
use bicluster::film::Image;
use std::path::{Path, PathBuf};
use std::process::Command;

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_bicluster"))
}

fn bundled(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("pbrt-scenes").join(name)
}

/// Runs the binary; returns (success, stderr).
fn run(args: &[&str]) -> (bool, String) {
    let out = bin().args(args).output().unwrap();
    (out.status.success(), String::from_utf8_lossy(&out.stderr).to_string())
}

fn ok(args: &[&str]) {
    let (ok, err) = run(args);
    assert!(ok, "bicluster {} failed:\n{}", args.join(" "), err);
}

fn fails(args: &[&str]) -> String {
    let (ok, err) = run(args);
    assert!(!ok, "bicluster {} should have failed:\n{}", args.join(" "), err);
    err
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// The small frame every test renders: 40x30 (not square, so the grids are not either),
/// the scene's triangle filter of radius 1 (samples of neighbouring tiles reach across).
const FRAME: &[&str] = &["--resolution", "40x30", "--spp", "2", "--quiet", "--nthreads", "2"];
// direct=sampled: one VPL file serves vpl and pbgi (pbgi defaults to direct=vpl, whose
// emitter VPLs would make the file another set).
const VPL_SET: &[&str] = &["--set", "nvpls=150", "--set", "direct=sampled", "--seed", "3"];

fn render(scene: &Path, integrator: &str, extra: &[&str], out: &Path) {
    let mut a = vec![s(scene), "--integrator", integrator];
    a.extend_from_slice(FRAME);
    a.extend_from_slice(extra);
    a.extend_from_slice(&["--outfile", s(out)]);
    ok(&a);
}

fn vpl_file(scene: &Path, extra: &[&str], out: &Path) {
    let mut a = vec!["vpls", s(scene), "--quiet", "--out", s(out)];
    a.extend_from_slice(extra);
    ok(&a);
}

/// Renders the N tiles of a frame and merges them; returns the merged image's path.
fn tiles_and_merge(scene: &Path, integrator: &str, extra: &[&str], n: u32, dir: &Path) -> PathBuf {
    let mut tiles = Vec::new();
    for i in 0..n {
        let t = dir.join(format!("{integrator}-tile{i}of{n}.exr"));
        let tile = format!("{i}/{n}");
        let mut e = extra.to_vec();
        e.extend_from_slice(&["--tile", &tile]);
        render(scene, integrator, &e, &t);
        tiles.push(t);
    }
    let out = dir.join(format!("{integrator}-merged{n}.exr"));
    let mut a = vec!["merge", "--quiet", "--out", s(&out)];
    a.extend(tiles.iter().map(|t| s(t)));
    ok(&a);
    out
}

fn get(md: &[(String, String)], k: &str) -> Option<String> {
    md.iter().find(|(n, _)| n == k).map(|(_, v)| v.clone())
}

#[test]
fn merged_tiles_equal_the_single_render_bit_for_bit() {
    let scene = bundled("cornell-sphere.pbrt");
    let dir = tempfile::tempdir().unwrap();
    let vpls = dir.path().join("frame.vpl");
    vpl_file(&scene, VPL_SET, &vpls);
    let mut with_file = VPL_SET.to_vec();
    with_file.extend_from_slice(&["--vpls", s(&vpls)]);
    for (integrator, extra, counts) in [
        ("path", &["--set", "maxdepth=3"][..], &[4u32, 7][..]),
        ("direct", &[][..], &[6][..]),
        ("vpl", &with_file[..], &[4, 6][..]),
        ("pbgi", &with_file[..], &[4, 9][..]),
    ] {
        let single = dir.path().join(format!("{integrator}-single.exr"));
        render(&scene, integrator, extra, &single);
        let want = Image::read(&single).unwrap();
        assert!(want.mean()[0] > 0.0);
        for &n in counts {
            let merged = tiles_and_merge(&scene, integrator, extra, n, dir.path());
            let got = Image::read(&merged).unwrap();
            assert_eq!((got.width, got.height), (40, 30));
            let diff = got.pixels.iter().zip(&want.pixels).filter(|(a, b)| a.to_array().map(f32::to_bits) != b.to_array().map(f32::to_bits)).count();
            assert_eq!(diff, 0, "{integrator}, {n} tiles: {diff} pixels differ from the single render");
            let md = read_exr_metadata(&merged).unwrap();
            assert_eq!(get(&md, "bicluster.mergedTiles"), Some(n.to_string()));
            assert_eq!(get(&md, "bicluster.integrator").as_deref(), Some(integrator));
        }
    }
    // The VPL file changes nothing: the generated set is the file's, bit for bit.
    let generated = dir.path().join("vpl-generated.exr");
    render(&scene, "vpl", VPL_SET, &generated);
    let a = Image::read(&generated).unwrap();
    let b = Image::read(&dir.path().join("vpl-single.exr")).unwrap();
    assert_eq!(a, b);
    let (ma, mb) = (read_exr_metadata(&generated).unwrap(), read_exr_metadata(&dir.path().join("vpl-single.exr")).unwrap());
    assert_eq!(get(&ma, "bicluster.vplSet"), get(&mb, "bicluster.vplSet"));
    assert!(get(&mb, "bicluster.vplFile").unwrap().ends_with("frame.vpl"));
}

/// The VPL file decides the set: `vpls --set nvpls=150` (no integrator: the clustered
/// integrators' defaults, emitter VPLs included) then `render --integrator pbgi --vpls FILE`
/// with no `--set` is the frame of `render --integrator pbgi --set nvpls=150`, bit for bit;
/// a generator parameter given explicitly to another value is refused, named with both values.
#[test]
fn the_vpl_file_decides_the_set_and_refuses_only_what_was_given() {
    let scene = bundled("cornell-sphere.pbrt");
    let dir = tempfile::tempdir().unwrap();
    let vpls = dir.path().join("defaults.vpl");
    vpl_file(&scene, &["--set", "nvpls=150", "--set", "directvpls=512"], &vpls);
    let (single, from_file) = (dir.path().join("single.exr"), dir.path().join("file.exr"));
    render(&scene, "pbgi", &["--set", "nvpls=150", "--set", "directvpls=512"], &single);
    render(&scene, "pbgi", &["--vpls", s(&vpls)], &from_file);
    let (a, b) = (Image::read(&single).unwrap(), Image::read(&from_file).unwrap());
    assert!(a.mean()[0] > 0.0);
    assert_eq!(a, b, "the file's set and seeds give the single render's frame");
    // The file's seed is the render's unless --seed is given.
    let seeded = dir.path().join("seeded.vpl");
    vpl_file(&scene, &["--set", "nvpls=150", "--set", "directvpls=512", "--seed", "7"], &seeded);
    let (single7, file7) = (dir.path().join("single7.exr"), dir.path().join("file7.exr"));
    render(&scene, "bidir", &["--set", "nvpls=150", "--set", "directvpls=512", "--seed", "7"], &single7);
    render(&scene, "bidir", &["--vpls", s(&seeded)], &file7);
    assert_eq!(Image::read(&single7).unwrap(), Image::read(&file7).unwrap());

    let refused = |extra: &[&str]| {
        let mut a = vec![s(&scene), "--integrator", "pbgi"];
        a.extend_from_slice(FRAME);
        a.extend_from_slice(extra);
        a.extend_from_slice(&["--vpls", s(&vpls), "--outfile", s(&from_file)]);
        fails(&a)
    };
    let err = refused(&["--set", "nvpls=200"]);
    assert!(err.contains("nvpls = 150 in the file, 200 here"), "{err}");
    let err = refused(&["--set", "direct=sampled"]);
    assert!(err.contains("direct = sampled here") && err.contains("512 emitter VPLs"), "{err}");
    let err = refused(&["--set", "directvpls=1024"]);
    assert!(err.contains("directvpls = 1024 here, 512 emitter VPLs in the file"), "{err}");
    let err = refused(&["--seed", "4"]);
    assert!(err.contains("samplerseed = 0 in the file, 4 here"), "{err}");
    // Given to the file's own value: no reason to refuse.
    let mut a = vec![s(&scene), "--integrator", "pbgi"];
    a.extend_from_slice(FRAME);
    a.extend_from_slice(&["--set", "nvpls=150", "--set", "vslk=8", "--vpls", s(&vpls), "--outfile", s(&from_file)]);
    ok(&a);
}

/// A wide, anisotropic filter (samples reach 2.5 pixels across a tile edge horizontally,
/// 1.5 vertically) and 16 tiles of 40x30 (some 10 pixels wide): still bit for bit.
#[test]
fn wide_filters_join_without_seams() {
    let dir = tempfile::tempdir().unwrap();
    let text = std::fs::read_to_string(bundled("cornell-sphere.pbrt")).unwrap();
    let wide = "PixelFilter \"gaussian\" \"float xwidth\" [ 2.5 ] \"float ywidth\" [ 1.5 ]";
    let scene = dir.path().join("wide.pbrt");
    std::fs::write(&scene, text.replace("PixelFilter \"triangle\" \"float xwidth\" [ 1 ] \"float ywidth\" [ 1 ]", wide)).unwrap();
    assert!(std::fs::read_to_string(&scene).unwrap().contains("gaussian"));
    for (integrator, extra) in [("path", &["--set", "maxdepth=2"][..]), ("pbgi", VPL_SET)] {
        let single = dir.path().join(format!("{integrator}-single.exr"));
        render(&scene, integrator, extra, &single);
        let want = Image::read(&single).unwrap();
        let got = Image::read(&tiles_and_merge(&scene, integrator, extra, 16, dir.path())).unwrap();
        let diff = got.pixels.iter().zip(&want.pixels).filter(|(a, b)| a.to_array().map(f32::to_bits) != b.to_array().map(f32::to_bits)).count();
        assert_eq!(diff, 0, "{integrator}, gaussian 2.5x1.5, 16 tiles: {diff} pixels differ");
    }
}

/// bidir builds its shading tree over the points of its tile, so a tiled frame is not the
/// single frame: the difference is measured (printed) and bounded well inside bidir's own
/// error against the exact VPL sum. Every tile still uses the same VPLs.
#[test]
fn bidir_tiles_differ_measurably_and_little() {
    let scene = bundled("cornell-sphere.pbrt");
    let dir = tempfile::tempdir().unwrap();
    let vpls = dir.path().join("frame.vpl");
    let set = ["--set", "nvpls=2000", "--seed", "3"];
    let mut a = vec!["--integrator", "bidir"];
    a.extend_from_slice(&set);
    vpl_file(&scene, &a, &vpls);
    let mut extra = set.to_vec();
    extra.extend_from_slice(&["--vpls", s(&vpls)]);
    let single = dir.path().join("bidir-single.exr");
    render(&scene, "bidir", &extra, &single);
    let want = Image::read(&single).unwrap();
    for n in [4u32, 16] {
        let got = Image::read(&tiles_and_merge(&scene, "bidir", &extra, n, dir.path())).unwrap();
        let (mut num, mut den, mut max_rel) = (0.0f64, 0.0f64, 0.0f64);
        for (g, w) in got.pixels.iter().zip(&want.pixels) {
            for c in 0..3 {
                let (g, w) = (g.to_array()[c] as f64, w.to_array()[c] as f64);
                num += (g - w).abs();
                den += w.abs();
                if w > 1e-3 {
                    max_rel = max_rel.max((g - w).abs() / w);
                }
            }
        }
        let rel = num / den;
        eprintln!("bidir, {n} tiles vs single: mean |diff| / mean = {rel:.3e}, max relative pixel difference {max_rel:.3e}");
        assert!(rel < 2e-3, "bidir, {n} tiles: relative difference {rel:.3e} from the single frame");
        let md = read_exr_metadata(&dir.path().join(format!("bidir-merged{n}.exr"))).unwrap();
        assert_eq!(get(&md, "bicluster.vplSet"), get(&read_exr_metadata(&single).unwrap(), "bicluster.vplSet"));
    }
}

#[test]
fn tiles_carry_their_window_and_the_frame() {
    let scene = bundled("cornell-sphere.pbrt");
    let dir = tempfile::tempdir().unwrap();
    let t = dir.path().join("t.exr");
    let mut e = VPL_SET.to_vec();
    e.extend_from_slice(&["--tile", "3/4"]);
    render(&scene, "vpl", &e, &t);
    let img = Image::read(&t).unwrap();
    // 4 tiles of 40x30: 2 x 2; tile 3 is x 20..40, y 15..30.
    assert_eq!((img.width, img.height), (20, 15));
    let md = read_exr_metadata(&t).unwrap();
    assert_eq!(get(&md, "bicluster.pixelWindow").as_deref(), Some("20 40 15 30"));
    assert_eq!(get(&md, "bicluster.fullResolution").as_deref(), Some("40x30"));
    assert_eq!(get(&md, "bicluster.tile").as_deref(), Some("3/4"));
    assert_eq!(get(&md, "bicluster.tileGrid").as_deref(), Some("2x2"));
    for k in ["bicluster.sceneHash", "bicluster.viewHash", "bicluster.vplSet"] {
        let v = get(&md, k).unwrap_or_else(|| panic!("{k} missing"));
        assert_eq!(v.len(), 16, "{k} = {v}");
    }
    assert!(get(&md, "bicluster.parameters").unwrap().contains("nvpls=150"));
    // No temporary file is left beside the tile.
    assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1);

    let err = fails(&[s(&scene), "--resolution", "40x30", "--tile", "4/4", "--outfile", s(&t)]);
    assert!(err.contains("below the count"), "{err}");
    let err = fails(&[s(&scene), "--resolution", "8x8", "--tile", "0/65", "--outfile", s(&t)]);
    assert!(err.contains("65 tiles cannot cover a 8x8 frame"), "{err}");
    let err = fails(&[s(&scene), "--tile", "0/4", "--cropwindow", "0", "0.5", "0", "1", "--outfile", s(&t)]);
    assert!(err.contains("cannot be used with"), "{err}");
    let err = fails(&[s(&scene), "--integrator", "path", "--vpls", "x.vpl", "--outfile", s(&t)]);
    assert!(err.contains("uses no VPLs"), "{err}");
}

#[test]
fn vpl_files_from_elsewhere_are_refused() {
    let scene = bundled("cornell-sphere.pbrt");
    let dir = tempfile::tempdir().unwrap();
    let vpls = dir.path().join("frame.vpl");
    vpl_file(&scene, VPL_SET, &vpls);
    let out = dir.path().join("out.exr");
    let with = |extra: &[&str], file: &Path| {
        let mut a = vec![s(&scene), "--integrator", "vpl"];
        a.extend_from_slice(FRAME);
        a.extend_from_slice(extra);
        a.extend_from_slice(&["--vpls", s(file), "--outfile", s(&out)]);
        fails(&a)
    };

    // Another scene: the same file with another light colour.
    let text = std::fs::read_to_string(&scene).unwrap();
    let other = dir.path().join("other.pbrt");
    std::fs::write(&other, text.replace("\"rgb L\" [ 17 12 4 ]", "\"rgb L\" [ 17 12 5 ]")).unwrap();
    let mut a = vec![s(&other), "--integrator", "vpl"];
    a.extend_from_slice(FRAME);
    a.extend_from_slice(VPL_SET);
    a.extend_from_slice(&["--vpls", s(&vpls), "--outfile", s(&out)]);
    let err = fails(&a);
    assert!(err.contains("not generated for this render") && err.contains("another scene"), "{err}");

    // Other parameters, another seed: each difference is named.
    let err = with(&["--set", "nvpls=151", "--seed", "3"], &vpls);
    assert!(err.contains("nvpls = 150 in the file, 151 here"), "{err}");
    let err = with(&["--set", "nvpls=150", "--seed", "4"], &vpls);
    assert!(err.contains("samplerseed = 3 in the file, 4 here"), "{err}");
    let err = with(&["--set", "nvpls=150", "--set", "vslk=4", "--set", "seed=9", "--seed", "3"], &vpls);
    assert!(err.contains("vslk = 8 in the file, 4 here") && err.contains("seed = 0 in the file, 9 here"), "{err}");
    // Parameters that do not change the set are no reason to refuse it.
    let mut a = vec![s(&scene), "--integrator", "pbgi"];
    a.extend_from_slice(FRAME);
    a.extend_from_slice(VPL_SET);
    a.extend_from_slice(&["--set", "directsamples=2", "--vpls", s(&vpls), "--outfile", s(&out)]);
    ok(&a);

    let bytes = std::fs::read(&vpls).unwrap();
    let bad = dir.path().join("bad.vpl");
    // Truncated, in the body and in the header.
    std::fs::write(&bad, &bytes[..bytes.len() - 5]).unwrap();
    assert!(with(VPL_SET, &bad).contains("truncated"));
    std::fs::write(&bad, &bytes[..30]).unwrap();
    assert!(with(VPL_SET, &bad).contains("truncated inside the header"));
    std::fs::write(&bad, b"").unwrap();
    assert!(with(VPL_SET, &bad).contains("cannot read the header"));
    // Corrupted: one bit of the body, one of the header.
    let mut c = bytes.clone();
    let at = c.len() - 100;
    c[at] ^= 4;
    std::fs::write(&bad, &c).unwrap();
    let err = with(VPL_SET, &bad);
    assert!(err.contains("VPL data is corrupted"), "{err}");
    let mut c = bytes.clone();
    c[20] ^= 1;
    std::fs::write(&bad, &c).unwrap();
    assert!(with(VPL_SET, &bad).contains("header is corrupted"));
    // Trailing bytes, another format, not a VPL file.
    std::fs::write(&bad, [&bytes[..], b"x"].concat()).unwrap();
    assert!(with(VPL_SET, &bad).contains("trailing bytes"));
    std::fs::write(&bad, [&b"BCVPL02\n"[..], &[0u8; 8]].concat()).unwrap();
    assert!(with(VPL_SET, &bad).contains("no longer read"));
    std::fs::write(&bad, b"P6 not a VPL file at all").unwrap();
    assert!(with(VPL_SET, &bad).contains("bad magic"));
}

#[test]
fn a_lying_vpl_count_allocates_nothing() {
    use bicluster::vpl::{FileHeader, Provenance, VplSet};
    // A well-formed header (its checksum right) that promises 10^8 VPLs, followed by 44 bytes.
    let h = FileHeader {
        format: 3,
        provenance: Provenance { scene_hash: 1, generator: vec![("nvpls".into(), "1".into())], emitters: 0 },
        count: 100_000_000,
        body_checksum: 0,
    };
    let mut bytes = h.encode();
    bytes.extend_from_slice(&[0u8; 44]);
    let e = VplSet::read_from(&mut &bytes[..]).unwrap_err();
    assert!(e.message.contains("truncated") && e.message.contains("100000000 VPLs"), "{}", e.message);
    let h = FileHeader { count: u64::MAX / 2, ..h };
    let e = VplSet::read_from(&mut &h.encode()[..]).unwrap_err();
    assert!(e.message.contains("exceeds the limit"), "{}", e.message);
}

#[test]
fn merge_refuses_what_is_not_one_frame() {
    let scene = bundled("cornell-sphere.pbrt");
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    // `extra` replaces VPL_SET's arguments (clap refuses an option given twice).
    let tile = |i: u32, n: u32, extra: &[&str], name: &str| {
        let p = d.join(name);
        let t = format!("{i}/{n}");
        let mut e = if extra.is_empty() { VPL_SET.to_vec() } else { extra.to_vec() };
        e.extend_from_slice(&["--tile", &t]);
        render(&scene, "vpl", &e, &p);
        p
    };
    let t: Vec<PathBuf> = (0..4).map(|i| tile(i, 4, &[], &format!("t{i}.exr"))).collect();
    let out = d.join("frame.exr");
    let merge = |tiles: &[&Path]| {
        let mut a = vec!["merge", "--quiet", "--out", s(&out)];
        a.extend(tiles.iter().map(|p| s(p)));
        fails(&a)
    };
    let all: Vec<&Path> = t.iter().map(|p| p.as_path()).collect();

    // Missing.
    let err = merge(&all[..3]);
    assert!(err.contains("cover 900 of the frame's 1200 pixels") && err.contains("missing tile 3/4 (x 20..40, y 15..30)"), "{err}");
    // Overlapping: one tile twice; a tile of another grid.
    let err = merge(&[all[0], all[1], all[2], all[3], all[2]]);
    assert!(err.contains("overlap") && err.contains("the same tile twice"), "{err}");
    let half = tile(0, 2, &[], "half0.exr");
    let err = merge(&[all[0], all[1], all[2], all[3], &half]);
    assert!(err.contains("tile counts 4 and 2"), "{err}");
    // Mismatched: another seed, other parameters (another VPL set), another scene.
    let seed = tile(3, 4, &["--set", "nvpls=150", "--set", "direct=sampled", "--seed", "5"], "seed3.exr");
    let err = merge(&[all[0], all[1], all[2], &seed]);
    assert!(err.contains("not tiles of one frame") && err.contains("bicluster.seed"), "{err}");
    let params = tile(3, 4, &["--set", "nvpls=150", "--seed", "3", "--set", "clamp=0.5"], "clamp3.exr");
    assert!(merge(&[all[0], all[1], all[2], &params]).contains("bicluster.parameters"));
    let text = std::fs::read_to_string(&scene).unwrap();
    let other = d.join("other.pbrt");
    std::fs::write(&other, text.replace("\"rgb L\" [ 17 12 4 ]", "\"rgb L\" [ 17 12 5 ]")).unwrap();
    let p = d.join("other3.exr");
    let mut e = VPL_SET.to_vec();
    e.extend_from_slice(&["--tile", "3/4"]);
    render(&other, "vpl", &e, &p);
    let err = merge(&[all[0], all[1], all[2], &p]);
    assert!(err.contains("bicluster.sceneHash") && err.contains("another scene"), "{err}");
    // Another resolution.
    let p = d.join("res3.exr");
    ok(&[s(&scene), "--integrator", "vpl", "--resolution", "40x32", "--spp", "2", "--quiet", "--set", "nvpls=150", "--seed", "3", "--tile", "3/4", "--outfile", s(&p)]);
    assert!(merge(&[all[0], all[1], all[2], &p]).contains("bicluster.fullResolution"));
    // Half-written (truncated), not an image, not a tile, not there.
    let bytes = std::fs::read(&t[3]).unwrap();
    let cut = d.join("cut3.exr");
    std::fs::write(&cut, &bytes[..bytes.len() / 2]).unwrap();
    let err = merge(&[all[0], all[1], all[2], &cut]);
    assert!(err.contains("cut3.exr") && err.contains("cannot read the tile"), "{err}");
    std::fs::write(&cut, b"garbage").unwrap();
    assert!(merge(&[all[0], all[1], all[2], &cut]).contains("cannot read the tile"));
    let plain = d.join("plain.exr");
    Image::new(20, 15).write(&plain, &vec![]).unwrap();
    assert!(merge(&[all[0], all[1], all[2], &plain]).contains("no bicluster.pixelWindow"));
    assert!(merge(&[all[0], all[1], all[2], &d.join("nope.exr")]).contains("no such tile"));
    // A temporary file (a tile still being written) that a glob picked up.
    let partial = d.join(".t3.tmp-12345-0.exr");
    std::fs::copy(&t[3], &partial).unwrap();
    assert!(merge(&[all[0], all[1], all[2], &partial]).contains("a tile being written"));
    std::fs::remove_file(&partial).unwrap();
    assert!(!out.exists(), "nothing is written when merge refuses");
    // And all four, in any order, merge.
    ok(&["merge", "--quiet", "--out", s(&out), s(&t[2]), s(&t[0]), s(&t[3]), s(&t[1])]);
    assert!(out.exists());
}

/// Tiles and their merge are the same bytes at 1, 2 and 3 threads: the merged pixels bit for
/// bit, and every header attribute but the times.
#[test]
fn tiles_and_merges_are_the_same_at_1_2_and_3_threads() {
    let scene = bundled("cornell-sphere.pbrt");
    for (integrator, sets) in [("path", &["--set", "maxdepth=2"][..]), ("vpl", VPL_SET), ("bidir", VPL_SET)] {
        let mut frames = Vec::new();
        for threads in ["1", "2", "3"] {
            let dir = tempfile::tempdir().unwrap();
            let mut tiles = Vec::new();
            for i in 0..3 {
                let t = dir.path().join(format!("t{i}.exr"));
                let tile = format!("{i}/3");
                let mut a = vec![s(&scene), "--integrator", integrator, "--resolution", "40x30", "--spp", "2", "--quiet", "--nthreads", threads, "--tile", &tile, "--outfile", s(&t)];
                a.extend_from_slice(sets);
                ok(&a);
                tiles.push(t);
            }
            let out = dir.path().join("frame.exr");
            let mut a = vec!["merge", "--quiet", "--out", s(&out)];
            a.extend(tiles.iter().map(|t| s(t)));
            ok(&a);
            let im = Image::read(&out).unwrap();
            let bits: Vec<u32> = im.pixels.iter().flat_map(|p| p.to_array()).map(f32::to_bits).collect();
            let md: Vec<(String, String)> = read_exr_metadata(&out).unwrap().into_iter().filter(|(k, _)| !k.to_lowercase().contains("time")).collect();
            frames.push((bits, md));
        }
        assert!(frames[1] == frames[0] && frames[2] == frames[0], "{integrator}: the merged frame differs between 1, 2 and 3 threads");
    }
}
