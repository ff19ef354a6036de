//! `bicluster info`: loads a scene (parse, build, BVH) and prints its counts, the warnings
//! and the time and peak memory of each stage.

use crate::accel::policy::BuildQuality;
use crate::accel::Backend;
use crate::diag::Result;
use crate::scene::{load_scene, LoadOptions, SceneCounts};
use crate::stats::{StageTimer, StageTiming};
use std::path::PathBuf;

#[derive(clap::Args, Debug)]
pub struct InfoArgs {
    /// The pbrt-v3 scene file.
    pub scene: PathBuf,
    /// Print one JSON object instead of text.
    #[arg(long)]
    pub json: bool,
    /// Turn warnings into errors.
    #[arg(long)]
    pub strict: bool,
    /// BVH build for the bvh stage: auto (what `render` uses: binned, or PLOC where many
    /// triangles are large), binned (quickest to build), paired (PLOC medium over pairs of
    /// small triangles, from 100 k triangles), fast, medium or slow.
    #[arg(long, default_value = "auto")]
    pub bvh: String,
    /// Ray backend for the bvh stage: native (the own BVH, built by --bvh), embree (built
    /// with the `embree` feature) or auto (what `render` uses: embree where compiled in).
    #[arg(long, default_value = "auto", value_parser = Backend::parse)]
    pub accel: Backend,
}

#[derive(serde::Serialize)]
struct InfoJson<'a> {
    scene: String,
    #[serde(flatten)]
    counts: &'a SceneCounts,
    /// The ray backend: "native" or "embree".
    accel: &'static str,
    /// The BVH builder used (`auto` resolved): "binned", "paired", "fast", "medium" or
    /// "slow"; Embree's build for `accel` "embree".
    bvh_builder: String,
    /// Wide nodes of the native BVH (absent for Embree, which does not say).
    #[serde(skip_serializing_if = "Option::is_none")]
    bvh_nodes: Option<usize>,
    /// Each kind of warning once, at its first location, `(and N more like it)` after it
    /// when it repeats (see `diag::group_repeats`).
    warnings: Vec<String>,
    /// Every warning, repeats included.
    warnings_total: usize,
    timings: &'a [StageTiming],
}

pub fn run(args: InfoArgs) -> Result<i32> {
    let Some(quality) = BuildQuality::from_name(&args.bvh) else {
        let names: Vec<&str> = BuildQuality::NAMES.iter().map(|(n, _)| *n).collect();
        let (last, rest) = names.split_last().expect("builders");
        return Err(crate::diag::Error::new(format!("--bvh {}: expected {} or {}", args.bvh, rest.join(", "), last)));
    };
    let mut scene = load_scene(&args.scene, &LoadOptions { strict: args.strict })?;
    let t = StageTimer::start("bvh");
    let accel = crate::accel::build(&scene, args.accel, quality)?;
    let bvh_tris = accel.triangle_count();
    let structure = accel.structure();
    let (builder, nodes) = (structure.builder.clone(), structure.nodes);
    scene.timings.push(t.finish());
    // Neither the BVH nor the scene is dropped: the process exits right after printing, and
    // the OS takes the memory back at once, while freeing it buffer by buffer costs wall time.
    std::mem::forget(accel);
    let warnings: Vec<String> = crate::diag::group_repeats(&scene.warnings).iter().map(|w| w.to_string()).collect();
    let warnings_total = scene.warnings.len();
    if args.json {
        let j = InfoJson {
            scene: args.scene.display().to_string(),
            counts: &scene.counts,
            accel: structure.backend,
            bvh_builder: builder,
            bvh_nodes: nodes,
            warnings,
            warnings_total,
            timings: &scene.timings,
        };
        println!("{}", serde_json::to_string(&j).map_err(|e| crate::diag::Error::new(e.to_string()))?);
        std::mem::forget(scene);
        return Ok(0);
    }
    for w in &warnings {
        eprintln!("{}", w);
    }
    let c = &scene.counts;
    println!("scene          {}", args.scene.display());
    println!("mesh triangles {} (pbrt-v3's \"Triangles per triangle mesh\")", c.mesh_triangles);
    println!("triangles      {} in the BVH ({} degenerate dropped)", bvh_tris, c.degenerate_triangles);
    match nodes {
        Some(nodes) => {
            let auto = if args.bvh == "auto" { " (auto)" } else { "" };
            println!("bvh            {}{}, {} wide nodes", builder, auto, nodes);
        }
        None => println!("bvh            {}", builder),
    }
    println!("meshes         {}", c.meshes);
    println!("objects        {} ({} instances)", c.objects, c.instances);
    println!("lights         {} ({} area lights)", c.lights, scene.area_lights.len());
    println!("materials      {}", c.materials);
    println!("textures       {}", c.textures);
    if warnings.len() == warnings_total {
        println!("warnings       {}", warnings_total);
    } else {
        let kinds = if warnings.len() == 1 { "kind" } else { "kinds" };
        println!("warnings       {} ({} {})", warnings_total, warnings.len(), kinds);
    }
    let mut total = 0.0;
    for t in &scene.timings {
        total += t.seconds;
        println!("stage {:<8} {:>8.3} s   peak {:>8.1} MiB", t.stage, t.seconds, t.peak_rss_bytes as f64 / (1024.0 * 1024.0));
    }
    println!("total          {:>8.3} s", total);
    std::mem::forget(scene);
    Ok(0)
}
