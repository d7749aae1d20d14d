//! The recogniser process of the closed loop (`recognizer run`).
//!
//! It reads each plant state, feeds the tool position to the [`OnlineLhmm`] and
//! publishes the estimate as an [`IntentMsg`] for that state. When it reads follows the
//! loop's [`ClockMode`]: in lockstep it wakes on each state (the plant waits for the intent); in
//! realtime it reads each state half a period after it was due, when the controller has
//! long answered it, so that on a machine with few cores the two never compete between a
//! state and its command (the intent is for the next tick's command anyway: the
//! controller never waits for it in realtime). It never blocks anyone: when
//! it falls behind (several states waiting when it wakes), it processes only the newest and
//! counts the others as *overruns*; the controller meanwhile keeps using the newest intent
//! it has, which ages.
//!
//! The loop is a [`shm_types::serve::Tick`]: [`RecognizerLoop::poll`] runs one tick (take
//! in the newest state → update the LHMM within the budget → publish the intent → the
//! warm-up if the budget has room), non-blocking and allocation-free; [`run_with`] serves it
//! with [`shm_types::serve::serve`] (the waiting, the log lines, the time-outs).
//!
//! ## Faults and bad input
//!
//! - Every state passes the [`SessionGate`]: a duplicate, an out-of-order state or one of
//!   an older plant session is dropped (no intent published) and counted
//!   ([`RecognizerCounts`]); a state of a newer session (a restarted plant) **resets the
//!   LHMM** and the running log-likelihood, and is processed as the stream's first sample.
//! - A state whose tool position is not finite or lies beyond [`MAX_TOOL_POSITION_M`] is
//!   not fed to the LHMM (`rejected_states`); the intent for it is still published (the
//!   previous estimate, for this state's sequence), so a lockstep plant is not held up.
//! - The published probabilities are always finite: should the LHMM ever produce a
//!   non-finite estimate it is reset and the prior is published (`nonfinite_estimates`).
//! - The plant gone: [`run`] reports the stale state once (last sequence, age) and waits
//!   for a plant until the idle timeout; SIGINT / SIGTERM end it cleanly (status 0).

use crate::lhmm::{Lhmm, OnlineLhmm, WarmUp};
use shm_types::budget::Budget;
use shm_types::messages::{state_flags, IntentMsg, PlantStateMsg};
use shm_types::rt;
use shm_types::serve::{self, ClockMode, ServeError, Spin, Tick, TickCounts, TickTime};
use shm_types::services::{ChannelError, LoopNode, RecognizerPorts, ServiceNames};
use shm_types::session::SessionGate;
use shm_types::task::{MAX_GESTEMES, MAX_TASK_STATES};
use std::time::Duration;

/// Why the recogniser process could not start.
#[derive(Debug, thiserror::Error)]
pub enum ProcessError {
    /// The model does not fit the loop's messages.
    #[error("model: {0}")]
    Model(String),
    /// A channel could not be opened or used.
    #[error(transparent)]
    Channel(#[from] ChannelError),
}

/// What a call of [`RecognizerLoop::poll`] did (the skeleton's one poll result:
/// `Worked` = an intent published).
pub use shm_types::serve::Polled as Poll;

/// A tool position farther than this from the base (any coordinate, m) is refused as
/// implausible: no arm reaches it, and such values would only feed the front-end overflow.
pub const MAX_TOOL_POSITION_M: f64 = 100.0;

/// What the recogniser has seen and refused.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct RecognizerCounts {
    /// States processed (an intent published for each).
    pub processed: u64,
    /// States skipped because a newer one was already waiting (the recogniser fell behind).
    pub overruns: u64,
    /// States whose tool position was not finite or implausible: not fed to the LHMM (their
    /// intent repeats the previous estimate).
    pub rejected_states: u64,
    /// States dropped (no intent): the same sequence number as the last one.
    pub duplicates: u64,
    /// States dropped (no intent): a smaller sequence number than the last one.
    pub out_of_order: u64,
    /// States dropped (no intent): from an older plant session.
    pub stale_sessions: u64,
    /// Plant sessions seen; each new one reset the LHMM.
    pub sessions: u64,
    /// Estimates that were not finite (the LHMM was reset, the prior published instead).
    pub nonfinite_estimates: u64,
    /// States never seen: lost to the subscriber buffer's overflow (a gap in the sequence
    /// numbers of one session that no superseded state explains).
    pub lost_states: u64,
    /// Ticks whose work — the update, any deferred replay and the warm-up after the send —
    /// went past the per-tick budget (realtime).
    pub budget_overruns: u64,
    /// Ticks whose intent went out after the budget's end (`deadline_met` 0).
    pub deadline_misses: u64,
    /// Ticks that left CUSUM replay work for later ticks (`deferred_symbols` > 0).
    pub deferred_ticks: u64,
    /// Deferred replays that had to be finished at once because a new symbol came first.
    pub forced_replays: u64,
    /// Warm-ups skipped because the tick's budget had no room for one.
    pub warmups_skipped: u64,
}

