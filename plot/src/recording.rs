//! Plots of a recording, in the paper's style (Fig. 13/16/17).
//!
//! - `lhmm.png` (Fig. 13/17, right): three stacked panels over simulated time — the
//!   log-likelihood of each task state, ln P(O₁…O_t, q_t = i) = `log_likelihood` +
//!   ln `state_probs[i]`; the normalised state probabilities; the gesteme layer's output
//!   (gesteme probabilities), the input of the task layer. The true sub-task is shaded in
//!   its state's colour in the top two panels, the true gesteme in the bottom one.
//! - `cusum.png` (Fig. 16, right): the CUSUM statistic g_t, the alarms (dotted red: when
//!   the test triggered) and the true change times (solid green: where the true sub-task
//!   changes).
//! - `tool_path.png`: the tool path (top view) against the reference path of the task the
//!   recording names, deviating ticks in orange.

use crate::figure::{colour, register_font, write_png, PlotError};
use plotters::coord::Shift;
use plotters::prelude::*;
use shm_types::task::TaskDescription;
use std::path::{Path, PathBuf};
use teleop_record::Recording;

/// One stacked panel: title, y label, y range, series, their names, the shaded truth.
type PanelSpec<'a> = (
    &'a str,
    &'a str,
    (f64, f64),
    &'a Vec<Vec<(f64, f64)>>,
    &'a [String],
    &'a [(f64, f64, i64)],
);

/// Pixel size of the stacked figure.
const LHMM_SIZE: (u32, u32) = (1000, 900);
/// Pixel size of the CUSUM figure.
const CUSUM_SIZE: (u32, u32) = (1000, 360);
/// Pixel size of the path figure.
const PATH_SIZE: (u32, u32) = (760, 700);
/// At most this many points per drawn series (a recording has one per tick).
const MAX_POINTS: usize = 1500;

fn draw_err(path: &Path) -> impl Fn(&dyn std::fmt::Display) -> PlotError + '_ {
    move |e| PlotError::Draw {
        path: path.display().to_string(),
        message: e.to_string(),
    }
}

/// Runs of constant value: `(start time, end time, value)`.
fn runs(points: &[(f64, i64)]) -> Vec<(f64, f64, i64)> {
    let mut out: Vec<(f64, f64, i64)> = Vec::new();
    for &(t, v) in points {
        match out.last_mut() {
            Some(last) if last.2 == v => last.1 = t,
            _ => {
                if let Some(last) = out.last_mut() {
                    last.1 = t;
                }
                out.push((t, t, v));
            }
        }
    }
    out
}

/// Draws the recording's plots into `out`; returns the files written.
pub fn plot_recording(
    recording: &Recording,
    task: &TaskDescription,
    out: &Path,
) -> Result<Vec<PathBuf>, PlotError> {
    register_font();
    std::fs::create_dir_all(out).map_err(|source| PlotError::Io {
        path: out.display().to_string(),
        source,
    })?;
    let files = vec![
        out.join("lhmm.png"),
        out.join("cusum.png"),
        out.join("tool_path.png"),
    ];
    lhmm(recording, task, &files[0])?;
    cusum(recording, &files[1])?;
    tool_path(recording, task, &files[2])?;
    Ok(files)
}

fn stride(n: usize) -> usize {
    n.div_ceil(MAX_POINTS).max(1)
}

fn time_range(recording: &Recording) -> (f64, f64) {
    let t0 = recording.states.first().map_or(0.0, |s| s.time);
    let t1 = recording.states.last().map_or(1.0, |s| s.time);
    if t1 > t0 {
        (t0, t1)
    } else {
        (t0, t0 + 1.0)
    }
}

/// Shades spans of `truth` (time, index) in each index's colour over `y0..y1`.
fn shade<DB: DrawingBackend>(
    chart: &mut ChartContext<
        '_,
        DB,
        Cartesian2d<plotters::coord::types::RangedCoordf64, plotters::coord::types::RangedCoordf64>,
    >,
    spans: &[(f64, f64, i64)],
    (y0, y1): (f64, f64),
) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
    chart.draw_series(spans.iter().filter(|s| s.2 >= 0).map(|&(a, b, v)| {
        Rectangle::new([(a, y0), (b, y1)], colour(v as usize).mix(0.14).filled())
    }))?;
    Ok(())
}

