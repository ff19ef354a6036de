//! Output files written whole or not at all: each is written under a temporary name beside
//! its final one and renamed into place when complete (after its bytes reached the disk).
//! A reader (`merge`, a later `render --vpls`, `compare`'s resume) therefore never finds half
//! a file under the final name, and a write that fails (a full disk, a kill) leaves the
//! previous file as it was; what it leaves is at most the temporary file.
//!
//! The temporary name is `.NAME.tmp-PID-K.EXT`: hidden (a glob such as `tile-*.exr` does not
//! match it), the extension kept (the writers choose the format by extension), and distinct
//! from the `NAME.partial.EXT` of an interrupted render ([`crate::interrupt`]).
//!
//! [`check_writable`] is the check before the work: the directory exists and a file can be
//! created in it, so a render does not run for an hour to fail at its output.

use crate::diag::{Error, Result};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};

static SERIAL: AtomicU64 = AtomicU64::new(0);

/// The temporary name `path` is written under.
pub fn partial_path(path: &Path) -> PathBuf {
    let stem = path.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
    let k = SERIAL.fetch_add(1, Ordering::Relaxed);
    let name = match path.extension() {
        Some(ext) => format!(".{stem}.tmp-{}-{k}.{}", std::process::id(), ext.to_string_lossy()),
        None => format!(".{stem}.tmp-{}-{k}", std::process::id()),
    };
    path.with_file_name(name)
}

/// Whether `path` is a temporary name of [`partial_path`] (a file being written, or left by
/// a process that died writing it).
pub fn is_temporary(path: &Path) -> bool {
    let name = path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    name.starts_with('.') && name.contains(".tmp-")
}

/// Calls `write` with the temporary path, syncs the file to disk, then renames it to `path`.
/// On an error the temporary file is removed and the error names `path`.
pub fn write_atomically(path: &Path, write: impl FnOnce(&Path) -> Result<()>) -> Result<()> {
    // A signal waits for the rename (no temporary file left behind by a first SIGINT).
    let _whole = crate::interrupt::cooperate();
    let tmp = partial_path(path);
    let done = write(&tmp).and_then(|_| {
        // A full disk may only show when the data is flushed (delayed allocation, NFS).
        std::fs::File::open(&tmp)
            .and_then(|f| f.sync_all())
            .map_err(|e| Error::new(format!("{}: cannot write: {e}", path.display())))
    });
    if let Err(e) = done {
        let _ = std::fs::remove_file(&tmp);
        let msg = if e.message.contains(&path.display().to_string()) { e.message } else { format!("{}: {}", path.display(), e.message) };
        return Err(Error::new(msg));
    }
    std::fs::rename(&tmp, path).map_err(|e| {
        let _ = std::fs::remove_file(&tmp);
        Error::new(format!("{}: cannot move {} into place: {e}", path.display(), tmp.display()))
    })
}

/// [`write_atomically`] of bytes already made.
pub fn write_bytes(path: &Path, bytes: &[u8]) -> Result<()> {
    write_atomically(path, |tmp| std::fs::write(tmp, bytes).map_err(|e| Error::new(format!("{}: cannot write: {e}", path.display()))))
}

/// Checks, before any work, that `path` can be written: its directory exists and is a
/// directory, and a file can be created there (then removed). The error names the file.
pub fn check_writable(path: &Path) -> Result<()> {
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d.to_path_buf(),
        _ => PathBuf::from("."),
    };
    if !dir.is_dir() {
        let why = if dir.exists() { "is not a directory" } else { "does not exist" };
        return Err(Error::new(format!("{}: cannot write here: the directory {} {why}", path.display(), dir.display())));
    }
    if path.is_dir() {
        return Err(Error::new(format!("{}: cannot write here: it is a directory", path.display())));
    }
    let probe = partial_path(path);
    match std::fs::OpenOptions::new().write(true).create_new(true).open(&probe) {
        Ok(_) => {
            let _ = std::fs::remove_file(&probe);
            Ok(())
        }
        Err(e) => Err(Error::new(format!("{}: cannot write here: {e}", path.display()))),
    }
}

/// Creates directory `dir` (and its parents) for output, before any work; the error names it.
pub fn create_dir(dir: &Path) -> Result<()> {
    std::fs::create_dir_all(dir).map_err(|e| Error::new(format!("{}: cannot create the directory: {e}", dir.display())))?;
    check_writable(&dir.join("probe"))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn partial_names_keep_the_extension() {
        let p = partial_path(Path::new("/tmp/a/frame.exr"));
        assert_eq!(p.extension().unwrap(), "exr");
        assert!(p.to_string_lossy().starts_with("/tmp/a/.frame.tmp-"));
        assert!(is_temporary(&p));
        assert!(!is_temporary(Path::new("/tmp/a/frame.partial.exr")), "an interrupted render's image is not a temporary file");
        assert_ne!(partial_path(Path::new("x.exr")), partial_path(Path::new("x.exr")), "two writes never share a name");
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path().join("x.bin");
        write_atomically(&out, |t| std::fs::write(t, b"abc").map_err(|e| Error::new(e.to_string()))).unwrap();
        assert_eq!(std::fs::read(&out).unwrap(), b"abc");
        // A failed write leaves the previous file as it was, and no temporary file.
        let e = write_atomically(&out, |t| {
            std::fs::write(t, b"half").unwrap();
            Err(Error::new("no"))
        })
        .unwrap_err();
        assert!(e.message.contains("x.bin"), "{}", e.message);
        assert_eq!(std::fs::read(&out).unwrap(), b"abc");
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1, "no temporary file left");
    }

    #[test]
    fn writability_is_checked_before_work() {
        let dir = tempfile::tempdir().unwrap();
        assert!(check_writable(&dir.path().join("a.exr")).is_ok());
        let e = check_writable(&dir.path().join("missing/a.exr")).unwrap_err();
        assert!(e.message.contains("does not exist") && e.message.contains("a.exr"), "{}", e.message);
        std::fs::write(dir.path().join("f"), b"").unwrap();
        assert!(check_writable(&dir.path().join("f/a.exr")).unwrap_err().message.contains("not a directory"));
        assert!(check_writable(dir.path()).is_err(), "a directory is not a file");
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1, "the probe is removed");
        create_dir(&dir.path().join("x/y")).unwrap();
        assert!(dir.path().join("x/y").is_dir());
        assert!(create_dir(&dir.path().join("f/z")).is_err());
    }
}
