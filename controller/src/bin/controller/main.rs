//! `controller`: the controller process of the closed loop (`run`), the launcher of the
//! whole loop (`demo`) and its latency regression check (`latency`, which lives in the
//! latency-gate crate: this binary only dispatches to it, so that the benchmark can start
//! this very binary's `demo` and `latency-echo` as its processes).

mod demo;
mod summary;
mod view;
mod zenoh;

use clap::{Args, Parser, Subcommand, ValueEnum};
use controller::process::{self, ControllerLoop};
use controller::{AssistMode, Controller, ControllerConfig};
use shm_types::arm::ArmDescription;
use shm_types::services::ServiceNames;
use shm_types::task::TaskDescription;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

/// Admittance control with a probability-weighted virtual fixture: the controller process
/// of the closed loop, and the demo that runs the whole loop.
#[derive(Parser)]
#[command(name = "controller", version)]
struct Cli {
    #[command(subcommand)]
    command: Command,
    #[command(flatten)]
    verbosity: teleop_cli::Verbosity,
}

#[derive(Subcommand)]
enum Command {
    /// Run the controller process: answer every plant state on the run's iceoryx2
    /// channels with a joint velocity command, using the newest intent. A plant whose
    /// states carry another arm's identity (arm_id) is refused with an error.
    #[command(after_help = "Example (normally started by `controller demo`):\n  \
        controller run --prefix myrun --assist adaptive --clock lockstep")]
    Run(RunArgs),
    /// Run the whole loop: train a recogniser (unless --model), start the plant, the
    /// controller and the recogniser as three processes, then write a summary, histogram
    /// logs and plots to the run folder.
    #[command(after_help = "Example:\n  \
        cargo run --release -p controller -- demo --duration 20 --assist adaptive --out out/demo")]
    Demo(demo::DemoArgs),
    /// The latency regression gate: interleaved blocks of references (raw iceoryx2 round
    /// trip, a CPU kernel on each CPU) and the loop in realtime; each stage relative to its
    /// reference, compared with the baseline by a bootstrap interval and a noise
    /// threshold. Writes interval logs, latency.json and percentile plots. Exit status 1:
    /// a regression; 2: bad input (baseline version, missing rate or stage); 3: the
    /// measurement failed. See docs/LATENCY.md.
    #[command(after_help = "Examples:\n  \
        cargo run --release -p controller -- latency                      # short mode, CI\n  \
        cargo run --release -p controller -- latency --mode long --update-baseline\n  \
        controller latency --compare out/latency/latency.json --baseline docs/latency-baseline.json")]
    Latency(latency_gate::bench::LatencyArgs),
    /// The raw round trip's echo (started by `latency`).
    #[command(hide = true)]
    LatencyEcho(latency_gate::bench::EchoArgs),
}

/// The loop's pacing (`plant-sim run --clock`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum ClockArg {
    /// The plant steps when the tick's command and intent arrived: deterministic.
    Lockstep,
    /// Wall clock, absolute deadlines.
    Realtime,
}

impl ClockArg {
    fn name(self) -> &'static str {
        match self {
            ClockArg::Lockstep => "lockstep",
            ClockArg::Realtime => "realtime",
        }
    }
}

