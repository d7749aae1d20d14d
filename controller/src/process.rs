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
//! The loop is a [`shm_types::serve::Tick`]: [`ControllerLoop::poll`] runs one tick (take in
//! the newest state → build the command → send it → count), allocation-free; it does not
//! block, except in lockstep for the previous state's intent, which the plant has already
//! received and which is on its way to this inbox (iceoryx2 delivers to its subscribers
//! one after the other). [`run_with`] serves it with [`shm_types::serve::serve`]: the
//! waiting for states, the once-per-episode log lines, the time-outs.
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
//!   state is refused unanswered, before the session gate sees it (a stray local publisher
//!   of another arm cannot take the session over): counted
//!   ([`LoopCounters::wrong_arm_states`]), said once per publisher with its pid and both
//!   identities, and the controller keeps waiting for a plant of its arm. [`run_with`]
//!   ends with an error naming both identities only if no plant of its arm came within the
//!   idle time-out — no command is ever built from another arm's joint positions.
//! - The plant gone: no state, so the controller sends nothing; [`run`] reports the stale
//!   state once (last sequence, session, age) and keeps waiting for a plant until the
//!   idle timeout. A restarted plant (new session) is picked up at once.
//! - SIGINT / SIGTERM ([`shm_types::rt::install_shutdown_handler`]): [`run`] returns its
//!   counters between two ticks, the ports are dropped, the process exits with status 0.

use crate::{reason, Controller, ControllerInput, Intent};
use shm_types::messages::{command_mode, state_flags, CommandMsg, IntentMsg, PlantStateMsg};
use shm_types::rt;
use shm_types::serve::{self, ClockMode, ServeError, Spin, Tick, TickCounts, TickTime};
use shm_types::services::{ChannelError, ControllerPorts, LoopNode, PublisherId, ServiceNames};
use shm_types::session::{Admit, Newest, SessionGate};
use std::time::Duration;

/// What a call of [`ControllerLoop::poll`] did (the skeleton's one poll result:
/// `Worked` = a state answered).
pub use shm_types::serve::Polled as Poll;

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
    clock: ClockMode,
    /// Lockstep: how long to poll for the previous state's intent before blocking.
    spin: Spin,
    usable_intent: Option<IntentMsg>,
    pending_intent: Option<IntentMsg>,
    last_intent_sequence: Option<u64>,
    gate: SessionGate,
    /// The state being answered (taken in by the tick's poll).
    current: Option<PlantStateMsg>,
    /// The command being built for it.
    out: CommandMsg,
    last_state: Option<PlantStateMsg>,
    counters: LoopCounters,
    timer: rt::DeadlineTimer,
    /// The per-tick budget (counted in realtime only: lockstep has no deadline).
    budget: shm_types::budget::Budget,
    /// The controller's parameters cannot work at the tick period of the plant's session.
    rate_error: Option<crate::RateError>,
    arm_id: u64,
    wrong_arm: Option<(PlantStateMsg, PublisherId)>,
}

