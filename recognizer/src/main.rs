//! `recognizer`: the offline tools of the layered HMM recogniser (and, with the closed
//! loop, the real-time process).

use clap::{Args, Parser, Subcommand, ValueEnum};
use recognizer::bank::{Init, RestartMode};
use recognizer::cusum::CusumConfig;
use recognizer::data::Dataset;
use recognizer::features::{Features, Kind};
use recognizer::hmm::{FitOptions, Hmm, ParamMask, Topology};
use recognizer::model::{self, HmmJson};
use recognizer::pipeline::{self, EvalReport, TrainConfig};
use recognizer::select::{self, Grid, Preset};
use recognizer::task::{FreeMotion, TaskConfig, TaskInput};
use serde_json::json;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use teleop_cli::Level;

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
    Hmm(HmmArgs),
    /// Train a gesteme bank (or, with a `state` column, a whole LHMM) from a CSV file.
    Train(TrainArgs),
    /// Evaluate a model on a CSV file: accuracy, confusion, online and task-state accuracy.
    Eval(EvalArgs),
    /// Train and evaluate on the shipped example data (the offline main job).
    Demo(DemoArgs),
    /// Run the online engine over a CSV file and print, per sample, what it recognised
    /// (CSV on stdout: the data for plots of state probabilities and the CUSUM test).
    Trace(TraceArgs),
    /// Run the recogniser process of the closed loop: read each plant state on the run's
    /// iceoryx2 channels, update the LHMM with the tool position, publish the intent.
    #[command(after_help = "Example (normally started by `controller demo`):\n  \
        recognizer run --prefix myrun --model model.json")]
    Run(RunArgs),
}

#[derive(Args)]
struct RunArgs {
    /// Run prefix of the iceoryx2 services (teleop/<prefix>/...).
    #[arg(long)]
    prefix: String,
    /// Model JSON written by `recognizer train` (with a task layer, x,y,z channels).
    #[arg(long)]
    model: PathBuf,
    /// Exit with an error when no plant state comes for this many seconds (the plant is
    /// gone and did not come back).
    #[arg(long, default_value_t = 30.0)]
    idle_timeout: f64,
    /// Report the plant's state as stale (once, on stderr) after this many seconds without
    /// a state.
    #[arg(long, default_value_t = 0.05)]
    stale_after: f64,
    /// The plant's pacing: lockstep (woken by each state: the plant waits for the intent)
    /// or realtime (reads each state half a period after it was due, off the controller's
    /// state → command path).
    #[arg(long, value_enum, default_value = "lockstep")]
    clock: ClockArg,
    /// Pin the process to these CPUs (`taskset -c` syntax: 1, 0,2, 0-3) before it opens
    /// its channels; `controller demo` chooses them in realtime (`--cpus`).
    #[arg(long, value_name = "LIST")]
    cpu: Option<String>,
    /// Do not try mlockall and SCHED_FIFO.
    #[arg(long)]
    no_rt: bool,
    /// Per-tick work budget as a fraction of the plant's period, in (0, 1] (realtime:
    /// a CUSUM replay that does not fit is spread over the next ticks, and every tick
    /// over the budget is counted; lockstep has no deadline).
    #[arg(long, default_value_t = shm_types::budget::Budget::DEFAULT_FRACTION)]
    budget: f64,
    /// Test only (`controller latency --inject`): a busy wait of this many ns added to
    /// every tick's compute (inside its measured compute time).
    #[arg(long, hide = true, default_value_t = 0)]
    inject_busy_ns: u64,
    /// Check every option (the model above all) and exit without running (`controller
    /// demo` does this before it starts anything).
    #[arg(long)]
    check: bool,
}

/// The loop's pacing (`plant-sim run --clock`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
enum ClockArg {
    /// The plant steps when the tick's command and intent arrived.
    Lockstep,
    /// Wall clock, absolute deadlines.
    Realtime,
}

