//! Property tests of the scene reader: arbitrary input never panics, always ends, and either
//! parses or fails with a located error inside the text; generated well-formed scenes parse
//! back to exactly what was written. Case counts are capped to keep this to a few seconds.

use bicluster::diag::Diagnostics;
use bicluster::parse::{parse_str, read_source, DirectiveKind, EntityDirective, ParamValues, ParseOptions};
use proptest::prelude::*;
use std::path::Path;

/// Includes resolve against a directory that does not exist, so fuzzed `Include`s fail fast.
const NOWHERE: &str = "/nonexistent-bicluster-fuzz-dir";

/// Parses and checks the invariants every outcome must satisfy.
fn check(text: &str) {
    let mut diags = Diagnostics::new(false);
    let lines = text.split('\n').count() as u32;
    match parse_str(text, "fuzz.pbrt", Path::new(NOWHERE), &ParseOptions::default(), &mut diags) {
        Ok(ds) => {
            for d in &ds {
                assert!(d.loc.line >= 1 && d.loc.line <= lines && d.loc.col >= 1, "{}", d.loc);
            }
        }
        Err(e) => {
            let loc = e.loc.as_ref().expect("parse errors are located");
            assert!(loc.line >= 1 && loc.line <= lines && loc.col >= 1, "{}", e);
            // Display must not panic either (it renders the excerpt).
            let _ = e.to_string();
        }
    }
    for w in &diags.warnings {
        assert!(w.loc.is_some(), "{}", w);
    }
}

const SNIPPET: &str = r#"# San Miguel-like snippet
LookAt 27.6255 -2.42353 1.49616 26.6582 -2.17012 1.48803 -0.00786446 0.00206023 0.999967
Camera "perspective" "float fov" [57.2209] "float focaldistance" [1e+006]
Film "image" "integer xresolution" [363] "string filename" ["a.exr"]
WorldBegin
AttributeBegin
  Rotate 198.0 0 0 1
  LightSource "infinite" "rgb L" [0.50 0.60 0.80]
AttributeEnd
MakeNamedMaterial "Leave A_b" "string type" [ "matte" ] "rgb Kd" [ 0.07 0.19 0.04 ]
ObjectBegin "Hoja_B01"
  AttributeBegin
    Transform [ 1.0 0.0 0.0 0 0.0 1.0 0.0 0 0.0 0.0 1.0 0 0.0 0.0 0.0 1 ]
    NamedMaterial "Leave A_b"
    Shape "trianglemesh" "integer indices" [ 0 1 2 3 4 5 ]
      "point P" [ -0.05 0.06 0.0 -0.05 -0.06 0.0 0.05 0.06 0.0 0.05 -0.06 0.0 0.05 0.06 0.0 -0.05 -0.06 0.0 ]
      "bool flag" "true" "string s" "esc\"aped\\"
  AttributeEnd
ObjectEnd
AttributeBegin Transform [ 0.34 -0.91 0.22 0 -0.90 -0.38 -0.20 0 -0.27 0.13 0.95 0 16.39 -9.53 9.37 1 ] ObjectInstance "Hoja_B01" AttributeEnd
MediumInterface "a" "b"
Texture "t" "spectrum" "checkerboard" "float uscale" 8
WorldEnd
"#;

/// Pieces of pbrt syntax, good and bad, for token soups.
const PIECES: &[&str] = &[
    "AttributeBegin", "AttributeEnd", "Translate", "Scale", "Rotate", "LookAt", "Transform",
    "ConcatTransform", "Shape", "\"trianglemesh\"", "\"float fov\"", "\"point P\"", "\"bool b\"",
    "\"string s\"", "[", "]", "0", "-1.5", ".5", "1e3", "1e999", "nan", "inf", "true", "false",
    "\"true\"", "\"", "\"unterminated", "\"a\\qb\"", "\"a\\\"b\"", "#comment", "\n", "\r\n", "\t",
    "Include", "\"missing.pbrt\"", "ObjectBegin", "ObjectInstance", "\"x\"", "MediumInterface",
    "ActiveTransform", "All", "Frobnicate", "Texture", "MakeNamedMaterial", "NamedMaterial",
    "WorldBegin", "WorldEnd", "TransformTimes", "\"\"", "é", "\u{0}", "]]]", "[[[",
];

fn soup() -> impl Strategy<Value = String> {
    prop::collection::vec((0..PIECES.len(), prop::sample::select(vec![" ", "", "\n", "  "])), 0..80)
        .prop_map(|v| v.into_iter().map(|(i, sep)| format!("{}{}", PIECES[i], sep)).collect())
}

