//! `plymesh`: PLY files (ASCII, binary little and big endian) read with ply-rs-bw into
//! typed element structs, with pbrt-v3's semantics (plymesh.cpp):
//! `vertex` x y z, optional nx ny nz and uv as (u,v), (s,t), (texture_u,texture_v) or
//! (texture_s,texture_t); `face` `vertex_indices` (or `vertex_index`) lists. Quads split
//! as (0,1,2), (3,0,2); other polygon sizes are skipped with one warning per file.
//!
//! Hostile files (truncated, lying element counts, unknown types) give an error naming the
//! file; element counts are checked against the file size before anything is allocated.

use super::{ObjectMesh, ShapeContext};
use crate::diag::{Diagnostics, Error, Result};
use crate::geometry::{Vec2, Vec3};
use crate::scene::ParamSet;
use ply_rs_bw::parser::{Parser, Reader};
use ply_rs_bw::ply::{Encoding, ElementDef, PropertyAccess, PropertyAccessResult, PropertyType, ScalarType};
use std::io::Cursor;
use std::path::{Path, PathBuf};

pub(super) fn create(params: &ParamSet, ctx: &ShapeContext, diags: &mut Diagnostics) -> Result<ObjectMesh> {
    let name = params
        .string_opt("filename")?
        .ok_or_else(|| Error::at(&ctx.loc, "plymesh: no \"filename\" given"))?;
    let path = resolve(&name, &ctx.search_dirs).ok_or_else(|| {
        let dirs: Vec<String> = ctx.search_dirs.iter().map(|d| d.display().to_string()).collect();
        Error::at(&ctx.loc, format!("plymesh: PLY file \"{}\" not found (searched {})", name, dirs.join(", ")))
    })?;
    let data = read_ply(&path).map_err(|m| Error::at(&ctx.loc, format!("plymesh: PLY file \"{}\": {}", path.display(), m)))?;
    if data.skipped_faces > 0 {
        diags.warn(
            Some(&ctx.loc),
            format!(
                "plymesh: PLY file \"{}\": {} faces with other than 3 or 4 vertices skipped",
                path.display(),
                data.skipped_faces
            ),
        )?;
    }
    Ok(ObjectMesh { p: data.p, n: data.n, uv: data.uv, indices: data.indices, quadric: false })
}

/// The first of `dirs` in which `name` exists (absolute names are taken as they are).
pub fn resolve(name: &str, dirs: &[PathBuf]) -> Option<PathBuf> {
    let p = Path::new(name);
    if p.is_absolute() {
        return p.is_file().then(|| p.to_path_buf());
    }
    if dirs.is_empty() {
        return p.is_file().then(|| p.to_path_buf());
    }
    dirs.iter().map(|d| d.join(p)).find(|c| c.is_file())
}

/// A PLY mesh in the file's own space.
#[derive(Clone, Debug, Default)]
pub struct PlyData {
    pub p: Vec<Vec3>,
    pub n: Option<Vec<Vec3>>,
    pub uv: Option<Vec<Vec2>>,
    /// Triangles, quads already split; indices checked against the vertex count.
    pub indices: Vec<[u32; 3]>,
    /// Faces with other than 3 or 4 vertices, left out.
    pub skipped_faces: u64,
}

#[derive(Default)]
struct PlyVertex {
    p: [f32; 3],
    n: [f32; 3],
    uv: [f32; 2],
}

impl PlyVertex {
    #[inline]
    fn put(&mut self, name: &str, v: f32) -> PropertyAccessResult {
        // Which uv pair a file uses is decided from the header; a file that declares two
        // pairs gets the later one here (pbrt-v3 takes the first; no real file does this).
        let slot = match name {
            "x" => &mut self.p[0],
            "y" => &mut self.p[1],
            "z" => &mut self.p[2],
            "nx" => &mut self.n[0],
            "ny" => &mut self.n[1],
            "nz" => &mut self.n[2],
            "u" | "s" | "texture_u" | "texture_s" => &mut self.uv[0],
            "v" | "t" | "texture_v" | "texture_t" => &mut self.uv[1],
            _ => return PropertyAccessResult::Ignored,
        };
        *slot = v;
        PropertyAccessResult::Set
    }
}

