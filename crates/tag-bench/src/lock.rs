//! One writer per results directory: an exclusive lock on `<out>/.lock`, held for a whole run.
//!
//! The lock is the operating system's (`File::try_lock`, `flock` on Unix), so it dies with its holder: a run
//! killed with SIGKILL leaves the file behind but not the lock, and the next run takes it (a stale lock needs no
//! cleaning). The file holds the holder's PID, host and start time, so that a second run can say who holds it.

use std::fs::{File, OpenOptions, TryLockError};
use std::io::{Read, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::error::{BenchError, Result, io_err};

/// The lock file's name inside a results directory.
pub const LOCK_FILE: &str = ".lock";

/// Who holds a results directory.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct LockHolder {
    /// Process id.
    pub pid: u32,
    /// Host name.
    pub host: String,
    /// Seconds since the Unix epoch when it took the lock.
    pub since_unix_s: u64,
}

/// An exclusive lock on a results directory; released when dropped (or when the process dies).
#[derive(Debug)]
pub struct ResultsLock {
    dir: PathBuf,
    _file: File,
}

impl ResultsLock {
    /// Takes the lock on `dir` (created when missing), or fails at once naming the holder.
    pub fn acquire(dir: &Path) -> Result<Self> {
        std::fs::create_dir_all(dir).map_err(io_err(dir))?;
        let path = dir.join(LOCK_FILE);
        let mut file = OpenOptions::new()
            .read(true)
            .write(true)
            .create(true)
            .truncate(false)
            .open(&path)
            .map_err(io_err(&path))?;
        // A lock just released can stay held for a moment: a process that forks (to run `git`, say) while
        // the lock file is open lends the child its descriptor until the child's exec closes it. So a busy
        // lock is tried again for up to a second before the run gives up.
        let mut tries = 0;
        let busy = loop {
            match file.try_lock() {
                Ok(()) => break false,
                Err(TryLockError::WouldBlock) if tries < 50 => {
                    tries += 1;
                    std::thread::sleep(std::time::Duration::from_millis(20));
                }
                Err(TryLockError::WouldBlock) => break true,
                Err(TryLockError::Error(e)) => return Err(io_err(&path)(e)),
            }
        };
        match busy {
            false => {}
            true => {
                let mut text = String::new();
                let _ = file.read_to_string(&mut text);
                let holder = match serde_json::from_str::<LockHolder>(&text) {
                    Ok(h) => format!(
                        "process {} on host {} (since Unix time {})",
                        h.pid, h.host, h.since_unix_s
                    ),
                    Err(_) => "another process (it has not written its name yet)".into(),
                };
                return Err(BenchError::Locked {
                    dir: dir.to_path_buf(),
                    holder,
                });
            }
        }
        let me = LockHolder {
            pid: std::process::id(),
            host: host_name(),
            since_unix_s: std::time::SystemTime::now()
                .duration_since(std::time::UNIX_EPOCH)
                .map(|d| d.as_secs())
                .unwrap_or(0),
        };
        let text = serde_json::to_string(&me).map_err(|source| BenchError::Json {
            what: path.display().to_string(),
            source,
        })?;
        file.set_len(0)
            .and_then(|()| file.seek(SeekFrom::Start(0)))
            .and_then(|_| file.write_all(text.as_bytes()))
            .and_then(|()| file.flush())
            .map_err(io_err(&path))?;
        Ok(Self {
            dir: dir.to_path_buf(),
            _file: file,
        })
    }

    /// The directory it locks.
    pub fn dir(&self) -> &Path {
        &self.dir
    }
}

/// This machine's host name (`unknown` when it cannot be read).
fn host_name() -> String {
    std::fs::read_to_string("/proc/sys/kernel/hostname")
        .or_else(|_| std::fs::read_to_string("/etc/hostname"))
        .map(|s| s.trim().to_string())
        .ok()
        .filter(|s| !s.is_empty())
        .or_else(|| std::env::var("HOSTNAME").ok())
        .unwrap_or_else(|| "unknown".into())
}
