//! Textures: image loading (PNG, TGA, EXR, PFM, HDR, JPEG, BMP, through
//! [`crate::imageio`]) and evaluation of the texture
//! expression trees in [`super::Texture`], plus their creation from `Texture` directives.
//!
//! Simplifications against pbrt-v3, all deliberate: image maps are looked up bilinearly at
//! the finest level (no MIP-map, no EWA: we have no ray differentials, and the film filter
//! with many samples per pixel does the antialiasing); images are not resampled to powers of
//! two as pbrt-v3's MIPMap does; checkerboards are point sampled (pbrt-v3's `aamode`
//! closed-form filtering needs differentials). Only the 2D `uv` mapping is implemented.

use super::{ParamSet, TexRef, Texture, UvMapping, WrapMode};
use crate::diag::{Diagnostics, Error, FileLoc, Result};
use crate::geometry::{Rgb, Vec2, Vec3};
use crate::memory::MemoryBudget;
use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// Defined with the other texture types in [`super`]; read and looked up here.
pub use super::TexImage;

/// Where a texture is looked up.
#[derive(Clone, Copy, Debug, Default)]
pub struct TexCoord {
    pub uv: Vec2,
    pub p: Vec3,
}

use crate::imageio::srgb_to_linear;

/// pbrt-v3's luminance weights (RGBSpectrum::y).
pub fn luminance(c: Rgb) -> f32 {
    0.212671 * c.x + 0.715160 * c.y + 0.072169 * c.z
}

impl TexImage {
    /// Reads an image as linear values as pbrt-v3's ReadImage does (8-bit formats divided by
    /// 255, floats as stored), without any gamma decoding; see [`TexImage::load`]. The
    /// file's size and its header's claims are checked against the process's memory budget
    /// ([`MemoryBudget::process`]) before anything is allocated.
    pub fn read(path: &Path) -> std::result::Result<TexImage, String> {
        let budget = MemoryBudget::process();
        let bytes = crate::imageio::read_bytes(path, &budget)?;
        let ext = path.extension().and_then(|e| e.to_str()).unwrap_or("").to_ascii_lowercase();
        Self::decode(&bytes, &ext, &budget)
    }

    /// [`TexImage::read`] of a file's bytes, the format chosen by `ext` (lower case, no dot:
    /// pfm, exr, else the content's magic or the extension: png, tga, jpg, hdr, bmp).
    pub fn decode(bytes: &[u8], ext: &str, budget: &MemoryBudget) -> std::result::Result<TexImage, String> {
        let im = crate::imageio::decode(bytes, ext, budget)?;
        if im.width == 0 || im.height == 0 || im.pixels.len() != im.width * im.height {
            return Err("empty or malformed image".into());
        }
        if im.width > u32::MAX as usize || im.height > u32::MAX as usize {
            return Err(format!("size {}x{} out of range", im.width, im.height));
        }
        if im.pixels.iter().any(|t| !t.is_finite()) {
            return Err("image has non-finite texels".into());
        }
        Ok(TexImage { width: im.width as u32, height: im.height as u32, texels: im.pixels })
    }

    /// Reads an image and applies pbrt-v3's imagemap conversion: sRGB decoding when `gamma`,
    /// and for float textures (`luminance`) the luminance of each texel (before decoding, as
    /// pbrt-v3's convertIn does) replicated in the three channels.
    pub fn load(path: &Path, gamma: bool, luminance_only: bool) -> std::result::Result<TexImage, String> {
        let mut img = Self::read(path)?;
        for t in &mut img.texels {
            if luminance_only {
                let y = luminance(*t);
                *t = Rgb::splat(if gamma { srgb_to_linear(y) } else { y });
            } else if gamma {
                *t = Rgb::new(srgb_to_linear(t.x), srgb_to_linear(t.y), srgb_to_linear(t.z));
            }
        }
        Ok(img)
    }

    /// The texel at integer (x, y) (x right, y down from the top row), with pbrt-v3's wrap modes.
    #[inline]
    fn texel(&self, x: i64, y: i64, wrap: WrapMode) -> Rgb {
        let (w, h) = (self.width as i64, self.height as i64);
        let (x, y) = match wrap {
            WrapMode::Repeat => (x.rem_euclid(w), y.rem_euclid(h)),
            WrapMode::Clamp => (x.clamp(0, w - 1), y.clamp(0, h - 1)),
            WrapMode::Black => {
                if x < 0 || x >= w || y < 0 || y >= h {
                    return Rgb::ZERO;
                }
                (x, y)
            }
        };
        self.texels[(y * w + x) as usize]
    }

