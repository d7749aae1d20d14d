//! The run summary: the figures of the plant's records (its tick file, read back by
//! `teleop_record::ticks`, the format's owner), written to the run folder.

use hdrhistogram::Histogram;
use serde_json::{json, Value};
use shm_types::task::TaskDescription;
use std::path::Path;
use teleop_record::ticks::TickRecord;

/// Distance from `p` to a polyline, m.
pub fn distance_to_polyline(p: [f64; 3], pts: &[[f64; 3]]) -> f64 {
    let mut best = f64::INFINITY;
    for w in pts.windows(2) {
        let (a, b) = (w[0], w[1]);
        let ab = [b[0] - a[0], b[1] - a[1], b[2] - a[2]];
        let ap = [p[0] - a[0], p[1] - a[1], p[2] - a[2]];
        let l2 = ab[0] * ab[0] + ab[1] * ab[1] + ab[2] * ab[2];
        let t = if l2 > 0.0 {
            ((ap[0] * ab[0] + ap[1] * ab[1] + ap[2] * ab[2]) / l2).clamp(0.0, 1.0)
        } else {
            0.0
        };
        let d = [ap[0] - t * ab[0], ap[1] - t * ab[1], ap[2] - t * ab[2]];
        best = best.min((d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt());
    }
    best
}

/// The run's figures.
#[derive(Debug, Clone)]
pub struct Summary {
    pub ticks: u64,
    pub deadline_misses: u64,
    pub commands_missing: u64,
    pub watchdog_halts: u64,
    pub latency: [(String, Histogram<u64>); 3],
    /// RMS distance from the tool to the reference path (all of it) while following, mm.
    pub tracking_rms_mm: Option<f64>,
    pub max_deviation_mm: Option<f64>,
    /// RMS distance from the tool to the *current* sub-task's primitive while following,
    /// mm: stricter, it also counts the tool lagging the script at a sub-task change.
    pub sub_task_rms_mm: Option<f64>,
    pub deviation_force_n: Option<f64>,
    pub following_force_n: Option<f64>,
    pub deviation_offset_mm: Option<f64>,
    pub deviation_max_offset_mm: Option<f64>,
    /// Tracking RMS per task state while following (None: never followed), mm.
    pub tracking_rms_mm_by_state: Vec<Option<f64>>,
    /// Per-tick task state vs the script's sub-task while following, fraction.
    pub state_accuracy: Option<f64>,
    /// The same over every tick with a sub-task (following and deviating), fraction.
    pub state_accuracy_all: Option<f64>,
    /// Simulated seconds of transit (phase `returning`: the way to the path's start, at
    /// start-up and between passes of a repeating script), which no sub-task covers.
    pub transit_seconds: f64,
    /// Mean hand force during transit, N (a fixture pulling toward a sub-task's path
    /// during transit shows here).
    pub transit_force_n: Option<f64>,
    /// Share of the transit ticks with an intent in which the recogniser found free
    /// motion: the task states' probabilities sum to less than one half.
    pub transit_free_motion: Option<f64>,
    /// How long after the script moved on to another sub-task the recogniser's most
    /// probable state became it ([`recognition_delays`]).
    pub recognition: RecognitionDelays,
    pub assist: String,
    pub clock: String,
    pub rate_hz: f64,
    pub period_ns: u64,
    pub wall_seconds: f64,
    pub simulated_seconds: f64,
    pub model: Option<String>,
    /// Where the processes ran (`controller demo --cpus`): (plant and controller, recogniser)
    /// CPU lists, or None (not pinned).
    pub cpus: Option<(String, String)>,
    /// Per-second interval histograms per stage: (start s, histogram).
    pub intervals: [Vec<(f64, Histogram<u64>)>; 3],
}

fn histogram() -> Histogram<u64> {
    // 1 ns … 10 s, 3 significant digits.
    Histogram::new_with_bounds(1, 10_000_000_000, 3).expect("valid bounds")
}

fn quantiles_us(h: &Histogram<u64>) -> Value {
    if h.is_empty() {
        return json!(null);
    }
    let us = |v: u64| (v as f64 / 1000.0 * 1000.0).round() / 1000.0;
    json!({
        "p50": us(h.value_at_quantile(0.5)),
        "p99": us(h.value_at_quantile(0.99)),
        "p999": us(h.value_at_quantile(0.999)),
        "max": us(h.max()),
        "count": h.len(),
    })
}

impl Summary {
    pub fn to_json(&self) -> Value {
        let mut latency = serde_json::Map::new();
        for (name, h) in &self.latency {
            latency.insert(name.clone(), quantiles_us(h));
        }
        let lockstep = self.clock == "lockstep";
        json!({
            "ticks": self.ticks,
            // Lockstep has no deadlines: its ticks wait for their answers (the latency
            // figures are round trips then).
            "deadline_misses": (!lockstep).then_some(self.deadline_misses),
            "commands_missing": self.commands_missing,
            "watchdog_halts": self.watchdog_halts,
            "latency_us": latency,
            "tracking_rms_mm": self.tracking_rms_mm,
            "max_deviation_mm": self.max_deviation_mm,
            "sub_task_rms_mm": self.sub_task_rms_mm,
            "deviation_force_n": self.deviation_force_n,
            "following_force_n": self.following_force_n,
            "deviation_offset_mm": self.deviation_offset_mm,
            "deviation_max_offset_mm": self.deviation_max_offset_mm,
            "tracking_rms_mm_by_state": self.tracking_rms_mm_by_state,
            "state_accuracy": self.state_accuracy,
            "state_accuracy_all": self.state_accuracy_all,
            "transit_seconds": self.transit_seconds,
            "transit_force_n": self.transit_force_n,
            "transit_free_motion": self.transit_free_motion,
            "recognition_delay_median_s": self.recognition.median_s,
            "recognition_delay_p90_s": self.recognition.p90_s,
            "sub_task_changes": self.recognition.changes,
            "sub_task_changes_unrecognised": self.recognition.unrecognised,
            "assist": self.assist,
            "clock": self.clock,
            "rate_hz": self.rate_hz,
            "deadline_us": (!lockstep).then_some(self.period_ns as f64 / 1000.0),
            "simulated_seconds": self.simulated_seconds,
            "wall_seconds": self.wall_seconds,
            "model": self.model,
            "cpus": self.cpus.as_ref().map(|(l, r)| json!({
                "plant": l, "controller": l, "recognizer": r
            })),
        })
    }
}

/// Computes the summary of a run folder written by `plant-sim run` from its records
/// (`ticks`, its tick file) and its `plant.json`.
pub fn summarise(
    dir: &Path,
    ticks: &[TickRecord],
    task: &TaskDescription,
    assist: &str,
    wall: f64,
) -> Result<Summary, String> {
    let plant_path = dir.join("plant.json");
    let plant: Value = serde_json::from_str(
        &std::fs::read_to_string(&plant_path)
            .map_err(|e| format!("cannot read {}: {e}", plant_path.display()))?,
    )
    .map_err(|e| format!("{}: {e}", plant_path.display()))?;
    let get = |k: &str| plant.get(k).and_then(Value::as_u64).unwrap_or(0);
    let path = task.trained_path();
    let polylines: Vec<Vec<[f64; 3]>> = path
        .segments()
        .iter()
        .map(|seg| {
            let n = (seg.primitive.length() / 0.0005).ceil().max(1.0) as usize;
            (0..=n)
                .map(|i| {
                    seg.primitive
                        .point_at(seg.primitive.length() * i as f64 / n as f64)
                })
                .collect()
        })
        .collect();
    let mut latency = [
        ("sensor_to_command".to_string(), histogram()),
        ("recognizer_compute".to_string(), histogram()),
        ("controller_compute".to_string(), histogram()),
    ];
    let mut intervals: [Vec<(f64, Histogram<u64>)>; 3] = Default::default();
    let (mut sq, mut n_follow, mut max_dev) = (0.0, 0usize, 0.0f64);
    let mut sq_sub = 0.0;
    let (mut dev_force, mut n_dev) = (0.0, 0usize);
    let (mut dev_offset, mut dev_max) = (0.0, 0.0f64);
    let mut by_state = vec![(0.0, 0usize); polylines.len()];
    let (mut follow_force, mut correct, mut n_task) = (0.0, 0usize, 0usize);
    let (mut correct_following, mut n_following_task) = (0usize, 0usize);
    let (mut n_transit, mut transit_force) = (0usize, 0.0);
    let (mut n_transit_intent, mut n_transit_free) = (0usize, 0usize);
    for t in ticks {
        let second = t.time.floor();
        for (k, v) in [t.latency_ns, t.recognizer_ns, t.controller_ns]
            .into_iter()
            .enumerate()
        {
            if let Some(v) = TickRecord::present(v) {
                let v = v.max(1);
                let _ = latency[k].1.record(v);
                if intervals[k].last().is_none_or(|(s, _)| *s != second) {
                    intervals[k].push((second, histogram()));
                }
                if let Some((_, h)) = intervals[k].last_mut() {
                    let _ = h.record(v);
                }
            }
        }
        let force =
            (t.hand_force[0].powi(2) + t.hand_force[1].powi(2) + t.hand_force[2].powi(2)).sqrt();
        let free_motion = t.state_probs.iter().map(|&p| f64::from(p)).sum::<f64>() < 0.5;
        if t.sub_task >= 0 && (t.sub_task as usize) < polylines.len() {
            n_task += 1;
            if t.intent_state == t.sub_task {
                correct += 1;
            }
            if t.following() {
                n_following_task += 1;
                if t.intent_state == t.sub_task {
                    correct_following += 1;
                }
                let d = distance_to_polyline(t.tool, &polylines[t.sub_task as usize]);
                let to_path = polylines
                    .iter()
                    .map(|p| distance_to_polyline(t.tool, p))
                    .fold(f64::INFINITY, f64::min);
                sq += to_path * to_path;
                sq_sub += d * d;
                n_follow += 1;
                by_state[t.sub_task as usize].0 += d * d;
                by_state[t.sub_task as usize].1 += 1;
                max_dev = max_dev.max(to_path);
                follow_force += force;
            }
        }
        if t.returning() {
            n_transit += 1;
            transit_force += force;
            if t.intent_state >= 0 {
                n_transit_intent += 1;
                if free_motion {
                    n_transit_free += 1;
                }
            }
        }
        if t.deviating() {
            dev_force += force;
            n_dev += 1;
            if t.sub_task >= 0 && (t.sub_task as usize) < polylines.len() {
                let d = distance_to_polyline(t.tool, &polylines[t.sub_task as usize]);
                dev_offset += d;
                dev_max = dev_max.max(d);
            }
        }
    }
    let rate_hz = plant.get("rate_hz").and_then(Value::as_f64).unwrap_or(0.0);
    Ok(Summary {
        ticks: ticks.len() as u64,
        deadline_misses: get("deadline_misses"),
        commands_missing: get("commands_missing"),
        watchdog_halts: get("watchdog_halts"),
        latency,
        tracking_rms_mm: (n_follow > 0).then(|| (sq / n_follow as f64).sqrt() * 1000.0),
        max_deviation_mm: (n_follow > 0).then_some(max_dev * 1000.0),
        sub_task_rms_mm: (n_follow > 0).then(|| (sq_sub / n_follow as f64).sqrt() * 1000.0),
        deviation_force_n: (n_dev > 0).then(|| dev_force / n_dev as f64),
        following_force_n: (n_follow > 0).then(|| follow_force / n_follow as f64),
        deviation_offset_mm: (n_dev > 0).then(|| dev_offset / n_dev as f64 * 1000.0),
        deviation_max_offset_mm: (n_dev > 0).then_some(dev_max * 1000.0),
        tracking_rms_mm_by_state: by_state
            .iter()
            .map(|(sq, n)| (*n > 0).then(|| (sq / *n as f64).sqrt() * 1000.0))
            .collect(),
        state_accuracy: (n_following_task > 0)
            .then(|| correct_following as f64 / n_following_task as f64),
        state_accuracy_all: (n_task > 0).then(|| correct as f64 / n_task as f64),
        transit_seconds: if rate_hz > 0.0 {
            n_transit as f64 / rate_hz
        } else {
            0.0
        },
        transit_force_n: (n_transit > 0).then(|| transit_force / n_transit as f64),
        transit_free_motion: (n_transit_intent > 0)
            .then(|| n_transit_free as f64 / n_transit_intent as f64),
        recognition: recognition_delays(ticks),
        assist: assist.to_string(),
        clock: plant
            .get("clock")
            .and_then(Value::as_str)
            .unwrap_or("")
            .to_string(),
        rate_hz,
        period_ns: get("period_ns"),
        wall_seconds: wall,
        simulated_seconds: ticks.last().map_or(0.0, |t| t.time),
        model: None,
        cpus: None,
        intervals,
    })
}

/// The recogniser's delays at the script's sub-task changes.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct RecognitionDelays {
    /// Changes from one sub-task to another (transit in between does not count: the first
    /// sub-task after a transit is a change from none).
    pub changes: usize,
    /// Changes the most probable state never followed before the next change; each
    /// counts with the time to that next change (a lower bound of its delay).
    pub unrecognised: usize,
    /// Median delay, s (None: no change).
    pub median_s: Option<f64>,
    /// 90th percentile of the delays, s.
    pub p90_s: Option<f64>,
}

