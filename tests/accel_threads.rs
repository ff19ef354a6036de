//! Every integrator gives the same image, bit for bit, at 1, 2 and 3 threads on every ray
//! backend this build has (`native`; `embree` with `--features embree`): a backend's answers
//! may not depend on which thread asks or in what order (Embree's BVH is built once, before
//! the render's pool; its traversal is read-only). The pattern of tests/vpl_threads.rs,
//! which covers the VPL pipeline's own variants on the native backend.

use bicluster::accel::policy::BuildQuality;
use bicluster::accel::{build, Backend};
use bicluster::cli::render::render_scene;
use bicluster::diag::Diagnostics;
use bicluster::scene::{load_scene, LoadOptions};

#[test]
fn every_integrator_is_deterministic_on_every_backend() {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/pbrt-scenes/cornell-sphere.pbrt");
    let scene = load_scene(path.as_ref(), &LoadOptions::default()).expect("bundled scene loads");
    let mut backends = vec![Backend::Native];
    if Backend::EMBREE_BUILT {
        backends.push(Backend::Embree);
    }
    let cases: &[(&str, &[&str])] = &[
        ("path", &["maxdepth=3"]),
        ("direct", &[]),
        ("vpl", &["nvpls=2000"]),
        ("pbgi", &["nvpls=2000", "errorpoints=32"]),
        ("bidir", &["nvpls=2000", "errorpoints=32"]),
    ];
    for &backend in &backends {
        let accel = build(&scene, backend, BuildQuality::Auto).expect("backend builds");
        for (integrator, sets) in cases {
            let mut images = Vec::new();
            for threads in [1, 2, 3] {
                let mut s = scene.clone();
                let args = bicluster::testdata::small_render_args(integrator, sets, 5, threads);
                let r = render_scene(&mut s, &*accel, &args, &mut Diagnostics::new(false)).expect("render");
                let bits = bicluster::testdata::pixel_bits(&r.image);
                assert!(r.image.mean()[0] > 0.0, "{backend:?} {integrator}: black image");
                images.push((bits, r.stats.rays, r.stats.error_vs_exact));
            }
            for (t, im) in [2, 3].iter().zip(&images[1..]) {
                assert!(im.0 == images[0].0, "{backend:?} {integrator}: the image at {t} threads differs from 1 thread");
                assert_eq!(im.1, images[0].1, "{backend:?} {integrator}: rays at {t} threads");
                assert_eq!(im.2, images[0].2, "{backend:?} {integrator}: errorpoints at {t} threads");
            }
        }
    }
}
