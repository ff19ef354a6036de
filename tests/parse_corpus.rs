//! Data-driven parser corpus: `tests/data/parse/ok/*.pbrt` must parse to the directive dump
//! in the matching `.expected`; `tests/data/parse/err/*.pbrt` must fail with the first error
//! line in `.expected` (paths printed relative to the corpus dir). `BLESS=1` rewrites the
//! expectations. A case may start with `# options: strict max_include_depth=N max_total_bytes=N`.
//!
//! Also: every main scene of the shared pack parses without a warning, with pbrt-v3's
//! Include resolution, and gzipped scenes read transparently.

use bicluster::diag::{Diagnostics, FileLoc};
use bicluster::parse::{parse_file, Directive, DirectiveKind, ParamValues, ParseOptions, RawParam};
use std::path::{Path, PathBuf};

fn corpus_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/parse")
}

/// The scene pack, or `None` (a skip) without it.
fn shared_scenes() -> Option<PathBuf> {
    bicluster::testdata::scenes()
}

/// Options from a leading `# options:` comment line.
fn options_of(path: &Path) -> (ParseOptions, bool) {
    let mut opts = ParseOptions::default();
    let mut strict = false;
    let bytes = std::fs::read(path).unwrap_or_default();
    let first = String::from_utf8_lossy(bytes.split(|&b| b == b'\n').next().unwrap_or(&[])).into_owned();
    if let Some(rest) = first.strip_prefix("# options:") {
        for w in rest.split_whitespace() {
            match w.split_once('=') {
                None if w == "strict" => strict = true,
                Some(("max_include_depth", v)) => opts.max_include_depth = v.parse().expect("max_include_depth"),
                Some(("max_total_bytes", v)) => opts.max_total_bytes = v.parse().expect("max_total_bytes"),
                _ => panic!("{}: unknown option {}", path.display(), w),
            }
        }
    }
    (opts, strict)
}

/// Replaces the corpus directory prefix so that expectations do not depend on the checkout.
fn normalise(s: &str) -> String {
    let mut dir = corpus_dir().to_string_lossy().into_owned();
    dir.push('/');
    s.replace(&dir, "")
}

fn fmt_num(x: f64) -> String {
    // Exponent form for extreme magnitudes, so that a dump line stays readable.
    if x != 0.0 && (x.abs() >= 1e16 || x.abs() < 1e-6) {
        format!("{:e}", x)
    } else {
        format!("{}", x)
    }
}

fn fmt_param(p: &RawParam) -> String {
    let n = p.values.len();
    let vals = if n > 4 {
        format!(" x{}", n)
    } else {
        match &p.values {
            ParamValues::Numbers(v) => v.iter().map(|x| format!(" {}", fmt_num(*x))).collect(),
            ParamValues::Strings(v) => v.iter().map(|x| format!(" {:?}", x)).collect(),
            ParamValues::Bools(v) => v.iter().map(|x| format!(" {}", x)).collect(),
        }
    };
    let kind = match &p.values {
        ParamValues::Numbers(_) => "",
        ParamValues::Strings(_) => " (s)",
        ParamValues::Bools(_) => " (b)",
    };
    format!(" [{} {}{}{}]", p.ty, p.name, kind, vals)
}

fn fmt_params(ps: &[RawParam]) -> String {
    ps.iter().map(fmt_param).collect()
}

fn nums(v: &[f64]) -> String {
    v.iter().map(|x| format!(" {}", fmt_num(*x))).collect()
}

fn fmt_kind(k: &DirectiveKind) -> String {
    use DirectiveKind::*;
    match k {
        AttributeBegin => "AttributeBegin".into(),
        AttributeEnd => "AttributeEnd".into(),
        TransformBegin => "TransformBegin".into(),
        TransformEnd => "TransformEnd".into(),
        Identity => "Identity".into(),
        Translate(v) => format!("Translate{}", nums(v)),
        Scale(v) => format!("Scale{}", nums(v)),
        Rotate(v) => format!("Rotate{}", nums(v)),
        LookAt(v) => format!("LookAt{}", nums(&v[..])),
        CoordinateSystem(s) => format!("CoordinateSystem {:?}", s),
        CoordSysTransform(s) => format!("CoordSysTransform {:?}", s),
        Transform(v) => format!("Transform{}", nums(&v[..])),
        ConcatTransform(v) => format!("ConcatTransform{}", nums(&v[..])),
        ActiveTransform(s) => format!("ActiveTransform {}", s),
        TransformTimes(a, b) => format!("TransformTimes {} {}", fmt_num(*a), fmt_num(*b)),
        ReverseOrientation => "ReverseOrientation".into(),
        WorldBegin => "WorldBegin".into(),
        WorldEnd => "WorldEnd".into(),
        ObjectBegin(s) => format!("ObjectBegin {:?}", s),
        ObjectEnd => "ObjectEnd".into(),
        ObjectInstance(s) => format!("ObjectInstance {:?}", s),
        Entity { directive, type_name, params } => format!("{} {:?}{}", directive.name(), type_name, fmt_params(params)),
        MakeNamedMaterial { name, params } => format!("MakeNamedMaterial {:?}{}", name, fmt_params(params)),
        NamedMaterial(s) => format!("NamedMaterial {:?}", s),
        Texture(t) => {
            format!("Texture {:?} {:?} {:?}{}", t.name, t.value_type, t.class, fmt_params(&t.params))
        }
        MediumInterface { inside, outside } => format!("MediumInterface {:?} {:?}", inside, outside),
    }
}

