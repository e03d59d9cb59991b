//! The paper's figures: Fig. 5 (learning curves, learner rows × sizes, with and without TAG), Fig. 6 (Table II
//! methods per size) and Fig. 7 (Table IV methods per delayed MuJoCo robot), and the README's crop of Fig. 5.

use std::path::Path;

use plotters::prelude::*;

use super::{
    COLORS, HEADING_PX, Series, Unrun, any_band, any_curve, atomic_png, curve, heading,
    hidden_under, legend, not_drawn, panel, panels_of, paper_final, plot_err, register_font,
    unfinished_core_hours,
};
use crate::error::Result;
use crate::method::{Learner, Method};
use crate::paper::PaperTable;
use crate::pool::CellOutcome;

/// The rows of Fig. 5: the paper's base learners.
const FIG5_LEARNERS: [Learner; 4] = [
    Learner::of("vpg"),
    Learner::of("ppo"),
    Learner::of("ddpg"),
    Learner::of("sac"),
];

/// The methods of Figs. 6 and 7: Tables II and IV's columns.
const FIG6_METHODS: [Method; 5] = [
    Method::Plain(Learner::of("sac")),
    Method::Plain(Learner::of("sacfd")),
    Method::Plain(Learner::of("gail-sac")),
    Method::Plain(Learner::of("vail-sac")),
    Method::Tag(Learner::of("sac")),
];

/// Fig. 5: rows VPG, PPO, DDPG, SAC; columns the sizes of the run; in each panel the learner with and without
/// TAG (mean over seeds, window 3), with `paper`'s (Table I's) final means dashed.
pub fn fig5(
    path: &Path,
    cells: &[CellOutcome],
    out: &Path,
    paper: Option<&PaperTable>,
    unrun: &Unrun,
) -> Result<()> {
    atomic_png(path, |tmp| fig5_into(tmp, path, cells, out, paper, unrun))
}

fn fig5_into(
    path: &Path,
    named: &Path,
    cells: &[CellOutcome],
    out: &Path,
    paper: Option<&PaperTable>,
    unrun: &Unrun,
) -> Result<()> {
    register_font()?;
    let panels = panels_of(cells);
    let cols = panels.len();
    let rows = FIG5_LEARNERS.len();
    let (pw, ph) = FIG5_PANEL;
    let root = BitMapBackend::new(
        path,
        ((pw * cols as u32).max(1100), ph * rows as u32 + HEADING_PX),
    )
    .into_drawing_area();
    let err = plot_err(named);
    root.fill(&WHITE).map_err(|e| err(e.to_string()))?;
    let (top, body) = root.split_vertically(HEADING_PX);
    let areas = body.split_evenly((rows, cols));
    let mut all = Vec::new();
    let mut hidden = vec![Vec::new(); 2];
    for (r, l) in FIG5_LEARNERS.iter().enumerate() {
        let methods = [Method::Plain(*l), Method::Tag(*l)];
        for (c, (row, title)) in panels.iter().enumerate() {
            let series = methods
                .iter()
                .enumerate()
                .map(|(k, m)| {
                    Ok(Series {
                        color: COLORS[k],
                        data: curve(cells, out, *m, row)?,
                        paper_final: paper_final(paper, m, row),
                    })
                })
                .collect::<Result<Vec<_>>>()?;
            let note = not_drawn(cells, &methods, row, unrun);
            let letter = (b'a' + r as u8) as char;
            let label = format!("({letter}{})", c + 1);
            for (k, under) in hidden_under(&series).into_iter().enumerate() {
                if let Some(j) = under {
                    hidden[k].push((label.clone(), j));
                }
            }
            panel(
                &areas[r * cols + c],
                &format!("{label} {} {title}", l.name()),
                &series,
                &note,
            )
            .map_err(&err)?;
            all.extend(series);
        }
    }
    let names = ["the learner alone".to_string(), "with TAG".to_string()];
    heading(
        &top,
        "Fig. 5: test return per epoch, each learner alone and with TAG (ours beside the paper's finals)",
        &legend(&names, &COLORS[..2], &hidden),
        any_curve(&all),
        any_band(&all),
        unfinished_core_hours(cells, unrun),
    )
    .map_err(&err)?;
    root.present().map_err(|e| err(e.to_string()))?;
    Ok(())
}

/// Fig. 5's panel geometry: width and height of one panel, in pixels.
const FIG5_PANEL: (u32, u32) = (380, 270);

