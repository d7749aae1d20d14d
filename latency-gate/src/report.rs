//! `latency.json` and the baseline (one format, versioned), the comparison of a run with
//! a baseline, and the baseline history (JSON lines).

use crate::fingerprint::Fingerprint;
use crate::gate::{Gate, Judgement, Verdict};
use crate::stats::{quantile_of_sorted, BlockStats, Pair, Percentile};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::io::Write;
use std::path::Path;

/// The format name of `latency.json` and of the baseline file.
pub const FORMAT: &str = "teleop-latency";
/// Their version. 2: blocks, calibration references, fingerprint, commit, curves
/// (version 1 had pooled percentiles only, compared as ratios to the raw round trip).
pub const VERSION: u32 = 2;

/// The raw iceoryx2 round trip (no computation), the transport stages' reference.
pub const RAW_ROUND_TRIP: &str = "raw_round_trip";
/// The calibration kernel timed on the plant's and controller's CPU.
pub const CALIBRATION_LOOP_CPU: &str = "calibration_loop_cpu";
/// The calibration kernel timed on the recogniser's CPU.
pub const CALIBRATION_RECOGNIZER_CPU: &str = "calibration_recognizer_cpu";
/// The references, measured in the reference half of every block.
pub const REFERENCES: [&str; 3] = [
    RAW_ROUND_TRIP,
    CALIBRATION_LOOP_CPU,
    CALIBRATION_RECOGNIZER_CPU,
];

/// A loop stage and what it is judged against.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct StageSpec {
    /// The stage (a key of the loop's summary).
    pub name: &'static str,
    /// Its reference: the raw round trip for transport, a calibration kernel on the same
    /// CPU for compute.
    pub reference: &'static str,
}

/// The loop's stages.
pub const STAGES: [StageSpec; 3] = [
    StageSpec {
        name: "sensor_to_command",
        reference: RAW_ROUND_TRIP,
    },
    StageSpec {
        name: "controller_compute",
        reference: CALIBRATION_LOOP_CPU,
    },
    StageSpec {
        name: "recognizer_compute",
        reference: CALIBRATION_RECOGNIZER_CPU,
    },
];

/// Pooled percentiles of one series over all blocks of a rate, µs.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Percentiles {
    /// Median.
    pub p50: f64,
    /// 99th percentile.
    pub p99: f64,
    /// 99.9th percentile.
    pub p999: f64,
    /// Largest value.
    pub max: f64,
    /// Samples.
    pub count: u64,
}

impl Percentiles {
    /// Of sorted samples in ns; `None` when empty.
    pub fn of_sorted_ns(sorted: &[u64]) -> Option<Percentiles> {
        let last = *sorted.last()?;
        let us = |q: f64| quantile_of_sorted(sorted, q) as f64 / 1000.0;
        Some(Percentiles {
            p50: us(0.5),
            p99: us(0.99),
            p999: us(0.999),
            max: last as f64 / 1000.0,
            count: sorted.len() as u64,
        })
    }
}

/// The percentile distribution of sorted samples (ns) as (percentile %, µs) points, for
/// the HdrHistogram-style plot: 50 % … 99.99 %, evenly spaced in log10(1 / (1 − q)).
pub fn percentile_curve(sorted: &[u64]) -> Vec<[f64; 2]> {
    if sorted.is_empty() {
        return Vec::new();
    }
    let (from, to, steps) = (2f64.log10(), 4.0, 37);
    (0..=steps)
        .map(|k| {
            let x = from + (to - from) * k as f64 / steps as f64;
            let q = 1.0 - 10f64.powf(-x);
            [q * 100.0, quantile_of_sorted(sorted, q) as f64 / 1000.0]
        })
        .collect()
}

/// One rate's figures.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RateFigures {
    /// The tick rate, Hz.
    pub rate_hz: f64,
    /// Pooled over the blocks, per series (the references and the stages).
    pub stages: BTreeMap<String, Percentiles>,
    /// Pooled percentile distribution per series: (percentile %, µs).
    #[serde(default)]
    pub curves: BTreeMap<String, Vec<[f64; 2]>>,
    /// Per block, per series: the statistics the decision uses.
    pub blocks: Vec<BTreeMap<String, BlockStats>>,
    /// The loop's deadline misses, over all blocks.
    pub deadline_misses: u64,
    /// The loop's ticks, over all blocks.
    pub ticks: u64,
    /// Raw round-trip answers lost (the echo fell a whole buffer behind).
    pub raw_lost: u64,
}

