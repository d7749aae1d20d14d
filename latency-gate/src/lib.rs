//! # latency-gate — latency regression testing a CI can trust
//!
//! The latency benchmark behind `controller latency` and its statistics. The controller
//! binary only dispatches its `latency` and `latency-echo` commands to [`bench`]; the
//! benchmark starts the loop as processes (`controller demo --clock realtime`, through
//! `teleop-harness`) and reads back what they recorded, so this crate links no part of the
//! controller. Everything it decides is in the other modules, testable without processes:
//!
//! - [`bench`]: the measurement (interleaved blocks of references and loop runs per rate),
//!   the run's `latency.json`, interval logs and plots, and the command's options and exit
//!   statuses ([`bench::LatencyArgs`], [`bench::run`], [`bench::Failure`]);
//! - [`cpus`]: where the loop's processes run ([`cpus::cpu_layout`]), shared with
//!   `controller demo --cpus` so that the references are timed where the loop runs;
//! - [`stats`]: per-block percentiles ([`BlockStats`]: p50, p99, p99.9 of one block of
//!   one series), quantiles, the percentile-bootstrap interval of a ratio of quantile
//!   ratios ([`stats::quantile_ratio`]), and
//!   Mann-Whitney's p-value as a rank-based second opinion;
//! - [`gate`]: the decision ([`Gate::judge`]): a change is a regression only when its
//!   whole interval lies above `1 + threshold`, the noise floor (as criterion does);
//! - [`fingerprint`]: the machine a figure belongs to ([`Fingerprint`]);
//! - [`inject`]: the test-only slowdown `--inject STAGE:MICROS` ([`Injection`]);
//! - [`report`]: `latency.json` and the baseline ([`LatencyReport`], [`FORMAT`] version
//!   [`VERSION`]), [`compare`], and the baseline history ([`append_history`], JSON lines).
//!
//! ## What is compared with what
//!
//! A run is a series of *blocks*; each block times the references (the raw iceoryx2 round
//! trip, and a fixed CPU kernel on each CPU the loop uses) and then the loop, so that the
//! two halves see the same machine. Each stage is set against its own reference
//! ([`STAGES`]): a transport stage against the raw round trip, a compute stage against the
//! kernel on its CPU. The figure compared is [`stats::quantile_ratio`]: the lower
//! quartile over blocks of the stage's percentile over that of the reference's same
//! percentile. A machine twice as slow, or stalled throughout a run, lengthens both and
//! changes nothing; a slower controller changes only its own figure.
//!
//! ```
//! use latency_gate::{Gate, Percentile, Thresholds, Verdict};
//! let gate = Gate {
//!     level: 0.99,
//!     resamples: 2000,
//!     seed: 1,
//!     block_quantile: 0.5,
//!     thresholds: Thresholds { p50: 0.25, p99: 0.25, p999: 0.6 },
//!     gated: vec![Percentile::P50, Percentile::P99],
//!     widen: 1.0,
//! };
//! // Block p99s (stage, reference) of the baseline and of two runs, µs.
//! let blocks = |stage: &[f64]| stage.iter().map(|&s| (s, 4.0)).collect::<Vec<_>>();
//! let baseline = blocks(&[8.0, 8.4, 7.6, 8.2, 7.8, 8.0, 8.1, 7.9]);
//! let same = blocks(&[8.1, 7.9, 8.4, 7.7, 8.0, 8.2]);
//! let slower = blocks(&[12.0, 12.4, 11.6, 12.2, 11.8, 12.1]);
//! assert_eq!(gate.judge(&same, &baseline, Percentile::P99, 0).verdict, Verdict::NoChange);
//! let j = gate.judge(&slower, &baseline, Percentile::P99, 1);
//! assert_eq!(j.verdict, Verdict::Regressed);
//! assert!(j.interval.lo > 1.25 && (j.interval.estimate - 1.5).abs() < 0.05);
//! // The whole machine stalled: stage and reference tails ten times longer, no regression.
//! let stalled: Vec<_> = same.iter().map(|b| (b.0 * 10.0, b.1 * 10.0)).collect();
//! assert!(!gate.judge(&stalled, &baseline, Percentile::P99, 2).verdict.fails());
//! ```

#![warn(missing_docs)]

pub mod bench;
pub mod cpus;
pub mod fingerprint;
pub mod gate;
pub mod hlog;
pub mod inject;
pub mod report;
pub mod stats;

pub use fingerprint::Fingerprint;
pub use gate::{Gate, Judgement, Thresholds, Verdict};
pub use inject::{InjectStage, Injection};
pub use report::{
    append_history, compare, parse_report, percentile_curve, read_report, regressions, Comparison,
    HistoryLine, LatencyReport, Percentiles, RateFigures, ReportError, StageSpec, FORMAT,
    REFERENCES, STAGES, VERSION,
};
pub use stats::{BlockStats, Interval, Percentile};
