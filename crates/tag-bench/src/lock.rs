//! Who may write a results directory: a local run alone, or many cluster tasks at once, never both.
//!
//! A local run holds an exclusive lock on `<out>/.lock` for its whole run; a cluster array task holds a shared
//! lock on it (tasks run side by side) and an exclusive lock on its cell (`<out>/tasks/<id>.lock`), so that one
//! cell never runs twice at once. The locks are the operating system's (`File::try_lock`, `flock` on Unix), so
//! they die with their holder: a run killed with SIGKILL leaves the file behind but not the lock, and the next
//! run takes it (a stale lock needs no cleaning). The exclusive holder writes its PID, host and start time into
//! the file, so that a refused run can say who holds it.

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
    /// Takes the exclusive lock on `dir` (created when missing), or fails at once naming the holder.
    pub fn acquire(dir: &Path) -> Result<Self> {
        std::fs::create_dir_all(dir).map_err(io_err(dir))?;
        let path = dir.join(LOCK_FILE);
        let mut file = open_lock_file(&path)?;
        if !try_lock(&file, &path, Mode::Exclusive, BRIEF_HOLD)? {
            let mut text = String::new();
            let _ = file.read_to_string(&mut text);
            let holder = match serde_json::from_str::<LockHolder>(&text) {
                Ok(h) => format!(
                    "process {} on host {} (since Unix time {}), or cluster tasks running its cells \
                     (`reproduce-table --status` lists them)",
                    h.pid, h.host, h.since_unix_s
                ),
                Err(_) => {
                    "another process: a run that has not written its name yet, or cluster tasks \
                           running its cells (`reproduce-table --status` lists them)"
                        .into()
                }
            };
            return Err(BenchError::Locked {
                dir: dir.to_path_buf(),
                holder,
            });
        }
        let me = LockHolder {
            pid: std::process::id(),
            host: host_name(),
            since_unix_s: unix_now(),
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

    /// Takes a shared lock on `dir`, as a cluster task does: other tasks may hold it too, a local run may not.
    /// Waits up to `wait` (at least a second) for an exclusive holder to let go (the submitting command holds it
    /// for a moment).
    pub fn acquire_shared(dir: &Path, wait: std::time::Duration) -> Result<Self> {
        std::fs::create_dir_all(dir).map_err(io_err(dir))?;
        let path = dir.join(LOCK_FILE);
        let file = open_lock_file(&path)?;
        // Never less than a brief hold: a lock just released may still be lent to a forked child.
        if !try_lock(&file, &path, Mode::Shared, wait.max(BRIEF_HOLD))? {
            return Err(BenchError::Locked {
                dir: dir.to_path_buf(),
                holder: "a local run (it holds the directory alone; wait for it, or stop it, then submit \
                         again)"
                    .into(),
            });
        }
        Ok(Self {
            dir: dir.to_path_buf(),
            _file: file,
        })
    }

    /// The directory it locks.
    pub fn dir(&self) -> &Path {
        &self.dir
    }

    /// Refuses work on a results directory other than the one this lock holds.
    pub fn guards(&self, out: &Path) -> Result<()> {
        if self.dir != out {
            return Err(BenchError::Runner(format!(
                "the lock held is on {}, the work is in {}; lock the results directory",
                self.dir.display(),
                out.display()
            )));
        }
        Ok(())
    }
}

/// One cell's lock, held by the task that runs it ([`CellLock::acquire`]).
#[derive(Debug)]
pub struct CellLock {
    _file: File,
}

/// The directory of the cluster tasks' per-cell files (locks, states) inside a results directory.
pub const TASKS_DIR: &str = "tasks";

impl CellLock {
    /// The lock file of cell `id` under `out`.
    pub fn path(out: &Path, id: &str) -> PathBuf {
        out.join(TASKS_DIR).join(format!("{id}.lock"))
    }

    /// Takes the lock of cell `id`, or fails at once: another task is running that cell.
    pub fn acquire(out: &Path, id: &str) -> Result<Self> {
        let path = Self::path(out, id);
        if let Some(d) = path.parent() {
            std::fs::create_dir_all(d).map_err(io_err(d))?;
        }
        let file = open_lock_file(&path)?;
        if !try_lock(&file, &path, Mode::Exclusive, BRIEF_HOLD)? {
            return Err(BenchError::Locked {
                dir: path.clone(),
                holder: format!("another task running cell {id}"),
            });
        }
        Ok(Self { _file: file })
    }

    /// Whether a task holds cell `id`'s lock now (it is running that cell). On a read-only results directory
    /// (`--status` of an archived run) the lock file is opened for reading: flock needs no write access, only
    /// NFS's emulation of it does, and there the read-write open is tried first.
    pub fn is_held(out: &Path, id: &str) -> Result<bool> {
        let path = Self::path(out, id);
        let opened = match OpenOptions::new().read(true).write(true).open(&path) {
            Err(e)
                if matches!(
                    e.kind(),
                    std::io::ErrorKind::PermissionDenied | std::io::ErrorKind::ReadOnlyFilesystem
                ) =>
            {
                OpenOptions::new().read(true).open(&path)
            }
            r => r,
        };
        let file = match opened {
            Ok(f) => f,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(false),
            Err(e) => return Err(io_err(&path)(e)),
        };
        // Taken and dropped at once when free; a tenth of a second of retries rides out a lock lent for a moment
        // to a forked child (see BRIEF_HOLD).
        Ok(!try_lock(
            &file,
            &path,
            Mode::Exclusive,
            std::time::Duration::from_millis(100),
        )?)
    }
}

#[derive(Clone, Copy)]
enum Mode {
    Exclusive,
    Shared,
}

/// How long a busy lock is tried again. A lock just released can stay held for a moment: a process that forks
/// (to run `git`, say) while the lock file is open lends the child its descriptor until the child's exec closes
/// it.
const BRIEF_HOLD: std::time::Duration = std::time::Duration::from_secs(1);

fn open_lock_file(path: &Path) -> Result<File> {
    OpenOptions::new()
        .read(true)
        .write(true)
        .create(true)
        .truncate(false)
        .open(path)
        .map_err(io_err(path))
}

/// Tries to take the lock for up to `wait`; `Ok(false)` when it stays busy.
fn try_lock(file: &File, path: &Path, mode: Mode, wait: std::time::Duration) -> Result<bool> {
    let start = std::time::Instant::now();
    loop {
        let r = match mode {
            Mode::Exclusive => file.try_lock(),
            Mode::Shared => file.try_lock_shared(),
        };
        match r {
            Ok(()) => return Ok(true),
            Err(TryLockError::WouldBlock) if start.elapsed() < wait => {
                std::thread::sleep(std::time::Duration::from_millis(20));
            }
            Err(TryLockError::WouldBlock) => return Ok(false),
            Err(TryLockError::Error(e)) => return Err(io_err(path)(e)),
        }
    }
}

/// Seconds since the Unix epoch (0 when the clock is before it).
pub(crate) fn unix_now() -> u64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_secs())
        .unwrap_or(0)
}

/// This machine's host name (`unknown` when it cannot be read).
pub(crate) fn host_name() -> String {
    std::fs::read_to_string("/proc/sys/kernel/hostname")
        .or_else(|_| std::fs::read_to_string("/etc/hostname"))
        .map(|s| s.trim().to_string())
        .ok()
        .filter(|s| !s.is_empty())
        .or_else(|| std::env::var("HOSTNAME").ok())
        .unwrap_or_else(|| "unknown".into())
}
