//! The JSON of each message, byte for byte, pinned: the `serde` derive of `shm-types` must
//! write what the recording has always written, the awkward values included — NaN and ∞ as
//! null, a u64 above 2^53 as a string, "none" sequences as null, -0.0, 1e-300. The expected
//! lines were produced by the hand-written mirror structs this derive replaced (record/src/
//! json.rs at ddee7ee, fed the same messages); a recording written before reads back the
//! same, and one written now reads the same in an older reader.

use teleop_record::{write_intent_json, CommandMsg, IntentMsg, JsonLine, PlantStateMsg};

fn lines() -> [String; 3] {
    let mut s = PlantStateMsg::default();
    s.sequence = 7;
    s.publish_ns = (1u64 << 53) + 1;
    s.time = 0.1 + 0.2;
    s.period = f64::NAN;
    s.joint_positions = [1.0, -0.5, f64::INFINITY, 1e-300, 3.25, -0.0];
    s.tool_orientation = [0.0, 0.0, 0.0, 1.0];
    s.joint_status = [1, 2, 4, 8, 0, 5];
    s.sensor_status = 0x103;
    s.flags = 5;
    s.raw_counts = [-16384, 16383, 0, 1, -1, 7];
    s.filter_id = 3;
    s._pad = [9, 9, 9];
    s.session = u64::MAX;
    s.arm_id = 12345;
    let mut c = CommandMsg::default();
    c.sequence = 3;
    c.send_ns = 1u64 << 53;
    c.joint_velocities = [0.1, f64::NAN, 0.0, 0.0, 0.0, -1.5];
    c.mode = 1;
    c.reasons = 0x44;
    c.intent_sequence = u64::MAX;
    c.fixture_weight = 0.75;
    let mut i = IntentMsg::default();
    i.sequence = 11;
    i.state_probs[0] = 0.25;
    i.state_probs[1] = f64::NAN;
    i.gesteme_probs[31] = 1.0;
    i.state_count = 5;
    i.most_probable = 1;
    i.evidence_sequence = u64::MAX;
    i.log_likelihood = f64::NEG_INFINITY;
    i.previous_work_ns = u64::MAX - 1;
    [s.json_line(), c.json_line(), i.json_line()]
}

const EXPECTED: [&str; 3] = [
    r#"{"sequence":7,"publish_ns":"9007199254740993","time":0.30000000000000004,"period":null,"joint_positions":[1.0,-0.5,null,1e-300,3.25,-0.0],"joint_velocities":[0.0,0.0,0.0,0.0,0.0,0.0],"applied_commands":[0.0,0.0,0.0,0.0,0.0,0.0],"wrench_sensor":[0.0,0.0,0.0,0.0,0.0,0.0],"wrench_tool_base":[0.0,0.0,0.0,0.0,0.0,0.0],"tool_position":[0.0,0.0,0.0],"tool_orientation":[0.0,0.0,0.0,1.0],"sensor_age":0.0,"joint_status":[1,2,4,8,0,5],"sensor_status":259,"flags":5,"raw_counts":[-16384,16383,0,1,-1,7],"filter_id":3,"rejected_commands":0,"session":"18446744073709551615","arm_id":12345}"#,
    r#"{"sequence":3,"time":0.0,"receive_ns":0,"send_ns":9007199254740992,"joint_velocities":[0.1,null,0.0,0.0,0.0,-1.5],"mode":1,"reasons":68,"intent_sequence":null,"fixture_weight":0.75,"refused_intents":0,"budget_overruns":0}"#,
    r#"{"sequence":11,"time":0.0,"send_ns":0,"compute_ns":0,"state_probs":[0.25,null,0.0,0.0,0.0,0.0,0.0,0.0,0.0,0.0,0.0,0.0,0.0,0.0,0.0,0.0],"gesteme_probs":[0.0,0.0,0.0,0.0,0.0,0.0,0.0,0.0,0.0,0.0,0.0,0.0,0.0,0.0,0.0,0.0,0.0,0.0,0.0,0.0,0.0,0.0,0.0,0.0,0.0,0.0,0.0,0.0,0.0,0.0,0.0,1.0],"confidence":0.0,"symbols":0,"superseded_states":0,"state_count":5,"gesteme_count":0,"most_probable":1,"gesteme":0,"cusum_alarm":0,"deadline_met":0,"log_likelihood":null,"cusum_statistic":0.0,"evidence_sequence":null,"evidence_age":0.0,"budget_overruns":0,"lost_states":0,"deferred_symbols":0,"previous_work_ns":"18446744073709551614"}"#,
];

