//! `experiments`: the paper's evaluation, one subcommand per figure (see docs/EXPERIMENTS.md).

use clap::{Parser, Subcommand};
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Instant;
use teleop_tests::experiments::{self, ExperimentError, Options};

/// Reproduce the paper's evaluation on synthetic data: CSV + PNG per figure.
#[derive(Parser)]
#[command(version, about)]
struct Cli {
    #[command(subcommand)]
    figure: Figure,
    /// Output folder.
    #[arg(long, global = true, default_value = "out/experiments")]
    out: PathBuf,
    /// Seeded trials per point (mean ± std).
    #[arg(long, global = true, default_value_t = 10)]
    trials: usize,
    /// Fewer points and at most 2 trials per point: a smoke run of every figure.
    #[arg(long, global = true)]
    quick: bool,
    /// Base seed of all trials.
    #[arg(long, global = true, default_value_t = 0)]
    seed: u64,
    /// Worker threads [default: all cores].
    #[arg(long, global = true)]
    jobs: Option<usize>,
    #[command(flatten)]
    verbosity: teleop_cli::Verbosity,
}

#[derive(Subcommand, Clone, Copy)]
enum Figure {
    /// Accuracy vs number of gestemes 1…25 (Fig. 5 left, 8, 9).
    Gestemes,
    /// Accuracy vs training samples 1…10 (Fig. 5 right).
    Samples,
    /// Accuracy vs noise κ 0.05…0.55 (Fig. 6, 7).
    Noise,
    /// Accuracy vs number of symbols (Fig. 10, 11).
    Symbols,
    /// Online accuracy vs share of the gesteme observed (Fig. 12).
    Online,
    /// The offline targets: 25 mixed 2D gestemes at κ = 0.2 and 0.3.
    Targets,
    /// The LHMM on the 5-state task: state probabilities, gesteme layer, margin vs a flat HMM (Fig. 13).
    FiveState,
    /// Trained and unseen order of the planar task, delay after each change (Fig. 17).
    Orders,
    /// Online restarts, CUSUM-RLS vs starter/reset: change-time error and delay (Fig. 3, 16).
    Restarts,
    /// Every figure.
    All,
}

/// What went wrong: a bad option, or the experiment.
#[derive(Debug, thiserror::Error)]
enum Error {
    #[error("{0}")]
    Option(#[from] teleop_cli::OptionError),
    #[error("{0}")]
    Experiment(#[from] ExperimentError),
}

fn run(cli: &Cli) -> Result<(), Error> {
    teleop_cli::count("--trials", cli.trials)?;
    if let Some(j) = cli.jobs {
        teleop_cli::count("--jobs", j)?;
    }
    teleop_cli::out_dir("--out", &cli.out)?;
    let mut opts = Options::new(&cli.out);
    opts.progress = cli.verbosity.level() > teleop_cli::Level::Quiet;
    opts.trials = cli.trials;
    opts.quick = cli.quick;
    opts.seed = cli.seed;
    if let Some(j) = cli.jobs {
        opts.workers = j.max(1);
    }
    Ok(match cli.figure {
        Figure::Gestemes => experiments::fig_gestemes(&opts),
        Figure::Samples => experiments::fig_samples(&opts),
        Figure::Noise => experiments::fig_noise(&opts),
        Figure::Symbols => experiments::fig_symbols(&opts),
        Figure::Online => experiments::fig_online(&opts),
        Figure::Targets => experiments::fig_targets(&opts),
        Figure::FiveState => experiments::fig_five_state(&opts),
        Figure::Orders => experiments::fig_orders(&opts),
        Figure::Restarts => experiments::fig_restarts(&opts),
        Figure::All => experiments::run_all(&opts),
    }?)
}

fn main() -> ExitCode {
    let cli: Cli = teleop_cli::parse();
    let start = Instant::now();
    let result = run(&cli);
    if result.is_ok() && cli.verbosity.level() > teleop_cli::Level::Quiet {
        eprintln!(
            "done in {:.1} s; results in {}",
            start.elapsed().as_secs_f64(),
            cli.out.display()
        );
    }
    teleop_cli::finish("experiments", result)
}
