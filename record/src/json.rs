//! The JSON form of each channel's message and its JSON Schema (what Foxglove decodes).
//!
//! The loop's messages are `#[repr(C)]` shared-memory structs without serde; each has a
//! mirror here with the same field names (the explicit padding left out). Floats are written
//! with serde_json's `float_roundtrip`, so a value read back is bit-identical. JSON has no
//! NaN or ∞: a non-finite float is written as `null` and read back as NaN (a recording of a
//! faulty driver stays readable; the kind of non-finite value is lost).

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
    sequence: u64,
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
    rejected_commands: u64,
    session: u64,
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
    sequence: u64,
    #[serde(with = "nullable")]
    time: f64,
    receive_ns: u64,
    send_ns: u64,
    #[serde(with = "nullable_array")]
    joint_velocities: [f64; 6],
    mode: u32,
    reasons: u32,
    intent_sequence: u64,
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
        }
    }
}

/// [`IntentMsg`] as JSON.
#[derive(Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct IntentJson {
    sequence: u64,
    #[serde(with = "nullable")]
    time: f64,
    send_ns: u64,
    compute_ns: u64,
    #[serde(with = "nullable_array")]
    state_probs: [f64; 16],
    #[serde(with = "nullable_array")]
    gesteme_probs: [f64; 32],
    #[serde(with = "nullable")]
    confidence: f64,
    symbols: u64,
    overruns: u64,
    state_count: u32,
    gesteme_count: u32,
    most_probable: u32,
    gesteme: u32,
    cusum_alarm: u32,
    #[serde(with = "nullable")]
    log_likelihood: f64,
    #[serde(with = "nullable")]
    cusum_statistic: f64,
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
            overruns: m.overruns,
            state_count: m.state_count,
            gesteme_count: m.gesteme_count,
            most_probable: m.most_probable,
            gesteme: m.gesteme,
            cusum_alarm: m.cusum_alarm,
            log_likelihood: m.log_likelihood,
            cusum_statistic: m.cusum_statistic,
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
            overruns: j.overruns,
            state_count: j.state_count,
            gesteme_count: j.gesteme_count,
            most_probable: j.most_probable,
            gesteme: j.gesteme,
            cusum_alarm: j.cusum_alarm,
            _pad: 0,
            log_likelihood: j.log_likelihood,
            cusum_statistic: j.cusum_statistic,
        }
    }
}

/// [`Truth`] as JSON.
#[derive(Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct TruthJson {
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
fn num(description: &str) -> Value {
    json!({"type": "number", "description": description})
}
fn array(item: &str, n: usize, description: &str) -> Value {
    json!({"type": "array", "items": {"type": item}, "minItems": n, "maxItems": n,
           "description": description})
}
fn object(title: &str, fields: Vec<(&str, Value)>) -> String {
    let mut properties = serde_json::Map::new();
    for (name, schema) in fields {
        properties.insert(name.to_string(), schema);
    }
    json!({"$schema": "https://json-schema.org/draft/2020-12/schema",
           "title": title, "type": "object", "properties": properties})
    .to_string()
}

/// JSON Schema of the `state` channel.
pub(crate) fn state_schema() -> String {
    object(
        "teleop.PlantState.v3",
        vec![
            ("sequence", int("tick number, from 0")),
            ("publish_ns", int("CLOCK_MONOTONIC at publication, ns")),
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
            ("rejected_commands", int("commands refused since start-up")),
            ("session", int("the plant's session id")),
            ("arm_id", int("identity of the plant's arm description")),
        ],
    )
}

/// JSON Schema of the `command` channel.
pub(crate) fn command_schema() -> String {
    object(
        "teleop.Command.v3",
        vec![
            ("sequence", int("sequence of the state answered")),
            ("time", num("simulated time of that state, s")),
            (
                "receive_ns",
                int("CLOCK_MONOTONIC when the state was received, ns"),
            ),
            (
                "send_ns",
                int("CLOCK_MONOTONIC when the command was sent, ns"),
            ),
            ("joint_velocities", array("number", 6, "rad/s")),
            ("mode", int("0 velocity, 1 halt")),
            ("reasons", int("the controller's reason bits")),
            (
                "intent_sequence",
                int("sequence of the intent used (2^64−1: none)"),
            ),
        ],
    )
}

/// JSON Schema of the `intent` channel.
pub(crate) fn intent_schema() -> String {
    object(
        "teleop.Intent.v3",
        vec![
            (
                "sequence",
                int("sequence of the state the estimate is from"),
            ),
            ("time", num("simulated time of that state, s")),
            ("send_ns", int("CLOCK_MONOTONIC when sent, ns")),
            ("compute_ns", int("LHMM update time, ns")),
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
            ("symbols", int("symbols processed")),
            ("overruns", int("states skipped")),
            ("state_count", int("task states of the model")),
            ("gesteme_count", int("gestemes of the model")),
            ("most_probable", int("most probable task state")),
            ("gesteme", int("winning gesteme")),
            ("cusum_alarm", int("1 when a CUSUM alarm fired")),
            ("log_likelihood", num("ln P(O1…Ot)")),
            ("cusum_statistic", num("the CUSUM statistic g_t")),
        ],
    )
}

/// JSON Schema of the simulator's `truth` channel.
pub(crate) fn truth_schema() -> String {
    object(
        "teleop.Truth.v3",
        vec![
            ("sequence", int("sequence of the state")),
            ("time", num("simulated time, s")),
            ("sub_task", int("task state performed, −1 none")),
            (
                "phase",
                int("operator phase: 0 following, 1 deviating, 2 returning, 3 done"),
            ),
            ("phase_name", json!({"type": "string"})),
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
