//! `controller demo`: the launcher of the closed loop.
//!
//! 1. Finds the sibling binaries `plant-sim` and `recognizer` next to its own executable;
//!    run under cargo (`CARGO` is set) it first runs `$CARGO build [--release] -p plant-sim
//!    -p recognizer` so that they exist and are up to date.
//! 2. Without `--model`: trains a recogniser on the spot from three scripted
//!    demonstrations — three runs of the loop's scripted hand pulling an admittance-
//!    controlled tool along the task (`plant-sim synth --task T --runs 3 --operator hand
//!    --seed S`), then `recognizer train`.
//! 3. Starts `recognizer run`, `controller run` and `plant-sim run` as three OS processes
//!    on a fresh run prefix, under a watchdog; children are always killed and reaped, and
//!    what dead nodes left in shared memory is removed.
//! 4. Reads the plant's records and writes the run folder: `summary.json`, HdrHistogram
//!    interval logs per stage, `path.png` and `state_probabilities.png`, and (unless
//!    `--no-record`) the run's MCAP recording `run.mcap` (`--record` elsewhere).

use crate::summary::{self, Summary};
use crate::ClockArg;
use clap::Args;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};
use teleop_cli::operator::{OperatorFlags, OperatorModelName};
use teleop_cli::Level;
use teleop_harness::{exe_name, GroupEnd, HarnessError, Process};

use latency_gate::cpus::{cpu_layout, CpusArg};

#[derive(Args, Debug, Clone)]
pub struct DemoArgs {
    /// Simulated seconds to run (the operator's script repeats when it is shorter; one
    /// pass of the planar task with its deviation takes about 50 s).
    #[arg(long, default_value_t = 60.0)]
    duration: f64,
    /// Pacing: lockstep (deterministic, as fast as possible) or realtime.
    #[arg(long, value_enum, default_value = "lockstep")]
    clock: ClockArg,
    /// Tick rate, Hz: 8000 divided by a whole number, 100 … 8000 (8000, 4000, 2000, 1600,
    /// 1000, 800, 500, 400, 320, 250, 200, 160, 125, 100).
    #[arg(long, default_value_t = 1000.0)]
    rate: f64,
    /// Assist: off, hard or adaptive.
    #[arg(long, default_value = "adaptive")]
    assist: String,
    /// Task file (default: the builtin planar task, the paper's l1 l2 c1 l2 c1 l1).
    #[arg(long)]
    task: Option<PathBuf>,
    /// Recogniser model JSON (default: trained on the spot from `--train-runs`
    /// demonstrations).
    #[arg(long)]
    model: Option<PathBuf>,
    /// Controller configuration JSON for `controller run --config` (every field optional;
    /// `--assist` still sets the mode).
    #[arg(long)]
    config: Option<PathBuf>,
    /// The arm description file, given to `plant-sim run --arm` and `controller run
    /// --arm` [default: the builtin PowerCube arm, assets/arms/powercube.json].
    #[arg(long, value_name = "FILE")]
    arm: Option<PathBuf>,
    /// Seed of the plant's noise and of the training demonstrations.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// The operator's deviation episode, or "none": ENTRY:LEAVE:RETURN:SIDE, a detour SIDE m
    /// to the left of script entry ENTRY (negative: right, seen from above) from fraction
    /// LEAVE to RETURN of it, or ENTRY:LEAVE:RETURN:DX,DY,DZ, a base-frame offset. The default
    /// is 3 cm sideways during the second sub-task, on any task (on planar: +y, as before).
    #[arg(long, default_value = "1:0.3:0.8:0.03")]
    deviation: String,
    /// The loop's operator (`plant-sim run`'s flags, passed on; docs/LOOP.md, "A second
    /// operator").
    #[command(flatten)]
    operator: OperatorFlags,
    /// Test only: who performs the training demonstrations (`scripted` or `min-jerk`, the
    /// latter at `--min-jerk-speed`).
    #[arg(long, value_enum, default_value = "scripted")]
    train_operator_model: OperatorModelName,
    /// Demonstrations to train the recogniser on (1 … 50).
    #[arg(long, default_value_t = 3)]
    train_runs: usize,
    /// Run folder.
    #[arg(long, default_value = "out/loop")]
    out: PathBuf,
    /// Print the summary JSON on stdout (instead of the human summary).
    #[arg(long)]
    json: bool,
    /// Directory holding plant-sim and recognizer (default: next to this executable).
    #[arg(long)]
    bin_dir: Option<PathBuf>,
    /// Do not build the sibling binaries even under cargo.
    #[arg(long)]
    no_build: bool,
    /// Seconds the whole run may take before the watchdog kills it (default: generous,
    /// from --duration and --clock).
    #[arg(long)]
    timeout: Option<f64>,
    /// Where the three processes run: `auto` pins, in realtime, the plant and the
    /// controller together to the last CPU this process may use and the recogniser to the
    /// others (no pinning in lockstep, or with one CPU); `none` leaves it to the OS.
    #[arg(long, value_enum, default_value = "auto")]
    pub cpus: CpusArg,
    /// Do not try mlockall and SCHED_FIFO in the three processes.
    #[arg(long)]
    no_rt: bool,
    /// Record the run in MCAP (state, command, intent, ground truth) at this file
    /// [default: <out>/run.mcap].
    #[arg(long, value_name = "FILE.mcap")]
    record: Option<PathBuf>,
    /// Do not record the run.
    #[arg(long, conflicts_with = "record")]
    no_record: bool,
    /// Do not draw the run folder's plots (the latency benchmark's blocks).
    #[arg(long)]
    no_plots: bool,
    /// Test only (`controller latency --inject`): a busy wait of MICROS µs in every tick of
    /// controller_compute, recognizer_compute or plant_publish.
    #[arg(long, hide = true, value_name = "STAGE:MICROS")]
    inject: Option<latency_gate::Injection>,
    /// Serve the loop live to Foxglove over WebSocket at this address (`teleop-view`, its
    /// own process, read-only on the channels) [default: 127.0.0.1:8765].
    #[arg(long, value_name = "ADDR", num_args = 0..=1, default_missing_value = "127.0.0.1:8765")]
    view: Option<String>,
    /// Also put the run's channels on Zenoh: a teleop-bridge listening on ENDPOINT (e.g.
    /// tcp/127.0.0.1:7447; docs/DISTRIBUTED.md).
    #[arg(long, value_name = "ENDPOINT")]
    zenoh: Option<String>,
    /// The Zenoh key prefix of --zenoh's bridge (its --namespace), a ROS 2 namespace such
    /// as teleop/cell1 [default: teleop/<run prefix>, which has `-` and is no ROS 2 name].
    #[arg(long, value_name = "NS")]
    zenoh_namespace: Option<String>,
}

