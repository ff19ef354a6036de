//! The Embree 3 backend (cargo feature `embree`, Debian's `libembree-dev` 3.13.5): Intel's
//! BVH and traversal kernels behind [`Accel`], with the native backend's semantics.
//!
//! - The triangles are the native backend's (`gather`: degenerate and non-finite ones
//!   left out), in mesh order, opaque ones first (Embree geometry 0), then those of meshes
//!   with an alpha texture (geometry 1, whose filter functions reject cut-out hits with the
//!   native alpha test). A primitive index is its place in that order.
//! - Rays are taken as they come (`geometry::shadow_ray`'s offsets) on the native test's
//!   open interval `0 < t < tmax`: Embree accepts `tnear <= t <= tfar`, so `tnear` is the
//!   smallest positive float and `tfar` the float below `tmax`.
//!   Rays the native backend refuses (non-finite, zero direction, `tmax` not positive) are
//!   refused here too, before Embree sees them (it does not define NaN rays).
//! - The scene is built robust (`RTC_SCENE_FLAG_ROBUST`: conservative box tests and the
//!   watertight Plücker triangle test, as the native backend's watertight test), at
//!   Embree's default (medium) build quality.
//! - Hits go through the same code as native hits (`Triangles::hit`), with Embree's
//!   barycentrics: weights (1 - u - v, u, v) of vertices 0, 1, 2.

/// The FFI declarations (public for the benchmark's raw Embree calls).
pub mod sys;

use super::triangles::{gather, valid, Triangles};
use super::{Accel, Hit, Structure, TriangleData};
use crate::diag::{Error, Result};
use crate::geometry::{Ray, Vec3};
use crate::scene::Scene;
use rayon::prelude::*;
use std::os::raw::c_void;
use sys::*;

/// What the alpha filter reads: the triangles and where geometry 1's primitives start.
struct Shared {
    tris: Triangles,
    /// Primitive index of geometry 1's first triangle (the opaque count).
    alpha_base: u32,
}

pub struct EmbreeAccel {
    device: RTCDevice,
    scene: RTCScene,
    /// Boxed so that the filter's user pointer stays put when the accelerator moves.
    shared: Box<Shared>,
    robust: bool,
}

// SAFETY: Embree's scene, once committed, is read-only and may be traced from any number of
// threads at once (Embree 3 API: rtcIntersect/rtcOccluded are thread-safe on a committed
// scene); the device and scene handles are only released in Drop. `Shared` is immutable
// after the build and itself Send + Sync.
unsafe impl Send for EmbreeAccel {}
// SAFETY: as above.
unsafe impl Sync for EmbreeAccel {}


fn device_error(device: RTCDevice, what: &str) -> Result<()> {
    // SAFETY: `device` is a live device handle (checked non-null by the caller).
    let code = unsafe { rtcGetDeviceError(device) };
    if code == RTC_ERROR_NONE {
        Ok(())
    } else {
        Err(Error::new(format!("embree: {} failed (RTCError {})", what, code)))
    }
}

/// The float below `t` (for finite positive `t`): Embree's `tfar` for the native `t < tmax`.
#[inline(always)]
fn tfar(tmax: f32) -> f32 {
    if tmax.is_finite() { tmax.next_down() } else { tmax }
}

/// The smallest positive float: Embree's `tnear` for the native `0 < t`.
const TNEAR: f32 = f32::from_bits(1);

#[inline(always)]
fn rtc_ray(r: &Ray) -> RTCRay {
    RTCRay {
        org_x: r.o.x,
        org_y: r.o.y,
        org_z: r.o.z,
        tnear: TNEAR,
        dir_x: r.d.x,
        dir_y: r.d.y,
        dir_z: r.d.z,
        time: 0.0,
        tfar: tfar(r.tmax),
        mask: u32::MAX,
        id: 0,
        flags: 0,
    }
}

/// An inactive stream entry (Embree skips rays with `tnear > tfar`): what an invalid ray of
/// a batch becomes.
const INACTIVE: RTCRay =
    RTCRay { org_x: 0.0, org_y: 0.0, org_z: 0.0, tnear: 1.0, dir_x: 0.0, dir_y: 0.0, dir_z: 1.0, time: 0.0, tfar: 0.0, mask: u32::MAX, id: 0, flags: 0 };

/// Embree's filter for the cut-out geometry: rejects (valid = 0) every candidate hit that
/// the native alpha test rejects.
///
/// # Safety
/// Called by Embree with `args` valid for the call, `geometryUserPtr` pointing to the
/// accelerator's live `Shared`, and `hit` a packet of `N` lanes.
unsafe extern "C" fn alpha_filter(args: *const RTCFilterFunctionNArguments) {
    // SAFETY: the caller's contract above; lanes are read and written only below N.
    unsafe {
        let a = &*args;
        let shared = &*(a.geometryUserPtr as *const Shared);
        let n = a.N as usize;
        let words = a.hit as *const u32;
        for i in 0..n {
            if *a.valid.add(i) == 0 {
                continue;
            }
            let u = f32::from_bits(*words.add(HITN_U * n + i));
            let v = f32::from_bits(*words.add(HITN_V * n + i));
            let prim = shared.alpha_base + *words.add(HITN_PRIMID * n + i);
            if shared.tris.alpha_rejects(prim, [1.0 - u - v, u, v]) {
                *a.valid.add(i) = 0;
            }
        }
    }
}

