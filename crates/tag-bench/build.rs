//! Two things for the build:
//! * with the `mujoco` feature, an rpath to the `libmujoco` of `cargo xtask setup` in this crate's tests (a
//!   library's build script cannot give one to its dependents' binaries: tag-envs, tag-bench and xtask each set
//!   their own); without the feature, nothing;
//! * the compiler's version for the runs' provenance (`tag_bench::provenance::Machine::rustc`): the same source
//!   gives other numbers under another rustc only by its codegen, and a reader comparing runs needs it.

fn main() {
    println!("cargo::rerun-if-changed=build.rs");
    println!("cargo::rerun-if-env-changed=MUJOCO_DYNAMIC_LINK_DIR");
    println!("cargo::rerun-if-env-changed=RUSTC");
    if std::env::var_os("CARGO_FEATURE_MUJOCO").is_some()
        && let Ok(dir) = std::env::var("MUJOCO_DYNAMIC_LINK_DIR")
    {
        println!("cargo::rustc-link-arg=-Wl,-rpath,{dir}");
    }
    let rustc = std::env::var("RUSTC").unwrap_or_else(|_| "rustc".into());
    let version = std::process::Command::new(rustc)
        .arg("--version")
        .output()
        .ok()
        .filter(|o| o.status.success())
        .map(|o| String::from_utf8_lossy(&o.stdout).trim().to_string())
        .unwrap_or_else(|| "unknown".into());
    println!("cargo::rustc-env=TAG_RUSTC_VERSION={version}");
}
