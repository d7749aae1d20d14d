//! `controller latency`: the latency benchmark of the loop and its regression gate.
//!
//! The measuring lives here (it needs processes and channels); every decision is in the
//! `latency-gate` crate. One run is a series of **blocks**, interleaved over the rates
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
//! (`latency_gate::Gate`). It writes interval
//! logs per series and rate, the block runs' folders, `latency.json` (format version 2)
//! and percentile plots of this run against the baseline.
//!
//! Exit status: 0 no regression, 1 a regression, 2 bad input (a baseline or report of
//! another version, a missing rate or stage, another machine with `--other-machine
//! refuse`, bad arguments), 3 the measurement itself failed.

use crate::demo::{cpu_layout, CpusArg};
use clap::{Args, ValueEnum};
use hdrhistogram::serialization::interval_log::{IntervalLogWriterBuilder, Tag};
use hdrhistogram::serialization::V2DeflateSerializer;
use hdrhistogram::Histogram;
use latency_gate::{
    BlockStats, Comparison, Fingerprint, Gate, Injection, LatencyReport, Percentile, Percentiles,
    RateFigures, Thresholds, Verdict, FORMAT, STAGES, VERSION,
};
use shm_types::messages::{CommandMsg, PlantStateMsg};
use shm_types::rt;
use shm_types::services::{node, unique_run_prefix, Inbox, Outbox, ServiceNames};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};
use teleop_harness::{Output, Process};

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

fn histogram() -> Histogram<u64> {
    Histogram::new_with_bounds(1, 10_000_000_000, 3).expect("valid bounds")
}

/// The calibration kernel: a fixed amount of dense floating-point work on the stack, like
/// the controller's tick (6×6 matrices), 24 products of a 6×6 matrix with itself,
/// renormalised. Fixed forever: changing it changes every compute ratio (a new baseline).
#[inline(never)]
fn calibration_kernel(seed: f64) -> f64 {
    let mut m = [[0.0f64; 6]; 6];
    for (i, row) in m.iter_mut().enumerate() {
        for (j, x) in row.iter_mut().enumerate() {
            *x = seed + 0.01 * (i * 6 + j) as f64 - 0.1 * (i == j) as u8 as f64;
        }
    }
    for _ in 0..24 {
        let mut p = [[0.0f64; 6]; 6];
        for (i, row) in p.iter_mut().enumerate() {
            for (j, x) in row.iter_mut().enumerate() {
                *x = (0..6).map(|k| m[i][k] * m[k][j]).sum();
            }
        }
        let norm = p
            .iter()
            .flatten()
            .fold(0.0f64, |a, x| a.max(x.abs()))
            .max(1e-300);
        for (r, pr) in m.iter_mut().zip(p.iter()) {
            for (x, y) in r.iter_mut().zip(pr.iter()) {
                *x = y / norm;
            }
        }
    }
    m[0][0] + m[5][5]
}

/// Times one run of the kernel, ns.
fn time_kernel() -> u64 {
    let t = rt::monotonic_ns();
    std::hint::black_box(calibration_kernel(std::hint::black_box(0.5)));
    (rt::monotonic_ns() - t).max(1)
}

/// The references of one block: raw round trip, the kernel on the loop's CPU and on the
/// recogniser's, ns; answers lost.
struct References {
    raw: Vec<u64>,
    kernel_loop_cpu: Vec<u64>,
    kernel_recognizer_cpu: Vec<u64>,
    lost: u64,
}

