//! The JSON form of each channel's message and its JSON Schema (what Foxglove decodes).
//!
//! The loop's messages are `#[repr(C)]` shared-memory structs without serde; each has a
//! mirror here with the same field names (the explicit padding left out). Floats are written
//! with serde_json's `float_roundtrip`, so a value read back is bit-identical. JSON has no
//! NaN or ∞: a non-finite float is written as `null` and read back as NaN (a recording of a
//! faulty driver stays readable; the kind of non-finite value is lost); the schemas say
//! so (`"type": ["number", "null"]`).
//!
//! No integer beyond 2⁵³ is written as a JSON number (JavaScript readers such as Foxglove
//! would round it): an unsigned field above 2⁵³ — a `CLOCK_MONOTONIC` stamp after 104 days
//! of uptime, a session id — is written as a decimal string, and `intent_sequence`'s
//! "none" (2⁶⁴ − 1) as `null`. Every schema lists all its fields as `required`.

use crate::Truth;
use serde::{Deserialize, Serialize};
use serde_json::{json, Value};
use shm_types::messages::{CommandMsg, IntentMsg, PlantStateMsg};

/// `f64` that reads `null` as NaN (serde_json writes a non-finite float as `null`).
mod nullable {
    use serde::{Deserialize, Deserializer, Serializer};
    pub fn serialize<S: Serializer>(v: &f64, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_f64(*v)
    }
    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
        Ok(Option::<f64>::deserialize(d)?.unwrap_or(f64::NAN))
    }
}

/// `u64` written as a JSON number up to 2⁵³ (exact in every JSON reader) and as a decimal
/// string above; both forms are read back.
mod safe_u64 {
    use serde::{de::Error, Deserialize, Deserializer, Serializer};
    /// The largest integer a JSON reader with IEEE doubles holds exactly.
    pub const MAX_EXACT: u64 = 1 << 53;
    pub fn serialize<S: Serializer>(v: &u64, s: S) -> Result<S::Ok, S::Error> {
        if *v <= MAX_EXACT {
            s.serialize_u64(*v)
        } else {
            s.collect_str(v)
        }
    }
    #[derive(Deserialize)]
    #[serde(untagged)]
    enum Either {
        Number(u64),
        Text(String),
    }
    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<u64, D::Error> {
        match Either::deserialize(d)? {
            Either::Number(v) => Ok(v),
            Either::Text(t) => t
                .parse()
                .map_err(|_| D::Error::custom(format!("{t:?} is not a u64"))),
        }
    }
}

/// A sequence number whose "none" (`u64::MAX`) is written as `null`.
mod none_sequence {
    use serde::{Deserialize, Deserializer, Serializer};
    pub fn serialize<S: Serializer>(v: &u64, s: S) -> Result<S::Ok, S::Error> {
        if *v == u64::MAX {
            s.serialize_none()
        } else {
            super::safe_u64::serialize(v, s)
        }
    }
    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<u64, D::Error> {
        #[derive(Deserialize)]
        struct Wrap(#[serde(with = "super::safe_u64")] u64);
        Ok(Option::<Wrap>::deserialize(d)?.map_or(u64::MAX, |w| w.0))
    }
}

/// `[f64; N]` that reads `null` entries as NaN.
mod nullable_array {
    use serde::ser::SerializeTuple;
    use serde::{de::Error, Deserialize, Deserializer, Serializer};
    pub fn serialize<S: Serializer, const N: usize>(v: &[f64; N], s: S) -> Result<S::Ok, S::Error> {
        let mut t = s.serialize_tuple(N)?;
        for x in v {
            t.serialize_element(x)?;
        }
        t.end()
    }
    pub fn deserialize<'de, D: Deserializer<'de>, const N: usize>(
        d: D,
    ) -> Result<[f64; N], D::Error> {
        let v = Vec::<Option<f64>>::deserialize(d)?;
        if v.len() != N {
            return Err(D::Error::invalid_length(
                v.len(),
                &"the field's fixed length",
            ));
        }
        let mut out = [0.0; N];
        for (o, x) in out.iter_mut().zip(v) {
            *o = x.unwrap_or(f64::NAN);
        }
        Ok(out)
    }
}

/// [`PlantStateMsg`] as JSON.
#[derive(Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct StateJson {
    #[serde(with = "safe_u64")]
    sequence: u64,
    #[serde(with = "safe_u64")]
    publish_ns: u64,
    #[serde(with = "nullable")]
    time: f64,
    #[serde(with = "nullable")]
    period: f64,
    #[serde(with = "nullable_array")]
    joint_positions: [f64; 6],
    #[serde(with = "nullable_array")]
    joint_velocities: [f64; 6],
    #[serde(with = "nullable_array")]
    applied_commands: [f64; 6],
    #[serde(with = "nullable_array")]
    wrench_sensor: [f64; 6],
    #[serde(with = "nullable_array")]
    wrench_tool_base: [f64; 6],
    #[serde(with = "nullable_array")]
    tool_position: [f64; 3],
    #[serde(with = "nullable_array")]
    tool_orientation: [f64; 4],
    #[serde(with = "nullable")]
    sensor_age: f64,
    joint_status: [u32; 6],
    sensor_status: u32,
    flags: u32,
    raw_counts: [i16; 6],
    filter_id: u8,
    #[serde(with = "safe_u64")]
    rejected_commands: u64,
    #[serde(with = "safe_u64")]
    session: u64,
    #[serde(with = "safe_u64")]
    arm_id: u64,
}