/// The loop's processes: killed and reaped however the launcher leaves (each is a
/// [`Process`] guard), then what their nodes left in shared memory is removed.
struct Children(Vec<Process>);

impl Drop for Children {
    fn drop(&mut self) {
        self.0.clear();
        shm_types::services::cleanup_dead_nodes();
    }
}

/// The directory of the sibling binaries, built first when run under cargo.
fn sibling_dir(a: &DemoArgs, level: Level) -> Result<PathBuf, String> {
    if let Some(d) = &a.bin_dir {
        return Ok(d.clone());
    }
    let dir = teleop_harness::bin_dir().map_err(|e| e.to_string())?;
    if let (Ok(_), false) = (std::env::var("CARGO"), a.no_build) {
        let release = dir.file_name().is_some_and(|n| n == "release");
        if level >= Level::Normal {
            eprintln!(
            "controller demo: building the sibling processes (plant-sim, recognizer) with cargo{}…",
            if release { " --release" } else { "" }
            );
        }
        teleop_harness::cargo_build(&dir, &["plant-sim", "recognizer"], false)
            .map_err(|_| "building plant-sim and recognizer failed (see cargo's output)")?;
    }
    for name in ["plant-sim", "recognizer"] {
        if teleop_harness::sibling(&dir, name).is_err() {
            return Err(format!(
                "{} not found in {}: build it with `cargo build --release -p plant-sim -p \
                 recognizer`, or run the demo through `cargo run --release -p controller -- demo`",
                exe_name(name),
                dir.display()
            ));
        }
    }
    Ok(dir)
}

/// The one-line error a child process left in its log (its last `<exe>: error: …` line,
/// else its last line), without the child's own prefix.
fn child_error(exe: &str, log: &str) -> String {
    let line = log
        .lines()
        .rev()
        .find(|l| l.contains("error:"))
        .or_else(|| log.lines().rev().find(|l| !l.trim().is_empty()))
        .unwrap_or("exited without a message");
    teleop_cli::one_line(exe, line)
}

