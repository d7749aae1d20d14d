//! `recognizer train`: the flags of [`TrainOptions`] (checked and resolved by the
//! library), and the progress and output of training: model selection, the model file
//! and its provenance.

use clap::{Args, ValueEnum};
use recognizer::bank::Init;
use recognizer::data::Dataset;
use recognizer::features::{Features, Kind};
use recognizer::lhmm::Lhmm;
use recognizer::model;
use recognizer::pipeline::{self, TrainConfig};
use recognizer::select::{self, Grid};
use recognizer::task::TaskInput;
use recognizer::train::{PresetChoice, RestartChoice, SelectMode, TrainOptions, TrainOptionsError};
use serde_json::json;
use std::path::{Path, PathBuf};
use teleop_cli::Level;

/// `--task-input` (the library's `TaskInput`, described for the command line).
#[derive(Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum TaskInputArg {
    /// The index of the winning gesteme (the paper's winner-takes-all).
    Winner,
    /// The bank's normalised distribution over gestemes.
    Soft,
    /// Composed inference (the default): the task states expanded into their gesteme
    /// models' states and filtered jointly as one flat HMM on the symbols.
    Composed,
}

/// A setting that is on or off (`--gesteme-length`).
#[derive(Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum OnOff {
    /// On.
    On,
    /// Off.
    Off,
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

