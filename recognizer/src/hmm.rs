//! Discrete hidden Markov models λ = (π, A, B) with one or several independent emission
//! dimensions.
//!
//! A model has N states and D ≥ 1 emission dimensions; dimension d has M_d symbols and its
//! own emission matrix B_d (N × M_d). An observation is one symbol per dimension and
//! P(o | i) = Π_d B_d[i][o_d]. D = 1 is the classic discrete HMM (the paper's OD front-end);
//! D > 1 is the paper's multi-dimensional MD HMM. One implementation serves both.
//!
//! A sequence of T observations is a flat slice of T·D symbols (observation-major).
//!
//! Numerics follow Rabiner: the forward variables are normalised every step, the
//! normaliser c_t = P(o_t | o_1…o_{t−1}) is kept, and log P(O | λ) = Σ_t ln c_t. An
//! observation the model cannot produce (c_t = 0) does not poison the recursion with NaN: it
//! costs [`IMPOSSIBLE_STEP_LOG_LIKELIHOOD`] and the state estimate carries on from the
//! prediction. Viterbi works in log space with the same floor for zero factors.

use rand::Rng;
use serde::{Deserialize, Serialize};

/// What one observation that the model gives probability zero costs in log-likelihood.
///
/// ln(1e−300) ≈ −690.8: far below anything a possible observation costs, so a sequence
/// with k impossible symbols always scores below one with k − 1, yet finite.
pub const IMPOSSIBLE_STEP_LOG_LIKELIHOOD: f64 = -690.775_527_898_213_7;

/// Below this a step likelihood counts as zero (keeps denormals out of the recursion).
const ZERO_LIKELIHOOD: f64 = 1e-300;

/// Tolerance for a stochastic row when a model is built or loaded.
pub const STOCHASTIC_TOLERANCE: f64 = 1e-6;

/// ln x for x > 0, else the impossible-step floor.
#[inline]
pub fn ln_floor(x: f64) -> f64 {
    if x > ZERO_LIKELIHOOD {
        x.ln()
    } else {
        IMPOSSIBLE_STEP_LOG_LIKELIHOOD
    }
}

/// Why a model or an observation sequence was refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum HmmError {
    /// A vector or matrix has the wrong size.
    #[error("{what}: expected {expected} entries, found {found}")]
    Shape {
        /// Which part of the model.
        what: String,
        /// Size the model needs.
        expected: usize,
        /// Size given.
        found: usize,
    },
    /// An entry is negative, NaN or infinite.
    #[error("{what}: entry {index} is {value}, not a finite probability ≥ 0")]
    BadEntry {
        /// Which row.
        what: String,
        /// Index in the row.
        index: usize,
        /// The value.
        value: f64,
    },
    /// A row does not sum to one.
    #[error("{what} sums to {sum}, not 1 (tolerance {STOCHASTIC_TOLERANCE})")]
    NotStochastic {
        /// Which row.
        what: String,
        /// Its sum.
        sum: f64,
    },
    /// The model has no states or a dimension has no symbols.
    #[error("a model needs at least one state and one symbol per dimension")]
    Empty,
    /// A symbol is not below the number of symbols of its dimension.
    #[error("sequence {sequence}, step {step}, dimension {dim}: symbol {symbol} is out of range (the model has {symbols} symbols)")]
    SymbolOutOfRange {
        /// Index of the sequence.
        sequence: usize,
        /// Index of the observation.
        step: usize,
        /// Emission dimension.
        dim: usize,
        /// The symbol.
        symbol: usize,
        /// Symbols of that dimension.
        symbols: usize,
    },
    /// A sequence's length is not a multiple of the number of dimensions.
    #[error(
        "sequence {sequence}: {len} symbols do not make whole observations of {dims} dimensions"
    )]
    RaggedSequence {
        /// Index of the sequence.
        sequence: usize,
        /// Number of symbols.
        len: usize,
        /// Dimensions per observation.
        dims: usize,
    },
    /// Training was given no sequence with at least one observation.
    #[error("no training sequence has an observation")]
    NoTrainingData,
}

/// A discrete HMM, possibly multi-dimensional. Fields are public for reading; build with
/// [`Hmm::new`] so that the invariants are checked.
#[derive(Debug, Clone, PartialEq)]
pub struct Hmm {
    /// Number of states N.
    n: usize,
    /// π, N entries.
    start: Vec<f64>,
    /// A, N × N row-major: trans[i·N + j] = P(j at t+1 | i at t).
    trans: Vec<f64>,
    /// One emission table per dimension.
    emit: Vec<EmissionTable>,
    /// Aᵀ (column j of A contiguous): the forward step's dot products read it.
    trans_t: Vec<f64>,
    /// Bᵀ of the first dimension, M × N: the N emission probabilities of a symbol lie
    /// next to each other.
    emit0_t: Vec<f64>,
}

/// One emission dimension: B_d, N × M row-major.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EmissionTable {
    /// Number of symbols M_d.
    pub symbols: usize,
    /// P(symbol k | state i) at [i·M + k].
    pub probs: Vec<f64>,
}

/// How the states may follow each other, for random initialisation.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Topology {
    /// Every state may follow every state.
    Ergodic,
    /// State i may go to i … i + `max_jump`; the chain starts in state 0.
    LeftRight {
        /// Largest forward jump.
        max_jump: usize,
    },
}

/// Which parameters Baum-Welch may change.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ParamMask {
    /// Train π.
    pub start: bool,
    /// Train A.
    pub trans: bool,
    /// Train every B_d.
    pub emit: bool,
}

impl ParamMask {
    /// Everything trainable.
    pub const ALL: ParamMask = ParamMask {
        start: true,
        trans: true,
        emit: true,
    };
}

/// Baum-Welch settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FitOptions {
    /// Most re-estimation steps.
    pub iterations: usize,
    /// Stop when the total log-likelihood improves by less than this (0 = run all).
    pub tolerance: f64,
    /// After each step raise emission entries below this and renormalise (0 = off).
    pub emission_floor: f64,
    /// What may change.
    pub mask: ParamMask,
}

impl Default for FitOptions {
    fn default() -> Self {
        FitOptions {
            iterations: 100,
            tolerance: 1e-4,
            emission_floor: 0.0,
            mask: ParamMask::ALL,
        }
    }
}

/// What a Baum-Welch run did.
#[derive(Debug, Clone, PartialEq)]
pub struct FitReport {
    /// Total log-likelihood of the training set before each re-estimation step (as
    /// hmmlearn's monitor reports it).
    pub log_likelihood_history: Vec<f64>,
    /// Total log-likelihood of the training set under the final model.
    pub final_log_likelihood: f64,
    /// Whether the tolerance stopped it before the iteration cap.
    pub converged: bool,
}

/// The forward pass of one sequence.
#[derive(Debug, Clone, PartialEq)]
pub struct Forward {
    /// Normalised forward variables α̂_t(i), T × N.
    pub alpha: Vec<f64>,
    /// ln c_t per step (floored for impossible observations).
    pub log_c: Vec<f64>,
}

impl Forward {
    /// log P(O | λ).
    pub fn log_likelihood(&self) -> f64 {
        self.log_c.iter().sum()
    }
}

