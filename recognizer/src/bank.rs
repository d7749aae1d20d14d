//! The gesteme bank (level 2 of the LHMM): one HMM per gesteme over one front-end.
//!
//! Offline, a symbol sequence is classified by the largest log-likelihood — of its symbols
//! and, when the bank has a [`GestemeLength`] per gesteme, of its length. Online, every
//! new symbol updates all K models in O(K·N²) with no allocation ([`OnlineBank`]). Models
//! must be restarted when one gesteme ends and the next begins; two schemes are offered
//! ([`RestartMode`]):
//!
//! - **CUSUM** (the paper's): a [`Cusum`] detector watches the best model's ln c_t; on an
//!   alarm every model restarts at the estimated change time k* and the symbols buffered
//!   since then are replayed (a bounded ring buffer);
//! - **starter/reset** (Li & Okamura, paper eq. 1): every model gets a non-emitting starter
//!   state whose mass is the mean of all models' mass in their last (resetting) state, so
//!   a model can begin at any time without an explicit restart.

use crate::cusum::{Alarm, Cusum, CusumConfig};
use crate::features::FrontEnd;
use crate::hmm::{ln_floor, FitOptions, Hmm, HmmError, Topology, IMPOSSIBLE_STEP_LOG_LIKELIHOOD};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

/// How the online bank restarts its models.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "mode", rename_all = "snake_case")]
pub enum RestartMode {
    /// Never: the models run from the start of the stream.
    None,
    /// The paper's CUSUM-RLS test on the best model's log-likelihood derivative.
    Cusum {
        /// Detector settings.
        #[serde(flatten)]
        config: CusumConfig,
        /// Symbols kept for the replay after an alarm.
        buffer: usize,
    },
    /// Li & Okamura's starter and resetting states (eq. 1).
    StarterReset,
}

impl Default for RestartMode {
    fn default() -> Self {
        RestartMode::Cusum {
            config: CusumConfig::default(),
            buffer: 32,
        }
    }
}

/// How a gesteme model starts before Baum-Welch.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "snake_case")]
pub enum Init {
    /// Left-right, uniform segmentation of the training sequences (flat start).
    Segmental,
    /// Seeded random parameters of the chosen topology.
    Random,
}

/// Settings for training a bank.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BankConfig {
    /// States per gesteme model.
    pub states: usize,
    /// Topology (random init; segmental init is always left-right with this jump).
    pub topology: Topology,
    /// Initialisation.
    pub init: Init,
    /// Baum-Welch settings.
    pub fit: FitOptions,
    /// Extra random restarts of Baum-Welch (best likelihood kept).
    pub restarts: usize,
    /// Seed of every random choice.
    pub seed: u64,
    /// OD direction symbols only: after training, spread each state's emission
    /// probabilities over neighbouring directions with a von Mises kernel of this angular
    /// width σ (radians), `None` = off. A model trained on a handful of runs has seen each
    /// state emit only some of the directions it plausibly emits; the emission floor spreads
    /// the rest evenly over all directions, the kernel over the *nearby* ones (see
    /// [`smooth_direction_emissions`]).
    pub emission_kernel: Option<f64>,
    /// Fit a [`GestemeLength`] per gesteme, scored by [`GestemeBank::classify`].
    pub length_model: bool,
    /// When set, each gesteme model gets its own state count, this share of its shortest
    /// training example's length in observations (rounded, within
    /// [`LENGTH_STATES_MIN`]…[`LENGTH_STATES_MAX`]), instead of [`states`](Self::states).
    ///
    /// Why: in a single-step left-right model (`max_jump` 1) every state is visited, so
    /// the state count is the gesteme's minimum duration. One count for every gesteme is a
    /// loose minimum for a long one and too long for a short one; inside a task, a model
    /// that knows how long its gesteme lasts lets the filter hand over to the next
    /// sub-task on time where the two look alike at first (a line running tangentially
    /// into an arc). Only for features resampled in space, where an example's length is
    /// its path length, not its speed.
    pub length_states: Option<f64>,
}

/// Fewest states [`BankConfig::length_states`] gives a gesteme model.
pub const LENGTH_STATES_MIN: usize = 2;
/// Most states [`BankConfig::length_states`] gives a gesteme model: keeps the online cost
/// of a long gesteme bounded (a 0.5 m line at 5 mm steps would otherwise ask for 100).
pub const LENGTH_STATES_MAX: usize = 64;

impl BankConfig {
    /// The states of a gesteme model whose shortest training example is `shortest`
    /// observations long.
    pub fn states_for(&self, shortest: usize) -> usize {
        match self.length_states {
            Some(share) => ((share * shortest as f64).round() as usize)
                .clamp(LENGTH_STATES_MIN, LENGTH_STATES_MAX),
            None => self.states,
        }
    }
}