/// Adds `tris` as triangle geometry `id` of `scene`, with the alpha filter when `filter`.
///
/// # Safety
/// `device` and `scene` are live handles; `user` outlives the scene.
unsafe fn add_geometry(device: RTCDevice, scene: RTCScene, tris: &[[Vec3; 3]], id: u32, user: Option<*mut c_void>) -> Result<()> {
    // SAFETY: the caller's contract; the buffers Embree returns hold exactly the item
    // counts asked for (3 floats or 3 uints each), which the slices below cover.
    unsafe {
        let g = rtcNewGeometry(device, RTC_GEOMETRY_TYPE_TRIANGLE);
        if g.is_null() {
            device_error(device, "rtcNewGeometry")?;
            return Err(Error::new("embree: rtcNewGeometry returned no geometry"));
        }
        let n = tris.len();
        let vb = rtcSetNewGeometryBuffer(g, RTC_BUFFER_TYPE_VERTEX, 0, RTC_FORMAT_FLOAT3, 12, 3 * n) as *mut [f32; 9];
        let ib = rtcSetNewGeometryBuffer(g, RTC_BUFFER_TYPE_INDEX, 0, RTC_FORMAT_UINT3, 12, n) as *mut [u32; 3];
        if vb.is_null() || ib.is_null() {
            rtcReleaseGeometry(g);
            device_error(device, "rtcSetNewGeometryBuffer")?;
            return Err(Error::new("embree: no memory for the geometry buffers"));
        }
        let vs = std::slice::from_raw_parts_mut(vb, n);
        let is = std::slice::from_raw_parts_mut(ib, n);
        vs.par_iter_mut().zip(tris.par_iter()).for_each(|(o, t)| *o = [t[0].x, t[0].y, t[0].z, t[1].x, t[1].y, t[1].z, t[2].x, t[2].y, t[2].z]);
        is.par_iter_mut().enumerate().for_each(|(i, o)| {
            let k = 3 * i as u32;
            *o = [k, k + 1, k + 2];
        });
        if let Some(user) = user {
            rtcSetGeometryUserData(g, user);
            rtcSetGeometryIntersectFilterFunction(g, Some(alpha_filter));
            rtcSetGeometryOccludedFilterFunction(g, Some(alpha_filter));
        }
        rtcCommitGeometry(g);
        rtcAttachGeometryByID(scene, g, id);
        rtcReleaseGeometry(g);
        device_error(device, "adding the triangles")
    }
}

impl EmbreeAccel {
    /// Builds Embree's BVH over the scene's triangles, robust (see the module doc). An
    /// error if Embree cannot start (e.g. a CPU without SSE2) or runs out of memory.
    pub fn build(scene: &Scene) -> Result<EmbreeAccel> {
        Self::build_with(scene, true)
    }

    /// [`EmbreeAccel::build`], robust or not (`RTC_SCENE_FLAG_NONE`: Embree's fastest, with
    /// the Möller-Trumbore test, which is not watertight; for the benchmark).
    pub fn build_with(scene: &Scene, robust: bool) -> Result<EmbreeAccel> {
        let (boxes, refs) = gather(scene);
        drop(boxes);
        let alpha = |i: usize| scene.meshes[refs[i].mesh as usize].alpha.is_some();
        let opaque: Vec<usize> = (0..refs.len()).filter(|&i| !alpha(i)).collect();
        let cut: Vec<usize> = (0..refs.len()).filter(|&i| alpha(i)).collect();
        let alpha_base = opaque.len() as u32;
        let order: Vec<usize> = opaque.into_iter().chain(cut).collect();
        let tris = Triangles::new(scene, &refs, order.into_par_iter());
        let shared = Box::new(Shared { tris, alpha_base });
        // SAFETY: a null config asks for Embree's defaults; every handle is checked before
        // use and owned by the returned value (released in Drop, also on the error paths
        // through `accel`'s drop).
        unsafe {
            let device = rtcNewDevice(std::ptr::null());
            if device.is_null() {
                return Err(Error::new("embree: rtcNewDevice failed (is libembree3 usable on this CPU?)"));
            }
            let scene_h = rtcNewScene(device);
            let accel = EmbreeAccel { device, scene: scene_h, shared, robust };
            if scene_h.is_null() {
                device_error(device, "rtcNewScene")?;
                return Err(Error::new("embree: rtcNewScene returned no scene"));
            }
            rtcSetSceneFlags(scene_h, if robust { RTC_SCENE_FLAG_ROBUST } else { RTC_SCENE_FLAG_NONE });
            rtcSetSceneBuildQuality(scene_h, RTC_BUILD_QUALITY_MEDIUM);
            let all = &accel.shared.tris.tris;
            let (op, cut) = all.split_at(alpha_base as usize);
            if !op.is_empty() {
                add_geometry(device, scene_h, op, 0, None)?;
            }
            if !cut.is_empty() {
                let user = &*accel.shared as *const Shared as *mut c_void;
                add_geometry(device, scene_h, cut, 1, Some(user))?;
            }
            rtcCommitScene(scene_h);
            device_error(device, "rtcCommitScene")?;
            Ok(accel)
        }
    }

