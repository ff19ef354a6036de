//! The parallel Include parser (`ParseOptions::parallel`, the default) against the sequential
//! one (`parallel: false`, which follows every Include in line, as the parser always did).
//!
//! Tolerance: none. Parsing is exact (no floating-point arithmetic depends on the thread
//! count), so the directives (with their `FileLoc`s), the warnings and their order, and the
//! error (message, location and excerpt) must be identical, at 1, 2 and 3 rayon threads.

use bicluster::diag::{Diagnostics, Warning};
use bicluster::parse::{parse_file, Directive, ParseOptions};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// Everything a parse leaves behind: the directives or the error (as its full Debug text:
/// message, location, excerpt), and the warnings in order.
#[derive(PartialEq)]
struct Outcome {
    result: Result<Vec<Directive>, String>,
    warnings: Vec<Warning>,
}

impl Outcome {
    /// A short description, for failure messages (the San Miguel directives are millions of numbers).
    fn summary(&self) -> String {
        let mut s = String::new();
        match &self.result {
            Ok(ds) => write!(s, "{} directives", ds.len()).unwrap(),
            Err(e) => write!(s, "error {}", e).unwrap(),
        }
        for w in &self.warnings {
            write!(s, "\n  {}", w).unwrap();
        }
        s
    }
    fn err(&self) -> &str {
        self.result.as_ref().err().map(String::as_str).unwrap_or_else(|| panic!("expected an error, got {}", self.summary()))
    }
}

fn parse_with(main: &Path, opts: &ParseOptions, strict: bool) -> Outcome {
    let mut d = Diagnostics::new(strict);
    let result = parse_file(main, opts, &mut d).map_err(|e| format!("{:?}", e));
    Outcome { result, warnings: d.warnings }
}

/// Parses `main` sequentially, then in parallel in pools of 1, 2 and 3 threads, asserts that
/// all agree, and returns the outcome.
fn parse_all_ways(main: &Path, opts: &ParseOptions, strict: bool) -> Outcome {
    let seq = parse_with(main, &ParseOptions { parallel: false, ..opts.clone() }, strict);
    for threads in [1, 2, 3] {
        let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
        let par = pool.install(|| parse_with(main, &ParseOptions { parallel: true, ..opts.clone() }, strict));
        if par != seq {
            let first_diff = match (&par.result, &seq.result) {
                (Ok(a), Ok(b)) => a.iter().zip(b).position(|(x, y)| x != y).map(|i| format!("first differing directive: {}", i)),
                _ => None,
            };
            panic!(
                "{}: parallel ({} threads) differs from sequential\nparallel: {}\nsequential: {}\n{}",
                main.display(),
                threads,
                par.summary(),
                seq.summary(),
                first_diff.unwrap_or_default()
            );
        }
    }
    seq
}

/// `parse_all_ways` on a `scene`'s main.pbrt with the default options, not strict.
fn parse_main(dir: &tempfile::TempDir) -> Outcome {
    parse_all_ways(&dir.path().join("main.pbrt"), &ParseOptions::default(), false)
}

/// Writes `files` (name, text) into a fresh temp dir; returns it (kept alive by the caller).
fn scene(files: &[(&str, &str)]) -> tempfile::TempDir {
    let dir = tempfile::tempdir().unwrap();
    for (name, text) in files {
        let p = dir.path().join(name);
        std::fs::create_dir_all(p.parent().unwrap()).unwrap();
        std::fs::write(p, text).unwrap();
    }
    dir
}

/// `file:line` of each warning, the file by its base name.
fn warning_places(o: &Outcome) -> Vec<String> {
    o.warnings
        .iter()
        .map(|w| {
            let l = w.loc.as_ref().expect("located warning");
            format!("{}:{}", Path::new(&*l.file).file_name().unwrap().to_string_lossy(), l.line)
        })
        .collect()
}

#[test]
fn san_miguel_parallel_equals_sequential() {
    let Some(main) = bicluster::testdata::scene("sanmiguel/sanmiguel-staged.pbrt") else { return };
    let o = parse_all_ways(&main, &ParseOptions::default(), false);
    let ds = o.result.as_ref().unwrap_or_else(|e| panic!("{}", e));
    // The six hojas files alone hold thousands of shapes: the comparison is not vacuous.
    assert!(ds.len() > 1000, "{} directives", ds.len());
    let files: std::collections::BTreeSet<&str> = ds.iter().map(|d| &*d.loc.file).collect();
    assert!(files.len() >= 10, "directives from {} files", files.len());
}

