//! The experiment suite: one function per figure of the paper's evaluation.
//!
//! Every figure averages `trials` seeded trials (mean ± standard deviation), each trial
//! drawing its own gesteme set and its own training and held-out test performances
//! ([`crate::synth::TrialSeeds`]), and writes `<name>.csv` and `<name>.png` to the output
//! folder. Two recogniser variants are compared wherever it matters, labelled:
//!
//! - **paper** — the method as the paper writes it (recognizer's faithful settings);
//! - **ours** — the improved defaults (see [`Variant`]).

mod gestemes;
mod lhmm;
mod restarts;

pub use gestemes::{
    fig_gestemes, fig_noise, fig_online, fig_samples, fig_symbols, fig_targets, offline_trial,
    online_fraction_trial,
};
pub use gestemes::{LOW_NOISE, MEDIUM_NOISE};
pub use lhmm::{
    fig_five_state, fig_orders, five_state_setup, task_trial, TaskSetup, TaskTrial, Trace,
};
pub use restarts::fig_restarts;

use crate::plot::PlotError;
use recognizer::bank::{BankConfig, RestartMode};
use recognizer::features::{Features, FrontEndConfig, Kind};
use recognizer::hmm::Topology;
use recognizer::pipeline::{PipelineError, TrainConfig};
use recognizer::task::{TaskConfig, TaskInput};
use std::path::PathBuf;
use std::time::Instant;

