//! plymesh: every encoding, quads, skipped polygons, uv names, normals, and hostile files
//! (truncated, lying headers, bad types, bad indices) giving located errors.

use bicluster::diag::{Diagnostics, FileLoc};
use bicluster::geometry::{Mat4, Vec2, Vec3};
use bicluster::parse::{ParamValues, RawParam};
use bicluster::scene::shapes::{create_shape, ShapeContext, ShapeMesh};
use bicluster::scene::ParamSet;
use std::path::Path;

fn loc() -> FileLoc {
    FileLoc::new("scene.pbrt".into(), 7, 3)
}

fn load(dirs: &[&Path], file: &str) -> (bicluster::diag::Result<ShapeMesh>, Diagnostics) {
    let raw = vec![RawParam { ty: "string".into(), name: "filename".into(), values: ParamValues::Strings(vec![file.into()]), loc: loc() }];
    let mut d = Diagnostics::default();
    let ps = ParamSet::from_raw(raw, Some(loc()), &mut d).unwrap();
    let ctx = ShapeContext {
        object_to_world: Mat4::IDENTITY,
        reverse_orientation: false,
        search_dirs: dirs.iter().map(|p| p.to_path_buf()).collect(),
        loc: loc(),
    };
    let r = create_shape("plymesh", &ps, &ctx, &mut d).map(|s| s.unwrap());
    (r, d)
}

/// Vertices of a unit square and a fifth point, with normals and uvs.
const P: [[f32; 3]; 5] = [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [1.0, 1.0, 0.0], [0.0, 1.0, 0.0], [0.5, 2.0, 0.0]];

/// Writes a PLY with `vertex` (x y z nx ny nz <u> <v>) and `face` lists in `enc`
/// ("ascii", "binary_little_endian", "binary_big_endian").
fn write_ply(path: &Path, enc: &str, uvnames: (&str, &str), faces: &[&[u32]]) {
    let mut h = format!(
        "ply\nformat {} 1.0\ncomment test\nelement vertex {}\nproperty float x\nproperty float y\nproperty float z\n\
         property float nx\nproperty float ny\nproperty float nz\nproperty float {}\nproperty float {}\n\
         property uchar red\nelement face {}\nproperty list uchar int vertex_indices\nend_header\n",
        enc,
        P.len(),
        uvnames.0,
        uvnames.1,
        faces.len()
    );
    let mut body: Vec<u8> = Vec::new();
    let be = enc == "binary_big_endian";
    let f32b = |v: f32, b: &mut Vec<u8>| b.extend_from_slice(&if be { v.to_be_bytes() } else { v.to_le_bytes() });
    let i32b = |v: i32, b: &mut Vec<u8>| b.extend_from_slice(&if be { v.to_be_bytes() } else { v.to_le_bytes() });
    for (k, p) in P.iter().enumerate() {
        let vals = [p[0], p[1], p[2], 0.0, 0.0, 1.0, p[0] * 0.5, p[1] * 0.25];
        if enc == "ascii" {
            let s: Vec<String> = vals.iter().map(|v| v.to_string()).collect();
            h += &format!("{} {}\n", s.join(" "), k);
        } else {
            for v in vals {
                f32b(v, &mut body);
            }
            body.push(k as u8);
        }
    }
    for f in faces {
        if enc == "ascii" {
            let s: Vec<String> = f.iter().map(|v| v.to_string()).collect();
            h += &format!("{} {}\n", f.len(), s.join(" "));
        } else {
            body.push(f.len() as u8);
            for &i in f.iter() {
                i32b(i as i32, &mut body);
            }
        }
    }
    let mut bytes = h.into_bytes();
    bytes.extend(body);
    std::fs::write(path, bytes).unwrap();
}

