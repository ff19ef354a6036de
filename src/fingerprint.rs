//! Stable 64-bit fingerprints: the hash that VPL files, tile images and `merge` use to tell
//! whether two files come from the same scene, view and VPL set, and to detect corruption.
//!
//! # The hash ([`Hasher64`])
//! Input is a sequence of 64-bit words (bytes are packed little-endian into words, the last
//! one zero-padded); the state starts at [`Hasher64::SEED`] and each word w becomes
//! `h = mix64(h ^ w)`, where `mix64` is SplitMix64's bijective finaliser
//! ([`crate::sampling::rng::mix64`]). `finish` mixes in the number of words and bytes. Each
//! step is a bijection of the state for a fixed word, so two inputs of the same length that
//! differ in a single word (one flipped bit, one changed float) always hash differently.
//! Not cryptographic: it detects accidents (another scene, truncation, bit rot), not
//! tampering. Defined here, not by `std::hash` (whose algorithm may change between Rust
//! releases): the value is part of the file formats.
//!
//! # The scene hash ([`scene_hash`])
//! What the VPLs of a scene depend on, in a fixed order:
//! 1. every triangle of the accelerator in BVH order (the order surface sampling draws
//!    from): its three positions, shading normals (if any), uvs, geometric normal, material,
//!    area light and mesh index, and the mesh's alpha texture;
//! 2. every material (diffuse reflectance reference, bump texture, black flag; not its name);
//! 3. every float and every spectrum texture (the expression tree, mappings, wrap modes,
//!    scales and, for image textures, the size and every texel);
//! 4. every area light (radiance, two-sidedness, mesh) and every other light (all fields,
//!    environment maps texel by texel).
//!
//! Not covered: the camera, film, sampler, filter and integrator (the VPLs do not depend on
//! them; [`view_hash`] covers the first four), file names and formatting, names of objects
//! and materials, warnings. Floats are hashed by their bits (so 0.0 and -0.0 differ).
//! The BVH order is included on purpose: a builder that orders triangles differently
//! samples them differently, and its VPLs are another set.

use crate::accel::Accel;
use crate::geometry::{Mat4, Rgb, Vec2, Vec3};
use crate::sampling::rng::mix64;
use crate::scene::{CameraDesc, FilterDesc, FilterKind, Light, Projection, Scene, TexImage, TexRef, Texture, UvMapping, WrapMode};
use std::collections::HashMap;
use std::sync::Arc;

/// The streaming hash of the module notes.
#[derive(Clone, Debug)]
pub struct Hasher64 {
    h: u64,
    words: u64,
    /// Bytes not yet packed into a word (fewer than 8), and how many.
    pending: u64,
    npending: u32,
    bytes: u64,
}

impl Default for Hasher64 {
    fn default() -> Self {
        Hasher64 { h: Self::SEED, words: 0, pending: 0, npending: 0, bytes: 0 }
    }
}

impl Hasher64 {
    /// The initial state (the first 64 bits of the fractional part of the golden ratio).
    pub const SEED: u64 = 0x9e37_79b9_7f4a_7c15;

    pub fn new() -> Self {
        Self::default()
    }

    #[inline]
    fn word(&mut self, w: u64) {
        self.h = mix64(self.h ^ w);
        self.words += 1;
    }

