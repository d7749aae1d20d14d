//! Percentile-distribution plots in the HdrHistogram manner: latency against percentile,
//! the percentile axis log-scaled in 1 / (1 − q) so that the tail (99 %, 99.9 %,
//! 99.99 %) gets as much room as the body; the latency axis log-scaled too, so that a
//! compute time of a microsecond and a round trip of a hundred share a picture.
//! `controller latency` draws one per stage and rate: this run against the baseline, the
//! stage beside its reference.

use crate::figure::{colour, register_font, write_png, PlotError};
use plotters::prelude::*;
use std::path::Path;

/// One panel: curves of (percentile %, µs) points, 50 … 99.99 %.
#[derive(Debug, Clone, PartialEq)]
pub struct Distribution {
    /// Caption.
    pub title: String,
    /// (legend, points) per curve.
    pub series: Vec<(String, Vec<[f64; 2]>)>,
}

/// x of a percentile: log10(1 / (1 − q)).
fn x_of(percent: f64) -> f64 {
    let tail = (1.0 - percent / 100.0).max(1e-6);
    -tail.log10()
}

/// The percentile ticks of the x axis.
const TICKS: [(f64, &str); 5] = [
    (50.0, "50%"),
    (90.0, "90%"),
    (99.0, "99%"),
    (99.9, "99.9%"),
    (99.99, "99.99%"),
];

/// Draws `panels` side by side into a PNG under `title`.
pub fn plot_distributions(
    path: &Path,
    title: &str,
    panels: &[Distribution],
) -> Result<(), PlotError> {
    register_font();
    let fail = |e: &dyn std::fmt::Display| PlotError::Draw {
        path: path.display().to_string(),
        message: e.to_string(),
    };
    let (width, height) = (560 * panels.len().max(1) as u32, 420);
    let mut pixels = vec![0u8; width as usize * height as usize * 3];
    {
        let root = BitMapBackend::with_buffer(&mut pixels, (width, height)).into_drawing_area();
        root.fill(&WHITE).map_err(|e| fail(&e))?;
        let titled = root
            .titled(title, ("sans-serif", 15))
            .map_err(|e| fail(&e))?;
        let areas = titled.split_evenly((1, panels.len().max(1)));
        for (panel, area) in panels.iter().zip(areas) {
            let values = panel
                .series
                .iter()
                .flat_map(|(_, p)| p.iter().map(|v| v[1]));
            let (lo, hi) = values
                .filter(|v| v.is_finite() && *v > 0.0)
                .fold((f64::INFINITY, 0.0f64), |(a, b), v| (a.min(v), b.max(v)));
            let (lo, hi) = if lo.is_finite() && hi > 0.0 {
                (lo / 1.3, hi * 1.3)
            } else {
                (0.1, 10.0)
            };
            let (x0, x1) = (x_of(50.0), x_of(99.99));
            let mut chart = ChartBuilder::on(&area)
                .caption(&panel.title, ("sans-serif", 13))
                .margin(8)
                .x_label_area_size(34)
                .y_label_area_size(50)
                .build_cartesian_2d(x0..x1, (lo..hi).log_scale())
                .map_err(|e| fail(&e))?;
            chart
                .configure_mesh()
                .disable_x_mesh()
                .x_labels(0)
                .x_label_formatter(&|_| String::new())
                .y_desc("latency, µs")
                .x_desc("percentile")
                .label_style(("sans-serif", 11))
                .axis_desc_style(("sans-serif", 12))
                .bold_line_style(BLACK.mix(0.08))
                .light_line_style(WHITE.mix(0.0))
                .draw()
                .map_err(|e| fail(&e))?;
            for (p, label) in TICKS {
                let x = x_of(p);
                chart
                    .draw_series(std::iter::once(PathElement::new(
                        vec![(x, lo), (x, hi)],
                        BLACK.mix(0.12),
                    )))
                    .map_err(|e| fail(&e))?;
                let (px, py) = chart.backend_coord(&(x, lo));
                // The last label ends at the axis' end rather than running off it.
                let shift = if p > 99.95 { 40 } else { 14 };
                root.draw(&Text::new(
                    label.to_string(),
                    (px - shift, py + 4),
                    ("sans-serif", 11).into_font(),
                ))
                .map_err(|e| fail(&e))?;
            }
            for (i, (name, points)) in panel.series.iter().enumerate() {
                let c = colour(i);
                let pts: Vec<(f64, f64)> = points
                    .iter()
                    .filter(|p| p[1] > 0.0 && p[1].is_finite())
                    .map(|p| (x_of(p[0]), p[1]))
                    .collect();
                chart
                    .draw_series(LineSeries::new(pts, ShapeStyle::from(&c).stroke_width(2)))
                    .map_err(|e| fail(&e))?
                    .label(name.as_str())
                    .legend(move |(x, y)| {
                        PathElement::new(
                            vec![(x, y), (x + 14, y)],
                            ShapeStyle::from(&c).stroke_width(2),
                        )
                    });
            }
            chart
                .configure_series_labels()
                .background_style(WHITE.mix(0.8))
                .border_style(BLACK.mix(0.3))
                .label_font(("sans-serif", 11))
                .position(SeriesLabelPosition::UpperLeft)
                .draw()
                .map_err(|e| fail(&e))?;
        }
        root.present().map_err(|e| fail(&e))?;
    }
    write_png(path, &pixels, width, height)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_tail_axis_spreads_the_nines_evenly() {
        assert!((x_of(90.0) - 1.0).abs() < 1e-12);
        assert!((x_of(99.9) - 3.0).abs() < 1e-9);
        assert!((x_of(99.99) - x_of(99.9) - 1.0).abs() < 1e-6);
    }

    #[test]
    fn a_distribution_plot_is_a_png() {
        let dir = std::env::temp_dir().join(format!("teleop-plot-pct-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let curve = |s: f64| {
            (0..38)
                .map(|k| {
                    let x = 2f64.log10() + (4.0 - 2f64.log10()) * k as f64 / 37.0;
                    [100.0 * (1.0 - 10f64.powf(-x)), s * (1.0 + x * x)]
                })
                .collect::<Vec<_>>()
        };
        let p = Distribution {
            title: "controller_compute at 1000 Hz".into(),
            series: vec![
                ("baseline".into(), curve(5.0)),
                ("this run".into(), curve(7.5)),
            ],
        };
        let path = dir.join("p.png");
        plot_distributions(&path, "test", &[p.clone(), p]).unwrap();
        assert!(std::fs::read(&path).unwrap().starts_with(b"\x89PNG"));
        // An empty panel draws too (a series without points).
        let empty = Distribution {
            title: "none".into(),
            series: vec![("x".into(), vec![])],
        };
        plot_distributions(&dir.join("e.png"), "empty", &[empty]).unwrap();
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
