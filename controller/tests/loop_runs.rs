//! The closed loop with real processes and real iceoryx2 channels: `controller demo` starts
//! `recognizer run`, `controller run` and `plant-sim run` on a fresh run prefix.

mod loop_common;

use loop_common::*;
use serde_json::Value;
use std::time::Duration;

/// The values of one column of `<out>/ticks.csv`.
fn column(out: &std::path::Path, name: &str) -> Vec<String> {
    let text = std::fs::read_to_string(out.join("ticks.csv")).unwrap();
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let col = header.iter().position(|h| *h == name).unwrap();
    lines
        .map(|l| l.split(',').nth(col).unwrap().to_string())
        .collect()
}

fn check_histogram_against_records(summary: &Value, out: &std::path::Path) {
    let lat = latencies(out);
    let ticks = summary["ticks"].as_u64().unwrap();
    assert_eq!(lat.len() as u64, ticks, "every tick recorded");
    let missing = lat.iter().filter(|l| l.is_none()).count() as u64;
    assert_eq!(summary["commands_missing"].as_u64().unwrap(), missing);
    if summary["clock"] == "lockstep" {
        // No deadlines in lockstep: no misses reported, only round trips.
        assert!(summary["deadline_misses"].is_null() && summary["deadline_us"].is_null());
    } else {
        // A miss is a step taken without the tick's command. Every command later than the
        // period (and every missing one) is a miss; a miss can also have a latency within
        // the period, when its state went out late: the step comes at the tick's absolute
        // end, the latency counts from the state's publication.
        let period_ns = (summary["deadline_us"].as_f64().unwrap() * 1000.0).round() as u64;
        let above = lat
            .iter()
            .filter(|l| l.is_some_and(|v| v > period_ns))
            .count() as u64;
        let marked = column(out, "missed").iter().filter(|m| *m == "1").count() as u64;
        let misses = summary["deadline_misses"].as_u64().unwrap();
        assert_eq!(
            misses, marked,
            "the miss counter equals the ticks marked missed"
        );
        assert!(
            above + missing <= misses,
            "every late or missing command is a miss: {above} late + {missing} missing, {misses} misses"
        );
    }
    let recorded = summary["latency_us"]["sensor_to_command"]["count"]
        .as_u64()
        .unwrap();
    assert_eq!(recorded + missing, ticks);
}

#[test]
fn lockstep_records_every_tick_and_loses_none() {
    let _g = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let files_before = iceoryx_files();
    let out = out_dir("lockstep");
    let s = demo(
        &out,
        &["--duration", "4", "--clock", "lockstep", "--seed", "3"],
        Duration::from_secs(240),
    );
    assert_eq!(s["ticks"], 4000);
    assert_eq!(s["commands_missing"], 0, "none lost in lockstep");
    assert_eq!(s["clock"], "lockstep");
    assert_eq!(s["rate_hz"], 1000.0);
    assert!(s["cpus"].is_null(), "lockstep pins nothing: {}", s["cpus"]);
    check_histogram_against_records(&s, &out);
    for stage in [
        "sensor_to_command",
        "recognizer_compute",
        "controller_compute",
    ] {
        assert_eq!(s["latency_us"][stage]["count"], 4000, "{stage}");
    }
    // Generous for a shared, noisy 2-core machine: the p99 of a ~50 µs round trip.
    let p99 = s["latency_us"]["sensor_to_command"]["p99"]
        .as_f64()
        .unwrap();
    assert!(p99 < 5000.0, "p99 sensor-to-command {p99} µs");
    for f in [
        "summary.json",
        "path.png",
        "state_probabilities.png",
        "latency_sensor_to_command.hlog",
    ] {
        assert!(out.join(f).exists(), "{f}");
    }
    let hlog = std::fs::read_to_string(out.join("latency_sensor_to_command.hlog")).unwrap();
    assert!(
        hlog.lines().filter(|l| !l.starts_with('#')).count() >= 4,
        "one interval per second"
    );
    assert!(
        iceoryx_files() <= files_before,
        "no stale iceoryx2 resources left"
    );
}

