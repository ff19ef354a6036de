//! Any bytes as a tile `merge` reads: the EXR header, its attributes, the pixel window and
//! the pixels, then the frame checks of a one-tile merge.
#![no_main]
use libfuzzer_sys::fuzz_target;
include!("common.rs");

fuzz_target!(|data: &[u8]| {
    let Ok(tile) = bicluster::cli::merge::parse_tile(data, std::path::Path::new("fuzz-tile.exr"), &fuzz_budget()) else { return };
    assert_eq!(tile.image.pixels.len(), tile.image.width * tile.image.height);
    if tile.window.area() <= 1 << 16 {
        let _ = bicluster::cli::merge::merge(std::slice::from_ref(&tile));
    }
});
