//! With the `mujoco` feature, embeds an rpath to the `libmujoco` of `cargo xtask setup` in this crate's tests
//! (a library's build script cannot give one to its dependents' binaries: tag-envs, tag-bench and xtask each
//! set their own). Without the feature: nothing.

fn main() {
    println!("cargo::rerun-if-changed=build.rs");
    println!("cargo::rerun-if-env-changed=MUJOCO_DYNAMIC_LINK_DIR");
    if std::env::var_os("CARGO_FEATURE_MUJOCO").is_some()
        && let Ok(dir) = std::env::var("MUJOCO_DYNAMIC_LINK_DIR")
    {
        println!("cargo::rustc-link-arg=-Wl,-rpath,{dir}");
    }
}