fn lhmm(recording: &Recording, task: &TaskDescription, file: &Path) -> Result<(), PlotError> {
    let fail = draw_err(file);
    let (w, h) = LHMM_SIZE;
    let (t0, t1) = time_range(recording);
    let intents: Vec<_> = recording
        .intents
        .iter()
        .filter(|i| i.symbols > 0)
        .step_by(stride(recording.intents.len()))
        .collect();
    let n_states = intents
        .iter()
        .map(|i| i.state_count as usize)
        .max()
        .unwrap_or(task.states.len())
        .min(16);
    let n_gestemes = intents
        .iter()
        .map(|i| i.gesteme_count as usize)
        .max()
        .unwrap_or(task.gestemes.len())
        .min(32);
    // ln P(O, q_t = i); a zero probability is drawn at the floor (30 nats under the best).
    let loglik: Vec<Vec<(f64, f64)>> = (0..n_states)
        .map(|k| {
            intents
                .iter()
                .map(|i| {
                    let p = i.state_probs[k].max(1e-13);
                    (i.time, i.log_likelihood + p.ln())
                })
                .filter(|(_, v)| v.is_finite())
                .collect()
        })
        .collect();
    let (mut lo, mut hi) = (f64::MAX, f64::MIN);
    for (_, v) in loglik.iter().flatten() {
        lo = lo.min(*v);
        hi = hi.max(*v);
    }
    if lo > hi {
        (lo, hi) = (-1.0, 0.0);
    }
    if hi - lo < 1e-9 {
        lo -= 1.0;
    }
    let truth_state: Vec<(f64, i64)> = recording
        .truth
        .iter()
        .map(|t| (t.time, i64::from(t.sub_task)))
        .collect();
    let state_spans = runs(&truth_state);
    let gesteme_spans = runs(
        &recording
            .truth
            .iter()
            .map(|t| {
                let g = if t.sub_task >= 0 && (t.sub_task as usize) < task.states.len() {
                    task.gesteme_of_state(t.sub_task as usize) as i64
                } else {
                    -1
                };
                (t.time, g)
            })
            .collect::<Vec<_>>(),
    );
    let mut pixels = vec![0u8; w as usize * h as usize * 3];
    {
        let root = BitMapBackend::with_buffer(&mut pixels, (w, h)).into_drawing_area();
        root.fill(&WHITE).map_err(|e| fail(&e))?;
        let root = root
            .titled(
                "LHMM classification (shaded: the true sub-task / gesteme)",
                ("sans-serif", 18),
            )
            .map_err(|e| fail(&e))?;
        let panels = root.split_evenly((3, 1));
        let state_names: Vec<String> = (0..n_states)
            .map(|k| {
                task.states
                    .get(k)
                    .map_or(format!("S{k}"), |s| s.name.clone())
            })
            .collect();
        let gesteme_names: Vec<String> = (0..n_gestemes)
            .map(|k| {
                task.gestemes
                    .get(k)
                    .map_or(format!("g{k}"), |g| g.name.clone())
            })
            .collect();
        let series_loglik: Vec<Vec<(f64, f64)>> = loglik;
        let probs: Vec<Vec<(f64, f64)>> = (0..n_states)
            .map(|k| intents.iter().map(|i| (i.time, i.state_probs[k])).collect())
            .collect();
        let gestemes: Vec<Vec<(f64, f64)>> = (0..n_gestemes)
            .map(|k| {
                intents
                    .iter()
                    .map(|i| (i.time, i.gesteme_probs[k]))
                    .collect()
            })
            .collect();
        let specs: [PanelSpec<'_>; 3] = [
            (
                "log-likelihood of each task state, ln P(O1..Ot, qt = i)",
                "nats",
                (lo, hi + 0.02 * (hi - lo)),
                &series_loglik,
                &state_names,
                &state_spans,
            ),
            (
                "normalised state probability",
                "P(qt = i | O)",
                (0.0, 1.05),
                &probs,
                &state_names,
                &state_spans,
            ),
            (
                "gesteme layer output (input of the task layer)",
                "P(gesteme)",
                (0.0, 1.05),
                &gestemes,
                &gesteme_names,
                &gesteme_spans,
            ),
        ];
        for (area, (title, y_label, y_range, series, names, spans)) in panels.iter().zip(specs) {
            panel(
                area,
                title,
                y_label,
                (t0, t1),
                y_range,
                series,
                names,
                spans,
            )
            .map_err(|e| fail(&e))?;
        }
        root.present().map_err(|e| fail(&e))?;
    }
    write_png(file, &pixels, w, h)
}

