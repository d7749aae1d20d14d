//! MCAP recordings of the assistive teleoperation loop.
//!
//! A recording holds the loop's three channels and, from the simulator, its ground truth:
//!
//! | topic | message | log time (wall clock of) | publish time |
//! |---|---|---|---|
//! | `/teleop/state` | [`PlantStateMsg`] | `publish_ns` | simulated `time` |
//! | `/teleop/command` | [`CommandMsg`] | `send_ns` | simulated `time` of the state answered |
//! | `/teleop/intent` | [`IntentMsg`] (+ the state's and gesteme's names) | `send_ns` | simulated `time` of the state used |
//! | `/teleop/truth` | [`Truth`] (simulator only) | the state's `publish_ns` | simulated `time` |
//! | `/tf`, `/tool_pose`, `/scene` | Foxglove's well-known schemas ([`foxglove`]) | the state's or intent's | simulated `time` |
//!
//! Log times are nanoseconds since the epoch on the wall clock: each message's
//! `CLOCK_MONOTONIC` stamp (which stays in the payload, one clock for every process of the
//! machine) plus the realtime − monotonic offset read when the recording started (in the
//! metadata, `monotonic_to_realtime_ns`); publish times are simulated nanoseconds
//! (`round(time · 10⁹)`). No integer beyond 2⁵³ is a JSON number (a larger `u64` is a
//! decimal string; "no intent" is `null`), and every schema lists its fields as
//! `required`. Messages are JSON
//! (`message_encoding = "json"`) with one JSON Schema per channel (`encoding = "jsonschema"`),
//! so Foxglove opens the file and decodes every field; chunks are zstd-compressed. A
//! metadata record named [`METADATA_NAME`] holds the contract version, the rate, the clock,
//! the task (its name and its JSON, so that a plot can draw the reference path; its state
//! and gesteme names as JSON lists) and the recording tool with its version
//! ([`RecordingInfo`]).
//!
//! [`Recorder`] writes a file synchronously; [`BackgroundRecorder`] does so on a writer
//! thread fed through a preallocated bounded channel, for the plant's tick path (which
//! then copies plain `Copy` structs and allocates nothing). [`read`] gives back typed
//! messages, each channel in log order, and refuses a file of another contract version, a
//! malformed file and a file that is not MCAP.
//!
//! ```
//! use shm_types::messages::{CommandMsg, PlantStateMsg};
//! use teleop_record::{read_bytes, Recorder, RecordingInfo};
//! let mut file = std::io::Cursor::new(Vec::new());
//! let mut rec = Recorder::new(&mut file, &RecordingInfo::new("doc", "lockstep", 1000.0, "planar")).unwrap();
//! let state = PlantStateMsg { sequence: 7, time: 0.007, publish_ns: 123, ..Default::default() };
//! rec.state(&state).unwrap();
//! rec.command(&CommandMsg { sequence: 7, send_ns: 130, ..Default::default() }).unwrap();
//! rec.finish().unwrap();
//! let recording = read_bytes(file.get_ref()).unwrap();
//! assert_eq!(recording.states, vec![state]);
//! assert_eq!(recording.commands[0].sequence, 7);
//! assert_eq!(recording.info.task_name, "planar");
//! ```

#![warn(missing_docs)]

mod background;
pub mod foxglove;
mod json;
mod read;
pub mod ticks;
mod write;

pub use background::{BackgroundRecorder, Entry, Overflow, RecorderStats, TickTap};
pub use read::{read, read_bytes, ReadError, Recording};
pub use write::{wall_clock_offset_ns, RecordCounts, Recorder, WriteError};

use shm_types::arm::ArmDescription;
pub use shm_types::messages::{CommandMsg, IntentMsg, PlantStateMsg, CONTRACT_VERSION};

/// One message as one line of JSON, in the recording's encoding (the same field names; a
/// non-finite number as `null`): what `teleop-topic echo` prints.
pub trait JsonLine {
    /// The JSON object, on one line.
    fn json_line(&self) -> String;
}

impl JsonLine for PlantStateMsg {
    fn json_line(&self) -> String {
        serde_json::to_string(self).unwrap_or_default()
    }
}

impl JsonLine for CommandMsg {
    fn json_line(&self) -> String {
        serde_json::to_string(self).unwrap_or_default()
    }
}

impl JsonLine for IntentMsg {
    fn json_line(&self) -> String {
        serde_json::to_string(&json::IntentJson::from(self)).unwrap_or_default()
    }
}

/// The loop's four topics as (topic, schema name, JSON Schema): what a recording and the
/// live view (`teleop-view`) advertise for them (the live view has no ground truth).
pub fn loop_schemas() -> [(&'static str, &'static str, String); 4] {
    [
        (TOPIC_STATE, "teleop.PlantState.v3", json::state_schema()),
        (TOPIC_COMMAND, "teleop.Command.v3", json::command_schema()),
        (TOPIC_INTENT, "teleop.Intent.v3", json::intent_schema()),
        (TOPIC_TRUTH, "teleop.Truth.v3", json::truth_schema()),
    ]
}

