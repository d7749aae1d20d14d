//! # latency-gate — latency regression testing a CI can trust
//!
//! The statistics behind `controller latency` (the measuring stays in the controller
//! binary; everything it decides is here, testable without processes):
//!
//! - [`stats`]: per-block percentiles ([`BlockStats`]: p50, p99, p99.9 of one block of
//!   one series), medians, the percentile-bootstrap interval of a ratio of medians, and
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
//! two halves see the same machine. Each stage is divided, block by block, by its own
//! reference ([`STAGES`]): a transport stage by the raw round trip, a compute stage by
//! the kernel on its CPU. A machine twice as slow doubles both and changes nothing; a
//! slower controller changes only its own ratio.
//!
//! ```
//! use latency_gate::{Gate, Percentile, Thresholds, Verdict};
//! let gate = Gate {
//!     level: 0.99,
//!     resamples: 2000,
//!     seed: 1,
//!     thresholds: Thresholds { p50: 0.25, p99: 0.25, p999: 0.6 },
//!     gated: vec![Percentile::P50, Percentile::P99],
//!     widen: 1.0,
//! };
//! // Normalised block p99s (stage / reference) of the baseline and of two runs.
//! let baseline = [2.0, 2.1, 1.9, 2.05, 1.95, 2.0, 2.02, 1.98];
//! let same = [2.03, 1.97, 2.1, 1.92, 2.0, 2.04];
//! let slower = [3.0, 3.1, 2.9, 3.05, 2.95, 3.02];
//! assert_eq!(gate.judge(&same, &baseline, Percentile::P99, 0).verdict, Verdict::NoChange);
//! let j = gate.judge(&slower, &baseline, Percentile::P99, 1);
//! assert_eq!(j.verdict, Verdict::Regressed);
//! assert!(j.interval.lo > 1.25 && (j.interval.estimate - 1.5).abs() < 0.05);
//! ```

#![warn(missing_docs)]

pub mod fingerprint;
pub mod gate;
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