fn run_to_end(mut cmd: Command, what: &str) -> Result<(), String> {
    let out = cmd
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .output()
        .map_err(|e| format!("cannot start {what}: {e}"))?;
    if !out.status.success() {
        let exe = what.split(' ').next().unwrap_or(what);
        return Err(format!(
            "{what} failed: {}",
            child_error(exe, &String::from_utf8_lossy(&out.stderr))
        ));
    }
    Ok(())
}

/// What the options resolved to, every one checked.
struct Plan {
    /// `--task` as the child processes take it (a builtin name or a file).
    task_arg: String,
    task: shm_types::task::TaskDescription,
    timeout: Duration,
    /// The MCAP file, unless `--no-record`.
    record: Option<PathBuf>,
}

/// Every option of the demo, checked before anything is built, trained or written: the
/// demo's own, and the controller's configuration at the rate (the same code as
/// `controller run`).
fn check_options(a: &DemoArgs) -> Result<Plan, String> {
    let e = |e: teleop_cli::OptionError| e.to_string();
    teleop_cli::count("--train-runs", a.train_runs).map_err(e)?;
    if a.train_runs > 50 {
        return Err(format!("--train-runs {}: at most 50", a.train_runs));
    }
    let duration = teleop_cli::seconds("--duration", a.duration).map_err(e)?;
    teleop_cli::sim_tick_rate("--rate", a.rate).map_err(e)?;
    let mode: controller::AssistMode = a.assist.parse().map_err(|e| format!("--assist: {e}"))?;
    crate::load_config(a.config.as_deref(), mode, Some(a.rate))?;
    let task_arg = a
        .task
        .as_ref()
        .map_or_else(|| "planar".to_string(), |p| p.display().to_string());
    let task = crate::load_task(&task_arg)?;
    crate::load_arm(a.arm.as_deref()).map_err(|err| format!("--arm: {err}"))?;
    if let Some(addr) = &a.view {
        // The view binds it later; an address in use or not this machine's is refused
        // now, before anything is trained or started.
        std::net::TcpListener::bind(addr.as_str())
            .map_err(|err| format!("--view {addr}: cannot serve the live view there: {err}"))?;
    }
    if let Some(ns) = &a.zenoh_namespace {
        // For a ROS 2 cell (the reason to name it): a ROS 2 name, checked before anything
        // is trained; the bridge itself would take any Zenoh key and only warn.
        teleop_cli::ros_namespace("--zenoh-namespace", ns).map_err(e)?;
        if a.zenoh.is_none() {
            return Err(format!(
                "--zenoh-namespace {ns}: names the namespace of --zenoh's bridge; give --zenoh ENDPOINT too"
            ));
        }
    }
    if let Some(m) = &a.model {
        teleop_cli::in_file("--model", m).map_err(e)?;
    }
    teleop_cli::out_dir("--out", &a.out).map_err(e)?;
    let record = (!a.no_record).then(|| a.record.clone().unwrap_or_else(|| a.out.join("run.mcap")));
    if let Some(r) = &record {
        teleop_cli::out_file("--record", r).map_err(e)?;
    }
    let timeout = match a.timeout {
        Some(t) => teleop_cli::seconds("--timeout", t).map_err(e)?,
        // Generous: the realtime run's own length, or lockstep at a third of realtime speed
        // per kHz, plus the processes' start.
        None => Duration::from_secs_f64(match a.clock {
            ClockArg::Realtime => duration.as_secs_f64() * 2.0 + 60.0,
            ClockArg::Lockstep => duration.as_secs_f64() * a.rate / 1000.0 * 3.0 + 120.0,
        }),
    };
    Ok(Plan {
        task_arg,
        task,
        timeout,
        record,
    })
}

/// The three processes' command lines.
struct Loop<'a> {
    a: &'a DemoArgs,
    plan: &'a Plan,
    bins: &'a Bins,
    prefix: String,
    layout: Option<(String, String)>,
}

/// The sibling executables.
struct Bins {
    plant: PathBuf,
    recognizer: PathBuf,
    controller: PathBuf,
}

impl Bins {
    fn find(a: &DemoArgs, level: Level) -> Result<Bins, String> {
        let dir = sibling_dir(a, level)?;
        let me = std::env::current_exe().map_err(|e| e.to_string())?;
        let controller = if me.parent().is_some_and(|p| p.ends_with("deps")) {
            dir.join(exe_name("controller"))
        } else {
            me
        };
        Ok(Bins {
            plant: dir.join(exe_name("plant-sim")),
            recognizer: dir.join(exe_name("recognizer")),
            controller,
        })
    }
}

