//! What a driver author reads first, with a real `controller run` on real iceoryx2
//! channels: a plant-like publisher (this test process) that breaks the contract's rules —
//! a repeated and a backward sequence number, a state of an older session, a non-finite
//! wrench, non-finite joint positions, time going back — twice each. The controller's log
//! names every broken rule exactly once, with its docs/DRIVER.md section.
//!
//! And a stray local publisher of another arm does not kill the loop: its session is
//! refused (said once, with the publisher's pid and both arm identities) and the
//! controller answers the plant of its arm that comes next.
//!
//! Every child is killed and reaped when its guard drops (also on a panic); every wait has
//! a watchdog.

mod loop_common;

use loop_common::{out_dir, start, Process, Stream, SERIAL};
use shm_types::arm::ArmDescription;
use shm_types::messages::{CommandMsg, PlantStateMsg};
use shm_types::services::{self, Inbox, Outbox, ServiceNames};
use std::path::PathBuf;
use std::time::{Duration, Instant};

/// `controller run` in realtime (no lockstep intent wait), killed and reaped when dropped.
fn start_controller(prefix: &str, log: PathBuf) -> Process {
    start(
        "controller",
        "controller",
        &[
            "run",
            "--prefix",
            prefix,
            "--clock",
            "realtime",
            "--no-rt",
            "--idle-timeout",
            "60",
        ],
        log,
    )
}

/// Waits until the controller's log has a line containing `text` (watchdog 20 s).
fn wait_for_log(ctl: &Process, text: &str) {
    ctl.wait_for_line(Stream::Stderr, text, Duration::from_secs(20))
        .unwrap();
}

/// SIGTERM, then the exit (10 s, then killed); whether it exited with status 0.
fn terminate(ctl: &mut Process) -> bool {
    ctl.terminate(Duration::from_secs(10)).unwrap().success()
}

/// The state channel's publisher, once the controller subscribed.
fn rogue(node: &services::LoopNode, names: &ServiceNames) -> Outbox<PlantStateMsg> {
    let out: Outbox<PlantStateMsg> = Outbox::open(node, &names.state).unwrap();
    let started = Instant::now();
    while out.subscribers() < 1 {
        assert!(
            started.elapsed() < Duration::from_secs(30),
            "watchdog: the controller never subscribed"
        );
        std::thread::sleep(Duration::from_millis(10));
    }
    out
}

/// A plausible state of the PowerCube arm at rest: `sequence` of `session` at `time`.
fn state(session: u64, sequence: u64, time: f64) -> PlantStateMsg {
    let arm = ArmDescription::powercube();
    PlantStateMsg {
        sequence,
        session,
        time,
        period: 0.001,
        arm_id: arm.identity(),
        joint_positions: arm.home,
        ..PlantStateMsg::default()
    }
}