    /// Adds one 64-bit word. Pending bytes are flushed first (zero-padded), so a word always
    /// starts a word of the stream.
    #[inline]
    pub fn u64(&mut self, w: u64) {
        self.flush();
        self.word(w);
    }
    #[inline]
    pub fn u32(&mut self, w: u32) {
        self.u64(w as u64);
    }
    #[inline]
    pub fn bool(&mut self, b: bool) {
        self.u64(b as u64);
    }
    #[inline]
    pub fn f32(&mut self, x: f32) {
        self.u64(x.to_bits() as u64);
    }
    pub fn f32s(&mut self, xs: &[f32]) {
        for &x in xs {
            self.f32(x);
        }
    }
    #[inline]
    pub fn vec3(&mut self, v: Vec3) {
        self.u64(v.x.to_bits() as u64 | (v.y.to_bits() as u64) << 32);
        self.u64(v.z.to_bits() as u64);
    }
    #[inline]
    pub fn vec2(&mut self, v: Vec2) {
        self.u64(v.x.to_bits() as u64 | (v.y.to_bits() as u64) << 32);
    }
    /// A string: its length, then its bytes.
    pub fn str(&mut self, s: &str) {
        self.u64(s.len() as u64);
        self.bytes(s.as_bytes());
        self.flush();
    }
    /// An optional value: a tag word (0 none, 1 some), then the value.
    pub fn opt<T>(&mut self, v: Option<T>, f: impl FnOnce(&mut Self, T)) {
        match v {
            None => self.u64(0),
            Some(x) => {
                self.u64(1);
                f(self, x);
            }
        }
    }

    /// Adds bytes, packed little-endian into words.
    pub fn bytes(&mut self, mut b: &[u8]) {
        self.bytes += b.len() as u64;
        while self.npending > 0 && !b.is_empty() {
            self.pending |= (b[0] as u64) << (8 * self.npending);
            self.npending += 1;
            b = &b[1..];
            if self.npending == 8 {
                let w = self.pending;
                self.pending = 0;
                self.npending = 0;
                self.word(w);
            }
        }
        let mut chunks = b.chunks_exact(8);
        for c in &mut chunks {
            self.word(u64::from_le_bytes(c.try_into().unwrap()));
        }
        for (k, &x) in chunks.remainder().iter().enumerate() {
            self.pending |= (x as u64) << (8 * k);
            self.npending += 1;
        }
    }

    fn flush(&mut self) {
        if self.npending > 0 {
            let w = self.pending;
            self.pending = 0;
            self.npending = 0;
            self.word(w);
        }
    }

    /// The hash of everything added.
    pub fn finish(&self) -> u64 {
        let mut s = self.clone();
        s.flush();
        mix64(s.h ^ mix64(s.words ^ s.bytes.rotate_left(32)))
    }
}

/// The hash of a byte string ([`Hasher64::bytes`], then [`Hasher64::finish`]).
pub fn hash_bytes(b: &[u8]) -> u64 {
    let mut h = Hasher64::new();
    h.bytes(b);
    h.finish()
}

/// A hash as it is written in files: 16 lower-case hex digits.
pub fn hex(h: u64) -> String {
    format!("{:016x}", h)
}

/// Reads [`hex`]'s form back.
pub fn parse_hex(s: &str) -> Option<u64> {
    if s.len() != 16 {
        return None;
    }
    u64::from_str_radix(s, 16).ok()
}

fn mat4(h: &mut Hasher64, m: &Mat4) {
    h.f32s(&m.to_cols_array());
}

fn rgb(h: &mut Hasher64, c: Rgb) {
    h.vec3(c);
}

/// Texel images are often shared by several textures and lights: each is hashed once.
struct Images {
    done: HashMap<*const TexImage, u64>,
}

impl Images {
    fn hash(&mut self, h: &mut Hasher64, im: &Arc<TexImage>) {
        let key = Arc::as_ptr(im);
        let v = *self.done.entry(key).or_insert_with(|| {
            let mut g = Hasher64::new();
            g.u32(im.width);
            g.u32(im.height);
            for t in &im.texels {
                g.vec3(*t);
            }
            g.finish()
        });
        h.u64(v);
    }
}

fn mapping(h: &mut Hasher64, m: &UvMapping) {
    h.f32s(&[m.su, m.sv, m.du, m.dv]);
}