impl Default for BankConfig {
    fn default() -> Self {
        BankConfig {
            states: 4,
            topology: Topology::LeftRight { max_jump: 2 },
            init: Init::Segmental,
            fit: FitOptions {
                iterations: 40,
                tolerance: 1e-3,
                emission_floor: 1e-3,
                ..FitOptions::default()
            },
            restarts: 0,
            seed: 0,
            emission_kernel: None,
            length_model: false,
            length_states: None,
        }
    }
}

/// How long one gesteme is, in observations: a normal distribution, scored beside the
/// symbols when a whole sequence is classified.
///
/// Why: direction symbols at a fixed spatial step say which way the hand went, not how
/// far, and a left-right HMM's self-loops give any length almost the same likelihood; two
/// lines in nearby directions or two arcs that differ in sweep are told apart mostly by
/// their length. log P(O, T | g) ≈ log P(O | λ_g) + log N(T; μ_g, σ_g²).
///
/// The spread is shared by all gestemes as a *relative* one (σ_g = c·μ_g, plus one
/// observation for the quantisation of T), pooled over every gesteme with two or more
/// runs, so one run per gesteme still gets a spread: [`LENGTH_PRIOR_SPREAD`] when no
/// gesteme has two runs.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GestemeLength {
    /// Mean length of the training runs, in observations.
    pub mean: f64,
    /// Standard deviation, in observations.
    pub sd: f64,
}

/// The relative length spread when no gesteme has two training runs to measure it.
pub const LENGTH_PRIOR_SPREAD: f64 = 0.1;

impl GestemeLength {
    /// Fits one length per gesteme from the lengths of its runs (`runs[k]`, in
    /// observations; every gesteme needs one run or more).
    pub fn fit(runs: &[Vec<usize>]) -> Vec<GestemeLength> {
        let means: Vec<f64> = runs
            .iter()
            .map(|r| r.iter().sum::<usize>() as f64 / r.len().max(1) as f64)
            .collect();
        let (mut squares, mut dof) = (0.0, 0usize);
        for (r, &m) in runs.iter().zip(&means) {
            if r.len() >= 2 && m > 0.0 {
                squares += r.iter().map(|&x| ((x as f64 - m) / m).powi(2)).sum::<f64>();
                dof += r.len() - 1;
            }
        }
        let spread = if dof > 0 {
            (squares / dof as f64).sqrt()
        } else {
            LENGTH_PRIOR_SPREAD
        };
        means
            .iter()
            .map(|&mean| GestemeLength {
                mean,
                sd: ((spread * mean).powi(2) + 1.0).sqrt(),
            })
            .collect()
    }

    /// log N(t; μ, σ²).
    pub fn log_likelihood(&self, t: usize) -> f64 {
        let z = (t as f64 - self.mean) / self.sd;
        -0.5 * z * z - self.sd.ln() - 0.5 * (std::f64::consts::TAU).ln()
    }

    /// Finite, positive mean and spread.
    pub fn check(&self) -> Result<(), String> {
        if self.mean.is_finite() && self.sd.is_finite() && self.mean > 0.0 && self.sd > 0.0 {
            Ok(())
        } else {
            Err(format!(
                "length: mean {} and sd {} must be finite and positive",
                self.mean, self.sd
            ))
        }
    }
}

/// Spreads the emission rows of `model` (one OD dimension over the unit-direction
/// `centres`) with a von Mises kernel of angular width `sigma`: the mass of symbol a goes
/// to every symbol b in proportion to exp((cos∠(a, b) − 1)/σ²), each row of the kernel
/// normalised. Rows stay distributions. `None` when the model or the centres do not fit.
pub fn smooth_direction_emissions(model: &Hmm, centres: &[Vec<f64>], sigma: f64) -> Option<Hmm> {
    let m = centres.len();
    if model.dims() != 1 || model.symbols()[0] != m || !(sigma.is_finite() && sigma > 0.0) {
        return None;
    }
    let unit: Vec<Vec<f64>> = centres
        .iter()
        .map(|c| {
            let n = c.iter().map(|v| v * v).sum::<f64>().sqrt().max(1e-12);
            c.iter().map(|v| v / n).collect()
        })
        .collect();
    let mut kernel = vec![0.0; m * m];
    for a in 0..m {
        for b in 0..m {
            let cos: f64 = unit[a].iter().zip(&unit[b]).map(|(x, y)| x * y).sum();
            kernel[a * m + b] = ((cos.clamp(-1.0, 1.0) - 1.0) / (sigma * sigma)).exp();
        }
        let z: f64 = kernel[a * m..(a + 1) * m].iter().sum();
        kernel[a * m..(a + 1) * m].iter_mut().for_each(|k| *k /= z);
    }
    let rows: Vec<Vec<f64>> = model
        .emit_rows(0)
        .iter()
        .map(|row| {
            let mut out = vec![0.0; m];
            for (a, &p) in row.iter().enumerate() {
                for b in 0..m {
                    out[b] += p * kernel[a * m + b];
                }
            }
            let z: f64 = out.iter().sum();
            out.iter().map(|v| v / z).collect()
        })
        .collect();
    Hmm::new(model.start().to_vec(), model.trans_rows(), vec![rows]).ok()
}