impl PropertyAccess for PlyVertex {
    fn new() -> Self {
        Self::default()
    }
    fn set_float(&mut self, name: &str, v: f32) -> PropertyAccessResult {
        self.put(name, v)
    }
    fn set_double(&mut self, name: &str, v: f64) -> PropertyAccessResult {
        self.put(name, v as f32)
    }
    fn set_char(&mut self, name: &str, v: i8) -> PropertyAccessResult {
        self.put(name, v as f32)
    }
    fn set_uchar(&mut self, name: &str, v: u8) -> PropertyAccessResult {
        self.put(name, v as f32)
    }
    fn set_short(&mut self, name: &str, v: i16) -> PropertyAccessResult {
        self.put(name, v as f32)
    }
    fn set_ushort(&mut self, name: &str, v: u16) -> PropertyAccessResult {
        self.put(name, v as f32)
    }
    fn set_int(&mut self, name: &str, v: i32) -> PropertyAccessResult {
        self.put(name, v as f32)
    }
    fn set_uint(&mut self, name: &str, v: u32) -> PropertyAccessResult {
        self.put(name, v as f32)
    }
}

/// One face: up to 4 indices kept; `len` is the declared size. Negative or non-integral
/// indices are recorded as `u32::MAX`, which fails the range check later.
#[derive(Default)]
struct PlyFace {
    idx: [u32; 4],
    len: u32,
}

fn is_index_list(name: &str) -> bool {
    name == "vertex_indices" || name == "vertex_index"
}

impl PlyFace {
    #[inline]
    fn put<T: Copy>(&mut self, name: &str, v: &[T], conv: impl Fn(T) -> u32) -> PropertyAccessResult {
        if !is_index_list(name) {
            return PropertyAccessResult::Ignored;
        }
        self.len = v.len().min(u32::MAX as usize) as u32;
        for (d, &s) in self.idx.iter_mut().zip(v) {
            *d = conv(s);
        }
        PropertyAccessResult::Set
    }
}

fn from_signed(v: i64) -> u32 {
    u32::try_from(v).unwrap_or(u32::MAX)
}
fn from_float(v: f64) -> u32 {
    if v >= 0.0 && v < u32::MAX as f64 && v.fract() == 0.0 { v as u32 } else { u32::MAX }
}

impl PropertyAccess for PlyFace {
    fn new() -> Self {
        Self::default()
    }
    fn set_list_char(&mut self, name: &str, v: Vec<i8>) -> PropertyAccessResult {
        self.put(name, &v, |x| from_signed(x as i64))
    }
    fn set_list_uchar(&mut self, name: &str, v: Vec<u8>) -> PropertyAccessResult {
        self.put(name, &v, |x| x as u32)
    }
    fn set_list_short(&mut self, name: &str, v: Vec<i16>) -> PropertyAccessResult {
        self.put(name, &v, |x| from_signed(x as i64))
    }
    fn set_list_ushort(&mut self, name: &str, v: Vec<u16>) -> PropertyAccessResult {
        self.put(name, &v, |x| x as u32)
    }
    fn set_list_int(&mut self, name: &str, v: Vec<i32>) -> PropertyAccessResult {
        self.put(name, &v, |x| from_signed(x as i64))
    }
    fn set_list_uint(&mut self, name: &str, v: Vec<u32>) -> PropertyAccessResult {
        self.put(name, &v, |x| x)
    }
    fn set_list_float(&mut self, name: &str, v: Vec<f32>) -> PropertyAccessResult {
        self.put(name, &v, |x| from_float(x as f64))
    }
    fn set_list_double(&mut self, name: &str, v: Vec<f64>) -> PropertyAccessResult {
        self.put(name, &v, from_float)
    }
}

/// Elements we do not use: read (to stay in step) and dropped.
struct Skip;
impl PropertyAccess for Skip {
    fn new() -> Self {
        Skip
    }
}

fn scalar_size(t: &ScalarType) -> u64 {
    match t {
        ScalarType::Char | ScalarType::UChar => 1,
        ScalarType::Short | ScalarType::UShort => 2,
        ScalarType::Int | ScalarType::UInt | ScalarType::Float => 4,
        ScalarType::Double => 8,
    }
}

/// The fewest bytes one element can take: binary scalars at their size and lists at their
/// count; in ASCII every value is at least a digit and a separator. At least 1, so that an
/// element without properties cannot claim an unbounded count.
fn min_element_size(e: &ElementDef, enc: Encoding) -> u64 {
    let s: u64 = e
        .properties
        .values()
        .map(|p| match (&p.data_type, enc) {
            (_, Encoding::Ascii) => 2,
            (PropertyType::Scalar(t), _) => scalar_size(t),
            (PropertyType::List(c, _), _) => scalar_size(c),
        })
        .sum();
    s.max(1)
}