    /// Bilinear lookup at texture coordinates `st` with pbrt-v3's convention: (0, 0) is the
    /// lower-left corner of the image, texel centres at half-integers.
    #[inline]
    pub fn bilerp(&self, st: Vec2, wrap: WrapMode) -> Rgb {
        // pbrt-v3 flips the image so that t = 0 is the bottom row; our rows run top down,
        // so the continuous row coordinate is (1 - t) * h - 0.5.
        self.bilerp_px(st.x * self.width as f32 - 0.5, (1.0 - st.y) * self.height as f32 - 0.5, wrap)
    }

    /// Bilinear lookup with t = 0 at the TOP row (no flip): pbrt-v3's environment maps
    /// (ImageInfiniteLight) are looked up this way, unlike image textures.
    #[inline]
    pub fn bilerp_top_down(&self, st: Vec2, wrap: WrapMode) -> Rgb {
        self.bilerp_px(st.x * self.width as f32 - 0.5, st.y * self.height as f32 - 0.5, wrap)
    }

    /// Bilinear lookup at continuous texel coordinates (texel (x, y) has its centre at (x, y)).
    #[inline]
    fn bilerp_px(&self, s: f32, t: f32, wrap: WrapMode) -> Rgb {
        if !(s.is_finite() && t.is_finite()) {
            return Rgb::ZERO;
        }
        // Clamp far-away coordinates into i64 range; wrap modes make the exact value moot.
        let s = s.clamp(-1e9, 1e9);
        let t = t.clamp(-1e9, 1e9);
        let (s0, t0) = (s.floor(), t.floor());
        let (ds, dt) = (s - s0, t - t0);
        let (x, y) = (s0 as i64, t0 as i64);
        (1.0 - ds) * (1.0 - dt) * self.texel(x, y, wrap)
            + ds * (1.0 - dt) * self.texel(x + 1, y, wrap)
            + (1.0 - ds) * dt * self.texel(x, y + 1, wrap)
            + ds * dt * self.texel(x + 1, y + 1, wrap)
    }
}

// ---------------------------------------------------------------------------------------------
// Evaluation (hot path: no allocation, recursion over texture ids only).

/// Evaluates a float texture reference (`textures` = `Scene::float_textures`).
#[inline]
pub fn eval_float(textures: &[Texture<f32>], r: &TexRef<f32>, at: &TexCoord) -> f32 {
    match r {
        TexRef::Constant(v) => *v,
        TexRef::Id(i) => eval_float_tex(textures, &textures[*i as usize], at),
    }
}

fn map_uv(m: &UvMapping, uv: Vec2) -> Vec2 {
    Vec2::new(m.su * uv.x + m.du, m.sv * uv.y + m.dv)
}

fn checker(m: &UvMapping, uv: Vec2) -> bool {
    let st = map_uv(m, uv);
    // pbrt-v3 Checkerboard2D (aamode "none"): even sum of the cell indices selects tex1.
    ((st.x.floor() as i64) + (st.y.floor() as i64)).rem_euclid(2) == 0
}

fn eval_float_tex(textures: &[Texture<f32>], t: &Texture<f32>, at: &TexCoord) -> f32 {
    match t {
        Texture::Constant(v) => *v,
        Texture::Scale { tex1, tex2 } => eval_float(textures, tex1, at) * eval_float(textures, tex2, at),
        Texture::Mix { tex1, tex2, amount } => {
            let a = eval_float(textures, amount, at);
            (1.0 - a) * eval_float(textures, tex1, at) + a * eval_float(textures, tex2, at)
        }
        Texture::Checkerboard { tex1, tex2, mapping } => {
            if checker(mapping, at.uv) { eval_float(textures, tex1, at) } else { eval_float(textures, tex2, at) }
        }
        Texture::Image { image, mapping, wrap, scale, invert } => {
            let v = scale * image.bilerp(map_uv(mapping, at.uv), *wrap).x;
            if *invert { (1.0 - v).max(0.0) } else { v }
        }
    }
}

