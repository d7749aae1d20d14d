//! What a Foxglove (JavaScript) reader of a recording relies on: each message matches its
//! channel's JSON Schema (every field required and typed, nothing extra), no integer beyond
//! 2⁵³ is a JSON number, log times are on the wall clock, and intents carry their state's
//! and gesteme's names. Checked on the raw MCAP records, independently of `teleop_record::read`.

use serde_json::Value;
use shm_types::messages::{CommandMsg, IntentMsg, PlantStateMsg};
use teleop_record::{Recorder, RecordingInfo, Truth};

const MAX_EXACT: u64 = 1 << 53;

/// A recording with awkward values: a session above 2⁵³, "no intent" (2⁶⁴ − 1), a NaN,
/// stamps taken from the real CLOCK_MONOTONIC.
fn recording() -> Vec<u8> {
    let task = shm_types::task::TaskDescription::builtin("planar").unwrap();
    let mut info = RecordingInfo::new("schema test", "realtime", 1000.0, "planar");
    info.task_json = Some(task.to_json());
    let mut file = std::io::Cursor::new(Vec::new());
    let mut rec = Recorder::new(&mut file, &info).unwrap();
    let now = shm_types::rt::monotonic_ns();
    for k in 0..20u64 {
        let ns = now + k * 1_000_000;
        rec.state(&PlantStateMsg {
            sequence: k,
            time: k as f64 * 1e-3,
            period: 1e-3,
            publish_ns: ns,
            session: u64::MAX - k,
            sensor_age: if k == 3 { f64::NAN } else { 0.0 },
            ..Default::default()
        })
        .unwrap();
        rec.command(&CommandMsg {
            sequence: k,
            send_ns: ns + 10,
            receive_ns: ns + 5,
            intent_sequence: if k < 5 { u64::MAX } else { k - 1 },
            ..Default::default()
        })
        .unwrap();
        let mut intent = IntentMsg {
            sequence: k,
            send_ns: ns + 20,
            state_count: 6,
            gesteme_count: 3,
            most_probable: (k % 6) as u32,
            gesteme: task.gesteme_of_state((k % 6) as usize) as u32,
            ..Default::default()
        };
        intent.state_probs[(k % 6) as usize] = 1.0;
        rec.intent(&intent).unwrap();
        rec.truth(
            &Truth {
                sequence: k,
                sub_task: (k % 6) as i32,
                ..Default::default()
            },
            ns,
        )
        .unwrap();
    }
    rec.finish().unwrap();
    file.into_inner()
}

/// The JSON types a value has (`integer` is also a `number`).
fn types_of(v: &Value) -> Vec<&'static str> {
    match v {
        Value::Null => vec!["null"],
        Value::Bool(_) => vec!["boolean"],
        Value::Number(n) if n.is_u64() || n.is_i64() => vec!["integer", "number"],
        Value::Number(_) => vec!["number"],
        Value::String(_) => vec!["string"],
        Value::Array(_) => vec!["array"],
        Value::Object(_) => vec!["object"],
    }
}

fn allowed(schema: &Value) -> Vec<String> {
    match &schema["type"] {
        Value::String(t) => vec![t.clone()],
        Value::Array(ts) => ts
            .iter()
            .filter_map(|t| t.as_str().map(String::from))
            .collect(),
        _ => panic!("schema without a type: {schema}"),
    }
}

fn check(value: &Value, schema: &Value, at: &str) {
    let types = types_of(value);
    let ok = allowed(schema);
    assert!(
        types.iter().any(|t| ok.iter().any(|o| o == t)),
        "{at}: {value} is {types:?}, the schema allows {ok:?}"
    );
    if let Value::Number(n) = value {
        if let Some(u) = n.as_u64() {
            assert!(
                u <= MAX_EXACT,
                "{at}: integer {u} beyond 2^53 written as a number"
            );
        }
    }
    if let (Value::Array(items), Some(item_schema)) = (value, schema.get("items")) {
        for (k, item) in items.iter().enumerate() {
            check(item, item_schema, &format!("{at}[{k}]"));
        }
    }
}

#[test]
fn every_message_matches_its_schema_and_no_integer_passes_2_to_the_53() {
    let bytes = recording();
    let mut seen = std::collections::BTreeMap::<String, usize>::new();
    for message in mcap::MessageStream::new(&bytes).unwrap() {
        let m = message.unwrap();
        let schema_record = m
            .channel
            .schema
            .as_ref()
            .expect("every channel has a schema");
        assert_eq!(schema_record.encoding, "jsonschema");
        let schema: Value = serde_json::from_slice(&schema_record.data).unwrap();
        let value: Value = serde_json::from_slice(&m.data).unwrap();
        let properties = schema["properties"].as_object().unwrap();
        let required: Vec<&str> = schema["required"]
            .as_array()
            .unwrap_or_else(|| panic!("{}: no required list", m.channel.topic))
            .iter()
            .map(|r| r.as_str().unwrap())
            .collect();
        let object = value.as_object().unwrap();
        for r in &required {
            assert!(
                object.contains_key(*r),
                "{}: {r} missing in {value}",
                m.channel.topic
            );
        }
        for (key, v) in object {
            let s = properties
                .get(key)
                .unwrap_or_else(|| panic!("{}: {key} is not in the schema", m.channel.topic));
            check(v, s, &format!("{}.{key}", m.channel.topic));
        }
        *seen.entry(m.channel.topic.clone()).or_default() += 1;
    }
    // The loop's four channels and the three 3D topics.
    assert_eq!(seen.len(), 7, "{seen:?}");
}

