//! Faults with real processes on real iceoryx2 channels: `plant-sim run`, `controller run`
//! and `recognizer run` are started as separate processes on a fresh run prefix, then
//! killed (SIGKILL), restarted, or asked to stop (SIGINT / SIGTERM).
//!
//! A monitor thread of the test subscribes to the run's three channels and records every
//! state, command and intent with its receive time (`CLOCK_MONOTONIC`, the clock of all
//! processes), so delays are measured from what really went over the channels — in ticks
//! (sequence numbers) where the issue counts ticks, in wall-clock ms for recovery.
//!
//! Every child is killed and reaped when its guard drops (also on a panic); each test has
//! a watchdog on every wait. The figures of the kill/restart cycles are printed and written
//! to `faults.json` in the test's folder.

mod loop_common;

use loop_common::{out_dir, Process, SERIAL};
use rand::seq::SliceRandom;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use shm_types::messages::{state_flags, CommandMsg, IntentMsg, PlantStateMsg};
use shm_types::rt::monotonic_ns;
use shm_types::services::{self, Inbox, ServiceNames};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex, OnceLock};
use std::time::{Duration, Instant};

/// `program` of the binaries' folder with `args` as the child `name`, its stderr in `log`.
fn spawn(name: &str, program: &str, args: &[String], log: PathBuf) -> Process {
    loop_common::start(name, program, args, log)
}

/// The recogniser's model, trained once per test binary from three scripted runs.
fn model() -> &'static Path {
    static MODEL: OnceLock<PathBuf> = OnceLock::new();
    MODEL.get_or_init(|| loop_common::train_planar_model(&out_dir("faults-model")))
}

/// One run: its prefix, folder and how to start each process.
struct Run {
    prefix: String,
    dir: PathBuf,
    clock: &'static str,
    starts: std::collections::HashMap<&'static str, usize>,
}

impl Run {
    fn new(tag: &str, clock: &'static str) -> Run {
        Run {
            prefix: services::unique_run_prefix(tag),
            dir: out_dir(tag),
            clock,
            starts: Default::default(),
        }
    }

    fn log(&mut self, name: &'static str) -> PathBuf {
        let n = self.starts.entry(name).or_insert(0);
        *n += 1;
        self.dir.join(format!("{name}-{n}.log"))
    }

    fn plant(&mut self, duration: f64, peer_timeout: f64) -> Process {
        let log = self.log("plant");
        let out = log.with_extension("out");
        let args: Vec<String> = [
            "run",
            "--prefix",
            &self.prefix,
            "--clock",
            self.clock,
            "--duration",
            &duration.to_string(),
            "--peer-timeout",
            &peer_timeout.to_string(),
            "--seed",
            "3",
            "--no-rt",
            "--out",
            out.to_str().unwrap(),
        ]
        .iter()
        .map(|s| s.to_string())
        .collect();
        spawn("plant-sim", "plant-sim", &args, log)
    }

    fn controller(&mut self) -> Process {
        let log = self.log("controller");
        let args: Vec<String> = [
            "run",
            "--prefix",
            &self.prefix,
            "--clock",
            self.clock,
            "--assist",
            "adaptive",
            "--idle-timeout",
            "10",
            "--no-rt",
        ]
        .iter()
        .map(|s| s.to_string())
        .collect();
        spawn("controller", "controller", &args, log)
    }

    fn recognizer(&mut self) -> Process {
        let log = self.log("recognizer");
        let args: Vec<String> = [
            "run",
            "--prefix",
            &self.prefix,
            "--clock",
            self.clock,
            "--model",
            model().to_str().unwrap(),
            "--idle-timeout",
            "10",
            "--no-rt",
        ]
        .iter()
        .map(|s| s.to_string())
        .collect();
        spawn("recognizer", "recognizer", &args, log)
    }

    /// The `n`-th plant's records folder.
    fn plant_out(&self, n: usize) -> PathBuf {
        self.dir.join(format!("plant-{n}.out"))
    }
}

#[derive(Debug, Clone, Copy)]
struct SeenState {
    at: u64,
    publish_ns: u64,
    sequence: u64,
    session: u64,
    flags: u32,
    applied_max: f64,
}

#[derive(Debug, Clone, Copy)]
struct SeenCommand {
    at: u64,
    fixture_weight: f64,
    sequence: u64,
    mode: u32,
    intent_sequence: u64,
    finite: bool,
}

#[derive(Debug, Clone, Copy)]
struct SeenIntent {
    at: u64,
    sequence: u64,
    symbols: u64,
    finite: bool,
}

