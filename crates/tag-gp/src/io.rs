//! File helpers: atomic writes, reads with errors that name the path.

use std::path::Path;

use crate::error::{GpError, Result};

/// Writes `contents` to `path` via a temporary file in the same directory and a rename.
pub(crate) fn write_atomic(path: &Path, contents: &str) -> Result<()> {
    let err = |source| GpError::Io {
        action: "write",
        path: path.display().to_string(),
        source,
    };
    let tmp = path.with_extension(format!("tmp.{}", std::process::id()));
    std::fs::write(&tmp, contents).map_err(err)?;
    std::fs::rename(&tmp, path).map_err(err)
}

/// Reads `path` to a string.
pub(crate) fn read(path: &Path) -> Result<String> {
    std::fs::read_to_string(path).map_err(|source| GpError::Io {
        action: "read",
        path: path.display().to_string(),
        source,
    })
}