impl Loop<'_> {
    fn rt_flags(&self) -> Vec<String> {
        if self.a.no_rt {
            vec!["--no-rt".into()]
        } else {
            vec![]
        }
    }
    fn cpu(&self, recognizer: bool) -> Vec<String> {
        match &self.layout {
            Some((l, r)) => vec!["--cpu".into(), if recognizer { r } else { l }.clone()],
            None => vec![],
        }
    }
    fn inject(&self, stage: latency_gate::InjectStage) -> Vec<String> {
        match self.a.inject {
            Some(i) if i.stage == stage => vec!["--inject-busy-ns".into(), i.nanos().to_string()],
            _ => vec![],
        }
    }

    fn recognizer(&self, model: &Path) -> Command {
        let mut rec = Command::new(&self.bins.recognizer);
        rec.args([
            "run",
            "--prefix",
            &self.prefix,
            "--clock",
            self.a.clock.name(),
        ])
        .arg("--model")
        .arg(model)
        .args(self.rt_flags())
        .args(self.cpu(true))
        .args(self.inject(latency_gate::InjectStage::RecognizerCompute));
        rec
    }

    fn controller(&self) -> Command {
        let a = self.a;
        let mut ctl = Command::new(&self.bins.controller);
        ctl.args([
            "run",
            "--prefix",
            &self.prefix,
            "--clock",
            a.clock.name(),
            "--assist",
            &a.assist,
            "--task",
            &self.plan.task_arg,
        ]);
        ctl.arg("--rate").arg(a.rate.to_string());
        ctl.args(self.rt_flags())
            .args(self.cpu(false))
            .args(self.inject(latency_gate::InjectStage::ControllerCompute));
        if let Some(c) = &a.config {
            ctl.arg("--config").arg(c);
        }
        if let Some(arm) = &a.arm {
            ctl.arg("--arm").arg(arm);
        }
        ctl
    }

    fn plant(&self) -> Command {
        let a = self.a;
        let mut plant = Command::new(&self.bins.plant);
        plant.args([
            "run",
            "--prefix",
            &self.prefix,
            "--clock",
            a.clock.name(),
            "--task",
            &self.plan.task_arg,
        ]);
        plant.arg("--rate").arg(a.rate.to_string());
        plant.arg("--duration").arg(a.duration.to_string());
        plant.arg("--seed").arg(a.seed.to_string());
        if let Some(arm) = &a.arm {
            plant.arg("--arm").arg(arm);
        }
        if a.deviation != "none" {
            plant.arg("--deviation").arg(&a.deviation);
        }
        plant.args(a.operator.plant_args());
        plant
            .arg("--out")
            .arg(&a.out)
            .args(self.rt_flags())
            .args(self.cpu(false))
            .args(self.inject(latency_gate::InjectStage::PlantPublish));
        if let Some(file) = &self.plan.record {
            plant.arg("--record").arg(file);
        }
        plant
    }
}

/// The plant's and the recogniser's own checks of the options the demo passes them
/// (`run --check`: the deviation, the arm, a given model), before anything is trained
/// or written.
fn check_children(lp: &Loop) -> Result<(), String> {
    let mut plant = lp.plant();
    plant.arg("--check");
    run_to_end(plant, "plant-sim run")?;
    if let Some(model) = &lp.a.model {
        let mut rec = lp.recognizer(model);
        rec.arg("--check");
        run_to_end(rec, "recognizer run")?;
    }
    Ok(())
}

