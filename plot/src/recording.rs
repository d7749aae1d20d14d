//! Plots of a recording, in the paper's style (Fig. 13/16/17).
//!
//! - `lhmm.png` (Fig. 13/17, right): three stacked panels over simulated time — the
//!   log-likelihood of each task state, ln P(O₁…O_t, q_t = i) = `log_likelihood` +
//!   ln `state_probs[i]`; the normalised state probabilities; the gesteme layer's output
//!   (gesteme probabilities), the input of the task layer. The true sub-task is shaded in
//!   its state's colour in the top two panels, the true gesteme in the bottom one.
//!   A full-colour ribbon along each panel's top names the truth too, since light shades of
//!   neighbouring palette colours are hard to tell apart.
//! - `cusum.png` (Fig. 16, right): the CUSUM statistic g_t, its threshold h (when known:
//!   from the run folder's `model.json` or given), the alarms (dotted red, marked where the
//!   test crossed h — g_t itself is reset to 0 at an alarm) and the true change times
//!   (solid green: where the true sub-task changes).
//! - `tool_path.png`: the tool path (top view, equal scale) against the reference path of
//!   the task the recording names, deviating ticks in orange, the transit back to the
//!   path's start (no sub-task) dashed grey.
//!
//! Legends sit in a column right of each chart, never on the data; [`plot_recording_with`]
//! returns every chart's [`Layout`] so tests check that.

use crate::figure::{colour, register_font, write_png, PlotError};
use crate::layout::{chart_rect, legend_column, split_for_legend, Entry, Layout, Swatch};
use crate::spatial::{draw_spatial, reference_layer, runs_where, Layer};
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
const LHMM_SIZE: (u32, u32) = (1200, 900);
/// Pixel size of the CUSUM figure.
const CUSUM_SIZE: (u32, u32) = (1200, 380);
/// Pixel size of the path figure.
const PATH_SIZE: (u32, u32) = (960, 700);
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

/// What the recording does not say and a plot can use.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct PlotOptions {
    /// The CUSUM threshold h the recogniser ran with (`None`: not drawn, the title says so).
    pub cusum_threshold: Option<f64>,
}

/// The files written and where each chart put its data and legend.
#[derive(Debug, Clone, PartialEq)]
pub struct RecordingPlots {
    /// `lhmm.png`, `cusum.png`, `tool_path.png`.
    pub files: Vec<PathBuf>,
    /// The three panels of `lhmm.png`, top to bottom.
    pub lhmm: Vec<Layout>,
    /// `cusum.png`.
    pub cusum: Layout,
    /// `tool_path.png`.
    pub tool_path: Layout,
}

/// Draws the recording's plots into `out`; returns the files written.
pub fn plot_recording(
    recording: &Recording,
    task: &TaskDescription,
    out: &Path,
) -> Result<Vec<PathBuf>, PlotError> {
    plot_recording_with(recording, task, out, &PlotOptions::default()).map(|p| p.files)
}

/// [`plot_recording`] with options; returns the files and the charts' layouts.
pub fn plot_recording_with(
    recording: &Recording,
    task: &TaskDescription,
    out: &Path,
    options: &PlotOptions,
) -> Result<RecordingPlots, PlotError> {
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
    let lhmm = lhmm(recording, task, &files[0])?;
    let cusum = cusum(recording, options.cusum_threshold, &files[1])?;
    let tool_path = tool_path(recording, task, &files[2])?;
    Ok(RecordingPlots {
        files,
        lhmm,
        cusum,
        tool_path,
    })
}