/// The recogniser's side of the loop.
pub struct RecognizerLoop {
    engine: OnlineLhmm,
    /// Run after every intent: keeps the next symbol step's code and data in cache.
    warm_up: WarmUp,
    ports: RecognizerPorts,
    message: IntentMsg,
    initial: IntentMsg,
    gate: SessionGate,
    last_state: Option<PlantStateMsg>,
    counts: RecognizerCounts,
    /// The per-tick budget (enforced in realtime only: lockstep has no deadline).
    budget: Budget,
    realtime: bool,
    /// All work of the last tick, ns (its intent is out; the next one carries it).
    previous_work_ns: u64,
    /// What the last warm-up cost, ns (it runs only if that much budget is left).
    warm_up_ns: u64,
    /// The newest state fully taken in, and its time.
    evidence: Option<(u64, f64)>,
    /// The state being worked (taken in by the tick's poll), and whether it started a
    /// session, and how many states it superseded.
    current: Option<(PlantStateMsg, bool, u64)>,
    /// The tick's state had a plausible tool position (fed to the LHMM).
    plausible: bool,
    /// The tick's estimate was finite.
    finite: bool,
    clock: ClockMode,
}

impl RecognizerLoop {
    /// Checks the model against the message capacities and opens the ports.
    pub fn new(
        model: &Lhmm,
        node: &LoopNode,
        names: &ServiceNames,
        clock: ClockMode,
    ) -> Result<RecognizerLoop, ProcessError> {
        let k = model.bank.len();
        let s = model.task.as_ref().map_or(0, |t| t.hmm.start().len());
        if s == 0 {
            return Err(ProcessError::Model(
                "the model has no task layer (train it on data with a `state` column)".into(),
            ));
        }
        if s > MAX_TASK_STATES || k > MAX_GESTEMES {
            return Err(ProcessError::Model(format!(
                "{s} task states and {k} gestemes; the intent message holds at most \
                 {MAX_TASK_STATES} and {MAX_GESTEMES}"
            )));
        }
        if model.bank.front.channels != 3 {
            return Err(ProcessError::Model(format!(
                "the model reads {} channels; the loop feeds the tool position (x, y, z)",
                model.bank.front.channels
            )));
        }
        let mut message = IntentMsg {
            state_count: s as u32,
            gesteme_count: k as u32,
            confidence: 1.0,
            ..IntentMsg::default()
        };
        let mut engine = OnlineLhmm::new(model);
        let realtime = !clock.is_lockstep();
        // Realtime: a CUSUM restart's replay is spread over the ticks' budgets.
        engine.set_deferred_replay(realtime);
        let e = engine.estimate();
        message.state_probs[..e.state_probs.len()].copy_from_slice(&e.state_probs);
        message.gesteme_probs[..e.gesteme_probs.len()].copy_from_slice(&e.gesteme_probs);
        message.most_probable = e.state.unwrap_or(0) as u32;
        Ok(RecognizerLoop {
            warm_up: WarmUp::new(model),
            engine,
            // Realtime: not woken by the plant (reads on a timer of its own, off the
            // state → command path).
            ports: match clock {
                ClockMode::Lockstep => RecognizerPorts::open(node, names)?,
                ClockMode::Realtime => RecognizerPorts::open_unwoken(node, names)?,
            },
            message,
            initial: message,
            gate: SessionGate::default(),
            last_state: None,
            counts: RecognizerCounts::default(),
            budget: Budget::default(),
            realtime,
            previous_work_ns: 0,
            warm_up_ns: 0,
            evidence: None,
            current: None,
            plausible: false,
            finite: true,
            clock,
        })
    }

    /// Sets the per-tick budget (default [`Budget::DEFAULT_FRACTION`] of the period).
    pub fn set_budget(&mut self, budget: Budget) {
        self.budget = budget;
    }

