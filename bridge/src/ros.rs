//! The loop's messages as ROS 2 messages (CDR) and the intent as JSON: what a ROS 2 tool
//! or any Zenoh client reads from the bridge.
//!
//! | key | type | from | frame |
//! |---|---|---|---|
//! | `<ns>/joint_states` | `sensor_msgs/msg/JointState` | state: positions rad, velocities rad/s, effort empty | `frame_id` "" (joints have none) |
//! | `<ns>/wrench` | `geometry_msgs/msg/WrenchStamped` | state: the wrench at the tool point, N and N·m | [`BASE_FRAME`] |
//! | `<ns>/tool_pose` | `geometry_msgs/msg/PoseStamped` | state: tool point position m, orientation (the flange's) | [`BASE_FRAME`] |
//! | `<ns>/joint_commands` | `sensor_msgs/msg/JointState` | command: velocities rad/s (positions, effort empty; all zero on a halt) | "" |
//! | `<ns>/intent` | JSON ([`intent_json`]) | intent: the task states' names and probabilities | — |
//! | `<ns>/truth` | JSON ([`truth_json`]) | truth (simulator only): sub-task index and name, phase, hand force N | base (forces) |
//!
//! Every header stamp is the plant's **simulated** time of the state (`sequence ·
//! period`, s): identical on every host and in a replay, like ROS's `use_sim_time`; the
//! loop's `CLOCK_MONOTONIC` stamps mean nothing on another host. Joints are named
//! [`JOINT_NAMES`].

use crate::cdr::CdrWriter;
use shm_types::arm::JOINTS;
use shm_types::messages::{truth_phase, CommandMsg, GroundTruthMsg, IntentMsg, PlantStateMsg};

/// The robot's base frame, the frame of the wrench and the tool pose.
pub const BASE_FRAME: &str = "base";

/// The joints' names in `JointState.name`, base outwards.
pub const JOINT_NAMES: [&str; JOINTS] = [
    "joint_1", "joint_2", "joint_3", "joint_4", "joint_5", "joint_6",
];

/// Writes `std_msgs/msg/Header`: `builtin_interfaces/msg/Time` (int32 sec, uint32
/// nanosec) of `time` s (≥ 0; a negative or non-finite time is written as 0) and the frame.
fn header(w: &mut CdrWriter, time: f64, frame_id: &str) {
    let time = if time.is_finite() && time > 0.0 {
        time
    } else {
        0.0
    };
    let sec = time.floor();
    let nanosec = (((time - sec) * 1e9).round() as u32).min(999_999_999);
    w.i32(sec.min(i32::MAX as f64) as i32)
        .u32(nanosec)
        .string(frame_id);
}

/// `sensor_msgs/msg/JointState` of a state: names, positions, velocities, no effort.
pub fn joint_state<'a>(w: &'a mut CdrWriter, s: &PlantStateMsg) -> &'a [u8] {
    w.begin();
    header(w, s.time, "");
    w.string_seq(&JOINT_NAMES)
        .f64_seq(&s.joint_positions)
        .f64_seq(&s.joint_velocities)
        .f64_seq(&[]);
    w.bytes()
}

/// `geometry_msgs/msg/WrenchStamped` of a state: the wrench moved to the tool point, in
/// the base frame (force N, then torque N·m).
pub fn wrench_stamped<'a>(w: &'a mut CdrWriter, s: &PlantStateMsg) -> &'a [u8] {
    w.begin();
    header(w, s.time, BASE_FRAME);
    for v in s.wrench_tool_base {
        w.f64(v);
    }
    w.bytes()
}

/// `geometry_msgs/msg/PoseStamped` of a state: the tool point and the flange's orientation
/// (quaternion x, y, z, w) in the base frame.
pub fn pose_stamped<'a>(w: &'a mut CdrWriter, s: &PlantStateMsg) -> &'a [u8] {
    w.begin();
    header(w, s.time, BASE_FRAME);
    for v in s.tool_position {
        w.f64(v);
    }
    for v in s.tool_orientation {
        w.f64(v);
    }
    w.bytes()
}

