//! The bridge's ROS 2 messages (CDR on ros2dds keys) and its JSON, checked against the
//! loop's own channels: a hand-written CDR reader (not the bridge's encoder) and the
//! Python Zenoh client.

use super::*;

/// A hand-written CDR reader from the ROS 2 IDL layout (not the bridge's encoder).
struct Cdr<'a> {
    b: &'a [u8],
    o: usize,
}

impl<'a> Cdr<'a> {
    fn new(data: &'a [u8]) -> Cdr<'a> {
        assert_eq!(&data[..4], &[0, 1, 0, 0], "CDR little-endian encapsulation");
        Cdr {
            b: &data[4..],
            o: 0,
        }
    }
    fn take<const N: usize>(&mut self) -> [u8; N] {
        self.o += (N - self.o % N) % N;
        let v: [u8; N] = self.b[self.o..self.o + N].try_into().unwrap();
        self.o += N;
        v
    }
    fn u32(&mut self) -> u32 {
        u32::from_le_bytes(self.take())
    }
    fn i32(&mut self) -> i32 {
        i32::from_le_bytes(self.take())
    }
    fn f64(&mut self) -> f64 {
        f64::from_le_bytes(self.take())
    }
    fn string(&mut self) -> String {
        let n = self.u32() as usize;
        let s = &self.b[self.o..self.o + n];
        self.o += n;
        assert_eq!(s[n - 1], 0, "NUL-terminated");
        String::from_utf8(s[..n - 1].to_vec()).unwrap()
    }
    fn f64s(&mut self, n: usize) -> Vec<f64> {
        (0..n).map(|_| self.f64()).collect()
    }
    fn seq_f64(&mut self) -> Vec<f64> {
        let n = self.u32() as usize;
        self.f64s(n)
    }
    fn done(&self) {
        assert_eq!(self.o, self.b.len(), "bytes left over");
    }
}

/// The phase words of the contract (docs/DRIVER.md, `truth_phase`), written out here.
const PHASES: [&str; 4] = ["following", "deviating", "returning", "done"];

/// A native truth sample read by hand at the offsets docs/DRIVER.md's appendix pins (not
/// with the bridge's `Native`): (sequence, session, time, hand force, sub-task, phase).
fn native_truth(b: &[u8]) -> (u64, u64, f64, [f64; 3], i32, u32) {
    assert_eq!(b.len(), 192, "a GroundTruthMsg has 192 bytes");
    let u64_at = |o: usize| u64::from_le_bytes(b[o..o + 8].try_into().unwrap());
    let f64_at = |o: usize| f64::from_le_bytes(b[o..o + 8].try_into().unwrap());
    let i32_at = |o: usize| i32::from_le_bytes(b[o..o + 4].try_into().unwrap());
    (
        u64_at(0),
        u64_at(8),
        f64_at(16),
        [f64_at(24), f64_at(32), f64_at(40)],
        i32_at(168),
        u32::from_le_bytes(b[180..184].try_into().unwrap()),
    )
}

/// The truth's JSON against the truth the test read from iceoryx2 itself: the sub-task's
/// index and its name in the planar task, the phase as a word, the hand force in N.
fn check_truth_json(m: &Value, t: &GroundTruthMsg, names: &[String]) {
    assert_eq!(m["time"].as_f64(), Some(t.time), "{m}");
    assert_eq!(m["sub_task"].as_i64(), Some(i64::from(t.sub_task)), "{m}");
    match usize::try_from(t.sub_task) {
        Ok(k) => assert_eq!(m["sub_task_name"].as_str(), Some(names[k].as_str()), "{m}"),
        Err(_) => assert!(m["sub_task_name"].is_null(), "{m}"),
    }
    assert_eq!(m["phase"].as_str(), Some(PHASES[t.phase as usize]), "{m}");
    let force: Vec<f64> = m["hand_force"]
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect();
    assert_eq!(force, t.hand_force, "{m}");
}

/// `builtin_interfaces/Time` of a state's time, computed here from its definition.
fn stamp_of(time: f64) -> (i32, u32) {
    let sec = time.floor();
    (sec as i32, ((time - sec) * 1e9).round() as u32)
}

#[test]
fn ros_messages_decode_by_hand_and_from_the_python_client() {
    let bins = bins();
    let out = out_dir("ros");
    let prefix = unique_run_prefix("bridge-ros");
    let port = free_port();
    let endpoint = format!("tcp/127.0.0.1:{port}");
    let ns = "teleop/cell_ros";
    let lc = LoopCommands {
        bins: &bins,
        prefix: &prefix,
    };
    // A whole loop: the plant starts only once a controller and a recogniser are there.
    let model = train_planar_model(&bins, &out).unwrap();
    let plant = Proc::spawn("plant", lc.plant(8.0, 3, &out)).unwrap();
    let _controller = Proc::spawn("controller", lc.controller()).unwrap();
    let _recognizer = Proc::spawn("recognizer", lc.recognizer(&model)).unwrap();
    let mut bridge = Proc::spawn(
        "bridge",
        bridge(&[
            "--prefix",
            &prefix,
            "--namespace",
            ns,
            "--listen",
            &endpoint,
        ]),
    )
    .unwrap();
    let t0 = Instant::now();
    assert!(
        bridge
            .wait_line("attached to the loop", t0, Duration::from_secs(30))
            .is_some(),
        "{}",
        bridge.stderr()
    );

    // The loop's own states, read from iceoryx2 by this test, by stamp.
    let names = ServiceNames::new(&prefix).unwrap();
    let n = node(&format!("bridge-test-{}", std::process::id())).unwrap();
    let reader = Reader::<PlantStateMsg>::attach(&n, &names.state).unwrap();
    // And its ground truth, by sequence (the plant opens that channel before the state's).
    let truth_reader = Reader::<GroundTruthMsg>::attach(&n, &names.truth)
        .expect("the truth channel exists once the state's does");
    let state_names: Vec<String> = shm_types::task::TaskDescription::builtin("planar")
        .unwrap()
        .states
        .iter()
        .map(|s| s.name.clone())
        .collect();

    // The Python client and a Rust Zenoh subscriber, both decoding by hand.
    let mut py = std::process::Command::new("python3");
    py.arg(client_script())
        .args(["listen", &endpoint, ns, "40"])
        .stdout(std::process::Stdio::piped());
    let py = py.spawn().expect("python3 runs");

    let mut config = zenoh::Config::default();
    config.insert_json5("mode", "\"peer\"").unwrap();
    config
        .insert_json5("connect/endpoints", &format!("[\"{endpoint}\"]"))
        .unwrap();
    config.insert_json5("listen/endpoints", "[]").unwrap();
    config
        .insert_json5("scouting/multicast/enabled", "false")
        .unwrap();
    use zenoh::Wait;
    let session = zenoh::open(config).wait().unwrap();
    let truth_subs: Vec<_> = ["truth", "teleop/v3/truth"]
        .iter()
        .map(|t| {
            (
                *t,
                session
                    .declare_subscriber(format!("{ns}/{t}"))
                    .with(zenoh::handlers::RingChannel::new(4096))
                    .wait()
                    .unwrap(),
            )
        })
        .collect();
    let subs: Vec<_> = ["joint_states", "wrench", "tool_pose"]
        .iter()
        .map(|t| {
            (
                *t,
                session
                    .declare_subscriber(format!("{ns}/{t}"))
                    .with(zenoh::handlers::RingChannel::new(4096))
                    .wait()
                    .unwrap(),
            )
        })
        .collect();

    let mut states: HashMap<(i32, u32), PlantStateMsg> = HashMap::new();
    let mut truths: HashMap<u64, GroundTruthMsg> = HashMap::new();
    let read_loop = |states: &mut HashMap<_, _>, truths: &mut HashMap<_, _>| {
        while let Some(s) = reader.receive().unwrap() {
            states.insert(stamp_of(s.time), s);
        }
        while let Some(t) = truth_reader.receive().unwrap() {
            truths.insert(t.sequence, t);
        }
    };
    let until = Instant::now() + Duration::from_secs(3);
    while Instant::now() < until {
        read_loop(&mut states, &mut truths);
        std::thread::sleep(Duration::from_micros(200));
    }
    let py_out = py.wait_with_output().unwrap();
    // Keep reading states while the subscribers' buffers are checked.
    read_loop(&mut states, &mut truths);
    let session_id = states.values().next().expect("states read").session;

    let mut checked = 0;
    let mut unmatched = 0;
    for (topic, sub) in &subs {
        while let Ok(Some(sample)) = sub.try_recv() {
            let bytes = sample.payload().to_bytes();
            let mut r = Cdr::new(&bytes);
            let stamp = (r.i32(), r.u32());
            let frame = r.string();
            let Some(s) = states.get(&stamp) else {
                unmatched += 1;
                continue;
            };
            match *topic {
                "joint_states" => {
                    assert_eq!(frame, "");
                    let count = r.u32();
                    let names: Vec<String> = (0..count).map(|_| r.string()).collect();
                    assert_eq!(
                        names,
                        ["joint_1", "joint_2", "joint_3", "joint_4", "joint_5", "joint_6"]
                    );
                    assert_eq!(r.seq_f64(), s.joint_positions);
                    assert_eq!(r.seq_f64(), s.joint_velocities);
                    assert!(r.seq_f64().is_empty(), "no effort");
                }
                "wrench" => {
                    assert_eq!(frame, "base");
                    assert_eq!(r.f64s(6), s.wrench_tool_base);
                }
                _ => {
                    assert_eq!(frame, "base");
                    assert_eq!(r.f64s(3), s.tool_position);
                    assert_eq!(r.f64s(4), s.tool_orientation);
                }
            }
            r.done();
            checked += 1;
        }
    }
    assert!(
        checked > 300 && unmatched * 10 < checked,
        "Rust decoder: {checked} messages checked, {unmatched} without their state; bridge: {}",
        bridge.stderr()
    );

    // The ground truth: JSON for tools, the native bytes for another bridge.
    let (mut truth_checked, mut truth_unmatched, mut named) = ([0; 2], 0, 0u64);
    for (i, (key, sub)) in truth_subs.iter().enumerate() {
        while let Ok(Some(sample)) = sub.try_recv() {
            let bytes = sample.payload().to_bytes();
            if *key == "truth" {
                assert_eq!(sample.encoding(), &zenoh::bytes::Encoding::APPLICATION_JSON);
                let m: Value = serde_json::from_slice(&bytes).unwrap();
                let Some(t) = m["sequence"].as_u64().and_then(|q| truths.get(&q)) else {
                    truth_unmatched += 1;
                    continue;
                };
                check_truth_json(&m, t, &state_names);
                named += u64::from(m["sub_task_name"].is_string());
            } else {
                let (sequence, session_of, time, force, sub_task, phase) = native_truth(&bytes);
                let Some(t) = truths.get(&sequence) else {
                    truth_unmatched += 1;
                    continue;
                };
                assert_eq!(
                    session_of, session_id,
                    "the truth carries its state's session"
                );
                assert_eq!((time, force), (t.time, t.hand_force));
                assert_eq!((sub_task, phase), (t.sub_task, t.phase));
            }
            truth_checked[i] += 1;
        }
    }
    assert!(
        truth_checked.iter().all(|n| *n > 300)
            && truth_unmatched * 10 < truth_checked[0] + truth_checked[1],
        "truth: {truth_checked:?} checked (JSON, native), {truth_unmatched} without their \
         truth read from iceoryx2; bridge: {}",
        bridge.stderr()
    );
    assert!(
        named > 0,
        "some truth named its sub-task (the operator was on the task)"
    );

    assert!(
        py_out.status.success(),
        "python client failed ({:?}); bridge: {}",
        py_out.status,
        bridge.stderr()
    );
    let (mut py_checked, mut py_unmatched) = (0, 0);
    let mut py_truths = [0; 2];
    for line in String::from_utf8_lossy(&py_out.stdout).lines() {
        let m: Value = serde_json::from_str(line).unwrap();
        let topic = m["topic"].as_str().unwrap();
        if topic == "truth" || topic == "teleop/v3/truth" {
            let Some(t) = m["sequence"].as_u64().and_then(|q| truths.get(&q)) else {
                py_unmatched += 1;
                continue;
            };
            if topic == "truth" {
                check_truth_json(&m, t, &state_names);
                py_truths[0] += 1;
            } else {
                assert_eq!(m["session"].as_u64(), Some(session_id), "{m}");
                assert_eq!(m["time"].as_f64(), Some(t.time), "{m}");
                assert_eq!(m["sub_task"].as_i64(), Some(i64::from(t.sub_task)), "{m}");
                assert_eq!(m["phase"].as_u64(), Some(u64::from(t.phase)), "{m}");
                assert_eq!(m["contacts"].as_u64(), Some(u64::from(t.contacts)), "{m}");
                py_truths[1] += 1;
            }
            py_checked += 1;
            continue;
        }
        let stamp = (
            m["sec"].as_i64().unwrap() as i32,
            m["nanosec"].as_u64().unwrap() as u32,
        );
        let Some(s) = states.get(&stamp) else {
            py_unmatched += 1;
            continue;
        };
        let f = |v: &Value| -> Vec<f64> {
            v.as_array()
                .unwrap()
                .iter()
                .map(|x| x.as_f64().unwrap())
                .collect()
        };
        match m["topic"].as_str().unwrap() {
            "joint_states" => {
                assert_eq!(f(&m["position"]), s.joint_positions);
                assert_eq!(f(&m["velocity"]), s.joint_velocities);
                assert_eq!(m["name"][5], "joint_6");
            }
            "wrench" => {
                assert_eq!(m["frame_id"], "base");
                assert_eq!(
                    [f(&m["force"]), f(&m["torque"])].concat(),
                    s.wrench_tool_base
                );
            }
            _ => {
                assert_eq!(f(&m["position"]), s.tool_position);
                assert_eq!(f(&m["orientation"]), s.tool_orientation);
            }
        }
        py_checked += 1;
    }
    assert!(
        py_checked >= 100 && py_unmatched * 10 < py_checked,
        "python: {py_checked} checked, {py_unmatched} without their state"
    );
    assert!(
        py_truths.iter().all(|n| *n >= 20),
        "python: truths checked (JSON, native) {py_truths:?}"
    );
    drop(truth_subs);
    drop(subs);
    drop(session);
    drop(plant);
    bridge.signal(libc::SIGTERM);
    assert!(bridge.wait(Duration::from_secs(10)).is_some());
    let s = summary(&bridge);
    assert!(s["sent"]["state"].as_u64().unwrap() > 1000, "{s}");
    assert!(s["sent"]["truth"].as_u64().unwrap() > 1000, "{s}");
    assert_eq!(s["received"]["intent"], 0, "nothing inbound: {s}");
}
