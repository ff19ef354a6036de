//! Image readers shared by the scene (image textures, environment maps) and the film
//! (reading references back, `diff`, `merge`), so the scene layer does not depend on `film`:
//! PFM by hand, EXR through the `exr` crate, the rest through the `image` crate. Every
//! reader works on the file's bytes and checks its header's claim (width x height) against
//! the bytes present and the memory budget before it allocates the pixels
//! ([`check_claim`]). Errors are plain messages; callers prefix the file (and the scene
//! location) to keep them located. The sRGB curves live here for the same reason.

use crate::geometry::Rgb;
use crate::memory::{format_bytes, MemoryBudget};
use std::io::Read;
use std::path::Path;

/// Decoded RGB pixels, rows top to bottom: floats as stored, 8- and 16-bit values divided by
/// their maximum (no transfer curve applied).
#[derive(Clone, Debug, PartialEq)]
pub struct RgbPixels {
    pub width: usize,
    pub height: usize,
    pub pixels: Vec<Rgb>,
}

/// Most pixels an image may have, whatever the budget: its header's size is allocated
/// before any pixel is read.
pub const MAX_PIXELS: u64 = 1 << 28;

/// How many bytes of pixels (as the file stores them) one byte of a compressed file may
/// claim. Deflate (PNG, EXR's ZIP), the most expansive codec of these formats' real files,
/// reaches about 1032 (JPEG about 512 with custom Huffman tables, RLE far less); a header
/// claiming more than this is corrupt or hostile and is refused before its pixels are
/// allocated, which also bounds the decoding work a small file can ask for.
pub const MAX_EXPANSION: u64 = 1100;

/// The memory a decoded image of `pixels` takes while it is converted: the decoder's buffer
/// (`stored_bpp` bytes a pixel), a float RGB copy and the final pixels (12 bytes a pixel each).
fn decoded_bytes(pixels: u64, stored_bpp: u64) -> u64 {
    pixels.saturating_mul(stored_bpp.saturating_add(24))
}

/// Checks a header's claim of `w` x `h` pixels of `stored_bpp` bytes each (as stored) in a
/// file of `file_bytes`, before anything is allocated: against [`MAX_PIXELS`], the bytes
/// present ([`MAX_EXPANSION`]) and `budget`. The message names the claim and the limit
/// (the caller adds the file).
pub fn check_claim(w: u64, h: u64, stored_bpp: u64, file_bytes: u64, budget: &MemoryBudget) -> Result<(), String> {
    let pixels = w.saturating_mul(h);
    if pixels > MAX_PIXELS {
        return Err(format!("the header claims {w}x{h} pixels, over the limit of {MAX_PIXELS} pixels"));
    }
    let stored = pixels.saturating_mul(stored_bpp);
    if stored > file_bytes.saturating_mul(MAX_EXPANSION) {
        return Err(format!(
            "the header claims {w}x{h} pixels ({} of pixel data) in a file of {} bytes: corrupt or truncated (at most {MAX_EXPANSION}x compression)",
            format_bytes(stored),
            file_bytes
        ));
    }
    budget.check(&format!("the header's {w}x{h} pixels"), decoded_bytes(pixels, stored_bpp), "a smaller image").map_err(|e| e.message)
}

/// Reads a whole file whose size is first checked against `budget` (an image file is held
/// in memory while it is decoded).
pub fn read_bytes(path: &Path, budget: &MemoryBudget) -> Result<Vec<u8>, String> {
    let f = std::fs::File::open(path).map_err(|e| e.to_string())?;
    let len = f.metadata().map_err(|e| e.to_string())?.len();
    budget.check("the file's bytes", len, "a smaller file").map_err(|e| e.message)?;
    let mut data = Vec::with_capacity(len as usize);
    // At most what the size said (a file growing meanwhile is not read past it).
    f.take(len).read_to_end(&mut data).map_err(|e| e.to_string())?;
    Ok(data)
}

/// Decodes an image file's bytes by its extension (`ext`, lower case without the dot):
/// PFM, EXR, or through the `image` crate (PNG, TGA, JPEG, HDR, BMP; the content decides
/// where it names its format, the extension otherwise). Every claim of the header is checked
/// with [`check_claim`] before the pixels are allocated.
pub fn decode(bytes: &[u8], ext: &str, budget: &MemoryBudget) -> Result<RgbPixels, String> {
    match ext {
        "pfm" => decode_pfm(bytes, budget),
        "exr" => decode_exr(bytes, budget),
        _ => decode_raster(bytes, ext, budget),
    }
}

