//! `teleop-plot`: the paper-style plots of a run folder or an MCAP recording.

use clap::Parser;
use std::path::PathBuf;
use std::process::ExitCode;

/// Draws the paper-style plots (Fig. 13/16/17) of a recorded run: lhmm.png (the log-
/// likelihood and the normalised probability of each task state with the true sub-task
/// shaded, and the gesteme layer's output), cusum.png (the CUSUM statistic, its alarms and
/// the true change times) and tool_path.png (the tool path against the reference).
#[derive(Debug, Parser)]
#[command(
    name = "teleop-plot",
    version,
    after_help = "Examples:\n  \
        cargo run --release -p controller -- demo --out out/loop   # writes out/loop/run.mcap\n  \
        cargo run --release -p teleop-plot -- out/loop\n  \
        cargo run --release -p teleop-plot -- run.mcap --out plots/"
)]
struct Cli {
    /// A run folder (holding run.mcap, as `controller demo` writes it) or an MCAP
    /// recording (`plant-sim run --record`).
    input: PathBuf,
    /// Directory for the PNGs [default: the run folder, or the recording's folder].
    #[arg(long)]
    out: Option<PathBuf>,
    /// The task file, when the recording neither embeds it nor names a builtin task.
    #[arg(long)]
    task: Option<PathBuf>,
    /// The CUSUM threshold h to draw in cusum.png [default: `restart.threshold` of the
    /// recogniser model, --model or the run folder's model.json; not drawn when unknown].
    #[arg(long, value_name = "H", allow_negative_numbers = true)]
    cusum_threshold: Option<f64>,
    /// The recogniser model the run used, for its CUSUM threshold [default: the run
    /// folder's model.json, when there is one].
    #[arg(long, value_name = "FILE")]
    model: Option<PathBuf>,
}

fn main() -> ExitCode {
    teleop_cli::end_quietly_on_closed_stdout();
    match run(&teleop_cli::parse::<Cli>()) {
        Ok(files) => {
            for f in files {
                println!("{}", f.display());
            }
            ExitCode::SUCCESS
        }
        Err(e) => teleop_cli::finish("teleop-plot", Err(e)),
    }
}

fn run(cli: &Cli) -> Result<Vec<PathBuf>, String> {
    let (file, default_out) = if cli.input.is_dir() {
        (cli.input.join("run.mcap"), cli.input.clone())
    } else {
        let dir = cli
            .input
            .parent()
            .filter(|p| !p.as_os_str().is_empty())
            .map_or_else(|| PathBuf::from("."), PathBuf::from);
        (cli.input.clone(), dir)
    };
    // Every option before the recording is read (it may be large).
    let cusum_given = cli
        .cusum_threshold
        .map(|h| teleop_cli::positive("--cusum-threshold", h))
        .transpose()
        .map_err(|e| e.to_string())?;
    if let Some(m) = &cli.model {
        teleop_cli::in_file("--model", m).map_err(|e| e.to_string())?;
    }
    if let Some(t) = &cli.task {
        teleop_cli::in_file("--task", t).map_err(|e| e.to_string())?;
    }
    let out = cli.out.clone().unwrap_or(default_out);
    teleop_cli::out_dir("--out", &out).map_err(|e| e.to_string())?;
    let recording = teleop_record::read(&file).map_err(|e| format!("{}: {e}", file.display()))?;
    let task = match &cli.task {
        Some(p) => shm_types::task::TaskDescription::load(p).map_err(|e| format!("--task: {e}"))?,
        None => recording.info.task().map_err(|e| {
            format!(
                "the recording's task {:?}: {e} (give it with --task FILE)",
                recording.info.task_name
            )
        })?,
    };
    let cusum_threshold = match (cusum_given, &cli.model) {
        (Some(h), _) => Some(h),
        (None, Some(model)) => Some(
            teleop_plot::recording::cusum_threshold_of_model(model).ok_or_else(|| {
                format!(
                    "{}: no CUSUM threshold (restart.threshold) in this model",
                    model.display()
                )
            })?,
        ),
        (None, None) if cli.input.is_dir() => {
            teleop_plot::recording::cusum_threshold_of_model(&cli.input.join("model.json"))
        }
        (None, None) => None,
    };
    let options = teleop_plot::recording::PlotOptions { cusum_threshold };
    teleop_plot::recording::plot_recording_with(&recording, &task, &out, &options)
        .map(|p| p.files)
        .map_err(|e| e.to_string())
}
