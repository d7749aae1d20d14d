//! The controller process of the closed loop (`controller run`).
//!
//! It wakes on each plant state, answers it at once with a command, and never waits for
//! the recogniser: it uses the newest intent it has (the [`Controller`]'s fixture fades out
//! as that intent ages, and is plain admittance without one).
//!
//! In **lockstep** the plant publishes state *n* only after it received the intent for
//! *n − 1*, so the controller uses exactly the newest intent computed from a state
//! *before* the one it answers — an intent for *n* itself that happens to have arrived
//! already is kept for the next tick. That makes the run deterministic. In **realtime** it
//! uses whatever is newest and never waits for the recogniser.
//!
//! [`ControllerLoop::poll`] is the allocation-free tick body; it does not block, except
//! in lockstep for the previous state's intent, which the plant has already received and
//! which is on its way to this inbox (iceoryx2 delivers to its subscribers one after the
//! other); [`run`] adds the waiting for states.
//!
//! ## Faults and bad input
//!
//! - Every state passes the [`SessionGate`]: a duplicate, an out-of-order state or one of
//!   an older plant session is **dropped, not answered** and counted
//!   ([`LoopCounters::duplicates`], [`LoopCounters::out_of_order`],
//!   [`LoopCounters::stale_sessions`]); a state of a newer session (a restarted plant)
//!   **resets** the controller (wrench filter, tracked sub-task, intent, sequence check)
//!   and is answered ([`LoopCounters::sessions`]).
//! - A state with a non-finite or saturated wrench, non-finite joint state, stale sensor,
//!   … is answered with a zero-velocity halt whose reason bits say why
//!   ([`Controller::tick`]; counted per reason in [`Controller::counters`]). A command
//!   that is not finite never leaves: the loop checks it once more before sending
//!   ([`LoopCounters::nonfinite_commands_blocked`], which stays 0 unless there is a defect).
//! - An intent with non-finite or out-of-range probabilities is refused by the controller
//!   (`rejected_intents`); one whose sequence is ahead of the newest state by more than one
//!   (another session's leftover) is refused here ([`LoopCounters::foreign_intents`]).
//! - The recogniser gone: no fresh intent, so the fixture fades out as the intent ages
//!   (3 → 8 ms by default) and the controller goes on as plain admittance; [`run`] says so
//!   once on stderr (`fixture faded out at state N …`).
//! - A plant that drives another arm (its states' `arm_id` is not the identity of this
//!   controller's arm description, [`shm_types::arm::ArmDescription::identity`]): the
//!   state is refused unanswered ([`Poll::WrongArm`], [`LoopCounters::wrong_arm_states`])
//!   and [`run`] ends with an error naming both identities — no command is ever built
//!   from another arm's joint positions.
//! - The plant gone: no state, so the controller sends nothing; [`run`] reports the stale
//!   state once (last sequence, session, age) and keeps waiting for a plant until the
//!   idle timeout. A restarted plant (new session) is picked up at once.
//! - SIGINT / SIGTERM ([`shm_types::rt::install_shutdown_handler`]): [`run`] returns its
//!   counters between two ticks, the ports are dropped, the process exits with status 0.

use crate::{reason, CommandMode, Controller, ControllerInput, Intent};
use shm_types::messages::{command_mode, state_flags, CommandMsg, IntentMsg, PlantStateMsg};
use shm_types::rt;
use shm_types::services::{ChannelError, ControllerPorts, LoopNode, ServiceNames};
use shm_types::session::SessionGate;
use shm_types::task::MAX_TASK_STATES;
use std::time::Duration;

/// JR3 status bits 0–5: an axis is saturated.
const SATURATION_BITS: u32 = 0x3F;

/// What a call of [`ControllerLoop::poll`] did.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Poll {
    /// No new state.
    Idle,
    /// Answered a state.
    Answered,
    /// Answered the plant's last state.
    EndOfRun,
    /// Refused a state, unanswered: the plant drives another arm than this controller's
    /// (its `arm_id` differs; [`ControllerLoop::wrong_arm`] has it).
    WrongArm,
}

