//! Textures: image loading (PNG, TGA, EXR, PFM, HDR) and evaluation of the texture
//! expression trees in [`super::Texture`]. Filled in by the scene work.

use super::{TexRef, Texture};
use crate::geometry::{Rgb, Vec2, Vec3};

/// A decoded texture image: linear RGB, rows top to bottom.
#[derive(Clone, Debug)]
pub struct TexImage {
    pub width: u32,
    pub height: u32,
    pub texels: Vec<Rgb>,
}

/// Where a texture is looked up.
#[derive(Clone, Copy, Debug, Default)]
pub struct TexCoord {
    pub uv: Vec2,
    pub p: Vec3,
}

/// Evaluates a float texture reference (`textures` = `Scene::float_textures`).
pub fn eval_float(textures: &[Texture<f32>], r: &TexRef<f32>, at: &TexCoord) -> f32 {
    let _ = (textures, r, at);
    todo!("textures")
}

/// Evaluates an RGB texture reference; `float_textures` serves `mix` amounts.
pub fn eval_rgb(textures: &[Texture<Rgb>], float_textures: &[Texture<f32>], r: &TexRef<Rgb>, at: &TexCoord) -> Rgb {
    let _ = (textures, float_textures, r, at);
    todo!("textures")
}