    /// Everything counted so far.
    pub fn counters(&self) -> RecognizerCounts {
        let g = self.gate.counts();
        RecognizerCounts {
            duplicates: g.duplicates,
            out_of_order: g.out_of_order,
            stale_sessions: g.stale_sessions,
            sessions: g.sessions,
            ..self.counts
        }
    }

    /// The last state processed, if any.
    pub fn last_state(&self) -> Option<&PlantStateMsg> {
        self.last_state.as_ref()
    }

    /// Back to the start of a stream: the LHMM, the running log-likelihood, the prior as
    /// the estimate (the overrun count is kept).
    fn reset_stream(&mut self) {
        self.engine.reset();
        self.message = self.initial;
        self.evidence = None;
    }

    /// The ports (for waiting on them).
    pub fn ports(&self) -> &RecognizerPorts {
        &self.ports
    }

    /// Waits for the next state: on the plant's wake-up (at most 10 ms), or, without
    /// wake-ups ([`ClockMode::Realtime`]), until half a period after the next state is due
    /// (an eighth of a period once that has passed: the plant is late; 1 ms before the
    /// first state). The sleep is bounded by two periods from now whatever `publish_ns`
    /// says (a driver that leaves it 0, or a clock of its own).
    pub fn wait_for_state(&self) -> Result<(), ChannelError> {
        if let Some(w) = &self.ports.state_wake_ups {
            w.wait(Duration::from_millis(10))?;
            return Ok(());
        }
        let now = rt::monotonic_ns();
        let Some(last) = self
            .last_state
            .as_ref()
            .filter(|s| s.period.is_finite() && s.period > 0.0)
        else {
            rt::sleep_until_ns(now + 1_000_000);
            return Ok(());
        };
        let period_ns = (last.period.clamp(1e-4, 1.0) * 1e9) as u64;
        let due = last.publish_ns.saturating_add(period_ns + period_ns / 2);
        let wake = if due > now {
            due.min(now + 2 * period_ns)
        } else {
            now + period_ns / 8
        };
        rt::sleep_until_ns(wake);
        Ok(())
    }

    /// Does deferred replay work one symbol at a time until it is done or the budget ends.
    fn continue_deferred(&mut self, budget_end: u64) {
        while self.engine.deferred_symbols() > 0 && rt::monotonic_ns() < budget_end {
            self.engine.continue_deferred(1);
        }
    }

    /// One tick ([`serve::tick`]): processes the newest waiting state, if any.
    /// Non-blocking, allocation-free.
    pub fn poll(&mut self) -> Result<Poll, ChannelError> {
        serve::tick(self)
    }

    /// The new estimate into the message (a rejected state or a non-finite estimate keeps
    /// the previous one, or the prior).
    fn take_estimate(&mut self) {
        let e = self.engine.estimate();
        self.finite = e.confidence.is_finite()
            && e.state_probs.iter().all(|p| p.is_finite())
            && e.gesteme_probs.iter().all(|p| p.is_finite());
        if !self.finite {
            // Never a NaN on the channel: start the stream over and publish the prior.
            self.counts.nonfinite_estimates += 1;
            self.reset_stream();
        } else if self.plausible {
            let m = &mut self.message;
            if e.symbols > m.symbols && e.confidence > 0.0 {
                // A new symbol: its c_t joins the running log-likelihood.
                m.log_likelihood += e.confidence.ln();
            }
            m.cusum_statistic = self.engine.bank().cusum().map_or(0.0, |c| c.statistic());
            // Before the first symbol these are the prior's (`OnlineLhmm` holds it).
            m.state_probs[..e.state_probs.len()].copy_from_slice(&e.state_probs);
            m.gesteme_probs[..e.gesteme_probs.len()].copy_from_slice(&e.gesteme_probs);
            m.symbols = e.symbols;
            m.confidence = e.confidence;
            m.gesteme = e.gesteme as u32;
            m.most_probable = e.state.unwrap_or(0) as u32;
            m.cusum_alarm = e.alarm as u32;
        }
    }
}

impl Tick for RecognizerLoop {
    type Counters = RecognizerCounts;

