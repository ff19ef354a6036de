//! Keller's instant radiosity: particles leave the lights (`sample_le`) and deposit a VPL at
//! every diffuse hit up to `max_depth`, continuing by cosine sampling with Russian roulette
//! (survival probability = the largest albedo channel, so throughput never grows).
//! `count` is the number of light paths; each path gives at most `max_depth` VPLs.

use crate::parallel::par_chunks_ordered_multi;
use crate::sampling::rng::Rng;
use super::{Vpl, VplParams};
use crate::scene::materials::{albedo, never_reflects};
use crate::accel::Accel;
use crate::geometry::{offset_ray_origin, Frame, Ray};
use crate::lights::SceneLights;
use crate::sampling::warp::cosine_hemisphere;
use crate::scene::Scene;
use std::sync::atomic::{AtomicU64, Ordering};

pub(super) fn generate(scene: &Scene, accel: &dyn Accel, lights: &SceneLights, p: &VplParams) -> (Vec<Vpl>, u64) {
    let n = p.count;
    if n == 0 || lights.is_empty() || p.max_depth == 0 {
        return (Vec::new(), 0);
    }
    let rays = AtomicU64::new(0);
    let vpls = par_chunks_ordered_multi(n, |i, out| {
        let mut r = Rng::new(p.seed, i as u64);
        let Some(le) = lights.sample_le(r.f32(), r.v2(), r.v2()) else { return };
        let mut beta = le.beta / n as f32;
        let mut ray = le.ray;
        let mut nrays = 0;
        for depth in 1..=p.max_depth {
            nrays += 1;
            let Some(hit) = accel.intersect(&ray) else { break };
            if never_reflects(scene, hit.material) {
                break;
            }
            let rho = albedo(scene, hit.material, hit.uv, hit.p);
            // The side the particle arrives on.
            let ng = if hit.ng.dot(ray.d) < 0.0 { hit.ng } else { -hit.ng };
            let ns = if hit.ns.dot(ng) < 0.0 { -hit.ns } else { hit.ns };
            let phi = rho * beta;
            if !(phi.max_element() > 0.0) || !phi.is_finite() {
                break;
            }
            // The area comes from the VPL density once all paths are traced (VplSet::compute_radii).
            out.push(Vpl { position: hit.p, normal: ns, power: phi, radius: 0.0, area: 0.0 });
            if depth == p.max_depth {
                break;
            }
            let q = rho.max_element().min(1.0);
            if r.f32() >= q {
                break;
            }
            beta = phi / q;
            let d = Frame::from_normal(ns).to_world(cosine_hemisphere(r.v2()));
            if d.dot(ng) <= 0.0 {
                break;
            }
            ray = Ray::new(offset_ray_origin(hit.p, ng, d), d);
        }
        rays.fetch_add(nrays, Ordering::Relaxed);
    });
    (vpls, rays.into_inner())
}