impl ControllerLoop {
    /// Opens the controller's ports for the run.
    pub fn new(
        controller: Controller,
        node: &LoopNode,
        names: &ServiceNames,
        clock: ClockMode,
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
            clock,
            spin: Spin::for_clock(clock),
            usable_intent: None,
            pending_intent: None,
            last_intent_sequence: None,
            gate: SessionGate::default(),
            current: None,
            out: CommandMsg::default(),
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

    /// The last state refused for another arm, if any, and its publisher.
    pub fn wrong_arm(&self) -> Option<&(PlantStateMsg, PublisherId)> {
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

    /// One tick ([`serve::tick`]): answers the newest waiting state, if any. Non-blocking
    /// (but see the lockstep intent wait above), allocation-free.
    pub fn poll(&mut self) -> Result<Poll, ChannelError> {
        serve::tick(self)
    }

    /// Drains the state inbox: every state of another arm is refused before the session
    /// gate (it must not take the session over), every other one passes the gate.
    fn newest_state(&mut self) -> Result<Newest, ChannelError> {
        let mut newest = Newest::default();
        while let Some((s, publisher)) = self.ports.state.receive_from()? {
            if s.arm_id != self.arm_id {
                // Another arm's joint positions through this arm's Jacobian would be a
                // wrong command: none is built.
                self.counters.wrong_arm_states += 1;
                self.wrong_arm = Some((s, publisher));
                continue;
            }
            match self.gate.admit(publisher, s.session, s.sequence) {
                Admit::NewSession => newest.new_session = true,
                Admit::Next => {}
                Admit::Duplicate | Admit::OutOfOrder | Admit::StaleSession => continue,
            }
            if newest.state.is_some() {
                newest.superseded += 1;
            }
            newest.state = Some(s);
        }
        Ok(newest)
    }

    /// Takes in the intents that arrived for `state`; in lockstep waits (briefly: polls,
    /// then blocks on a high-resolution timer) for the previous state's intent.
    fn take_intents(&mut self, state: &PlantStateMsg, receive_ns: u64) -> Result<(), ChannelError> {
        let lockstep = self.clock.is_lockstep();
        loop {
            while let Some(i) = self.ports.intent.receive()? {
                self.take_intent(i, state.sequence, lockstep);
            }
            // Lockstep: the plant published this state only after it had the intent of the
            // previous one, but iceoryx2 delivers to its subscribers one after the other, so
            // that intent may reach this inbox a moment later. Wait for it (briefly): the
            // run must not depend on who wins that race.
            let behind = state.sequence > 0
                && self
                    .last_intent_sequence
                    .is_none_or(|s| s + 1 < state.sequence);
            if !(lockstep && behind) {
                break;
            }
            if rt::monotonic_ns() - receive_ns > LOCKSTEP_INTENT_WAIT_NS {
                self.counters.intent_waits_timed_out += 1;
                break;
            }
            if !self.spin.keep_polling(receive_ns) {
                self.ports
                    .intent
                    .wait_until(&self.timer, receive_ns + LOCKSTEP_INTENT_WAIT_NS)?;
            }
        }
        if let Some(p) = self.pending_intent {
            if p.sequence < state.sequence {
                self.usable_intent = Some(p);
                self.pending_intent = None;
            }
        }
        Ok(())
    }

    /// Judges one intent received while answering state `sequence`.
    fn take_intent(&mut self, i: IntentMsg, sequence: u64, lockstep: bool) {
        self.counters.intents += 1;
        if i.sequence > sequence.saturating_add(1) {
            // No recogniser can be ahead of the plant: a leftover of another session (its
            // time would make it look fresh).
            self.counters.foreign_intents += 1;
            return;
        }
        self.last_intent_sequence = Some(i.sequence);
        if !Intent::from_msg(&i).is_valid_for(self.controller.state_count()) {
            // Refused here, once: never used, never reported as used.
            self.counters.invalid_intents += 1;
            return;
        }
        if lockstep && i.sequence >= sequence {
            // An intent kept from an earlier tick is due now; promote it before a newer one
            // takes its place.
            if let Some(p) = self.pending_intent.take() {
                if p.sequence < sequence {
                    self.usable_intent = Some(p);
                }
            }
            self.pending_intent = Some(i);
        } else {
            self.usable_intent = Some(i);
        }
    }
}

impl Tick for ControllerLoop {
    type Counters = LoopCounters;

    fn process(&self) -> &'static str {
        "controller"
    }

    fn clock(&self) -> ClockMode {
        self.clock
    }

    /// The newest state of the plant of this arm, through the session gate; a new session
    /// resets the controller and resolves its fade ages for the session's period.
    fn poll_inputs(&mut self) -> Result<bool, ChannelError> {
        let newest = self.newest_state()?;
        self.counters.skipped_states += newest.superseded;
        let Some(state) = newest.state else {
            return Ok(false);
        };
        if newest.new_session {
            self.reset_session();
            // The fade ages are resolved for the session's tick period (the state carries
            // it); a configuration that cannot work at it answers nothing.
            self.rate_error = self.controller.set_period(state.period).err();
        }
        if self.rate_error.is_some() {
            return Ok(false);
        }
        self.current = Some(state);
        Ok(true)
    }

    fn budget_ns(&self) -> Option<u64> {
        let period = self.current.as_ref().map_or(0.0, |s| s.period);
        (!self.clock.is_lockstep()).then(|| self.budget.ns(period))
    }

    /// The intents, then the controller's tick, then the last finiteness check.
    fn work(&mut self, time: &TickTime) -> Result<(), ChannelError> {
        let Some(state) = self.current else {
            return Ok(());
        };
        let receive_ns = time.started_ns;
        self.take_intents(&state, receive_ns)?;
        let intent = self.usable_intent.as_ref().map(Intent::from_msg);
        let input = ControllerInput {
            sequence: state.sequence,
            time: state.time,
            joint_positions: state.joint_positions,
            joint_velocities: state.joint_velocities,
            joint_status: state.joint_status,
            wrench: state.wrench_tool_base,
            wrench_saturated: state.wrench_saturated(),
            sensor_age: state.sensor_age,
            emergency_stop: state.has_flag(state_flags::EMERGENCY_STOP),
            intent,
        };
        let command = *self.controller.tick(&input);
        let mut msg = CommandMsg {
            sequence: command.sequence,
            time: command.time,
            receive_ns,
            send_ns: 0,
            joint_velocities: command.joint_velocities,
            mode: command.mode.wire(),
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
        self.out = msg;
        Ok(())
    }

    /// Sends the command; a realtime tick over the budget is counted (and the command
    /// carries the count).
    fn publish(&mut self, time: &TickTime) -> Result<Poll, ChannelError> {
        shm_types::inject::busy_wait();
        let msg = &mut self.out;
        msg.send_ns = rt::monotonic_ns();
        if time.over_budget(msg.send_ns) {
            self.counters.budget_overruns += 1;
            msg.budget_overruns = self.counters.budget_overruns;
        }
        self.ports.command.send(msg)?;
        Ok(match self.current {
            Some(s) if s.has_flag(state_flags::END_OF_RUN) => Poll::EndOfRun,
            _ => Poll::Worked,
        })
    }

    fn postprocess(&mut self, _time: &TickTime) {
        self.counters.answered += 1;
        self.last_state = self.current.take();
    }

    fn wait(&mut self) -> Result<(), ChannelError> {
        self.ports.state.wait(Duration::from_millis(10))?;
        Ok(())
    }

    fn counters(&self) -> LoopCounters {
        ControllerLoop::counters(self)
    }

    fn tick_counts(&self) -> TickCounts {
        let c = ControllerLoop::counters(self);
        TickCounts {
            worked: c.answered,
            superseded: c.skipped_states,
            lost: 0,
            budget_overruns: c.budget_overruns,
            deferred: 0,
        }
    }
}

/// How [`run`] waits and reports.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RunSettings {
    /// Give up (an error) when no state came for this long; also the start-up time-out
    /// within which a plant of this controller's arm must appear.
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
) -> Result<LoopCounters, ServeError> {
    run_with(cl, &RunSettings::new(idle_timeout, realtime_scheduling))
}

/// The controller served: the loop and what its log has said (each episode once).
struct Served<'a> {
    cl: ControllerLoop,
    settings: &'a RunSettings,
    stale: bool,
    had_fresh_intent: bool,
    faded: bool,
    sessions: u64,
    refused_session: Option<Option<u64>>,
    rules: BrokenRules,
    /// The publisher of another arm last said (each once).
    wrong_arm_said: Option<PublisherId>,
}

