//! Figure output: CSV tables and PNG plots of panels (the experiment suite's figures).
//!
//! PNGs are drawn with plotters' bitmap backend; text uses DejaVu Sans, bundled in the
//! workspace's `assets/` (with its licence) and registered with plotters' `ab_glyph`
//! renderer, so everything builds and draws on a machine without system font libraries.

use plotters::prelude::*;
use plotters::style::FontStyle;
use std::path::Path;
use std::sync::Once;

const FONT: &[u8] = include_bytes!("../../assets/DejaVuSans.ttf");

/// Registers the bundled DejaVu Sans as plotters' `sans-serif` (once per process).
pub fn register_font() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| {
        // The bundled file is a valid TrueType font; a failure here is a build defect.
        plotters::style::register_font("sans-serif", FontStyle::Normal, FONT)
            .unwrap_or_else(|_| panic!("bundled DejaVu Sans is not a valid font"));
    });
}

/// How a series is drawn.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Style {
    /// Lines through the points, with circles on them.
    Line,
    /// A staircase (a value held until the next point): time series.
    Step,
    /// Dots only.
    Dots,
}

/// One curve: points, optional ± error per point.
#[derive(Debug, Clone, PartialEq)]
pub struct Series {
    /// Legend text.
    pub name: String,
    /// (x, y) points.
    pub points: Vec<(f64, f64)>,
    /// Standard deviation per point, drawn as an error bar.
    pub err: Option<Vec<f64>>,
    /// Drawing style.
    pub style: Style,
}

impl Series {
    /// A line with error bars.
    pub fn with_err(name: impl Into<String>, points: Vec<(f64, f64, f64)>) -> Series {
        Series {
            name: name.into(),
            err: Some(points.iter().map(|p| p.2).collect()),
            points: points.iter().map(|p| (p.0, p.1)).collect(),
            style: Style::Line,
        }
    }
    /// A plain series in `style`.
    pub fn plain(name: impl Into<String>, points: Vec<(f64, f64)>, style: Style) -> Series {
        Series {
            name: name.into(),
            points,
            err: None,
            style,
        }
    }
}

/// One chart of a figure.
#[derive(Debug, Clone, PartialEq)]
pub struct Panel {
    /// Caption above the chart.
    pub title: String,
    /// X axis label.
    pub x_label: String,
    /// Y axis label.
    pub y_label: String,
    /// X range.
    pub x_range: (f64, f64),
    /// Y range.
    pub y_range: (f64, f64),
    /// The curves.
    pub series: Vec<Series>,
    /// Vertical marker lines: x and a palette index (e.g. true and detected change times).
    pub vlines: Vec<(f64, usize)>,
}

/// Colour `i` of the figure palette (distinct, readable on white).
pub fn colour(i: usize) -> RGBColor {
    const C: [RGBColor; 10] = [
        RGBColor(31, 119, 180),
        RGBColor(255, 127, 14),
        RGBColor(44, 160, 44),
        RGBColor(214, 39, 40),
        RGBColor(148, 103, 189),
        RGBColor(140, 86, 75),
        RGBColor(227, 119, 194),
        RGBColor(127, 127, 127),
        RGBColor(188, 189, 34),
        RGBColor(23, 190, 207),
    ];
    C[i % C.len()]
}

/// Why a figure could not be written.
#[derive(Debug, thiserror::Error)]
pub enum PlotError {
    /// Drawing or encoding the PNG failed.
    #[error("{path}: drawing failed: {message}")]
    Draw {
        /// The PNG.
        path: String,
        /// The backend's message.
        message: String,
    },
    /// Writing a file failed.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: String,
        /// Why.
        source: std::io::Error,
    },
}

