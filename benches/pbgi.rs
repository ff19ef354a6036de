//! `pbgi` on the conference room (shared/scenes/conference/conference.pbrt), surface-mode
//! VPLs with VSL radii (seed 3, as `benches/vpl.rs`), generated once outside the timed loops:
//! - `light_tree_build_100k`, `light_tree_build_1m`: `LightTree::build` with the default
//!   parameters (leaf size 8, order-2 SH of A(ω) and I(ω), hybrid lobes); throughput in
//!   VPLs per second.
//! - `shade_64x40_100k`: the light cuts of every shading point of a 64x40 frame (1 spp) over
//!   a prebuilt tree of 100 k VPLs, default thresholds (εL 0.01, ε̃L 0.1), stochastic
//!   visibility; throughput in shading points per second.
//! - `gather_pbgi_64x40_100k`, `gather_bidir_64x40_100k`: the whole gather of `pbgi` and of
//!   `bidir` (Figure 7 thresholds) on those points and VPLs, light-tree build included (and
//!   bidir's shading-tree build), side by side; throughput in shading points per second.
//!
//! Then, printed and not asserted: the light-tree build rates, the whole gather (tree
//! build included), the cuts alone in each visibility mode (what visibility costs), and
//! `pbgi` against `vpl` (the exact sum) side by side on a 16x10 crop of that frame with the
//! same VPLs: the ratio of their shading times (with and without the tree build) and
//! `pbgi`'s error against the exact sum (`errorpoints`' figures, over every point of the
//! crop).
//!
//! Each benchmark runs twice: in wall time (`wall/...`) and in the process's CPU time
//! (`cpu/...`, all threads: the work here is parallel, so the calling thread's CPU time
//! of `benches/tokenizer.rs` would miss most of it). On the shared, oversubscribed 2-core
//! machine the CPU-time figure says what the code costs, the wall-time one what this run
//! got; the printed figures give both.
//! Run with 2 threads: `RAYON_NUM_THREADS=2 cargo bench --bench pbgi`.

mod common;

use bicluster::accel::cwbvh::CwBvhAccel;
use common::{CpuTime, PROCESS_CPU};
use bicluster::camera::Camera;
use bicluster::cluster::light_tree::{LightTree, LightTreeParams};
use bicluster::film::{Film, Filter};
use bicluster::geometry::Rgb;
use bicluster::integrators::bidir::{BidirSettings, Bidirectional};
use bicluster::cluster::cut::{CutSettings, DirectPairs, ShadingCriteria, Visibility};
use bicluster::integrators::pbgi::{cut_at_point, LightCuts};
use bicluster::integrators::pipeline::{relative_errors, Gather, GatherContext};
use bicluster::lights::{luminance, LightStrategy, SceneLights};
use bicluster::sampling::{SamplerKind, SamplerSettings};
use bicluster::scene::{load_scene, LoadOptions};
use bicluster::shading_points::{CameraHits, ShadingPoints};
use bicluster::stats::{process_cpu_seconds, Progress, RenderStats};
use bicluster::vpl::vsl::{self, VplEval};
use bicluster::vpl::{generate, VplMode, VplParams, VplSet};
use criterion::measurement::Measurement;
use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use rayon::prelude::*;
use std::sync::OnceLock;
use std::time::Instant;

/// Wall and process CPU seconds of `f`, and its result.
fn timed<T>(f: impl FnOnce() -> T) -> (T, f64, f64) {
    let (c, t) = (process_cpu_seconds(), Instant::now());
    let r = f();
    (r, t.elapsed().as_secs_f64(), process_cpu_seconds() - c)
}

fn cuts(tree: &LightTree, cut: &CutSettings, accel: &CwBvhAccel, pts: &ShadingPoints, seed: u64) -> Vec<Rgb> {
    (0..pts.len())
        .into_par_iter()
        .with_min_len(64)
        .map_init(Vec::new, |stack, i| vsl::reflected(pts.albedo[i], cut_at_point(tree, cut, VplEval::Vsl, accel, pts, i, seed, stack).0))
        .collect()
}

/// The scene, its VPLs and shading points, made once for both clocks.
struct Setup {
    accel: CwBvhAccel,
    v100k: VplSet,
    v1m: VplSet,
    pts: ShadingPoints,
    tree: LightTree<'static>,
}

