//! Any bytes as an image texture: the first byte chooses the extension (png, tga, jpg, hdr,
//! pfm, exr, bmp; the content's magic still decides where it names a format), the rest is
//! the file, read by the function a scene's `imagemap` (and an environment map) uses.
#![no_main]
use libfuzzer_sys::fuzz_target;
include!("common.rs");

const EXTS: [&str; 7] = ["png", "tga", "jpg", "hdr", "pfm", "exr", "bmp"];

fuzz_target!(|data: &[u8]| {
    let Some((&k, file)) = data.split_first() else { return };
    if let Ok(t) = bicluster::scene::TexImage::decode(file, EXTS[k as usize % EXTS.len()], &fuzz_budget()) {
        assert_eq!(t.texels.len(), t.width as usize * t.height as usize);
        assert!(t.texels.iter().all(|x| x.is_finite()));
    }
});
