//! The run folder's plots (`controller demo`): the tool path against the reference and the
//! task-state probabilities over time, from the plant's per-tick records.

use crate::figure::colour;
use crate::layout::{chart_rect, legend_column, split_for_legend, Entry, Layout, Swatch};
use crate::spatial::{draw_spatial, reference_layer, runs_where, Layer};
use plotters::prelude::*;
use shm_types::task::{TaskDescription, MAX_TASK_STATES};
use std::path::Path;

type PlotResult<T = ()> = Result<T, Box<dyn std::error::Error>>;

/// One tick of the plant's records (`ticks.csv`), what the run plots need.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RunTick {
    /// Simulated time, s.
    pub time: f64,
    /// Tool point, base frame, m.
    pub tool: [f64; 3],
    /// The true sub-task, −1 when none (the transit back to the path's start, or done).
    pub sub_task: i32,
    /// The recorded intent's state probabilities.
    pub probs: [f64; MAX_TASK_STATES],
}

/// The layouts of the two run plots (for tests of their geometry).
#[derive(Debug, Clone, PartialEq)]
pub struct RunLayouts {
    /// `path.png`.
    pub path: Layout,
    /// `state_probabilities.png`.
    pub probabilities: Layout,
}

/// Writes `path.png` (tool path against the reference, top view) and
/// `state_probabilities.png` (the recogniser's per-state probability over time, with the
/// true sub-task).
pub fn plot_run(dir: &Path, task: &TaskDescription, ticks: &[RunTick]) -> PlotResult {
    plot_run_layouts(dir, task, ticks).map(|_| ())
}

/// [`plot_run`], returning where each plot put its data and legend.
pub fn plot_run_layouts(
    dir: &Path,
    task: &TaskDescription,
    ticks: &[RunTick],
) -> PlotResult<RunLayouts> {
    crate::figure::register_font();
    let point = |t: &&RunTick| (t.tool[0], t.tool[1]);
    let layers = vec![
        reference_layer(task, 1000),
        Layer {
            name: "tool (on a sub-task)".into(),
            runs: runs_where(ticks.iter(), point, |t| t.sub_task >= 0),
            swatch: Swatch::Line(colour(0), 1),
        },
        Layer {
            name: "tool (transit, no sub-task)".into(),
            runs: runs_where(ticks.iter(), point, |t| t.sub_task < 0),
            swatch: Swatch::Dashed(RGBColor(127, 127, 127)),
        },
    ];
    let path_layout = {
        let file = dir.join("path.png");
        let root = BitMapBackend::new(&file, (1000, 760)).into_drawing_area();
        root.fill(&WHITE)?;
        let layout = draw_spatial(
            &root,
            &format!(
                "tool path (top view, equal scale) against the reference: {}",
                task.name
            ),
            &layers,
        )?;
        root.present()?;
        layout
    };
    let probabilities = {
        let file = dir.join("state_probabilities.png");
        let states = task.states.len().max(1);
        // A recogniser with a free-motion state ("none of the sub-tasks") leaves part of
        // the probability off the task states: it gets a band of its own, on top.
        let free_motion = |t: &RunTick| {
            let sum: f64 = t.probs[..states.min(MAX_TASK_STATES)].iter().sum();
            if sum > 0.0 {
                (1.0 - sum).clamp(0.0, 1.0)
            } else {
                0.0
            }
        };
        let has_free_motion = ticks.iter().any(|t| free_motion(t) > 0.01);
        let n = states + has_free_motion as usize;
        let root = BitMapBackend::new(&file, (1300, 200 + 90 * n as u32)).into_drawing_area();
        root.fill(&WHITE)?;
        let root = root.titled(
            "task-state probabilities (each state's band: 0…1; none: free motion, no sub-task) and the true sub-task (black)",
            ("sans-serif", 20),
        )?;
        let t_end = ticks.last().map_or(1.0, |t| t.time).max(1e-3);
        let mut entries: Vec<Entry> = (0..states)
            .map(|k| {
                Entry::new(
                    task.states
                        .get(k)
                        .map_or(format!("S{}", k + 1), |s| s.name.clone()),
                    Swatch::Line(colour(k), 2),
                )
            })
            .collect();
        if has_free_motion {
            entries.push(Entry::new("none", Swatch::Line(RGBColor(127, 127, 127), 2)));
        }
        entries.push(Entry::new("true sub-task", Swatch::Line(BLACK, 2)));
        let (chart_area, legend_area) = split_for_legend(&root, entries.len());
        // Band k is centred on y = k; a probability p is drawn at k − 0.45 + 0.9 p, so the
        // axis can name each band by its state.
        let names: Vec<String> = entries.iter().take(n).map(|e| e.name.clone()).collect();
        let mut chart = ChartBuilder::on(&chart_area)
            .margin(12)
            .x_label_area_size(40)
            .y_label_area_size(70)
            .build_cartesian_2d(0.0..t_end, -0.5..(n as f64 - 0.5))?;
        chart
            .configure_mesh()
            .x_desc("simulated time, s")
            .y_desc("task state")
            .y_labels(n)
            .y_label_formatter(&|v: &f64| {
                let k = v.round();
                if (v - k).abs() < 1e-6 && k >= 0.0 && (k as usize) < names.len() {
                    names[k as usize].clone()
                } else {
                    String::new()
                }
            })
            .light_line_style(WHITE.mix(0.0))
            .draw()?;
        // Thin the series to ≤ 4000 points per line.
        let stride = (ticks.len() / 4000).max(1);
        let band = |k: usize, p: f64| k as f64 - 0.45 + 0.9 * p;
        for k in 0..states {
            chart.draw_series(LineSeries::new(
                ticks
                    .iter()
                    .step_by(stride)
                    .map(|t| (t.time, band(k, t.probs[k]))),
                colour(k).stroke_width(2),
            ))?;
        }
        if has_free_motion {
            chart.draw_series(LineSeries::new(
                ticks
                    .iter()
                    .step_by(stride)
                    .map(|t| (t.time, band(states, free_motion(t)))),
                RGBColor(127, 127, 127).stroke_width(2),
            ))?;
        }
        // The true sub-task: a black mark at the top of its band; during transit at the top
        // of the free-motion band, or broken without one.
        let truth_band = |t: &RunTick| {
            if t.sub_task >= 0 {
                t.sub_task as usize
            } else {
                states
            }
        };
        for run in runs_where(
            ticks.iter().step_by(stride),
            |t| (t.time, band(truth_band(t), 1.0) + 0.03),
            |t| t.sub_task >= 0 || has_free_motion,
        ) {
            chart.draw_series(std::iter::once(PathElement::new(
                run,
                BLACK.stroke_width(2),
            )))?;
        }
        let plot = chart_rect(&chart);
        let legend = match legend_area {
            Some(la) => {
                let top = plot.y0 - la.get_pixel_range().1.start;
                Some(legend_column(&la, &entries, top)?)
            }
            None => None,
        };
        root.present()?;
        Layout {
            plot,
            x_range: (0.0, t_end),
            y_range: (-0.5, n as f64 - 0.5),
            legend,
        }
    };
    Ok(RunLayouts {
        path: path_layout,
        probabilities,
    })
}
