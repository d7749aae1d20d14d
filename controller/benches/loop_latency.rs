//! Latency benchmark of the closed loop against the raw iceoryx2 round trip.
//!
//! One implementation: this bench runs `controller latency` (see
//! `src/bin/controller/latency.rs`) — at 1 kHz and 8 kHz the raw round trip of a
//! `PlantStateMsg` to an echo process and the loop in realtime (sensor-to-command, the
//! recogniser's and the controller's compute times) — and compares the figures with the
//! repository's baseline (`docs/latency-baseline.json`), failing when a stage's p99 or
//! p99.9 ratio to the raw round trip grew by more than the factor. Needs the sibling
//! binaries (`cargo build --release -p plant-sim -p recognizer`). Run:
//! `cargo bench -p controller --bench loop_latency` (env `LOOP_BENCH_SECONDS`, default 10;
//! the histograms go to `target/loop-latency`).

use std::path::PathBuf;
use std::process::{Command, ExitCode};

fn main() -> ExitCode {
    if std::env::args().any(|a| a == "--list") {
        return ExitCode::SUCCESS;
    }
    let seconds = std::env::var("LOOP_BENCH_SECONDS").unwrap_or_else(|_| "10".into());
    let exe = PathBuf::from(env!("CARGO_BIN_EXE_controller"));
    let repo = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..");
    let target = exe
        .parent()
        .and_then(|p| p.parent())
        .map_or_else(|| PathBuf::from("target"), |t| t.to_path_buf());
    let status = Command::new(&exe)
        .args(["latency", "--seconds", &seconds, "--no-build"])
        .arg("--baseline")
        .arg(repo.join("docs").join("latency-baseline.json"))
        .arg("--out")
        .arg(target.join("loop-latency"))
        .status();
    match status {
        Ok(s) if s.success() => ExitCode::SUCCESS,
        Ok(_) => ExitCode::FAILURE,
        Err(e) => {
            eprintln!("cannot run {}: {e}", exe.display());
            ExitCode::FAILURE
        }
    }
}
