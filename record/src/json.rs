//! What the recording adds to the messages' JSON, and the JSON Schema of each channel (what
//! Foxglove decodes).
//!
//! The messages serialise themselves (`shm-types`' `serde` feature, by the rules of
//! `shm_types::json_rules`: floats bit-identical through serde_json's `float_roundtrip`, a
//! non-finite float as `null` read back as NaN — the kind of non-finite value is lost — no
//! integer beyond 2⁵³ as a JSON number but as a decimal string, a "none" sequence as
//! `null`). This module adds the intent's state and gesteme names, the ground truth's JSON,
//! and the schemas, which say the same (`"type": ["number", "null"]`, every field
//! `required`).

use crate::Truth;
use serde::{Deserialize, Serialize};
use serde_json::{json, Value};
use shm_types::json_rules::{nullable, nullable_array, safe_u64};
use shm_types::messages::IntentMsg;

/// [`IntentMsg`] as the recording writes it: the message, then the names of its most
/// probable state and winning gesteme (a recording knows the task; `echo` does not).
#[derive(Debug, Serialize, Deserialize)]
pub(crate) struct IntentJson {
    #[serde(flatten)]
    pub(crate) msg: IntentMsg,
    /// The most probable task state's name.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub(crate) most_probable_name: Option<String>,
    /// The winning gesteme's name.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub(crate) gesteme_name: Option<String>,
}

impl From<&IntentMsg> for IntentJson {
    fn from(m: &IntentMsg) -> Self {
        IntentJson {
            msg: *m,
            most_probable_name: None,
            gesteme_name: None,
        }
    }
}

impl From<IntentJson> for IntentMsg {
    fn from(j: IntentJson) -> Self {
        j.msg
    }
}

/// [`Truth`] as JSON.
#[derive(Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct TruthJson {
    #[serde(with = "safe_u64")]
    sequence: u64,
    #[serde(with = "nullable")]
    time: f64,
    sub_task: i32,
    phase: u8,
    phase_name: String,
    #[serde(with = "nullable_array")]
    hand_force: [f64; 3],
    following: bool,
}

impl From<&Truth> for TruthJson {
    fn from(t: &Truth) -> Self {
        TruthJson {
            sequence: t.sequence,
            time: t.time,
            sub_task: t.sub_task,
            phase: t.phase,
            phase_name: crate::phase_name(t.phase).to_string(),
            hand_force: t.hand_force,
            following: t.following,
        }
    }
}

impl From<TruthJson> for Truth {
    fn from(j: TruthJson) -> Self {
        Truth {
            sequence: j.sequence,
            time: j.time,
            sub_task: j.sub_task,
            phase: j.phase,
            hand_force: j.hand_force,
            following: j.following,
        }
    }
}

fn int(description: &str) -> Value {
    json!({"type": "integer", "description": description})
}
/// An unsigned 64-bit field: a number up to 2⁵³, a decimal string above.
fn u64_(description: &str) -> Value {
    json!({"type": ["integer", "string"], "pattern": "^[0-9]+$",
           "description": format!("{description} (a decimal string above 2^53)")})
}
fn num(description: &str) -> Value {
    json!({"type": ["number", "null"], "description": format!("{description} (null: not finite)")})
}
fn array(item: &str, n: usize, description: &str) -> Value {
    let item = if item == "number" {
        json!(["number", "null"])
    } else {
        json!(item)
    };
    json!({"type": "array", "items": {"type": item}, "minItems": n, "maxItems": n,
           "description": description})
}
fn string(description: &str) -> Value {
    json!({"type": "string", "description": description})
}
/// An object schema; every field is required but those named in `optional`.
fn object_with(title: &str, fields: Vec<(&str, Value)>, optional: &[&str]) -> String {
    let mut properties = serde_json::Map::new();
    let mut required = Vec::new();
    for (name, schema) in fields {
        if !optional.contains(&name) {
            required.push(name.to_string());
        }
        properties.insert(name.to_string(), schema);
    }
    json!({"$schema": "https://json-schema.org/draft/2020-12/schema",
           "title": title, "type": "object", "properties": properties,
           "required": required, "additionalProperties": false})
    .to_string()
}
fn object(title: &str, fields: Vec<(&str, Value)>) -> String {
    object_with(title, fields, &[])
}

