//! The latency benchmark of the loop, behind `controller latency` (the controller binary
//! only dispatches to [`run`] and [`echo`]): it measures with real processes and channels,
//! and decides with the rest of this crate ([`crate::Gate`], [`crate::compare`]). One run is a series of **blocks**, interleaved over the rates
//! (block 1 at 1 kHz, block 1 at 8 kHz, block 2 at 1 kHz, …); each block at rate R is
//!
//! 1. **the references** (half a second), paced at R: the raw iceoryx2 round trip (`raw_round_trip`: a
//!    `PlantStateMsg` to a child, `controller latency-echo`, answered at once with a
//!    `CommandMsg`), and after every answer a fixed CPU kernel timed on the plant's and
//!    controller's CPU (`calibration_loop_cpu`), while a thread on the recogniser's CPU
//!    times the same kernel (`calibration_recognizer_cpu`);
//! 2. **the loop**: `controller demo --clock realtime --rate R` for the block's seconds
//!    (three processes; the first quarter second is warm-up and not counted).
//!
//! Each block gives p50 / p99 / p99.9 per series. The gate divides, block by block, each
//! stage's percentile by its reference's median (sensor-to-command by the raw round
//! trip's, a compute time by the kernel's on its CPU) and compares the median over blocks
//! with the baseline's, with a bootstrap interval and a noise threshold
//! ([`crate::Gate`]). It writes interval
//! logs per series and rate, the block runs' folders, `latency.json` (format version 2)
//! and percentile plots of this run against the baseline.
//!
//! Exit status: 0 no regression, 1 a regression, 2 bad input (a baseline or report of
//! another version, a missing rate or stage, another machine with `--other-machine
//! refuse`, bad arguments), 3 the measurement itself failed.

//!
//! Its seams: [`references`] (the raw round trip, its echo and the calibration kernel),
//! [`blocks`] (one loop block, the series per rate, the run's `latency.json` and interval
//! logs), [`judge`] (the comparison with the baseline, its printout and plots).

mod blocks;
mod judge;
mod references;

pub use references::echo;

use crate::cpus::CpusArg;
use crate::{Injection, LatencyReport, Percentile, Thresholds};
use clap::{Args, ValueEnum};
use std::path::{Path, PathBuf};

/// Seconds at the start of every loop block not counted (processes starting, caches and
/// page tables filling).
pub const WARM_UP_S: f64 = 0.25;

/// How much every threshold is widened when the baseline's machine differs.
pub const OTHER_MACHINE_WIDEN: f64 = 2.0;

/// The gate's defaults: the interval's level and the noise thresholds. Chosen on pilot
/// runs of the short mode on the 2-vCPU development VM (docs/LATENCY.md, "How the
/// thresholds were chosen"); the error rates reported there were measured on other runs.
pub const LEVEL: f64 = 0.99;
/// See [`LEVEL`].
pub const BLOCK_QUANTILE: f64 = 0.25;
/// See [`LEVEL`].
pub const THRESHOLDS: Thresholds = Thresholds {
    p50: 0.5,
    p99: 0.25,
    p999: 0.6,
};
/// The percentiles that fail the run (p99.9 of a block of one or two thousand ticks is
/// its second-largest value: reported, not gated).
pub const GATED: [Percentile; 2] = [Percentile::P50, Percentile::P99];

/// `--mode`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum Mode {
    /// CI, every submission: 5 blocks of 1.5 s per rate.
    Short,
    /// Releases and baselines: 24 blocks of 1.5 s per rate (the same blocks as the short
    /// mode, so that their percentiles compare; about 3½ minutes).
    Long,
}

impl Mode {
    fn name(self) -> &'static str {
        match self {
            Mode::Short => "short",
            Mode::Long => "long",
        }
    }
    fn blocks(self) -> usize {
        match self {
            Mode::Short => 5,
            Mode::Long => 24,
        }
    }
    fn block_seconds(self) -> f64 {
        1.5
    }
}

/// `--other-machine`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum OtherMachine {
    /// Compare anyway, every threshold widened (×2), and say so.
    Widen,
    /// Refuse (exit 2).
    Refuse,
}

