//! Fitting: seeded random and flat-start (uniform segmentation) initialisation,
//! Baum-Welch over many sequences with parameters held, floors, and random restarts.

use rand::Rng;
use serde::{Deserialize, Serialize};

use super::{check_shape, normalise, EmissionTable, Hmm, HmmError};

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

impl Hmm {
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

#[cfg(test)]
mod tests {
    use super::super::test_models::{sample, tiny};
    use super::{FitOptions, Hmm, ParamMask, Topology};
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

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
}
