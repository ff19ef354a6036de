//! The camera's shading points: for every camera sample of the film's sample bounds, the
//! first hit, produced once and shared by every VPL integrator (vpl, pbgi, bidir).
//!
//! Camera rays come from `Camera::pixel_sample_ray`, as for the per-sample driver of
//! `integrators`, so VPL images and path-traced images see the same camera rays. Two kinds
//! of record come out ([`CameraHits`]):
//! - *shading points* (diffuse hits with non-zero albedo), a structure of arrays: position,
//!   shading normal (bump-mapped, on the camera's side), geometric normal (same side, for
//!   shadow-ray offsets), albedo, direction to the camera, sample weight, raster position,
//!   and the radiance the hit emits toward the camera;
//! - *other samples* (misses, black materials): only their emission or environment radiance.
//!
//! Every camera sample ends as exactly one film sample ([`CameraHits::splat`]), so pixel
//! filter-weight sums stay right. 92 bytes per shading point.
//!
//! Points are in camera order (rows of the sample bounds, pixels left to right, samples in
//! order), and every random number drawn for a point is keyed by its camera sample
//! ([`sample_key`]), not by its index: a crop window or a tile of the frame gets the same
//! points with the same radiance as the whole frame, in the same relative order.

use crate::accel::Accel;
use crate::camera::Camera;
use crate::film::{Film, FilmSample};
use crate::geometry::{Rgb, Vec2, Vec3};
use crate::lights::SceneLights;
use crate::sampling::{Sampler, SamplerSettings};
use crate::scene::materials::{albedo, bump_shading_normal};
use crate::scene::Scene;
use rayon::prelude::*;

crate::soa! {
    /// Diffuse camera hits as a structure of arrays.
    pub struct ShadingPoints / ShadingPoint {
        pub position: Vec3,
        /// Shading normal, bump-mapped, turned to the camera's side of the surface.
        pub normal: Vec3,
        /// Geometric normal on the camera's side.
        pub ng: Vec3,
        pub albedo: Rgb,
        /// Unit direction from the point toward the camera ray's origin.
        pub wo: Vec3,
        /// Camera-sample weight (pbrt-v3's cameras: 1) over nothing else: the film divides by
        /// the filter-weight sum, which is the pixel estimate's normalisation.
        pub weight: f32,
        /// Raster position of the camera sample.
        pub p_film: Vec2,
        /// Radiance emitted toward the camera at the hit (area lights seen directly).
        pub emitted: Rgb,
        /// The camera sample's [`sample_key`]: what keys the point's random streams, so
        /// that a point draws the same numbers whatever crop window or tile it is part of.
        pub key: u64,
    }
}

/// The identity of camera sample `i` of pixel (x, y), independent of the crop window, the
/// tile and the point's index: the key of every random stream drawn for that sample's
/// shading point (direct light, light-cut visibility).
#[inline]
pub fn sample_key(x: i32, y: i32, i: u32) -> u64 {
    crate::sampling::rng::hash_words(&[(x as u32 as u64) | ((y as u32 as u64) << 32), i as u64])
}

/// Every camera sample of a frame: the shading points and the samples that are none.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct CameraHits {
    pub points: ShadingPoints,
    /// Camera samples that are no shading point, with their (emitted or environment) radiance.
    pub others: Vec<FilmSample>,
    /// All camera samples (shading points + others).
    pub camera_samples: u64,
}

impl CameraHits {
    /// Traces every camera sample of `film.sample_bounds()`. Returns the hits and the
    /// number of camera rays traced. Deterministic at any thread count (rows in order).
    pub fn generate(
        scene: &Scene,
        accel: &dyn Accel,
        lights: &SceneLights,
        camera: &Camera,
        film: &Film,
        sampler: &SamplerSettings,
    ) -> (CameraHits, u64) {
        let b = film.sample_bounds();
        let rows: Vec<CameraHits> = (b.min[1]..b.max[1])
            .into_par_iter()
            .map(|y| {
                let mut s = Sampler::new(sampler);
                let mut row = CameraHits::default();
                for x in b.min[0]..b.max[0] {
                    for i in 0..sampler.spp {
                        let (p_film, ray) = camera.pixel_sample_ray(&mut s, x, y, i);
                        row.camera_samples += 1;
                        let wo = -ray.d;
                        let Some(hit) = accel.intersect(&ray) else {
                            row.others.push(FilmSample { p_film, l: lights.le_escape(ray.d), weight: 1.0 });
                            continue;
                        };
                        let le = lights.le_area(&hit, wo);
                        let rho = albedo(scene, hit.material, hit.uv, hit.p);
                        if rho.max_element() <= 0.0 {
                            row.others.push(FilmSample { p_film, l: le, weight: 1.0 });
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
                        row.points.push(ShadingPoint { position: hit.p, normal: ns, ng, albedo: rho, wo, weight: 1.0, p_film, emitted: le, key: sample_key(x, y, i) });
                    }
                }
                row
            })
            .collect();
        let mut out = CameraHits::default();
        for r in rows {
            out.points.append(r.points);
            out.others.extend(r.others);
            out.camera_samples += r.camera_samples;
        }
        let rays = out.camera_samples;
        (out, rays)
    }

    /// Adds every camera sample to the film: the others with their radiance, shading point i
    /// with `emitted[i] + reflected[i]`. `reflected` has one entry per shading point.
    pub fn splat(&self, film: &mut Film, reflected: &[Rgb]) {
        let p = &self.points;
        assert_eq!(reflected.len(), p.len(), "one reflected radiance per shading point");
        let mut samples = Vec::with_capacity(self.others.len() + p.len());
        samples.extend_from_slice(&self.others);
        for i in 0..p.len() {
            samples.push(FilmSample { p_film: p.p_film[i], l: p.emitted[i] + reflected[i], weight: p.weight[i] });
        }
        film.add_samples(&samples);
    }
}
