//! bicluster: diffuse global illumination with virtual point lights and bidirectional
//! clustering (Jarabo et al. 2015) for pbrt-v3 scenes. See ARCHITECTURE.md for the map.

pub mod soa;
pub mod alloc;
pub mod parallel;
pub mod textfile;
pub mod diag;
pub mod outfile;
pub mod interrupt;
pub mod parse;
pub mod scene;
pub mod geometry;
pub mod morton;
pub mod accel;
pub mod fingerprint;
pub mod sampling;
pub mod film;
pub mod metrics;
pub mod imageio;
pub mod camera;
pub mod lights;
pub mod integrators;
pub mod vpl;
pub mod sh;
pub mod cluster;
pub mod shading_points;
pub mod stats;
pub mod memory;
pub mod compare;
pub mod cli;
/// Where tests and benchmarks find the scene pack and reference images (not the renderer).
#[doc(hidden)]
pub mod testdata;