/// Why a bank could not be trained.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum BankError {
    /// A gesteme has no training observation.
    #[error("gesteme {0:?} has no training observation")]
    NoExamples(String),
    /// Fewer than two gestemes (nothing to tell apart) or labels and examples disagree.
    #[error("{0}")]
    Structure(String),
    /// The HMM refused the data.
    #[error("gesteme {label:?}: {source}")]
    Hmm {
        /// Which gesteme.
        label: String,
        /// Why.
        source: HmmError,
    },
}

/// K gesteme models over one front-end.
#[derive(Debug, Clone, PartialEq)]
pub struct GestemeBank {
    /// The front-end that makes the symbols.
    pub front: FrontEnd,
    /// Gesteme names, one per model.
    pub labels: Vec<String>,
    /// The models, in label order.
    pub models: Vec<Hmm>,
    /// Each gesteme's length, in label order (`None`: symbols alone decide).
    pub lengths: Option<Vec<GestemeLength>>,
}

/// Offline classification of one sequence.
#[derive(Debug, Clone, PartialEq)]
pub struct Classification {
    /// Index of the winning gesteme.
    pub best: usize,
    /// log P(O | λ_k) per gesteme, plus log N(T; μ_k, σ_k²) of the length T when the
    /// bank has lengths.
    pub log_likelihoods: Vec<f64>,
}

impl GestemeBank {
    /// Trains one model per label from its example symbol sequences (`examples[k]` are
    /// gesteme k's). `progress(k, K)` is called before each model.
    pub fn train(
        front: FrontEnd,
        labels: Vec<String>,
        examples: &[Vec<&[usize]>],
        config: &BankConfig,
        mut progress: impl FnMut(usize, usize),
    ) -> Result<GestemeBank, BankError> {
        if labels.len() != examples.len() || labels.is_empty() {
            return Err(BankError::Structure(format!(
                "{} labels but {} example sets",
                labels.len(),
                examples.len()
            )));
        }
        let symbols = front.symbols();
        let dims = symbols.len();
        let mut rng = ChaCha8Rng::seed_from_u64(config.seed);
        let mut models = Vec::with_capacity(labels.len());
        let mut runs = Vec::with_capacity(labels.len());
        for (k, (label, seqs)) in labels.iter().zip(examples).enumerate() {
            progress(k, labels.len());
            let seqs: Vec<&[usize]> = seqs.iter().copied().filter(|s| s.len() >= dims).collect();
            if seqs.is_empty() {
                return Err(BankError::NoExamples(label.clone()));
            }
            let lengths: Vec<usize> = seqs.iter().map(|s| s.len() / dims).collect();
            let states = config.states_for(lengths.iter().copied().min().unwrap_or(1));
            runs.push(lengths);
            let wrap = |source| BankError::Hmm {
                label: label.clone(),
                source,
            };
            let initial = match config.init {
                Init::Segmental => {
                    let jump = match config.topology {
                        Topology::LeftRight { max_jump } => max_jump,
                        Topology::Ergodic => 1,
                    };
                    Some(Hmm::segmental(states, &symbols, jump, &seqs, 0.5).map_err(wrap)?)
                }
                Init::Random => None,
            };
            let extra = if initial.is_some() {
                config.restarts
            } else {
                config.restarts.max(1)
            };
            let (model, _) = crate::hmm::fit_with_restarts(
                initial,
                states,
                &symbols,
                config.topology,
                &seqs,
                &config.fit,
                extra,
                &mut rng,
            )
            .map_err(wrap)?;
            let model = match (&front.quantiser, front.features, config.emission_kernel) {
                (
                    crate::features::Quantiser::Centres { centres },
                    crate::features::Features::Direction,
                    Some(sigma),
                ) => smooth_direction_emissions(&model, centres, sigma).unwrap_or(model),
                _ => model,
            };
            models.push(model);
        }
        progress(labels.len(), labels.len());
        let lengths = config.length_model.then(|| GestemeLength::fit(&runs));
        Ok(GestemeBank {
            front,
            labels,
            models,
            lengths,
        })
    }

    /// Number of gestemes K.
    pub fn len(&self) -> usize {
        self.models.len()
    }

    /// Whether the bank has no model.
    pub fn is_empty(&self) -> bool {
        self.models.is_empty()
    }