/// Evaluates an RGB texture reference; `float_textures` serves `mix` amounts.
#[inline]
pub fn eval_rgb(textures: &[Texture<Rgb>], float_textures: &[Texture<f32>], r: &TexRef<Rgb>, at: &TexCoord) -> Rgb {
    match r {
        TexRef::Constant(v) => *v,
        TexRef::Id(i) => eval_rgb_tex(textures, float_textures, &textures[*i as usize], at),
    }
}

fn eval_rgb_tex(textures: &[Texture<Rgb>], ft: &[Texture<f32>], t: &Texture<Rgb>, at: &TexCoord) -> Rgb {
    match t {
        Texture::Constant(v) => *v,
        Texture::Scale { tex1, tex2 } => eval_rgb(textures, ft, tex1, at) * eval_rgb(textures, ft, tex2, at),
        Texture::Mix { tex1, tex2, amount } => {
            let a = eval_float(ft, amount, at);
            (1.0 - a) * eval_rgb(textures, ft, tex1, at) + a * eval_rgb(textures, ft, tex2, at)
        }
        Texture::Checkerboard { tex1, tex2, mapping } => {
            if checker(mapping, at.uv) { eval_rgb(textures, ft, tex1, at) } else { eval_rgb(textures, ft, tex2, at) }
        }
        Texture::Image { image, mapping, wrap, scale, invert } => {
            let v = *scale * image.bilerp(map_uv(mapping, at.uv), *wrap);
            if *invert { (Rgb::ONE - v).max(Rgb::ZERO) } else { v }
        }
    }
}

// ---------------------------------------------------------------------------------------------
// Creation from directives.

/// Named textures visible in the current graphics state (pbrt-v3 scopes them by attributes).
#[derive(Clone, Debug, Default)]
pub struct NamedTextures {
    pub float: HashMap<String, u32>,
    pub spectrum: HashMap<String, u32>,
}

/// All textures created so far and the image cache (each file decoded once per conversion).
#[derive(Debug, Default)]
pub struct TextureStore {
    pub float_textures: Vec<Texture<f32>>,
    pub spectrum_textures: Vec<Texture<Rgb>>,
    images: HashMap<(PathBuf, bool, bool), Arc<TexImage>>,
    /// Directories for relative file names (main file's directory first, as pbrt-v3).
    pub search_dirs: Vec<PathBuf>,
}

impl TextureStore {
    pub fn new(search_dirs: Vec<PathBuf>) -> Self {
        TextureStore { search_dirs, ..Default::default() }
    }

    /// Resolves a relative file name like pbrt-v3 (main file's directory), then the others.
    pub fn resolve(&self, name: &str, extra: Option<&Path>) -> PathBuf {
        let p = Path::new(name);
        if p.is_absolute() {
            return p.to_path_buf();
        }
        let mut dirs: Vec<&Path> = self.search_dirs.iter().map(|d| d.as_path()).collect();
        if let Some(e) = extra {
            dirs.push(e);
        }
        for d in &dirs {
            let c = d.join(p);
            if c.exists() {
                return c;
            }
        }
        dirs.first().map_or_else(|| p.to_path_buf(), |d| d.join(p))
    }

    /// Loads (or reuses) an image; a missing or unreadable file is a located error.
    pub fn image(&mut self, path: &Path, gamma: bool, luminance_only: bool, loc: &FileLoc) -> Result<Arc<TexImage>> {
        let key = (path.to_path_buf(), gamma, luminance_only);
        if let Some(i) = self.images.get(&key) {
            return Ok(i.clone());
        }
        let img = TexImage::load(path, gamma, luminance_only)
            .map_err(|m| Error::at(loc, format!("cannot read image \"{}\": {}", path.display(), m)))?;
        let img = Arc::new(img);
        self.images.insert(key, img.clone());
        Ok(img)
    }

    pub fn add_float(&mut self, t: Texture<f32>) -> u32 {
        self.float_textures.push(t);
        (self.float_textures.len() - 1) as u32
    }
    pub fn add_spectrum(&mut self, t: Texture<Rgb>) -> u32 {
        self.spectrum_textures.push(t);
        (self.spectrum_textures.len() - 1) as u32
    }
}

