//! Writes the seed corpora of the fuzz targets (`fuzz/seeds/TARGET/`): small files of every
//! kind each reader takes, made with the writers the project (and the `image` crate) has;
//! and copies small PLY files of the shared scene pack into `fuzz/corpus/ply/` (the long
//! runs' working corpus, not committed). Run from the package root:
//!
//!     cargo run --release --example fuzz_seeds [SCENES_DIR]
//!
//! The seeds are committed; rerun this after a format changes.

use bicluster::film::{Image, ImageMetadata};
use bicluster::geometry::{Rgb, Vec3};
use bicluster::vpl::{Provenance, Vpl, VplSet};
use std::path::{Path, PathBuf};

fn main() {
    let root = PathBuf::from("fuzz/seeds");
    let scenes = std::env::args().nth(1).map(PathBuf::from).unwrap_or_else(|| PathBuf::from("../shared/scenes"));
    let dir = |t: &str| {
        let d = root.join(t);
        std::fs::create_dir_all(&d).unwrap();
        d
    };
    ply_seeds(&dir("ply"), &scenes);
    let tmp = std::env::temp_dir().join(format!("bicluster-seeds-{}", std::process::id()));
    std::fs::create_dir_all(&tmp).unwrap();
    image_seeds(&dir("texture"), &dir("diff_image"), &tmp);
    vpl_seeds(&dir("vpl_file"));
    tile_seeds(&dir("tile"), &tmp);
    suite_seeds(&dir("suite"));
    // The scene reader's: the bundled scenes.
    for e in std::fs::read_dir("pbrt-scenes").unwrap().flatten() {
        if e.path().extension().is_some_and(|x| x == "pbrt") {
            std::fs::copy(e.path(), dir("parse_str").join(e.file_name())).unwrap();
        }
    }
    let _ = std::fs::remove_dir_all(&tmp);
}

fn gradient(w: usize, h: usize) -> Image {
    let mut im = Image::new(w, h);
    for y in 0..h {
        for x in 0..w {
            im.pixels[y * w + x] = Rgb::new(x as f32 / w as f32, y as f32 / h as f32, 0.5 + 0.5 * ((x + y) % 2) as f32);
        }
    }
    im
}

/// A quad and a triangle with normals and uvs, as a PLY of `format` with vertex coordinates
/// of `ty` and an index list of `list`.
fn ply(format: &str, ty: &str, list: (&str, &str)) -> Vec<u8> {
    let p = [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [1.0, 1.0, 0.0], [0.0, 1.0, 0.0], [0.5, 0.5, 1.0]];
    let faces: [&[u32]; 2] = [&[0, 1, 2, 3], &[0, 1, 4]];
    let mut s = format!(
        "ply\nformat {format} 1.0\ncomment fuzz seed\nelement vertex 5\nproperty {ty} x\nproperty {ty} y\nproperty {ty} z\nproperty float nx\nproperty float ny\nproperty float nz\nproperty float u\nproperty float v\nelement face 2\nproperty list {} {} vertex_indices\nend_header\n",
        list.0, list.1
    )
    .into_bytes();
    let big = format.contains("big");
    let scalar = |out: &mut Vec<u8>, t: &str, v: f64| {
        let b: Vec<u8> = match t {
            "char" => vec![v as i8 as u8],
            "uchar" => vec![v as u8],
            "short" => if big { (v as i16).to_be_bytes().to_vec() } else { (v as i16).to_le_bytes().to_vec() },
            "ushort" => if big { (v as u16).to_be_bytes().to_vec() } else { (v as u16).to_le_bytes().to_vec() },
            "int" => if big { (v as i32).to_be_bytes().to_vec() } else { (v as i32).to_le_bytes().to_vec() },
            "uint" => if big { (v as u32).to_be_bytes().to_vec() } else { (v as u32).to_le_bytes().to_vec() },
            "double" => if big { v.to_be_bytes().to_vec() } else { v.to_le_bytes().to_vec() },
            _ => if big { (v as f32).to_be_bytes().to_vec() } else { (v as f32).to_le_bytes().to_vec() },
        };
        out.extend(b);
    };
    if format == "ascii" {
        for v in p {
            s.extend(format!("{} {} {} 0 0 1 {} {}\n", v[0], v[1], v[2], v[0], v[1]).bytes());
        }
        for f in faces {
            s.extend(format!("{} {}\n", f.len(), f.iter().map(|i| i.to_string()).collect::<Vec<_>>().join(" ")).bytes());
        }
    } else {
        for v in p {
            for c in v {
                scalar(&mut s, ty, c);
            }
            for c in [0.0, 0.0, 1.0, v[0], v[1]] {
                scalar(&mut s, "float", c);
            }
        }
        for f in faces {
            scalar(&mut s, list.0, f.len() as f64);
            for &i in f {
                scalar(&mut s, list.1, i as f64);
            }
        }
    }
    s
}

