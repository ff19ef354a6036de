//! Multi-view cameras (stereo pairs and light fields: every view's shading points in one
//! set) and the memory budget, on the bundled scenes (`pbrt-scenes/`, always present).
//!
//! - A 2 x 2 light field: each view is the single-view render of that view's camera, bit for
//!   bit with `vpl` (its exact sum draws no random numbers with `direct=none`, so the views'
//!   own sample keys do not matter), and within `bidir`'s own error with `bidir` (its
//!   shading tree then spans all four views, so its cut differs).
//! - A stereo pair of a mirror-symmetric box: the right eye's image is the left eye's
//!   mirrored, to the tolerance of the asymmetric parts (VPL positions, pixel jitter).
//! - The memory budget refuses a too-large render before allocating, naming the knobs.
//! - The scene-file extension: stock files parse as before, extension parameters outside a
//!   multi-view camera are unused (errors under --strict), bad values are located errors.

use bicluster::accel::cwbvh::CwBvhAccel;
use bicluster::cli::render::{render_scene, RenderArgs, Rendered};
use bicluster::diag::{Diagnostics, Result};
use bicluster::film::Image;
use bicluster::scene::{load_scene, LoadOptions, Scene};
use std::path::{Path, PathBuf};

fn bundled(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("pbrt-scenes").join(name)
}

fn render(scene: &Scene, args: RenderArgs) -> Result<Rendered> {
    let mut scene = scene.clone();
    let accel = CwBvhAccel::build(&scene);
    let args = RenderArgs { quiet: true, nthreads: 2, ..args };
    render_scene(&mut scene, &accel, &args, &mut Diagnostics::new(false))
}

fn args(integrator: &str, set: &[&str], res: &str, spp: u32) -> RenderArgs {
    RenderArgs {
        integrator: Some(integrator.into()),
        set: set.iter().map(|s| s.to_string()).collect(),
        resolution: Some(res.into()),
        spp: Some(spp),
        ..Default::default()
    }
}

/// pbrt-style relative MSE of `a` against `b` (as `bicluster diff`).
fn relmse(a: &Image, b: &Image) -> f64 {
    assert_eq!((a.width, a.height), (b.width, b.height));
    let mut s = 0.0;
    for (p, q) in a.pixels.iter().zip(&b.pixels) {
        for c in 0..3 {
            let (x, y) = (p[c] as f64, q[c] as f64);
            s += (x - y) * (x - y) / (y * y + 1e-2);
        }
    }
    s / (3 * a.pixels.len()) as f64
}

fn mirrored(a: &Image) -> Image {
    let mut m = a.clone();
    for y in 0..a.height {
        for x in 0..a.width {
            m.pixels[y * a.width + x] = a.pixels[y * a.width + (a.width - 1 - x)];
        }
    }
    m
}

/// The 2 x 2 light field of the Cornell spheres and each view's camera as a single view.
fn lightfield_and_singles(integrator: &str, set: &[&str]) -> (Vec<Image>, Vec<Image>) {
    let scene = load_scene(&bundled("cornell-sphere.pbrt"), &LoadOptions::default()).unwrap();
    let res = "32x32";
    let lf_args = RenderArgs { views: Some("2x2".into()), baseline: Some(0.25), convergence: Some(6.8), ..args(integrator, set, res, 2) };
    let lf = render(&scene, lf_args).unwrap();
    assert_eq!(lf.views.len(), 4);
    assert_eq!((lf.image.width, lf.image.height), (64, 64), "the mosaic tiles the 2 x 2 views");
    // The views as ordinary single-view cameras.
    let mut s = scene.clone();
    s.film.xres = 32;
    s.film.yres = 32;
    s.camera.multiview = Some(bicluster::scene::MultiView {
        kind: bicluster::scene::MultiViewKind::LightField,
        cols: 2,
        rows: 2,
        spacing: 0.25,
        convergence: Some(6.8),
    });
    let descs = bicluster::camera::view_descs(&s.camera, &s.film).unwrap();
    let singles = descs
        .iter()
        .map(|d| {
            let mut one = scene.clone();
            one.camera = d.clone();
            render(&one, args(integrator, set, res, 2)).unwrap().image
        })
        .collect();
    (lf.views, singles)
}

#[test]
fn lightfield_views_are_single_view_renders_vpl_bit_for_bit() {
    let (views, singles) = lightfield_and_singles("vpl", &["nvpls=300", "direct=none"]);
    for (v, (a, b)) in views.iter().zip(&singles).enumerate() {
        assert!(a.pixels.iter().all(|p| p.is_finite()) && a.mean()[0] > 0.0, "view {v} is lit");
        assert!(a.pixels == b.pixels, "view {v}: the light field's view differs from its camera's single-view render");
    }
    // The views do differ (parallax), so the comparison above can fail.
    assert!(relmse(&views[0], &views[3]) > 1e-3, "views 0 and 3 should differ: {}", relmse(&views[0], &views[3]));
}

