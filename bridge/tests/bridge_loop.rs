//! The bridge against real loops: real processes over real iceoryx2 channels and real
//! Zenoh over loopback TCP, each test with its own run prefixes and ports, a watchdog on
//! every child, children always reaped ([`Proc`] kills and reaps on drop).

use serde_json::Value;
use shm_types::messages::{GroundTruthMsg, PlantStateMsg};
use shm_types::services::{node, unique_run_prefix, Reader, ServiceNames};
use std::collections::HashMap;
use std::path::PathBuf;
use std::process::Command;
use std::time::{Duration, Instant};
use teleop_bridge::harness::{bin_dir, free_port, train_planar_model, LoopCommands, Proc};

fn bridge_exe() -> PathBuf {
    PathBuf::from(env!("CARGO_BIN_EXE_teleop-bridge"))
}

fn bins() -> PathBuf {
    bin_dir(&bridge_exe()).expect("the loop's binaries")
}

fn out_dir(name: &str) -> PathBuf {
    let d = bins()
        .join("bridge-tests")
        .join(format!("{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn client_script() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/zenoh_client.py")
}

fn bridge(args: &[&str]) -> Command {
    let mut c = Command::new(bridge_exe());
    c.args(args);
    c
}

/// The JSON of a bridge's `summary` line.
fn summary(p: &Proc) -> Value {
    let text = p.stderr();
    let line = text
        .lines()
        .rev()
        .find_map(|l| l.strip_prefix("teleop-bridge: summary "))
        .unwrap_or_else(|| panic!("{}: no summary line in\n{text}", p.name));
    serde_json::from_str(line).unwrap()
}

#[test]
fn a_bad_or_taken_endpoint_is_one_line_and_a_failed_exit() {
    let run = |args: &[&str]| {
        let out = bridge(args).output().unwrap();
        (
            out.status,
            String::from_utf8_lossy(&out.stderr).trim().to_string(),
        )
    };
    let (status, err) = run(&["--prefix", "x", "--listen", "127.0.0.1:7447"]);
    assert_eq!(status.code(), Some(2), "{err}");
    assert_eq!(err.lines().count(), 1, "{err}");
    assert!(
        err.contains("--listen \"127.0.0.1:7447\": not a Zenoh endpoint"),
        "{err}"
    );

    let (status, err) = run(&["--prefix", "x", "--connect", "quic/127.0.0.1:1"]);
    assert_eq!(status.code(), Some(2), "{err}");
    assert!(err.contains("transport \"quic\" is not built in"), "{err}");

    // A port someone holds cannot be bound: said before anything else starts.
    let holder = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    let taken = format!("tcp/127.0.0.1:{}", holder.local_addr().unwrap().port());
    let (status, err) = run(&["--prefix", "x", "--listen", &taken]);
    assert_eq!(status.code(), Some(2), "{err}");
    assert_eq!(err.lines().count(), 1, "{err}");
    assert!(err.contains("cannot open the Zenoh session"), "{err}");

    let (status, err) = run(&["--prefix", "x", "--inbound", "command"]);
    assert_eq!(status.code(), Some(2), "{err}");
    assert!(err.contains("--allow-commands"), "{err}");

    // The truth comes in only where the state does (no plant of its own there).
    let (status, err) = run(&["--prefix", "x", "--inbound", "truth"]);
    assert_eq!(status.code(), Some(2), "{err}");
    assert_eq!(err.lines().count(), 1, "{err}");
    assert!(
        err.contains("--inbound truth: only beside --inbound state"),
        "{err}"
    );
}

// The ROS 2 messages on Zenoh, decoded by hand in Rust and by the Python client.
#[path = "bridge_loop/ros_messages.rs"]
mod ros_messages;

fn ms_since(t0: Instant, t: Instant) -> f64 {
    t.saturating_duration_since(t0).as_secs_f64() * 1e3
}

/// When `p` said, after `killed`, that its peer bridge left and that `channel` stopped
/// (ms): the first within 100 ms (issue 18), the other within 1 s (generous for a loaded
/// 2-core machine; the quiet notice comes at --quiet-ms, 50 ms).
fn said_lost(p: &Proc, channel: &str, killed: Instant) -> (f64, f64) {
    let at = |pattern: &str| {
        p.wait_line(pattern, killed, Duration::from_secs(5))
            .map(|(t, _)| ms_since(killed, t))
    };
    let (gone, quiet) = (at("gone"), at(&format!("no {channel} from the network")));
    let (Some(gone), Some(quiet)) = (gone, quiet) else {
        panic!(
            "{}: gone {gone:?}, quiet {quiet:?}:\n{}",
            p.name,
            p.stderr()
        );
    };
    assert!(
        gone.min(quiet) < 100.0 && gone.max(quiet) < 1000.0,
        "{}: gone after {gone:.1} ms, quiet after {quiet:.1} ms:\n{}",
        p.name,
        p.stderr()
    );
    (gone, quiet)
}

/// The remote recogniser, its failures, and garbage from the network:
/// loop L (plant, controller) ← bridge A (L, --inbound intent, listens) ⇄ loopback TCP ⇄
/// bridge B (R, --inbound state --inbound truth, connects) → recogniser on R; R's truth
/// channel carries L's truth (so the remote host can score its recogniser).
#[test]
fn a_remote_recogniser_drives_the_fixture_and_failures_are_said_and_healed() {
    let bins = bins();
    let out = out_dir("remote");
    let model = train_planar_model(&bins, &out).unwrap();
    let local = unique_run_prefix("bridge-l");
    let remote = unique_run_prefix("bridge-r");
    let ns = format!("teleop/{local}");
    let port = free_port();
    let endpoint = format!("tcp/127.0.0.1:{port}");
    let lc = LoopCommands {
        bins: &bins,
        prefix: &local,
    };
    let rc = LoopCommands {
        bins: &bins,
        prefix: &remote,
    };
    let a_args = [
        "--prefix",
        &local,
        "--inbound",
        "intent",
        "--listen",
        &endpoint,
    ];
    let b_args = [
        "--prefix",
        &remote,
        "--namespace",
        &ns,
        "--inbound",
        "state",
        "--inbound",
        "truth",
        "--connect",
        &endpoint,
    ];
    let seconds = 16.0;
    let mut plant = Proc::spawn("plant", lc.plant(seconds, 1, &out)).unwrap();
    let _controller = Proc::spawn("controller", lc.controller()).unwrap();
    let a = Proc::spawn("bridge A", bridge(&a_args)).unwrap();
    let b = Proc::spawn("bridge B", bridge(&b_args)).unwrap();
    let _recognizer = Proc::spawn("recognizer", rc.recognizer(&model)).unwrap();
    let t0 = Instant::now();
    let flowing = a.wait_line("attached to the loop", t0, Duration::from_secs(30));
    assert!(flowing.is_some(), "A: {}", a.stderr());
    // 0. For 3 s: the truth on R, published by B, is L's own, message for message (both
    // read here from iceoryx2, paired by sequence).
    let n = node(&format!("bridge-remote-test-{}", std::process::id())).unwrap();
    let attach = |name: &str| {
        let until = Instant::now() + Duration::from_secs(10);
        loop {
            match Reader::<GroundTruthMsg>::attach(&n, name) {
                Ok(r) => return r,
                Err(e) if Instant::now() > until => panic!("{name}: {e}"),
                Err(_) => std::thread::sleep(Duration::from_millis(20)),
            }
        }
    };
    let (l_truth, r_truth) = (
        attach(&ServiceNames::new(&local).unwrap().truth),
        attach(&ServiceNames::new(&remote).unwrap().truth),
    );
    let (mut on_l, mut on_r) = (HashMap::new(), Vec::new());
    let until = Instant::now() + Duration::from_secs(3);
    while Instant::now() < until {
        while let Some(t) = l_truth.receive().unwrap() {
            on_l.insert(t.sequence, t);
        }
        while let Some(t) = r_truth.receive().unwrap() {
            on_r.push(t);
        }
        std::thread::sleep(Duration::from_micros(200));
    }
    let same = on_r
        .iter()
        .filter(|t| on_l.get(&t.sequence) == Some(t))
        .count();
    assert!(
        same > 1000 && same * 10 > on_r.len() * 9,
        "{same} of {} truths on R are L's ({} read on L)",
        on_r.len(),
        on_l.len()
    );
    drop((l_truth, r_truth));

    // 1. The remote side dies: A says so (B's token goes at once, the intents stop).
    let killed = Instant::now();
    b.signal(libc::SIGKILL);
    let (gone, quiet) = said_lost(&a, "intent", killed);
    eprintln!(
        "remote side killed: A said 'peer gone' after {gone:.1} ms, 'no intent' after {quiet:.1} ms"
    );
    drop(b);
    std::thread::sleep(Duration::from_millis(700));
    let mut b2 = Proc::spawn("bridge B again", bridge(&b_args)).unwrap();
    let again = a.wait_line(
        "intent from the network again",
        killed,
        Duration::from_secs(10),
    );
    assert!(again.is_some(), "A: {}\nB: {}", a.stderr(), b2.stderr());

    // 2. The loop's side dies: B says so, and finds the restarted A by itself.
    std::thread::sleep(Duration::from_secs(1));
    let killed = Instant::now();
    a.signal(libc::SIGKILL);
    let (gone, quiet) = said_lost(&b2, "state", killed);
    eprintln!(
        "loop side killed: B said 'peer gone' after {gone:.1} ms, 'no state' after {quiet:.1} ms"
    );
    drop(a);
    std::thread::sleep(Duration::from_millis(500));
    let mut a2 = Proc::spawn("bridge A again", bridge(&a_args)).unwrap();
    let back = b2.wait_line(
        "state from the network again",
        killed,
        Duration::from_secs(10),
    );
    let back =
        back.unwrap_or_else(|| panic!("B did not reconnect: {}\nA: {}", b2.stderr(), a2.stderr()));
    eprintln!(
        "B had states again {:.0} ms after A was killed (A restarted after ~500 ms)",
        ms_since(killed, back.0)
    );

    // 3. Garbage on the native intent key: counted and dropped, the loop unaffected.
    let garbage = std::process::Command::new("python3")
        .arg(client_script())
        .args([
            "garbage",
            &endpoint,
            &teleop_bridge::native::key(&ns, "intent"),
            "20",
        ])
        .status()
        .unwrap();
    assert!(garbage.success());

    // The plant ends the run; the bridges follow.
    let status = plant
        .wait(Duration::from_secs_f64(seconds + 30.0))
        .expect("the plant ends");
    assert!(status.success(), "plant: {}", plant.stderr());
    assert!(
        a2.wait(Duration::from_secs(10)).is_some(),
        "A2 ends after the run"
    );
    let s = summary(&a2);
    eprintln!("bridge A (restarted) summary: {s}");
    assert_eq!(s["malformed"], 20, "{s}");
    assert!(s["received"]["intent"].as_u64().unwrap() > 1000, "{s}");
    assert!(s["round_trip"]["count"].as_u64().unwrap() > 1000, "{s}");
    // A sends the truth out, B (restarted) took it in on R.
    assert!(s["sent"]["truth"].as_u64().unwrap() > 1000, "{s}");
    // B ends after the run's last state; if that one sample was lost on the way, it is
    // told to (its summary comes either way).
    if b2.wait(Duration::from_secs(10)).is_none() {
        b2.signal(libc::SIGTERM);
        assert!(b2.wait(Duration::from_secs(10)).is_some(), "B ends");
    }
    let sb = summary(&b2);
    eprintln!("bridge B (restarted) summary: {sb}");
    assert!(sb["received"]["truth"].as_u64().unwrap() > 1000, "{sb}");
    assert_eq!(sb["sent"]["truth"], 0, "inbound, not out: {sb}");

    // The loop: every tick ran; its misses and latency, and how the fixture used the
    // remote intents (ticks.csv: command_intent_sequence is the intent the command used).
    let plant_json: Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("plant.json")).unwrap()).unwrap();
    let ticks = plant_json["ticks"].as_u64().unwrap();
    let misses = plant_json["deadline_misses"].as_u64().unwrap();
    let csv = std::fs::read_to_string(out.join("ticks.csv")).unwrap();
    let mut lines = csv.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let col = |n: &str| header.iter().position(|h| *h == n).unwrap();
    let (seq, lat, used) = (
        col("sequence"),
        col("latency_ns"),
        col("command_intent_sequence"),
    );
    let mut latencies = Vec::new();
    let (mut with_intent, mut late) = (0u64, 0u64);
    for l in lines {
        let f: Vec<&str> = l.split(',').collect();
        if let Ok(ns) = f[lat].parse::<u64>() {
            latencies.push(ns);
        }
        if let (Ok(s), Ok(i)) = (f[seq].parse::<u64>(), f[used].parse::<u64>()) {
            with_intent += 1;
            // Fade start at 1 kHz: max(3 ms, 3 periods) = 3 ticks.
            late += u64::from(s.saturating_sub(i) >= 3);
        }
    }
    latencies.sort_unstable();
    let p99 = latencies[latencies.len() * 99 / 100] as f64 * 1e-3;
    eprintln!(
        "loop with a remote recogniser and two bridge failures: {ticks} ticks, {misses} deadline misses, \
         sensor-to-command p99 {p99:.0} us; {with_intent} commands used an intent, {late} of them 3 or more ticks old"
    );
    assert!(ticks as f64 >= seconds * 1000.0 * 0.99, "{plant_json}");
    assert!(
        with_intent as f64 > ticks as f64 * 0.5,
        "the remote intents reached the controller"
    );
    // Generous: the loop does not wait for the network (a shared 2-core VM misses some).
    assert!((misses as f64) < ticks as f64 * 0.05, "{plant_json}");
}

