//! `CameraHits`, the camera's first hits every VPL integrator splats through, against the
//! per-sample driver `render_camera_samples` that `path` and `direct` use:
//! - every camera sample of the film's sample bounds ends as exactly one record (a shading
//!   point or an "other" sample), so that pixel filter-weight sums are those of the driver;
//! - splatting a deterministic value per hit gives the driver's image of the same value on
//!   the same camera rays and seed.
//!
//! The scene is the bundled `pbrt-scenes/cornell-sphere.pbrt` (always in the repository),
//! changed so that every kind of record occurs: an infinite light (misses carry radiance),
//! a mirror sphere (black material: an "other" sample that is a hit), the area light (Kd 0:
//! emission only), a Mitchell filter (support beyond the pixel, negative lobes) and a crop
//! window (sample bounds larger than the pixel bounds), 3 samples per pixel.

use bicluster::accel::cwbvh::CwBvhAccel;
use bicluster::accel::Accel;
use bicluster::camera::Camera;
use bicluster::film::{Film, Filter, Image};
use bicluster::geometry::Rgb;
use bicluster::integrators::surface::lambertian_at;
use bicluster::integrators::{render_camera_samples, RenderContext};
use bicluster::lights::{LightStrategy, SceneLights};
use bicluster::sampling::{SamplerKind, SamplerSettings};
use bicluster::scene::{load_scene, LoadOptions, Scene};
use bicluster::shading_points::CameraHits;
use bicluster::stats::{Progress, RenderStats};

fn scene() -> (tempfile::TempDir, Scene) {
    let src = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/pbrt-scenes/cornell-sphere.pbrt")).unwrap();
    let src = src
        .replace(
            "PixelFilter \"triangle\" \"float xwidth\" [ 1 ] \"float ywidth\" [ 1 ]",
            "PixelFilter \"mitchell\" \"float xwidth\" [ 2 ] \"float ywidth\" [ 1.5 ]",
        )
        .replace("WorldBegin", "WorldBegin\n  LightSource \"infinite\" \"rgb L\" [ 0.1 0.2 0.3 ]")
        .replace("Material \"matte\" \"rgb Kd\" [ 0.3 0.4 0.8 ]", "Material \"mirror\"");
    assert!(src.contains("mitchell") && src.contains("infinite") && src.contains("mirror"), "the bundled scene changed");
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("scene.pbrt");
    std::fs::write(&path, src).unwrap();
    let mut s = load_scene(&path, &LoadOptions::default()).expect("scene loads");
    s.film.xres = 40;
    s.film.yres = 30;
    s.film.crop_window = [0.1, 0.85, 0.2, 0.9];
    (dir, s)
}

/// The value both sides compute for one camera sample: the emitted (or escaped) radiance,
/// plus albedo × |n_s · wo| at a reflecting hit. Deterministic, and it depends on every
/// column the VPL integrators read (albedo, shading normal, wo, emission).
fn value_of_point(emitted: Rgb, albedo: Rgb, n: bicluster::geometry::Vec3, wo: bicluster::geometry::Vec3) -> Rgb {
    emitted + albedo * n.dot(wo).abs()
}

#[test]
fn one_film_sample_per_camera_sample_and_the_drivers_image() {
    let (_dir, scene) = scene();
    let accel = CwBvhAccel::build(&scene);
    let lights = SceneLights::new(&scene, &accel, LightStrategy::Power);
    let camera = Camera::new(&scene.camera, &scene.film).unwrap();
    let sampler = SamplerSettings { kind: SamplerKind::Sobol, spp: 3, seed: 5 };
    let new_film = || Film::new(&scene.film, Filter::new(&scene.filter));

    // Counts: shading points + others = camera samples = sample-bounds pixels x spp.
    let film = new_film();
    let (hits, rays) = CameraHits::generate(&scene, &accel, &lights, &camera, &film, &sampler);
    let b = film.sample_bounds();
    assert!(b.area() > film.pixel_bounds.area(), "the Mitchell filter reaches beyond the crop");
    let expected = b.area() * sampler.spp as u64;
    assert_eq!(hits.camera_samples, expected);
    assert_eq!(hits.points.len() as u64 + hits.others.len() as u64, expected);
    assert_eq!(rays, expected, "one camera ray per camera sample");
    assert!(hits.points.columns_agree());
    // Every kind of record occurs (so that the comparison below covers each).
    let others_lit = hits.others.iter().filter(|o| o.l.max_element() > 0.0).count();
    let others_dark = hits.others.len() - others_lit;
    assert!(hits.points.len() > 1000 && others_lit > 100 && others_dark > 100, "{} points, {others_lit} lit others, {others_dark} dark others", hits.points.len());
    assert!(hits.points.emitted.iter().all(|e| *e == Rgb::ZERO), "the light's Kd is 0: emitters are others");

    // The VPL side: the value per shading point, splatted with the others.
    let p = &hits.points;
    let reflected: Vec<Rgb> = (0..p.len()).map(|i| value_of_point(Rgb::ZERO, p.albedo[i], p.normal[i], p.wo[i])).collect();
    let mut film_vpl = new_film();
    hits.splat(&mut film_vpl, &reflected);

    // The per-sample side: the same value from the hit, through the driver.
    let mut film_drv = new_film();
    let progress = Progress::hidden();
    let ctx = RenderContext { scene: &scene, accel: &accel, camera: &camera, sampler, threads: 2, progress: &progress, vpls: None, budget: Default::default() };
    let mut stats = RenderStats::default();
    render_camera_samples(&ctx, &mut film_drv, &mut stats, |ray, _sampler, _counts| {
        let Some(hit) = accel.intersect(ray) else { return lights.le_escape(ray.d) };
        let wo = -ray.d;
        let le = lights.le_area(&hit, wo);
        match lambertian_at(&scene, &hit) {
            None => le,
            Some(bsdf) => value_of_point(le, bsdf.kd, bsdf.ns(), wo),
        }
    });
    assert_eq!(stats.camera_samples, hits.camera_samples);
    assert_eq!(film_vpl.rejected_samples, 0);
    assert_eq!(film_drv.rejected_samples, 0);

    let (a, d): (Image, Image) = (film_vpl.image(), film_drv.image());
    assert_eq!((a.width, a.height), (d.width, d.height));
    // Tolerance: both films accumulate Σ w·L and Σ w in f64, but in different orders (the
    // driver tile by tile in raster order, `splat` the others first, then the points), so
    // the sums differ by f64 round-off (~1e-16 relative) and the f32 pixel by at most an
    // ulp or so after the division: 1e-6 relative (8 f32 ulps), with 1e-9 absolute for
    // pixels near 0 (Mitchell's negative lobes make sums cancel). Measured: every value
    // identical (few samples per pixel here). A wrong record moves pixels by percents: one
    // "other" sample dropped gave a worst difference of 1.4e-2.
    let mut worst = 0.0f64;
    let mut identical = 0;
    for (pa, pd) in a.pixels.iter().zip(&d.pixels) {
        for c in 0..3 {
            let (x, y) = (pa[c] as f64, pd[c] as f64);
            let rel = (x - y).abs() / (x.abs().max(y.abs()) + 1e-9);
            worst = worst.max(rel);
            identical += (pa[c] == pd[c]) as usize;
        }
    }
    eprintln!("worst relative pixel difference {worst:.3e}; {identical} of {} values identical", 3 * a.pixels.len());
    assert!(worst <= 1e-6, "splatted image differs from the driver's by {worst:.3e} (relative)");
    assert!(a.mean()[0] > 0.05, "a non-trivial image");
}