#[derive(Default)]
struct Seen {
    states: Vec<SeenState>,
    commands: Vec<SeenCommand>,
    intents: Vec<SeenIntent>,
}

/// Subscribes to the run's three channels from a thread of the test.
struct Monitor {
    seen: Arc<Mutex<Seen>>,
    stop: Arc<AtomicBool>,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl Monitor {
    fn start(prefix: &str) -> Monitor {
        let seen = Arc::new(Mutex::new(Seen::default()));
        let stop = Arc::new(AtomicBool::new(false));
        let (s2, st2) = (seen.clone(), stop.clone());
        let names = ServiceNames::new(prefix).unwrap();
        let (ready_tx, ready_rx) = std::sync::mpsc::channel();
        let thread = std::thread::spawn(move || {
            let node = services::node("fault-monitor").unwrap();
            let state: Inbox<PlantStateMsg> = Inbox::open(&node, &names.state).unwrap();
            let command: Inbox<CommandMsg> = Inbox::open(&node, &names.command).unwrap();
            let intent: Inbox<IntentMsg> = Inbox::open(&node, &names.intent).unwrap();
            ready_tx.send(()).unwrap();
            while !st2.load(Ordering::Relaxed) {
                let _ = state.wait(Duration::from_micros(500));
                let mut seen = s2.lock().unwrap();
                while let Some(m) = state.receive().unwrap() {
                    seen.states.push(SeenState {
                        at: monotonic_ns(),
                        publish_ns: m.publish_ns,
                        sequence: m.sequence,
                        session: m.session,
                        flags: m.flags,
                        applied_max: m.applied_commands.iter().fold(0.0, |a, v| a.max(v.abs())),
                    });
                }
                while let Some(m) = command.receive().unwrap() {
                    seen.commands.push(SeenCommand {
                        at: monotonic_ns(),
                        fixture_weight: m.fixture_weight,
                        sequence: m.sequence,
                        mode: m.mode,
                        intent_sequence: m.intent_sequence,
                        finite: m.joint_velocities.iter().all(|v| v.is_finite()),
                    });
                }
                while let Some(m) = intent.receive().unwrap() {
                    seen.intents.push(SeenIntent {
                        at: monotonic_ns(),
                        sequence: m.sequence,
                        symbols: m.symbols,
                        finite: m.state_probs.iter().all(|p| p.is_finite()),
                    });
                }
            }
        });
        ready_rx
            .recv_timeout(Duration::from_secs(10))
            .expect("monitor ready");
        Monitor {
            seen,
            stop,
            thread: Some(thread),
        }
    }

    fn with<R>(&self, f: impl FnOnce(&Seen) -> R) -> R {
        f(&self.seen.lock().unwrap())
    }

    /// Waits until `cond` holds (watchdog `limit`, then a panic naming `what`).
    fn wait_for(&self, what: &str, limit: Duration, cond: impl Fn(&Seen) -> bool) {
        let started = Instant::now();
        while !self.with(&cond) {
            assert!(
                started.elapsed() < limit,
                "watchdog: {what} not within {limit:?}"
            );
            std::thread::sleep(Duration::from_millis(2));
        }
    }

    fn finish(mut self) -> Seen {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            t.join().unwrap();
        }
        std::mem::take(&mut *self.seen.lock().unwrap())
    }
}

impl Drop for Monitor {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

/// Whether any of the run's channels still exists in shared memory.
fn channels_exist(prefix: &str) -> Vec<String> {
    use iceoryx2::prelude::*;
    let names = ServiceNames::new(prefix).unwrap();
    let mut left = Vec::new();
    for name in [&names.state, &names.command, &names.intent] {
        let sn = ServiceName::new(name).unwrap();
        if ipc::Service::does_exist(
            &sn,
            services::loop_config().unwrap(),
            MessagingPattern::PublishSubscribe,
        )
        .unwrap()
        {
            left.push(name.clone());
        }
        let wake = ServiceNames::wake(name);
        let sn = ServiceName::new(&wake).unwrap();
        if ipc::Service::does_exist(
            &sn,
            services::loop_config().unwrap(),
            MessagingPattern::Event,
        )
        .unwrap()
        {
            left.push(wake);
        }
    }
    left
}

/// The ticks.csv of a plant's records: column name → values per row.
fn ticks(dir: &Path) -> (Vec<String>, Vec<Vec<String>>) {
    let text = std::fs::read_to_string(dir.join("ticks.csv")).unwrap();
    let mut lines = text.lines();
    let header = lines.next().unwrap().split(',').map(String::from).collect();
    let rows = lines
        .map(|l| l.split(',').map(String::from).collect())
        .collect();
    (header, rows)
}

fn col(header: &[String], name: &str) -> usize {
    header.iter().position(|h| h == name).unwrap()
}

fn plant_json(dir: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(dir.join("plant.json")).unwrap()).unwrap()
}