fn run_process(a: &RunArgs) -> Result<(), String> {
    use recognizer::process::{self, RecognizerLoop};
    if let (Some(list), false) = (&a.cpu, a.check) {
        shm_types::rt::pin_process("recognizer", list).map_err(|e| e.to_string())?;
    }
    let budget = shm_types::budget::Budget::from_fraction("--budget", a.budget)
        .map_err(|e| e.to_string())?;
    let idle_timeout =
        teleop_cli::seconds("--idle-timeout", a.idle_timeout).map_err(|e| e.to_string())?;
    let stale_after =
        teleop_cli::seconds("--stale-after", a.stale_after).map_err(|e| e.to_string())?;
    let model = model::load_lhmm(&a.model).map_err(|e| format!("--model: {e}"))?;
    let names =
        shm_types::services::ServiceNames::new(&a.prefix).map_err(|e| format!("--prefix: {e}"))?;
    if a.check {
        return Ok(());
    }
    shm_types::inject::set_busy_wait_ns(a.inject_busy_ns);
    shm_types::rt::install_shutdown_handler()
        .map_err(|e| format!("cannot install the SIGINT/SIGTERM handler: {e}"))?;
    let node = shm_types::services::node("recognizer").map_err(|e| e.to_string())?;
    let schedule = match a.clock {
        ClockArg::Lockstep => shm_types::serve::ClockMode::Lockstep,
        ClockArg::Realtime => shm_types::serve::ClockMode::Realtime,
    };
    let mut rl = RecognizerLoop::new(&model, &node, &names, schedule).map_err(|e| e.to_string())?;
    rl.set_budget(budget);
    let c =
        process::run_with(rl, idle_timeout, stale_after, !a.no_rt).map_err(|e| e.to_string())?;
    eprintln!(
        "recognizer: {} states processed, {} superseded, {} lost to the buffer's overflow, {} \
         rejected (tool position); budget {}: {} ticks over, {} intents late, {} ticks \
         deferring replay work ({} replays forced), {} warm-ups skipped; dropped: {} \
         duplicate, {} out-of-order, {} stale-session states; {} sessions, {} non-finite \
         estimates",
        c.processed,
        c.overruns,
        c.lost_states,
        c.rejected_states,
        a.budget,
        c.budget_overruns,
        c.deadline_misses,
        c.deferred_ticks,
        c.forced_replays,
        c.warmups_skipped,
        c.duplicates,
        c.out_of_order,
        c.stale_sessions,
        c.sessions,
        c.nonfinite_estimates
    );
    Ok(())
}

#[derive(Args)]
struct TraceArgs {
    /// Model JSON written by `recognizer train`.
    #[arg(long)]
    model: PathBuf,
    /// Data CSV.
    #[arg(long)]
    data: PathBuf,
}