/// An image through the `image` crate, as pbrt-v3's ReadImage reads 8-bit formats (divided
/// by 255) and HDR (floats as stored); alpha dropped.
pub fn decode_raster(bytes: &[u8], ext: &str, budget: &MemoryBudget) -> Result<RgbPixels, String> {
    use image::ImageDecoder;
    let mut reader = image::ImageReader::new(std::io::Cursor::new(bytes));
    if let Some(f) = image::ImageFormat::from_extension(ext) {
        reader.set_format(f);
    }
    let mut reader = reader.with_guessed_format().map_err(|e| e.to_string())?;
    // The decoder's own limit is a backstop behind check_claim (which names the claim): it
    // must let the header be read, so it is never below 16 MiB.
    let mut limits = image::Limits::default();
    limits.max_alloc = Some(budget.limit.saturating_sub(crate::memory::current_rss_bytes()).max(16 << 20));
    reader.limits(limits);
    let decoder = reader.into_decoder().map_err(|e| e.to_string())?;
    let (w, h) = decoder.dimensions();
    check_claim(w as u64, h as u64, decoder.color_type().bytes_per_pixel() as u64, bytes.len() as u64, budget)?;
    let img = image::DynamicImage::from_decoder(decoder).map_err(|e| e.to_string())?;
    let rgb = img.into_rgb32f();
    let pixels = rgb.pixels().map(|p| Rgb::new(p.0[0], p.0[1], p.0[2])).collect();
    Ok(RgbPixels { width: w as usize, height: h as usize, pixels })
}

/// Reads the first RGB(A) layer of an EXR file (alpha dropped).
pub fn read_exr(path: &Path) -> Result<RgbPixels, String> {
    { let b = MemoryBudget::process(); decode_exr(&read_bytes(path, &b)?, &b) }
}

/// An EXR file's headers, checked: every layer's size against the bytes present (its offset
/// table and pixels) and `budget`, before anything of the size is allocated.
pub fn exr_meta(bytes: &[u8], budget: &MemoryBudget) -> Result<exr::meta::MetaData, String> {
    let meta = exr::meta::MetaData::read_from_buffered(std::io::Cursor::new(bytes), false).map_err(|e| e.to_string())?;
    for h in meta.headers.iter() {
        let (w, hh) = (h.layer_size.width() as u64, h.layer_size.height() as u64);
        let offsets = (h.chunk_count as u64).saturating_mul(8);
        if offsets > bytes.len() as u64 {
            return Err(format!("the header claims {} chunks ({offsets} bytes of offsets) in a file of {} bytes: truncated or corrupt", h.chunk_count, bytes.len()));
        }
        let bpp: u64 = h.channels.list.iter().map(|c| c.sample_type.bytes_per_sample() as u64).sum();
        check_claim(w, hh, bpp.max(1), bytes.len() as u64, budget)?;
    }
    Ok(meta)
}

/// The first RGB(A) layer of an EXR file's bytes (alpha dropped), its header checked first
/// ([`exr_meta`]).
pub fn decode_exr(bytes: &[u8], budget: &MemoryBudget) -> Result<RgbPixels, String> {
    use exr::prelude::traits::*;
    exr_meta(bytes, budget)?;
    let image = read()
        .no_deep_data()
        .largest_resolution_level()
        .rgba_channels(
            |res, _| {
                let (w, h) = (res.width(), res.height());
                let n = if (w as u64).saturating_mul(h as u64) <= MAX_PIXELS { w * h } else { 0 };
                RgbPixels { width: w, height: h, pixels: vec![Rgb::ZERO; n] }
            },
            |im: &mut RgbPixels, pos, (r, g, b, _a): (f32, f32, f32, f32)| {
                let w = im.width;
                if let Some(p) = im.pixels.get_mut(pos.y() * w + pos.x()) {
                    *p = Rgb::new(r, g, b);
                }
            },
        )
        .first_valid_layer()
        .all_attributes()
        .from_buffered(std::io::Cursor::new(bytes))
        .map_err(|e| e.to_string())?;
    let im = image.layer_data.channel_data.pixels;
    if im.pixels.len() != im.width * im.height {
        return Err(format!("EXR size {}x{} out of range", im.width, im.height));
    }
    Ok(im)
}

/// The text attributes of an EXR file's first layer, sorted by name.
pub fn exr_text_attributes(meta: &exr::meta::MetaData) -> Vec<(String, String)> {
    use exr::meta::attribute::AttributeValue;
    let mut out = Vec::new();
    if let Some(h) = meta.headers.first() {
        for (k, v) in &h.own_attributes.other {
            if let AttributeValue::Text(t) = v {
                out.push((k.to_string(), t.to_string()));
            }
        }
    }
    out.sort();
    out
}

/// Reads a PFM file; see [`parse_pfm`].
pub fn read_pfm(path: &Path) -> Result<RgbPixels, String> {
    { let b = MemoryBudget::process(); decode_pfm(&read_bytes(path, &b)?, &b) }
}

/// [`decode_pfm`] without a memory budget (the bytes present still bound it).
pub fn parse_pfm(data: &[u8]) -> Result<RgbPixels, String> {
    decode_pfm(data, &MemoryBudget::unlimited())
}