/// Draws `panels` in a grid of `columns` into a PNG of `width` × `height` pixels.
pub fn draw(
    path: &Path,
    title: &str,
    panels: &[Panel],
    columns: usize,
    (width, height): (u32, u32),
) -> Result<(), PlotError> {
    register_font();
    let fail = |e: &dyn std::fmt::Display| PlotError::Draw {
        path: path.display().to_string(),
        message: e.to_string(),
    };
    let mut pixels = vec![0u8; width as usize * height as usize * 3];
    {
        let root = BitMapBackend::with_buffer(&mut pixels, (width, height)).into_drawing_area();
        root.fill(&WHITE).map_err(|e| fail(&e))?;
        let root = root
            .titled(title, ("sans-serif", 18))
            .map_err(|e| fail(&e))?;
        let columns = columns.max(1);
        let rows = panels.len().div_ceil(columns).max(1);
        let areas = root.split_evenly((rows, columns));
        for (panel, area) in panels.iter().zip(areas) {
            let (x0, x1) = widen(panel.x_range);
            let (y0, y1) = widen(panel.y_range);
            let mut chart = ChartBuilder::on(&area)
                .caption(&panel.title, ("sans-serif", 14))
                .margin(6)
                .x_label_area_size(30)
                .y_label_area_size(42)
                .build_cartesian_2d(x0..x1, y0..y1)
                .map_err(|e| fail(&e))?;
            chart
                .configure_mesh()
                .x_desc(panel.x_label.as_str())
                .y_desc(panel.y_label.as_str())
                .label_style(("sans-serif", 11))
                .axis_desc_style(("sans-serif", 12))
                .light_line_style(WHITE.mix(0.0))
                .bold_line_style(BLACK.mix(0.08))
                .x_labels(6)
                .y_labels(6)
                .draw()
                .map_err(|e| fail(&e))?;
            for &(x, c) in &panel.vlines {
                let style = ShapeStyle::from(&colour(c).mix(0.6)).stroke_width(1);
                chart
                    .draw_series(std::iter::once(PathElement::new(
                        vec![(x, y0), (x, y1)],
                        style,
                    )))
                    .map_err(|e| fail(&e))?;
            }
            for (i, s) in panel.series.iter().enumerate() {
                let c = colour(i);
                let style = ShapeStyle::from(&c).stroke_width(2);
                let drawn = match s.style {
                    Style::Line => {
                        chart
                            .draw_series(s.points.iter().map(|&p| Circle::new(p, 2, c.filled())))
                            .map_err(|e| fail(&e))?;
                        chart
                            .draw_series(LineSeries::new(s.points.iter().copied(), style))
                            .map_err(|e| fail(&e))?
                    }
                    Style::Step => {
                        let mut pts = Vec::with_capacity(2 * s.points.len());
                        for w in s.points.windows(2) {
                            pts.push(w[0]);
                            pts.push((w[1].0, w[0].1));
                        }
                        pts.extend(s.points.last());
                        chart
                            .draw_series(LineSeries::new(pts, style))
                            .map_err(|e| fail(&e))?
                    }
                    Style::Dots => chart
                        .draw_series(s.points.iter().map(|&p| Circle::new(p, 2, c.filled())))
                        .map_err(|e| fail(&e))?,
                };
                drawn.label(s.name.as_str()).legend(move |(x, y)| {
                    PathElement::new(
                        vec![(x, y), (x + 14, y)],
                        ShapeStyle::from(&c).stroke_width(2),
                    )
                });
                if let Some(err) = &s.err {
                    chart
                        .draw_series(s.points.iter().zip(err).map(|(&(x, y), &e)| {
                            PathElement::new(
                                vec![(x, y - e), (x, y + e)],
                                ShapeStyle::from(&c.mix(0.5)),
                            )
                        }))
                        .map_err(|e| fail(&e))?;
                }
            }
            if panel.series.len() > 1 || panel.series.iter().any(|s| !s.name.is_empty()) {
                chart
                    .configure_series_labels()
                    .background_style(WHITE.mix(0.8))
                    .border_style(BLACK.mix(0.3))
                    .label_font(("sans-serif", 11))
                    .position(SeriesLabelPosition::LowerLeft)
                    .draw()
                    .map_err(|e| fail(&e))?;
            }
        }
        root.present().map_err(|e| fail(&e))?;
    }
    write_png(path, &pixels, width, height)
}

