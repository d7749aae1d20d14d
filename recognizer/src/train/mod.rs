//! What `recognizer train` is asked for, checked and resolved into a [`TrainConfig`].
//!
//! [`TrainOptions`] holds a preset and every setting a caller may give on top of it, one
//! field per flag of `recognizer train` (`symbols` is `--symbols`, `task_transition_floor`
//! is `--task-transition-floor`). A setting left at `None` takes the preset's value; a
//! setting given holds that setting out of the cross-validation search.
//! [`TrainOptions::check`] refuses an option that cannot work before any data are read,
//! naming the field, the value and the rule ([`TrainOptionsError`]);
//! [`TrainOptions::resolve`] then builds, for a dataset, the configuration to train and the
//! selection grid to search ([`TrainPlan`]).
//!
//! The presets themselves are [`crate::select::Preset`]; [`PresetChoice`] adds `auto` (by
//! the data) and `loop`, the closed loop's recogniser: what `controller demo` trains, the
//! task preset with the settings the loop's figures were measured with held
//! ([`TrainOptions::with_loop_settings`]).
//!
//! ```
//! use recognizer::train::{PresetChoice, TrainOptions};
//! let mut options = TrainOptions { preset: PresetChoice::Loop, ..TrainOptions::default() };
//! assert!(options.check().is_ok());
//! options.symbols = Some(0);
//! let e = options.check().unwrap_err();
//! assert_eq!((e.field, e.value.as_str()), ("symbols", "0"));
//! assert_eq!(e.to_string(), "--symbols 0: must be at least 1");
//! ```

use crate::bank::{Init, RestartMode};
use crate::cusum::CusumConfig;
use crate::data::Dataset;
use crate::features::{Features, Kind};
use crate::hmm::Topology;
use crate::pipeline::TrainConfig;
use crate::place::PlaceCue;
use crate::rest::RestCue;
use crate::select::{Grid, Preset, TASK_EMISSION_KERNEL, TASK_SYMBOLS};
use crate::task::{FreeMotion, TaskConfig, TaskInput};

/// Gesteme states of the loop preset: 10-state strictly left-right models make every
/// gesteme last at least 10 symbols, so a deviation cannot pass for a short arc.
pub const LOOP_STATES: usize = 10;
/// Transition floor of the loop preset's task HMM: the loop's operator keeps the trained
/// order; other orders stay reachable, only slower.
pub const LOOP_TASK_TRANSITION_FLOOR: f64 = 1e-7;
/// Resampling step of the loop preset, m: directions of 5 mm chords (the loop's
/// demonstrations are sampled every 10 ms, far denser than the motion's scale).
pub const LOOP_RESAMPLE_M: f64 = 0.005;
/// Free motion of the loop preset (per symbol: enter 0.003, leave 0.15): the transit
/// between passes of a repeating script, and any motion no sub-task explains, lowers every
/// sub-task's probability instead of being forced onto one, and the task starts over after
/// it. Chosen on loop runs of planar seeds 1–2 and seed 1 of two other task files
/// (docs/LOOP.md, "Tasks beyond planar"). Of free motion ending after a sub-task in the
/// middle, 1 % starts the task over (`restart`): chosen among 0, 0.01, 0.05 and 0.2 on
/// selection seeds (the 24-run loop choice set and min-jerk operator seeds 3–8; docs/LOOP.md,
/// "The prior before the first symbol, and free motion's restart share").
pub const LOOP_FREE_MOTION: FreeMotion = FreeMotion {
    enter: 0.003,
    leave: 0.15,
    restart: 0.01,
};
/// The rest cue of the loop preset: the tool within 2 mm for 0.3 s is a rest, and hands
/// 0.8 of each sub-task's mass in the last 40 % of its gesteme's states on to the next
/// sub-task where the tool is within 1.5 cm of that sub-task's end ([`crate::rest`]). Chosen on min-jerk operator runs of planar seeds 1–2
/// (trained on the scripted hand and on the min-jerk one) and the scripted hand's pause
/// cells of seeds 31–32 (docs/LOOP.md, "A second operator").
pub const LOOP_REST_CUE: RestCue = RestCue {
    radius: 0.002,
    hold: 0.3,
    tail: 0.4,
    share: 0.8,
    reach: 0.015,
};
/// The place cue of the loop preset: a sub-task whose demonstrations pass σ = 5 mm
/// farther from the tool than the nearest one's weighs e^−½ per symbol, at least 0.05;
/// points kept every 5 mm ([`crate::place`]). Chosen among σ 2.5 mm–4 cm and floors 0.05
/// and 0.2 on 22 loop runs of selection seeds (planar 1–6, staircase and hook 1–3, the
/// min-jerk operator 1–2, operator-matrix cells of seed 31; docs/LOOP.md, "The place
/// cue").
pub const LOOP_PLACE_CUE: PlaceCue = PlaceCue {
    sigma: 0.005,
    floor: 0.05,
    step: 0.005,
};

