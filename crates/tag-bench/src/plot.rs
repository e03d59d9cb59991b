//! Figures as PNG (plotters, bitmap backend, the embedded DejaVu Sans font so that no system font is needed):
//! the learning curves a figure draws from the cells' records, and its parts (panels, heading, legend, the notes
//! on what was not drawn); the paper's figures themselves are in `plot/figures.rs`.

use std::collections::BTreeSet;
use std::path::Path;
use std::sync::Once;

use plotters::prelude::*;

use crate::cell::load_records;
use crate::error::{BenchError, Result};
use crate::method::Method;
use crate::paper::PaperTable;
use crate::pool::{CellOutcome, CellStatus};
use crate::stats::{self, Interval};

mod figures;

pub use figures::{fig5, fig5_crop, fig6, fig7};

/// DejaVu Sans (Bitstream Vera / DejaVu licence, `assets/DejaVuSans-LICENSE.txt`).
static FONT: &[u8] = include_bytes!("../assets/DejaVuSans.ttf");
const FAMILY: &str = "sans-serif";

fn register_font() -> Result<()> {
    static ONCE: Once = Once::new();
    let mut res = Ok(());
    ONCE.call_once(|| {
        res = plotters::style::register_font(FAMILY, FontStyle::Normal, FONT).map_err(|_| {
            BenchError::Plot {
                path: "assets/DejaVuSans.ttf".into(),
                message: "the embedded font did not load".into(),
            }
        });
    });
    res
}

/// Centered moving average with a window of `w` (shrunk at the ends), as the paper's Fig. 6 smoothing.
pub fn smooth(ys: &[f64], w: usize) -> Vec<f64> {
    let h = w / 2;
    (0..ys.len())
        .map(|i| {
            let (a, b) = (i.saturating_sub(h), (i + h + 1).min(ys.len()));
            ys[a..b].iter().sum::<f64>() / (b - a) as f64
        })
        .collect()
}

/// One epoch of a learning curve over seeds.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CurvePoint {
    /// Env steps at the epoch's end.
    pub env_steps: f64,
    /// Mean over seeds of the epoch's mean test return.
    pub mean: f64,
    /// The 95 % bootstrap interval of that mean over seeds ([`stats::CELL_BOOTSTRAP`]); `None` with one
    /// seed.
    pub band: Option<Interval>,
}

/// The learning curve of `algorithm` in `row` ([`crate::cell_config::CellConfig::row`]) over the epochs every seed has:
/// the mean over seeds and its 95 % bootstrap band, each smoothed with a window of 3. `None` when no seed finished.
pub fn curve(
    cells: &[CellOutcome],
    out: &Path,
    algorithm: Method,
    row: &str,
) -> Result<Option<Vec<CurvePoint>>> {
    let mut runs = Vec::new();
    for o in cells {
        if o.cell.config.algorithm == algorithm
            && o.cell.config.row() == row
            && o.status.summary().is_some()
        {
            runs.push(load_records(out, &o.cell.id)?);
        }
    }
    let n = runs.iter().map(Vec::len).min().unwrap_or(0);
    if runs.is_empty() || n == 0 {
        return Ok(None);
    }
    let xs: Vec<f64> = runs[0][..n].iter().map(|r| r.env_steps as f64).collect();
    let per_epoch: Vec<Vec<f64>> = (0..n)
        .map(|e| runs.iter().map(|r| r[e].eval_mean).collect())
        .collect();
    let ys: Vec<f64> = per_epoch
        .iter()
        .map(|v| stats::mean(v).unwrap_or(f64::NAN))
        .collect();
    let bands: Option<Vec<Interval>> = (runs.len() >= 2)
        .then(|| {
            per_epoch
                .iter()
                .map(|v| stats::mean_ci(v, &stats::CELL_BOOTSTRAP))
                .collect()
        })
        .flatten();
    let (lo, hi) = match &bands {
        Some(b) => (
            smooth(&b.iter().map(|i| i.lo).collect::<Vec<_>>(), 3),
            smooth(&b.iter().map(|i| i.hi).collect::<Vec<_>>(), 3),
        ),
        None => (Vec::new(), Vec::new()),
    };
    Ok(Some(
        xs.into_iter()
            .zip(smooth(&ys, 3))
            .enumerate()
            .map(|(i, (env_steps, mean))| CurvePoint {
                env_steps,
                mean,
                band: bands.as_ref().map(|_| Interval {
                    lo: lo[i],
                    hi: hi[i],
                }),
            })
            .collect(),
    ))
}

