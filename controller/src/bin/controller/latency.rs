//! `controller latency`: the latency benchmark of the loop and its regression check.
//!
//! In one run, for every rate:
//!
//! 1. **the raw iceoryx2 round trip** (`raw_round_trip`): this process sends a
//!    `PlantStateMsg` to a child (`controller latency-echo`, hidden) that answers at once
//!    with a `CommandMsg` — the loop's channels, event wake-ups and message sizes, nothing
//!    computed — paced at the rate with absolute deadlines; half of it before the loop,
//!    half after, pooled (so that it sees the same machine load as the loop);
//! 2. **the loop**: `controller demo --clock realtime --rate R` (three processes), its
//!    sensor-to-command latency (state published → command received by the plant) and the
//!    recogniser's and the controller's compute times.
//!
//! It writes the HdrHistogram interval logs (`raw_round_trip_<R>hz.hlog`, and the demo's
//! `loop_<R>hz/latency_<stage>.hlog`) and `latency.json` (percentiles, µs), then compares
//! with the baseline file. The machine is shared and noisy, so absolute microseconds are
//! not compared: for each stage and for p99 and p99.9 the **ratio** stage / raw round trip
//! of this run is compared with the baseline's ratio, and the check fails when it grew by
//! more than `--factor`.

use crate::demo::{cpu_layout, CpusArg};
use clap::Args;
use hdrhistogram::serialization::interval_log::{IntervalLogWriterBuilder, Tag};
use hdrhistogram::serialization::V2DeflateSerializer;
use hdrhistogram::Histogram;
use serde::{Deserialize, Serialize};
use shm_types::messages::{CommandMsg, PlantStateMsg};
use shm_types::rt;
use shm_types::services::{node, unique_run_prefix, Inbox, Outbox, ServiceNames};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::Duration;

/// The stage every other is measured against.
pub const REFERENCE: &str = "raw_round_trip";
/// The loop's stages, compared with the baseline relative to [`REFERENCE`].
pub const STAGES: [&str; 3] = [
    "sensor_to_command",
    "recognizer_compute",
    "controller_compute",
];
/// The format name of `latency.json` and of the baseline file.
pub const FORMAT: &str = "teleop-latency";
/// Their version.
pub const VERSION: u32 = 1;

#[derive(Args, Debug, Clone)]
pub struct LatencyArgs {
    /// Seconds of each measurement (per rate: the raw round trip, then the loop).
    #[arg(long, default_value_t = 10.0)]
    seconds: f64,
    /// Tick rates, Hz, comma-separated (each up to 8000, a whole number of 125 µs).
    #[arg(long, value_delimiter = ',', default_value = "1000,8000")]
    rates: Vec<f64>,
    /// The baseline to compare with (or to write with --update-baseline).
    #[arg(long, default_value = "docs/latency-baseline.json")]
    baseline: PathBuf,
    /// Largest allowed growth of a stage's p99 or p99.9 ratio to the raw round trip (2 =
    /// the ratio may double).
    #[arg(long, default_value_t = 2.0)]
    factor: f64,
    /// Write this run's figures as the new baseline instead of comparing.
    #[arg(long)]
    update_baseline: bool,
    /// Measure nothing: compare the latency.json of an earlier run with the baseline.
    #[arg(long, value_name = "LATENCY_JSON", conflicts_with = "update_baseline")]
    compare: Option<PathBuf>,
    /// Output folder (histogram logs, latency.json, the loop's run folders).
    #[arg(long, default_value = "out/latency")]
    out: PathBuf,
    /// Try mlockall and SCHED_FIFO in every process (default: not, as in the baseline).
    #[arg(long)]
    rt: bool,
    /// Where the processes run (passed to `controller demo --cpus`): `auto` pins the plant
    /// and the controller to one CPU, the recogniser to the others, and the raw round
    /// trip's two ends to the plant's CPU, so that both sides of the ratio cross the same
    /// (no) CPU boundary; `none` pins nothing.
    #[arg(long, value_enum, default_value = "auto")]
    cpus: CpusArg,
    /// Directory holding plant-sim and recognizer (passed to `controller demo`).
    #[arg(long)]
    bin_dir: Option<PathBuf>,
    /// Do not build the sibling binaries even under cargo.
    #[arg(long)]
    no_build: bool,
}

#[derive(Args, Debug, Clone)]
pub struct EchoArgs {
    /// Run prefix of the round trip's services.
    #[arg(long)]
    prefix: String,
    /// Try mlockall and SCHED_FIFO.
    #[arg(long)]
    rt: bool,
}

