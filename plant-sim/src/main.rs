//! The `plant-sim` command: the simulated plant's tools.
//!
//! Subcommands: `synth` (labelled synthetic trajectories for the recognizer) and `run` (the
//! plant process of the closed loop, `plant_sim::process`).

use clap::{Parser, Subcommand, ValueEnum};
use plant_sim::operator::{
    admittance_runs, AdmittanceRunConfig, Deviation, HandParams, MinJerkParams, OperatorModel,
    Script,
};
use plant_sim::plant::PlantConfig;
use plant_sim::process::{self, Clock, RunOptions};
use plant_sim::synthetic::{
    gesteme_sequences, gesteme_set_task, random_gestemes, task_runs, write_csv, GestemeKind,
    OperatorParams, SynthError,
};
use shm_types::services::ServiceNames;
use shm_types::task::{TaskDescription, TaskError};
use std::io::Write;
use std::path::PathBuf;
use std::process::ExitCode;
use teleop_cli::operator::{OperatorFlags, OperatorModelFlags, OperatorModelName};

/// The simulated plant of the assistive teleoperation loop: the PowerCube arm, the JR3
/// sensor, the scripted operator, and the paper's synthetic data.
#[derive(Debug, Parser)]
#[command(name = "plant-sim", version, propagate_version = true)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Write labelled synthetic trajectories (the paper's simulated operator, §4) as the
    /// recognizer's CSV: random gesteme sets, or runs of a task.
    #[command(
        long_about = "Write labelled synthetic trajectories as the recognizer's CSV.\n\n\
            The paper's simulated operator (§4) walks along a reference path: it aims at a \
            point farther than ξ ahead, averages that direction with its current one, adds \
            κ·Γ per component (Γ ~ N(0,1)) and steps δ·(1+2κΓ).\n\n\
            Gesteme mode (default): a random set of --gestemes K shapes drawn from \
            --set-seed, --samples N performances of each. Columns sequence,label,x,y (--dim 2) \
            or sequence,label,x,y,z (--dim 3); gesteme names g00, g01, …\n\n\
            Task mode (--task): --runs N performances of a task's states, in the trained \
            order or --order; columns sequence,label,state,x,y,z (label = gesteme, state = \
            task state). Task coordinates are metres: the default step is then 0.005.",
        after_help = "Examples:\n  \
            plant-sim synth --kind mixed --dim 2 --gestemes 25 --samples 5 --noise 0.2 \\\n    \
            --set-seed 1 --seed 10 --out train.csv\n  \
            plant-sim synth --kind mixed --dim 2 --gestemes 25 --samples 5 --noise 0.2 \\\n    \
            --set-seed 1 --seed 11 --out test.csv\n  \
            plant-sim synth --task five_state --runs 5 --seed 3 --out task.csv\n  \
            plant-sim synth --task planar --runs 2 --order S1,S2,S3,S1,S3,S2 --out unseen.csv\n  \
            plant-sim synth --task planar --runs 3 --operator hand --seed 1001 --out demo.csv"
    )]
    Synth(SynthArgs),
    /// Run the plant process of the closed loop: the clock of the loop. Publishes the
    /// plant state every tick on the run's iceoryx2 channels, applies the controller's
    /// commands, records latencies and ground truth.
    #[command(
        long_about = "Run the plant process of the closed loop (the loop's clock).\n\n\
            Publishes a state every tick on teleop/<prefix>/state, waits for the controller's \
            command (and, in lockstep, the recogniser's intent) answering it, steps the \
            simulated arm with the newest command. --clock lockstep steps only when both have \
            arrived (deterministic); --clock realtime keeps absolute deadlines at --rate and \
            counts late or missing commands. Writes ticks.csv and plant.json to --out.",
        after_help = "Example (normally started by `controller demo`):\n  \
            plant-sim run --prefix myrun --clock lockstep --duration 20 --out run/"
    )]
    Run(RunArgs),
    /// Play a recording (`--record FILE.mcap`) back as the plant, so that `controller run`
    /// and `recognizer run` re-run on recorded data; compare their answers with the
    /// recorded ones.
    #[command(
        long_about = "Play a recording back as the plant.\n\n\
            Publishes the recorded states on teleop/<prefix>/state with their sequence \
            numbers and contents, a fresh session id and END_OF_RUN on the last, paced like \
            `plant-sim run` (lockstep: the next state when the command and intent of this one \
            arrived; realtime: every period). Start `controller run` and `recognizer run` on \
            the same prefix (with the recording's task and model). Collects the new commands \
            and intents and writes the comparison with the recorded ones to --out/replay.json \
            (commands bit-identical, max |Δ joint velocity|, intent agreement); --record \
            records the re-run.",
        after_help = "Example:\n  \
            controller demo --duration 5 --out out/loop   # records out/loop/run.mcap\n  \
            recognizer run --prefix rp --model out/loop/model.json &\n  \
            controller run --prefix rp --clock lockstep &\n  \
            plant-sim replay out/loop/run.mcap --prefix rp --out out/replay"
    )]
    Replay(ReplayArgs),
}