/// The rows of the cells, one panel each: (row, panel title). Sparse-reach sizes ascending (`L = 10`), then
/// named envs in the order the cells list them (their spec's order: `delayed-hopper`, …).
fn rows(cells: &[CellOutcome]) -> Vec<(String, String)> {
    let mut seen = BTreeSet::new();
    let mut rows: Vec<(u32, String, String)> = Vec::new();
    for o in cells {
        let c = &o.cell.config;
        if seen.insert(c.row()) {
            let title = if c.size == 0 {
                c.env.clone()
            } else {
                format!("L = {}", c.size)
            };
            rows.push((c.size, c.row(), title));
        }
    }
    // Stable: named envs (size 0) keep their order, before any size (a figure has one kind or the other).
    rows.sort_by_key(|r| r.0);
    rows.into_iter()
        .map(|(_, row, title)| (row, title))
        .collect()
}

const COLORS: [RGBColor; 5] = [
    RGBColor(31, 119, 180),
    RGBColor(214, 39, 40),
    RGBColor(44, 160, 44),
    RGBColor(148, 103, 189),
    RGBColor(255, 127, 14),
];

/// What a figure tells a reader about the cells it has no curve of, beyond their status: what running them would
/// cost, and where a committed run draws the same figure.
#[derive(Clone, Debug, Default)]
pub struct Unrun {
    /// Estimated core-seconds of each unfinished cell, by cell id ([`crate::estimate`], from the committed runs'
    /// rates); a cell without an estimate is absent.
    pub estimate_s: std::collections::BTreeMap<String, f64>,
    /// A committed run of this figure to point to (a path relative to the workspace), when this one is not it.
    pub elsewhere: Option<String>,
}

/// One method's curve in a panel, with the paper's final mean for that method and row when the paper gives one.
struct Series {
    color: RGBColor,
    data: Option<Vec<CurvePoint>>,
    paper_final: Option<f64>,
}

/// The paper's final mean of `method` in `row` (its table's cell), if the table has that column and row.
fn paper_final(paper: Option<&PaperTable>, method: &Method, row: &str) -> Option<f64> {
    let p = paper?;
    let col = p.columns.iter().position(|c| c.algorithm == *method)?;
    p.rows.iter().find(|r| r.env == row).map(|r| r.mean[col])
}

/// Why a panel of `methods` in `row` has no curve: a cell this build cannot run, failed or unfinished cells, or
/// none in the run's grid. Empty when a curve was drawn for each.
fn not_drawn(cells: &[CellOutcome], methods: &[Method], row: &str, unrun: &Unrun) -> String {
    let mine: Vec<&CellOutcome> = cells
        .iter()
        .filter(|o| o.cell.config.row() == row && methods.contains(&o.cell.config.algorithm))
        .collect();
    if let Some(r) = mine.iter().find_map(|o| match &o.status {
        CellStatus::Unavailable(r) => Some(r),
        _ => None,
    }) {
        return format!("not available: {r}");
    }
    let count = |f: fn(&CellStatus) -> bool| mine.iter().filter(|o| f(&o.status)).count();
    let failed = count(|s| matches!(s, CellStatus::Failed(_)));
    let unfinished = count(|s| matches!(s, CellStatus::Unfinished(_)));
    if failed > 0 {
        format!("not drawn: {failed} cell(s) failed (run.log says why)")
    } else if unfinished > 0 {
        let cost = unfinished_core_hours(mine.iter().copied(), unrun)
            .map(|h| {
                format!(
                    ", ≈ {} core-hours by the committed runs' rates,",
                    crate::costs::hours(h)
                )
            })
            .unwrap_or_default();
        let elsewhere = unrun
            .elsewhere
            .as_ref()
            .map(|p| format!(" This figure from a committed run: {p}."))
            .unwrap_or_default();
        format!(
            "not run here: {unfinished} cell(s){cost} left for a longer run or a cluster (docs/cluster.md; \
             --collect draws them once done).{elsewhere}"
        )
    } else if mine.is_empty() {
        "not run: this run's grid has no cell of this panel".into()
    } else {
        String::new()
    }
}

