//! `bicluster info`: filled in by its work.

use crate::diag::Result;

#[derive(clap::Args, Debug)]
pub struct InfoArgs {}

pub fn run(args: InfoArgs) -> Result<i32> {
    let _ = args;
    Err(crate::diag::Error::new("`info` is not built yet"))
}