    /// Classifies a whole symbol sequence (it must be in range: see [`Hmm::check_sequence`]).
    pub fn classify(&self, symbols: &[usize]) -> Classification {
        let t = symbols.len() / self.front.dims().max(1);
        let log_likelihoods: Vec<f64> = self
            .models
            .iter()
            .enumerate()
            .map(|(k, m)| {
                let length = self
                    .lengths
                    .as_ref()
                    .and_then(|l| l.get(k))
                    .map_or(0.0, |l| l.log_likelihood(t));
                m.log_likelihood(symbols) + length
            })
            .collect();
        let best = argmax(&log_likelihoods);
        Classification {
            best,
            log_likelihoods,
        }
    }

    /// Index of the gesteme called `name`.
    pub fn label_index(&self, name: &str) -> Option<usize> {
        self.labels.iter().position(|l| l == name)
    }
}

/// Index of the largest entry (the first on ties).
pub fn argmax(v: &[f64]) -> usize {
    let mut best = 0;
    for (i, &x) in v.iter().enumerate() {
        if x > v[best] {
            best = i;
        }
    }
    best
}

/// What one online symbol did.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BankStep {
    /// Index of the symbol in the stream (0-based).
    pub t: u64,
    /// The winning gesteme after this symbol.
    pub winner: usize,
    /// ln c_t of the winner at this symbol (the CUSUM input before filtering).
    pub winner_log_c: f64,
    /// A CUSUM alarm raised at this symbol (the bank has already restarted and replayed,
    /// unless `deferred`).
    pub alarm: Option<Alarm>,
    /// The alarm's replay is deferred ([`OnlineBank::set_deferred_replay`]): the models
    /// restarted but the buffered symbols wait for [`OnlineBank::replay`]; `winner` and the
    /// probabilities are meaningful only once it is done.
    pub deferred: bool,
}

/// The online bank: all K models updated per symbol, with restarts. Allocation-free after
/// [`OnlineBank::new`].
#[derive(Debug, Clone)]
pub struct OnlineBank {
    models: Vec<Hmm>,
    symbols: Vec<usize>,
    dims: usize,
    stride: usize,
    mode: RestartMode,
    /// α̂ per model, K × stride.
    alpha: Vec<f64>,
    scratch: Vec<f64>,
    /// log-likelihood per model since the last restart (CUSUM / none), or the log of the
    /// model's total forward mass (starter/reset).
    log_likelihood: Vec<f64>,
    /// ln c of each model at the last symbol.
    step_log_c: Vec<f64>,
    /// Normalised gesteme probabilities (softmax of the log-likelihoods).
    probs: Vec<f64>,
    first: bool,
    t: u64,
    cusum: Option<Cusum>,
    /// Ring buffer of the last `capacity` observations, `dims` symbols each.
    ring: Vec<usize>,
    ring_capacity: usize,
    ring_len: usize,
    ring_head: usize,
    /// Starter/reset: log of the starter state's mass σ.
    starter_log_mass: f64,
    restarts: u64,
    rejected: u64,
    last_alarm: Option<Alarm>,
    /// Spread a restart's replay over later calls of [`OnlineBank::replay`].
    defer_replay: bool,
    /// Buffered symbols of the running restart still to replay.
    replay_left: usize,
    /// The symbol index of the alarm whose replay is running.
    replay_now: u64,
    /// Replays finished at once because a new symbol came before they were done.
    forced_replays: u64,
}

impl OnlineBank {
    /// Reads every cache line of what a symbol step reads (the models, α̂, the
    /// likelihoods); the sum is for `std::hint::black_box` (see [`Hmm::touch`]).
    pub fn touch(&self) -> f64 {
        crate::hmm::touch_all(
            &self.models,
            &[
                &self.alpha,
                &self.scratch,
                &self.log_likelihood,
                &self.step_log_c,
                &self.probs,
            ],
        )
    }

    /// An online bank over the models of `bank`.
    pub fn new(bank: &GestemeBank, mode: RestartMode) -> OnlineBank {
        let k = bank.models.len();
        let stride = bank.models.iter().map(Hmm::n_states).max().unwrap_or(1);
        let dims = bank.front.dims();
        let ring_capacity = match mode {
            RestartMode::Cusum { buffer, .. } => buffer.max(1),
            _ => 1,
        };
        let mut online = OnlineBank {
            models: bank.models.clone(),
            symbols: bank.front.symbols(),
            dims,
            stride,
            mode,
            alpha: vec![0.0; k * stride],
            scratch: vec![0.0; 2 * stride],
            log_likelihood: vec![0.0; k],
            step_log_c: vec![0.0; k],
            probs: vec![1.0 / k as f64; k],
            first: true,
            t: 0,
            cusum: match mode {
                RestartMode::Cusum { config, .. } => Some(Cusum::new(config)),
                _ => None,
            },
            ring: vec![0; ring_capacity * dims],
            ring_capacity,
            ring_len: 0,
            ring_head: 0,
            starter_log_mass: 0.0,
            restarts: 0,
            rejected: 0,
            last_alarm: None,
            defer_replay: false,
            replay_left: 0,
            replay_now: 0,
            forced_replays: 0,
        };
        online.reset();
        online
    }