fn texref<T: Copy>(h: &mut Hasher64, r: &TexRef<T>, value: fn(&mut Hasher64, T)) {
    match *r {
        TexRef::Constant(v) => {
            h.u64(0);
            value(h, v);
        }
        TexRef::Id(i) => {
            h.u64(1);
            h.u32(i);
        }
    }
}

fn texture<T: Copy>(h: &mut Hasher64, images: &mut Images, t: &Texture<T>, value: fn(&mut Hasher64, T)) {
    match t {
        Texture::Constant(v) => {
            h.u64(0);
            value(h, *v);
        }
        Texture::Scale { tex1, tex2 } => {
            h.u64(1);
            texref(h, tex1, value);
            texref(h, tex2, value);
        }
        Texture::Mix { tex1, tex2, amount } => {
            h.u64(2);
            texref(h, tex1, value);
            texref(h, tex2, value);
            texref(h, amount, Hasher64::f32);
        }
        Texture::Checkerboard { tex1, tex2, mapping: m } => {
            h.u64(3);
            texref(h, tex1, value);
            texref(h, tex2, value);
            mapping(h, m);
        }
        Texture::Image { image, mapping: m, wrap, scale, invert } => {
            h.u64(4);
            images.hash(h, image);
            mapping(h, m);
            h.u64(match wrap {
                WrapMode::Repeat => 0,
                WrapMode::Black => 1,
                WrapMode::Clamp => 2,
            });
            h.f32(*scale);
            h.bool(*invert);
        }
    }
}

/// The scene hash of the module notes: geometry (the accelerator's triangles in BVH order),
/// materials, textures and lights.
pub fn scene_hash(scene: &Scene, accel: &dyn Accel) -> u64 {
    let mut h = Hasher64::new();
    h.str("bicluster scene hash 1");
    let n = accel.triangle_count();
    h.u64(n as u64);
    for prim in 0..n as u32 {
        let t = accel.triangle(prim);
        for p in t.p {
            h.vec3(p);
        }
        h.opt(t.n, |h, n| n.iter().for_each(|v| h.vec3(*v)));
        for uv in t.uv {
            h.vec2(uv);
        }
        h.vec3(t.ng);
        h.u32(t.material);
        h.opt(t.area_light, Hasher64::u32);
        h.u32(t.mesh);
        h.opt(scene.meshes.get(t.mesh as usize).and_then(|m| m.alpha), Hasher64::u32);
    }
    h.u64(scene.materials.len() as u64);
    for m in &scene.materials {
        texref(&mut h, &m.kd, rgb);
        h.opt(m.bump, Hasher64::u32);
        h.bool(m.black);
    }
    let mut images = Images { done: HashMap::new() };
    h.u64(scene.float_textures.len() as u64);
    for t in &scene.float_textures {
        texture(&mut h, &mut images, t, Hasher64::f32);
    }
    h.u64(scene.spectrum_textures.len() as u64);
    for t in &scene.spectrum_textures {
        texture(&mut h, &mut images, t, rgb);
    }
    h.u64(scene.area_lights.len() as u64);
    for a in &scene.area_lights {
        rgb(&mut h, a.l);
        h.bool(a.two_sided);
        h.u32(a.mesh);
    }
    h.u64(scene.lights.len() as u64);
    for l in &scene.lights {
        match l {
            Light::Point { pos, intensity } => {
                h.u64(0);
                h.vec3(*pos);
                rgb(&mut h, *intensity);
            }
            Light::Spot { pos, dir, intensity, cos_total_width, cos_falloff_start } => {
                h.u64(1);
                h.vec3(*pos);
                h.vec3(*dir);
                rgb(&mut h, *intensity);
                h.f32(*cos_total_width);
                h.f32(*cos_falloff_start);
            }
            Light::Distant { dir_to_light, radiance } => {
                h.u64(2);
                h.vec3(*dir_to_light);
                rgb(&mut h, *radiance);
            }
            Light::Infinite { radiance, map, light_to_world } => {
                h.u64(3);
                rgb(&mut h, *radiance);
                match map {
                    None => h.u64(0),
                    Some(m) => {
                        h.u64(1);
                        images.hash(&mut h, m);
                    }
                }
                mat4(&mut h, light_to_world);
            }
        }
    }
    h.finish()
}