#[derive(Args)]
struct HmmArgs {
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
enum HmmAction {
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
enum Param {
    Start,
    Trans,
    Emit,
}

#[derive(Clone, Copy, PartialEq, Eq, ValueEnum)]
enum RestartArg {
    /// The paper's CUSUM-RLS test.
    Cusum,
    /// Li & Okamura's starter/resetting states.
    Reset,
    /// No restarts.
    None,
}

#[derive(Clone, Copy, PartialEq, Eq, ValueEnum)]
enum PresetArg {
    /// `task` when the data have a `state` column, `gestemes` otherwise.
    Auto,
    /// The paper's method as written (4 states, 25 OD centres, winner-takes-all task input).
    Paper,
    /// The project's best for isolated gestemes (3 states, emission floor 0.03, 20 OD centres in 2D).
    Gestemes,
    /// The project's best for tasks (composed inference, 20 single-step states, 40 OD
    /// symbols, emission kernel 0.2).
    Task,
}

/// `--task-input` (the library's `TaskInput`, described for the command line).
#[derive(Clone, Copy, PartialEq, Eq, ValueEnum)]
enum TaskInputArg {
    /// The index of the winning gesteme (the paper's winner-takes-all).
    Winner,
    /// The bank's normalised distribution over gestemes.
    Soft,
    /// Composed inference (the default): the task states expanded into their gesteme
    /// models' states and filtered jointly as one flat HMM on the symbols.
    Composed,
}

impl From<TaskInputArg> for TaskInput {
    fn from(a: TaskInputArg) -> TaskInput {
        match a {
            TaskInputArg::Winner => TaskInput::Winner,
            TaskInputArg::Soft => TaskInput::Soft,
            TaskInputArg::Composed => TaskInput::Composed,
        }
    }
}

#[derive(Clone, Copy, PartialEq, Eq, ValueEnum)]
enum SelectArg {
    /// Cross-validation for the `gestemes` and `task` presets, none for `paper`.
    Auto,
    /// Choose states, symbols and emission kernel by k-fold cross-validation over the
    /// training sequences (settings given as flags are held).
    Cv,
    /// Train the preset (with the flags given) as it is.
    Off,
}

/// Every setting of every preset has a flag; a flag left out takes the preset's value
/// (`--preset`), and with cross-validation (`--select`) a flag given holds that setting.
#[derive(Args, Clone)]
struct ModelOptions {
    /// Starting configuration: auto (task with a `state` column, gestemes without), paper,
    /// gestemes or task.
    #[arg(long, value_enum, default_value = "auto")]
    preset: PresetArg,
    /// Model selection on the training data: auto (cv unless --preset paper), cv or off.
    #[arg(long, value_enum, default_value = "auto")]
    select: SelectArg,
    /// Cross-validation folds (fewer when the data have fewer runs per gesteme / sequences).
    #[arg(long, default_value_t = 5)]
    folds: usize,
    /// Threads for cross-validation (default: all cores).
    #[arg(long)]
    jobs: Option<usize>,
    /// Front-end kind.
    #[arg(long, value_enum, default_value = "od")]
    kind: Kind,
    /// What the channels are.
    #[arg(long, value_enum, default_value = "direction")]
    features: Features,
    /// Symbols: k-means centres (od) or bins per dimension (md/mdft). Preset: paper 25 (od)
    /// / 10; gestemes 20 for 2D od; task 40 for od.
    #[arg(long)]
    symbols: Option<usize>,
    /// States per gesteme HMM (preset: paper 4, gestemes 3, task 20).
    #[arg(long)]
    states: Option<usize>,
    /// Largest forward jump of the left-right gesteme HMMs (1 = every state is visited,
    /// a minimum duration). Preset: paper and gestemes 2, task 1 (with 20 states).
    #[arg(long)]
    max_jump: Option<usize>,
    /// Emission floor of the gesteme HMMs after each Baum-Welch step (preset: paper and
    /// task 1e-3, gestemes 0.03).
    #[arg(long)]
    emission_floor: Option<f64>,
    /// Resampling step for direction features (default: median sample spacing).
    #[arg(long)]
    resample: Option<f64>,
    /// Seed of every random choice.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Initialisation of the gesteme HMMs (every preset: segmental).
    #[arg(long, value_enum)]
    init: Option<Init>,
    /// Baum-Welch iterations per gesteme HMM (every preset: 40).
    #[arg(long)]
    iterations: Option<usize>,
    /// Online restart scheme (every preset: cusum).
    #[arg(long, value_enum)]
    restart: Option<RestartArg>,
    /// CUSUM drift v.
    #[arg(long, default_value_t = CusumConfig::default().drift)]
    cusum_drift: f64,
    /// CUSUM threshold h.
    #[arg(long, default_value_t = CusumConfig::default().threshold)]
    cusum_threshold: f64,
    /// How the bank feeds the task HMM (preset: paper winner, gestemes and task composed).
    #[arg(long, value_enum)]
    task_input: Option<TaskInputArg>,
    /// Floor of the task HMM's counted emission probabilities.
    #[arg(long, default_value_t = TaskConfig::default().emission_floor)]
    task_emission_floor: f64,
    /// Floor of the task HMM's transition probabilities (keeps unseen orders reachable).
    #[arg(long, default_value_t = TaskConfig::default().transition_floor)]
    task_transition_floor: f64,
    /// Baum-Welch iterations for the task HMM's π and A with B held (0 = counted only).
    #[arg(long, default_value_t = TaskConfig::default().iterations)]
    task_iterations: usize,
    /// Composed inference's free-motion state, ENTER:LEAVE (per-symbol probabilities of
    /// leaving every sub-task for "none of them" and of coming back, each in (0, 1)), or
    /// `off`: motion no sub-task explains (a transit, a wander) lowers every sub-task's
    /// probability instead of being forced onto one.
    #[arg(long, value_name = "ENTER:LEAVE|off", default_value = "off")]
    free_motion: String,
    /// OD direction features: spread each gesteme state's emissions over neighbouring
    /// directions with a von Mises kernel of this angular width, radians, or `off`
    /// (preset: task 0.2, others off). Helps when a few training runs left directions
    /// unseen.
    #[arg(long, value_name = "SIGMA|off")]
    emission_kernel: Option<String>,
}

/// What `ModelOptions` resolved to for a dataset.
struct Resolved {
    preset: Preset,
    config: TrainConfig,
    grid: Option<Grid>,
}

impl ModelOptions {
    fn resolve(&self, data: &Dataset) -> Result<Resolved, String> {
        let preset = match self.preset {
            PresetArg::Auto => Preset::for_data(data),
            PresetArg::Paper => Preset::Paper,
            PresetArg::Gestemes => Preset::Gestemes,
            PresetArg::Task => Preset::Task,
        };
        let mut c = preset.config(self.kind, self.features, data.channel_count(), self.seed);
        let preset_config = c;
        if let Some(m) = self.symbols {
            if m == 0 {
                return Err("--symbols must be at least 1".into());
            }
            c.front.symbols = m;
        }
        c.front.resample = self.resample;
        if let Some(n) = self.states {
            if n == 0 {
                return Err("--states must be at least 1".into());
            }
            c.bank.states = n;
        }
        let cusum = CusumConfig {
            drift: self.cusum_drift,
            threshold: self.cusum_threshold,
            ..CusumConfig::default()
        };
        cusum.validate().map_err(|e| e.to_string())?;
        for (name, v) in [
            ("--task-emission-floor", self.task_emission_floor),
            ("--task-transition-floor", self.task_transition_floor),
        ] {
            if !(v.is_finite() && (0.0..0.5).contains(&v)) {
                return Err(format!("{name} must be in [0, 0.5), not {v}"));
            }
        }
        if let Some(f) = self.emission_floor {
            if !(f.is_finite() && (0.0..0.5).contains(&f)) {
                return Err(format!("--emission-floor must be in [0, 0.5), not {f}"));
            }
            c.bank.fit.emission_floor = f;
        }
        if let Some(k) = &self.emission_kernel {
            c.bank.emission_kernel = if k == "off" {
                None
            } else {
                match k.parse::<f64>() {
                    Ok(sigma) if sigma.is_finite() && sigma > 0.0 => Some(sigma),
                    _ => {
                        return Err(format!(
                        "--emission-kernel must be a positive width in radians or `off`, not {k:?}"
                    ))
                    }
                }
            };
        }
        if let Some(init) = self.init {
            c.bank.init = init;
        }
        if let Some(it) = self.iterations {
            c.bank.fit.iterations = it;
        }
        if self.max_jump == Some(0) {
            return Err("--max-jump must be at least 1".into());
        }
        let jump = match (self.max_jump, c.bank.topology) {
            (Some(j), _) => j,
            (None, Topology::LeftRight { max_jump }) => max_jump,
            (None, Topology::Ergodic) => 2,
        };
        c.bank.topology = if c.bank.init == Init::Random {
            Topology::Ergodic
        } else {
            Topology::LeftRight { max_jump: jump }
        };
        c.restart = match self.restart {
            None | Some(RestartArg::Cusum) => RestartMode::Cusum {
                config: cusum,
                buffer: 32,
            },
            Some(RestartArg::Reset) => RestartMode::StarterReset,
            Some(RestartArg::None) => RestartMode::None,
        };
        c.task = TaskConfig {
            emission_floor: self.task_emission_floor,
            transition_floor: self.task_transition_floor,
            iterations: self.task_iterations,
            free_motion: parse_free_motion(&self.free_motion)?,
        };
        if let Some(input) = self.task_input {
            c.task_input = input.into();
        }
        let cv = match self.select {
            SelectArg::Auto => preset != Preset::Paper,
            SelectArg::Cv => true,
            SelectArg::Off => false,
        };
        let grid = cv.then(|| {
            // The search around the preset, with every setting given as a flag held.
            let mut g = Grid::around(preset, &preset_config);
            if self.states.is_some() {
                g.states = vec![c.bank.states];
            }
            if self.symbols.is_some() {
                g.symbols = vec![c.front.symbols];
            }
            if self.emission_kernel.is_some() {
                g.emission_kernel = vec![c.bank.emission_kernel];
            }
            if self.emission_floor.is_some() {
                g.emission_floor = vec![c.bank.fit.emission_floor];
            }
            g
        });
        if self.folds < 2 {
            return Err(format!("--folds must be at least 2, not {}", self.folds));
        }
        Ok(Resolved {
            preset,
            config: c,
            grid,
        })
    }
}

/// `--free-motion`: `off` or ENTER:LEAVE, both in (0, 1).
fn parse_free_motion(text: &str) -> Result<Option<FreeMotion>, String> {
    if text == "off" {
        return Ok(None);
    }
    let bad =
        || format!("--free-motion must be ENTER:LEAVE (each in (0, 1)) or `off`, not {text:?}");
    let (enter, leave) = text.split_once(':').ok_or_else(bad)?;
    let f = FreeMotion {
        enter: enter.trim().parse().map_err(|_| bad())?,
        leave: leave.trim().parse().map_err(|_| bad())?,
    };
    f.check().map_err(|e| format!("--free-motion: {e}"))?;
    Ok(Some(f))
}

/// One line describing a configuration's searched settings.
fn describe(c: &TrainConfig) -> String {
    format!(
        "states {}, symbols {}, emission kernel {}, emission floor {}",
        c.bank.states,
        c.front.symbols,
        c.bank
            .emission_kernel
            .map_or("off".to_string(), |k| k.to_string()),
        c.bank.fit.emission_floor
    )
}

#[derive(Args)]
struct TrainArgs {
    /// Training CSV (columns sequence, label, [state], channels…).
    #[arg(long)]
    data: PathBuf,
    /// Where to write the model JSON.
    #[arg(long)]
    out: PathBuf,
    #[command(flatten)]
    options: ModelOptions,
}

#[derive(Args)]
struct EvalArgs {
    /// Model JSON written by `recognizer train`.
    #[arg(long)]
    model: PathBuf,
    /// Test CSV.
    #[arg(long)]
    data: PathBuf,
    /// Print the report as JSON on stdout.
    #[arg(long)]
    json: bool,
}

#[derive(Args)]
struct DemoArgs {
    /// Folder for the trained model and the report.
    #[arg(long, default_value = "out/demo")]
    out: PathBuf,
    /// Print the report as JSON on stdout.
    #[arg(long)]
    json: bool,
}

fn main() -> ExitCode {
    teleop_cli::end_quietly_on_closed_stdout();
    let cli: Cli = teleop_cli::parse();
    let level = cli.verbosity.level();
    let result = match cli.command {
        Command::Hmm(a) => run_hmm(&a),
        Command::Train(a) => run_train(&a, level),
        Command::Eval(a) => run_eval(&a),
        Command::Demo(a) => run_demo(&a, level),
        Command::Run(a) => run_process(&a),
        Command::Trace(a) => run_trace(&a),
    };
    teleop_cli::finish("recognizer", result)
}

fn print_json(value: &serde_json::Value) -> Result<(), String> {
    println!(
        "{}",
        serde_json::to_string(value).map_err(|e| e.to_string())?
    );
    Ok(())
}

fn run_hmm(a: &HmmArgs) -> Result<(), String> {
    let loaded = match &a.model {
        Some(p) => Some(model::load_hmm(p).map_err(|e| e.to_string())?),
        None => None,
    };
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

fn train_to_file(
    data_path: &Path,
    out: &Path,
    options: &ModelOptions,
    level: Level,
) -> Result<recognizer::lhmm::Lhmm, String> {
    options.check()?;
    teleop_cli::out_file("--out", out).map_err(|e| e.to_string())?;
    let data = Dataset::load(data_path).map_err(|e| e.to_string())?;
    if data.labels.len() < 2 {
        return Err(format!(
            "{}: the training set has {} label ({}); a classifier needs at least two",
            data.origin,
            data.labels.len(),
            data.labels.join(", ")
        ));
    }
    let start = std::time::Instant::now();
    // A line per stage at the normal level; every candidate and Baum-Welch step with -v.
    let say_at = |at: Level, msg: &str| {
        if level >= at {
            eprintln!("[{:6.2} s] {msg}", start.elapsed().as_secs_f64());
        }
    };
    let say = |msg: &str| say_at(Level::Normal, msg);
    let detail = |msg: &str| say_at(Level::Verbose, msg);
    let resolved = options.resolve(&data)?;
    let mut config = resolved.config;
    say(&format!(
        "preset {}: {}",
        resolved.preset.name(),
        describe(&config)
    ));
    let mut selection_json = serde_json::Value::Null;
    if let Some(grid) = resolved.grid.as_ref().filter(|g| g.len() > 1) {
        let workers = options
            .jobs
            .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()));
        match select::fold_assignment(&data, options.folds) {
            Err(why) => say(&format!("no model selection ({why}); training the preset")),
            Ok((_, k)) => {
                say(&format!(
                    "model selection: {} candidates, {k}-fold cross-validation over the training sequences",
                    grid.len()
                ));
                let sel = select::select(
                    &data,
                    &config,
                    grid,
                    options.folds,
                    workers,
                    |done, total, c| {
                        detail(&format!(
                            "  candidate {done}/{total}: {} → {:.1} %",
                            describe(&c.config),
                            100.0 * c.score
                        ))
                    },
                )
                .map_err(|e| e.to_string())?;
                say(&format!(
                    "chose {} ({} {:.1} %, {} folds)",
                    describe(&sel.best.config),
                    sel.metric,
                    100.0 * sel.best.score,
                    sel.folds
                ));
                if level > Level::Quiet {
                    println!(
                        "selected: {} ({} {:.1} %)",
                        describe(&sel.best.config),
                        sel.metric,
                        100.0 * sel.best.score
                    );
                }
                config = sel.best.config;
                selection_json = json!({
                    "folds": sel.folds,
                    "metric": sel.metric,
                    "score": sel.best.score,
                    "candidates": sel.candidates.iter().map(|c| json!({
                        "states": c.config.bank.states,
                        "symbols": c.config.front.symbols,
                        "emission_kernel": c.config.bank.emission_kernel,
                        "emission_floor": c.config.bank.fit.emission_floor,
                        "score": c.score,
                    })).collect::<Vec<_>>(),
                });
            }
        }
    }
    let model = pipeline::train(&data, &config, |step| detail(&format!("training {step}")))
        .map_err(|e| e.to_string())?;
    let provenance = json!({
        "data": data_path.display().to_string(),
        "preset": resolved.preset.name(),
        "kind": options.kind, "features": options.features, "symbols": config.front.symbols,
        "states": config.bank.states, "seed": options.seed, "iterations": config.bank.fit.iterations,
        "emission_floor": config.bank.fit.emission_floor,
        "emission_kernel": config.bank.emission_kernel,
        "selection": selection_json,
    });
    if let Some(dir) = out.parent().filter(|p| !p.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir)
            .map_err(|e| format!("{}: cannot create: {e}", dir.display()))?;
    }
    std::fs::write(out, model::lhmm_to_json(&model, Some(provenance)))
        .map_err(|e| format!("{}: cannot write: {e}", out.display()))?;
    if level >= Level::Normal {
        eprintln!(
            "[{:6.2} s] wrote {} ({} gestemes{}) to {}",
            start.elapsed().as_secs_f64(),
            if model.task.is_some() {
                "an LHMM"
            } else {
                "a gesteme bank"
            },
            model.bank.len(),
            model.task.as_ref().map_or(String::new(), |t| format!(
                ", {} task states",
                t.states.len()
            )),
            out.display()
        );
    }
    Ok(model)
}

