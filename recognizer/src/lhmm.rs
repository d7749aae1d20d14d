//! The layered HMM and its online engine.
//!
//! [`Lhmm`] = a gesteme bank (level 2, with its front-end and restart scheme) and,
//! optionally, a task HMM (level 1). [`OnlineLhmm`] runs the whole chain one sample at a
//! time: encoder → online bank → task filter, allocation-free after construction, so that
//! the recogniser process can call it on every tick.

use crate::bank::argmax;
use crate::bank::{GestemeBank, OnlineBank, RestartMode};
use crate::composed::ComposedFilter;
use crate::features::Encoder;
use crate::rest::RestDetector;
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
    /// The most probable task state, with a task layer (`None` without one). Before the
    /// first symbol it is the task prior's (the trained order's first sub-task): the
    /// filter's belief with no evidence yet, which is what it holds then.
    pub state: Option<usize>,
    /// Per-state probabilities, S entries (empty without a task layer); with composed
    /// inference's free-motion state they sum to 1 − `free_motion`.
    pub state_probs: Vec<f64>,
    /// P(free motion): none of the sub-tasks explains the motion (0 without that state;
    /// see [`crate::composed`]).
    pub free_motion: f64,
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
    /// A symbol whose bank replay is deferred: its task-layer step waits for the replay.
    deferred: bool,
    /// The rest cue, if used ([`OnlineLhmm::push_sample_at`]).
    rest: Option<RestDetector>,
    /// The task prior π (empty without a task layer): the estimate before the first symbol.
    prior: Vec<f64>,
    /// Whether this stream's first position was offered to [`ComposedFilter::join`].
    join_offered: bool,
}

impl OnlineLhmm {
    /// An engine at the start of a stream.
    pub fn new(model: &Lhmm) -> OnlineLhmm {
        let k = model.bank.len();
        let prior = model
            .task
            .as_ref()
            .map_or(Vec::new(), |t| t.hmm.start().to_vec());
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
                state: (!prior.is_empty()).then(|| argmax(&prior)),
                state_probs: prior.clone(),
                free_motion: 0.0,
                confidence: 1.0,
                task_log_likelihood: 0.0,
                alarm: false,
                restarts: 0,
                rejected_samples: 0,
            },
            channels: model.bank.front.channels,
            deferred: false,
            rest: model
                .task
                .as_ref()
                .filter(|t| t.input == TaskInput::Composed)
                .and_then(|t| t.rest)
                .map(RestDetector::new),
            prior,
            join_offered: false,
        }
    }

    /// [`OnlineLhmm::push_sample`] for a sample taken at `time` s (the plant's clock); with
    /// the model's rest cue (composed inference), a rest found in the positions hands each
    /// sub-task's end on to the next ([`ComposedFilter::rest`]). Returns the symbols
    /// completed. Allocation-free.
    pub fn push_sample_at(&mut self, sample: &[f64], time: f64) -> usize {
        let completed = self.push_sample(sample);
        if let (Some(detector), Some(c)) = (self.rest.as_mut(), self.composed.as_mut()) {
            if sample.len() == self.channels
                && detector.push(sample, time)
                && c.rest(detector.cue(), sample)
            {
                let est = &mut self.estimate;
                est.state_probs.copy_from_slice(c.probabilities());
                est.state = Some(argmax(c.probabilities()));
                est.free_motion = c.free_motion();
            }
        }
        completed
    }

    /// Back to the start of a stream.
    pub fn reset(&mut self) {
        self.join_offered = false;
        self.encoder.reset();
        self.bank.reset();
        if let Some(t) = &mut self.task {
            t.reset();
        }
        if let Some(c) = &mut self.composed {
            c.reset();
        }
        let est = &mut self.estimate;
        est.symbols = 0;
        // No evidence: the prior again (as at the start of a stream).
        est.state = (!self.prior.is_empty()).then(|| argmax(&self.prior));
        est.state_probs.copy_from_slice(&self.prior);
        est.free_motion = 0.0;
        let k = est.gesteme_probs.len();
        est.gesteme_probs.fill(1.0 / k as f64);
        est.gesteme = 0;
        est.confidence = 1.0;
        est.task_log_likelihood = 0.0;
        est.alarm = false;
        self.deferred = false;
        if let Some(r) = &mut self.rest {
            r.reset();
        }
    }

    /// Spread CUSUM restart replays over later calls of [`OnlineLhmm::continue_deferred`]
    /// (see [`OnlineBank::set_deferred_replay`]); the estimates are the same, later. Off by
    /// default (lockstep: everything within the sample).
    pub fn set_deferred_replay(&mut self, deferred: bool) {
        self.bank.set_deferred_replay(deferred);
    }

    /// Buffered symbols still to replay (deferred work); the estimate does not include the
    /// symbol that raised the alarm until they are done.
    pub fn deferred_symbols(&self) -> usize {
        self.bank.replay_pending()
    }

    /// Does up to `max_symbols` of the deferred replay; when it is done, the task layer
    /// takes in the symbol that waited for it. Returns whether nothing is left deferred.
    /// Allocation-free.
    pub fn continue_deferred(&mut self, max_symbols: usize) -> bool {
        if !self.deferred {
            return true;
        }
        self.bank.replay(max_symbols);
        if self.bank.replay_pending() > 0 {
            return false;
        }
        self.deferred = false;
        let winner = self.bank.winner();
        Self::take_in(&self.bank, &mut self.task, &mut self.estimate, winner);
        true
    }

    /// The bank's step `winner` reaches the estimate and the task layer.
    fn take_in(
        bank: &OnlineBank,
        task: &mut Option<OnlineTask>,
        est: &mut Estimate,
        winner: usize,
    ) {
        est.gesteme = winner;
        est.gesteme_probs.copy_from_slice(bank.probabilities());
        if let Some(task) = task.as_mut() {
            let ts = task.push(winner, bank.probabilities());
            est.state = Some(ts.state);
            est.state_probs.copy_from_slice(task.probabilities());
            est.confidence = ts.confidence;
            est.task_log_likelihood = task.log_likelihood();
        }
    }

    /// Reads every cache line of the model and filter state a symbol step reads (the
    /// bank, the task filter or the composed filter); the sum is for
    /// `std::hint::black_box` ([`WarmUp`]).
    pub fn touch(&self) -> f64 {
        self.bank.touch()
            + self.task.as_ref().map_or(0.0, OnlineTask::touch)
            + self.composed.as_ref().map_or(0.0, ComposedFilter::touch)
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
        if !self.join_offered {
            // The stream's first position: far from the task's start, the filter joins
            // the task in its middle (composed inference with the place cue).
            self.join_offered = true;
            if let Some(c) = self.composed.as_mut() {
                // (`join` itself refuses once a symbol has been filtered.)
                if c.join(sample) {
                    let est = &mut self.estimate;
                    est.state_probs.copy_from_slice(c.probabilities());
                    est.state = Some(argmax(c.probabilities()));
                }
            }
        }
        let mut completed = 0;
        let bank = &mut self.bank;
        let task = &mut self.task;
        let composed = &mut self.composed;
        let est = &mut self.estimate;
        let deferred = &mut self.deferred;
        self.encoder.push(sample, &mut self.obs, |obs| {
            if *deferred {
                // A new symbol before the deferred replay finished: finish it first (the
                // bank does), then the waiting symbol, in order.
                bank.finish_replay();
                *deferred = false;
                let winner = bank.winner();
                Self::take_in(bank, task, est, winner);
            }
            let Some(step) = bank.push(obs) else {
                return;
            };
            completed += 1;
            est.symbols += 1;
            est.alarm |= step.alarm.is_some();
            if step.deferred {
                *deferred = true;
            } else {
                Self::take_in(bank, task, est, step.winner);
            }
            if let Some(c) = composed.as_mut() {
                // The symbol ends at this sample: where the tool is now (the place cue).
                c.locate(sample);
                let ts = c.push(obs);
                est.state = Some(ts.state);
                est.state_probs.copy_from_slice(c.probabilities());
                est.free_motion = c.free_motion();
                est.confidence = ts.confidence;
                est.task_log_likelihood = c.log_likelihood();
            }
        });
        self.estimate.restarts = self.bank.restarts();
        completed
    }
}