/// Waits until the plant has published `n` states of one session (seen by the monitor).
fn wait_states(m: &Monitor, n: usize) {
    m.wait_for(&format!("{n} states"), Duration::from_secs(30), |s| {
        s.states.len() >= n
    });
}

#[test]
fn controller_killed_the_realtime_plant_halts_within_two_ticks_and_says_why() {
    let _g = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let mut run = Run::new("fault-ctl-rt", "realtime");
    let monitor = Monitor::start(&run.prefix);
    let mut rec = run.recognizer();
    let mut ctl = run.controller();
    let mut plant = run.plant(2.0, 10.0);
    wait_states(&monitor, 600);
    ctl.kill().unwrap();
    let killed = monotonic_ns();
    assert!(
        plant.wait_for(Duration::from_secs(30)).unwrap().success(),
        "{}",
        plant.log_text()
    );
    assert!(
        rec.wait_for(Duration::from_secs(10)).unwrap().success(),
        "{}",
        rec.log_text()
    );
    let seen = monitor.finish();

    // Measured from the plant's records: the last tick answered, the first halted by the
    // watchdog, and what it applied after.
    let out = run.plant_out(1);
    let (h, rows) = ticks(&out);
    let (lat, wd, applied) = (
        col(&h, "latency_ns"),
        col(&h, "watchdog"),
        col(&h, "applied_max"),
    );
    // The halt after the kill (a stall of the noisy machine may have tripped it before):
    // after the last command the monitor saw before the kill.
    let before_kill = seen
        .commands
        .iter()
        .filter(|c| c.at < killed)
        .map(|c| c.sequence as usize)
        .max()
        .unwrap();
    let first_halt = rows
        .iter()
        .enumerate()
        .position(|(i, r)| i > before_kill && r[wd] == "1")
        .expect("the watchdog halted the arm");
    let last_answered = rows[..first_halt]
        .iter()
        .rposition(|r| !r[lat].is_empty())
        .expect("commands came before the kill");
    let delay_ticks = first_halt - last_answered;
    println!("controller killed (realtime): halt {delay_ticks} ticks after the last command");
    assert!(
        delay_ticks <= 2,
        "halted {delay_ticks} ticks after the last command"
    );
    // Zero applied velocity from the state after the halted step on, to the end.
    for r in &rows[first_halt + 1..] {
        assert_eq!(
            r[applied].parse::<f64>().unwrap(),
            0.0,
            "the arm stays halted"
        );
        assert!(r[lat].is_empty(), "no command after the kill");
    }
    // Why: the state flag (as the monitor saw it on the channel), the counters, one line.
    let flagged: Vec<_> = seen
        .states
        .iter()
        .filter(|s| s.flags & state_flags::WATCHDOG_HALT != 0)
        .collect();
    assert!(flagged.iter().any(|s| s.at > killed));
    // Held halted from the halt on: every later state says so and shows no motion (before
    // the kill a stall of the noisy machine may have tripped the watchdog too; it recovered).
    let last_free = seen
        .states
        .iter()
        .rposition(|s| s.flags & state_flags::WATCHDOG_HALT == 0)
        .unwrap();
    let held = &seen.states[last_free + 1..];
    assert!(held.len() > 100, "{} halted states", held.len());
    assert!(held.iter().all(|s| s.applied_max == 0.0));
    assert!(
        seen.states[last_free].sequence <= first_halt as u64,
        "the channel's last unhalted state {} comes before the recorded halt {first_halt}",
        seen.states[last_free].sequence
    );
    // The clock goes on without commands: the plant paces on absolute deadlines (a
    // high-resolution timer), not on listener timeouts, which round to the kernel tick —
    // before, it fell to 62–154 states/s here. States per second over the second after the
    // kill, from the plant's own publication times, and each state's lag behind its
    // deadline t0 + n·T (t0 from the first state). Generous bounds: a shared, noisy 2-core VM.
    let first = seen
        .states
        .iter()
        .find(|s| s.sequence == 0)
        .expect("state 0 seen");
    let period_ns = 1_000_000u64;
    let after: Vec<&SeenState> = seen
        .states
        .iter()
        .filter(|s| s.at > killed + 20_000_000 && s.flags & state_flags::END_OF_RUN == 0)
        .collect();
    let (a, b) = (after.first().unwrap(), after.last().unwrap());
    let rate = (b.sequence - a.sequence) as f64 / ((b.publish_ns - a.publish_ns) as f64 * 1e-9);
    let mut lags: Vec<u64> = after
        .iter()
        .map(|s| {
            s.publish_ns
                .saturating_sub(first.publish_ns + s.sequence * period_ns)
        })
        .collect();
    lags.sort_unstable();
    let median_lag = lags[lags.len() / 2];
    let j = plant_json(&out);
    let halt_ns = j["worst_halt_delay_ns"].as_u64().unwrap();
    println!(
        "controller killed (realtime): {rate:.1} states/s over {} states after the kill, lag \
         median {:.3} ms max {:.3} ms; halt {:.3} ms after the last command's deadline",
        b.sequence - a.sequence,
        median_lag as f64 / 1e6,
        lags.last().unwrap().to_owned() as f64 / 1e6,
        halt_ns as f64 / 1e6
    );
    assert!((950.0..=1050.0).contains(&rate), "{rate} states/s");
    // No drift: the clock holds (2 ms is the target; 10 ms leaves room for a suite of
    // parallel tests on a loaded 2-core VM, where one run measured a 4.4 ms median).
    assert!(median_lag < 10_000_000, "median lag {median_lag} ns");
    // Two periods plus the wake-up; 13–19 ms before (7–8 ms per listener timeout).
    assert!(
        halt_ns < 6_000_000,
        "halted {halt_ns} ns after the deadline"
    );
    assert!(j["watchdog_trips"].as_u64().unwrap() >= 1);
    assert!(j["worst_halt_delay_ticks"].as_u64().unwrap() <= 2);
    assert!(j["watchdog_halts"].as_u64().unwrap() >= (rows.len() - first_halt) as u64);
    let log = plant.log_text();
    let line = log
        .lines()
        .rfind(|l| l.contains("watchdog: no command since state"))
        .unwrap_or_else(|| panic!("{log}"));
    assert!(
        line.contains(&format!("arm halted at state {first_halt} ")),
        "{line} (records: {first_halt})"
    );
    assert!(seen.commands.iter().all(|c| c.finite));
}

