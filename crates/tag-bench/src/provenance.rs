//! Where a run was made: the commit (and, for a working tree with uncommitted changes, a digest of the
//! changes), the CPU and its SIMD level (gemm and faer pick their kernels by it, and AVX-512 and AVX2 kernels
//! round differently), the compiler, and the digest of `Cargo.lock`. Each cell's `summary.json` records the
//! machine it ran on; the run's README lists them.

use std::path::Path;

use serde::{Deserialize, Serialize};

/// The commit of the checkout at `root`: `HEAD` when the tracked files are as committed, else
/// `<HEAD>-dirty-<first 12 hex digits of the SHA-256 of git diff HEAD>`, so that two runs of the same
/// uncommitted change name the same state and runs of different changes do not. `unknown` outside a git
/// checkout.
pub fn git_commit(root: &Path) -> String {
    let run = |args: &[&str]| {
        std::process::Command::new("git")
            .arg("-C")
            .arg(root)
            .args(args)
            .output()
            .ok()
            .filter(|o| o.status.success())
    };
    let Some(out) = run(&["rev-parse", "HEAD"]) else {
        return "unknown".into();
    };
    let head = String::from_utf8_lossy(&out.stdout).trim().to_string();
    match run(&["diff", "HEAD", "--no-ext-diff", "--binary"]) {
        Some(d) if d.stdout.is_empty() => head,
        Some(d) => format!("{head}-dirty-{}", &tag_io::sha256_hex(&d.stdout)[..12]),
        None => format!("{head}-dirty"),
    }
}

/// Whether `commit` (of [`git_commit`]) names uncommitted changes.
pub fn is_dirty(commit: &str) -> bool {
    commit.contains("-dirty")
}

/// The machine and toolchain a cell ran on.
#[derive(Clone, Debug, PartialEq, Eq, PartialOrd, Ord, Serialize, Deserialize)]
pub struct Machine {
    /// The CPU's model name (`/proc/cpuinfo`), `unknown` elsewhere.
    pub cpu: String,
    /// The widest SIMD level the matmul kernels dispatch to on it: `avx512f`, `avx2` or `baseline`.
    pub simd: String,
    /// `rustc --version` of the build.
    pub rustc: String,
    /// SHA-256 of the workspace's `Cargo.lock` (the exact dependency versions); `unknown` when unreadable.
    pub cargo_lock_sha256: String,
}

impl Machine {
    /// This machine, with the `Cargo.lock` of the workspace at `root`.
    pub fn here(root: &Path) -> Self {
        let cpu = std::fs::read_to_string("/proc/cpuinfo")
            .ok()
            .and_then(|t| {
                t.lines()
                    .find(|l| l.starts_with("model name"))
                    .and_then(|l| l.split_once(':'))
                    .map(|(_, v)| v.trim().to_string())
            })
            .unwrap_or_else(|| "unknown".into());
        Self {
            cpu,
            simd: simd_level().into(),
            rustc: env!("TAG_RUSTC_VERSION").into(),
            cargo_lock_sha256: std::fs::read(root.join("Cargo.lock"))
                .map(|b| tag_io::sha256_hex(&b))
                .unwrap_or_else(|_| "unknown".into()),
        }
    }

    /// One line for a README: `AMD EPYC (avx2), rustc 1.95.0 (…), Cargo.lock 1a2b3c4d5e6f`.
    pub fn describe(&self) -> String {
        format!(
            "{} ({}), {}, Cargo.lock {}",
            self.cpu,
            self.simd,
            self.rustc,
            &self.cargo_lock_sha256[..self.cargo_lock_sha256.len().min(12)]
        )
    }
}

fn simd_level() -> &'static str {
    #[cfg(target_arch = "x86_64")]
    {
        if std::arch::is_x86_feature_detected!("avx512f") {
            return "avx512f";
        }
        if std::arch::is_x86_feature_detected!("avx2") {
            return "avx2";
        }
    }
    "baseline"
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn this_machine_is_described() {
        let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
        let m = Machine::here(&root);
        assert!(m.rustc.starts_with("rustc "), "{m:?}");
        assert_eq!(m.cargo_lock_sha256.len(), 64, "{m:?}");
        assert!(["avx512f", "avx2", "baseline"].contains(&m.simd.as_str()));
        assert!(m.describe().contains(&m.cpu));
        let c = git_commit(&root);
        assert!(c == "unknown" || c.len() >= 40, "{c}");
        assert_eq!(is_dirty(&c), c.contains("-dirty-"));
    }
}
