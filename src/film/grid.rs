//! The tiles of a frame for `render --tile I/N` and `merge`: N rectangles in a grid of
//! rows × columns that covers the image, every pixel in exactly one tile.
//!
//! The grid: among the factorisations N = rows × cols with cols ≤ width and rows ≤ height,
//! the one whose tiles are closest to square (smallest |ln(tile width / tile height)|; a tie
//! goes to more columns). Column j spans pixels [⌊j·W/cols⌋, ⌊(j+1)·W/cols⌋), row i likewise
//! with H; tiles are numbered row by row, I = i·cols + j. So 4 tiles of a square image are
//! 2 × 2, 64 are 8 × 8, and a prime N gives strips. A count that no grid fits (N > W·H, or
//! a prime N above both W and H) is an error saying why.

use super::Bounds2i;

/// The tile grid of one frame.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct FrameGrid {
    pub width: u32,
    pub height: u32,
    pub cols: u32,
    pub rows: u32,
}

impl FrameGrid {
    /// The grid of `n` tiles over a `width` × `height` frame (see the module notes).
    pub fn new(width: u32, height: u32, n: u32) -> Result<FrameGrid, String> {
        if n == 0 {
            return Err("the tile count must be at least 1".into());
        }
        if width == 0 || height == 0 {
            return Err(format!("a {width}x{height} frame has no pixels to tile"));
        }
        if n as u64 > width as u64 * height as u64 {
            return Err(format!(
                "{n} tiles cannot cover a {width}x{height} frame: it has only {} pixels, and every tile needs at least one",
                width as u64 * height as u64
            ));
        }
        let mut best: Option<(f64, FrameGrid)> = None;
        for cols in 1..=n {
            if !n.is_multiple_of(cols) {
                continue;
            }
            let rows = n / cols;
            if cols > width || rows > height {
                continue;
            }
            let aspect = ((width as f64 / cols as f64) / (height as f64 / rows as f64)).ln().abs();
            if best.is_none_or(|(b, _)| aspect <= b + 1e-12) {
                best = Some((aspect, FrameGrid { width, height, cols, rows }));
            }
        }
        best.map(|(_, g)| g).ok_or_else(|| {
            format!(
                "{n} tiles cannot cover a {width}x{height} frame: no grid of rows x columns = {n} has at most {height} rows and {width} columns (choose another tile count)"
            )
        })
    }

    pub fn count(&self) -> u32 {
        self.cols * self.rows
    }

    /// The pixels of tile `i` (row-major), `min` inclusive, `max` exclusive.
    pub fn tile(&self, i: u32) -> Bounds2i {
        assert!(i < self.count(), "tile {i} of {}", self.count());
        let (r, c) = (i / self.cols, i % self.cols);
        let x = |j: u32| (j as u64 * self.width as u64 / self.cols as u64) as i32;
        let y = |j: u32| (j as u64 * self.height as u64 / self.rows as u64) as i32;
        Bounds2i::new([x(c), y(r)], [x(c + 1), y(r + 1)])
    }
}

/// Parses `--tile I/N` (I in 0..N).
pub fn parse_tile(s: &str) -> Result<(u32, u32), String> {
    let bad = || format!("--tile \"{s}\": expected I/N, tile I (from 0) of N, e.g. 3/16");
    let (i, n) = s.split_once('/').ok_or_else(bad)?;
    let i: u32 = i.trim().parse().map_err(|_| bad())?;
    let n: u32 = n.trim().parse().map_err(|_| bad())?;
    if n == 0 {
        return Err(format!("--tile {s}: the tile count N must be at least 1"));
    }
    if i >= n {
        return Err(format!("--tile {s}: the tile index must be below the count (0..{n}, so at most {})", n - 1));
    }
    Ok((i, n))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn grids_are_near_square() {
        let g = |w, h, n| {
            let g = FrameGrid::new(w, h, n).unwrap();
            (g.cols, g.rows)
        };
        assert_eq!(g(64, 64, 1), (1, 1));
        assert_eq!(g(64, 64, 4), (2, 2));
        assert_eq!(g(256, 256, 16), (4, 4));
        assert_eq!(g(256, 256, 64), (8, 8));
        assert_eq!(g(200, 100, 2), (2, 1));
        assert_eq!(g(100, 200, 2), (1, 2));
        assert_eq!(g(64, 64, 7), (7, 1));
        assert_eq!(g(3, 64, 7), (1, 7));
        assert_eq!(g(1920, 1080, 6), (3, 2));
    }

    /// Every pixel in exactly one tile, no tile empty, for many sizes and counts.
    #[test]
    fn tiles_cover_every_pixel_once() {
        for (w, h) in [(1, 1), (1, 7), (7, 1), (5, 3), (64, 64), (37, 23), (256, 100), (100, 256)] {
            for n in 1..=70u32 {
                let Ok(g) = FrameGrid::new(w, h, n) else {
                    assert!(n > w * h || (n > w && n > h), "{n} tiles of {w}x{h} should fit");
                    continue;
                };
                assert_eq!(g.count(), n);
                let mut hits = vec![0u8; (w * h) as usize];
                for i in 0..n {
                    let t = g.tile(i);
                    assert!(!t.is_empty(), "tile {i}/{n} of {w}x{h} is empty");
                    for y in t.min[1]..t.max[1] {
                        for x in t.min[0]..t.max[0] {
                            hits[(y as u32 * w + x as u32) as usize] += 1;
                        }
                    }
                }
                assert!(hits.iter().all(|&c| c == 1), "{n} tiles of {w}x{h}: a pixel covered {:?} times", hits.iter().find(|&&c| c != 1));
            }
        }
    }

    #[test]
    fn impossible_counts_are_clear_errors() {
        let e = FrameGrid::new(4, 4, 17).unwrap_err();
        assert!(e.contains("17 tiles cannot cover a 4x4 frame") && e.contains("only 16 pixels"), "{e}");
        // 67 is prime and above both sides of 64x64: only strips would do, and they do not fit.
        let e = FrameGrid::new(64, 64, 67).unwrap_err();
        assert!(e.contains("no grid") && e.contains("67"), "{e}");
        assert!(FrameGrid::new(64, 64, 0).is_err());
        assert_eq!(FrameGrid::new(4, 4, 16).unwrap().tile(15), Bounds2i::new([3, 3], [4, 4]));
    }

    #[test]
    fn tile_arguments() {
        assert_eq!(parse_tile("3/16").unwrap(), (3, 16));
        assert_eq!(parse_tile("0/1").unwrap(), (0, 1));
        assert!(parse_tile("16/16").unwrap_err().contains("below the count"));
        assert!(parse_tile("1/0").unwrap_err().contains("at least 1"));
        assert!(parse_tile("3").is_err());
        assert!(parse_tile("a/4").is_err());
        assert!(parse_tile("-1/4").is_err());
    }
}
