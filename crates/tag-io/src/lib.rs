#![doc = include_str!("../README.md")]
//!
//! On an error (a full disk) the temporary file is removed and the target is left as it was.

use std::fs;
use std::io::Write;
use std::path::{Path, PathBuf};

use sha2::{Digest, Sha256};

/// The temporary name `write_atomic` writes `path` under: `<name>.tmp` in the same directory (a rename
/// within one directory is atomic).
fn tmp_path(path: &Path) -> PathBuf {
    let mut name = path.file_name().unwrap_or_default().to_os_string();
    name.push(".tmp");
    path.with_file_name(name)
}

/// Writes `contents` to `path` atomically (module docs); creates the parent directory when missing. The error
/// names nothing; callers wrap it with the path.
pub fn write_atomic(path: &Path, contents: &[u8]) -> std::io::Result<()> {
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d,
        _ => Path::new("."),
    };
    fs::create_dir_all(dir)?;
    let tmp = tmp_path(path);
    let written = (|| {
        let mut f = fs::File::create(&tmp)?;
        f.write_all(contents)?;
        f.sync_all()
    })();
    if let Err(e) = written {
        let _ = fs::remove_file(&tmp);
        return Err(e);
    }
    finish_atomic(&tmp, path)
}

/// Renames a complete, synced temporary file over `path` and syncs the directory (the second half of
/// [`write_atomic`], for files another library writes: safetensors).
pub fn finish_atomic(tmp: &Path, path: &Path) -> std::io::Result<()> {
    if let Err(e) = fs::rename(tmp, path) {
        let _ = fs::remove_file(tmp);
        return Err(e);
    }
    sync_dir(path)
}

/// Fsyncs the directory holding `path`, so that a rename into it survives a crash.
fn sync_dir(path: &Path) -> std::io::Result<()> {
    match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => fs::File::open(d)?.sync_all(),
        _ => fs::File::open(".")?.sync_all(),
    }
}

/// SHA-256 of `bytes`, lower-case hex: the digest every manifest of the workspace records.
pub fn sha256_hex(bytes: &[u8]) -> String {
    Sha256::digest(bytes)
        .iter()
        .map(|b| format!("{b:02x}"))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn write_atomic_replaces_the_file_and_leaves_no_temporary() {
        let dir = std::env::temp_dir().join(format!("tag-io-{}", std::process::id()));
        let _ = fs::remove_dir_all(&dir);
        let p = dir.join("sub/a.json");
        write_atomic(&p, b"one").unwrap();
        write_atomic(&p, b"two").unwrap();
        assert_eq!(fs::read(&p).unwrap(), b"two");
        assert!(!tmp_path(&p).exists());
        // A target that cannot be written (a directory in its place) leaves no temporary behind.
        fs::create_dir_all(dir.join("d.json")).unwrap();
        assert!(write_atomic(&dir.join("d.json"), b"x").is_err());
        assert!(!tmp_path(&dir.join("d.json")).exists());
        fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn sha256_hex_is_the_standard_digest() {
        assert_eq!(
            sha256_hex(b"abc"),
            "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad"
        );
    }
}
