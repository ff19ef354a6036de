//! `bicluster merge TILE.exr… --out FRAME.exr`: joins the tiles of one frame
//! (`render --tile I/N`) into the whole image.
//!
//! Every tile must be readable, carry the attributes `render` writes
//! ([`super::render::meta`]), and agree with the others on the frame: full resolution,
//! scene hash, view hash (camera, filter, film), integrator, parameters, sampler, spp, seed,
//! the VPL set's checksum and the tile count. Their pixel windows must lie in the frame, not
//! overlap, and cover it. Each failure is refused with the files and the attribute or pixels
//! concerned; nothing is written then. The frame is written whole or not at all
//! ([`crate::outfile`]).

use super::render::meta;
use crate::diag::{Error, Result};
use crate::film::grid::FrameGrid;
use crate::film::{Bounds2i, Image, ImageMetadata};
use std::path::{Path, PathBuf};

#[derive(clap::Args, Debug, Default, Clone)]
pub struct MergeArgs {
    /// The tiles (EXR images written by `render --tile I/N`), in any order.
    #[arg(required = true, value_name = "TILE.exr")]
    pub tiles: Vec<PathBuf>,
    /// The frame to write (EXR, or PFM/PNG without the header).
    #[arg(long, value_name = "FRAME.exr")]
    pub out: PathBuf,
    /// No summary.
    #[arg(long)]
    pub quiet: bool,
}

/// What the tiles of one frame must share: (attribute, what a difference means).
const SAME_FRAME: &[(&str, &str)] = &[
    (meta::FULL_RESOLUTION, "another resolution"),
    (meta::SCENE_HASH, "another scene: geometry, materials, textures or lights differ"),
    (meta::VIEW_HASH, "another camera, filter or film"),
    (meta::INTEGRATOR, "another integrator"),
    (meta::PARAMETERS, "other integrator parameters"),
    (meta::SAMPLER, "another sampler"),
    (meta::SPP, "another sample count"),
    (meta::SEED, "another seed"),
    (meta::VPL_SET, "another VPL set"),
];

/// One tile as read.
pub struct Tile {
    pub path: PathBuf,
    pub metadata: ImageMetadata,
    pub window: Bounds2i,
    /// (I, N) of `render --tile I/N`, if it was rendered so.
    pub index: Option<(u32, u32)>,
    pub image: Image,
}

impl Tile {
    fn get(&self, key: &str) -> Option<&str> {
        self.metadata.iter().find(|(k, _)| k == key).map(|(_, v)| v.as_str())
    }
}

fn at(path: &Path, msg: impl std::fmt::Display) -> Error {
    Error::new(format!("{}: {}", path.display(), msg))
}

/// Reads a tile and its attributes; an unreadable (truncated, half-written) file or one
/// without the attributes is an error naming it. The file's size, its header's data window
/// and its pixel window are checked against the process's memory budget and each other
/// before its pixels are decoded.
pub fn read_tile(path: &Path) -> Result<Tile> {
    if !path.exists() {
        return Err(at(path, "no such tile (not rendered yet, or a wrong name)"));
    }
    // A glob such as tile-*.exr also matches a tile still being written (outfile's name).
    if crate::outfile::is_temporary(path) {
        return Err(at(path, "a tile being written, or left by an interrupted render (a temporary file): not merged"));
    }
    let budget = crate::memory::MemoryBudget::process();
    let bytes = crate::imageio::read_bytes(path, &budget).map_err(|m| at(path, format!("cannot read the tile: {m}")))?;
    parse_tile(&bytes, path, &budget)
}