/// For every tick where the true sub-task becomes another one (≥ 0, and not the same as
/// before), the time until the recorded intent's most probable state first equals it.
pub fn recognition_delays(ticks: &[TickRecord]) -> RecognitionDelays {
    let mut delays = Vec::new();
    let mut unrecognised = 0;
    // The sub-task of the last tick with one, and the pending change: (sub-task, since).
    let mut last = -1;
    let mut pending: Option<(i32, f64)> = None;
    for t in ticks {
        if t.sub_task >= 0 && t.sub_task != last {
            if let Some((_, since)) = pending.take() {
                unrecognised += 1;
                delays.push(t.time - since);
            }
            pending = Some((t.sub_task, t.time));
            last = t.sub_task;
        } else if t.sub_task < 0 {
            // Transit: the next sub-task is a change again.
            last = -1;
        }
        if let Some((want, since)) = pending {
            if t.intent_state == want {
                delays.push(t.time - since);
                pending = None;
            }
        }
    }
    if let (Some((_, since)), Some(end)) = (pending, ticks.last()) {
        unrecognised += 1;
        delays.push(end.time - since);
    }
    let changes = delays.len();
    delays.sort_by(f64::total_cmp);
    let at = |q: f64| {
        (!delays.is_empty()).then(|| delays[((delays.len() - 1) as f64 * q).round() as usize])
    };
    RecognitionDelays {
        changes,
        unrecognised,
        median_s: at(0.5),
        p90_s: at(0.9),
    }
}

