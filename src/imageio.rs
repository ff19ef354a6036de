//! Image readers shared by the scene (image textures, environment maps) and the film
//! (reading references back), so the scene layer does not depend on `film`: PFM by hand,
//! EXR through the `exr` crate. Errors are plain messages; callers prefix the file (and the
//! scene location) to keep them located. The sRGB curves live here for the same reason.

use crate::geometry::Rgb;
use std::path::Path;

/// Decoded linear RGB pixels, rows top to bottom.
#[derive(Clone, Debug, PartialEq)]
pub struct RgbPixels {
    pub width: usize,
    pub height: usize,
    pub pixels: Vec<Rgb>,
}

/// Most pixels an EXR may have: its header's size is allocated before any pixel is read,
/// so a corrupt header must not be able to ask for unbounded memory.
pub const MAX_EXR_PIXELS: u64 = 1 << 28;

/// Reads the first RGB(A) layer of an EXR file (alpha dropped).
pub fn read_exr(path: &Path) -> Result<RgbPixels, String> {
    let image = exr::prelude::read_first_rgba_layer_from_file(
        path,
        |res, _| {
            let (w, h) = (res.width(), res.height());
            let n = if (w as u64).saturating_mul(h as u64) <= MAX_EXR_PIXELS { w * h } else { 0 };
            RgbPixels { width: w, height: h, pixels: vec![Rgb::ZERO; n] }
        },
        |im: &mut RgbPixels, pos, (r, g, b, _a): (f32, f32, f32, f32)| {
            let w = im.width;
            if let Some(p) = im.pixels.get_mut(pos.y() * w + pos.x()) {
                *p = Rgb::new(r, g, b);
            }
        },
    )
    .map_err(|e| e.to_string())?;
    let im = image.layer_data.channel_data.pixels;
    if im.pixels.len() != im.width * im.height {
        return Err(format!("EXR size {}x{} out of range", im.width, im.height));
    }
    Ok(im)
}

/// Reads a PFM file; see [`parse_pfm`].
pub fn read_pfm(path: &Path) -> Result<RgbPixels, String> {
    let data = std::fs::read(path).map_err(|e| e.to_string())?;
    parse_pfm(&data)
}

/// Parses a PFM (`PF` colour or `Pf` grey; the sign of the scale gives the endianness,
/// negative = little endian; rows stored bottom to top), flipping rows to top first. The pixel
/// data is checked against the bytes present before anything is allocated, so a corrupt
/// header cannot ask for unbounded memory.
pub fn parse_pfm(data: &[u8]) -> Result<RgbPixels, String> {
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