/// Counters of a controller run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct LoopCounters {
    /// States answered.
    pub answered: u64,
    /// States skipped because a newer one was already waiting (the controller fell behind).
    pub skipped_states: u64,
    /// Intents received.
    pub intents: u64,
    /// Lockstep: states answered without the previous state's intent after waiting
    /// [`LOCKSTEP_INTENT_WAIT_NS`] (the recogniser is gone or far behind).
    pub intent_waits_timed_out: u64,
    /// States dropped unanswered: the same sequence number as the last one (one session).
    pub duplicates: u64,
    /// States dropped unanswered: a smaller sequence number than the last one.
    pub out_of_order: u64,
    /// States dropped unanswered: from an older plant session than the current one.
    pub stale_sessions: u64,
    /// Plant sessions seen (1 unless the plant restarted); each new one reset the controller.
    pub sessions: u64,
    /// Intents refused because their sequence is ahead of the newest state by more than one
    /// (left over from another plant session).
    pub foreign_intents: u64,
    /// Commands the last check found not finite and replaced by a halt (a defect if ever
    /// non-zero: [`Controller::tick`] already guarantees finite commands).
    pub nonfinite_commands_blocked: u64,
    /// States answered with a halt (any reason bit set).
    pub halts_sent: u64,
    /// States refused unanswered because their `arm_id` is not this controller's arm.
    pub wrong_arm_states: u64,
}

/// Lockstep: how long the controller waits for the intent of the previous state, ns.
pub const LOCKSTEP_INTENT_WAIT_NS: u64 = 50_000_000;

/// The controller's side of the loop.
pub struct ControllerLoop {
    controller: Controller,
    ports: ControllerPorts,
    lockstep: bool,
    usable_intent: Option<IntentMsg>,
    pending_intent: Option<IntentMsg>,
    last_intent_sequence: Option<u64>,
    gate: SessionGate,
    last_state: Option<PlantStateMsg>,
    counters: LoopCounters,
    arm_id: u64,
    wrong_arm: Option<PlantStateMsg>,
}

impl ControllerLoop {
    /// Opens the controller's ports for the run.
    pub fn new(
        controller: Controller,
        node: &LoopNode,
        names: &ServiceNames,
        lockstep: bool,
    ) -> Result<ControllerLoop, ChannelError> {
        Ok(ControllerLoop {
            arm_id: controller.arm().identity(),
            wrong_arm: None,
            controller,
            ports: ControllerPorts::open(node, names)?,
            lockstep,
            usable_intent: None,
            pending_intent: None,
            last_intent_sequence: None,
            gate: SessionGate::default(),
            last_state: None,
            counters: LoopCounters::default(),
        })
    }

    /// The ports (for waiting on them).
    pub fn ports(&self) -> &ControllerPorts {
        &self.ports
    }

    /// The controller (counters, report).
    pub fn controller(&self) -> &Controller {
        &self.controller
    }

    /// The loop's counters.
    pub fn counters(&self) -> LoopCounters {
        let g = self.gate.counts();
        LoopCounters {
            duplicates: g.duplicates,
            out_of_order: g.out_of_order,
            stale_sessions: g.stale_sessions,
            sessions: g.sessions,
            ..self.counters
        }
    }

    /// The identity of this controller's arm (what every state's `arm_id` must be).
    pub fn arm_id(&self) -> u64 {
        self.arm_id
    }

    /// The last state refused for another arm, if any.
    pub fn wrong_arm(&self) -> Option<&PlantStateMsg> {
        self.wrong_arm.as_ref()
    }

    /// The last state answered, if any.
    pub fn last_state(&self) -> Option<&PlantStateMsg> {
        self.last_state.as_ref()
    }

    /// The intent the controller uses now, if any.
    pub fn usable_intent(&self) -> Option<&IntentMsg> {
        self.usable_intent.as_ref()
    }

    /// Starts over for a new plant session: the controller's filters, tracked sub-task and
    /// intent, and the intents kept here.
    fn reset_session(&mut self) {
        self.controller.reset();
        self.usable_intent = None;
        self.pending_intent = None;
        self.last_intent_sequence = None;
    }

