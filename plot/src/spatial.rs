//! The top view of a tool path against its reference, drawn the way a robotics reader reads
//! it: equal scale on both axes (a circle is round), the transit between passes — the hand
//! walking back to the path's start, which is no sub-task — drawn apart from the tool's
//! path, and the legend in a column beside the data.

use crate::layout::{
    bounds, chart_rect, equal_aspect, legend_column, plotting_rect, split_for_legend, Entry,
    Layout, Swatch,
};
use plotters::coord::Shift;
use plotters::prelude::*;

/// One drawn layer of a spatial plot: polylines (a gap between runs is not drawn) or dots.
#[derive(Debug, Clone, PartialEq)]
pub struct Layer {
    /// Legend text.
    pub name: String,
    /// The runs of points (metres); each run is drawn as one polyline, or as dots.
    pub runs: Vec<Vec<(f64, f64)>>,
    /// How it is drawn (and its legend sample).
    pub swatch: Swatch,
}

/// The task's trained path as the black reference layer, sampled at `samples` + 1 points.
pub fn reference_layer(task: &shm_types::task::TaskDescription, samples: usize) -> Layer {
    let path = task.trained_path();
    let points = (0..=samples)
        .map(|i| {
            let p = path.point_at(path.length() * i as f64 / samples.max(1) as f64);
            (p[0], p[1])
        })
        .collect();
    Layer {
        name: "reference (trained path)".into(),
        runs: vec![points],
        swatch: Swatch::Line(BLACK, 2),
    }
}

/// Splits a sequence of points into runs where `keep` holds (the rest is left out).
pub fn runs_where<T>(
    items: impl IntoIterator<Item = T>,
    point: impl Fn(&T) -> (f64, f64),
    keep: impl Fn(&T) -> bool,
) -> Vec<Vec<(f64, f64)>> {
    let mut out: Vec<Vec<(f64, f64)>> = Vec::new();
    let mut open = false;
    for it in items {
        let p = point(&it);
        if keep(&it) && p.0.is_finite() && p.1.is_finite() {
            if !open {
                out.push(Vec::new());
                open = true;
            }
            if let Some(last) = out.last_mut() {
                last.push(p);
            }
        } else {
            open = false;
        }
    }
    out
}

const MARGIN: u32 = 10;
const X_LABELS: u32 = 36;
const Y_LABELS: u32 = 60;

/// Draws `layers` on `area` at equal scale, titled `title`, axes in metres; returns the
/// layout (plotting rectangle, ranges, legend box).
pub fn draw_spatial<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    title: &str,
    layers: &[Layer],
) -> Result<Layout, DrawingAreaErrorKind<DB::ErrorType>> {
    let area = area.titled(title, ("sans-serif", 16))?;
    let (chart_area, legend_area) = split_for_legend(&area, layers.len());
    let rect = plotting_rect(&chart_area, MARGIN, X_LABELS, Y_LABELS);
    let all = layers.iter().flat_map(|l| l.runs.iter().flatten());
    let (bx, by) = bounds(all).unwrap_or(((0.0, 1.0), (0.0, 1.0)));
    let (xr, yr) = equal_aspect(
        bx,
        by,
        0.01,
        (rect.width().max(1) as u32, rect.height().max(1) as u32),
    );
    let mut chart = ChartBuilder::on(&chart_area)
        .margin(MARGIN)
        .x_label_area_size(X_LABELS)
        .y_label_area_size(Y_LABELS)
        .build_cartesian_2d(xr.0..xr.1, yr.0..yr.1)?;
    chart
        .configure_mesh()
        .x_desc("x, m (base frame)")
        .y_desc("y, m")
        .label_style(("sans-serif", 11))
        .axis_desc_style(("sans-serif", 12))
        .light_line_style(WHITE.mix(0.0))
        .bold_line_style(BLACK.mix(0.08))
        .draw()?;
    for layer in layers {
        for run in &layer.runs {
            match layer.swatch {
                Swatch::Line(c, w) => {
                    chart.draw_series(LineSeries::new(run.iter().copied(), c.stroke_width(w)))?;
                }
                Swatch::Dashed(c) => {
                    let dash = (xr.1 - xr.0) / 150.0;
                    chart.draw_series(
                        dashes(run, dash)
                            .into_iter()
                            .map(|p| PathElement::new(p, c.stroke_width(2))),
                    )?;
                }
                Swatch::Dot(c) => {
                    chart.draw_series(run.iter().map(|&p| Circle::new(p, 2, c.filled())))?;
                }
                Swatch::Fill(c) => {
                    chart.draw_series(std::iter::once(Polygon::new(run.clone(), c.mix(0.3))))?;
                }
            }
        }
    }
    let plot = chart_rect(&chart);
    let legend = match legend_area {
        Some(la) => {
            let entries: Vec<Entry> = layers
                .iter()
                .map(|l| Entry::new(l.name.clone(), l.swatch))
                .collect();
            let top = plot.y0 - la.get_pixel_range().1.start;
            Some(legend_column(&la, &entries, top)?)
        }
        None => None,
    };
    Ok(Layout {
        plot,
        x_range: xr,
        y_range: yr,
        legend,
    })
}

/// The dashes of a polyline: pieces `dash` long (in data units) with gaps as long between
/// them, so that a dashed line looks the same however densely it was sampled.
pub fn dashes(run: &[(f64, f64)], dash: f64) -> Vec<Vec<(f64, f64)>> {
    let mut out = Vec::new();
    if run.is_empty() || !(dash > 0.0) {
        return out;
    }
    let mut on = true;
    let mut left = dash;
    let mut piece = vec![run[0]];
    for w in run.windows(2) {
        let (mut a, b) = (w[0], w[1]);
        let mut len = ((b.0 - a.0).powi(2) + (b.1 - a.1).powi(2)).sqrt();
        while len >= left {
            let f = left / len;
            let cut = (a.0 + f * (b.0 - a.0), a.1 + f * (b.1 - a.1));
            if on {
                piece.push(cut);
                out.push(std::mem::take(&mut piece));
            } else {
                piece = vec![cut];
            }
            on = !on;
            len -= left;
            left = dash;
            a = cut;
        }
        left -= len;
        if on {
            piece.push(b);
        }
    }
    // A last piece that is only rounding (the line ended on a gap's start) is dropped.
    let long = |p: &[(f64, f64)]| {
        p.windows(2)
            .any(|w| (w[1].0 - w[0].0).hypot(w[1].1 - w[0].1) > 1e-9 * dash)
    };
    if on && long(&piece) {
        out.push(piece);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_dashed_line_alternates_pieces_and_gaps_of_the_dash_length() {
        let d = dashes(&[(0.0, 0.0), (1.0, 0.0)], 0.1);
        assert_eq!(d.len(), 5);
        for (k, piece) in d.iter().enumerate() {
            let (a, b) = (piece[0], *piece.last().unwrap());
            assert!((a.0 - 0.2 * k as f64).abs() < 1e-9, "{piece:?}");
            assert!((b.0 - a.0 - 0.1).abs() < 1e-9, "{piece:?}");
        }
    }

    #[test]
    fn runs_break_where_the_predicate_fails() {
        let items = [
            (0.0, 0.0, true),
            (1.0, 0.0, true),
            (2.0, 0.0, false),
            (3.0, 0.0, true),
        ];
        let r = runs_where(items, |t| (t.0, t.1), |t| t.2);
        assert_eq!(r, vec![vec![(0.0, 0.0), (1.0, 0.0)], vec![(3.0, 0.0)]]);
    }
}