/// The estimated core-hours of the unfinished ones among `cells`; `None` when there are none or none has an
/// estimate.
fn unfinished_core_hours<'a>(
    cells: impl IntoIterator<Item = &'a CellOutcome>,
    unrun: &Unrun,
) -> Option<f64> {
    let s: Vec<f64> = cells
        .into_iter()
        .filter(|o| matches!(o.status, CellStatus::Unfinished(_)))
        .filter_map(|o| unrun.estimate_s.get(&o.cell.id).copied())
        .collect();
    (!s.is_empty()).then(|| s.iter().sum::<f64>() / 3600.0)
}

/// For each series of a panel, the later series (drawn over it) whose curve is the same, point for point: that
/// curve hides it, and the legend has to say so (e.g. SAC under TAG-SAC when the teacher never acted).
fn hidden_under(series: &[Series]) -> Vec<Option<usize>> {
    (0..series.len())
        .map(|i| {
            let d = series[i].data.as_ref()?;
            (i + 1..series.len())
                .rev()
                .find(|&j| series[j].data.as_ref() == Some(d))
        })
        .collect()
}

/// The legend's entries: each name, followed where its curve lies under another's by which and in which
/// panels (`hidden[k]`: the (panel, method index) pairs where method `k` is hidden).
fn legend(
    names: &[String],
    colors: &[RGBColor],
    hidden: &[Vec<(String, usize)>],
) -> Vec<(String, RGBColor)> {
    names
        .iter()
        .zip(colors)
        .zip(hidden)
        .map(|((name, color), h)| {
            if h.is_empty() {
                return (name.clone(), *color);
            }
            let mut by: std::collections::BTreeMap<usize, Vec<&str>> = Default::default();
            for (panel, j) in h {
                by.entry(*j).or_default().push(panel);
            }
            let under: Vec<String> = by
                .iter()
                .map(|(j, panels)| format!("under {} in {}", names[*j], panels.join(", ")))
                .collect();
            (format!("{name} ({})", under.join("; ")), *color)
        })
        .collect()
}

/// Draws one panel: each series' band (when it has one: two or more seeds), its mean curve, and the paper's
/// final mean as a dashed line in its colour. A panel with no curve says why (`note`), in the panel.
fn panel<DB: DrawingBackend>(
    area: &DrawingArea<DB, plotters::coord::Shift>,
    title: &str,
    series: &[Series],
    note: &str,
) -> std::result::Result<(), String> {
    // Every value drawn, band edges and the paper's finals included, so that the axes hold them all.
    let pts: Vec<(f64, f64)> = series
        .iter()
        .filter_map(|s| s.data.as_ref())
        .flatten()
        .flat_map(|p| {
            let band = p.band.map(|b| [(p.env_steps, b.lo), (p.env_steps, b.hi)]);
            std::iter::once((p.env_steps, p.mean)).chain(band.into_iter().flatten())
        })
        .collect();
    if pts.is_empty() {
        area.fill(&WHITE).map_err(|e| e.to_string())?;
        let style = TextStyle::from((FAMILY, 15).into_font()).color(&BLACK);
        area.draw_text(title, &style, (10, 10))
            .map_err(|e| e.to_string())?;
        let small = TextStyle::from((FAMILY, 12).into_font()).color(&RGBColor(90, 90, 90));
        let mut y = 40;
        for line in wrap(note, 48) {
            area.draw_text(&line, &small, (10, y))
                .map_err(|e| e.to_string())?;
            y += 16;
        }
        // The paper's values stay on the figure when ours are missing: each final mean as a dashed stroke in
        // its method's colour (the heading's legend names it) and the number.
        let finals: Vec<(RGBColor, f64)> = series
            .iter()
            .filter_map(|s| s.paper_final.map(|v| (s.color, v)))
            .collect();
        if !finals.is_empty() {
            y += 10;
            area.draw_text("the paper's final means:", &small, (10, y))
                .map_err(|e| e.to_string())?;
            y += 18;
            for (color, v) in finals {
                for x in [12, 22, 32] {
                    area.draw(&PathElement::new(
                        vec![(x, y + 6), (x + 6, y + 6)],
                        color.stroke_width(2),
                    ))
                    .map_err(|e| e.to_string())?;
                }
                area.draw_text(&format!("{v:.1}"), &small, (46, y))
                    .map_err(|e| e.to_string())?;
                y += 16;
            }
        }
        return Ok(());
    }
    let finals = series.iter().filter_map(|s| s.paper_final);
    let x_max = pts.iter().map(|p| p.0).fold(1.0, f64::max);
    let (mut y_min, mut y_max) = pts
        .iter()
        .map(|p| p.1)
        .chain(finals)
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), y| {
            (a.min(y), b.max(y))
        });
    y_min = y_min.min(0.0) - 5.0;
    y_max = y_max.max(100.0) + 5.0;
    let mut chart = ChartBuilder::on(area)
        .caption(title, (FAMILY, 15))
        .margin(8)
        // Room for the last x tick's label ("100k") inside the panel.
        .margin_right(26)
        .x_label_area_size(34)
        .y_label_area_size(44)
        .build_cartesian_2d(0.0..x_max, y_min..y_max)
        .map_err(|e| e.to_string())?;
    chart
        .configure_mesh()
        .x_desc("env steps")
        .y_desc("return")
        .x_labels(4)
        .y_labels(5)
        .label_style((FAMILY, 11))
        .axis_desc_style((FAMILY, 12))
        .y_label_formatter(&|y| format!("{y:.0}"))
        .x_label_formatter(&|x| {
            if *x >= 1000.0 {
                format!("{:.0}k", x / 1000.0)
            } else {
                format!("{x:.0}")
            }
        })
        .draw()
        .map_err(|e| e.to_string())?;
    // The bands first, under every line: the upper edge left to right, then the lower edge back.
    for s in series {
        if let Some(d) = s
            .data
            .as_ref()
            .filter(|d| d.iter().all(|p| p.band.is_some()))
        {
            let outline: Vec<(f64, f64)> = d
                .iter()
                .filter_map(|p| p.band.map(|b| (p.env_steps, b.hi)))
                .chain(
                    d.iter()
                        .rev()
                        .filter_map(|p| p.band.map(|b| (p.env_steps, b.lo))),
                )
                .collect();
            chart
                .draw_series(std::iter::once(Polygon::new(
                    outline,
                    s.color.mix(0.18).filled(),
                )))
                .map_err(|e| e.to_string())?;
        }
    }
    for s in series {
        if let Some(y) = s.paper_final {
            chart
                .draw_series(DashedLineSeries::new(
                    [(0.0, y), (x_max, y)],
                    6,
                    4,
                    s.color.stroke_width(1),
                ))
                .map_err(|e| e.to_string())?;
        }
        if let Some(d) = &s.data {
            chart
                .draw_series(LineSeries::new(
                    d.iter().map(|p| (p.env_steps, p.mean)),
                    s.color.stroke_width(2),
                ))
                .map_err(|e| e.to_string())?;
        }
    }
    if !note.is_empty() {
        let small = TextStyle::from((FAMILY, 10).into_font()).color(&RGBColor(120, 120, 120));
        area.draw_text(note, &small, (50, 26))
            .map_err(|e| e.to_string())?;
    }
    Ok(())
}

