//! pbrt-v3's sphere, cylinder and disk, tessellated in object space.
//!
//! Each is a (u, v) grid with pbrt-v3's parameterisation, so texture coordinates match:
//! u = phi / phiMax everywhere; v = (theta - thetaZMin) / (thetaZMax - thetaZMin) for the
//! sphere, (z - zMin) / (zMax - zMin) for the cylinder, (radius - r) / (radius - innerRadius)
//! for the disk. A grid cell (u, v)-(u+du, v+dv) is wound so that its normal is pbrt-v3's
//! dp/du x dp/dv: outward for the sphere and cylinder, +z for the disk.

use super::object::ObjectMesh;
use crate::diag::Result;
use crate::geometry::{Vec2, Vec3};
use crate::scene::ParamSet;

/// Largest angle one grid step may span. A chord of angle `a` loses about a^2/6 of the arc's
/// swept area, so 0.07 rad keeps each direction under 0.1% and the sphere (both
/// directions) under 0.2%, well inside the 0.5% budget.
const MAX_STEP: f32 = 0.07;

fn steps(angle: f32) -> usize {
    ((angle.abs() / MAX_STEP).ceil() as usize).clamp(1, 1 << 14)
}

/// Builds an `nu` x `nv` grid from `f(u, v) -> (point, normal)`. Triangles whose corners
/// coincide exactly (the poles, the disk's centre) are left out: they are an artefact of
/// the grid, not degenerate input.
fn grid(nu: usize, nv: usize, with_normals: bool, f: impl Fn(f32, f32) -> (Vec3, Vec3)) -> ObjectMesh {
    let mut p = Vec::with_capacity((nu + 1) * (nv + 1));
    let mut n = Vec::with_capacity(if with_normals { p.capacity() } else { 0 });
    let mut uv = Vec::with_capacity(p.capacity());
    for j in 0..=nv {
        let v = j as f32 / nv as f32;
        for i in 0..=nu {
            let u = i as f32 / nu as f32;
            let (q, nn) = f(u, v);
            p.push(q);
            if with_normals {
                n.push(nn);
            }
            uv.push(Vec2::new(u, v));
        }
    }
    let id = |i: usize, j: usize| (j * (nu + 1) + i) as u32;
    let mut indices = Vec::with_capacity(2 * nu * nv);
    for j in 0..nv {
        for i in 0..nu {
            let (a, b, c, d) = (id(i, j), id(i + 1, j), id(i + 1, j + 1), id(i, j + 1));
            for t in [[a, b, c], [a, c, d]] {
                let [x, y, z] = t.map(|k| p[k as usize]);
                if x != y && y != z && x != z {
                    indices.push(t);
                }
            }
        }
    }
    ObjectMesh { p, n: with_normals.then_some(n), uv: Some(uv), indices, quadric: true }
}

/// pbrt-v3 `sphere`: radius 1, zmin -radius, zmax radius, phimax 360.
pub(super) fn sphere(params: &ParamSet) -> Result<ObjectMesh> {
    let radius = params.float("radius", 1.0)?;
    let zmin = params.float("zmin", -radius)?;
    let zmax = params.float("zmax", radius)?;
    let phimax = params.float("phimax", 360.0)?;
    Ok(sphere_mesh(radius, zmin, zmax, phimax))
}

pub(super) fn sphere_mesh(radius: f32, zmin: f32, zmax: f32, phimax_deg: f32) -> ObjectMesh {
    if !(radius > 0.0) {
        return ObjectMesh { quadric: true, ..Default::default() };
    }
    let (z0, z1) = (zmin.min(zmax).clamp(-radius, radius), zmin.max(zmax).clamp(-radius, radius));
    let theta0 = (z0 / radius).clamp(-1.0, 1.0).acos();
    let theta1 = (z1 / radius).clamp(-1.0, 1.0).acos();
    let phi_max = phimax_deg.clamp(0.0, 360.0).to_radians();
    grid(steps(phi_max), steps(theta1 - theta0), true, |u, v| {
        let phi = u * phi_max;
        let theta = theta0 + v * (theta1 - theta0);
        // Exact poles, so that the pole triangles collapse and are left out.
        let (st, ct) = if theta == 0.0 {
            (0.0, 1.0)
        } else if theta == std::f32::consts::PI {
            (0.0, -1.0)
        } else {
            theta.sin_cos()
        };
        let dir = Vec3::new(st * phi.cos(), st * phi.sin(), ct);
        (dir * radius, dir)
    })
}

/// pbrt-v3 `cylinder`: radius 1, zmin -1, zmax 1, phimax 360.
pub(super) fn cylinder(params: &ParamSet) -> Result<ObjectMesh> {
    let radius = params.float("radius", 1.0)?;
    let zmin = params.float("zmin", -1.0)?;
    let zmax = params.float("zmax", 1.0)?;
    let phimax = params.float("phimax", 360.0)?;
    Ok(cylinder_mesh(radius, zmin, zmax, phimax))
}

pub(super) fn cylinder_mesh(radius: f32, zmin: f32, zmax: f32, phimax_deg: f32) -> ObjectMesh {
    if !(radius > 0.0) {
        return ObjectMesh { quadric: true, ..Default::default() };
    }
    let (z0, z1) = (zmin.min(zmax), zmin.max(zmax));
    let phi_max = phimax_deg.clamp(0.0, 360.0).to_radians();
    // Straight along z: one step is exact there.
    grid(steps(phi_max), 1, true, |u, v| {
        let phi = u * phi_max;
        let dir = Vec3::new(phi.cos(), phi.sin(), 0.0);
        (Vec3::new(radius * dir.x, radius * dir.y, z0 + v * (z1 - z0)), dir)
    })
}

/// pbrt-v3 `disk`: height 0, radius 1, innerradius 0, phimax 360. Flat, so no shading
/// normals: the geometric normal (+z before orientation flips) is the shading normal.
pub(super) fn disk(params: &ParamSet) -> Result<ObjectMesh> {
    let height = params.float("height", 0.0)?;
    let radius = params.float("radius", 1.0)?;
    let inner = params.float("innerradius", 0.0)?;
    let phimax = params.float("phimax", 360.0)?;
    Ok(disk_mesh(height, radius, inner, phimax))
}

pub(super) fn disk_mesh(height: f32, radius: f32, inner: f32, phimax_deg: f32) -> ObjectMesh {
    if !(radius > 0.0) || !(inner >= 0.0) || inner >= radius {
        return ObjectMesh { quadric: true, ..Default::default() };
    }
    let phi_max = phimax_deg.clamp(0.0, 360.0).to_radians();
    // Flat in r: one ring of cells is exact (a fan around the centre when inner == 0).
    grid(steps(phi_max), 1, false, |u, v| {
        let phi = u * phi_max;
        let r = radius - v * (radius - inner);
        (Vec3::new(r * phi.cos(), r * phi.sin(), height), Vec3::Z)
    })
}
