//! The verdict: this run against the baseline ([`crate::compare`] under the run's
//! [`Gate`]), printed one comparison a line, and the percentile plots.

use super::{bad, Failure, LatencyArgs, OtherMachine, GATED, OTHER_MACHINE_WIDEN, THRESHOLDS};
use crate::{Comparison, Gate, LatencyReport, Percentile, Thresholds, Verdict, STAGES};
use std::path::Path;

/// The figures of every series and rate, one line each.
pub(super) fn print_figures(report: &LatencyReport) {
    println!("series | rate | p50 µs | p99 µs | p99.9 µs | max µs | count (pooled over blocks)");
    for r in &report.rates {
        for (name, q) in &r.stages {
            println!(
                "{name} | {} Hz | {:.2} | {:.2} | {:.2} | {:.1} | {}",
                r.rate_hz, q.p50, q.p99, q.p999, q.max, q.count
            );
        }
        println!(
            "  loop at {} Hz: {} deadline misses in {} ticks; {} raw answers lost; {} blocks",
            r.rate_hz,
            r.deadline_misses,
            r.ticks,
            r.raw_lost,
            r.blocks.len()
        );
    }
}

/// The gate of this run.
fn gate(a: &LatencyArgs, widen: f64) -> Gate {
    Gate {
        level: a.level,
        resamples: 4000,
        seed: a.seed,
        block_quantile: a.block_quantile,
        thresholds: match a.noise.as_deref() {
            Some([p50, p99, p999]) => Thresholds {
                p50: *p50,
                p99: *p99,
                p999: *p999,
            },
            _ => THRESHOLDS,
        },
        gated: GATED.to_vec(),
        widen,
    }
}

/// Compares `measured` with the baseline, prints the comparisons, draws the plots into
/// `plots`; the regression, if any.
pub(super) fn judge(
    a: &LatencyArgs,
    measured: &mut LatencyReport,
    baseline: &LatencyReport,
    plots: &Path,
) -> Result<(), Failure> {
    let path = a.baseline.display().to_string();
    let differences = measured.fingerprint.differences(&baseline.fingerprint);
    let mut widen = 1.0;
    if !differences.is_empty() {
        let what = format!(
            "{path}: measured on another machine ({}; this run vs the baseline)",
            differences.join("; ")
        );
        match a.other_machine {
            OtherMachine::Refuse => {
                return Err(bad(format!(
                    "{what}; refused (--other-machine refuse): write a baseline on this machine"
                )))
            }
            OtherMachine::Widen => {
                widen = OTHER_MACHINE_WIDEN;
                println!("note: {what}: every threshold widened ×{OTHER_MACHINE_WIDEN}");
            }
        }
    }
    if (measured.block_seconds - baseline.block_seconds).abs() > 1e-9 {
        println!(
            "note: blocks of {} s against the baseline's {} s: a block's percentiles depend on \
             its length (p99.9 most); compare like with like",
            measured.block_seconds, baseline.block_seconds
        );
    }
    let gate = gate(a, widen);
    let comparisons = crate::compare(measured, baseline, &path, &gate).map_err(bad)?;
    println!(
        "stages relative to their references' medians (the raw round trip; the kernel on the same CPU), \
         this run / {path} (commit {}, {}):",
        baseline.commit, baseline.date
    );
    for c in &comparisons {
        let mark = match c.judgement.verdict {
            Verdict::Regressed => "FAIL",
            Verdict::RegressedUngated => "slow",
            _ => "ok  ",
        };
        println!("  {mark} {c}");
    }
    if let Err(e) = draw_plots(plots, measured, baseline, &comparisons) {
        eprintln!("controller latency: plots: {e}");
    }
    let failed: Vec<String> = crate::regressions(&comparisons)
        .iter()
        .map(|c| c.to_string())
        .collect();
    measured.comparisons = comparisons.clone();
    if failed.is_empty() {
        println!("no latency regression");
        Ok(())
    } else {
        Err(Failure::Regression(format!(
            "latency regression in {} of {} comparisons: {}",
            failed.len(),
            comparisons.len(),
            failed.join("; ")
        )))
    }
}

/// The percentile plots: per stage and rate, the stage and its reference, this run
/// against the baseline (`percentiles_<stage>_<rate>hz.png`).
fn draw_plots(
    dir: &Path,
    measured: &LatencyReport,
    baseline: &LatencyReport,
    comparisons: &[Comparison],
) -> Result<(), String> {
    for r in &measured.rates {
        let Some(b) = baseline.rates.iter().find(|b| b.rate_hz == r.rate_hz) else {
            continue;
        };
        for spec in &STAGES {
            let change = comparisons
                .iter()
                .find(|c| {
                    c.stage == spec.name
                        && c.rate_hz == r.rate_hz
                        && c.percentile == Percentile::P99
                })
                .map_or(String::new(), |c| {
                    let i = c.judgement.interval;
                    format!(
                        " — p99 relative to {}: ×{:.2} [{:.2}, {:.2}], {}",
                        spec.reference,
                        i.estimate,
                        i.lo,
                        i.hi,
                        c.judgement.verdict.word()
                    )
                });
            let panel = |name: &str| teleop_plot::percentiles::Distribution {
                title: format!("{name} at {} Hz", r.rate_hz),
                series: vec![
                    (
                        format!("baseline ({}, {})", baseline.commit, baseline.date),
                        b.curves.get(name).cloned().unwrap_or_default(),
                    ),
                    (
                        format!("this run ({})", measured.commit),
                        r.curves.get(name).cloned().unwrap_or_default(),
                    ),
                ],
            };
            let path = dir.join(format!("percentiles_{}_{}hz.png", spec.name, r.rate_hz));
            teleop_plot::percentiles::plot_distributions(
                &path,
                &format!("{} at {} Hz{change}", spec.name, r.rate_hz),
                &[panel(spec.name), panel(spec.reference)],
            )
            .map_err(|e| e.to_string())?;
        }
    }
    Ok(())
}
