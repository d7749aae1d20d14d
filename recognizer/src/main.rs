//! `recognizer`: the offline tools of the layered HMM recogniser (and, with the closed
//! loop, the real-time process).

use clap::{Args, Parser, Subcommand, ValueEnum};
use recognizer::bank::{BankConfig, Init, RestartMode};
use recognizer::cusum::CusumConfig;
use recognizer::data::Dataset;
use recognizer::features::{Features, FrontEndConfig, Kind};
use recognizer::hmm::{FitOptions, Hmm, ParamMask, Topology};
use recognizer::model::{self, HmmJson};
use recognizer::pipeline::{self, EvalReport, TrainConfig};
use recognizer::task::{TaskConfig, TaskInput};
use serde_json::json;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

#[derive(Parser)]
#[command(
    name = "recognizer",
    version,
    about = "Layered HMM motion-intention recogniser: train, evaluate and inspect models",
    long_about = "Layered HMM motion-intention recogniser (gesteme HMM bank + task HMM + CUSUM \
restarts).\n\nData files are CSV with columns `sequence`, `label`, optional `state`, then \
numeric channels (x, y[, z]). Model files are versioned JSON. See the README for formats."
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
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
    if let Some(list) = &a.cpu {
        shm_types::rt::pin_process("recognizer", list)?;
    }
    let budget = shm_types::budget::Budget::from_fraction("--budget", a.budget)
        .map_err(|e| e.to_string())?;
    let model = model::load_lhmm(&a.model).map_err(|e| e.to_string())?;
    let names = shm_types::services::ServiceNames::new(&a.prefix).map_err(|e| e.to_string())?;
    if !(a.idle_timeout.is_finite() && a.idle_timeout > 0.0) {
        return Err("--idle-timeout must be positive".into());
    }
    if !(a.stale_after.is_finite() && a.stale_after > 0.0) {
        return Err("--stale-after must be positive".into());
    }
    shm_types::rt::install_shutdown_handler()
        .map_err(|e| format!("cannot install the SIGINT/SIGTERM handler: {e}"))?;
    let node = shm_types::services::node("recognizer").map_err(|e| e.to_string())?;
    let schedule = match a.clock {
        ClockArg::Lockstep => process::Schedule::OnState,
        ClockArg::Realtime => process::Schedule::MidTick,
    };
    let mut rl = RecognizerLoop::new(&model, &node, &names, schedule).map_err(|e| e.to_string())?;
    rl.set_budget(budget);
    let c = process::run_with(
        rl,
        std::time::Duration::from_secs_f64(a.idle_timeout),
        std::time::Duration::from_secs_f64(a.stale_after),
        !a.no_rt,
    )?;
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

#[derive(Args, Clone)]
struct ModelOptions {
    /// Front-end kind.
    #[arg(long, value_enum, default_value = "od")]
    kind: Kind,
    /// What the channels are.
    #[arg(long, value_enum, default_value = "direction")]
    features: Features,
    /// Symbols: k-means centres (od, default 25) or bins per dimension (md/mdft, default 10).
    #[arg(long)]
    symbols: Option<usize>,
    /// States per gesteme HMM.
    #[arg(long, default_value_t = 4)]
    states: usize,
    /// Largest forward jump of the left-right gesteme HMMs (1 = every state is visited,
    /// a minimum duration; the experiments' composed-inference setting uses 10 states, 1).
    #[arg(long, default_value_t = 2)]
    max_jump: usize,
    /// Resampling step for direction features (default: median sample spacing).
    #[arg(long)]
    resample: Option<f64>,
    /// Seed of every random choice.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Initialisation of the gesteme HMMs.
    #[arg(long, value_enum, default_value = "segmental")]
    init: Init,
    /// Baum-Welch iterations per gesteme HMM.
    #[arg(long, default_value_t = 40)]
    iterations: usize,
    /// Online restart scheme.
    #[arg(long, value_enum, default_value = "cusum")]
    restart: RestartArg,
    /// CUSUM drift v.
    #[arg(long, default_value_t = CusumConfig::default().drift)]
    cusum_drift: f64,
    /// CUSUM threshold h.
    #[arg(long, default_value_t = CusumConfig::default().threshold)]
    cusum_threshold: f64,
    /// How the bank feeds the task HMM.
    #[arg(long, value_enum, default_value = "composed")]
    task_input: TaskInput,
    /// Floor of the task HMM's counted emission probabilities.
    #[arg(long, default_value_t = TaskConfig::default().emission_floor)]
    task_emission_floor: f64,
    /// Floor of the task HMM's transition probabilities (keeps unseen orders reachable).
    #[arg(long, default_value_t = TaskConfig::default().transition_floor)]
    task_transition_floor: f64,
    /// Baum-Welch iterations for the task HMM's π and A with B held (0 = counted only).
    #[arg(long, default_value_t = TaskConfig::default().iterations)]
    task_iterations: usize,
    /// OD direction features: spread each gesteme state's emissions over neighbouring
    /// directions with a von Mises kernel of this angular width, radians (e.g. 0.2; off
    /// when not given). Helps when a few training runs left directions unseen.
    #[arg(long, value_name = "SIGMA")]
    emission_kernel: Option<f64>,
}

