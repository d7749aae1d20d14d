//! Latency benchmark of the closed loop: the latency gate's long mode.
//!
//! One implementation: this bench runs `controller latency --mode long` (see
//! `src/bin/controller/latency.rs` and docs/LATENCY.md) — at 1 kHz and 8 kHz, interleaved
//! blocks of the references (raw iceoryx2 round trip, a CPU kernel on each CPU) and the
//! loop in realtime — and compares the figures with the repository's baseline
//! (`docs/latency-baseline.json`). Needs the sibling binaries (`cargo build --release -p
//! plant-sim -p recognizer`). Run: `cargo bench -p controller --bench loop_latency` (env
//! `LOOP_BENCH_MODE`, default `long`; the figures go to `target/loop-latency`).

use std::path::PathBuf;
use std::process::{Command, ExitCode};

fn main() -> ExitCode {
    if std::env::args().any(|a| a == "--list") {
        return ExitCode::SUCCESS;
    }
    let mode = std::env::var("LOOP_BENCH_MODE").unwrap_or_else(|_| "long".into());
    let exe = PathBuf::from(env!("CARGO_BIN_EXE_controller"));
    let repo = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..");
    let target = exe
        .parent()
        .and_then(|p| p.parent())
        .map_or_else(|| PathBuf::from("target"), |t| t.to_path_buf());
    let status = Command::new(&exe)
        .args(["latency", "--mode", &mode, "--no-build"])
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
