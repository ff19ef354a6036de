//! The film: pbrt-v3's weighted-average reconstruction, pixel value = Σ w·L / Σ w over the
//! samples whose filter support covers the pixel, for the pixels of the crop window.
//!
//! Determinism: samples are accumulated into [`FilmTile`]s (a tile holds its pixels plus the
//! filter overlap), and tiles are merged into the film in a fixed order, so the float sums
//! are the same at any thread count. Integrators that finish per shading point instead of per
//! camera ray add [`FilmSample`]s (film position, radiance, weight) through the same filter,
//! in the order of their arrays, which is deterministic too.

pub mod filter;
pub mod grid;
pub mod image;

pub use filter::Filter;
pub use image::{Image, ImageMetadata};

/// A film resolution written "WxH" (as `--resolution`, suites and tile headers write it), each
/// side 1 to 65536 pixels; the error names what was expected.
pub fn parse_resolution(s: &str) -> std::result::Result<(u32, u32), String> {
    let bad = || format!("\"{}\": expected WxH with sides of 1 to 65536 pixels, e.g. 640x480", s);
    let (w, h) = s.split_once(['x', 'X']).ok_or_else(bad)?;
    let w: u32 = w.trim().parse().map_err(|_| bad())?;
    let h: u32 = h.trim().parse().map_err(|_| bad())?;
    if w == 0 || h == 0 || w > 1 << 16 || h > 1 << 16 {
        return Err(bad());
    }
    Ok((w, h))
}

use crate::geometry::{Rgb, Vec2};
use crate::scene::FilmDesc;

/// Integer pixel bounds, `min` inclusive, `max` exclusive.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
pub struct Bounds2i {
    pub min: [i32; 2],
    pub max: [i32; 2],
}

impl Bounds2i {
    pub fn new(min: [i32; 2], max: [i32; 2]) -> Self {
        Bounds2i { min, max }
    }
    pub fn width(&self) -> i32 {
        (self.max[0] - self.min[0]).max(0)
    }
    pub fn height(&self) -> i32 {
        (self.max[1] - self.min[1]).max(0)
    }
    pub fn area(&self) -> u64 {
        self.width() as u64 * self.height() as u64
    }
    pub fn is_empty(&self) -> bool {
        self.width() == 0 || self.height() == 0
    }
    pub fn intersect(&self, o: &Bounds2i) -> Bounds2i {
        Bounds2i {
            min: [self.min[0].max(o.min[0]), self.min[1].max(o.min[1])],
            max: [self.max[0].min(o.max[0]), self.max[1].min(o.max[1])],
        }
    }
    pub fn contains(&self, x: i32, y: i32) -> bool {
        x >= self.min[0] && x < self.max[0] && y >= self.min[1] && y < self.max[1]
    }
    /// Splits into tiles of `size` x `size` in row-major order (the merge order): the cells
    /// of the grid whose corners are at `anchor + size * (i, j)`, clipped to these bounds.
    /// A crop window's tiles anchored where the whole frame's are are the frame's tiles
    /// clipped, so each of its pixels sums the same samples in the same grouping.
    pub fn tiles(&self, size: i32, anchor: [i32; 2]) -> Vec<Bounds2i> {
        let size = size.max(1);
        let start = |lo: i32, a: i32| a + (lo - a).div_euclid(size) * size;
        let mut v = Vec::new();
        let mut y = start(self.min[1], anchor[1]);
        while y < self.max[1] {
            let mut x = start(self.min[0], anchor[0]);
            while x < self.max[0] {
                v.push(Bounds2i::new([x.max(self.min[0]), y.max(self.min[1])], [(x + size).min(self.max[0]), (y + size).min(self.max[1])]));
                x += size;
            }
            y += size;
        }
        v
    }
}

/// pbrt-v3's cropped pixel bounds: [ceil(res * x0), ceil(res * x1)) per axis.
fn crop_pixel_bounds(xres: u32, yres: u32, crop: [f32; 4]) -> Bounds2i {
    // In f32 as pbrt-v3 does: 40 * 0.1f rounds to exactly 4 in f32 (ceil 4), but is
    // 4.00000006 in f64 (ceil 5).
    let c = |res: u32, f: f32| (res as f32 * f.clamp(0.0, 1.0)).ceil() as i32;
    Bounds2i::new([c(xres, crop[0]), c(yres, crop[2])], [c(xres, crop[1]), c(yres, crop[3])])
}