/// Every setting of every preset has a flag; a flag left out takes the preset's value
/// (`--preset`), and with cross-validation (`--select`) a flag given holds that setting.
/// The defaults are [`TrainOptions::default`]'s.
#[derive(Args, Clone)]
pub struct ModelOptions {
    /// Starting configuration: auto (task with a `state` column, gestemes without), paper,
    /// gestemes, task, or loop (what `controller demo` trains for the closed loop).
    #[arg(long, value_enum, default_value = "auto")]
    preset: PresetChoice,
    /// Model selection on the training data: auto (cv unless --preset paper or loop), cv
    /// or off.
    #[arg(long, value_enum, default_value = "auto")]
    select: SelectMode,
    /// Cross-validation folds (fewer when the data have fewer runs per gesteme / sequences).
    #[arg(long, default_value_t = TrainOptions::default().folds)]
    folds: usize,
    /// Threads for cross-validation (default: all cores).
    #[arg(long)]
    jobs: Option<usize>,
    /// Front-end kind [default: od; md for raw-slope and raw-curve features, whose values
    /// and changes are binned apart].
    #[arg(long, value_enum)]
    kind: Option<Kind>,
    /// What the channels are.
    #[arg(long, value_enum, default_value = "direction")]
    features: Features,
    /// Symbols: k-means centres (od) or bins per dimension (md/mdft). Preset: paper 25 (od)
    /// / 10; gestemes 20 for 2D od; task and loop 40 for od.
    #[arg(long)]
    symbols: Option<usize>,
    /// States per gesteme HMM, the same for every gesteme (preset: paper 4, gestemes 3,
    /// loop 10; task 20 where --length-states is off). Turns --length-states off.
    #[arg(long)]
    states: Option<usize>,
    /// Give each gesteme HMM as many states as SHARE × its shortest demonstration's
    /// resampled steps (2–64), or `off` (preset: task 1 for direction features, the others
    /// off). With single steps (--max-jump 1) every state is visited, so this is a minimum
    /// duration fitted to each gesteme.
    #[arg(long, value_name = "SHARE|off")]
    length_states: Option<String>,
    /// Largest forward jump of the left-right gesteme HMMs (1 = every state is visited,
    /// a minimum duration). Preset: paper and gestemes 2, task and loop 1.
    #[arg(long)]
    max_jump: Option<usize>,
    /// Emission floor of the gesteme HMMs after each Baum-Welch step (preset: paper, task
    /// and loop 1e-3, gestemes 0.03).
    #[arg(long)]
    emission_floor: Option<f64>,
    /// Resampling step for direction features, m (preset: loop 0.005; task the median
    /// sample spacing or, for densely sampled data, the median labelled segment's length
    /// / 40, whichever is longer; gestemes and paper the median sample spacing).
    #[arg(long)]
    resample: Option<f64>,
    /// Seed of every random choice.
    #[arg(long, default_value_t = TrainOptions::default().seed)]
    seed: u64,
    /// Initialisation of the gesteme HMMs (every preset: segmental).
    #[arg(long, value_enum)]
    init: Option<Init>,
    /// Baum-Welch iterations per gesteme HMM (every preset: 40).
    #[arg(long)]
    iterations: Option<usize>,
    /// Online restart scheme (every preset: cusum).
    #[arg(long, value_enum)]
    restart: Option<RestartChoice>,
    /// CUSUM drift v.
    #[arg(long, default_value_t = TrainOptions::default().cusum_drift)]
    cusum_drift: f64,
    /// CUSUM threshold h.
    #[arg(long, default_value_t = TrainOptions::default().cusum_threshold)]
    cusum_threshold: f64,
    /// How the bank feeds the task HMM (preset: paper winner, the others composed).
    #[arg(long, value_enum)]
    task_input: Option<TaskInputArg>,
    /// Floor of the task HMM's counted emission probabilities.
    #[arg(long, default_value_t = TrainOptions::default().task_emission_floor)]
    task_emission_floor: f64,
    /// Floor of the task HMM's transition probabilities, keeps unseen orders reachable
    /// (preset: loop 1e-7, others 1e-5).
    #[arg(long)]
    task_transition_floor: Option<f64>,
    /// Baum-Welch iterations for the task HMM's π and A with B held (0 = counted only).
    #[arg(long, default_value_t = TrainOptions::default().task_iterations)]
    task_iterations: usize,
    /// OD direction features: spread each gesteme state's emissions over neighbouring
    /// directions with a von Mises kernel of this angular width, radians, or `off`
    /// (preset: task and loop 0.2, others off). Helps when a few training runs left
    /// directions unseen.
    #[arg(long, value_name = "SIGMA|off")]
    emission_kernel: Option<String>,
    /// Classify whole gestemes by their length (in resampled steps) as well as their
    /// symbols: a normal distribution per gesteme, its spread pooled over the gestemes
    /// (preset: gestemes `on` for direction features, the others `off`). Direction symbols
    /// alone cannot tell a short line from a long one.
    #[arg(long, value_enum)]
    gesteme_length: Option<OnOff>,
    /// Composed inference's free-motion state, ENTER:LEAVE[:RESTART] (per-symbol
    /// probabilities of leaving every sub-task for "none of them" and of coming back, each
    /// in (0, 1); of coming back after a sub-task in the middle of the task, the share that
    /// starts the task over, in [0, 1), default 0), or `off` (preset: loop 0.003:0.15:0.01,
    /// others off): motion no sub-task explains (a transit, a wander) lowers every
    /// sub-task's probability instead of being forced onto one.
    #[arg(long, value_name = "ENTER:LEAVE[:RESTART]|off")]
    free_motion: Option<String>,
    /// Composed inference's rest cue, RADIUS:HOLD:TAIL:SHARE:REACH, or `off` (preset: loop
    /// 0.002:0.3:0.4:0.8:0.015, others off): when the tool has stayed within RADIUS m for
    /// HOLD s (the closed loop's plant clock) within REACH m of where a sub-task's
    /// demonstrations ended, SHARE of that sub-task's probability in the last TAIL
    /// fraction of its gesteme's states moves on to the next sub-task — an operator who
    /// stops at a sub-task's end starts the next one too slowly for its first chord to
    /// show it soon.
    #[arg(long, value_name = "RADIUS:HOLD:TAIL:SHARE:REACH|off")]
    rest_cue: Option<String>,
    /// Composed inference's place cue, SIGMA:FLOOR:STEP, or `off` (preset: loop
    /// 0.005:0.05:0.005, others off): each sub-task's emissions are weighted by where the
    /// tool is — a sub-task whose demonstrations pass SIGMA m farther from it than the
    /// nearest sub-task's weighs e^−½ per symbol, never less than FLOOR; points are kept
    /// every STEP m along the demonstrations. Tells the same gesteme in two sub-tasks
    /// apart by where it is done (needs the demonstrations' positions as channels).
    #[arg(long, value_name = "SIGMA:FLOOR:STEP|off")]
    place_cue: Option<String>,
}

