//! Any bytes as a PLY file (ASCII, binary of either byte order): what a scene's `plymesh`
//! reads, through to the world-space mesh. An error, never a panic, a hang or an allocation
//! the bytes do not justify.
#![no_main]
use libfuzzer_sys::fuzz_target;
include!("common.rs");

fuzz_target!(|data: &[u8]| {
    if let Ok(m) = bicluster::scene::shapes::ply_mesh_from_bytes(data, "fuzz.ply", &fuzz_budget()) {
        let n = m.mesh.p.len();
        assert!(m.mesh.indices.iter().all(|t| t.iter().all(|&i| (i as usize) < n)), "indices checked against the vertices");
    }
});