fn ply_seeds(out: &Path, scenes: &Path) {
    for (i, format) in ["ascii", "binary_little_endian", "binary_big_endian"].iter().enumerate() {
        for ty in ["float", "double", "char", "uchar", "short", "ushort", "int", "uint"] {
            std::fs::write(out.join(format!("{i}-{ty}.ply")), ply(format, ty, ("uchar", "int"))).unwrap();
        }
        for list in [("uchar", "uint"), ("ushort", "short"), ("int", "uchar"), ("uchar", "float")] {
            std::fs::write(out.join(format!("{i}-list-{}-{}.ply", list.0, list.1)), ply(format, "float", list)).unwrap();
        }
    }
    // The scene pack's smallest meshes, as they are, into the (uncommitted) working corpus
    // of the long runs: the pack's files are its authors', not this repository's.
    let out = &PathBuf::from("fuzz/corpus/ply");
    std::fs::create_dir_all(out).unwrap();
    let mut small: Vec<(u64, PathBuf)> = Vec::new();
    let mut stack = vec![scenes.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).into_iter().flatten().flatten() {
            let p = e.path();
            if p.is_dir() {
                stack.push(p);
            } else if p.extension().is_some_and(|x| x == "ply") {
                let len = e.metadata().map_or(u64::MAX, |m| m.len());
                if len <= 8192 {
                    small.push((len, p));
                }
            }
        }
    }
    small.sort();
    for (k, (_, p)) in small.iter().step_by(4).take(12).enumerate() {
        std::fs::copy(p, out.join(format!("pack-{k}.ply"))).unwrap();
    }
}

/// `prefix` then the file's bytes (the targets' first byte chooses the extension or format).
fn prefixed(out: &Path, name: &str, prefix: u8, bytes: &[u8]) {
    let mut v = vec![prefix];
    v.extend_from_slice(bytes);
    std::fs::write(out.join(name), v).unwrap();
}

fn image_seeds(texture: &Path, diff: &Path, tmp: &Path) {
    let im = gradient(12, 8);
    let rgb8: Vec<u8> = im.pixels.iter().flat_map(|p| [p.x, p.y, p.z]).map(|c| (c * 255.0) as u8).collect();
    let buf = image::RgbImage::from_raw(12, 8, rgb8).unwrap();
    let dynimg = image::DynamicImage::ImageRgb8(buf);
    // texture's extensions: png, tga, jpg, hdr, pfm, exr, bmp (indices 0..6).
    let encodings: [(&str, u8, image::DynamicImage); 9] = [
        ("png", 0, dynimg.clone()),
        ("png", 0, image::DynamicImage::ImageLuma8(dynimg.to_luma8())),
        ("png", 0, image::DynamicImage::ImageRgba16(dynimg.to_rgba16())),
        ("tga", 1, dynimg.clone()),
        ("tga", 1, image::DynamicImage::ImageLumaA8(dynimg.to_luma_alpha8())),
        ("jpg", 2, dynimg.clone()),
        ("hdr", 3, image::DynamicImage::ImageRgb32F(dynimg.to_rgb32f())),
        ("bmp", 6, dynimg.clone()),
        ("bmp", 6, image::DynamicImage::ImageRgba8(dynimg.to_rgba8())),
    ];
    for (k, (ext, prefix, img)) in encodings.iter().enumerate() {
        let p = tmp.join(format!("s{k}.{ext}"));
        img.save(&p).unwrap();
        let bytes = std::fs::read(&p).unwrap();
        prefixed(texture, &format!("{k}.{ext}"), *prefix, &bytes);
        if *ext == "png" {
            prefixed(diff, &format!("{k}.png"), 2, &bytes);
        }
    }
    for (k, (w, h)) in [(12, 8), (1, 1), (3, 17)].iter().enumerate() {
        let im = gradient(*w, *h);
        let pfm = tmp.join("s.pfm");
        im.write(&pfm, &vec![]).unwrap();
        let bytes = std::fs::read(&pfm).unwrap();
        prefixed(texture, &format!("pfm-{k}.pfm"), 4, &bytes);
        prefixed(diff, &format!("pfm-{k}.pfm"), 0, &bytes);
        let exr = tmp.join("s.exr");
        im.write(&exr, &vec![("bicluster.spp".into(), "4".into())]).unwrap();
        let bytes = std::fs::read(&exr).unwrap();
        prefixed(texture, &format!("exr-{k}.exr"), 5, &bytes);
        prefixed(diff, &format!("exr-{k}.exr"), 1, &bytes);
    }
    // A grey PFM, big endian (positive scale).
    let mut grey = b"Pf\n3 2\n1.0\n".to_vec();
    for v in [0.0f32, 0.5, 1.0, 2.0, 4.0, 8.0] {
        grey.extend_from_slice(&v.to_be_bytes());
    }
    prefixed(texture, "pfm-grey.pfm", 4, &grey);
    prefixed(diff, "pfm-grey.pfm", 0, &grey);
}

