//! `loopsubdiv`: Loop subdivision with pbrt-v3's rules (loopsubdiv.cpp), refined `levels`
//! times, pushed to the limit surface and given limit-surface normals; the result is a
//! triangle mesh (pbrt-v3 counts its triangles as mesh triangles).
//!
//! Topology is index based: each face knows its three vertices and the neighbour across
//! each edge (edge j joins v[j] and v[j+1]); each vertex knows one face around it. The
//! input must be an edge-manifold, consistently wound mesh; anything else is an error
//! (pbrt-v3 would crash or loop on it).

use super::object::{checked_indices, ObjectMesh, ShapeContext};
use crate::diag::{Diagnostics, Error, Result};
use crate::geometry::Vec3;
use crate::scene::ParamSet;
use std::collections::HashMap;

const NONE: u32 = u32::MAX;
/// Refinement stops at this many faces: 4^levels growth must not exhaust memory.
const MAX_FACES: usize = 1 << 24;

#[inline]
fn next(i: usize) -> usize {
    (i + 1) % 3
}
#[inline]
fn prev(i: usize) -> usize {
    (i + 2) % 3
}

#[derive(Clone, Copy)]
struct Vert {
    p: Vec3,
    start: u32,
    child: u32,
    regular: bool,
    boundary: bool,
}

#[derive(Clone, Copy)]
struct Face {
    v: [u32; 3],
    f: [u32; 3],
    children: [u32; 4],
}

struct Mesh {
    verts: Vec<Vert>,
    faces: Vec<Face>,
}

impl Mesh {
    #[inline]
    fn vnum(&self, f: u32, v: u32) -> usize {
        // Validated topology guarantees `v` is a corner of `f`.
        self.faces[f as usize].v.iter().position(|&x| x == v).unwrap_or(0)
    }
    #[inline]
    fn next_face(&self, f: u32, v: u32) -> u32 {
        self.faces[f as usize].f[self.vnum(f, v)]
    }
    #[inline]
    fn prev_face(&self, f: u32, v: u32) -> u32 {
        self.faces[f as usize].f[prev(self.vnum(f, v))]
    }
    #[inline]
    fn next_vert(&self, f: u32, v: u32) -> u32 {
        self.faces[f as usize].v[next(self.vnum(f, v))]
    }
    #[inline]
    fn prev_vert(&self, f: u32, v: u32) -> u32 {
        self.faces[f as usize].v[prev(self.vnum(f, v))]
    }
    fn other_vert(&self, f: u32, a: u32, b: u32) -> u32 {
        let fv = self.faces[f as usize].v;
        fv.into_iter().find(|&x| x != a && x != b).unwrap_or(fv[0])
    }

    /// Walks from `start` around `v` by `step` until `None` or back at `start`; the walk is
    /// bounded by the face count, so broken input cannot loop.
    fn walk(&self, start: u32, step: impl Fn(u32) -> u32, mut visit: impl FnMut(u32)) -> bool {
        let mut f = start;
        for _ in 0..=self.faces.len() {
            f = step(f);
            if f == NONE {
                return false;
            }
            if f == start {
                return true;
            }
            visit(f);
        }
        true
    }

    fn valence(&self, v: u32) -> usize {
        let vert = self.verts[v as usize];
        let mut n = 1;
        if !vert.boundary {
            self.walk(vert.start, |f| self.next_face(f, v), |_| n += 1);
            n
        } else {
            self.walk(vert.start, |f| self.next_face(f, v), |_| n += 1);
            self.walk(vert.start, |f| self.prev_face(f, v), |_| n += 1);
            n + 1
        }
    }

