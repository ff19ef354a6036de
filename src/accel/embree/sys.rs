//! The few Embree 3 calls the backend makes, declared by hand from Debian's
//! `libembree-dev` 3.13.5 headers (`/usr/include/embree3/*.h`); names, argument order and
//! struct layouts as they are there. That build has `RTC_MAX_INSTANCE_LEVEL_COUNT` 1 and
//! `EMBREE_MIN_WIDTH` 0, which fixes the layout of `RTCIntersectContext` and `RTCHit` below.

#![allow(non_camel_case_types, non_snake_case, dead_code)]

use std::os::raw::{c_char, c_int, c_uint, c_void};

pub type RTCDevice = *mut c_void;
pub type RTCScene = *mut c_void;
pub type RTCGeometry = *mut c_void;

/// `RTC_INVALID_GEOMETRY_ID` (rtcore_common.h).
pub const RTC_INVALID_GEOMETRY_ID: c_uint = u32::MAX;

// enum RTCError (rtcore_device.h)
pub const RTC_ERROR_NONE: c_int = 0;
// enum RTCGeometryType (rtcore_geometry.h)
pub const RTC_GEOMETRY_TYPE_TRIANGLE: c_int = 0;
// enum RTCBufferType (rtcore_buffer.h)
pub const RTC_BUFFER_TYPE_INDEX: c_int = 0;
pub const RTC_BUFFER_TYPE_VERTEX: c_int = 1;
// enum RTCFormat (rtcore_common.h)
pub const RTC_FORMAT_UINT3: c_int = 0x5003;
pub const RTC_FORMAT_FLOAT3: c_int = 0x9003;
// enum RTCSceneFlags (rtcore_scene.h)
pub const RTC_SCENE_FLAG_NONE: c_int = 0;
pub const RTC_SCENE_FLAG_ROBUST: c_int = 1 << 2;
// enum RTCBuildQuality (rtcore_common.h)
pub const RTC_BUILD_QUALITY_MEDIUM: c_int = 1;
// enum RTCIntersectContextFlags (rtcore_common.h)
pub const RTC_INTERSECT_CONTEXT_FLAG_INCOHERENT: c_int = 0;
pub const RTC_INTERSECT_CONTEXT_FLAG_COHERENT: c_int = 1;

/// `struct RTCRay` (rtcore_ray.h), 48 bytes, 16-aligned.
#[repr(C, align(16))]
#[derive(Clone, Copy, Debug, Default)]
pub struct RTCRay {
    pub org_x: f32,
    pub org_y: f32,
    pub org_z: f32,
    pub tnear: f32,
    pub dir_x: f32,
    pub dir_y: f32,
    pub dir_z: f32,
    pub time: f32,
    pub tfar: f32,
    pub mask: c_uint,
    pub id: c_uint,
    pub flags: c_uint,
}

/// `struct RTCHit` (rtcore_ray.h) with one instance level, 32 bytes, 16-aligned.
#[repr(C, align(16))]
#[derive(Clone, Copy, Debug, Default)]
pub struct RTCHit {
    pub Ng_x: f32,
    pub Ng_y: f32,
    pub Ng_z: f32,
    pub u: f32,
    pub v: f32,
    pub primID: c_uint,
    pub geomID: c_uint,
    pub instID: [c_uint; 1],
}

/// `struct RTCRayHit` (rtcore_ray.h).
#[repr(C)]
#[derive(Clone, Copy, Debug, Default)]
pub struct RTCRayHit {
    pub ray: RTCRay,
    pub hit: RTCHit,
}

/// `RTCFilterFunctionN` (rtcore_common.h).
pub type RTCFilterFunctionN = Option<unsafe extern "C" fn(args: *const RTCFilterFunctionNArguments)>;

/// `struct RTCIntersectContext` (rtcore_common.h) without the fields of more instance
/// levels and of minimum curve width, which this build leaves out.
#[repr(C)]
#[derive(Clone, Copy, Debug)]
pub struct RTCIntersectContext {
    pub flags: c_int,
    pub filter: RTCFilterFunctionN,
    pub instID: [c_uint; 1],
}

impl RTCIntersectContext {
    /// What the header's inline `rtcInitIntersectContext` does, with the given flags.
    pub fn new(flags: c_int) -> Self {
        RTCIntersectContext { flags, filter: None, instID: [RTC_INVALID_GEOMETRY_ID] }
    }
}

/// `struct RTCFilterFunctionNArguments` (rtcore_common.h). `ray` and `hit` point to
/// structure-of-arrays packets of `N` lanes (rtcore_ray.h's `RTCRayN_*` / `RTCHitN_*`).
#[repr(C)]
pub struct RTCFilterFunctionNArguments {
    pub valid: *mut c_int,
    pub geometryUserPtr: *mut c_void,
    pub context: *mut RTCIntersectContext,
    pub ray: *mut c_void,
    pub hit: *mut c_void,
    pub N: c_uint,
}

/// Word index of a hit packet's `u`, `v` and `primID` arrays, in units of `N` words
/// (`RTCHitN_u` etc. in rtcore_ray.h).
pub const HITN_U: usize = 3;
pub const HITN_V: usize = 4;
pub const HITN_PRIMID: usize = 5;

#[link(name = "embree3")]
extern "C" {
    pub fn rtcNewDevice(config: *const c_char) -> RTCDevice;
    pub fn rtcReleaseDevice(device: RTCDevice);
    pub fn rtcGetDeviceError(device: RTCDevice) -> c_int;

    pub fn rtcNewScene(device: RTCDevice) -> RTCScene;
    pub fn rtcReleaseScene(scene: RTCScene);
    pub fn rtcSetSceneFlags(scene: RTCScene, flags: c_int);
    pub fn rtcSetSceneBuildQuality(scene: RTCScene, quality: c_int);
    pub fn rtcAttachGeometryByID(scene: RTCScene, geometry: RTCGeometry, geomID: c_uint);
    pub fn rtcCommitScene(scene: RTCScene);

    pub fn rtcNewGeometry(device: RTCDevice, ty: c_int) -> RTCGeometry;
    pub fn rtcReleaseGeometry(geometry: RTCGeometry);
    pub fn rtcCommitGeometry(geometry: RTCGeometry);
    pub fn rtcSetNewGeometryBuffer(geometry: RTCGeometry, ty: c_int, slot: c_uint, format: c_int, byteStride: usize, itemCount: usize) -> *mut c_void;
    pub fn rtcSetGeometryUserData(geometry: RTCGeometry, ptr: *mut c_void);
    pub fn rtcSetGeometryIntersectFilterFunction(geometry: RTCGeometry, filter: RTCFilterFunctionN);
    pub fn rtcSetGeometryOccludedFilterFunction(geometry: RTCGeometry, filter: RTCFilterFunctionN);

    pub fn rtcIntersect1(scene: RTCScene, context: *mut RTCIntersectContext, rayhit: *mut RTCRayHit);
    pub fn rtcOccluded1(scene: RTCScene, context: *mut RTCIntersectContext, ray: *mut RTCRay);
    pub fn rtcOccluded1M(scene: RTCScene, context: *mut RTCIntersectContext, ray: *mut RTCRay, M: c_uint, byteStride: usize);
}