/// One comparison of a stage with the baseline.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Comparison {
    /// The stage.
    pub stage: String,
    /// What its block statistics were divided by.
    pub reference: String,
    /// The rate, Hz.
    pub rate_hz: f64,
    /// The percentile.
    pub percentile: Percentile,
    /// Blocks of this run and of the baseline.
    pub blocks: (usize, usize),
    /// The outcome.
    pub judgement: Judgement,
}

impl std::fmt::Display for Comparison {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let j = &self.judgement;
        write!(
            f,
            "{} at {} Hz, {} (relative to {}): ×{:.3} [{:.3}, {:.3}] ({:.0} % interval, {} vs {} \
             blocks), threshold ×{:.3}: {}",
            self.stage,
            self.rate_hz,
            self.percentile,
            self.reference,
            j.interval.estimate,
            j.interval.lo,
            j.interval.hi,
            j.interval.level * 100.0,
            self.blocks.0,
            self.blocks.1,
            1.0 + j.threshold,
            j.verdict.word()
        )
    }
}

/// `latency.json`, and the baseline file (the same format).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LatencyReport {
    /// [`FORMAT`].
    pub format: String,
    /// [`VERSION`].
    pub version: u32,
    /// Where it was measured.
    pub fingerprint: Fingerprint,
    /// The commit measured (`git describe --always --dirty`), or `unknown`.
    pub commit: String,
    /// UTC date of the run, YYYY-MM-DD.
    pub date: String,
    /// The command line that measured it.
    pub command: String,
    /// `short` (CI) or `long` (releases, baselines).
    pub mode: String,
    /// Seconds of the loop in each block.
    pub block_seconds: f64,
    /// Blocks per rate.
    pub blocks_per_rate: usize,
    /// The injected slowdown (`--inject`), empty when none: a baseline never has one.
    #[serde(default)]
    pub inject: String,
    /// Free text.
    #[serde(default)]
    pub note: String,
    /// Per rate.
    pub rates: Vec<RateFigures>,
    /// The comparisons with the baseline (in `latency.json` of a compared run).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub comparisons: Vec<Comparison>,
}

/// Why a latency report or baseline could not be used. Every one is bad input: the
/// command exits with status 2 on it (a regression is 1).
#[derive(Debug, thiserror::Error)]
pub enum ReportError {
    /// The file could not be read.
    #[error("cannot read {path}: {source} (write a baseline with `controller latency --mode long --update-baseline`)")]
    Read {
        /// The file.
        path: String,
        /// Why.
        source: std::io::Error,
    },
    /// It is not JSON, or not of the format's shape.
    #[error("{path}: not a latency report: {detail}")]
    Parse {
        /// The file.
        path: String,
        /// serde's message.
        detail: String,
    },
    /// Another format or version.
    #[error("{path}: format {format:?} version {version}; expected {FORMAT:?} version {VERSION} (refresh it with `controller latency --mode long --update-baseline`)")]
    Format {
        /// The file.
        path: String,
        /// Its format name.
        format: String,
        /// Its version.
        version: u64,
    },
    /// A rate or stage is missing, too few blocks, or a figure is not a positive number.
    #[error("{path}: {detail}")]
    Content {
        /// The file (or "this run").
        path: String,
        /// What is missing or wrong.
        detail: String,
    },
}

/// Reads and checks a latency report (the baseline or an earlier `latency.json`).
pub fn read_report(path: &Path) -> Result<LatencyReport, ReportError> {
    let p = path.display().to_string();
    let text = std::fs::read_to_string(path).map_err(|source| ReportError::Read {
        path: p.clone(),
        source,
    })?;
    parse_report(&text, &p)
}