/// Writes an intent's JSON to `w` as a recording has it: with the names of its most
/// probable state and its winning gesteme (from `state_names` / `gesteme_names`; an index
/// beyond them: no name).
pub fn write_intent_json(
    w: &mut Vec<u8>,
    m: &IntentMsg,
    state_names: &[String],
    gesteme_names: &[String],
) -> Result<(), serde_json::Error> {
    let mut j = json::IntentJson::from(m);
    j.most_probable_name = state_names.get(m.most_probable as usize).cloned();
    j.gesteme_name = gesteme_names.get(m.gesteme as usize).cloned();
    serde_json::to_writer(w, &j)
}

/// Topic of the plant state channel.
pub const TOPIC_STATE: &str = "/teleop/state";
/// Topic of the command channel.
pub const TOPIC_COMMAND: &str = "/teleop/command";
/// Topic of the intent channel.
pub const TOPIC_INTENT: &str = "/teleop/intent";
/// Topic of the simulator's ground truth.
pub const TOPIC_TRUTH: &str = "/teleop/truth";
/// Name of the recording's metadata record.
pub const METADATA_NAME: &str = "teleop";
/// The MCAP profile written in the header (none of the well-known ones applies).
pub const PROFILE: &str = "teleop";

/// The simulator's ground truth of one tick (what a real plant does not know).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Truth {
    /// Sequence number of the state.
    pub sequence: u64,
    /// Simulated time, s.
    pub time: f64,
    /// The task state (sub-task) the operator performs, −1 when none.
    pub sub_task: i32,
    /// The operator's phase: 0 following, 1 deviating, 2 returning, 3 done (plant-sim's
    /// `operator::Phase`).
    pub phase: u8,
    /// The operator's hand force on the tool, base frame, N.
    pub hand_force: [f64; 3],
    /// The operator follows the reference path (phase following, on a sub-task): the ticks
    /// the summary's tracking error counts.
    pub following: bool,
}

/// The name of a [`Truth::phase`] value: the contract's word for it
/// ([`shm_types::messages::truth_phase::name`]; `unknown` outside the contract).
pub fn phase_name(phase: u8) -> &'static str {
    shm_types::messages::truth_phase::name(u32::from(phase))
}

/// What a recording says about its run (the metadata record).
#[derive(Debug, Clone, PartialEq)]
pub struct RecordingInfo {
    /// The message contract's version ([`CONTRACT_VERSION`] when written by this build).
    pub contract_version: u32,
    /// Tick rate, Hz.
    pub rate_hz: f64,
    /// `lockstep` or `realtime`.
    pub clock: String,
    /// The task's name (a builtin name or the task file given).
    pub task_name: String,
    /// The task description's JSON (none: only the name is known).
    pub task_json: Option<String>,
    /// The arm description's JSON (`--arm FILE`; none: the builtin PowerCube).
    pub arm_json: Option<String>,
    /// The tool that wrote the file, e.g. `plant-sim run`.
    pub tool: String,
    /// That tool's version.
    pub tool_version: String,
}

impl RecordingInfo {
    /// Info for `tool` at this crate's version, contract [`CONTRACT_VERSION`], no task JSON.
    pub fn new(tool: &str, clock: &str, rate_hz: f64, task_name: &str) -> RecordingInfo {
        RecordingInfo {
            contract_version: CONTRACT_VERSION,
            rate_hz,
            clock: clock.to_string(),
            task_name: task_name.to_string(),
            task_json: None,
            arm_json: None,
            tool: tool.to_string(),
            tool_version: env!("CARGO_PKG_VERSION").to_string(),
        }
    }

    /// The task description: from the embedded JSON, else by builtin name.
    pub fn task(&self) -> Result<shm_types::task::TaskDescription, shm_types::task::TaskError> {
        match &self.task_json {
            Some(j) => shm_types::task::TaskDescription::from_json_str(j, "the recording"),
            None => shm_types::task::TaskDescription::builtin(&self.task_name),
        }
    }

    /// The arm the recording was made with: its description from the metadata, or the
    /// builtin PowerCube when none was given.
    pub fn arm(&self) -> Result<ArmDescription, shm_types::arm::ArmDescriptionError> {
        match &self.arm_json {
            Some(j) => ArmDescription::from_json(j),
            None => Ok(ArmDescription::powercube()),
        }
    }
}

/// Simulated seconds as MCAP publish time, ns (non-finite or negative: 0).
pub(crate) fn sim_ns(time: f64) -> u64 {
    if time.is_finite() && time > 0.0 {
        (time * 1e9).round() as u64
    } else {
        0
    }
}