#[test]
fn corpus_parallel_equals_sequential() {
    // Every corpus case (ok and err), with its `# options:` line, as parse_corpus reads it.
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/parse");
    let mut n = 0;
    for sub in ["ok", "err"] {
        let mut cases: Vec<PathBuf> = std::fs::read_dir(root.join(sub))
            .unwrap()
            .map(|e| e.unwrap().path())
            .filter(|p| p.extension().is_some_and(|e| e == "pbrt"))
            .collect();
        cases.sort();
        for case in cases {
            let bytes = std::fs::read(&case).unwrap();
            let first = String::from_utf8_lossy(bytes.split(|&b| b == b'\n').next().unwrap_or(&[])).into_owned();
            let mut opts = ParseOptions::default();
            let mut strict = false;
            if let Some(rest) = first.strip_prefix("# options:") {
                for w in rest.split_whitespace() {
                    match w.split_once('=') {
                        None if w == "strict" => strict = true,
                        Some(("max_include_depth", v)) => opts.max_include_depth = v.parse().unwrap(),
                        Some(("max_total_bytes", v)) => opts.max_total_bytes = v.parse().unwrap(),
                        _ => panic!("{}: unknown option {}", case.display(), w),
                    }
                }
            }
            parse_all_ways(&case, &opts, strict);
            n += 1;
        }
    }
    assert!(n > 10, "only {} corpus cases", n);
}

#[test]
fn warnings_before_inside_and_after_includes_keep_document_order() {
    let dir = scene(&[
        ("main.pbrt", "W1\nInclude \"a.pbrt\"\nW2\nInclude \"b.pbrt\"\nW3\nInclude \"c.pbrt\"\nW4\nWorldBegin\n"),
        ("a.pbrt", "Shape \"sphere\"\nWa\n"),
        ("b.pbrt", "Wb1\nInclude \"sub/d.pbrt\"\nWb2\nInclude \"sub/e.pbrt\"\nWb3\n"),
        ("sub/d.pbrt", "Wd\nShape \"disk\"\n"),
        ("sub/e.pbrt", "Include \"a.pbrt\"\nWe\n"),
        ("c.pbrt", "Wc\n"),
    ]);
    let o = parse_main(&dir);
    assert!(o.result.is_ok(), "{}", o.summary());
    let want = [
        "main.pbrt:1", "a.pbrt:2", "main.pbrt:3", "b.pbrt:1", "d.pbrt:1", "b.pbrt:3", "a.pbrt:2", "e.pbrt:2",
        "b.pbrt:5", "main.pbrt:5", "c.pbrt:1", "main.pbrt:7",
    ];
    assert_eq!(warning_places(&o), want);
    // Shapes from a, d, a (via e) and then WorldBegin, in document order.
    let ds = o.result.unwrap();
    let files: Vec<&str> = ds.iter().map(|d| Path::new(&*d.loc.file).file_name().unwrap().to_str().unwrap()).collect();
    assert_eq!(files, ["a.pbrt", "d.pbrt", "a.pbrt", "main.pbrt"]);
}

/// Repeats of one kind across Includes parsed in parallel are reported once, at the first
/// in document order, with the count of all of them: the same as for the sequential reader
/// (parse_all_ways also compares the warnings one by one at 1, 2 and 3 threads).
#[test]
fn repeated_warnings_group_in_document_order() {
    let grouped = |o: &Outcome| {
        bicluster::diag::group_repeats(&o.warnings)
            .iter()
            .map(|r| {
                let l = r.first.loc.as_ref().expect("located warning");
                let file = Path::new(&*l.file).file_name().unwrap().to_string_lossy().into_owned();
                format!("{}:{} {} x{}", file, l.line, r.first.message, r.count)
            })
            .collect::<Vec<_>>()
    };
    let dir = scene(&[
        ("main.pbrt", "Include \"a.pbrt\"\nWx\nInclude \"b.pbrt\"\nInclude \"c.pbrt\"\nWx\nWorldBegin\n"),
        ("a.pbrt", "Wy\nShape \"sphere\"\nWy\n"),
        ("b.pbrt", "Wx\nWy\nWx\n"),
        ("c.pbrt", "Wz\nWx\nWy\n"),
    ]);
    let o = parse_main(&dir);
    assert!(o.result.is_ok(), "{}", o.summary());
    assert_eq!(
        grouped(&o),
        ["a.pbrt:1 unknown directive `Wy` x4", "main.pbrt:2 unknown directive `Wx` x5", "c.pbrt:1 unknown directive `Wz` x1"]
    );
    // After a failed Include nothing counts, also not the parent's repeats that the parallel
    // parser read past it.
    let dir = scene(&[
        ("main.pbrt", "Wx\nInclude \"a.pbrt\"\nInclude \"bad.pbrt\"\nWx\nWx\n"),
        ("a.pbrt", "Wx\n"),
        ("bad.pbrt", "Wx\nShape [\n"),
    ]);
    let o = parse_main(&dir);
    assert!(o.err().contains("bad.pbrt"), "{}", o.summary());
    assert_eq!(grouped(&o), ["main.pbrt:1 unknown directive `Wx` x3"]);
}

