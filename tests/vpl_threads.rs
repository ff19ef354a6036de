//! Every integrator gives the same image, bit for bit, at 1, 2 and 3 threads (rayon pools
//! of that size, as `--nthreads` makes them) and when run again: `path`, `direct`, the VPL
//! integrators with surface and lighttrace VPLs, each with `direct=sampled` and
//! `direct=vpl`, `pbgi`'s light cuts (stochastic visibility) and `bidir`'s shading tree on
//! top of the same pipeline, and a multi-view camera (one shading-point set over two views). Random streams are keyed by (seed, index), never by thread, and
//! parallel results are joined in a fixed order (ARCHITECTURE.md, "Rules the code keeps"),
//! so no tolerance: the f32 pixels must be equal (compared as bits; 3 threads on this
//! 2-core machine also checks an uneven split of the work). The VPL count, the rays traced
//! and the `errorpoints` figures must be equal as well.

use bicluster::accel::cwbvh::CwBvhAccel;
use bicluster::cli::render::{render_scene, RenderArgs};
use bicluster::diag::Diagnostics;
use bicluster::integrators::pipeline::VPLS;
use bicluster::scene::{load_scene, LoadOptions};

#[test]
fn vpl_images_are_identical_at_1_2_and_3_threads() {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/pbrt-scenes/cornell-sphere.pbrt");
    let scene = load_scene(path.as_ref(), &LoadOptions::default()).expect("bundled scene loads");
    let accel = CwBvhAccel::build(&scene);
    let cases: &[(&str, &[&str])] = &[
        ("vpl", &["mode=surface", "nvpls=3000"]),
        ("vpl", &["mode=surface", "nvpls=3000", "direct=vpl", "directvpls=1000"]),
        ("vpl", &["mode=lighttrace", "nvpls=3000", "maxdepth=3"]),
        ("vpl", &["mode=lighttrace", "nvpls=3000", "maxdepth=3", "direct=vpl", "directvpls=1000"]),
        ("pbgi", &["mode=surface", "nvpls=3000", "direct=vpl", "directvpls=1000", "errorpoints=64"]),
        ("bidir", &["mode=surface", "nvpls=3000", "direct=vpl", "directvpls=1000", "errorpoints=64"]),
        ("path", &["maxdepth=3"]),
        ("direct", &[]),
    ];
    for ((integrator, sets), views) in cases.iter().map(|c| (c, None)).chain([(&("bidir", &["nvpls=2000"][..]), Some("2x1")), (&("vpl", &["nvpls=2000"][..]), Some("2x1"))]) {
        let mut images = Vec::new();
        // The last run repeats the first: the same bytes again, not only across threads.
        for threads in [1, 2, 3, 1] {
            let mut s = scene.clone();
            let args = RenderArgs {
                cropwindow: Some(vec!["0.1".into(), "0.9".into(), "0".into(), "1".into()]),
                views: views.map(String::from),
                baseline: views.map(|_| 0.1),
                ..bicluster::testdata::small_render_args(integrator, sets, 3, threads)
            };
            let r = render_scene(&mut s, &accel, &args, &mut Diagnostics::new(false)).expect("render");
            assert_eq!(r.stats.threads, threads);
            let bits = bicluster::testdata::pixel_bits(&r.image);
            assert!(r.image.mean()[0] > 0.0);
            images.push((bits, r.stats.counter(&VPLS), r.stats.rays, r.stats.error_vs_exact));
        }
        eprintln!("{integrator} {sets:?}: {} VPLs, {:?}", images[0].1, images[0].2);
        for (t, im) in ["2 threads", "3 threads", "the repeated run"].iter().zip(&images[1..]) {
            assert!(im.0 == images[0].0, "{integrator} {sets:?}: the image at {t} differs from 1 thread");
            // The VPL set, the rays traced and the error figures are the same too.
            assert_eq!(im.1, images[0].1, "{integrator} {sets:?}: VPL count at {t}");
            assert_eq!(im.2, images[0].2, "{integrator} {sets:?}: rays at {t}");
            assert_eq!(im.3, images[0].3, "{integrator} {sets:?}: errorpoints at {t}");
        }
    }
}