fn run_train(a: &TrainArgs, level: Level) -> Result<(), String> {
    train_to_file(&a.data, &a.out, &a.options, level).map(|_| ())
}

fn print_report(report: &EvalReport) {
    let pct = |v: Option<f64>| v.map_or("n/a".to_string(), |x| format!("{:.1} %", 100.0 * x));
    println!(
        "whole-gesteme accuracy : {} ({} gestemes)",
        pct(report.accuracy),
        report.segments
    );
    println!(
        "online accuracy        : {} ({} samples, {} restarts)",
        pct(report.online_accuracy),
        report.samples,
        report.restarts
    );
    println!("task-state accuracy    : {}", pct(report.state_accuracy));
    let width = report
        .labels
        .iter()
        .map(String::len)
        .max()
        .unwrap_or(4)
        .max(4);
    println!("confusion (rows: true, columns: predicted):");
    print!("{:>width$}", "");
    for l in &report.labels {
        print!(" {l:>width$}");
    }
    println!();
    for (l, row) in report.labels.iter().zip(&report.confusion) {
        print!("{l:>width$}");
        for c in row {
            print!(" {c:>width$}");
        }
        println!();
    }
}

fn eval_json(report: &EvalReport) -> serde_json::Value {
    json!({
        "accuracy": report.accuracy,
        "online_accuracy": report.online_accuracy,
        "state_accuracy": report.state_accuracy,
        "labels": report.labels,
        "confusion": report.confusion,
        "segments": report.segments,
        "samples": report.samples,
        "restarts": report.restarts,
    })
}

