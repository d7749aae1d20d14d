//! Shared helpers of the closed-loop integration tests: the sibling binaries, a demo run
//! under a watchdog, and the shared-memory leak check.
#![allow(dead_code)]

use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::Mutex;
use std::time::Duration;
pub use teleop_harness::{Output, Process, Stream};

/// The loop tests run one at a time: each starts three processes on a 2-core machine, and
/// the shared-memory check counts files machine-wide.
pub static SERIAL: Mutex<()> = Mutex::new(());

/// The directory of `controller`, `plant-sim` and `recognizer` (the same target dir). The
/// siblings are built with the test's profile when missing.
pub fn bin_dir() -> PathBuf {
    let me = PathBuf::from(env!("CARGO_BIN_EXE_controller"));
    let dir = me.parent().unwrap().to_path_buf();
    let missing = ["plant-sim", "recognizer"]
        .iter()
        .any(|n| teleop_harness::sibling(&dir, n).is_err());
    if missing {
        teleop_harness::cargo_build(&dir, &["plant-sim", "recognizer"], false).unwrap();
    }
    dir
}

/// `program` of the binaries' folder with `args` as the child `name`, its stderr in `log`;
/// killed and reaped when dropped.
pub fn start<S: AsRef<std::ffi::OsStr>>(
    name: &str,
    program: &str,
    args: &[S],
    log: PathBuf,
) -> Process {
    let mut cmd = Command::new(bin_dir().join(program));
    cmd.args(args).stdin(Stdio::null());
    Process::logged(name, cmd, log).unwrap()
}

/// A fresh output folder under the target dir.
pub fn out_dir(name: &str) -> PathBuf {
    let d = bin_dir()
        .join("loop-tests")
        .join(format!("{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// The loop's iceoryx2 files: shared memory under its prefix in /dev/shm, and the node
/// and service files under its root folder (`shm_types::services::local_domain`: this
/// user's domain, shared by every loop this user runs).
pub fn iceoryx_files() -> usize {
    let domain = shm_types::services::local_domain();
    let count = |p: &str, prefix: &str| {
        std::fs::read_dir(p)
            .map(|r| {
                r.filter_map(|e| e.ok())
                    .filter(|e| e.file_name().to_string_lossy().starts_with(prefix))
                    .count()
            })
            .unwrap_or(0)
    };
    count("/dev/shm", &domain.prefix)
        + count(&format!("{}nodes", domain.root), "")
        + count(&format!("{}services", domain.root), "")
}

/// Runs `controller demo` with `args` (plus `--json --no-build --no-rt --bin-dir --out`)
/// under a watchdog of `limit`; the child is killed and reaped if it overruns. Returns the
/// summary JSON.
pub fn demo(out: &Path, args: &[&str], limit: Duration) -> Value {
    demo_with_stderr(out, args, limit).0
}

/// [`demo`], and what the demo said on stderr.
pub fn demo_with_stderr(out: &Path, args: &[&str], limit: Duration) -> (Value, String) {
    let dir = bin_dir();
    let mut cmd = Command::new(dir.join("controller"));
    cmd.arg("demo")
        .args(args)
        .args(["--json", "--no-build", "--no-rt"])
        .arg("--bin-dir")
        .arg(&dir)
        .arg("--out")
        .arg(out);
    let mut demo = Process::spawn("controller demo", cmd, Output::Lines, Output::Lines).unwrap();
    let status = demo
        .wait_for(limit)
        .unwrap_or_else(|e| panic!("controller demo {args:?}: {e}"));
    let stderr = demo.text(Stream::Stderr);
    assert!(
        status.success(),
        "controller demo {args:?} failed: {stderr}"
    );
    (
        serde_json::from_str(&demo.text(Stream::Stdout)).expect("summary JSON on stdout"),
        stderr,
    )
}

/// The `latency_ns` column of a run's ticks.csv (None = no command).
pub fn latencies(out: &Path) -> Vec<Option<u64>> {
    let text = std::fs::read_to_string(out.join("ticks.csv")).unwrap();
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let col = header.iter().position(|h| *h == "latency_ns").unwrap();
    lines
        .map(|l| l.split(',').nth(col).unwrap().parse().ok())
        .collect()
}

/// A recogniser model for the planar task, trained into `dir` from three scripted runs
/// (`plant-sim synth` + `recognizer train`); returns its path. The model is pinned to the
/// light configuration these loop tests were written against (the paper preset with
/// composed task input, no model selection: 4-state gestemes over 25 symbols), not
/// `train`'s defaults, so the loop's timing tests do not change with the recogniser's
/// defaults.
pub fn train_planar_model(dir: &Path) -> PathBuf {
    let bins = bin_dir();
    let train = dir.join("train.csv");
    let model = dir.join("model.json");
    assert!(Command::new(bins.join("plant-sim"))
        .args(["synth", "--task", "planar", "--runs", "3", "--seed", "1", "--out"])
        .arg(&train)
        .status()
        .unwrap()
        .success());
    assert!(Command::new(bins.join("recognizer"))
        .arg("train")
        .arg("--data")
        .arg(&train)
        .arg("--out")
        .arg(&model)
        .args([
            "--preset",
            "paper",
            "--task-input",
            "composed",
            "--select",
            "off"
        ])
        .stderr(Stdio::null())
        .status()
        .unwrap()
        .success());
    model
}