mod choices;
pub use choices::{
    EmissionKernel, FreeMotionChoice, LengthStates, PlaceCueChoice, PresetChoice, RestCueChoice,
    RestartChoice, SelectMode, TrainOptionsError,
};

/// A preset and the settings given on top of it (`None`: the preset's value).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrainOptions {
    /// The starting configuration.
    pub preset: PresetChoice,
    /// Model selection on the training data.
    pub select: SelectMode,
    /// Cross-validation folds (fewer when the data have fewer runs per gesteme or
    /// sequences); at least 2.
    pub folds: usize,
    /// Threads for cross-validation (`None`: all cores).
    pub jobs: Option<usize>,
    /// Front-end kind (`None`: MD for raw-slope and raw-curve features, whose value and changes are
    /// binned apart, OD otherwise).
    pub kind: Option<Kind>,
    /// What the channels are.
    pub features: Features,
    /// Symbols: k-means centres (OD) or bins per dimension (MD, MD-FT).
    pub symbols: Option<usize>,
    /// States per gesteme HMM (given alone, it also turns `length_states` off).
    pub states: Option<usize>,
    /// States from each gesteme's length (preset: task on, at share 1.0, for direction
    /// features; the others off). Cannot be given on with `states`.
    pub length_states: Option<LengthStates>,
    /// Largest forward jump of the left-right gesteme HMMs (1: every state is visited).
    pub max_jump: Option<usize>,
    /// Emission floor of the gesteme HMMs, in [0, 0.5).
    pub emission_floor: Option<f64>,
    /// The emission kernel of OD direction symbols.
    pub emission_kernel: Option<EmissionKernel>,
    /// Whether whole gestemes are classified by their length too
    /// ([`crate::bank::GestemeLength`]; preset: gestemes on for direction features, the
    /// others off).
    pub gesteme_length: Option<bool>,
    /// Resampling step for direction features (`None`: the preset's, else the median
    /// sample spacing of the data).
    pub resample: Option<f64>,
    /// Seed of every random choice.
    pub seed: u64,
    /// Initialisation of the gesteme HMMs.
    pub init: Option<Init>,
    /// Baum-Welch iterations per gesteme HMM.
    pub iterations: Option<usize>,
    /// Online restart scheme (`None`: CUSUM).
    pub restart: Option<RestartChoice>,
    /// CUSUM drift v (no preset changes it).
    pub cusum_drift: f64,
    /// CUSUM threshold h (no preset changes it).
    pub cusum_threshold: f64,
    /// How the bank feeds the task HMM.
    pub task_input: Option<TaskInput>,
    /// Floor of the task HMM's counted emission probabilities, in [0, 0.5) (no preset
    /// changes it).
    pub task_emission_floor: f64,
    /// Floor of the task HMM's transition probabilities, in [0, 0.5).
    pub task_transition_floor: Option<f64>,
    /// Baum-Welch iterations for the task HMM's π and A with B held (0 = counted only; no
    /// preset changes it).
    pub task_iterations: usize,
    /// Composed inference's free-motion state (preset: loop on, others off).
    pub free_motion: Option<FreeMotionChoice>,
    /// Composed inference's rest cue (preset: loop on, others off).
    pub rest_cue: Option<RestCueChoice>,
    /// Composed inference's place cue (preset: loop on, others off).
    pub place_cue: Option<PlaceCueChoice>,
}

impl Default for TrainOptions {
    /// What `recognizer train` does without options.
    fn default() -> TrainOptions {
        let cusum = CusumConfig::default();
        let task = TaskConfig::default();
        TrainOptions {
            preset: PresetChoice::Auto,
            select: SelectMode::Auto,
            folds: 5,
            jobs: None,
            kind: None,
            features: Features::Direction,
            symbols: None,
            states: None,
            length_states: None,
            max_jump: None,
            emission_floor: None,
            emission_kernel: None,
            gesteme_length: None,
            resample: None,
            seed: 0,
            init: None,
            iterations: None,
            restart: None,
            cusum_drift: cusum.drift,
            cusum_threshold: cusum.threshold,
            task_input: None,
            task_emission_floor: task.emission_floor,
            task_transition_floor: None,
            task_iterations: task.iterations,
            free_motion: None,
            rest_cue: None,
            place_cue: None,
        }
    }
}