// The options of `controller latency`; the command's help text is on the controller's
// `Latency` subcommand (a doc comment here would be clap's too).
#[allow(missing_docs)]
#[derive(Args, Debug, Clone)]
pub struct LatencyArgs {
    /// short: the CI gate (5 blocks of 1.5 s per rate); long: releases
    /// and baselines (24 blocks of 1.5 s per rate).
    #[arg(long, value_enum, default_value = "short")]
    mode: Mode,
    /// Blocks per rate (default: the mode's).
    #[arg(long)]
    blocks: Option<usize>,
    /// Seconds of the loop in each block, warm-up excluded (default: the mode's).
    #[arg(long)]
    block_seconds: Option<f64>,
    /// Seconds of the references in each block (only their medians are used: half a
    /// second holds 500 ticks even at 1 kHz).
    #[arg(long, default_value_t = 0.5)]
    reference_seconds: f64,
    /// Tick rates, Hz, comma-separated (each 8000 divided by a whole number, 100 … 8000).
    #[arg(long, value_delimiter = ',', default_value = "1000,8000")]
    rates: Vec<f64>,
    /// The baseline to compare with (or to write with --update-baseline).
    #[arg(long, default_value = "docs/latency-baseline.json")]
    baseline: PathBuf,
    /// The baselines' history, one JSON line per baseline written (--update-baseline).
    #[arg(long, default_value = "docs/latency-history.jsonl")]
    history: PathBuf,
    /// Write this run's figures as the new baseline (and append them to --history)
    /// instead of comparing.
    #[arg(long)]
    update_baseline: bool,
    /// Measure nothing: compare the latency.json of an earlier run with the baseline.
    #[arg(long, value_name = "LATENCY_JSON", conflicts_with = "update_baseline")]
    compare: Option<PathBuf>,
    /// Output folder (interval logs, latency.json, plots, the blocks' run folders).
    #[arg(long, default_value = "out/latency")]
    out: PathBuf,
    /// Test only: a busy wait of MICROS µs in every tick of one stage —
    /// controller_compute, recognizer_compute or plant_publish (then sensor_to_command) —
    /// to show that the gate catches a slowdown.
    #[arg(long, value_name = "STAGE:MICROS", conflicts_with = "update_baseline")]
    inject: Option<Injection>,
    /// Confidence level of the intervals.
    #[arg(long, default_value_t = LEVEL)]
    level: f64,
    /// Seed of the bootstrap.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// The quantile over blocks that is compared (0.5: the median; lower: the quieter
    /// blocks, as load only adds latency).
    #[arg(long, default_value_t = BLOCK_QUANTILE)]
    block_quantile: f64,
    /// Noise thresholds for p50, p99 and p99.9 (0.25: a ratio up to ×1.25 is noise)
    /// [default: the chosen ones, see docs/LATENCY.md].
    #[arg(long, value_delimiter = ',', num_args = 3, value_name = "P50,P99,P999")]
    noise: Option<Vec<f64>>,
    /// A baseline measured on another machine (fingerprint): widen the thresholds or
    /// refuse.
    #[arg(long, value_enum, default_value = "widen")]
    other_machine: OtherMachine,
    /// Try mlockall and SCHED_FIFO in every process (default: not, as in the baseline).
    #[arg(long)]
    rt: bool,
    /// Where the processes run (passed to `controller demo --cpus`): `auto` pins the plant
    /// and the controller to one CPU, the recogniser to the others; the raw round trip
    /// and the loop CPU's kernel run on the plant's CPU, the other kernel on the
    /// recogniser's; `none` pins nothing.
    #[arg(long, value_enum, default_value = "auto")]
    cpus: CpusArg,
    /// Directory holding plant-sim and recognizer (passed to `controller demo`).
    #[arg(long)]
    bin_dir: Option<PathBuf>,
    /// Do not build the sibling binaries even under cargo.
    #[arg(long)]
    no_build: bool,
}

// The options of `controller latency-echo` (hidden; see `LatencyArgs`).
#[allow(missing_docs)]
#[derive(Args, Debug, Clone)]
pub struct EchoArgs {
    /// Run prefix of the round trip's services.
    #[arg(long)]
    prefix: String,
    /// Try mlockall and SCHED_FIFO.
    #[arg(long)]
    rt: bool,
}

/// Why `controller latency` did not pass; each has its exit status.
#[derive(Debug)]
pub enum Failure {
    /// A gated comparison regressed (1).
    Regression(String),
    /// Bad input: the baseline, an earlier report or an argument (2).
    BadInput(String),
    /// The measurement could not be made (3).
    Measurement(String),
}