/// Parses a PFM (`PF` colour or `Pf` grey; the sign of the scale gives the endianness,
/// negative = little endian; rows stored bottom to top), flipping rows to top first. The pixel
/// data is checked against the bytes present and `budget` before anything is allocated, so a
/// corrupt header cannot ask for unbounded memory.
pub fn decode_pfm(data: &[u8], budget: &MemoryBudget) -> Result<RgbPixels, String> {
    let bad = |m: &str| format!("bad PFM: {}", m);
    // Header: the magic and three whitespace-separated tokens, then one whitespace byte.
    let mut pos = 0usize;
    let mut token = || -> Result<String, String> {
        while pos < data.len() && data[pos].is_ascii_whitespace() {
            pos += 1;
        }
        let start = pos;
        while pos < data.len() && !data[pos].is_ascii_whitespace() {
            pos += 1;
        }
        if start == pos {
            return Err(bad("truncated header"));
        }
        if pos - start > 32 {
            return Err(bad("header token too long"));
        }
        Ok(String::from_utf8_lossy(&data[start..pos]).into_owned())
    };
    let channels = match token()?.as_str() {
        "PF" => 3,
        "Pf" => 1,
        _ => return Err(bad("magic is not PF or Pf")),
    };
    let w: usize = token()?.parse().map_err(|_| bad("bad width"))?;
    let h: usize = token()?.parse().map_err(|_| bad("bad height"))?;
    let scale: f32 = token()?.parse().map_err(|_| bad("bad scale"))?;
    pos += 1; // the single whitespace byte after the scale
    let n = w.checked_mul(h).and_then(|n| n.checked_mul(channels * 4)).ok_or_else(|| bad("size overflows"))?;
    let px = data
        .get(pos..)
        .and_then(|d| d.get(..n))
        .ok_or_else(|| bad(&format!("{} bytes of pixels, expected {}", data.len().saturating_sub(pos), n)))?;
    // The bytes are there; the decoded pixels (12 bytes each) must fit too.
    check_claim(w as u64, h as u64, channels as u64 * 4, data.len() as u64, budget).map_err(|m| bad(&m))?;
    let little = scale < 0.0;
    let mut pixels = vec![Rgb::ZERO; w * h];
    for row in 0..h {
        let y = h - 1 - row;
        for x in 0..w {
            let mut c = [0.0f32; 3];
            for (k, v) in c.iter_mut().enumerate().take(channels) {
                let o = ((row * w + x) * channels + k) * 4;
                let b = [px[o], px[o + 1], px[o + 2], px[o + 3]];
                *v = if little { f32::from_le_bytes(b) } else { f32::from_be_bytes(b) };
            }
            if channels == 1 {
                c = [c[0]; 3];
            }
            pixels[y * w + x] = Rgb::from(c);
        }
    }
    Ok(RgbPixels { width: w, height: h, pixels })
}

/// The sRGB transfer function (linear to encoded; NaN to 0).
pub fn linear_to_srgb(v: f32) -> f32 {
    if v.is_nan() {
        return 0.0;
    }
    if v <= 0.003_130_8 {
        12.92 * v
    } else {
        1.055 * v.powf(1.0 / 2.4) - 0.055
    }
}

/// Its inverse, pbrt-v3's InverseGammaCorrect.
pub fn srgb_to_linear(v: f32) -> f32 {
    if v <= 0.04045 {
        v / 12.92
    } else {
        ((v + 0.055) / 1.055).powf(2.4)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn grey_big_endian_rows_flipped() {
        // 2x2 grey, big endian (positive scale): stored rows bottom (1, 2) then top (3, 4).
        let mut b = b"Pf\n2 2\n1.0\n".to_vec();
        for v in [1.0f32, 2.0, 3.0, 4.0] {
            b.extend_from_slice(&v.to_be_bytes());
        }
        let im = parse_pfm(&b).unwrap();
        assert_eq!((im.width, im.height), (2, 2));
        let got: Vec<f32> = im.pixels.iter().map(|p| p.x).collect();
        assert_eq!(got, [3.0, 4.0, 1.0, 2.0]);
        assert_eq!(im.pixels[0], Rgb::splat(3.0));
    }

    #[test]
    fn malformed_headers_say_what_is_wrong() {
        let msg = |b: &[u8]| parse_pfm(b).unwrap_err();
        assert_eq!(msg(b"PF"), "bad PFM: truncated header");
        assert_eq!(msg(b"P6\n1 1\n255\n"), "bad PFM: magic is not PF or Pf");
        assert_eq!(msg(b"PF\nx 1\n-1\n"), "bad PFM: bad width");
        assert!(msg(b"PF\n100000 100000\n-1\n\0\0\0\0").starts_with("bad PFM: 4 bytes of pixels, expected"));
        assert_eq!(msg(b"PF\n99999999999999999999 1\n-1\n"), "bad PFM: bad width");
        assert_eq!(msg(b"PF\n4294967296 4294967296\n-1\n"), "bad PFM: size overflows");
    }
}
