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
//! filter-weight sums stay right. 92 bytes per shading point ([`BYTES_PER_POINT`]).
//!
//! A multi-view camera (stereo pair, light field) puts every view's points into the one
//! set, view after view ([`CameraHits::generate_views`]); `views` records each view's range
//! of points and of other samples, and [`CameraHits::splat_views`] adds each view's samples
//! to that view's own film only, so no filter reaches across views.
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
    sample_key_view(0, x, y, i)
}

/// [`sample_key`] of view `view` of a multi-view camera: distinct for every view, and view
/// 0's is the single-view key (a single camera's points draw what they always drew).
#[inline]
pub fn sample_key_view(view: u32, x: i32, y: i32, i: u32) -> u64 {
    crate::sampling::rng::hash_words(&[(x as u32 as u64) | ((y as u32 as u64) << 32), i as u64 | ((view as u64) << 32)])
}

impl ShadingPoints {
    /// Point `i` as a receiving surface point (position and both normals).
    #[inline]
    pub fn surface(&self, i: usize) -> crate::geometry::SurfacePoint {
        crate::geometry::SurfacePoint { p: self.position[i], n: self.normal[i], ng: self.ng[i] }
    }
}

/// Bytes one shading point takes in [`ShadingPoints`] (the SoA columns).
pub const BYTES_PER_POINT: u64 = (4 * 12 + 12 + 4 + 8 + 12 + 8) as u64;

/// Bytes one non-shading camera sample takes in [`CameraHits::others`].
pub const BYTES_PER_OTHER: u64 = std::mem::size_of::<FilmSample>() as u64;

/// Where one view's records are in a [`CameraHits`].
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ViewRange {
    pub points: std::ops::Range<usize>,
    pub others: std::ops::Range<usize>,
}

/// Every camera sample of a frame: the shading points and the samples that are none.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct CameraHits {
    pub points: ShadingPoints,
    /// Camera samples that are no shading point, with their (emitted or environment) radiance.
    pub others: Vec<FilmSample>,
    /// All camera samples (shading points + others).
    pub camera_samples: u64,
    /// Each view's records, in view order (one entry for a single camera).
    pub views: Vec<ViewRange>,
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
        Self::generate_views(scene, accel, lights, &[(camera, film)], sampler)
    }

    /// [`generate`](Self::generate) for several views, each a camera with its film: view v's
    /// points follow view v-1's, keyed by [`sample_key_view`]. Every view draws its camera
    /// samples (film and lens positions) as a single camera would: the views of a light
    /// field share one pixel-sample pattern, and each view is the single-view render of its
    /// camera but for the keys of its points' random streams.
    pub fn generate_views(
        scene: &Scene,
        accel: &dyn Accel,
        lights: &SceneLights,
        views: &[(&Camera, &Film)],
        sampler: &SamplerSettings,
    ) -> (CameraHits, u64) {
        // The points' columns reserved once for every camera sample (an upper bound: pages
        // never written are never resident), each view's rows appended as it is traced, so
        // the resident peak is the points plus one view's rows; the other samples grow.
        let bound: usize = views.iter().map(|(_, f)| f.sample_bounds().area() as usize).sum::<usize>() * sampler.spp as usize;
        let mut out = CameraHits { points: ShadingPoints::with_capacity(bound), ..Default::default() };
        for (v, (camera, film)) in views.iter().enumerate() {
            let (p0, o0) = (out.points.len(), out.others.len());
            Self::generate_view(scene, accel, lights, camera, film, sampler, v as u32, &mut out);
            out.views.push(ViewRange { points: p0..out.points.len(), others: o0..out.others.len() });
        }
        let rays = out.camera_samples;
        (out, rays)
    }

    #[allow(clippy::too_many_arguments)]
    fn generate_view(
        scene: &Scene,
        accel: &dyn Accel,
        lights: &SceneLights,
        camera: &Camera,
        film: &Film,
        sampler: &SamplerSettings,
        view: u32,
        out: &mut CameraHits,
    ) {
        let b = film.sample_bounds();
        // Rows in parallel, in batches appended in order: a batch's rows are all that is
        // held twice.
        let batch = 64;
        let mut y0 = b.min[1];
        while y0 < b.max[1] {
            let y1 = (y0 + batch).min(b.max[1]);
            let rows = Self::trace_rows(scene, accel, lights, camera, b, y0..y1, sampler, view);
            for r in rows {
                out.points.append(r.points);
                out.others.extend(r.others);
                out.camera_samples += r.camera_samples;
            }
            y0 = y1;
        }
    }

    #[allow(clippy::too_many_arguments)]
    fn trace_rows(
        scene: &Scene,
        accel: &dyn Accel,
        lights: &SceneLights,
        camera: &Camera,
        b: crate::film::Bounds2i,
        ys: std::ops::Range<i32>,
        sampler: &SamplerSettings,
        view: u32,
    ) -> Vec<CameraHits> {
        let rows: Vec<CameraHits> = ys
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
                        row.points.push(ShadingPoint { position: hit.p, normal: ns, ng, albedo: rho, wo, weight: 1.0, p_film, emitted: le, key: sample_key_view(view, x, y, i) });
                    }
                }
                row
            })
            .collect();
        rows
    }

    /// The camera samples of the raster rows above `row` (a single view): what an
    /// interrupted gather that finished every point before the first of row `row` splats
    /// whole. Points and others are in camera order, so the points kept are a prefix.
    pub fn rows_before(&self, row: f32) -> CameraHits {
        let above = |p: Vec2| p.y.floor() < row;
        let k = self.points.p_film.iter().take_while(|p| above(**p)).count();
        let points = self.points.gather(&(0..k as u32).collect::<Vec<_>>());
        let others: Vec<FilmSample> = self.others.iter().filter(|o| above(o.p_film)).copied().collect();
        let views = vec![ViewRange { points: 0..points.len(), others: 0..others.len() }];
        CameraHits { camera_samples: (points.len() + others.len()) as u64, points, others, views }
    }

    /// Adds every camera sample to the film: the others with their radiance, shading point i
    /// with `emitted[i] + reflected[i]`. `reflected` has one entry per shading point.
    /// For a single view (use [`splat_views`](Self::splat_views) for several).
    pub fn splat(&self, film: &mut Film, reflected: &[Rgb]) {
        assert!(self.views.len() <= 1, "splat: {} views need one film each (splat_views)", self.views.len());
        self.splat_views(std::slice::from_mut(film), reflected);
    }

    /// Adds each view's camera samples to `films[view]` (one film per view, in view order).
    pub fn splat_views(&self, films: &mut [Film], reflected: &[Rgb]) {
        let p = &self.points;
        assert_eq!(reflected.len(), p.len(), "one reflected radiance per shading point");
        let whole = [ViewRange { points: 0..p.len(), others: 0..self.others.len() }];
        let views: &[ViewRange] = if self.views.is_empty() { &whole } else { &self.views };
        assert_eq!(views.len(), films.len(), "one film per view");
        for (v, film) in views.iter().zip(films) {
            let mut samples = Vec::with_capacity(v.others.len() + v.points.len());
            samples.extend_from_slice(&self.others[v.others.clone()]);
            for i in v.points.clone() {
                samples.push(FilmSample { p_film: p.p_film[i], l: p.emitted[i] + reflected[i], weight: p.weight[i] });
            }
            film.add_samples(&samples);
        }
    }
}