fn run_eval(a: &EvalArgs) -> Result<(), String> {
    let model = model::load_lhmm(&a.model).map_err(|e| e.to_string())?;
    let data = Dataset::load(&a.data).map_err(|e| e.to_string())?;
    let report = pipeline::evaluate(&model, &data).map_err(|e| e.to_string())?;
    if a.json {
        print_json(&eval_json(&report))
    } else {
        print_report(&report);
        Ok(())
    }
}

/// The shipped example: the paper's five-state task l1, c1, l2, c1, l3 performed by the
/// synthetic operator (see data/README.md for how the files were made).
const DEMO_TRAIN: &str = include_str!("../data/five_state_train.csv");
const DEMO_TEST: &str = include_str!("../data/five_state_test.csv");

fn run_demo(a: &DemoArgs, level: Level) -> Result<(), String> {
    teleop_cli::out_dir("--out", &a.out).map_err(|e| e.to_string())?;
    std::fs::create_dir_all(&a.out)
        .map_err(|e| format!("{}: cannot create: {e}", a.out.display()))?;
    let train_path = a.out.join("train.csv");
    let test_path = a.out.join("test.csv");
    for (p, text) in [(&train_path, DEMO_TRAIN), (&test_path, DEMO_TEST)] {
        std::fs::write(p, text).map_err(|e| format!("{}: cannot write: {e}", p.display()))?;
    }
    let options = ModelOptions::parse_defaults();
    let model_path = a.out.join("model.json");
    if !a.json && level >= Level::Normal {
        eprintln!(
            "demo: training an LHMM on {} (the paper's five-state task, 3 runs)",
            train_path.display()
        );
    }
    let level = if a.json { Level::Quiet } else { level };
    let model = train_to_file(&train_path, &model_path, &options, level)?;
    let data = Dataset::load(&test_path).map_err(|e| e.to_string())?;
    let report = pipeline::evaluate(&model, &data).map_err(|e| e.to_string())?;
    let report_path = a.out.join("report.json");
    std::fs::write(
        &report_path,
        serde_json::to_string_pretty(&eval_json(&report)).unwrap_or_default(),
    )
    .map_err(|e| format!("{}: cannot write: {e}", report_path.display()))?;
    if a.json {
        print_json(&eval_json(&report))
    } else {
        println!("held-out runs: {}", test_path.display());
        print_report(&report);
        println!(
            "model: {}  report: {}",
            model_path.display(),
            report_path.display()
        );
        Ok(())
    }
}

