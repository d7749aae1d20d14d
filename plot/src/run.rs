//! The run folder's plots (`controller demo`): the tool path against the reference and the
//! task-state probabilities over time, from the plant's per-tick records.

use plotters::prelude::*;
use shm_types::task::{TaskDescription, MAX_TASK_STATES};
use std::path::Path;

type PlotResult = Result<(), Box<dyn std::error::Error>>;

/// One tick of the plant's records (`ticks.csv`), what the run plots need.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RunTick {
    /// Simulated time, s.
    pub time: f64,
    /// Tool point, base frame, m.
    pub tool: [f64; 3],
    /// The true sub-task, −1 when none.
    pub sub_task: i32,
    /// The recorded intent's state probabilities.
    pub probs: [f64; MAX_TASK_STATES],
}

/// Writes `path.png` (tool path against the reference, top view) and
/// `state_probabilities.png` (the recogniser's per-state probability over time, with the
/// true sub-task).
pub fn plot_run(dir: &Path, task: &TaskDescription, ticks: &[RunTick]) -> PlotResult {
    crate::figure::register_font();
    let path = task.trained_path();
    let reference: Vec<(f64, f64)> = (0..=1000)
        .map(|i| {
            let p = path.point_at(path.length() * i as f64 / 1000.0);
            (p[0], p[1])
        })
        .collect();
    let tool: Vec<(f64, f64)> = ticks.iter().map(|t| (t.tool[0], t.tool[1])).collect();
    let (mut x0, mut x1, mut y0, mut y1) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
    for (x, y) in reference.iter().chain(tool.iter()) {
        x0 = x0.min(*x);
        x1 = x1.max(*x);
        y0 = y0.min(*y);
        y1 = y1.max(*y);
    }
    let pad = 0.01;
    {
        let file = dir.join("path.png");
        let root = BitMapBackend::new(&file, (900, 800)).into_drawing_area();
        root.fill(&WHITE)?;
        let mut chart = ChartBuilder::on(&root)
            .caption(
                "tool path (top view) against the reference",
                ("sans-serif", 22),
            )
            .margin(12)
            .x_label_area_size(40)
            .y_label_area_size(60)
            .build_cartesian_2d((x0 - pad)..(x1 + pad), (y0 - pad)..(y1 + pad))?;
        chart
            .configure_mesh()
            .x_desc("x, m (base frame)")
            .y_desc("y, m")
            .draw()?;
        chart
            .draw_series(LineSeries::new(
                reference.iter().copied(),
                BLACK.stroke_width(2),
            ))?
            .label("reference (trained path)")
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], BLACK));
        chart
            .draw_series(LineSeries::new(tool.iter().copied(), RED.mix(0.6)))?
            .label("tool")
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], RED));
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.8))
            .border_style(BLACK)
            .draw()?;
        root.present()?;
    }
    {
        let file = dir.join("state_probabilities.png");
        let n = task.states.len();
        let root = BitMapBackend::new(&file, (1200, 200 + 90 * n as u32)).into_drawing_area();
        root.fill(&WHITE)?;
        let t_end = ticks.last().map_or(1.0, |t| t.time).max(1e-3);
        let mut chart = ChartBuilder::on(&root)
            .caption(
                "task-state probabilities (colour) and the true sub-task (black)",
                ("sans-serif", 22),
            )
            .margin(12)
            .x_label_area_size(40)
            .y_label_area_size(60)
            .build_cartesian_2d(0.0..t_end, 0.0..n as f64)?;
        chart
            .configure_mesh()
            .x_desc("simulated time, s")
            .y_desc("state (band = probability 0…1)")
            .draw()?;
        // Thin the series to ≤ 4000 points per line.
        let stride = (ticks.len() / 4000).max(1);
        for k in 0..n {
            let colour = Palette99::pick(k).to_rgba();
            chart
                .draw_series(LineSeries::new(
                    ticks
                        .iter()
                        .step_by(stride)
                        .map(|t| (t.time, k as f64 + 0.9 * t.probs[k])),
                    colour.stroke_width(2),
                ))?
                .label(task.states[k].name.clone())
                .legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 20, y)], colour.stroke_width(3))
                });
        }
        chart.draw_series(LineSeries::new(
            ticks
                .iter()
                .step_by(stride)
                .filter(|t| t.sub_task >= 0)
                .map(|t| (t.time, t.sub_task as f64 + 0.95)),
            BLACK.stroke_width(1),
        ))?;
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.8))
            .border_style(BLACK)
            .draw()?;
        root.present()?;
    }
    Ok(())
}