    fn process(&self) -> &'static str {
        "recognizer"
    }

    fn clock(&self) -> ClockMode {
        self.clock
    }

    /// The newest state through the session gate; the states it superseded are overruns.
    fn poll_inputs(&mut self) -> Result<bool, ChannelError> {
        let newest = self.gate.newest(&self.ports.state)?;
        self.counts.overruns += newest.superseded;
        self.current = newest
            .state
            .map(|s| (s, newest.new_session, newest.superseded));
        Ok(self.current.is_some())
    }

    fn budget_ns(&self) -> Option<u64> {
        let period = self.current.as_ref().map_or(0.0, |(s, _, _)| s.period);
        self.realtime.then(|| self.budget.ns(period))
    }

    /// Deferred replay work first, then the sample, then as much of a replay it started
    /// as fits, then the estimate and the evidence it rests on.
    fn work(&mut self, time: &TickTime) -> Result<(), ChannelError> {
        let Some((state, new_session, superseded)) = self.current else {
            return Ok(());
        };
        if new_session {
            self.reset_stream();
        } else if let Some(last) = &self.last_state {
            // Every state between the last processed and this one was either read and
            // superseded, or never read: lost to the buffer's overflow.
            let gap = state.sequence.saturating_sub(last.sequence + 1);
            self.counts.lost_states += gap.saturating_sub(superseded);
        }
        let budget_end = time.budget_end_ns;
        // Deferred work of earlier ticks first, within the budget, one symbol at a time.
        self.continue_deferred(budget_end);
        self.plausible = state
            .tool_position
            .iter()
            .all(|v| v.is_finite() && v.abs() <= MAX_TOOL_POSITION_M);
        let forced_before = self.engine.bank().forced_replays();
        if self.plausible {
            self.engine.push_sample_at(&state.tool_position, state.time);
        } else {
            self.counts.rejected_states += 1;
        }
        self.counts.forced_replays += self.engine.bank().forced_replays() - forced_before;
        // A replay this sample started: as much of it as fits.
        self.continue_deferred(budget_end);
        self.take_estimate();
        let m = &mut self.message;
        m.sequence = state.sequence;
        m.time = state.time;
        m.superseded_states = self.counts.overruns;
        let deferred = self.engine.deferred_symbols();
        if deferred == 0 && self.plausible && self.finite {
            self.evidence = Some((state.sequence, state.time));
        } else if deferred > 0 {
            self.counts.deferred_ticks += 1;
        }
        m.deferred_symbols = deferred as u64;
        let (evidence_sequence, evidence_time) = self.evidence.unwrap_or((u64::MAX, f64::NAN));
        m.evidence_sequence = evidence_sequence;
        m.evidence_age = if evidence_time.is_finite() {
            (state.time - evidence_time).max(0.0)
        } else {
            0.0
        };
        Ok(())
    }

    /// Sends the intent: whether it met the budget, what the tick cost so far, and what
    /// the previous tick cost in all.
    fn publish(&mut self, time: &TickTime) -> Result<Poll, ChannelError> {
        let m = &mut self.message;
        m.previous_work_ns = self.previous_work_ns;
        shm_types::inject::busy_wait();
        let now = rt::monotonic_ns();
        m.deadline_met = (!time.over_budget(now)) as u32;
        if m.deadline_met == 0 {
            self.counts.deadline_misses += 1;
        }
        m.compute_ns = now - time.started_ns;
        m.send_ns = now;
        m.budget_overruns = self.counts.budget_overruns;
        m.lost_states = self.counts.lost_states;
        self.ports.intent.send(m)?;
        Ok(match self.current {
            Some((s, _, _)) if s.flags & state_flags::END_OF_RUN != 0 => Poll::EndOfRun,
            _ => Poll::Worked,
        })
    }

    /// The intent is out: now the warm-up, inside the tick's accounting, when the budget
    /// has room for it (it only keeps the next symbol step fast).
    fn postprocess(&mut self, time: &TickTime) {
        let now = rt::monotonic_ns();
        if now.saturating_add(self.warm_up_ns) <= time.budget_end_ns {
            self.warm_up.run(&self.engine);
            let after = rt::monotonic_ns();
            self.warm_up_ns = after - now;
        } else {
            self.counts.warmups_skipped += 1;
        }
        let end = rt::monotonic_ns();
        self.previous_work_ns = end - time.started_ns;
        if time.over_budget(end) {
            self.counts.budget_overruns += 1;
        }
        self.counts.processed += 1;
        self.last_state = self.current.take().map(|(s, _, _)| s);
    }

    fn wait(&mut self) -> Result<(), ChannelError> {
        self.wait_for_state()
    }

    fn counters(&self) -> RecognizerCounts {
        RecognizerLoop::counters(self)
    }

    fn tick_counts(&self) -> TickCounts {
        let c = RecognizerLoop::counters(self);
        TickCounts {
            worked: c.processed,
            superseded: c.overruns,
            lost: c.lost_states,
            budget_overruns: c.budget_overruns,
            deferred: c.deferred_ticks,
        }
    }
}