impl From<&PlantStateMsg> for StateJson {
    fn from(m: &PlantStateMsg) -> Self {
        StateJson {
            sequence: m.sequence,
            publish_ns: m.publish_ns,
            time: m.time,
            period: m.period,
            joint_positions: m.joint_positions,
            joint_velocities: m.joint_velocities,
            applied_commands: m.applied_commands,
            wrench_sensor: m.wrench_sensor,
            wrench_tool_base: m.wrench_tool_base,
            tool_position: m.tool_position,
            tool_orientation: m.tool_orientation,
            sensor_age: m.sensor_age,
            joint_status: m.joint_status,
            sensor_status: m.sensor_status,
            flags: m.flags,
            raw_counts: m.raw_counts,
            filter_id: m.filter_id,
            rejected_commands: m.rejected_commands,
            session: m.session,
            arm_id: m.arm_id,
        }
    }
}

impl From<StateJson> for PlantStateMsg {
    fn from(j: StateJson) -> Self {
        PlantStateMsg {
            sequence: j.sequence,
            publish_ns: j.publish_ns,
            time: j.time,
            period: j.period,
            joint_positions: j.joint_positions,
            joint_velocities: j.joint_velocities,
            applied_commands: j.applied_commands,
            wrench_sensor: j.wrench_sensor,
            wrench_tool_base: j.wrench_tool_base,
            tool_position: j.tool_position,
            tool_orientation: j.tool_orientation,
            sensor_age: j.sensor_age,
            joint_status: j.joint_status,
            sensor_status: j.sensor_status,
            flags: j.flags,
            raw_counts: j.raw_counts,
            filter_id: j.filter_id,
            _pad: [0; 3],
            rejected_commands: j.rejected_commands,
            session: j.session,
            arm_id: j.arm_id,
        }
    }
}

/// [`CommandMsg`] as JSON.
#[derive(Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct CommandJson {
    #[serde(with = "safe_u64")]
    sequence: u64,
    #[serde(with = "nullable")]
    time: f64,
    #[serde(with = "safe_u64")]
    receive_ns: u64,
    #[serde(with = "safe_u64")]
    send_ns: u64,
    #[serde(with = "nullable_array")]
    joint_velocities: [f64; 6],
    mode: u32,
    reasons: u32,
    #[serde(with = "none_sequence")]
    intent_sequence: u64,
    #[serde(with = "nullable")]
    fixture_weight: f64,
    #[serde(with = "safe_u64")]
    refused_intents: u64,
    #[serde(with = "safe_u64")]
    budget_overruns: u64,
}

impl From<&CommandMsg> for CommandJson {
    fn from(m: &CommandMsg) -> Self {
        CommandJson {
            sequence: m.sequence,
            time: m.time,
            receive_ns: m.receive_ns,
            send_ns: m.send_ns,
            joint_velocities: m.joint_velocities,
            mode: m.mode,
            reasons: m.reasons,
            intent_sequence: m.intent_sequence,
            fixture_weight: m.fixture_weight,
            refused_intents: m.refused_intents,
            budget_overruns: m.budget_overruns,
        }
    }
}