impl ModelOptions {
    /// The options that need no data, checked before the data are read.
    fn check(&self) -> Result<(), String> {
        let e = |e: teleop_cli::OptionError| e.to_string();
        teleop_cli::count("--folds", self.folds).map_err(e)?;
        if let Some(j) = self.jobs {
            teleop_cli::count("--jobs", j).map_err(e)?;
        }
        if let Some(step) = self.resample {
            teleop_cli::positive("--resample", step).map_err(e)?;
        }
        teleop_cli::finite("--cusum-drift", self.cusum_drift).map_err(e)?;
        teleop_cli::finite("--cusum-threshold", self.cusum_threshold).map_err(e)?;
        Ok(())
    }

    /// The defaults of `recognizer train`, as parsed from an empty command line.
    fn parse_defaults() -> ModelOptions {
        #[derive(Parser)]
        struct Defaults {
            #[command(flatten)]
            options: ModelOptions,
        }
        Defaults::parse_from(["defaults"]).options
    }
}

fn run_trace(a: &TraceArgs) -> Result<(), String> {
    use std::io::Write;
    let model = model::load_lhmm(&a.model).map_err(|e| e.to_string())?;
    let data = Dataset::load(&a.data).map_err(|e| e.to_string())?;
    if data.channel_count() != model.bank.front.channels {
        return Err(format!(
            "{}: {} channels, the model was trained on {}",
            data.origin,
            data.channel_count(),
            model.bank.front.channels
        ));
    }
    let mut out = std::io::BufWriter::new(std::io::stdout().lock());
    let mut header = String::from(
        "sequence,sample,label,state,symbols,gesteme,task_state,confidence,alarm,cusum_g,cusum_y",
    );
    for l in &model.bank.labels {
        header.push_str(&format!(",p_gesteme_{l}"));
    }
    if let Some(t) = &model.task {
        for s in &t.states {
            header.push_str(&format!(",p_state_{s}"));
        }
    }
    let io = |e: std::io::Error| format!("stdout: {e}");
    writeln!(out, "{header}").map_err(io)?;
    let mut online = recognizer::lhmm::OnlineLhmm::new(&model);
    let c = data.channel_count();
    for seq in &data.sequences {
        online.reset();
        for (t, sample) in seq.samples.chunks_exact(c).enumerate() {
            online.push_sample(sample);
            let e = online.estimate();
            let state_name = seq
                .states
                .as_ref()
                .map_or("", |s| data.states[s[t]].as_str());
            let (g, y) = online
                .bank()
                .cusum()
                .map_or((0.0, 0.0), |d| (d.statistic(), d.filtered()));
            let mut line = format!(
                "{},{t},{},{state_name},{},{},{},{:.6e},{},{g:.4},{y:.4}",
                seq.id,
                data.labels[seq.labels[t]],
                e.symbols,
                model.bank.labels[e.gesteme],
                e.state
                    .and_then(|s| model.task.as_ref().map(|t| t.states[s].clone()))
                    .unwrap_or_default(),
                e.confidence,
                u8::from(e.alarm),
            );
            for p in e.gesteme_probs.iter().chain(&e.state_probs) {
                line.push_str(&format!(",{p:.5}"));
            }
            writeln!(out, "{line}").map_err(io)?;
        }
    }
    Ok(())
}