/// Percentiles of one stage, µs.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Percentiles {
    pub p50: f64,
    pub p99: f64,
    pub p999: f64,
    pub max: f64,
    pub count: u64,
}

impl Percentiles {
    /// The percentiles of a histogram of nanoseconds.
    pub fn of(h: &Histogram<u64>) -> Percentiles {
        let us = |v: u64| v as f64 / 1000.0;
        Percentiles {
            p50: us(h.value_at_quantile(0.5)),
            p99: us(h.value_at_quantile(0.99)),
            p999: us(h.value_at_quantile(0.999)),
            max: us(h.max()),
            count: h.len(),
        }
    }

    fn get(&self, percentile: &str) -> f64 {
        match percentile {
            "p99" => self.p99,
            _ => self.p999,
        }
    }
}

/// One rate's figures.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RateFigures {
    pub rate_hz: f64,
    /// Per stage ([`REFERENCE`] and [`STAGES`]).
    pub stages: BTreeMap<String, Percentiles>,
    /// The loop's deadline misses and ticks.
    pub deadline_misses: u64,
    pub ticks: u64,
    /// Raw round-trip answers lost (the echo fell a whole buffer behind).
    pub raw_lost: u64,
}

/// Where the figures were measured.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Machine {
    pub cpu: String,
    pub cores: usize,
}

/// `latency.json`, and the baseline file (the same format).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LatencyReport {
    pub format: String,
    pub version: u32,
    pub machine: Machine,
    /// UTC date of the run, YYYY-MM-DD.
    pub date: String,
    /// The command line that measured it.
    pub command: String,
    pub seconds: f64,
    pub realtime_scheduling: bool,
    /// The CPUs of the plant and controller, and of the recogniser (`--cpus auto`), or
    /// empty: not pinned.
    #[serde(default)]
    pub cpus: String,
    /// Free text (the baseline says what the machine was doing).
    #[serde(default)]
    pub note: String,
    pub rates: Vec<RateFigures>,
}

/// Why a latency report or baseline could not be used.
#[derive(Debug, thiserror::Error)]
pub enum ReportError {
    /// The file could not be read.
    #[error("cannot read {path}: {source} (write a baseline with `controller latency --update-baseline`)")]
    Read {
        path: String,
        source: std::io::Error,
    },
    /// It is not valid JSON of the format.
    #[error("{path}: not a latency report: {detail}")]
    Parse { path: String, detail: String },
    /// Another format or version.
    #[error("{path}: format {format:?} version {version}; expected {FORMAT:?} version {VERSION}")]
    Format {
        path: String,
        format: String,
        version: u32,
    },
    /// A rate or stage is missing, or a figure is not a positive finite number.
    #[error("{path}: {detail}")]
    Content { path: String, detail: String },
}

/// Reads and checks a latency report (the baseline or an earlier `latency.json`).
pub fn read_report(path: &Path) -> Result<LatencyReport, ReportError> {
    let p = path.display().to_string();
    let text = std::fs::read_to_string(path).map_err(|source| ReportError::Read {
        path: p.clone(),
        source,
    })?;
    let report: LatencyReport = serde_json::from_str(&text).map_err(|e| ReportError::Parse {
        path: p.clone(),
        detail: e.to_string(),
    })?;
    if report.format != FORMAT || report.version != VERSION {
        return Err(ReportError::Format {
            path: p,
            format: report.format,
            version: report.version,
        });
    }
    for r in &report.rates {
        for (stage, q) in &r.stages {
            for (name, v) in [("p99", q.p99), ("p999", q.p999)] {
                // Compute times can round to 0 µs only if the clock is broken; the reference
                // must be positive to divide by.
                if !(v.is_finite() && v > 0.0) {
                    return Err(ReportError::Content {
                        path: p,
                        detail: format!(
                            "{stage} at {} Hz: {name} = {v} is not a positive number",
                            r.rate_hz
                        ),
                    });
                }
            }
        }
    }
    Ok(report)
}

/// One comparison of a stage's ratio to the raw round trip.
#[derive(Debug, Clone, PartialEq)]
pub struct Comparison {
    pub stage: String,
    pub rate_hz: f64,
    /// `p99` or `p99.9`.
    pub percentile: &'static str,
    /// stage / raw round trip, this run.
    pub measured_ratio: f64,
    /// stage / raw round trip, the baseline.
    pub baseline_ratio: f64,
    pub factor: f64,
}

impl Comparison {
    /// Whether the ratio grew by more than the factor.
    pub fn regressed(&self) -> bool {
        self.measured_ratio > self.factor * self.baseline_ratio
    }
}