    /// The one-ring of `v` in pbrt-v3's order (interior: each face's next vertex, stepping to
    /// the next face; boundary: from one boundary neighbour to the other).
    fn one_ring(&self, v: u32, ring: &mut Vec<Vec3>) {
        ring.clear();
        let vert = self.verts[v as usize];
        if !vert.boundary {
            let mut f = vert.start;
            for _ in 0..=self.faces.len() {
                ring.push(self.verts[self.next_vert(f, v) as usize].p);
                f = self.next_face(f, v);
                if f == vert.start || f == NONE {
                    break;
                }
            }
        } else {
            let mut f = vert.start;
            for _ in 0..=self.faces.len() {
                let g = self.next_face(f, v);
                if g == NONE {
                    break;
                }
                f = g;
            }
            ring.push(self.verts[self.next_vert(f, v) as usize].p);
            for _ in 0..=self.faces.len() {
                ring.push(self.verts[self.prev_vert(f, v) as usize].p);
                f = self.prev_face(f, v);
                if f == NONE {
                    break;
                }
            }
        }
    }

    fn weight_one_ring(&self, v: u32, beta: f32, ring: &mut Vec<Vec3>) -> Vec3 {
        self.one_ring(v, ring);
        let n = ring.len() as f32;
        ring.iter().fold(self.verts[v as usize].p * (1.0 - n * beta), |acc, &q| acc + q * beta)
    }

    fn weight_boundary(&self, v: u32, beta: f32, ring: &mut Vec<Vec3>) -> Vec3 {
        self.one_ring(v, ring);
        let (a, b) = (ring[0], ring[ring.len() - 1]);
        self.verts[v as usize].p * (1.0 - 2.0 * beta) + a * beta + b * beta
    }
}

fn beta(valence: usize) -> f32 {
    if valence == 3 { 3.0 / 16.0 } else { 3.0 / (8.0 * valence as f32) }
}

fn loop_gamma(valence: usize) -> f32 {
    1.0 / (valence as f32 + 3.0 / (8.0 * beta(valence)))
}

fn edge_key(a: u32, b: u32) -> (u32, u32) {
    (a.min(b), a.max(b))
}

/// Builds the topology; fails on repeated corners, non-manifold edges and inconsistent winding.
fn build(p: Vec<Vec3>, tris: &[[u32; 3]]) -> std::result::Result<Mesh, String> {
    let mut verts: Vec<Vert> = p.into_iter().map(|p| Vert { p, start: NONE, child: NONE, regular: false, boundary: false }).collect();
    let mut faces: Vec<Face> = Vec::with_capacity(tris.len());
    let mut edges: HashMap<(u32, u32), (u32, usize, bool)> = HashMap::with_capacity(tris.len() * 2);
    for (fi, t) in tris.iter().enumerate() {
        if t[0] == t[1] || t[1] == t[2] || t[0] == t[2] {
            return Err(format!("face {} repeats a vertex", fi));
        }
        faces.push(Face { v: *t, f: [NONE; 3], children: [NONE; 4] });
        for &v in t {
            verts[v as usize].start = fi as u32;
        }
        for e in 0..3 {
            let (a, b) = (t[e], t[next(e)]);
            match edges.get_mut(&edge_key(a, b)) {
                None => {
                    edges.insert(edge_key(a, b), (fi as u32, e, false));
                }
                Some((g, ge, paired)) => {
                    if *paired {
                        return Err(format!("edge {}-{} is shared by more than two faces", a, b));
                    }
                    let gv = faces[*g as usize].v;
                    if gv[*ge] == a {
                        return Err(format!("faces {} and {} are wound inconsistently", g, fi));
                    }
                    faces[*g as usize].f[*ge] = fi as u32;
                    faces[fi].f[e] = *g;
                    *paired = true;
                }
            }
        }
    }
    let mut m = Mesh { verts, faces };
    for v in 0..m.verts.len() as u32 {
        let s = m.verts[v as usize].start;
        if s == NONE {
            continue; // unused vertex: never refined, never referenced
        }
        let closed = m.walk(s, |f| m.next_face(f, v), |_| {});
        m.verts[v as usize].boundary = !closed;
        let val = m.valence(v);
        m.verts[v as usize].regular = if closed { val == 6 } else { val == 4 };
    }
    Ok(m)
}

