//! Discrete hidden Markov models λ = (π, A, B) with one or several independent emission
//! dimensions.
//!
//! A model has N states and D ≥ 1 emission dimensions; dimension d has M_d symbols and its
//! own emission matrix B_d (N × M_d). An observation is one symbol per dimension and
//! P(o | i) = Π_d B_d\[i\]\[o_d\]. D = 1 is the classic discrete HMM (the paper's OD front-end);
//! D > 1 is the paper's multi-dimensional MD HMM. One implementation serves both.
//!
//! A sequence of T observations is a flat slice of T·D symbols (observation-major).
//!
//! Numerics follow Rabiner: the forward variables are normalised every step, the
//! normaliser c_t = P(o_t | o_1…o_{t−1}) is kept, and log P(O | λ) = Σ_t ln c_t. An
//! observation the model cannot produce (c_t = 0) does not poison the recursion with NaN: it
//! costs [`IMPOSSIBLE_STEP_LOG_LIKELIHOOD`] and the state estimate carries on from the
//! prediction. Viterbi works in log space with the same floor for zero factors.
//!
//! Where things live:
//!
//! - `model` — [`Hmm`], [`EmissionTable`], [`HmmError`]: construction with every row
//!   checked, the accessors, emission probabilities, sequence checks. The model's JSON
//!   form is [`crate::model::HmmJson`]; only [`EmissionTable`] and [`Topology`] derive
//!   serde here.
//! - `inference` — [`Forward`], the forward step the online filters call per symbol, the
//!   forward pass, scoring ([`Hmm::log_likelihood`], [`Hmm::log_likelihoods`]), backward
//!   variables, posteriors, Viterbi, and the cache warm-up ([`touch_lines`], [`touch_all`]).
//! - `scoring` — the fixed-size SIMD scoring kernel behind the two scoring calls.
//! - `fitting` — [`Topology`], [`ParamMask`], [`FitOptions`], [`FitReport`]: random and
//!   segmental initialisation, Baum-Welch, floors, [`fit_with_restarts`].

mod fitting;
mod inference;
mod model;
mod scoring;

pub use fitting::{fit_with_restarts, FitOptions, FitReport, ParamMask, Topology};
pub use inference::{touch_all, touch_lines, Forward};
use model::{check_shape, normalise};
pub use model::{EmissionTable, Hmm, HmmError};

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

/// Models and samples the unit tests of every part share.
#[cfg(test)]
mod test_models {
    use super::Hmm;
    use rand::Rng;

    /// A three-state, three-symbol ergodic model.
    pub(super) fn tiny() -> Hmm {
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

    /// Draws a sequence of T symbols from a one-dimensional model.
    pub(super) fn sample<R: Rng>(h: &Hmm, t_len: usize, rng: &mut R) -> Vec<usize> {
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
