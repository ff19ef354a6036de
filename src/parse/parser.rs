//! Directive parser for pbrt-v3 files (nom), with Include and gzip. Filled in by the parser work.

use super::Directive;
use crate::diag::{Diagnostics, Result};
use std::path::Path;

/// Options of the reader.
#[derive(Clone, Debug)]
pub struct ParseOptions {
    /// Deepest Include nesting accepted (cycles are detected separately).
    pub max_include_depth: usize,
}

impl Default for ParseOptions {
    fn default() -> Self {
        ParseOptions { max_include_depth: 64 }
    }
}

/// Parses a scene file and everything it includes, in order. Relative Include paths resolve
/// like pbrt-v3 (against the main file's directory), falling back to the including file's.
pub fn parse_file(path: &Path, opts: &ParseOptions, diags: &mut Diagnostics) -> Result<Vec<Directive>> {
    let _ = (path, opts, diags);
    todo!("parser")
}

/// Parses text that claims to come from `file_name`; Includes resolve against `base_dir`.
pub fn parse_str(text: &str, file_name: &str, base_dir: &Path, opts: &ParseOptions, diags: &mut Diagnostics) -> Result<Vec<Directive>> {
    let _ = (text, file_name, base_dir, opts, diags);
    todo!("parser")
}

/// Reads a file as UTF-8 text, decompressing gzip (detected by its magic bytes).
pub fn read_source(path: &Path) -> Result<String> {
    let _ = path;
    todo!("parser")
}