/// The CUSUM threshold of a model file (`restart.threshold` in the recogniser's model
/// JSON), `None` when the file has none (another restart scheme) or is not readable.
pub fn cusum_threshold_of_model(model: &Path) -> Option<f64> {
    let text = std::fs::read_to_string(model).ok()?;
    let json: serde_json::Value = serde_json::from_str(&text).ok()?;
    let restart = json.get("restart")?;
    if restart.get("mode").and_then(|m| m.as_str()) != Some("cusum") {
        return None;
    }
    restart
        .get("threshold")
        .and_then(|h| h.as_f64())
        .filter(|h| h.is_finite())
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
        Rectangle::new([(a, y0), (b, y1)], colour(v as usize).mix(0.16).filled())
    }))?;
    // The ribbon: the truth in full colour along the top 5 % of the panel.
    let r0 = y1 - 0.05 * (y1 - y0);
    chart.draw_series(
        spans
            .iter()
            .filter(|s| s.2 >= 0)
            .map(|&(a, b, v)| Rectangle::new([(a, r0), (b, y1)], colour(v as usize).filled())),
    )?;
    Ok(())
}

fn lhmm(
    recording: &Recording,
    task: &TaskDescription,
    file: &Path,
) -> Result<Vec<Layout>, PlotError> {
    let fail = draw_err(file);
    let (w, h) = LHMM_SIZE;
    let (t0, t1) = time_range(recording);
    let intents: Vec<_> = recording
        .intents
        .iter()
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
    let mut layouts = Vec::with_capacity(3);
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
            let layout = panel(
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
            layouts.push(layout);
        }
        root.present().map_err(|e| fail(&e))?;
    }
    write_png(file, &pixels, w, h)?;
    Ok(layouts)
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
) -> Result<Layout, DrawingAreaErrorKind<DB::ErrorType>> {
    let entries: Vec<Entry> = (0..series.len())
        .map(|k| {
            Entry::new(
                names.get(k).cloned().unwrap_or_default(),
                Swatch::Line(colour(k), 2),
            )
        })
        .collect();
    let (chart_area, legend_area) = split_for_legend(area, entries.len());
    let mut chart = ChartBuilder::on(&chart_area)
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
        chart.draw_series(LineSeries::new(
            s.iter().copied(),
            colour(k).stroke_width(2),
        ))?;
    }
    let plot = chart_rect(&chart);
    let legend = match legend_area {
        Some(la) => {
            let top = plot.y0 - la.get_pixel_range().1.start;
            Some(legend_column(&la, &entries, top)?)
        }
        None => None,
    };
    Ok(Layout {
        plot,
        x_range: (t0, t1),
        y_range: (y0, y1),
        legend,
    })
}