/// Runs until the plant's last state, or until no state came for `idle_timeout` (an
/// error).
pub fn run(
    rl: RecognizerLoop,
    idle_timeout: Duration,
    realtime_scheduling: bool,
) -> Result<RecognizerCounts, ServeError> {
    run_with(
        rl,
        idle_timeout,
        Duration::from_millis(50),
        realtime_scheduling,
    )
}

/// The recogniser served: the loop and what its log has said.
struct Served {
    rl: RecognizerLoop,
    idle_timeout: Duration,
    stale_after: Duration,
    stale: bool,
    sessions: u64,
}

/// Runs until the plant's last state, a shutdown request (SIGINT / SIGTERM, see
/// [`shm_types::rt::install_shutdown_handler`]), or until no state came for `idle_timeout`
/// (an error). Reports the plant's state stale (once, after `stale_after` without one) and
/// back on stderr.
pub fn run_with(
    rl: RecognizerLoop,
    idle_timeout: Duration,
    stale_after: Duration,
    realtime_scheduling: bool,
) -> Result<RecognizerCounts, ServeError> {
    if realtime_scheduling {
        if let Some(w) = rt::try_realtime(78).warning("recognizer") {
            eprintln!("{w}");
        }
    }
    if rl.ports().state_wake_ups.is_none() {
        if let Err(rt::OsError { errno, .. }) = rt::precise_timers() {
            eprintln!(
                "recognizer: timer slack not reduced (errno {errno}): reads may come up to \
                 50 µs late"
            );
        }
    }
    let spin = Spin::for_clock(rl.clock);
    let mut served = Served {
        rl,
        idle_timeout,
        stale_after,
        stale: false,
        sessions: 0,
    };
    serve::serve(&mut served, spin)?;
    Ok(served.rl.counters())
}

impl Tick for Served {
    type Counters = RecognizerCounts;
    fn process(&self) -> &'static str {
        "recognizer"
    }
    fn clock(&self) -> ClockMode {
        self.rl.clock
    }
    fn poll_inputs(&mut self) -> Result<bool, ChannelError> {
        self.rl.poll_inputs()
    }
    fn budget_ns(&self) -> Option<u64> {
        self.rl.budget_ns()
    }
    fn work(&mut self, time: &TickTime) -> Result<(), ChannelError> {
        self.rl.work(time)
    }
    fn publish(&mut self, time: &TickTime) -> Result<Poll, ChannelError> {
        self.rl.publish(time)
    }
    fn postprocess(&mut self, time: &TickTime) {
        self.rl.postprocess(time)
    }
    fn wait(&mut self) -> Result<(), ChannelError> {
        self.rl.wait_for_state()
    }
    fn counters(&self) -> RecognizerCounts {
        self.rl.counters()
    }
    fn tick_counts(&self) -> TickCounts {
        self.rl.tick_counts()
    }

    fn report(&mut self, polled: Poll) -> Result<(), ServeError> {
        if polled == Poll::Idle {
            return Ok(());
        }
        let c = self.rl.counters();
        if self.stale || c.sessions != self.sessions {
            let s = self.rl.last_state().expect("processed a state");
            eprintln!(
                "recognizer: plant state {} of session {}{}",
                s.sequence,
                s.session,
                if c.sessions != self.sessions && self.sessions > 0 {
                    " (a new session: LHMM reset)"
                } else {
                    ""
                }
            );
            self.stale = false;
            self.sessions = c.sessions;
        }
        Ok(())
    }

    fn idle(&mut self, idle_ns: u64) -> Result<(), ServeError> {
        let stale_ns = shm_types::session::stale_after_ns(
            self.stale_after,
            self.rl.last_state().map_or(0.0, |s| s.period),
        );
        if !self.stale && idle_ns > stale_ns {
            if let Some(s) = self.rl.last_state() {
                self.stale = true;
                eprintln!(
                    "recognizer: plant state stale: last state {} of session {}, {:.0} ms \
                     ago; waiting for the plant (idle timeout {:?})",
                    s.sequence,
                    s.session,
                    idle_ns as f64 / 1e6,
                    self.idle_timeout
                );
            }
        }
        if idle_ns > self.idle_timeout.as_nanos() as u64 {
            return Err(ServeError::NoInput {
                timeout: self.idle_timeout,
                detail: String::new(),
            });
        }
        Ok(())
    }
}
