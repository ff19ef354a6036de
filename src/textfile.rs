//! Text files as the scene reader and the diagnostics read them: gzip is detected by its
//! magic bytes and decompressed, the size is bounded, the text must be UTF-8.
//!
//! Below every other layer: errors are plain messages and the undecoded bytes, so that
//! `diag` (excerpts) and `parse` (located errors) can both build on it.

use std::io::Read;
use std::path::Path;
use std::string::FromUtf8Error;

/// Largest single (decompressed) file accepted by [`read`].
pub const MAX_BYTES: u64 = 4 << 30;

/// Why [`read`] failed.
#[derive(Debug)]
pub enum ReadError {
    /// The file could not be opened, read or decompressed, or is larger than [`MAX_BYTES`]:
    /// the message, which starts with the path.
    Io(String),
    /// The bytes (decompressed) are not UTF-8; the error holds them.
    NotUtf8(FromUtf8Error),
}

/// Reads a file as UTF-8 text, decompressing gzip (detected by its magic bytes).
pub fn read(path: &Path) -> Result<String, ReadError> {
    let shown = path.display();
    let f = std::fs::File::open(path).map_err(|e| ReadError::Io(format!("{}: cannot open: {}", shown, e)))?;
    // Sized from the file's length up front: through `take` the reader grows its buffer by
    // doubling, copying the text several times and faulting in twice its size.
    let len = f.metadata().map_or(0, |m| m.len()).min(MAX_BYTES + 1);
    let mut bytes = Vec::with_capacity(len as usize + 1);
    f.take(MAX_BYTES + 1)
        .read_to_end(&mut bytes)
        .map_err(|e| ReadError::Io(format!("{}: cannot read: {}", shown, e)))?;
    if bytes.starts_with(&[0x1f, 0x8b]) {
        let mut out = Vec::new();
        flate2::read::MultiGzDecoder::new(&bytes[..])
            .take(MAX_BYTES + 1)
            .read_to_end(&mut out)
            .map_err(|e| ReadError::Io(format!("{}: cannot decompress gzip data: {}", shown, e)))?;
        bytes = out;
    }
    if bytes.len() as u64 > MAX_BYTES {
        return Err(ReadError::Io(format!("{}: larger than {} bytes", shown, MAX_BYTES)));
    }
    String::from_utf8(bytes).map_err(ReadError::NotUtf8)
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::io::Write;

    #[test]
    fn plain_gzip_and_bad_text() {
        let dir = tempfile::tempdir().unwrap();
        let plain = dir.path().join("a.pbrt");
        std::fs::write(&plain, "WorldBegin\n").unwrap();
        assert_eq!(read(&plain).unwrap(), "WorldBegin\n");
        let gz = dir.path().join("b.pbrt");
        let mut enc = flate2::write::GzEncoder::new(std::fs::File::create(&gz).unwrap(), flate2::Compression::fast());
        enc.write_all("Shape \"sphere\"\n".as_bytes()).unwrap();
        enc.finish().unwrap();
        assert_eq!(read(&gz).unwrap(), "Shape \"sphere\"\n");
        std::fs::write(&plain, b"ok\n\xff").unwrap();
        assert!(matches!(read(&plain), Err(ReadError::NotUtf8(e)) if e.utf8_error().valid_up_to() == 3));
        std::fs::write(&gz, [0x1f, 0x8b, 0, 1]).unwrap();
        assert!(matches!(read(&gz), Err(ReadError::Io(m)) if m.contains("cannot decompress gzip data")));
        assert!(matches!(read(&dir.path().join("none")), Err(ReadError::Io(m)) if m.contains("cannot open")));
    }
}