/// Bytes of a film's pixels for `desc` (its crop window), before it is made.
pub fn film_bytes(desc: &FilmDesc) -> u64 {
    crop_pixel_bounds(desc.xres, desc.yres, desc.crop_window).area() * std::mem::size_of::<Pixel>() as u64
}

/// pbrt-v3's GetSampleBounds for pixels `b` and filter radius `r`.
fn sample_bounds_of(b: Bounds2i, r: Vec2) -> Bounds2i {
    Bounds2i::new(
        [(b.min[0] as f32 + 0.5 - r.x).floor() as i32, (b.min[1] as f32 + 0.5 - r.y).floor() as i32],
        [(b.max[0] as f32 - 0.5 + r.x).ceil() as i32, (b.max[1] as f32 - 0.5 + r.y).ceil() as i32],
    )
}

#[derive(Clone, Copy, Debug, Default)]
struct Pixel {
    /// Σ w·L, in f64 so that long accumulations and tile merges lose nothing.
    sum: [f64; 3],
    weight: f64,
}

impl Pixel {
    /// Accumulates `w * l` and `w` (in f64, so that millions of samples keep their share).
    #[inline]
    fn add(&mut self, l: Rgb, w: f64) {
        self.sum[0] += l.x as f64 * w;
        self.sum[1] += l.y as f64 * w;
        self.sum[2] += l.z as f64 * w;
        self.weight += w;
    }
}

/// One sample handed to the film by an integrator that finishes per shading point.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FilmSample {
    /// Raster position of the camera sample.
    pub p_film: Vec2,
    pub l: Rgb,
    /// The camera ray weight (multiplies `l`, not the filter weight sum), as pbrt-v3.
    pub weight: f32,
}

/// A rectangle of the film that one worker fills.
#[derive(Clone, Debug)]
pub struct FilmTile {
    bounds: Bounds2i,
    pixels: Vec<Pixel>,
    radius: Vec2,
    /// Samples rejected because their radiance was NaN, infinite or negative.
    rejected: u64,
}

impl FilmTile {
    pub fn bounds(&self) -> Bounds2i {
        self.bounds
    }

    /// Adds a sample at raster position `p_film` to every pixel of this tile in the filter
    /// support. Non-finite or negative radiance is rejected (pbrt-v3 zeroes and reports it).
    #[inline]
    pub fn add_sample(&mut self, filter: &Filter, p_film: Vec2, l: Rgb, weight: f32) {
        let lw = l * weight;
        if !lw.is_finite() || lw.min_element() < 0.0 {
            self.rejected += 1;
            return;
        }
        // Pixel centres are at integer + 0.5: work in "discrete" coordinates.
        let pd = p_film - Vec2::splat(0.5);
        let x0 = ((pd.x - self.radius.x).ceil() as i32).max(self.bounds.min[0]);
        let y0 = ((pd.y - self.radius.y).ceil() as i32).max(self.bounds.min[1]);
        let x1 = ((pd.x + self.radius.x).floor() as i32 + 1).min(self.bounds.max[0]);
        let y1 = ((pd.y + self.radius.y).floor() as i32 + 1).min(self.bounds.max[1]);
        let w = self.bounds.width();
        for y in y0..y1 {
            for x in x0..x1 {
                let fw = filter.eval(Vec2::new(x as f32 - pd.x, y as f32 - pd.y));
                if fw == 0.0 {
                    continue;
                }
                self.pixels[((y - self.bounds.min[1]) * w + (x - self.bounds.min[0])) as usize].add(lw, fw as f64);
            }
        }
    }
}

#[derive(Clone, Debug)]
pub struct Film {
    pub full_resolution: [u32; 2],
    /// The pixels written (the crop window).
    pub pixel_bounds: Bounds2i,
    pub filter: Filter,
    /// pbrt-v3's film `scale`.
    pub scale: f32,
    pixels: Vec<Pixel>,
    pub rejected_samples: u64,
}

