//! Constant memory for any duration, with real processes on real iceoryx2 channels: the
//! loop started for 600 s and for 10⁶ s (11.6 days) holds the same memory in each of its
//! three processes, and the long run's plant starts at once and streams its records.
//! Before, the plant reserved ≈ 200 B per tick of `--duration` up front and locked it with
//! `mlockall`: `--duration 1e6` aborted ("memory allocation of 200000000200 bytes failed").
//!
//! Every child is killed and reaped when its guard drops; every wait has a watchdog.
//! (How long the starts take is printed, not asserted: timings belong in benchmarks.)

mod loop_common;

use loop_common::{out_dir, start, train_planar_model, Process, SERIAL};
use shm_types::services;
use std::path::Path;
use std::time::{Duration, Instant};

/// How long a process may take to end after SIGTERM before it is killed (and the test
/// fails: a killed process has no successful status).
const SIGTERM_GRACE: Duration = Duration::from_secs(30);

/// Resident memory of `p` now, kB (`VmRSS`); `p` must still run.
fn rss_kb(p: &Process) -> u64 {
    let status = std::fs::read_to_string(format!("/proc/{}/status", p.pid())).unwrap();
    let state = status.lines().find(|l| l.starts_with("State:"));
    assert!(
        !state.is_some_and(|l| l.contains("zombie") || l.contains("dead")),
        "{} ended before its memory was read: {}",
        p.name(),
        p.log_text()
    );
    status
        .lines()
        .find_map(|l| l.strip_prefix("VmRSS:"))
        .and_then(|v| v.split_whitespace().next())
        .and_then(|v| v.parse().ok())
        .unwrap_or_else(|| panic!("no VmRSS in {status}"))
}

/// Starts the loop for `duration` s, lets it run 3 s after the plant's first tick, and
/// returns (plant start time, RSS kB of plant / controller / recogniser, ticks written).
fn run_for(dir: &Path, model: &Path, duration: &str) -> (Duration, [u64; 3], u64) {
    let prefix = services::unique_run_prefix("mem");
    let common = ["--prefix", &prefix, "--clock", "lockstep", "--no-rt"];
    let mut rec = start(
        "recognizer",
        "recognizer",
        &[&["run", "--model", model.to_str().unwrap()], &common[..]].concat(),
        dir.join(format!("recognizer-{duration}.log")),
    );
    let mut ctl = start(
        "controller",
        "controller",
        &[&["run"][..], &common[..]].concat(),
        dir.join(format!("controller-{duration}.log")),
    );
    // The peers first, so that the plant's start is its own (allocation, records, lock).
    std::thread::sleep(Duration::from_millis(500));
    let out = dir.join(format!("plant-{duration}"));
    let spawned = Instant::now();
    let mut plant = start(
        "plant-sim",
        "plant-sim",
        &[
            &[
                "run",
                "--duration",
                duration,
                "--peer-timeout",
                "20",
                "--out",
                out.to_str().unwrap(),
            ],
            &common[..],
        ]
        .concat(),
        dir.join(format!("plant-{duration}.log")),
    );
    while !plant.log_text().contains("started") {
        assert!(
            spawned.elapsed() < Duration::from_secs(60),
            "watchdog: the plant never started; {}",
            plant.log_text()
        );
        std::thread::sleep(Duration::from_millis(2));
    }
    let start = spawned.elapsed();
    std::thread::sleep(Duration::from_secs(3));
    let rss = [rss_kb(&plant), rss_kb(&ctl), rss_kb(&rec)];
    assert!(
        plant.terminate(SIGTERM_GRACE).unwrap().success(),
        "{}",
        plant.log_text()
    );
    assert!(
        ctl.terminate(SIGTERM_GRACE).unwrap().success(),
        "{}",
        ctl.log_text()
    );
    assert!(
        rec.terminate(SIGTERM_GRACE).unwrap().success(),
        "{}",
        rec.log_text()
    );
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("plant.json")).unwrap()).unwrap();
    let ticks = summary["ticks"].as_u64().unwrap();
    let rows = std::fs::read_to_string(out.join("ticks.csv"))
        .unwrap()
        .lines()
        .count() as u64
        - 1;
    assert_eq!(rows, ticks, "every tick streamed to ticks.csv");
    assert_eq!(summary["records_dropped"], 0, "lockstep streams losslessly");
    (start, rss, ticks)
}

#[test]
fn memory_of_every_process_is_independent_of_the_duration() {
    let _g = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let dir = out_dir("memory");
    let model = train_planar_model(&dir);
    // Short still means minutes: a lockstep loop that has the machine to itself covers a
    // 60 s run in under 3 s (the plant had ended, a zombie, when its memory was read).
    let (short_start, short, short_ticks) = run_for(&dir, &model, "600");
    let (long_start, long, long_ticks) = run_for(&dir, &model, "1e6");
    println!(
        "start of the plant (spawn → first tick): 600 s run {short_start:?}, 10⁶ s run \
         {long_start:?}; RSS kB plant / controller / recogniser after 3 s: {short:?} \
         ({short_ticks} ticks) against {long:?} ({long_ticks} ticks)"
    );
    assert!(short_ticks > 100 && long_ticks > 100, "both loops ran");
    for (k, who) in ["plant", "controller", "recognizer"].iter().enumerate() {
        // The 10⁶ s plant would need ≈ 200 GB for a per-tick reservation; a few MB of
        // difference is page-cache and allocator noise.
        assert!(
            long[k] <= short[k] + 8 * 1024,
            "{who}: {} kB for 10⁶ s against {} kB for 600 s",
            long[k],
            short[k]
        );
    }
}