#[test]
fn same_seed_gives_the_same_lockstep_numbers() {
    let _g = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let args = [
        "--duration",
        "3",
        "--clock",
        "lockstep",
        "--seed",
        "5",
        "--assist",
        "adaptive",
    ];
    let a_out = out_dir("det-a");
    let b_out = out_dir("det-b");
    let a = demo(&a_out, &args, Duration::from_secs(240));
    let b = demo(&b_out, &args, Duration::from_secs(240));
    // Every field of the summaries but the wall-clock ones (latencies, compute times and
    // the wall time) is identical — and lockstep reports no deadline misses at all.
    let without_wall_clock = |s: &serde_json::Value| {
        let mut s = s.clone();
        let m = s.as_object_mut().unwrap();
        // (and the run folder's model path, which names the folder)
        for k in ["latency_us", "wall_seconds", "model"] {
            assert!(m.remove(k).is_some(), "{k}");
        }
        s
    };
    assert_eq!(without_wall_clock(&a), without_wall_clock(&b));
    assert!(a["deadline_misses"].is_null(), "{}", a["deadline_misses"]);
    assert!(a["tracking_rms_mm"].as_f64().unwrap() > 0.0);
    // The trajectories, the recognised states, the commands' intents and reasons and the
    // lossless counts are identical tick by tick: every column but the wall-clock timings
    // (named `…_ns`) and the ticks over budget (`…_overruns`, judged on the wall clock).
    let cols = |dir: &std::path::Path| -> Vec<String> {
        let text = std::fs::read_to_string(dir.join("ticks.csv")).unwrap();
        let header: Vec<&str> = text.lines().next().unwrap().split(',').collect();
        let kept: Vec<usize> = (0..header.len())
            .filter(|&i| {
                let h = header[i];
                !h.ends_with("_ns") && !h.ends_with("_overruns")
            })
            .collect();
        assert!(kept.len() >= 30, "{header:?}");
        text.lines()
            .map(|l| {
                let f: Vec<&str> = l.split(',').collect();
                kept.iter().map(|&i| f[i]).collect::<Vec<_>>().join(",")
            })
            .collect()
    };
    assert_eq!(cols(&a_out), cols(&b_out));
    let c = demo(
        &out_dir("det-c"),
        &["--duration", "3", "--clock", "lockstep", "--seed", "6"],
        Duration::from_secs(240),
    );
    assert_ne!(
        a["tracking_rms_mm"], c["tracking_rms_mm"],
        "another seed, another run"
    );
}

#[test]
fn realtime_counts_misses_as_the_histogram_does() {
    let _g = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let out = out_dir("realtime");
    let (s, said) = demo_with_stderr(
        &out,
        &["--duration", "3", "--clock", "realtime"],
        Duration::from_secs(240),
    );
    assert_eq!(s["ticks"], 3000);
    assert_eq!(s["clock"], "realtime");
    // The realtime demo says where its loop runs and a status line each second (from a
    // read-only monitor of the loop's channels): the rate, the late commands, the
    // recognised state and the fixture's weight.
    assert!(
        said.contains("the loop runs on run prefix demo-"),
        "no prefix line: {said}"
    );
    let status: Vec<&str> = said.lines().filter(|l| l.starts_with("t ")).collect();
    assert!(!status.is_empty(), "no status line: {said}");
    for l in &status {
        for part in [" Hz", "late commands ", "fixture weight "] {
            assert!(
                l.contains(part),
                "{part:?} missing in the status line {l:?}"
            );
        }
    }
    // --cpus auto: the plant and the controller share a CPU, the recogniser runs elsewhere.
    if std::thread::available_parallelism().map_or(1, |n| n.get()) >= 2 {
        let c = &s["cpus"];
        assert_eq!(c["plant"], c["controller"], "{c}");
        assert_ne!(c["plant"], c["recognizer"], "{c}");
    }
    check_histogram_against_records(&s, &out);
    let p99 = s["latency_us"]["sensor_to_command"]["p99"]
        .as_f64()
        .unwrap();
    assert!(p99 < 5000.0, "p99 sensor-to-command {p99} µs");
    // The realtime recogniser is not woken by the plant: it times its own reads, half a
    // period after each state. It must still read (nearly) every state — not two at a
    // time, as a timer 50 µs late (Linux's default slack) made it at 8 kHz (≈ 1500 of
    // 3000). Two thirds: a stalled shared machine once cost 11 % (2676, in CI).
    let log = std::fs::read_to_string(out.join("recognizer.log")).unwrap();
    let last = log.lines().last().unwrap_or_default();
    let processed: u64 = last
        .strip_prefix("recognizer: ")
        .and_then(|r| r.split(' ').next())
        .and_then(|n| n.parse().ok())
        .unwrap_or_else(|| panic!("no count in the recogniser's last line: {last:?}"));
    assert!(
        processed >= 2000,
        "the recogniser read {processed} of 3000 states: {last}"
    );
}

