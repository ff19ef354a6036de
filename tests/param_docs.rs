//! Each parameter's default is stated once, in its `ParamDoc`: the look-ups read it, `bicluster
//! integrators` prints it, and the README's parameter table must say the same. These tests
//! fail when a default is no value of its type (unless the reading code decides it, listed
//! below) and when the README's table and the registry disagree.

use bicluster::integrators::{ParamDoc, REGISTRY};
use std::collections::BTreeMap;

/// Defaults that are no value of their type: the code that reads the parameter decides them.
const DECIDED_BY_CODE: &[(&str, &str)] = &[("error", "none"), ("shadingleafsize", "leafsize"), ("directvpls", "auto"), ("direct", "pbgi, bidir: auto; vpl: sampled")];

fn all_params() -> Vec<(&'static str, &'static ParamDoc)> {
    REGISTRY.iter().flat_map(|i| i.params().map(move |p| (i.name, p))).collect()
}

#[test]
fn every_default_is_a_value_of_its_type_or_named_as_decided_by_code() {
    for (integrator, p) in all_params() {
        if DECIDED_BY_CODE.contains(&(p.name, p.default)) {
            continue;
        }
        let ok = match p.ty {
            "integer" => p.default.parse::<i64>().is_ok(),
            "float" => p.default.parse::<f32>().is_ok_and(f32::is_finite),
            "string" => !p.default.is_empty(),
            "bool" => p.default == "true" || p.default == "false",
            other => panic!("{integrator}: parameter \"{}\" of unknown type \"{other}\"", p.name),
        };
        assert!(ok, "{integrator}: parameter \"{}\" ({}) has default \"{}\"", p.name, p.ty, p.default);
    }
}

#[test]
fn a_parameter_shared_by_integrators_has_one_default() {
    let mut seen: BTreeMap<&str, (&str, &str)> = BTreeMap::new();
    for (integrator, p) in all_params() {
        // `maxdepth` is two parameters: the path tracer's depth and lighttrace's bounces.
        if p.name == "maxdepth" || p.name == "lightsamplestrategy" {
            continue;
        }
        if let Some((other, d)) = seen.insert(p.name, (integrator, p.default)) {
            assert_eq!(d, p.default, "\"{}\": default \"{d}\" in {other}, \"{}\" in {integrator}", p.name, p.default);
        }
    }
}

/// The README's table of the clustered integrators' parameters: `| `name` | default | meaning |`.
#[test]
fn the_readme_table_says_what_the_registry_says() {
    let readme = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/README.md")).unwrap();
    let start = readme.find("| parameter | default | meaning |").expect("the README's parameter table");
    let registry: BTreeMap<&str, &str> = REGISTRY.iter().filter(|i| i.name == "pbgi" || i.name == "bidir").flat_map(|i| i.params()).map(|p| (p.name, p.default)).collect();
    let mut rows = 0;
    let mut listed = std::collections::BTreeSet::new();
    for line in readme[start..].lines().skip(2).take_while(|l| l.starts_with('|')) {
        let cells: Vec<&str> = line.split('|').map(str::trim).collect();
        let (name, default) = (cells[1].trim_matches('`'), cells[2].trim_matches('`'));
        let want = registry.get(name).unwrap_or_else(|| panic!("README lists \"{name}\", which pbgi and bidir do not have"));
        assert_eq!(default, *want, "README: default of \"{name}\"");
        listed.insert(name.to_string());
        rows += 1;
    }
    // The cut's own parameters (the VPL generator's are documented with it) must all be there.
    let cut = bicluster::integrators::pbgi::PARAMS.iter().chain(bicluster::integrators::bidir::PARAMS);
    let missing: Vec<&str> = cut.map(|p| p.name).filter(|k| !listed.contains(*k)).collect();
    assert!(missing.is_empty(), "the README's table lacks {missing:?}");
    assert!(rows >= 10, "the table was read ({rows} rows)");
}
