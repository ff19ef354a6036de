//! Builder-level corpus: `tests/data/scene/ok/*.pbrt` must load, with exactly the warnings in
//! the matching `.expected` (one per line); `tests/data/scene/err/*.pbrt` must fail with the
//! first error line in `.expected`. Paths print relative to the corpus dir. `BLESS=1`
//! rewrites the expectations (review the diff!). A case may start with `# options: strict`.

use bicluster::scene::{load_scene, LoadOptions};
use std::path::{Path, PathBuf};

fn corpus_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/scene")
}

fn normalise(s: &str) -> String {
    let mut dir = corpus_dir().to_string_lossy().into_owned();
    dir.push('/');
    s.replace(&dir, "")
}

fn strict_of(path: &Path) -> bool {
    let text = std::fs::read_to_string(path).unwrap();
    text.lines().next().is_some_and(|l| l.starts_with("# options:") && l.contains("strict"))
}

fn cases(sub: &str) -> Vec<PathBuf> {
    let mut v: Vec<PathBuf> = std::fs::read_dir(corpus_dir().join(sub))
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "pbrt"))
        .collect();
    v.sort();
    assert!(!v.is_empty());
    v
}

fn check(path: &Path, got: &str, failures: &mut Vec<String>) {
    let exp_path = path.with_extension("expected");
    if std::env::var_os("BLESS").is_some() {
        std::fs::write(&exp_path, got).unwrap();
        return;
    }
    let want = std::fs::read_to_string(&exp_path).unwrap_or_else(|_| panic!("missing {}", exp_path.display()));
    if want != got {
        failures.push(format!("{}:\n--- want\n{}--- got\n{}", path.display(), want, got));
    }
}

#[test]
fn ok_cases_load_with_expected_warnings() {
    let mut failures = Vec::new();
    for p in cases("ok") {
        let scene = load_scene(&p, &LoadOptions { strict: strict_of(&p) }).unwrap_or_else(|e| panic!("{}: {}", p.display(), e));
        let got: String = scene.warnings.iter().map(|w| normalise(&w.to_string()) + "\n").collect();
        check(&p, &got, &mut failures);
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

#[test]
fn err_cases_fail_with_expected_error() {
    let mut failures = Vec::new();
    for p in cases("err") {
        let e = match load_scene(&p, &LoadOptions { strict: strict_of(&p) }) {
            Ok(_) => {
                failures.push(format!("{}: loaded without error", p.display()));
                continue;
            }
            Err(e) => e,
        };
        assert!(e.loc.is_some(), "{}: error without a location: {}", p.display(), e);
        let first = normalise(e.to_string().lines().next().unwrap_or("")) + "\n";
        check(&p, &first, &mut failures);
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}
