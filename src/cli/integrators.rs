//! `bicluster integrators`: the registry's integrators with their parameters and defaults.

use crate::diag::Result;
use crate::integrators::{REGISTRY, STAND_INS};

#[derive(clap::Args, Debug)]
pub struct IntegratorsArgs {}

/// The listing as text (also used by tests).
pub fn listing() -> String {
    let mut s = String::new();
    for info in REGISTRY {
        s.push_str(&format!("{}\n    {}\n", info.name, info.description));
        for p in info.params() {
            s.push_str(&format!("    \"{} {}\" (default {}): {}\n", p.ty, p.name, p.default, p.doc));
        }
        s.push('\n');
    }
    s.push_str("Scene-file names: directlighting = direct; stand-ins (with a warning): ");
    let v: Vec<String> = STAND_INS.iter().map(|(a, b)| format!("{} -> {}", a, b)).collect();
    s.push_str(&v.join(", "));
    s.push('\n');
    s
}

pub fn run(args: IntegratorsArgs) -> Result<i32> {
    let _ = args;
    print!("{}", listing());
    Ok(0)
}