/// Parses and checks a latency report's text (`path` names it in errors).
pub fn parse_report(text: &str, path: &str) -> Result<LatencyReport, ReportError> {
    let parse = |e: serde_json::Error| ReportError::Parse {
        path: path.to_string(),
        detail: e.to_string(),
    };
    // The format and version first: a report of another version fails on them, not on
    // the first field it lacks.
    let value: serde_json::Value = serde_json::from_str(text).map_err(parse)?;
    let format = value["format"].as_str().unwrap_or("").to_string();
    let version = value["version"].as_u64().unwrap_or(0);
    if format != FORMAT || version != VERSION as u64 {
        return Err(ReportError::Format {
            path: path.to_string(),
            format,
            version,
        });
    }
    let report: LatencyReport = serde_json::from_value(value).map_err(parse)?;
    let bad = |detail: String| ReportError::Content {
        path: path.to_string(),
        detail,
    };
    for r in &report.rates {
        if !(r.rate_hz.is_finite() && r.rate_hz > 0.0) {
            return Err(bad(format!(
                "rate_hz = {} is not a positive number",
                r.rate_hz
            )));
        }
        for (k, block) in r.blocks.iter().enumerate() {
            for (series, s) in block {
                for p in Percentile::ALL {
                    let v = s.get(p);
                    // Compute times round to 0 µs only if the clock is broken; every value
                    // is divided by or divides another.
                    if !(v.is_finite() && v > 0.0) {
                        return Err(bad(format!(
                            "{series} at {} Hz, block {k}: {p} = {v} is not a positive number",
                            r.rate_hz
                        )));
                    }
                }
            }
        }
    }
    Ok(report)
}

/// The fewest blocks a comparison accepts on either side.
pub const MIN_BLOCKS: usize = 3;

/// The blocks of one stage and percentile at one rate: per block, (the stage's
/// percentile, its reference's same percentile); `what` names the report in errors.
///
/// Why the reference's same percentile, set against the stage's over the whole run
/// ([`crate::stats::quantile_ratio`]) rather than block by block: a tail is set by when a
/// neighbour preempts. When the machine stalls a whole run (on the VM under four parallel
/// builds: every block's controller p99 155–224 µs against 10–12 µs quiet), the kernel's
/// tail stalls with it (29–144 µs against 4 µs) and cancels it; its median (2.8 µs) would
/// not. But within one block the reference's half and the loop's half are preempted at
/// different moments, so a block-by-block ratio of tails doubles the noise (the baseline's
/// block controller p99 / kernel p99 at 8 kHz spread 0.44–7.2).
pub fn normalised(
    r: &RateFigures,
    spec: &StageSpec,
    p: Percentile,
    what: &str,
) -> Result<Vec<Pair>, ReportError> {
    let missing = |detail: String| ReportError::Content {
        path: what.to_string(),
        detail,
    };
    if r.blocks.len() < MIN_BLOCKS {
        return Err(missing(format!(
            "{} blocks at {} Hz; a comparison needs at least {MIN_BLOCKS}",
            r.blocks.len(),
            r.rate_hz
        )));
    }
    r.blocks
        .iter()
        .enumerate()
        .map(|(k, b)| {
            let get = |name: &str| {
                b.get(name).ok_or_else(|| {
                    missing(format!("no stage {name} at {} Hz (block {k})", r.rate_hz))
                })
            };
            Ok((get(spec.name)?.get(p), get(spec.reference)?.get(p)))
        })
        .collect()
}