const SEED: u64 = 3;

fn tree_params() -> LightTreeParams {
    LightTreeParams::default()
}

fn cut_settings() -> CutSettings {
    CutSettings { epsl: 0.01, epsltilde: 0.1, tree: tree_params(), visibility: Visibility::Stochastic, shading: ShadingCriteria::POINTS_ONLY, error: None }
}

/// Figure 7's shading thresholds over `cut_settings`.
fn bidir_settings() -> BidirSettings {
    BidirSettings { cut: CutSettings { shading: ShadingCriteria { epsetilde: 1e-4, alpha: 0.1, hybrid: true, direct: DirectPairs::Points }, ..cut_settings() }, shading_leafsize: 8 }
}

fn setup() -> &'static Setup {
    static S: OnceLock<Setup> = OnceLock::new();
    S.get_or_init(|| {
        let path = bicluster::testdata::Pack::Scenes.dir().join("conference/conference.pbrt");
        let mut scene = load_scene(&path, &LoadOptions::default()).expect("conference loads");
        let accel = CwBvhAccel::build(&scene);
        let lights = SceneLights::new(&scene, &accel, LightStrategy::Power);
        let params = |count| VplParams { mode: VplMode::Surface, count, max_depth: 1, light_samples: 1, seed: SEED, vsl_k: 8, vsl_scale: 1.0 };
        let (v100k, _) = generate(&scene, &accel, &lights, &params(100_000)).unwrap();
        let (v1m, _) = generate(&scene, &accel, &lights, &params(1_000_000)).unwrap();
        scene.film.xres = 64;
        scene.film.yres = 40;
        scene.film.crop_window = [0.0, 1.0, 0.0, 1.0];
        let film = Film::new(&scene.film, Filter::new(&scene.filter));
        let camera = Camera::new(&scene.camera, &scene.film).unwrap();
        let sampler = SamplerSettings { kind: SamplerKind::Sobol, spp: 1, seed: 0 };
        let pts = CameraHits::generate(&scene, &accel, &lights, &camera, &film, &sampler).0.points;
        let tree = LightTree::build(&v100k, Default::default(), tree_params());
        Setup { accel, v100k, v1m, pts, tree }
    })
}

fn bench<M: Measurement>(c: &mut Criterion<M>, clock: &str) {
    let s = setup();
    let mut g = c.benchmark_group(format!("{clock}/pbgi"));
    g.sample_size(10);
    for (name, v) in [("light_tree_build_100k", &s.v100k), ("light_tree_build_1m", &s.v1m)] {
        g.throughput(Throughput::Elements(v.len() as u64));
        g.bench_function(name, |b| b.iter(|| LightTree::build(v, Default::default(), tree_params())));
    }
    g.throughput(Throughput::Elements(s.pts.len() as u64));
    g.bench_function("shade_64x40_100k", |b| b.iter(|| cuts(&s.tree, &cut_settings(), &s.accel, &s.pts, SEED)));
    let progress = Progress::hidden();
    let gc = GatherContext { accel: &s.accel, vpls: &s.tree.vpls, light_tree: Some(&s.tree), deltas: &[], points: &s.pts, eval: VplEval::Vsl, seed: SEED, threads: rayon::current_num_threads(), progress: &progress, budget: Default::default() };
    g.bench_function("gather_pbgi_64x40_100k", |b| b.iter(|| LightCuts(cut_settings()).gather(&gc, &mut RenderStats::default()).unwrap()));
    g.bench_function("gather_bidir_64x40_100k", |b| b.iter(|| Bidirectional(bidir_settings()).gather(&gc, &mut RenderStats::default()).unwrap()));
    g.finish();
}

fn bench_wall(c: &mut Criterion) {
    bench(c, "wall");
    report();
}

fn bench_cpu(c: &mut Criterion<CpuTime>) {
    bench(c, "cpu")
}