    /// Starts a new stream: every model at its start, the detector at rest.
    pub fn reset(&mut self) {
        self.first = true;
        self.t = 0;
        self.ring_len = 0;
        self.ring_head = 0;
        self.last_alarm = None;
        self.replay_left = 0;
        self.log_likelihood.iter_mut().for_each(|v| *v = 0.0);
        self.probs
            .iter_mut()
            .for_each(|p| *p = 1.0 / self.models.len() as f64);
        if let Some(c) = &mut self.cusum {
            c.restart(0);
        }
        if self.mode == RestartMode::StarterReset {
            // All mass in the starter state, none in the models yet.
            self.starter_log_mass = 0.0;
            self.alpha.iter_mut().for_each(|a| *a = 0.0);
            self.log_likelihood
                .iter_mut()
                .for_each(|v| *v = f64::NEG_INFINITY);
        }
    }

    /// Number of gestemes K.
    pub fn len(&self) -> usize {
        self.models.len()
    }
    /// Whether there is no model.
    pub fn is_empty(&self) -> bool {
        self.models.is_empty()
    }
    /// Normalised gesteme probabilities after the last symbol.
    pub fn probabilities(&self) -> &[f64] {
        &self.probs
    }
    /// Per-model log-likelihood since the last restart.
    pub fn log_likelihoods(&self) -> &[f64] {
        &self.log_likelihood
    }
    /// Restarts so far.
    pub fn restarts(&self) -> u64 {
        self.restarts
    }
    /// Observations refused because a symbol was out of range.
    pub fn rejected(&self) -> u64 {
        self.rejected
    }
    /// The detector, in CUSUM mode.
    pub fn cusum(&self) -> Option<&Cusum> {
        self.cusum.as_ref()
    }
    /// The most recent alarm.
    pub fn last_alarm(&self) -> Option<Alarm> {
        self.last_alarm
    }

    /// Whether a CUSUM restart replays its buffered symbols at once (the default, and what
    /// lockstep runs use: deterministic) or step by step in later calls of
    /// [`OnlineBank::replay`], so that a process with a per-tick budget spreads the burst
    /// over ticks. The results are the same either way; only when they are ready differs.
    pub fn set_deferred_replay(&mut self, deferred: bool) {
        self.defer_replay = deferred;
    }

    /// Buffered symbols of a deferred replay still to process.
    pub fn replay_pending(&self) -> usize {
        self.replay_left
    }

    /// Replays finished at once because a new symbol came first.
    pub fn forced_replays(&self) -> u64 {
        self.forced_replays
    }

    /// Finishes a deferred replay at once (a new symbol came first); counted in
    /// [`OnlineBank::forced_replays`].
    pub fn finish_replay(&mut self) {
        if self.replay_left > 0 {
            self.forced_replays += 1;
            self.replay(usize::MAX);
        }
    }

    /// The model with the largest log-likelihood now.
    pub fn winner(&self) -> usize {
        argmax(&self.log_likelihood)
    }

    /// Replays up to `max_symbols` buffered symbols of a deferred restart (K forward steps
    /// each); returns how many it did. When the last is done the probabilities are updated.
    /// Allocation-free.
    pub fn replay(&mut self, max_symbols: usize) -> usize {
        let n = self.replay_left.min(max_symbols);
        for _ in 0..n {
            self.replay_one();
        }
        if n > 0 && self.replay_left == 0 {
            self.update_probabilities();
        }
        n
    }

    /// Feeds one observation (`dims` symbols). Returns `None`, and counts a rejection, if
    /// a symbol is out of range or the width is wrong.
    pub fn push(&mut self, obs: &[usize]) -> Option<BankStep> {
        if obs.len() != self.dims || obs.iter().zip(&self.symbols).any(|(&o, &m)| o >= m) {
            self.rejected += 1;
            return None;
        }
        // The replay must be done before a newer symbol is taken in.
        self.finish_replay();
        let t = self.t;
        self.t += 1;
        let mut alarm = None;
        match self.mode {
            RestartMode::StarterReset => self.step_starter_reset(obs),
            RestartMode::None => self.step_plain(obs),
            RestartMode::Cusum { .. } => {
                self.remember(obs);
                self.step_plain(obs);
                let w = argmax(&self.log_likelihood);
                let det = self.cusum.as_mut().expect("cusum mode has a detector");
                if let Some(a) = det.update(t, self.step_log_c[w]) {
                    self.begin_restart(a.change_time, t);
                    if !self.defer_replay {
                        self.replay(usize::MAX);
                    }
                    self.last_alarm = Some(a);
                    alarm = Some(a);
                }
            }
        }
        let deferred = self.replay_left > 0;
        let winner = argmax(&self.log_likelihood);
        if !deferred {
            self.update_probabilities();
        }
        Some(BankStep {
            t,
            winner,
            winner_log_c: self.step_log_c[winner],
            alarm,
            deferred,
        })
    }

