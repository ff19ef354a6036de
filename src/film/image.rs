//! RGB float images and their files: EXR (float32, ZIP-compressed, with metadata), PFM
//! (little-endian, rows bottom to top, as pbrt-v3 writes it) and PNG (sRGB, clamped, 8 bit).
//! The format is chosen by the file extension. All three can be read back (for tests against
//! pbrt-v3's references and for `bicluster diff`): PNG as sRGB-encoded (8 or 16 bit, alpha
//! dropped), decoded to linear values.

use crate::diag::{Error, Result};
use crate::geometry::Rgb;
use std::io::{BufWriter, Write};
use std::path::Path;

/// Linear RGB pixels, rows top to bottom.
#[derive(Clone, Debug, PartialEq)]
pub struct Image {
    pub width: usize,
    pub height: usize,
    pub pixels: Vec<Rgb>,
}

/// Name/value text attributes stored in EXR headers (integrator, parameters, spp, ...).
pub type ImageMetadata = Vec<(String, String)>;

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ImageFormat {
    Exr,
    Pfm,
    Png,
}

impl ImageFormat {
    pub fn from_path(path: &Path) -> Result<ImageFormat> {
        let ext = path.extension().and_then(|e| e.to_str()).map(|e| e.to_ascii_lowercase());
        match ext.as_deref() {
            Some("exr") => Ok(ImageFormat::Exr),
            Some("pfm") => Ok(ImageFormat::Pfm),
            Some("png") => Ok(ImageFormat::Png),
            _ => Err(Error::new(format!(
                "{}: unsupported image extension (use .exr, .pfm or .png)",
                path.display()
            ))),
        }
    }
}

impl Image {
    pub fn new(width: usize, height: usize) -> Image {
        Image { width, height, pixels: vec![Rgb::ZERO; width * height] }
    }
    pub fn get(&self, x: usize, y: usize) -> Rgb {
        self.pixels[y * self.width + x]
    }
    /// Mean per channel (f64 accumulation).
    pub fn mean(&self) -> [f64; 3] {
        let mut s = [0.0f64; 3];
        for p in &self.pixels {
            s[0] += p.x as f64;
            s[1] += p.y as f64;
            s[2] += p.z as f64;
        }
        let n = self.pixels.len().max(1) as f64;
        [s[0] / n, s[1] / n, s[2] / n]
    }
    /// The sub-image [x0, x0 + w) x [y0, y0 + h).
    pub fn crop(&self, x0: usize, y0: usize, w: usize, h: usize) -> Image {
        let mut out = Image::new(w, h);
        for y in 0..h {
            for x in 0..w {
                out.pixels[y * w + x] = self.get(x0 + x, y0 + y);
            }
        }
        out
    }

    /// Writes by extension. `metadata` goes into EXR headers; other formats have no room.
    pub fn write(&self, path: &Path, metadata: &ImageMetadata) -> Result<()> {
        let r = match ImageFormat::from_path(path)? {
            ImageFormat::Exr => self.write_exr(path, metadata),
            ImageFormat::Pfm => self.write_pfm(path),
            ImageFormat::Png => self.write_png(path),
        };
        r.map_err(|e| Error::new(format!("{}: cannot write image: {}", path.display(), e.message)))
    }

    fn write_pfm(&self, path: &Path) -> Result<()> {
        let f = std::fs::File::create(path)?;
        let mut w = BufWriter::new(f);
        // Negative scale = little endian; rows bottom to top.
        write!(w, "PF\n{} {}\n-1\n", self.width, self.height)?;
        for y in (0..self.height).rev() {
            for x in 0..self.width {
                let p = self.get(x, y);
                for c in [p.x, p.y, p.z] {
                    w.write_all(&c.to_le_bytes())?;
                }
            }
        }
        w.flush()?;
        Ok(())
    }

    pub fn write_png(&self, path: &Path) -> Result<()> {
        let mut buf = Vec::with_capacity(self.width * self.height * 3);
        for p in &self.pixels {
            for c in [p.x, p.y, p.z] {
                buf.push((linear_to_srgb(c) * 255.0 + 0.5).clamp(0.0, 255.0) as u8);
            }
        }
        image::save_buffer(path, &buf, self.width as u32, self.height as u32, image::ColorType::Rgb8)
            .map_err(|e| Error::new(e.to_string()))
    }

    fn write_exr(&self, path: &Path, metadata: &ImageMetadata) -> Result<()> {
        use exr::meta::attribute::{AttributeValue, Text};
        use exr::prelude::*;
        let (w, h) = (self.width.max(1), self.height.max(1));
        let empty = self.pixels.is_empty();
        let mut attrs = LayerAttributes { software_name: Some(Text::from("bicluster")), ..Default::default() };
        for (k, v) in metadata {
            attrs.other.insert(Text::from(k.as_str()), AttributeValue::Text(Text::from(v.as_str())));
        }
        let pixels = |pos: Vec2<usize>| {
            if empty {
                return (0.0f32, 0.0f32, 0.0f32);
            }
            let p = self.get(pos.x(), pos.y());
            (p.x, p.y, p.z)
        };
        let layer = Layer::new((w, h), attrs, Encoding::SMALL_LOSSLESS, SpecificChannels::rgb(pixels));
        exr::prelude::Image::from_layer(layer).write().to_file(path).map_err(|e| crate::diag::Error::new(e.to_string()))
    }

    /// Reads a PFM, EXR or PNG image (as linear RGB; see [`read_png`]); its size and its
    /// header's claims are checked against the process's memory budget first.
    pub fn read(path: &Path) -> Result<Image> {
        Self::read_as(path, ImageFormat::from_path(path)?)
    }