/// The figure's heading: its title, then one legend for every panel (outside the plot areas, so that no
/// curve is hidden): each method's colour, the paper's finals, and what the shading is.
fn heading<DB: DrawingBackend>(
    area: &DrawingArea<DB, plotters::coord::Shift>,
    title: &str,
    entries: &[(String, RGBColor)],
    drawn: bool,
    banded: bool,
    unrun_hours: Option<f64>,
) -> std::result::Result<(), String> {
    let big = TextStyle::from((FAMILY, 18).into_font()).color(&BLACK);
    area.draw_text(title, &big, (10, 8))
        .map_err(|e| e.to_string())?;
    let small = TextStyle::from((FAMILY, 13).into_font()).color(&BLACK);
    let mut x = 10;
    for (name, color) in entries {
        area.draw(&PathElement::new(
            vec![(x, 44), (x + 22, 44)],
            color.stroke_width(3),
        ))
        .map_err(|e| e.to_string())?;
        area.draw_text(name, &small, (x + 28, 37))
            .map_err(|e| e.to_string())?;
        x += 28 + 8 * name.chars().count() as i32 + 24;
    }
    let how = if !drawn {
        match unrun_hours {
            Some(h) => format!(
                "no curve drawn: not run here (≈ {} core-hours); each panel says why",
                crate::costs::hours(h)
            ),
            None => "no curve drawn: each panel says why and lists the paper's final means".into(),
        }
    } else if banded {
        "solid: ours, mean over seeds (window 3); shaded: 95 % bootstrap interval of that mean; dashed: the paper's final mean".into()
    } else {
        "solid: ours, one seed per curve (window 3; one seed has no interval); dashed: the paper's final mean".into()
    };
    let grey = TextStyle::from((FAMILY, 12).into_font()).color(&RGBColor(90, 90, 90));
    // Beside the legend when it fits, else on a line of its own under it.
    let (w, _) = area.dim_in_pixel();
    let at = if x + 10 + 6 * how.chars().count() as i32 <= w as i32 {
        (x + 10, 38)
    } else {
        (10, 58)
    };
    area.draw_text(&how, &grey, at).map_err(|e| e.to_string())?;
    Ok(())
}

