//! `recognizer`: the offline tools of the layered HMM recogniser (and, with the closed
//! loop, the real-time process).
//!
//! One module per subcommand, each its flags (clap) and what it prints; the work is the
//! library's.

mod demo;
mod eval;
mod hmm;
mod run;
mod trace;
mod train;

use clap::{Parser, Subcommand};
use std::process::ExitCode;

#[derive(Parser)]
#[command(
    name = "recognizer",
    version,
    about = "Layered HMM motion-intention recogniser: train, evaluate and inspect models",
    long_about = "Layered HMM motion-intention recogniser (gesteme HMM bank + task HMM + CUSUM \
restarts).\n\nData files are CSV with columns `sequence`, `label`, optional `state`, then \
numeric channels (x, y[, z]). Model files are versioned JSON. Formats: docs/RECOGNIZER.md."
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
    #[command(flatten)]
    verbosity: teleop_cli::Verbosity,
}

#[derive(Subcommand)]
enum Command {
    /// Score, decode, smooth or fit a single discrete HMM given as JSON.
    Hmm(hmm::HmmArgs),
    /// Train a gesteme bank (or, with a `state` column, a whole LHMM) from a CSV file.
    Train(train::TrainArgs),
    /// Evaluate a model on a CSV file: accuracy, confusion, online and task-state accuracy.
    Eval(eval::EvalArgs),
    /// Train and evaluate on the shipped example data (the offline main job).
    Demo(demo::DemoArgs),
    /// Run the online engine over a CSV file and print, per sample, what it recognised
    /// (CSV on stdout: the data for plots of state probabilities and the CUSUM test).
    Trace(trace::TraceArgs),
    /// Run the recogniser process of the closed loop: read each plant state on the run's
    /// iceoryx2 channels, update the LHMM with the tool position, publish the intent.
    #[command(after_help = "Example (normally started by `controller demo`):\n  \
        recognizer run --prefix myrun --model model.json")]
    Run(run::RunArgs),
}

fn main() -> ExitCode {
    teleop_cli::end_quietly_on_closed_stdout();
    let cli: Cli = teleop_cli::parse();
    let level = cli.verbosity.level();
    let result = match cli.command {
        Command::Hmm(a) => hmm::run_hmm(&a),
        Command::Train(a) => train::run_train(&a, level),
        Command::Eval(a) => eval::run_eval(&a),
        Command::Demo(a) => demo::run_demo(&a, level),
        Command::Run(a) => run::run_process(&a),
        Command::Trace(a) => trace::run_trace(&a),
    };
    teleop_cli::finish("recognizer", result)
}

/// Prints `value` as one line of JSON on stdout.
fn print_json(value: &serde_json::Value) -> Result<(), String> {
    println!(
        "{}",
        serde_json::to_string(value).map_err(|e| e.to_string())?
    );
    Ok(())
}
