//! `controller latency`: one short real run (3 blocks of 0.5 s at 1 kHz, writing a fresh
//! baseline and its history), then the comparison of its figures (`--compare`: no
//! measuring) with that baseline, a doctored one, and baselines that are bad input (another
//! version, a missing stage, a missing rate, malformed, absent, another machine); and a
//! run with an injected slowdown far beyond any noise, which must fail naming its stage.
//! No timing is asserted beyond that slowdown (200 µs on a compute of a few µs).

mod loop_common;

use loop_common::*;
use serde_json::Value;
use std::path::Path;
use std::process::{Command, Output};

fn controller(args: &[&str]) -> Output {
    Command::new(bin_dir().join("controller"))
        .args(args)
        .output()
        .expect("controller runs")
}

fn text(out: &Output) -> String {
    format!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    )
}

fn path(p: &Path) -> &str {
    p.to_str().unwrap()
}

fn measure(out: &Path, extra: &[&str]) -> Output {
    let dir = bin_dir();
    let mut args = vec![
        "latency",
        "--blocks",
        "3",
        "--block-seconds",
        "0.5",
        "--rates",
        "1000",
        "--out",
        path(out),
        "--no-build",
        "--bin-dir",
        path(&dir),
    ];
    args.extend_from_slice(extra);
    controller(&args)
}

