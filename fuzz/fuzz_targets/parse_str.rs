//! Any bytes: parse_str must return (directives or a located error), never panic or hang.
#![no_main]
use bicluster::diag::Diagnostics;
use bicluster::parse::{parse_str, ParseOptions};
use libfuzzer_sys::fuzz_target;
use std::path::Path;

fuzz_target!(|data: &[u8]| {
    let text = String::from_utf8_lossy(data);
    let mut diags = Diagnostics::new(false);
    if let Err(e) = parse_str(&text, "fuzz.pbrt", Path::new("/nonexistent"), &ParseOptions::default(), &mut diags) {
        assert!(e.loc.is_some());
        let _ = e.to_string();
    }
});