/// Keeps an engine's next symbol step fast when symbols are rare.
///
/// Online, a symbol completes only every few hundred samples (a 5 mm chord at 1.6 cm/s
/// and 1 kHz: every 300), and by then the step's code and the model have left the
/// caches: on the development VM (2 vCPUs) a symbol step after 0.9 ms asleep took
/// 23–30 µs instead of 1–2 µs hot. Run after each sample, off the measured path, a warm-up
/// feeds one point of a small circle to an engine of its own over the same model (a
/// symbol step or two: the code), and reads every cache line of the real engine's model
/// and state ([`OnlineLhmm::touch`]: the data). With it, the step after 0.9 ms asleep
/// took 6.0 µs (median; at most 9.5 µs) against 23 µs without
/// (`cargo run --release -p recognizer --example cold_step`); the warm-up itself costs
/// about one hot symbol step. Allocation-free.
pub struct WarmUp {
    engine: OnlineLhmm,
    step: u64,
    /// The circle's radius: a chord of 1.5 resampling steps, so each point completes one
    /// symbol (rarely two).
    radius: f64,
}

impl WarmUp {
    /// Points of the circle.
    const POINTS: u64 = 16;
    /// The warm-up engine starts over this often, so that its running sums stay small.
    const RESTART_EVERY: u64 = 4096;

    /// A warm-up for engines of `model`.
    pub fn new(model: &Lhmm) -> WarmUp {
        let chord = 2.0 * (std::f64::consts::PI / WarmUp::POINTS as f64).sin();
        WarmUp {
            engine: OnlineLhmm::new(model),
            step: 0,
            radius: model
                .bank
                .front
                .resample_step
                .map_or(0.02, |step| 1.5 * step / chord),
        }
    }

    /// Symbols the warm-up engine has completed since it last started over.
    pub fn symbols(&self) -> u64 {
        self.engine.estimate().symbols
    }

    /// One warm-up after a sample of `real`.
    pub fn run(&mut self, real: &OnlineLhmm) {
        let angle =
            (self.step % WarmUp::POINTS) as f64 * std::f64::consts::TAU / WarmUp::POINTS as f64;
        self.step += 1;
        if self.step.is_multiple_of(WarmUp::RESTART_EVERY) {
            self.engine.reset();
        }
        let mut point = [0.0; 3];
        point[0] = self.radius * angle.cos();
        point[1] = self.radius * angle.sin();
        let channels = self.engine.channels;
        self.engine.push_sample(&point[..channels.min(3)]);
        std::hint::black_box(real.touch());
    }
}