    /// [`Image::read`] in `format`, whatever the extension.
    pub fn read_as(path: &Path, format: ImageFormat) -> Result<Image> {
        let budget = crate::memory::MemoryBudget::process();
        let bytes = crate::imageio::read_bytes(path, &budget).map_err(|m| Error::new(format!("{}: {}", path.display(), m)))?;
        Self::decode(&bytes, format, &budget).map_err(|m| Error::new(format!("{}: {}", path.display(), m)))
    }

    /// [`Image::read`] of a file's bytes (the path only names it in messages).
    pub fn decode(bytes: &[u8], format: ImageFormat, budget: &crate::memory::MemoryBudget) -> std::result::Result<Image, String> {
        let im = match format {
            ImageFormat::Pfm => crate::imageio::decode_pfm(bytes, budget)?,
            ImageFormat::Exr => crate::imageio::decode_exr(bytes, budget).map_err(|m| format!("cannot read EXR: {m}"))?,
            ImageFormat::Png => {
                let mut im = crate::imageio::decode_raster(bytes, "png", budget).map_err(|m| format!("cannot read PNG: {m}"))?;
                for p in &mut im.pixels {
                    *p = Rgb::new(srgb_to_linear(p.x), srgb_to_linear(p.y), srgb_to_linear(p.z));
                }
                im
            }
        };
        Ok(Image { width: im.width, height: im.height, pixels: im.pixels })
    }
}

pub use crate::imageio::{linear_to_srgb, srgb_to_linear};

/// Reads a PNG as sRGB-encoded values (what [`Image::write_png`] writes): 8- or 16-bit,
/// grey or colour, alpha dropped; each channel divided by its maximum (255 or 65535) and
/// decoded with the sRGB curve ([`srgb_to_linear`]) to linear RGB.
pub fn read_png(path: &Path) -> Result<Image> {
    Image::read_as(path, ImageFormat::Png)
}

/// Reads a PFM (`PF` colour or `Pf` grey, either endianness), flipping rows to top first.
pub fn read_pfm(path: &Path) -> Result<Image> {
    Image::read_as(path, ImageFormat::Pfm)
}

/// Reads the text attributes of an EXR file's first layer (for checking metadata).
pub fn read_exr_metadata(path: &Path) -> Result<ImageMetadata> {
    let budget = crate::memory::MemoryBudget::process();
    let at = |m: String| Error::new(format!("{}: {}", path.display(), m));
    let bytes = crate::imageio::read_bytes(path, &budget).map_err(at)?;
    Ok(crate::imageio::exr_text_attributes(&crate::imageio::exr_meta(&bytes, &budget).map_err(at)?))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample_image() -> Image {
        let mut im = Image::new(5, 3);
        for (i, p) in im.pixels.iter_mut().enumerate() {
            *p = Rgb::new(i as f32 * 0.25, 1.0 / (i as f32 + 1.0), 3.5);
        }
        im
    }

    #[test]
    fn pfm_and_exr_round_trip() {
        let dir = tempfile::tempdir().unwrap();
        let im = sample_image();
        let p = dir.path().join("a.pfm");
        im.write(&p, &vec![]).unwrap();
        assert_eq!(Image::read(&p).unwrap(), im);
        // Bottom-to-top rows: the first stored pixel is the bottom-left one.
        let bytes = std::fs::read(&p).unwrap();
        let hdr = b"PF\n5 3\n-1\n".len();
        let first = f32::from_le_bytes(bytes[hdr..hdr + 4].try_into().unwrap());
        assert_eq!(first, im.get(0, 2).x);
        let e = dir.path().join("a.exr");
        let md = vec![("integrator".to_string(), "path".to_string()), ("spp".to_string(), "4".to_string())];
        im.write(&e, &md).unwrap();
        assert_eq!(Image::read(&e).unwrap(), im);
        let got = read_exr_metadata(&e).unwrap();
        assert!(got.contains(&("integrator".to_string(), "path".to_string())));
        let png = dir.path().join("a.png");
        im.write(&png, &md).unwrap();
        assert!(std::fs::metadata(&png).unwrap().len() > 0);
        // PNG reads back linear, clamped to [0, 1], to within its 8-bit sRGB steps.
        let back = Image::read(&png).unwrap();
        assert_eq!((back.width, back.height), (im.width, im.height));
        for (b, a) in back.pixels.iter().zip(&im.pixels) {
            for c in 0..3 {
                let want = a[c].clamp(0.0, 1.0);
                // One 8-bit step of sRGB is at most 1/255 / srgb'(v) in linear terms (< 0.009 near 1).
                assert!((b[c] - want).abs() <= 0.009, "{} vs {}", b[c], want);
            }
        }
        assert!(im.write(&dir.path().join("a.tif"), &md).is_err());
    }

    #[test]
    fn bad_pfm_is_an_error() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("bad.pfm");
        std::fs::write(&p, b"PF\n100000 100000\n-1\n\0\0\0\0").unwrap();
        assert!(read_pfm(&p).is_err());
        std::fs::write(&p, b"P6\n1 1\n-1\n\0\0\0\0\0\0\0\0\0\0\0\0").unwrap();
        assert!(read_pfm(&p).is_err());
        std::fs::write(&p, b"PF").unwrap();
        assert!(read_pfm(&p).is_err());
    }

    #[test]
    fn srgb_curve() {
        for i in 0..=255 {
            let v = i as f32 / 255.0;
            assert!((linear_to_srgb(srgb_to_linear(v)) - v).abs() < 1e-5);
        }
        assert_eq!(linear_to_srgb(0.0), 0.0);
        assert!((linear_to_srgb(1.0) - 1.0).abs() < 1e-6);
        assert!((linear_to_srgb(0.18) - 0.4614).abs() < 1e-3);
    }
}
