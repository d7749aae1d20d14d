//! Sessions that cannot be poisoned, with real processes on real iceoryx2 channels: a
//! rogue publisher (this test process) sends the state channel one forged state whose
//! session is 2⁶³ — larger than any real plant's — while `controller run` and
//! `recognizer run` wait for a plant; then it lets go of the channel and a real
//! `plant-sim run` starts. Under the old rule (a larger session number is newer) both
//! readers dropped every state of the real plant as an old session and the lockstep plant
//! got no command at all. The rule of `shm_types::session` recognises the plant by its
//! publisher (iceoryx2's id in the sample header), so the run goes through.
//!
//! Every child is killed and reaped when its guard drops (also on a panic); every wait has
//! a watchdog.

mod loop_common;

use loop_common::{out_dir, start, train_planar_model, Stream, SERIAL};
use shm_types::messages::PlantStateMsg;
use shm_types::services::{self, Outbox, ServiceNames};
use std::path::Path;
use std::time::{Duration, Instant};

fn plant_json(dir: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(dir.join("plant.json")).unwrap()).unwrap()
}

#[test]
fn a_forged_session_from_a_rogue_publisher_never_locks_out_the_real_plant() {
    let _g = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let dir = out_dir("rogue-session");
    let model = train_planar_model(&dir);
    let prefix = services::unique_run_prefix("rogue");
    let names = ServiceNames::new(&prefix).unwrap();
    let common = ["--prefix", &prefix, "--clock", "lockstep", "--no-rt"];
    let mut rec = start(
        "recognizer",
        "recognizer",
        &[
            &[
                "run",
                "--model",
                model.to_str().unwrap(),
                "--idle-timeout",
                "30",
            ],
            &common[..],
        ]
        .concat(),
        dir.join("recognizer.log"),
    );
    let mut ctl = start(
        "controller",
        "controller",
        &[&["run", "--idle-timeout", "30"], &common[..]].concat(),
        dir.join("controller.log"),
    );

    // The rogue: the state channel's publisher while no plant holds it.
    let forged_session = 1u64 << 63;
    {
        let node = services::node("rogue").unwrap();
        let rogue: Outbox<PlantStateMsg> = Outbox::open(&node, &names.state).unwrap();
        let started = Instant::now();
        while rogue.subscribers() < 2 {
            assert!(
                started.elapsed() < Duration::from_secs(30),
                "watchdog: controller and recogniser never subscribed"
            );
            std::thread::sleep(Duration::from_millis(10));
        }
        let forged = PlantStateMsg {
            sequence: 0,
            session: forged_session,
            period: 0.001,
            // The forgery names the right arm: what is tested is the session rule (a state
            // of another arm is refused on its own, docs/DRIVER.md §2a).
            arm_id: shm_types::arm::ArmDescription::powercube().identity(),
            ..PlantStateMsg::default()
        };
        rogue.send(&forged).unwrap();
        // Both took it as a session of its own.
        let seen = format!("plant state 0 of session {forged_session}");
        ctl.wait_for_line(Stream::Stderr, &seen, Duration::from_secs(10))
            .unwrap();
        rec.wait_for_line(Stream::Stderr, &seen, Duration::from_secs(10))
            .unwrap();
        // The rogue lets go of the channel (one publisher at a time: while it holds it,
        // no plant can publish).
    }

    // The real plant: its session (CLOCK_MONOTONIC ns at start) is far below 2⁶³.
    let plant_out = dir.join("plant");
    let mut plant = start(
        "plant-sim",
        "plant-sim",
        &[
            &[
                "run",
                "--duration",
                "2",
                "--peer-timeout",
                "10",
                "--seed",
                "3",
                "--out",
                plant_out.to_str().unwrap(),
            ],
            &common[..],
        ]
        .concat(),
        dir.join("plant.log"),
    );
    let status = plant.wait_for(Duration::from_secs(120)).unwrap();
    assert!(status.success(), "plant: {}", plant.log_text());
    let p = plant_json(&plant_out);
    assert_eq!(p["ticks"], 2000, "{p}");
    assert_eq!(
        p["commands_missing"], 0,
        "every tick of the real plant was answered: {p}"
    );

    // Both readers reset for the real plant and dropped nothing of it.
    let ctl_status = ctl.wait_for(Duration::from_secs(20)).unwrap();
    let rec_status = rec.wait_for(Duration::from_secs(20)).unwrap();
    let (ctl_log, rec_log) = (ctl.log_text(), rec.log_text());
    assert!(ctl_status.success(), "controller: {ctl_log}");
    assert!(rec_status.success(), "recognizer: {rec_log}");
    assert!(ctl_log.contains("(a new session: reset)"), "{ctl_log}");
    assert!(rec_log.contains("(a new session: LHMM reset)"), "{rec_log}");
    assert!(
        ctl_log.contains("0 stale-session states") && ctl_log.contains("2 sessions"),
        "{ctl_log}"
    );
    // (a leftover plant would be reaped by the guards; nothing else to stop)
    drop(plant);
    let _ = (&mut ctl, &mut rec);
}

