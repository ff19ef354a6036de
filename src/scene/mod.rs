//! The scene as the renderer sees it, built from parsed directives with pbrt-v3's semantics.
//!
//! Everything is in world space: instances are expanded and quadrics tessellated, so the
//! renderer deals with triangle meshes, Lambertian materials, textures and lights only.
//! The builder ([`builder`]) owns pbrt-v3's graphics state; this file holds the result.

use crate::diag::{FileLoc, Warning};
use crate::geometry::{Bounds3, Mat4, Rgb, Vec2, Vec3};
use crate::stats::StageTiming;
use std::sync::Arc;

pub mod builder;
pub mod params;
pub mod shapes;
pub mod materials;
pub mod textures;
pub mod lights;
pub mod spectrum;

pub use builder::{load_scene, LoadOptions};
pub use params::ParamSet;

pub type MaterialId = u32;
pub type FloatTextureId = u32;
pub type SpectrumTextureId = u32;

/// A triangle mesh in world space. Degenerate triangles have already been dropped.
#[derive(Clone, Debug, Default)]
pub struct Mesh {
    pub p: Vec<Vec3>,
    /// Per-vertex shading normals in world space (unit, or zero where the input was), in
    /// their final orientation: for trianglemesh/plymesh/loopsubdiv the inverse-transpose
    /// transformed `N`, negated under ReverseOrientation only (pbrt-v3 Triangle::Intersect);
    /// for tessellated spheres/cylinders the analytic normal, negated under
    /// ReverseOrientation ^ handedness (pbrt-v3 quadrics). The accelerator turns the
    /// geometric normal to their side (pbrt-v3: "orientation is authoritative").
    pub n: Option<Vec<Vec3>>,
    pub uv: Option<Vec<Vec2>>,
    pub indices: Vec<[u32; 3]>,
    pub material: MaterialId,
    /// Index into `Scene::area_lights` when the mesh emits.
    pub area_light: Option<u32>,
    /// Cut-out: where this float texture is 0 the surface is absent.
    pub alpha: Option<FloatTextureId>,
    /// pbrt-v3's `reverseOrientation ^ transformSwapsHandedness`: flips the geometric
    /// normal relative to the winding (used for one-sided area lights and normal facing).
    pub flip_normal: bool,
    /// Where the Shape directive was, for messages.
    pub loc: Option<FileLoc>,
}

impl Mesh {
    pub fn triangle_count(&self) -> usize {
        self.indices.len()
    }
}

/// A texture of floats or of RGB, as a small expression tree (pbrt-v3's texture classes).
#[derive(Clone, Debug)]
pub enum Texture<T> {
    Constant(T),
    /// `scale`: tex1 * tex2.
    Scale { tex1: TexRef<T>, tex2: TexRef<T> },
    /// `mix`: (1 - amount) * tex1 + amount * tex2.
    Mix { tex1: TexRef<T>, tex2: TexRef<T>, amount: TexRef<f32> },
    /// 2D `checkerboard` (no antialiasing: the film filter does that for us).
    Checkerboard { tex1: TexRef<T>, tex2: TexRef<T>, mapping: UvMapping },
    /// `imagemap`: bilinear lookup with pbrt-v3's wrap modes.
    Image { image: Arc<TexImage>, mapping: UvMapping, wrap: WrapMode, scale: f32, invert: bool },
}

/// A decoded texture image: linear RGB, rows top to bottom. Read and looked up by
/// [`textures`]; also an infinite light's environment map.
#[derive(Clone, Debug)]
pub struct TexImage {
    pub width: u32,
    pub height: u32,
    pub texels: Vec<Rgb>,
}

/// A texture argument: a constant, or the id of a texture of the same value type
/// (`TexRef<f32>` ids index `Scene::float_textures`, `TexRef<Rgb>` ids `Scene::spectrum_textures`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum TexRef<T> {
    Constant(T),
    Id(u32),
}

/// pbrt-v3's 2D UV mapping: (su * u + du, sv * v + dv).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct UvMapping {
    pub su: f32,
    pub sv: f32,
    pub du: f32,
    pub dv: f32,
}

