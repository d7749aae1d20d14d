//! What the fault tests share: a run's processes on their own prefix (`Run`, every child
//! a `teleop_harness::Process`, killed and reaped when dropped), the monitor that records
//! every state, command and intent with its receive time (`CLOCK_MONOTONIC`, the clock of
//! all processes), and readers of the plant's records.
#![allow(dead_code)]

use crate::loop_common::{self, out_dir, Process};
use shm_types::messages::{CommandMsg, IntentMsg, PlantStateMsg};
use shm_types::rt::monotonic_ns;
use shm_types::services::{self, Inbox, ServiceNames};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex, OnceLock};
use std::time::{Duration, Instant};

/// The recogniser's model, trained once per test binary from three scripted runs.
pub fn model() -> &'static Path {
    static MODEL: OnceLock<PathBuf> = OnceLock::new();
    MODEL.get_or_init(|| loop_common::train_planar_model(&out_dir("faults-model")))
}

/// One run: its prefix, folder and how to start each process.
pub struct Run {
    pub prefix: String,
    pub dir: PathBuf,
    pub clock: &'static str,
    pub starts: std::collections::HashMap<&'static str, usize>,
}

impl Run {
    pub fn new(tag: &str, clock: &'static str) -> Run {
        Run {
            prefix: services::unique_run_prefix(tag),
            dir: out_dir(tag),
            clock,
            starts: Default::default(),
        }
    }

    pub fn log(&mut self, name: &'static str) -> PathBuf {
        let n = self.starts.entry(name).or_insert(0);
        *n += 1;
        self.dir.join(format!("{name}-{n}.log"))
    }

    pub fn plant(&mut self, duration: f64, peer_timeout: f64) -> Process {
        let log = self.log("plant");
        let out = log.with_extension("out");
        let args = [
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
        ];
        loop_common::start("plant-sim", "plant-sim", &args, log)
    }

    pub fn controller(&mut self) -> Process {
        let log = self.log("controller");
        let args = [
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
        ];
        loop_common::start("controller", "controller", &args, log)
    }

    pub fn recognizer(&mut self) -> Process {
        let log = self.log("recognizer");
        let args = [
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
        ];
        loop_common::start("recognizer", "recognizer", &args, log)
    }

    /// The `n`-th plant's records folder.
    pub fn plant_out(&self, n: usize) -> PathBuf {
        self.dir.join(format!("plant-{n}.out"))
    }
}

#[derive(Debug, Clone, Copy)]
pub struct SeenState {
    pub at: u64,
    pub publish_ns: u64,
    pub sequence: u64,
    pub session: u64,
    pub flags: u32,
    pub applied_max: f64,
}

#[derive(Debug, Clone, Copy)]
pub struct SeenCommand {
    pub at: u64,
    pub fixture_weight: f64,
    pub sequence: u64,
    pub mode: u32,
    pub intent_sequence: u64,
    pub finite: bool,
}

#[derive(Debug, Clone, Copy)]
pub struct SeenIntent {
    pub at: u64,
    pub sequence: u64,
    pub symbols: u64,
    pub finite: bool,
}

#[derive(Default)]
pub struct Seen {
    pub states: Vec<SeenState>,
    pub commands: Vec<SeenCommand>,
    pub intents: Vec<SeenIntent>,
}

/// Subscribes to the run's three channels from a thread of the test.
pub struct Monitor {
    seen: Arc<Mutex<Seen>>,
    stop: Arc<AtomicBool>,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl Monitor {
    pub fn start(prefix: &str) -> Monitor {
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

    pub fn with<R>(&self, f: impl FnOnce(&Seen) -> R) -> R {
        f(&self.seen.lock().unwrap())
    }

    /// Waits until `cond` holds (watchdog `limit`, then a panic naming `what`).
    pub fn wait_for(&self, what: &str, limit: Duration, cond: impl Fn(&Seen) -> bool) {
        let started = Instant::now();
        while !self.with(&cond) {
            assert!(
                started.elapsed() < limit,
                "watchdog: {what} not within {limit:?}"
            );
            std::thread::sleep(Duration::from_millis(2));
        }
    }

    pub fn finish(mut self) -> Seen {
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
pub fn channels_exist(prefix: &str) -> Vec<String> {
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
pub fn ticks(dir: &Path) -> (Vec<String>, Vec<Vec<String>>) {
    let text = std::fs::read_to_string(dir.join("ticks.csv")).unwrap();
    let mut lines = text.lines();
    let header = lines.next().unwrap().split(',').map(String::from).collect();
    let rows = lines
        .map(|l| l.split(',').map(String::from).collect())
        .collect();
    (header, rows)
}

pub fn col(header: &[String], name: &str) -> usize {
    header.iter().position(|h| h == name).unwrap()
}

pub fn plant_json(dir: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(dir.join("plant.json")).unwrap()).unwrap()
}

/// Waits until the plant has published `n` states of one session (seen by the monitor).
pub fn wait_states(m: &Monitor, n: usize) {
    m.wait_for(&format!("{n} states"), Duration::from_secs(30), |s| {
        s.states.len() >= n
    });
}
