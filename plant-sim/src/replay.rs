//! `plant-sim replay`: a recording played back as the plant.
//!
//! The recorded states go out on the run's `state` channel as they were — the same
//! sequence numbers and contents — under a fresh session id, with a fresh publication time
//! and `END_OF_RUN` on the last one only, so that `controller run` and `recognizer run`
//! can be re-run on recorded data. The replay collects the new commands and intents and
//! compares them with the recorded ones ([`ReplayReport`], written as `replay.json`);
//! `--record` records the re-run (the recorded ground truth is carried over).
//!
//! Pacing as in `plant-sim run`: in lockstep the next state goes out when the tick's
//! command and intent have arrived; in real time every period on absolute deadlines, the
//! command waited for until one period after the state.

use crate::process::{Clock, RunError};
use crate::recording::RecordTo;
use shm_types::messages::{state_flags, CommandMsg, IntentMsg};
use shm_types::rt;
use shm_types::services::{PlantPorts, ServiceNames};
use std::collections::HashMap;
use std::path::PathBuf;
use std::time::Duration;
use teleop_record::Recording;

/// Options of a replay.
#[derive(Debug, Clone)]
pub struct ReplayOptions {
    /// The run's services.
    pub names: ServiceNames,
    /// Pacing.
    pub clock: Clock,
    /// How long to wait for the peers to connect and, in lockstep, for each answer.
    pub peer_timeout: Duration,
    /// Where to write `replay.json` (none: no file).
    pub out: Option<PathBuf>,
    /// Record the re-run.
    pub record: Option<RecordTo>,
}

/// The re-run against the recording.
#[derive(Debug, Clone, PartialEq)]
pub struct ReplayReport {
    /// States replayed.
    pub ticks: u64,
    /// Commands the re-run sent (answers to the replayed states).
    pub commands_received: u64,
    /// Commands of the recording.
    pub commands_recorded: u64,
    /// Sequence numbers answered in both.
    pub commands_compared: u64,
    /// Of those, commands bit-identical to the recorded ones (mode, reasons, joint
    /// velocities, the intent used).
    pub commands_identical: u64,
    /// Largest |Δ joint velocity| between re-run and recording over the compared
    /// commands, rad/s (0 when none were compared).
    pub max_joint_velocity_delta: f64,
    /// Intents the re-run sent.
    pub intents_received: u64,
    /// Intents of the recording.
    pub intents_recorded: u64,
    /// Sequence numbers with an intent in both.
    pub intents_compared: u64,
    /// Fraction of those with the same most probable task state (none compared: `None`).
    pub intent_agreement: Option<f64>,
    /// Of those, intents whose state and gesteme probabilities are bit-identical.
    pub intents_identical: u64,
    /// Largest |Δ state probability| over the compared intents.
    pub max_state_probability_delta: f64,
    /// Replayed states whose command came after the deadline (real time) or never.
    pub deadline_misses: u64,
    /// Records of the re-run's recording dropped (the writer fell behind).
    pub recording_dropped: u64,
}

impl ReplayReport {
    /// The report as JSON (`replay.json`).
    pub fn to_json(&self) -> serde_json::Value {
        serde_json::json!({
            "ticks": self.ticks,
            "commands_received": self.commands_received,
            "commands_recorded": self.commands_recorded,
            "commands_compared": self.commands_compared,
            "commands_identical": self.commands_identical,
            "max_joint_velocity_delta_rad_s": self.max_joint_velocity_delta,
            "intents_received": self.intents_received,
            "intents_recorded": self.intents_recorded,
            "intents_compared": self.intents_compared,
            "intent_agreement": self.intent_agreement,
            "intents_identical": self.intents_identical,
            "max_state_probability_delta": self.max_state_probability_delta,
            "deadline_misses": self.deadline_misses,
            "recording_dropped": self.recording_dropped,
        })
    }
}

fn same_bits(a: &[f64], b: &[f64]) -> bool {
    a.len() == b.len() && a.iter().zip(b).all(|(x, y)| x.to_bits() == y.to_bits())
}