impl std::fmt::Display for Comparison {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        // Compute times are thousandths of the round trip: keep their digits.
        let ratio = |x: f64| {
            if x >= 0.1 {
                format!("{x:.3}")
            } else {
                format!("{x:.3e}")
            }
        };
        write!(
            f,
            "{} at {} Hz, {}: {}× the raw round trip (baseline {}×, factor {}: limit {}×)",
            self.stage,
            self.rate_hz,
            self.percentile,
            ratio(self.measured_ratio),
            ratio(self.baseline_ratio),
            self.factor,
            ratio(self.factor * self.baseline_ratio)
        )
    }
}

/// Compares every stage of `measured` with `baseline` (`baseline_path` names the file in
/// errors): for each rate of `measured`, each of [`STAGES`] and p99, p99.9, the ratio
/// stage / [`REFERENCE`]. A rate or stage missing from either is an error, not a pass.
pub fn compare(
    measured: &LatencyReport,
    baseline: &LatencyReport,
    baseline_path: &str,
    factor: f64,
) -> Result<Vec<Comparison>, ReportError> {
    let missing = |what: &str, detail: String| ReportError::Content {
        path: what.to_string(),
        detail,
    };
    let mut out = Vec::new();
    for m in &measured.rates {
        let b = baseline
            .rates
            .iter()
            .find(|b| b.rate_hz == m.rate_hz)
            .ok_or_else(|| {
                missing(
                    baseline_path,
                    format!(
                        "no figures at {} Hz (refresh it with --update-baseline)",
                        m.rate_hz
                    ),
                )
            })?;
        let stage = |r: &RateFigures, name: &str, what: &str| {
            r.stages
                .get(name)
                .copied()
                .ok_or_else(|| missing(what, format!("no stage {name} at {} Hz", r.rate_hz)))
        };
        let (m_raw, b_raw) = (
            stage(m, REFERENCE, "the measurement")?,
            stage(b, REFERENCE, baseline_path)?,
        );
        for name in STAGES {
            let (ms, bs) = (
                stage(m, name, "the measurement")?,
                stage(b, name, baseline_path)?,
            );
            for (percentile, key) in [("p99", "p99"), ("p99.9", "p999")] {
                out.push(Comparison {
                    stage: name.to_string(),
                    rate_hz: m.rate_hz,
                    percentile,
                    measured_ratio: ms.get(key) / m_raw.get(key),
                    baseline_ratio: bs.get(key) / b_raw.get(key),
                    factor,
                });
            }
        }
    }
    Ok(out)
}

/// Prints the comparisons; returns the failure message if any regressed.
fn judge(comparisons: &[Comparison], baseline: &Path) -> Result<(), String> {
    println!(
        "stage ratios to the raw round trip, against {}:",
        baseline.display()
    );
    for c in comparisons {
        println!("  {} {c}", if c.regressed() { "FAIL" } else { "ok  " });
    }
    let failed: Vec<String> = comparisons
        .iter()
        .filter(|c| c.regressed())
        .map(|c| c.to_string())
        .collect();
    if failed.is_empty() {
        println!("no latency regression");
        Ok(())
    } else {
        Err(format!(
            "latency regression in {} of {} comparisons: {}",
            failed.len(),
            comparisons.len(),
            failed.join("; ")
        ))
    }
}

/// `controller latency-echo`: answers every state with a command at once.
pub fn echo(a: &EchoArgs) -> Result<(), String> {
    let names = ServiceNames::new(&a.prefix).map_err(|e| e.to_string())?;
    let node = node("latency-echo").map_err(|e| e.to_string())?;
    let inbox: Inbox<PlantStateMsg> =
        Inbox::open(&node, &names.state).map_err(|e| e.to_string())?;
    let out: Outbox<CommandMsg> = Outbox::open(&node, &names.command).map_err(|e| e.to_string())?;
    if a.rt {
        if let Some(w) = rt::try_realtime(79).warning("latency-echo") {
            eprintln!("{w}");
        }
    }
    let mut last_state = rt::monotonic_ns();
    loop {
        while let Some(s) = inbox.receive().map_err(|e| e.to_string())? {
            last_state = rt::monotonic_ns();
            let c = CommandMsg {
                sequence: s.sequence,
                ..CommandMsg::default()
            };
            out.send(&c).map_err(|e| e.to_string())?;
            if s.flags != 0 {
                return Ok(());
            }
        }
        // Wake on the event, but look again after 1 ms even without one: a wake-up that
        // never arrives (seen once on the loaded machine) then costs a millisecond in the
        // histogram instead of hanging the benchmark.
        inbox
            .wait(Duration::from_millis(1))
            .map_err(|e| e.to_string())?;
        if rt::monotonic_ns() - last_state > 10_000_000_000 {
            return Err("no state for 10 s".into());
        }
    }
}