fn check_row(what: &str, row: &[f64], expected: usize) -> Result<(), HmmError> {
    if row.len() != expected {
        return Err(HmmError::Shape {
            what: what.to_string(),
            expected,
            found: row.len(),
        });
    }
    for (index, &value) in row.iter().enumerate() {
        if !value.is_finite() || value < 0.0 {
            return Err(HmmError::BadEntry {
                what: what.to_string(),
                index,
                value,
            });
        }
    }
    let sum: f64 = row.iter().sum();
    if (sum - 1.0).abs() > STOCHASTIC_TOLERANCE {
        return Err(HmmError::NotStochastic {
            what: what.to_string(),
            sum,
        });
    }
    Ok(())
}

/// Scales a non-negative row to sum 1; a zero row becomes uniform.
fn normalise(row: &mut [f64]) {
    let sum: f64 = row.iter().sum();
    if sum > 0.0 {
        row.iter_mut().for_each(|v| *v /= sum);
    } else {
        let u = 1.0 / row.len() as f64;
        row.iter_mut().for_each(|v| *v = u);
    }
}

impl Hmm {
    fn assemble(n: usize, start: Vec<f64>, trans: Vec<f64>, emit: Vec<EmissionTable>) -> Hmm {
        let mut hmm = Hmm {
            n,
            start,
            trans,
            emit,
            trans_t: Vec::new(),
            emit0_t: Vec::new(),
        };
        hmm.refresh_caches();
        hmm
    }

    /// Rebuilds the transposed copies after A or B changed.
    fn refresh_caches(&mut self) {
        let n = self.n;
        self.trans_t = (0..n * n)
            .map(|k| self.trans[(k % n) * n + k / n])
            .collect();
        let b = &self.emit[0];
        let m = b.symbols;
        self.emit0_t = (0..m * n).map(|k| b.probs[(k % n) * m + k / n]).collect();
    }

    /// Builds a model from π (N), A (N rows of N) and one B (N rows of M_d) per dimension;
    /// every row must be a probability distribution within [`STOCHASTIC_TOLERANCE`].
    pub fn new(
        start: Vec<f64>,
        trans: Vec<Vec<f64>>,
        emit: Vec<Vec<Vec<f64>>>,
    ) -> Result<Hmm, HmmError> {
        let n = start.len();
        if n == 0 || emit.is_empty() {
            return Err(HmmError::Empty);
        }
        check_row("start", &start, n)?;
        if trans.len() != n {
            return Err(HmmError::Shape {
                what: "trans (rows)".into(),
                expected: n,
                found: trans.len(),
            });
        }
        for (i, row) in trans.iter().enumerate() {
            check_row(&format!("trans row {i}"), row, n)?;
        }
        let mut tables = Vec::with_capacity(emit.len());
        for (d, b) in emit.iter().enumerate() {
            if b.len() != n {
                return Err(HmmError::Shape {
                    what: format!("emit dimension {d} (rows)"),
                    expected: n,
                    found: b.len(),
                });
            }
            let m = b[0].len();
            if m == 0 {
                return Err(HmmError::Empty);
            }
            for (i, row) in b.iter().enumerate() {
                let what = if emit.len() == 1 {
                    format!("emit row {i}")
                } else {
                    format!("emit dimension {d} row {i}")
                };
                check_row(&what, row, m)?;
            }
            tables.push(EmissionTable {
                symbols: m,
                probs: b.iter().flatten().copied().collect(),
            });
        }
        // Kept exactly as given (rows are within tolerance of 1), so that a model written
        // and read back is bit-identical.
        Ok(Hmm::assemble(
            n,
            start,
            trans.into_iter().flatten().collect(),
            tables,
        ))
    }

    /// A random model with the given topology (seeded by `rng`): every allowed entry drawn
    /// uniformly from [0.1, 1) and the rows normalised.
    pub fn random<R: Rng>(n: usize, symbols: &[usize], topology: Topology, rng: &mut R) -> Hmm {
        assert!(n > 0 && !symbols.is_empty() && symbols.iter().all(|&m| m > 0));
        let allowed = |i: usize, j: usize| match topology {
            Topology::Ergodic => true,
            Topology::LeftRight { max_jump } => j >= i && j - i <= max_jump,
        };
        let mut start: Vec<f64> = match topology {
            Topology::Ergodic => (0..n).map(|_| rng.random_range(0.1..1.0)).collect(),
            Topology::LeftRight { .. } => (0..n).map(|i| if i == 0 { 1.0 } else { 0.0 }).collect(),
        };
        normalise(&mut start);
        let mut trans = vec![0.0; n * n];
        for i in 0..n {
            for j in 0..n {
                if allowed(i, j) {
                    trans[i * n + j] = rng.random_range(0.1..1.0);
                }
            }
            normalise(&mut trans[i * n..(i + 1) * n]);
        }
        let emit = symbols
            .iter()
            .map(|&m| {
                let mut probs: Vec<f64> = (0..n * m).map(|_| rng.random_range(0.1..1.0)).collect();
                for row in probs.chunks_mut(m) {
                    normalise(row);
                }
                EmissionTable { symbols: m, probs }
            })
            .collect();
        Hmm::assemble(n, start, trans, emit)
    }

    /// A left-right model initialised by uniform segmentation: each training sequence is cut
    /// into N equal parts, state i's emissions are the symbol counts of part i (plus
    /// `smoothing` per symbol), and the self-transition matches the mean part length.
    ///
    /// This flat start puts every state on one stretch of the gesteme, which Baum-Welch then
    /// refines; it is far less sensitive to the seed than a random start.
    pub fn segmental(
        n: usize,
        symbols: &[usize],
        max_jump: usize,
        sequences: &[&[usize]],
        smoothing: f64,
    ) -> Result<Hmm, HmmError> {
        let dims = symbols.len();
        let mut counts: Vec<Vec<f64>> = symbols.iter().map(|&m| vec![smoothing; n * m]).collect();
        let mut total_steps = 0usize;
        let mut used = 0usize;
        for (s, seq) in sequences.iter().enumerate() {
            check_shape(s, seq, symbols)?;
            let t_len = seq.len() / dims;
            if t_len == 0 {
                continue;
            }
            used += 1;
            total_steps += t_len;
            for t in 0..t_len {
                let state = (t * n / t_len).min(n - 1);
                for d in 0..dims {
                    counts[d][state * symbols[d] + seq[t * dims + d]] += 1.0;
                }
            }
        }
        if used == 0 {
            return Err(HmmError::NoTrainingData);
        }
        let mean_part = (total_steps as f64 / used as f64 / n as f64).max(1.0);
        let stay = 1.0 - 1.0 / mean_part;
        let mut trans = vec![0.0; n * n];
        for i in 0..n {
            let row = &mut trans[i * n..(i + 1) * n];
            let jumps = max_jump.max(1).min(n - 1 - i);
            if jumps == 0 {
                row[i] = 1.0;
                continue;
            }
            row[i] = stay.max(0.05);
            let leave = 1.0 - row[i];
            // Most of the leaving mass goes to the next state; longer jumps share a tenth.
            let (next, further) = if jumps == 1 {
                (leave, 0.0)
            } else {
                (0.9 * leave, 0.1 * leave / (jumps - 1) as f64)
            };
            row[i + 1] = next;
            for k in 2..=jumps {
                row[i + k] = further;
            }
        }
        let mut start = vec![0.0; n];
        start[0] = 1.0;
        let emit = symbols
            .iter()
            .zip(counts)
            .map(|(&m, mut probs)| {
                for row in probs.chunks_mut(m) {
                    normalise(row);
                }
                EmissionTable { symbols: m, probs }
            })
            .collect();
        Ok(Hmm::assemble(n, start, trans, emit))
    }

