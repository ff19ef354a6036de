//! Test helpers shared by the lights_* and vpl_* tests: scenes built by hand and a
//! brute-force accelerator (every triangle tested), so light and VPL tests need neither the
//! parser nor the BVH and check against geometry whose answer is known.
#![allow(dead_code)]

use bicluster::accel::{Accel, Hit, TriangleData};
use bicluster::geometry::{Bounds3, Ray, Rgb, Vec2, Vec3};
use bicluster::scene::*;

pub fn empty_scene() -> Scene {
    Scene {
        meshes: Default::default(),
        materials: vec![Material { name: "white".into(), kd: TexRef::Constant(Rgb::splat(0.5)), bump: None, black: false }],
        float_textures: Vec::new(),
        spectrum_textures: Vec::new(),
        area_lights: Vec::new(),
        lights: Vec::new(),
        camera: CameraDesc::default(),
        film: FilmDesc { xres: 16, yres: 16, filename: "out.exr".into(), ..Default::default() },
        sampler: SamplerDesc { name: "random".into(), pixel_samples: 1 },
        filter: FilterDesc::default(),
        integrator: IntegratorDesc { name: "vpl".into(), params: ParamSet::default(), loc: None },
        bounds: Bounds3::EMPTY,
        counts: SceneCounts::default(),
        warnings: Vec::new(),
        timings: Vec::new(),
        base_dir: std::path::PathBuf::from("."),
    }
}

/// Adds a material of albedo `kd`, returns its id.
pub fn add_material(s: &mut Scene, kd: Rgb) -> u32 {
    s.materials.push(Material { name: format!("m{}", s.materials.len()), kd: TexRef::Constant(kd), bump: None, black: false });
    s.materials.len() as u32 - 1
}

/// Adds a mesh; `emit` makes it an area light (radiance, two-sided).
pub fn add_mesh(s: &mut Scene, p: Vec<Vec3>, indices: Vec<[u32; 3]>, material: u32, emit: Option<(Rgb, bool)>) {
    let mesh_id = s.meshes.len() as u32;
    let area_light = emit.map(|(l, two_sided)| {
        s.area_lights.push(AreaLight { l, two_sided, mesh: mesh_id, loc: None });
        s.area_lights.len() as u32 - 1
    });
    for q in &p {
        s.bounds = s.bounds.union_point(*q);
    }
    std::sync::Arc::make_mut(&mut s.meshes).push(Mesh { p, n: None, uv: None, indices, material, area_light, alpha: None, flip_normal: false, loc: None });
}

/// An axis-aligned square of side `2 * half` centred at `c` in the plane `normal` (one of
/// +-X/Y/Z), wound so that pbrt-v3's geometric normal is `normal`.
pub fn add_square(s: &mut Scene, c: Vec3, half: f32, normal: Vec3, material: u32, emit: Option<(Rgb, bool)>) {
    let f = bicluster::geometry::Frame::from_normal(normal);
    let corners = [(-1.0, -1.0), (1.0, -1.0), (1.0, 1.0), (-1.0, 1.0)];
    let p: Vec<Vec3> = corners.iter().map(|&(a, b)| c + (f.s * a + f.t * b) * half).collect();
    // Choose the winding whose cross product points along `normal`.
    let n = (p[1] - p[0]).cross(p[2] - p[0]);
    let idx = if n.dot(normal) > 0.0 { vec![[0, 1, 2], [0, 2, 3]] } else { vec![[0, 2, 1], [0, 3, 2]] };
    add_mesh(s, p, idx, material, emit);
}

/// An axis-aligned closed box (12 triangles) with normals pointing inward when `inward`.
pub fn add_box(s: &mut Scene, min: Vec3, max: Vec3, inward: bool, material: u32) {
    let c = (min + max) * 0.5;
    let h = (max - min) * 0.5;
    for axis in 0..3 {
        for sign in [-1.0f32, 1.0] {
            let mut n = Vec3::ZERO;
            n[axis] = sign;
            let fc = c + n * h[axis];
            let (u, v) = ((axis + 1) % 3, (axis + 2) % 3);
            let mut du = Vec3::ZERO;
            du[u] = h[u];
            let mut dv = Vec3::ZERO;
            dv[v] = h[v];
            let p = vec![fc - du - dv, fc + du - dv, fc + du + dv, fc - du + dv];
            let want = if inward { -n } else { n };
            let cr = (p[1] - p[0]).cross(p[2] - p[0]);
            let idx = if cr.dot(want) > 0.0 { vec![[0, 1, 2], [0, 2, 3]] } else { vec![[0, 2, 1], [0, 3, 2]] };
            add_mesh(s, p, idx, material, None);
        }
    }
}

/// Every triangle tested for every ray: slow, obviously right.
pub struct BruteAccel {
    tris: Vec<TriangleData>,
}

