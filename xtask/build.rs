//! With the `mujoco` feature, embeds an rpath to the `libmujoco` of `cargo xtask setup` in the xtask binary and
//! in xtask's integration tests, which link tag-bench and so libmujoco (a library's build script cannot give one
//! to its dependents' binaries, so tag-envs's covers only its own tests and benches). Without the feature:
//! nothing.

fn main() {
    println!("cargo::rerun-if-changed=build.rs");
    println!("cargo::rerun-if-env-changed=MUJOCO_DYNAMIC_LINK_DIR");
    if std::env::var_os("CARGO_FEATURE_MUJOCO").is_some()
        && let Ok(dir) = std::env::var("MUJOCO_DYNAMIC_LINK_DIR")
    {
        println!("cargo::rustc-link-arg-bins=-Wl,-rpath,{dir}");
        println!("cargo::rustc-link-arg-tests=-Wl,-rpath,{dir}");
    }
}
