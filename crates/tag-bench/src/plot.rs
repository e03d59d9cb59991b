//! Figures as PNG (plotters, bitmap backend, the embedded DejaVu Sans font so that no system font is needed):
//! Fig. 5 (learning curves, learner rows × sizes, with and without TAG), Fig. 6 (Table II methods per size) and
//! Fig. 7 (Table IV methods per delayed MuJoCo robot).

use std::collections::BTreeSet;
use std::path::Path;
use std::sync::Once;

use plotters::prelude::*;

use crate::cell::load_records;
use crate::error::{BenchError, Result};
use crate::pool::{CellOutcome, CellStatus};
use crate::spec::{Learner, Method};
use crate::stats::{self, Interval};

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

/// The learning curve of `algorithm` in `row` ([`crate::grid::CellConfig::row`]) over the epochs every seed has:
/// the mean over seeds and its 95 % bootstrap band, each smoothed with a window of 3. `None` when no seed finished.
pub fn curve(
    cells: &[CellOutcome],
    out: &Path,
    algorithm: &str,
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

fn unavailable(cells: &[CellOutcome], algorithm: &str) -> Option<String> {
    cells.iter().find_map(|o| match &o.status {
        CellStatus::Unavailable(r) if o.cell.config.algorithm == algorithm => Some(r.clone()),
        _ => None,
    })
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

/// A named, coloured curve (or none, when nothing finished).
type Series = (String, RGBColor, Option<Vec<CurvePoint>>);

/// Draws one panel with the given series; a panel with no data says why.
fn panel<DB: DrawingBackend>(
    area: &DrawingArea<DB, plotters::coord::Shift>,
    title: &str,
    series: &[Series],
    note: &str,
) -> std::result::Result<(), String> {
    // Every value drawn, band edges included, so that the axes hold the bands.
    let pts: Vec<(f64, f64)> = series
        .iter()
        .filter_map(|s| s.2.as_ref())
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
        return Ok(());
    }
    let x_max = pts.iter().map(|p| p.0).fold(1.0, f64::max);
    let (mut y_min, mut y_max) = pts
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), p| {
            (a.min(p.1), b.max(p.1))
        });
    y_min = y_min.min(0.0) - 5.0;
    y_max = y_max.max(100.0) + 5.0;
    let mut chart = ChartBuilder::on(area)
        .caption(title, (FAMILY, 15))
        .margin(8)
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
    for (_, color, data) in series {
        if let Some(d) = data.as_ref().filter(|d| d.iter().all(|p| p.band.is_some())) {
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
                    color.mix(0.18).filled(),
                )))
                .map_err(|e| e.to_string())?;
        }
    }
    for (name, color, data) in series {
        if let Some(d) = data {
            let c = *color;
            chart
                .draw_series(LineSeries::new(
                    d.iter().map(|p| (p.env_steps, p.mean)),
                    c.stroke_width(2),
                ))
                .map_err(|e| e.to_string())?
                .label(name.clone())
                .legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 18, y)], c.stroke_width(2))
                });
        }
    }
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::LowerRight)
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .label_font((FAMILY, 11))
        .draw()
        .map_err(|e| e.to_string())?;
    if !note.is_empty() {
        let small = TextStyle::from((FAMILY, 10).into_font()).color(&RGBColor(120, 120, 120));
        area.draw_text(note, &small, (50, 26))
            .map_err(|e| e.to_string())?;
    }
    Ok(())
}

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

/// The rows of Fig. 5 (the paper's base learners), by registry id.
const FIG5_LEARNERS: [&str; 4] = ["vpg", "ppo", "ddpg", "sac"];

/// The methods of Figs. 6 and 7 (Tables II and IV's columns), by algorithm id.
const FIG6_METHODS: [&str; 5] = ["sac", "sacfd", "gail-sac", "vail-sac", "tag-sac"];

/// Fig. 5: rows VPG, PPO, DDPG, SAC; columns the sizes of the run; in each panel the learner with and without
/// TAG (mean over seeds, window 3).
pub fn fig5(path: &Path, cells: &[CellOutcome], out: &Path) -> Result<()> {
    atomic_png(path, |tmp| fig5_into(tmp, path, cells, out))
}

/// Draws into `<name>.tmp.png` beside `path` (plotters picks the format by the extension) and renames it over
/// `path` once whole, so that a full disk or a kill leaves the old figure, never part of a new one; the
/// temporary file goes on an error.
fn atomic_png(path: &Path, draw: impl FnOnce(&Path) -> Result<()>) -> Result<()> {
    let tmp = path.with_extension("tmp.png");
    let drawn = draw(&tmp)
        .and_then(|()| tag_io::finish_atomic(&tmp, path).map_err(crate::error::io_err(path)));
    if drawn.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    drawn
}

