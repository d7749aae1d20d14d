//! A recording reads back bit-identical; files of another contract version, damaged files
//! and files that are not MCAP are refused with their own error.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use shm_types::messages::{CommandMsg, IntentMsg, PlantStateMsg};
use teleop_record::{
    read, read_bytes, BackgroundRecorder, Overflow, ReadError, Recorder, RecordingInfo, Truth,
};

fn f(rng: &mut ChaCha8Rng) -> f64 {
    // Awkward floats: subnormal-ish, huge, negative zero, many digits.
    match rng.random_range(0..6) {
        0 => -0.0,
        1 => rng.random::<f64>() * 1e-300,
        2 => rng.random::<f64>() * 1e300,
        _ => rng.random::<f64>() * 2.0 - 1.0,
    }
}

fn messages(
    n: usize,
    seed: u64,
) -> (
    Vec<PlantStateMsg>,
    Vec<CommandMsg>,
    Vec<IntentMsg>,
    Vec<Truth>,
) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut s = Vec::new();
    let mut c = Vec::new();
    let mut i = Vec::new();
    let mut t = Vec::new();
    for k in 0..n as u64 {
        let mut m = PlantStateMsg {
            sequence: k,
            publish_ns: 1_000_000 + k * 1000,
            time: k as f64 * 0.001,
            period: 0.001,
            session: u64::MAX - 3,
            rejected_commands: rng.random(),
            filter_id: 3,
            flags: rng.random(),
            sensor_status: rng.random(),
            ..Default::default()
        };
        for v in m
            .joint_positions
            .iter_mut()
            .chain(m.joint_velocities.iter_mut())
            .chain(m.applied_commands.iter_mut())
            .chain(m.wrench_sensor.iter_mut())
            .chain(m.wrench_tool_base.iter_mut())
            .chain(m.tool_position.iter_mut())
            .chain(m.tool_orientation.iter_mut())
        {
            *v = f(&mut rng);
        }
        m.sensor_age = f(&mut rng);
        m.joint_status = std::array::from_fn(|_| rng.random());
        m.raw_counts = std::array::from_fn(|_| rng.random());
        s.push(m);
        c.push(CommandMsg {
            sequence: k,
            time: m.time,
            receive_ns: m.publish_ns + 10,
            send_ns: m.publish_ns + 20,
            joint_velocities: std::array::from_fn(|_| f(&mut rng)),
            mode: (k % 2) as u32,
            reasons: rng.random(),
            intent_sequence: if k == 0 { u64::MAX } else { k - 1 },
            fixture_weight: f(&mut rng),
            refused_intents: rng.random(),
            budget_overruns: rng.random(),
        });
        let mut im = IntentMsg {
            sequence: k,
            time: m.time,
            send_ns: m.publish_ns + 15,
            compute_ns: rng.random(),
            confidence: f(&mut rng),
            symbols: k,
            superseded_states: rng.random(),
            state_count: 6,
            gesteme_count: 2,
            most_probable: rng.random_range(0..6),
            gesteme: 1,
            cusum_alarm: (k % 7 == 0) as u32,
            log_likelihood: -(k as f64) * 1.2345678901234567,
            cusum_statistic: f(&mut rng),
            deadline_met: (k % 3 != 0) as u32,
            evidence_sequence: k.saturating_sub(k % 4),
            evidence_age: f(&mut rng),
            budget_overruns: rng.random(),
            lost_states: rng.random(),
            deferred_symbols: rng.random(),
            previous_work_ns: rng.random(),
            ..Default::default()
        };
        im.state_probs = std::array::from_fn(|_| f(&mut rng));
        im.gesteme_probs = std::array::from_fn(|_| f(&mut rng));
        i.push(im);
        t.push(Truth {
            sequence: k,
            time: m.time,
            sub_task: rng.random_range(-1..6),
            phase: rng.random_range(0..4),
            hand_force: std::array::from_fn(|_| f(&mut rng)),
            following: rng.random(),
        });
    }
    (s, c, i, t)
}

