//! # recognizer — the layered HMM motion-intention recogniser
//!
//! The paper's LHMM (§3): at level 2 a bank of gesteme HMMs classifies the operator's
//! motion primitives from quantised motion directions; at level 1 a task HMM, whose states
//! are the operator's labelled sub-tasks, takes the winning gesteme as its observation and
//! gives the probability of every sub-task over time. Online, the gesteme models restart
//! when a gesteme ends, found by a CUSUM test on the best model's likelihood.
//!
//! The crate, bottom up:
//!
//! - [`hmm`] — discrete HMMs with one or several independent emission dimensions: scaled
//!   forward/backward, posteriors, Viterbi, Baum-Welch with held parameters and floors.
//! - [`features`] — front-ends: resampling to a spatial step, unit directions, and the
//!   three quantisers OD (k-means), MD (bins) and MD-FT (windowed FFT, then bins); `raw`
//!   features for other signals. One streaming [`features::Encoder`] serves offline and
//!   online use.
//! - [`cusum`] — the CUSUM-RLS change detector (eq. 2–3).
//! - [`bank`] — the gesteme bank: training, offline classification (by the symbols and,
//!   with [`bank::GestemeLength`], by how long the gesteme is), and the online bank
//!   with CUSUM restarts or Li & Okamura's starter/reset states (eq. 1).
//! - [`task`] — the task HMM: B counted from labels (eq. 5), π and A by Baum-Welch with B
//!   held; the online filter with winner-takes-all or soft input (the paper's layered
//!   inference; the default is [`composed`] inference over the same trained models).
//! - [`composed`] — composed inference: the task states expanded into their gesteme
//!   models and filtered as one flat HMM (our improvement beyond the paper; the default
//!   task input), and a fixed-lag smoother over it.
//! - [`rest`] — the rest cue: a stop near a sub-task's end hands it on to the next
//!   sub-task before the next one's slow start shows it (the closed loop's model).
//! - [`place`] — the place cue: where the tool is weighs the sub-tasks against each
//!   other, so the same gesteme in two sub-tasks is told apart by where it is done.
//! - [`lhmm`] — the two levels together, and [`lhmm::OnlineLhmm`], the per-sample engine.
//! - [`process`] — the recogniser process of the closed loop (`recognizer run`): per plant
//!   state over iceoryx2, overruns counted and skipped.
//! - [`data`], [`model`], [`obs`], [`pipeline`] — CSV datasets, JSON model files, observation
//!   files (a typed streaming parser), and the training
//!   and evaluation that the `recognizer` command runs.
//! - [`select`] — the presets (`paper`, and the project's best for gestemes and for
//!   tasks) and model selection by cross-validation over the training sequences.
//! - [`train`] — what `recognizer train` is asked for: a preset (or `loop`, the closed
//!   loop's) and the settings given on top of it, checked (an error names the field, the
//!   value and the rule) and resolved into the configuration and the selection grid.
//!
//! The per-symbol path ([`lhmm::OnlineLhmm::push_sample`]) does no heap allocation after
//! construction and costs O(K·N²) for K gestemes of N states.
//!
//! ```
//! use recognizer::hmm::Hmm;
//! // A two-state model of a coin that is sometimes biased.
//! let hmm = Hmm::new(
//!     vec![0.5, 0.5],
//!     vec![vec![0.9, 0.1], vec![0.1, 0.9]],
//!     vec![vec![vec![0.5, 0.5], vec![0.9, 0.1]]],
//! ).unwrap();
//! let seq = [0, 0, 0, 1, 0, 0];
//! let (path, log_p) = hmm.viterbi(&seq);
//! assert_eq!(path.len(), seq.len());
//! assert!(log_p < 0.0 && hmm.log_likelihood(&seq) > log_p);
//! ```
#![warn(missing_docs)]

pub mod bank;
pub mod composed;
pub mod cusum;
pub mod data;
pub mod features;
pub mod hmm;
pub mod lhmm;
pub mod model;
pub mod obs;
pub mod pipeline;
pub mod place;
pub mod process;
pub mod rest;
pub mod select;
pub mod task;
pub mod train;