#[derive(Debug, clap::Args)]
struct ReplayArgs {
    /// The recording (MCAP, from `plant-sim run --record` or `controller demo`).
    file: PathBuf,
    /// Run prefix of the iceoryx2 services (teleop/<prefix>/...) [default: a fresh one,
    /// printed]. (`--run` is the old name.)
    #[arg(long, value_name = "PREFIX", alias = "run")]
    prefix: Option<String>,
    /// Pacing: lockstep (deterministic) or realtime (the recording's rate).
    #[arg(long, value_enum, default_value = "lockstep")]
    clock: ClockArg,
    /// Directory for replay.json.
    #[arg(long)]
    out: Option<PathBuf>,
    /// Record the re-run in MCAP.
    #[arg(long, value_name = "FILE.mcap")]
    record: Option<PathBuf>,
    /// Seconds to wait for the peers to connect and, in lockstep, for each answer.
    #[arg(long, default_value_t = 20.0)]
    peer_timeout: f64,
}

#[derive(Debug, Clone, Copy, ValueEnum)]
enum ClockArg {
    Lockstep,
    Realtime,
}

#[derive(Debug, clap::Args)]
struct RunArgs {
    /// Run prefix of the iceoryx2 services (teleop/<prefix>/...).
    #[arg(long)]
    prefix: String,
    /// Pacing: lockstep (deterministic) or realtime (wall clock).
    #[arg(long, value_enum, default_value = "lockstep")]
    clock: ClockArg,
    /// Tick rate, Hz: 8000 (the JR3's sample rate) divided by a whole number, 100 … 8000
    /// (8000, 4000, 2000, 1600, 1000, 800, 500, 400, 320, 250, 200, 160, 125, 100).
    #[arg(long, default_value_t = 1000.0)]
    rate: f64,
    /// Simulated seconds to run (the operator's script repeats).
    #[arg(long, default_value_t = 20.0)]
    duration: f64,
    /// The task: builtin (planar, five_state, object3d) or a task file.
    #[arg(long, default_value = "planar")]
    task: String,
    /// Seed of the sensor's and the operator's noise.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// A deviation episode: ENTRY:LEAVE:RETURN:SIDE (script entry, fractions of the
    /// sub-task, a sideways offset in m, + to the left of the sub-task seen from above) or
    /// ENTRY:LEAVE:RETURN:DX,DY,DZ (a base-frame offset, m). Repeatable.
    #[arg(long, value_name = "E:L:R:SIDE|E:L:R:DX,DY,DZ")]
    deviation: Vec<String>,
    /// Directory for ticks.csv and plant.json.
    #[arg(long)]
    out: Option<PathBuf>,
    /// Seconds to wait for the peers to connect and, in lockstep, for each answer (then the
    /// arm is halted, the records written and the run ends with an error).
    #[arg(long, default_value_t = 20.0)]
    peer_timeout: f64,
    /// Where the arm starts: at the start of the path (joint positions by IK, the tool
    /// pointing down as at home) or at its home pose (the operator then first brings the
    /// tool to the path).
    #[arg(long, value_enum, default_value = "path")]
    start: StartArg,
    /// Pin the process to these CPUs (`taskset -c` syntax: 1, 0,2, 0-3) before it opens
    /// its channels; `controller demo` chooses them in realtime (`--cpus`).
    #[arg(long, value_name = "LIST")]
    cpu: Option<String>,
    /// The arm description file (docs/DRIVER.md, "The arm description file"); the
    /// controller must be given the same one [default: the PowerCube arm of
    /// assets/arms/powercube.json].
    #[arg(long, value_name = "FILE")]
    arm: Option<PathBuf>,
    /// Do not try mlockall and SCHED_FIFO.
    #[arg(long)]
    no_rt: bool,
    /// Record the run (state, command, intent and ground truth) in MCAP, readable in
    /// Foxglove and by `plant-sim replay` and `teleop-plot`.
    #[arg(long, value_name = "FILE.mcap")]
    record: Option<PathBuf>,
    /// Test only (`controller latency --inject`): a busy wait of this many ns added to
    /// every tick's publish (after the state's publication time is taken).
    #[arg(long, hide = true, default_value_t = 0)]
    inject_busy_ns: u64,
    /// Check every option (task, arm, deviation, rate, folders) and exit without running
    /// (`controller demo` does this before it trains anything).
    #[arg(long)]
    check: bool,
    #[command(flatten)]
    operator: OperatorFlags,
}