/// Why an experiment failed.
#[derive(Debug, thiserror::Error)]
pub enum ExperimentError {
    /// The synthetic data could not be made.
    #[error("synthetic data: {0}")]
    Synth(#[from] plant_sim::synthetic::SynthError),
    /// Training or evaluation failed.
    #[error("recognizer: {0}")]
    Pipeline(#[from] PipelineError),
    /// A task could not be loaded.
    #[error("task: {0}")]
    Task(#[from] shm_types::task::TaskError),
    /// Output could not be written.
    #[error("{0}")]
    Plot(#[from] PlotError),
    /// The output folder could not be made.
    #[error("{path}: {source}")]
    Io {
        /// The folder.
        path: String,
        /// Why.
        source: std::io::Error,
    },
}

/// Settings shared by all figures.
#[derive(Debug, Clone)]
pub struct Options {
    /// Output folder.
    pub out: PathBuf,
    /// Trials per point.
    pub trials: usize,
    /// Fewer points and trials: the whole suite in well under a minute.
    pub quick: bool,
    /// Base seed of every trial.
    pub seed: u64,
    /// Worker threads.
    pub workers: usize,
    /// Print progress on stderr.
    pub progress: bool,
}

impl Options {
    /// Defaults: `out/experiments`, 10 trials, all cores, progress on.
    pub fn new(out: impl Into<PathBuf>) -> Options {
        Options {
            out: out.into(),
            trials: 10,
            quick: false,
            seed: 0,
            workers: std::thread::available_parallelism().map_or(1, |n| n.get()),
            progress: true,
        }
    }

    /// Trials per point (quick mode: at most 2).
    pub fn trials(&self) -> usize {
        if self.quick {
            self.trials.clamp(1, 2)
        } else {
            self.trials.max(1)
        }
    }

    pub(crate) fn path(&self, file: &str) -> PathBuf {
        self.out.join(file)
    }

    pub(crate) fn say(&self, msg: &str) {
        if self.progress {
            eprintln!("{msg}");
        }
    }

    /// A progress callback for [`crate::parallel::map`] that prints every ~10 %.
    pub(crate) fn ticker<'a>(&'a self, name: &'a str) -> impl Fn(usize, usize) + Sync + 'a {
        let start = Instant::now();
        move |done, total| {
            if self.progress && (done == total || done % (total / 10).max(1) == 0) {
                eprintln!(
                    "  {name}: {done}/{total} trials ({:.1} s)",
                    start.elapsed().as_secs_f64()
                );
            }
        }
    }
}

/// Which recogniser settings.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Variant {
    /// The paper's method as written: 25 k-means centres (OD) or 10 bins (MD, MD-FT), one
    /// direction per resampling step of the median sample spacing, 4-state left-right
    /// gesteme HMMs, CUSUM restarts, winner-takes-all task input.
    Paper,
    /// Our improved defaults (see `recognizer`'s defaults and docs/EXPERIMENTS.md).
    Ours,
}

impl Variant {
    /// Short label used in legends and CSV.
    pub fn label(self) -> &'static str {
        match self {
            Variant::Paper => "paper",
            Variant::Ours => "ours",
        }
    }
}

/// Label of a quantiser family.
pub fn kind_label(kind: Kind) -> &'static str {
    match kind {
        Kind::Od => "OD",
        Kind::Md => "MD",
        Kind::MdFt => "MD-FT",
    }
}

/// Gesteme-model states of our variant for tasks (left-right, single steps: every state
/// is visited, which gives each gesteme a minimum duration inside the composed model; the
/// task runs' gestemes last 20–31 chords of 5 mm).
pub const OURS_STATES: usize = 20;

/// OD direction symbols of our variant for tasks: finer than the paper's 25, which the
/// emission kernel makes affordable with three training runs.
pub const OURS_TASK_SYMBOLS: usize = 40;

/// Angular width (rad, ≈ 11°) of the von Mises kernel that spreads our task models'
/// emissions over neighbouring directions (`recognizer::bank::smooth_direction_emissions`).
pub const OURS_EMISSION_KERNEL: f64 = 0.2;

/// The training settings of a variant with quantiser `kind` for isolated gestemes. Ours:
/// 3-state models, emission floor [`OURS_GESTEME_FLOOR`], 20 OD centres in 2D.
pub fn train_config(variant: Variant, kind: Kind, dim: usize, seed: u64) -> TrainConfig {
    let mut front = FrontEndConfig::new(kind, Features::Direction);
    front.seed = seed;
    let bank = BankConfig {
        seed,
        ..BankConfig::default()
    };
    let config = TrainConfig {
        front,
        bank,
        restart: RestartMode::default(),
        task: TaskConfig::default(),
        task_input: TaskInput::Winner,
    };
    match variant {
        Variant::Paper => config,
        Variant::Ours => {
            let mut c = config;
            c.bank.states = 3;
            c.bank.fit.emission_floor = OURS_GESTEME_FLOOR;
            // Fewer centres generalise better on the circle of 2D directions; the sphere of
            // 3D directions needs the paper's 25.
            if kind == Kind::Od && dim == 2 {
                c.front.symbols = 20;
            }
            c
        }
    }
}

/// The emission floor of our gesteme models for large random sets: it keeps a model from
/// ruling out a direction its five training runs happened not to show.
pub const OURS_GESTEME_FLOOR: f64 = 0.03;

/// The training settings of a variant for the task experiments (OD front-end). Ours =
/// the library's default task input (composed inference) with 20-state single-step
/// left-right gesteme models over 40 direction symbols, their emissions spread by the
/// direction kernel (chosen on `--seed 100`; the suite reports `--seed 0`).
pub fn task_config(variant: Variant, seed: u64) -> TrainConfig {
    let mut c = train_config(Variant::Paper, Kind::Od, 3, seed);
    if variant == Variant::Ours {
        c.task_input = TaskInput::Composed;
        c.bank.states = OURS_STATES;
        c.bank.topology = Topology::LeftRight { max_jump: 1 };
        c.front.symbols = OURS_TASK_SYMBOLS;
        c.bank.emission_kernel = Some(OURS_EMISSION_KERNEL);
    }
    c
}

/// Runs every figure.
pub fn run_all(opts: &Options) -> Result<(), ExperimentError> {
    fig_gestemes(opts)?;
    fig_samples(opts)?;
    fig_noise(opts)?;
    fig_symbols(opts)?;
    fig_online(opts)?;
    fig_targets(opts)?;
    fig_five_state(opts)?;
    fig_orders(opts)?;
    fig_restarts(opts)?;
    Ok(())
}

pub(crate) fn ensure_out(opts: &Options) -> Result<(), ExperimentError> {
    std::fs::create_dir_all(&opts.out).map_err(|source| ExperimentError::Io {
        path: opts.out.display().to_string(),
        source,
    })
}

/// Formats a number for CSV.
pub(crate) fn f(v: f64) -> String {
    format!("{v:.4}")
}