impl ModelOptions {
    /// The library's options for these flags (only `--length-states`, `--emission-kernel`,
    /// `--free-motion`, `--rest-cue` and `--place-cue` are parsed here).
    pub fn options(&self) -> Result<TrainOptions, TrainOptionsError> {
        Ok(TrainOptions {
            preset: self.preset,
            select: self.select,
            folds: self.folds,
            jobs: self.jobs,
            kind: self.kind,
            features: self.features,
            symbols: self.symbols,
            states: self.states,
            length_states: self.length_states.as_deref().map(str::parse).transpose()?,
            max_jump: self.max_jump,
            emission_floor: self.emission_floor,
            emission_kernel: self
                .emission_kernel
                .as_deref()
                .map(str::parse)
                .transpose()?,
            gesteme_length: self.gesteme_length.map(|v| v == OnOff::On),
            resample: self.resample,
            seed: self.seed,
            init: self.init,
            iterations: self.iterations,
            restart: self.restart,
            cusum_drift: self.cusum_drift,
            cusum_threshold: self.cusum_threshold,
            task_input: self.task_input.map(TaskInput::from),
            task_emission_floor: self.task_emission_floor,
            task_transition_floor: self.task_transition_floor,
            task_iterations: self.task_iterations,
            free_motion: self.free_motion.as_deref().map(str::parse).transpose()?,
            rest_cue: self.rest_cue.as_deref().map(str::parse).transpose()?,
            place_cue: self.place_cue.as_deref().map(str::parse).transpose()?,
        })
    }
}

/// One line describing a configuration's searched settings.
fn describe(c: &TrainConfig) -> String {
    format!(
        "states {}, symbols {}, emission kernel {}, emission floor {}, gesteme length {}",
        c.bank
            .length_states
            .map_or(c.bank.states.to_string(), |s| format!(
                "from the gesteme lengths ({s} × the shortest example)"
            )),
        c.front.symbols,
        c.bank
            .emission_kernel
            .map_or("off".to_string(), |k| k.to_string()),
        c.bank.fit.emission_floor,
        if c.bank.length_model { "on" } else { "off" }
    )
}

#[derive(Args)]
pub struct TrainArgs {
    /// Training CSV (columns sequence, label, [state], channels…).
    #[arg(long)]
    data: PathBuf,
    /// Where to write the model JSON.
    #[arg(long)]
    out: PathBuf,
    /// The task the demonstrations performed (a builtin name or a task file): the rest
    /// cue's sub-task ends are then its primitives' end points, not where the
    /// demonstrations' labels changed (a demonstrator who leads the tool changes label
    /// short of the end). Needs the data's states named as the task's and x, y, z
    /// channels in the task's (base) frame.
    #[arg(long, value_name = "TASK")]
    ends_from_task: Option<String>,
    #[command(flatten)]
    options: ModelOptions,
}

pub fn run_train(a: &TrainArgs, level: Level) -> Result<(), String> {
    let options = a.options.options().map_err(|e| e.to_string())?;
    let task = a
        .ends_from_task
        .as_deref()
        .map(|name| {
            shm_types::task::TaskDescription::builtin_or_file(name)
                .map_err(|e| format!("--ends-from-task {e}"))
        })
        .transpose()?;
    train_to_file_with(&a.data, &a.out, &options, task.as_ref(), level).map(|_| ())
}

/// Each of `model_states` (by name) where `task`'s trained path has that state's primitive
/// end, for the channels x, y, z; what is wrong names the data file.
fn task_ends(
    task: &shm_types::task::TaskDescription,
    model_states: &[String],
    data: &Dataset,
) -> Result<Vec<Vec<f64>>, String> {
    if data.channels != ["x", "y", "z"] {
        return Err(format!(
            "{}: --ends-from-task needs the channels x, y, z (the task's frame); the data have {}",
            data.origin,
            data.channels.join(", ")
        ));
    }
    let names: Vec<&str> = task.states.iter().map(|s| s.name.as_str()).collect();
    if names.len() != model_states.len() {
        return Err(format!(
            "{}: the data have {} states ({}), the task {:?} (--ends-from-task) has {} ({})",
            data.origin,
            model_states.len(),
            model_states.join(", "),
            task.name,
            names.len(),
            names.join(", ")
        ));
    }
    let path = task.trained_path();
    model_states
        .iter()
        .map(|name| {
            let seg = path
                .segments()
                .iter()
                .find(|seg| &task.states[seg.state].name == name)
                .ok_or_else(|| {
                    format!(
                        "{}: state {name:?} is not a state of the task {:?} (--ends-from-task)",
                        data.origin, task.name
                    )
                })?;
            Ok(path.point_at(seg.s_start + seg.primitive.length()).to_vec())
        })
        .collect()
}

