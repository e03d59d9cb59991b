//! File helpers: atomic writes, reads with errors that name the path.

use std::path::Path;

use crate::error::{GpError, Result};

/// Writes `contents` to `path` atomically ([`tag_io::write_atomic`]: temporary file, fsync, rename, fsync of
/// the directory).
pub(crate) fn write_atomic(path: &Path, contents: &str) -> Result<()> {
    tag_io::write_atomic(path, contents.as_bytes()).map_err(|source| GpError::Io {
        action: "write",
        path: path.display().to_string(),
        source,
    })
}

/// Reads `path` to a string.
pub(crate) fn read(path: &Path) -> Result<String> {
    std::fs::read_to_string(path).map_err(|source| GpError::Io {
        action: "read",
        path: path.display().to_string(),
        source,
    })
}