/// Encodes RGB pixels as a PNG: indexed colour when the picture has at most 256 colours
/// (after rounding each channel to 16 levels, invisible in line plots), best compression
/// either way, so that the committed figures stay small.
pub fn write_png(path: &Path, rgb: &[u8], width: u32, height: u32) -> Result<(), PlotError> {
    let io = |source: std::io::Error| PlotError::Io {
        path: path.display().to_string(),
        source,
    };
    let enc_err = |e: png::EncodingError| PlotError::Draw {
        path: path.display().to_string(),
        message: e.to_string(),
    };
    let round = |v: u8| -> u8 { ((u16::from(v) + 8) / 17 * 17).min(255) as u8 };
    let mut palette: Vec<[u8; 3]> = Vec::new();
    let mut index = std::collections::HashMap::new();
    let mut indexed = Vec::with_capacity(rgb.len() / 3);
    for p in rgb.chunks_exact(3) {
        let c = [round(p[0]), round(p[1]), round(p[2])];
        let next = palette.len();
        let i = *index.entry(c).or_insert_with(|| {
            palette.push(c);
            next
        });
        if palette.len() > 256 {
            break;
        }
        indexed.push(i as u8);
    }
    let file = std::fs::File::create(path).map_err(io)?;
    let mut enc = png::Encoder::new(std::io::BufWriter::new(file), width, height);
    enc.set_compression(png::Compression::Best);
    if palette.len() <= 256 {
        enc.set_color(png::ColorType::Indexed);
        enc.set_depth(png::BitDepth::Eight);
        enc.set_palette(palette.concat());
        let mut w = enc.write_header().map_err(enc_err)?;
        w.write_image_data(&indexed).map_err(enc_err)?;
    } else {
        enc.set_color(png::ColorType::Rgb);
        enc.set_depth(png::BitDepth::Eight);
        let mut w = enc.write_header().map_err(enc_err)?;
        w.write_image_data(rgb).map_err(enc_err)?;
    }
    Ok(())
}

fn widen((a, b): (f64, f64)) -> (f64, f64) {
    if (b - a).abs() < 1e-12 {
        (a - 0.5, b + 0.5)
    } else {
        (a, b)
    }
}

/// Writes a CSV table: a header and rows of already formatted cells.
/// A cell holding a comma or a quote is quoted (RFC 4180).
pub fn write_csv(path: &Path, header: &[&str], rows: &[Vec<String>]) -> Result<(), PlotError> {
    let cell = |c: &str| {
        if c.contains([',', '"', '\n']) {
            format!("\"{}\"", c.replace('"', "\"\""))
        } else {
            c.to_string()
        }
    };
    let line = |cells: &mut dyn Iterator<Item = String>| cells.collect::<Vec<_>>().join(",");
    let mut text = line(&mut header.iter().map(|c| cell(c)));
    text.push('\n');
    for r in rows {
        text.push_str(&line(&mut r.iter().map(|c| cell(c))));
        text.push('\n');
    }
    std::fs::write(path, text).map_err(|source| PlotError::Io {
        path: path.display().to_string(),
        source,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_figure_is_a_png_with_its_text_rendered() {
        let dir = std::env::temp_dir().join(format!("teleop-plot-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("t.png");
        let panel = Panel {
            title: "accuracy".into(),
            x_label: "gestemes".into(),
            y_label: "%".into(),
            x_range: (1.0, 3.0),
            y_range: (0.0, 100.0),
            series: vec![Series::with_err(
                "OD",
                vec![(1.0, 100.0, 0.0), (2.0, 90.0, 5.0), (3.0, 80.0, 4.0)],
            )],
            vlines: vec![(2.0, 3)],
        };
        draw(&path, "test", &[panel.clone(), panel], 2, (400, 200)).unwrap();
        let bytes = std::fs::read(&path).unwrap();
        assert_eq!(&bytes[1..4], b"PNG");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