impl Default for UvMapping {
    fn default() -> Self {
        UvMapping { su: 1.0, sv: 1.0, du: 0.0, dv: 0.0 }
    }
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum WrapMode {
    Repeat,
    Black,
    Clamp,
}

/// A material reduced to what Lambertian transport needs.
#[derive(Clone, Debug)]
pub struct Material {
    pub name: String,
    /// Diffuse reflectance (albedo), an RGB texture reference.
    pub kd: TexRef<Rgb>,
    /// Optional bump map (float displacement texture) for shading normals.
    pub bump: Option<FloatTextureId>,
    /// True for materials with no diffuse part (mirror, glass, metal, fourier): black and opaque.
    pub black: bool,
}

/// An emitting surface: every triangle of the meshes that name it emits `l` (radiance).
#[derive(Clone, Debug)]
pub struct AreaLight {
    /// Emitted radiance, `L * scale`.
    pub l: Rgb,
    pub two_sided: bool,
    /// The mesh (index into `Scene::meshes`) this light belongs to.
    pub mesh: u32,
    pub loc: Option<FileLoc>,
}

/// Lights that are not attached to geometry.
#[derive(Clone, Debug)]
pub enum Light {
    /// `point`: intensity I * scale at `from` (world space).
    Point { pos: Vec3, intensity: Rgb },
    /// `spot`: pbrt-v3's smoothstep falloff between the two cone angles.
    Spot { pos: Vec3, dir: Vec3, intensity: Rgb, cos_total_width: f32, cos_falloff_start: f32 },
    /// `distant`: radiance L * scale arriving from direction `dir_to_light` (unit, world).
    Distant { dir_to_light: Vec3, radiance: Rgb },
    /// `infinite`: constant L * scale, or an environment map (equirectangular, pbrt-v3's
    /// layout) in light space; `light_to_world` is the CTM at the LightSource directive.
    Infinite { radiance: Rgb, map: Option<Arc<TexImage>>, light_to_world: Mat4 },
}

/// Camera projection as declared; the renderer builds the ray generator from it.
#[derive(Clone, Debug, PartialEq)]
pub enum Projection {
    Perspective { fov_deg: f32 },
    Orthographic,
}

#[derive(Clone, Debug, PartialEq)]
pub struct CameraDesc {
    pub projection: Projection,
    /// pbrt-v3's CameraToWorld (the inverse of the CTM at the Camera directive).
    pub camera_to_world: Mat4,
    pub lens_radius: f32,
    pub focal_distance: f32,
    /// [xmin, xmax, ymin, ymax]; `None` = pbrt-v3's default from the aspect ratio.
    pub screen_window: Option<[f32; 4]>,
    pub frame_aspect_ratio: Option<f32>,
    pub shutter_open: f32,
    pub shutter_close: f32,
    /// bicluster's extension: several views of one camera (stereo pair, light field);
    /// `None` = pbrt-v3's single view.
    pub multiview: Option<MultiView>,
}

/// Which multi-view camera a scene declared (only for messages and output layout: both are
/// a grid of views).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum MultiViewKind {
    Stereo,
    LightField,
}

/// A grid of `cols` x `rows` views of one camera (bicluster's extension of pbrt-v3's
/// `Camera`; `camera::view_descs` builds them). Every view has the camera's orientation,
/// projection, lens and film; view (row, col) sits at camera-space offset
/// ((col - (cols-1)/2) spacing, ((rows-1)/2 - row) spacing, 0) (row 0 on top, column 0 on the
/// left of the image), and its screen window is shifted so that the plane at `convergence`
/// (camera-space z) projects to the same raster position in every view (off-axis frusta:
/// no vertical parallax, zero disparity on that plane). `convergence = None`: parallel
/// frusta (zero disparity at infinity).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MultiView {
    pub kind: MultiViewKind,
    pub cols: u32,
    pub rows: u32,
    /// Distance between neighbouring views (stereo: the interocular distance).
    pub spacing: f32,
    pub convergence: Option<f32>,
}

impl MultiView {
    pub fn count(&self) -> usize {
        self.cols as usize * self.rows as usize
    }
}

