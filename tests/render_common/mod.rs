//! Scenes built in code for render tests (no parser involved), and small helpers.
#![allow(dead_code)]

use bicluster::accel::cwbvh::CwBvhAccel;
use bicluster::cli::render::{render_scene, RenderArgs, Rendered};
use bicluster::diag::Diagnostics;
use bicluster::geometry::{Bounds3, Mat4, Rgb, Vec2, Vec3};
use bicluster::scene::*;
use std::f32::consts::PI;

/// A lat-long sphere of `radius` at `center` with `nphi` x `ntheta` quads (poles as fans),
/// geometric normals only (no shading normals).
pub fn sphere_mesh(center: Vec3, radius: f32, nphi: u32, ntheta: u32) -> Mesh {
    let mut p = Vec::new();
    let mut uv = Vec::new();
    for j in 0..=ntheta {
        let theta = PI * j as f32 / ntheta as f32;
        for i in 0..nphi {
            let phi = 2.0 * PI * i as f32 / nphi as f32;
            p.push(center + radius * Vec3::new(theta.sin() * phi.cos(), theta.sin() * phi.sin(), theta.cos()));
            uv.push(Vec2::new(i as f32 / nphi as f32, j as f32 / ntheta as f32));
        }
    }
    let mut indices = Vec::new();
    for j in 0..ntheta {
        for i in 0..nphi {
            let a = j * nphi + i;
            let b = j * nphi + (i + 1) % nphi;
            let c = (j + 1) * nphi + i;
            let d = (j + 1) * nphi + (i + 1) % nphi;
            if j != 0 {
                indices.push([a, b, d]);
            }
            if j != ntheta - 1 {
                indices.push([a, d, c]);
            }
        }
    }
    Mesh { p, n: None, uv: Some(uv), indices, material: 0, area_light: None, alpha: None, flip_normal: false, loc: None }
}

pub fn matte(kd: Rgb) -> Material {
    Material { name: "matte".into(), kd: TexRef::Constant(kd), bump: None, black: false }
}

pub fn base_scene(meshes: Vec<Mesh>, materials: Vec<Material>, lights: Vec<Light>, camera_to_world: Mat4, projection: Projection, res: (u32, u32), spp: u32) -> Scene {
    let mut bounds = Bounds3::EMPTY;
    for m in &meshes {
        for p in &m.p {
            bounds = bounds.union_point(*p);
        }
    }
    Scene {
        meshes: meshes.into(),
        materials,
        float_textures: vec![],
        spectrum_textures: vec![],
        area_lights: vec![],
        lights,
        camera: CameraDesc { projection, camera_to_world, ..Default::default() },
        film: FilmDesc { xres: res.0, yres: res.1, filename: "test.exr".into(), ..Default::default() },
        sampler: SamplerDesc { name: "sobol".into(), pixel_samples: spp },
        filter: FilterDesc::default(),
        integrator: IntegratorDesc { name: "path".into(), params: ParamSet::default(), loc: None },
        bounds,
        counts: SceneCounts::default(),
        warnings: vec![],
        timings: vec![],
        base_dir: std::env::temp_dir(),
    }
}

/// Renders with the given command-line style arguments (quiet, no files).
pub fn render(scene: &Scene, args: RenderArgs) -> Rendered {
    let mut scene = scene.clone();
    let accel = CwBvhAccel::build(&scene);
    let mut diags = Diagnostics::new(false);
    let args = RenderArgs { quiet: true, ..args };
    render_scene(&mut scene, &accel, &args, &mut diags).expect("render")
}

pub fn args(integrator: &str, sets: &[&str], threads: usize) -> RenderArgs {
    RenderArgs {
        integrator: Some(integrator.into()),
        set: sets.iter().map(|s| s.to_string()).collect(),
        nthreads: threads,
        ..Default::default()
    }
}