fn vpl_seeds(out: &Path) {
    for (k, n) in [0usize, 1, 7].iter().enumerate() {
        let mut set = VplSet::default();
        for i in 0..*n {
            let f = i as f32;
            set.push(Vpl { position: Vec3::new(f, 1.0, -f), normal: Vec3::Y, power: Rgb::new(1.0, 0.5, f), radius: 0.1 * f, area: 0.01 });
        }
        let prov = Provenance {
            scene_hash: 0x0123_4567_89ab_cdef,
            generator: vec![("mode".into(), "surface".into()), ("nvpls".into(), n.to_string()), ("seed".into(), "0".into())],
            emitters: (*n as u64).min(2),
        };
        let mut bytes = Vec::new();
        set.write_to(&mut bytes, &prov).unwrap();
        std::fs::write(out.join(format!("vpls-{k}.vpl")), bytes).unwrap();
    }
}

fn tile_seeds(out: &Path, tmp: &Path) {
    use bicluster::cli::render::meta;
    for (k, (i, n, win)) in [(0u32, 4u32, [0, 6, 0, 4]), (3, 4, [6, 12, 4, 8]), (0, 1, [0, 12, 0, 8])].iter().enumerate() {
        let (w, h) = ((win[1] - win[0]) as usize, (win[3] - win[2]) as usize);
        let im = gradient(w, h);
        let md: ImageMetadata = vec![
            (meta::PIXEL_WINDOW.into(), format!("{} {} {} {}", win[0], win[1], win[2], win[3])),
            (meta::FULL_RESOLUTION.into(), "12x8".into()),
            (meta::SCENE_HASH.into(), "0123456789abcdef".into()),
            (meta::VIEW_HASH.into(), "fedcba9876543210".into()),
            (meta::INTEGRATOR.into(), "path".into()),
            (meta::PARAMETERS.into(), "maxdepth=2".into()),
            (meta::SAMPLER.into(), "halton".into()),
            (meta::SPP.into(), "4".into()),
            (meta::SEED.into(), "0".into()),
            (meta::TILE.into(), format!("{i}/{n}")),
            (meta::TILE_GRID.into(), "2x2".into()),
            (meta::RENDER_TIME.into(), "0.5".into()),
        ];
        let p = tmp.join("tile.exr");
        im.write(&p, &md).unwrap();
        std::fs::copy(&p, out.join(format!("tile-{k}.exr"))).unwrap();
    }
}

fn suite_seeds(out: &Path) {
    // The committed suites, their scene files pointed at the fuzz target's `scene.pbrt`.
    for e in std::fs::read_dir("compare").unwrap().flatten() {
        let p = e.path();
        if p.extension().is_some_and(|x| x == "toml") {
            let text = std::fs::read_to_string(&p).unwrap();
            let text: String = text
                .lines()
                .map(|l| if l.trim_start().starts_with("file") && l.contains('=') { "file = \"scene.pbrt\"".to_string() } else { l.to_string() })
                .collect::<Vec<_>>()
                .join("\n");
            for quick in [0u8, 1] {
                prefixed(out, &format!("{}-{quick}.toml", p.file_stem().unwrap().to_string_lossy()), quick, text.as_bytes());
            }
        }
    }
}
