//! The camera's shading points: for every camera sample of the film's sample bounds, the
//! first hit, produced once and shared by every VPL integrator (vpl, pbgi, bidir).
//!
//! Camera samples are drawn exactly as the per-sample driver of `integrators` draws them
//! (sampler at (pixel, index); film 2D, then lens 2D), so VPL images and path-traced images
//! see the same camera rays. Two kinds of record come out:
//! - *shading points* (diffuse hits with non-zero albedo), a structure of arrays: position,
//!   shading normal (bump-mapped, on the camera's side), geometric normal (same side, for
//!   shadow-ray offsets), albedo, direction to the camera, sample weight, pixel, raster
//!   position and own-pixel filter weight, and the radiance the hit emits toward the camera;
//! - *other samples* (misses, black materials): only their emission or environment radiance.
//!
//! Every camera sample ends as exactly one film sample ([`ShadingPoints::splat`]), so pixel
//! filter-weight sums stay right. About 96 bytes per shading point.

use crate::accel::Accel;
use crate::camera::{Camera, CameraSample};
use crate::film::{Film, FilmSample};
use crate::geometry::{Rgb, Vec2, Vec3};
use crate::lights::SceneLights;
use crate::sampling::{Sampler, SamplerSettings};
use crate::scene::materials::bump_shading_normal;
use crate::scene::Scene;
use rayon::prelude::*;

#[derive(Clone, Debug, Default, PartialEq)]
pub struct ShadingPoints {
    pub position: Vec<Vec3>,
    /// Shading normal, bump-mapped, turned to the camera's side of the surface.
    pub normal: Vec<Vec3>,
    /// Geometric normal on the camera's side.
    pub ng: Vec<Vec3>,
    pub albedo: Vec<Rgb>,
    /// Unit direction from the point toward the camera ray's origin.
    pub wo: Vec<Vec3>,
    /// Camera-sample weight (pbrt-v3's cameras: 1) over nothing else: the film divides by
    /// the filter-weight sum, which is the pixel estimate's normalisation.
    pub weight: Vec<f32>,
    /// The pixel whose sample this is (may lie outside the crop; the filter reaches in).
    pub pixel: Vec<[i32; 2]>,
    /// Raster position of the camera sample.
    pub p_film: Vec<Vec2>,
    /// Filter weight of the sample at its own pixel centre.
    pub filter_weight: Vec<f32>,
    /// Radiance emitted toward the camera at the hit (area lights seen directly).
    pub emitted: Vec<Rgb>,
    /// Camera samples that are no shading point, with their (emitted or environment) radiance.
    pub others: Vec<FilmSample>,
    /// All camera samples (shading points + others).
    pub camera_samples: u64,
}

struct Row {
    pts: ShadingPoints,
    rays: u64,
}

impl ShadingPoints {
    pub fn len(&self) -> usize {
        self.position.len()
    }
    pub fn is_empty(&self) -> bool {
        self.position.is_empty()
    }

    /// Traces every camera sample of `film.sample_bounds()`. Returns the points and the
    /// number of camera rays traced. Deterministic at any thread count (rows in order).
    pub fn generate(
        scene: &Scene,
        accel: &dyn Accel,
        lights: &SceneLights,
        camera: &Camera,
        film: &Film,
        sampler: &SamplerSettings,
    ) -> (ShadingPoints, u64) {
        let b = film.sample_bounds();
        let rows: Vec<Row> = (b.min[1]..b.max[1])
            .into_par_iter()
            .map(|y| {
                let mut s = Sampler::new(sampler);
                let mut row = Row { pts: ShadingPoints::default(), rays: 0 };
                for x in b.min[0]..b.max[0] {
                    for i in 0..sampler.spp {
                        s.start_pixel_sample(x, y, i);
                        let p_film = Vec2::new(x as f32, y as f32) + s.get_2d();
                        let p_lens = s.get_2d();
                        let ray = camera.generate_ray(&CameraSample { p_film, p_lens });
                        row.rays += 1;
                        row.pts.camera_samples += 1;
                        let wo = -ray.d;
                        let Some(hit) = accel.intersect(&ray) else {
                            row.pts.others.push(FilmSample { p_film, l: lights.le_escape(ray.d), weight: 1.0 });
                            continue;
                        };
                        let le = lights.le_area(&hit, wo);
                        let rho = crate::vpl::albedo(scene, hit.material, hit.uv, hit.p);
                        if rho.max_element() <= 0.0 {
                            row.pts.others.push(FilmSample { p_film, l: le, weight: 1.0 });
                            continue;
                        }
                        let mut ns = hit.ns;
                        if let Some(bump) = scene.materials.get(hit.material as usize).and_then(|m| m.bump) {
                            ns = bump_shading_normal(&scene.float_textures, bump, hit.p, ns, hit.dpdu, hit.dpdv, hit.uv);
                        }
                        let ng = if hit.ng.dot(wo) < 0.0 { -hit.ng } else { hit.ng };
                        if ns.dot(ng) < 0.0 {
                            ns = -ns;
                        }
                        let p = &mut row.pts;
                        p.position.push(hit.p);
                        p.normal.push(ns);
                        p.ng.push(ng);
                        p.albedo.push(rho);
                        p.wo.push(wo);
                        p.weight.push(1.0);
                        p.pixel.push([x, y]);
                        p.p_film.push(p_film);
                        p.filter_weight.push(film.filter.eval(p_film - Vec2::new(x as f32 + 0.5, y as f32 + 0.5)));
                        p.emitted.push(le);
                    }
                }
                row
            })
            .collect();
        let mut out = ShadingPoints::default();
        let mut rays = 0;
        for r in rows {
            rays += r.rays;
            out.append(r.pts);
        }
        (out, rays)
    }

    fn append(&mut self, o: ShadingPoints) {
        self.position.extend(o.position);
        self.normal.extend(o.normal);
        self.ng.extend(o.ng);
        self.albedo.extend(o.albedo);
        self.wo.extend(o.wo);
        self.weight.extend(o.weight);
        self.pixel.extend(o.pixel);
        self.p_film.extend(o.p_film);
        self.filter_weight.extend(o.filter_weight);
        self.emitted.extend(o.emitted);
        self.others.extend(o.others);
        self.camera_samples += o.camera_samples;
    }

    /// Adds every camera sample to the film: the others with their radiance, shading point i
    /// with `emitted[i] + reflected[i]`. `reflected` has one entry per shading point.
    pub fn splat(&self, film: &mut Film, reflected: &[Rgb]) {
        assert_eq!(reflected.len(), self.len(), "one reflected radiance per shading point");
        let mut samples = Vec::with_capacity(self.others.len() + self.len());
        samples.extend_from_slice(&self.others);
        for i in 0..self.len() {
            samples.push(FilmSample { p_film: self.p_film[i], l: self.emitted[i] + reflected[i], weight: self.weight[i] });
        }
        film.add_samples(&samples);
    }
}