/// One level of refinement (pbrt-v3's even/odd vertex rules).
fn refine(m: &Mesh) -> Mesh {
    let mut ring = Vec::with_capacity(16);
    let mut verts: Vec<Vert> = Vec::with_capacity(m.verts.len() * 4);
    let mut faces: Vec<Face> = vec![Face { v: [NONE; 3], f: [NONE; 3], children: [NONE; 4] }; m.faces.len() * 4];
    let mut old = Mesh { verts: m.verts.clone(), faces: m.faces.clone() };
    // Children: vertex i's child is new vertex i; face i's children are 4i..4i+4.
    for (i, v) in old.verts.iter_mut().enumerate() {
        v.child = i as u32;
    }
    for (i, f) in old.faces.iter_mut().enumerate() {
        f.children = [4 * i as u32, 4 * i as u32 + 1, 4 * i as u32 + 2, 4 * i as u32 + 3];
    }
    let old = old;
    for (i, v) in old.verts.iter().enumerate() {
        let vi = i as u32;
        let p = if v.start == NONE {
            v.p
        } else if !v.boundary {
            let b = if v.regular { 1.0 / 16.0 } else { beta(old.valence(vi)) };
            old.weight_one_ring(vi, b, &mut ring)
        } else {
            old.weight_boundary(vi, 1.0 / 8.0, &mut ring)
        };
        verts.push(Vert { p, start: NONE, child: NONE, regular: v.regular, boundary: v.boundary });
    }
    // Odd vertices, one per edge.
    let mut edge_vert: HashMap<(u32, u32), u32> = HashMap::with_capacity(old.faces.len() * 2);
    for (fi, face) in old.faces.iter().enumerate() {
        for k in 0..3 {
            let (a, b) = (face.v[k], face.v[next(k)]);
            edge_vert.entry(edge_key(a, b)).or_insert_with(|| {
                let boundary = face.f[k] == NONE;
                let (pa, pb) = (old.verts[a as usize].p, old.verts[b as usize].p);
                let p = if boundary {
                    pa * 0.5 + pb * 0.5
                } else {
                    let c = old.verts[old.other_vert(fi as u32, a, b) as usize].p;
                    let d = old.verts[old.other_vert(face.f[k], a, b) as usize].p;
                    pa * (3.0 / 8.0) + pb * (3.0 / 8.0) + c * (1.0 / 8.0) + d * (1.0 / 8.0)
                };
                verts.push(Vert { p, start: face.children[3], child: NONE, regular: true, boundary });
                (verts.len() - 1) as u32
            });
        }
    }
    // Even vertices start in the child face at their corner.
    for (i, v) in old.verts.iter().enumerate() {
        if v.start != NONE {
            let k = old.vnum(v.start, i as u32);
            verts[i].start = old.faces[v.start as usize].children[k];
        }
    }
    for face in &old.faces {
        let ch = face.children;
        for j in 0..3 {
            // Siblings: the centre child borders child j+1 across its edge j.
            faces[ch[3] as usize].f[j] = ch[next(j)];
            faces[ch[j] as usize].f[next(j)] = ch[3];
            // Neighbours' corner children across the outer edges.
            let nb = |g: u32| if g == NONE { NONE } else { old.faces[g as usize].children[old.vnum(g, face.v[j])] };
            faces[ch[j] as usize].f[j] = nb(face.f[j]);
            faces[ch[j] as usize].f[prev(j)] = nb(face.f[prev(j)]);
        }
        for j in 0..3 {
            faces[ch[j] as usize].v[j] = old.verts[face.v[j] as usize].child;
            let ev = edge_vert[&edge_key(face.v[j], face.v[next(j)])];
            faces[ch[j] as usize].v[next(j)] = ev;
            faces[ch[next(j)] as usize].v[j] = ev;
            faces[ch[3] as usize].v[j] = ev;
        }
    }
    Mesh { verts, faces }
}

