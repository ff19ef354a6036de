//! Any bytes as an input of `diff` (the first byte chooses PFM, EXR or PNG), then, for small
//! images, every metric of the image against a changed copy of itself (NaN and Inf pixels
//! of the input included).
#![no_main]
use bicluster::film::image::ImageFormat;
use libfuzzer_sys::fuzz_target;
include!("common.rs");

fuzz_target!(|data: &[u8]| {
    let Some((&k, file)) = data.split_first() else { return };
    let format = [ImageFormat::Pfm, ImageFormat::Exr, ImageFormat::Png][k as usize % 3];
    let Ok(a) = bicluster::film::Image::decode(file, format, &fuzz_budget()) else { return };
    assert_eq!(a.pixels.len(), a.width * a.height);
    if a.width * a.height <= 4096 {
        let mut b = a.clone();
        for p in &mut b.pixels {
            *p = *p * 0.5 + bicluster::geometry::Rgb::splat(0.25);
        }
        let _ = bicluster::metrics::difference(&a, &b, &bicluster::metrics::FlipSettings::default());
    }
});
