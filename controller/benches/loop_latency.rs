//! Latency benchmark of the closed loop against the raw iceoryx2 round trip.
//!
//! In one run, at 1 kHz and at 8 kHz:
//! 1. **raw round trip**: (and once more with a third process that, like the recogniser,
//!    receives every state and answers with an intent-sized message) this program sends a [`PlantStateMsg`] to a child process (itself,
//!    re-executed as an echo) which answers with a [`CommandMsg`] at once — the same
//!    channels, event wake-ups and message sizes as the loop, nothing computed; paced at
//!    the loop's rate with absolute deadlines;
//! 2. **the loop**: `controller demo --clock realtime --rate R` (three processes), its
//!    sensor-to-command latency (state published → command received by the plant).
//!
//! Prints p50/p99/p99.9/max of both and the ratio loop/raw. Needs the sibling binaries
//! (`cargo build --release -p plant-sim -p recognizer`). Run:
//! `cargo bench -p controller --bench loop_latency` (env `LOOP_BENCH_SECONDS`, default 10).

use hdrhistogram::Histogram;
use shm_types::messages::{CommandMsg, IntentMsg, PlantStateMsg};
use shm_types::rt;
use shm_types::services::{node, unique_run_prefix, Inbox, Outbox, ServiceNames};
use std::path::PathBuf;
use std::process::{Command, Stdio};
use std::time::Duration;

fn echo(prefix: &str) {
    let names = ServiceNames::new(prefix).unwrap();
    let node = node("bench-echo").unwrap();
    let inbox: Inbox<PlantStateMsg> = Inbox::open(&node, &names.state).unwrap();
    let out: Outbox<CommandMsg> = Outbox::open(&node, &names.command).unwrap();
    loop {
        while let Some(s) = inbox.receive().unwrap() {
            let c = CommandMsg {
                sequence: s.sequence,
                ..CommandMsg::default()
            };
            out.send(&c).unwrap();
            if s.flags != 0 {
                return;
            }
        }
        if !inbox.wait(Duration::from_secs(10)).unwrap() {
            return;
        }
    }
}

// A stand-in for the recogniser: receives every state, answers with an intent-sized
// message, computes nothing.
fn sink(prefix: &str) {
    let names = ServiceNames::new(prefix).unwrap();
    let node = node("bench-sink").unwrap();
    let inbox: Inbox<PlantStateMsg> = Inbox::open(&node, &names.state).unwrap();
    let out: Outbox<IntentMsg> = Outbox::open(&node, &names.intent).unwrap();
    loop {
        while let Some(s) = inbox.receive().unwrap() {
            let i = IntentMsg {
                sequence: s.sequence,
                ..IntentMsg::default()
            };
            out.send(&i).unwrap();
            if s.flags != 0 {
                return;
            }
        }
        if !inbox.wait(Duration::from_secs(10)).unwrap() {
            return;
        }
    }
}

fn raw_round_trip(rate_hz: f64, samples: u64, with_sink: bool) -> Histogram<u64> {
    let prefix = unique_run_prefix("benchraw");
    let names = ServiceNames::new(&prefix).unwrap();
    let node = node("bench-ping").unwrap();
    let out: Outbox<PlantStateMsg> = Outbox::open(&node, &names.state).unwrap();
    let inbox: Inbox<CommandMsg> = Inbox::open(&node, &names.command).unwrap();
    let mut child = Command::new(std::env::current_exe().unwrap())
        .env("LOOP_BENCH_ECHO", &prefix)
        .stdout(Stdio::null())
        .spawn()
        .unwrap();
    let mut sink_child = with_sink.then(|| {
        Command::new(std::env::current_exe().unwrap())
            .env("LOOP_BENCH_SINK", &prefix)
            .stdout(Stdio::null())
            .spawn()
            .unwrap()
    });
    let needed = 1 + with_sink as usize;
    while out.subscribers() < needed || inbox.publishers() < 1 {
        std::thread::sleep(Duration::from_millis(2));
    }
    let mut h = Histogram::<u64>::new_with_bounds(1, 10_000_000_000, 3).unwrap();
    let period = (1e9 / rate_hz) as u64;
    let t0 = rt::monotonic_ns() + 5_000_000;
    let mut msg = PlantStateMsg::default();
    let mut lost = 0u64;
    for n in 0..samples {
        rt::sleep_until_ns(t0 + n * period);
        msg.sequence = n;
        msg.flags = (n + 1 == samples) as u32;
        let sent = rt::monotonic_ns();
        out.send(&msg).unwrap();
        'wait: loop {
            while let Some(c) = inbox.receive().unwrap() {
                if c.sequence == n {
                    h.record((rt::monotonic_ns() - sent).max(1)).unwrap();
                    break 'wait;
                }
            }
            // An answer can be lost when the echo falls more than a buffer behind (safe
            // overflow); count it and go on rather than wait for ever.
            if rt::monotonic_ns() - sent > 100_000_000 {
                lost += 1;
                break;
            }
            inbox.wait(Duration::from_millis(10)).unwrap();
        }
    }
    if lost > 0 {
        println!("({lost} of {samples} raw answers lost at {rate_hz} Hz)");
    }
    let _ = child.kill();
    let _ = child.wait();
    if let Some(c) = sink_child.as_mut() {
        let _ = c.kill();
        let _ = c.wait();
    }
    h
}