/// What [`TrainOptions::resolve`] gives for a dataset.
#[derive(Debug, Clone, PartialEq)]
pub struct TrainPlan {
    /// The preset the configuration was built from (`task` for the loop preset, which is
    /// the task preset with settings held).
    pub preset: Preset,
    /// The configuration to train (the selection's starting point when there is a grid).
    pub config: TrainConfig,
    /// The candidates to cross-validate, or `None` for no selection.
    pub grid: Option<Grid>,
}

impl TrainOptions {
    /// The front-end kind: the one given, else MD for raw-slope and raw-curve features (a
    /// value and a change are different quantities; k-means on both at once would weigh them by their
    /// units) and OD otherwise.
    pub fn kind(&self) -> Kind {
        self.kind.unwrap_or(if self.features.has_changes() {
            Kind::Md
        } else {
            Kind::Od
        })
    }

    /// These options with the loop preset's settings filled in where none is given: the
    /// task preset, 10 single-step states, 5 mm chords, 40 symbols, emission kernel 0.2,
    /// task transition floor 1e-7, no selection unless asked for. Chosen on loop runs of
    /// seeds 1–6 (docs/LOOP.md); the loop's figures were measured with exactly this model.
    /// Any other preset is returned as it is.
    pub fn with_loop_settings(&self) -> TrainOptions {
        if self.preset != PresetChoice::Loop {
            return *self;
        }
        TrainOptions {
            preset: PresetChoice::Task,
            select: match self.select {
                SelectMode::Auto => SelectMode::Off,
                given => given,
            },
            // Ten states for every gesteme, unless states from the lengths are asked for.
            states: self.states.or(match self.length_states {
                Some(LengthStates::Share(_)) => None,
                _ => Some(LOOP_STATES),
            }),
            max_jump: self.max_jump.or(Some(1)),
            symbols: self.symbols.or(Some(TASK_SYMBOLS)),
            emission_kernel: self
                .emission_kernel
                .or(Some(EmissionKernel::Width(TASK_EMISSION_KERNEL))),
            resample: self.resample.or(Some(LOOP_RESAMPLE_M)),
            task_transition_floor: self
                .task_transition_floor
                .or(Some(LOOP_TASK_TRANSITION_FLOOR)),
            free_motion: self
                .free_motion
                .or(Some(FreeMotionChoice::On(LOOP_FREE_MOTION))),
            rest_cue: self.rest_cue.or(Some(RestCueChoice::On(LOOP_REST_CUE))),
            place_cue: self.place_cue.or(Some(PlaceCueChoice::On(LOOP_PLACE_CUE))),
            ..*self
        }
    }

    /// Refuses the first option that cannot work; needs no data, so a caller runs it
    /// before reading any file.
    pub fn check(&self) -> Result<(), TrainOptionsError> {
        fn bad<T: ToString>(
            field: &'static str,
            value: T,
            why: &'static str,
        ) -> Result<(), TrainOptionsError> {
            Err(TrainOptionsError {
                field,
                value: value.to_string(),
                why,
            })
        }
        let floor = |field, v: f64| {
            if v.is_finite() && (0.0..0.5).contains(&v) {
                Ok(())
            } else {
                bad(field, v, "must be in [0, 0.5)")
            }
        };
        if self.folds == 0 {
            return bad("folds", 0, "must be at least 1");
        }
        if self.folds < 2 {
            return bad("folds", self.folds, "must be at least 2 (cross-validation)");
        }
        if self.jobs == Some(0) {
            return bad("jobs", 0, "must be at least 1");
        }
        if let Some(step) = self.resample.filter(|s| !(s.is_finite() && *s > 0.0)) {
            return bad("resample", step, "must be a finite number > 0");
        }
        if self.symbols == Some(0) {
            return bad("symbols", 0, "must be at least 1");
        }
        if self.states == Some(0) {
            return bad("states", 0, "must be at least 1");
        }
        if self.max_jump == Some(0) {
            return bad("max_jump", 0, "must be at least 1");
        }
        if let Some(LengthStates::Share(share)) = self.length_states {
            if !(share.is_finite() && share > 0.0 && share <= 2.0) {
                return bad("length_states", share, choices::LENGTH_STATES_RULE);
            }
            if let Some(n) = self.states {
                return Err(TrainOptionsError {
                    field: "length_states",
                    value: format!("{share} with --states {n}"),
                    why: "give one: a fixed state count or states from the gesteme lengths",
                });
            }
        }
        if let Some(f) = self.emission_floor {
            floor("emission_floor", f)?;
        }
        if let Some(EmissionKernel::Width(sigma)) = self.emission_kernel {
            if !(sigma.is_finite() && sigma > 0.0) {
                return bad(
                    "emission_kernel",
                    sigma,
                    "must be a positive width in radians or `off`",
                );
            }
        }
        if !(self.cusum_drift.is_finite() && self.cusum_drift >= 0.0) {
            return bad(
                "cusum_drift",
                self.cusum_drift,
                "must be a finite number ≥ 0",
            );
        }
        if !(self.cusum_threshold.is_finite() && self.cusum_threshold > 0.0) {
            return bad(
                "cusum_threshold",
                self.cusum_threshold,
                "must be a finite number > 0",
            );
        }
        floor("task_emission_floor", self.task_emission_floor)?;
        if let Some(f) = self.task_transition_floor {
            floor("task_transition_floor", f)?;
        }
        if let Some(RestCueChoice::On(r)) = self.rest_cue {
            let positive = |v: f64| v.is_finite() && v > 0.0;
            let fraction = |v: f64| v > 0.0 && v <= 1.0;
            let why = if !(positive(r.radius) && positive(r.hold) && positive(r.reach)) {
                Some("RADIUS, HOLD and REACH must be positive")
            } else if !(fraction(r.tail) && fraction(r.share)) {
                Some("TAIL and SHARE must each be in (0, 1]")
            } else {
                None
            };
            if let Some(why) = why {
                return Err(TrainOptionsError {
                    field: "rest_cue",
                    value: format!("{}:{}:{}:{}:{}", r.radius, r.hold, r.tail, r.share, r.reach),
                    why,
                });
            }
        }
        if let Some(PlaceCueChoice::On(p)) = self.place_cue {
            if p.check().is_err() {
                return Err(TrainOptionsError {
                    field: "place_cue",
                    value: format!("{}:{}:{}", p.sigma, p.floor, p.step),
                    why: "SIGMA and STEP must be positive, FLOOR in (0, 1]",
                });
            }
        }
        if let Some(FreeMotionChoice::On(f)) = self.free_motion {
            // The ranges are the model's (`FreeMotion::check`); the flag's words here.
            if let Err(e) = f.check() {
                let (value, why) = if e.name == "restart" {
                    let value = format!("{}:{}:{}", f.enter, f.leave, f.restart);
                    (value, "RESTART must be in [0, 1)")
                } else {
                    let value = format!("{}:{}", f.enter, f.leave);
                    (value, "ENTER and LEAVE must each be in (0, 1)")
                };
                return Err(TrainOptionsError {
                    field: "free_motion",
                    value,
                    why,
                });
            }
        }
        Ok(())
    }

