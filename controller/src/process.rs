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
//!   (by default from max(3 ms, 3 periods) to max(8 ms, 8 periods): 3 → 8 ms at 1 kHz and
//!   above, 30 → 80 ms at 100 Hz) and the controller goes on as plain admittance; [`run`] says so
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
    /// Intents refused because their fields do not fit the task (non-finite or
    /// out-of-range probabilities, another state count, a most probable state out of
    /// range). Never used, never reported as used.
    pub invalid_intents: u64,
    /// Commands the last check found not finite and replaced by a halt (a defect if ever
    /// non-zero: [`Controller::tick`] already guarantees finite commands).
    pub nonfinite_commands_blocked: u64,
    /// States answered with a halt (any reason bit set).
    pub halts_sent: u64,
    /// Ticks whose work (state received → command sent) went past the per-tick budget.
    pub budget_overruns: u64,
    /// States refused unanswered because their `arm_id` is not this controller's arm.
    pub wrong_arm_states: u64,
}

/// The driver's broken contract rules, each said once on stderr with the rule and the
/// section of docs/DRIVER.md that states it (what a driver author reads first); after that
/// only counted (`LoopCounters`, the controller's rejection counters). Checked after each
/// poll from counters, so the tick itself stays silent.
#[derive(Debug, Default)]
struct BrokenRules {
    said: u32,
}

impl BrokenRules {
    /// Says each rule whose counter first became non-zero: (count, the rule, what the
    /// controller does about it), bit k of `said` for rule k.
    fn check(&mut self, cl: &ControllerLoop) {
        let c = cl.counters();
        let r = cl.controller().counters();
        let rules: [(u64, &str, &str); 6] = [
            (
                c.duplicates,
                "a state repeats the last sequence number (§4: sequences increase by one per tick)",
                "dropped unanswered, counted as duplicates",
            ),
            (
                c.out_of_order,
                "a state's sequence number went back within one session (§4)",
                "dropped unanswered, counted as out_of_order",
            ),
            (
                c.stale_sessions,
                "a state of an older plant session arrived after a newer one (§4)",
                "dropped unanswered, counted as stale_sessions",
            ),
            (
                r.of(crate::reason::NONFINITE_JOINT_STATE),
                "a joint position or velocity is NaN or infinite (§2: every field finite)",
                "answered with a halt, counted by reason",
            ),
            (
                r.of(crate::reason::NONFINITE_WRENCH),
                "a force or torque component is NaN or infinite (§2)",
                "answered with a halt, counted by reason",
            ),
            (
                r.of(crate::reason::OUT_OF_ORDER),
                "a state's time is not finite or goes back (§2, §4)",
                "answered with a halt, counted by reason",
            ),
        ];
        for (k, (count, rule, action)) in rules.iter().enumerate() {
            let bit = 1u32 << k;
            if *count > 0 && self.said & bit == 0 {
                self.said |= bit;
                eprintln!(
                    "controller: the plant broke a contract rule: {rule} (docs/DRIVER.md); such states are {action} (said once)"
                );
            }
        }
    }
}