/// `sensor_msgs/msg/JointState` of a command: the commanded joint velocities (zero on a
/// halt), no positions, no effort; stamped with the answered state's time.
pub fn joint_command<'a>(w: &'a mut CdrWriter, c: &CommandMsg) -> &'a [u8] {
    w.begin();
    header(w, c.time, "");
    w.string_seq(&JOINT_NAMES)
        .f64_seq(&[])
        .f64_seq(&c.joint_velocities)
        .f64_seq(&[]);
    w.bytes()
}

/// The intent as one JSON object (UTF-8), the documented message of `<ns>/intent`:
///
/// ```json
/// {"sequence": 1234, "time": 1.234, "symbols": 51,
///  "states": [{"name": "l1", "probability": 0.93}, …],
///  "most_probable": "l1", "confidence": 0.8, "cusum_alarm": false,
///  "evidence_age": 0.0, "deadline_met": true}
/// ```
///
/// `sequence` and `time` are those of the state the estimate answers; `states` has one
/// entry per task state of the model (`state_count`), named from the task description
/// (`state_names`; a state beyond the names is called `state_<i>`); `most_probable` is
/// the prior's before the first symbol (`symbols` 0), null only for a state beyond the
/// model. A non-finite number is written as null (JSON has none).
pub fn intent_json(i: &IntentMsg, state_names: &[String]) -> String {
    let count = (i.state_count as usize).min(i.state_probs.len());
    let name = |k: usize| state_name(state_names, k);
    let states: Vec<serde_json::Value> = (0..count)
        .map(|k| serde_json::json!({"name": name(k), "probability": i.state_probs[k]}))
        .collect();
    let most_probable =
        ((i.most_probable as usize) < count).then(|| name(i.most_probable as usize));
    serde_json::json!({
        "sequence": i.sequence,
        "time": i.time,
        "symbols": i.symbols,
        "states": states,
        "most_probable": most_probable,
        "confidence": i.confidence,
        "cusum_alarm": i.cusum_alarm != 0,
        "evidence_age": i.evidence_age,
        "deadline_met": i.deadline_met != 0,
    })
    .to_string()
}

/// The name of task state `k`: from the task description, `state_<k>` beyond its names.
fn state_name(state_names: &[String], k: usize) -> String {
    state_names
        .get(k)
        .cloned()
        .unwrap_or_else(|| format!("state_{k}"))
}

/// The ground truth as one JSON object (UTF-8), the documented message of `<ns>/truth`:
///
/// ```json
/// {"sequence": 1234, "time": 1.234, "sub_task": 1, "sub_task_name": "l2",
///  "phase": "following", "following": true, "gesteme": 1,
///  "hand_force": [0.4, -2.1, 0.0], "contacts": 0, "contact_force": [0.0, 0.0, 0.0],
///  "clearance": 0.012}
/// ```
///
/// `sequence` and `time` are those of the state it belongs to; `sub_task` is the index of
/// the task state the operator performs (−1 for none) and `sub_task_name` its name from the
/// task description (`state_names`; `state_<i>` beyond the names, null for none); `phase`
/// is a word ([`truth_phase::name`]); `following` says whether the tick is one on which a
/// recogniser is scored ([`GroundTruthMsg::is_following`]); `hand_force` and
/// `contact_force` are N in the base frame, `clearance` m (null when the scene is empty:
/// a non-finite number is written as null, as in the intent).
pub fn truth_json(t: &GroundTruthMsg, state_names: &[String]) -> String {
    let sub_task_name = usize::try_from(t.sub_task)
        .ok()
        .map(|k| state_name(state_names, k));
    serde_json::json!({
        "sequence": t.sequence,
        "time": t.time,
        "sub_task": t.sub_task,
        "sub_task_name": sub_task_name,
        "phase": truth_phase::name(t.phase),
        "following": t.is_following(),
        "gesteme": t.gesteme,
        "hand_force": t.hand_force,
        "contacts": t.contacts,
        "contact_force": t.contact_force,
        "clearance": t.clearance,
    })
    .to_string()
}

