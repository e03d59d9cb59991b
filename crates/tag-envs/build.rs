//! With the `mujoco` feature, embeds an rpath to the `libmujoco` that `cargo xtask setup` unpacked, so that
//! this crate's tests, benches and examples run without `LD_LIBRARY_PATH`. Without the feature: nothing.

fn main() {
    println!("cargo::rerun-if-changed=build.rs");
    println!("cargo::rerun-if-env-changed=MUJOCO_DYNAMIC_LINK_DIR");
    if std::env::var_os("CARGO_FEATURE_MUJOCO").is_none() {
        return;
    }
    match std::env::var("MUJOCO_DYNAMIC_LINK_DIR") {
        Ok(dir) => {
            println!("cargo::rustc-link-arg=-Wl,-rpath,{dir}");
        }
        Err(_) => println!(
            "cargo::warning=MUJOCO_DYNAMIC_LINK_DIR is not set; run `cargo xtask setup` and build from the workspace \
             (its .cargo/config.toml sets it)"
        ),
    }
}
