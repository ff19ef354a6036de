//! Any bytes as a VPL file (`render --vpls`, every tile of a farm frame reads one).
#![no_main]
use libfuzzer_sys::fuzz_target;
include!("common.rs");

fuzz_target!(|data: &[u8]| {
    if let Ok((h, set)) = bicluster::vpl::VplSet::read_within(&mut &data[..], &fuzz_budget()) {
        assert_eq!(h.count as usize, set.len());
        assert!(h.provenance.emitters <= h.count);
    }
});