fn info() -> RecordingInfo {
    let mut info = RecordingInfo::new("roundtrip test", "lockstep", 1000.0, "planar");
    info.task_json = Some(
        shm_types::task::TaskDescription::builtin("planar")
            .unwrap()
            .to_json(),
    );
    info
}

fn record(n: usize) -> Vec<u8> {
    let (s, c, i, t) = messages(n, 7);
    let mut file = std::io::Cursor::new(Vec::new());
    let mut rec = Recorder::new(&mut file, &info()).unwrap();
    for k in 0..n {
        rec.state(&s[k]).unwrap();
        rec.truth(&t[k], s[k].publish_ns).unwrap();
        rec.intent(&i[k]).unwrap();
        rec.command(&c[k]).unwrap();
    }
    let counts = rec.finish().unwrap();
    assert_eq!(
        (
            counts.states,
            counts.commands,
            counts.intents,
            counts.truths
        ),
        (n as u64, n as u64, n as u64, n as u64)
    );
    file.into_inner()
}

fn bits(v: &[f64]) -> Vec<u64> {
    v.iter().map(|x| x.to_bits()).collect()
}

#[test]
fn messages_read_back_bit_identical_in_log_order() {
    let n = 500;
    let bytes = record(n);
    let r = read_bytes(&bytes).unwrap();
    let (s, c, i, t) = messages(n, 7);
    assert_eq!(r.info, info());
    assert_eq!(
        r.info.task().unwrap().name,
        shm_types::task::TaskDescription::builtin("planar")
            .unwrap()
            .name
    );
    assert_eq!(r.states.len(), n);
    // PartialEq treats −0.0 == 0.0: compare the bits too.
    for k in 0..n {
        assert_eq!(r.states[k], s[k]);
        assert_eq!(
            bits(&r.states[k].joint_positions),
            bits(&s[k].joint_positions)
        );
        assert_eq!(bits(&r.states[k].wrench_sensor), bits(&s[k].wrench_sensor));
        assert_eq!(r.commands[k], c[k]);
        assert_eq!(
            bits(&r.commands[k].joint_velocities),
            bits(&c[k].joint_velocities)
        );
        assert_eq!(r.intents[k], i[k]);
        assert_eq!(bits(&r.intents[k].gesteme_probs), bits(&i[k].gesteme_probs));
        assert_eq!(
            r.intents[k].cusum_statistic.to_bits(),
            i[k].cusum_statistic.to_bits()
        );
        assert_eq!(r.truth[k], t[k]);
    }
}

#[test]
fn non_finite_floats_are_read_back_as_nan_not_refused() {
    let mut file = std::io::Cursor::new(Vec::new());
    let mut rec = Recorder::new(&mut file, &info()).unwrap();
    let mut m = PlantStateMsg::default();
    m.wrench_sensor[2] = f64::NAN;
    m.wrench_sensor[3] = f64::INFINITY;
    rec.state(&m).unwrap();
    rec.finish().unwrap();
    let r = read_bytes(file.get_ref()).unwrap();
    assert!(r.states[0].wrench_sensor[2].is_nan());
    assert!(r.states[0].wrench_sensor[3].is_nan());
    assert_eq!(r.states[0].wrench_sensor[4], 0.0);
}

#[test]
fn another_contract_version_is_refused() {
    let mut old = info();
    old.contract_version = 1;
    let mut file = std::io::Cursor::new(Vec::new());
    let mut rec = Recorder::new(&mut file, &old).unwrap();
    rec.state(&PlantStateMsg::default()).unwrap();
    rec.finish().unwrap();
    let err = read_bytes(file.get_ref()).unwrap_err();
    assert!(
        matches!(
            err,
            ReadError::ContractVersion {
                found: 1,
                expected: 3
            }
        ),
        "{err}"
    );
    assert!(err.to_string().contains("v1"), "{err}");
}

