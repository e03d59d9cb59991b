//! Embeds an rpath to the `libmujoco` of `cargo xtask setup` in this crate's test binaries whenever the workspace
//! configures its directory (`.cargo/config.toml`): with `--all-features`, tag-bench's `mujoco` feature links
//! libmujoco into them, and a dependency's build script cannot give its dependents' binaries an rpath. A feature
//! of a dependency is not visible here, so the rpath is always set; without MuJoCo it is never used.

fn main() {
    println!("cargo::rerun-if-changed=build.rs");
    println!("cargo::rerun-if-env-changed=MUJOCO_DYNAMIC_LINK_DIR");
    if let Ok(dir) = std::env::var("MUJOCO_DYNAMIC_LINK_DIR") {
        println!("cargo::rustc-link-arg=-Wl,-rpath,{dir}");
    }
}
