//! The experiment suite: one function per figure of the paper's evaluation.
//!
//! Every figure averages `trials` seeded trials (mean ± standard deviation), each trial
//! drawing its own gesteme set and its own training and held-out test performances
//! ([`crate::synth::TrialSeeds`]), and writes `<name>.csv` and `<name>.png` to the output
//! folder. Two recogniser variants are compared wherever it matters, labelled:
//!
//! - **paper** — the method as the paper writes it (recognizer's faithful settings);
//! - **ours** — the project's preset for the data, as it is;
//! - **default** — what `recognizer train` does without options: the preset, then model
//!   selection by cross-validation on the training runs (see [`Variant`]).

mod gestemes;
mod lhmm;
mod restarts;

pub use gestemes::{
    fig_gestemes, fig_noise, fig_online, fig_samples, fig_symbols, fig_targets, offline_trial,
    offline_trial_with, online_fraction_trial,
};
pub use gestemes::{LOW_NOISE, MEDIUM_NOISE};
pub use lhmm::{
    fig_five_state, fig_orders, five_state_setup, task_trial, task_trial_with, TaskSetup,
    TaskTrial, Trace,
};
pub use restarts::fig_restarts;

use crate::plot::PlotError;
use recognizer::features::{Features, Kind};
use recognizer::pipeline::{PipelineError, TrainConfig};
use recognizer::select::{select, Grid, Preset};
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
    /// Fewer points and at most 2 trials per point (a smoke run of every figure).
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

    /// A figure's result line: on stdout, whatever the progress setting (the CSV and PNG
    /// files hold the same figures).
    pub(crate) fn result(&self, msg: &str) {
        println!("{msg}");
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
    /// The paper's method as written (`recognizer::select::Preset::Paper`): 25 k-means
    /// centres (OD) or 10 bins (MD, MD-FT), one direction per resampling step of the
    /// median sample spacing, 4-state left-right gesteme HMMs, CUSUM restarts,
    /// winner-takes-all task input.
    Paper,
    /// The project's preset for the data (`Preset::Gestemes` for isolated gestemes,
    /// `Preset::Task` for tasks), trained as it is.
    Ours,
    /// What `recognizer train` does without options: the preset, then states, symbols and
    /// emission kernel chosen by cross-validation over the training runs
    /// (`recognizer::select`).
    Default,
}

impl Variant {
    /// Short label used in legends and CSV.
    pub fn label(self) -> &'static str {
        match self {
            Variant::Paper => "paper",
            Variant::Ours => "ours",
            Variant::Default => "default",
        }
    }

    /// The selection grid of this variant around `base` (Default only).
    pub fn grid(self, preset: Preset, base: &TrainConfig) -> Option<Grid> {
        (self == Variant::Default).then(|| Grid::around(preset, base))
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

/// The training settings of a variant with quantiser `kind` for isolated gestemes
/// (Default trains the same preset as Ours; its selection grid is [`Variant::grid`]).
pub fn train_config(variant: Variant, kind: Kind, dim: usize, seed: u64) -> TrainConfig {
    let preset = match variant {
        Variant::Paper => Preset::Paper,
        Variant::Ours | Variant::Default => Preset::Gestemes,
    };
    preset.config(kind, Features::Direction, dim, seed)
}

/// The training settings of a variant for the task experiments (OD front-end): the
/// library's task preset for Ours and Default (composed inference, single-step left-right
/// gesteme models with as many states as each gesteme's shortest demonstration has steps,
/// over 40 direction symbols with the direction kernel).
pub fn task_config(variant: Variant, seed: u64) -> TrainConfig {
    let preset = match variant {
        Variant::Paper => Preset::Paper,
        Variant::Ours | Variant::Default => Preset::Task,
    };
    preset.config(Kind::Od, Features::Direction, 3, seed)
}

/// Selects on the training set when `grid` is given (the Default variant), else `config`.
pub fn choose(
    train_set: &recognizer::data::Dataset,
    config: &TrainConfig,
    grid: Option<&Grid>,
) -> Result<TrainConfig, PipelineError> {
    match grid {
        None => Ok(*config),
        Some(g) => Ok(select(train_set, config, g, 5, 1, |_, _, _| {})?
            .best
            .config),
    }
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