/// Compares every stage of `current` with `baseline` (`baseline_path` names it in
/// errors): for each rate of `current`, each of [`STAGES`] and each percentile. A rate or
/// stage missing from either is an error, not a pass.
pub fn compare(
    current: &LatencyReport,
    baseline: &LatencyReport,
    baseline_path: &str,
    gate: &Gate,
) -> Result<Vec<Comparison>, ReportError> {
    let mut out = Vec::new();
    for c in &current.rates {
        let b = baseline
            .rates
            .iter()
            .find(|b| b.rate_hz == c.rate_hz)
            .ok_or_else(|| ReportError::Content {
                path: baseline_path.to_string(),
                detail: format!(
                    "no figures at {} Hz (it has {}; refresh it with --update-baseline)",
                    c.rate_hz,
                    baseline
                        .rates
                        .iter()
                        .map(|r| format!("{} Hz", r.rate_hz))
                        .collect::<Vec<_>>()
                        .join(", ")
                ),
            })?;
        for spec in &STAGES {
            for p in Percentile::ALL {
                let now = normalised(c, spec, p, "this run")?;
                let then = normalised(b, spec, p, baseline_path)?;
                let judgement = gate.judge(&now, &then, p, out.len() as u64);
                out.push(Comparison {
                    stage: spec.name.to_string(),
                    reference: spec.reference.to_string(),
                    rate_hz: c.rate_hz,
                    percentile: p,
                    blocks: (now.len(), then.len()),
                    judgement,
                });
            }
        }
    }
    Ok(out)
}

/// The comparisons that fail the run.
pub fn regressions(comparisons: &[Comparison]) -> Vec<&Comparison> {
    comparisons
        .iter()
        .filter(|c| c.judgement.verdict == Verdict::Regressed)
        .collect()
}

/// The quantile over blocks of the history's figures (the gate's default).
pub const HISTORY_QUANTILE: f64 = 0.25;

/// One line of the baseline history: what a baseline said, small enough to keep them all.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct HistoryLine {
    /// UTC date.
    pub date: String,
    /// The commit measured.
    pub commit: String,
    /// Where.
    pub fingerprint: Fingerprint,
    /// How (`short` / `long`).
    pub mode: String,
    /// Blocks per rate.
    pub blocks_per_rate: usize,
    /// Per rate: pooled percentiles per series, and each stage's
    /// [`crate::stats::quantile_ratio`] per percentile (at [`HISTORY_QUANTILE`]), the
    /// figure the gate compares.
    pub rates: Vec<HistoryRate>,
}

/// One rate of a [`HistoryLine`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct HistoryRate {
    /// Hz.
    pub rate_hz: f64,
    /// Pooled, per series.
    pub stages: BTreeMap<String, Percentiles>,
    /// Per stage, per percentile name: [`crate::stats::quantile_ratio`] of its blocks.
    pub normalised: BTreeMap<String, BTreeMap<String, f64>>,
}

impl HistoryLine {
    /// The history line of a report.
    pub fn of(report: &LatencyReport) -> HistoryLine {
        let rates = report
            .rates
            .iter()
            .map(|r| {
                let mut normalised_medians = BTreeMap::new();
                for spec in &STAGES {
                    let mut per = BTreeMap::new();
                    for p in Percentile::ALL {
                        if let Ok(v) = normalised(r, spec, p, "") {
                            per.insert(
                                p.name().to_string(),
                                crate::stats::quantile_ratio(&v, HISTORY_QUANTILE),
                            );
                        }
                    }
                    normalised_medians.insert(spec.name.to_string(), per);
                }
                HistoryRate {
                    rate_hz: r.rate_hz,
                    stages: r.stages.clone(),
                    normalised: normalised_medians,
                }
            })
            .collect();
        HistoryLine {
            date: report.date.clone(),
            commit: report.commit.clone(),
            fingerprint: report.fingerprint.clone(),
            mode: report.mode.clone(),
            blocks_per_rate: report.blocks_per_rate,
            rates,
        }
    }
}