fn fig5_into(path: &Path, named: &Path, cells: &[CellOutcome], out: &Path) -> Result<()> {
    register_font()?;
    let panels = rows(cells);
    let cols = panels.len().max(1);
    let rows = FIG5_LEARNERS.len();
    let (pw, ph) = (380u32, 270u32);
    let root = BitMapBackend::new(path, ((pw * cols as u32).max(900), ph * rows as u32 + 40))
        .into_drawing_area();
    let err = plot_err(named);
    root.fill(&WHITE).map_err(|e| err(e.to_string()))?;
    let (top, body) = root.split_vertically(40);
    top.draw_text(
        "Fig. 5: mean test return per epoch, with and without TAG (ours; mean over seeds, shaded: 95 % CI; window 3)",
        &TextStyle::from((FAMILY, 18).into_font()).color(&BLACK),
        (10, 10),
    )
    .map_err(|e| err(e.to_string()))?;
    let areas = body.split_evenly((rows, cols));
    for (r, l) in FIG5_LEARNERS.iter().enumerate() {
        let l =
            &Learner::parse(l).ok_or_else(|| err(format!("{l} is not in the learner registry")))?;
        for (c, (row, title)) in panels.iter().enumerate() {
            let plain = Method::Plain(*l).id();
            let tag = Method::Tag(*l).id();
            let series = vec![
                (
                    l.name().to_string(),
                    COLORS[0],
                    curve(cells, out, &plain, row)?,
                ),
                (
                    format!("TAG-{}", l.name()),
                    COLORS[1],
                    curve(cells, out, &tag, row)?,
                ),
            ];
            let note = unavailable(cells, &plain)
                .or_else(|| unavailable(cells, &tag))
                .map(|r| format!("not available: {r}"))
                .unwrap_or_default();
            let letter = (b'a' + r as u8) as char;
            panel(
                &areas[r * cols + c],
                &format!("({letter}{}) {} {title}", c + 1, l.name()),
                &series,
                &note,
            )
            .map_err(&err)?;
        }
    }
    root.present().map_err(|e| err(e.to_string()))?;
    Ok(())
}

/// Fig. 6: one panel per size, TAG-SAC and the Table II methods of the run (mean over seeds, window 3).
pub fn fig6(path: &Path, cells: &[CellOutcome], out: &Path) -> Result<()> {
    methods_figure(
        path,
        cells,
        out,
        "Fig. 6: TAG-SAC vs the Table II methods (ours; mean over seeds, shaded: 95 % CI; window 3)",
    )
}

/// Fig. 7: one panel per delayed MuJoCo robot, TAG-SAC and the Table IV methods of the run (mean over seeds,
/// window 3; the paper smooths "with a sliding window" of unstated length).
pub fn fig7(path: &Path, cells: &[CellOutcome], out: &Path) -> Result<()> {
    methods_figure(
        path,
        cells,
        out,
        "Fig. 7: TAG-SAC vs the Table IV methods, delayed MuJoCo (ours; shaded: 95 % CI over seeds)",
    )
}

/// One panel per row of the cells, each with the curves of SAC, the learning-from-demonstration baselines and
/// TAG-SAC (Figs. 6 and 7 share this layout).
fn methods_figure(path: &Path, cells: &[CellOutcome], out: &Path, heading: &str) -> Result<()> {
    atomic_png(path, |tmp| {
        methods_figure_into(tmp, path, cells, out, heading)
    })
}

fn methods_figure_into(
    path: &Path,
    named: &Path,
    cells: &[CellOutcome],
    out: &Path,
    heading: &str,
) -> Result<()> {
    register_font()?;
    let panels = rows(cells);
    let cols = panels.len().max(1);
    let (pw, ph) = (380u32, 300u32);
    let root = BitMapBackend::new(path, ((pw * cols as u32).max(900), ph + 40)).into_drawing_area();
    let err = plot_err(named);
    root.fill(&WHITE).map_err(|e| err(e.to_string()))?;
    let (top, body) = root.split_vertically(40);
    top.draw_text(
        heading,
        &TextStyle::from((FAMILY, 18).into_font()).color(&BLACK),
        (10, 10),
    )
    .map_err(|e| err(e.to_string()))?;
    let methods = FIG6_METHODS
        .iter()
        .map(|id| Method::parse(id))
        .collect::<Result<Vec<_>>>()?;
    let areas = body.split_evenly((1, cols));
    for (c, (row, title)) in panels.iter().enumerate() {
        let mut series = Vec::new();
        let mut missing = Vec::new();
        for (k, m) in methods.iter().enumerate() {
            let d = curve(cells, out, &m.id(), row)?;
            if d.is_none() && unavailable(cells, &m.id()).is_some() {
                missing.push(m.name());
            }
            series.push((m.name(), COLORS[k], d));
        }
        let note = if missing.is_empty() {
            String::new()
        } else {
            format!("not available: {}", missing.join(", "))
        };
        let letter = (b'a' + c as u8) as char;
        panel(&areas[c], &format!("({letter}) {title}"), &series, &note).map_err(&err)?;
    }
    root.present().map_err(|e| err(e.to_string()))?;
    Ok(())
}