/// An intent as a recording writes it: the message, then its state's and gesteme's names.
const EXPECTED_NAMED_INTENT: &str = r#"{"sequence":0,"time":0.0,"send_ns":0,"compute_ns":0,"state_probs":[0.0,0.0,0.0,0.0,0.0,0.0,0.0,0.0,0.0,0.0,0.0,0.0,0.0,0.0,0.0,0.0],"gesteme_probs":[0.0,0.0,0.0,0.0,0.0,0.0,0.0,0.0,0.0,0.0,0.0,0.0,0.0,0.0,0.0,0.0,0.0,0.0,0.0,0.0,0.0,0.0,0.0,0.0,0.0,0.0,0.0,0.0,0.0,0.0,0.0,0.0],"confidence":0.0,"symbols":0,"superseded_states":0,"state_count":2,"gesteme_count":0,"most_probable":1,"gesteme":0,"cusum_alarm":0,"deadline_met":0,"log_likelihood":0.0,"cusum_statistic":0.0,"evidence_sequence":0,"evidence_age":0.0,"budget_overruns":0,"lost_states":0,"deferred_symbols":0,"previous_work_ns":0,"most_probable_name":"S2","gesteme_name":"g0"}"#;

#[test]
fn every_message_writes_the_recordings_bytes() {
    for (line, expected) in lines().iter().zip(EXPECTED) {
        assert_eq!(line, expected);
    }
    let i = IntentMsg {
        most_probable: 1,
        gesteme: 0,
        state_count: 2,
        ..IntentMsg::default()
    };
    let mut named = Vec::new();
    write_intent_json(&mut named, &i, &["S1".into(), "S2".into()], &["g0".into()]).unwrap();
    assert_eq!(String::from_utf8(named).unwrap(), EXPECTED_NAMED_INTENT);
}

#[test]
fn the_recordings_bytes_read_back_to_the_same_messages() {
    let state: PlantStateMsg = serde_json::from_str(EXPECTED[0]).unwrap();
    let command: CommandMsg = serde_json::from_str(EXPECTED[1]).unwrap();
    let intent: IntentMsg = serde_json::from_str(EXPECTED[2]).unwrap();
    // Written again, byte for byte (NaN and ∞ came back as NaN, and go out as null again).
    assert_eq!(state.json_line(), EXPECTED[0]);
    assert_eq!(command.json_line(), EXPECTED[1]);
    assert_eq!(intent.json_line(), EXPECTED[2]);
    assert_eq!(state.session, u64::MAX);
    assert_eq!(state.publish_ns, (1u64 << 53) + 1);
    assert!(state.period.is_nan() && state.joint_positions[2].is_nan());
    assert_eq!(state.joint_positions[5].to_bits(), (-0.0f64).to_bits());
    assert_eq!(state._pad, [0; 3], "the padding is not in the JSON");
    assert_eq!(command.intent_sequence, u64::MAX);
    assert_eq!(intent.previous_work_ns, u64::MAX - 1);
    assert!(intent.log_likelihood.is_nan(), "−∞ was written as null");
    // A field the message does not have is refused, as the mirror structs refused it.
    let extra = EXPECTED[1].replacen('{', r#"{"bogus":1,"#, 1);
    assert!(serde_json::from_str::<CommandMsg>(&extra).is_err());
}
