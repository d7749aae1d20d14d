//! The recogniser process of the closed loop (`recognizer run`).
//!
//! It wakes on each plant state, feeds the tool position to the [`OnlineLhmm`] and
//! publishes the estimate as an [`IntentMsg`] for that state. It never blocks anyone: when
//! it falls behind (several states waiting when it wakes), it processes only the newest and
//! counts the others as *overruns*; the controller meanwhile keeps using the newest intent
//! it has, which ages.
//!
//! [`RecognizerLoop::poll`] is the non-blocking, allocation-free tick body; [`run`] adds the
//! waiting.

use crate::lhmm::{Lhmm, OnlineLhmm};
use shm_types::messages::{state_flags, IntentMsg, PlantStateMsg};
use shm_types::rt;
use shm_types::services::{ChannelError, LoopNode, RecognizerPorts, ServiceNames};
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

/// What a call of [`RecognizerLoop::poll`] did.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Poll {
    /// No new state.
    Idle,
    /// Processed a state and published its intent.
    Published,
    /// Processed the plant's last state.
    EndOfRun,
}

/// The recogniser's side of the loop.
pub struct RecognizerLoop {
    engine: OnlineLhmm,
    ports: RecognizerPorts,
    message: IntentMsg,
    processed: u64,
    overruns: u64,
}

impl RecognizerLoop {
    /// Checks the model against the message capacities and opens the ports.
    pub fn new(
        model: &Lhmm,
        node: &LoopNode,
        names: &ServiceNames,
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
        let message = IntentMsg {
            state_count: s as u32,
            gesteme_count: k as u32,
            confidence: 1.0,
            ..IntentMsg::default()
        };
        Ok(RecognizerLoop {
            engine: OnlineLhmm::new(model),
            ports: RecognizerPorts::open(node, names)?,
            message,
            processed: 0,
            overruns: 0,
        })
    }

    /// The ports (for waiting on them).
    pub fn ports(&self) -> &RecognizerPorts {
        &self.ports
    }

    /// States processed, and states skipped as overruns.
    pub fn counts(&self) -> (u64, u64) {
        (self.processed, self.overruns)
    }

    /// Processes the newest waiting state, if any. Non-blocking, allocation-free.
    pub fn poll(&mut self) -> Result<Poll, ChannelError> {
        let mut newest: Option<PlantStateMsg> = None;
        while let Some(s) = self.ports.state.receive()? {
            if newest.is_some() {
                self.overruns += 1;
            }
            newest = Some(s);
        }
        let Some(state) = newest else {
            return Ok(Poll::Idle);
        };
        let started = rt::monotonic_ns();
        self.engine.push_sample(&state.tool_position);
        let e = self.engine.estimate();
        let m = &mut self.message;
        if e.symbols > m.symbols && e.confidence > 0.0 {
            // A new symbol: its c_t joins the running log-likelihood.
            m.log_likelihood += e.confidence.ln();
        }
        m.cusum_statistic = self.engine.bank().cusum().map_or(0.0, |c| c.statistic());
        m.sequence = state.sequence;
        m.time = state.time;
        m.symbols = e.symbols;
        m.overruns = self.overruns;
        m.confidence = e.confidence;
        m.gesteme = e.gesteme as u32;
        m.most_probable = e.state.unwrap_or(0) as u32;
        m.cusum_alarm = e.alarm as u32;
        m.state_probs[..e.state_probs.len()].copy_from_slice(&e.state_probs);
        m.gesteme_probs[..e.gesteme_probs.len()].copy_from_slice(&e.gesteme_probs);
        let now = rt::monotonic_ns();
        m.compute_ns = now - started;
        m.send_ns = now;
        self.ports.intent.send(m)?;
        self.processed += 1;
        Ok(if state.flags & state_flags::END_OF_RUN != 0 {
            Poll::EndOfRun
        } else {
            Poll::Published
        })
    }
}

/// Runs until the plant's last state, or until no state came for `idle_timeout` (an
/// error). Returns (processed, overruns).
pub fn run(
    mut rl: RecognizerLoop,
    idle_timeout: Duration,
    realtime_scheduling: bool,
) -> Result<(u64, u64), String> {
    if realtime_scheduling {
        if let Some(w) = rt::try_realtime(78).warning("recognizer") {
            eprintln!("{w}");
        }
    }
    let mut last = rt::monotonic_ns();
    loop {
        match rl.poll().map_err(|e| e.to_string())? {
            Poll::EndOfRun => return Ok(rl.counts()),
            Poll::Published => last = rt::monotonic_ns(),
            Poll::Idle => {
                if rt::monotonic_ns() - last > idle_timeout.as_nanos() as u64 {
                    return Err(format!("no plant state for {idle_timeout:?}"));
                }
                rl.ports()
                    .state
                    .wait(Duration::from_millis(100))
                    .map_err(|e| e.to_string())?;
            }
        }
    }
}
