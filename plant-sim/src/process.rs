//! The plant process of the closed loop (`plant-sim run`): the clock of the loop.
//!
//! Every tick the plant publishes its state on `state`, collects the controller's command
//! answering it (and the recogniser's intent, which it records), then steps the simulation
//! with the newest command:
//!
//! - **`lockstep`**: the plant steps only when the tick's command *and* intent have arrived
//!   (deterministic: the same seed gives the same numbers; as fast as the three can go);
//! - **`realtime`**: absolute deadlines every period (`t₀ + n·T`, no drift); the command is
//!   waited for until the tick's deadline, one period after the state was published — woken
//!   by its wake-up or by a high-resolution timer at that absolute time
//!   ([`rt::DeadlineTimer`]), never by a listener timeout, which rounds to the kernel tick;
//!   one that has not arrived by then is a *deadline miss* (lockstep has no deadlines and
//!   counts none) and the plant applies the newest command it has; when the
//!   newest command is [`WATCHDOG_TICKS`] or more ticks old the plant halts the arm (flag
//!   `WATCHDOG_HALT`; see *Faults* below).
//!
//! Per tick the plant records what the run summary needs: the sensor-to-command latency
//! (state published → command received, one `CLOCK_MONOTONIC` for all processes), the
//! controller's and recogniser's compute times, the intent, and the ground truth a real
//! plant would not know (operator phase, sub-task, hand force). The records stream to
//! `ticks.csv` as the run goes, off the tick path, in constant memory whatever
//! `--duration` ([`crate::ticks`]); after the run it writes its counters as `plant.json`.
//!
//! [`PlantLoop`] holds the tick's pieces as non-blocking, allocation-free methods
//! ([`PlantLoop::publish`], [`PlantLoop::collect`], [`PlantLoop::step`]) so that a test
//! can drive them with a counting allocator; [`run`] adds the waiting.
//!
//! ## Faults
//!
//! - **The controller gone (realtime).** The command for state *L* is applied on the step
//!   from *L*; on the step from *L + 1* the plant still applies it (one late command is a
//!   deadline miss, not a fault); on the step from *L + 2* — [`WATCHDOG_TICKS`] after the
//!   last command — it halts the arm (zero applied velocity), and keeps it halted until a
//!   fresh command comes. Every state published after a watchdog halt carries
//!   `WATCHDOG_HALT`; the halted ticks are counted (`watchdog_halts`), each episode once
//!   (`watchdog_trips`, with the worst delay in ticks from the last command to the halt),
//!   and [`run`] writes one stderr line per episode. A restarted controller's commands are
//!   applied at once.
//! - **The controller or recogniser gone (lockstep).** The plant waits
//!   [`RunOptions::peer_timeout`] for the tick's command and intent; then it halts the arm
//!   (one watchdog step), publishes a last state with `END_OF_RUN | WATCHDOG_HALT`, writes
//!   its records and ends with [`RunError::Peer`] (non-zero exit) saying which answer is
//!   missing.
//! - **Bad commands.** A command for a state not yet published (another session's
//!   leftover) is refused (`foreign_commands`); one with the sequence of the newest command
//!   already received is a duplicate (`duplicate_commands`), one older than it out of order
//!   (`out_of_order_commands`) — neither replaces the newest. A non-finite velocity or an
//!   unknown mode is refused and treated as a halt (`commands_rejected`).
//! - **SIGINT / SIGTERM** (after [`shm_types::rt::install_shutdown_handler`]): the plant
//!   publishes a last state with `END_OF_RUN` (the controller and recogniser end too),
//!   writes its records and returns normally.

use crate::operator::Phase;
use crate::plant::{CommandMode, JointCommand, Plant, PlantConfig, PlantError};
use shm_types::messages::{
    command_mode, joint_status, state_flags, CommandMsg, IntentMsg, PlantStateMsg,
};
use shm_types::rt;
use shm_types::services::{ChannelError, LoopNode, PlantPorts, ServiceNames};
use shm_types::task::MAX_TASK_STATES;
use std::path::Path;
use std::time::Duration;

/// Ticks after its last command at which a realtime plant halts the arm: the command
/// answering state *L* is applied on the steps from *L* and *L + 1*; the step from
/// *L + `WATCHDOG_TICKS`* is a halt.
pub const WATCHDOG_TICKS: u64 = 2;

/// How the plant paces the loop.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Clock {
    /// Step when the tick's command and intent arrived.
    Lockstep,
    /// Wall clock, absolute deadlines.
    Realtime,
}

impl Clock {
    /// `lockstep` or `realtime`.
    pub fn name(self) -> &'static str {
        match self {
            Clock::Lockstep => "lockstep",
            Clock::Realtime => "realtime",
        }
    }
}