#[test]
fn every_encoding_reads_the_same_mesh() {
    let dir = tempfile::tempdir().unwrap();
    for enc in ["ascii", "binary_little_endian", "binary_big_endian"] {
        let name = format!("{}.ply", enc);
        write_ply(&dir.path().join(&name), enc, ("u", "v"), &[&[0, 1, 2], &[3, 2, 4]]);
        let (r, d) = load(&[dir.path()], &name);
        let s = r.unwrap_or_else(|e| panic!("{}: {}", enc, e));
        assert!(d.warnings.is_empty());
        let m = &s.mesh;
        assert_eq!(m.indices, vec![[0, 1, 2], [3, 2, 4]], "{}", enc);
        assert_eq!(m.p.len(), 5);
        assert_eq!(m.p[4], Vec3::new(0.5, 2.0, 0.0));
        assert_eq!(m.n.as_ref().unwrap()[2], Vec3::Z);
        assert_eq!(m.uv.as_ref().unwrap()[2], Vec2::new(0.5, 0.25));
        assert_eq!(s.triangles_read, 2);
        assert_eq!(s.degenerate, 0);
    }
}

#[test]
fn quads_split_as_pbrt_and_other_polygons_skipped_with_one_warning() {
    let dir = tempfile::tempdir().unwrap();
    let f = dir.path().join("q.ply");
    write_ply(&f, "binary_little_endian", ("s", "t"), &[&[0, 1, 2, 3], &[0, 1, 2, 3, 4], &[1, 2, 3, 4, 0], &[0, 1, 4]]);
    let (r, d) = load(&[dir.path()], "q.ply");
    let s = r.unwrap();
    // pbrt-v3 plymesh.cpp: (0,1,2) and (3,0,2).
    assert_eq!(s.mesh.indices, vec![[0, 1, 2], [3, 0, 2], [0, 1, 4]]);
    assert_eq!(s.triangles_read, 3);
    assert_eq!(d.warnings.len(), 1, "{:?}", d.warnings);
    assert!(d.warnings[0].message.contains("2 faces"), "{}", d.warnings[0].message);
    assert_eq!(d.warnings[0].loc, Some(loc()));
}

#[test]
fn uv_property_names() {
    let dir = tempfile::tempdir().unwrap();
    for names in [("u", "v"), ("s", "t"), ("texture_u", "texture_v"), ("texture_s", "texture_t")] {
        let f = dir.path().join("uv.ply");
        write_ply(&f, "ascii", names, &[&[0, 1, 2]]);
        let s = load(&[dir.path()], "uv.ply").0.unwrap();
        assert_eq!(s.mesh.uv.as_ref().expect("uv read")[1], Vec2::new(0.5, 0.0), "{:?}", names);
    }
    // Names pbrt-v3 does not know: no uv at all.
    write_ply(&dir.path().join("uv.ply"), "ascii", ("foo", "bar"), &[&[0, 1, 2]]);
    assert!(load(&[dir.path()], "uv.ply").0.unwrap().mesh.uv.is_none());
}

#[test]
fn search_dirs_in_order_and_missing_file() {
    let a = tempfile::tempdir().unwrap();
    let b = tempfile::tempdir().unwrap();
    write_ply(&b.path().join("only_b.ply"), "ascii", ("u", "v"), &[&[0, 1, 2]]);
    write_ply(&a.path().join("both.ply"), "ascii", ("u", "v"), &[&[0, 1, 2]]);
    write_ply(&b.path().join("both.ply"), "ascii", ("u", "v"), &[&[0, 1, 2], &[0, 2, 3]]);
    assert_eq!(load(&[a.path(), b.path()], "only_b.ply").0.unwrap().mesh.indices.len(), 1);
    assert_eq!(load(&[a.path(), b.path()], "both.ply").0.unwrap().mesh.indices.len(), 1, "first directory wins");
    let e = load(&[a.path(), b.path()], "nowhere.ply").0.unwrap_err();
    assert_eq!(e.loc, Some(loc()));
    assert!(e.message.contains("nowhere.ply") && e.message.contains("not found"), "{}", e.message);
}

/// Every hostile file must give a located error naming the file, and never panic.
fn expect_error(bytes: &[u8], what: &str, needle: &str) {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("bad.ply"), bytes).unwrap();
    let e = load(&[dir.path()], "bad.ply").0.err().unwrap_or_else(|| panic!("{}: no error", what));
    assert_eq!(e.loc, Some(loc()), "{}", what);
    assert!(e.message.contains("bad.ply"), "{}: {}", what, e.message);
    assert!(e.message.to_lowercase().contains(needle), "{}: {}", what, e.message);
}