    /// Reads one value of every cache line of the parameters (π, A, Aᵀ, every B and Bᵀ)
    /// and returns their sum, to be passed to `std::hint::black_box`: see
    /// [`crate::lhmm::OnlineLhmm::push_sample`] for why.
    pub fn touch(&self) -> f64 {
        let mut sum = 0.0;
        for v in [&self.start, &self.trans, &self.trans_t, &self.emit0_t] {
            sum += touch_lines(v);
        }
        for e in &self.emit {
            sum += touch_lines(&e.probs);
        }
        sum
    }

    /// Number of states N.
    pub fn n_states(&self) -> usize {
        self.n
    }
    /// Number of emission dimensions D.
    pub fn dims(&self) -> usize {
        self.emit.len()
    }
    /// Symbols per dimension.
    pub fn symbols(&self) -> Vec<usize> {
        self.emit.iter().map(|t| t.symbols).collect()
    }
    /// π.
    pub fn start(&self) -> &[f64] {
        &self.start
    }
    /// A, row-major N × N.
    pub fn trans(&self) -> &[f64] {
        &self.trans
    }
    /// The emission tables.
    pub fn emission(&self) -> &[EmissionTable] {
        &self.emit
    }
    /// A as rows.
    pub fn trans_rows(&self) -> Vec<Vec<f64>> {
        self.trans.chunks(self.n).map(<[f64]>::to_vec).collect()
    }
    /// B_d as rows.
    pub fn emit_rows(&self, d: usize) -> Vec<Vec<f64>> {
        let t = &self.emit[d];
        t.probs.chunks(t.symbols).map(<[f64]>::to_vec).collect()
    }

    /// Replaces π, keeping the rest (the row must be stochastic).
    pub fn set_start(&mut self, start: Vec<f64>) -> Result<(), HmmError> {
        check_row("start", &start, self.n)?;
        self.start = start;
        normalise(&mut self.start);
        Ok(())
    }

    /// P(o | i) for every state i, written into `out` (N entries). `obs` holds one symbol
    /// per dimension and must be in range (see [`Hmm::check_sequence`]).
    #[inline]
    pub fn emission_probs(&self, obs: &[usize], out: &mut [f64]) {
        let n = self.n;
        if self.emit.len() == 1 {
            out[..n].copy_from_slice(&self.emit0_t[obs[0] * n..(obs[0] + 1) * n]);
            return;
        }
        let first = &self.emit[0];
        let k0 = obs[0];
        for (i, o) in out.iter_mut().enumerate().take(n) {
            *o = first.probs[i * first.symbols + k0];
        }
        for (table, &k) in self.emit.iter().zip(obs).skip(1) {
            for (i, o) in out.iter_mut().enumerate().take(n) {
                *o *= table.probs[i * table.symbols + k];
            }
        }
    }

    /// Whether `seq` (sequence number `index`, for the error) is made of whole observations
    /// with every symbol in range.
    pub fn check_sequence(&self, index: usize, seq: &[usize]) -> Result<(), HmmError> {
        check_shape(index, seq, &self.symbols())
    }

    /// One step of the normalised forward recursion. `alpha` holds α̂_{t−1} (ignored when
    /// `first`), `scratch` at least 2·N entries; on return `alpha` holds α̂_t and the result
    /// is ln c_t. Allocation-free: the online engine calls this for every symbol.
    #[inline]
    pub fn forward_step(
        &self,
        first: bool,
        alpha: &mut [f64],
        obs: &[usize],
        scratch: &mut [f64],
    ) -> f64 {
        let n = self.n;
        let (emission, predicted) = scratch[..2 * n].split_at_mut(n);
        self.emission_probs(obs, emission);
        self.forward_step_with(first, alpha, emission, predicted)
    }

    /// The forward step with the emission likelihoods b_i(o_t) given (N entries) — for a
    /// soft observation, b_i = Σ_k B[i][k]·P(k). `predicted` is scratch of N entries.
    #[inline]
    pub fn forward_step_with(
        &self,
        first: bool,
        alpha: &mut [f64],
        emission: &[f64],
        predicted: &mut [f64],
    ) -> f64 {
        let c = self.forward_step_scale(first, alpha, emission, predicted);
        if c > 0.0 {
            c.ln()
        } else {
            IMPOSSIBLE_STEP_LOG_LIKELIHOOD
        }
    }

    /// The forward step returning c_t itself (0 for an impossible observation, after which
    /// α̂ carries on from the prediction).
    #[inline]
    fn forward_step_scale(
        &self,
        first: bool,
        alpha: &mut [f64],
        emission: &[f64],
        predicted: &mut [f64],
    ) -> f64 {
        let n = self.n;
        // Fixed sizes let the compiler unroll and vectorise the N×N product; the models of
        // this project have a handful of states.
        let sum = match n {
            2 => self.predict_fixed::<2>(first, alpha, emission, predicted),
            3 => self.predict_fixed::<3>(first, alpha, emission, predicted),
            4 => self.predict_fixed::<4>(first, alpha, emission, predicted),
            5 => self.predict_fixed::<5>(first, alpha, emission, predicted),
            6 => self.predict_fixed::<6>(first, alpha, emission, predicted),
            8 => self.predict_fixed::<8>(first, alpha, emission, predicted),
            10 => self.predict_fixed::<10>(first, alpha, emission, predicted),
            _ => {
                if first {
                    predicted[..n].copy_from_slice(&self.start);
                } else {
                    for (j, p) in predicted[..n].iter_mut().enumerate() {
                        let col = &self.trans_t[j * n..(j + 1) * n];
                        *p = col.iter().zip(&alpha[..n]).map(|(a, b)| a * b).sum();
                    }
                }
                let mut sum = 0.0;
                for j in 0..n {
                    alpha[j] = predicted[j] * emission[j];
                    sum += alpha[j];
                }
                sum
            }
        };
        if sum > ZERO_LIKELIHOOD && sum.is_finite() {
            let inv = 1.0 / sum;
            alpha[..n].iter_mut().for_each(|a| *a *= inv);
            sum
        } else {
            // Impossible observation: the state estimate carries on from the prediction.
            alpha[..n].copy_from_slice(&predicted[..n]);
            normalise(&mut alpha[..n]);
            0.0
        }
    }