#[test]
fn controller_killed_the_lockstep_plant_halts_and_ends_after_its_timeout() {
    let _g = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let mut run = Run::new("fault-ctl-ls", "lockstep");
    let monitor = Monitor::start(&run.prefix);
    let mut rec = run.recognizer();
    let mut ctl = run.controller();
    // 600 simulated seconds: it would take minutes; it must end on the timeout instead.
    let mut plant = run.plant(100.0, 1.0);
    wait_states(&monitor, 500);
    ctl.kill().unwrap();
    let killed = Instant::now();
    let status = plant.wait_for(Duration::from_secs(20)).unwrap();
    let took = killed.elapsed();
    assert!(!status.success(), "a run cut short ends with an error");
    println!("controller killed (lockstep): the plant ended after {took:?} (timeout 1 s)");
    assert!(took >= Duration::from_millis(900), "{took:?}");
    let log = plant.log_text();
    assert!(log.contains("no command within 1s"), "{log}");
    assert!(log.contains("arm halted"), "{log}");
    // The last state says END_OF_RUN: the recogniser ends cleanly.
    assert!(
        rec.wait_for(Duration::from_secs(10)).unwrap().success(),
        "{}",
        rec.log_text()
    );
    let seen = monitor.finish();
    let last = seen.states.last().unwrap();
    assert!(last.flags & state_flags::END_OF_RUN != 0);
    assert!(last.flags & state_flags::WATCHDOG_HALT != 0);
    assert_eq!(
        last.applied_max, 0.0,
        "the last state shows the halt applied"
    );
    let out = run.plant_out(1);
    let j = plant_json(&out);
    assert_eq!(j["ended"], "peer_timeout");
    assert_eq!(j["watchdog_trips"], 1);
    let (h, rows) = ticks(&out);
    assert_eq!(rows.last().unwrap()[col(&h, "watchdog")], "1");
}