/// Trains the recogniser on the spot: `--train-runs` demonstrations (three by default) by
/// the scripted hand, then
/// `recognizer train --preset loop`. Returns the model file.
fn train(lp: &Loop, level: Level) -> Result<PathBuf, String> {
    let a = lp.a;
    let train = a.out.join("train.csv");
    let model = a.out.join("model.json");
    if !a.json && level >= Level::Normal {
        eprintln!(
            "controller demo: training the recogniser on {} demonstrations of the task (the {} hand, assist off)",
            a.train_runs,
            a.train_operator_model.name()
        );
    }
    let mut synth = Command::new(&lp.bins.plant);
    // Demonstrations as the loop makes them: the scripted hand pulling an
    // admittance-controlled tool (assist off), not the paper's synthetic walk.
    synth.args([
        "synth",
        "--task",
        &lp.plan.task_arg,
        "--runs",
        &a.train_runs.to_string(),
        "--operator",
        "hand",
        "--seed",
    ]);
    synth
        .arg((a.seed + 1000).to_string())
        .arg("--operator-model")
        .arg(a.train_operator_model.name())
        .arg("--min-jerk-speed")
        .arg(a.operator.model.min_jerk_speed.to_string())
        .arg("--out")
        .arg(&train);
    run_to_end(synth, "plant-sim synth")?;
    // The closed loop's recogniser is a preset of the recogniser (docs/RECOGNIZER.md,
    // `--preset loop`; chosen on loop runs of seeds 1–6, docs/LOOP.md): the loop's figures
    // were measured with exactly this model.
    let mut tr = Command::new(&lp.bins.recognizer);
    tr.arg("train")
        .arg("--preset")
        .arg("loop")
        .arg("--data")
        .arg(&train)
        .arg("--out")
        .arg(&model)
        .arg("--seed")
        .arg(a.seed.to_string())
        // The rest cue's sub-task ends where the task's primitives end, not where the
        // demonstrating hand (leading the tool) changed label (docs/LOOP.md).
        .arg("--ends-from-task")
        .arg(&lp.plan.task_arg)
        // Its progress would go nowhere: run_to_end keeps a child's stderr for its error.
        .arg("-q");
    run_to_end(tr, "recognizer train")?;
    Ok(model)
}

/// Starts the three processes under the watchdog and waits for all of them; returns the
/// wall time of the run, s. A process that fails ends the run with its own error line.
fn run_loop(lp: &Loop, model: &Path) -> Result<f64, String> {
    let a = lp.a;
    let out = &a.out;
    // The live view binds its address before any process of the loop starts (an address
    // in use is one line and no loop).
    let bin_dir = lp.bins.plant.parent().unwrap_or(Path::new("."));
    let _view = (a.view.as_deref())
        .map(|addr| {
            crate::view::start(
                addr,
                !a.no_build,
                bin_dir,
                &lp.prefix,
                &lp.plan.task_arg,
                a.arm.as_deref(),
                out,
            )
        })
        .transpose()?;
    let mut children = Children(Vec::new());
    let processes = [
        ("recognizer", "recognizer", lp.recognizer(model)),
        ("controller", "controller", lp.controller()),
        ("plant", "plant-sim", lp.plant()),
    ];
    let exes = processes.each_ref().map(|(_, exe, _)| *exe);
    let mut started = Instant::now();
    for (name, exe, cmd) in processes {
        started = Instant::now();
        let child =
            Process::logged(name, cmd, out.join(format!("{name}.log"))).map_err(|e| match e {
                HarnessError::Spawn { source, .. } => format!("cannot start {exe}: {source}"),
                HarnessError::Log { source, .. } => format!("cannot create log: {source}"),
                e => e.to_string(),
            })?;
        children.0.push(child);
    }
    // Realtime: say where the loop runs, and a one-line status each second (a read-only
    // monitor on its own thread, at the lowest scheduling priority: it never delays the loop).
    let _status = if a.clock == ClockArg::Realtime {
        eprintln!(
            "controller demo: the loop runs on run prefix {} (watch it: teleop-topic hz --prefix {} state)",
            lp.prefix, lp.prefix
        );
        Some(StatusMonitor::start(&lp.prefix, &lp.plan.task))
    } else {
        None
    };
    let limit = lp.plan.timeout;
    match teleop_harness::wait_all(&mut children.0, started + limit).map_err(|e| e.to_string())? {
        GroupEnd::Succeeded => {}
        GroupEnd::TimedOut => {
            return Err(format!(
                "watchdog: the loop did not finish within {limit:?}; killed (logs in {})",
                out.display()
            ))
        }
        GroupEnd::Failed(failed) => {
            let detail: Vec<String> = failed
                .iter()
                .map(|&i| {
                    let p = &children.0[i];
                    format!(
                        "the {} process failed: {} (log: {})",
                        p.name(),
                        child_error(exes[i], &p.log_text()),
                        out.join(format!("{}.log", p.name())).display()
                    )
                })
                .collect();
            return Err(detail.join(" | "));
        }
    }
    let wall = started.elapsed().as_secs_f64();
    drop(children);
    Ok(wall)
}

