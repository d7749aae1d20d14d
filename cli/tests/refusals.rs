//! Every command of the workspace refuses nonsense up front: one row per binary and bad
//! input, run as a real process in a fresh folder. Each row says the exit status and a
//! piece of the one-line message; every row also checks that the message is one line,
//! said once (no chained `x: error: x: error:`), that nothing panicked, and that the
//! folder holds nothing new afterwards (no log, no train.csv, no model, no half run
//! folder).
//!
//! The binaries are the workspace's release builds next to this test's executable
//! (`cargo nextest run --release --workspace` builds them for their own packages' tests).

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};
use std::process::Command;

/// The folder of the workspace's binaries (this test runs from `target/<profile>/deps`).
fn bin_dir() -> PathBuf {
    let exe = std::env::current_exe().unwrap();
    let deps = exe.parent().unwrap();
    deps.parent().unwrap().to_path_buf()
}

/// Every file and folder under `dir`, relative to it.
fn listing(dir: &Path) -> BTreeSet<PathBuf> {
    let mut all = BTreeSet::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap() {
            let p = e.unwrap().path();
            all.insert(p.strip_prefix(dir).unwrap().to_path_buf());
            if p.is_dir() {
                stack.push(p);
            }
        }
    }
    all
}

/// One bad input: the binary, its arguments, the exit status, a piece of the message.
struct Row {
    bin: &'static str,
    args: &'static [&'static str],
    code: i32,
    says: &'static [&'static str],
}

const fn row(
    bin: &'static str,
    args: &'static [&'static str],
    code: i32,
    says: &'static [&'static str],
) -> Row {
    Row {
        bin,
        args,
        code,
        says,
    }
}

/// Files every row's folder holds before the run (inputs some rows name).
fn inputs(dir: &Path) {
    std::fs::write(dir.join("bad_config.json"), "{ \"admittance\": 3 ").unwrap();
    std::fs::write(
        dir.join("config_nan.json"),
        "{\"safety\": {\"max_joint_velocity\": -1}}",
    )
    .unwrap();
    std::fs::write(dir.join("data.csv"), "sequence,label,x,y\n0,a,0,0\n").unwrap();
    std::fs::write(dir.join("not_a_model.json"), "{}").unwrap();
    std::fs::create_dir(dir.join("run")).unwrap();
}

const RATES: &str = "8000, 4000, 2000, 1600, 1000, 800, 500, 400, 320, 250, 200, 160, 125, 100";