#[test]
fn log_times_are_on_the_wall_clock_and_intents_are_named() {
    let bytes = recording();
    let wall_now = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .unwrap()
        .as_nanos() as i128;
    let mut intents = 0;
    for message in mcap::MessageStream::new(&bytes).unwrap() {
        let m = message.unwrap();
        // Within a minute of now, not seconds after boot.
        assert!(
            (i128::from(m.log_time) - wall_now).abs() < 60_000_000_000,
            "{}: log_time {} is not the wall clock ({wall_now})",
            m.channel.topic,
            m.log_time
        );
        if m.channel.topic == teleop_record::TOPIC_INTENT {
            let v: Value = serde_json::from_slice(&m.data).unwrap();
            let k = v["most_probable"].as_u64().unwrap() as usize;
            assert_eq!(v["most_probable_name"], format!("S{}", k + 1), "{v}");
            assert!(v["gesteme_name"].is_string(), "{v}");
            intents += 1;
        }
        if m.channel.topic == teleop_record::TOPIC_COMMAND {
            let v: Value = serde_json::from_slice(&m.data).unwrap();
            let k = v["sequence"].as_u64().unwrap();
            if k < 5 {
                assert!(v["intent_sequence"].is_null(), "{v}");
            }
        }
    }
    assert_eq!(intents, 20);
    // The monotonic stamps stay in the payload and read back exactly.
    let rec = teleop_record::read_bytes(&bytes).unwrap();
    assert_eq!(rec.states[19].session, u64::MAX - 19);
    assert_eq!(rec.commands[0].intent_sequence, u64::MAX);
    assert!(rec.states[3].sensor_age.is_nan());
}

#[test]
fn the_metadata_names_the_states_gestemes_and_clocks() {
    let bytes = recording();
    let mut found = None;
    for record in mcap::read::LinearReader::new(&bytes).unwrap() {
        if let mcap::records::Record::Metadata(m) = record.unwrap() {
            if m.name == teleop_record::METADATA_NAME {
                found = Some(m.metadata);
            }
        }
    }
    let meta = found.expect("the teleop metadata record");
    let states: Vec<String> = serde_json::from_str(&meta["state_names"]).unwrap();
    assert_eq!(states, ["S1", "S2", "S3", "S4", "S5", "S6"]);
    let gestemes: Vec<String> = serde_json::from_str(&meta["gesteme_names"]).unwrap();
    assert_eq!(gestemes.len(), 3);
    assert!(meta["log_time"].contains("CLOCK_REALTIME"));
    meta["monotonic_to_realtime_ns"].parse::<i128>().unwrap();
}

/// Composes `{translation, rotation}` JSON transforms.
fn iso(t: &Value) -> nalgebra::Isometry3<f64> {
    let v = |o: &Value, k: &str| o[k].as_f64().unwrap();
    let tr = &t["translation"];
    let r = &t["rotation"];
    nalgebra::Isometry3::from_parts(
        nalgebra::Translation3::new(v(tr, "x"), v(tr, "y"), v(tr, "z")),
        nalgebra::UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(
            v(r, "w"),
            v(r, "x"),
            v(r, "y"),
            v(r, "z"),
        )),
    )
}

