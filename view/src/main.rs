//! `teleop-view`: a running loop, live, in Foxglove (see the library's documentation).

use clap::Parser;
use shm_types::arm::ArmDescription;
use shm_types::task::TaskDescription;
use std::io::Write;
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Duration;
use teleop_view::{parse_listen, LiveView, ViewConfig};

/// Serves a running loop over the Foxglove WebSocket protocol: the arm, the tool, the force,
/// the reference path and the active fixture in 3D; the state probabilities, the CUSUM
/// statistic and the fixture weight as plots; the loop's warnings as log lines. Read-only:
/// never a publisher, never slowing the loop.
#[derive(Debug, Parser)]
#[command(
    name = "teleop-view",
    version,
    after_help = "In Foxglove: Open connection → Foxglove WebSocket → ws://127.0.0.1:8765, then \
        import the layout assets/foxglove/teleop-layout.json.\n\
        The realtime demo prints its run prefix; `controller demo --view` starts this beside the loop."
)]
struct Cli {
    /// The loop's run prefix (`teleop-topic list` shows the running ones).
    #[arg(long)]
    prefix: String,
    /// Where to serve, HOST:PORT (port 0: a free port, printed).
    #[arg(long, default_value = "127.0.0.1:8765")]
    listen: String,
    /// Frames of the 3D scene per second (wall clock); plots get every message.
    #[arg(long, default_value_t = 60.0)]
    scene_hz: f64,
    /// The loop's task: a builtin name (planar, five_state, object3d) or a task file.
    #[arg(long, default_value = "planar")]
    task: String,
    /// The arm description file [default: the builtin PowerCube arm].
    #[arg(long, value_name = "FILE")]
    arm: Option<PathBuf>,
    /// Seconds to wait for the run's channels to appear.
    #[arg(long, default_value_t = 30.0)]
    wait: f64,
    /// Seconds to keep serving after the run's last state.
    #[arg(long, default_value_t = 2.0)]
    linger: f64,
}

fn seconds(option: &str, v: f64) -> Result<Duration, String> {
    if v.is_finite() && (0.0..1e7).contains(&v) {
        Ok(Duration::from_secs_f64(v))
    } else {
        Err(format!(
            "--{option} {v}: must be a finite number of seconds ≥ 0"
        ))
    }
}

fn run(cli: Cli) -> Result<(), String> {
    let task = match cli.task.as_str() {
        "planar" | "five_state" | "object3d" => TaskDescription::builtin(&cli.task),
        file => TaskDescription::load(std::path::Path::new(file)),
    }
    .map_err(|e| e.to_string())?;
    let arm = match &cli.arm {
        Some(p) => ArmDescription::load(p).map_err(|e| e.to_string())?,
        None => ArmDescription::powercube(),
    };
    let config = ViewConfig {
        prefix: cli.prefix,
        listen: parse_listen(&cli.listen).map_err(|e| e.to_string())?,
        scene_hz: cli.scene_hz,
        arm,
        task,
        wait: seconds("wait", cli.wait)?,
        linger: seconds("linger", cli.linger)?,
    };
    // Before the server's threads start: they inherit the lowest priority.
    let _ = shm_types::rt::lower_to_idle();
    let view = LiveView::bind(config).map_err(|e| e.to_string())?;
    let mut out = std::io::stdout();
    // The one line on stdout: what a launcher waits for.
    let _ = writeln!(out, "teleop-view: listening on {}", view.url());
    let _ = out.flush();
    view.run().map_err(|e| e.to_string())
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    shm_types::rt::install_shutdown_handler().ok();
    match run(cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("teleop-view: {e}");
            ExitCode::FAILURE
        }
    }
}