/// JSON Schema of the `state` channel.
pub(crate) fn state_schema() -> String {
    object(
        "teleop.PlantState.v3",
        vec![
            ("sequence", u64_("tick number, from 0")),
            ("publish_ns", u64_("CLOCK_MONOTONIC at publication, ns")),
            ("time", num("simulated time, s")),
            ("period", num("tick period, s")),
            ("joint_positions", array("number", 6, "rad")),
            ("joint_velocities", array("number", 6, "rad/s")),
            (
                "applied_commands",
                array("number", 6, "velocity applied after clamping, rad/s"),
            ),
            (
                "wrench_sensor",
                array("number", 6, "force N, torque N·m; sensor frame"),
            ),
            (
                "wrench_tool_base",
                array("number", 6, "force N, torque N·m; at the tool, base frame"),
            ),
            (
                "tool_position",
                array("number", 3, "tool point, base frame, m"),
            ),
            (
                "tool_orientation",
                array("number", 4, "unit quaternion x y z w, base frame"),
            ),
            ("sensor_age", num("age of the sensor reading, s")),
            (
                "joint_status",
                array("integer", 6, "joint status bits per module"),
            ),
            ("sensor_status", int("sensor status bits")),
            (
                "flags",
                int("state flags (1: end of run, 2: e-stop, 4: watchdog halt)"),
            ),
            (
                "raw_counts",
                array("integer", 6, "sensor raw counts, ±16384 full scale"),
            ),
            ("filter_id", int("JR3 filter 0…6")),
            ("rejected_commands", u64_("commands refused since start-up")),
            ("session", u64_("the plant's session id")),
            ("arm_id", u64_("identity of the plant's arm description")),
        ],
    )
}

/// JSON Schema of the `command` channel.
pub(crate) fn command_schema() -> String {
    object(
        "teleop.Command.v3",
        vec![
            ("sequence", u64_("sequence of the state answered")),
            ("time", num("simulated time of that state, s")),
            (
                "receive_ns",
                u64_("CLOCK_MONOTONIC when the state was received, ns"),
            ),
            (
                "send_ns",
                u64_("CLOCK_MONOTONIC when the command was sent, ns"),
            ),
            ("joint_velocities", array("number", 6, "rad/s")),
            ("mode", int("0 velocity, 1 halt")),
            ("reasons", int("the controller's reason bits")),
            (
                "intent_sequence",
                json!({"type": ["integer", "string", "null"],
                       "description": "sequence of the intent used (null: none)"}),
            ),
            (
                "fixture_weight",
                num("weight of the fixture applied, 0 (admittance) to 1"),
            ),
            ("refused_intents", u64_("intents refused since start-up")),
            (
                "budget_overruns",
                u64_("controller ticks over their budget since start-up"),
            ),
        ],
    )
}

/// JSON Schema of the `intent` channel.
pub(crate) fn intent_schema() -> String {
    object_with(
        "teleop.Intent.v3",
        vec![
            (
                "sequence",
                u64_("sequence of the state the estimate is from"),
            ),
            ("time", num("simulated time of that state, s")),
            ("send_ns", u64_("CLOCK_MONOTONIC when sent, ns")),
            (
                "compute_ns",
                u64_("work for this sample before its send, ns"),
            ),
            (
                "state_probs",
                array("number", 16, "probability of each task state"),
            ),
            (
                "gesteme_probs",
                array("number", 32, "normalised probability of each gesteme"),
            ),
            (
                "confidence",
                num("c_t, the unnormalised likelihood of the newest symbol"),
            ),
            ("symbols", u64_("symbols processed")),
            (
                "superseded_states",
                u64_("states skipped: a newer one was waiting"),
            ),
            ("state_count", int("task states of the model")),
            ("gesteme_count", int("gestemes of the model")),
            ("most_probable", int("most probable task state")),
            ("gesteme", int("winning gesteme")),
            ("cusum_alarm", int("1 when a CUSUM alarm fired")),
            (
                "deadline_met",
                int("1 when the sample's work met the budget"),
            ),
            ("log_likelihood", num("ln P(O1…Ot)")),
            ("cusum_statistic", num("the CUSUM statistic g_t")),
            (
                "evidence_sequence",
                json!({"type": ["integer", "string", "null"],
                       "description": "newest state fully taken in (null: none)"}),
            ),
            ("evidence_age", num("age of that evidence, simulated s")),
            (
                "budget_overruns",
                u64_("ticks over the budget since start-up"),
            ),
            (
                "lost_states",
                u64_("states lost to the buffer's overflow since start-up"),
            ),
            ("deferred_symbols", u64_("buffered symbols still to replay")),
            (
                "previous_work_ns",
                u64_("all work of the previous tick incl. the warm-up, ns"),
            ),
            (
                "most_probable_name",
                string("the most probable task state's name (S1…)"),
            ),
            ("gesteme_name", string("the winning gesteme's name")),
        ],
        &["most_probable_name", "gesteme_name"],
    )
}

/// JSON Schema of the simulator's `truth` channel.
pub(crate) fn truth_schema() -> String {
    object(
        "teleop.Truth.v3",
        vec![
            ("sequence", u64_("sequence of the state")),
            ("time", num("simulated time, s")),
            ("sub_task", int("task state performed, −1 none")),
            (
                "phase",
                int("operator phase: 0 following, 1 deviating, 2 returning, 3 done"),
            ),
            (
                "phase_name",
                string("following, deviating, returning or done"),
            ),
            (
                "hand_force",
                array(
                    "number",
                    3,
                    "operator's hand force on the tool, base frame, N",
                ),
            ),
            (
                "following",
                json!({"type": "boolean", "description": "following the path"}),
            ),
        ],
    )
}