/// What went wrong running the plant.
#[derive(Debug, thiserror::Error)]
pub enum RunError {
    /// The plant could not be built.
    #[error(transparent)]
    Plant(#[from] PlantError),
    /// A channel could not be opened or used.
    #[error(transparent)]
    Channel(#[from] ChannelError),
    /// The peers did not connect, or stopped answering in lockstep.
    #[error("{0}")]
    Peer(String),
    /// The tick timer (a `timerfd`) could not be created.
    #[error("cannot create the tick timer (timerfd): {0}")]
    Timer(std::io::Error),
    /// Writing the MCAP recording failed.
    #[error(transparent)]
    Record(#[from] teleop_record::WriteError),
    /// Writing the tick records failed.
    #[error(transparent)]
    Ticks(#[from] crate::ticks::TickWriteError),
    /// Writing the run's records failed.
    #[error("cannot write {path}: {source}")]
    Write {
        /// The file.
        path: String,
        /// Why.
        source: std::io::Error,
    },
}

/// One tick as the plant saw it.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct TickRecord {
    /// State sequence number.
    pub sequence: u64,
    /// Simulated time, s.
    pub time: f64,
    /// Tool point, base frame, m.
    pub tool: [f64; 3],
    /// Operator phase (ground truth).
    pub phase: u8,
    /// Sub-task performed (ground truth), −1 when none.
    pub sub_task: i32,
    /// Hand force on the tool, base frame, N (ground truth).
    pub hand_force: [f64; 3],
    /// `CLOCK_MONOTONIC` when the state was published, ns.
    pub publish_ns: u64,
    /// State published → its command received, ns (`u64::MAX`: never arrived).
    pub latency_ns: u64,
    /// The controller's compute time for this state, ns (`u64::MAX`: no command).
    pub controller_ns: u64,
    /// The recogniser's compute time of the intent recorded, ns (`u64::MAX`: none).
    pub recognizer_ns: u64,
    /// Sequence of the intent recorded (`u64::MAX`: none yet).
    pub intent_sequence: u64,
    /// Most probable state of that intent (−1: none, or no symbol yet).
    pub intent_state: i32,
    /// The intent's state probabilities.
    pub state_probs: [f32; MAX_TASK_STATES],
    /// The command's reason bits (0 for a velocity command).
    pub reasons: u32,
    /// Sequence of the intent the controller used for this state's command (`u64::MAX`:
    /// none).
    pub command_intent_sequence: u64,
    /// The command for this state came after the tick's deadline (or never).
    pub missed: bool,
    /// This tick's step was a watchdog halt (no fresh command).
    pub watchdog: bool,
    /// The step from this state halted the arm (a halt command, a refused command or the
    /// watchdog).
    pub halted: bool,
    /// Largest |applied joint velocity| of this state (what the previous step applied),
    /// rad/s.
    pub applied_max: f64,
}

/// Counters of a plant run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct PlantCounters {
    /// Ticks stepped.
    pub ticks: u64,
    /// Ticks whose command was late (after the deadline) or missing.
    pub deadline_misses: u64,
    /// Commands that never arrived.
    pub commands_missing: u64,
    /// Commands refused (not finite, unknown mode) and treated as a halt.
    pub commands_rejected: u64,
    /// Ticks halted by the watchdog.
    pub watchdog_halts: u64,
    /// Commands received that answered no state the plant still waited for (late ones).
    pub late_commands: u64,
    /// Watchdog episodes: times the arm was halted after commands stopped.
    pub watchdog_trips: u64,
    /// The largest delay, in ticks, from the last command's state to the watchdog's halt.
    pub worst_halt_delay_ticks: u64,
    /// The largest wall-clock delay from the last command's deadline (its state's
    /// publication plus one period) to the watchdog's halting step, ns (realtime; 0 when
    /// the watchdog never tripped).
    pub worst_halt_delay_ns: u64,
    /// Commands with the sequence of the newest command already received (ignored).
    pub duplicate_commands: u64,
    /// Commands older than the newest already received (ignored).
    pub out_of_order_commands: u64,
    /// Commands answering a state not yet published (another session's; refused).
    pub foreign_commands: u64,
}

/// The plant's side of the loop, tick by tick.
pub struct PlantLoop {
    plant: Plant,
    ports: PlantPorts,
    state_count: usize,
    period: f64,
    period_ns: u64,
    message: PlantStateMsg,
    newest_command: Option<CommandMsg>,
    newest_intent: Option<IntentMsg>,
    /// The newest records (a late command fills in its latency here).
    window: crate::ticks::RecordWindow,
    /// Records kept in memory after they leave the window, up to the capacity given to
    /// [`PlantLoop::new`] (tests; `run` keeps none and streams them).
    kept: Vec<TickRecord>,
    /// Where final records stream to (`ticks.csv`), if anywhere.
    tick_writer: Option<crate::ticks::TickWriter>,
    /// Final records whose command never came.
    missing: u64,
    current: TickRecord,
    counters: PlantCounters,
    got_command: bool,
    got_intent: bool,
    watchdog_active: bool,
    trip_pending: Option<(u64, u64, u64)>,
    force_halt: Option<bool>,
    /// Pacing: lockstep has no deadlines (no misses are counted).
    clock: Clock,
    /// `CLOCK_MONOTONIC` when the newest command's state was published, ns.
    newest_command_published_ns: u64,
    /// Sequence of the last intent whose compute time was recorded (each intent's once).
    recorded_intent: Option<u64>,
    /// The last step halted for a refused command (its state reports HALTED | ERROR).
    refused_step: bool,
    /// The recording's tap (`--record`): each tick's copies go to its writer thread.
    recorder: Option<teleop_record::TickTap>,
}

impl PlantLoop {
    /// Builds the plant and opens its ports; keeps up to `keep` records in memory for
    /// [`PlantLoop::records`] (0 in `run`, which streams them: [`PlantLoop::set_tick_writer`]).
    pub fn new(
        config: PlantConfig,
        node: &LoopNode,
        names: &ServiceNames,
        keep: u64,
    ) -> Result<PlantLoop, RunError> {
        let period = config.step_seconds;
        let arm_id = config.arm.identity();
        let state_count = config.task.states.len();
        let plant = Plant::new(config)?;
        let ports = PlantPorts::open(node, names)?;
        Ok(PlantLoop {
            plant,
            ports,
            state_count,
            period,
            period_ns: (period * 1e9).round() as u64,
            message: PlantStateMsg {
                // A new session per plant start (see `PlantStateMsg::session`).
                session: rt::monotonic_ns(),
                arm_id,
                ..PlantStateMsg::default()
            },
            newest_command: None,
            newest_intent: None,
            window: crate::ticks::RecordWindow::default(),
            kept: Vec::with_capacity(keep as usize),
            tick_writer: None,
            missing: 0,
            current: TickRecord::default(),
            counters: PlantCounters::default(),
            got_command: false,
            got_intent: false,
            watchdog_active: false,
            trip_pending: None,
            force_halt: None,
            clock: Clock::Realtime,
            newest_command_published_ns: 0,
            recorded_intent: None,
            refused_step: false,
            recorder: None,
        })
    }

    /// Sets the pacing (default [`Clock::Realtime`]): in [`Clock::Lockstep`] there are no
    /// deadlines, so no deadline misses are counted (the records keep the round trip).
    pub fn set_clock(&mut self, clock: Clock) {
        self.clock = clock;
    }

    /// Records every tick from now on into `tap` (see [`crate::recording`]).
    pub fn set_recorder(&mut self, tap: teleop_record::TickTap) {
        self.recorder = Some(tap);
    }

    /// Streams every final record from now on to `writer` (`ticks.csv`).
    pub fn set_tick_writer(&mut self, writer: crate::ticks::TickWriter) {
        self.tick_writer = Some(writer);
    }

    /// Takes the tick writer back (to finish the file; after [`PlantLoop::finish`]).
    pub fn take_tick_writer(&mut self) -> Option<crate::ticks::TickWriter> {
        self.tick_writer.take()
    }

    /// A record leaves the window: it is final. Counted, kept (up to the capacity) and
    /// streamed. Allocation-free.
    fn finalise(&mut self, record: TickRecord) {
        if record.latency_ns == u64::MAX {
            self.missing += 1;
        }
        if self.kept.len() < self.kept.capacity() {
            self.kept.push(record);
        }
        if let Some(w) = &mut self.tick_writer {
            w.send(record);
        }
    }

    /// Takes the recorder back (to finish the file).
    pub fn take_recorder(&mut self) -> Option<teleop_record::TickTap> {
        self.recorder.take()
    }

    /// Hands the current state and its truth to the recorder (copies into its
    /// preallocated channel: no allocation; commands and intents go as they arrive).
    fn record_tick(&mut self) {
        if let Some(tap) = &mut self.recorder {
            let r = &self.current;
            let truth = teleop_record::Truth {
                sequence: r.sequence,
                time: r.time,
                sub_task: r.sub_task,
                phase: r.phase,
                hand_force: r.hand_force,
                following: r.phase == Phase::Following as u8 && r.sub_task >= 0,
            };
            tap.state(&self.message, Some(&truth));
        }
    }

    /// The ports (for waiting on them).
    pub fn ports(&self) -> &PlantPorts {
        &self.ports
    }

    /// The plant's session (`CLOCK_MONOTONIC` ns at start-up; see `PlantStateMsg::session`).
    pub fn session(&self) -> u64 {
        self.message.session
    }

    /// The sequence number of the current state.
    pub fn sequence(&self) -> u64 {
        self.message.sequence
    }

    /// Whether the arm is held halted by the watchdog now.
    pub fn watchdog_active(&self) -> bool {
        self.watchdog_active
    }

    /// A watchdog episode that began since the last call: (the last command's state, the
    /// halted state, ns from the last command's deadline to the halt — 0 in lockstep).
    /// For the process's log line, outside the tick body.
    pub fn take_watchdog_trip(&mut self) -> Option<(u64, u64, u64)> {
        self.trip_pending.take()
    }

    /// The newest command received, if any.
    pub fn newest_command(&self) -> Option<&CommandMsg> {
        self.newest_command.as_ref()
    }

    /// When the current state was published, ns.
    pub fn published_ns(&self) -> u64 {
        self.message.publish_ns
    }

    /// The period, ns.
    pub fn period_ns(&self) -> u64 {
        self.period_ns
    }

    /// Whether the controller and recogniser are connected: two subscribers of `state` and
    /// a publisher of each of `command` and `intent`.
    pub fn peers_connected(&self) -> bool {
        self.ports.state.subscribers() >= 2
            && self.ports.command.publishers() >= 1
            && self.ports.intent.publishers() >= 1
    }

    /// Publishes the current state (with `flags`) and starts its record.
    pub fn publish(&mut self, flags: u32) -> Result<(), RunError> {
        let s = self.plant.state();
        let m = &mut self.message;
        m.sequence = s.sequence;
        m.time = s.time;
        m.period = self.period;
        m.joint_positions = s.joint_positions;
        m.joint_velocities = s.joint_velocities;
        m.applied_commands = s.applied_commands;
        m.wrench_sensor = s.wrench_sensor;
        m.wrench_tool_base = s.wrench_tool_base;
        m.tool_position = s.tool_position;
        m.tool_orientation = s.tool_orientation;
        m.sensor_age = 0.0;
        m.joint_status = s.joint_status;
        if self.refused_step {
            // The newest command was refused (docs/DRIVER.md §7): every module halted, in
            // error, for as long as it is the newest.
            for j in &mut m.joint_status {
                *j |= joint_status::HALTED | joint_status::ERROR;
            }
        }
        m.sensor_status = s.sensor_status;
        m.flags = flags
            | if self.watchdog_active {
                state_flags::WATCHDOG_HALT
            } else {
                0
            };
        m.raw_counts = s.raw_counts;
        m.filter_id = s.filter;
        // The loop refuses a bad command before the simulation sees it (it steps with a
        // halt instead): both counts together are the plant's refusals.
        m.rejected_commands = s.rejected_commands + self.counters.commands_rejected;
        self.current = TickRecord {
            sequence: s.sequence,
            time: s.time,
            tool: s.tool_position,
            phase: s.truth.phase as u8,
            sub_task: s.truth.sub_task,
            hand_force: s.truth.hand_force,
            publish_ns: 0,
            latency_ns: u64::MAX,
            controller_ns: u64::MAX,
            recognizer_ns: u64::MAX,
            intent_sequence: u64::MAX,
            intent_state: -1,
            state_probs: [0.0; MAX_TASK_STATES],
            reasons: 0,
            command_intent_sequence: u64::MAX,
            missed: false,
            watchdog: false,
            halted: false,
            applied_max: s.applied_commands.iter().fold(0.0, |a, v| a.max(v.abs())),
        };
        self.got_command = false;
        self.got_intent = false;
        m.publish_ns = rt::monotonic_ns();
        self.current.publish_ns = m.publish_ns;
        shm_types::inject::busy_wait();
        self.ports.state.send(m)?;
        Ok(())
    }

    /// Drains both inboxes (non-blocking); returns whether the command and the intent of the
    /// current state have arrived.
    pub fn collect(&mut self) -> Result<(bool, bool), RunError> {
        let seq = self.message.sequence;
        while let Some(c) = self.ports.command.receive()? {
            let now = rt::monotonic_ns();
            // Everything received is recorded, the refused commands too.
            if let Some(tap) = &mut self.recorder {
                tap.command(&c);
            }
            if c.sequence > seq {
                // No controller answers a state before it is published: another session's.
                self.counters.foreign_commands += 1;
                continue;
            }
            if let Some(n) = &self.newest_command {
                if c.sequence == n.sequence {
                    self.counters.duplicate_commands += 1;
                    continue;
                }
                if c.sequence < n.sequence {
                    self.counters.out_of_order_commands += 1;
                    continue;
                }
            }
            if c.sequence == seq {
                self.got_command = true;
                self.current.latency_ns = now.saturating_sub(self.message.publish_ns);
                self.current.controller_ns = c.send_ns.saturating_sub(c.receive_ns);
                self.current.reasons = c.reasons;
                self.current.command_intent_sequence = c.intent_sequence;
            } else if c.sequence < seq {
                // The answer to a state whose tick is over: late; its latency was long.
                self.counters.late_commands += 1;
                if let Some(r) = self.window.find_mut(c.sequence) {
                    if r.latency_ns == u64::MAX {
                        r.latency_ns = now.saturating_sub(r.publish_ns);
                        r.controller_ns = c.send_ns.saturating_sub(c.receive_ns);
                    }
                }
            }
            // When its state went out (the states are one period apart).
            self.newest_command_published_ns = self
                .message
                .publish_ns
                .saturating_sub((seq - c.sequence) * self.period_ns);
            if c.mode != command_mode::HALT && !c.is_valid_velocity() {
                // Refused: counted once per command received (docs/DRIVER.md §7), however
                // many steps it stays the newest.
                self.counters.commands_rejected += 1;
            }
            self.newest_command = Some(c);
        }
        while let Some(i) = self.ports.intent.receive()? {
            if let Some(tap) = &mut self.recorder {
                tap.intent(&i);
            }
            if i.sequence == seq {
                self.got_intent = true;
            }
            if self.newest_intent.is_none_or(|n| i.sequence >= n.sequence) {
                self.newest_intent = Some(i);
            }
        }
        Ok((self.got_command, self.got_intent))
    }

    /// Finishes the current tick's record and steps the plant with the newest command
    /// (lockstep: the tick's own; realtime: the newest, or a halt from the watchdog).
    pub fn step(&mut self) {
        let seq = self.message.sequence;
        let _ = self.ports.command.clear_wakeups();
        let _ = self.ports.intent.clear_wakeups();
        // A miss: the command came more than one period after the state, or not at all.
        // Lockstep has no deadline: its ticks wait for their answers.
        let realtime = self.clock == Clock::Realtime;
        if realtime && (!self.got_command || self.current.latency_ns > self.period_ns) {
            self.current.missed = true;
            self.counters.deadline_misses += 1;
        }
        if let Some(i) = &self.newest_intent {
            self.current.intent_sequence = i.sequence;
            // Each intent's compute time once: a stale intent is not sampled again.
            if self.recorded_intent != Some(i.sequence) {
                self.recorded_intent = Some(i.sequence);
                self.current.recognizer_ns = i.compute_ns;
            }
            if i.symbols > 0 && (i.most_probable as usize) < self.state_count {
                self.current.intent_state = i.most_probable as i32;
            }
            for (p, q) in self
                .current
                .state_probs
                .iter_mut()
                .zip(i.state_probs.iter())
            {
                *p = *q as f32;
            }
        }
        self.refused_step = false;
        let command = match &self.newest_command {
            _ if self.force_halt == Some(false) => JointCommand::halt(),
            Some(c) if self.force_halt.is_none() && c.sequence + WATCHDOG_TICKS > seq => {
                self.watchdog_active = false;
                if c.mode == command_mode::HALT {
                    JointCommand::halt()
                } else if c.is_valid_velocity() {
                    JointCommand {
                        mode: CommandMode::Velocity,
                        velocities: c.joint_velocities,
                    }
                } else {
                    // Refused (docs/DRIVER.md §7): halted, every joint reports ERROR (counted
                    // once per command received, in `collect`).
                    self.refused_step = true;
                    JointCommand::refused()
                }
            }
            newest => {
                self.counters.watchdog_halts += 1;
                self.current.watchdog = true;
                if !self.watchdog_active {
                    self.watchdog_active = true;
                    // An episode: commands had come and stopped (before the first command
                    // the arm simply waits, halted).
                    if let Some(c) = newest {
                        self.counters.watchdog_trips += 1;
                        let delay = seq.saturating_sub(c.sequence);
                        self.counters.worst_halt_delay_ticks =
                            self.counters.worst_halt_delay_ticks.max(delay);
                        let mut late = 0;
                        if realtime {
                            let due = self.newest_command_published_ns + self.period_ns;
                            late = rt::monotonic_ns().saturating_sub(due);
                            self.counters.worst_halt_delay_ns =
                                self.counters.worst_halt_delay_ns.max(late);
                        }
                        self.trip_pending = Some((c.sequence, seq, late));
                    }
                }
                JointCommand::halt()
            }
        };
        self.current.halted = command.mode != CommandMode::Velocity;
        if let Some(done) = self.window.push(self.current) {
            self.finalise(done);
        }
        self.record_tick();
        self.counters.ticks += 1;
        self.plant.step(&command);
    }

    /// Ends the current tick with a watchdog halt whatever the newest command (lockstep:
    /// an answer never came). Allocation-free.
    pub fn halt_step(&mut self) {
        self.force_halt = Some(true);
        self.step();
        self.force_halt = None;
    }

    /// Ends the current tick with a halt that is not the watchdog's (a shutdown: the arm
    /// stops, then the last state goes out). Allocation-free.
    pub fn final_halt_step(&mut self) {
        self.force_halt = Some(false);
        self.step();
        self.force_halt = None;
    }

    /// The records so far that are kept in memory (the capacity given to
    /// [`PlantLoop::new`]), then those still in the window; a copy (not for the tick path).
    pub fn records(&self) -> Vec<TickRecord> {
        self.kept
            .iter()
            .chain(self.window.iter())
            .copied()
            .collect()
    }

    /// Records the tick writer dropped (realtime, the writer behind).
    pub fn records_dropped(&self) -> u64 {
        self.tick_writer.as_ref().map_or(0, |w| w.dropped())
    }

    /// The counters so far (commands still missing are counted by [`PlantLoop::finish`]).
    pub fn counters(&self) -> PlantCounters {
        self.counters
    }

    /// Counts the commands that never arrived (and records the last, unstepped state).
    /// Every record still in the window becomes final (streamed and counted).
    pub fn finish(&mut self) -> PlantCounters {
        self.record_tick();
        while let Some(r) = self.window.pop_oldest() {
            self.finalise(r);
        }
        self.counters.commands_missing = self.missing;
        self.counters
    }
}

/// Joint positions that put the tool point at `target` with the home pose's orientation
/// (damped least squares from home, 6-D: position and orientation; at most 2000 steps).
/// Returns `None` if it does not converge to 0.1 mm and 1 mrad, or leaves the joint
/// limits.
pub fn start_at(arm: &shm_types::arm::ArmDescription, target: [f64; 3]) -> Option<[f64; 6]> {
    use nalgebra::{Matrix6, Vector3, Vector6};
    use shm_types::kinematics::{tool_jacobian, tool_pose};
    let goal_rotation = tool_pose(arm, &arm.home).rotation;
    let goal = Vector3::from(target);
    let mut q = arm.home;
    for _ in 0..2000 {
        let pose = tool_pose(arm, &q);
        let dp = goal - pose.translation.vector;
        let dr = (goal_rotation * pose.rotation.inverse()).scaled_axis();
        if dp.norm() < 1e-4 && dr.norm() < 1e-3 {
            let inside = q
                .iter()
                .zip(arm.joints.iter())
                .all(|(q, j)| *q > j.min_position && *q < j.max_position);
            return inside.then_some(q);
        }
        let e = Vector6::new(dp.x, dp.y, dp.z, dr.x, dr.y, dr.z);
        // Small steps: at most 2 cm and 0.1 rad of error per iteration.
        let e = e * (0.02 / dp.norm().max(0.02)).min(0.1 / dr.norm().max(0.1));
        let j = tool_jacobian(arm, &q);
        let jjt = j * j.transpose() + Matrix6::identity() * 1e-4;
        let dq = j.transpose() * jjt.try_inverse()? * e;
        for (qi, d) in q.iter_mut().zip(dq.iter()) {
            *qi += d;
        }
    }
    None
}

/// Options of a plant run.
#[derive(Debug, Clone)]
pub struct RunOptions {
    /// The run's services.
    pub names: ServiceNames,
    /// Pacing.
    pub clock: Clock,
    /// Ticks to run.
    pub ticks: u64,
    /// How long to wait for the peers to connect, and (lockstep) for an answer before the
    /// plant halts the arm and ends the run.
    pub peer_timeout: Duration,
    /// Where to write `ticks.csv` and `plant.json` (none: no files).
    pub out: Option<std::path::PathBuf>,
    /// Try mlockall and SCHED_FIFO.
    pub realtime_scheduling: bool,
    /// Record the run in MCAP (`--record`).
    pub record: Option<crate::recording::RecordTo>,
}

/// How a plant run ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RunEnd {
    /// Every tick ran.
    Complete,
    /// SIGINT / SIGTERM (or [`rt::request_shutdown`]) asked for a shutdown.
    Shutdown,
    /// Lockstep: an answer did not come within the peer timeout; the arm was halted.
    PeerTimeout,
}

impl RunEnd {
    /// `complete`, `shutdown` or `peer_timeout` (in `plant.json`).
    pub fn name(self) -> &'static str {
        match self {
            RunEnd::Complete => "complete",
            RunEnd::Shutdown => "shutdown",
            RunEnd::PeerTimeout => "peer_timeout",
        }
    }
}