/// A Zenoh peer of this test connecting to `endpoint`, retried until the other side listens.
fn test_session(endpoint: &str) -> zenoh::Session {
    use zenoh::Wait;
    let mut config = zenoh::Config::default();
    for (key, value) in [
        ("mode", "\"peer\"".to_string()),
        ("connect/endpoints", format!("[\"{endpoint}\"]")),
        ("connect/exit_on_failure", "false".into()),
        ("connect/timeout_ms", "-1".into()),
        (
            "connect/retry",
            "{period_init_ms: 50, period_max_ms: 200, period_increase_factor: 2}".into(),
        ),
        ("listen/endpoints", "[]".into()),
        ("scouting/multicast/enabled", "false".into()),
    ] {
        config.insert_json5(key, &value).unwrap();
    }
    zenoh::open(config).wait().unwrap()
}

#[test]
fn controller_demo_zenoh_refuses_a_bad_or_taken_endpoint_in_one_line_before_anything_runs() {
    let bins = bins();
    let holder = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    let taken = format!("tcp/127.0.0.1:{}", holder.local_addr().unwrap().port());
    for (endpoint, why) in [
        ("127.0.0.1:7447", "not a Zenoh endpoint"),
        ("udp/127.0.0.1:7447", "is not built in"),
        (taken.as_str(), "cannot open the Zenoh session"),
    ] {
        let out = out_dir("demo-bad");
        let t = Instant::now();
        let o = Command::new(bins.join("controller"))
            .args([
                "demo",
                "--clock",
                "realtime",
                "--duration",
                "2",
                "--no-rt",
                "--no-build",
            ])
            .args(["--no-record", "--no-plots", "--zenoh", endpoint, "--out"])
            .arg(&out)
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&o.stderr).trim().to_string();
        assert!(!o.status.success(), "{endpoint}: {err}");
        assert_eq!(err.lines().count(), 1, "{endpoint}: {err}");
        assert!(err.contains(&format!("--zenoh {endpoint}: ")), "{err}");
        assert!(err.contains(why), "{endpoint}: {err}");
        assert!(
            !err.contains("--listen"),
            "the demo's flag is named, not the bridge's: {err}"
        );
        // Before the model's training and the loop: no demonstrations, no loop records.
        for f in ["train.csv", "plant.log", "ticks.csv"] {
            assert!(!out.join(f).exists(), "{endpoint}: {f} written");
        }
        assert!(
            t.elapsed() < Duration::from_secs(10),
            "{endpoint}: {:?}",
            t.elapsed()
        );
    }
    drop(holder);
}