/// Runs the controller until the plant's last state, a shutdown request (SIGINT /
/// SIGTERM, see [`shm_types::rt::install_shutdown_handler`]), or until no state came for
/// `settings.idle_timeout` (an error). Reports on stderr, once per episode: the plant's
/// state gone stale (the controller then sends nothing) and back, the fixture faded out
/// for want of a fresh intent (plain admittance) and back, a plant of another arm
/// refused (with its pid), each broken contract rule.
pub fn run_with(cl: ControllerLoop, settings: &RunSettings) -> Result<LoopCounters, ServeError> {
    if settings.realtime_scheduling {
        if let Some(w) = rt::try_realtime(79).warning("controller") {
            eprintln!("{w}");
        }
    }
    let spin = cl.spin;
    let mut served = Served {
        cl,
        settings,
        stale: false,
        had_fresh_intent: false,
        faded: false,
        sessions: 0,
        refused_session: None,
        rules: BrokenRules::default(),
        wrong_arm_said: None,
    };
    serve::serve(&mut served, spin)?;
    Ok(served.cl.counters())
}

impl Served<'_> {
    /// A state was answered: the plant back or new, the fixture faded or back.
    fn report_answered(&mut self) {
        let cl = &self.cl;
        let state = *cl.last_state().expect("answered a state");
        let c = cl.counters();
        if self.stale || c.sessions != self.sessions {
            eprintln!(
                "controller: plant state {} of session {}{}",
                state.sequence,
                state.session,
                if c.sessions != self.sessions && self.sessions > 0 {
                    " (a new session: reset); commanding again"
                } else if self.stale {
                    "; commanding again"
                } else {
                    ""
                }
            );
            if c.sessions != self.sessions {
                // A new session starts without an intent: nothing has faded yet.
                self.had_fresh_intent = false;
                self.faded = false;
            }
            self.stale = false;
            self.sessions = c.sessions;
        }
        // The fixture's intent: fresh, or aged past the fade (plain admittance).
        let intent_age = cl
            .usable_intent()
            .map_or(f64::INFINITY, |i| (state.time - i.time).max(0.0));
        if intent_age < cl.controller().config().fixture.fade_end_age {
            if self.faded {
                eprintln!(
                    "controller: intent fresh again at state {} (intent {}); fixture back",
                    state.sequence,
                    cl.usable_intent().map_or(0, |i| i.sequence)
                );
            }
            self.had_fresh_intent = true;
            self.faded = false;
        } else if self.had_fresh_intent && !self.faded {
            self.faded = true;
            eprintln!(
                "controller: no fresh intent: fixture faded out at state {} (intent {}, \
                 {:.1} ms old); plain admittance",
                state.sequence,
                cl.usable_intent().map_or(u64::MAX, |i| i.sequence),
                intent_age * 1e3
            );
        }
    }
}

