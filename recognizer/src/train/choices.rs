//! The choices of `recognizer train` that are more than a number (a preset, a selection
//! mode, a kernel width or `off`, …), parsed from their flags, and the error that names a
//! refused option.

use crate::place::PlaceCue;
use crate::rest::RestCue;
use crate::task::FreeMotion;

/// Which preset to start from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, clap::ValueEnum)]
pub enum PresetChoice {
    /// `task` when the data have a `state` column, `gestemes` otherwise.
    #[default]
    Auto,
    /// The paper's method as written (4 states, 25 OD centres, winner-takes-all task input).
    Paper,
    /// The project's best for isolated gestemes (3 states, emission floor 0.03, 20 OD centres in 2D).
    Gestemes,
    /// The project's best for tasks (composed inference, 20 single-step states, 40 OD
    /// symbols, emission kernel 0.2).
    Task,
    /// The closed loop's recogniser, what `controller demo` trains: the task preset with 10
    /// single-step states, 5 mm chords, 40 OD symbols, emission kernel 0.2, task transition
    /// floor 1e-7, and no selection.
    Loop,
}

/// Whether to choose states, symbols and emission kernel by cross-validation.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, clap::ValueEnum)]
pub enum SelectMode {
    /// Cross-validation for the `gestemes` and `task` presets, none for `paper` and `loop`.
    #[default]
    Auto,
    /// Choose states, symbols and emission kernel by k-fold cross-validation over the
    /// training sequences (settings given as flags are held).
    Cv,
    /// Train the preset (with the flags given) as it is.
    Off,
}

/// The online restart scheme.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum RestartChoice {
    /// The paper's CUSUM-RLS test.
    Cusum,
    /// Li & Okamura's starter/resetting states.
    Reset,
    /// No restarts.
    None,
}

/// The emission kernel of OD direction symbols: off, or a von Mises width in radians.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum EmissionKernel {
    /// No kernel.
    Off,
    /// Spread each state's emissions over neighbouring directions with this angular
    /// width, rad (> 0).
    Width(f64),
}

/// Gesteme states from each gesteme's length ([`crate::bank::BankConfig::length_states`]):
/// off (the `states` count for every gesteme), or a share of its shortest example.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum LengthStates {
    /// Every gesteme model gets the same number of states.
    Off,
    /// Each gets this share (> 0) of its shortest example's length.
    Share(f64),
}

/// Composed inference's free-motion state: off, or its per-symbol enter and leave
/// probabilities ([`FreeMotion`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum FreeMotionChoice {
    /// Every symbol is some sub-task's.
    Off,
    /// A free-motion state with these probabilities.
    On(FreeMotion),
}

impl std::str::FromStr for FreeMotionChoice {
    type Err = TrainOptionsError;

    /// `off`, ENTER:LEAVE (RESTART 0) or ENTER:LEAVE:RESTART (their ranges are checked by
    /// [`TrainOptions::check`]).
    fn from_str(text: &str) -> Result<FreeMotionChoice, TrainOptionsError> {
        const WHY: &str =
            "must be ENTER:LEAVE[:RESTART] (ENTER, LEAVE in (0, 1), RESTART in [0, 1)) or `off`";
        let free = |[enter, leave, restart]: [f64; 3]| {
            FreeMotionChoice::On(FreeMotion {
                enter,
                leave,
                restart,
            })
        };
        if text.split(':').count() == 2 {
            let fields = off_or_numbers(text, "free_motion", WHY)?;
            return Ok(fields.map_or(FreeMotionChoice::Off, |[e, l]| free([e, l, 0.0])));
        }
        Ok(off_or_numbers(text, "free_motion", WHY)?.map_or(FreeMotionChoice::Off, free))
    }
}