/// Writes `summary.json` and one HdrHistogram interval log per stage
/// (`latency_<stage>.hlog`, values in ns, one interval per simulated second).
pub fn write_run_folder(dir: &Path, s: &Summary) -> Result<(), String> {
    let p = dir.join("summary.json");
    std::fs::write(
        &p,
        serde_json::to_string_pretty(&s.to_json()).unwrap_or_default() + "\n",
    )
    .map_err(|e| format!("cannot write {}: {e}", p.display()))?;
    for (k, (name, _)) in s.latency.iter().enumerate() {
        latency_gate::hlog::write_interval_log(
            &dir.join(format!("latency_{name}.hlog")),
            &format!("teleop loop, stage {name}, values in ns, intervals = simulated seconds"),
            name,
            s.intervals[k].iter().map(|(start, h)| (*start, 1.0, h)),
        )?;
    }
    Ok(())
}

fn fmt_mm(v: Option<f64>) -> String {
    v.map_or("n/a".into(), |v| format!("{v:.2} mm"))
}

/// The human summary on stdout.
pub fn print_human(s: &Summary, dir: &Path) {
    println!(
        "loop: {} ticks at {} Hz ({}), assist {}, {:.1} simulated s in {:.1} s wall",
        s.ticks, s.rate_hz, s.clock, s.assist, s.simulated_seconds, s.wall_seconds
    );
    if s.clock == "lockstep" {
        println!(
            "lockstep: no deadlines, round trips (commands missing {}, watchdog halts {})",
            s.commands_missing, s.watchdog_halts
        );
    } else {
        println!(
            "deadline misses: {} (commands missing {}, watchdog halts {})",
            s.deadline_misses, s.commands_missing, s.watchdog_halts
        );
    }
    for (name, h) in &s.latency {
        if h.is_empty() {
            println!("{name:>20}: no samples");
        } else {
            println!(
                "{name:>20}: p50 {:.1} µs  p99 {:.1} µs  p99.9 {:.1} µs  max {:.1} µs",
                h.value_at_quantile(0.5) as f64 / 1e3,
                h.value_at_quantile(0.99) as f64 / 1e3,
                h.value_at_quantile(0.999) as f64 / 1e3,
                h.max() as f64 / 1e3
            );
        }
    }
    println!(
        "tracking while following: RMS {}, max {} (to the path); RMS {} to the current sub-task",
        fmt_mm(s.tracking_rms_mm),
        fmt_mm(s.max_deviation_mm),
        fmt_mm(s.sub_task_rms_mm)
    );
    println!(
        "hand force: {} while deviating, {} while following",
        s.deviation_force_n
            .map_or("n/a (no deviation)".into(), |f| format!("{f:.2} N")),
        s.following_force_n
            .map_or("n/a".into(), |f| format!("{f:.2} N"))
    );
    if let (Some(m), Some(x)) = (s.deviation_offset_mm, s.deviation_max_offset_mm) {
        println!("distance from the path while deviating: mean {m:.2} mm, max {x:.2} mm");
    }
    println!(
        "task-state accuracy: {} while following, {} with the deviation",
        s.state_accuracy
            .map_or("n/a".into(), |a| format!("{:.1} %", a * 100.0)),
        s.state_accuracy_all
            .map_or("n/a".into(), |a| format!("{:.1} %", a * 100.0))
    );
    if let (Some(m), Some(p90)) = (s.recognition.median_s, s.recognition.p90_s) {
        println!(
            "recognition delay after a sub-task change: median {m:.2} s, 90th percentile {p90:.2} s ({} changes, {} not recognised before the next)",
            s.recognition.changes, s.recognition.unrecognised
        );
    }
    if s.transit_seconds > 0.0 {
        println!(
            "transit (to the path's start, no sub-task): {:.1} s, hand force {}, free motion recognised {}",
            s.transit_seconds,
            s.transit_force_n
                .map_or("n/a".into(), |f| format!("{f:.2} N")),
            s.transit_free_motion
                .map_or("n/a".into(), |a| format!("{:.0} % of it", a * 100.0))
        );
    }
    println!("run folder: {}", dir.display());
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Ticks every 10 ms: (true sub-task, most probable state).
    fn ticks(rows: &[(i32, i32)]) -> Vec<TickRecord> {
        rows.iter()
            .enumerate()
            .map(|(i, &(sub_task, intent_state))| TickRecord {
                time: i as f64 * 0.01,
                sub_task,
                intent_state,
                ..TickRecord::default()
            })
            .collect()
    }

    #[test]
    fn delays_run_from_each_sub_task_change_to_its_recognition() {
        // 0 recognised after 2 ticks, 1 after 3, a transit, 0 again at once, 2 never
        // (the run ends 2 ticks after it began).
        let t = ticks(&[
            (0, -1),
            (0, -1),
            (0, 0),
            (1, 0),
            (1, 0),
            (1, 0),
            (1, 1),
            (-1, 1),
            (0, 0),
            (2, 0),
            (2, 0),
        ]);
        let d = recognition_delays(&t);
        assert_eq!((d.changes, d.unrecognised), (4, 1));
        // Delays 0.02, 0.03, 0.0, 0.01 (censored): median of four by rounding, p90 the largest.
        assert!((d.median_s.unwrap() - 0.02).abs() < 1e-9, "{d:?}");
        assert!((d.p90_s.unwrap() - 0.03).abs() < 1e-9, "{d:?}");
        // A change the recogniser misses until the next change counts with that time.
        let t = ticks(&[(0, 0), (1, 0), (1, 0), (1, 0), (2, 2)]);
        let d = recognition_delays(&t);
        assert_eq!((d.changes, d.unrecognised), (3, 1));
        assert!((d.p90_s.unwrap() - 0.03).abs() < 1e-9, "{d:?}");
        assert_eq!(recognition_delays(&[]), RecognitionDelays::default());
    }
}