#[derive(Clone, Debug, PartialEq)]
pub struct FilmDesc {
    pub xres: u32,
    pub yres: u32,
    /// [x0, x1, y0, y1] in NDC, as pbrt-v3's `cropwindow`.
    pub crop_window: [f32; 4],
    pub filename: String,
    /// pbrt-v3 `scale` on the film.
    pub scale: f32,
}

#[derive(Clone, Debug, PartialEq)]
pub struct SamplerDesc {
    /// The pbrt-v3 name as written (`halton`, `sobol`, ...).
    pub name: String,
    pub pixel_samples: u32,
}

#[derive(Clone, Debug, PartialEq)]
pub enum FilterKind {
    Box,
    Triangle,
    Gaussian { alpha: f32 },
    Mitchell { b: f32, c: f32 },
    Sinc { tau: f32 },
}

#[derive(Clone, Debug, PartialEq)]
pub struct FilterDesc {
    pub kind: FilterKind,
    pub xwidth: f32,
    pub ywidth: f32,
}

// pbrt-v3's defaults, as a scene without the directive gets them (and for scenes built by hand).

impl Default for CameraDesc {
    /// `Camera "perspective"` with fov 90 at the origin looking down +z.
    fn default() -> Self {
        CameraDesc {
            projection: Projection::Perspective { fov_deg: 90.0 },
            camera_to_world: Mat4::IDENTITY,
            lens_radius: 0.0,
            focal_distance: 1e6,
            screen_window: None,
            frame_aspect_ratio: None,
            shutter_open: 0.0,
            shutter_close: 1.0,
            multiview: None,
        }
    }
}

impl Default for FilmDesc {
    fn default() -> Self {
        FilmDesc { xres: 1280, yres: 720, crop_window: [0.0, 1.0, 0.0, 1.0], filename: "pbrt.exr".into(), scale: 1.0 }
    }
}

impl Default for SamplerDesc {
    fn default() -> Self {
        SamplerDesc { name: "halton".into(), pixel_samples: 16 }
    }
}

impl Default for FilterDesc {
    /// pbrt-v3's default filter: box of radius 0.5.
    fn default() -> Self {
        FilterDesc { kind: FilterKind::Box, xwidth: 0.5, ywidth: 0.5 }
    }
}

/// The Integrator directive: its pbrt-v3 name and its parameters, for the registry.
#[derive(Clone, Debug)]
pub struct IntegratorDesc {
    pub name: String,
    pub params: ParamSet,
    pub loc: Option<FileLoc>,
}

/// Counts reported by `bicluster info`.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize)]
pub struct SceneCounts {
    /// Triangles read from trianglemesh/plymesh/subdivision shapes, each object definition
    /// once, before dropping degenerates (pbrt-v3's "Triangles per triangle mesh").
    pub mesh_triangles: u64,
    /// Triangles in the BVH: instances expanded, quadrics tessellated, degenerates dropped.
    pub triangles: u64,
    pub degenerate_triangles: u64,
    pub meshes: u64,
    pub objects: u64,
    pub instances: u64,
    /// Lights as pbrt-v3 counts them: one per emitting triangle or quadric, plus the others.
    pub lights: u64,
    pub materials: u64,
    pub textures: u64,
}

/// A loaded scene.
#[derive(Clone, Debug)]
pub struct Scene {
    /// Shared with the accelerator, which shades from these meshes (no copy of them).
    pub meshes: Arc<Vec<Mesh>>,
    pub materials: Vec<Material>,
    pub float_textures: Vec<Texture<f32>>,
    pub spectrum_textures: Vec<Texture<Rgb>>,
    pub area_lights: Vec<AreaLight>,
    pub lights: Vec<Light>,
    pub camera: CameraDesc,
    pub film: FilmDesc,
    pub sampler: SamplerDesc,
    pub filter: FilterDesc,
    pub integrator: IntegratorDesc,
    /// World bounds of all geometry.
    pub bounds: Bounds3,
    pub counts: SceneCounts,
    pub warnings: Vec<Warning>,
    pub timings: Vec<StageTiming>,
    /// Directory of the main scene file (relative output names resolve against the cwd, as pbrt).
    pub base_dir: std::path::PathBuf,
}