#[test]
fn the_3d_topics_use_foxglove_schemas_and_the_frame_chain_ends_at_the_tool_pose() {
    let arm = shm_types::arm::ArmDescription::powercube();
    let task = shm_types::task::TaskDescription::builtin("planar").unwrap();
    let mut info = RecordingInfo::new("3d test", "lockstep", 1000.0, "planar");
    info.task_json = Some(task.to_json());
    let mut file = std::io::Cursor::new(Vec::new());
    let mut rec = Recorder::new(&mut file, &info).unwrap();
    let now = shm_types::rt::monotonic_ns();
    for k in 0..100u64 {
        let q = [0.1 * k as f64 / 100.0, -0.4, 0.7, 0.2, 0.5, -0.3];
        let tool = shm_types::kinematics::tool_pose(&arm, &q);
        let r = tool.rotation;
        rec.state(&PlantStateMsg {
            sequence: k,
            time: k as f64 * 1e-3,
            publish_ns: now + k * 1_000_000,
            joint_positions: q,
            tool_position: tool.translation.vector.into(),
            tool_orientation: [r.i, r.j, r.k, r.w],
            wrench_tool_base: [5.0, 0.0, 0.0, 0.0, 0.0, 0.0],
            ..Default::default()
        })
        .unwrap();
        let mut intent = IntentMsg {
            sequence: k,
            time: k as f64 * 1e-3,
            send_ns: now + k * 1_000_000 + 10,
            state_count: 6,
            most_probable: 2,
            ..Default::default()
        };
        intent.state_probs[2] = 0.8;
        rec.intent(&intent).unwrap();
    }
    let counts = rec.finish().unwrap();
    let bytes = file.into_inner();
    let mut topics = std::collections::BTreeMap::<String, (String, usize)>::new();
    let mut last_tf = None;
    let mut last_pose = None;
    let mut entities = std::collections::BTreeSet::new();
    for message in mcap::MessageStream::new(&bytes).unwrap() {
        let m = message.unwrap();
        let schema = m.channel.schema.as_ref().unwrap().name.clone();
        topics
            .entry(m.channel.topic.clone())
            .or_insert((schema, 0))
            .1 += 1;
        let v: Value = serde_json::from_slice(&m.data).unwrap();
        match m.channel.topic.as_str() {
            "/tf" => last_tf = Some(v),
            "/tool_pose" => last_pose = Some(v),
            "/scene" => {
                for e in v["entities"].as_array().unwrap() {
                    entities.insert(e["id"].as_str().unwrap().to_string());
                }
            }
            _ => {}
        }
    }
    assert_eq!(topics["/tf"].0, "foxglove.FrameTransforms");
    assert_eq!(topics["/tool_pose"].0, "foxglove.PoseInFrame");
    assert_eq!(topics["/scene"].0, "foxglove.SceneUpdate");
    // 0.1 simulated s at ≤ 60 Hz: 6 or 7 frames, not 100.
    assert!((6..=7).contains(&topics["/tf"].1), "{topics:?}");
    assert!(counts.scene > 0);
    for id in ["reference", "fixture", "force"] {
        assert!(entities.contains(id), "{entities:?}");
    }
    let tf = last_tf.unwrap();
    let chain = tf["transforms"].as_array().unwrap();
    assert_eq!(chain.len(), 8);
    assert_eq!(chain[0]["parent_frame_id"], "base");
    assert_eq!(chain[7]["child_frame_id"], "tool");
    let composed = chain
        .iter()
        .fold(nalgebra::Isometry3::identity(), |a, t| a * iso(t));
    let pose = &last_pose.unwrap()["pose"];
    let p = &pose["position"];
    let at = nalgebra::Vector3::new(
        p["x"].as_f64().unwrap(),
        p["y"].as_f64().unwrap(),
        p["z"].as_f64().unwrap(),
    );
    assert!(
        (composed.translation.vector - at).norm() < 1e-9,
        "{composed} vs {at}"
    );
}

#[test]
fn the_shipped_foxglove_layout_names_only_fields_a_recording_has() {
    let file = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../assets/foxglove/teleop-layout.json"
    );
    let layout: Value = serde_json::from_str(&std::fs::read_to_string(file).unwrap()).unwrap();
    // The schemas of a real recording, by topic.
    let bytes = recording();
    let mut schemas = std::collections::BTreeMap::new();
    for message in mcap::MessageStream::new(&bytes).unwrap() {
        let m = message.unwrap();
        let s: Value = serde_json::from_slice(&m.channel.schema.as_ref().unwrap().data).unwrap();
        schemas.insert(m.channel.topic.clone(), s);
    }
    let configs = layout["configById"].as_object().unwrap();
    let mut checked = 0;
    for (panel, config) in configs {
        for path in config["paths"].as_array().into_iter().flatten() {
            let value = path["value"].as_str().unwrap();
            let (topic, field) = value.split_once('.').unwrap();
            let field = field.split('[').next().unwrap();
            let schema = schemas
                .get(topic)
                .unwrap_or_else(|| panic!("{panel}: no topic {topic} in a recording"));
            assert!(
                schema["properties"].get(field).is_some(),
                "{panel}: {topic} has no field {field}"
            );
            checked += 1;
        }
        if let Some(topics) = config.get("topics").and_then(|t| t.as_object()) {
            for topic in topics.keys() {
                assert!(schemas.contains_key(topic), "{panel}: no topic {topic}");
            }
        }
    }
    assert!(checked >= 10, "{checked}");
    // Every panel of the layout tree has a configuration.
    fn leaves(v: &Value, out: &mut Vec<String>) {
        match v {
            Value::String(s) => out.push(s.clone()),
            Value::Object(o) => {
                for k in ["first", "second"] {
                    if let Some(c) = o.get(k) {
                        leaves(c, out);
                    }
                }
            }
            _ => {}
        }
    }
    let mut panels = Vec::new();
    leaves(&layout["layout"], &mut panels);
    for p in &panels {
        assert!(configs.contains_key(p), "{p}");
    }
    assert_eq!(panels.len(), configs.len());
}