/// `line:col` in the case's own file, `file:line:col` (corpus-relative) elsewhere.
fn fmt_loc(loc: &FileLoc, main: &str) -> String {
    if &*loc.file == main {
        format!("{}:{}", loc.line, loc.col)
    } else {
        normalise(&loc.to_string())
    }
}

fn dump(ds: &[Directive], diags: &Diagnostics, main: &str) -> String {
    let mut s = String::new();
    for d in ds {
        s += &format!("{} {}\n", fmt_loc(&d.loc, main), fmt_kind(&d.kind));
    }
    for w in &diags.warnings {
        s += &normalise(&format!("{}\n", w));
    }
    s
}

/// Runs one corpus case: the dump of what it parses to, or the first line of its error.
/// (The scene builder's helper may extend this to run the full loader.)
fn run_case(path: &Path) -> Result<String, String> {
    let (opts, strict) = options_of(path);
    let mut diags = Diagnostics::new(strict);
    match parse_file(path, &opts, &mut diags) {
        Ok(ds) => Ok(dump(&ds, &diags, &path.to_string_lossy())),
        Err(e) => Err(normalise(e.to_string().lines().next().unwrap_or(""))),
    }
}

fn cases(sub: &str) -> Vec<PathBuf> {
    let mut v: Vec<PathBuf> = std::fs::read_dir(corpus_dir().join(sub))
        .expect("corpus dir")
        .map(|e| e.expect("dir entry").path())
        .filter(|p| p.extension().is_some_and(|e| e == "pbrt"))
        .collect();
    v.sort();
    v
}

/// Compares (or, under BLESS=1, rewrites) every case of `sub`; `want_ok` says which side.
fn check_corpus(sub: &str, want_ok: bool) {
    let bless = std::env::var_os("BLESS").is_some();
    let mut failures = Vec::new();
    let all = cases(sub);
    assert!(!all.is_empty(), "no cases in {}", sub);
    for case in &all {
        let got = match (run_case(case), want_ok) {
            (Ok(s), true) => s,
            (Err(e), false) => e + "\n",
            (Ok(s), false) => {
                failures.push(format!("{}: expected an error, parsed:\n{}", case.display(), s));
                continue;
            }
            (Err(e), true) => {
                failures.push(format!("{}: unexpected error: {}", case.display(), e));
                continue;
            }
        };
        let exp_path = case.with_extension("expected");
        if bless {
            std::fs::write(&exp_path, &got).expect("write expected");
            continue;
        }
        let want = std::fs::read_to_string(&exp_path).unwrap_or_else(|_| panic!("missing {}", exp_path.display()));
        if want != got {
            failures.push(format!("{}:\n--- expected\n{}--- got\n{}", case.display(), want, got));
        }
    }
    assert!(failures.is_empty(), "{} of {} cases failed:\n{}", failures.len(), all.len(), failures.join("\n"));
}

#[test]
fn ok_corpus() {
    check_corpus("ok", true);
}

#[test]
fn err_corpus() {
    check_corpus("err", false);
}

/// Every corpus error prints `file:line:col: error: message`, then the line and a caret
/// under the column (the corpus lines are short, so the excerpt is not cut).
#[test]
fn errors_show_an_excerpt_with_a_caret() {
    for case in cases("err") {
        let (opts, strict) = options_of(&case);
        let e = parse_file(&case, &opts, &mut Diagnostics::new(strict)).expect_err("error case");
        let text = e.to_string();
        let lines: Vec<&str> = text.lines().collect();
        let Some(loc) = &e.loc else { panic!("{}: error without a location: {}", case.display(), text) };
        assert!(lines[0].starts_with(&format!("{}: error: ", loc)), "{}", text);
        assert_eq!(lines.len(), 3, "{}: {}", case.display(), text);
        assert_eq!(lines[2].len(), 2 + loc.col as usize, "{}: caret column\n{}", case.display(), text);
        assert!(lines[2].ends_with('^'));
    }
}

/// The main scenes listed in scenes.tsv, or `None` (a skip) without the scene pack.
fn main_scenes() -> Option<Vec<PathBuf>> {
    let dir = shared_scenes()?;
    let tsv = std::fs::read_to_string(dir.join("scenes.tsv")).expect("scenes.tsv");
    Some(
        tsv.lines()
            .filter(|l| !l.starts_with('#') && !l.trim().is_empty())
            .map(|l| dir.join(l.split('\t').next().expect("tsv column")))
            .collect(),
    )
}