    /// Answers the newest waiting state, if any. Non-blocking, allocation-free.
    pub fn poll(&mut self) -> Result<Poll, ChannelError> {
        let newest = self.gate.newest(&self.ports.state)?;
        self.counters.skipped_states += newest.superseded;
        let Some(state) = newest.state else {
            return Ok(Poll::Idle);
        };
        if state.arm_id != self.arm_id {
            // Another arm's joint positions through this arm's Jacobian would be a wrong
            // command: none is built.
            self.counters.wrong_arm_states += 1;
            self.wrong_arm = Some(state);
            return Ok(Poll::WrongArm);
        }
        if newest.new_session {
            self.reset_session();
        }
        let receive_ns = rt::monotonic_ns();
        loop {
            while let Some(i) = self.ports.intent.receive()? {
                self.counters.intents += 1;
                if i.sequence > state.sequence.saturating_add(1) {
                    // No recogniser can be ahead of the plant: a leftover of another
                    // session (its time would make it look fresh).
                    self.counters.foreign_intents += 1;
                    continue;
                }
                self.last_intent_sequence = Some(i.sequence);
                if i.symbols == 0 {
                    // Before the first symbol the recogniser knows nothing yet.
                    continue;
                }
                if self.lockstep && i.sequence >= state.sequence {
                    // An intent kept from an earlier tick is due now; promote it before a
                    // newer one takes its place.
                    if let Some(p) = self.pending_intent.take() {
                        if p.sequence < state.sequence {
                            self.usable_intent = Some(p);
                        }
                    }
                    self.pending_intent = Some(i);
                } else {
                    self.usable_intent = Some(i);
                }
            }
            // Lockstep: the plant published this state only after it had the intent of the
            // previous one, but iceoryx2 delivers to its subscribers one after the other, so
            // that intent may reach this inbox a moment later. Wait for it (briefly): the
            // run must not depend on who wins that race.
            let behind = state.sequence > 0
                && self
                    .last_intent_sequence
                    .is_none_or(|s| s + 1 < state.sequence);
            if !(self.lockstep && behind) {
                break;
            }
            if rt::monotonic_ns() - receive_ns > LOCKSTEP_INTENT_WAIT_NS {
                self.counters.intent_waits_timed_out += 1;
                break;
            }
            self.ports.intent.wait(Duration::from_micros(200))?;
        }
        if let Some(p) = self.pending_intent {
            if p.sequence < state.sequence {
                self.usable_intent = Some(p);
                self.pending_intent = None;
            }
        }
        let intent = self.usable_intent.map(|i| {
            let mut probabilities = [0.0; MAX_TASK_STATES];
            probabilities.copy_from_slice(&i.state_probs);
            Intent {
                sequence: i.sequence,
                time: i.time,
                probabilities,
                state_count: i.state_count as usize,
                most_probable: i.most_probable as usize,
                confidence: i.confidence,
            }
        });
        let input = ControllerInput {
            sequence: state.sequence,
            time: state.time,
            joint_positions: state.joint_positions,
            joint_velocities: state.joint_velocities,
            joint_status: state.joint_status,
            wrench: state.wrench_tool_base,
            wrench_saturated: state.sensor_status & SATURATION_BITS != 0,
            sensor_age: state.sensor_age,
            emergency_stop: state.flags & state_flags::EMERGENCY_STOP != 0,
            intent,
        };
        let command = self.controller.tick(&input);
        let mut msg = CommandMsg {
            sequence: command.sequence,
            time: command.time,
            receive_ns,
            send_ns: 0,
            joint_velocities: command.joint_velocities,
            mode: match command.mode {
                CommandMode::Velocity => command_mode::VELOCITY,
                CommandMode::Halt => command_mode::HALT,
            },
            reasons: command.reasons,
            intent_sequence: self.usable_intent.map_or(u64::MAX, |i| i.sequence),
        };
        if !msg.joint_velocities.iter().all(|v| v.is_finite()) {
            // Never a NaN to a motor, whatever happened above.
            self.counters.nonfinite_commands_blocked += 1;
            msg.joint_velocities = [0.0; shm_types::arm::JOINTS];
            msg.mode = command_mode::HALT;
            msg.reasons |= reason::NONFINITE_COMMAND;
        }
        if msg.mode == command_mode::HALT {
            self.counters.halts_sent += 1;
        }
        msg.send_ns = rt::monotonic_ns();
        self.ports.command.send(&msg)?;
        self.counters.answered += 1;
        self.last_state = Some(state);
        Ok(if state.flags & state_flags::END_OF_RUN != 0 {
            Poll::EndOfRun
        } else {
            Poll::Answered
        })
    }
}

/// How [`run`] waits and reports.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RunSettings {
    /// Give up (an error) when no state came for this long.
    pub idle_timeout: Duration,
    /// Report the plant's state as stale (once) when none came for this long.
    pub stale_after: Duration,
    /// Try mlockall and SCHED_FIFO.
    pub realtime_scheduling: bool,
}

impl RunSettings {
    /// The defaults with `idle_timeout`: stale after 50 ms.
    pub fn new(idle_timeout: Duration, realtime_scheduling: bool) -> RunSettings {
        RunSettings {
            idle_timeout,
            stale_after: Duration::from_millis(50),
            realtime_scheduling,
        }
    }
}

/// Runs the controller until the plant's last state, or until no state came for
/// `idle_timeout` (an error: the plant is gone).
pub fn run(
    cl: ControllerLoop,
    idle_timeout: Duration,
    realtime_scheduling: bool,
) -> Result<LoopCounters, String> {
    run_with(cl, &RunSettings::new(idle_timeout, realtime_scheduling))
}

