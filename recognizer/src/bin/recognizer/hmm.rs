//! `recognizer hmm`: score, decode, smooth or fit a single discrete HMM given as JSON.

use crate::print_json;
use clap::{Args, ValueEnum};
use recognizer::hmm::{FitOptions, Hmm, ParamMask, Topology};
use recognizer::model::{self, HmmJson};
use serde_json::json;
use std::path::PathBuf;

#[derive(Args)]
pub struct HmmArgs {
    /// What to compute.
    #[arg(value_enum)]
    action: HmmAction,
    /// Model JSON: {"start":[N], "trans":[[N]×N], "emit":[[M]×N]} (optional for fit).
    #[arg(long)]
    model: Option<PathBuf>,
    /// Observations JSON: {"sequences":[[symbol, …], …]}.
    #[arg(long)]
    obs: PathBuf,
    /// fit: Baum-Welch steps.
    #[arg(long, default_value_t = 100)]
    iterations: usize,
    /// fit: stop when the log-likelihood gains less than this (0 = run all iterations).
    #[arg(long, default_value_t = 0.0)]
    tol: f64,
    /// fit: raise emission probabilities below this after each step (0 = none).
    #[arg(long, default_value_t = 0.0)]
    emission_floor: f64,
    /// fit: hold a parameter fixed (repeatable).
    #[arg(long, value_enum)]
    fixed: Vec<Param>,
    /// fit without --model: number of states of the random initial model.
    #[arg(long)]
    states: Option<usize>,
    /// fit without --model: number of symbols (default: largest symbol + 1).
    #[arg(long)]
    symbols: Option<usize>,
    /// fit without --model: seed of the random initial model.
    #[arg(long, default_value_t = 0)]
    seed: u64,
}

#[derive(Clone, Copy, ValueEnum)]
pub enum HmmAction {
    /// log P(O | λ) per sequence.
    Score,
    /// Viterbi path and its log-probability per sequence.
    Decode,
    /// Posterior state probabilities per step.
    Posterior,
    /// Baum-Welch re-estimation.
    Fit,
}

#[derive(Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum Param {
    Start,
    Trans,
    Emit,
}

/// Symbols per chunk when scoring streams its observations: a few hundred KB, in cache.
const SCORE_CHUNK_SYMBOLS: usize = 1 << 15;

pub fn run_hmm(a: &HmmArgs) -> Result<(), String> {
    let loaded = match &a.model {
        Some(p) => Some(model::load_hmm(p).map_err(|e| e.to_string())?),
        None => None,
    };
    if let (HmmAction::Score, Some(hmm)) = (a.action, &loaded) {
        return score_streaming(a, hmm);
    }
    let obs =
        recognizer::obs::load(&a.obs, loaded.as_ref().map(Hmm::dims)).map_err(|e| e.to_string())?;
    let mut hmm = match loaded {
        Some(h) => h,
        None => {
            if !matches!(a.action, HmmAction::Fit) {
                return Err(
                    "--model is required (only `fit` can start from a random model)".into(),
                );
            }
            let n = a.states.ok_or("fit without --model needs --states N")?;
            let largest = obs.symbols.iter().copied().max().unwrap_or(0);
            let m = a.symbols.unwrap_or(largest + 1);
            if n == 0 || m == 0 {
                return Err("--states and --symbols must be at least 1".into());
            }
            use rand::SeedableRng;
            let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(a.seed);
            Hmm::random(n, &[m], Topology::Ergodic, &mut rng)
        }
    };
    for (i, s) in obs.iter().enumerate() {
        hmm.check_sequence(i, s)
            .map_err(|e| format!("{}: {e}", a.obs.display()))?;
    }
    let sequences: Vec<&[usize]> = obs.iter().collect();
    let n = hmm.n_states();
    match a.action {
        HmmAction::Score => {
            let ll = hmm.log_likelihoods(&sequences);
            print_json(&json!({ "log_likelihood": ll }))
        }
        HmmAction::Decode => {
            let (paths, lp): (Vec<Vec<usize>>, Vec<f64>) =
                sequences.iter().map(|s| hmm.viterbi(s)).unzip();
            print_json(&json!({ "paths": paths, "log_prob": lp }))
        }
        HmmAction::Posterior => {
            let post: Vec<Vec<Vec<f64>>> = sequences
                .iter()
                .map(|s| hmm.posteriors(s).chunks(n).map(<[f64]>::to_vec).collect())
                .collect();
            print_json(&json!({ "posteriors": post }))
        }
        HmmAction::Fit => {
            let tol_ok = a.tol.is_finite() && a.tol >= 0.0;
            let floor_ok = a.emission_floor.is_finite() && (0.0..1.0).contains(&a.emission_floor);
            if !(tol_ok && floor_ok) {
                return Err("--tol must be ≥ 0 and --emission-floor in [0, 1)".into());
            }
            let opts = FitOptions {
                iterations: a.iterations,
                tolerance: a.tol,
                emission_floor: a.emission_floor,
                mask: ParamMask {
                    start: !a.fixed.contains(&Param::Start),
                    trans: !a.fixed.contains(&Param::Trans),
                    emit: !a.fixed.contains(&Param::Emit),
                },
            };
            let report = hmm
                .fit(&sequences, &opts)
                .map_err(|e| format!("{}: {e}", a.obs.display()))?;
            print_json(&json!({
                "model": HmmJson::from_hmm(&hmm),
                "log_likelihood_history": report.log_likelihood_history,
            }))
        }
    }
}

/// `score`: the observations streamed chunk by chunk ([`recognizer::obs::stream`]), each
/// chunk's sequences checked and scored while in cache; the same values as scoring the
/// whole file at once (each sequence is scored on its own).
fn score_streaming(a: &HmmArgs, hmm: &Hmm) -> Result<(), String> {
    let mut ll = Vec::new();
    let mut each = |first: usize, chunk: &recognizer::obs::Observations| {
        for (i, s) in chunk.iter().enumerate() {
            hmm.check_sequence(first + i, s)
                .map_err(|e| recognizer::model::ModelError {
                    origin: a.obs.display().to_string(),
                    message: e.to_string(),
                })?;
        }
        let sequences: Vec<&[usize]> = chunk.iter().collect();
        ll.extend(hmm.log_likelihoods(&sequences));
        Ok(())
    };
    recognizer::obs::stream(&a.obs, Some(hmm.dims()), SCORE_CHUNK_SYMBOLS, &mut each)
        .map_err(|e| e.to_string())?;
    print_json(&json!({ "log_likelihood": ll }))
}