    fn step_plain(&mut self, obs: &[usize]) {
        let s = self.stride;
        for (k, model) in self.models.iter().enumerate() {
            let alpha = &mut self.alpha[k * s..k * s + model.n_states()];
            let lc = model.forward_step(self.first, alpha, obs, &mut self.scratch);
            self.step_log_c[k] = lc;
            self.log_likelihood[k] += lc;
        }
        self.first = false;
    }

    /// Li & Okamura: emitting states get the starter's mass through π, then the starter
    /// takes the mean mass of the models' last states (eq. 1). Everything in log scale per
    /// model so that no model underflows.
    fn step_starter_reset(&mut self, obs: &[usize]) {
        let s = self.stride;
        let sigma = self.starter_log_mass;
        for (k, model) in self.models.iter().enumerate() {
            let n = model.n_states();
            let ell = self.log_likelihood[k];
            let r = if ell > sigma { ell } else { sigma };
            let (w_start, w_model) = if r.is_finite() {
                ((sigma - r).exp(), (ell - r).exp())
            } else {
                (1.0, 0.0)
            };
            let (emission, predicted) = self.scratch[..2 * n].split_at_mut(n);
            model.emission_probs(obs, emission);
            let alpha = &mut self.alpha[k * s..k * s + n];
            let trans = model.trans();
            for (j, p) in predicted.iter_mut().enumerate() {
                *p = w_start * model.start()[j];
            }
            if w_model > 0.0 {
                for i in 0..n {
                    let a = alpha[i] * w_model;
                    if a != 0.0 {
                        for j in 0..n {
                            predicted[j] += a * trans[i * n + j];
                        }
                    }
                }
            }
            let mut c = 0.0;
            for j in 0..n {
                alpha[j] = predicted[j] * emission[j];
                c += alpha[j];
            }
            let before = self.log_likelihood[k];
            if c > 1e-300 && c.is_finite() {
                alpha.iter_mut().for_each(|a| *a /= c);
                self.log_likelihood[k] = r + c.ln();
            } else {
                let psum: f64 = predicted.iter().sum();
                for j in 0..n {
                    alpha[j] = if psum > 0.0 {
                        predicted[j] / psum
                    } else {
                        1.0 / n as f64
                    };
                }
                self.log_likelihood[k] = r + ln_floor(psum) + IMPOSSIBLE_STEP_LOG_LIKELIHOOD;
            }
            self.step_log_c[k] = if before.is_finite() {
                self.log_likelihood[k] - before
            } else {
                0.0
            };
        }
        // σ_t = ln( (1/K) Σ_m α_{t,m}(N) ), by log-sum-exp over the models.
        let kf = self.models.len() as f64;
        let mut top = f64::NEG_INFINITY;
        for (k, model) in self.models.iter().enumerate() {
            let last = self.alpha[k * s + model.n_states() - 1];
            if last > 0.0 {
                top = top.max(self.log_likelihood[k] + last.ln());
            }
        }
        self.starter_log_mass = if top.is_finite() {
            let mut acc = 0.0;
            for (k, model) in self.models.iter().enumerate() {
                let last = self.alpha[k * s + model.n_states() - 1];
                if last > 0.0 {
                    acc += (self.log_likelihood[k] + last.ln() - top).exp();
                }
            }
            top + (acc / kf).ln()
        } else {
            f64::NEG_INFINITY
        };
        self.first = false;
    }

    fn remember(&mut self, obs: &[usize]) {
        let d = self.dims;
        self.ring[self.ring_head * d..(self.ring_head + 1) * d].copy_from_slice(obs);
        self.ring_head = (self.ring_head + 1) % self.ring_capacity;
        self.ring_len = (self.ring_len + 1).min(self.ring_capacity);
    }

    /// Restarts every model after symbol `change`; the buffered symbols change+1 ..= now
    /// (as many as the ring holds) are then replayed by [`OnlineBank::replay`].
    fn begin_restart(&mut self, change: u64, now: u64) {
        self.restarts += 1;
        self.first = true;
        self.log_likelihood.iter_mut().for_each(|v| *v = 0.0);
        let wanted = (now - change) as usize;
        self.replay_left = wanted.min(self.ring_len);
        self.replay_now = now;
        let det = self.cusum.as_mut().expect("cusum mode");
        det.restart(change + 1);
    }