/// Compares the re-run's commands and intents with the recording's (by sequence number).
pub fn compare(
    recording: &Recording,
    commands: &[CommandMsg],
    intents: &[IntentMsg],
) -> ReplayReport {
    let recorded_commands: HashMap<u64, &CommandMsg> =
        recording.commands.iter().map(|c| (c.sequence, c)).collect();
    let recorded_intents: HashMap<u64, &IntentMsg> =
        recording.intents.iter().map(|i| (i.sequence, i)).collect();
    let mut r = ReplayReport {
        ticks: recording.states.len() as u64,
        commands_received: commands.len() as u64,
        commands_recorded: recording.commands.len() as u64,
        commands_compared: 0,
        commands_identical: 0,
        max_joint_velocity_delta: 0.0,
        intents_received: intents.len() as u64,
        intents_recorded: recording.intents.len() as u64,
        intents_compared: 0,
        intent_agreement: None,
        intents_identical: 0,
        max_state_probability_delta: 0.0,
        deadline_misses: 0,
        recording_dropped: 0,
    };
    for c in commands {
        if let Some(o) = recorded_commands.get(&c.sequence) {
            r.commands_compared += 1;
            for (a, b) in c.joint_velocities.iter().zip(o.joint_velocities.iter()) {
                let d = (a - b).abs();
                // A NaN difference is the largest there is.
                r.max_joint_velocity_delta = if d.is_nan() {
                    f64::INFINITY
                } else {
                    r.max_joint_velocity_delta.max(d)
                };
            }
            if c.mode == o.mode
                && c.reasons == o.reasons
                && c.intent_sequence == o.intent_sequence
                && same_bits(&c.joint_velocities, &o.joint_velocities)
            {
                r.commands_identical += 1;
            }
        }
    }
    let mut agree = 0u64;
    for i in intents {
        if let Some(o) = recorded_intents.get(&i.sequence) {
            r.intents_compared += 1;
            if i.most_probable == o.most_probable {
                agree += 1;
            }
            if same_bits(&i.state_probs, &o.state_probs)
                && same_bits(&i.gesteme_probs, &o.gesteme_probs)
            {
                r.intents_identical += 1;
            }
            for (a, b) in i.state_probs.iter().zip(o.state_probs.iter()) {
                r.max_state_probability_delta = r.max_state_probability_delta.max((a - b).abs());
            }
        }
    }
    if r.intents_compared > 0 {
        r.intent_agreement = Some(agree as f64 / r.intents_compared as f64);
    }
    r
}