/// pbrt-v3's TextureParams::GetFloatTexture: `"texture name" "tex"` naming a float texture,
/// or `"float name" v`, or the default. An unknown texture name warns and uses the default.
fn float_param(
    params: &ParamSet,
    name: &str,
    default: f32,
    named: &NamedTextures,
    diags: &mut Diagnostics,
) -> Result<TexRef<f32>> {
    Ok(float_param_opt(params, name, named, diags)?.unwrap_or(TexRef::Constant(default)))
}

pub fn float_param_opt(
    params: &ParamSet,
    name: &str,
    named: &NamedTextures,
    diags: &mut Diagnostics,
) -> Result<Option<TexRef<f32>>> {
    match named_texture(params, name, &named.float, "float", diags)? {
        Some(r) => Ok(r),
        None => Ok(params.float_opt(name)?.map(TexRef::Constant)),
    }
}

/// pbrt-v3's TextureParams::GetSpectrumTexture: a named spectrum texture, or a spectrum value
/// (`rgb`/`color`, `xyz`, `blackbody`, `spectrum`), or the default.
pub fn spectrum_param(
    params: &ParamSet,
    name: &str,
    default: Rgb,
    named: &NamedTextures,
    base_dir: &Path,
    diags: &mut Diagnostics,
) -> Result<TexRef<Rgb>> {
    Ok(spectrum_param_opt(params, name, named, base_dir, diags)?.unwrap_or(TexRef::Constant(default)))
}

pub fn spectrum_param_opt(
    params: &ParamSet,
    name: &str,
    named: &NamedTextures,
    base_dir: &Path,
    diags: &mut Diagnostics,
) -> Result<Option<TexRef<Rgb>>> {
    match named_texture(params, name, &named.spectrum, "spectrum", diags)? {
        Some(r) => Ok(r),
        None => Ok(params.rgb_opt(name, base_dir)?.map(TexRef::Constant)),
    }
}

/// For parameter `name` given as `texture`: `Some` of the named texture of `table` (`kind`
/// textures), or `Some(None)` with a warning where `table` has no such name. `None` when the
/// parameter is not a texture reference (it may then be a value).
fn named_texture<T>(
    params: &ParamSet,
    name: &str,
    table: &HashMap<String, u32>,
    kind: &str,
    diags: &mut Diagnostics,
) -> Result<Option<Option<TexRef<T>>>> {
    if !params.is_texture(name) {
        return Ok(None);
    }
    let tex = params.texture_name(name)?.unwrap_or_default();
    if let Some(&id) = table.get(&tex) {
        return Ok(Some(Some(TexRef::Id(id))));
    }
    let loc = params.iter().find(|p| p.name == name).map(|p| p.loc.clone());
    diags.warn(loc.as_ref(), format!("couldn't find {} texture named \"{}\" for parameter \"{}\"", kind, tex, name))?;
    Ok(Some(None))
}

fn uv_mapping(params: &ParamSet, what: &str, loc: &FileLoc, diags: &mut Diagnostics) -> Result<UvMapping> {
    let mapping = params.string("mapping", "uv")?;
    if mapping != "uv" {
        diags.warn(Some(loc), format!("{}: mapping \"{}\" not supported, using \"uv\"", what, mapping))?;
        for n in ["v1", "v2"] {
            params.mark_used(n);
        }
    }
    Ok(UvMapping {
        su: params.float("uscale", 1.0)?,
        sv: params.float("vscale", 1.0)?,
        du: params.float("udelta", 0.0)?,
        dv: params.float("vdelta", 0.0)?,
    })
}

fn wrap_mode(params: &ParamSet, loc: &FileLoc, diags: &mut Diagnostics) -> Result<WrapMode> {
    Ok(match params.string("wrap", "repeat")?.as_str() {
        "repeat" => WrapMode::Repeat,
        "black" => WrapMode::Black,
        "clamp" => WrapMode::Clamp,
        other => {
            diags.warn(Some(loc), format!("wrap mode \"{}\" unknown, using \"repeat\"", other))?;
            WrapMode::Repeat
        }
    })
}

/// Classes pbrt-v3 has that we do not evaluate (their value is replaced, with a warning).
const UNSUPPORTED_CLASSES: &[&str] =
    &["bilerp", "dots", "fbm", "wrinkled", "windy", "marble", "uv", "ptex", "checkerboard3d"];

