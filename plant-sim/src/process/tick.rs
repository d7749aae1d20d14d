//! [`PlantLoop`]: the plant's tick in pieces — publish the state (and, right after it, its
//! ground truth on the optional truth channel), collect the answers, step with the newest
//! command (or the watchdog's halt) — each non-blocking and allocation-free, so that a
//! test can drive them with a counting allocator.

use super::RunError;
use crate::operator::Phase;
use crate::plant::{CommandMode, JointCommand, Plant, PlantConfig};
use crate::records::{PlantCounters, TickRecord};
use shm_types::messages::{
    command_mode, joint_status, state_flags, CommandMsg, GroundTruthMsg, IntentMsg, PlantStateMsg,
    WATCHDOG_TICKS,
};
use shm_types::rt;
use shm_types::serve::ClockMode;
use shm_types::services::{ChannelError, LoopNode, Outbox, PlantPorts, ServiceNames};
use shm_types::task::MAX_TASK_STATES;

/// What the next step applies (one step at a time; back to `Newest` after a forced one).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum StepKind {
    /// The newest command while it is fresh, else the watchdog's halt.
    Newest,
    /// The watchdog's halt whatever the newest command (lockstep: an answer never came).
    WatchdogHalt,
    /// A halt that is not the watchdog's (a shutdown: the arm stops, the last state goes
    /// out).
    FinalHalt,
}

