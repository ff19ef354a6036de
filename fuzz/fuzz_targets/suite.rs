//! Any bytes as a compare suite (TOML): the first byte chooses `--quick`. The suite's folder
//! holds one scene file, `scene.pbrt`, so that suites naming it get past the file check.
#![no_main]
use libfuzzer_sys::fuzz_target;
use std::path::PathBuf;

fn suite_path() -> &'static PathBuf {
    static P: std::sync::OnceLock<PathBuf> = std::sync::OnceLock::new();
    P.get_or_init(|| {
        let dir = std::env::temp_dir().join(format!("bicluster-fuzz-suite-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        std::fs::write(dir.join("scene.pbrt"), "WorldBegin\nWorldEnd\n").unwrap();
        dir.join("fuzz.toml")
    })
}

fuzz_target!(|data: &[u8]| {
    let Some((&q, text)) = data.split_first() else { return };
    let Ok(text) = std::str::from_utf8(text) else { return };
    if let Err(e) = bicluster::compare::Suite::from_str(text, suite_path(), q & 1 == 1) {
        assert!(e.loc.is_some(), "a suite's error is located: {e}");
    }
});