/// Kills and reaps a child however the measurement ends.
struct Reaped(Child);

impl Drop for Reaped {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// A round trip's figures: the whole histogram, one per second (start s, histogram), and
/// the answers lost.
type RoundTrip = (Histogram<u64>, Vec<(f64, Histogram<u64>)>, u64);

fn histogram() -> Histogram<u64> {
    Histogram::new_with_bounds(1, 10_000_000_000, 3).expect("valid bounds")
}

/// The raw round trip at `rate_hz` for `samples` states: the whole histogram, one per
/// second, and the answers lost.
fn raw_round_trip(
    me: &Path,
    rate_hz: f64,
    samples: u64,
    realtime: bool,
    cpu: Option<&str>,
) -> Result<RoundTrip, String> {
    // In a thread of its own, pinned (the echo, started from it, inherits the pinning),
    // so that this process and the loop it starts next keep every CPU.
    std::thread::scope(|s| {
        s.spawn(|| {
            if let Some(list) = cpu {
                rt::pin_process("controller latency", list)?;
            }
            // The plant's pacing, exactly (see `plant-sim run`).
            let _ = rt::precise_timers();
            raw_round_trip_here(me, rate_hz, samples, realtime)
        })
        .join()
        .unwrap_or_else(|_| Err("the round-trip thread panicked".into()))
    })
}

fn raw_round_trip_here(
    me: &Path,
    rate_hz: f64,
    samples: u64,
    realtime: bool,
) -> Result<RoundTrip, String> {
    let prefix = unique_run_prefix("latencyraw");
    let names = ServiceNames::new(&prefix).map_err(|e| e.to_string())?;
    let node = node("latency-ping").map_err(|e| e.to_string())?;
    let out: Outbox<PlantStateMsg> =
        Outbox::open(&node, &names.state).map_err(|e| e.to_string())?;
    let inbox: Inbox<CommandMsg> = Inbox::open(&node, &names.command).map_err(|e| e.to_string())?;
    let mut echo = Command::new(me);
    echo.args(["latency-echo", "--prefix", &prefix]);
    if realtime {
        echo.arg("--rt");
    }
    let mut child = Reaped(
        echo.stdout(Stdio::null())
            .spawn()
            .map_err(|e| format!("cannot start the echo: {e}"))?,
    );
    let waited = rt::monotonic_ns();
    while out.subscribers() < 1 || inbox.publishers() < 1 {
        if let Ok(Some(status)) = child.0.try_wait() {
            return Err(format!("the echo exited at start-up ({status})"));
        }
        if rt::monotonic_ns() - waited > 20_000_000_000 {
            return Err("the echo did not connect within 20 s".into());
        }
        std::thread::sleep(Duration::from_millis(2));
    }
    if realtime {
        if let Some(w) = rt::try_realtime(80).warning("controller latency") {
            eprintln!("{w}");
        }
    }
    let ice = |e: shm_types::services::ChannelError| e.to_string();
    let mut whole = histogram();
    let mut intervals: Vec<(f64, Histogram<u64>)> = Vec::new();
    let period = (1e9 / rate_hz).round() as u64;
    let t0 = rt::monotonic_ns() + 5_000_000;
    let mut msg = PlantStateMsg::default();
    let mut lost = 0;
    for n in 0..samples {
        rt::sleep_until_ns(t0 + n * period);
        msg.sequence = n;
        msg.flags = (n + 1 == samples) as u32;
        let sent = rt::monotonic_ns();
        out.send(&msg).map_err(ice)?;
        let second = (n as f64 / rate_hz).floor();
        'wait: loop {
            while let Some(c) = inbox.receive().map_err(ice)? {
                if c.sequence == n {
                    let v = (rt::monotonic_ns() - sent).max(1);
                    let _ = whole.record(v);
                    if intervals.last().is_none_or(|(s, _)| *s != second) {
                        intervals.push((second, histogram()));
                    }
                    if let Some((_, h)) = intervals.last_mut() {
                        let _ = h.record(v);
                    }
                    break 'wait;
                }
            }
            // An answer is lost when the echo falls more than a buffer behind (safe
            // overflow): count it and go on rather than wait for ever.
            if rt::monotonic_ns() - sent > 100_000_000 {
                lost += 1;
                if lost > 10 + samples / 100 {
                    return Err(format!(
                        "the echo stopped answering at {rate_hz} Hz ({lost} answers lost by \
                         state {n}); the measurement is void"
                    ));
                }
                break;
            }
            inbox.wait(Duration::from_millis(10)).map_err(ice)?;
        }
    }
    drop(child);
    Ok((whole, intervals, lost))
}