#[rustfmt::skip]
const TABLE: &[Row] = &[
    // controller demo: every option before the build, the training or the run folder.
    row("controller", &["demo", "--no-build", "--rate", "nan"], 1, &["--rate NaN: must divide the JR3's 8000 Hz", RATES]),
    row("controller", &["demo", "--no-build", "--rate", "inf"], 1, &["--rate inf:"]),
    row("controller", &["demo", "--no-build", "--rate", "999"], 1, &["--rate 999: must divide", RATES]),
    row("controller", &["demo", "--no-build", "--rate", "-1000"], 1, &["--rate -1000:"]),
    row("controller", &["demo", "--no-build", "--duration", "1e20"], 1, &["--duration 100000000000000000000: must be a number of seconds in (0, 1e6]"]),
    row("controller", &["demo", "--no-build", "--duration", "-1"], 1, &["--duration -1: must be a number of seconds"]),
    row("controller", &["demo", "--no-build", "--timeout", "nan"], 1, &["--timeout NaN:"]),
    row("controller", &["demo", "--no-build", "--task", "nosuchtask"], 1, &["--task nosuchtask: neither a builtin task (planar, five_state, object3d) nor a task file"]),
    row("controller", &["demo", "--no-build", "--model", "missing.json"], 1, &["--model missing.json: cannot read"]),
    row("controller", &["demo", "--no-build", "--config", "bad_config.json"], 1, &["--config bad_config.json:"]),
    row("controller", &["demo", "--no-build", "--config", "missing.json"], 1, &["--config missing.json: cannot read"]),
    row("controller", &["demo", "--no-build", "--out", "/proc/x/y"], 1, &["--out /proc/x/y: cannot write in /proc"]),
    row("controller", &["demo", "--no-build", "--record", "/proc/x/r.mcap"], 1, &["--record /proc/x/r.mcap: cannot write in /proc"]),
    row("controller", &["demo", "--no-build", "--assist", "sideways"], 1, &["--assist"]),
    // --zenoh-namespace: a ROS 2 name (the demo's run prefix has `-`), and only with --zenoh.
    row("controller", &["demo", "--no-build", "--zenoh", "tcp/127.0.0.1:7447", "--zenoh-namespace", "teleop/demo-1"], 1, &["--zenoh-namespace teleop/demo-1: not a ROS 2 namespace", "e.g. teleop/cell1"]),
    row("controller", &["demo", "--no-build", "--zenoh", "tcp/127.0.0.1:7447", "--zenoh-namespace", "/teleop/cell1"], 1, &["--zenoh-namespace /teleop/cell1: not a ROS 2 namespace"]),
    row("controller", &["demo", "--no-build", "--zenoh-namespace", "teleop/cell1"], 1, &["--zenoh-namespace teleop/cell1:", "give --zenoh ENDPOINT too"]),
    // The plant's own check (`plant-sim run --check`), before training: one line, not chained.
    row("controller", &["demo", "--no-build", "--deviation", "9:0.1:0.2:0,0,0"], 1, &["plant-sim run failed: --deviation", "entries"]),
    row("controller", &["demo", "--no-build", "--model", "not_a_model.json"], 1, &["recognizer run failed: --model"]),
    row("controller", &["run", "--prefix", "x", "--idle-timeout", "nan"], 1, &["--idle-timeout NaN:"]),
    row("controller", &["run", "--prefix", "x", "--stale-after", "-0.5"], 1, &["--stale-after -0.5:"]),
    row("controller", &["run", "--prefix", "x", "--rate", "inf"], 1, &["--rate inf: must be a finite number > 0"]),
    row("controller", &["run", "--prefix", "x", "--task", "nosuchtask"], 1, &["planar, five_state, object3d"]),
    row("controller", &["run", "--prefix", "a/b"], 1, &["--prefix:"]),
    row("controller", &["latency", "--rates", "1000,999"], 2, &["--rates 999: must divide", RATES]),
    row("controller", &["latency", "--blocks", "0"], 2, &["--blocks 0: must be at least 1"]),
    row("controller", &["latency", "--block-seconds", "nan"], 2, &["--block-seconds NaN"]),
    row("controller", &["latency", "--out", "/proc/x/y"], 2, &["--out /proc/x/y: cannot write in /proc"]),
    // plant-sim
    row("plant-sim", &["run", "--prefix", "x", "--rate", "999"], 1, &["--rate 999: must divide", RATES]),
    row("plant-sim", &["run", "--prefix", "x", "--rate", "nan"], 1, &["--rate NaN:"]),
    row("plant-sim", &["run", "--prefix", "x", "--duration", "-5"], 1, &["--duration -5:"]),
    row("plant-sim", &["run", "--prefix", "x", "--duration", "1e20"], 1, &["--duration 1000"]),
    row("plant-sim", &["run", "--prefix", "x", "--peer-timeout", "inf"], 1, &["--peer-timeout inf:"]),
    row("plant-sim", &["run", "--prefix", "x", "--out", "/proc/x/y"], 1, &["--out /proc/x/y: cannot write in /proc"]),
    row("plant-sim", &["run", "--prefix", "x", "--record", "run"], 1, &["--record run: is a folder"]),
    row("plant-sim", &["run", "--prefix", "x", "--task", "nosuchtask"], 1, &["planar, five_state, object3d"]),
    row("plant-sim", &["synth", "--samples", "0", "--out", "train.csv"], 1, &["--samples 0: must be at least 1"]),
    row("plant-sim", &["synth", "--task", "planar", "--runs", "0", "--out", "train.csv"], 1, &["--runs 0: must be at least 1"]),
    row("plant-sim", &["synth", "--gestemes", "0", "--out", "train.csv"], 1, &["--gestemes 0"]),
    row("plant-sim", &["synth", "--noise", "nan", "--out", "train.csv"], 1, &["--noise NaN"]),
    row("plant-sim", &["synth", "--step", "-0.1", "--out", "train.csv"], 1, &["--step -0.1"]),
    row("plant-sim", &["synth", "--out", "/proc/x/train.csv"], 1, &["--out /proc/x/train.csv: cannot write in /proc"]),
    row("plant-sim", &["synth", "--task", "nosuchtask"], 1, &["planar, five_state, object3d"]),
    row("plant-sim", &["replay", "missing.mcap", "--peer-timeout", "nan"], 1, &["--peer-timeout NaN"]),
    // --run is the old name of --prefix: still accepted.
    row("plant-sim", &["replay", "missing.mcap", "--run", "a/b"], 1, &["--prefix:"]),
    row("plant-sim", &["replay", "missing.mcap", "--out", "/proc/x"], 1, &["--out /proc/x: cannot write in /proc"]),
    // recognizer
    row("recognizer", &["train", "--data", "data.csv", "--out", "m.json", "--folds", "0"], 1, &["--folds 0: must be at least 1"]),
    row("recognizer", &["train", "--data", "data.csv", "--out", "/proc/x/m.json"], 1, &["--out /proc/x/m.json: cannot write in /proc"]),
    row("recognizer", &["train", "--data", "data.csv", "--out", "m.json", "--cusum-drift", "inf"], 1, &["--cusum-drift inf"]),
    row("recognizer", &["train", "--data", "data.csv", "--out", "m.json", "--resample", "-1"], 1, &["--resample -1"]),
    row("recognizer", &["train", "--data", "missing.csv", "--out", "m.json"], 1, &["missing.csv"]),
    row("recognizer", &["run", "--prefix", "x", "--model", "missing.json"], 1, &["--model:", "missing.json"]),
    row("recognizer", &["run", "--prefix", "x", "--model", "m.json", "--idle-timeout", "-1"], 1, &["--idle-timeout -1:"]),
    row("recognizer", &["run", "--prefix", "x", "--model", "m.json", "--budget", "nan"], 1, &["--budget NaN"]),
    row("recognizer", &["demo", "--out", "/proc/x"], 1, &["--out /proc/x: cannot write in /proc"]),
    // teleop-plot
    row("teleop-plot", &["missing.mcap", "--cusum-threshold", "-1"], 1, &["--cusum-threshold -1: must be a finite number > 0"]),
    row("teleop-plot", &["missing.mcap", "--out", "/proc/x"], 1, &["--out /proc/x: cannot write in /proc"]),
    row("teleop-plot", &["missing.mcap", "--model", "missing.json"], 1, &["--model missing.json: cannot read"]),
    // teleop-topic
    row("teleop-topic", &["echo", "--prefix", "x", "state", "--timeout", "nan"], 1, &["--timeout NaN"]),
    row("teleop-topic", &["echo", "--prefix", "x", "state", "--count", "0"], 1, &["--count 0: must be at least 1"]),
    row("teleop-topic", &["hz", "--prefix", "x", "state", "--window", "-1"], 1, &["--window -1"]),
    row("teleop-topic", &["hz", "--prefix", "x", "state", "--seconds", "1e20"], 1, &["--seconds 1000"]),
    // check-driver: 2 is its status for "the check could not run"
    row("check-driver", &["--prefix", "x", "--seconds", "inf"], 2, &["--seconds inf"]),
    row("check-driver", &["--prefix", "x", "--attach-timeout", "-1"], 2, &["--attach-timeout -1"]),
    row("check-driver", &["--prefix", "x", "--end-timeout", "nan"], 2, &["--end-timeout NaN"]),
    row("check-driver", &["--prefix", "a/b"], 2, &["--prefix:"]),
    // experiments
    row("experiments", &["gestemes", "--trials", "0"], 1, &["--trials 0: must be at least 1"]),
    row("experiments", &["all", "--jobs", "0"], 1, &["--jobs 0: must be at least 1"]),
    row("experiments", &["noise", "--out", "/proc/x"], 1, &["--out /proc/x: cannot write in /proc"]),
    // example-driver (a real driver's rate need not divide the simulated JR3's)
    row("example-driver", &["--prefix", "x", "--rate", "nan"], 1, &["--rate NaN: must be within 1 … 8000"]),
    row("example-driver", &["--prefix", "x", "--rate", "-5"], 1, &["--rate -5:"]),
    row("example-driver", &["--prefix", "x", "--duration", "1e20"], 1, &["--duration 1000"]),
    row("example-driver", &["--prefix", "x", "--peer-timeout", "-1"], 1, &["--peer-timeout -1"]),
    row("example-driver", &["--run", "a/b"], 1, &["--prefix:"]),
];