/// Value types handled by [`make_texture`]: the common part of float and RGB textures.
pub trait TexValue: Copy + Sized {
    const KIND: &'static str;
    fn one() -> Self;
    fn zero() -> Self;
    fn param(p: &ParamSet, name: &str, def: Self, n: &NamedTextures, base: &Path, d: &mut Diagnostics) -> Result<TexRef<Self>>;
    fn from_image_texel(store: &mut TextureStore, path: &Path, gamma: bool, loc: &FileLoc) -> Result<Arc<TexImage>>;
}

impl TexValue for f32 {
    const KIND: &'static str = "float";
    fn one() -> Self {
        1.0
    }
    fn zero() -> Self {
        0.0
    }
    fn param(p: &ParamSet, name: &str, def: Self, n: &NamedTextures, _b: &Path, d: &mut Diagnostics) -> Result<TexRef<Self>> {
        float_param(p, name, def, n, d)
    }
    fn from_image_texel(store: &mut TextureStore, path: &Path, gamma: bool, loc: &FileLoc) -> Result<Arc<TexImage>> {
        store.image(path, gamma, true, loc)
    }
}

impl TexValue for Rgb {
    const KIND: &'static str = "spectrum";
    fn one() -> Self {
        Rgb::ONE
    }
    fn zero() -> Self {
        Rgb::ZERO
    }
    fn param(p: &ParamSet, name: &str, def: Self, n: &NamedTextures, b: &Path, d: &mut Diagnostics) -> Result<TexRef<Self>> {
        spectrum_param(p, name, def, n, b, d)
    }
    fn from_image_texel(store: &mut TextureStore, path: &Path, gamma: bool, loc: &FileLoc) -> Result<Arc<TexImage>> {
        store.image(path, gamma, false, loc)
    }
}