impl Tick for Served<'_> {
    type Counters = LoopCounters;
    fn process(&self) -> &'static str {
        "controller"
    }
    fn clock(&self) -> ClockMode {
        self.cl.clock
    }
    fn poll_inputs(&mut self) -> Result<bool, ChannelError> {
        self.cl.poll_inputs()
    }
    fn budget_ns(&self) -> Option<u64> {
        self.cl.budget_ns()
    }
    fn work(&mut self, time: &TickTime) -> Result<(), ChannelError> {
        self.cl.work(time)
    }
    fn publish(&mut self, time: &TickTime) -> Result<Poll, ChannelError> {
        Tick::publish(&mut self.cl, time)
    }
    fn postprocess(&mut self, time: &TickTime) {
        self.cl.postprocess(time)
    }
    fn wait(&mut self) -> Result<(), ChannelError> {
        Tick::wait(&mut self.cl)
    }
    fn counters(&self) -> LoopCounters {
        self.cl.counters()
    }
    fn tick_counts(&self) -> TickCounts {
        self.cl.tick_counts()
    }

    fn report(&mut self, polled: Poll) -> Result<(), ServeError> {
        self.rules.check(&self.cl);
        if let Some(e) = self.cl.rate_error() {
            // Once per session (not per state: `session()` also carries the sequence).
            let session = self.cl.session().map(|(s, _)| s);
            if self.refused_session != Some(session) {
                self.refused_session = Some(session);
                eprintln!(
                    "controller: plant session {} refused, its states are not answered: {e}",
                    session.unwrap_or(0)
                );
            }
        }
        if let Some((s, publisher)) = self.cl.wrong_arm() {
            if self.wrong_arm_said != Some(*publisher) {
                self.wrong_arm_said = Some(*publisher);
                eprintln!(
                    "controller: plant session {} refused (publisher pid {}): {}; waiting for \
                     a plant of this arm (counted as wrong_arm_states; said once per publisher)",
                    s.session,
                    publisher.pid(),
                    wrong_arm_message(s.arm_id, self.cl.arm_id(), s.sequence)
                );
            }
        }
        if polled != Poll::Idle {
            self.report_answered();
        }
        Ok(())
    }

    fn idle(&mut self, idle_ns: u64) -> Result<(), ServeError> {
        let settings = self.settings;
        let cl = &self.cl;
        let stale_ns = shm_types::session::stale_after_ns(
            settings.stale_after,
            cl.last_state().map_or(0.0, |s| s.period),
        );
        if !self.stale && idle_ns > stale_ns {
            self.stale = true;
            if let Some(s) = cl.last_state() {
                eprintln!(
                    "controller: plant state stale: last state {} of session {}, {:.0} ms \
                     ago; sending no commands, waiting for the plant (idle timeout {:?})",
                    s.sequence,
                    s.session,
                    idle_ns as f64 / 1e6,
                    settings.idle_timeout
                );
            }
        }
        if idle_ns <= settings.idle_timeout.as_nanos() as u64 {
            return Ok(());
        }
        let c = cl.counters();
        match cl.wrong_arm() {
            Some((s, publisher)) if c.answered == 0 => Err(ServeError::Refused(format!(
                "no plant of this arm within {:?}, only refused ones (last: publisher pid {}): {}",
                settings.idle_timeout,
                publisher.pid(),
                wrong_arm_message(s.arm_id, cl.arm_id(), s.sequence)
            ))),
            _ => Err(ServeError::NoInput {
                timeout: settings.idle_timeout,
                detail: format!(
                    " (answered {}){}",
                    c.answered,
                    cl.rate_error().map_or(String::new(), |e| format!(
                        "; the plant's session was refused: {e}"
                    ))
                ),
            }),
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
