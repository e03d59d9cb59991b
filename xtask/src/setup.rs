//! `cargo xtask setup`: fetches what the `mujoco` feature of `tag-envs` needs, under the workspace's `target/`.
//!
//! - `mujoco==3.17.0` wheel from PyPI → `target/mujoco-3.17.0/lib/libmujoco.so.3.17.0` (+ `libmujoco.so`
//!   link), the library `mujoco-rs 7.0.0+mj-3.17.0` links against;
//! - `gymnasium==1.4.0` wheel → `target/gymnasium-1.4.0/assets/*.xml`, the Hopper, Walker2d and HalfCheetah
//!   MJCF files of Gymnasium's v5 environments.
//!
//! Both are fetched with `python3 -m pip download --no-deps` (pinned versions, pinned wheel tags and SHA-256)
//! and unpacked with Python's `zipfile`. Idempotent: a step whose stamp file exists is skipped. The paths
//! are those `.cargo/config.toml` `[env]` points `MUJOCO_DYNAMIC_LINK_DIR` and `TAG_ENVS_MUJOCO_ASSETS` at.

use std::path::{Path, PathBuf};
use std::process::Command;

use anyhow::{Context, Result, bail};

/// Pinned MuJoCo version (must match `mujoco-rs`'s `+mj-` build tag).
pub const MUJOCO_VERSION: &str = "3.17.0";
/// Pinned Gymnasium version (model files of the v5 environments).
pub const GYMNASIUM_VERSION: &str = "1.4.0";

/// One wheel to fetch: a pip requirement, the wheel's file name, its SHA-256, extra pip arguments.
struct Wheel {
    requirement: String,
    file: &'static str,
    sha256: &'static str,
    pip_args: &'static [&'static str],
}

fn mujoco_wheel() -> Result<Wheel> {
    if !(cfg!(target_os = "linux") && cfg!(target_arch = "x86_64")) {
        bail!(
            "cargo xtask setup supports Linux x86_64 only (the pinned mujoco wheel); on other platforms install \
             MuJoCo {MUJOCO_VERSION} yourself and set MUJOCO_DYNAMIC_LINK_DIR to its lib/ directory"
        );
    }
    Ok(Wheel {
        requirement: format!("mujoco=={MUJOCO_VERSION}"),
        file: "mujoco-3.17.0-cp311-cp311-manylinux_2_27_x86_64.manylinux_2_28_x86_64.whl",
        sha256: "d66928d86a2d1b601bbaa4dc11db50214d17d5301bb8afd84721313b67ff0874",
        // Ask for the CPython 3.11 wheel whatever the local Python is: libmujoco is the same in every wheel,
        // and one wheel means one checksum.
        pip_args: &[
            "--only-binary=:all:",
            "--platform",
            "manylinux_2_28_x86_64",
            "--python-version",
            "3.11",
            "--implementation",
            "cp",
            "--abi",
            "cp311",
        ],
    })
}

fn gymnasium_wheel() -> Wheel {
    Wheel {
        requirement: format!("gymnasium=={GYMNASIUM_VERSION}"),
        file: "gymnasium-1.4.0-py3-none-any.whl",
        sha256: "1cb947c59e7c72d8eabb2c2274c00cd20948e69f8452a9ef4092223be24fdf0e",
        pip_args: &["--only-binary=:all:"],
    }
}

/// The workspace's own `target/` (not `CARGO_TARGET_DIR`: the paths in `.cargo/config.toml` are fixed).
pub fn target_root() -> PathBuf {
    crate::workspace_root().join("target")
}

/// Directory holding `libmujoco.so`.
pub fn mujoco_lib_dir() -> PathBuf {
    target_root()
        .join(format!("mujoco-{MUJOCO_VERSION}"))
        .join("lib")
}

/// Directory holding the Gymnasium MJCF files.
pub fn assets_dir() -> PathBuf {
    target_root()
        .join(format!("gymnasium-{GYMNASIUM_VERSION}"))
        .join("assets")
}