/// Whether `ns` maps to a valid ROS 2 topic namespace through the Zenoh–ROS 2 DDS bridge
/// (`/` + the key): the rule of [`teleop_cli::ros_namespace`], which `controller demo
/// --zenoh-namespace` applies too.
pub fn is_ros_namespace(ns: &str) -> bool {
    teleop_cli::ros_namespace("--namespace", ns).is_ok()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_stamp_splits_seconds_and_nanoseconds() {
        let mut w = CdrWriter::default();
        let s = PlantStateMsg {
            time: 12.25,
            ..Default::default()
        };
        let b = wrench_stamped(&mut w, &s);
        assert_eq!(&b[4..8], &12i32.to_le_bytes());
        assert_eq!(&b[8..12], &250_000_000u32.to_le_bytes());
        // "base" + NUL after its length; then 3 bytes of padding to 8-byte alignment.
        assert_eq!(&b[12..16], &5u32.to_le_bytes());
        assert_eq!(&b[16..21], b"base\0");
        assert_eq!(b.len(), 4 + 24 + 48);
    }

    #[test]
    fn intent_json_names_the_states() {
        let mut i = IntentMsg {
            state_count: 2,
            symbols: 3,
            most_probable: 1,
            ..Default::default()
        };
        i.state_probs[0] = 0.25;
        i.state_probs[1] = 0.75;
        i.confidence = f64::NAN;
        let v: serde_json::Value = serde_json::from_str(&intent_json(&i, &["l1".into()])).unwrap();
        assert_eq!(v["states"][0]["name"], "l1");
        assert_eq!(v["states"][1]["name"], "state_1");
        assert_eq!(v["states"][1]["probability"], 0.75);
        assert_eq!(v["most_probable"], "state_1");
        assert!(v["confidence"].is_null());
    }

    #[test]
    fn truth_json_names_the_sub_task_and_the_phase() {
        let names = ["l1".to_string(), "l2".to_string()];
        let mut t = GroundTruthMsg {
            sequence: 5,
            time: 0.005,
            sub_task: 1,
            phase: truth_phase::DEVIATING,
            hand_force: [1.5, -2.0, 0.25],
            clearance: f64::INFINITY,
            ..Default::default()
        };
        let v: serde_json::Value = serde_json::from_str(&truth_json(&t, &names)).unwrap();
        assert_eq!(v["sequence"], 5);
        assert_eq!(v["sub_task"], 1);
        assert_eq!(v["sub_task_name"], "l2");
        assert_eq!(v["phase"], "deviating");
        assert_eq!(v["following"], false);
        assert_eq!(v["hand_force"], serde_json::json!([1.5, -2.0, 0.25]));
        assert!(v["clearance"].is_null(), "an empty scene's +inf: {v}");
        t.sub_task = -1;
        t.phase = truth_phase::RETURNING;
        let v: serde_json::Value = serde_json::from_str(&truth_json(&t, &names)).unwrap();
        assert_eq!(
            (v["sub_task"].as_i64(), v["sub_task_name"].is_null()),
            (Some(-1), true)
        );
        assert_eq!(v["phase"], "returning");
        t.sub_task = 4; // beyond the names: named by index, like the intent's states
        t.phase = 99;
        let v: serde_json::Value = serde_json::from_str(&truth_json(&t, &names)).unwrap();
        assert_eq!(
            (v["sub_task_name"].as_str(), v["phase"].as_str()),
            (Some("state_4"), Some("unknown"))
        );
    }

    #[test]
    fn ros_namespaces_refuse_dashes_and_leading_digits() {
        assert!(is_ros_namespace("teleop/cell_1"));
        assert!(!is_ros_namespace("teleop/demo-12"));
        assert!(!is_ros_namespace("teleop/1cell"));
        assert!(!is_ros_namespace("teleop//x"));
    }
}