/// The plant's operator model from its flags (the min-jerk speed checked).
fn operator_model(flags: &OperatorModelFlags) -> Result<OperatorModel, SynthCommandError> {
    Ok(match flags.operator_model {
        OperatorModelName::Scripted => OperatorModel::Scripted,
        OperatorModelName::MinJerk => {
            teleop_cli::positive("--min-jerk-speed", flags.min_jerk_speed).map_err(option)?;
            OperatorModel::MinJerk(MinJerkParams {
                mean_speed: flags.min_jerk_speed,
                ..MinJerkParams::default()
            })
        }
    })
}

#[derive(Debug, Clone, Copy, ValueEnum)]
enum StartArg {
    Path,
    Home,
}

#[derive(Debug, Clone, Copy, ValueEnum)]
enum KindArg {
    Line,
    Circle,
    Mixed,
}

#[derive(Debug, clap::Args)]
struct SynthArgs {
    /// Kind of random gestemes: lines, circle arcs, or a mixture.
    #[arg(long, value_enum, default_value = "mixed")]
    kind: KindArg,
    /// Dimension of random gestemes: 2 (xy plane) or 3.
    #[arg(long, default_value_t = 2, value_parser = clap::value_parser!(u8).range(2..=3))]
    dim: u8,
    /// Number of gestemes in the random set (1 … 100).
    #[arg(long, default_value_t = 5)]
    gestemes: usize,
    /// Performances (sequences) per gesteme.
    #[arg(long, default_value_t = 5)]
    samples: usize,
    /// Noise level κ (paper: 0.15 by default, 0.2 in some experiments).
    #[arg(long, default_value_t = 0.15)]
    noise: f64,
    /// Step δ [default: 0.05 for gestemes (synthetic units), 0.005 for tasks (metres)].
    #[arg(long)]
    step: Option<f64>,
    /// Look-ahead ξ: the target is farther than this [default: 2δ].
    #[arg(long)]
    lookahead: Option<f64>,
    /// Seed of the random gesteme set: train and test files must share it.
    #[arg(long, default_value_t = 0)]
    set_seed: u64,
    /// Seed of the operator's noise.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Output CSV file ("-" for stdout).
    #[arg(long, default_value = "-")]
    out: PathBuf,
    /// Also save the random gesteme set as a task file (JSON, one state per gesteme).
    #[arg(long, value_name = "FILE.json")]
    set_out: Option<PathBuf>,
    /// Task mode: a builtin task (planar, five_state, object3d) or a task file.
    #[arg(long, value_name = "NAME|FILE")]
    task: Option<String>,
    /// Task mode: number of runs.
    #[arg(long, default_value_t = 5)]
    runs: usize,
    /// Task mode: the order of states, names or 0-based indices (e.g. S1,S2,S3,S1)
    /// [default: the trained order].
    #[arg(long, value_name = "S1,S2,...")]
    order: Option<String>,
    /// Task mode: who makes the runs — `paper`, the paper's synthetic walk, or `hand`, the
    /// loop's scripted hand pulling an admittance-controlled tool (assist off, no arm
    /// dynamics; δ is then the hand's lead, default 0.01 m): what the loop's recogniser
    /// sees.
    #[arg(long, value_enum, default_value = "paper")]
    operator: OperatorArg,
    /// With `--operator hand`: the tool's compliance, (m/s)/N.
    #[arg(long, default_value_t = 0.01)]
    compliance: f64,
    /// With `--operator hand`: which hand (`--operator-model`).
    #[command(flatten)]
    operator_model: OperatorModelFlags,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
enum OperatorArg {
    Paper,
    Hand,
}

/// What went wrong in `plant-sim synth`.
#[derive(Debug, thiserror::Error)]
enum SynthCommandError {
    /// The task could not be loaded or the order parsed.
    #[error("{0}")]
    Task(#[from] TaskError),
    /// The operator or the gesteme set was refused.
    #[error("{0}")]
    Synth(#[from] SynthError),
    /// Writing a file failed.
    #[error("cannot write {path}: {source}")]
    Write {
        path: String,
        source: std::io::Error,
    },
    /// An option makes no sense in this mode.
    #[error("{0}")]
    Usage(String),
}

fn main() -> ExitCode {
    teleop_cli::end_quietly_on_closed_stdout();
    let cli: Cli = teleop_cli::parse();
    let result = match cli.command {
        Command::Synth(args) => synth(&args),
        Command::Run(args) => run(&args),
        Command::Replay(args) => replay(&args),
    };
    teleop_cli::finish("plant-sim", result)
}

fn load_task(name: &str) -> Result<TaskDescription, SynthCommandError> {
    TaskDescription::builtin_or_file(name).map_err(|e| match e {
        TaskError::NotFound(_) => SynthCommandError::Usage(format!("--task {e}")),
        e => e.into(),
    })
}

fn option(e: teleop_cli::OptionError) -> SynthCommandError {
    SynthCommandError::Usage(e.to_string())
}

fn synth(args: &SynthArgs) -> Result<(), SynthCommandError> {
    // Every option before any work: a count of zero would write an empty file.
    teleop_cli::count("--samples", args.samples).map_err(option)?;
    teleop_cli::count("--runs", args.runs).map_err(option)?;
    teleop_cli::count("--gestemes", args.gestemes).map_err(option)?;
    teleop_cli::non_negative("--noise", args.noise).map_err(option)?;
    if let Some(step) = args.step {
        teleop_cli::positive("--step", step).map_err(option)?;
    }
    if let Some(xi) = args.lookahead {
        teleop_cli::positive("--lookahead", xi).map_err(option)?;
    }
    teleop_cli::positive("--compliance", args.compliance).map_err(option)?;
    teleop_cli::out_file("--out", &args.out).map_err(option)?;
    if let Some(p) = &args.set_out {
        teleop_cli::out_file("--set-out", p).map_err(option)?;
    }
    let hand = args.operator == OperatorArg::Hand;
    if !hand && args.operator_model.operator_model != OperatorModelName::Scripted {
        return Err(SynthCommandError::Usage(
            "--operator-model: only with --operator hand (the paper's walk has one operator)"
                .into(),
        ));
    }
    if hand && args.task.is_none() {
        return Err(SynthCommandError::Usage(
            "--operator hand performs a task: give --task".into(),
        ));
    }
    let default_step = match (hand, args.task.is_some()) {
        (true, _) => 0.01,
        (false, true) => 0.005,
        (false, false) => 0.05,
    };
    let mut params = OperatorParams::with_step(args.step.unwrap_or(default_step), args.noise);
    if let Some(xi) = args.lookahead {
        params.lookahead = xi;
    }
    let (sequences, gesteme_names, state_names, dim) = if let Some(task_name) = &args.task {
        if args.set_out.is_some() {
            return Err(SynthCommandError::Usage(
                "--set-out saves a random gesteme set; it does not apply with --task".into(),
            ));
        }
        let task = load_task(task_name)?;
        let order = match &args.order {
            Some(text) => task.parse_order(text)?,
            None => (0..task.states.len()).collect(),
        };
        let seqs = if hand {
            let config = AdmittanceRunConfig {
                compliance: args.compliance,
                operator_model: operator_model(&args.operator_model)?,
                ..AdmittanceRunConfig::default()
            };
            admittance_runs(
                &task,
                &order,
                args.runs,
                params,
                HandParams::default(),
                config,
                args.seed,
            )
            .map_err(|e| SynthCommandError::Usage(e.to_string()))?
        } else {
            task_runs(&task, &order, args.runs, params, args.seed)?
        };
        let g: Vec<String> = task.gestemes.iter().map(|g| g.name.clone()).collect();
        let s: Vec<String> = task.states.iter().map(|s| s.name.clone()).collect();
        (seqs, g, Some(s), 3)
    } else {
        if args.order.is_some() {
            return Err(SynthCommandError::Usage(
                "--order applies only with --task".into(),
            ));
        }
        let kind = match args.kind {
            KindArg::Line => GestemeKind::Line,
            KindArg::Circle => GestemeKind::Circle,
            KindArg::Mixed => GestemeKind::Mixed,
        };
        let dim = args.dim as usize;
        let set = random_gestemes(kind, dim, args.gestemes, args.set_seed)?;
        if let Some(path) = &args.set_out {
            let name = format!(
                "random {:?} set, {} gestemes, {dim}D, set seed {}",
                args.kind, args.gestemes, args.set_seed
            );
            let json = gesteme_set_task(&name, set.clone()).to_json();
            std::fs::write(path, json + "\n").map_err(|source| SynthCommandError::Write {
                path: path.display().to_string(),
                source,
            })?;
        }
        let seqs = gesteme_sequences(&set, args.samples, params, args.seed)?;
        let g: Vec<String> = set.into_iter().map(|g| g.name).collect();
        (seqs, g, None, dim)
    };

    let write_err = |source| SynthCommandError::Write {
        path: args.out.display().to_string(),
        source,
    };
    if args.out.as_os_str() == "-" {
        let stdout = std::io::stdout();
        let mut w = std::io::BufWriter::new(stdout.lock());
        write_csv(
            &mut w,
            &sequences,
            &gesteme_names,
            state_names.as_deref(),
            dim,
        )
        .and_then(|_| w.flush())
        .map_err(write_err)
    } else {
        let file = std::fs::File::create(&args.out).map_err(write_err)?;
        let mut w = std::io::BufWriter::new(file);
        write_csv(
            &mut w,
            &sequences,
            &gesteme_names,
            state_names.as_deref(),
            dim,
        )
        .and_then(|_| w.flush())
        .map_err(write_err)
    }
}

/// How a `--deviation` flag places its detour: a base-frame offset, or sideways.
enum DeviationOffset {
    /// `DX,DY,DZ`, m, in the base frame.
    Fixed([f64; 3]),
    /// `SIDE`, m, to the left of the sub-task (negative: right), [`Deviation::sideways`].
    Sideways(f64),
}

fn parse_deviation(text: &str) -> Result<(usize, f64, f64, DeviationOffset), String> {
    let bad = || {
        format!(
            "--deviation {text:?}: expected ENTRY:LEAVE:RETURN:SIDE or ENTRY:LEAVE:RETURN:DX,DY,DZ"
        )
    };
    let parts: Vec<&str> = text.split(':').collect();
    if parts.len() != 4 {
        return Err(bad());
    }
    let entry: usize = parts[0].parse().map_err(|_| bad())?;
    let leave_at: f64 = parts[1].parse().map_err(|_| bad())?;
    let return_at: f64 = parts[2].parse().map_err(|_| bad())?;
    let offset: Vec<f64> = parts[3]
        .split(',')
        .map(|v| v.parse::<f64>())
        .collect::<Result<_, _>>()
        .map_err(|_| bad())?;
    let offset = match offset[..] {
        [side] => DeviationOffset::Sideways(side),
        [dx, dy, dz] => DeviationOffset::Fixed([dx, dy, dz]),
        _ => return Err(bad()),
    };
    Ok((entry, leave_at, return_at, offset))
}

fn run(args: &RunArgs) -> Result<(), SynthCommandError> {
    let usage = SynthCommandError::Usage;
    if let (Some(list), false) = (&args.cpu, args.check) {
        // First, so that the recorder thread started later shares the pinning.
        shm_types::rt::pin_process("plant-sim", list).map_err(|e| usage(e.to_string()))?;
    }
    let task = load_task(&args.task)?;
    let names = ServiceNames::new(&args.prefix).map_err(|e| usage(format!("--prefix: {e}")))?;
    teleop_cli::sim_tick_rate("--rate", args.rate).map_err(option)?;
    teleop_cli::seconds("--duration", args.duration).map_err(option)?;
    let peer_timeout = teleop_cli::seconds("--peer-timeout", args.peer_timeout).map_err(option)?;
    if let Some(out) = &args.out {
        teleop_cli::out_dir("--out", out).map_err(option)?;
    }
    if let Some(file) = &args.record {
        teleop_cli::out_file("--record", file).map_err(option)?;
    }
    let mut script = Script::trained(&task);
    for d in &args.deviation {
        let (entry, leave_at, return_at, offset) = parse_deviation(d).map_err(usage)?;
        if entry >= script.entries.len() {
            return Err(usage(format!(
                "--deviation {d:?}: the script has {} entries",
                script.entries.len()
            )));
        }
        let dev = match offset {
            DeviationOffset::Fixed(offset) => Deviation {
                leave_at,
                return_at,
                offset,
            },
            DeviationOffset::Sideways(side) => {
                Deviation::sideways(&task, &script, entry, leave_at, return_at, side)
                    .map_err(|e| usage(format!("--deviation {d:?}: {e}")))?
            }
        };
        script = script.with_deviation(entry, dev);
    }
    let start_point = task.trained_path().point_at(0.0);
    let mut config = PlantConfig::new(task);
    if let Some(path) = &args.arm {
        config.arm =
            shm_types::arm::ArmDescription::load(path).map_err(|e| usage(e.to_string()))?;
    }
    if let StartArg::Path = args.start {
        config.start = Some(process::start_at(&config.arm, start_point).ok_or_else(|| {
            usage(format!(
                "no joint configuration puts the tool at the path's start {start_point:?}"
            ))
        })?);
    }
    config.script = script;
    config.seed = args.seed;
    let op = &args.operator;
    config.operator_model = operator_model(&op.model)?;
    teleop_cli::positive("--operator-step", op.operator_step).map_err(option)?;
    teleop_cli::non_negative("--operator-noise", op.operator_noise).map_err(option)?;
    let pause_every = teleop_cli::non_negative("--pause-every", op.pause_every).map_err(option)?;
    if pause_every > 0.0 && pause_every <= 1.0 {
        return Err(usage(format!(
            "--pause-every {pause_every}: a pause lasts 1 s, so at least 1 s between their starts (or 0: never)"
        )));
    }
    config.operator = OperatorParams::with_step(op.operator_step, op.operator_noise);
    if let Some(xi) = op.operator_lookahead {
        config.operator.lookahead =
            teleop_cli::positive("--operator-lookahead", xi).map_err(option)?;
    }
    config.hand.pause_every = pause_every;
    config.step_seconds = 1.0 / args.rate;
    if args.check {
        return Ok(());
    }
    shm_types::inject::set_busy_wait_ns(args.inject_busy_ns);
    let ticks = (args.duration * args.rate).round() as u64;
    let options = RunOptions {
        names,
        clock: match args.clock {
            ClockArg::Lockstep => Clock::Lockstep,
            ClockArg::Realtime => Clock::Realtime,
        },
        ticks,
        peer_timeout,
        out: args.out.clone(),
        realtime_scheduling: !args.no_rt,
        record: args
            .record
            .as_ref()
            .map(|path| plant_sim::recording::RecordTo {
                path: path.clone(),
                task_name: args.task.clone(),
                tool: "plant-sim run".into(),
            }),
    };
    shm_types::rt::install_shutdown_handler()
        .map_err(|e| usage(format!("cannot install the SIGINT/SIGTERM handler: {e}")))?;
    let counters = process::run(config, &options).map_err(|e| usage(e.to_string()))?;
    eprintln!(
        "plant-sim: {} ticks, {} deadline misses, {} commands missing, {} watchdog halts in \
         {} episodes (worst {} ticks after the last command); commands refused: {} \
         non-finite, {} duplicate, {} out-of-order, {} foreign",
        counters.ticks,
        counters.deadline_misses,
        counters.commands_missing,
        counters.watchdog_halts,
        counters.watchdog_trips,
        counters.worst_halt_delay_ticks,
        counters.commands_rejected,
        counters.duplicate_commands,
        counters.out_of_order_commands,
        counters.foreign_commands
    );
    Ok(())
}

fn replay(args: &ReplayArgs) -> Result<(), SynthCommandError> {
    let usage = SynthCommandError::Usage;
    let peer_timeout = teleop_cli::seconds("--peer-timeout", args.peer_timeout).map_err(option)?;
    if let Some(out) = &args.out {
        teleop_cli::out_dir("--out", out).map_err(option)?;
    }
    if let Some(file) = &args.record {
        teleop_cli::out_file("--record", file).map_err(option)?;
    }
    let prefix = args
        .prefix
        .clone()
        .unwrap_or_else(|| shm_types::services::unique_run_prefix("replay"));
    let names = ServiceNames::new(&prefix).map_err(|e| usage(format!("--prefix: {e}")))?;
    let recording = teleop_record::read(&args.file)
        .map_err(|e| usage(format!("{}: {e}", args.file.display())))?;
    if args.prefix.is_none() {
        eprintln!(
            "plant-sim replay: run prefix {prefix} (start `controller run --prefix {prefix}` and \
             `recognizer run --prefix {prefix}`)"
        );
    }
    let options = plant_sim::replay::ReplayOptions {
        names,
        clock: match args.clock {
            ClockArg::Lockstep => Clock::Lockstep,
            ClockArg::Realtime => Clock::Realtime,
        },
        peer_timeout,
        out: args.out.clone(),
        record: args
            .record
            .as_ref()
            .map(|path| plant_sim::recording::RecordTo {
                path: path.clone(),
                task_name: recording.info.task_name.clone(),
                tool: "plant-sim replay".into(),
            }),
    };
    let r = plant_sim::replay::replay(&recording, &options).map_err(|e| usage(e.to_string()))?;
    eprintln!(
        "plant-sim replay: {} states; {} of {} commands compared bit-identical (max |dv| {:e} rad/s); \
         intent agreement {}; {} deadline misses",
        r.ticks,
        r.commands_identical,
        r.commands_compared,
        r.max_joint_velocity_delta,
        r.intent_agreement
            .map_or("n/a".into(), |a| format!("{:.4}", a)),
        r.deadline_misses
    );
    Ok(())
}