#[test]
fn each_broken_contract_rule_is_named_once_with_its_driver_md_section() {
    let _g = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let dir = out_dir("broken-rules");
    let prefix = services::unique_run_prefix("rules");
    let names = ServiceNames::new(&prefix).unwrap();
    let mut ctl = start_controller(&prefix, dir.join("controller.log"));
    let node = services::node("rule-breaker").unwrap();
    let out = rogue(&node, &names);
    let session = 5;
    let mut sequence = 0;
    let mut time = 0.0;
    // Each state alone (the controller reads the newest of what waits): one apart.
    let send = |s: PlantStateMsg| {
        out.send(&s).unwrap();
        std::thread::sleep(Duration::from_millis(15));
    };
    for _round in 0..2 {
        for _ in 0..3 {
            sequence += 1;
            time += 0.001;
            send(state(session, sequence, time));
        }
        send(state(session, sequence, time)); // the same sequence again
        send(state(session, sequence - 2, time)); // a sequence going back
        send(state(session - 1, sequence + 1, time)); // an older session
        sequence += 1;
        time += 0.001;
        let mut s = state(session, sequence, time);
        s.wrench_tool_base[1] = f64::NAN;
        send(s);
        sequence += 1;
        time += 0.001;
        let mut s = state(session, sequence, time);
        s.joint_positions[2] = f64::INFINITY;
        send(s);
        sequence += 1;
        send(state(session, sequence, time - 0.01)); // time going back
    }
    wait_for_log(&ctl, "the plant broke a contract rule: a state's time");
    std::thread::sleep(Duration::from_millis(100));
    assert!(terminate(&mut ctl), "{}", ctl.log_text());
    let log = ctl.log_text();
    let broken: Vec<&str> = log
        .lines()
        .filter(|l| l.contains("the plant broke a contract rule"))
        .collect();
    let rules = [
        ("repeats the last sequence number", "§4"),
        ("sequence number went back", "§4"),
        ("an older plant session", "§4"),
        ("a force or torque component is NaN or infinite", "§2"),
        ("a joint position or velocity is NaN or infinite", "§2"),
        ("a state's time is not finite or goes back", "§2, §4"),
    ];
    for (rule, section) in rules {
        let lines: Vec<&&str> = broken.iter().filter(|l| l.contains(rule)).collect();
        assert_eq!(lines.len(), 1, "{rule:?} said once:\n{log}");
        assert!(
            lines[0].contains(section) && lines[0].contains("docs/DRIVER.md"),
            "{}",
            lines[0]
        );
    }
    assert_eq!(broken.len(), rules.len(), "{log}");
    // Counted all the same: every one of them, both rounds.
    assert!(
        log.contains("dropped: 2 duplicate, 2 out-of-order, 2 stale-session states"),
        "{log}"
    );
}

#[test]
fn a_stray_publisher_of_another_arm_is_a_refused_session_not_the_end_of_the_loop() {
    let _g = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let dir = out_dir("stray-arm");
    let prefix = services::unique_run_prefix("stray");
    let names = ServiceNames::new(&prefix).unwrap();
    let node = services::node("stray-arm").unwrap();
    let commands: Inbox<CommandMsg> = Inbox::open(&node, &names.command).unwrap();
    let mut ctl = start_controller(&prefix, dir.join("controller.log"));
    let own = ArmDescription::powercube().identity();
    let other = own ^ 0x5a5a;
    {
        let stray = rogue(&node, &names);
        for sequence in 0..5 {
            let mut s = state(77, sequence, sequence as f64 * 0.001);
            s.arm_id = other;
            stray.send(&s).unwrap();
            std::thread::sleep(Duration::from_millis(10));
        }
        wait_for_log(&ctl, "plant session 77 refused");
        // It lets go of the channel: a plant can publish.
    }
    std::thread::sleep(Duration::from_millis(50));
    assert!(
        commands.receive().unwrap().is_none(),
        "answered another arm"
    );
    {
        let plant = rogue(&node, &names);
        for sequence in 0..5 {
            plant
                .send(&state(78, sequence, sequence as f64 * 0.001))
                .unwrap();
            std::thread::sleep(Duration::from_millis(10));
        }
        wait_for_log(&ctl, "plant state 0 of session 78");
    }
    std::thread::sleep(Duration::from_millis(50));
    let mut answered = Vec::new();
    while let Some(c) = commands.receive().unwrap() {
        answered.push(c.sequence);
    }
    assert_eq!(answered, [0, 1, 2, 3, 4], "{}", ctl.log_text());
    assert!(terminate(&mut ctl), "{}", ctl.log_text());
    let log = ctl.log_text();
    let refused: Vec<&str> = log
        .lines()
        .filter(|l| l.contains("refused (publisher pid"))
        .collect();
    assert_eq!(refused.len(), 1, "said once: {log}");
    let line = refused[0];
    assert!(
        line.contains(&format!("publisher pid {}", std::process::id())),
        "{line}"
    );
    assert!(
        line.contains(&format!("{other:#018x}")) && line.contains(&format!("{own:#018x}")),
        "{line}"
    );
}