/// The references at `rate_hz` for `samples` ticks (see the module's docs).
fn references(
    me: &Path,
    rate_hz: f64,
    samples: u64,
    realtime: bool,
    layout: Option<&(String, String)>,
) -> Result<References, String> {
    let stop = AtomicBool::new(false);
    std::thread::scope(|s| {
        // The recogniser CPU's kernel, paced at the rate until the round trip is done.
        let other = s.spawn(|| -> Result<Vec<u64>, String> {
            if let Some((_, list)) = layout {
                rt::pin_process("controller latency", list).map_err(|e| e.to_string())?;
            }
            let _ = rt::precise_timers();
            let period = (1e9 / rate_hz).round() as u64;
            let t0 = rt::monotonic_ns();
            let mut times = Vec::with_capacity(samples as usize + 16);
            let mut n = 0;
            while !stop.load(Ordering::Relaxed) {
                n += 1;
                rt::sleep_until_ns(t0 + n * period);
                times.push(time_kernel());
            }
            Ok(times)
        });
        // In a thread of its own, pinned (the echo, started from it, inherits the pinning),
        // so that this process and the loop it starts next keep every CPU.
        let round_trip = s
            .spawn(|| {
                if let Some((list, _)) = layout {
                    rt::pin_process("controller latency", list).map_err(|e| e.to_string())?;
                }
                // The plant's pacing, exactly (see `plant-sim run`).
                let _ = rt::precise_timers();
                raw_round_trip_here(me, rate_hz, samples, realtime)
            })
            .join()
            .unwrap_or_else(|_| Err("the round-trip thread panicked".into()));
        stop.store(true, Ordering::Relaxed);
        let kernel_recognizer_cpu = other
            .join()
            .unwrap_or_else(|_| Err("the kernel thread panicked".into()))?;
        let (raw, kernel_loop_cpu, lost) = round_trip?;
        Ok(References {
            raw,
            kernel_loop_cpu,
            kernel_recognizer_cpu,
            lost,
        })
    })
}

