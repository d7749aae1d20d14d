//! The model itself: λ = (π, A, B), built only through checks, and the errors that say
//! why a model or a sequence was refused.
//!
//! [`Hmm`] keeps two transposed copies next to the parameters (Aᵀ and the first
//! dimension's Bᵀ) for the forward step; every change to A or B goes through
//! `refresh_caches` so that they never disagree.

use serde::{Deserialize, Serialize};

use super::STOCHASTIC_TOLERANCE;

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
    pub(super) n: usize,
    /// π, N entries.
    pub(super) start: Vec<f64>,
    /// A, N × N row-major: trans[i·N + j] = P(j at t+1 | i at t).
    pub(super) trans: Vec<f64>,
    /// One emission table per dimension.
    pub(super) emit: Vec<EmissionTable>,
    /// Aᵀ (column j of A contiguous): the forward step's dot products read it.
    pub(super) trans_t: Vec<f64>,
    /// Bᵀ of the first dimension, M × N: the N emission probabilities of a symbol lie
    /// next to each other.
    pub(super) emit0_t: Vec<f64>,
}

/// One emission dimension: B_d, N × M row-major.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EmissionTable {
    /// Number of symbols M_d.
    pub symbols: usize,
    /// P(symbol k | state i) at [i·M + k].
    pub probs: Vec<f64>,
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
pub(super) fn normalise(row: &mut [f64]) {
    let sum: f64 = row.iter().sum();
    if sum > 0.0 {
        row.iter_mut().for_each(|v| *v /= sum);
    } else {
        let u = 1.0 / row.len() as f64;
        row.iter_mut().for_each(|v| *v = u);
    }
}

impl Hmm {
    pub(super) fn assemble(
        n: usize,
        start: Vec<f64>,
        trans: Vec<f64>,
        emit: Vec<EmissionTable>,
    ) -> Hmm {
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
    pub(super) fn refresh_caches(&mut self) {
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
}

pub(super) fn check_shape(index: usize, seq: &[usize], symbols: &[usize]) -> Result<(), HmmError> {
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

#[cfg(test)]
mod tests {
    use super::super::test_models::tiny;
    use super::{Hmm, HmmError};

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
}