impl Film {
    pub fn new(desc: &FilmDesc, filter: Filter) -> Film {
        let pixel_bounds = crop_pixel_bounds(desc.xres, desc.yres, desc.crop_window);
        Film {
            full_resolution: [desc.xres, desc.yres],
            pixel_bounds,
            filter,
            scale: desc.scale,
            pixels: vec![Pixel::default(); pixel_bounds.area() as usize],
            rejected_samples: 0,
        }
    }

    /// The pixels whose samples can reach the crop window (pbrt-v3's GetSampleBounds):
    /// the crop window grown by the filter radius minus half a pixel.
    pub fn sample_bounds(&self) -> Bounds2i {
        sample_bounds_of(self.pixel_bounds, self.filter.radius)
    }

    /// The sample bounds of the whole frame (the crop window ignored): where the per-sample
    /// driver anchors its tiles, so that a crop's tiles are the frame's.
    pub fn frame_sample_bounds(&self) -> Bounds2i {
        let full = Bounds2i::new([0, 0], [self.full_resolution[0] as i32, self.full_resolution[1] as i32]);
        sample_bounds_of(full, self.filter.radius)
    }

    /// The film with its pixels set to `bounds` instead of the crop window's (a tile of the
    /// frame). `bounds` must lie inside the full resolution.
    pub fn with_pixel_bounds(mut self, bounds: Bounds2i) -> Film {
        let full = Bounds2i::new([0, 0], [self.full_resolution[0] as i32, self.full_resolution[1] as i32]);
        assert_eq!(bounds.intersect(&full), bounds, "pixel bounds outside the frame");
        self.pixel_bounds = bounds;
        self.pixels = vec![Pixel::default(); bounds.area() as usize];
        self
    }

    /// A tile for the samples of the pixels in `sample_bounds`: the film pixels they can reach.
    pub fn tile(&self, sample_bounds: Bounds2i) -> FilmTile {
        let r = self.filter.radius;
        let reach = Bounds2i::new(
            [(sample_bounds.min[0] as f32 - 0.5 - r.x).ceil() as i32, (sample_bounds.min[1] as f32 - 0.5 - r.y).ceil() as i32],
            [
                (sample_bounds.max[0] as f32 - 0.5 + r.x).floor() as i32 + 1,
                (sample_bounds.max[1] as f32 - 0.5 + r.y).floor() as i32 + 1,
            ],
        );
        let bounds = reach.intersect(&self.pixel_bounds);
        let bounds = if bounds.is_empty() { Bounds2i::new(bounds.min, bounds.min) } else { bounds };
        FilmTile { bounds, pixels: vec![Pixel::default(); bounds.area() as usize], radius: r, rejected: 0 }
    }

    /// A tile covering the whole crop window (for sequential splatting).
    pub fn full_tile(&self) -> FilmTile {
        FilmTile { bounds: self.pixel_bounds, pixels: vec![Pixel::default(); self.pixels.len()], radius: self.filter.radius, rejected: 0 }
    }

    /// Adds a tile's sums. Call in a fixed order for deterministic output.
    pub fn merge_tile(&mut self, tile: FilmTile) {
        self.rejected_samples += tile.rejected;
        let tw = tile.bounds.width();
        let fw = self.pixel_bounds.width();
        for y in tile.bounds.min[1]..tile.bounds.max[1] {
            for x in tile.bounds.min[0]..tile.bounds.max[0] {
                let s = &tile.pixels[((y - tile.bounds.min[1]) * tw + (x - tile.bounds.min[0])) as usize];
                let d = &mut self.pixels[((y - self.pixel_bounds.min[1]) * fw + (x - self.pixel_bounds.min[0])) as usize];
                for c in 0..3 {
                    d.sum[c] += s.sum[c];
                }
                d.weight += s.weight;
            }
        }
    }

    /// Adds samples through the filter, in slice order (deterministic).
    pub fn add_samples(&mut self, samples: &[FilmSample]) {
        let mut t = self.full_tile();
        for s in samples {
            t.add_sample(&self.filter, s.p_film, s.l, s.weight);
        }
        self.merge_tile(t);
    }