#[test]
fn lightfield_views_bidir_within_its_error() {
    let set = ["nvpls=2000", "direct=none"];
    let (views, singles) = lightfield_and_singles("bidir", &set);
    let (exact, _) = lightfield_and_singles("vpl", &set);
    for v in 0..4 {
        let own = relmse(&singles[v], &exact[v]);
        let lf = relmse(&views[v], &exact[v]);
        let between = relmse(&views[v], &singles[v]);
        eprintln!("view {v}: relMSE single-view bidir vs vpl {own:.2e}, light-field bidir vs vpl {lf:.2e}, between {between:.2e}");
        // The shared tree clusters across views, so the light-field view's error against the
        // exact sum may differ from the single view's; both are bidir's error. Bound: twice
        // the single view's plus 1e-6 (measured: single 4.3-5.0e-7, light field 4.2-4.9e-7,
        // between the two 0.3-3.8e-7).
        assert!(lf <= 2.0 * own + 1e-6, "view {v}: light-field bidir relMSE {lf} against single-view {own}");
        assert!(between <= 4.0 * own + 1e-6, "view {v}: {between}");
    }
}

#[test]
fn stereo_views_of_a_symmetric_box_mirror_each_other() {
    let scene = load_scene(&bundled("stereo-box.pbrt"), &LoadOptions { strict: true }).unwrap();
    let mv = scene.camera.multiview.expect("the scene declares a stereo camera");
    assert_eq!((mv.cols, mv.rows, mv.spacing, mv.convergence), (2, 1, 0.3, Some(6.8)));
    let r = render(&scene, args("vpl", &["nvpls=1000"], "32x32", 32)).unwrap();
    let (left, right) = (&r.views[0], &r.views[1]);
    let mirror = relmse(&mirrored(left), right);
    let plain = relmse(left, right);
    // The VPLs are random surface samples, not mirror-symmetric: the mirrored left eye sees
    // another VPL set's noise than the right eye. That noise is measured as the right eye
    // with a VPL set of another seed (`seed` mixes into the VPL stream only).
    let other = render(&scene, args("vpl", &["nvpls=1000", "seed=1"], "32x32", 32)).unwrap();
    let noise = relmse(&other.views[1], right);
    eprintln!("stereo: relMSE mirrored left vs right {mirror:.2e}, unmirrored {plain:.2e}, VPL seed to seed {noise:.2e}");
    // Seed to seed the two noises are independent (relMSE about 2 s^2); under the mirror the
    // noise at x and at -x can be anti-correlated (a fixed VPL count: more VPLs on one side
    // means fewer on the other), at worst doubling that: 2 x the seed-to-seed figure. Besides
    // the VPLs, the pixel jitter (not mirrored) and the spheres' tessellation differ under the
    // mirror: 1.3e-4 with direct light only at 32 spp, hence + 3e-4. Measured: mirror 2.7e-3,
    // seed to seed 1.6e-3, unmirrored 3.0e-2.
    assert!(mirror < 2.0 * noise + 3e-4, "mirrored left eye vs right eye: relMSE {mirror}, VPL noise {noise}");
    // The pair is not trivially symmetric: without the mirror they differ far more.
    assert!(plain > 5.0 * mirror, "unmirrored {plain} vs mirrored {mirror}");
}

#[test]
fn memory_budget_refuses_before_allocating() {
    let scene = load_scene(&bundled("cornell-sphere.pbrt"), &LoadOptions::default()).unwrap();
    let before = bicluster::stats::peak_rss_bytes();
    // 1024^2 x 64 spp x 4 views = 268 M camera samples, 24.7 GB of shading points.
    let a = RenderArgs {
        views: Some("2x2".into()),
        baseline: Some(0.1),
        max_memory: Some("1G".into()),
        ..args("bidir", &["nvpls=100"], "1024x1024", 64)
    };
    let e = render(&scene, a).err().expect("refused").message;
    for knob in ["shading points", "--views", "--resolution", "--spp", "--max-memory", "1.00 GiB"] {
        assert!(e.contains(knob), "the message names {knob}: {e}");
    }
    let grown = bicluster::stats::peak_rss_bytes().saturating_sub(before);
    // The films (4 x 32 MiB) are all it allocated (other tests in this binary are small).
    assert!(grown < 400 << 20, "peak RSS grew by {} MiB before the refusal", grown >> 20);
    // The machine's memory is the default budget: 64 x 64 views of 4096^2 x 1024 spp is
    // refused on any machine.
    let a = RenderArgs { views: Some("64x64".into()), baseline: Some(0.01), ..args("vpl", &["nvpls=10"], "4096x4096", 1024) };
    let e = render(&scene, a).err().expect("refused").message;
    assert!(e.contains("this machine's memory"), "{e}");
}

