//! Composed inference: the two LHMM levels filtered as one flat HMM (an improvement beyond
//! the paper, which mentions the flattened model only as the single-layer equivalent of an
//! LHMM).
//!
//! The components are trained exactly as the paper trains them — one HMM per gesteme on
//! its labelled segments, the task HMM's B counted and A re-estimated on the bank's
//! winners — but online every task state `s` is expanded into the states of its gesteme's
//! model `λ_g(s)`, and the forward filter runs over the pairs (s, j):
//!
//! - inside a task state the gesteme model's own transitions apply;
//! - from the gesteme model's last state the task state is left with probability
//!   `e_s = N_g · (1 − A_ss)` (clamped to [1e-6, 0.95]): the task HMM's per-symbol leave
//!   probability 1 − A_ss is spread over the whole gesteme, but leaving is only possible
//!   from its end, whose expected dwell is about 1/N_g of the gesteme;
//! - the next task state s′ is drawn from the task HMM's row, A_ss′ / (1 − A_ss), and its
//!   gesteme model starts by its π;
//! - the emission of (s, j) is the gesteme model's b_j(o_t) of the raw observation.
//!
//! So the task layer no longer sees a hard winner that lags and confuses for a few symbols
//! after each change: the sub-task boundary is inferred jointly with the gesteme's
//! progress, and the same gesteme in two task states (c1 in S2 and S4) is told apart by
//! the order, as in the layered model. No CUSUM restart is needed for the task estimate
//! (the gesteme bank still runs for its own output).
//!
//! Which gesteme a task state performs is the most frequent winner of its counted B row.
//!
//! Per symbol the cost is O(Σ_s N_g² + S²) and nothing is allocated.

use crate::bank::argmax;
use crate::hmm::Hmm;
use crate::task::{TaskHmm, TaskStep};

/// The flattened filter over (task state, gesteme state) pairs.
#[derive(Debug, Clone)]
pub struct ComposedFilter {
    models: Vec<Hmm>,
    stride: usize,
    gesteme_of: Vec<usize>,
    offset: Vec<usize>,
    task_start: Vec<f64>,
    /// Row-normalised off-diagonal task transitions A_ss′ / (1 − A_ss).
    switch: Vec<f64>,
    exit: Vec<f64>,
    emission: Vec<f64>,
    alpha: Vec<f64>,
    next: Vec<f64>,
    outflow: Vec<f64>,
    probs: Vec<f64>,
    first: bool,
    log_likelihood: f64,
}

impl ComposedFilter {
    /// Builds the flattened filter from the gesteme models and the task HMM.
    pub fn new(models: &[Hmm], task: &TaskHmm) -> ComposedFilter {
        let s = task.hmm.n_states();
        let k = models.len();
        let b = task.hmm.emit_rows(0);
        let gesteme_of: Vec<usize> = (0..s).map(|i| argmax(&b[i]).min(k - 1)).collect();
        let mut offset = Vec::with_capacity(s + 1);
        let mut total = 0;
        for &g in &gesteme_of {
            offset.push(total);
            total += models[g].n_states();
        }
        offset.push(total);
        let a = task.hmm.trans();
        let mut switch = vec![0.0; s * s];
        let mut exit = vec![0.0; s];
        for i in 0..s {
            let leave: f64 = (0..s).filter(|&j| j != i).map(|j| a[i * s + j]).sum();
            for j in 0..s {
                if j != i && leave > 0.0 {
                    switch[i * s + j] = a[i * s + j] / leave;
                }
            }
            let n = models[gesteme_of[i]].n_states() as f64;
            exit[i] = if leave > 0.0 {
                (n * leave).clamp(1e-6, 0.95)
            } else {
                0.0
            };
        }
        let stride = models.iter().map(Hmm::n_states).max().unwrap_or(1);
        ComposedFilter {
            models: models.to_vec(),
            stride,
            gesteme_of,
            offset,
            task_start: task.hmm.start().to_vec(),
            switch,
            exit,
            emission: vec![0.0; k * stride],
            alpha: vec![0.0; total],
            next: vec![0.0; total],
            outflow: vec![0.0; s],
            probs: task.hmm.start().to_vec(),
            first: true,
            log_likelihood: 0.0,
        }
    }

    /// Back to the start of a task.
    pub fn reset(&mut self) {
        self.first = true;
        self.log_likelihood = 0.0;
        self.probs.copy_from_slice(&self.task_start);
    }

    /// P(task state | o_1…o_t).
    pub fn probabilities(&self) -> &[f64] {
        &self.probs
    }

    /// log P(o_1…o_t) under the flattened model.
    pub fn log_likelihood(&self) -> f64 {
        self.log_likelihood
    }