#[derive(Args)]
struct RunArgs {
    /// Run prefix of the iceoryx2 services (teleop/<prefix>/...).
    #[arg(long, required_unless_present = "print_config")]
    prefix: Option<String>,
    /// Print the configuration this run would use (the defaults, or --config with
    /// --assist applied) as JSON on stdout and exit: valid input to --config.
    #[arg(long)]
    print_config: bool,
    /// The plant's pacing (in lockstep the controller uses the intent of the previous
    /// state exactly, so runs repeat).
    #[arg(long, value_enum, default_value = "lockstep")]
    clock: ClockArg,
    /// Assist: off, hard or adaptive.
    #[arg(long, default_value = "adaptive")]
    assist: String,
    /// The task: builtin (planar, five_state, object3d) or a task file.
    #[arg(long, default_value = "planar")]
    task: String,
    /// Controller configuration JSON (every field optional).
    #[arg(long)]
    config: Option<PathBuf>,
    /// The arm description file (docs/DRIVER.md, "The arm description file"); the plant
    /// must drive the same arm (its states' arm_id) [default: the PowerCube arm of
    /// assets/arms/powercube.json].
    #[arg(long, value_name = "FILE")]
    arm: Option<PathBuf>,
    /// Exit with an error when no plant state comes for this many seconds (the plant is
    /// gone and did not come back).
    #[arg(long, default_value_t = 30.0)]
    idle_timeout: f64,
    /// Report the plant's state as stale (once, on stderr) after this many seconds without
    /// a state.
    #[arg(long, default_value_t = 0.05)]
    stale_after: f64,
    /// Pin the process to these CPUs (`taskset -c` syntax: 1, 0,2, 0-3) before it opens
    /// its channels; `controller demo` chooses them in realtime (`--cpus`).
    #[arg(long, value_name = "LIST")]
    cpu: Option<String>,
    /// Do not try mlockall and SCHED_FIFO.
    #[arg(long)]
    no_rt: bool,
    /// Per-tick work budget as a fraction of the plant's period, in (0, 1]: a realtime
    /// tick over it is counted (`budget_overruns`, also in each command).
    #[arg(long, default_value_t = shm_types::budget::Budget::DEFAULT_FRACTION)]
    budget: f64,
    /// Test only (`controller latency --inject`): a busy wait of this many ns added to
    /// every tick's compute (inside its measured compute time).
    #[arg(long, hide = true, default_value_t = 0)]
    inject_busy_ns: u64,
    /// The loop's tick rate, Hz, if known: a configuration that cannot work at it is
    /// refused before anything starts. Without it, the controller checks each plant
    /// session's period (the states carry it) and answers none of a session it cannot
    /// serve (saying why once).
    #[arg(long, value_name = "HZ")]
    rate: Option<f64>,
}

/// The controller's configuration for `controller run`: the `--config` file (or the
/// defaults) with the assist mode; without a file the halting mask suits the simulated
/// PowerCube. Checked with `ControllerConfig::validate` and, when the rate is known, at
/// its period (`ControllerConfig::at_period`).
pub fn load_config(
    file: Option<&Path>,
    mode: AssistMode,
    rate_hz: Option<f64>,
) -> Result<ControllerConfig, String> {
    let mut config = match file {
        Some(p) => {
            let text = std::fs::read_to_string(p)
                .map_err(|e| format!("--config {}: cannot read: {e}", p.display()))?;
            serde_json::from_str::<ControllerConfig>(&text)
                .map_err(|e| format!("--config {}: {e}", p.display()))?
        }
        None => ControllerConfig::default(),
    };
    config.fixture.mode = mode;
    if file.is_none() {
        // The simulated PowerCube reports HALTED on the tick after a halt command and at a
        // limit: both are answers to the controller's own commands, not faults. Halting on
        // them would latch the loop in a halt; only a module error halts here.
        config.safety.halted_status_mask = controller::joint_status::ERROR;
    }
    let from = file.map_or("the default configuration".to_string(), |p| {
        format!("--config {}", p.display())
    });
    config.validate().map_err(|e| format!("{from}: {e}"))?;
    if let Some(rate) = rate_hz {
        teleop_cli::positive("--rate", rate).map_err(|e| e.to_string())?;
        config
            .at_period(1.0 / rate)
            .map_err(|e| format!("{from} at --rate {rate}: {e}"))?;
    }
    Ok(config)
}

/// The arm description of `--arm FILE`, validated, or the builtin PowerCube arm.
pub fn load_arm(file: Option<&Path>) -> Result<ArmDescription, String> {
    match file {
        Some(path) => ArmDescription::load(path).map_err(|e| e.to_string()),
        None => Ok(ArmDescription::powercube()),
    }
}

/// A builtin task name or a task file; a name that is neither lists the builtin tasks.
pub fn load_task(name: &str) -> Result<TaskDescription, String> {
    TaskDescription::builtin_or_file(name).map_err(|e| match e {
        shm_types::task::TaskError::NotFound(_) => format!("--task {e}"),
        e => format!("--task {name}: {e}"),
    })
}