fn cusum(recording: &Recording, threshold: Option<f64>, file: &Path) -> Result<Layout, PlotError> {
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
    if let Some(h) = threshold {
        (lo, hi) = (lo.min(h), hi.max(h));
    }
    let pad = ((hi - lo) * 0.05).max(1e-3);
    (lo, hi) = (lo - pad, hi + pad);
    let green = RGBColor(44, 160, 44);
    let red = RGBColor(214, 39, 40);
    let mut entries = vec![
        Entry::new("CUSUM statistic g_t", Swatch::Line(BLACK, 1)),
        Entry::new("true change time", Swatch::Line(green, 2)),
        Entry::new("alarm (dotted; dot at h)", Swatch::Dashed(red)),
    ];
    if let Some(h) = threshold {
        entries.push(Entry::new(
            format!("threshold h = {h}"),
            Swatch::Dashed(colour(4)),
        ));
    }
    let title = match threshold {
        Some(_) => "CUSUM statistic g_t (reset to 0 at each alarm) and its threshold h".to_string(),
        None => {
            "CUSUM statistic g_t (reset to 0 at each alarm); threshold unknown (--cusum-threshold)"
                .to_string()
        }
    };
    let mut pixels = vec![0u8; w as usize * h as usize * 3];
    let layout;
    {
        let root = BitMapBackend::with_buffer(&mut pixels, (w, h)).into_drawing_area();
        root.fill(&WHITE).map_err(|e| fail(&e))?;
        let (chart_area, legend_area) = split_for_legend(&root, entries.len());
        let mut chart = ChartBuilder::on(&chart_area)
            .caption(title, ("sans-serif", 16))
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
        chart
            .draw_series(
                changes
                    .iter()
                    .map(|&t| PathElement::new(vec![(t, lo), (t, hi)], green.stroke_width(2))),
            )
            .map_err(|e| fail(&e))?;
        // Dotted: short dashes along the line.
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
        if let Some(h) = threshold {
            let dashes = 80;
            chart
                .draw_series((0..dashes).step_by(2).map(|k| {
                    let a = t0 + (t1 - t0) * k as f64 / dashes as f64;
                    let b = t0 + (t1 - t0) * (k as f64 + 1.0) / dashes as f64;
                    PathElement::new(vec![(a, h), (b, h)], colour(4).stroke_width(2))
                }))
                .map_err(|e| fail(&e))?;
            // The test fired where g crossed h: mark each alarm there.
            chart
                .draw_series(alarms.iter().map(|&t| Circle::new((t, h), 4, red.filled())))
                .map_err(|e| fail(&e))?;
        }
        chart
            .draw_series(LineSeries::new(g.iter().copied(), BLACK.stroke_width(1)))
            .map_err(|e| fail(&e))?;
        let plot = chart_rect(&chart);
        let legend = match legend_area {
            Some(la) => {
                let top = plot.y0 - la.get_pixel_range().1.start;
                Some(legend_column(&la, &entries, top).map_err(|e| fail(&e))?)
            }
            None => None,
        };
        layout = Layout {
            plot,
            x_range: (t0, t1),
            y_range: (lo, hi),
            legend,
        };
        root.present().map_err(|e| fail(&e))?;
    }
    write_png(file, &pixels, w, h)?;
    Ok(layout)
}

fn tool_path(
    recording: &Recording,
    task: &TaskDescription,
    file: &Path,
) -> Result<Layout, PlotError> {
    let fail = draw_err(file);
    let (w, h) = PATH_SIZE;
    let step = stride(recording.states.len());
    // A state's truth, by index (the recorder writes one truth per state).
    let ticks: Vec<_> = recording
        .states
        .iter()
        .zip(recording.truth.iter())
        .step_by(step)
        .collect();
    let point = |t: &&(&shm_types::messages::PlantStateMsg, &teleop_record::Truth)| {
        (t.0.tool_position[0], t.0.tool_position[1])
    };
    let transit =
        |t: &&(&shm_types::messages::PlantStateMsg, &teleop_record::Truth)| t.1.sub_task < 0;
    let layers = vec![
        reference_layer(task, 800),
        Layer {
            name: "tool (on a sub-task)".into(),
            runs: runs_where(ticks.iter(), point, |t| !transit(t)),
            swatch: Swatch::Line(colour(0), 1),
        },
        Layer {
            name: "tool, deviating (truth)".into(),
            runs: vec![ticks
                .iter()
                .filter(|t| t.1.phase == 1)
                .map(|t| point(&t))
                .collect()],
            swatch: Swatch::Dot(colour(1)),
        },
        Layer {
            name: "transit (no sub-task)".into(),
            runs: runs_where(ticks.iter(), point, transit),
            swatch: Swatch::Dashed(RGBColor(127, 127, 127)),
        },
    ];
    let mut pixels = vec![0u8; w as usize * h as usize * 3];
    let layout;
    {
        let root = BitMapBackend::with_buffer(&mut pixels, (w, h)).into_drawing_area();
        root.fill(&WHITE).map_err(|e| fail(&e))?;
        layout = draw_spatial(
            &root,
            &format!(
                "tool path (top view, equal scale) against the reference: {}",
                task.name
            ),
            &layers,
        )
        .map_err(|e| fail(&e))?;
        root.present().map_err(|e| fail(&e))?;
    }
    write_png(file, &pixels, w, h)?;
    Ok(layout)
}