/// A random edit of the snippet: delete, insert or replace a few bytes.
fn mutation() -> impl Strategy<Value = String> {
    prop::collection::vec((0..SNIPPET.len(), 0..3u8, any::<u8>(), 0..8usize), 1..6).prop_map(|edits| {
        let mut b = SNIPPET.as_bytes().to_vec();
        for (at, op, byte, len) in edits {
            let at = at.min(b.len());
            match op {
                0 => {
                    let end = (at + len).min(b.len());
                    b.drain(at..end);
                }
                1 => b.insert(at, byte),
                _ => {
                    if at < b.len() {
                        b[at] = byte;
                    }
                }
            }
        }
        String::from_utf8_lossy(&b).into_owned()
    })
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 2000, failure_persistence: None, ..ProptestConfig::default() })]

    #[test]
    fn random_bytes_never_panic(bytes in prop::collection::vec(any::<u8>(), 0..600)) {
        check(&String::from_utf8_lossy(&bytes));
    }

    #[test]
    fn token_soups_never_panic(text in soup()) {
        check(&text);
    }

    #[test]
    fn mutated_snippets_never_panic(text in mutation()) {
        check(&text);
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 64, failure_persistence: None, ..ProptestConfig::default() })]

    /// Raw bytes from disk (maybe with a gzip magic prefix, maybe not UTF-8): read_source
    /// returns text or an error, and parsing the text keeps the invariants.
    #[test]
    fn read_source_of_random_files(gz in any::<bool>(), bytes in prop::collection::vec(any::<u8>(), 0..300)) {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("f.pbrt");
        let mut data = if gz { vec![0x1f, 0x8b] } else { Vec::new() };
        data.extend_from_slice(&bytes);
        std::fs::write(&p, &data).unwrap();
        if let Ok(text) = read_source(&p) {
            check(&text);
        }
    }
}

/// A generated parameter: written form and the values it must parse to.
fn param() -> impl Strategy<Value = (String, ParamValues)> {
    let nums = prop::collection::vec(prop_oneof![any::<f64>().prop_filter("finite", |x| x.is_finite()), (-1000i32..1000).prop_map(f64::from)], 0..8);
    let strs = prop::collection::vec("[a-zA-Z0-9 _.\"\\\\/#\\[\\]]{0,8}", 0..4);
    let bools = prop::collection::vec(any::<bool>(), 0..4);
    prop_oneof![
        nums.prop_map(|v| {
            let body: Vec<String> = v.iter().map(|x| format!("{:?}", x)).collect();
            (format!("\"float f\" [ {} ]", body.join(" ")), ParamValues::Numbers(v))
        }),
        strs.prop_map(|v| {
            let body: Vec<String> = v.iter().map(|s| format!("\"{}\"", s.replace('\\', "\\\\").replace('"', "\\\""))).collect();
            (format!("\"string s\" [ {} ]", body.join(" ")), ParamValues::Strings(v))
        }),
        bools.prop_map(|v| {
            // Alternate quoted and bare spellings.
            let body: Vec<String> = v.iter().enumerate().map(|(i, b)| if i % 2 == 0 { format!("\"{}\"", b) } else { b.to_string() }).collect();
            (format!("\"bool b\" [ {} ]", body.join(" ")), ParamValues::Bools(v))
        }),
    ]
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 200, failure_persistence: None, ..ProptestConfig::default() })]

    /// Well-formed shapes and transforms parse back exactly: f64 printed with `{:?}`
    /// round-trips, so equality is exact (this also checks the fast number path's rounding).
    #[test]
    fn generated_scenes_round_trip(
        shapes in prop::collection::vec(prop::collection::vec(param(), 0..4), 0..6),
        t in prop::array::uniform3(any::<f64>().prop_filter("finite", |x| x.is_finite())),
    ) {
        let mut text = format!("Translate {:?} {:?} {:?}\n", t[0], t[1], t[2]);
        for ps in &shapes {
            text += "Shape \"test\"";
            for (w, _) in ps {
                text += "\n  ";
                text += w;
            }
            text += "\n";
        }
        let mut diags = Diagnostics::new(true);
        let ds = parse_str(&text, "gen.pbrt", Path::new(NOWHERE), &ParseOptions::default(), &mut diags)
            .unwrap_or_else(|e| panic!("{}\n{}", e, text));
        prop_assert_eq!(ds.len(), shapes.len() + 1);
        prop_assert_eq!(&ds[0].kind, &DirectiveKind::Translate(t));
        for (d, ps) in ds[1..].iter().zip(&shapes) {
            let DirectiveKind::Entity { directive, type_name, params } = &d.kind else { panic!("not a shape") };
            prop_assert_eq!(*directive, EntityDirective::Shape);
            prop_assert_eq!(type_name.as_str(), "test");
            let got: Vec<&ParamValues> = params.iter().map(|p| &p.values).collect();
            let want: Vec<&ParamValues> = ps.iter().map(|(_, v)| v).collect();
            prop_assert_eq!(got, want);
        }
    }
}