/// Lockstep: how long the controller waits for the intent of the previous state, ns. The
/// plant has that intent already (it published this state only after receiving it), and
/// iceoryx2 delivers it to this inbox microseconds later: the bound only matters when the
/// recogniser died between the two deliveries. Waited on a high-resolution timer.
pub const LOCKSTEP_INTENT_WAIT_NS: u64 = 2_000_000;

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
    timer: rt::DeadlineTimer,
    /// The per-tick budget (counted in realtime only: lockstep has no deadline).
    budget: shm_types::budget::Budget,
    /// The controller's parameters cannot work at the tick period of the plant's session.
    rate_error: Option<crate::RateError>,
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
        let timer = rt::DeadlineTimer::new().map_err(|e| ChannelError::Iceoryx {
            what: "the controller's timer (timerfd)".into(),
            detail: e.to_string(),
        })?;
        Ok(ControllerLoop {
            timer,
            budget: shm_types::budget::Budget::default(),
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
            rate_error: None,
        })
    }

    /// Sets the per-tick budget (default [`shm_types::budget::Budget::DEFAULT_FRACTION`]
    /// of the period): a realtime tick whose work (state received → command sent) takes
    /// longer is counted in [`LoopCounters::budget_overruns`].
    pub fn set_budget(&mut self, budget: shm_types::budget::Budget) {
        self.budget = budget;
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

    /// The current plant session and its last accepted sequence number, if any.
    pub fn session(&self) -> Option<(u64, u64)> {
        self.gate.current()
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

    /// Why the controller's parameters cannot work at the tick period of the current
    /// plant session, if they cannot ([`Controller::set_period`]): its states are then
    /// dropped unanswered ([`run_with`] says so once). Not an exit: the period is the
    /// sender's payload, and a stray state must not stop the controller; the next plant
    /// session is judged afresh.
    pub fn rate_error(&self) -> Option<&crate::RateError> {
        self.rate_error.as_ref()
    }

    /// The intent the controller uses now, if any (always one it accepted).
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
            // The fade ages are resolved for the session's tick period (the state carries
            // it); a configuration that cannot work at it answers nothing.
            self.rate_error = self.controller.set_period(state.period).err();
        }
        if self.rate_error.is_some() {
            return Ok(Poll::Idle);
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
                if !intent_of(&i).is_valid_for(self.controller.state_count()) {
                    // Refused here, once: never used, never reported as used.
                    self.counters.invalid_intents += 1;
                    continue;
                }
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
            self.ports
                .intent
                .wait_until(&self.timer, receive_ns + LOCKSTEP_INTENT_WAIT_NS)?;
        }
        if let Some(p) = self.pending_intent {
            if p.sequence < state.sequence {
                self.usable_intent = Some(p);
                self.pending_intent = None;
            }
        }
        let intent = self.usable_intent.as_ref().map(intent_of);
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
        let command = *self.controller.tick(&input);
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
            // The intent the controller holds, i.e. accepted (a refused one never is).
            intent_sequence: self.controller.intent().map_or(u64::MAX, |i| i.sequence),
            fixture_weight: command.fixture_weight,
            refused_intents: self.counters.foreign_intents
                + self.counters.invalid_intents
                + self.controller.counters().rejected_intents,
            budget_overruns: self.counters.budget_overruns,
        };
        if !msg.joint_velocities.iter().all(|v| v.is_finite()) {
            // Never a NaN to a motor, whatever happened above.
            self.counters.nonfinite_commands_blocked += 1;
            msg.joint_velocities = [0.0; shm_types::arm::JOINTS];
            msg.mode = command_mode::HALT;
            msg.reasons |= reason::NONFINITE_COMMAND;
            msg.fixture_weight = 0.0;
        }
        if msg.mode == command_mode::HALT {
            self.counters.halts_sent += 1;
        }
        shm_types::inject::busy_wait();
        msg.send_ns = rt::monotonic_ns();
        if !self.lockstep && msg.send_ns - receive_ns > self.budget.ns(state.period) {
            self.counters.budget_overruns += 1;
            msg.budget_overruns = self.counters.budget_overruns;
        }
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

/// The controller's view of an intent message.
fn intent_of(i: &IntentMsg) -> Intent {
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
    let mut last = rt::monotonic_ns();
    let mut stale = false;
    let mut had_fresh_intent = false;
    let mut faded = false;
    let mut sessions = 0;
    let mut refused_session = None;
    let mut rules = BrokenRules::default();
    loop {
        if rt::shutdown_requested() {
            eprintln!(
                "controller: {}: shutting down",
                rt::signal_name(rt::shutdown_signal())
            );
            return Ok(cl.counters());
        }
        let polled = cl.poll().map_err(|e| e.to_string())?;
        rules.check(&cl);
        if let Some(e) = cl.rate_error() {
            // Once per session (not per state: `session()` also carries the sequence).
            let session = cl.session().map(|(s, _)| s);
            if refused_session != session {
                refused_session = session;
                eprintln!(
                    "controller: plant session {} refused, its states are not answered: {e}",
                    session.unwrap_or(0)
                );
            }
        }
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
            if intent_age < cl.controller().config().fixture.fade_end_age {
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
                let stale_ns = shm_types::session::stale_after_ns(
                    settings.stale_after,
                    cl.last_state().map_or(0.0, |s| s.period),
                );
                if !stale && idle > stale_ns {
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
                        "no plant state for {:?} (answered {}){}",
                        settings.idle_timeout,
                        cl.counters().answered,
                        cl.rate_error().map_or(String::new(), |e| format!(
                            "; the plant's session was refused: {e}"
                        ))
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
