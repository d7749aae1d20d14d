//! Where things sit on a plot, decided before anything is drawn, and returned to the caller
//! so that a test can check the picture's geometry instead of trusting it:
//!
//! - spatial plots (a tool path in metres) are drawn at **equal scale** — one metre is as
//!   many pixels along x as along y, so a circular arc stays circular ([`equal_aspect`]);
//! - **legends sit beside the data**, in a column of their own right of the plotting area,
//!   never on top of a curve ([`legend_column`]).
//!
//! Every figure function that uses them returns a [`Layout`]: the plotting area's pixel
//! rectangle, the data ranges it shows, and the legend's rectangle.

use plotters::coord::Shift;
use plotters::prelude::*;

/// A rectangle in pixels of the figure: `x0..x1` × `y0..y1` (y grows downwards).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Rect {
    /// Left edge.
    pub x0: i32,
    /// Top edge.
    pub y0: i32,
    /// Right edge (exclusive).
    pub x1: i32,
    /// Bottom edge (exclusive).
    pub y1: i32,
}

impl Rect {
    /// Width in pixels.
    pub fn width(&self) -> i32 {
        self.x1 - self.x0
    }
    /// Height in pixels.
    pub fn height(&self) -> i32 {
        self.y1 - self.y0
    }
    /// Whether the two rectangles share a pixel.
    pub fn overlaps(&self, other: &Rect) -> bool {
        self.x0 < other.x1 && other.x0 < self.x1 && self.y0 < other.y1 && other.y0 < self.y1
    }
    fn of<DB: DrawingBackend>(area: &DrawingArea<DB, Shift>) -> Rect {
        let (xs, ys) = area.get_pixel_range();
        Rect {
            x0: xs.start,
            y0: ys.start,
            x1: xs.end,
            y1: ys.end,
        }
    }
}

/// The geometry of one drawn chart.
#[derive(Debug, Clone, PartialEq)]
pub struct Layout {
    /// The plotting area (inside the axes), pixels.
    pub plot: Rect,
    /// The data shown: x range.
    pub x_range: (f64, f64),
    /// The data shown: y range.
    pub y_range: (f64, f64),
    /// The legend's box, pixels (`None` when the chart has no legend).
    pub legend: Option<Rect>,
}

impl Layout {
    /// Data units per pixel along x and along y (equal on an equal-scale plot).
    pub fn units_per_pixel(&self) -> (f64, f64) {
        (
            (self.x_range.1 - self.x_range.0) / f64::from(self.plot.width().max(1)),
            (self.y_range.1 - self.y_range.0) / f64::from(self.plot.height().max(1)),
        )
    }
}

/// The ranges that show the box `(x0, x1) × (y0, y1)` plus `pad` on every side at equal
/// scale in a plotting area of `width` × `height` pixels: the axis with room to spare is
/// widened symmetrically about the box's centre.
pub fn equal_aspect(
    (x0, x1): (f64, f64),
    (y0, y1): (f64, f64),
    pad: f64,
    (width, height): (u32, u32),
) -> ((f64, f64), (f64, f64)) {
    let (mut x0, mut x1, mut y0, mut y1) = (x0 - pad, x1 + pad, y0 - pad, y1 + pad);
    if !(x1 > x0) {
        (x0, x1) = (x0 - 0.5, x0 + 0.5);
    }
    if !(y1 > y0) {
        (y0, y1) = (y0 - 0.5, y0 + 0.5);
    }
    let (w, h) = (f64::from(width.max(1)), f64::from(height.max(1)));
    let scale = ((x1 - x0) / w).max((y1 - y0) / h);
    let (cx, cy) = (0.5 * (x0 + x1), 0.5 * (y0 + y1));
    (
        (cx - 0.5 * scale * w, cx + 0.5 * scale * w),
        (cy - 0.5 * scale * h, cy + 0.5 * scale * h),
    )
}

/// The bounding box of points (non-finite ones skipped); `None` when there is none.
pub fn bounds<'a>(
    points: impl IntoIterator<Item = &'a (f64, f64)>,
) -> Option<((f64, f64), (f64, f64))> {
    let mut b: Option<((f64, f64), (f64, f64))> = None;
    for &(x, y) in points {
        if !(x.is_finite() && y.is_finite()) {
            continue;
        }
        b = Some(match b {
            None => ((x, x), (y, y)),
            Some(((a, c), (d, e))) => ((a.min(x), c.max(x)), (d.min(y), e.max(y))),
        });
    }
    b
}

/// How a legend entry's sample is drawn.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Swatch {
    /// A line of the colour and width.
    Line(RGBColor, u32),
    /// A dashed line of the colour.
    Dashed(RGBColor),
    /// A dot of the colour.
    Dot(RGBColor),
    /// A filled box of the colour (a shaded span).
    Fill(RGBColor),
}

/// One legend entry.
#[derive(Debug, Clone, PartialEq)]
pub struct Entry {
    /// Its text.
    pub name: String,
    /// Its sample.
    pub swatch: Swatch,
}

impl Entry {
    /// An entry.
    pub fn new(name: impl Into<String>, swatch: Swatch) -> Entry {
        Entry {
            name: name.into(),
            swatch,
        }
    }
}