/// The raw round trip, and the kernel after each answer: (round trips, kernel times,
/// answers lost), ns.
fn raw_round_trip_here(
    me: &Path,
    rate_hz: f64,
    samples: u64,
    realtime: bool,
) -> Result<(Vec<u64>, Vec<u64>, u64), String> {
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
    // Killed and reaped however the measurement ends.
    let mut child = Process::spawn("the echo", echo, Output::Null, Output::Inherit)
        .map_err(|e| e.to_string())?;
    let waited = rt::monotonic_ns();
    while out.subscribers() < 1 || inbox.publishers() < 1 {
        if let Ok(Some(status)) = child.exited() {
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
    let mut round_trips = Vec::with_capacity(samples as usize);
    let mut kernel = Vec::with_capacity(samples as usize);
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
        'wait: loop {
            while let Some(c) = inbox.receive().map_err(ice)? {
                if c.sequence == n {
                    round_trips.push((rt::monotonic_ns() - sent).max(1));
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
        // The tick's compute, as the controller does it after a state: on this CPU, at
        // this rate.
        kernel.push(time_kernel());
    }
    drop(child);
    Ok((round_trips, kernel, lost))
}

/// Writes one HdrHistogram interval log (V2 deflate, ns, one interval per block).
fn write_interval_log(
    path: &Path,
    tag: &str,
    intervals: &[(f64, f64, Histogram<u64>)],
) -> Result<(), String> {
    let mut buf = Vec::new();
    {
        let mut ser = V2DeflateSerializer::new();
        let mut w = IntervalLogWriterBuilder::new()
            .add_comment(&format!(
                "teleop latency benchmark, {tag}, values in ns, one interval per block"
            ))
            .with_base_time(std::time::SystemTime::UNIX_EPOCH)
            .with_max_value_divisor(1000.0)
            .begin_log_with(&mut buf, &mut ser)
            .map_err(|e| e.to_string())?;
        for (start, length, h) in intervals {
            w.write_histogram(
                h,
                Duration::from_secs_f64(*start),
                Duration::from_secs_f64(*length),
                Tag::new(tag),
            )
            .map_err(|e| format!("{e:?}"))?;
        }
    }
    std::fs::write(path, buf).map_err(|e| format!("cannot write {}: {e}", path.display()))
}

/// One loop block: `controller demo --clock realtime` at `rate_hz`; its summary JSON.
fn loop_run(
    me: &Path,
    a: &LatencyArgs,
    rate_hz: f64,
    seconds: f64,
    out: &Path,
    model: Option<&Path>,
    build: bool,
) -> Result<serde_json::Value, String> {
    let mut cmd = Command::new(me);
    cmd.args([
        "demo",
        "--clock",
        "realtime",
        "--json",
        "--no-record",
        "--no-plots",
    ])
    .arg("--rate")
    .arg(rate_hz.to_string())
    .arg("--duration")
    .arg(seconds.to_string())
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
    if let Some(i) = a.inject {
        cmd.arg("--inject").arg(i.to_string());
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

/// Everything measured at one rate, pooled and per block.
#[derive(Default)]
struct RateSeries {
    /// Per series: every sample, ns.
    pooled: BTreeMap<String, Vec<u64>>,
    /// Per series: (start s, length s, histogram) per block.
    intervals: BTreeMap<String, Vec<(f64, f64, Histogram<u64>)>>,
    blocks: Vec<BTreeMap<String, BlockStats>>,
    deadline_misses: u64,
    ticks: u64,
    raw_lost: u64,
}

impl RateSeries {
    /// Adds one block's samples of every series (`start`: seconds since the run began).
    fn add_block(
        &mut self,
        series: Vec<(&str, Vec<u64>)>,
        start: f64,
        length: f64,
        rate: f64,
    ) -> Result<(), String> {
        let mut block = BTreeMap::new();
        for (name, mut samples) in series {
            let stats = BlockStats::of_ns(&mut samples)
                .ok_or_else(|| format!("{name} at {rate} Hz: no samples in a block"))?;
            let mut h = histogram();
            for &v in &samples {
                let _ = h.record(v);
            }
            self.intervals
                .entry(name.to_string())
                .or_default()
                .push((start, length, h));
            self.pooled
                .entry(name.to_string())
                .or_default()
                .extend(samples);
            block.insert(name.to_string(), stats);
        }
        self.blocks.push(block);
        Ok(())
    }

    fn figures(mut self, rate_hz: f64) -> RateFigures {
        let mut stages = BTreeMap::new();
        let mut curves = BTreeMap::new();
        for (name, samples) in self.pooled.iter_mut() {
            samples.sort_unstable();
            if let Some(p) = Percentiles::of_sorted_ns(samples) {
                stages.insert(name.clone(), p);
            }
            curves.insert(name.clone(), latency_gate::percentile_curve(samples));
        }
        RateFigures {
            rate_hz,
            stages,
            curves,
            blocks: self.blocks,
            deadline_misses: self.deadline_misses,
            ticks: self.ticks,
            raw_lost: self.raw_lost,
        }
    }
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

/// The commit measured: `git describe --always --dirty`, or `unknown` outside a checkout.
fn commit() -> String {
    Command::new("git")
        .args(["describe", "--always", "--dirty"])
        .stderr(Stdio::null())
        .output()
        .ok()
        .filter(|o| o.status.success())
        .map(|o| String::from_utf8_lossy(&o.stdout).trim().to_string())
        .filter(|s| !s.is_empty())
        .unwrap_or_else(|| "unknown".into())
}

fn print_figures(report: &LatencyReport) {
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

/// Checks the arguments of a measurement.
fn check_args(a: &LatencyArgs) -> Result<(usize, f64), Failure> {
    let blocks = a.blocks.unwrap_or(a.mode.blocks());
    let seconds = a.block_seconds.unwrap_or(a.mode.block_seconds());
    if blocks < latency_gate::report::MIN_BLOCKS {
        return Err(bad(format!(
            "--blocks {blocks}: at least {} (the comparison's minimum)",
            latency_gate::report::MIN_BLOCKS
        )));
    }
    if !(seconds.is_finite() && (0.1..=600.0).contains(&seconds)) {
        return Err(bad(format!(
            "--block-seconds {seconds} must be within 0.1 … 600"
        )));
    }
    let r = a.reference_seconds;
    if !(r.is_finite() && (0.05..=600.0).contains(&r)) {
        return Err(bad(format!(
            "--reference-seconds {r} must be within 0.05 … 600"
        )));
    }
    if a.rates.is_empty() {
        return Err(bad("--rates: at least one rate"));
    }
    for &r in &a.rates {
        shm_types::budget::check_rate("--rates", r).map_err(bad)?;
    }
    Ok((blocks, seconds))
}

/// Measures every block of every rate; writes the logs and `latency.json`.
fn measure(a: &LatencyArgs) -> Result<LatencyReport, Failure> {
    let (blocks, seconds) = check_args(a)?;
    std::fs::create_dir_all(&a.out)
        .map_err(|e| failed(format!("cannot create {}: {e}", a.out.display())))?;
    let me =
        std::env::current_exe().map_err(|e| failed(format!("cannot find own executable: {e}")))?;
    let layout = cpu_layout(a.cpus, true);
    let mut series: Vec<RateSeries> = a.rates.iter().map(|_| RateSeries::default()).collect();
    let mut model: Option<PathBuf> = None;
    let began = Instant::now();
    for k in 0..blocks {
        // Interleaved over the rates too: a change of the machine's load within the
        // minute falls on every rate alike.
        for (i, &rate) in a.rates.iter().enumerate() {
            eprintln!(
                "controller latency: block {}/{blocks} at {rate} Hz (references {} s, then the \
                 loop {seconds} s); {:.0} s so far",
                k + 1,
                a.reference_seconds,
                began.elapsed().as_secs_f64()
            );
            let ticks = (a.reference_seconds * rate).round().max(1.0) as u64;
            let start = began.elapsed().as_secs_f64();
            let refs = references(&me, rate, ticks, a.rt, layout.as_ref()).map_err(failed)?;
            if refs.raw.is_empty() {
                return Err(failed(format!("no raw round trip answered at {rate} Hz")));
            }
            let dir = a
                .out
                .join(format!("loop_{rate}hz"))
                .join(format!("block_{k}"));
            let summary = loop_run(
                &me,
                a,
                rate,
                seconds + WARM_UP_S,
                &dir,
                model.as_deref(),
                k == 0 && i == 0 && !a.no_build,
            )
            .map_err(failed)?;
            // Train once: every later block reuses the first one's model.
            if model.is_none() {
                let m = dir.join("model.json");
                model = m.exists().then_some(m);
            }
            let loop_ticks = crate::summary::read_ticks(&dir).map_err(failed)?;
            let counted = loop_ticks.iter().filter(|t| t.time >= WARM_UP_S);
            let (mut s2c, mut ctl, mut rec) = (Vec::new(), Vec::new(), Vec::new());
            for t in counted {
                s2c.extend(t.latency_ns.map(|v| v.max(1)));
                ctl.extend(t.controller_ns.map(|v| v.max(1)));
                rec.extend(t.recognizer_ns.map(|v| v.max(1)));
            }
            let length = began.elapsed().as_secs_f64() - start;
            let s = &mut series[i];
            s.add_block(
                vec![
                    (latency_gate::report::RAW_ROUND_TRIP, refs.raw),
                    (
                        latency_gate::report::CALIBRATION_LOOP_CPU,
                        refs.kernel_loop_cpu,
                    ),
                    (
                        latency_gate::report::CALIBRATION_RECOGNIZER_CPU,
                        refs.kernel_recognizer_cpu,
                    ),
                    (STAGES[0].name, s2c),
                    (STAGES[1].name, ctl),
                    (STAGES[2].name, rec),
                ],
                start,
                length,
                rate,
            )
            .map_err(failed)?;
            s.raw_lost += refs.lost;
            s.deadline_misses += summary["deadline_misses"].as_u64().unwrap_or(0);
            s.ticks += summary["ticks"].as_u64().unwrap_or(0);
        }
    }
    let mut rates = Vec::new();
    for (s, &rate) in series.into_iter().zip(&a.rates) {
        for (name, intervals) in &s.intervals {
            write_interval_log(
                &a.out.join(format!("{name}_{rate}hz.hlog")),
                name,
                intervals,
            )
            .map_err(failed)?;
        }
        rates.push(s.figures(rate));
    }
    eprintln!(
        "controller latency: measured in {:.0} s",
        began.elapsed().as_secs_f64()
    );
    let command: Vec<String> = std::env::args().skip(1).collect();
    let pinning = layout.map_or(String::new(), |(l, r)| {
        format!("plant, controller, raw round trip and loop-CPU kernel on {l}; recogniser and its kernel on {r}")
    });
    let report = LatencyReport {
        format: FORMAT.into(),
        version: VERSION,
        fingerprint: Fingerprint::of_this_machine(a.rt, pinning),
        commit: commit(),
        date: utc_date(),
        command: format!("controller {}", command.join(" ")),
        mode: a.mode.name().into(),
        block_seconds: seconds,
        blocks_per_rate: blocks,
        inject: a.inject.map_or(String::new(), |i| i.to_string()),
        note: String::new(),
        rates,
        comparisons: Vec::new(),
    };
    write_report(&a.out.join("latency.json"), &report)?;
    Ok(report)
}

fn write_report(path: &Path, report: &LatencyReport) -> Result<(), Failure> {
    let text = serde_json::to_string_pretty(report)
        .map_err(|e| failed(format!("cannot encode {}: {e}", path.display())))?;
    std::fs::write(path, text + "\n")
        .map_err(|e| failed(format!("cannot write {}: {e}", path.display())))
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
fn judge(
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
    let comparisons = latency_gate::compare(measured, baseline, &path, &gate).map_err(bad)?;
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
    let failed: Vec<String> = latency_gate::regressions(&comparisons)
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

pub fn latency(a: &LatencyArgs) -> Result<(), Failure> {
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
        Some(latency_gate::read_report(&a.baseline).map_err(bad)?)
    };
    let (mut measured, plots) = match &a.compare {
        Some(p) => {
            let r = latency_gate::read_report(p).map_err(bad)?;
            (r, p.parent().map_or(PathBuf::from("."), Path::to_path_buf))
        }
        None => {
            let r = measure(a)?;
            println!("figures written to {}", a.out.display());
            (r, a.out.clone())
        }
    };
    print_figures(&measured);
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
        latency_gate::append_history(&a.history, &b)
            .map_err(|e| failed(format!("cannot append to {}: {e}", a.history.display())))?;
        println!(
            "baseline written to {}; history appended to {}",
            a.baseline.display(),
            a.history.display()
        );
        return Ok(());
    };
    let verdict = judge(a, &mut measured, &baseline, &plots);
    if a.compare.is_none() {
        // latency.json keeps the comparisons of the run.
        write_report(&a.out.join("latency.json"), &measured)?;
    }
    verdict
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_calibration_kernel_is_a_fixed_finite_computation() {
        let x = calibration_kernel(0.5);
        assert!(x.is_finite());
        assert_eq!(x, calibration_kernel(0.5));
        assert!(time_kernel() >= 1);
    }

    #[test]
    fn the_utc_date_is_well_formed() {
        let d = utc_date();
        assert_eq!(d.len(), 10, "{d}");
        let year: i32 = d[..4].parse().unwrap();
        assert!(year >= 2024, "{d}");
    }

    #[test]
    fn exit_statuses_tell_a_regression_from_bad_input() {
        assert_eq!(Failure::Regression(String::new()).code(), 1);
        assert_eq!(Failure::BadInput(String::new()).code(), 2);
        assert_eq!(Failure::Measurement(String::new()).code(), 3);
    }
}