#[test]
fn shared_scenes_parse_without_warnings() {
    let Some(scenes) = main_scenes() else { return };
    assert_eq!(scenes.len(), 7, "scenes.tsv lists the seven main scenes");
    for scene in scenes {
        let mut diags = Diagnostics::new(true);
        let ds = parse_file(&scene, &ParseOptions::default(), &mut diags).unwrap_or_else(|e| panic!("{}", e));
        assert!(diags.warnings.is_empty(), "{}: {:?}", scene.display(), diags.warnings);
        assert!(ds.iter().any(|d| d.kind == DirectiveKind::WorldBegin), "{}", scene.display());
        assert!(ds.iter().any(|d| matches!(d.kind, DirectiveKind::Entity { directive: bicluster::parse::EntityDirective::Shape, .. })));
    }
}

/// San Miguel includes geometry/*.pbrt relative to the main file; those name their PLYs as
/// geometry/ply/... which, like pbrt-v3, only resolve against the main file's directory.
#[test]
fn sanmiguel_include_resolution_matches_pbrt_v3() {
    let Some(main) = bicluster::testdata::scene("sanmiguel/sanmiguel-staged.pbrt") else { return };
    let main_dir = main.parent().unwrap();
    let mut diags = Diagnostics::new(true);
    let ds = parse_file(&main, &ParseOptions::default(), &mut diags).unwrap_or_else(|e| panic!("{}", e));
    let files: std::collections::BTreeSet<String> = ds
        .iter()
        .map(|d| Path::new(&*d.loc.file).strip_prefix(main_dir).unwrap().to_string_lossy().into_owned())
        .collect();
    let want: std::collections::BTreeSet<String> = [
        "sanmiguel-staged.pbrt",
        "geometry/arbol-mat.pbrt",
        "geometry/hojas_a2-geom.pbrt",
        "geometry/hojas_a5-geom.pbrt",
        "geometry/hojas_a6-geom.pbrt",
        "geometry/hojas_a7-geom.pbrt",
        "geometry/hojas_b3-geom.pbrt",
        "geometry/hojas_b4-geom.pbrt",
        "geometry/plantas-mat.pbrt",
        "geometry/plantas-geom.pbrt",
    ]
    .iter()
    .map(|s| s.to_string())
    .collect();
    assert_eq!(files, want);
    // Instances: the README's count, every one of them read.
    let instances = ds.iter().filter(|d| matches!(d.kind, DirectiveKind::ObjectInstance(_))).count();
    assert_eq!(instances, 55_263);
    let mut plys = 0;
    for d in &ds {
        if let DirectiveKind::Entity { type_name, params, .. } = &d.kind {
            if type_name == "plymesh" {
                let f = params.iter().find(|p| p.name == "filename").expect("plymesh filename");
                let ParamValues::Strings(v) = &f.values else { panic!("filename not a string") };
                let incl_dir = Path::new(&*d.loc.file).parent().unwrap();
                assert!(main_dir.join(&v[0]).is_file(), "{} not relative to the main dir", v[0]);
                assert!(!incl_dir.join(&v[0]).exists(), "{} would also resolve from the including file", v[0]);
                plys += 1;
            }
        }
    }
    assert!(plys > 0);
}

/// A gzipped copy of a shared scene (main file and its Include) parses to the same directives.
#[test]
fn gzipped_scene_parses_like_the_original() {
    use std::io::Write;
    let Some(src) = bicluster::testdata::scene("conference") else { return };
    let tmp = tempfile::tempdir().unwrap();
    let gz = |from: &Path, to: &Path| {
        let data = std::fs::read(from).unwrap();
        let mut enc = flate2::write::GzEncoder::new(std::fs::File::create(to).unwrap(), flate2::Compression::fast());
        enc.write_all(&data).unwrap();
        enc.finish().unwrap();
    };
    // The main file gets a .gz name; the included file keeps its name but is gzipped
    // (detection is by magic bytes, not by name).
    gz(&src.join("conference.pbrt"), &tmp.path().join("conference.pbrt.gz"));
    gz(&src.join("conference-geometry.pbrt"), &tmp.path().join("conference-geometry.pbrt"));
    let mut d1 = Diagnostics::new(true);
    let mut d2 = Diagnostics::new(true);
    let a = parse_file(&src.join("conference.pbrt"), &ParseOptions::default(), &mut d1).unwrap();
    let b = parse_file(&tmp.path().join("conference.pbrt.gz"), &ParseOptions::default(), &mut d2).unwrap();
    assert_eq!(a.len(), b.len());
    for (x, y) in a.iter().zip(&b) {
        // Same directives at the same line:col of the same-named file (dirs differ).
        let key = |d: &Directive| {
            let file = Path::new(&*d.loc.file).file_name().unwrap().to_string_lossy().replace(".gz", "");
            (fmt_kind(&d.kind), file, d.loc.line, d.loc.col)
        };
        assert_eq!(key(x), key(y));
    }
}