    /// Which gesteme model each task state was expanded into.
    pub fn gesteme_of_states(&self) -> &[usize] {
        &self.gesteme_of
    }

    /// Feeds one observation (the front-end's symbols; they must be in range).
    pub fn push(&mut self, obs: &[usize]) -> TaskStep {
        let s = self.task_start.len();
        let st = self.stride;
        for (k, m) in self.models.iter().enumerate() {
            m.emission_probs(obs, &mut self.emission[k * st..k * st + m.n_states()]);
        }
        self.next.iter_mut().for_each(|v| *v = 0.0);
        if self.first {
            for q in 0..s {
                let m = &self.models[self.gesteme_of[q]];
                for (j, p) in m.start().iter().enumerate() {
                    self.next[self.offset[q] + j] = self.task_start[q] * p;
                }
            }
        } else {
            for q in 0..s {
                let m = &self.models[self.gesteme_of[q]];
                let n = m.n_states();
                let base = self.offset[q];
                let trans = m.trans();
                self.outflow[q] = 0.0;
                for i in 0..n {
                    let mut a = self.alpha[base + i];
                    if i == n - 1 {
                        self.outflow[q] = a * self.exit[q];
                        a -= self.outflow[q];
                    }
                    if a != 0.0 {
                        for j in 0..n {
                            self.next[base + j] += a * trans[i * n + j];
                        }
                    }
                }
            }
            for to in 0..s {
                let inflow: f64 = (0..s)
                    .map(|from| self.outflow[from] * self.switch[from * s + to])
                    .sum();
                if inflow > 0.0 {
                    let m = &self.models[self.gesteme_of[to]];
                    for (j, p) in m.start().iter().enumerate() {
                        self.next[self.offset[to] + j] += inflow * p;
                    }
                }
            }
        }
        let mut c = 0.0;
        for q in 0..s {
            let g = self.gesteme_of[q];
            for j in 0..self.models[g].n_states() {
                let x = self.offset[q] + j;
                self.alpha[x] = self.next[x] * self.emission[g * st + j];
                c += self.alpha[x];
            }
        }
        let log_c;
        if c > 1e-300 && c.is_finite() {
            self.alpha.iter_mut().for_each(|a| *a /= c);
            log_c = c.ln();
        } else {
            // Nothing explains the symbol (all emissions floored away): keep the state
            // estimate and restart every gesteme model inside its task state.
            for q in 0..s {
                let m = &self.models[self.gesteme_of[q]];
                for (j, p) in m.start().iter().enumerate() {
                    self.alpha[self.offset[q] + j] = self.probs[q] * p;
                }
            }
            log_c = crate::hmm::IMPOSSIBLE_STEP_LOG_LIKELIHOOD;
        }
        self.first = false;
        self.log_likelihood += log_c;
        for q in 0..s {
            self.probs[q] = self.alpha[self.offset[q]..self.offset[q + 1]].iter().sum();
        }
        let state = argmax(&self.probs);
        TaskStep {
            state,
            probability: self.probs[state],
            confidence: log_c.exp(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::task::{LabelledRun, TaskConfig, TaskInput};

    /// Two one-state "gesteme" models emitting symbol 0 or 1; a task A→B→A′ where A and
    /// A′ perform the same gesteme.
    #[test]
    fn same_gesteme_in_two_states_is_told_apart_by_order() {
        let g =
            |p: f64| Hmm::new(vec![1.0], vec![vec![1.0]], vec![vec![vec![p, 1.0 - p]]]).unwrap();
        let models = vec![g(0.9), g(0.1)];
        let one = || {
            let mut winners = Vec::new();
            let mut states = Vec::new();
            for (q, w) in [(0, 0), (1, 1), (2, 0)] {
                for _ in 0..10 {
                    winners.push(w);
                    states.push(q);
                }
            }
            LabelledRun { winners, states }
        };
        let names = vec!["A".to_string(), "B".into(), "A2".into()];
        let task = TaskHmm::train(
            names,
            2,
            &[one(), one()],
            TaskInput::Composed,
            &TaskConfig::default(),
        )
        .unwrap();
        let mut f = ComposedFilter::new(&models, &task);
        assert_eq!(f.gesteme_of_states(), [0, 1, 0]);
        let run = one();
        let mut right = 0;
        for (&o, &q) in run.winners.iter().zip(&run.states) {
            right += usize::from(f.push(&[o]).state == q);
        }
        assert!(right >= 27, "{right} of 30");
        let p: f64 = f.probabilities().iter().sum();
        assert!((p - 1.0).abs() < 1e-9);
        f.reset();
        assert_eq!(f.probabilities(), task.hmm.start());
    }
}
