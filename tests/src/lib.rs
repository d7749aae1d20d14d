//! # teleop-tests — workspace-level tests and the paper's evaluation
//!
//! This crate holds what needs more than one workspace crate at once. Today that is the
//! **experiment suite** ([`experiments`]): the paper's synthetic evaluation (its §4–5;
//! docs/EXPERIMENTS.md) reproduced with [`plant_sim::synthetic`] as the operator and the
//! `recognizer` library as the system under test, one figure per subcommand of the
//! `experiments` binary. The closed loop's integration tests are in controller/tests; the real-time
//! recogniser never links this crate, so it never links the simulator.
//!
//! - [`synth`] — synthetic data as recognizer datasets (train and held-out test seeds);
//! - [`parallel`] — a tiny scoped worker pool over independent trials;
//! - [`stats`] — mean ± standard deviation over trials;
//! - [`plot`] — CSV and PNG output: `teleop_plot::figure`, the workspace's plotting module;
//! - [`experiments`] — one function per figure and [`experiments::run_all`].
//!
//! ```
//! use teleop_tests::stats::mean_std;
//! let (m, s) = mean_std(&[0.8, 1.0]);
//! assert!((m - 0.9).abs() < 1e-12 && (s - 0.1).abs() < 1e-12);
//! ```
#![warn(missing_docs)]

pub mod experiments;
pub mod parallel;
pub use teleop_plot::figure as plot;
pub mod stats;
pub mod synth;