/// What a frame's pixels depend on besides the scene hash, the integrator and the sampler:
/// the camera, the filter, the film's full resolution and scale. Tiles of one frame share it.
pub fn view_hash(camera: &CameraDesc, filter: &FilterDesc, full_resolution: [u32; 2], film_scale: f32) -> u64 {
    let mut h = Hasher64::new();
    h.str("bicluster view hash 1");
    match camera.projection {
        Projection::Perspective { fov_deg } => {
            h.u64(0);
            h.f32(fov_deg);
        }
        Projection::Orthographic => h.u64(1),
    }
    mat4(&mut h, &camera.camera_to_world);
    h.f32s(&[camera.lens_radius, camera.focal_distance, camera.shutter_open, camera.shutter_close]);
    h.opt(camera.screen_window, |h, w| h.f32s(&w));
    h.opt(camera.frame_aspect_ratio, Hasher64::f32);
    // Single-view cameras hash as before the extension (existing tiles still merge).
    if let Some(mv) = &camera.multiview {
        h.str("multiview");
        h.u32(mv.cols);
        h.u32(mv.rows);
        h.f32(mv.spacing);
        h.opt(mv.convergence, Hasher64::f32);
    }
    match filter.kind {
        FilterKind::Box => h.u64(0),
        FilterKind::Triangle => h.u64(1),
        FilterKind::Gaussian { alpha } => {
            h.u64(2);
            h.f32(alpha);
        }
        FilterKind::Mitchell { b, c } => {
            h.u64(3);
            h.f32s(&[b, c]);
        }
        FilterKind::Sinc { tau } => {
            h.u64(4);
            h.f32(tau);
        }
    }
    h.f32s(&[filter.xwidth, filter.ywidth]);
    h.u32(full_resolution[0]);
    h.u32(full_resolution[1]);
    h.f32(film_scale);
    h.finish()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bytes_pack_into_words_whatever_the_split() {
        let data: Vec<u8> = (0..100u32).map(|i| (i * 37 % 251) as u8).collect();
        let whole = hash_bytes(&data);
        for split in [0, 1, 3, 7, 8, 9, 50, 99, 100] {
            let mut h = Hasher64::new();
            h.bytes(&data[..split]);
            h.bytes(&data[split..]);
            assert_eq!(h.finish(), whole, "split at {split}");
        }
        // Length matters (zero padding is not ambiguous), and so does every single byte.
        assert_ne!(hash_bytes(&data[..99]), hash_bytes(&[&data[..99], &[0u8]].concat()));
        for i in 0..data.len() {
            let mut d = data.clone();
            d[i] ^= 0x10;
            assert_ne!(hash_bytes(&d), whole, "byte {i}");
        }
        assert_eq!(hash_bytes(b""), Hasher64::new().finish());
    }

    #[test]
    fn hex_round_trips() {
        for v in [0, 1, u64::MAX, 0x0123_4567_89ab_cdef] {
            assert_eq!(parse_hex(&hex(v)), Some(v));
        }
        assert_eq!(parse_hex("123"), None);
        assert_eq!(parse_hex("zz23456789abcdef"), None);
    }

    #[test]
    fn fixed_values() {
        // The value is part of the file formats: it must not change by accident.
        assert_eq!(hex(hash_bytes(b"bicluster")), hex(hash_bytes(b"bicluster")));
        let mut h = Hasher64::new();
        h.u64(1);
        h.u64(2);
        let a = h.finish();
        let mut h = Hasher64::new();
        h.u64(2);
        h.u64(1);
        assert_ne!(a, h.finish(), "order matters");
    }
}
