//! The fixed-lag smoother over the composed filter: the estimate of L symbols ago, revised
//! with what came after (the module docs of [`super`]).

use super::ComposedFilter;
use crate::task::TaskStep;

/// The composed filter with a fixed-lag smoother on top (module docs).
#[derive(Debug, Clone)]
pub struct FixedLag {
    filter: ComposedFilter,
    lag: usize,
    /// Ring of the last `lag + 1` filtered pair distributions and emissions.
    alphas: Vec<f64>,
    emissions: Vec<f64>,
    /// Symbols seen since the reset.
    seen: usize,
    beta: Vec<f64>,
    scratch: Vec<f64>,
    smoothed: Vec<f64>,
}

impl FixedLag {
    /// A smoother over `filter` that looks `lag` symbols ahead.
    pub fn new(filter: ComposedFilter, lag: usize) -> FixedLag {
        let n = filter.flat_len();
        let s = filter.probabilities().len();
        FixedLag {
            lag,
            alphas: vec![0.0; (lag + 1) * n],
            emissions: vec![0.0; (lag + 1) * n],
            seen: 0,
            beta: vec![0.0; n],
            scratch: vec![0.0; n],
            smoothed: vec![0.0; s],
            filter,
        }
    }

    /// Back to the start of a task.
    pub fn reset(&mut self) {
        self.filter.reset();
        self.seen = 0;
    }

    /// How many symbols it looks ahead.
    pub fn lag(&self) -> usize {
        self.lag
    }

    /// The causal filter underneath.
    pub fn filter(&self) -> &ComposedFilter {
        &self.filter
    }

    /// Where the tool is for the next observation ([`ComposedFilter::locate`]).
    pub fn locate(&mut self, position: &[f64]) {
        self.filter.locate(position);
    }

    /// Feeds one observation; returns the filter's causal step.
    pub fn push(&mut self, obs: &[usize]) -> TaskStep {
        let step = self.filter.push(obs);
        let n = self.filter.flat_len();
        let slot = self.seen % (self.lag + 1);
        self.alphas[slot * n..(slot + 1) * n].copy_from_slice(self.filter.flat_alpha());
        self.filter
            .flat_emission(&mut self.emissions[slot * n..(slot + 1) * n]);
        self.seen += 1;
        step
    }

    /// P(task state at symbol k − d | o_1…o_k) for the newest symbol k and a look-ahead
    /// `d` ≤ the lag (clamped to the symbols seen); `None` before the first symbol. With
    /// d = the lag this is the smoother's output; smaller d flush the last symbols of a run.
    pub fn lagged(&mut self, d: usize) -> Option<&[f64]> {
        if self.seen == 0 {
            return None;
        }
        let d = d.min(self.lag).min(self.seen - 1);
        let n = self.filter.flat_len();
        let ring = self.lag + 1;
        let newest = self.seen - 1;
        self.beta.iter_mut().for_each(|b| *b = 1.0);
        for k in (newest - d + 1..=newest).rev() {
            let slot = k % ring;
            let e = &self.emissions[slot * n..(slot + 1) * n];
            for ((s, b), e) in self.scratch.iter_mut().zip(&self.beta).zip(e) {
                *s = b * e;
            }
            self.filter.backward_step(&self.scratch, &mut self.beta);
            let total: f64 = self.beta.iter().sum();
            if total > 1e-300 && total.is_finite() {
                self.beta.iter_mut().for_each(|b| *b /= total);
            } else {
                self.beta.iter_mut().for_each(|b| *b = 1.0);
            }
        }
        let slot = (newest - d) % ring;
        let a = &self.alphas[slot * n..(slot + 1) * n];
        for ((s, a), b) in self.scratch.iter_mut().zip(a).zip(&self.beta) {
            *s = a * b;
        }
        self.filter.task_marginal(&self.scratch, &mut self.smoothed);
        // With free motion the task states' share is normalised against every flat
        // state (free motion included), as the filter's probabilities are.
        let total: f64 = if self.filter.free.is_some() {
            self.scratch.iter().sum()
        } else {
            self.smoothed.iter().sum()
        };
        if total > 1e-300 && total.is_finite() {
            self.smoothed.iter_mut().for_each(|p| *p /= total);
        } else {
            self.filter.task_marginal(a, &mut self.smoothed);
        }
        Some(&self.smoothed)
    }
}