    /// [`Accel::occluded_batch`] through Embree's ray stream, its rays flagged coherent
    /// (traced as packets) or not.
    pub fn occluded_stream(&self, rays: &[Ray], out: &mut [bool], coherent: bool) {
        assert_eq!(rays.len(), out.len(), "occluded_batch: one answer per ray");
        if self.shared.tris.is_empty() {
            out.fill(false);
            return;
        }
        let flags = if coherent { RTC_INTERSECT_CONTEXT_FLAG_COHERENT } else { RTC_INTERSECT_CONTEXT_FLAG_INCOHERENT };
        let mut buf = [INACTIVE; STREAM];
        for (rs, os) in rays.chunks(STREAM).zip(out.chunks_mut(STREAM)) {
            for (b, r) in buf.iter_mut().zip(rs) {
                *b = if valid(r) { rtc_ray(r) } else { INACTIVE };
            }
            let mut ctx = RTCIntersectContext::new(flags);
            // SAFETY: `buf` holds `rs.len()` initialised, 16-aligned RTCRay of stride 48;
            // the scene is committed and alive for `&self`.
            unsafe { rtcOccluded1M(self.scene, &mut ctx, buf.as_mut_ptr(), rs.len() as u32, std::mem::size_of::<RTCRay>()) };
            for ((o, b), r) in os.iter_mut().zip(&buf).zip(rs) {
                *o = valid(r) && b.tfar == f32::NEG_INFINITY;
            }
        }
    }

    /// The committed Embree scene, for calling Embree directly (the benchmark's baseline).
    /// Valid while `self` lives.
    pub fn raw_scene(&self) -> RTCScene {
        self.scene
    }

    /// The primitive index of Embree's (geometry, primitive) pair.
    #[inline(always)]
    fn prim(&self, geom: u32, prim: u32) -> u32 {
        if geom == 0 { prim } else { self.shared.alpha_base + prim }
    }
}

impl Drop for EmbreeAccel {
    fn drop(&mut self) {
        // SAFETY: the handles were made by `build` and are released once, scene first (it
        // refers to the device); no query can run while `self` is being dropped.
        unsafe {
            if !self.scene.is_null() {
                rtcReleaseScene(self.scene);
            }
            rtcReleaseDevice(self.device);
        }
    }
}

/// Rays a stream call takes at a time (on the stack: 48 bytes each).
const STREAM: usize = 256;

impl Accel for EmbreeAccel {
    fn intersect(&self, ray: &Ray) -> Option<Hit> {
        if !valid(ray) || self.shared.tris.is_empty() {
            return None;
        }
        let mut rh = RTCRayHit { ray: rtc_ray(ray), hit: RTCHit { geomID: RTC_INVALID_GEOMETRY_ID, instID: [RTC_INVALID_GEOMETRY_ID], ..Default::default() } };
        let mut ctx = RTCIntersectContext::new(RTC_INTERSECT_CONTEXT_FLAG_INCOHERENT);
        // SAFETY: the scene is committed and alive for `&self`; `ctx` and `rh` are valid,
        // properly aligned locals for the duration of the call.
        unsafe { rtcIntersect1(self.scene, &mut ctx, &mut rh) };
        if rh.hit.geomID == RTC_INVALID_GEOMETRY_ID {
            return None;
        }
        let (u, v) = (rh.hit.u, rh.hit.v);
        Some(self.shared.tris.hit(self.prim(rh.hit.geomID, rh.hit.primID), rh.ray.tfar, [1.0 - u - v, u, v]))
    }

    fn occluded(&self, ray: &Ray) -> bool {
        if !valid(ray) || self.shared.tris.is_empty() {
            return false;
        }
        let mut r = rtc_ray(ray);
        let mut ctx = RTCIntersectContext::new(RTC_INTERSECT_CONTEXT_FLAG_INCOHERENT);
        // SAFETY: as in `intersect`.
        unsafe { rtcOccluded1(self.scene, &mut ctx, &mut r) };
        // Embree marks an occluded ray by setting tfar to -inf.
        r.tfar == f32::NEG_INFINITY
    }

    /// Embree's ray stream (`rtcOccluded1M`), up to [`STREAM`] rays a call, flagged
    /// incoherent (Embree traces them one by one, without a call per ray): the coherent flag
    /// (packets) was slower on the benchmark's batches (MEASUREMENTS.md).
    fn occluded_batch(&self, rays: &[Ray], out: &mut [bool]) {
        self.occluded_stream(rays, out, false);
    }

    fn structure(&self) -> Structure {
        Structure { backend: "embree", builder: format!("embree {}, medium quality", if self.robust { "robust" } else { "not robust" }), nodes: None }
    }

    fn triangle_count(&self) -> usize {
        self.shared.tris.len()
    }

    fn triangle(&self, prim: u32) -> TriangleData {
        self.shared.tris.data(prim)
    }
}