/// [`read_tile`] of a tile's bytes (`path` names it in messages and in the [`Tile`]).
pub fn parse_tile(bytes: &[u8], path: &Path, budget: &crate::memory::MemoryBudget) -> Result<Tile> {
    let unreadable = |m: String| at(path, format!("cannot read the tile: truncated, half-written or not an EXR ({m})"));
    let exr = crate::imageio::exr_meta(bytes, budget).map_err(unreadable)?;
    let metadata = crate::imageio::exr_text_attributes(&exr);
    let get = |k: &str| metadata.iter().find(|(n, _)| n == k).map(|(_, v)| v.clone());
    let need = |k: &str| get(k).ok_or_else(|| at(path, format!("no {k} in its header: not a tile bicluster render wrote")));
    if let Some(f) = get(meta::PARTIAL_FRACTION) {
        return Err(at(path, format!("the partial image of an interrupted render ({f} of its samples): not a finished tile")));
    }
    let w = need(meta::PIXEL_WINDOW)?;
    let v: Vec<i32> = w.split_whitespace().filter_map(|x| x.parse().ok()).collect();
    if v.len() != 4 || v[0] >= v[1] || v[2] >= v[3] || v[0] < 0 || v[2] < 0 {
        return Err(at(path, format!("{} \"{w}\" is not a pixel window x0 x1 y0 y1", meta::PIXEL_WINDOW)));
    }
    let window = Bounds2i::new([v[0], v[2]], [v[1], v[3]]);
    // The window must be the image's size: compared with the header's data window before
    // any pixel is decoded.
    let size = exr.headers.first().map(|h| (h.layer_size.width(), h.layer_size.height())).unwrap_or_default();
    if size != (window.width() as usize, window.height() as usize) {
        return Err(at(path, format!("the image is {}x{} but its pixel window {w} is {}x{}", size.0, size.1, window.width(), window.height())));
    }
    for (k, _) in SAME_FRAME.iter().filter(|(k, _)| *k != meta::VPL_SET) {
        need(k)?;
    }
    let index = match get(meta::TILE) {
        None => None,
        Some(t) => Some(crate::film::grid::parse_tile(&t).map_err(|e| at(path, format!("{}: {e}", meta::TILE)))?),
    };
    let image = Image::decode(bytes, crate::film::image::ImageFormat::Exr, budget).map_err(unreadable)?;
    if (image.width, image.height) != size {
        return Err(at(path, format!("the image is {}x{} but its pixel window {w} is {}x{}", image.width, image.height, window.width(), window.height())));
    }
    Ok(Tile { path: path.to_path_buf(), metadata, window, index, image })
}

fn show(b: &Bounds2i) -> String {
    format!("x {}..{}, y {}..{}", b.min[0], b.max[0], b.min[1], b.max[1])
}