#[test]
fn scene_file_extension_parses_and_is_checked() {
    let dir = tempfile::tempdir().unwrap();
    let write = |name: &str, camera: &str| -> PathBuf {
        let p = dir.path().join(name);
        let text = format!(
            "LookAt 0 0 5  0 0 0  0 1 0\nCamera \"perspective\" \"float fov\" [ 30 ] {camera}\nFilm \"image\" \"integer xresolution\" [ 8 ] \"integer yresolution\" [ 8 ]\nWorldBegin\nShape \"sphere\"\nWorldEnd\n"
        );
        std::fs::write(&p, text).unwrap();
        p
    };
    let strict = LoadOptions { strict: true };
    // Stock pbrt-v3: one view.
    assert_eq!(load_scene(&write("a.pbrt", ""), &strict).unwrap().camera.multiview, None);
    let lf = load_scene(&write("b.pbrt", "\"string multiview\" \"lightfield\" \"integer views\" [ 3 2 ] \"float viewspacing\" [ 0.1 ]"), &strict).unwrap();
    let mv = lf.camera.multiview.unwrap();
    assert_eq!((mv.cols, mv.rows, mv.spacing, mv.convergence), (3, 2, 0.1, None));
    // A thin lens' focal plane is the light field's shared focal plane by default.
    let tl = load_scene(&write("c.pbrt", "\"string multiview\" \"stereo\" \"float lensradius\" [ 0.05 ] \"float focaldistance\" [ 4 ]"), &strict).unwrap();
    assert_eq!(tl.camera.multiview.unwrap().convergence, Some(4.0));
    // An extension parameter without "multiview" is unused: an error under --strict, a
    // warning otherwise.
    let p = write("d.pbrt", "\"float interocular\" [ 0.1 ]");
    let e = load_scene(&p, &strict).unwrap_err().to_string();
    assert!(e.contains("interocular") && e.contains("d.pbrt:2:"), "{e}");
    assert!(!load_scene(&p, &LoadOptions::default()).unwrap().warnings.is_empty());
    // Bad values: located errors.
    let e = load_scene(&write("e.pbrt", "\"string multiview\" \"lightfield\" \"integer views\" [ 0 2 ] \"float viewspacing\" [ 0.1 ]"), &strict).unwrap_err().to_string();
    assert!(e.contains("e.pbrt:2:") && e.contains("views"), "{e}");
    let e = load_scene(&write("f.pbrt", "\"string multiview\" \"hologram\""), &strict).unwrap_err().to_string();
    assert!(e.contains("hologram"), "{e}");
    let e = load_scene(&write("g.pbrt", "\"string multiview\" \"lightfield\" \"integer views\" [ 2 2 ]"), &strict).unwrap_err().to_string();
    assert!(e.contains("viewspacing"), "{e}");
}

#[test]
fn render_writes_every_view_the_mosaic_and_the_sub_aperture_layout() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("lf.exr");
    let stats = dir.path().join("stats.json");
    let o = std::process::Command::new(env!("CARGO_BIN_EXE_bicluster"))
        .arg(bundled("cornell-sphere.pbrt"))
        .args(["--integrator", "bidir", "--set", "nvpls=50", "--resolution", "12x8", "--spp", "1", "--views", "3x2", "--baseline", "0.1", "--quiet"])
        .arg("--outfile")
        .arg(&out)
        .arg("--stats")
        .arg(&stats)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let mosaic = Image::read(&out).unwrap();
    assert_eq!((mosaic.width, mosaic.height), (36, 16));
    let png = Image::read(&dir.path().join("lf.png")).unwrap();
    assert_eq!((png.width, png.height), (36, 16));
    for row in 0..2 {
        for col in 0..3 {
            let v = Image::read(&dir.path().join(format!("lf_v{row}_{col}.exr"))).unwrap();
            assert_eq!((v.width, v.height), (12, 8));
            // The mosaic holds view (row, col) at (col * 12, row * 8).
            assert_eq!(v.pixels, mosaic.crop(col * 12, row * 8, 12, 8).pixels);
            let md = bicluster::film::image::read_exr_metadata(&dir.path().join(format!("lf_v{row}_{col}.exr"))).unwrap();
            assert!(md.iter().any(|(k, val)| k == "bicluster.view" && *val == format!("{row} {col}")));
            let k = row * 3 + col;
            assert!(dir.path().join(format!("lf_lf/input_Cam{k:03}.png")).is_file());
        }
    }
    let cfg = std::fs::read_to_string(dir.path().join("lf_lf/parameters.cfg")).unwrap();
    assert!(cfg.contains("num_cams_x = 3") && cfg.contains("num_cams_y = 2") && cfg.contains("baseline = 0.1"), "{cfg}");
    let js: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&stats).unwrap()).unwrap();
    let mem = &js["memory"];
    assert_eq!(mem["bytes_per_shading_point"], 92);
    assert!(mem["bytes_per_shading_node"].as_u64().unwrap() > 60, "{mem}");
    assert!(mem["allocations"].as_array().unwrap().iter().any(|a| a["what"] == "shading tree"), "{mem}");
}