/// The plant's side of the loop, tick by tick.
pub struct PlantLoop {
    plant: Plant,
    ports: PlantPorts,
    /// The optional truth channel (the simulator's alone: not among the [`PlantPorts`] a
    /// driver opens); published right after each state, read by tools only.
    truth: Outbox<GroundTruthMsg>,
    /// The truth message, filled in place each tick.
    truth_message: GroundTruthMsg,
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
    /// What the next step applies.
    step_kind: StepKind,
    /// Pacing: lockstep has no deadlines (no misses are counted).
    clock: ClockMode,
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
        // The truth first: a tool that finds the state channel finds the truth too.
        let truth = Outbox::open(node, &names.truth)?;
        let ports = PlantPorts::open(node, names)?;
        Ok(PlantLoop {
            plant,
            ports,
            truth,
            truth_message: GroundTruthMsg::default(),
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
            step_kind: StepKind::Newest,
            clock: ClockMode::Realtime,
            newest_command_published_ns: 0,
            recorded_intent: None,
            refused_step: false,
            recorder: None,
        })
    }

    /// Sets the pacing (default [`ClockMode::Realtime`]): in [`ClockMode::Lockstep`] there
    /// are no deadlines, so no deadline misses are counted (the records keep the round trip).
    pub fn set_clock(&mut self, clock: ClockMode) {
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

    /// The pacing.
    pub fn clock(&self) -> ClockMode {
        self.clock
    }

    /// Whether the controller and recogniser are connected: two subscribers of `state` and
    /// a publisher of each of `command` and `intent`.
    pub fn peers_connected(&self) -> bool {
        self.ports.state.subscribers() >= 2
            && self.ports.command.publishers() >= 1
            && self.ports.intent.publishers() >= 1
    }

    /// Publishes the current state (with `flags`) and starts its record.
    pub fn publish(&mut self, flags: u32) -> Result<(), ChannelError> {
        let s = *self.plant.state();
        self.fill_message(&s, flags);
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
            controller_overruns: 0,
            recognizer_overruns: 0,
            recognizer_superseded: 0,
            recognizer_lost: 0,
            recognizer_deferred: 0,
            recognizer_work_ns: u64::MAX,
        };
        self.got_command = false;
        self.got_intent = false;
        let m = &mut self.message;
        m.publish_ns = rt::monotonic_ns();
        self.current.publish_ns = m.publish_ns;
        shm_types::inject::busy_wait();
        self.ports.state.send(m)?;
        // After the state, so that the controller's wake-up is not delayed by it.
        fill_truth(&mut self.truth_message, &s, m.session);
        self.truth.send(&self.truth_message)?;
        Ok(())
    }

    /// The newest truth published (that of the current state).
    pub fn truth(&self) -> &GroundTruthMsg {
        &self.truth_message
    }

    /// The state message of the plant's state `s` with `flags` (and the loop's own: the
    /// watchdog's halt, a refused command's ERROR bits).
    fn fill_message(&mut self, s: &crate::plant::PlantState, flags: u32) {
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
    }

    /// Drains both inboxes (non-blocking); returns whether the command and the intent of the
    /// current state have arrived.
    pub fn collect(&mut self) -> Result<(bool, bool), ChannelError> {
        while let Some(c) = self.ports.command.receive()? {
            self.take_command(c);
        }
        let seq = self.message.sequence;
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

    /// Judges one command received: foreign, duplicate and out-of-order ones are counted
    /// and dropped; the tick's own fills in its record, a late one its old record (found
    /// by index in the window); a refused one is counted once.
    fn take_command(&mut self, c: CommandMsg) {
        let seq = self.message.sequence;
        let now = rt::monotonic_ns();
        // Everything received is recorded, the refused commands too.
        if let Some(tap) = &mut self.recorder {
            tap.command(&c);
        }
        if c.sequence > seq {
            // No controller answers a state before it is published: another session's.
            self.counters.foreign_commands += 1;
            return;
        }
        if let Some(n) = &self.newest_command {
            if c.sequence == n.sequence {
                self.counters.duplicate_commands += 1;
                return;
            }
            if c.sequence < n.sequence {
                self.counters.out_of_order_commands += 1;
                return;
            }
        }
        if c.sequence == seq {
            self.got_command = true;
            self.current.latency_ns = now.saturating_sub(self.message.publish_ns);
            self.current.controller_ns = c.send_ns.saturating_sub(c.receive_ns);
            self.current.reasons = c.reasons;
            self.current.command_intent_sequence = c.intent_sequence;
            self.current.controller_overruns = c.budget_overruns;
        } else {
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

    /// Finishes the current tick's record and steps the plant with the newest command
    /// (lockstep: the tick's own; realtime: the newest, or a halt from the watchdog).
    pub fn step(&mut self) {
        let _ = self.ports.command.clear_wakeups();
        let _ = self.ports.intent.clear_wakeups();
        // A miss: the command came more than one period after the state, or not at all.
        // Lockstep has no deadline: its ticks wait for their answers.
        let realtime = !self.clock.is_lockstep();
        if realtime && (!self.got_command || self.current.latency_ns > self.period_ns) {
            self.current.missed = true;
            self.counters.deadline_misses += 1;
        }
        self.record_intent();
        self.refused_step = false;
        let command = self.command_for_step();
        self.current.halted = command.mode != CommandMode::Velocity;
        if let Some(done) = self.window.push(self.current) {
            self.finalise(done);
        }
        self.record_tick();
        self.counters.ticks += 1;
        self.plant.step(&command);
    }

    /// The newest intent into the tick's record (each intent's compute time once: a stale
    /// intent is not sampled again).
    fn record_intent(&mut self) {
        let Some(i) = &self.newest_intent else {
            return;
        };
        self.current.intent_sequence = i.sequence;
        if self.recorded_intent != Some(i.sequence) {
            self.recorded_intent = Some(i.sequence);
            self.current.recognizer_ns = i.compute_ns;
            self.current.recognizer_work_ns = i.previous_work_ns;
        }
        self.current.recognizer_overruns = i.budget_overruns;
        self.current.recognizer_superseded = i.superseded_states;
        self.current.recognizer_lost = i.lost_states;
        self.current.recognizer_deferred = i.deferred_symbols;
        if (i.most_probable as usize) < self.state_count {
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

    /// What this step applies: the newest command while it is fresh (a halt, a velocity,
    /// or a refused command's halt in error), else the watchdog's halt; a final halt
    /// whatever the command.
    fn command_for_step(&mut self) -> JointCommand {
        let seq = self.message.sequence;
        match self.newest_command {
            _ if self.step_kind == StepKind::FinalHalt => JointCommand::halt(),
            Some(c) if self.step_kind == StepKind::Newest && c.sequence + WATCHDOG_TICKS > seq => {
                self.watchdog_active = false;
                if c.mode == command_mode::HALT {
                    JointCommand::halt()
                } else if c.is_valid_velocity() {
                    JointCommand::velocity(c.joint_velocities)
                } else {
                    // Refused (docs/DRIVER.md §7): halted, every joint reports ERROR (counted
                    // once per command received, in `take_command`).
                    self.refused_step = true;
                    JointCommand::refused()
                }
            }
            newest => self.watchdog_halt(newest.map(|c| c.sequence)),
        }
    }

    /// The watchdog's halt; a new episode (commands had come and stopped) is counted with
    /// its delay and left for [`PlantLoop::take_watchdog_trip`].
    fn watchdog_halt(&mut self, newest: Option<u64>) -> JointCommand {
        let seq = self.message.sequence;
        self.counters.watchdog_halts += 1;
        self.current.watchdog = true;
        if self.watchdog_active {
            return JointCommand::halt();
        }
        self.watchdog_active = true;
        // Before the first command the arm simply waits, halted: no episode.
        if let Some(last) = newest {
            self.counters.watchdog_trips += 1;
            let delay = seq.saturating_sub(last);
            self.counters.worst_halt_delay_ticks = self.counters.worst_halt_delay_ticks.max(delay);
            let mut late = 0;
            if !self.clock.is_lockstep() {
                let due = self.newest_command_published_ns + self.period_ns;
                late = rt::monotonic_ns().saturating_sub(due);
                self.counters.worst_halt_delay_ns = self.counters.worst_halt_delay_ns.max(late);
            }
            self.trip_pending = Some((last, seq, late));
        }
        JointCommand::halt()
    }

    /// Ends the current tick with a watchdog halt whatever the newest command (lockstep:
    /// an answer never came). Allocation-free.
    pub fn halt_step(&mut self) {
        self.step_kind = StepKind::WatchdogHalt;
        self.step();
        self.step_kind = StepKind::Newest;
    }

    /// Ends the current tick with a halt that is not the watchdog's (a shutdown: the arm
    /// stops, then the last state goes out). Allocation-free.
    pub fn final_halt_step(&mut self) {
        self.step_kind = StepKind::FinalHalt;
        self.step();
        self.step_kind = StepKind::Newest;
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

/// The truth message of the plant's state `s` (of session `session`). Allocation-free.
fn fill_truth(t: &mut GroundTruthMsg, s: &crate::plant::PlantState, session: u64) {
    let g = &s.truth;
    t.sequence = s.sequence;
    t.session = session;
    t.time = s.time;
    t.hand_force = g.hand_force;
    t.intent_point = g.intent;
    t.true_wrench = g.true_wrench;
    t.contact_force = g.contact_force;
    t.clearance = g.clearance;
    t.contact_ticks = g.contact_ticks;
    t.contact_events = g.contact_events;
    t.sub_task = g.sub_task;
    t.gesteme = g.gesteme;
    t.script_entry = g.script_entry;
    t.phase = g.phase as u32;
    t.contacts = g.contacts;
}