#[test]
fn every_binary_refuses_bad_options_in_one_line_and_writes_nothing() {
    let bins = bin_dir();
    let base = std::env::temp_dir().join(format!("teleop-refusals-{}", std::process::id()));
    let mut failures = Vec::new();
    let mut binaries = BTreeSet::new();
    for (i, r) in TABLE.iter().enumerate() {
        binaries.insert(r.bin);
        let exe = bins.join(r.bin);
        assert!(
            exe.exists(),
            "{} not built: run `cargo build --release --workspace` first",
            exe.display()
        );
        let dir = base.join(format!("row{i}"));
        std::fs::create_dir_all(&dir).unwrap();
        inputs(&dir);
        let before = listing(&dir);
        let out = Command::new(&exe)
            .args(r.args)
            .current_dir(&dir)
            // Not under cargo: `controller demo` would build its siblings.
            .env_remove("CARGO")
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        let line = err.trim();
        let mut why = Vec::new();
        if out.status.code() != Some(r.code) {
            why.push(format!("exit {:?}, expected {}", out.status.code(), r.code));
        }
        for s in r.says {
            if !line.contains(s) {
                why.push(format!("does not say {s:?}"));
            }
        }
        if line.lines().count() != 1 {
            why.push("not one line".into());
        }
        if line.matches("error:").count() != 1 {
            why.push("`error:` not said exactly once".into());
        }
        if line.contains("panicked") {
            why.push("panicked".into());
        }
        let after = listing(&dir);
        let new: Vec<_> = after.difference(&before).collect();
        if !new.is_empty() {
            why.push(format!("left files behind: {new:?}"));
        }
        if !why.is_empty() {
            failures.push(format!(
                "{} {}: {}\n    stderr: {line}",
                r.bin,
                r.args.join(" "),
                why.join("; ")
            ));
        }
    }
    let _ = std::fs::remove_dir_all(&base);
    assert_eq!(binaries.len(), 8, "a row for every binary: {binaries:?}");
    assert!(
        failures.is_empty(),
        "{} of {} rows failed:\n{}",
        failures.len(),
        TABLE.len(),
        failures.join("\n")
    );
}