/// `off` (`None`), or N numbers separated by colons; anything else is refused as `field`
/// with `why`.
fn off_or_numbers<const N: usize>(
    text: &str,
    field: &'static str,
    why: &'static str,
) -> Result<Option<[f64; N]>, TrainOptionsError> {
    if text == "off" {
        return Ok(None);
    }
    let bad = || TrainOptionsError {
        field,
        value: format!("{text:?}"),
        why,
    };
    let v: Vec<f64> = text
        .split(':')
        .map(|x| x.trim().parse().map_err(|_| bad()))
        .collect::<Result<_, _>>()?;
    v.try_into().map(Some).map_err(|_| bad())
}

/// Composed inference's rest cue: off, or when a stop counts as a rest and what it does
/// ([`RestCue`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum RestCueChoice {
    /// A rest is no evidence.
    Off,
    /// A rest hands each sub-task's end on to the next.
    On(RestCue),
}

impl std::str::FromStr for RestCueChoice {
    type Err = TrainOptionsError;

    /// `off` or RADIUS:HOLD:TAIL:SHARE:REACH (their ranges are checked by
    /// [`TrainOptions::check`]).
    fn from_str(text: &str) -> Result<RestCueChoice, TrainOptionsError> {
        let fields = off_or_numbers(
            text,
            "rest_cue",
            "must be RADIUS:HOLD:TAIL:SHARE:REACH (m, s, two fractions in (0, 1], m) or `off`",
        )?;
        Ok(
            fields.map_or(RestCueChoice::Off, |[radius, hold, tail, share, reach]| {
                RestCueChoice::On(RestCue {
                    radius,
                    hold,
                    tail,
                    share,
                    reach,
                })
            }),
        )
    }
}

/// Composed inference's place cue: off, or how much where the tool is weighs
/// ([`PlaceCue`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum PlaceCueChoice {
    /// Where the tool is is no evidence.
    Off,
    /// Sub-tasks far from the tool weigh less.
    On(PlaceCue),
}

impl std::str::FromStr for PlaceCueChoice {
    type Err = TrainOptionsError;

    /// `off` or SIGMA:FLOOR:STEP (their ranges are checked by [`TrainOptions::check`]).
    fn from_str(text: &str) -> Result<PlaceCueChoice, TrainOptionsError> {
        let fields = off_or_numbers(
            text,
            "place_cue",
            "must be SIGMA:FLOOR:STEP (m, a fraction in (0, 1], m) or `off`",
        )?;
        Ok(fields.map_or(PlaceCueChoice::Off, |[sigma, floor, step]| {
            PlaceCueChoice::On(PlaceCue { sigma, floor, step })
        }))
    }
}

impl std::str::FromStr for EmissionKernel {
    type Err = TrainOptionsError;

    /// `off` or a number (its range is checked by [`TrainOptions::check`]).
    fn from_str(text: &str) -> Result<EmissionKernel, TrainOptionsError> {
        let width = off_or_numbers(
            text,
            "emission_kernel",
            "must be a positive width in radians or `off`",
        )?;
        Ok(width.map_or(EmissionKernel::Off, |[w]| EmissionKernel::Width(w)))
    }
}

impl std::str::FromStr for LengthStates {
    type Err = TrainOptionsError;

    /// `off` or a number (its range is checked by [`TrainOptions::check`]).
    fn from_str(text: &str) -> Result<LengthStates, TrainOptionsError> {
        let share = off_or_numbers(text, "length_states", LENGTH_STATES_RULE)?;
        Ok(share.map_or(LengthStates::Off, |[s]| LengthStates::Share(s)))
    }
}

/// What `--length-states` must be.
pub(crate) const LENGTH_STATES_RULE: &str = "must be a share in (0, 2] or `off`";

/// An option that cannot work: the field of [`TrainOptions`], the value given and the
/// rule. It reads as the flag of `recognizer train` (`--task-emission-floor 0.7: must be
/// in [0, 0.5)`).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct TrainOptionsError {
    /// The field, e.g. `task_emission_floor`.
    pub field: &'static str,
    /// Its value, as given.
    pub value: String,
    /// What it must be.
    pub why: &'static str,
}

impl std::fmt::Display for TrainOptionsError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "--{} {}: {}",
            self.field.replace('_', "-"),
            self.value,
            self.why
        )
    }
}

impl std::error::Error for TrainOptionsError {}