#[test]
fn a_period_that_the_configuration_cannot_serve_is_reported_and_does_not_stop_the_controller() {
    // A plant session's period is payload too: one the controller's fade cannot work at
    // (here a seconds-only fade at 100 Hz) is refused with the reason, its states are not
    // answered, and the controller stays up for the next plant.
    let _g = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let dir = out_dir("rogue-period");
    let config = dir.join("seconds-only.json");
    std::fs::write(
        &config,
        r#"{"fixture": {"fade_start_periods": 0, "fade_end_periods": 0}}"#,
    )
    .unwrap();
    let prefix = services::unique_run_prefix("period");
    let names = ServiceNames::new(&prefix).unwrap();
    let mut ctl = start(
        "controller",
        "controller",
        &[
            "run",
            "--prefix",
            &prefix,
            "--clock",
            "realtime",
            "--no-rt",
            "--idle-timeout",
            "30",
            "--config",
            config.to_str().unwrap(),
        ],
        dir.join("controller.log"),
    );
    let node = services::node("rogue-period").unwrap();
    for (session, period) in [(1u64, 0.01), (2, 0.001)] {
        let rogue: Outbox<PlantStateMsg> = Outbox::open(&node, &names.state).unwrap();
        let started = Instant::now();
        while rogue.subscribers() < 1 {
            assert!(started.elapsed() < Duration::from_secs(30), "watchdog");
            std::thread::sleep(Duration::from_millis(10));
        }
        for sequence in 0..3 {
            rogue
                .send(&PlantStateMsg {
                    sequence,
                    session,
                    period,
                    arm_id: shm_types::arm::ArmDescription::powercube().identity(),
                    ..PlantStateMsg::default()
                })
                .unwrap();
            std::thread::sleep(Duration::from_millis(5));
        }
        if session == 1 {
            ctl.wait_for_line(
                Stream::Stderr,
                "plant session 1 refused",
                Duration::from_secs(10),
            )
            .unwrap();
        } else {
            ctl.wait_for_line(
                Stream::Stderr,
                "plant state 0 of session 2",
                Duration::from_secs(10),
            )
            .unwrap();
        }
        // A new publisher for the next session (the old one is dropped here).
    }
    let log = ctl.log_text();
    let refused: Vec<&str> = log.lines().filter(|l| l.contains("refused")).collect();
    assert_eq!(refused.len(), 1, "{log}");
    assert!(
        refused[0].contains("100 Hz") && refused[0].contains("fixture.fade_start_age"),
        "{}",
        refused[0]
    );
    assert!(
        ctl.terminate(Duration::from_secs(10)).unwrap().success(),
        "{}",
        ctl.log_text()
    );
}