#[test]
fn print_config_prints_the_defaults_as_valid_input_to_config() {
    let bins = bin_dir();
    let dir = std::env::temp_dir().join(format!("teleop-print-config-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let controller = bins.join("controller");
    let printed = Command::new(&controller)
        .args(["run", "--print-config"])
        .output()
        .unwrap();
    assert!(printed.status.success(), "{printed:?}");
    let json: serde_json::Value = serde_json::from_slice(&printed.stdout).unwrap();
    assert!(json.get("fixture").is_some(), "{json}");
    let file = dir.join("defaults.json");
    std::fs::write(&file, &printed.stdout).unwrap();
    // Read back through --config (and checked at a rate): the same configuration.
    let again = Command::new(&controller)
        .args(["run", "--print-config", "--rate", "1000", "--config"])
        .arg(&file)
        .output()
        .unwrap();
    assert!(again.status.success(), "{again:?}");
    let json_again: serde_json::Value = serde_json::from_slice(&again.stdout).unwrap();
    assert_eq!(json, json_again);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn progress_volume_follows_quiet_and_verbose() {
    let bins = bin_dir();
    let dir = std::env::temp_dir().join(format!("teleop-verbosity-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let synth = Command::new(bins.join("plant-sim"))
        .args(["synth", "--gestemes", "3", "--samples", "3", "--out"])
        .arg(dir.join("train.csv"))
        .output()
        .unwrap();
    assert!(synth.status.success(), "{synth:?}");
    let train = |flag: Option<&str>| {
        let mut c = Command::new(bins.join("recognizer"));
        c.args(["train", "--select", "off", "--data"])
            .arg(dir.join("train.csv"))
            .arg("--out")
            .arg(dir.join("model.json"));
        if let Some(f) = flag {
            c.arg(f);
        }
        let out = c.output().unwrap();
        assert!(out.status.success(), "{out:?}");
        String::from_utf8_lossy(&out.stderr).lines().count()
    };
    let (quiet, normal, verbose) = (train(Some("-q")), train(None), train(Some("-v")));
    assert_eq!(quiet, 0, "-q: no progress");
    assert!(
        (1..=4).contains(&normal),
        "a line per stage, not per step: {normal}"
    );
    assert!(verbose > normal, "-v: every step ({verbose} vs {normal})");
    let _ = std::fs::remove_dir_all(&dir);
}
