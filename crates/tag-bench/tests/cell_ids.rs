//! Every cell id of every committed grid, pinned: the tables × presets, each reading and the fixed-target env.
//! A change to how a cell's config is typed, built or serialised must leave these ids as they are, or every
//! results directory (and every committed run) stops being reused. Regenerate the pinned list only for a
//! change that means to move the ids (then migrate the results: `cargo xtask migrate-results`), with
//! `TAG_BLESS_CELL_IDS=1 cargo test -p tag-bench --test cell_ids`.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use tag_bench::{ExperimentSpec, GridOverrides, expand};

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

/// One line per grid: its cell count and the SHA-256 of its cells' ids and labels in order (a grid that is
/// refused says so).
fn all_ids() -> String {
    let root = root();
    let mut readings: Vec<String> = std::fs::read_dir(root.join("data/readings"))
        .unwrap()
        .map(|e| {
            let p = e.unwrap().path();
            p.file_stem().unwrap().to_string_lossy().into_owned()
        })
        .collect();
    readings.sort();
    let mut grids: Vec<(String, GridOverrides)> = vec![
        ("default".into(), GridOverrides::default()),
        (
            "sparse-reach-fixed".into(),
            GridOverrides {
                env: Some("sparse-reach-fixed".into()),
                ..GridOverrides::default()
            },
        ),
    ];
    for r in readings {
        grids.push((
            format!("reading {r}"),
            GridOverrides {
                reading: Some(r),
                ..GridOverrides::default()
            },
        ));
    }
    let mut out = String::new();
    for table in 1..=4 {
        let spec = ExperimentSpec::load(&root.join(format!("data/experiments/table-{table}.toml")))
            .unwrap();
        for preset in ["smoke", "ci", "quick", "standard", "paper"] {
            for (name, over) in &grids {
                match expand(&spec, preset, over, &root) {
                    Ok(cells) => {
                        let mut list = String::new();
                        for c in &cells {
                            writeln!(list, "{} {}", c.id, c.label()).unwrap();
                        }
                        let digest = tag_io::sha256_hex(list.as_bytes());
                        writeln!(
                            out,
                            "table-{table} {preset} {name}: {} cells {}",
                            cells.len(),
                            &digest[..16]
                        )
                        .unwrap();
                    }
                    Err(_) => writeln!(out, "table-{table} {preset} {name}: refused").unwrap(),
                }
            }
        }
    }
    out
}

#[test]
fn every_committed_grid_keeps_its_cell_ids() {
    let pinned = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/cell-ids.txt");
    let now = all_ids();
    if std::env::var_os("TAG_BLESS_CELL_IDS").is_some() {
        std::fs::write(&pinned, &now).unwrap();
    }
    let want = std::fs::read_to_string(&pinned).unwrap();
    assert!(!now.contains(": 0 cells"), "an empty grid:\n{now}");
    for (i, (a, b)) in now.lines().zip(want.lines()).enumerate() {
        assert_eq!(a, b, "line {} of {} differs", i + 1, pinned.display());
    }
    assert_eq!(now.lines().count(), want.lines().count(), "number of lines");
}