#[test]
fn strict_error_in_second_include_wins_over_later_parent_error() {
    let dir = scene(&[
        ("main.pbrt", "Include \"a.pbrt\"\nInclude \"b.pbrt\"\nInclude \"c.pbrt\"\nShape 1 2 3\n"),
        ("a.pbrt", "Shape \"sphere\"\n"),
        ("b.pbrt", "Shape \"sphere\"\n\nBogus \"x\"\n"),
        ("c.pbrt", "Nope\n"),
    ]);
    let o = parse_all_ways(&dir.path().join("main.pbrt"), &ParseOptions::default(), true);
    let e = o.err();
    assert!(e.contains("b.pbrt") && e.contains("line: 3") && e.contains("unknown directive `Bogus`"), "{}", e);
    // Not strict: the warnings of b and c, then the parent's syntax error.
    let o = parse_main(&dir);
    assert!(o.err().contains("main.pbrt") && o.err().contains("line: 4"), "{}", o.summary());
    assert_eq!(warning_places(&o), ["b.pbrt:3", "c.pbrt:1"]);
}

#[test]
fn parent_error_before_an_include_hides_it() {
    // The missing file after the syntax error is never looked at, as in the sequential reader;
    // the warning of the Include before the error is kept.
    let dir = scene(&[
        ("main.pbrt", "Include \"a.pbrt\"\nTranslate 1 2\nInclude \"missing.pbrt\"\n"),
        ("a.pbrt", "Wa\n"),
    ]);
    let o = parse_main(&dir);
    assert!(o.err().contains("Translate takes 3 numbers"), "{}", o.summary());
    assert_eq!(warning_places(&o), ["a.pbrt:1"]);
}

#[test]
fn missing_file_and_errors_in_includes_report_the_first_in_document_order() {
    // 2nd Include missing, 3rd has a syntax error: the missing file is reported (at the Include).
    let dir = scene(&[
        ("main.pbrt", "Include \"a.pbrt\"\nInclude \"missing.pbrt\"\nInclude \"c.pbrt\"\n"),
        ("a.pbrt", "Shape \"sphere\"\n"),
        ("c.pbrt", "Shape 5\n"),
    ]);
    let o = parse_main(&dir);
    assert!(o.err().contains("cannot find Include file \\\"missing.pbrt\\\"") && o.err().contains("line: 2"), "{}", o.summary());
    // Errors in two nested branches: the one in the first branch wins.
    let dir = scene(&[
        ("main.pbrt", "Include \"a.pbrt\"\nInclude \"b.pbrt\"\n"),
        ("a.pbrt", "Include \"x.pbrt\"\nInclude \"y.pbrt\"\n"),
        ("b.pbrt", "Shape [\n"),
        ("x.pbrt", "Shape \"sphere\"\n"),
        ("y.pbrt", "Shape \"sphere\" \"float radius\" [1 \"s\"]\n"),
    ]);
    let o = parse_main(&dir);
    assert!(o.err().contains("y.pbrt") && o.err().contains("mixed value kinds"), "{}", o.summary());
}