/// Trains on `data_path` with `options` and writes the model to `out`: every option is
/// checked before the data are read, and nothing is written unless training succeeded.
pub fn train_to_file(
    data_path: &Path,
    out: &Path,
    options: &TrainOptions,
    level: Level,
) -> Result<Lhmm, String> {
    train_to_file_with(data_path, out, options, None, level)
}

/// [`train_to_file`], the rest cue's ends taken from `task` when given ([`task_ends`]).
fn train_to_file_with(
    data_path: &Path,
    out: &Path,
    options: &TrainOptions,
    ends_from: Option<&shm_types::task::TaskDescription>,
    level: Level,
) -> Result<Lhmm, String> {
    options.check().map_err(|e| e.to_string())?;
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
    let progress = Progress::new(level);
    let plan = options.resolve(&data).map_err(|e| e.to_string())?;
    let preset_name = match options.preset {
        PresetChoice::Loop => "loop",
        _ => plan.preset.name(),
    };
    progress.say(&format!("preset {preset_name}: {}", describe(&plan.config)));
    if let (None, Some(step)) = (options.resample, plan.config.front.resample) {
        progress.say(&format!("resampling every {:.3} mm", step * 1000.0));
    }
    let (config, selection_json) = match plan.grid.as_ref().filter(|g| g.len() > 1) {
        Some(grid) => select_capacity(&data, &plan.config, grid, options, &progress)?,
        None => (plan.config, serde_json::Value::Null),
    };
    let mut model = pipeline::train(&data, &config, |step| {
        progress.detail(&format!("training {step}"))
    })
    .map_err(|e| e.to_string())?;
    if let Some(task) = ends_from {
        let Some(hmm) = model.task.as_mut() else {
            return Err(format!(
                "{}: --ends-from-task needs a task model (a state column)",
                data.origin
            ));
        };
        hmm.ends = task_ends(task, &hmm.states, &data)?;
        progress.say(&format!("sub-task ends from the task {:?}", task.name));
    }
    // The preset the configuration was built from: `task` for the loop preset (the task
    // preset with settings held), so that the loop's model file stays byte-identical to
    // the one its figures (docs/LOOP.md) were measured with.
    let mut provenance = json!({
        "data": data_path.display().to_string(),
        "preset": plan.preset.name(),
        "kind": options.kind(), "features": options.features, "symbols": config.front.symbols,
        "states": config.bank.states, "seed": options.seed, "iterations": config.bank.fit.iterations,
        "emission_floor": config.bank.fit.emission_floor,
        "emission_kernel": config.bank.emission_kernel,
        "gesteme_length": config.bank.length_model,
        "selection": selection_json,
        "ends_from_task": ends_from.map(|t| t.name.clone()),
    });
    if let Some(share) = config.bank.length_states {
        progress.say(&format!(
            "states from the gesteme lengths ({share} × the shortest example): {}",
            model
                .bank
                .labels
                .iter()
                .zip(&model.bank.models)
                .map(|(l, m)| format!("{l} {}", m.n_states()))
                .collect::<Vec<_>>()
                .join(", ")
        ));
        // Each gesteme its own count (only then: a loop model file stays as it was).
        provenance["length_states"] = json!(share);
        provenance["states"] = json!(model
            .bank
            .models
            .iter()
            .map(|m| m.n_states())
            .collect::<Vec<_>>());
    }
    if let Some(dir) = out.parent().filter(|p| !p.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir)
            .map_err(|e| format!("{}: cannot create: {e}", dir.display()))?;
    }
    std::fs::write(out, model::lhmm_to_json(&model, Some(provenance)))
        .map_err(|e| format!("{}: cannot write: {e}", out.display()))?;
    progress.say(&format!(
        "wrote {} ({} gestemes{}) to {}",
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
    ));
    Ok(model)
}

