//! The parts of the docs that are made from the committed runs, not written by hand: the presets' costs
//! ([`crate::costs`]) in `docs/results/preset-costs.json` (read by `--help`), the README and
//! `docs/reproduction.md`; and the README's readable crop of the paper run's Fig. 5. [`render`] writes them
//! (`cargo xtask render-docs`), or with `check` only says which are not what the committed runs give today (the
//! tests run it, so a committed run and the docs cannot drift apart).

use std::path::Path;

use crate::costs::{COSTS_FILE, costs_json, markdown, preset_costs, replace_block};
use crate::error::{Result, io_err};

/// The Markdown files that hold the costs table, relative to the workspace.
pub const COST_TABLES: [&str; 2] = ["README.md", "docs/reproduction.md"];

/// The committed Fig. 5 the README shows a part of, and that part (its heading over the SAC row's first three
/// panels, L = 10, 20, 30).
pub const FIG5: &str = "docs/results/paper/fig-5.png";
/// The README's crop of [`FIG5`].
pub const FIG5_CROP: &str = "docs/img/fig-5-sac.png";

/// Renders every generated part of the docs under `root`. With `check`, writes nothing and returns the files
/// that differ from what the committed runs give (empty: all current); else writes them and returns those it
/// changed.
pub fn render(root: &Path, check: bool) -> Result<Vec<String>> {
    let costs = preset_costs(root)?;
    let table = markdown(&costs);
    let mut wanted: Vec<(String, Vec<u8>)> =
        vec![(COSTS_FILE.into(), costs_json(&costs)?.into_bytes())];
    for f in COST_TABLES {
        let path = root.join(f);
        let text = std::fs::read_to_string(&path).map_err(io_err(&path))?;
        wanted.push((f.into(), replace_block(&text, &table, f)?.into_bytes()));
    }
    let crop_tmp = root.join("target").join("fig-5-sac.render.png");
    std::fs::create_dir_all(root.join("target")).map_err(io_err(root.join("target")))?;
    crate::plot::fig5_crop(&root.join(FIG5), &crop_tmp, "sac", 3)?;
    wanted.push((
        FIG5_CROP.into(),
        std::fs::read(&crop_tmp).map_err(io_err(&crop_tmp))?,
    ));
    let _ = std::fs::remove_file(&crop_tmp);
    let mut changed = Vec::new();
    for (f, bytes) in wanted {
        let path = root.join(&f);
        if std::fs::read(&path).ok().as_deref() == Some(&bytes[..]) {
            continue;
        }
        if !check {
            if let Some(dir) = path.parent() {
                std::fs::create_dir_all(dir).map_err(io_err(dir))?;
            }
            tag_io::write_atomic(&path, &bytes).map_err(io_err(&path))?;
        }
        changed.push(f);
    }
    Ok(changed)
}
