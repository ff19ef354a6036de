//! `bicluster render`: filled in by its work.

use crate::diag::Result;

#[derive(clap::Args, Debug)]
pub struct RenderArgs {}

pub fn run(args: RenderArgs) -> Result<i32> {
    let _ = args;
    Err(crate::diag::Error::new("`render` is not built yet"))
}