/// Progress on stderr, stamped with the time since training began: a line per stage at
/// the normal level, every candidate and Baum-Welch step with -v.
struct Progress {
    level: Level,
    start: std::time::Instant,
}

impl Progress {
    fn new(level: Level) -> Progress {
        Progress {
            level,
            start: std::time::Instant::now(),
        }
    }
    fn at(&self, at: Level, msg: &str) {
        if self.level >= at {
            eprintln!("[{:6.2} s] {msg}", self.start.elapsed().as_secs_f64());
        }
    }
    fn say(&self, msg: &str) {
        self.at(Level::Normal, msg)
    }
    fn detail(&self, msg: &str) {
        self.at(Level::Verbose, msg)
    }
}

/// Cross-validates the grid's candidates; returns the chosen configuration and the
/// selection's record for the provenance (null when the data cannot be split in folds).
fn select_capacity(
    data: &Dataset,
    config: &TrainConfig,
    grid: &Grid,
    options: &TrainOptions,
    progress: &Progress,
) -> Result<(TrainConfig, serde_json::Value), String> {
    let k = match select::fold_assignment(data, options.folds) {
        Err(why) => {
            progress.say(&format!("no model selection ({why}); training the preset"));
            return Ok((*config, serde_json::Value::Null));
        }
        Ok((_, k)) => k,
    };
    progress.say(&format!(
        "model selection: {} candidates, {k}-fold cross-validation over the training sequences",
        grid.len()
    ));
    let sel = select::select(
        data,
        config,
        grid,
        options.folds,
        options.workers(),
        |done, total, c| {
            progress.detail(&format!(
                "  candidate {done}/{total}: {} → {:.1} %",
                describe(&c.config),
                100.0 * c.score
            ))
        },
    )
    .map_err(|e| e.to_string())?;
    progress.say(&format!(
        "chose {} ({} {:.1} %, {} folds)",
        describe(&sel.best.config),
        sel.metric,
        100.0 * sel.best.score,
        sel.folds
    ));
    if progress.level > Level::Quiet {
        println!(
            "selected: {} ({} {:.1} %)",
            describe(&sel.best.config),
            sel.metric,
            100.0 * sel.best.score
        );
    }
    let record = json!({
        "folds": sel.folds,
        "metric": sel.metric,
        "score": sel.best.score,
        "candidates": sel.candidates.iter().map(|c| json!({
            "states": c.config.bank.states,
            "length_states": c.config.bank.length_states,
            "symbols": c.config.front.symbols,
            "emission_kernel": c.config.bank.emission_kernel,
            "emission_floor": c.config.bank.fit.emission_floor,
            "score": c.score,
        })).collect::<Vec<_>>(),
    });
    Ok((sel.best.config, record))
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::Parser;

    #[derive(Parser)]
    struct Flags {
        #[command(flatten)]
        options: ModelOptions,
    }

    fn parse(args: &[&str]) -> Result<TrainOptions, TrainOptionsError> {
        let flags = Flags::parse_from(std::iter::once("train").chain(args.iter().copied()));
        flags.options.options()
    }

    #[test]
    fn no_flags_are_the_librarys_defaults() {
        assert_eq!(parse(&[]), Ok(TrainOptions::default()));
    }

    #[test]
    fn every_flag_reaches_its_field() {
        let o = parse(&[
            "--preset",
            "loop",
            "--select",
            "cv",
            "--folds",
            "3",
            "--jobs",
            "2",
            "--kind",
            "md",
            "--features",
            "raw",
            "--symbols",
            "7",
            "--states",
            "5",
            "--max-jump",
            "3",
            "--emission-floor",
            "0.01",
            "--emission-kernel",
            "off",
            "--resample",
            "0.002",
            "--seed",
            "9",
            "--init",
            "random",
            "--iterations",
            "11",
            "--restart",
            "reset",
            "--cusum-drift",
            "0.25",
            "--cusum-threshold",
            "4",
            "--task-input",
            "soft",
            "--task-emission-floor",
            "0.002",
            "--task-transition-floor",
            "1e-6",
            "--task-iterations",
            "3",
            "--free-motion",
            "0.01:0.2",
            "--rest-cue",
            "0.001:0.5:0.3:0.6:0.02",
            "--place-cue",
            "0.03:0.1:0.02",
            "--gesteme-length",
            "off",
        ])
        .unwrap();
        use recognizer::place::PlaceCue;
        use recognizer::rest::RestCue;
        use recognizer::task::FreeMotion;
        use recognizer::train::{EmissionKernel, FreeMotionChoice, PlaceCueChoice, RestCueChoice};
        assert_eq!(
            o,
            TrainOptions {
                preset: PresetChoice::Loop,
                select: SelectMode::Cv,
                folds: 3,
                jobs: Some(2),
                kind: Some(Kind::Md),
                features: Features::Raw,
                symbols: Some(7),
                states: Some(5),
                length_states: None,
                max_jump: Some(3),
                emission_floor: Some(0.01),
                emission_kernel: Some(EmissionKernel::Off),
                gesteme_length: Some(false),
                resample: Some(0.002),
                seed: 9,
                init: Some(Init::Random),
                iterations: Some(11),
                restart: Some(RestartChoice::Reset),
                cusum_drift: 0.25,
                cusum_threshold: 4.0,
                task_input: Some(TaskInput::Soft),
                task_emission_floor: 0.002,
                task_transition_floor: Some(1e-6),
                task_iterations: 3,
                free_motion: Some(FreeMotionChoice::On(FreeMotion {
                    enter: 0.01,
                    leave: 0.2,
                    restart: 0.0
                })),
                rest_cue: Some(RestCueChoice::On(RestCue {
                    radius: 0.001,
                    hold: 0.5,
                    tail: 0.3,
                    share: 0.6,
                    reach: 0.02,
                })),
                place_cue: Some(PlaceCueChoice::On(PlaceCue {
                    sigma: 0.03,
                    floor: 0.1,
                    step: 0.02,
                })),
            }
        );
        assert_eq!(
            parse(&["--place-cue", "near"]).unwrap_err().field,
            "place_cue"
        );
        for bad in ["0.001:0.5:0.3:0.6", "0.001:0.5:0.3:x:0.02", "near"] {
            assert_eq!(parse(&["--rest-cue", bad]).unwrap_err().field, "rest_cue");
        }
        assert_eq!(
            parse(&["--rest-cue", "off"]).unwrap().rest_cue,
            Some(RestCueChoice::Off)
        );
        let e = parse(&["--emission-kernel", "wide"]).unwrap_err();
        assert_eq!(e.field, "emission_kernel");
        use recognizer::train::LengthStates;
        assert_eq!(
            parse(&["--length-states", "0.9"]).unwrap().length_states,
            Some(LengthStates::Share(0.9))
        );
        assert_eq!(
            parse(&["--length-states", "off"]).unwrap().length_states,
            Some(LengthStates::Off)
        );
        let e = parse(&["--length-states", "long"]).unwrap_err();
        assert_eq!(e.field, "length_states");
        let e = parse(&["--free-motion", "0.01"]).unwrap_err();
        assert_eq!(e.field, "free_motion");
        // ENTER:LEAVE leaves no restart share; ENTER:LEAVE:RESTART sets it (its range is
        // `TrainOptions::check`'s).
        let with = |text: &str| parse(&["--free-motion", text]).map(|o| o.free_motion);
        let restart = |text: &str| match with(text) {
            Ok(Some(FreeMotionChoice::On(f))) => f.restart,
            other => panic!("{text}: {other:?}"),
        };
        assert_eq!((restart("0.01:0.2"), restart("0.01:0.2:0.05")), (0.0, 0.05));
        assert_eq!(with("0.01:0.2:0.1:2").unwrap_err().field, "free_motion");
        assert_eq!(
            parse(&["--free-motion", "off"]).unwrap().free_motion,
            Some(FreeMotionChoice::Off)
        );
    }
}