fn run(a: &RunArgs) -> Result<(), String> {
    let mode: AssistMode = a.assist.parse().map_err(|e| format!("--assist: {e}"))?;
    let config = load_config(a.config.as_deref(), mode, a.rate)?;
    if a.print_config {
        let json = serde_json::to_string_pretty(&config).map_err(|e| e.to_string())?;
        println!("{json}");
        return Ok(());
    }
    let prefix = a.prefix.as_deref().ok_or("--prefix is required")?;
    let budget = shm_types::budget::Budget::from_fraction("--budget", a.budget)
        .map_err(|e| e.to_string())?;
    let task = load_task(&a.task)?;
    let arm = load_arm(a.arm.as_deref())?;
    let idle_timeout =
        teleop_cli::seconds("--idle-timeout", a.idle_timeout).map_err(|e| e.to_string())?;
    let stale_after =
        teleop_cli::seconds("--stale-after", a.stale_after).map_err(|e| e.to_string())?;
    let names = ServiceNames::new(prefix).map_err(|e| format!("--prefix: {e}"))?;
    shm_types::inject::set_busy_wait_ns(a.inject_busy_ns);
    if let Some(list) = &a.cpu {
        shm_types::rt::pin_process("controller", list).map_err(|e| e.to_string())?;
    }
    shm_types::rt::install_shutdown_handler()
        .map_err(|e| format!("cannot install the SIGINT/SIGTERM handler: {e}"))?;
    let started = std::time::Instant::now();
    let ctl = Controller::new(config, arm, &task).map_err(|e| e.to_string())?;
    let built = started.elapsed();
    let node = shm_types::services::node("controller").map_err(|e| e.to_string())?;
    let clock = match a.clock {
        ClockArg::Lockstep => shm_types::serve::ClockMode::Lockstep,
        ClockArg::Realtime => shm_types::serve::ClockMode::Realtime,
    };
    let mut cl = ControllerLoop::new(ctl, &node, &names, clock).map_err(|e| e.to_string())?;
    cl.set_budget(budget);
    // Said once, before the first tick: how long a (re)started controller took to join.
    let ms = |d: std::time::Duration| d.as_secs_f64() * 1e3;
    eprintln!(
        "controller: ready in {:.1} ms (fixture and arm {:.1} ms, node and channels {:.1} ms)",
        ms(started.elapsed()),
        ms(built),
        ms(started.elapsed() - built)
    );
    let settings = process::RunSettings {
        idle_timeout,
        stale_after,
        realtime_scheduling: !a.no_rt,
    };
    let c = process::run_with(cl, &settings).map_err(|e| e.to_string())?;
    eprintln!(
        "controller: {} states answered, {} skipped, {} intents, {} halts sent; dropped: {} \
         duplicate, {} out-of-order, {} stale-session states, {} foreign and {} invalid \
         intents refused; {} ticks over the budget; {} sessions",
        c.answered,
        c.skipped_states,
        c.intents,
        c.halts_sent,
        c.duplicates,
        c.out_of_order,
        c.stale_sessions,
        c.foreign_intents,
        c.invalid_intents,
        c.budget_overruns,
        c.sessions
    );
    Ok(())
}

fn main() -> ExitCode {
    teleop_cli::end_quietly_on_closed_stdout();
    let cli: Cli = teleop_cli::parse();
    let result = match cli.command {
        Command::Run(a) => run(&a),
        Command::Demo(a) => demo::demo(&a, cli.verbosity.level()),
        Command::Latency(a) => {
            // Its own exit statuses: 1 a regression, 2 bad input, 3 a failed measurement.
            return match latency_gate::bench::run(&a) {
                Ok(()) => ExitCode::SUCCESS,
                Err(e) => {
                    eprintln!(
                        "controller: error: {}",
                        teleop_cli::one_line("controller", &e.to_string())
                    );
                    ExitCode::from(e.code())
                }
            };
        }
        Command::LatencyEcho(a) => latency_gate::bench::echo(&a),
    };
    teleop_cli::finish("controller", result)
}