/// Plays `recording` back as the plant; returns the comparison (and writes `replay.json`).
pub fn replay(recording: &Recording, options: &ReplayOptions) -> Result<ReplayReport, RunError> {
    if recording.states.is_empty() {
        return Err(RunError::Peer(
            "the recording has no states to replay".into(),
        ));
    }
    let node = shm_types::services::node("plant-replay")?;
    let ports = PlantPorts::open(&node, &options.names)?;
    let n = recording.states.len();
    let period = recording.states[0].period;
    let period_ns = if period.is_finite() && period > 0.0 {
        (period * 1e9).round() as u64
    } else {
        (1e9 / recording.info.rate_hz.max(1.0)).round() as u64
    };
    let truth: HashMap<u64, teleop_record::Truth> =
        recording.truth.iter().map(|t| (t.sequence, *t)).collect();
    let mut tap = match &options.record {
        Some(to) => {
            let rate = 1e9 / period_ns as f64;
            Some(crate::recording::start(
                to,
                options.clock,
                rate,
                recording.info.task_json.clone(),
                recording.info.arm_json.clone(),
            )?)
        }
        None => None,
    };
    let t_wait = rt::monotonic_ns();
    let timeout_ns = options.peer_timeout.as_nanos() as u64;
    while !(ports.state.subscribers() >= 2
        && ports.command.publishers() >= 1
        && ports.intent.publishers() >= 1)
    {
        if rt::monotonic_ns() - t_wait > timeout_ns {
            return Err(RunError::Peer(format!(
                "the controller and recogniser did not connect within {:?}",
                options.peer_timeout
            )));
        }
        std::thread::sleep(Duration::from_millis(2));
    }
    let session = rt::monotonic_ns();
    let mut commands: Vec<CommandMsg> = Vec::with_capacity(n);
    let mut intents: Vec<IntentMsg> = Vec::with_capacity(n);
    let mut misses = 0u64;
    let timer = rt::DeadlineTimer::new().map_err(RunError::Timer)?;
    let t0 = rt::monotonic_ns() + 5_000_000;
    if options.clock == Clock::Realtime {
        rt::sleep_until_ns(t0);
    }
    for (k, recorded) in recording.states.iter().enumerate() {
        let mut m = *recorded;
        m.session = session;
        m.flags &= !state_flags::END_OF_RUN;
        if k + 1 == n {
            m.flags |= state_flags::END_OF_RUN;
        }
        m.publish_ns = rt::monotonic_ns();
        ports.state.send(&m)?;
        let deadline = t0 + (k as u64 + 1) * period_ns;
        let (mut got_command, mut got_intent) = (false, false);
        loop {
            while let Some(c) = ports.command.receive()? {
                if c.sequence == m.sequence {
                    got_command = true;
                    // Lockstep has no deadline: a slow answer is not a miss.
                    if options.clock == Clock::Realtime && rt::monotonic_ns() > deadline {
                        misses += 1;
                    }
                }
                if let Some(tap) = &mut tap {
                    tap.command(&c);
                }
                commands.push(c);
            }
            while let Some(i) = ports.intent.receive()? {
                got_intent |= i.sequence == m.sequence;
                if let Some(tap) = &mut tap {
                    tap.intent(&i);
                }
                intents.push(i);
            }
            let now = rt::monotonic_ns();
            match options.clock {
                Clock::Lockstep => {
                    if got_command && got_intent {
                        break;
                    }
                    if now - m.publish_ns > timeout_ns {
                        return Err(RunError::Peer(format!(
                            "replayed state {}: no {} within {:?}",
                            m.sequence,
                            if got_command { "intent" } else { "command" },
                            options.peer_timeout
                        )));
                    }
                    let wait = Duration::from_millis(50);
                    if !got_command {
                        ports.command.wait(wait)?;
                    } else {
                        ports.intent.wait(wait)?;
                    }
                }
                Clock::Realtime => {
                    if got_command || now >= deadline {
                        if !got_command {
                            misses += 1;
                        }
                        break;
                    }
                    // An absolute deadline on a high-resolution timer, not a listener
                    // timeout (which rounds to the kernel tick).
                    ports.command.wait_until(&timer, deadline)?;
                }
            }
        }
        let _ = ports.command.clear_wakeups();
        let _ = ports.intent.clear_wakeups();
        if let Some(tap) = &mut tap {
            tap.state(&m, truth.get(&m.sequence));
        }
        if options.clock == Clock::Realtime {
            rt::sleep_until_ns(t0 + (k as u64 + 1) * period_ns);
        }
    }
    // Late answers to the last states.
    std::thread::sleep(Duration::from_millis(20));
    while let Some(c) = ports.command.receive()? {
        if let Some(tap) = &mut tap {
            tap.command(&c);
        }
        commands.push(c);
    }
    while let Some(i) = ports.intent.receive()? {
        if let Some(tap) = &mut tap {
            tap.intent(&i);
        }
        intents.push(i);
    }
    let mut report = compare(recording, &commands, &intents);
    report.deadline_misses = misses;
    if let Some(tap) = tap {
        report.recording_dropped = crate::recording::finish(tap, options.record.as_ref())?.dropped;
    }
    if let Some(dir) = &options.out {
        let werr = |path: &std::path::Path| {
            let path = path.display().to_string();
            move |source| RunError::Write { path, source }
        };
        std::fs::create_dir_all(dir).map_err(werr(dir))?;
        let path = dir.join("replay.json");
        let text = serde_json::to_string_pretty(&report.to_json()).unwrap_or_default() + "\n";
        std::fs::write(&path, text).map_err(werr(&path))?;
    }
    Ok(report)
}
