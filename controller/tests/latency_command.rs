//! `controller latency`: one short real run (1 s at 1 kHz, writing a fresh baseline), then
//! the comparison of its figures with that baseline, with a doctored one, a malformed one
//! and a missing one (`--compare`: no measuring). No timing is asserted.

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

#[test]
fn a_short_run_writes_histograms_and_a_baseline_and_the_comparison_judges_it() {
    let _g = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let out = out_dir("latency");
    let baseline = out.join("baseline.json");
    let dir = bin_dir();
    let run = controller(&[
        "latency",
        "--seconds",
        "1",
        "--rates",
        "1000",
        "--update-baseline",
        "--baseline",
        path(&baseline),
        "--out",
        path(&out),
        "--no-build",
        "--bin-dir",
        path(&dir),
    ]);
    assert!(run.status.success(), "{}", text(&run));
    for f in [
        "latency.json",
        "raw_round_trip_1000hz.hlog",
        "loop_1000hz/latency_sensor_to_command.hlog",
        "loop_1000hz/latency_recognizer_compute.hlog",
        "loop_1000hz/latency_controller_compute.hlog",
    ] {
        assert!(out.join(f).exists(), "{f}");
    }
    let hlog = std::fs::read_to_string(out.join("raw_round_trip_1000hz.hlog")).unwrap();
    assert!(hlog
        .lines()
        .any(|l| !l.starts_with('#') && l.contains("raw_round_trip")));
    let report: Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("latency.json")).unwrap()).unwrap();
    let rate = &report["rates"][0];
    assert_eq!(rate["rate_hz"], 1000.0);
    assert_eq!(rate["ticks"], 1000);
    for stage in [
        "raw_round_trip",
        "sensor_to_command",
        "recognizer_compute",
        "controller_compute",
    ] {
        let s = &rate["stages"][stage];
        assert!(s["p99"].as_f64().unwrap() > 0.0, "{stage}: {s}");
        assert!(s["p999"].as_f64().unwrap() >= s["p99"].as_f64().unwrap());
        assert!(s["count"].as_u64().unwrap() > 0);
    }
    assert_eq!(
        rate["stages"]["raw_round_trip"]["count"].as_u64().unwrap()
            + rate["raw_lost"].as_u64().unwrap(),
        1000
    );
    // The baseline is the run's figures with a note on the machine.
    let b: Value = serde_json::from_str(&std::fs::read_to_string(&baseline).unwrap()).unwrap();
    assert_eq!(b["rates"], report["rates"]);
    assert!(b["note"].as_str().unwrap().contains("cores"));

    let latency_json = out.join("latency.json");
    let compare = |baseline: &Path| {
        controller(&[
            "latency",
            "--compare",
            path(&latency_json),
            "--baseline",
            path(baseline),
        ])
    };
    // Against itself: every ratio equals the baseline's.
    let same = compare(&baseline);
    assert!(same.status.success(), "{}", text(&same));
    assert!(text(&same).contains("no latency regression"));

    // A doctored baseline whose loop was 20 times faster relative to its raw round trip.
    let mut doctored = b.clone();
    let s = &mut doctored["rates"][0]["stages"]["sensor_to_command"];
    s["p99"] = Value::from(s["p99"].as_f64().unwrap() / 20.0);
    let doctored_path = out.join("doctored.json");
    std::fs::write(&doctored_path, doctored.to_string()).unwrap();
    let failed = compare(&doctored_path);
    assert_eq!(failed.status.code(), Some(1), "{}", text(&failed));
    let msg = String::from_utf8_lossy(&failed.stderr);
    for needle in [
        "latency regression in 1 of 6",
        "sensor_to_command at 1000 Hz, p99:",
        "the raw round trip (baseline",
        "factor 2",
    ] {
        assert!(msg.contains(needle), "{needle}: {msg}");
    }

    // Malformed and missing baselines: a clear error, no panic.
    let malformed = out.join("malformed.json");
    std::fs::write(
        &malformed,
        "{\"format\": \"teleop-latency\", \"version\": 1",
    )
    .unwrap();
    for (file, needle) in [
        (malformed.as_path(), "not a latency report"),
        (out.join("absent.json").as_path(), "cannot read"),
    ] {
        let e = compare(file);
        assert_eq!(e.status.code(), Some(1), "{}", text(&e));
        let err = String::from_utf8_lossy(&e.stderr);
        assert!(err.contains(needle) && err.contains(path(file)), "{err}");
        assert!(!err.contains("panicked"), "{err}");
    }
    // A measurement refuses to start on a missing baseline (before measuring).
    let e = controller(&[
        "latency",
        "--seconds",
        "1",
        "--baseline",
        path(&out.join("absent.json")),
        "--out",
        path(&out.join("unused")),
    ]);
    assert_eq!(e.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&e.stderr).contains("cannot read"));
    assert!(!out.join("unused").exists());
}