#[test]
fn recogniser_killed_the_fixture_fades_out_within_10_ms_and_admittance_goes_on() {
    let _g = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let mut run = Run::new("fault-rec", "realtime");
    let monitor = Monitor::start(&run.prefix);
    let mut rec = run.recognizer();
    let mut ctl = run.controller();
    let mut plant = run.plant(3.0, 10.0);
    // Until the controller has used a fresh intent with symbols (the fixture engaged).
    monitor.wait_for("a fresh intent in use", Duration::from_secs(30), |s| {
        s.commands
            .iter()
            .filter(|c| c.intent_sequence != u64::MAX && c.intent_sequence + 8 > c.sequence)
            .count()
            > 200
    });
    rec.kill().unwrap();
    assert!(
        plant.wait_for(Duration::from_secs(30)).unwrap().success(),
        "{}",
        plant.log_text()
    );
    assert!(
        ctl.wait_for(Duration::from_secs(10)).unwrap().success(),
        "{}",
        ctl.log_text()
    );
    let seen = monitor.finish();
    let last_intent = seen.intents.last().unwrap().sequence;

    let out = run.plant_out(1);
    let (h, rows) = ticks(&out);
    let (seq, lat, reasons) = (
        col(&h, "sequence"),
        col(&h, "latency_ns"),
        col(&h, "reasons"),
    );
    let period_ms = 1.0;
    // The fixture weight the controller applied, as each command carried it
    // (`CommandMsg::fixture_weight`): engaged before the kill, 0 within 10 ms of plant time
    // after the recogniser's last intent, and 0 from then on.
    let engaged = seen
        .commands
        .iter()
        .filter(|c| c.sequence <= last_intent && c.fixture_weight > 0.0)
        .count();
    assert!(
        engaged > 100,
        "the fixture was engaged before the kill ({engaged} commands)"
    );
    let after: Vec<&Vec<String>> = rows
        .iter()
        .filter(|r| r[seq].parse::<u64>().unwrap() > last_intent)
        .collect();
    assert!(after.len() > 500, "the run went on after the kill");
    let mut commands_after: Vec<&SeenCommand> = seen
        .commands
        .iter()
        .filter(|c| c.sequence > last_intent)
        .collect();
    commands_after.sort_by_key(|c| c.sequence);
    assert!(
        commands_after.len() > 500,
        "{} commands",
        commands_after.len()
    );
    let first_zero = commands_after
        .iter()
        .position(|c| c.fixture_weight == 0.0)
        .expect("the fixture faded out");
    for c in &commands_after[first_zero..] {
        assert_eq!(
            c.fixture_weight, 0.0,
            "faded for good (command {})",
            c.sequence
        );
        assert!(
            c.intent_sequence == u64::MAX || c.intent_sequence <= last_intent,
            "no intent after the recogniser's last"
        );
    }
    let faded_at_ms = (commands_after[first_zero].sequence - last_intent) as f64 * period_ms;
    println!(
        "recogniser killed: applied fixture weight 0 {faded_at_ms} ms (plant time) after the \
         last intent"
    );
    assert!(faded_at_ms <= 10.0, "{faded_at_ms} ms");
    // Plain admittance goes on: (almost) every tick answered with a velocity command.
    let answered = after.iter().filter(|r| !r[lat].is_empty()).count();
    let velocity = after.iter().filter(|r| r[reasons] == "0").count();
    assert!(
        answered as f64 >= 0.95 * after.len() as f64,
        "{answered} of {}",
        after.len()
    );
    assert!(
        velocity as f64 >= 0.95 * after.len() as f64,
        "{velocity} of {}",
        after.len()
    );
    let log = ctl.log_text();
    let fade = log
        .rfind("fixture faded out")
        .unwrap_or_else(|| panic!("{log}"));
    assert!(
        log.rfind("fresh again").is_none_or(|back| back < fade),
        "{log}"
    );
    assert!(seen.commands.iter().all(|c| c.finite));
    assert!(seen.intents.iter().all(|i| i.finite));
}