#[test]
fn a_short_run_writes_blocks_a_baseline_and_its_history_and_the_comparison_judges_it() {
    let _g = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let out = out_dir("latency");
    let baseline = out.join("baseline.json");
    let history = out.join("history.jsonl");
    let run = measure(
        &out,
        &[
            "--update-baseline",
            "--baseline",
            path(&baseline),
            "--history",
            path(&history),
        ],
    );
    assert!(run.status.success(), "{}", text(&run));
    for f in [
        "latency.json",
        "raw_round_trip_1000hz.hlog",
        "calibration_loop_cpu_1000hz.hlog",
        "calibration_recognizer_cpu_1000hz.hlog",
        "sensor_to_command_1000hz.hlog",
        "recognizer_compute_1000hz.hlog",
        "controller_compute_1000hz.hlog",
        "loop_1000hz/block_0/latency_sensor_to_command.hlog",
        "loop_1000hz/block_2/latency_controller_compute.hlog",
    ] {
        assert!(out.join(f).exists(), "{f}");
    }
    let hlog = std::fs::read_to_string(out.join("raw_round_trip_1000hz.hlog")).unwrap();
    let intervals = hlog
        .lines()
        .filter(|l| !l.starts_with('#') && l.contains("raw_round_trip"))
        .count();
    assert_eq!(intervals, 3, "one interval per block: {hlog}");
    let report: Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("latency.json")).unwrap()).unwrap();
    assert_eq!(report["version"], 2);
    assert_eq!(report["mode"], "short");
    assert_eq!(report["blocks_per_rate"], 3);
    for field in [
        "cpu_model",
        "cores",
        "kernel",
        "realtime_scheduling",
        "cpu_pinning",
    ] {
        assert!(!report["fingerprint"][field].is_null(), "{field}");
    }
    assert!(!report["commit"].as_str().unwrap().is_empty());
    let rate = &report["rates"][0];
    assert_eq!(rate["rate_hz"], 1000.0);
    // Three blocks of 0.5 s plus a quarter second of warm-up each.
    assert_eq!(rate["ticks"], 3 * 750);
    let blocks = rate["blocks"].as_array().unwrap();
    assert_eq!(blocks.len(), 3);
    for block in blocks {
        for series in [
            "raw_round_trip",
            "calibration_loop_cpu",
            "calibration_recognizer_cpu",
            "sensor_to_command",
            "recognizer_compute",
            "controller_compute",
        ] {
            let s = &block[series];
            assert!(s["p50"].as_f64().unwrap() > 0.0, "{series}: {s}");
            assert!(s["p99"].as_f64().unwrap() >= s["p50"].as_f64().unwrap());
            assert!(s["p999"].as_f64().unwrap() >= s["p99"].as_f64().unwrap());
            assert!(s["count"].as_u64().unwrap() > 0);
        }
        // The warm-up is not counted: 0.5 s of a 0.75 s loop.
        assert!(block["controller_compute"]["count"].as_u64().unwrap() <= 501);
        assert_eq!(block["calibration_loop_cpu"]["count"], 500);
    }
    assert_eq!(
        rate["stages"]["raw_round_trip"]["count"].as_u64().unwrap()
            + rate["raw_lost"].as_u64().unwrap(),
        1500
    );
    assert_eq!(
        rate["curves"]["controller_compute"]
            .as_array()
            .unwrap()
            .len(),
        38
    );
    // The baseline is the run's figures with a note; the history has its one line.
    let b: Value = serde_json::from_str(&std::fs::read_to_string(&baseline).unwrap()).unwrap();
    assert_eq!(b["rates"], report["rates"]);
    assert!(b["note"].as_str().unwrap().contains("cores"));
    let lines: Vec<Value> = std::fs::read_to_string(&history)
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert_eq!(lines.len(), 1);
    assert!(
        lines[0]["rates"][0]["normalised"]["controller_compute"]["p99"]
            .as_f64()
            .unwrap()
            > 0.0
    );

    let latency_json = out.join("latency.json");
    let compare = |baseline: &Path, extra: &[&str]| {
        let mut args = vec![
            "latency",
            "--compare",
            path(&latency_json),
            "--baseline",
            path(baseline),
        ];
        args.extend_from_slice(extra);
        controller(&args)
    };
    let write = |name: &str, v: &Value| {
        let p = out.join(name);
        std::fs::write(&p, v.to_string()).unwrap();
        p
    };
    // Against itself: nothing changed; the plots are drawn next to latency.json.
    let same = compare(&baseline, &[]);
    assert!(same.status.success(), "{}", text(&same));
    assert!(
        text(&same).contains("no latency regression"),
        "{}",
        text(&same)
    );
    assert!(
        text(&same).contains(
            "controller_compute at 1000 Hz, p99 (relative to calibration_loop_cpu): ×1.000"
        ),
        "{}",
        text(&same)
    );
    for stage in [
        "sensor_to_command",
        "controller_compute",
        "recognizer_compute",
    ] {
        let png = std::fs::read(out.join(format!("percentiles_{stage}_1000hz.png"))).unwrap();
        assert!(png.starts_with(b"\x89PNG"), "{stage}");
    }

    // A doctored baseline whose controller computed ten times faster, relative to the
    // kernel: this run's controller_compute regressed (exit 1), and the message says where
    // and by how much. (Ten, not three: the interval comes from three blocks against
    // three, and one block stalled on a loaded machine spread a ×3 p50's interval below
    // its ×1.5 threshold once, in CI.)
    let mut doctored = b.clone();
    for block in doctored["rates"][0]["blocks"].as_array_mut().unwrap() {
        let s = &mut block["controller_compute"];
        for p in ["p50", "p99"] {
            s[p] = Value::from(s[p].as_f64().unwrap() / 10.0);
        }
    }
    let failed = compare(&write("doctored.json", &doctored), &[]);
    assert_eq!(failed.status.code(), Some(1), "{}", text(&failed));
    let msg = String::from_utf8_lossy(&failed.stderr);
    // (p50 for certain; p99 too unless three blocks' references spread its interval below
    // the threshold.)
    for needle in [
        "latency regression in ",
        " of 9 comparisons: controller_compute at 1000 Hz, p50 (relative to \
         calibration_loop_cpu): ×10.000 [",
        "threshold ×1.500: REGRESSED",
    ] {
        assert!(msg.contains(needle), "{needle}: {msg}");
    }

    // Bad input: one line saying which, exit 2, no panic.
    let mut v1 = b.clone();
    v1["version"] = Value::from(1);
    let mut no_stage = b.clone();
    no_stage["rates"][0]["blocks"][0]
        .as_object_mut()
        .unwrap()
        .remove("recognizer_compute");
    let mut other_rate = b.clone();
    other_rate["rates"][0]["rate_hz"] = Value::from(8000.0);
    let malformed = out.join("malformed.json");
    std::fs::write(
        &malformed,
        "{\"format\": \"teleop-latency\", \"version\": 2",
    )
    .unwrap();
    for (file, needle) in [
        (
            write("v1.json", &v1),
            "version 1; expected \"teleop-latency\" version 2",
        ),
        (
            write("no_stage.json", &no_stage),
            "no stage recognizer_compute at 1000 Hz (block 0)",
        ),
        (
            write("other_rate.json", &other_rate),
            "no figures at 1000 Hz (it has 8000 Hz",
        ),
        (malformed.clone(), "not a latency report"),
        (out.join("absent.json"), "cannot read"),
    ] {
        let e = compare(&file, &[]);
        assert_eq!(e.status.code(), Some(2), "{}", text(&e));
        let err = String::from_utf8_lossy(&e.stderr);
        assert!(
            err.contains(needle) && err.contains(path(&file)),
            "{needle}: {err}"
        );
        assert_eq!(err.trim().lines().count(), 1, "{err}");
        assert!(!err.contains("panicked"), "{err}");
    }

    // Another machine: said, and the thresholds widened; or refused.
    let mut elsewhere = b.clone();
    elsewhere["fingerprint"]["kernel"] = Value::from("0.0-other");
    let elsewhere = write("elsewhere.json", &elsewhere);
    let widened = compare(&elsewhere, &[]);
    assert!(widened.status.success(), "{}", text(&widened));
    assert!(
        text(&widened).contains("measured on another machine (kernel: ")
            && text(&widened).contains("every threshold widened ×2"),
        "{}",
        text(&widened)
    );
    let refused = compare(&elsewhere, &["--other-machine", "refuse"]);
    assert_eq!(refused.status.code(), Some(2), "{}", text(&refused));
    assert!(String::from_utf8_lossy(&refused.stderr).contains("refused"));

    // A measurement refuses to start on a missing baseline (before measuring).
    let e = measure(
        &out.join("unused"),
        &["--baseline", path(&out.join("absent.json"))],
    );
    assert_eq!(e.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&e.stderr).contains("cannot read"));
    assert!(!out.join("unused").exists());

    // A real slowdown: 200 µs of busy wait in the controller's compute (a few µs) fails
    // the run against the baseline just written, naming controller_compute.
    let slow_out = out.join("slow");
    let slow = measure(
        &slow_out,
        &[
            "--baseline",
            path(&baseline),
            "--inject",
            "controller_compute:200",
        ],
    );
    assert_eq!(slow.status.code(), Some(1), "{}", text(&slow));
    let msg = String::from_utf8_lossy(&slow.stderr);
    assert!(
        msg.contains("controller_compute at 1000 Hz, p99 (relative to calibration_loop_cpu)"),
        "{msg}"
    );
    assert!(!msg.contains("recognizer_compute at"), "{msg}");
    let slow_report: Value =
        serde_json::from_str(&std::fs::read_to_string(slow_out.join("latency.json")).unwrap())
            .unwrap();
    assert_eq!(slow_report["inject"], "controller_compute:200");
    assert!(slow_report["comparisons"].as_array().unwrap().len() == 9);
}
