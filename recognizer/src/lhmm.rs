//! The layered HMM and its online engine.
//!
//! [`Lhmm`] = a gesteme bank (level 2, with its front-end and restart scheme) and,
//! optionally, a task HMM (level 1). [`OnlineLhmm`] runs the whole chain one sample at a
//! time: encoder → online bank → task filter, allocation-free after construction, so that
//! the recogniser process can call it on every tick.

use crate::bank::{GestemeBank, OnlineBank, RestartMode};
use crate::composed::ComposedFilter;
use crate::features::Encoder;
use crate::task::{OnlineTask, TaskHmm, TaskInput};

/// A trained recogniser: gesteme bank, restart scheme and optional task layer.
#[derive(Debug, Clone, PartialEq)]
pub struct Lhmm {
    /// Level 2: the gesteme models and their front-end.
    pub bank: GestemeBank,
    /// How the online bank restarts.
    pub restart: RestartMode,
    /// Level 1: the task HMM, if trained.
    pub task: Option<TaskHmm>,
}

/// The recogniser's view after the latest sample.
#[derive(Debug, Clone, PartialEq)]
pub struct Estimate {
    /// Observations (symbols) processed since the stream started.
    pub symbols: u64,
    /// The winning gesteme (meaningful once `symbols > 0`).
    pub gesteme: usize,
    /// Normalised gesteme probabilities, K entries.
    pub gesteme_probs: Vec<f64>,
    /// The most probable task state, with a task layer and after the first symbol.
    pub state: Option<usize>,
    /// Per-state probabilities, S entries (empty without a task layer).
    pub state_probs: Vec<f64>,
    /// The task layer's c_t (the unnormalised likelihood of the newest symbol); 1 without
    /// a task layer.
    pub confidence: f64,
    /// log P(o_1…o_t) of the task layer.
    pub task_log_likelihood: f64,
    /// Whether a CUSUM alarm fired during the latest sample.
    pub alarm: bool,
    /// CUSUM restarts so far.
    pub restarts: u64,
    /// Samples ignored as malformed (wrong width or non-finite).
    pub rejected_samples: u64,
}

/// The streaming recogniser. Allocation-free after [`OnlineLhmm::new`].
pub struct OnlineLhmm {
    encoder: Encoder,
    bank: OnlineBank,
    task: Option<OnlineTask>,
    composed: Option<ComposedFilter>,
    obs: Vec<usize>,
    estimate: Estimate,
    channels: usize,
}

impl OnlineLhmm {
    /// An engine at the start of a stream.
    pub fn new(model: &Lhmm) -> OnlineLhmm {
        let k = model.bank.len();
        OnlineLhmm {
            encoder: Encoder::new(&model.bank.front),
            bank: OnlineBank::new(&model.bank, model.restart),
            task: model
                .task
                .as_ref()
                .filter(|t| t.input != TaskInput::Composed)
                .map(OnlineTask::new),
            composed: model
                .task
                .as_ref()
                .filter(|t| t.input == TaskInput::Composed)
                .map(|t| ComposedFilter::new(&model.bank.models, t)),
            obs: vec![0; model.bank.front.dims()],
            estimate: Estimate {
                symbols: 0,
                gesteme: 0,
                gesteme_probs: vec![1.0 / k as f64; k],
                state: None,
                state_probs: model
                    .task
                    .as_ref()
                    .map_or(Vec::new(), |t| t.hmm.start().to_vec()),
                confidence: 1.0,
                task_log_likelihood: 0.0,
                alarm: false,
                restarts: 0,
                rejected_samples: 0,
            },
            channels: model.bank.front.channels,
        }
    }

    /// Back to the start of a stream.
    pub fn reset(&mut self) {
        self.encoder.reset();
        self.bank.reset();
        if let Some(t) = &mut self.task {
            t.reset();
        }
        if let Some(c) = &mut self.composed {
            c.reset();
        }
        self.estimate.symbols = 0;
        self.estimate.state = None;
        self.estimate.alarm = false;
    }

    /// The latest estimate.
    pub fn estimate(&self) -> &Estimate {
        &self.estimate
    }

    /// The online bank (for its detector and counters).
    pub fn bank(&self) -> &OnlineBank {
        &self.bank
    }

    /// Feeds one sample (the front-end's channels, e.g. the tool position); returns how
    /// many symbols it completed (0 while the tool has not moved a resampling step).
    pub fn push_sample(&mut self, sample: &[f64]) -> usize {
        if sample.len() != self.channels || sample.iter().any(|v| !v.is_finite()) {
            self.estimate.rejected_samples += 1;
            return 0;
        }
        self.estimate.alarm = false;
        let mut completed = 0;
        let bank = &mut self.bank;
        let task = &mut self.task;
        let composed = &mut self.composed;
        let est = &mut self.estimate;
        self.encoder.push(sample, &mut self.obs, |obs| {
            let Some(step) = bank.push(obs) else {
                return;
            };
            completed += 1;
            est.symbols += 1;
            est.gesteme = step.winner;
            est.alarm |= step.alarm.is_some();
            est.gesteme_probs.copy_from_slice(bank.probabilities());
            if let Some(task) = task.as_mut() {
                let ts = task.push(step.winner, bank.probabilities());
                est.state = Some(ts.state);
                est.state_probs.copy_from_slice(task.probabilities());
                est.confidence = ts.confidence;
                est.task_log_likelihood = task.log_likelihood();
            }
            if let Some(c) = composed.as_mut() {
                let ts = c.push(obs);
                est.state = Some(ts.state);
                est.state_probs.copy_from_slice(c.probabilities());
                est.confidence = ts.confidence;
                est.task_log_likelihood = c.log_likelihood();
            }
        });
        self.estimate.restarts = self.bank.restarts();
        completed
    }
}
