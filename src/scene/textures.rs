//! textures: filled in by the scene work.

/// A decoded texture image: linear RGB, rows top to bottom.
#[derive(Clone, Debug)]
pub struct TexImage {
    pub width: u32,
    pub height: u32,
    pub texels: Vec<crate::geometry::Rgb>,
}