/// A readable part of a drawn Fig. 5 (`fig`): its heading (title and legend) over the first `panels` panels of
/// the `learner` row (`"sac"`: the row of TAG-SAC and SAC), at full size, written to `dst` as PNG. The README shows
/// it, linked to the whole figure, which is too wide to read at a page's width.
pub fn fig5_crop(fig: &Path, dst: &Path, learner: &str, panels: u32) -> Result<()> {
    let err = plot_err(fig);
    let row = FIG5_LEARNERS
        .iter()
        .position(|l| l.id() == learner)
        .ok_or_else(|| {
            let ids: Vec<&str> = FIG5_LEARNERS.iter().map(|l| l.id()).collect();
            err(format!(
                "{learner}: not a row of Fig. 5 ({})",
                ids.join(", ")
            ))
        })? as u32;
    let img = image::open(fig).map_err(|e| err(e.to_string()))?.to_rgb8();
    let (pw, ph) = FIG5_PANEL;
    let (w, h) = (pw * panels, HEADING_PX + ph);
    let top = HEADING_PX + row * ph;
    if w > img.width() || top + ph > img.height() {
        return Err(err(format!(
            "{}x{} px is smaller than a Fig. 5 with {panels} panels in the {learner} row: draw it again",
            img.width(),
            img.height()
        )));
    }
    let mut out = image::RgbImage::new(w, h);
    image::imageops::replace(
        &mut out,
        &image::imageops::crop_imm(&img, 0, 0, w, HEADING_PX).to_image(),
        0,
        0,
    );
    let panel_row = image::imageops::crop_imm(&img, 0, top, w, ph).to_image();
    image::imageops::replace(&mut out, &panel_row, 0, i64::from(HEADING_PX));
    atomic_png(dst, |tmp| {
        out.save_with_format(tmp, image::ImageFormat::Png)
            .map_err(|e| plot_err(dst)(e.to_string()))
    })
}

const FIG6_TITLE: &str =
    "Fig. 6: TAG-SAC and the Table II methods on sparse-reach (ours beside the paper's finals)";
const FIG7_TITLE: &str =
    "Fig. 7: TAG-SAC and the Table IV methods on delayed MuJoCo (ours beside the paper's finals)";

/// Fig. 6: one panel per size, TAG-SAC and the Table II methods of the run (mean over seeds, window 3), with
/// `paper`'s (Table II's) final means dashed.
pub fn fig6(
    path: &Path,
    cells: &[CellOutcome],
    out: &Path,
    paper: Option<&PaperTable>,
    unrun: &Unrun,
) -> Result<()> {
    methods_figure(path, cells, out, paper, unrun, FIG6_TITLE)
}

/// Fig. 7: one panel per delayed MuJoCo robot, TAG-SAC and the Table IV methods of the run (mean over seeds,
/// window 3; the paper smooths "with a sliding window" of unstated length), with Table IV's finals dashed.
pub fn fig7(
    path: &Path,
    cells: &[CellOutcome],
    out: &Path,
    paper: Option<&PaperTable>,
    unrun: &Unrun,
) -> Result<()> {
    methods_figure(path, cells, out, paper, unrun, FIG7_TITLE)
}

/// One panel per row of the cells, each with the curves of SAC, the learning-from-demonstration baselines and
/// TAG-SAC (Figs. 6 and 7 share this layout).
fn methods_figure(
    path: &Path,
    cells: &[CellOutcome],
    out: &Path,
    paper: Option<&PaperTable>,
    unrun: &Unrun,
    title: &str,
) -> Result<()> {
    atomic_png(path, |tmp| {
        methods_figure_into(tmp, path, cells, out, paper, unrun, title)
    })
}

fn methods_figure_into(
    path: &Path,
    named: &Path,
    cells: &[CellOutcome],
    out: &Path,
    paper: Option<&PaperTable>,
    unrun: &Unrun,
    title: &str,
) -> Result<()> {
    register_font()?;
    let panels = panels_of(cells);
    let cols = panels.len();
    let (pw, ph) = (380u32, 300u32);
    let root = BitMapBackend::new(path, ((pw * cols as u32).max(1100), ph + HEADING_PX))
        .into_drawing_area();
    let err = plot_err(named);
    root.fill(&WHITE).map_err(|e| err(e.to_string()))?;
    let (top, body) = root.split_vertically(HEADING_PX);
    let methods = FIG6_METHODS;
    let areas = body.split_evenly((1, cols));
    let mut all = Vec::new();
    let mut hidden = vec![Vec::new(); methods.len()];
    for (c, (row, panel_title)) in panels.iter().enumerate() {
        let mut series = Vec::new();
        let mut missing = Vec::new();
        for (k, m) in methods.iter().enumerate() {
            let data = curve(cells, out, *m, row)?;
            if data.is_none() {
                missing.push(*m);
            }
            series.push(Series {
                color: COLORS[k],
                data,
                paper_final: paper_final(paper, m, row),
            });
        }
        // Why the methods without a curve have none (all of them: the panel says so in its body).
        let note = if missing.is_empty() {
            String::new()
        } else if missing.len() == methods.len() {
            not_drawn(cells, &methods, row, unrun)
        } else {
            let names: Vec<String> = missing.iter().map(|m| m.name()).collect();
            format!(
                "{}: {}",
                names.join(", "),
                not_drawn(cells, &missing, row, unrun)
            )
        };
        let label = format!("({})", (b'a' + c as u8) as char);
        for (k, under) in hidden_under(&series).into_iter().enumerate() {
            if let Some(j) = under {
                hidden[k].push((label.clone(), j));
            }
        }
        panel(&areas[c], &format!("{label} {panel_title}"), &series, &note).map_err(&err)?;
        all.extend(series);
    }
    let names: Vec<String> = methods.iter().map(|m| m.name()).collect();
    heading(
        &top,
        title,
        &legend(&names, &COLORS[..methods.len()], &hidden),
        any_curve(&all),
        any_band(&all),
        unfinished_core_hours(cells, unrun),
    )
    .map_err(&err)?;
    root.present().map_err(|e| err(e.to_string()))?;
    Ok(())
}