fn has(e: &ElementDef, name: &str) -> bool {
    e.properties.contains_key(name)
}

/// Reads a PLY file. Errors are plain messages; the caller adds the location and file name.
pub fn read_ply(path: &Path) -> std::result::Result<PlyData, String> {
    let bytes = std::fs::read(path).map_err(|e| format!("cannot read: {}", e))?;
    parse_ply(&bytes)
}

/// Parses PLY bytes (see [`read_ply`]).
pub fn parse_ply(bytes: &[u8]) -> std::result::Result<PlyData, String> {
    let mut reader = Reader::new(Cursor::new(bytes));
    let header = Parser::<Skip>::new().read_header(&mut reader).map_err(|e| format!("bad header: {}", e))?;
    let enc = header.encoding;

    let vdef = header.elements.get("vertex").ok_or("no \"vertex\" element")?;
    if !(has(vdef, "x") && has(vdef, "y") && has(vdef, "z")) {
        return Err("vertex coordinate properties x, y, z not found".into());
    }
    let fdef = header.elements.get("face").ok_or("no \"face\" element")?;
    let index_prop = fdef
        .properties
        .values()
        .find(|p| is_index_list(&p.name))
        .ok_or("face element has no \"vertex_indices\" property")?;
    if !matches!(index_prop.data_type, PropertyType::List(..)) {
        return Err(format!("face property \"{}\" is not a list", index_prop.name));
    }
    let has_n = has(vdef, "nx") && has(vdef, "ny") && has(vdef, "nz");
    let has_uv = [("u", "v"), ("s", "t"), ("texture_u", "texture_v"), ("texture_s", "texture_t")]
        .iter()
        .any(|(a, b)| has(vdef, a) && has(vdef, b));

    // A lying header cannot make us allocate or loop beyond what the file can hold.
    let remaining = bytes.len() as u64 - reader.get_ref().position();
    let mut need: u128 = 0;
    for e in header.elements.values() {
        need += e.count as u128 * min_element_size(e, enc) as u128;
    }
    if need > remaining as u128 {
        return Err(format!(
            "header declares more data than the file holds (at least {} bytes needed, {} present): truncated or corrupt",
            need, remaining
        ));
    }

    let mut verts: Option<Vec<PlyVertex>> = None;
    let mut faces: Option<Vec<PlyFace>> = None;
    for e in header.elements.values() {
        if verts.is_some() && faces.is_some() {
            break; // later elements do not matter
        }
        let what = |err: ply_rs_bw::parser::ParseError| format!("reading element \"{}\": {}", e.name, err);
        match e.name.as_str() {
            "vertex" => verts = Some(Parser::<PlyVertex>::new().read_payload_for_element(&mut reader, e, &header).map_err(what)?),
            "face" => faces = Some(Parser::<PlyFace>::new().read_payload_for_element(&mut reader, e, &header).map_err(what)?),
            _ => {
                Parser::<Skip>::new().read_payload_for_element(&mut reader, e, &header).map_err(what)?;
            }
        }
    }
    let verts = verts.unwrap_or_default();
    let faces = faces.unwrap_or_default();

    let nv = verts.len();
    let mut indices = Vec::with_capacity(faces.len() + faces.len() / 4);
    let mut skipped = 0u64;
    for (k, f) in faces.iter().enumerate() {
        let n = f.len as usize;
        if n != 3 && n != 4 {
            skipped += 1;
            continue;
        }
        if let Some(&bad) = f.idx[..n].iter().find(|&&i| i as usize >= nv) {
            let shown = if bad == u32::MAX { "negative or invalid".to_string() } else { bad.to_string() };
            return Err(format!("face {}: vertex index {} out of range ({} vertices)", k, shown, nv));
        }
        let i = f.idx;
        indices.push([i[0], i[1], i[2]]);
        if n == 4 {
            indices.push([i[3], i[0], i[2]]);
        }
    }
    let p = verts.iter().map(|v| Vec3::from(v.p)).collect();
    let n = has_n.then(|| verts.iter().map(|v| Vec3::from(v.n)).collect());
    let uv = has_uv.then(|| verts.iter().map(|v| Vec2::from(v.uv)).collect());
    Ok(PlyData { p, n, uv, indices, skipped_faces: skipped })
}