#[test]
fn controller_demo_zenoh_puts_the_run_on_zenoh_under_its_namespace() {
    use zenoh::Wait;
    let bins = bins();
    let out = out_dir("demo");
    let model = train_planar_model(&bins, &out.join("model")).unwrap();
    let endpoint = format!("tcp/127.0.0.1:{}", free_port());
    // A ROS 2 name of this test's own (the demo's run prefix would have `-`).
    let ns = format!("teleop/demo_ns_{}", std::process::id());
    let session = test_session(&endpoint);
    let subscribe = |key: String| {
        session
            .declare_subscriber(key)
            .with(zenoh::handlers::RingChannel::new(8192))
            .wait()
            .unwrap()
    };
    let joints = subscribe(format!("{ns}/joint_states"));
    let intents = subscribe(format!("{ns}/intent"));
    let truths = subscribe(format!("{ns}/truth"));
    // Anything under teleop/ that is not under the namespace would be the default's.
    let everything = subscribe("teleop/**".into());
    let o = Command::new(bins.join("controller"))
        .args([
            "demo",
            "--clock",
            "realtime",
            "--duration",
            "3",
            "--no-rt",
            "--no-build",
        ])
        .args(["--no-record", "--no-plots", "--zenoh", &endpoint])
        .args(["--zenoh-namespace", &ns, "--model"])
        .arg(&model)
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr).to_string();
    assert!(o.status.success(), "{err}");
    assert!(
        err.contains(&format!(
            "the run's channels are on Zenoh at {endpoint} (namespace {ns})"
        )),
        "{err}"
    );
    let log = std::fs::read_to_string(out.join("bridge.log")).unwrap();
    let line = log
        .lines()
        .find_map(|l| l.strip_prefix("teleop-bridge: summary "))
        .unwrap_or_else(|| panic!("no summary in bridge.log:\n{log}"));
    let s: Value = serde_json::from_str(line).unwrap();
    assert!(log.contains(&format!("namespace {ns};")), "{log}");
    assert!(
        !log.contains("not a valid ROS 2 namespace"),
        "a ROS 2 name: no warning: {log}"
    );
    // 3 s at 1 kHz: the bridge read (nearly) every state, command, intent and truth.
    for c in ["state", "command", "intent", "truth"] {
        assert!(s["sent"][c].as_u64().unwrap() > 2500, "{c}: {s}");
    }
    let (mut n_joints, mut n_intents) = (0, 0);
    while let Ok(Some(sample)) = joints.try_recv() {
        assert_eq!(&sample.payload().to_bytes()[..4], &[0, 1, 0, 0]);
        n_joints += 1;
    }
    while let Ok(Some(sample)) = intents.try_recv() {
        let v: Value = serde_json::from_slice(&sample.payload().to_bytes()).unwrap();
        // Named from the planar task (l1, l2, c1, …), not state_<i>.
        let states = v["states"].as_array().unwrap();
        assert!(!states.is_empty(), "{v}");
        for st in states {
            let name = st["name"].as_str().unwrap();
            assert!(!name.starts_with("state_"), "{v}");
            assert!(st["probability"].is_number(), "{v}");
        }
        n_intents += 1;
    }
    let mut n_truths = 0;
    while let Ok(Some(sample)) = truths.try_recv() {
        let v: Value = serde_json::from_slice(&sample.payload().to_bytes()).unwrap();
        assert!(v["phase"].is_string() && v["sub_task"].is_i64(), "{v}");
        n_truths += 1;
    }
    assert!(
        n_joints > 2000 && n_intents > 2000 && n_truths > 2000,
        "received {n_joints} joint states, {n_intents} intents, {n_truths} truths"
    );
    let (mut all, mut outside) = (0, Vec::new());
    while let Ok(Some(sample)) = everything.try_recv() {
        all += 1;
        let key = sample.key_expr().as_str();
        if !key.starts_with(&format!("{ns}/")) && outside.len() < 5 {
            outside.push(key.to_string());
        }
    }
    assert!(
        all > 0 && outside.is_empty(),
        "{all} samples; outside {ns}: {outside:?}"
    );
}