#[test]
fn plant_killed_the_controller_stops_commanding_reports_once_and_waits() {
    let _g = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let mut run = Run::new("fault-plant", "realtime");
    let monitor = Monitor::start(&run.prefix);
    let mut rec = run.recognizer();
    let mut ctl = run.controller();
    let mut plant = run.plant(30.0, 10.0);
    wait_states(&monitor, 500);
    plant.kill().unwrap();
    let killed = monotonic_ns();
    std::thread::sleep(Duration::from_millis(400));
    assert!(
        ctl.is_running() && rec.is_running(),
        "both keep waiting for a plant"
    );
    let (last_state, late_commands) = monitor.with(|s| {
        let last = s.states.last().unwrap().sequence;
        let late = s
            .commands
            .iter()
            // (a command already on its way when the plant died may reach a monitor
            // starved by the noisy machine a little later: 150 ms of margin)
            .filter(|c| c.sequence > last || c.at > killed + 150_000_000)
            .count();
        (last, late)
    });
    assert_eq!(late_commands, 0, "commands after the plant died");
    for (p, who) in [(&ctl, "controller"), (&rec, "recognizer")] {
        let log = p.log_text();
        let lines: Vec<&str> = log
            .lines()
            .filter(|l| l.contains("plant state stale"))
            .collect();
        assert_eq!(lines.len(), 1, "{who}: {log}");
        // The last state it got: the monitor's (or one before, had the plant died between
        // delivering it to the monitor and to this process).
        let reported: u64 = lines[0]
            .split("last state ")
            .nth(1)
            .and_then(|t| t.split(' ').next())
            .and_then(|t| t.parse().ok())
            .unwrap_or_else(|| panic!("{}", lines[0]));
        assert!(
            reported <= last_state && reported + 2 >= last_state,
            "{who}: {} (monitor: {last_state})",
            lines[0]
        );
        assert!(lines[0].contains("ms ago"), "{}", lines[0]);
    }
    // SIGTERM ends both cleanly while they wait.
    ctl.signal(libc::SIGTERM).unwrap();
    rec.signal(libc::SIGTERM).unwrap();
    assert!(
        ctl.wait_for(Duration::from_secs(5)).unwrap().success(),
        "{}",
        ctl.log_text()
    );
    assert!(
        rec.wait_for(Duration::from_secs(5)).unwrap().success(),
        "{}",
        rec.log_text()
    );
    drop(monitor.finish());
    // The dead plant's resources go with the next clean-up.
    services::cleanup_dead_nodes();
    assert_eq!(channels_exist(&run.prefix), Vec::<String>::new());
}

