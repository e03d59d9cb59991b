//! `cargo xtask setup`: fetches what optional features need. Nothing is needed yet.

use anyhow::Result;

/// Runs the set-up steps; idempotent.
pub fn run() -> Result<()> {
    println!("setup: nothing to fetch yet");
    Ok(())
}