/// Checks that `tiles` are one frame covered exactly once, and assembles it. Returns the
/// frame and its header.
pub fn merge(tiles: &[Tile]) -> Result<(Image, ImageMetadata)> {
    let first = tiles.first().ok_or_else(|| Error::new("merge: no tiles"))?;
    // One frame.
    for t in &tiles[1..] {
        for (k, what) in SAME_FRAME {
            let (a, b) = (first.get(k), t.get(k));
            if a != b {
                return Err(Error::new(format!(
                    "{} and {} are not tiles of one frame: {k} is {} in the first and {} in the second ({what})",
                    first.path.display(),
                    t.path.display(),
                    a.unwrap_or("(absent)"),
                    b.unwrap_or("(absent)")
                )));
            }
        }
        let n = |t: &Tile| t.index.map(|(_, n)| n);
        if let (Some(a), Some(b)) = (n(first), n(t)) {
            if a != b {
                return Err(Error::new(format!(
                    "{} and {} are not tiles of one frame: tile counts {a} and {b}",
                    first.path.display(),
                    t.path.display()
                )));
            }
        }
    }
    let res = first.get(meta::FULL_RESOLUTION).unwrap_or_default();
    let (w, h) = crate::film::parse_resolution(res).map_err(|m| at(&first.path, format!("{} {m}", meta::FULL_RESOLUTION)))?;
    let frame = Bounds2i::new([0, 0], [w as i32, h as i32]);

    // Inside, no overlaps, nothing missing.
    for t in tiles {
        if t.window.intersect(&frame) != t.window {
            return Err(at(&t.path, format!("its pixels ({}) reach outside the {w}x{h} frame", show(&t.window))));
        }
    }
    for (i, a) in tiles.iter().enumerate() {
        for b in &tiles[i + 1..] {
            let o = a.window.intersect(&b.window);
            if !o.is_empty() {
                let same = if a.window == b.window { " (the same tile twice?)" } else { "" };
                return Err(Error::new(format!(
                    "{} and {} overlap: pixels {}{same}",
                    a.path.display(),
                    b.path.display(),
                    show(&o)
                )));
            }
        }
    }
    let covered: u64 = tiles.iter().map(|t| t.window.area()).sum();
    if covered != frame.area() {
        let mut msg = format!("the tiles cover {covered} of the frame's {} pixels", frame.area());
        if let Some((_, n)) = first.index {
            let have: Vec<u32> = tiles.iter().filter_map(|t| t.index.map(|(i, _)| i)).collect();
            let missing: Vec<u32> = (0..n).filter(|i| !have.contains(i)).collect();
            if let Ok(grid) = FrameGrid::new(w, h, n) {
                let list: Vec<String> = missing.iter().take(16).map(|&i| format!("{i}/{n} ({})", show(&grid.tile(i)))).collect();
                let more = if missing.len() > 16 { format!(" and {} more", missing.len() - 16) } else { String::new() };
                msg.push_str(&format!(": missing tile{} {}{more}", if missing.len() == 1 { "" } else { "s" }, list.join(", ")));
            }
        } else if let Some(p) = uncovered_pixel(tiles, frame) {
            msg.push_str(&format!(": pixel ({}, {}) is in none", p[0], p[1]));
        }
        return Err(Error::new(msg));
    }

    // Assemble.
    crate::memory::MemoryBudget::process().check(&format!("the {w}x{h} frame"), frame.area() * 12, "fewer, smaller tiles")?;
    let mut image = Image::new(w as usize, h as usize);
    for t in tiles {
        let (x0, y0) = (t.window.min[0] as usize, t.window.min[1] as usize);
        for y in 0..t.image.height {
            let row = &t.image.pixels[y * t.image.width..(y + 1) * t.image.width];
            let at = (y0 + y) * image.width + x0;
            image.pixels[at..at + t.image.width].copy_from_slice(row);
        }
    }
    let mut md: ImageMetadata = SAME_FRAME.iter().filter_map(|(k, _)| first.get(k).map(|v| (k.to_string(), v.to_string()))).collect();
    md.push((meta::PIXEL_WINDOW.into(), format!("0 {w} 0 {h}")));
    md.push(("bicluster.mergedTiles".into(), tiles.len().to_string()));
    let times: f64 = tiles.iter().filter_map(|t| t.get(meta::RENDER_TIME).and_then(|v| v.parse::<f64>().ok())).sum();
    md.push(("bicluster.tileRenderTimeSum".into(), format!("{:.3}", times)));
    if let Some(g) = first.get(meta::TILE_GRID) {
        md.push((meta::TILE_GRID.into(), g.to_string()));
    }
    Ok((image, md))
}

/// A pixel of `frame` in no tile's window (the tiles do not overlap): the top-left-most
/// uncovered pixel has x = 0 or a tile ending at x, and y = 0 or a tile ending at y, so only
/// those candidates are tested.
fn uncovered_pixel(tiles: &[Tile], frame: Bounds2i) -> Option<[i32; 2]> {
    let mut xs: Vec<i32> = std::iter::once(0).chain(tiles.iter().map(|t| t.window.max[0])).filter(|&x| x < frame.max[0]).collect();
    let mut ys: Vec<i32> = std::iter::once(0).chain(tiles.iter().map(|t| t.window.max[1])).filter(|&y| y < frame.max[1]).collect();
    xs.sort_unstable();
    xs.dedup();
    ys.sort_unstable();
    ys.dedup();
    for &y in &ys {
        for &x in &xs {
            if !tiles.iter().any(|t| t.window.contains(x, y)) {
                return Some([x, y]);
            }
        }
    }
    None
}

pub fn run(args: MergeArgs) -> Result<i32> {
    crate::film::image::ImageFormat::from_path(&args.out)?;
    crate::outfile::check_writable(&args.out)?;
    let tiles: Vec<Tile> = args.tiles.iter().map(|p| read_tile(p)).collect::<Result<_>>()?;
    let (image, md) = merge(&tiles)?;
    let existed = args.out.exists();
    crate::outfile::write_atomically(&args.out, |tmp| image.write(tmp, &md))?;
    if !args.quiet {
        eprintln!(
            "wrote {}{}: {}x{} from {} tiles",
            args.out.display(),
            if existed { " (replaced the existing file)" } else { "" },
            image.width,
            image.height,
            tiles.len()
        );
    }
    Ok(0)
}