    /// α_j ← b_j · Σ_i α_i a_ij (or b_j π_j at the start) for N = `N`; returns Σ_j α_j.
    /// `predicted` receives the prediction (needed if the observation is impossible).
    #[inline(always)]
    fn predict_fixed<const N: usize>(
        &self,
        first: bool,
        alpha: &mut [f64],
        emission: &[f64],
        predicted: &mut [f64],
    ) -> f64 {
        let a: &mut [f64; N] = (&mut alpha[..N]).try_into().expect("N states");
        let b: &[f64; N] = emission[..N].try_into().expect("N states");
        let p: &mut [f64; N] = (&mut predicted[..N]).try_into().expect("N states");
        if first {
            p.copy_from_slice(&self.start[..N]);
        } else {
            let (cols, _) = self.trans_t.as_chunks::<N>();
            for j in 0..N {
                let col = &cols[j];
                let mut acc = 0.0;
                for i in 0..N {
                    acc += a[i] * col[i];
                }
                p[j] = acc;
            }
        }
        let mut sum = 0.0;
        for j in 0..N {
            a[j] = p[j] * b[j];
            sum += a[j];
        }
        sum
    }

    /// The normalised forward pass. The sequence must pass [`Hmm::check_sequence`].
    pub fn forward(&self, seq: &[usize]) -> Forward {
        let (n, d) = (self.n, self.dims());
        let t_len = seq.len() / d;
        let mut alpha = vec![0.0; t_len * n];
        let mut log_c = vec![0.0; t_len];
        let mut cur = vec![0.0; n];
        let mut scratch = vec![0.0; 2 * n];
        for t in 0..t_len {
            log_c[t] = self.forward_step(t == 0, &mut cur, &seq[t * d..(t + 1) * d], &mut scratch);
            alpha[t * n..(t + 1) * n].copy_from_slice(&cur);
        }
        Forward { alpha, log_c }
    }

    /// log P(O | λ), without keeping the forward variables. An empty sequence scores 0.
    pub fn log_likelihood(&self, seq: &[usize]) -> f64 {
        if self.dims() == 1 {
            match self.n {
                2 => return self.score_fixed::<2>(seq),
                3 => return self.score_fixed::<3>(seq),
                4 => return self.score_fixed::<4>(seq),
                5 => return self.score_fixed::<5>(seq),
                6 => return self.score_fixed::<6>(seq),
                8 => return self.score_fixed::<8>(seq),
                10 => return self.score_fixed::<10>(seq),
                _ => {}
            }
        }
        let (n, d) = (self.n, self.dims());
        let mut cur = vec![0.0; n];
        let mut scratch = vec![0.0; 2 * n];
        let (emission, predicted) = scratch.split_at_mut(n);
        // Σ ln c_t, with the logarithm taken of running products of c_t rather than of
        // every c_t: a product is logged and restarted before it can underflow. Same
        // value up to rounding, a fraction of the `ln` calls.
        let mut ll = 0.0;
        let mut product = 1.0f64;
        for (t, obs) in seq.chunks_exact(d).enumerate() {
            self.emission_probs(obs, emission);
            let c = self.forward_step_scale(t == 0, &mut cur, emission, predicted);
            if c > 0.0 {
                product *= c;
                if product < 1e-250 {
                    ll += product.ln();
                    product = 1.0;
                }
            } else {
                ll += IMPOSSIBLE_STEP_LOG_LIKELIHOOD;
            }
        }
        ll + product.ln()
    }

    /// log P(O | λ) of every sequence, in order: the same values as
    /// [`Hmm::log_likelihood`] one by one (bit for bit), faster for many sequences — with
    /// one emission dimension and a specialised size, two sequences are scored in the
    /// same loop, so that the processor overlaps their (otherwise latency-bound) steps.
    pub fn log_likelihoods(&self, sequences: &[&[usize]]) -> Vec<f64> {
        let mut out = vec![0.0; sequences.len()];
        if self.dims() == 1 {
            let done = match self.n {
                2 => self.score_many::<2>(sequences, &mut out),
                3 => self.score_many::<3>(sequences, &mut out),
                4 => self.score_many::<4>(sequences, &mut out),
                5 => self.score_many::<5>(sequences, &mut out),
                6 => self.score_many::<6>(sequences, &mut out),
                8 => self.score_many::<8>(sequences, &mut out),
                10 => self.score_many::<10>(sequences, &mut out),
                _ => false,
            };
            if done {
                return out;
            }
        }
        for (o, s) in out.iter_mut().zip(sequences) {
            *o = self.log_likelihood(s);
        }
        out
    }

    /// Scoring for one emission dimension and N = `N` states (see [`Hmm::score_step`]),
    /// on the widest vector unit the processor has.
    fn score_fixed<const N: usize>(&self, seq: &[usize]) -> f64 {
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma")
        {
            // SAFETY: the processor has AVX2 and FMA (checked just above).
            return unsafe { self.score_one_avx2::<N>(seq) };
        }
        self.score_one::<N, false>(seq)
    }

