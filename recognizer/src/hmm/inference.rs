//! Inference on a built model: the normalised forward recursion (one step at a time for
//! the online filters, or a whole sequence), scoring, backward variables and posteriors,
//! Viterbi, and the cache warm-up the online filters call before a symbol arrives.

use super::{ln_floor, normalise, Hmm, IMPOSSIBLE_STEP_LOG_LIKELIHOOD, ZERO_LIKELIHOOD};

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

impl Hmm {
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
    /// soft observation, b_i = Σ_k B\[i\]\[k\]·P(k). `predicted` is scratch of N entries.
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
    use super::super::test_models::tiny;
    use super::super::{FitOptions, Hmm, IMPOSSIBLE_STEP_LOG_LIKELIHOOD};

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
}
