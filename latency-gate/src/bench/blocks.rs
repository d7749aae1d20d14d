//! The measurement: per block the references, then one loop block (`controller demo
//! --clock realtime`, its ticks.csv read back), every series pooled per rate; the run's
//! interval logs and `latency.json`.

use super::references::references;
use super::{bad, failed, write_report, Failure, LatencyArgs, WARM_UP_S};
use crate::cpus::cpu_layout;
use crate::{
    BlockStats, Fingerprint, LatencyReport, Percentiles, RateFigures, FORMAT, STAGES, VERSION,
};
use hdrhistogram::Histogram;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};
use teleop_harness::{Output, Process, Stream};
use teleop_record::ticks::{self, TickReader, TickRecord};

fn histogram() -> Histogram<u64> {
    Histogram::new_with_bounds(1, 10_000_000_000, 3).expect("valid bounds")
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
    cmd.arg("--cpus").arg(a.cpus.name());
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
    // The demo has its own watchdog on the loop; this one covers the rest too: training
    // (and, on the first block under cargo, building the siblings).
    let limit = Duration::from_secs_f64(seconds * 2.0 + 60.0)
        + Duration::from_secs(if build { 3600 } else { 600 });
    let mut demo = Process::spawn("controller demo", cmd, Output::Lines, Output::Lines)
        .map_err(|e| e.to_string())?;
    let status = demo
        .wait_for(limit)
        .map_err(|e| format!("controller demo at {rate_hz} Hz: {e}"))?;
    if !status.success() {
        return Err(format!(
            "controller demo at {rate_hz} Hz failed: {}",
            demo.text(Stream::Stderr).trim()
        ));
    }
    serde_json::from_str(&demo.text(Stream::Stdout))
        .map_err(|e| format!("controller demo at {rate_hz} Hz: no summary JSON: {e}"))
}

/// The loop's own timings of one block, ns (each at least 1), from its ticks.csv (the
/// plant's records, docs/LOOP.md), ticks before [`WARM_UP_S`] left out: sensor-to-command,
/// the controller's and the recogniser's compute. A tick without a command (or without a
/// compute time) has none.
fn loop_samples(dir: &Path) -> Result<[Vec<u64>; 3], String> {
    let mut samples: [Vec<u64>; 3] = Default::default();
    let ticks = TickReader::open(&dir.join(ticks::FILE_NAME)).map_err(|e| e.to_string())?;
    for t in ticks {
        let t = t.map_err(|e| e.to_string())?;
        if t.time < WARM_UP_S {
            continue;
        }
        for (series, v) in samples
            .iter_mut()
            .zip([t.latency_ns, t.controller_ns, t.recognizer_ns])
        {
            series.extend(TickRecord::present(v).map(|v| v.max(1)));
        }
    }
    Ok(samples)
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
            curves.insert(name.clone(), crate::percentile_curve(samples));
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

/// Checks the arguments of a measurement.
fn check_args(a: &LatencyArgs) -> Result<(usize, f64), Failure> {
    let blocks = a.blocks.unwrap_or(a.mode.blocks());
    let seconds = a.block_seconds.unwrap_or(a.mode.block_seconds());
    if blocks < crate::report::MIN_BLOCKS {
        return Err(bad(format!(
            "--blocks {blocks}: at least {} (the comparison's minimum)",
            crate::report::MIN_BLOCKS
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
pub(super) fn measure(a: &LatencyArgs) -> Result<LatencyReport, Failure> {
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
            let [s2c, ctl, rec] = loop_samples(&dir).map_err(failed)?;
            let length = began.elapsed().as_secs_f64() - start;
            let s = &mut series[i];
            s.add_block(
                vec![
                    (crate::report::RAW_ROUND_TRIP, refs.raw),
                    (crate::report::CALIBRATION_LOOP_CPU, refs.kernel_loop_cpu),
                    (
                        crate::report::CALIBRATION_RECOGNIZER_CPU,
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
            crate::hlog::write_interval_log(
                &a.out.join(format!("{name}_{rate}hz.hlog")),
                &format!("teleop latency benchmark, {name}, values in ns, one interval per block"),
                name,
                intervals
                    .iter()
                    .map(|(start, length, h)| (*start, *length, h)),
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_utc_date_is_well_formed() {
        let d = utc_date();
        assert_eq!(d.len(), 10, "{d}");
        let year: i32 = d[..4].parse().unwrap();
        assert!(year >= 2024, "{d}");
    }

    #[test]
    fn a_blocks_loop_samples_skip_the_warm_up_and_ticks_without_a_command() {
        let dir = std::env::temp_dir().join(format!("latency-samples-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        // (time, sensor-to-command, controller, recogniser), `u64::MAX`: none.
        let rows = [
            (0.1, 900, 50, 7),
            (0.25, 1000, 60, 0),
            (0.3, u64::MAX, u64::MAX, u64::MAX),
            (0.4, 1200, 70, 9),
        ];
        let mut text = ticks::header();
        for (n, (time, latency_ns, controller_ns, recognizer_ns)) in rows.into_iter().enumerate() {
            let r = TickRecord {
                sequence: n as u64,
                time,
                latency_ns,
                controller_ns,
                recognizer_ns,
                ..TickRecord::default()
            };
            text.push('\n');
            text.push_str(&ticks::row(&r));
        }
        std::fs::write(dir.join("ticks.csv"), text).unwrap();
        let [s2c, ctl, rec] = loop_samples(&dir).unwrap();
        assert_eq!(s2c, [1000, 1200]);
        assert_eq!(ctl, [60, 70]);
        assert_eq!(rec, [1, 9], "at least 1 ns");
        std::fs::write(dir.join("ticks.csv"), "sequence,time\n0,0.3\n").unwrap();
        let e = loop_samples(&dir).unwrap_err();
        assert!(e.ends_with("ticks.csv lacks column x"), "{e}");
        let _ = std::fs::remove_dir_all(&dir);
    }
}