/// Runs the plant for `options.ticks` ticks (or until a shutdown request) and writes its
/// records. In lockstep, an answer missing for `options.peer_timeout` halts the arm, ends
/// the run with its records written, and returns [`RunError::Peer`].
pub fn run(config: PlantConfig, options: &RunOptions) -> Result<PlantCounters, RunError> {
    let node = shm_types::services::node("plant")?;
    let task_json = options.record.as_ref().map(|_| config.task.to_json());
    let rate_hz = 1.0 / config.step_seconds;
    let mut pl = PlantLoop::new(config, &node, &options.names, 0)?;
    pl.set_clock(options.clock);
    if let Some(dir) = &options.out {
        // Before SCHED_FIFO, like the recorder: the writer thread must not inherit it.
        let overflow = match options.clock {
            Clock::Lockstep => crate::ticks::WriterOverflow::Block,
            Clock::Realtime => crate::ticks::WriterOverflow::Drop,
        };
        pl.set_tick_writer(crate::ticks::TickWriter::start(dir, overflow)?);
    }
    if let Some(to) = &options.record {
        // Before SCHED_FIFO: the writer thread must not inherit it.
        let tap = crate::recording::start(to, options.clock, rate_hz, task_json)?;
        pl.set_recorder(tap);
    }
    let t_wait = rt::monotonic_ns();
    while !pl.peers_connected() {
        if rt::shutdown_requested() {
            eprintln!(
                "plant-sim: {} before the peers connected: shutting down",
                rt::signal_name(rt::shutdown_signal())
            );
            return Ok(pl.finish());
        }
        if rt::monotonic_ns() - t_wait > options.peer_timeout.as_nanos() as u64 {
            return Err(RunError::Peer(format!(
                "the controller and recogniser did not connect within {:?}",
                options.peer_timeout
            )));
        }
        std::thread::sleep(Duration::from_millis(2));
    }
    if options.realtime_scheduling {
        if let Some(w) = rt::try_realtime(80).warning("plant-sim") {
            eprintln!("{w}");
        }
    }
    if options.clock == Clock::Realtime {
        if let Err(errno) = rt::precise_timers() {
            eprintln!(
                "plant-sim: timer slack not reduced (errno {errno}): ticks may start up to \
                 50 µs late"
            );
        }
    }
    let timer = rt::DeadlineTimer::new().map_err(RunError::Timer)?;
    eprintln!("plant-sim: session {} started", pl.session());
    let period = pl.period_ns();
    let t0 = rt::monotonic_ns() + 5_000_000;
    if options.clock == Clock::Realtime {
        rt::sleep_until_ns(t0);
    }
    pl.publish(0)?;
    let mut end = RunEnd::Complete;
    let mut timeout_reason = String::new();
    for n in 0..options.ticks {
        match options.clock {
            Clock::Lockstep => {
                let started = rt::monotonic_ns();
                loop {
                    let (c, i) = pl.collect()?;
                    if c && i {
                        break;
                    }
                    if rt::shutdown_requested() {
                        break;
                    }
                    if rt::monotonic_ns() - started > options.peer_timeout.as_nanos() as u64 {
                        end = RunEnd::PeerTimeout;
                        timeout_reason = format!(
                            "tick {n}: no {} within {:?} (the {} is gone?)",
                            if c { "intent" } else { "command" },
                            options.peer_timeout,
                            if c { "recogniser" } else { "controller" }
                        );
                        break;
                    }
                    let inbox_wait = Duration::from_millis(10);
                    if !c {
                        pl.ports().command.wait(inbox_wait)?;
                    } else {
                        pl.ports().intent.wait(inbox_wait)?;
                    }
                }
            }
            Clock::Realtime => {
                // The tick's absolute deadline (t₀ + (n + 1)·T): woken by the command, or
                // by a high-resolution timer at the deadline — never by a listener timeout,
                // which rounds to the kernel tick (docs/DRIVER.md, "Pacing").
                // One period after the state went out (what the miss counter and the
                // latency histogram both measure), on the timer — but never past the next
                // tick's start t₀ + (n + 1)·T: a state published late must not push the
                // schedule back (each tick's step would add its duration to the lag).
                let deadline = (pl.published_ns() + period).min(t0 + (n + 1) * period);
                loop {
                    let (c, _) = pl.collect()?;
                    if c || rt::monotonic_ns() >= deadline || rt::shutdown_requested() {
                        break;
                    }
                    pl.ports().command.wait_until(&timer, deadline)?;
                }
            }
        }
        if end == RunEnd::PeerTimeout {
            // Halt the arm: the watchdog's step (no stale command is applied), then a last
            // state that says so and ends the run.
            pl.halt_step();
            eprintln!(
                "plant-sim: {timeout_reason}: arm halted (watchdog), run ended at state {}",
                pl.sequence() + 1
            );
            pl.publish(state_flags::END_OF_RUN)?;
            break;
        }
        if rt::shutdown_requested() {
            end = RunEnd::Shutdown;
            eprintln!(
                "plant-sim: {} at tick {n}: shutting down",
                rt::signal_name(rt::shutdown_signal())
            );
            // Stop the arm; the last state (a new sequence number, not a repeat the peers
            // would drop as a duplicate) tells the peers to end.
            pl.final_halt_step();
            pl.publish(state_flags::END_OF_RUN)?;
            break;
        }
        pl.step();
        if let Some((last, halted, late_ns)) = pl.take_watchdog_trip() {
            eprintln!(
                "plant-sim: watchdog: no command since state {last}; arm halted at state \
                 {halted} ({} ticks later, {:.2} ms after its deadline; the controller is \
                 gone or late)",
                halted - last,
                late_ns as f64 / 1e6
            );
        }
        if options.clock == Clock::Realtime {
            rt::sleep_until_ns(t0 + (n + 1) * period);
        }
        let flags = if n + 1 == options.ticks {
            state_flags::END_OF_RUN
        } else {
            0
        };
        pl.publish(flags)?;
    }
    // Late answers to the last ticks.
    std::thread::sleep(Duration::from_millis(20));
    pl.collect()?;
    let counters = pl.finish();
    if let Some(tap) = pl.take_recorder() {
        crate::recording::finish(tap, options.record.as_ref())?;
    }
    let records_dropped = pl.records_dropped();
    if let Some(writer) = pl.take_tick_writer() {
        writer.finish()?;
    }
    if let Some(dir) = &options.out {
        write_counters(dir, &counters, records_dropped, options, period, end)?;
    }
    if end == RunEnd::PeerTimeout {
        return Err(RunError::Peer(format!(
            "{timeout_reason}; the arm was halted (records written)"
        )));
    }
    Ok(counters)
}

