//! # teleop-plot — the workspace's one plotting module
//!
//! Every PNG of the workspace is drawn here, with plotters' bitmap backend and the one
//! bundled font (`assets/DejaVuSans.ttf`, registered as `sans-serif`):
//!
//! - [`layout`]: where the plotting area and the legend sit (returned, so tests check the
//!   geometry: equal scale for spatial plots, legends beside the data);
//! - [`spatial`]: the top view of a tool path against its reference, at equal scale, the
//!   transit between passes drawn apart;
//! - [`figure`]: panels of series in a grid, and CSV tables — the experiment suite's
//!   figures (`docs/figures`);
//! - [`run`]: the run folder's plots of `controller demo` (the tool path against the
//!   reference, the state probabilities over time);
//! - [`recording`]: the paper-style plots of an MCAP recording (Fig. 13/16/17): state
//!   log-likelihoods and normalised probabilities with the true sub-task, the gesteme
//!   layer's output, the CUSUM statistic with alarms and true change times, the tool path
//!   against the reference. The `teleop-plot` binary draws them from a run folder or a
//!   recording;
//! - [`percentiles`]: HdrHistogram-style percentile distributions (log-scaled tail axis,
//!   50 % … 99.99 %), baseline against this run: `controller latency`'s pictures.
//!
//! ```
//! use teleop_plot::figure::{draw, Panel, Series, Style};
//! let dir = std::env::temp_dir().join(format!("teleop-plot-doc-{}", std::process::id()));
//! std::fs::create_dir_all(&dir).unwrap();
//! let panel = Panel {
//!     title: "accuracy".into(),
//!     x_label: "gestemes".into(),
//!     y_label: "%".into(),
//!     x_range: (1.0, 3.0),
//!     y_range: (0.0, 100.0),
//!     series: vec![Series::plain("OD", vec![(1.0, 100.0), (2.0, 90.0), (3.0, 80.0)], Style::Line)],
//!     vlines: vec![],
//! };
//! draw(&dir.join("a.png"), "example", &[panel], 1, (400, 300)).unwrap();
//! assert!(std::fs::read(dir.join("a.png")).unwrap().starts_with(b"\x89PNG"));
//! # std::fs::remove_dir_all(&dir).unwrap();
//! ```

#![warn(missing_docs)]

pub mod figure;
pub mod layout;
pub mod percentiles;
pub mod recording;
pub mod run;
pub mod spatial;