/// Limit positions and pbrt-v3's limit tangents' cross product as the vertex normal.
fn limit(m: &Mesh) -> (Vec<Vec3>, Vec<Vec3>) {
    let mut ring = Vec::with_capacity(16);
    let mut p = Vec::with_capacity(m.verts.len());
    for (i, v) in m.verts.iter().enumerate() {
        let vi = i as u32;
        p.push(if v.start == NONE {
            v.p
        } else if v.boundary {
            m.weight_boundary(vi, 1.0 / 5.0, &mut ring)
        } else {
            m.weight_one_ring(vi, loop_gamma(m.valence(vi)), &mut ring)
        });
    }
    let lm = Mesh { verts: m.verts.iter().zip(&p).map(|(v, &q)| Vert { p: q, ..*v }).collect(), faces: m.faces.clone() };
    let mut n = Vec::with_capacity(p.len());
    for (i, v) in lm.verts.iter().enumerate() {
        if v.start == NONE {
            n.push(Vec3::ZERO);
            continue;
        }
        lm.one_ring(i as u32, &mut ring);
        let val = ring.len();
        let (mut s, mut t) = (Vec3::ZERO, Vec3::ZERO);
        if !v.boundary {
            for (j, &q) in ring.iter().enumerate() {
                let a = 2.0 * std::f32::consts::PI * j as f32 / val as f32;
                s += q * a.cos();
                t += q * a.sin();
            }
        } else {
            s = ring[val - 1] - ring[0];
            t = match val {
                2 => ring[0] + ring[1] - v.p * 2.0,
                3 => ring[1] - v.p,
                4 => -ring[0] + ring[1] * 2.0 + ring[2] * 2.0 - ring[3] - v.p * 2.0,
                _ => {
                    let theta = std::f32::consts::PI / (val - 1) as f32;
                    let mut acc = (ring[0] + ring[val - 1]) * theta.sin();
                    for (k, &q) in ring.iter().enumerate().take(val - 1).skip(1) {
                        acc += q * ((2.0 * theta.cos() - 2.0) * (k as f32 * theta).sin());
                    }
                    -acc
                }
            };
        }
        n.push(s.cross(t));
    }
    (p, n)
}

pub(super) fn create(params: &ParamSet, ctx: &ShapeContext, _diags: &mut Diagnostics) -> Result<ObjectMesh> {
    let nlevels = params.int("nlevels", 3)?;
    let levels = params.int("levels", nlevels)?.max(0) as usize;
    let p = params
        .point3s("P")?
        .ok_or_else(|| Error::at(&ctx.loc, "loopsubdiv: vertex positions \"P\" not provided"))?;
    let vals = params
        .ints("indices")?
        .ok_or_else(|| Error::at(&ctx.loc, "loopsubdiv: vertex indices \"indices\" not provided"))?;
    let tris = checked_indices(vals, p.len(), "loopsubdiv", &ctx.loc)?;
    if tris.is_empty() {
        return Ok(ObjectMesh { p, ..Default::default() });
    }
    if tris.len().saturating_mul(4usize.saturating_pow(levels.min(32) as u32)) > MAX_FACES {
        return Err(Error::at(&ctx.loc, format!("loopsubdiv: {} levels on {} faces is more than {} triangles", levels, tris.len(), MAX_FACES)));
    }
    let mut m = build(p, &tris).map_err(|e| Error::at(&ctx.loc, format!("loopsubdiv: {}", e)))?;
    for _ in 0..levels {
        m = refine(&m);
    }
    let (p, n) = limit(&m);
    let indices = m.faces.iter().map(|f| f.v).collect();
    Ok(ObjectMesh { p, n: Some(n), uv: None, indices, quadric: false })
}