#[test]
fn a_damaged_file_is_refused_as_malformed() {
    let bytes = record(200);
    // Cut in the middle: the footer and end magic are gone.
    let err = read_bytes(&bytes[..bytes.len() / 2]).unwrap_err();
    assert!(matches!(err, ReadError::Malformed(_)), "{err}");
    // Flipped bytes inside the compressed chunks: CRC or decompression fails. (Spread over
    // the data section: log times are wall-clock, so where a chunk sits varies by run.)
    let mut flipped = bytes.clone();
    for k in (bytes.len() / 8..bytes.len() / 2).step_by(61) {
        flipped[k] ^= 0xff;
    }
    assert!(read_bytes(&flipped).is_err());
}

#[test]
fn a_file_that_is_not_mcap_is_refused() {
    let err = read_bytes(b"sequence,time,x\n0,0,0\n").unwrap_err();
    assert!(matches!(err, ReadError::NotMcap), "{err}");
    let err = read_bytes(&[]).unwrap_err();
    assert!(matches!(err, ReadError::NotMcap), "{err}");
    let missing = read(std::path::Path::new("/nonexistent/run.mcap")).unwrap_err();
    assert!(matches!(missing, ReadError::Io { .. }), "{missing}");
}

#[test]
fn an_mcap_file_without_our_metadata_is_not_a_teleop_recording() {
    let mut file = std::io::Cursor::new(Vec::new());
    let mut w = mcap::Writer::new(&mut file).unwrap();
    w.finish().unwrap();
    drop(w);
    let err = read_bytes(file.get_ref()).unwrap_err();
    assert!(matches!(err, ReadError::NoMetadata), "{err}");
}

#[test]
fn the_background_recorder_is_lossless_when_blocking_and_counts_drops_otherwise() {
    let dir = std::env::temp_dir().join(format!("teleop-record-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let (s, c, i, t) = messages(2000, 3);
    for (overflow, capacity) in [(Overflow::Block, 4), (Overflow::Drop, 2)] {
        let path = dir.join(format!("{overflow:?}.mcap"));
        let mut tap = teleop_record::TickTap::new(
            BackgroundRecorder::spawn(&path, &info(), capacity, overflow).unwrap(),
        );
        for k in 0..s.len() {
            tap.state(&s[k], Some(&t[k]));
            tap.intent(&i[k]);
            tap.command(&c[k]);
        }
        let stats = tap.finish().unwrap();
        let w = stats.written;
        let sent = 4 * s.len() as u64;
        assert_eq!(
            w.states + w.commands + w.intents + w.truths + stats.dropped,
            sent
        );
        let r = read(&path).unwrap();
        assert_eq!(r.states.len() as u64, w.states);
        if overflow == Overflow::Block {
            assert_eq!(stats.dropped, 0);
            assert_eq!(r.commands, c);
            assert_eq!(r.intents, i);
            assert_eq!(r.truth, t);
            assert_eq!(r.states, s);
        }
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn the_arm_driven_is_kept_and_a_bad_one_refused() {
    // Without --arm: no arm in the metadata, the builtin PowerCube.
    let plain = read_bytes(&record(3)).unwrap();
    assert_eq!(plain.info.arm_json, None);
    assert_eq!(
        plain.info.arm().unwrap(),
        shm_types::arm::ArmDescription::powercube()
    );
    // Another arm (a longer tool): in the metadata, read back equal.
    let mut arm = shm_types::arm::ArmDescription::powercube();
    arm.tool_offset += 0.05;
    let mut with_arm = info();
    with_arm.arm_json = Some(serde_json::to_string(&arm).unwrap());
    let mut file = std::io::Cursor::new(Vec::new());
    Recorder::new(&mut file, &with_arm)
        .unwrap()
        .finish()
        .unwrap();
    let r = read_bytes(file.get_ref()).unwrap();
    assert_eq!(r.info, with_arm);
    assert_eq!(r.info.arm().unwrap(), arm);
    // An arm that is not valid is refused before anything is written.
    let mut bad = info();
    bad.arm_json = Some("{\"joints\": []}".into());
    let mut file = std::io::Cursor::new(Vec::new());
    let err = Recorder::new(&mut file, &bad).err().expect("refused");
    assert!(err.to_string().starts_with("the arm description:"), "{err}");
    assert!(file.get_ref().is_empty(), "nothing written");
}