    /// The threads cross-validation uses.
    pub fn workers(&self) -> usize {
        self.jobs
            .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()))
    }

    /// The configuration and the selection grid for `data` (checked first).
    pub fn resolve(&self, data: &Dataset) -> Result<TrainPlan, TrainOptionsError> {
        self.check()?;
        let o = self.with_loop_settings();
        let preset = match o.preset {
            PresetChoice::Auto => Preset::for_data(data),
            PresetChoice::Paper => Preset::Paper,
            PresetChoice::Gestemes => Preset::Gestemes,
            PresetChoice::Task | PresetChoice::Loop => Preset::Task,
        };
        let preset_config = preset.config(o.kind(), o.features, data.channel_count(), o.seed);
        let mut c = preset_config;
        if let Some(m) = o.symbols {
            c.front.symbols = m;
        }
        if let Some(step) = o.resample {
            c.front.resample = Some(step);
        } else if preset == Preset::Task && o.features == Features::Direction {
            // Densely sampled demonstrations: a step of the motion's scale.
            c.front.resample = crate::select::task_resample_step(data);
        }
        if let Some(n) = o.states {
            c.bank.states = n;
            c.bank.length_states = None;
        }
        match o.length_states {
            Some(LengthStates::Off) => c.bank.length_states = None,
            Some(LengthStates::Share(share)) => c.bank.length_states = Some(share),
            None => {}
        }
        if let Some(f) = o.emission_floor {
            c.bank.fit.emission_floor = f;
        }
        match o.emission_kernel {
            Some(EmissionKernel::Off) => c.bank.emission_kernel = None,
            Some(EmissionKernel::Width(sigma)) => c.bank.emission_kernel = Some(sigma),
            None => {}
        }
        if let Some(on) = o.gesteme_length {
            c.bank.length_model = on;
        }
        if let Some(init) = o.init {
            c.bank.init = init;
        }
        if let Some(it) = o.iterations {
            c.bank.fit.iterations = it;
        }
        let jump = match (o.max_jump, c.bank.topology) {
            (Some(j), _) => j,
            (None, Topology::LeftRight { max_jump }) => max_jump,
            (None, Topology::Ergodic) => 2,
        };
        // Segmental initialisation is left-right by construction; a random start searches
        // the whole matrix.
        c.bank.topology = if c.bank.init == Init::Random {
            Topology::Ergodic
        } else {
            Topology::LeftRight { max_jump: jump }
        };
        c.restart = match o.restart {
            None | Some(RestartChoice::Cusum) => RestartMode::Cusum {
                config: CusumConfig {
                    drift: o.cusum_drift,
                    threshold: o.cusum_threshold,
                    ..CusumConfig::default()
                },
                buffer: 32,
            },
            Some(RestartChoice::Reset) => RestartMode::StarterReset,
            Some(RestartChoice::None) => RestartMode::None,
        };
        c.task = TaskConfig {
            emission_floor: o.task_emission_floor,
            transition_floor: o
                .task_transition_floor
                .unwrap_or(TaskConfig::default().transition_floor),
            iterations: o.task_iterations,
            free_motion: match o.free_motion {
                Some(FreeMotionChoice::On(f)) => Some(f),
                Some(FreeMotionChoice::Off) | None => None,
            },
            rest: match o.rest_cue {
                Some(RestCueChoice::On(r)) => Some(r),
                Some(RestCueChoice::Off) | None => None,
            },
            place: match o.place_cue {
                Some(PlaceCueChoice::On(p)) => Some(p),
                Some(PlaceCueChoice::Off) | None => None,
            },
        };
        if let Some(input) = o.task_input {
            c.task_input = input;
        }
        let cv = match o.select {
            SelectMode::Auto => preset != Preset::Paper,
            SelectMode::Cv => true,
            SelectMode::Off => false,
        };
        let grid = cv.then(|| {
            // The search around the preset, with every setting given held.
            let mut g = Grid::around(preset, &preset_config);
            if o.states.is_some() || o.length_states.is_some() {
                g.states = vec![c.bank.states];
                g.length_states = vec![c.bank.length_states];
            }
            if o.symbols.is_some() {
                g.symbols = vec![c.front.symbols];
            }
            if o.emission_kernel.is_some() {
                g.emission_kernel = vec![c.bank.emission_kernel];
            }
            if o.emission_floor.is_some() {
                g.emission_floor = vec![c.bank.fit.emission_floor];
            }
            g
        });
        Ok(TrainPlan {
            preset,
            config: c,
            grid,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn refused(options: TrainOptions) -> (&'static str, String, String) {
        let e = options.check().unwrap_err();
        let text = e.to_string();
        (e.field, e.value, text)
    }

    #[test]
    fn every_refusal_names_the_field_the_value_and_the_rule() {
        let d = TrainOptions::default();
        let cases: Vec<(TrainOptions, &str, &str, &str)> = vec![
            (
                TrainOptions { folds: 0, ..d },
                "folds",
                "0",
                "--folds 0: must be at least 1",
            ),
            (
                TrainOptions { folds: 1, ..d },
                "folds",
                "1",
                "--folds 1: must be at least 2 (cross-validation)",
            ),
            (
                TrainOptions { jobs: Some(0), ..d },
                "jobs",
                "0",
                "--jobs 0: must be at least 1",
            ),
            (
                TrainOptions {
                    resample: Some(-1.0),
                    ..d
                },
                "resample",
                "-1",
                "--resample -1: must be a finite number > 0",
            ),
            (
                TrainOptions {
                    resample: Some(f64::NAN),
                    ..d
                },
                "resample",
                "NaN",
                "--resample NaN: must be a finite number > 0",
            ),
            (
                TrainOptions {
                    symbols: Some(0),
                    ..d
                },
                "symbols",
                "0",
                "--symbols 0: must be at least 1",
            ),
            (
                TrainOptions {
                    states: Some(0),
                    ..d
                },
                "states",
                "0",
                "--states 0: must be at least 1",
            ),
            (
                TrainOptions {
                    max_jump: Some(0),
                    ..d
                },
                "max_jump",
                "0",
                "--max-jump 0: must be at least 1",
            ),
            (
                TrainOptions {
                    length_states: Some(LengthStates::Share(0.0)),
                    ..d
                },
                "length_states",
                "0",
                "--length-states 0: must be a share in (0, 2] or `off`",
            ),
            (
                TrainOptions {
                    length_states: Some(LengthStates::Share(f64::INFINITY)),
                    ..d
                },
                "length_states",
                "inf",
                "--length-states inf: must be a share in (0, 2] or `off`",
            ),
            (
                TrainOptions {
                    length_states: Some(LengthStates::Share(0.9)),
                    states: Some(12),
                    ..d
                },
                "length_states",
                "0.9 with --states 12",
                "--length-states 0.9 with --states 12: give one: a fixed state count or states \
                 from the gesteme lengths",
            ),
            (
                TrainOptions {
                    emission_floor: Some(0.5),
                    ..d
                },
                "emission_floor",
                "0.5",
                "--emission-floor 0.5: must be in [0, 0.5)",
            ),
            (
                TrainOptions {
                    emission_floor: Some(-0.1),
                    ..d
                },
                "emission_floor",
                "-0.1",
                "--emission-floor -0.1: must be in [0, 0.5)",
            ),
            (
                TrainOptions {
                    emission_kernel: Some(EmissionKernel::Width(0.0)),
                    ..d
                },
                "emission_kernel",
                "0",
                "--emission-kernel 0: must be a positive width in radians or `off`",
            ),
            (
                TrainOptions {
                    emission_kernel: Some(EmissionKernel::Width(f64::INFINITY)),
                    ..d
                },
                "emission_kernel",
                "inf",
                "--emission-kernel inf: must be a positive width in radians or `off`",
            ),
            (
                TrainOptions {
                    cusum_drift: f64::INFINITY,
                    ..d
                },
                "cusum_drift",
                "inf",
                "--cusum-drift inf: must be a finite number ≥ 0",
            ),
            (
                TrainOptions {
                    cusum_drift: -0.5,
                    ..d
                },
                "cusum_drift",
                "-0.5",
                "--cusum-drift -0.5: must be a finite number ≥ 0",
            ),
            (
                TrainOptions {
                    cusum_threshold: 0.0,
                    ..d
                },
                "cusum_threshold",
                "0",
                "--cusum-threshold 0: must be a finite number > 0",
            ),
            (
                TrainOptions {
                    task_emission_floor: f64::NAN,
                    ..d
                },
                "task_emission_floor",
                "NaN",
                "--task-emission-floor NaN: must be in [0, 0.5)",
            ),
            (
                TrainOptions {
                    task_transition_floor: Some(0.7),
                    ..d
                },
                "task_transition_floor",
                "0.7",
                "--task-transition-floor 0.7: must be in [0, 0.5)",
            ),
            (
                TrainOptions {
                    free_motion: Some(FreeMotionChoice::On(FreeMotion {
                        enter: 0.003,
                        leave: 1.0,
                        restart: 0.0,
                    })),
                    ..d
                },
                "free_motion",
                "0.003:1",
                "--free-motion 0.003:1: ENTER and LEAVE must each be in (0, 1)",
            ),
            (
                TrainOptions {
                    free_motion: Some(FreeMotionChoice::On(FreeMotion {
                        restart: 1.0,
                        ..LOOP_FREE_MOTION
                    })),
                    ..d
                },
                "free_motion",
                "0.003:0.15:1",
                "--free-motion 0.003:0.15:1: RESTART must be in [0, 1)",
            ),
            (
                TrainOptions {
                    rest_cue: Some(RestCueChoice::On(RestCue {
                        share: 1.5,
                        ..LOOP_REST_CUE
                    })),
                    ..d
                },
                "rest_cue",
                "0.002:0.3:0.4:1.5:0.015",
                "--rest-cue 0.002:0.3:0.4:1.5:0.015: TAIL and SHARE must each be in (0, 1]",
            ),
            (
                TrainOptions {
                    rest_cue: Some(RestCueChoice::On(RestCue {
                        hold: -1.0,
                        ..LOOP_REST_CUE
                    })),
                    ..d
                },
                "rest_cue",
                "0.002:-1:0.4:0.8:0.015",
                "--rest-cue 0.002:-1:0.4:0.8:0.015: RADIUS, HOLD and REACH must be positive",
            ),
            (
                TrainOptions {
                    place_cue: Some(PlaceCueChoice::On(PlaceCue {
                        floor: 0.0,
                        ..LOOP_PLACE_CUE
                    })),
                    ..d
                },
                "place_cue",
                "0.005:0:0.005",
                "--place-cue 0.005:0:0.005: SIGMA and STEP must be positive, FLOOR in (0, 1]",
            ),
        ];
        for (options, field, value, text) in cases {
            assert_eq!(
                refused(options),
                (field, value.to_string(), text.to_string())
            );
            // The loop preset fills in settings, never an invalid one over a given one.
            let looped = TrainOptions {
                preset: PresetChoice::Loop,
                ..options
            };
            assert_eq!(looped.check().unwrap_err().field, field);
        }
        assert!(d.check().is_ok());
        assert!(TrainOptions {
            preset: PresetChoice::Loop,
            ..d
        }
        .check()
        .is_ok());
    }

    #[test]
    fn an_emission_kernel_is_off_or_a_number() {
        assert_eq!("off".parse::<EmissionKernel>(), Ok(EmissionKernel::Off));
        assert_eq!(
            "0.2".parse::<EmissionKernel>(),
            Ok(EmissionKernel::Width(0.2))
        );
        let e = "wide".parse::<EmissionKernel>().unwrap_err();
        assert_eq!(
            e.to_string(),
            "--emission-kernel \"wide\": must be a positive width in radians or `off`"
        );
    }

    #[test]
    fn the_loop_preset_is_the_task_preset_with_the_loops_settings_held() {
        let looped = TrainOptions {
            preset: PresetChoice::Loop,
            seed: 3,
            ..TrainOptions::default()
        };
        let spelled_out = TrainOptions {
            preset: PresetChoice::Task,
            select: SelectMode::Off,
            states: Some(10),
            max_jump: Some(1),
            symbols: Some(40),
            emission_kernel: Some(EmissionKernel::Width(0.2)),
            resample: Some(0.005),
            task_transition_floor: Some(1e-7),
            free_motion: Some(FreeMotionChoice::On(FreeMotion {
                enter: 0.003,
                leave: 0.15,
                restart: 0.01,
            })),
            rest_cue: Some(RestCueChoice::On(RestCue {
                radius: 0.002,
                hold: 0.3,
                tail: 0.4,
                share: 0.8,
                reach: 0.015,
            })),
            place_cue: Some(PlaceCueChoice::On(PlaceCue {
                sigma: 0.005,
                floor: 0.05,
                step: 0.005,
            })),
            seed: 3,
            ..TrainOptions::default()
        };
        assert_eq!(looped.with_loop_settings(), spelled_out);
        assert_eq!(
            "0.005:0.05:0.005".parse::<PlaceCueChoice>(),
            Ok(PlaceCueChoice::On(LOOP_PLACE_CUE))
        );
        assert_eq!("off".parse::<PlaceCueChoice>(), Ok(PlaceCueChoice::Off));
        assert_eq!(
            "0.02:0.05".parse::<PlaceCueChoice>().unwrap_err().to_string(),
            "--place-cue \"0.02:0.05\": must be SIGMA:FLOOR:STEP (m, a fraction in (0, 1], m) or `off`"
        );
        // A setting given wins over the loop's, and an explicit selection mode stays.
        let given = TrainOptions {
            states: Some(6),
            select: SelectMode::Cv,
            ..looped
        };
        let resolved = given.with_loop_settings();
        assert_eq!(
            (resolved.states, resolved.select),
            (Some(6), SelectMode::Cv)
        );
        // Other presets are left alone.
        let task = TrainOptions {
            preset: PresetChoice::Task,
            ..TrainOptions::default()
        };
        assert_eq!(task.with_loop_settings(), task);
    }

    fn data(with_states: bool) -> Dataset {
        let text = if with_states {
            "sequence,label,state,x,y\n0,a,S1,0,0\n0,a,S1,0.01,0\n0,b,S2,0.02,0.01\n"
        } else {
            "sequence,label,x,y\n0,a,0,0\n0,a,0.01,0\n1,b,0.02,0.01\n"
        };
        Dataset::parse(text, "t.csv").unwrap()
    }

    #[test]
    fn raw_signals_get_their_own_kind_grid_and_no_length() {
        let d = TrainOptions::default();
        assert_eq!(d.kind(), Kind::Od);
        let slope = TrainOptions {
            features: Features::RawSlope,
            ..d
        };
        assert_eq!(slope.kind(), Kind::Md);
        assert_eq!(
            TrainOptions {
                kind: Some(Kind::Od),
                ..slope
            }
            .kind(),
            Kind::Od
        );
        // Raw signals: many more states searched (a gesteme spans many samples), MD bins
        // {10, 6} at the preset's emission floor and a low one, and no gesteme length (a
        // raw length is a duration).
        let plan = slope.resolve(&data(false)).unwrap();
        let grid = plan.grid.unwrap();
        assert_eq!(plan.config.front.kind, Kind::Md);
        assert_eq!(
            (grid.states, grid.symbols, grid.emission_floor),
            (vec![3, 10, 20, 30], vec![10, 6], vec![0.03, 1e-3])
        );
        assert!(!plan.config.bank.length_model);
        // Positions: the gesteme grid as before, with the length on.
        let plan = d.resolve(&data(false)).unwrap();
        assert_eq!(plan.grid.unwrap().states, vec![3, 4, 6]);
        assert!(plan.config.bank.length_model);
        let off = TrainOptions {
            gesteme_length: Some(false),
            ..d
        };
        assert!(!off.resolve(&data(false)).unwrap().config.bank.length_model);
    }

    #[test]
    fn resolve_builds_the_preset_and_holds_what_is_given() {
        let d = TrainOptions::default();
        let plan = TrainOptions {
            preset: PresetChoice::Loop,
            seed: 2,
            ..d
        }
        .resolve(&data(true))
        .unwrap();
        let c = plan.config;
        assert_eq!((plan.preset, plan.grid), (Preset::Task, None));
        assert_eq!(
            (c.bank.states, c.bank.topology),
            (10, Topology::LeftRight { max_jump: 1 })
        );
        assert_eq!((c.front.symbols, c.front.resample), (40, Some(0.005)));
        assert_eq!(
            (c.bank.emission_kernel, c.task.transition_floor),
            (Some(0.2), 1e-7)
        );
        assert_eq!((c.front.seed, c.bank.seed), (2, 2));

        // Auto: the task preset for data with states, its grid with the given states held.
        let plan = TrainOptions {
            states: Some(10),
            ..d
        }
        .resolve(&data(true))
        .unwrap();
        let grid = plan.grid.unwrap();
        assert_eq!(plan.preset, Preset::Task);
        assert_eq!((grid.states, grid.symbols), (vec![10], vec![40, 25]));
        assert_eq!(
            plan.config.task.transition_floor,
            TaskConfig::default().transition_floor
        );
        // ... and the gestemes preset without.
        assert_eq!(d.resolve(&data(false)).unwrap().preset, Preset::Gestemes);
        // The task preset resamples at the data's scale (here the median spacing, the
        // samples being as far apart as their segments are long); the loop at 5 mm; a
        // step given is kept; the gestemes preset leaves it to the front-end.
        let step = |o: TrainOptions, with_states| {
            o.resolve(&data(with_states)).unwrap().config.front.resample
        };
        assert_eq!(
            step(d, true),
            crate::select::task_resample_step(&data(true))
        );
        assert!(step(d, true).is_some());
        let looped = TrainOptions {
            preset: PresetChoice::Loop,
            ..d
        };
        assert_eq!(step(looped, true), Some(LOOP_RESAMPLE_M));
        let given = TrainOptions {
            resample: Some(0.003),
            ..d
        };
        assert_eq!(step(given, true), Some(0.003));
        assert_eq!(step(d, false), None);

        // The task preset's states follow the gesteme lengths; its grid also tries the
        // fixed counts (each once: a length-given candidate ignores the states axis).
        let plan = d.resolve(&data(true)).unwrap();
        assert_eq!(plan.config.bank.length_states, Some(1.0));
        let grid = plan.grid.unwrap();
        assert_eq!(grid.length_states, vec![Some(1.0), None]);
        let shapes: Vec<(Option<f64>, usize, usize)> = grid
            .candidates(&plan.config)
            .iter()
            .map(|c| (c.bank.length_states, c.bank.states, c.front.symbols))
            .collect();
        assert_eq!(
            shapes,
            [
                (Some(1.0), 20, 40),
                (Some(1.0), 20, 25),
                (None, 20, 40),
                (None, 20, 25),
                (None, 10, 40),
                (None, 10, 25)
            ]
        );
        assert_eq!(grid.len(), shapes.len());
        // A share given holds it; `off` falls back to the fixed count; the loop keeps its
        // ten states unless a share is asked for.
        let held = |length_states, preset| {
            let plan = TrainOptions {
                length_states,
                preset,
                ..d
            }
            .resolve(&data(true))
            .unwrap();
            (
                plan.config.bank.length_states,
                plan.config.bank.states,
                plan.grid.map(|g| (g.length_states, g.states)),
            )
        };
        let auto = PresetChoice::Auto;
        assert_eq!(
            held(Some(LengthStates::Share(0.8)), auto),
            (Some(0.8), 20, Some((vec![Some(0.8)], vec![20])))
        );
        assert_eq!(
            held(Some(LengthStates::Off), auto),
            (None, 20, Some((vec![None], vec![20])))
        );
        assert_eq!(held(None, PresetChoice::Loop), (None, 10, None));
        assert_eq!(
            held(Some(LengthStates::Share(1.0)), PresetChoice::Loop),
            (Some(1.0), 20, None)
        );
        // Given states turn the lengths off.
        let fixed = TrainOptions {
            states: Some(10),
            ..d
        }
        .resolve(&data(true))
        .unwrap();
        assert_eq!(fixed.config.bank.length_states, None);
        assert_eq!(fixed.grid.unwrap().length_states, vec![None]);

        // The paper's preset is not searched unless asked; a random start is ergodic.
        let paper = TrainOptions {
            preset: PresetChoice::Paper,
            ..d
        };
        assert_eq!(paper.resolve(&data(true)).unwrap().grid, None);
        let plan = TrainOptions {
            select: SelectMode::Cv,
            init: Some(Init::Random),
            ..paper
        }
        .resolve(&data(true))
        .unwrap();
        assert_eq!(plan.grid.map(|g| g.len()), Some(1));
        assert_eq!(plan.config.bank.topology, Topology::Ergodic);

        // resolve checks first.
        let e = TrainOptions {
            states: Some(0),
            ..d
        }
        .resolve(&data(true))
        .unwrap_err();
        assert_eq!(e.field, "states");
    }
}