impl ModelOptions {
    fn config(&self) -> Result<TrainConfig, String> {
        let mut front = FrontEndConfig::new(self.kind, self.features);
        if let Some(m) = self.symbols {
            front.symbols = m;
        }
        front.resample = self.resample;
        front.seed = self.seed;
        if self.states == 0 {
            return Err("--states must be at least 1".into());
        }
        let cusum = CusumConfig {
            drift: self.cusum_drift,
            threshold: self.cusum_threshold,
            ..CusumConfig::default()
        };
        cusum.validate()?;
        for (name, v) in [
            ("--task-emission-floor", self.task_emission_floor),
            ("--task-transition-floor", self.task_transition_floor),
        ] {
            if !(v.is_finite() && (0.0..0.5).contains(&v)) {
                return Err(format!("{name} must be in [0, 0.5), not {v}"));
            }
        }
        if let Some(sigma) = self.emission_kernel {
            if !(sigma.is_finite() && sigma > 0.0) {
                return Err(format!("--emission-kernel must be positive, not {sigma}"));
            }
        }
        let mut bank = BankConfig {
            states: self.states,
            init: self.init,
            seed: self.seed,
            emission_kernel: self.emission_kernel,
            ..BankConfig::default()
        };
        bank.fit.iterations = self.iterations;
        if self.max_jump == 0 {
            return Err("--max-jump must be at least 1".into());
        }
        bank.topology = if self.init == Init::Random {
            Topology::Ergodic
        } else {
            Topology::LeftRight {
                max_jump: self.max_jump,
            }
        };
        Ok(TrainConfig {
            front,
            bank,
            restart: match self.restart {
                RestartArg::Cusum => RestartMode::Cusum {
                    config: cusum,
                    buffer: 32,
                },
                RestartArg::Reset => RestartMode::StarterReset,
                RestartArg::None => RestartMode::None,
            },
            task: TaskConfig {
                emission_floor: self.task_emission_floor,
                transition_floor: self.task_transition_floor,
                iterations: self.task_iterations,
            },
            task_input: self.task_input,
        })
    }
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
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Hmm(a) => run_hmm(&a),
        Command::Train(a) => run_train(&a),
        Command::Eval(a) => run_eval(&a),
        Command::Demo(a) => run_demo(&a),
        Command::Run(a) => run_process(&a),
        Command::Trace(a) => run_trace(&a),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(message) => {
            eprintln!("recognizer: {message}");
            ExitCode::FAILURE
        }
    }
}

