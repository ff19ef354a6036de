//! `plymesh`: PLY files (ASCII, binary little and big endian) read with ply-rs-bw into
//! typed element structs, with pbrt-v3's semantics (plymesh.cpp):
//! `vertex` x y z, optional nx ny nz and uv as (u,v), (s,t), (texture_u,texture_v) or
//! (texture_s,texture_t); `face` `vertex_indices` (or `vertex_index`) lists. Quads split
//! as (0,1,2), (3,0,2); other polygon sizes are skipped with one warning per file.
//!
//! Hostile files (truncated, lying element counts, unknown types) give an error naming the
//! file; element counts are checked against the file size before anything is allocated.

use super::object::{ObjectMesh, ShapeContext};
use crate::diag::{Diagnostics, Error, Result};
use crate::geometry::{Vec2, Vec3};
use crate::memory::MemoryBudget;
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
        diags.warn_kind(
            Some(&ctx.loc),
            "plymesh: polygons skipped",
            format!(
                "plymesh: PLY file \"{}\": {} faces with other than 3 or 4 vertices skipped",
                path.display(),
                data.skipped_faces
            ),
        )?;
    }
    Ok(data.mesh)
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

/// A PLY file read.
#[derive(Clone, Debug, Default)]
pub struct PlyData {
    /// The mesh in the file's own space: triangles (quads split), indices checked against
    /// the vertex count.
    pub mesh: ObjectMesh,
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

/// Reads a PLY file, its size and its header's counts checked against the process's memory
/// budget ([`MemoryBudget::process`]). Errors are plain messages; the caller adds the
/// location and file name.
pub(super) fn read_ply(path: &Path) -> std::result::Result<PlyData, String> {
    let budget = MemoryBudget::process();
    let bytes = crate::imageio::read_bytes(path, &budget).map_err(|e| format!("cannot read: {}", e))?;
    parse_ply(&bytes, &budget)
}

/// Parses PLY bytes (see [`read_ply`]).
pub(super) fn parse_ply(bytes: &[u8], budget: &MemoryBudget) -> std::result::Result<PlyData, String> {
    parse_ply_with(bytes, true, budget)
}

/// Bytes a vertex and a face take while a PLY is read and turned into a mesh: the element
/// records, then the mesh's columns (position, normal, uv; up to two triangles a face).
const VERTEX_BYTES: u64 = (std::mem::size_of::<PlyVertex>() + 12 + 12 + 8) as u64;
const FACE_BYTES: u64 = (std::mem::size_of::<PlyFace>() + 2 * 12) as u64;

/// `fast`: decode binary payloads with [`binary::decode`] (false: always with ply-rs-bw;
/// the tests compare the two).
fn parse_ply_with(bytes: &[u8], fast: bool, budget: &MemoryBudget) -> std::result::Result<PlyData, String> {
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
    let count = |name: &str| header.elements.get(name).map_or(0, |e| e.count as u64);
    let (nv, nf) = (count("vertex"), count("face"));
    let mesh_bytes = nv.saturating_mul(VERTEX_BYTES).saturating_add(nf.saturating_mul(FACE_BYTES));
    budget.check(&format!("the header's {nv} vertices and {nf} faces"), mesh_bytes, "a smaller mesh").map_err(|e| e.message)?;

    // Binary payloads are decoded by hand (ply-rs-bw's per-property name dispatch and one
    // Vec per face list dominated plymesh loading). Anything the fast path does not accept
    // (a truncated file, a negative list count, ...) is decoded again by ply-rs-bw, so
    // that errors and their messages stay ply-rs-bw's.
    let start = reader.get_ref().position() as usize;
    if let Some((verts, faces)) = fast.then(|| binary::decode(&bytes[start..], &header)).flatten() {
        return finish(verts, faces, has_n, has_uv);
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
    finish(verts.unwrap_or_default(), faces.unwrap_or_default(), has_n, has_uv)
}

/// Splits quads, checks indices and keeps the vertex attributes the header declares.
fn finish(verts: Vec<PlyVertex>, faces: Vec<PlyFace>, has_n: bool, has_uv: bool) -> std::result::Result<PlyData, String> {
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
    Ok(PlyData { mesh: ObjectMesh { p, n, uv, indices, quadric: false }, skipped_faces: skipped })
}

/// Hand-written decoder of binary (little- or big-endian) payloads, with the same results as
/// reading them through ply-rs-bw into [`PlyVertex`] and [`PlyFace`]: every scalar converted
/// to f32 with `as`, index lists converted as [`PlyFace`]'s setters do, properties applied in
/// header order (a later same-slot property wins, as it does there).
mod binary {
    use super::{from_float, from_signed, is_index_list, PlyFace, PlyVertex};
    use ply_rs_bw::ply::{Encoding, Header, PropertyType, ScalarType};

    /// Where a vertex property goes: a `PlyVertex` slot (0..3 p, 3..6 n, 6..8 uv), or nowhere.
    fn vertex_slot(name: &str) -> Option<usize> {
        Some(match name {
            "x" => 0,
            "y" => 1,
            "z" => 2,
            "nx" => 3,
            "ny" => 4,
            "nz" => 5,
            "u" | "s" | "texture_u" | "texture_s" => 6,
            "v" | "t" | "texture_v" | "texture_t" => 7,
            _ => return None,
        })
    }

    fn size(t: &ScalarType) -> usize {
        super::scalar_size(t) as usize
    }

    struct Src<'a> {
        b: &'a [u8],
        pos: usize,
        big: bool,
    }

    impl<'a> Src<'a> {
        #[inline]
        fn take<const N: usize>(&mut self) -> Option<[u8; N]> {
            let s = self.b.get(self.pos..self.pos + N)?;
            self.pos += N;
            let mut a: [u8; N] = s.try_into().ok()?;
            if self.big {
                a.reverse();
            }
            Some(a)
        }
        #[inline]
        fn skip(&mut self, n: usize) -> Option<()> {
            let end = self.pos.checked_add(n)?;
            if end > self.b.len() {
                return None;
            }
            self.pos = end;
            Some(())
        }
        /// A scalar as f32, converted as ply-rs-bw's setters and `PlyVertex::put` do.
        #[inline]
        fn f32(&mut self, t: &ScalarType) -> Option<f32> {
            Some(match t {
                ScalarType::Char => i8::from_le_bytes(self.take()?) as f32,
                ScalarType::UChar => u8::from_le_bytes(self.take()?) as f32,
                ScalarType::Short => i16::from_le_bytes(self.take()?) as f32,
                ScalarType::UShort => u16::from_le_bytes(self.take()?) as f32,
                ScalarType::Int => i32::from_le_bytes(self.take()?) as f32,
                ScalarType::UInt => u32::from_le_bytes(self.take()?) as f32,
                ScalarType::Float => f32::from_le_bytes(self.take()?),
                ScalarType::Double => f64::from_le_bytes(self.take()?) as f32,
            })
        }
        /// A list entry as a vertex index, converted as `PlyFace`'s setters do.
        #[inline]
        fn index(&mut self, t: &ScalarType) -> Option<u32> {
            Some(match t {
                ScalarType::Char => from_signed(i8::from_le_bytes(self.take()?) as i64),
                ScalarType::UChar => u8::from_le_bytes(self.take()?) as u32,
                ScalarType::Short => from_signed(i16::from_le_bytes(self.take()?) as i64),
                ScalarType::UShort => u16::from_le_bytes(self.take()?) as u32,
                ScalarType::Int => from_signed(i32::from_le_bytes(self.take()?) as i64),
                ScalarType::UInt => u32::from_le_bytes(self.take()?),
                ScalarType::Float => from_float(f32::from_le_bytes(self.take()?) as f64),
                ScalarType::Double => from_float(f64::from_le_bytes(self.take()?)),
            })
        }
        /// A list count; `None` for negative or non-integer counts (ply-rs-bw reports those).
        #[inline]
        fn count(&mut self, t: &ScalarType) -> Option<usize> {
            match t {
                ScalarType::Char => usize::try_from(i8::from_le_bytes(self.take()?)).ok(),
                ScalarType::UChar => Some(u8::from_le_bytes(self.take()?) as usize),
                ScalarType::Short => usize::try_from(i16::from_le_bytes(self.take()?)).ok(),
                ScalarType::UShort => Some(u16::from_le_bytes(self.take()?) as usize),
                ScalarType::Int => usize::try_from(i32::from_le_bytes(self.take()?)).ok(),
                ScalarType::UInt => usize::try_from(u32::from_le_bytes(self.take()?)).ok(),
                ScalarType::Float | ScalarType::Double => None,
            }
        }
        /// Skips one property value of any type.
        #[inline]
        fn skip_property(&mut self, t: &PropertyType) -> Option<()> {
            match t {
                PropertyType::Scalar(s) => self.skip(size(s)),
                PropertyType::List(c, s) => {
                    let n = self.count(c)?;
                    self.skip(n.checked_mul(size(s))?)
                }
            }
        }
    }

    /// Vertices whose properties are all scalars: a fixed stride, decoded without per-value
    /// bounds checks. `None` when some property is a list (the general loop takes those).
    fn fixed_vertices(src: &mut Src, props: &[&PropertyType], slots: &[Option<usize>], count: usize) -> Option<Vec<PlyVertex>> {
        let mut plan = Vec::new(); // (byte offset, type, slot)
        let mut stride = 0usize;
        for (t, slot) in props.iter().zip(slots) {
            let PropertyType::Scalar(s) = t else { return None };
            if let Some(k) = slot {
                plan.push((stride, s.clone(), *k));
            }
            stride += size(s);
        }
        let len = count.checked_mul(stride)?;
        let body = src.b.get(src.pos..src.pos.checked_add(len)?)?;
        let big = src.big;
        let mut out = Vec::with_capacity(count);
        let all_f32_le = !big && plan.iter().all(|(_, s, _)| *s == ScalarType::Float);
        if stride == 0 {
            out.resize_with(count, PlyVertex::default);
        } else if all_f32_le {
            for c in body.chunks_exact(stride) {
                let mut v = [0f32; 8];
                for &(o, _, k) in &plan {
                    v[k] = f32::from_le_bytes([c[o], c[o + 1], c[o + 2], c[o + 3]]);
                }
                out.push(PlyVertex { p: [v[0], v[1], v[2]], n: [v[3], v[4], v[5]], uv: [v[6], v[7]] });
            }
        } else {
            for c in body.chunks_exact(stride) {
                let mut v = [0f32; 8];
                for (o, s, k) in &plan {
                    let mut one = Src { b: c, pos: *o, big };
                    v[*k] = one.f32(s)?;
                }
                out.push(PlyVertex { p: [v[0], v[1], v[2]], n: [v[3], v[4], v[5]], uv: [v[6], v[7]] });
            }
        }
        src.pos += len;
        Some(out)
    }

    /// The usual little-endian face element: only `list uchar int|uint vertex_indices`.
    fn uchar_int_faces(src: &mut Src, signed: bool, count: usize) -> Option<Vec<PlyFace>> {
        let b = src.b;
        let mut pos = src.pos;
        let mut out = Vec::with_capacity(count);
        for _ in 0..count {
            let n = *b.get(pos)? as usize;
            let body = b.get(pos + 1..pos + 1 + 4 * n)?;
            let mut f = PlyFace { idx: [0; 4], len: n as u32 };
            for (d, c) in f.idx.iter_mut().zip(body.chunks_exact(4)) {
                let raw = [c[0], c[1], c[2], c[3]];
                *d = if signed { from_signed(i32::from_le_bytes(raw) as i64) } else { u32::from_le_bytes(raw) };
            }
            out.push(f);
            pos += 1 + 4 * n;
        }
        src.pos = pos;
        Some(out)
    }

    /// Decodes the payload after the header, stopping once `vertex` and `face` are read.
    /// `None`: not binary, or anything irregular (the caller then uses ply-rs-bw).
    pub(super) fn decode(payload: &[u8], header: &Header) -> Option<(Vec<PlyVertex>, Vec<PlyFace>)> {
        let big = match header.encoding {
            Encoding::BinaryLittleEndian => false,
            Encoding::BinaryBigEndian => true,
            Encoding::Ascii => return None,
        };
        let mut src = Src { b: payload, pos: 0, big };
        let mut verts: Option<Vec<PlyVertex>> = None;
        let mut faces: Option<Vec<PlyFace>> = None;
        for e in header.elements.values() {
            if verts.is_some() && faces.is_some() {
                break;
            }
            let props: Vec<&PropertyType> = e.properties.values().map(|p| &p.data_type).collect();
            match e.name.as_str() {
                "vertex" => {
                    let slots: Vec<Option<usize>> = e
                        .properties
                        .values()
                        .map(|p| match p.data_type {
                            PropertyType::Scalar(_) => vertex_slot(&p.name),
                            PropertyType::List(..) => None, // PlyVertex ignores lists
                        })
                        .collect();
                    if let Some(out) = fixed_vertices(&mut src, &props, &slots, e.count) {
                        verts = Some(out);
                        continue;
                    }
                    // The header size check bounds `count` by the file size.
                    let mut out = Vec::with_capacity(e.count);
                    for _ in 0..e.count {
                        let mut v = [0f32; 8];
                        for (t, slot) in props.iter().zip(&slots) {
                            match (t, slot) {
                                (PropertyType::Scalar(s), Some(k)) => v[*k] = src.f32(s)?,
                                _ => src.skip_property(t)?,
                            }
                        }
                        out.push(PlyVertex { p: [v[0], v[1], v[2]], n: [v[3], v[4], v[5]], uv: [v[6], v[7]] });
                    }
                    verts = Some(out);
                }
                "face" => {
                    let is_idx: Vec<bool> = e.properties.values().map(|p| is_index_list(&p.name)).collect();
                    if let [PropertyType::List(ScalarType::UChar, it @ (ScalarType::Int | ScalarType::UInt))] = props[..] {
                        if is_idx[0] && !big {
                            faces = Some(uchar_int_faces(&mut src, *it == ScalarType::Int, e.count)?);
                            continue;
                        }
                    }
                    let mut out = Vec::with_capacity(e.count);
                    for _ in 0..e.count {
                        let mut f = PlyFace::default();
                        for (t, &idx) in props.iter().zip(&is_idx) {
                            match t {
                                PropertyType::List(c, s) if idx => {
                                    let n = src.count(c)?;
                                    let kept = n.min(4);
                                    for d in f.idx.iter_mut().take(kept) {
                                        *d = src.index(s)?;
                                    }
                                    src.skip((n - kept).checked_mul(size(s))?)?;
                                    f.len = n.min(u32::MAX as usize) as u32;
                                }
                                _ => src.skip_property(t)?,
                            }
                        }
                        out.push(f);
                    }
                    faces = Some(out);
                }
                _ => {
                    for _ in 0..e.count {
                        for t in &props {
                            src.skip_property(t)?;
                        }
                    }
                }
            }
        }
        Some((verts.unwrap_or_default(), faces.unwrap_or_default()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The fast binary decoder must give exactly (bit for bit) what ply-rs-bw gives, errors
    /// included: compare the two paths on one file.
    fn same(bytes: &[u8], what: &str) {
        let fast = parse_ply_with(bytes, true, &MemoryBudget::unlimited());
        let slow = parse_ply_with(bytes, false, &MemoryBudget::unlimited());
        match (fast, slow) {
            (Ok(a), Ok(b)) => {
                let bits3 = |v: &[Vec3]| v.iter().flat_map(|q| q.to_array().map(f32::to_bits)).collect::<Vec<_>>();
                let bits2 = |v: &[Vec2]| v.iter().flat_map(|q| q.to_array().map(f32::to_bits)).collect::<Vec<_>>();
                let (am, bm) = (&a.mesh, &b.mesh);
                assert_eq!(bits3(&am.p), bits3(&bm.p), "{}: P", what);
                assert_eq!(am.n.as_deref().map(bits3), bm.n.as_deref().map(bits3), "{}: N", what);
                assert_eq!(am.uv.as_deref().map(bits2), bm.uv.as_deref().map(bits2), "{}: uv", what);
                assert_eq!(am.indices, bm.indices, "{}: indices", what);
                assert_eq!(a.skipped_faces, b.skipped_faces, "{}: skipped", what);
            }
            (Err(a), Err(b)) => assert_eq!(a, b, "{}: error", what),
            (a, b) => panic!("{}: fast {:?} but ply-rs-bw {:?}", what, a.map(|d| d.mesh.p.len()), b.map(|d| d.mesh.p.len())),
        }
    }

    #[test]
    fn fast_binary_equals_ply_rs_on_scene_files() {
        let Some(scenes) = crate::testdata::scenes() else { return };
        let mut n = 0;
        for dir in ["conference/geometry", "sanmiguel/geometry/ply"] {
            let base = scenes.join(dir);
            for e in std::fs::read_dir(&base).unwrap_or_else(|e| panic!("{}: {}", base.display(), e)) {
                let p = e.unwrap().path();
                if p.extension().is_some_and(|x| x == "ply") {
                    same(&std::fs::read(&p).unwrap(), &p.display().to_string());
                    n += 1;
                }
            }
        }
        assert!(n > 150, "only {} PLY files found", n);
    }

    /// A binary PLY with every scalar type somewhere: an element before `vertex` (with a
    /// list), vertex properties of mixed types with a list and an unknown property among
    /// them, and faces with a scalar, a second list and 3-, 4- and 5-sided polygons.
    /// `plain`: without the vertex list and the extra face properties (the fixed-stride
    /// vertex and the single-list face paths).
    fn mixed(big: bool, count_ty: &str, index_ty: &str, plain: bool) -> Vec<u8> {
        let enc = if big { "binary_big_endian" } else { "binary_little_endian" };
        let mut b = format!(
            "ply\nformat {enc} 1.0\nelement junk 2\nproperty list uchar short stuff\nproperty double w\n\
             element vertex 5\nproperty double x\nproperty float y\nproperty short z\nproperty uchar nx\n\
             property char ny\nproperty int nz\n{vlist}property uint texture_s\n\
             property ushort texture_t\nproperty float weird\n\
             element face 3\n{flags}property list {count_ty} {index_ty} vertex_indices\n\
             {other}end_header\n",
            vlist = if plain { "" } else { "property list ushort float extra\n" },
            flags = if plain { "" } else { "property uchar flags\n" },
            other = if plain { "" } else { "property list uchar uchar other\n" },
        )
        .into_bytes();
        let mut put = |x: &[u8]| {
            let mut x = x.to_vec();
            if big {
                x.reverse();
            }
            b.extend_from_slice(&x);
        };
        for j in 0..2u8 {
            put(&[j]);
            for k in 0..j as i16 {
                put(&k.to_le_bytes());
            }
            put(&(j as f64 * 0.1).to_le_bytes());
        }
        for v in 0..5i32 {
            put(&(v as f64 * 0.1 + 1e-12).to_le_bytes());
            put(&(-(v as f32) / 3.0).to_le_bytes());
            put(&(-(v as i16) * 1000).to_le_bytes());
            put(&[200 + v as u8]);
            put(&(-(v as i8) * 20).to_le_bytes());
            put(&(v * 16_777_217).to_le_bytes()); // not representable in f32: rounds
            if !plain {
                put(&(v as u16).to_le_bytes());
                for k in 0..v {
                    put(&(k as f32).to_le_bytes());
                }
            }
            put(&(v as u32 * 7).to_le_bytes());
            put(&(v as u16 * 3).to_le_bytes());
            put(&1.5f32.to_le_bytes());
        }
        let faces: [&[u32]; 3] = [&[0, 1, 2], &[1, 2, 3, 4], &[0, 1, 2, 3, 4]];
        for f in faces {
            if !plain {
                put(&[7]);
            }
            let count = f.len() as u32;
            match count_ty {
                "uchar" => put(&[count as u8]),
                "ushort" => put(&(count as u16).to_le_bytes()),
                "int" => put(&(count as i32).to_le_bytes()),
                _ => put(&count.to_le_bytes()),
            }
            for &i in f {
                match index_ty {
                    "int" => put(&(i as i32).to_le_bytes()),
                    "uint" => put(&i.to_le_bytes()),
                    "ushort" => put(&(i as u16).to_le_bytes()),
                    "char" => put(&(i as i8).to_le_bytes()),
                    "float" => put(&(i as f32).to_le_bytes()),
                    _ => put(&(i as f64).to_le_bytes()),
                }
            }
            if !plain {
                put(&[2]);
                put(&[9]);
                put(&[9]);
            }
        }
        b
    }

    #[test]
    fn fast_binary_equals_ply_rs_on_mixed_types() {
        for k in 0..2 * 4 * 6 * 2 {
            let big = k % 2 == 1;
            let count_ty = ["uchar", "ushort", "int", "uint"][k / 2 % 4];
            let index_ty = ["int", "uint", "ushort", "char", "float", "double"][k / 8 % 6];
            let plain = k / 48 == 1;
            let b = mixed(big, count_ty, index_ty, plain);
            let what = format!("big {} count {} index {} plain {}", big, count_ty, index_ty, plain);
            same(&b, &what);
            // The file is well formed: the fast path must have taken it, not failed.
            let mut r = Reader::new(Cursor::new(&b[..]));
            let header = Parser::<Skip>::new().read_header(&mut r).unwrap();
            assert!(binary::decode(&b[r.get_ref().position() as usize..], &header).is_some(), "{}", what);
            let d = parse_ply_with(&b, true, &MemoryBudget::unlimited()).unwrap();
            assert_eq!((d.mesh.p.len(), d.mesh.indices.len(), d.skipped_faces), (5, 3, 1), "{}", what);
            assert!(d.mesh.n.is_some() && d.mesh.uv.is_some(), "{}", what);
            // Every truncation is an error, the same one as ply-rs-bw's.
            for cut in (b.len() - 120..b.len()).step_by(7) {
                same(&b[..cut], &format!("{} cut at {}", what, cut));
            }
        }
    }

    #[test]
    fn fast_binary_equals_ply_rs_on_bad_values() {
        let head = "ply\nformat binary_little_endian 1.0\nelement vertex 3\nproperty float x\nproperty float y\n\
                    property float z\nelement face 1\nproperty list char int vertex_indices\nend_header\n";
        let mut verts = Vec::new();
        for v in [0f32, 0., 0., 1., 0., 0., 0., 1., 0.] {
            verts.extend_from_slice(&v.to_le_bytes());
        }
        // A negative list count, and a negative index (ply-rs-bw errors; we give our message).
        for (count, idx) in [(-3i8, [0i32, 1, 2]), (3, [0, -1, 2]), (3, [0, 1, 3])] {
            let mut b = head.as_bytes().to_vec();
            b.extend_from_slice(&verts);
            b.push(count as u8);
            for i in idx {
                b.extend_from_slice(&i.to_le_bytes());
            }
            same(&b, &format!("count {} indices {:?}", count, idx));
            assert!(parse_ply(&b, &MemoryBudget::unlimited()).is_err());
        }
    }
}
