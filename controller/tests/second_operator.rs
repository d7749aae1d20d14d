//! The closed loop with the second operator (`--operator-model min-jerk`: stop-and-go
//! minimum-jerk sub-tasks, a stiffer hand, wander and tremor; docs/LOOP.md, "A second
//! operator"), the recogniser trained on the scripted operator as always: real processes
//! over real channels. It pins what is measured there — the loop runs, every sub-task is
//! performed in order and recognised, with the recognition delay the summary reports — not
//! the targets (≥ 90 % both ways), which it meets on most seeds but not all.

mod loop_common;

use loop_common::*;
use std::time::Duration;

#[test]
fn the_loop_follows_a_stop_and_go_operator_it_was_not_trained_on() {
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let out = out_dir("second_operator");
    let s = demo(
        &out,
        &[
            "--operator-model",
            "min-jerk",
            "--deviation",
            "none",
            "--duration",
            "40",
        ],
        Duration::from_secs(300),
    );
    let f = |k: &str| s[k].as_f64().unwrap_or_else(|| panic!("no {k} in {s}"));
    // Seeds 11–13 over 60 s: 87.5–91.0 % while following (the scripted operator: 95–96 %;
    // this run 89.0 %, 80-odd % before the place cue), every change recognised before the
    // next. Without the rest cue the median delay was about 1 s at 3 cm/s (the first 5 mm
    // chord of a minimum-jerk start); with it the estimate moves on during the stop at a
    // sub-task's end (0.00 s on seeds 11–13 and this run).
    assert!(f("state_accuracy") > 0.85, "{s}");
    assert!(f("sub_task_changes") >= 6.0, "one pass at least: {s}");
    assert_eq!(f("sub_task_changes_unrecognised"), 0.0, "{s}");
    let delay = f("recognition_delay_median_s");
    assert!((0.0..0.5).contains(&delay), "{s}");
    // The tool stays near the path: the fixture guides this operator too.
    assert!(f("tracking_rms_mm") < 3.0, "{s}");
    // It is the second operator that pushed: it rests at every sub-task's end (0.5 s),
    // the tool nearly still while following (1024 ticks measured; the scripted operator's
    // default run: 35).
    let ticks = teleop_record::ticks::read_run(&out).unwrap();
    let resting = ticks
        .windows(2)
        .filter(|w| w[1].following() && w[1].sub_task >= 0)
        .filter(|w| {
            let d: f64 = (0..3).map(|i| (w[1].tool[i] - w[0].tool[i]).powi(2)).sum();
            d.sqrt() < 1e-6 // below 1 mm/s at 1 kHz
        })
        .count();
    assert!(resting > 500, "{resting} resting ticks");
    // Before the recogniser's first symbol (this operator's first 5 mm take about a
    // second) the intent is the task prior's: S1, recorded from the first ticks on — the
    // plant recorded none there before the prior was part of the contract (0.3–0.95 s of
    // every run counted wrong).
    let first = ticks
        .iter()
        .find(|t| t.following() && t.intent_state >= 0)
        .unwrap();
    assert!(first.time < 0.01, "the first intent at {} s", first.time);
    assert_eq!(first.intent_state, 0, "the prior names S1");
    let named = ticks
        .iter()
        .filter(|t| t.following() && t.time < 0.25)
        .all(|t| t.intent_state == 0);
    assert!(named, "S1 from the start while no symbol has come");
}
