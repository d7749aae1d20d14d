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

use crate::{CommandMode, Controller, ControllerInput, Intent};
use shm_types::messages::{command_mode, state_flags, CommandMsg, IntentMsg, PlantStateMsg};
use shm_types::rt;
use shm_types::services::{ChannelError, ControllerPorts, LoopNode, ServiceNames};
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
    counters: LoopCounters,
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
            controller,
            ports: ControllerPorts::open(node, names)?,
            lockstep,
            usable_intent: None,
            pending_intent: None,
            last_intent_sequence: None,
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
        self.counters
    }

    /// Answers the newest waiting state, if any. Non-blocking, allocation-free.
    pub fn poll(&mut self) -> Result<Poll, ChannelError> {
        let mut newest: Option<PlantStateMsg> = None;
        while let Some(s) = self.ports.state.receive()? {
            if newest.is_some() {
                self.counters.skipped_states += 1;
            }
            newest = Some(s);
        }
        let Some(state) = newest else {
            return Ok(Poll::Idle);
        };
        let receive_ns = rt::monotonic_ns();
        loop {
            while let Some(i) = self.ports.intent.receive()? {
                self.counters.intents += 1;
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
        let msg = CommandMsg {
            sequence: command.sequence,
            time: command.time,
            receive_ns,
            send_ns: rt::monotonic_ns(),
            joint_velocities: command.joint_velocities,
            mode: match command.mode {
                CommandMode::Velocity => command_mode::VELOCITY,
                CommandMode::Halt => command_mode::HALT,
            },
            reasons: command.reasons,
            intent_sequence: self.usable_intent.map_or(u64::MAX, |i| i.sequence),
        };
        self.ports.command.send(&msg)?;
        self.counters.answered += 1;
        Ok(if state.flags & state_flags::END_OF_RUN != 0 {
            Poll::EndOfRun
        } else {
            Poll::Answered
        })
    }
}

/// Runs the controller until the plant's last state, or until no state came for
/// `idle_timeout` (an error: the plant is gone).
pub fn run(
    mut cl: ControllerLoop,
    idle_timeout: Duration,
    realtime_scheduling: bool,
) -> Result<LoopCounters, String> {
    if realtime_scheduling {
        if let Some(w) = rt::try_realtime(79).warning("controller") {
            eprintln!("{w}");
        }
    }
    let mut last = rt::monotonic_ns();
    loop {
        match cl.poll().map_err(|e| e.to_string())? {
            Poll::EndOfRun => return Ok(cl.counters()),
            Poll::Answered => last = rt::monotonic_ns(),
            Poll::Idle => {
                if rt::monotonic_ns() - last > idle_timeout.as_nanos() as u64 {
                    return Err(format!(
                        "no plant state for {idle_timeout:?} (answered {})",
                        cl.counters().answered
                    ));
                }
                cl.ports()
                    .state
                    .wait(Duration::from_millis(100))
                    .map_err(|e| e.to_string())?;
            }
        }
    }
}