/// Creates a texture of class `class` from its parameters (pbrt-v3's MakeFloatTexture /
/// MakeSpectrumTexture). Unknown or unsupported classes warn and give `None` (pbrt-v3 leaves
/// the name undefined then). Missing image files are errors.
pub fn make_texture<T: TexValue>(
    class: &str,
    params: &ParamSet,
    named: &NamedTextures,
    store: &mut TextureStore,
    loc: &FileLoc,
    diags: &mut Diagnostics,
) -> Result<Option<Texture<T>>> {
    let base = store.search_dirs.first().cloned().unwrap_or_default();
    let tex = match class {
        "constant" => match T::param(params, "value", T::one(), named, &base, diags)? {
            TexRef::Constant(v) => Texture::Constant(v),
            r => Texture::Scale { tex1: r, tex2: TexRef::Constant(T::one()) },
        },
        "scale" => Texture::Scale {
            tex1: T::param(params, "tex1", T::one(), named, &base, diags)?,
            tex2: T::param(params, "tex2", T::one(), named, &base, diags)?,
        },
        "mix" => Texture::Mix {
            tex1: T::param(params, "tex1", T::zero(), named, &base, diags)?,
            tex2: T::param(params, "tex2", T::one(), named, &base, diags)?,
            amount: float_param(params, "amount", 0.5, named, diags)?,
        },
        "checkerboard" => {
            let dim = params.int("dimension", 2)?;
            if dim != 2 {
                diags.warn(Some(loc), format!("checkerboard: {}D checkerboard not supported", dim))?;
                return Ok(None);
            }
            let aamode = params.string("aamode", "closedform")?;
            if aamode != "none" && aamode != "closedform" {
                diags.warn(Some(loc), format!("checkerboard: aamode \"{}\" unknown", aamode))?;
            }
            Texture::Checkerboard {
                tex1: T::param(params, "tex1", T::one(), named, &base, diags)?,
                tex2: T::param(params, "tex2", T::zero(), named, &base, diags)?,
                mapping: uv_mapping(params, "checkerboard", loc, diags)?,
            }
        }
        "imagemap" => {
            let mapping = uv_mapping(params, "imagemap", loc, diags)?;
            // MIP-map controls: read so they are not reported unused; we look up bilinearly.
            params.float("maxanisotropy", 8.0)?;
            params.bool("trilinear", false)?;
            let wrap = wrap_mode(params, loc, diags)?;
            let scale = params.float("scale", 1.0)?;
            // pbrt-v4's `invert`, accepted for convenience (pbrt-v3 has no such parameter).
            let invert = params.bool("invert", false)?;
            let Some(filename) = params.string_opt("filename")? else {
                return Err(Error::at(loc, "imagemap: no \"string filename\" given"));
            };
            let lower = filename.to_ascii_lowercase();
            // pbrt-v3: 8-bit formats are sRGB-decoded by default (by extension .tga/.png).
            let gamma = params.bool("gamma", lower.ends_with(".tga") || lower.ends_with(".png"))?;
            let path = store.resolve(&filename, None);
            let image = T::from_image_texel(store, &path, gamma, loc)?;
            Texture::Image { image, mapping, wrap, scale, invert }
        }
        c if UNSUPPORTED_CLASSES.contains(&c) => {
            params.mark_all_used();
            diags.warn(Some(loc), format!("{} texture class \"{}\" not supported: texture ignored", T::KIND, c))?;
            return Ok(None);
        }
        c => {
            diags.warn(Some(loc), format!("{} texture \"{}\" unknown", T::KIND, c))?;
            return Ok(None);
        }
    };
    Ok(Some(tex))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn img(w: u32, h: u32, f: impl Fn(u32, u32) -> f32) -> TexImage {
        let mut texels = Vec::new();
        for y in 0..h {
            for x in 0..w {
                texels.push(Rgb::splat(f(x, y)));
            }
        }
        TexImage { width: w, height: h, texels }
    }

    #[test]
    fn bilerp_texel_centres_and_midpoints() {
        // 2x2 image, top row 0 1, bottom row 2 3 (values = x + 2y).
        let im = img(2, 2, |x, y| (x + 2 * y) as f32);
        // Texel centre of the bottom-left texel is st = (0.25, 0.25): value 2 exactly.
        let v = im.bilerp(Vec2::new(0.25, 0.25), WrapMode::Clamp).x;
        assert!((v - 2.0).abs() < 1e-6);
        // Top-right centre (0.75, 0.75): 1.
        assert!((im.bilerp(Vec2::new(0.75, 0.75), WrapMode::Clamp).x - 1.0).abs() < 1e-6);
        // Centre of the image: mean 1.5 (bilinear of the four).
        assert!((im.bilerp(Vec2::new(0.5, 0.5), WrapMode::Clamp).x - 1.5).abs() < 1e-6);
        // Top-down lookups (environment maps): t = 0.25 is the top row's centre, value 0.
        // 1 - 0.75 and 0.25 are exact, so the two conventions agree bit for bit.
        assert_eq!(im.bilerp_top_down(Vec2::new(0.25, 0.25), WrapMode::Repeat).x, 0.0);
        assert_eq!(im.bilerp_top_down(Vec2::new(0.6, 1.0 - 0.75), WrapMode::Repeat), im.bilerp(Vec2::new(0.6, 0.75), WrapMode::Repeat));
    }

    #[test]
    fn wrap_modes() {
        let im = img(2, 1, |x, _| if x == 0 { 1.0 } else { 3.0 });
        // At s = 0 (left edge) the lookup blends texel -1 and texel 0 half and half.
        let st = Vec2::new(0.0, 0.5);
        assert!((im.bilerp(st, WrapMode::Repeat).x - 2.0).abs() < 1e-6); // texel -1 = texel 1 = 3
        assert!((im.bilerp(st, WrapMode::Clamp).x - 1.0).abs() < 1e-6); // texel -1 = texel 0
        assert!((im.bilerp(st, WrapMode::Black).x - 0.5).abs() < 1e-6); // texel -1 = 0
        // Repeat is periodic.
        let a = im.bilerp(Vec2::new(0.3, 0.5), WrapMode::Repeat);
        let b = im.bilerp(Vec2::new(5.3, 0.5), WrapMode::Repeat);
        assert!((a - b).abs().max_element() < 1e-5);
        assert_eq!(im.bilerp(Vec2::new(f32::NAN, 0.0), WrapMode::Repeat), Rgb::ZERO);
    }

    #[test]
    fn gamma_default_by_extension() {
        let dir = tempfile::tempdir().unwrap();
        let png = dir.path().join("g.png");
        image::RgbImage::from_pixel(1, 1, image::Rgb([128, 128, 128])).save(&png).unwrap();
        let mut store = TextureStore::new(vec![dir.path().to_path_buf()]);
        let loc = FileLoc::new("t.pbrt".into(), 1, 1);
        let mut d = Diagnostics::new(false);
        let named = NamedTextures::default();
        let mk = |params: Vec<crate::parse::RawParam>, store: &mut TextureStore, d: &mut Diagnostics| {
            let ps = ParamSet::from_raw(params, None, d).unwrap();
            make_texture::<Rgb>("imagemap", &ps, &named, store, &loc, d).unwrap().unwrap()
        };
        let raw = |ty: &str, name: &str, v: crate::parse::ParamValues| crate::parse::RawParam {
            ty: ty.into(),
            name: name.into(),
            values: v,
            loc: loc.clone(),
        };
        let s = |x: &str| crate::parse::ParamValues::Strings(vec![x.into()]);
        let t = mk(vec![raw("string", "filename", s("g.png"))], &mut store, &mut d);
        let at = TexCoord { uv: Vec2::new(0.5, 0.5), p: Vec3::ZERO };
        let v = eval_image(&t, &at);
        // sRGB 128/255 decodes to 0.2158 (pbrt-v3's InverseGammaCorrect).
        assert!((v - 0.21586).abs() < 1e-4, "{}", v);
        let t = mk(
            vec![raw("string", "filename", s("g.png")), raw("bool", "gamma", crate::parse::ParamValues::Bools(vec![false]))],
            &mut store,
            &mut d,
        );
        assert!((eval_image(&t, &at) - 128.0 / 255.0).abs() < 1e-6);
        // Missing file: a located error.
        let ps = ParamSet::from_raw(vec![raw("string", "filename", s("nope.png"))], None, &mut d).unwrap();
        let e = make_texture::<Rgb>("imagemap", &ps, &named, &mut store, &loc, &mut d).unwrap_err();
        assert!(e.loc.is_some() && e.message.contains("nope.png"));
        // The same file with the same conversion is decoded once.
        assert_eq!(store.images.len(), 2);
    }

    fn eval_image(t: &Texture<Rgb>, at: &TexCoord) -> f32 {
        eval_rgb(std::slice::from_ref(t), &[], &TexRef::Id(0), at).x
    }

    #[test]
    fn pfm_roundtrip_bottom_up() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("a.pfm");
        // 1x2 image: stored bottom row first = 1.0, then top row = 2.0.
        let mut bytes = b"PF\n1 2\n-1.0\n".to_vec();
        for v in [1.0f32, 1.0, 1.0, 2.0, 2.0, 2.0] {
            bytes.extend_from_slice(&v.to_le_bytes());
        }
        std::fs::write(&p, &bytes).unwrap();
        let im = TexImage::read(&p).unwrap();
        assert_eq!(im.texels[0], Rgb::splat(2.0)); // top row first in memory
        assert_eq!(im.texels[1], Rgb::splat(1.0));
        std::fs::write(&p, &bytes[..bytes.len() - 3]).unwrap();
        assert!(TexImage::read(&p).is_err());
    }

    #[test]
    fn checkerboard_mix_scale() {
        let f = vec![Texture::Constant(0.25f32)];
        let t = vec![
            Texture::Checkerboard { tex1: TexRef::Constant(Rgb::ONE), tex2: TexRef::Constant(Rgb::ZERO), mapping: UvMapping { su: 2.0, sv: 2.0, du: 0.0, dv: 0.0 } },
            Texture::Mix { tex1: TexRef::Id(0), tex2: TexRef::Constant(Rgb::splat(2.0)), amount: TexRef::Id(0) },
            Texture::Scale { tex1: TexRef::Id(1), tex2: TexRef::Constant(Rgb::splat(2.0)) },
        ];
        let at = |u: f32, v: f32| TexCoord { uv: Vec2::new(u, v), p: Vec3::ZERO };
        assert_eq!(eval_rgb(&t, &f, &TexRef::Id(0), &at(0.1, 0.1)), Rgb::ONE);
        assert_eq!(eval_rgb(&t, &f, &TexRef::Id(0), &at(0.6, 0.1)), Rgb::ZERO);
        // mix: 0.75 * 1 + 0.25 * 2 = 1.25; scale by 2 = 2.5.
        assert!((eval_rgb(&t, &f, &TexRef::Id(2), &at(0.1, 0.1)).x - 2.5).abs() < 1e-6);
    }
}