/// The printed figures (not asserted).
fn report() {
    let Setup { accel, v100k, v1m, pts, tree } = setup();
    let (seed, cut, tp) = (SEED, cut_settings(), tree_params());
    let threads = rayon::current_num_threads();
    let build = |v: &VplSet| {
        let reps = 3;
        let (_, w, c) = timed(|| (0..reps).for_each(|_| drop(LightTree::build(v, Default::default(), tp))));
        (v.len() as f64 * reps as f64 / w / 1e6, v.len() as f64 * reps as f64 / c / 1e6)
    };
    for v in [v100k, v1m] {
        let (w, c) = build(v);
        println!("light tree build, {} VPLs: {w:.2} M VPLs/s wall, {c:.2} M VPLs/s per CPU second ({threads} threads)", v.len());
    }

    // The whole gather as `pbgi` runs it (cuts, statistics; the pipeline builds the tree).
    let progress = Progress::hidden();
    let t_tree = timed(|| LightTree::build(v100k, Default::default(), tp)).1;
    let gc = GatherContext { accel, vpls: &tree.vpls, light_tree: Some(tree), deltas: &[], points: pts, eval: VplEval::Vsl, seed, threads, progress: &progress, budget: Default::default() };
    let mut st = RenderStats::default();
    let (_, w, cpu) = timed(|| LightCuts(cut).gather(&gc, &mut st).unwrap());
    println!(
        "pbgi gather, {} points x {} VPLs: {w:.3} s wall, {cpu:.3} s CPU (the tree's build apart: {t_tree:.3} s wall); {:.0} points/s wall; cut size {:?}; {} shadow rays",
        pts.len(),
        v100k.len(),
        pts.len() as f64 / w,
        st.counters.get(&bicluster::integrators::pbgi::CUT_SIZE),
        st.rays.shadow
    );

    // What the cluster visibility costs: the cuts alone (prebuilt tree) in each mode.
    for vis in [Visibility::Stochastic, Visibility::Centre, Visibility::None] {
        let c = CutSettings { visibility: vis, ..cut };
        let (_, w, cpu) = timed(|| cuts(tree, &c, accel, pts, seed));
        println!("cuts, visibility {vis:?}: {w:.3} s wall, {cpu:.3} s CPU; {:.0} points per CPU second", pts.len() as f64 / cpu);
    }

    // pbgi against vpl on a 16x10 crop in the middle of the frame, the same VPLs and points.
    let crop: Vec<u32> = (0..pts.len() as u32)
        .filter(|&i| {
            let p = pts.p_film[i as usize];
            (24.0..40.0).contains(&p.x) && (15.0..25.0).contains(&p.y)
        })
        .collect();
    let small = pts.gather(&crop);
    let ((exact, rays), w_vpl, c_vpl) = timed(|| bicluster::vpl::brute::shade(accel, &small, v100k, &[], VplEval::Vsl));
    let (approx, w_pbgi, c_pbgi) = timed(|| {
        let mut st = RenderStats::default();
        let gc = GatherContext { points: &small, ..gc };
        LightCuts(cut).gather(&gc, &mut st).unwrap()
    });
    let (_, w_cuts, c_cuts) = timed(|| cuts(tree, &cut, accel, &small, seed));
    let lum = |l: &[Rgb]| l.iter().map(|c| luminance(*c) as f64).collect::<Vec<f64>>();
    let e = relative_errors(&lum(&approx), &lum(&exact), "indirect");
    println!(
        "crop of {} points x {} VPLs: vpl {w_vpl:.3} s wall / {c_vpl:.3} s CPU ({rays} shadow rays), pbgi {w_pbgi:.4} s wall / {c_pbgi:.4} s CPU (the gather, tree prebuilt): pbgi/vpl = {:.4} wall, {:.4} CPU; the cuts alone {w_cuts:.4} s wall / {c_cuts:.4} s CPU: {:.4} / {:.4}; pbgi error vs exact: rel_rmse {:.4}, mean_rel {:.4}, max_rel {:.4}",
        small.len(),
        v100k.len(),
        w_pbgi / w_vpl,
        c_pbgi / c_vpl,
        w_cuts / w_vpl,
        c_cuts / c_vpl,
        e.rel_rmse,
        e.mean_rel,
        e.max_rel
    );
}

criterion_group!(wall, bench_wall);
criterion_group! {
    name = cpu;
    config = Criterion::default().with_measurement(PROCESS_CPU);
    targets = bench_cpu
}
criterion_main!(wall, cpu);