/// Runs the controller until the plant's last state, a shutdown request (SIGINT /
/// SIGTERM, see [`shm_types::rt::install_shutdown_handler`]), or until no state came for
/// `settings.idle_timeout` (an error). Reports on stderr, once per episode: the plant's
/// state gone stale (the controller then sends nothing) and back, the fixture faded out
/// for want of a fresh intent (plain admittance) and back.
pub fn run_with(mut cl: ControllerLoop, settings: &RunSettings) -> Result<LoopCounters, String> {
    if settings.realtime_scheduling {
        if let Some(w) = rt::try_realtime(79).warning("controller") {
            eprintln!("{w}");
        }
    }
    let fade_end = cl.controller().config().fixture.fade_end_age;
    let mut last = rt::monotonic_ns();
    let mut stale = false;
    let mut had_fresh_intent = false;
    let mut faded = false;
    let mut sessions = 0;
    loop {
        if rt::shutdown_requested() {
            eprintln!(
                "controller: {}: shutting down",
                rt::signal_name(rt::shutdown_signal())
            );
            return Ok(cl.counters());
        }
        let polled = cl.poll().map_err(|e| e.to_string())?;
        if polled != Poll::Idle && polled != Poll::WrongArm {
            last = rt::monotonic_ns();
            let state = *cl.last_state().expect("answered a state");
            let c = cl.counters();
            if stale || c.sessions != sessions {
                eprintln!(
                    "controller: plant state {} of session {}{}",
                    state.sequence,
                    state.session,
                    if c.sessions != sessions && sessions > 0 {
                        " (a new session: reset); commanding again"
                    } else if stale {
                        "; commanding again"
                    } else {
                        ""
                    }
                );
                if c.sessions != sessions {
                    // A new session starts without an intent: nothing has faded yet.
                    had_fresh_intent = false;
                    faded = false;
                }
                stale = false;
                sessions = c.sessions;
            }
            // The fixture's intent: fresh, or aged past the fade (plain admittance).
            let intent_age = cl
                .usable_intent()
                .map_or(f64::INFINITY, |i| (state.time - i.time).max(0.0));
            if intent_age < fade_end {
                if faded {
                    eprintln!(
                        "controller: intent fresh again at state {} (intent {}); fixture back",
                        state.sequence,
                        cl.usable_intent().map_or(0, |i| i.sequence)
                    );
                }
                had_fresh_intent = true;
                faded = false;
            } else if had_fresh_intent && !faded {
                faded = true;
                eprintln!(
                    "controller: no fresh intent: fixture faded out at state {} (intent {}, \
                     {:.1} ms old); plain admittance",
                    state.sequence,
                    cl.usable_intent().map_or(u64::MAX, |i| i.sequence),
                    intent_age * 1e3
                );
            }
        }
        match polled {
            Poll::WrongArm => {
                let s = cl.wrong_arm().expect("refused a state");
                return Err(wrong_arm_message(s.arm_id, cl.arm_id(), s.sequence));
            }
            Poll::EndOfRun => return Ok(cl.counters()),
            Poll::Answered => {}
            Poll::Idle => {
                let idle = rt::monotonic_ns() - last;
                if !stale && idle > settings.stale_after.as_nanos() as u64 {
                    stale = true;
                    match cl.last_state() {
                        Some(s) => eprintln!(
                            "controller: plant state stale: last state {} of session {}, \
                             {:.0} ms ago; sending no commands, waiting for the plant (idle \
                             timeout {:?})",
                            s.sequence,
                            s.session,
                            idle as f64 / 1e6,
                            settings.idle_timeout
                        ),
                        None => {
                            // Not started yet: nothing stale to report.
                        }
                    }
                }
                if idle > settings.idle_timeout.as_nanos() as u64 {
                    return Err(format!(
                        "no plant state for {:?} (answered {})",
                        settings.idle_timeout,
                        cl.counters().answered
                    ));
                }
                cl.ports()
                    .state
                    .wait(Duration::from_millis(10))
                    .map_err(|e| e.to_string())?;
            }
        }
    }
}

/// The one-line refusal of a plant whose `arm_id` is not this controller's.
pub fn wrong_arm_message(plant_arm: u64, own_arm: u64, sequence: u64) -> String {
    if plant_arm == 0 {
        format!(
            "plant state {sequence} has arm_id 0 (not filled in): the plant must publish the \
             identity of its arm description ({own_arm:#018x} for this controller's arm); \
             no command sent"
        )
    } else {
        format!(
            "plant state {sequence} has arm_id {plant_arm:#018x}, this controller's arm is \
             {own_arm:#018x}: the plant drives another arm (give both the same --arm file); \
             no command sent"
        )
    }
}
