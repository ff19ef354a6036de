//! pbrt-v3 semantics over parsed directives: graphics state, CTM stack, named coordinate
//! systems, materials, textures, lights, object instancing. Filled in by the scene work.

use super::Scene;
use crate::diag::Result;
use std::path::Path;

#[derive(Clone, Debug, Default)]
pub struct LoadOptions {
    /// Turn every warning into an error.
    pub strict: bool,
}

/// Parses and builds the scene at `path`, recording the parse and build stage timings.
pub fn load_scene(path: &Path, opts: &LoadOptions) -> Result<Scene> {
    let _ = (path, opts);
    todo!("scene builder")
}