/// The run folder's summary, histogram logs and plots, and the summary on stdout.
fn report(lp: &Loop, model: &Path, wall: f64) -> Result<(), String> {
    let (a, out) = (lp.a, &lp.a.out);
    let ticks = teleop_record::ticks::read_run(out).map_err(|e| e.to_string())?;
    let mut s: Summary = summary::summarise(out, &ticks, &lp.plan.task, &a.assist, wall)?;
    s.model = Some(model.display().to_string());
    s.cpus = lp.layout.clone();
    summary::write_run_folder(out, &s)?;
    if !a.no_plots {
        let ticks: Vec<teleop_plot::run::RunTick> = ticks
            .iter()
            .map(|t| teleop_plot::run::RunTick {
                time: t.time,
                tool: t.tool,
                sub_task: t.sub_task,
                probs: t.state_probs.map(f64::from),
            })
            .collect();
        teleop_plot::run::plot_run(out, &lp.plan.task, &ticks)
            .map_err(|e| format!("plots: {e}"))?;
    }
    if a.json {
        println!(
            "{}",
            serde_json::to_string_pretty(&s.to_json()).unwrap_or_default()
        );
    } else {
        summary::print_human(&s, out);
    }
    Ok(())
}

/// `controller demo`: check every option (the demo's and, through `run --check`, the
/// plant's and the recogniser's), train a model unless one is given, run the loop,
/// write the run folder.
pub fn demo(a: &DemoArgs, level: Level) -> Result<(), String> {
    let plan = check_options(a)?;
    let bins = Bins::find(a, level)?;
    let lp = Loop {
        a,
        plan: &plan,
        bins: &bins,
        prefix: shm_types::services::unique_run_prefix("demo"),
        layout: cpu_layout(a.cpus, a.clock == ClockArg::Realtime),
    };
    check_children(&lp)?;
    std::fs::create_dir_all(&a.out)
        .map_err(|e| format!("--out {}: cannot create: {e}", a.out.display()))?;
    // --zenoh: the bridge first, so a bad or taken endpoint fails before any training or loop.
    let bin_dir = bins.plant.parent().unwrap_or(Path::new("."));
    let _bridge = crate::zenoh::start(
        a.zenoh.as_deref(),
        a.zenoh_namespace.as_deref(),
        bin_dir,
        &lp.prefix,
        &plan.task_arg,
        &a.out,
    )?;
    let model = match &a.model {
        Some(m) => m.clone(),
        None => train(&lp, level)?,
    };
    let wall = run_loop(&lp, &model)?;
    report(&lp, &model, wall)
}

/// The realtime demo's status line: a thread that attaches read-only to the run's channels
/// (once they exist) and prints [`teleop_topic::status::LoopStatus`]'s line every second to
/// stderr; stopped and joined when dropped.
struct StatusMonitor {
    stop: std::sync::Arc<std::sync::atomic::AtomicBool>,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl StatusMonitor {
    fn start(prefix: &str, task: &shm_types::task::TaskDescription) -> StatusMonitor {
        use std::sync::atomic::Ordering;
        let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
        let names: Vec<String> = task.states.iter().map(|s| s.name.clone()).collect();
        let (prefix, flag) = (prefix.to_string(), stop.clone());
        let thread = std::thread::spawn(move || {
            let _ = shm_types::rt::lower_to_idle();
            let Ok(services) = shm_types::services::ServiceNames::new(&prefix) else {
                return;
            };
            let Ok(node) = shm_types::services::node(&format!("status-{}", std::process::id()))
            else {
                return;
            };
            // The channels appear as the processes start.
            let mut status = None;
            let since = Instant::now();
            while status.is_none() && !flag.load(Ordering::Relaxed) {
                match teleop_topic::status::LoopStatus::attach(&node, &services, names.clone()) {
                    Ok(s) => status = Some(s),
                    Err(_) if since.elapsed() < Duration::from_secs(30) => {
                        std::thread::sleep(Duration::from_millis(50))
                    }
                    Err(e) => {
                        eprintln!("controller demo: no status line: {e}");
                        return;
                    }
                }
            }
            let Some(mut status) = status else { return };
            let mut next = Instant::now() + Duration::from_secs(1);
            while !flag.load(Ordering::Relaxed) {
                if status.poll().is_err() {
                    return;
                }
                if Instant::now() >= next {
                    eprintln!("{}", status.line());
                    next += Duration::from_secs(1);
                }
                std::thread::sleep(Duration::from_micros(250));
            }
        });
        StatusMonitor {
            stop,
            thread: Some(thread),
        }
    }
}

impl Drop for StatusMonitor {
    fn drop(&mut self) {
        self.stop.store(true, std::sync::atomic::Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}
