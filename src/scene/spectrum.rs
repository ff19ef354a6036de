//! Spectral values to RGB as pbrt-v3 does (blackbody, sampled spectra, .spd files, XYZ).

use crate::geometry::{Rgb, Vec3};
use std::path::Path;

pub fn xyz_to_rgb(xyz: Vec3) -> Rgb {
    // pbrt-v3's XYZToRGB (sRGB primaries, D65 white).
    Rgb::new(
        3.240479 * xyz.x - 1.537150 * xyz.y - 0.498535 * xyz.z,
        -0.969256 * xyz.x + 1.875991 * xyz.y + 0.041556 * xyz.z,
        0.055648 * xyz.x - 0.204043 * xyz.y + 1.057311 * xyz.z,
    )
}

/// `"blackbody L" [T scale]` (pbrt-v3 also accepts just `[T]`).
pub fn blackbody_param_to_rgb(v: &[f64]) -> Result<Rgb, String> {
    let _ = v;
    todo!("spectrum")
}

/// Inline `"spectrum" [lambda value lambda value ...]`.
pub fn sampled_to_rgb(v: &[f64]) -> Result<Rgb, String> {
    let _ = v;
    todo!("spectrum")
}

/// A `.spd` file of `lambda value` pairs.
pub fn spd_file_to_rgb(path: &Path) -> Result<Rgb, String> {
    let _ = path;
    todo!("spectrum")
}