#[test]
fn hostile_files_give_located_errors() {
    let dir = tempfile::tempdir().unwrap();
    let good = dir.path().join("g.ply");
    write_ply(&good, "binary_little_endian", ("u", "v"), &[&[0, 1, 2], &[0, 2, 3]]);
    let bytes = std::fs::read(&good).unwrap();
    // Truncated anywhere in the payload (cuts at every byte of the last 40).
    let header_len = bytes.windows(11).position(|w| w == b"end_header\n").unwrap() + 11;
    for cut in (header_len..bytes.len()).rev().take(40) {
        expect_error(&bytes[..cut], &format!("cut at {}", cut), "");
    }
    // Truncated in the header.
    expect_error(&bytes[..30], "header cut", "header");
    // A lying header: a billion faces in a few bytes, checked before allocating.
    let header = std::str::from_utf8(&bytes[..header_len]).unwrap().replace("element face 2", "element face 1000000000");
    let mut lb = header.into_bytes();
    lb.extend_from_slice(&bytes[header_len..]);
    expect_error(&lb, "lying face count", "more data than the file holds");
    expect_error(
        b"ply\nformat binary_little_endian 1.0\nelement vertex 4000000000\nproperty float x\nproperty float y\nproperty float z\nelement face 0\nproperty list uchar int vertex_indices\nend_header\n",
        "lying vertex count",
        "more data",
    );
    expect_error(
        b"ply\nformat binary_little_endian 1.0\nelement vertex 0\nproperty float x\nproperty float y\nproperty float z\nelement face 0\nproperty list uchar int vertex_indices\nelement junk 4000000000\nend_header\n",
        "property-less element",
        "more data",
    );
    // Unknown property type.
    expect_error(
        b"ply\nformat ascii 1.0\nelement vertex 1\nproperty float128 x\nend_header\n0\n",
        "unknown type",
        "header",
    );
    // No vertex_indices, no face element, no x.
    expect_error(
        b"ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\nelement face 1\nproperty list uchar int foo\nend_header\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n",
        "no vertex_indices",
        "vertex_indices",
    );
    expect_error(
        b"ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\nproperty float z\nend_header\n0 0 0\n",
        "no face",
        "face",
    );
    expect_error(
        b"ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\nelement face 0\nproperty list uchar int vertex_indices\nend_header\n0 0\n",
        "no z",
        "x, y, z",
    );
    // Indices out of range and negative.
    let bad_index = "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n0 0 0\n1 0 0\n0 1 0\n3 0 1 IDX\n";
    expect_error(bad_index.replace("IDX", "3").as_bytes(), "index 3 of 3", "out of range");
    expect_error(bad_index.replace("IDX", "-1").as_bytes(), "index -1", "out of range");
    // Garbage numbers in ASCII.
    expect_error(bad_index.replace("1 0 0\n", "1 zero 0\n").replace("IDX", "2").as_bytes(), "garbage", "");
    // Not a PLY at all.
    expect_error(b"\x00\x01binary junk", "junk", "header");
}

#[test]
fn degenerate_faces_counted_not_kept() {
    let dir = tempfile::tempdir().unwrap();
    let f = dir.path().join("d.ply");
    // A repeated index and three collinear points (0, 1 and a point on the x axis is not
    // available, so use the repeated-index form twice).
    write_ply(&f, "ascii", ("u", "v"), &[&[0, 1, 2], &[0, 0, 1], &[2, 2, 2]]);
    let s = load(&[dir.path()], "d.ply").0.unwrap();
    assert_eq!(s.triangles_read, 3, "pbrt-v3 counts degenerates as mesh triangles");
    assert_eq!(s.degenerate, 2);
    assert_eq!(s.mesh.indices, vec![[0, 1, 2]]);
}

#[test]
fn real_scene_plys_load() {
    let Some(base) = bicluster::testdata::scene("conference/geometry") else { return };
    let mut total = 0;
    for e in std::fs::read_dir(&base).unwrap() {
        let p = e.unwrap().path();
        let (r, d) = load(&[base.as_path()], p.file_name().unwrap().to_str().unwrap());
        let s = r.unwrap();
        assert!(d.warnings.is_empty());
        total += s.triangles_read;
    }
    // scenes/README.md: conference room, 331,195 pbrt-v3 mesh triangles, of which the 8
    // ceiling panels (2 triangles each) are trianglemeshes in conference.pbrt.
    assert_eq!(total, 331_195 - 16);
}
