//! The gesteme bank (level 2 of the LHMM): one HMM per gesteme over one front-end.
//!
//! Offline, a symbol sequence is classified by the largest log-likelihood. Online, every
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
}

/// Offline classification of one sequence.
#[derive(Debug, Clone, PartialEq)]
pub struct Classification {
    /// Index of the winning gesteme.
    pub best: usize,
    /// log P(O | λ_k) per gesteme.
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
        for (k, (label, seqs)) in labels.iter().zip(examples).enumerate() {
            progress(k, labels.len());
            let seqs: Vec<&[usize]> = seqs.iter().copied().filter(|s| s.len() >= dims).collect();
            if seqs.is_empty() {
                return Err(BankError::NoExamples(label.clone()));
            }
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
                    Some(Hmm::segmental(config.states, &symbols, jump, &seqs, 0.5).map_err(wrap)?)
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
                config.states,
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
        Ok(GestemeBank {
            front,
            labels,
            models,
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
        let log_likelihoods: Vec<f64> = self
            .models
            .iter()
            .map(|m| m.log_likelihood(symbols))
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
}