impl BruteAccel {
    pub fn new(scene: &Scene) -> Self {
        let mut tris = Vec::new();
        for (mi, m) in scene.meshes.iter().enumerate() {
            for ix in &m.indices {
                let p = [m.p[ix[0] as usize], m.p[ix[1] as usize], m.p[ix[2] as usize]];
                let c = (p[0] - p[2]).cross(p[1] - p[2]);
                let area = 0.5 * c.length();
                if !(area > 0.0) {
                    continue;
                }
                let mut ng = c.normalize();
                if m.flip_normal {
                    ng = -ng;
                }
                let n = m.n.as_ref().map(|n| [n[ix[0] as usize], n[ix[1] as usize], n[ix[2] as usize]]);
                if let Some(n) = n {
                    if (n[0] + n[1] + n[2]).dot(ng) < 0.0 {
                        ng = -ng;
                    }
                }
                tris.push(TriangleData {
                    p,
                    n,
                    uv: [Vec2::new(0.0, 0.0), Vec2::new(1.0, 0.0), Vec2::new(1.0, 1.0)],
                    ng,
                    area,
                    material: m.material,
                    area_light: m.area_light,
                    mesh: mi as u32,
                });
            }
        }
        BruteAccel { tris }
    }

    fn hit_tri(t: &TriangleData, ray: &Ray) -> Option<(f32, f32, f32)> {
        let e1 = t.p[1] - t.p[0];
        let e2 = t.p[2] - t.p[0];
        let pv = ray.d.cross(e2);
        let det = e1.dot(pv);
        if det == 0.0 {
            return None;
        }
        let inv = 1.0 / det;
        let tv = ray.o - t.p[0];
        let u = tv.dot(pv) * inv;
        if !(0.0..=1.0).contains(&u) {
            return None;
        }
        let q = tv.cross(e1);
        let v = ray.d.dot(q) * inv;
        if v < 0.0 || u + v > 1.0 {
            return None;
        }
        let tt = e2.dot(q) * inv;
        if tt > 0.0 && tt < ray.tmax { Some((tt, u, v)) } else { None }
    }
}

impl Accel for BruteAccel {
    fn intersect(&self, ray: &Ray) -> Option<Hit> {
        let mut best: Option<(f32, f32, f32, usize)> = None;
        for (i, t) in self.tris.iter().enumerate() {
            if let Some((tt, u, v)) = Self::hit_tri(t, ray) {
                if best.is_none_or(|b| tt < b.0) {
                    best = Some((tt, u, v, i));
                }
            }
        }
        let (tt, u, v, i) = best?;
        let t = &self.tris[i];
        Some(Hit {
            t: tt,
            p: t.p[0] * (1.0 - u - v) + t.p[1] * u + t.p[2] * v,
            ng: t.ng,
            ns: t.ng,
            uv: Vec2::new(u, v),
            dpdu: t.p[1] - t.p[0],
            dpdv: t.p[2] - t.p[0],
            material: t.material,
            area_light: t.area_light,
            prim: i as u32,
        })
    }
    fn occluded(&self, ray: &Ray) -> bool {
        self.tris.iter().any(|t| Self::hit_tri(t, ray).is_some())
    }
    fn triangle_count(&self) -> usize {
        self.tris.len()
    }
    fn triangle(&self, prim: u32) -> TriangleData {
        self.tris[prim as usize]
    }
}

/// A deterministic stream of uniform numbers in [0, 1) for tests.
pub struct TestRng(bicluster::sampling::rng::Rng);

impl TestRng {
    pub fn new(seed: u64) -> Self {
        TestRng(bicluster::sampling::rng::Rng::new(seed, 0))
    }
    pub fn f(&mut self) -> f32 {
        use rand::Rng;
        self.0.random::<f32>()
    }
    pub fn v2(&mut self) -> Vec2 {
        Vec2::new(self.f(), self.f())
    }
}

/// A uniform-ish random unit vector (rejection in the unit ball).
pub fn unit(r: &mut TestRng) -> Vec3 {
    loop {
        let v = Vec3::new(r.f() * 2.0 - 1.0, r.f() * 2.0 - 1.0, r.f() * 2.0 - 1.0);
        let l = v.length_squared();
        if l > 1e-4 && l <= 1.0 {
            return v / l.sqrt();
        }
    }
}

/// A unit vector within `theta` radians of `axis` (not uniform; enough for test sets).
pub fn within(axis: Vec3, theta: f32, r: &mut TestRng) -> Vec3 {
    let f = bicluster::geometry::Frame::from_normal(axis);
    let (t, p) = (theta * r.f().sqrt(), 2.0 * std::f32::consts::PI * r.f());
    (axis * t.cos() + (f.s * p.cos() + f.t * p.sin()) * t.sin()).normalize()
}
