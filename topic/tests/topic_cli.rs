//! The topic tools against a real channel: a publisher in this test process sends plant
//! states at 1 kHz on its own run prefix; `teleop-topic` (the real binary) lists it, echoes
//! it and measures its rate, attached read-only.

use shm_types::messages::PlantStateMsg;
use shm_types::services::{node, running_channels, unique_run_prefix, Outbox, ServiceNames};
use std::process::Command;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

const EXE: &str = env!("CARGO_BIN_EXE_teleop-topic");

/// A 1 kHz state publisher on its own thread until `stop`; returns the run prefix.
fn publisher(stop: Arc<AtomicBool>) -> (String, std::thread::JoinHandle<u64>) {
    let run = unique_run_prefix("topic");
    let names = ServiceNames::new(&run).unwrap();
    let (ready_tx, ready_rx) = std::sync::mpsc::channel();
    let handle = std::thread::spawn(move || {
        let node = node(&format!("topic-test-{}", std::process::id())).unwrap();
        let outbox = Outbox::<PlantStateMsg>::open(&node, &names.state).unwrap();
        ready_tx.send(()).unwrap();
        let t0 = shm_types::rt::monotonic_ns();
        let mut k = 0u64;
        // Bounded: at most 60 s even if the test forgets to stop it.
        while !stop.load(Ordering::Relaxed) && k < 60_000 {
            let deadline = t0 + k * 1_000_000;
            shm_types::rt::sleep_until_ns(deadline);
            let state = PlantStateMsg {
                sequence: k,
                time: k as f64 * 1e-3,
                period: 1e-3,
                publish_ns: shm_types::rt::monotonic_ns(),
                ..Default::default()
            };
            outbox.send(&state).unwrap();
            k += 1;
        }
        k
    });
    ready_rx.recv_timeout(Duration::from_secs(10)).unwrap();
    (run, handle)
}

fn topic(args: &[&str]) -> std::process::Output {
    Command::new(EXE)
        .args(args)
        .output()
        .expect("teleop-topic runs")
}

#[test]
fn list_echo_and_hz_read_a_live_channel_without_publishing() {
    let stop = Arc::new(AtomicBool::new(false));
    let (run, handle) = publisher(stop.clone());

    let out = topic(&["list"]);
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let line = text
        .lines()
        .position(|l| l == run)
        .unwrap_or_else(|| panic!("{run} not in\n{text}"));
    assert!(
        text.lines()
            .nth(line + 1)
            .is_some_and(|l| l.trim_start().starts_with("state")),
        "{text}"
    );

    let out = topic(&["echo", "--prefix", &run, "state", "--count", "3"]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let lines: Vec<String> = String::from_utf8_lossy(&out.stdout)
        .lines()
        .map(String::from)
        .collect();
    assert_eq!(lines.len(), 3, "{lines:?}");
    let sequences: Vec<u64> = lines
        .iter()
        .map(|l| {
            let key = "\"sequence\":";
            let at = l.find(key).unwrap_or_else(|| panic!("no sequence in {l}")) + key.len();
            l[at..].split([',', '}']).next().unwrap().parse().unwrap()
        })
        .collect();
    assert!(sequences.windows(2).all(|w| w[1] > w[0]), "{sequences:?}");
    assert!(
        lines[0].starts_with('{') && lines[0].contains("\"period\":0.001"),
        "{}",
        lines[0]
    );

    let out = topic(&["hz", "--prefix", &run, "state", "--seconds", "2.5"]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = String::from_utf8_lossy(&out.stdout);
    let rates: Vec<f64> = text
        .lines()
        .filter_map(|l| l.strip_prefix("average rate: "))
        .map(|l| l.split(' ').next().unwrap().parse().unwrap())
        .collect();
    assert!(rates.len() >= 2, "{text}");
    // The publisher paces on absolute deadlines: the rate measured on its stamps is 1 kHz
    // whatever the reader's wake-ups (generous: a shared 2-core machine).
    for r in &rates {
        assert!((*r - 1000.0).abs() < 50.0, "{r} Hz in\n{text}");
    }

    // Read-only: the tools never became a publisher of the channel.
    let names = ServiceNames::new(&run).unwrap();
    let probe = node(&format!("topic-probe-{}", std::process::id())).unwrap();
    let reader =
        shm_types::services::Reader::<PlantStateMsg>::attach(&probe, &names.state).unwrap();
    assert_eq!(reader.publishers(), 1);
    drop(reader);

    stop.store(true, Ordering::Relaxed);
    let sent = handle.join().unwrap();
    assert!(sent > 1000, "{sent}");
}

#[test]
fn a_prefix_without_a_loop_is_refused_and_nothing_is_created() {
    let run = unique_run_prefix("topic-none");
    let started = Instant::now();
    let out = topic(&["echo", "--prefix", &run, "intent", "--once"]);
    assert_eq!(out.status.code(), Some(1));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("no channel") && err.contains(&run), "{err}");
    assert!(started.elapsed() < Duration::from_secs(10));
    assert!(
        !running_channels().unwrap().iter().any(|c| c.run == run),
        "the tool created a channel"
    );
    let out = topic(&["hz", "--prefix", &run, "state", "--window", "nan"]);
    assert_eq!(out.status.code(), Some(1));
    assert!(
        String::from_utf8_lossy(&out.stderr).contains("--window NaN"),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let out = topic(&["echo", "--prefix", &run, "truth"]);
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("state, command, intent"));
}