#[allow(clippy::too_many_arguments)]
fn panel<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    title: &str,
    y_label: &str,
    (t0, t1): (f64, f64),
    (y0, y1): (f64, f64),
    series: &[Vec<(f64, f64)>],
    names: &[String],
    spans: &[(f64, f64, i64)],
) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
    let mut chart = ChartBuilder::on(area)
        .caption(title, ("sans-serif", 14))
        .margin(6)
        .x_label_area_size(28)
        .y_label_area_size(56)
        .build_cartesian_2d(t0..t1, y0..y1)?;
    chart
        .configure_mesh()
        .x_desc("simulated time, s")
        .y_desc(y_label)
        .label_style(("sans-serif", 11))
        .axis_desc_style(("sans-serif", 12))
        .light_line_style(WHITE.mix(0.0))
        .bold_line_style(BLACK.mix(0.08))
        .x_labels(8)
        .y_labels(5)
        .draw()?;
    shade(&mut chart, spans, (y0, y1))?;
    for (k, s) in series.iter().enumerate() {
        let c = colour(k);
        chart
            .draw_series(LineSeries::new(s.iter().copied(), c.stroke_width(2)))?
            .label(names.get(k).cloned().unwrap_or_default())
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 14, y)], c.stroke_width(2)));
    }
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK.mix(0.3))
        .label_font(("sans-serif", 11))
        .position(SeriesLabelPosition::UpperRight)
        .draw()?;
    Ok(())
}

fn cusum(recording: &Recording, file: &Path) -> Result<(), PlotError> {
    let fail = draw_err(file);
    let (w, h) = CUSUM_SIZE;
    let (t0, t1) = time_range(recording);
    let g: Vec<(f64, f64)> = recording
        .intents
        .iter()
        .step_by(stride(recording.intents.len()))
        .map(|i| (i.time, i.cusum_statistic))
        .filter(|(_, v)| v.is_finite())
        .collect();
    let alarms: Vec<f64> = recording
        .intents
        .iter()
        .filter(|i| i.cusum_alarm != 0)
        .map(|i| i.time)
        .collect();
    let changes: Vec<f64> = recording
        .truth
        .windows(2)
        .filter(|w| w[1].sub_task != w[0].sub_task && w[1].sub_task >= 0)
        .map(|w| w[1].time)
        .collect();
    let (mut lo, mut hi) = g.iter().fold((f64::MAX, f64::MIN), |(a, b), (_, v)| {
        (a.min(*v), b.max(*v))
    });
    if lo > hi {
        (lo, hi) = (-1.0, 1.0);
    }
    let pad = ((hi - lo) * 0.05).max(1e-3);
    (lo, hi) = (lo - pad, hi + pad);
    let mut pixels = vec![0u8; w as usize * h as usize * 3];
    {
        let root = BitMapBackend::with_buffer(&mut pixels, (w, h)).into_drawing_area();
        root.fill(&WHITE).map_err(|e| fail(&e))?;
        let mut chart = ChartBuilder::on(&root)
            .caption(
                "CUSUM statistic; green: true change times, dotted red: alarms",
                ("sans-serif", 16),
            )
            .margin(10)
            .x_label_area_size(32)
            .y_label_area_size(56)
            .build_cartesian_2d(t0..t1, lo..hi)
            .map_err(|e| fail(&e))?;
        chart
            .configure_mesh()
            .x_desc("simulated time, s")
            .y_desc("g_t")
            .label_style(("sans-serif", 11))
            .axis_desc_style(("sans-serif", 12))
            .light_line_style(WHITE.mix(0.0))
            .bold_line_style(BLACK.mix(0.08))
            .draw()
            .map_err(|e| fail(&e))?;
        let green = RGBColor(44, 160, 44);
        chart
            .draw_series(
                changes
                    .iter()
                    .map(|&t| PathElement::new(vec![(t, lo), (t, hi)], green.stroke_width(2))),
            )
            .map_err(|e| fail(&e))?;
        // Dotted: short dashes along the line.
        let red = RGBColor(214, 39, 40);
        let dots = 60;
        chart
            .draw_series(alarms.iter().flat_map(|&t| {
                (0..dots).step_by(2).map(move |k| {
                    let a = lo + (hi - lo) * k as f64 / dots as f64;
                    let b = lo + (hi - lo) * (k as f64 + 0.6) / dots as f64;
                    PathElement::new(vec![(t, a), (t, b)], red.stroke_width(1))
                })
            }))
            .map_err(|e| fail(&e))?;
        chart
            .draw_series(LineSeries::new(g.iter().copied(), BLACK.stroke_width(1)))
            .map_err(|e| fail(&e))?;
        root.present().map_err(|e| fail(&e))?;
    }
    write_png(file, &pixels, w, h)
}