/// Writes one HdrHistogram interval log (V2 deflate, ns, one interval per second).
fn write_interval_log(
    path: &Path,
    tag: &str,
    intervals: &[(f64, Histogram<u64>)],
) -> Result<(), String> {
    let mut buf = Vec::new();
    {
        let mut ser = V2DeflateSerializer::new();
        let mut w = IntervalLogWriterBuilder::new()
            .add_comment(&format!(
                "teleop latency benchmark, stage {tag}, values in ns, intervals = seconds"
            ))
            .with_base_time(std::time::SystemTime::UNIX_EPOCH)
            .with_max_value_divisor(1000.0)
            .begin_log_with(&mut buf, &mut ser)
            .map_err(|e| e.to_string())?;
        for (start, h) in intervals {
            w.write_histogram(
                h,
                Duration::from_secs_f64(*start),
                Duration::from_secs(1),
                Tag::new(tag),
            )
            .map_err(|e| format!("{e:?}"))?;
        }
    }
    std::fs::write(path, buf).map_err(|e| format!("cannot write {}: {e}", path.display()))
}

/// The loop at `rate_hz` for `seconds`: `controller demo --clock realtime`'s summary.
fn loop_run(
    me: &Path,
    a: &LatencyArgs,
    rate_hz: f64,
    out: &Path,
    model: Option<&Path>,
    build: bool,
) -> Result<serde_json::Value, String> {
    let mut cmd = Command::new(me);
    cmd.args(["demo", "--clock", "realtime", "--json"])
        .arg("--rate")
        .arg(rate_hz.to_string())
        .arg("--duration")
        .arg(a.seconds.to_string())
        .arg("--out")
        .arg(out);
    if !a.rt {
        cmd.arg("--no-rt");
    }
    cmd.arg("--cpus").arg(match a.cpus {
        CpusArg::Auto => "auto",
        CpusArg::None => "none",
    });
    if !build {
        cmd.arg("--no-build");
    }
    if let Some(m) = model {
        cmd.arg("--model").arg(m);
    }
    if let Some(d) = &a.bin_dir {
        cmd.arg("--bin-dir").arg(d);
    }
    let output = cmd
        .stderr(Stdio::piped())
        .output()
        .map_err(|e| format!("cannot run controller demo: {e}"))?;
    if !output.status.success() {
        return Err(format!(
            "controller demo at {rate_hz} Hz failed: {}",
            String::from_utf8_lossy(&output.stderr).trim()
        ));
    }
    serde_json::from_slice(&output.stdout)
        .map_err(|e| format!("controller demo at {rate_hz} Hz: no summary JSON: {e}"))
}

fn stage_of(summary: &serde_json::Value, stage: &str, rate: f64) -> Result<Percentiles, String> {
    let s = &summary["latency_us"][stage];
    let get = |k: &str| {
        s[k].as_f64()
            .ok_or_else(|| format!("the loop at {rate} Hz has no {stage}.{k}"))
    };
    Ok(Percentiles {
        p50: get("p50")?,
        p99: get("p99")?,
        p999: get("p999")?,
        max: get("max")?,
        count: get("count")? as u64,
    })
}

/// `model name` of the first CPU in /proc/cpuinfo.
fn cpu_model() -> String {
    std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|t| {
            t.lines()
                .find(|l| l.starts_with("model name"))
                .and_then(|l| l.split(':').nth(1))
                .map(|m| m.trim().to_string())
        })
        .unwrap_or_else(|| "unknown".into())
}

/// Today's UTC date, YYYY-MM-DD (civil-from-days, H. Hinnant's algorithm).
fn utc_date() -> String {
    let secs = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_secs()) as i64;
    let z = secs.div_euclid(86_400) + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let day = doy - (153 * mp + 2) / 5 + 1;
    let month = if mp < 10 { mp + 3 } else { mp - 9 };
    let year = yoe + era * 400 + (month <= 2) as i64;
    format!("{year:04}-{month:02}-{day:02}")
}

fn print_figures(report: &LatencyReport) {
    println!("stage | rate | p50 µs | p99 µs | p99.9 µs | max µs | count");
    for r in &report.rates {
        for name in std::iter::once(REFERENCE).chain(STAGES) {
            if let Some(q) = r.stages.get(name) {
                println!(
                    "{name} | {} Hz | {:.1} | {:.1} | {:.1} | {:.1} | {}",
                    r.rate_hz, q.p50, q.p99, q.p999, q.max, q.count
                );
            }
        }
        println!(
            "  loop at {} Hz: {} deadline misses in {} ticks; {} raw answers lost",
            r.rate_hz, r.deadline_misses, r.ticks, r.raw_lost
        );
    }
}