#[test]
fn sigint_and_sigterm_shut_every_process_down_cleanly() {
    let _g = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let mut run = Run::new("fault-signals", "realtime");
    let monitor = Monitor::start(&run.prefix);
    let mut rec = run.recognizer();
    let mut ctl = run.controller();
    let mut plant = run.plant(60.0, 10.0);
    wait_states(&monitor, 300);
    rec.signal(libc::SIGTERM).unwrap();
    assert!(
        rec.wait_for(Duration::from_secs(5)).unwrap().success(),
        "{}",
        rec.log_text()
    );
    assert!(rec
        .log_text()
        .contains("recognizer: SIGTERM: shutting down"));
    ctl.signal(libc::SIGINT).unwrap();
    assert!(
        ctl.wait_for(Duration::from_secs(5)).unwrap().success(),
        "{}",
        ctl.log_text()
    );
    assert!(ctl.log_text().contains("controller: SIGINT: shutting down"));
    std::thread::sleep(Duration::from_millis(50));
    plant.signal(libc::SIGTERM).unwrap();
    assert!(
        plant.wait_for(Duration::from_secs(5)).unwrap().success(),
        "{}",
        plant.log_text()
    );
    assert!(plant.log_text().contains("SIGTERM at tick"));
    let seen = monitor.finish();
    assert!(seen.states.last().unwrap().flags & state_flags::END_OF_RUN != 0);
    // The plant wrote its outputs.
    let out = run.plant_out(1);
    let j = plant_json(&out);
    assert_eq!(j["ended"], "shutdown");
    let (_, rows) = ticks(&out);
    assert_eq!(rows.len() as u64, j["ticks"].as_u64().unwrap());
    assert!(rows.len() >= 300);
    // Everything released: no process left anything behind (no clean-up run here).
    assert_eq!(channels_exist(&run.prefix), Vec::<String>::new());

    // A SIGINT to the plant alone ends the whole loop (its last state says END_OF_RUN).
    let mut run = Run::new("fault-signals2", "lockstep");
    let monitor = Monitor::start(&run.prefix);
    let mut rec = run.recognizer();
    let mut ctl = run.controller();
    let mut plant = run.plant(100.0, 10.0);
    wait_states(&monitor, 300);
    plant.signal(libc::SIGINT).unwrap();
    for p in [&mut plant, &mut ctl, &mut rec] {
        let status = p.wait_for(Duration::from_secs(5)).unwrap();
        assert!(status.success(), "{}: {}", p.name(), p.log_text());
    }
    drop(monitor.finish());
    assert_eq!(plant_json(&run.plant_out(1))["ended"], "shutdown");
    assert_eq!(channels_exist(&run.prefix), Vec::<String>::new());
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Which {
    Plant,
    Controller,
    Recognizer,
}

#[test]
fn kill_restart_cycles_each_recover_within_a_second() {
    let _g = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let mut run = Run::new("fault-cycles", "realtime");
    let monitor = Monitor::start(&run.prefix);
    let mut rec = run.recognizer();
    let mut ctl = run.controller();
    let mut plant = run.plant(120.0, 10.0);
    wait_states(&monitor, 300);

    // Each process twice, in a seeded random order; `FAULT_CYCLES=N` (a multiple of 3)
    // runs N cycles instead — the measurement in docs/FAULTS.md used 100 (99).
    let cycles_wanted: usize = std::env::var("FAULT_CYCLES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(6);
    let mut order: Vec<Which> = [Which::Plant, Which::Controller, Which::Recognizer]
        .into_iter()
        .cycle()
        .take(cycles_wanted.max(3))
        .collect();
    order.shuffle(&mut ChaCha8Rng::seed_from_u64(7));
    let kills = |w: Which| order.iter().filter(|&&o| o == w).count();
    let starts = 1 + order.len();
    let mut survived = 0;
    let mut worst_halt_ticks = 0u64;
    let mut worst_recovery_ms = 0.0f64;
    let mut cycles = Vec::new();
    for (k, which) in order.iter().enumerate() {
        // Steady before the fault: commands answered now.
        let since = monotonic_ns();
        monitor.wait_for("steady loop", Duration::from_secs(10), |s| {
            s.commands.iter().filter(|c| c.at > since).count() > 50
        });
        let (last_command, last_seen) = monitor.with(|s| {
            (
                s.commands.last().map_or(0, |c| c.sequence),
                (s.states.len(), s.commands.len(), s.intents.len()),
            )
        });
        let _ = last_command;
        match which {
            Which::Plant => plant.kill(),
            Which::Controller => ctl.kill(),
            Which::Recognizer => rec.kill(),
        }
        .unwrap();
        std::thread::sleep(Duration::from_millis(150));
        let restarted = monotonic_ns();
        let mut halt_ticks = None;
        let mut first_intent_ms = None;
        let recovered_at;
        match which {
            Which::Plant => {
                let old_session = monitor.with(|s| s.states[last_seen.0 - 1].session);
                plant = run.plant(120.0, 10.0);
                // The new session's states come, and commands answer them again.
                monitor.wait_for("commands for the new plant", Duration::from_secs(10), |s| {
                    s.states
                        .iter()
                        .position(|st| st.session != old_session && st.at > restarted)
                        .is_some_and(|i| {
                            let t = s.states[i].at;
                            s.commands.iter().any(|c| c.at > t)
                        })
                });
                recovered_at = monitor.with(|s| {
                    let i = s
                        .states
                        .iter()
                        .position(|st| st.session != old_session && st.at > restarted)
                        .unwrap();
                    let t = s.states[i].at;
                    s.commands.iter().find(|c| c.at > t).unwrap().at
                });
            }
            Which::Controller => {
                // The halt while the controller is gone, measured in ticks on the channel.
                halt_ticks = monitor.with(|s| {
                    let session = s.states[last_seen.0 - 1].session;
                    let first_flag = s.states[last_seen.0..].iter().find(|st| {
                        st.session == session && st.flags & state_flags::WATCHDOG_HALT != 0
                    })?;
                    let last_cmd = s
                        .commands
                        .iter()
                        .filter(|c| c.at < first_flag.at && c.sequence < first_flag.sequence)
                        .map(|c| c.sequence)
                        .max()?;
                    // The flag is on the state after the halted step.
                    Some((first_flag.sequence - 1).saturating_sub(last_cmd))
                });
                ctl = run.controller();
                monitor.wait_for(
                    "commands from the new controller",
                    Duration::from_secs(10),
                    |s| s.commands.iter().any(|c| c.at > restarted),
                );
                recovered_at =
                    monitor.with(|s| s.commands.iter().find(|c| c.at > restarted).unwrap().at);
            }
            Which::Recognizer => {
                rec = run.recognizer();
                // Fresh again: the controller uses an intent of the last 8 ticks again.
                let fresh = |c: &SeenCommand| {
                    c.at > restarted
                        && c.intent_sequence != u64::MAX
                        && c.intent_sequence + 8 > c.sequence
                };
                monitor.wait_for("fresh intents in use", Duration::from_secs(10), |s| {
                    s.commands.iter().any(fresh)
                });
                recovered_at = monitor.with(|s| s.commands.iter().find(|c| fresh(c)).unwrap().at);
                // The new recogniser's first intent, and its first with a symbol.
                monitor.with(|s| {
                    let first = s.intents.iter().find(|i| i.at > restarted).unwrap();
                    let symbol = s
                        .intents
                        .iter()
                        .find(|i| i.at > restarted && i.symbols > 0)
                        .unwrap();
                    first_intent_ms = Some((
                        (first.at - restarted) as f64 / 1e6,
                        (symbol.at - restarted) as f64 / 1e6,
                        symbol.sequence,
                    ));
                });
            }
        }
        let recovery_ms = (recovered_at - restarted) as f64 / 1e6;
        println!(
            "cycle {k}: {which:?} killed and restarted; recovered in {recovery_ms:.1} ms{}",
            halt_ticks.map_or(String::new(), |t| format!(
                ", halt {t} ticks after the last command"
            )) + &first_intent_ms.map_or(String::new(), |(a, b, _)| format!(
                " (first intent after {a:.1} ms, first with a symbol after {b:.1} ms)"
            ))
        );
        assert!(
            recovery_ms <= 1000.0,
            "cycle {k} ({which:?}): recovery {recovery_ms} ms"
        );
        if *which == Which::Controller {
            let t = halt_ticks.expect("the plant halted while the controller was gone");
            assert!(t <= 2, "cycle {k}: halt {t} ticks after the last command");
            worst_halt_ticks = worst_halt_ticks.max(t);
        }
        worst_recovery_ms = worst_recovery_ms.max(recovery_ms);
        survived += 1;
        cycles.push(serde_json::json!({
            "cycle": k,
            "killed": format!("{which:?}"),
            "recovery_ms": recovery_ms,
            "halt_delay_ticks": halt_ticks,
            "first_intent_ms": first_intent_ms.map(|f| f.0),
            "first_symbol_ms": first_intent_ms.map(|f| f.1),
        }));
    }
    // The plant's own figure for the halts (its stderr lines, every plant instance).
    let mut plant_halt_lines = 0;
    for n in 1..=starts {
        let log =
            std::fs::read_to_string(run.dir.join(format!("plant-{n}.log"))).unwrap_or_default();
        for l in log
            .lines()
            .filter(|l| l.contains("watchdog: no command since state"))
        {
            let ticks: u64 = l
                .split('(')
                .nth(1)
                .and_then(|t| t.split(' ').next())
                .and_then(|t| t.parse().ok())
                .unwrap();
            assert!(ticks <= 2, "{l}");
            plant_halt_lines += 1;
        }
    }
    assert!(
        plant_halt_lines >= kills(Which::Controller),
        "one line per controller kill"
    );

    // A clean shutdown of the survivors ends the run.
    plant.signal(libc::SIGTERM).unwrap();
    for p in [&mut plant, &mut ctl, &mut rec] {
        let status = p.wait_for(Duration::from_secs(10)).unwrap();
        assert!(status.success(), "{}: {}", p.name(), p.log_text());
    }
    let seen = monitor.finish();
    assert!(
        seen.commands.iter().all(|c| c.finite),
        "no non-finite command"
    );
    assert!(seen.intents.iter().all(|i| i.finite), "no NaN probability");
    assert!(seen.commands.iter().all(|c| c.mode <= 1));
    for who in ["controller", "recognizer"] {
        // Whoever was running saw each restarted plant as a new session and reset.
        let resets: usize = (1..=starts)
            .map(|n| {
                std::fs::read_to_string(run.dir.join(format!("{who}-{n}.log")))
                    .unwrap_or_default()
                    .matches("a new session")
                    .count()
            })
            .sum();
        assert_eq!(
            resets,
            kills(Which::Plant),
            "{who}: one reset per plant restart"
        );
    }
    // Every killed process's resources were cleaned up by its successor.
    assert_eq!(channels_exist(&run.prefix), Vec::<String>::new());
    let figures = serde_json::json!({
        "cycles_survived_in_a_row": survived,
        "worst_halt_delay_ticks": worst_halt_ticks,
        "worst_recovery_ms": worst_recovery_ms,
        "seed": 7,
        "cycles": cycles,
    });
    println!("fault figures: {figures}");
    std::fs::write(
        run.dir.join("faults.json"),
        serde_json::to_string_pretty(&figures).unwrap(),
    )
    .unwrap();
    assert_eq!(survived, order.len());
}