fn tool_path(recording: &Recording, task: &TaskDescription, file: &Path) -> Result<(), PlotError> {
    let fail = draw_err(file);
    let (w, h) = PATH_SIZE;
    let path = task.trained_path();
    let reference: Vec<(f64, f64)> = (0..=800)
        .map(|i| {
            let p = path.point_at(path.length() * i as f64 / 800.0);
            (p[0], p[1])
        })
        .collect();
    let step = stride(recording.states.len());
    let tool: Vec<(f64, f64)> = recording
        .states
        .iter()
        .step_by(step)
        .map(|s| (s.tool_position[0], s.tool_position[1]))
        .filter(|(x, y)| x.is_finite() && y.is_finite())
        .collect();
    // Deviating ticks (truth phase 1), thinned like the path.
    let deviating: Vec<(f64, f64)> = recording
        .states
        .iter()
        .zip(recording.truth.iter())
        .step_by(step)
        .filter(|(_, t)| t.phase == 1)
        .map(|(s, _)| (s.tool_position[0], s.tool_position[1]))
        .collect();
    let (mut x0, mut x1, mut y0, mut y1) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
    for (x, y) in reference.iter().chain(tool.iter()) {
        x0 = x0.min(*x);
        x1 = x1.max(*x);
        y0 = y0.min(*y);
        y1 = y1.max(*y);
    }
    let pad = 0.01;
    let mut pixels = vec![0u8; w as usize * h as usize * 3];
    {
        let root = BitMapBackend::with_buffer(&mut pixels, (w, h)).into_drawing_area();
        root.fill(&WHITE).map_err(|e| fail(&e))?;
        let mut chart = ChartBuilder::on(&root)
            .caption(
                format!("tool path (top view) against the reference: {}", task.name),
                ("sans-serif", 16),
            )
            .margin(10)
            .x_label_area_size(36)
            .y_label_area_size(56)
            .build_cartesian_2d((x0 - pad)..(x1 + pad), (y0 - pad)..(y1 + pad))
            .map_err(|e| fail(&e))?;
        chart
            .configure_mesh()
            .x_desc("x, m (base frame)")
            .y_desc("y, m")
            .label_style(("sans-serif", 11))
            .axis_desc_style(("sans-serif", 12))
            .light_line_style(WHITE.mix(0.0))
            .bold_line_style(BLACK.mix(0.08))
            .draw()
            .map_err(|e| fail(&e))?;
        chart
            .draw_series(LineSeries::new(
                reference.iter().copied(),
                BLACK.stroke_width(2),
            ))
            .map_err(|e| fail(&e))?
            .label("reference (trained path)")
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 16, y)], BLACK.stroke_width(2)));
        let blue = colour(0);
        chart
            .draw_series(LineSeries::new(tool.iter().copied(), blue.stroke_width(1)))
            .map_err(|e| fail(&e))?
            .label("tool")
            .legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 16, y)], blue.stroke_width(2))
            });
        let orange = colour(1);
        chart
            .draw_series(
                deviating
                    .iter()
                    .map(|&p| Circle::new(p, 2, orange.filled())),
            )
            .map_err(|e| fail(&e))?
            .label("tool, deviating (truth)")
            .legend(move |(x, y)| Circle::new((x + 8, y), 3, orange.filled()));
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK.mix(0.3))
            .label_font(("sans-serif", 11))
            .draw()
            .map_err(|e| fail(&e))?;
        root.present().map_err(|e| fail(&e))?;
    }
    write_png(file, &pixels, w, h)
}