/// Measures every rate; writes the logs and `latency.json`.
fn measure(a: &LatencyArgs) -> Result<LatencyReport, String> {
    if !(a.seconds.is_finite() && a.seconds > 0.0) {
        return Err(format!("--seconds {} must be positive", a.seconds));
    }
    if a.rates.is_empty() {
        return Err("--rates: at least one rate".into());
    }
    for &r in &a.rates {
        shm_types::budget::check_rate("--rates", r).map_err(|e| e.to_string())?;
    }
    std::fs::create_dir_all(&a.out)
        .map_err(|e| format!("cannot create {}: {e}", a.out.display()))?;
    let me = std::env::current_exe().map_err(|e| format!("cannot find own executable: {e}"))?;
    let mut rates = Vec::new();
    let mut model: Option<PathBuf> = None;
    let layout = cpu_layout(a.cpus, true);
    let raw_cpu = layout.as_ref().map(|(l, _)| l.as_str());
    for (k, &rate) in a.rates.iter().enumerate() {
        // The reference is measured in two halves, before and after the loop, and pooled:
        // on a shared machine the load changes within a minute, and the ratio should
        // compare the loop with a round trip that saw the same load, not an earlier one.
        let half = (a.seconds * rate / 2.0).round().max(1.0) as u64;
        eprintln!(
            "controller latency: {rate} Hz: raw round trip, {} s",
            half as f64 / rate
        );
        let (mut raw, mut intervals, mut lost) = raw_round_trip(&me, rate, half, a.rt, raw_cpu)?;
        eprintln!(
            "controller latency: {rate} Hz: the loop (controller demo --clock realtime), {} s",
            a.seconds
        );
        let loop_dir = a.out.join(format!("loop_{rate}hz"));
        let summary = loop_run(
            &me,
            a,
            rate,
            &loop_dir,
            model.as_deref(),
            k == 0 && !a.no_build,
        )?;
        // Train once: the later rates reuse the first run's model.
        if model.is_none() {
            let m = loop_dir.join("model.json");
            model = m.exists().then_some(m);
        }
        eprintln!(
            "controller latency: {rate} Hz: raw round trip again, {} s",
            half as f64 / rate
        );
        let (after, after_intervals, after_lost) = raw_round_trip(&me, rate, half, a.rt, raw_cpu)?;
        raw.add(&after)
            .map_err(|e| format!("pooling the round trips: {e:?}"))?;
        let offset = intervals.last().map_or(0.0, |(s, _)| s + 1.0);
        intervals.extend(after_intervals.into_iter().map(|(s, h)| (s + offset, h)));
        lost += after_lost;
        if raw.is_empty() {
            return Err(format!("no raw round trip answered at {rate} Hz"));
        }
        write_interval_log(
            &a.out.join(format!("{REFERENCE}_{rate}hz.hlog")),
            REFERENCE,
            &intervals,
        )?;
        let mut stages = BTreeMap::new();
        stages.insert(REFERENCE.to_string(), Percentiles::of(&raw));
        for name in STAGES {
            stages.insert(name.to_string(), stage_of(&summary, name, rate)?);
        }
        rates.push(RateFigures {
            rate_hz: rate,
            stages,
            deadline_misses: summary["deadline_misses"].as_u64().unwrap_or(0),
            ticks: summary["ticks"].as_u64().unwrap_or(0),
            raw_lost: lost,
        });
    }
    let command: Vec<String> = std::env::args().skip(1).collect();
    let report = LatencyReport {
        format: FORMAT.into(),
        version: VERSION,
        machine: Machine {
            cpu: cpu_model(),
            cores: std::thread::available_parallelism().map_or(0, |n| n.get()),
        },
        date: utc_date(),
        command: format!("controller {}", command.join(" ")),
        seconds: a.seconds,
        realtime_scheduling: a.rt,
        cpus: layout.map_or(String::new(), |(l, r)| {
            format!("plant, controller and raw round trip on {l}; recogniser on {r}")
        }),
        note: String::new(),
        rates,
    };
    let path = a.out.join("latency.json");
    std::fs::write(
        &path,
        serde_json::to_string_pretty(&report).unwrap_or_default() + "\n",
    )
    .map_err(|e| format!("cannot write {}: {e}", path.display()))?;
    Ok(report)
}