/// Appends `report`'s [`HistoryLine`] to the JSON-lines file `path` (created if absent).
pub fn append_history(path: &Path, report: &LatencyReport) -> std::io::Result<()> {
    let line = serde_json::to_string(&HistoryLine::of(report)).map_err(std::io::Error::other)?;
    let mut f = std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(path)?;
    writeln!(f, "{line}")
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::gate::Thresholds;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;
    use rand_distr::{Distribution, LogNormal};

    pub(crate) fn gate() -> Gate {
        Gate {
            level: 0.99,
            resamples: 1000,
            seed: 3,
            block_quantile: 0.5,
            thresholds: Thresholds {
                p50: 0.25,
                p99: 0.25,
                p999: 0.6,
            },
            gated: vec![Percentile::P50, Percentile::P99],
            widen: 1.0,
        }
    }

    fn stats(rng: &mut ChaCha8Rng, p50: f64) -> BlockStats {
        let d = LogNormal::new(0.0, 0.04).unwrap();
        let f = d.sample(rng);
        BlockStats {
            p50: p50 * f,
            p99: 3.0 * p50 * f,
            p999: 6.0 * p50 * d.sample(rng),
            count: 1000,
        }
    }

    /// A report of `blocks` blocks at 1 kHz, every stage's times multiplied by its
    /// factor in `slow` (stage name → factor).
    pub(crate) fn report(seed: u64, blocks: usize, slow: &[(&str, f64)]) -> LatencyReport {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let factor = |name: &str| slow.iter().find(|s| s.0 == name).map_or(1.0, |s| s.1);
        let typical = [
            (RAW_ROUND_TRIP, 20.0),
            (CALIBRATION_LOOP_CPU, 5.0),
            (CALIBRATION_RECOGNIZER_CPU, 5.0),
            ("sensor_to_command", 30.0),
            ("controller_compute", 7.0),
            ("recognizer_compute", 0.3),
        ];
        let blocks = (0..blocks)
            .map(|_| {
                typical
                    .iter()
                    .map(|(n, p50)| {
                        let mut s = stats(&mut rng, *p50);
                        let f = factor(n);
                        s.p50 *= f;
                        s.p99 *= f;
                        s.p999 *= f;
                        (n.to_string(), s)
                    })
                    .collect()
            })
            .collect();
        LatencyReport {
            format: FORMAT.into(),
            version: VERSION,
            fingerprint: Fingerprint {
                cpu_model: "test".into(),
                cores: 2,
                kernel: "6".into(),
                realtime_scheduling: false,
                cpu_pinning: String::new(),
            },
            commit: "abc".into(),
            date: "2026-12-18".into(),
            command: "test".into(),
            mode: "short".into(),
            block_seconds: 1.0,
            blocks_per_rate: 8,
            inject: String::new(),
            note: String::new(),
            rates: vec![RateFigures {
                rate_hz: 1000.0,
                stages: BTreeMap::new(),
                curves: BTreeMap::new(),
                blocks,
                deadline_misses: 0,
                ticks: 8000,
                raw_lost: 0,
            }],
            comparisons: Vec::new(),
        }
    }

    #[test]
    fn a_slow_stage_fails_exactly_its_comparisons_and_a_same_run_passes() {
        let baseline = report(1, 20, &[]);
        for seed in 10..30 {
            let same = compare(&report(seed, 8, &[]), &baseline, "b.json", &gate()).unwrap();
            assert_eq!(same.len(), 9);
            assert!(regressions(&same).is_empty(), "{seed}: {same:#?}");
            let slow = report(seed, 8, &[("controller_compute", 1.5)]);
            let c = compare(&slow, &baseline, "b.json", &gate()).unwrap();
            let failed: Vec<String> = regressions(&c)
                .iter()
                .map(|c| format!("{} {}", c.stage, c.percentile))
                .collect();
            assert_eq!(
                failed,
                ["controller_compute p50", "controller_compute p99"],
                "{seed}"
            );
        }
    }

    #[test]
    fn a_slower_machine_is_not_a_regression() {
        // Every series (references included) 1.6 times slower: the ratios are unchanged.
        let all: Vec<(&str, f64)> = REFERENCES
            .iter()
            .copied()
            .chain(STAGES.iter().map(|s| s.name))
            .map(|n| (n, 1.6))
            .collect();
        let c = compare(&report(5, 8, &all), &report(1, 20, &[]), "b.json", &gate()).unwrap();
        assert!(regressions(&c).is_empty(), "{c:#?}");
    }

    #[test]
    fn the_failure_names_stage_rate_percentile_change_interval_and_threshold() {
        let c = compare(
            &report(2, 8, &[("sensor_to_command", 2.0)]),
            &report(1, 20, &[]),
            "b.json",
            &gate(),
        )
        .unwrap();
        let text = regressions(&c)[0].to_string();
        assert!(
            text.starts_with("sensor_to_command at 1000 Hz, p50 (relative to raw_round_trip): ×"),
            "{text}"
        );
        for needle in [
            "] (99 % interval, 8 vs 20 blocks), threshold ×1.250: REGRESSED",
            " [",
        ] {
            assert!(text.contains(needle), "{needle}: {text}");
        }
    }

    #[test]
    fn missing_rates_stages_and_blocks_are_errors_not_passes() {
        let mut other_rate = report(2, 8, &[]);
        other_rate.rates[0].rate_hz = 8000.0;
        let e = compare(&other_rate, &report(1, 20, &[]), "b.json", &gate()).unwrap_err();
        assert_eq!(
            e.to_string(),
            "b.json: no figures at 8000 Hz (it has 1000 Hz; refresh it with --update-baseline)"
        );
        let mut no_stage = report(1, 20, &[]);
        no_stage.rates[0].blocks[4].remove("recognizer_compute");
        let e = compare(&report(2, 8, &[]), &no_stage, "b.json", &gate()).unwrap_err();
        assert_eq!(
            e.to_string(),
            "b.json: no stage recognizer_compute at 1000 Hz (block 4)"
        );
        let e = compare(&report(2, 2, &[]), &report(1, 20, &[]), "b.json", &gate()).unwrap_err();
        assert!(e.to_string().contains("2 blocks at 1000 Hz"), "{e}");
    }

    #[test]
    fn reports_of_another_version_or_with_bad_figures_are_refused() {
        let good = report(1, 4, &[]);
        let text = serde_json::to_string(&good).unwrap();
        assert_eq!(parse_report(&text, "g.json").unwrap(), good);
        let v1 = text.replace("\"version\":2", "\"version\":1");
        let e = parse_report(&v1, "v1.json").unwrap_err();
        assert!(matches!(e, ReportError::Format { version: 1, .. }), "{e}");
        assert!(e.to_string().starts_with("v1.json: format \"teleop-latency\" version 1; expected \"teleop-latency\" version 2"), "{e}");
        let e = parse_report("{ nope", "bad.json").unwrap_err();
        assert!(
            e.to_string().starts_with("bad.json: not a latency report"),
            "{e}"
        );
        let mut zero = good.clone();
        zero.rates[0].blocks[1].get_mut(RAW_ROUND_TRIP).unwrap().p99 = 0.0;
        let e = parse_report(&serde_json::to_string(&zero).unwrap(), "z.json").unwrap_err();
        assert_eq!(
            e.to_string(),
            "z.json: raw_round_trip at 1000 Hz, block 1: p99 = 0 is not a positive number"
        );
    }

    #[test]
    fn the_history_keeps_one_line_per_baseline() {
        let dir = std::env::temp_dir().join(format!("latency-gate-history-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("history.jsonl");
        let _ = std::fs::remove_file(&path);
        append_history(&path, &report(1, 5, &[])).unwrap();
        append_history(&path, &report(2, 5, &[("controller_compute", 2.0)])).unwrap();
        let lines: Vec<HistoryLine> = std::fs::read_to_string(&path)
            .unwrap()
            .lines()
            .map(|l| serde_json::from_str(l).unwrap())
            .collect();
        assert_eq!(lines.len(), 2);
        let ratio = |l: &HistoryLine| l.rates[0].normalised["controller_compute"]["p99"];
        assert!(ratio(&lines[1]) / ratio(&lines[0]) > 1.7, "{lines:?}");
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn curves_span_the_median_to_the_four_nines() {
        let sorted: Vec<u64> = (1..=100_000).map(|x| x * 10).collect();
        let c = percentile_curve(&sorted);
        assert!((c[0][0] - 50.0).abs() < 1e-9 && (c[c.len() - 1][0] - 99.99).abs() < 1e-9);
        assert!((c[0][1] - 500.0).abs() < 0.1, "{:?}", c[0]);
        assert!(
            (c[c.len() - 1][1] - 999.9).abs() < 0.1,
            "{:?}",
            c[c.len() - 1]
        );
        assert!(c.windows(2).all(|w| w[0][1] <= w[1][1]));
    }
}
