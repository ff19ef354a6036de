//! Output files written whole or not at all: each is written under a temporary name beside
//! its final one (`NAME.partial-PID.EXT`, the extension kept so format-by-extension writers
//! work) and renamed into place when complete. A reader (`merge`, a later `render --vpls`)
//! therefore never finds half a file under the final name; a crash leaves only the
//! temporary file behind.

use crate::diag::{Error, Result};
use std::path::{Path, PathBuf};

/// The temporary name `path` is written under.
pub fn partial_path(path: &Path) -> PathBuf {
    let stem = path.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
    let name = match path.extension() {
        Some(ext) => format!("{stem}.partial-{}.{}", std::process::id(), ext.to_string_lossy()),
        None => format!("{stem}.partial-{}", std::process::id()),
    };
    path.with_file_name(name)
}

/// Calls `write` with the temporary path, then renames the result to `path`. On an error
/// the temporary file is removed.
pub fn write_atomically(path: &Path, write: impl FnOnce(&Path) -> Result<()>) -> Result<()> {
    let tmp = partial_path(path);
    if let Err(e) = write(&tmp) {
        let _ = std::fs::remove_file(&tmp);
        return Err(e);
    }
    std::fs::rename(&tmp, path).map_err(|e| {
        let _ = std::fs::remove_file(&tmp);
        Error::new(format!("{}: cannot move {} into place: {e}", path.display(), tmp.display()))
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn partial_names_keep_the_extension() {
        let p = partial_path(Path::new("/tmp/a/frame.exr"));
        assert_eq!(p.extension().unwrap(), "exr");
        assert!(p.to_string_lossy().starts_with("/tmp/a/frame.partial-"));
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path().join("x.bin");
        write_atomically(&out, |t| std::fs::write(t, b"abc").map_err(|e| Error::new(e.to_string()))).unwrap();
        assert_eq!(std::fs::read(&out).unwrap(), b"abc");
        assert!(write_atomically(&dir.path().join("y.bin"), |_| Err(Error::new("no"))).is_err());
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1, "no temporary file left");
    }
}