/// Reads {"sequences": [[s, …], …]}; a step is a symbol, or an array of one symbol per
/// dimension for a multi-dimensional model.
fn read_observations(path: &Path, dims: Option<usize>) -> Result<Vec<Vec<usize>>, String> {
    let origin = path.display().to_string();
    let text = model::read_text(path).map_err(|e| e.to_string())?;
    let value: serde_json::Value = model::parse_json(&text, &origin).map_err(|e| e.to_string())?;
    let seqs = value
        .get("sequences")
        .ok_or_else(|| format!("{origin}: missing key `sequences`"))?
        .as_array()
        .ok_or_else(|| format!("{origin}: `sequences` must be an array of arrays"))?;
    let symbol = |v: &serde_json::Value, s: usize, t: usize| -> Result<usize, String> {
        v.as_u64().map(|x| x as usize).ok_or_else(|| {
            format!("{origin}: sequences[{s}][{t}]: {v} is not a symbol (a whole number ≥ 0)")
        })
    };
    let mut out = Vec::with_capacity(seqs.len());
    for (s, seq) in seqs.iter().enumerate() {
        let steps = seq
            .as_array()
            .ok_or_else(|| format!("{origin}: sequences[{s}] is not an array"))?;
        let mut flat = Vec::with_capacity(steps.len());
        for (t, step) in steps.iter().enumerate() {
            match step.as_array() {
                Some(obs) => {
                    if let Some(d) = dims {
                        if obs.len() != d {
                            return Err(format!(
                                "{origin}: sequences[{s}][{t}] has {} symbols, the model has {d} dimensions",
                                obs.len()
                            ));
                        }
                    }
                    for v in obs {
                        flat.push(symbol(v, s, t)?);
                    }
                }
                None => flat.push(symbol(step, s, t)?),
            }
        }
        out.push(flat);
    }
    Ok(out)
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
    let sequences = read_observations(&a.obs, loaded.as_ref().map(Hmm::dims))?;
    let mut hmm = match loaded {
        Some(h) => h,
        None => {
            if !matches!(a.action, HmmAction::Fit) {
                return Err(
                    "--model is required (only `fit` can start from a random model)".into(),
                );
            }
            let n = a.states.ok_or("fit without --model needs --states N")?;
            let largest = sequences.iter().flatten().copied().max().unwrap_or(0);
            let m = a.symbols.unwrap_or(largest + 1);
            if n == 0 || m == 0 {
                return Err("--states and --symbols must be at least 1".into());
            }
            use rand::SeedableRng;
            let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(a.seed);
            Hmm::random(n, &[m], Topology::Ergodic, &mut rng)
        }
    };
    for (i, s) in sequences.iter().enumerate() {
        hmm.check_sequence(i, s)
            .map_err(|e| format!("{}: {e}", a.obs.display()))?;
    }
    let n = hmm.n_states();
    match a.action {
        HmmAction::Score => {
            let ll: Vec<f64> = sequences.iter().map(|s| hmm.log_likelihood(s)).collect();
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
            let refs: Vec<&[usize]> = sequences.iter().map(|s| s.as_slice()).collect();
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
                .fit(&refs, &opts)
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
    quiet: bool,
) -> Result<recognizer::lhmm::Lhmm, String> {
    let config = options.config()?;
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
    let model = pipeline::train(&data, &config, |step| {
        if !quiet {
            eprintln!("[{:6.2} s] training {step}", start.elapsed().as_secs_f64());
        }
    })
    .map_err(|e| e.to_string())?;
    let provenance = json!({
        "data": data_path.display().to_string(),
        "kind": options.kind, "features": options.features, "symbols": config.front.symbols,
        "states": options.states, "seed": options.seed, "iterations": options.iterations,
    });
    if let Some(dir) = out.parent().filter(|p| !p.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir)
            .map_err(|e| format!("{}: cannot create: {e}", dir.display()))?;
    }
    std::fs::write(out, model::lhmm_to_json(&model, Some(provenance)))
        .map_err(|e| format!("{}: cannot write: {e}", out.display()))?;
    if !quiet {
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

fn run_train(a: &TrainArgs) -> Result<(), String> {
    train_to_file(&a.data, &a.out, &a.options, false).map(|_| ())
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

fn run_demo(a: &DemoArgs) -> Result<(), String> {
    std::fs::create_dir_all(&a.out)
        .map_err(|e| format!("{}: cannot create: {e}", a.out.display()))?;
    let train_path = a.out.join("train.csv");
    let test_path = a.out.join("test.csv");
    for (p, text) in [(&train_path, DEMO_TRAIN), (&test_path, DEMO_TEST)] {
        std::fs::write(p, text).map_err(|e| format!("{}: cannot write: {e}", p.display()))?;
    }
    let options = ModelOptions::parse_defaults();
    let model_path = a.out.join("model.json");
    if !a.json {
        eprintln!(
            "demo: training an LHMM on {} (the paper's five-state task, 3 runs)",
            train_path.display()
        );
    }
    let model = train_to_file(&train_path, &model_path, &options, a.json)?;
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
