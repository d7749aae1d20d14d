//! Record and replay with real processes over real iceoryx2 channels: a short lockstep demo
//! records `run.mcap`; `plant-sim replay` plays it back against fresh `controller run` and
//! `recognizer run` processes; in lockstep the re-run's commands and intents are
//! bit-identical to the recorded ones.

mod loop_common;

use loop_common::*;
use std::process::Command;
use std::time::{Duration, Instant};

#[test]
fn a_lockstep_replay_reproduces_the_recorded_commands_bit_for_bit() {
    let _g = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let files_before = iceoryx_files();
    let out = out_dir("replay");
    let s = demo(
        &out,
        &["--duration", "3", "--clock", "lockstep", "--seed", "5"],
        Duration::from_secs(240),
    );
    assert_eq!(s["ticks"], 3000);
    let recording = teleop_record::read(&out.join("run.mcap")).expect("the demo's recording");
    // 3000 stepped states and the final END_OF_RUN one, each answered.
    assert_eq!(recording.states.len(), 3001);
    assert_eq!(recording.commands.len(), 3001);
    assert_eq!(recording.intents.len(), 3001);
    assert_eq!(recording.truth.len(), 3001);
    assert_eq!(recording.info.clock, "lockstep");
    let planar = shm_types::task::TaskDescription::builtin("planar").unwrap();
    assert_eq!(recording.info.task_name, "planar");
    assert_eq!(
        recording.info.task().unwrap().states.len(),
        planar.states.len()
    );

    let bins = bin_dir();
    let prefix = shm_types::services::unique_run_prefix("replaytest");
    let replay_dir = out.join("replay");
    let mut recognizer = Command::new(bins.join("recognizer"));
    recognizer
        .args(["run", "--no-rt", "--prefix", &prefix, "--model"])
        .arg(out.join("model.json"));
    let mut controller = Command::new(bins.join("controller"));
    controller
        .args(["run", "--no-rt", "--prefix", &prefix, "--clock", "lockstep"])
        .args(["--assist", "adaptive", "--task", "planar"]);
    let mut replay = Command::new(bins.join("plant-sim"));
    replay
        .arg("replay")
        .arg(out.join("run.mcap"))
        .args(["--prefix", &prefix, "--clock", "lockstep", "--out"])
        .arg(&replay_dir)
        .arg("--record")
        .arg(replay_dir.join("rerun.mcap"));
    // Killed and reaped however the test leaves.
    let mut children = [
        Process::spawn("recognizer", recognizer, Output::Null, Output::Null).unwrap(),
        Process::spawn("controller", controller, Output::Null, Output::Null).unwrap(),
        Process::spawn("plant-sim replay", replay, Output::Null, Output::Lines).unwrap(),
    ];
    let deadline = Instant::now() + Duration::from_secs(120);
    let statuses: Vec<_> = children
        .iter_mut()
        .map(|c| c.wait_until(deadline).unwrap())
        .collect();
    let stderr = children[2].text(Stream::Stderr);
    for s in statuses {
        assert!(s.success(), "a process failed: {stderr}");
    }
    drop(children);
    shm_types::services::cleanup_dead_nodes();

    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(replay_dir.join("replay.json")).unwrap())
            .unwrap();
    assert_eq!(report["ticks"], 3001, "{report}");
    assert_eq!(report["commands_compared"], 3001, "{report}");
    assert_eq!(
        report["commands_identical"], 3001,
        "lockstep is deterministic: {report}"
    );
    assert_eq!(report["max_joint_velocity_delta_rad_s"], 0.0, "{report}");
    assert_eq!(report["intents_compared"], 3001, "{report}");
    assert_eq!(report["intents_identical"], 3001, "{report}");
    assert_eq!(report["intent_agreement"], 1.0, "{report}");

    // The re-run's recording: the same states (fresh session), the recorded truth carried over.
    let rerun = teleop_record::read(&replay_dir.join("rerun.mcap")).unwrap();
    assert_eq!(rerun.states.len(), 3001);
    assert_eq!(rerun.truth, recording.truth);
    assert_ne!(rerun.states[0].session, recording.states[0].session);
    for (a, b) in rerun.states.iter().zip(&recording.states) {
        assert_eq!(a.sequence, b.sequence);
        assert_eq!(a.joint_positions, b.joint_positions);
        assert_eq!(a.wrench_sensor, b.wrench_sensor);
    }
    let end = shm_types::messages::state_flags::END_OF_RUN;
    assert!(rerun.states.last().unwrap().flags & end != 0);
    assert!(rerun.states[..3000].iter().all(|s| s.flags & end == 0));
    // The re-run's recorded commands: the same answers as the recording's (other wall-clock
    // times).
    assert_eq!(rerun.commands.len(), recording.commands.len());
    for (a, b) in rerun.commands.iter().zip(&recording.commands) {
        assert_eq!(
            (a.sequence, a.mode, a.reasons),
            (b.sequence, b.mode, b.reasons)
        );
        let bits = |v: &[f64; 6]| v.map(f64::to_bits);
        assert_eq!(bits(&a.joint_velocities), bits(&b.joint_velocities));
    }
    assert!(
        iceoryx_files() <= files_before,
        "no stale iceoryx2 resources left"
    );
}