impl From<CommandJson> for CommandMsg {
    fn from(j: CommandJson) -> Self {
        CommandMsg {
            sequence: j.sequence,
            time: j.time,
            receive_ns: j.receive_ns,
            send_ns: j.send_ns,
            joint_velocities: j.joint_velocities,
            mode: j.mode,
            reasons: j.reasons,
            intent_sequence: j.intent_sequence,
            fixture_weight: j.fixture_weight,
            refused_intents: j.refused_intents,
            budget_overruns: j.budget_overruns,
        }
    }
}

/// [`IntentMsg`] as JSON.
#[derive(Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct IntentJson {
    #[serde(with = "safe_u64")]
    sequence: u64,
    #[serde(with = "nullable")]
    time: f64,
    #[serde(with = "safe_u64")]
    send_ns: u64,
    #[serde(with = "safe_u64")]
    compute_ns: u64,
    #[serde(with = "nullable_array")]
    state_probs: [f64; 16],
    #[serde(with = "nullable_array")]
    gesteme_probs: [f64; 32],
    #[serde(with = "nullable")]
    confidence: f64,
    #[serde(with = "safe_u64")]
    symbols: u64,
    #[serde(with = "safe_u64")]
    superseded_states: u64,
    state_count: u32,
    gesteme_count: u32,
    most_probable: u32,
    gesteme: u32,
    cusum_alarm: u32,
    deadline_met: u32,
    #[serde(with = "nullable")]
    log_likelihood: f64,
    #[serde(with = "nullable")]
    cusum_statistic: f64,
    #[serde(with = "none_sequence")]
    evidence_sequence: u64,
    #[serde(with = "nullable")]
    evidence_age: f64,
    #[serde(with = "safe_u64")]
    budget_overruns: u64,
    #[serde(with = "safe_u64")]
    lost_states: u64,
    #[serde(with = "safe_u64")]
    deferred_symbols: u64,
    #[serde(with = "safe_u64")]
    previous_work_ns: u64,
    /// The most probable task state's name (a recording knows the task; `echo` does not).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub(crate) most_probable_name: Option<String>,
    /// The winning gesteme's name.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub(crate) gesteme_name: Option<String>,
}

impl From<&IntentMsg> for IntentJson {
    fn from(m: &IntentMsg) -> Self {
        IntentJson {
            sequence: m.sequence,
            time: m.time,
            send_ns: m.send_ns,
            compute_ns: m.compute_ns,
            state_probs: m.state_probs,
            gesteme_probs: m.gesteme_probs,
            confidence: m.confidence,
            symbols: m.symbols,
            superseded_states: m.superseded_states,
            state_count: m.state_count,
            gesteme_count: m.gesteme_count,
            most_probable: m.most_probable,
            gesteme: m.gesteme,
            cusum_alarm: m.cusum_alarm,
            deadline_met: m.deadline_met,
            log_likelihood: m.log_likelihood,
            cusum_statistic: m.cusum_statistic,
            evidence_sequence: m.evidence_sequence,
            evidence_age: m.evidence_age,
            budget_overruns: m.budget_overruns,
            lost_states: m.lost_states,
            deferred_symbols: m.deferred_symbols,
            previous_work_ns: m.previous_work_ns,
            most_probable_name: None,
            gesteme_name: None,
        }
    }
}

impl From<IntentJson> for IntentMsg {
    fn from(j: IntentJson) -> Self {
        IntentMsg {
            sequence: j.sequence,
            time: j.time,
            send_ns: j.send_ns,
            compute_ns: j.compute_ns,
            state_probs: j.state_probs,
            gesteme_probs: j.gesteme_probs,
            confidence: j.confidence,
            symbols: j.symbols,
            superseded_states: j.superseded_states,
            state_count: j.state_count,
            gesteme_count: j.gesteme_count,
            most_probable: j.most_probable,
            gesteme: j.gesteme,
            cusum_alarm: j.cusum_alarm,
            deadline_met: j.deadline_met,
            log_likelihood: j.log_likelihood,
            cusum_statistic: j.cusum_statistic,
            evidence_sequence: j.evidence_sequence,
            evidence_age: j.evidence_age,
            budget_overruns: j.budget_overruns,
            lost_states: j.lost_states,
            deferred_symbols: j.deferred_symbols,
            previous_work_ns: j.previous_work_ns,
        }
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