#[test]
fn include_cycle_and_repeated_includes() {
    let dir = scene(&[
        ("main.pbrt", "Include \"a.pbrt\"\nInclude \"b.pbrt\"\n"),
        ("a.pbrt", "Shape \"sphere\"\n"),
        ("b.pbrt", "Include \"a.pbrt\"\nInclude \"c.pbrt\"\n"),
        ("c.pbrt", "Include \"a.pbrt\"\nInclude \"b.pbrt\"\n"),
    ]);
    let o = parse_main(&dir);
    assert!(o.err().contains("Include cycle") && o.err().contains("c.pbrt -> "), "{}", o.summary());
    // A file included by siblings (not an ancestor) is no cycle.
    let dir = scene(&[
        ("main.pbrt", "Include \"a.pbrt\"\nInclude \"b.pbrt\"\nInclude \"a.pbrt\"\n"),
        ("a.pbrt", "Shape \"sphere\"\n"),
        ("b.pbrt", "Include \"a.pbrt\"\nInclude \"a.pbrt\"\n"),
    ]);
    let o = parse_main(&dir);
    assert_eq!(o.result.as_ref().map(Vec::len), Ok(4), "{}", o.summary());
}

/// `l0` includes `l1` ten times, `l1` includes `l2` ten times, ... : `10^levels` copies of
/// the last file if followed to the end.
fn expanding_scene(levels: usize) -> tempfile::TempDir {
    let mut files = Vec::new();
    for i in 0..levels {
        files.push((format!("l{}.pbrt", i), format!("Include \"l{}.pbrt\"\n", i + 1).repeat(10)));
    }
    files.push((format!("l{}.pbrt", levels), "Shape \"sphere\" \"float radius\" 1\n".into()));
    let refs: Vec<(&str, &str)> = files.iter().map(|(n, t)| (n.as_str(), t.as_str())).collect();
    scene(&refs)
}

#[test]
fn byte_limit_stops_exponential_includes_with_the_sequential_error() {
    // 10^7 expansions of ~35 bytes would be 350 MB; the limits stop it after a few kB.
    let dir = expanding_scene(7);
    for limit in [1_000, 20_000, 150_000] {
        let opts = ParseOptions { max_total_bytes: limit, ..ParseOptions::default() };
        let o = parse_all_ways(&dir.path().join("l0.pbrt"), &opts, false);
        assert!(o.err().contains(&format!("exceeds {} bytes", limit)), "{}", o.summary());
    }
    // Under the limit: the full expansion, identical both ways (10^4 shapes).
    let dir = expanding_scene(4);
    let o = parse_all_ways(&dir.path().join("l0.pbrt"), &ParseOptions { max_total_bytes: 1 << 20, ..ParseOptions::default() }, false);
    assert_eq!(o.result.as_ref().map(Vec::len), Ok(10_000), "{}", o.summary());
}

#[test]
fn byte_limit_crossed_only_after_the_first_error_reports_the_error() {
    // The parallel parser may read big.pbrt before seeing bad.pbrt fail; the sequential reader
    // never gets there. The reported error must be bad.pbrt's.
    let big = "Shape \"sphere\"\n".repeat(2_000);
    let dir = scene(&[
        ("main.pbrt", "Include \"bad.pbrt\"\nInclude \"big.pbrt\"\n"),
        ("bad.pbrt", "Shape \"sphere\" \"float radius\" [1\n"),
        ("big.pbrt", &big),
    ]);
    let opts = ParseOptions { max_total_bytes: 10_000, ..ParseOptions::default() };
    let o = parse_all_ways(&dir.path().join("main.pbrt"), &opts, false);
    assert!(o.err().contains("bad.pbrt") && o.err().contains("unterminated"), "{}", o.summary());
}

#[test]
fn includes_after_a_failed_one_stop_early() {
    // bad.pbrt fails at once; l0.pbrt would expand to 10^9 shapes (~35 GB, over the default
    // 16 GB limit only after minutes of work). The sequential reader never opens l0.pbrt; the
    // parallel one must stop it as soon as bad.pbrt failed, not run it to the byte limit
    // (this test would then take minutes instead of milliseconds).
    let dir = expanding_scene(9);
    std::fs::write(dir.path().join("main.pbrt"), "Include \"bad.pbrt\"\nInclude \"l0.pbrt\"\n").unwrap();
    std::fs::write(dir.path().join("bad.pbrt"), "Shape \"sphere\" \"float radius\" [1 \"s\"]\n").unwrap();
    let o = parse_main(&dir);
    assert!(o.err().contains("bad.pbrt") && o.err().contains("mixed value kinds"), "{}", o.summary());
}