#[test]
fn eight_khz_lockstep_runs() {
    let _g = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let out = out_dir("8k");
    let s = demo(
        &out,
        &["--duration", "1", "--rate", "8000"],
        Duration::from_secs(240),
    );
    assert_eq!(s["ticks"], 8000);
    assert_eq!(s["rate_hz"], 8000.0);
    assert_eq!(s["commands_missing"], 0);
    check_histogram_against_records(&s, &out);
}

#[test]
fn every_process_has_help_and_refuses_bad_options_with_a_message() {
    let dir = bin_dir();
    let run = |exe: &str, args: &[&str]| {
        std::process::Command::new(dir.join(exe))
            .args(args)
            .output()
            .unwrap()
    };
    for (exe, args) in [
        ("plant-sim", &["run", "--help"][..]),
        ("controller", &["run", "--help"][..]),
        ("recognizer", &["run", "--help"][..]),
        ("controller", &["demo", "--help"][..]),
    ] {
        let out = run(exe, args);
        assert!(out.status.success(), "{exe} {args:?}");
        let text = String::from_utf8_lossy(&out.stdout);
        assert!(
            text.contains("--prefix") || text.contains("--duration"),
            "{exe}: {text}"
        );
    }
    for (exe, args, needle) in [
        (
            "plant-sim",
            &["run", "--prefix", "x", "--rate", "3000"][..],
            "125",
        ),
        ("plant-sim", &["run", "--prefix", "a/b"][..], "prefix"),
        // Rates and budgets that cannot work: one line naming the option and the range.
        (
            "plant-sim",
            &["run", "--prefix", "x", "--rate", "10"][..],
            "--rate 10: must divide the JR3's 8000 Hz by a whole number, within 100 … 8000 Hz",
        ),
        (
            "controller",
            &["demo", "--rate", "NaN", "--no-build"][..],
            "--rate NaN: must divide the JR3's 8000 Hz by a whole number, within 100 … 8000 Hz",
        ),
        (
            "controller",
            &["run", "--prefix", "x", "--budget", "1.5"][..],
            "--budget 1.5: must be a fraction of the period in (0, 1]",
        ),
        (
            "recognizer",
            &["run", "--prefix", "x", "--model", "m.json", "--budget=-0.2"][..],
            "--budget -0.2: must be a fraction of the period in (0, 1]",
        ),
        (
            "recognizer",
            &[
                "run", "--prefix", "x", "--model", "m.json", "--budget", "inf",
            ][..],
            "--budget inf: must be a fraction",
        ),
        (
            "plant-sim",
            &["run", "--prefix", "x", "--deviation", "9:0.1:0.2:0,0,0"][..],
            "entries",
        ),
        (
            "controller",
            &["demo", "--duration=-1", "--no-build"][..],
            "duration",
        ),
        (
            "controller",
            &["run", "--prefix", "x", "--assist", "sideways"][..],
            "assist",
        ),
        (
            "recognizer",
            &["run", "--prefix", "x", "--model", "/nonexistent.json"][..],
            "nonexistent",
        ),
        (
            "plant-sim",
            &["run", "--prefix", "x", "--cpu", "3-1"][..],
            "CPU list",
        ),
        (
            "controller",
            &["run", "--prefix", "x", "--cpu", "one"][..],
            "CPU list",
        ),
        (
            "recognizer",
            &["run", "--prefix", "x", "--model", "m.json", "--cpu", "1000"][..],
            "cannot be pinned",
        ),
    ] {
        let out = run(exe, args);
        assert_eq!(out.status.code(), Some(1), "{exe} {args:?}");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains(needle), "{exe} {args:?}: {err}");
        assert!(!err.contains("panicked"), "{exe} {args:?}: {err}");
    }
}