    /// Replays the oldest buffered symbol still to replay.
    fn replay_one(&mut self) {
        let d = self.dims;
        let s = self.stride;
        // The entry `back` symbols before the newest one.
        let back = self.replay_left - 1;
        let idx = (self.ring_head + self.ring_capacity - 1 - back) % self.ring_capacity;
        for (k, model) in self.models.iter().enumerate() {
            let alpha = &mut self.alpha[k * s..k * s + model.n_states()];
            let obs = &self.ring[idx * d..(idx + 1) * d];
            let lc = model.forward_step(self.first, alpha, obs, &mut self.scratch);
            self.step_log_c[k] = lc;
            self.log_likelihood[k] += lc;
        }
        self.first = false;
        let w = argmax(&self.log_likelihood);
        let det = self.cusum.as_mut().expect("cusum mode");
        // The detector relearns its mean on the replayed symbols; an alarm during the
        // replay is impossible within min_segment and otherwise ignored.
        let _ = det.update(self.replay_now - back as u64, self.step_log_c[w]);
        self.replay_left -= 1;
    }

    fn update_probabilities(&mut self) {
        let top = self
            .log_likelihood
            .iter()
            .copied()
            .fold(f64::NEG_INFINITY, f64::max);
        if !top.is_finite() {
            let u = 1.0 / self.probs.len() as f64;
            self.probs.iter_mut().for_each(|p| *p = u);
            return;
        }
        let mut sum = 0.0;
        for (p, &l) in self.probs.iter_mut().zip(&self.log_likelihood) {
            *p = (l - top).exp();
            sum += *p;
        }
        self.probs.iter_mut().for_each(|p| *p /= sum);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_direction_kernel_spreads_emissions_to_neighbouring_directions_only() {
        // Eight directions round the circle; a state that emitted only direction 0.
        let centres: Vec<Vec<f64>> = (0..8)
            .map(|k| {
                let a = k as f64 * std::f64::consts::FRAC_PI_4;
                vec![a.cos(), a.sin(), 0.0]
            })
            .collect();
        let mut row = vec![0.0; 8];
        row[0] = 1.0;
        let model = Hmm::new(vec![1.0], vec![vec![1.0]], vec![vec![row]]).unwrap();
        let smoothed = smooth_direction_emissions(&model, &centres, 0.4).unwrap();
        let out = &smoothed.emit_rows(0)[0];
        assert!((out.iter().sum::<f64>() - 1.0).abs() < 1e-12);
        // Most stays, the 45° neighbours get the same share, the opposite almost nothing.
        assert!(out[0] > 0.5, "{out:?}");
        assert!((out[1] - out[7]).abs() < 1e-12 && out[1] > 0.05, "{out:?}");
        assert!(out[4] < 1e-3 && out[4] < out[2], "{out:?}");
        // A very narrow kernel changes nothing; mismatched inputs are refused.
        let same = smooth_direction_emissions(&model, &centres, 1e-3).unwrap();
        assert!((same.emit_rows(0)[0][0] - 1.0).abs() < 1e-9);
        assert!(smooth_direction_emissions(&model, &centres[..4], 0.4).is_none());
        assert!(smooth_direction_emissions(&model, &centres, f64::NAN).is_none());
        assert_eq!(smoothed.trans_rows(), model.trans_rows());
    }

    /// A one-channel front-end whose symbols are the sample values 0..m.
    fn alphabet(m: usize) -> FrontEnd {
        FrontEnd {
            kind: crate::features::Kind::Od,
            features: crate::features::Features::Raw,
            channels: 1,
            resample_step: None,
            quantiser: crate::features::Quantiser::Centres {
                centres: (0..m).map(|k| vec![k as f64]).collect(),
            },
        }
    }

    #[test]
    fn length_states_give_each_gesteme_its_shortest_examples_length() {
        let run =
            |len: usize| -> Vec<usize> { (0..len).map(|t| usize::from(t % 7 == 0)).collect() };
        let short: Vec<Vec<usize>> = [21, 19, 20].iter().map(|&l| run(l)).collect();
        let long: Vec<Vec<usize>> = [41, 40, 43].iter().map(|&l| run(l)).collect();
        let examples = vec![
            short.iter().map(Vec::as_slice).collect::<Vec<_>>(),
            long.iter().map(Vec::as_slice).collect::<Vec<_>>(),
        ];
        let states = |length_states: Option<f64>| -> Vec<usize> {
            let config = BankConfig {
                states: 5,
                topology: Topology::LeftRight { max_jump: 1 },
                length_states,
                ..BankConfig::default()
            };
            let labels = vec!["short".to_string(), "long".to_string()];
            GestemeBank::train(alphabet(2), labels, &examples, &config, |_, _| {})
                .unwrap()
                .models
                .iter()
                .map(Hmm::n_states)
                .collect()
        };
        assert_eq!(states(None), [5, 5]);
        assert_eq!(states(Some(1.0)), [19, 40]);
        assert_eq!(states(Some(0.5)), [10, 20]);
        // Bounded both ways.
        assert_eq!(states(Some(0.01)), [LENGTH_STATES_MIN, LENGTH_STATES_MIN]);
        assert_eq!(states(Some(2.0)), [38, LENGTH_STATES_MAX]);
    }

    #[test]
    fn a_short_gesteme_is_told_from_a_long_one_like_it_by_its_length() {
        // Two "lines" in the same direction: the same symbol, mostly, for 20 or for 40
        // steps, with a stray symbol now and then.
        let run = |len: usize, shift: usize| -> Vec<usize> {
            (0..len)
                .map(|t| usize::from((t + shift) % 9 == 0))
                .collect()
        };
        let short: Vec<Vec<usize>> = [19, 20, 21, 20, 22]
            .iter()
            .enumerate()
            .map(|(i, &l)| run(l, i))
            .collect();
        let long: Vec<Vec<usize>> = [39, 40, 41, 42, 38]
            .iter()
            .enumerate()
            .map(|(i, &l)| run(l, i))
            .collect();
        let examples = vec![
            short.iter().map(Vec::as_slice).collect::<Vec<_>>(),
            long.iter().map(Vec::as_slice).collect::<Vec<_>>(),
        ];
        let labels = vec!["short".to_string(), "long".to_string()];
        let config = BankConfig {
            states: 3,
            fit: FitOptions {
                emission_floor: 0.03,
                ..BankConfig::default().fit
            },
            ..BankConfig::default()
        };
        let with = GestemeBank::train(
            alphabet(2),
            labels.clone(),
            &examples,
            &BankConfig {
                length_model: true,
                ..config
            },
            |_, _| {},
        )
        .unwrap();
        let without =
            GestemeBank::train(alphabet(2), labels, &examples, &config, |_, _| {}).unwrap();
        assert!(without.lengths.is_none());
        let lengths = with.lengths.as_ref().unwrap();
        assert!((lengths[0].mean - 20.4).abs() < 1e-9 && (lengths[1].mean - 40.0).abs() < 1e-9);
        let test_short = run(20, 3);
        let test_long = run(40, 3);
        // Symbols alone hardly tell them apart (a left-right model's self-loops give any
        // length almost the same likelihood); the length decides, by a wide margin.
        let margin = |bank: &GestemeBank, run: &[usize], truth: usize| {
            let l = bank.classify(run).log_likelihoods;
            l[truth] - l[1 - truth]
        };
        assert!(
            margin(&without, &test_short, 0).abs() < 0.1,
            "the case this guards"
        );
        assert!(
            margin(&without, &test_long, 1).abs() < 0.1,
            "the case this guards"
        );
        assert!(margin(&with, &test_short, 0) > 10.0);
        assert!(margin(&with, &test_long, 1) > 10.0);
        // The score is the symbols' log-likelihood plus the length's.
        let c = with.classify(&test_short);
        let expected = with.models[0].log_likelihood(&test_short) + lengths[0].log_likelihood(20);
        assert!((c.log_likelihoods[0] - expected).abs() < 1e-9);
    }

    #[test]
    fn the_length_spread_is_pooled_relative_and_has_a_prior_for_single_runs() {
        // Relative deviations ±10 % (two runs each): pooled relative spread
        // sqrt((0.01 + 0.01) · 2 / 2) = 0.1414…, so σ = sqrt((0.1414·μ)² + 1).
        let fitted = GestemeLength::fit(&[vec![18, 22], vec![36, 44]]);
        let c = (0.02f64).sqrt();
        assert!((fitted[0].sd - ((c * 20.0).powi(2) + 1.0).sqrt()).abs() < 1e-9);
        assert!((fitted[1].sd - ((c * 40.0).powi(2) + 1.0).sqrt()).abs() < 1e-9);
        // One run per gesteme: nothing to measure, the prior spread.
        let single = GestemeLength::fit(&[vec![20], vec![40]]);
        let prior = ((LENGTH_PRIOR_SPREAD * 40.0).powi(2) + 1.0).sqrt();
        assert!((single[1].sd - prior).abs() < 1e-9);
        // A normal density: its peak at the mean, symmetric about it.
        let l = fitted[0];
        let peak = -l.sd.ln() - 0.5 * std::f64::consts::TAU.ln();
        assert!((l.log_likelihood(20) - peak).abs() < 1e-12);
        assert!((l.log_likelihood(17) - l.log_likelihood(23)).abs() < 1e-12);
        assert!(GestemeLength {
            mean: 3.0,
            sd: f64::NAN
        }
        .check()
        .is_err());
        assert!(GestemeLength { mean: 0.0, sd: 1.0 }.check().is_err());
        assert!(l.check().is_ok());
    }
}