    fn score_many<const N: usize>(&self, seqs: &[&[usize]], out: &mut [f64]) -> bool {
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma")
        {
            // SAFETY: the processor has AVX2 and FMA (checked just above).
            unsafe { self.score_many_avx2::<N>(seqs, out) };
            return true;
        }
        self.score_many_with::<N, false>(seqs, out);
        true
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,fma")]
    unsafe fn score_one_avx2<const N: usize>(&self, seq: &[usize]) -> f64 {
        self.score_one::<N, true>(seq)
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,fma")]
    unsafe fn score_many_avx2<const N: usize>(&self, seqs: &[&[usize]], out: &mut [f64]) {
        self.score_many_with::<N, true>(seqs, out)
    }

    #[inline(always)]
    fn score_one<const N: usize, const FMA: bool>(&self, seq: &[usize]) -> f64 {
        let Some((&first, rest)) = seq.split_first() else {
            return 0.0;
        };
        let mut a = [0.0f64; N];
        let mut ll = 0.0;
        self.score_step::<N, FMA>(&mut a, &mut ll, first, true);
        for &o in rest {
            self.score_step::<N, FMA>(&mut a, &mut ll, o, false);
        }
        ll + a.iter().sum::<f64>().ln()
    }

    #[inline(always)]
    fn score_many_with<const N: usize, const FMA: bool>(&self, seqs: &[&[usize]], out: &mut [f64]) {
        let mut pairs = seqs.chunks_exact(2);
        let mut k = 0;
        for pair in pairs.by_ref() {
            let (x, y) = (pair[0], pair[1]);
            let common = x.len().min(y.len());
            if common == 0 {
                out[k] = self.score_one::<N, FMA>(x);
                out[k + 1] = self.score_one::<N, FMA>(y);
                k += 2;
                continue;
            }
            let (mut ax, mut ay) = ([0.0f64; N], [0.0f64; N]);
            let (mut lx, mut ly) = (0.0, 0.0);
            self.score_step::<N, FMA>(&mut ax, &mut lx, x[0], true);
            self.score_step::<N, FMA>(&mut ay, &mut ly, y[0], true);
            // Two independent recursions in one loop: each step's chain of dependent
            // multiply-adds hides the other's latency.
            for (&ox, &oy) in x[1..common].iter().zip(&y[1..common]) {
                self.score_step::<N, FMA>(&mut ax, &mut lx, ox, false);
                self.score_step::<N, FMA>(&mut ay, &mut ly, oy, false);
            }
            for &o in &x[common..] {
                self.score_step::<N, FMA>(&mut ax, &mut lx, o, false);
            }
            for &o in &y[common..] {
                self.score_step::<N, FMA>(&mut ay, &mut ly, o, false);
            }
            out[k] = lx + ax.iter().sum::<f64>().ln();
            out[k + 1] = ly + ay.iter().sum::<f64>().ln();
            k += 2;
        }
        for s in pairs.remainder() {
            out[k] = self.score_one::<N, FMA>(s);
            k += 1;
        }
    }

    /// One scoring step for N = `N` states: α_j ← b_j(o) · Σ_i α_i a_ij (b_j π_j first).
    /// The forward variables are left unnormalised and rescaled only when their mass
    /// nears underflow, which gives the same Σ ln c_t (up to rounding) with N fewer
    /// multiplications and no logarithm on most steps (c_t = mass after / mass before,
    /// since the rows of A sum to one). The prediction runs over the rows of A, α_i
    /// times row i, in two interleaved accumulators: a dependency chain of N/2
    /// multiply-adds instead of N, each over the N states at once in vector registers.
    /// `FMA`: fused multiply-adds (only where the processor has them).
    #[inline(always)]
    fn score_step<const N: usize, const FMA: bool>(
        &self,
        a: &mut [f64; N],
        ll: &mut f64,
        o: usize,
        first: bool,
    ) {
        #[inline(always)]
        fn madd<const FMA: bool>(x: f64, y: f64, z: f64) -> f64 {
            if FMA {
                x.mul_add(y, z)
            } else {
                x * y + z
            }
        }
        let b: &[f64; N] = self.emit0_t[o * N..(o + 1) * N]
            .try_into()
            .expect("N states");
        let mut p = [0.0f64; N];
        if first {
            p.copy_from_slice(&self.start[..N]);
        } else {
            let (rows, _) = self.trans.as_chunks::<N>();
            let (mut p0, mut p1) = ([0.0f64; N], [0.0f64; N]);
            let mut i = 0;
            while i + 1 < N {
                let (x, y) = (a[i], a[i + 1]);
                let (r, q) = (&rows[i], &rows[i + 1]);
                for j in 0..N {
                    p0[j] = madd::<FMA>(x, r[j], p0[j]);
                    p1[j] = madd::<FMA>(y, q[j], p1[j]);
                }
                i += 2;
            }
            if i < N {
                let (x, r) = (a[i], &rows[i]);
                for j in 0..N {
                    p0[j] = madd::<FMA>(x, r[j], p0[j]);
                }
            }
            for j in 0..N {
                p[j] = p0[j] + p1[j];
            }
        }
        let mut sum = 0.0;
        for j in 0..N {
            a[j] = p[j] * b[j];
            sum += a[j];
        }
        // Also true for NaN, which then takes the impossible-observation branch.
        if !(sum > 1e-200) {
            let before: f64 = p.iter().sum();
            if sum > before * ZERO_LIKELIHOOD && sum.is_finite() {
                *ll += sum.ln();
                let inv = 1.0 / sum;
                a.iter_mut().for_each(|v| *v *= inv);
            } else {
                // Impossible observation: carry on from the prediction, as forward_step.
                *ll += before.ln() + IMPOSSIBLE_STEP_LOG_LIKELIHOOD;
                let inv = 1.0 / before;
                for j in 0..N {
                    a[j] = p[j] * inv;
                }
            }
        }
    }

    /// Scaled backward variables β̂_t(i), T × N, using the forward pass's normalisers.
    pub fn backward(&self, seq: &[usize], fwd: &Forward) -> Vec<f64> {
        let (n, d) = (self.n, self.dims());
        let t_len = seq.len() / d;
        let mut beta = vec![0.0; t_len * n];
        if t_len == 0 {
            return beta;
        }
        beta[(t_len - 1) * n..].iter_mut().for_each(|b| *b = 1.0);
        let mut b_next = vec![0.0; n];
        for t in (0..t_len - 1).rev() {
            self.emission_probs(&seq[(t + 1) * d..(t + 2) * d], &mut b_next);
            let c_next = fwd.log_c[t + 1].exp().max(ZERO_LIKELIHOOD);
            for i in 0..n {
                let mut acc = 0.0;
                for j in 0..n {
                    acc += self.trans[i * n + j] * b_next[j] * beta[(t + 1) * n + j];
                }
                beta[t * n + i] = acc / c_next;
            }
        }
        beta
    }

    /// Posterior state probabilities γ_t(i) = P(q_t = i | O, λ), T × N; each row sums to 1.
    pub fn posteriors(&self, seq: &[usize]) -> Vec<f64> {
        let n = self.n;
        let fwd = self.forward(seq);
        let beta = self.backward(seq, &fwd);
        let mut gamma: Vec<f64> = fwd.alpha.iter().zip(&beta).map(|(a, b)| a * b).collect();
        for row in gamma.chunks_mut(n) {
            normalise(row);
        }
        gamma
    }

    /// The most probable state path and its log-probability (zero factors floored).
    pub fn viterbi(&self, seq: &[usize]) -> (Vec<usize>, f64) {
        let (n, d) = (self.n, self.dims());
        let t_len = seq.len() / d;
        if t_len == 0 {
            return (Vec::new(), 0.0);
        }
        let log_a: Vec<f64> = self.trans.iter().map(|&p| ln_floor(p)).collect();
        let mut b = vec![0.0; n];
        let mut delta = vec![0.0; n];
        let mut next = vec![0.0; n];
        let mut back = vec![0usize; t_len * n];
        self.emission_probs(&seq[..d], &mut b);
        for i in 0..n {
            delta[i] = ln_floor(self.start[i]) + ln_floor(b[i]);
        }
        for t in 1..t_len {
            self.emission_probs(&seq[t * d..(t + 1) * d], &mut b);
            for j in 0..n {
                let (mut best, mut arg) = (f64::NEG_INFINITY, 0);
                for i in 0..n {
                    let v = delta[i] + log_a[i * n + j];
                    if v > best {
                        best = v;
                        arg = i;
                    }
                }
                next[j] = best + ln_floor(b[j]);
                back[t * n + j] = arg;
            }
            std::mem::swap(&mut delta, &mut next);
        }
        let (mut state, mut best) = (0, f64::NEG_INFINITY);
        for (i, &v) in delta.iter().enumerate() {
            if v > best {
                best = v;
                state = i;
            }
        }
        let mut path = vec![0; t_len];
        path[t_len - 1] = state;
        for t in (1..t_len).rev() {
            state = back[t * n + state];
            path[t - 1] = state;
        }
        (path, best)
    }

    /// Baum-Welch re-estimation over many sequences (each must pass
    /// [`Hmm::check_sequence`]; empty ones are skipped). Parameters not in `opts.mask`
    /// stay bit-identical. Never lowers the likelihood when `emission_floor` is 0.
    pub fn fit(
        &mut self,
        sequences: &[&[usize]],
        opts: &FitOptions,
    ) -> Result<FitReport, HmmError> {
        let symbols = self.symbols();
        for (s, seq) in sequences.iter().enumerate() {
            check_shape(s, seq, &symbols)?;
        }
        let d = self.dims();
        if sequences.iter().all(|s| s.len() < d) {
            return Err(HmmError::NoTrainingData);
        }
        let mut history = Vec::with_capacity(opts.iterations);
        let mut converged = false;
        let mut acc = Accumulators::new(self);
        for _ in 0..opts.iterations {
            acc.clear();
            let ll = self.accumulate(sequences, &mut acc);
            if let (Some(&prev), true) = (history.last(), opts.tolerance > 0.0) {
                let prev: f64 = prev;
                if ll - prev < opts.tolerance {
                    history.push(ll);
                    converged = true;
                    break;
                }
            }
            history.push(ll);
            self.m_step(&acc, opts);
        }
        let final_ll = sequences.iter().map(|s| self.log_likelihood(s)).sum();
        Ok(FitReport {
            log_likelihood_history: history,
            final_log_likelihood: final_ll,
            converged,
        })
    }

    /// E-step: adds expected counts of every sequence to `acc`; returns the total
    /// log-likelihood under the current model.
    fn accumulate(&self, sequences: &[&[usize]], acc: &mut Accumulators) -> f64 {
        let (n, d) = (self.n, self.dims());
        let mut total = 0.0;
        let mut b_next = vec![0.0; n];
        for seq in sequences {
            let t_len = seq.len() / d;
            if t_len == 0 {
                continue;
            }
            let fwd = self.forward(seq);
            total += fwd.log_likelihood();
            let beta = self.backward(seq, &fwd);
            for t in 0..t_len {
                let row_a = &fwd.alpha[t * n..(t + 1) * n];
                let row_b = &beta[t * n..(t + 1) * n];
                let norm: f64 = row_a.iter().zip(row_b).map(|(a, b)| a * b).sum();
                if norm.is_nan() || norm <= 0.0 || norm.is_infinite() {
                    continue;
                }
                for i in 0..n {
                    let g = row_a[i] * row_b[i] / norm;
                    if t == 0 {
                        acc.start[i] += g;
                    }
                    for (dim, table) in self.emit.iter().enumerate() {
                        acc.emit[dim][i * table.symbols + seq[t * d + dim]] += g;
                    }
                }
                if t + 1 < t_len {
                    self.emission_probs(&seq[(t + 1) * d..(t + 2) * d], &mut b_next);
                    let next_b = &beta[(t + 1) * n..(t + 2) * n];
                    // ξ_t(i,j) ∝ α̂_t(i) a_ij b_j(o_{t+1}) β̂_{t+1}(j); normalise per t so
                    // that a floored step cannot blow the counts up.
                    let mut xi_sum = 0.0;
                    for (i, &a_i) in row_a.iter().enumerate() {
                        for j in 0..n {
                            let v = a_i * self.trans[i * n + j] * b_next[j] * next_b[j];
                            acc.xi_scratch[i * n + j] = v;
                            xi_sum += v;
                        }
                    }
                    if xi_sum > 0.0 && xi_sum.is_finite() {
                        for (x, s) in acc.trans.iter_mut().zip(&acc.xi_scratch) {
                            *x += s / xi_sum;
                        }
                    }
                }
            }
        }
        total
    }

    fn m_step(&mut self, acc: &Accumulators, opts: &FitOptions) {
        let n = self.n;
        if opts.mask.start && acc.start.iter().sum::<f64>() > 0.0 {
            self.start.copy_from_slice(&acc.start);
            normalise(&mut self.start);
        }
        if opts.mask.trans {
            for i in 0..n {
                let row = &acc.trans[i * n..(i + 1) * n];
                // A state never left in the data keeps its old row (no NaN, no uniform guess).
                if row.iter().sum::<f64>() > 0.0 {
                    self.trans[i * n..(i + 1) * n].copy_from_slice(row);
                    normalise(&mut self.trans[i * n..(i + 1) * n]);
                }
            }
        }
        if opts.mask.emit {
            for (table, counts) in self.emit.iter_mut().zip(&acc.emit) {
                let m = table.symbols;
                for i in 0..n {
                    let row = &counts[i * m..(i + 1) * m];
                    if row.iter().sum::<f64>() > 0.0 {
                        table.probs[i * m..(i + 1) * m].copy_from_slice(row);
                        normalise(&mut table.probs[i * m..(i + 1) * m]);
                    }
                    if opts.emission_floor > 0.0 {
                        let r = &mut table.probs[i * m..(i + 1) * m];
                        r.iter_mut().for_each(|p| *p = p.max(opts.emission_floor));
                        normalise(r);
                    }
                }
            }
        }
        self.refresh_caches();
    }

    /// Raises every emission entry below `floor` to it and renormalises the rows.
    pub fn floor_emissions(&mut self, floor: f64) {
        for table in &mut self.emit {
            for row in table.probs.chunks_mut(table.symbols) {
                row.iter_mut().for_each(|p| *p = p.max(floor));
                normalise(row);
            }
        }
        self.refresh_caches();
    }

    /// Raises every entry of π and A below `floor` to it and renormalises (B untouched).
    pub fn floor_transitions(&mut self, floor: f64) {
        let n = self.n;
        self.start.iter_mut().for_each(|p| *p = p.max(floor));
        normalise(&mut self.start);
        for row in self.trans.chunks_mut(n) {
            row.iter_mut().for_each(|p| *p = p.max(floor));
            normalise(row);
        }
        self.refresh_caches();
    }

    /// Replaces the emission tables by counts (plus nothing); used by the task HMM, whose
    /// B is counted from labels (paper eq. 5). `counts[d]` is N × M_d.
    pub fn set_emission_counts(&mut self, counts: &[Vec<f64>], floor: f64) {
        for (table, c) in self.emit.iter_mut().zip(counts) {
            table.probs.copy_from_slice(c);
            for row in table.probs.chunks_mut(table.symbols) {
                normalise(row);
                if floor > 0.0 {
                    row.iter_mut().for_each(|p| *p = p.max(floor));
                    normalise(row);
                }
            }
        }
        self.refresh_caches();
    }
}

fn check_shape(index: usize, seq: &[usize], symbols: &[usize]) -> Result<(), HmmError> {
    let dims = symbols.len();
    if !seq.len().is_multiple_of(dims) {
        return Err(HmmError::RaggedSequence {
            sequence: index,
            len: seq.len(),
            dims,
        });
    }
    for (t, obs) in seq.chunks_exact(dims).enumerate() {
        for (dim, (&symbol, &m)) in obs.iter().zip(symbols).enumerate() {
            if symbol >= m {
                return Err(HmmError::SymbolOutOfRange {
                    sequence: index,
                    step: t,
                    dim,
                    symbol,
                    symbols: m,
                });
            }
        }
    }
    Ok(())
}

struct Accumulators {
    start: Vec<f64>,
    trans: Vec<f64>,
    xi_scratch: Vec<f64>,
    emit: Vec<Vec<f64>>,
}

impl Accumulators {
    fn new(hmm: &Hmm) -> Self {
        let n = hmm.n;
        Accumulators {
            start: vec![0.0; n],
            trans: vec![0.0; n * n],
            xi_scratch: vec![0.0; n * n],
            emit: hmm.emit.iter().map(|t| vec![0.0; n * t.symbols]).collect(),
        }
    }
    fn clear(&mut self) {
        self.start.iter_mut().for_each(|v| *v = 0.0);
        self.trans.iter_mut().for_each(|v| *v = 0.0);
        for e in &mut self.emit {
            e.iter_mut().for_each(|v| *v = 0.0);
        }
    }
}

/// Trains from `restarts` random initialisations (and the given model, if any) and keeps
/// the one with the highest final log-likelihood.
#[allow(clippy::too_many_arguments)] // the settings of one search, each used once
pub fn fit_with_restarts<R: Rng>(
    initial: Option<Hmm>,
    n: usize,
    symbols: &[usize],
    topology: Topology,
    sequences: &[&[usize]],
    opts: &FitOptions,
    restarts: usize,
    rng: &mut R,
) -> Result<(Hmm, FitReport), HmmError> {
    let mut best: Option<(Hmm, FitReport)> = None;
    let mut candidates: Vec<Hmm> = initial.into_iter().collect();
    let wanted = restarts.max(if candidates.is_empty() { 1 } else { 0 });
    for _ in 0..wanted {
        candidates.push(Hmm::random(n, symbols, topology, rng));
    }
    for mut model in candidates {
        let report = model.fit(sequences, opts)?;
        let better = best
            .as_ref()
            .is_none_or(|(_, b)| report.final_log_likelihood > b.final_log_likelihood);
        if better {
            best = Some((model, report));
        }
    }
    Ok(best.expect("at least one candidate"))
}

/// The sum of every eighth value of `v` (one per 64-byte cache line): a read of each line,
/// independent loads the hardware overlaps instead of the dependent misses of a cold
/// forward step.
pub fn touch_lines(v: &[f64]) -> f64 {
    v.iter().step_by(8).sum()
}

/// [`Hmm::touch`] of every model and [`touch_lines`] of every vector, summed: what the
/// online filters' `touch` read.
pub fn touch_all(models: &[Hmm], vectors: &[&[f64]]) -> f64 {
    models.iter().map(Hmm::touch).sum::<f64>() + vectors.iter().map(|v| touch_lines(v)).sum::<f64>()
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    fn tiny() -> Hmm {
        Hmm::new(
            vec![0.6, 0.3, 0.1],
            vec![
                vec![0.7, 0.2, 0.1],
                vec![0.1, 0.6, 0.3],
                vec![0.2, 0.3, 0.5],
            ],
            vec![vec![
                vec![0.5, 0.4, 0.1],
                vec![0.1, 0.3, 0.6],
                vec![0.3, 0.3, 0.4],
            ]],
        )
        .unwrap()
    }

    /// Every state path of length T, with its joint probability P(path, O).
    fn enumerate(h: &Hmm, seq: &[usize]) -> Vec<(Vec<usize>, f64)> {
        let (n, d) = (h.n_states(), h.dims());
        let t_len = seq.len() / d;
        let mut out = Vec::new();
        let mut b = vec![0.0; n];
        for code in 0..n.pow(t_len as u32) {
            let path: Vec<usize> = (0..t_len).map(|t| (code / n.pow(t as u32)) % n).collect();
            let mut p = 1.0;
            for t in 0..t_len {
                h.emission_probs(&seq[t * d..(t + 1) * d], &mut b);
                p *= if t == 0 {
                    h.start()[path[0]]
                } else {
                    h.trans()[path[t - 1] * n + path[t]]
                };
                p *= b[path[t]];
            }
            out.push((path, p));
        }
        out
    }

    #[test]
    fn forward_and_viterbi_equal_brute_force() {
        let h = tiny();
        for seq in [
            vec![0],
            vec![0, 2, 1],
            vec![2, 2, 0, 1, 1],
            vec![1, 0, 2, 2, 0, 0],
        ] {
            let paths = enumerate(&h, &seq);
            let total: f64 = paths.iter().map(|(_, p)| p).sum();
            assert!((h.log_likelihood(&seq) - total.ln()).abs() < 1e-12);
            assert!((h.forward(&seq).log_likelihood() - total.ln()).abs() < 1e-12);
            let (best_path, best_p) = paths.iter().max_by(|a, b| a.1.total_cmp(&b.1)).unwrap();
            let (path, lp) = h.viterbi(&seq);
            assert_eq!(&path, best_path);
            assert!((lp - best_p.ln()).abs() < 1e-12);
            // Posteriors: marginal of the enumeration, and rows sum to one.
            let post = h.posteriors(&seq);
            for t in 0..seq.len() {
                let row = &post[t * 3..(t + 1) * 3];
                assert!((row.iter().sum::<f64>() - 1.0).abs() < 1e-12);
                for (i, &p_i) in row.iter().enumerate() {
                    let m: f64 = paths
                        .iter()
                        .filter(|(p, _)| p[t] == i)
                        .map(|(_, p)| p)
                        .sum();
                    assert!((p_i - m / total).abs() < 1e-12);
                }
            }
        }
    }

    #[test]
    fn multi_dimensional_emissions_multiply() {
        let h = Hmm::new(
            vec![0.5, 0.5],
            vec![vec![0.9, 0.1], vec![0.2, 0.8]],
            vec![
                vec![vec![0.7, 0.3], vec![0.2, 0.8]],
                vec![vec![0.1, 0.6, 0.3], vec![0.5, 0.25, 0.25]],
            ],
        )
        .unwrap();
        let seq = [0, 1, 1, 2, 0, 0];
        let total: f64 = enumerate(&h, &seq).iter().map(|(_, p)| p).sum();
        assert!((h.log_likelihood(&seq) - total.ln()).abs() < 1e-12);
        let mut b = [0.0; 2];
        h.emission_probs(&[1, 2], &mut b);
        assert!((b[0] - 0.3 * 0.3).abs() < 1e-15 && (b[1] - 0.8 * 0.25).abs() < 1e-15);
    }

    #[test]
    fn impossible_and_empty_sequences_stay_finite() {
        let h = Hmm::new(
            vec![1.0, 0.0],
            vec![vec![1.0, 0.0], vec![0.0, 1.0]],
            vec![vec![vec![1.0, 0.0], vec![0.0, 1.0]]],
        )
        .unwrap();
        let ll = h.log_likelihood(&[0, 1, 0, 1]);
        assert!(ll.is_finite());
        assert!((ll - 2.0 * IMPOSSIBLE_STEP_LOG_LIKELIHOOD).abs() < 1e-9);
        assert!(h.viterbi(&[1, 1]).1.is_finite());
        assert!(h.posteriors(&[1, 1]).iter().all(|p| p.is_finite()));
        assert_eq!(h.log_likelihood(&[]), 0.0);
        assert_eq!(h.viterbi(&[]).0.len(), 0);
        // Training on a sequence with impossible symbols gives no NaN either.
        let mut m = h.clone();
        m.fit(
            &[&[0, 1, 1, 0][..]],
            &FitOptions {
                iterations: 5,
                ..Default::default()
            },
        )
        .unwrap();
        assert!(m.trans().iter().chain(m.start()).all(|p| p.is_finite()));
    }

    #[test]
    fn baum_welch_never_lowers_the_likelihood() {
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let truth = tiny();
        let seqs: Vec<Vec<usize>> = (0..8).map(|_| sample(&truth, 40, &mut rng)).collect();
        let refs: Vec<&[usize]> = seqs.iter().map(|s| s.as_slice()).collect();
        for topology in [Topology::Ergodic, Topology::LeftRight { max_jump: 1 }] {
            let mut h = Hmm::random(4, &[3], topology, &mut rng);
            let report = h
                .fit(
                    &refs,
                    &FitOptions {
                        iterations: 30,
                        tolerance: 0.0,
                        ..Default::default()
                    },
                )
                .unwrap();
            assert_eq!(report.log_likelihood_history.len(), 30);
            for w in report.log_likelihood_history.windows(2) {
                assert!(w[1] >= w[0] - 1e-9, "{:?}", w);
            }
            assert!(
                report.final_log_likelihood
                    >= *report.log_likelihood_history.last().unwrap() - 1e-9
            );
        }
    }

    #[test]
    fn held_parameters_stay_bit_identical() {
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let truth = tiny();
        let seqs: Vec<Vec<usize>> = (0..4).map(|_| sample(&truth, 30, &mut rng)).collect();
        let refs: Vec<&[usize]> = seqs.iter().map(|s| s.as_slice()).collect();
        let h0 = Hmm::random(3, &[3], Topology::Ergodic, &mut rng);
        for (mask, check) in [
            (
                ParamMask {
                    start: false,
                    trans: true,
                    emit: true,
                },
                0,
            ),
            (
                ParamMask {
                    start: true,
                    trans: false,
                    emit: true,
                },
                1,
            ),
            (
                ParamMask {
                    start: true,
                    trans: true,
                    emit: false,
                },
                2,
            ),
        ] {
            let mut h = h0.clone();
            h.fit(
                &refs,
                &FitOptions {
                    iterations: 10,
                    tolerance: 0.0,
                    emission_floor: 0.0,
                    mask,
                },
            )
            .unwrap();
            match check {
                0 => assert_eq!(h.start(), h0.start()),
                1 => assert_eq!(h.trans(), h0.trans()),
                _ => assert_eq!(h.emission(), h0.emission()),
            }
            assert_ne!(h, h0);
        }
    }

    #[test]
    fn malformed_models_are_refused() {
        let e = Hmm::new(
            vec![0.5, 0.6],
            vec![vec![1.0, 0.0]; 2],
            vec![vec![vec![1.0]; 2]],
        )
        .unwrap_err();
        assert!(matches!(e, HmmError::NotStochastic { .. }), "{e}");
        let e = Hmm::new(
            vec![1.0, 0.0],
            vec![vec![1.0, 0.0]],
            vec![vec![vec![1.0]; 2]],
        )
        .unwrap_err();
        assert!(matches!(e, HmmError::Shape { .. }), "{e}");
        let e = Hmm::new(
            vec![1.0, 0.0],
            vec![vec![1.0, f64::NAN], vec![0.0, 1.0]],
            vec![vec![vec![1.0]; 2]],
        )
        .unwrap_err();
        assert!(matches!(e, HmmError::BadEntry { .. }), "{e}");
        let e = Hmm::new(
            vec![1.0, 0.0],
            vec![vec![1.0, 0.0], vec![0.0, 1.0]],
            vec![vec![vec![1.0], vec![1.0, 0.0]]],
        )
        .unwrap_err();
        assert!(matches!(e, HmmError::Shape { .. }), "{e}");
        let h = tiny();
        assert!(matches!(
            h.check_sequence(2, &[0, 3]),
            Err(HmmError::SymbolOutOfRange {
                sequence: 2,
                step: 1,
                ..
            })
        ));
    }

    #[test]
    fn segmental_start_is_left_right_and_learns() {
        let seqs: Vec<Vec<usize>> = (0..3)
            .map(|k| [vec![0; 10 + k], vec![1; 10], vec![2; 10 - k]].concat())
            .collect();
        let refs: Vec<&[usize]> = seqs.iter().map(|s| s.as_slice()).collect();
        let mut h = Hmm::segmental(3, &[3], 1, &refs, 0.1).unwrap();
        assert_eq!(h.start(), &[1.0, 0.0, 0.0]);
        assert_eq!(h.trans()[2 * 3], 0.0); // no way back
        h.fit(&refs, &FitOptions::default()).unwrap();
        let (path, _) = h.viterbi(&seqs[0]);
        assert_eq!(path[0], 0);
        assert_eq!(*path.last().unwrap(), 2);
    }

    /// Draws a sequence of T symbols from a one-dimensional model.
    pub(crate) fn sample<R: Rng>(h: &Hmm, t_len: usize, rng: &mut R) -> Vec<usize> {
        let n = h.n_states();
        let draw = |row: &[f64], rng: &mut R| {
            let u: f64 = rng.random();
            let mut acc = 0.0;
            for (k, p) in row.iter().enumerate() {
                acc += p;
                if u < acc {
                    return k;
                }
            }
            row.len() - 1
        };
        let table = &h.emission()[0];
        let mut state = draw(h.start(), rng);
        let mut out = Vec::with_capacity(t_len);
        for _ in 0..t_len {
            out.push(draw(
                &table.probs[state * table.symbols..(state + 1) * table.symbols],
                rng,
            ));
            state = draw(&h.trans()[state * n..(state + 1) * n], rng);
        }
        out
    }
}

#[cfg(test)]
mod fast_path_tests {
    use super::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    #[test]
    fn specialised_scoring_equals_the_forward_pass_for_every_size() {
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        for n in 1..=12 {
            for topology in [Topology::Ergodic, Topology::LeftRight { max_jump: 1 }] {
                let h = Hmm::random(n, &[7], topology, &mut rng);
                let seq: Vec<usize> = (0..3000).map(|_| rng.random_range(0..7)).collect();
                let fwd = h.forward(&seq).log_likelihood();
                let fast = h.log_likelihood(&seq);
                assert!(
                    (fwd - fast).abs() < 1e-9 * fwd.abs(),
                    "N={n}: {fwd} vs {fast}"
                );
            }
        }
        // The batch scorer gives each sequence's own score, bit for bit, whatever the
        // lengths (pairs of unequal and empty sequences, an odd count).
        for n in [2usize, 5, 7, 10] {
            let h = Hmm::random(n, &[9], Topology::Ergodic, &mut rng);
            let seqs: Vec<Vec<usize>> = [0usize, 1, 40, 13, 0, 200, 7]
                .iter()
                .map(|&t| (0..t).map(|_| rng.random_range(0..9)).collect())
                .collect();
            let refs: Vec<&[usize]> = seqs.iter().map(Vec::as_slice).collect();
            let batch = h.log_likelihoods(&refs);
            for (s, b) in refs.iter().zip(&batch) {
                assert_eq!(h.log_likelihood(s).to_bits(), b.to_bits(), "N={n}");
            }
        }
        // Impossible symbols cost the same on both paths.
        let h = Hmm::new(
            vec![1.0, 0.0],
            vec![vec![0.5, 0.5], vec![0.0, 1.0]],
            vec![vec![vec![1.0, 0.0, 0.0], vec![0.0, 0.5, 0.5]]],
        )
        .unwrap();
        for seq in [vec![2usize, 0, 1], vec![0, 0, 2, 0, 0, 1, 1], vec![1]] {
            let fwd = h.forward(&seq).log_likelihood();
            assert!((fwd - h.log_likelihood(&seq)).abs() < 1e-9, "{seq:?}");
        }
    }
}
