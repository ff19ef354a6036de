//! `bicluster integrators`: filled in by its work.

use crate::diag::Result;

#[derive(clap::Args, Debug)]
pub struct IntegratorsArgs {}

pub fn run(args: IntegratorsArgs) -> Result<i32> {
    let _ = args;
    Err(crate::diag::Error::new("`integrators` is not built yet"))
}