impl Failure {
    /// The exit status.
    pub fn code(&self) -> u8 {
        match self {
            Failure::Regression(_) => 1,
            Failure::BadInput(_) => 2,
            Failure::Measurement(_) => 3,
        }
    }
}

impl std::fmt::Display for Failure {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Failure::Regression(m) | Failure::BadInput(m) | Failure::Measurement(m) => {
                f.write_str(m)
            }
        }
    }
}

fn bad(e: impl std::fmt::Display) -> Failure {
    Failure::BadInput(e.to_string())
}

fn failed(e: impl std::fmt::Display) -> Failure {
    Failure::Measurement(e.to_string())
}

/// `controller latency`: check every option, read the baseline, measure (or read
/// `--compare`), then write the baseline (`--update-baseline`) or judge this run against it.
pub fn run(a: &LatencyArgs) -> Result<(), Failure> {
    for r in &a.rates {
        teleop_cli::sim_tick_rate("--rates", *r).map_err(bad)?;
    }
    if let Some(n) = a.blocks {
        teleop_cli::count("--blocks", n).map_err(bad)?;
    }
    if let Some(s) = a.block_seconds {
        teleop_cli::seconds("--block-seconds", s).map_err(bad)?;
    }
    teleop_cli::seconds("--reference-seconds", a.reference_seconds).map_err(bad)?;
    teleop_cli::within("--block-quantile", a.block_quantile, 0.0, 1.0).map_err(bad)?;
    teleop_cli::out_dir("--out", &a.out).map_err(bad)?;
    if let Some(n) = &a.noise {
        if n.len() != 3 || !n.iter().all(|t| t.is_finite() && *t >= 0.0) {
            return Err(bad(format!(
                "--noise {n:?}: three non-negative thresholds (p50,p99,p99.9)"
            )));
        }
    }
    if !(a.level.is_finite() && a.level > 0.5 && a.level < 1.0) {
        return Err(bad(format!(
            "--level {} must be within 0.5 … 1 (exclusive)",
            a.level
        )));
    }
    // Read the baseline first: a missing or broken one fails before a minute of measuring.
    let baseline = if a.update_baseline {
        None
    } else {
        Some(crate::read_report(&a.baseline).map_err(bad)?)
    };
    let (mut measured, plots) = match &a.compare {
        Some(p) => {
            let r = crate::read_report(p).map_err(bad)?;
            (r, p.parent().map_or(PathBuf::from("."), Path::to_path_buf))
        }
        None => {
            let r = blocks::measure(a)?;
            println!("figures written to {}", a.out.display());
            (r, a.out.clone())
        }
    };
    judge::print_figures(&measured);
    let Some(baseline) = baseline else {
        let mut b = measured;
        b.note = format!(
            "Baseline of `controller latency`: {} cores, {}, kernel {}; written by `{}` on {} \
             at commit {}. Stages are compared block by block relative to their references.",
            b.fingerprint.cores,
            b.fingerprint.cpu_model,
            b.fingerprint.kernel,
            b.command,
            b.date,
            b.commit
        );
        write_report(&a.baseline, &b)?;
        crate::append_history(&a.history, &b)
            .map_err(|e| failed(format!("cannot append to {}: {e}", a.history.display())))?;
        println!(
            "baseline written to {}; history appended to {}",
            a.baseline.display(),
            a.history.display()
        );
        return Ok(());
    };
    let verdict = judge::judge(a, &mut measured, &baseline, &plots);
    if a.compare.is_none() {
        // latency.json keeps the comparisons of the run.
        write_report(&a.out.join("latency.json"), &measured)?;
    }
    verdict
}

fn write_report(path: &Path, report: &LatencyReport) -> Result<(), Failure> {
    let text = serde_json::to_string_pretty(report)
        .map_err(|e| failed(format!("cannot encode {}: {e}", path.display())))?;
    std::fs::write(path, text + "\n")
        .map_err(|e| failed(format!("cannot write {}: {e}", path.display())))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn exit_statuses_tell_a_regression_from_bad_input() {
        assert_eq!(Failure::Regression(String::new()).code(), 1);
        assert_eq!(Failure::BadInput(String::new()).code(), 2);
        assert_eq!(Failure::Measurement(String::new()).code(), 3);
    }
}