fn loop_run(rate_hz: f64, seconds: f64, fifo: bool) -> serde_json::Value {
    let exe = std::env::current_exe().unwrap();
    // target/release/deps/loop_latency-… → target/release
    let dir: PathBuf = exe.parent().unwrap().parent().unwrap().to_path_buf();
    let out = dir.join("loop-bench").join(format!("{rate_hz}-{fifo}"));
    let output = Command::new(dir.join("controller"))
        .args(["demo", "--clock", "realtime", "--json", "--no-build"])
        .args(if fifo { &[][..] } else { &["--no-rt"][..] })
        .arg("--rate")
        .arg(rate_hz.to_string())
        .arg("--duration")
        .arg(seconds.to_string())
        .arg("--bin-dir")
        .arg(&dir)
        .arg("--out")
        .arg(&out)
        .output()
        .expect("controller demo runs (build it and the siblings with --release first)");
    assert!(
        output.status.success(),
        "{}",
        String::from_utf8_lossy(&output.stderr)
    );
    serde_json::from_slice(&output.stdout).unwrap()
}

fn us(v: u64) -> f64 {
    v as f64 / 1000.0
}

fn main() {
    if let Ok(prefix) = std::env::var("LOOP_BENCH_ECHO") {
        echo(&prefix);
        return;
    }
    if let Ok(prefix) = std::env::var("LOOP_BENCH_SINK") {
        sink(&prefix);
        return;
    }
    if std::env::args().any(|a| a == "--list") {
        return;
    }
    let seconds: f64 = std::env::var("LOOP_BENCH_SECONDS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(10.0);
    println!("stage | rate | p50 µs | p99 µs | p99.9 µs | max µs");
    for rate in [1000.0, 8000.0] {
        let raw = raw_round_trip(rate, (seconds * rate) as u64, false);
        let raw3 = raw_round_trip(rate, (seconds * rate) as u64, true);
        println!(
            "raw round trip + a second subscriber answering (3 processes) | {rate} Hz | {:.1} | {:.1} | {:.1} | {:.1}",
            us(raw3.value_at_quantile(0.5)),
            us(raw3.value_at_quantile(0.99)),
            us(raw3.value_at_quantile(0.999)),
            us(raw3.max())
        );
        println!(
            "raw iceoryx2 round trip | {rate} Hz | {:.1} | {:.1} | {:.1} | {:.1}",
            us(raw.value_at_quantile(0.5)),
            us(raw.value_at_quantile(0.99)),
            us(raw.value_at_quantile(0.999)),
            us(raw.max())
        );
        for fifo in [true, false] {
            let l = loop_run(rate, seconds, fifo);
            let what = if fifo {
                "mlockall + SCHED_FIFO"
            } else {
                "--no-rt"
            };
            let s = &l["latency_us"]["sensor_to_command"];
            println!(
                "loop sensor-to-command ({what}) | {rate} Hz | {} | {} | {} | {}",
                s["p50"], s["p99"], s["p999"], s["max"]
            );
            let r = &l["latency_us"]["recognizer_compute"];
            println!(
                "recognizer compute ({what}) | {rate} Hz | {} | {} | {} | {}",
                r["p50"], r["p99"], r["p999"], r["max"]
            );
            println!(
                "ratio loop/raw at {rate} Hz ({what}): p50 {:.2}, p99 {:.2}; deadline misses {} of {} ticks",
                s["p50"].as_f64().unwrap_or(f64::NAN) / us(raw.value_at_quantile(0.5)),
                s["p99"].as_f64().unwrap_or(f64::NAN) / us(raw.value_at_quantile(0.99)),
                l["deadline_misses"],
                l["ticks"]
            );
        }
    }
}