    /// The image of the crop window: Σ w·L / Σ w, clamped at 0 (negative lobes of Mitchell
    /// and sinc), times the film scale. Pixels no sample reached are 0.
    pub fn image(&self) -> Image {
        let w = self.pixel_bounds.width() as usize;
        let h = self.pixel_bounds.height() as usize;
        let pixels = self
            .pixels
            .iter()
            .map(|p| {
                if p.weight == 0.0 {
                    return Rgb::ZERO;
                }
                let inv = 1.0 / p.weight;
                let v = Rgb::new((p.sum[0] * inv) as f32, (p.sum[1] * inv) as f32, (p.sum[2] * inv) as f32).max(Rgb::ZERO) * self.scale;
                if v.is_finite() { v } else { Rgb::ZERO }
            })
            .collect();
        Image { width: w, height: h, pixels }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::{FilterDesc, FilterKind};

    fn desc(x: u32, y: u32, crop: [f32; 4]) -> FilmDesc {
        FilmDesc { xres: x, yres: y, crop_window: crop, filename: "f.exr".into(), scale: 1.0 }
    }

    #[test]
    fn crop_bounds_follow_pbrt() {
        // ceil(10 * 0.25) = 3, ceil(10 * 0.75) = 8.
        let b = crop_pixel_bounds(10, 20, [0.25, 0.75, 0.0, 0.5]);
        assert_eq!(b, Bounds2i::new([3, 0], [8, 10]));
        assert_eq!(crop_pixel_bounds(40, 30, [0.1, 0.9, 0.2, 1.0]), Bounds2i::new([4, 6], [36, 30]));
    }

    #[test]
    fn weighted_average_and_tiles_equal_one_tile() {
        let filter = Filter::new(&FilterDesc { kind: FilterKind::Triangle, xwidth: 1.5, ywidth: 1.5 });
        let d = desc(8, 6, [0.0, 1.0, 0.0, 1.0]);
        let mut a = Film::new(&d, filter.clone());
        let mut b = Film::new(&d, filter.clone());
        let sb = a.sample_bounds();
        assert_eq!(sb, Bounds2i::new([-1, -1], [9, 7]));
        let mut one = a.tile(sb);
        for tb in sb.tiles(3, sb.min) {
            let mut t = b.tile(tb);
            for y in tb.min[1]..tb.max[1] {
                for x in tb.min[0]..tb.max[0] {
                    let p = Vec2::new(x as f32 + 0.3, y as f32 + 0.7);
                    let l = Rgb::new(x as f32, y as f32, 1.0);
                    t.add_sample(&filter, p, l, 1.0);
                    one.add_sample(&filter, p, l, 1.0);
                }
            }
            b.merge_tile(t);
        }
        a.merge_tile(one);
        let (ia, ib) = (a.image(), b.image());
        for (pa, pb) in ia.pixels.iter().zip(&ib.pixels) {
            assert!((*pa - *pb).abs().max_element() < 1e-5);
            assert!((pa.z - 1.0).abs() < 1e-6, "constant channel must reconstruct to 1");
        }
    }

    #[test]
    fn rejects_bad_radiance() {
        let mut f = Film::new(&desc(2, 2, [0.0, 1.0, 0.0, 1.0]), Filter::box_filter(0.5));
        f.add_samples(&[
            FilmSample { p_film: Vec2::new(0.5, 0.5), l: Rgb::splat(f32::NAN), weight: 1.0 },
            FilmSample { p_film: Vec2::new(0.5, 0.5), l: Rgb::splat(2.0), weight: 1.0 },
        ]);
        f.add_samples(&[
            FilmSample { p_film: Vec2::new(1.5, 1.5), l: Rgb::splat(4.0), weight: 1.0 },
            FilmSample { p_film: Vec2::new(1.5, 0.5), l: Rgb::splat(-1.0), weight: 1.0 },
        ]);
        let im = f.image();
        assert_eq!(f.rejected_samples, 2);
        assert_eq!(im.pixels[0], Rgb::splat(2.0));
        assert_eq!(im.pixels[3], Rgb::splat(4.0));
        assert_eq!(im.pixels[1], Rgb::ZERO);
    }
}