fn write_counters(
    dir: &Path,
    counters: &PlantCounters,
    records_dropped: u64,
    options: &RunOptions,
    period_ns: u64,
    end: RunEnd,
) -> Result<(), RunError> {
    let werr = |path: &Path| {
        let path = path.display().to_string();
        move |source| RunError::Write { path, source }
    };
    std::fs::create_dir_all(dir).map_err(werr(dir))?;
    let json = serde_json::json!({
        "clock": options.clock.name(),
        "rate_hz": 1e9 / period_ns as f64,
        "period_ns": period_ns,
        "ticks": counters.ticks,
        "deadline_misses": counters.deadline_misses,
        "commands_missing": counters.commands_missing,
        "commands_rejected": counters.commands_rejected,
        "watchdog_halts": counters.watchdog_halts,
        "late_commands": counters.late_commands,
        "watchdog_trips": counters.watchdog_trips,
        "worst_halt_delay_ticks": counters.worst_halt_delay_ticks,
        "worst_halt_delay_ns": counters.worst_halt_delay_ns,
        "duplicate_commands": counters.duplicate_commands,
        "out_of_order_commands": counters.out_of_order_commands,
        "foreign_commands": counters.foreign_commands,
        "records_dropped": records_dropped,
        "ended": end.name(),
    });
    let path = dir.join("plant.json");
    std::fs::write(
        &path,
        serde_json::to_string_pretty(&json).unwrap_or_default() + "\n",
    )
    .map_err(werr(&path))?;
    Ok(())
}