/// Width of the legend column right of a chart, pixels.
pub const LEGEND_WIDTH: u32 = 190;

/// Splits `area` into the chart's part and a legend column of [`LEGEND_WIDTH`] on its
/// right (the column only when there are entries).
pub fn split_for_legend<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    entries: usize,
) -> (DrawingArea<DB, Shift>, Option<DrawingArea<DB, Shift>>) {
    if entries == 0 {
        return (area.clone(), None);
    }
    let (w, _) = area.dim_in_pixel();
    let (chart, legend) = area.split_horizontally(w.saturating_sub(LEGEND_WIDTH));
    (chart, Some(legend))
}

/// Draws `entries` top-down in the legend column `area`, starting at `top` pixels (to
/// line up with the plotting area); returns the box drawn.
pub fn legend_column<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    entries: &[Entry],
    top: i32,
) -> Result<Rect, DrawingAreaErrorKind<DB::ErrorType>> {
    let row = 18;
    let origin = Rect::of(area);
    let (x0, y0) = (8, top.max(0));
    let height = row * entries.len() as i32 + 8;
    let width = LEGEND_WIDTH as i32 - 14;
    area.draw(&Rectangle::new(
        [(x0, y0), (x0 + width, y0 + height)],
        BLACK.mix(0.3),
    ))?;
    for (k, e) in entries.iter().enumerate() {
        let y = y0 + 13 + row * k as i32;
        let (a, b) = ((x0 + 6, y), (x0 + 28, y));
        match e.swatch {
            Swatch::Line(c, w) => {
                area.draw(&PathElement::new(vec![a, b], c.stroke_width(w.max(2))))?;
            }
            Swatch::Dashed(c) => {
                for s in [0, 9, 18] {
                    area.draw(&PathElement::new(
                        vec![(a.0 + s, y), (a.0 + s + 5, y)],
                        c.stroke_width(2),
                    ))?;
                }
            }
            Swatch::Dot(c) => area.draw(&Circle::new((a.0 + 11, y), 3, c.filled()))?,
            Swatch::Fill(c) => {
                area.draw(&Rectangle::new([(a.0, y - 5), (b.0, y + 5)], c.filled()))?;
            }
        }
        area.draw(&Text::new(
            e.name.clone(),
            (x0 + 34, y - 7),
            ("sans-serif", 12).into_font(),
        ))?;
    }
    Ok(Rect {
        x0: origin.x0 + x0,
        y0: origin.y0 + y0,
        x1: origin.x0 + x0 + width,
        y1: origin.y0 + y0 + height,
    })
}

/// The plotting area of a chart that [`ChartBuilder`] would build on `area` with these
/// margins and label areas (it depends on them only, not on the data ranges), pixels.
pub fn plotting_rect<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    margin: u32,
    x_label_area: u32,
    y_label_area: u32,
) -> Rect {
    let chart = ChartBuilder::on(area)
        .margin(margin)
        .x_label_area_size(x_label_area)
        .y_label_area_size(y_label_area)
        .build_cartesian_2d(0.0..1.0, 0.0..1.0);
    match chart {
        Ok(c) => Rect::of(&c.plotting_area().strip_coord_spec()),
        Err(_) => Rect::of(area),
    }
}

/// The plotting-area rectangle of a built chart.
pub fn chart_rect<DB: DrawingBackend, CT: CoordTranslate>(
    chart: &ChartContext<'_, DB, CT>,
) -> Rect {
    Rect::of(&chart.plotting_area().strip_coord_spec())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn equal_aspect_widens_the_short_side_about_the_centre() {
        let ((x0, x1), (y0, y1)) = equal_aspect((0.0, 0.4), (0.0, 0.1), 0.0, (400, 400));
        assert!((x1 - x0 - 0.4).abs() < 1e-12);
        assert!((y1 - y0 - 0.4).abs() < 1e-12);
        assert!((0.5 * (y0 + y1) - 0.05).abs() < 1e-12);
        let ((x0, x1), (y0, y1)) = equal_aspect((0.0, 0.1), (0.0, 0.1), 0.01, (600, 300));
        assert!(((x1 - x0) / 600.0 - (y1 - y0) / 300.0).abs() < 1e-15);
        assert!(x0 <= -0.01 && y0 <= -0.01 + 1e-15);
    }

    #[test]
    fn a_degenerate_box_still_gets_a_range() {
        let ((x0, x1), (y0, y1)) = equal_aspect((1.0, 1.0), (2.0, 2.0), 0.0, (100, 100));
        assert!(x1 > x0 && y1 > y0);
    }

    #[test]
    fn bounds_skip_non_finite_points() {
        let pts = [(0.0, 1.0), (f64::NAN, 5.0), (2.0, -1.0)];
        assert_eq!(bounds(&pts), Some(((0.0, 2.0), (-1.0, 1.0))));
        assert_eq!(bounds(&[]), None);
    }

    #[test]
    fn rects_overlap_only_when_they_share_a_pixel() {
        let a = Rect {
            x0: 0,
            y0: 0,
            x1: 10,
            y1: 10,
        };
        let b = Rect {
            x0: 10,
            y0: 0,
            x1: 20,
            y1: 10,
        };
        assert!(!a.overlaps(&b));
        assert!(a.overlaps(&Rect { x0: 9, ..b }));
    }
}