/// Runs the set-up steps; idempotent.
pub fn run() -> Result<()> {
    let target = target_root();
    let wheels = target.join("wheels");
    let python = python()?;

    // libmujoco
    let lib_dir = mujoco_lib_dir();
    let stamp = lib_dir.join(".tag-setup-complete");
    if stamp.is_file() {
        println!(
            "setup: MuJoCo {MUJOCO_VERSION} already in {}",
            lib_dir.display()
        );
    } else {
        let whl = fetch(&python, &mujoco_wheel()?, &wheels)?;
        std::fs::create_dir_all(&lib_dir)
            .with_context(|| format!("creating {}", lib_dir.display()))?;
        let soname = format!("libmujoco.so.{MUJOCO_VERSION}");
        extract(
            &python,
            &whl,
            &[(format!("mujoco/{soname}"), lib_dir.join(&soname))],
        )?;
        let link = lib_dir.join("libmujoco.so");
        if link.symlink_metadata().is_ok() {
            std::fs::remove_file(&link).with_context(|| format!("removing {}", link.display()))?;
        }
        std::os::unix::fs::symlink(&soname, &link)
            .with_context(|| format!("linking {}", link.display()))?;
        std::fs::write(&stamp, format!("{}\n", mujoco_wheel()?.sha256))?;
        println!(
            "setup: MuJoCo {MUJOCO_VERSION} unpacked into {}",
            lib_dir.display()
        );
    }

    // Gymnasium model files
    let assets = assets_dir();
    let stamp = assets.join(".tag-setup-complete");
    if stamp.is_file() {
        println!(
            "setup: Gymnasium {GYMNASIUM_VERSION} model files already in {}",
            assets.display()
        );
    } else {
        let wheel = gymnasium_wheel();
        let whl = fetch(&python, &wheel, &wheels)?;
        std::fs::create_dir_all(&assets)
            .with_context(|| format!("creating {}", assets.display()))?;
        let members: Vec<(String, PathBuf)> = ["hopper.xml", "walker2d_v5.xml", "half_cheetah.xml"]
            .iter()
            .map(|f| (format!("gymnasium/envs/mujoco/assets/{f}"), assets.join(f)))
            .collect();
        extract(&python, &whl, &members)?;
        std::fs::write(&stamp, format!("{}\n", wheel.sha256))?;
        println!(
            "setup: Gymnasium {GYMNASIUM_VERSION} model files unpacked into {}",
            assets.display()
        );
    }
    Ok(())
}

fn python() -> Result<String> {
    for candidate in ["python3", "python"] {
        let ok = Command::new(candidate)
            .args(["-m", "pip", "--version"])
            .output()
            .map(|o| o.status.success())
            .unwrap_or(false);
        if ok {
            return Ok(candidate.to_string());
        }
    }
    bail!(
        "setup needs Python 3 with pip on the PATH (`python3 -m pip --version` failed); install them and retry"
    )
}

/// Downloads `wheel` into `dir` unless a file with the right checksum is already there; returns its path.
fn fetch(python: &str, wheel: &Wheel, dir: &Path) -> Result<PathBuf> {
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    let path = dir.join(wheel.file);
    if path.is_file() && sha256(python, &path)? == wheel.sha256 {
        return Ok(path);
    }
    println!("setup: downloading {} from PyPI", wheel.requirement);
    let status = Command::new(python)
        .args([
            "-m",
            "pip",
            "download",
            "--no-deps",
            "--disable-pip-version-check",
            "-q",
            "-d",
        ])
        .arg(dir)
        .args(wheel.pip_args)
        .arg(&wheel.requirement)
        .status()
        .with_context(|| format!("could not run `{python} -m pip download`"))?;
    if !status.success() {
        bail!(
            "`{python} -m pip download --no-deps {}` failed ({status}); check network access to PyPI \
             (or a pip index configured in pip.conf) and retry",
            wheel.requirement
        );
    }
    if !path.is_file() {
        bail!(
            "pip did not produce {}; the pinned wheel may have been renamed on PyPI",
            path.display()
        );
    }
    let got = sha256(python, &path)?;
    if got != wheel.sha256 {
        std::fs::remove_file(&path).ok();
        bail!(
            "{} has SHA-256 {got}, expected {}; the download is corrupt or not the pinned wheel (deleted it; retry)",
            path.display(),
            wheel.sha256
        );
    }
    Ok(path)
}

fn sha256(python: &str, path: &Path) -> Result<String> {
    let out = Command::new(python)
        .args([
            "-c",
            "import hashlib,sys;print(hashlib.sha256(open(sys.argv[1],'rb').read()).hexdigest())",
        ])
        .arg(path)
        .output()
        .with_context(|| format!("hashing {}", path.display()))?;
    if !out.status.success() {
        bail!(
            "could not hash {}: {}",
            path.display(),
            String::from_utf8_lossy(&out.stderr)
        );
    }
    Ok(String::from_utf8_lossy(&out.stdout).trim().to_string())
}

/// Extracts zip members to destination files (written to a temporary name, then renamed).
fn extract(python: &str, whl: &Path, members: &[(String, PathBuf)]) -> Result<()> {
    const SCRIPT: &str = r#"
import os, sys, zipfile
z = zipfile.ZipFile(sys.argv[1])
a = sys.argv[2:]
for m, d in zip(a[0::2], a[1::2]):
    t = d + ".part"
    with z.open(m) as s, open(t, "wb") as o:
        o.write(s.read())
    os.chmod(t, 0o755 if ".so" in m else 0o644)
    os.replace(t, d)
"#;
    let mut cmd = Command::new(python);
    cmd.args(["-c", SCRIPT]).arg(whl);
    for (m, d) in members {
        cmd.arg(m).arg(d);
    }
    let out = cmd
        .output()
        .with_context(|| format!("unpacking {}", whl.display()))?;
    if !out.status.success() {
        bail!(
            "could not unpack {}: {}; delete it and retry",
            whl.display(),
            String::from_utf8_lossy(&out.stderr)
        );
    }
    Ok(())
}