/// The name of a [`Phase`] value in the records.
pub fn phase_name(phase: u8) -> &'static str {
    match phase {
        x if x == Phase::Following as u8 => "following",
        x if x == Phase::Deviating as u8 => "deviating",
        x if x == Phase::Returning as u8 => "returning",
        _ => "done",
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use shm_types::arm::ArmDescription;
    use shm_types::kinematics::tool_pose;
    use shm_types::task::TaskDescription;

    #[test]
    fn the_start_pose_puts_the_tool_on_the_path_start_pointing_as_at_home() {
        let arm = ArmDescription::powercube();
        let home = tool_pose(&arm, &arm.home).rotation;
        for name in ["planar", "five_state", "object3d"] {
            let task = TaskDescription::builtin(name).unwrap();
            let target = task.trained_path().point_at(0.0);
            let q = start_at(&arm, target).unwrap_or_else(|| panic!("{name}: no start pose"));
            let pose = tool_pose(&arm, &q);
            let p = pose.translation.vector;
            let err =
                ((p.x - target[0]).powi(2) + (p.y - target[1]).powi(2) + (p.z - target[2]).powi(2))
                    .sqrt();
            assert!(err < 1e-4, "{name}: {err} m from the start");
            assert!(pose.rotation.angle_to(&home) < 1e-3, "{name}");
        }
        // Out of reach: refused, not a wrong pose.
        assert!(start_at(&arm, [5.0, 0.0, 0.0]).is_none());
    }

    #[test]
    fn phase_names_cover_every_phase() {
        assert_eq!(phase_name(Phase::Following as u8), "following");
        assert_eq!(phase_name(Phase::Deviating as u8), "deviating");
        assert_eq!(phase_name(Phase::Returning as u8), "returning");
        assert_eq!(phase_name(Phase::Done as u8), "done");
    }
}