pub fn latency(a: &LatencyArgs) -> Result<(), String> {
    if !(a.factor.is_finite() && a.factor >= 1.0) {
        return Err(format!("--factor {} must be at least 1", a.factor));
    }
    let measured = match &a.compare {
        Some(p) => read_report(p).map_err(|e| e.to_string())?,
        None => {
            // Read the baseline first: a missing or broken one fails before minutes of
            // measuring.
            if !a.update_baseline {
                read_report(&a.baseline).map_err(|e| e.to_string())?;
            }
            let r = measure(a)?;
            println!("figures written to {}", a.out.display());
            r
        }
    };
    print_figures(&measured);
    if a.update_baseline {
        let mut b = measured;
        b.note = format!(
            "Baseline of `controller latency`: {} cores, {}; written by `{}` on {}. \
             Compared as ratios to the raw round trip of the same run.",
            b.machine.cores, b.machine.cpu, b.command, b.date
        );
        std::fs::write(
            &a.baseline,
            serde_json::to_string_pretty(&b).unwrap_or_default() + "\n",
        )
        .map_err(|e| format!("cannot write {}: {e}", a.baseline.display()))?;
        println!("baseline written to {}", a.baseline.display());
        return Ok(());
    }
    let baseline = read_report(&a.baseline).map_err(|e| e.to_string())?;
    let comparisons = compare(
        &measured,
        &baseline,
        &a.baseline.display().to_string(),
        a.factor,
    )
    .map_err(|e| e.to_string())?;
    judge(&comparisons, &a.baseline)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A histogram of `n` values spread evenly over [lo, hi] µs plus a tail of `tail`
    /// values at `tail_us` (which sets p99.9 when tail is 0.5 % of n).
    fn synthetic(lo: f64, hi: f64, n: u64, tail_us: f64, tail: u64) -> Histogram<u64> {
        let mut h = histogram();
        for i in 0..n {
            let v = lo + (hi - lo) * i as f64 / (n - 1) as f64;
            h.record((v * 1000.0) as u64).unwrap();
        }
        for _ in 0..tail {
            h.record((tail_us * 1000.0) as u64).unwrap();
        }
        h
    }

    /// A report at 1 kHz: the raw round trip, and every loop stage `scale` times it.
    fn report(scale: f64) -> LatencyReport {
        let raw = synthetic(10.0, 100.0, 10_000, 300.0, 50);
        let stage = synthetic(10.0 * scale, 100.0 * scale, 10_000, 300.0 * scale, 50);
        let mut stages = BTreeMap::new();
        stages.insert(REFERENCE.to_string(), Percentiles::of(&raw));
        for name in STAGES {
            stages.insert(name.to_string(), Percentiles::of(&stage));
        }
        LatencyReport {
            format: FORMAT.into(),
            version: VERSION,
            machine: Machine {
                cpu: "test".into(),
                cores: 2,
            },
            date: "2026-12-14".into(),
            command: "test".into(),
            seconds: 10.0,
            realtime_scheduling: false,
            cpus: String::new(),
            note: String::new(),
            rates: vec![RateFigures {
                rate_hz: 1000.0,
                stages,
                deadline_misses: 0,
                ticks: 10_000,
                raw_lost: 0,
            }],
        }
    }

    #[test]
    fn percentiles_of_a_synthetic_histogram() {
        let q = Percentiles::of(&synthetic(10.0, 100.0, 10_000, 300.0, 50));
        // p99 of the even part (the tail is 0.5 %): about 99.5 % of the way up.
        assert!((q.p99 - 99.5).abs() < 0.5, "{q:?}");
        assert!((q.p999 - 300.0).abs() < 0.5, "{q:?}");
        assert_eq!(q.count, 10_050);
    }

    #[test]
    fn a_measurement_within_the_factor_passes_and_one_beyond_fails() {
        let baseline = report(2.0);
        // Twice as fast as the baseline, and a growth of 1.5× with factor 2: both pass.
        for scale in [1.0, 3.0] {
            let c = compare(&report(scale), &baseline, "b.json", 2.0).unwrap();
            assert_eq!(c.len(), STAGES.len() * 2);
            assert!(c.iter().all(|c| !c.regressed()), "{scale}: {c:?}");
            assert!(judge(&c, Path::new("b.json")).is_ok());
        }
        // A stage 5 times slower relative to the same raw round trip: every one fails.
        let c = compare(&report(10.0), &baseline, "b.json", 2.0).unwrap();
        assert!(c.iter().all(Comparison::regressed));
        let err = judge(&c, Path::new("b.json")).unwrap_err();
        for needle in [
            "sensor_to_command at 1000 Hz, p99:",
            "p99.9",
            "10.000×",
            "baseline 2.000×",
            "factor 2",
            "limit 4.000×",
        ] {
            assert!(err.contains(needle), "{needle}: {err}");
        }
    }

    #[test]
    fn ratios_not_microseconds_are_compared() {
        // The whole machine twice as slow (raw and stages alike): no regression.
        let mut slow = report(2.0);
        for q in slow.rates[0].stages.values_mut() {
            q.p99 *= 2.0;
            q.p999 *= 2.0;
        }
        let c = compare(&slow, &report(2.0), "b.json", 1.1).unwrap();
        assert!(c.iter().all(|c| !c.regressed()), "{c:?}");
        // Only p99.9 of one stage grew: exactly that comparison fails.
        let mut tail = report(2.0);
        tail.rates[0]
            .stages
            .get_mut("controller_compute")
            .unwrap()
            .p999 *= 3.0;
        let c = compare(&tail, &report(2.0), "b.json", 2.0).unwrap();
        let failed: Vec<_> = c.iter().filter(|c| c.regressed()).collect();
        assert_eq!(failed.len(), 1);
        assert_eq!(failed[0].stage, "controller_compute");
        assert_eq!(failed[0].percentile, "p99.9");
    }

    #[test]
    fn a_doctored_baseline_with_a_much_smaller_ratio_fails() {
        let measured = report(2.0);
        let mut doctored = report(2.0);
        doctored.rates[0]
            .stages
            .get_mut("sensor_to_command")
            .unwrap()
            .p99 /= 10.0;
        let c = compare(&measured, &doctored, "b.json", 2.0).unwrap();
        let err = judge(&c, Path::new("b.json")).unwrap_err();
        assert!(err.starts_with("latency regression in 1 of 6"), "{err}");
        assert!(
            err.contains("sensor_to_command at 1000 Hz, p99: 2.000×"),
            "{err}"
        );
        assert!(err.contains("baseline 0.200×"), "{err}");
    }

    #[test]
    fn missing_rates_and_stages_are_errors_not_passes() {
        let mut other_rate = report(2.0);
        other_rate.rates[0].rate_hz = 8000.0;
        let e = compare(&other_rate, &report(2.0), "b.json", 2.0).unwrap_err();
        assert!(
            e.to_string().contains("b.json: no figures at 8000 Hz"),
            "{e}"
        );
        let mut no_stage = report(2.0);
        no_stage.rates[0].stages.remove("recognizer_compute");
        let e = compare(&report(2.0), &no_stage, "b.json", 2.0).unwrap_err();
        assert!(
            e.to_string()
                .contains("no stage recognizer_compute at 1000 Hz"),
            "{e}"
        );
    }

    #[test]
    fn malformed_and_missing_baselines_are_clear_errors() {
        let dir = std::env::temp_dir().join(format!("latency-unit-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let e = read_report(&dir.join("absent.json")).unwrap_err();
        assert!(matches!(e, ReportError::Read { .. }));
        assert!(e.to_string().contains("absent.json"), "{e}");
        let write = |name: &str, text: &str| {
            let p = dir.join(name);
            std::fs::write(&p, text).unwrap();
            p
        };
        let e = read_report(&write("bad.json", "{ not json")).unwrap_err();
        assert!(matches!(e, ReportError::Parse { .. }), "{e}");
        assert!(
            e.to_string().contains("bad.json: not a latency report"),
            "{e}"
        );
        let e = read_report(&write("partial.json", r#"{"format": "teleop-latency"}"#)).unwrap_err();
        assert!(e.to_string().contains("missing field"), "{e}");
        let mut other = report(2.0);
        other.version = 9;
        let e =
            read_report(&write("v9.json", &serde_json::to_string(&other).unwrap())).unwrap_err();
        assert!(matches!(e, ReportError::Format { version: 9, .. }), "{e}");
        let mut zero = report(2.0);
        zero.rates[0].stages.get_mut(REFERENCE).unwrap().p99 = 0.0;
        let e =
            read_report(&write("zero.json", &serde_json::to_string(&zero).unwrap())).unwrap_err();
        assert!(
            e.to_string().contains("raw_round_trip at 1000 Hz: p99 = 0"),
            "{e}"
        );
        // A good one round-trips.
        let good = report(2.0);
        let back =
            read_report(&write("good.json", &serde_json::to_string(&good).unwrap())).unwrap();
        assert_eq!(back, good);
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn the_utc_date_is_well_formed() {
        let d = utc_date();
        assert_eq!(d.len(), 10, "{d}");
        let year: i32 = d[..4].parse().unwrap();
        assert!(year >= 2024, "{d}");
    }
}