/// Whether any series of the figure has a curve.
fn any_curve<'a>(series: impl IntoIterator<Item = &'a Series>) -> bool {
    series.into_iter().any(|s| s.data.is_some())
}

/// Whether any series of the figure has a band (two or more seeds).
fn any_band<'a>(series: impl IntoIterator<Item = &'a Series>) -> bool {
    series.into_iter().any(|s| {
        s.data
            .as_ref()
            .is_some_and(|d| d.iter().all(|p| p.band.is_some()))
    })
}

const HEADING_PX: u32 = 76;

fn wrap(s: &str, width: usize) -> Vec<String> {
    let mut lines = Vec::new();
    let mut cur = String::new();
    for w in s.split_whitespace() {
        if !cur.is_empty() && cur.len() + w.len() + 1 > width {
            lines.push(std::mem::take(&mut cur));
        }
        if !cur.is_empty() {
            cur.push(' ');
        }
        cur.push_str(w);
    }
    if !cur.is_empty() {
        lines.push(cur);
    }
    lines
}

fn plot_err(path: &Path) -> impl Fn(String) -> BenchError + '_ {
    move |message| BenchError::Plot {
        path: path.to_path_buf(),
        message,
    }
}

/// Draws into `<name>.tmp.png` beside `path` (plotters picks the format by the extension), syncs it, and renames
/// it over `path` (`tag_io::finish_atomic`, which takes a synced file), so that a full disk, a kill or a power cut
/// leaves the old figure, never part of a new one; the temporary file goes on an error.
fn atomic_png(path: &Path, draw: impl FnOnce(&Path) -> Result<()>) -> Result<()> {
    let tmp = path.with_extension("tmp.png");
    let sync = |p: &Path| std::fs::File::open(p).and_then(|f| f.sync_all());
    let drawn = draw(&tmp)
        .and_then(|()| sync(&tmp).map_err(crate::error::io_err(&tmp)))
        .and_then(|()| tag_io::finish_atomic(&tmp, path).map_err(crate::error::io_err(path)));
    if drawn.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    drawn
}

/// The panels of a figure: the rows of its cells, or one panel that says the run has none.
fn panels_of(cells: &[CellOutcome]) -> Vec<(String, String)> {
    let panels = rows(cells);
    if panels.is_empty() {
        vec![(String::new(), "no cells".to_string())]
    } else {
        panels
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn series(ys: Option<&[f64]>) -> Series {
        Series {
            color: BLACK,
            data: ys.map(|ys| {
                ys.iter()
                    .enumerate()
                    .map(|(i, &y)| CurvePoint {
                        env_steps: i as f64,
                        mean: y,
                        band: None,
                    })
                    .collect()
            }),
            paper_final: None,
        }
    }

    #[test]
    fn a_curve_drawn_over_an_identical_one_is_found_and_named_in_the_legend() {
        // SAC, SACfD, GAIL-SAC, TAG-SAC: SAC's curve is TAG-SAC's (the teacher never acted), GAIL-SAC has none.
        let panel = [
            series(Some(&[1.0, 2.0, 3.0])),
            series(Some(&[1.0, 2.0, 3.5])),
            series(None),
            series(Some(&[1.0, 2.0, 3.0])),
        ];
        assert_eq!(hidden_under(&panel), vec![Some(3), None, None, None]);
        let names: Vec<String> = ["SAC", "SACfD", "GAIL-SAC", "TAG-SAC"]
            .map(String::from)
            .to_vec();
        let hidden = vec![vec![("(c)".to_string(), 3)], vec![], vec![], vec![]];
        let entries = legend(&names, &COLORS[..4], &hidden);
        assert_eq!(entries[0].0, "SAC (under TAG-SAC in (c))");
        assert_eq!(entries[1].0, "SACfD");
        // Two panels with the same cover are listed together.
        let hidden = vec![
            vec![("(a)".into(), 3), ("(c)".into(), 3)],
            vec![],
            vec![],
            vec![],
        ];
        assert_eq!(
            legend(&names, &COLORS[..4], &hidden)[0].0,
            "SAC (under TAG-SAC in (a), (c))"
        );
    }
}
