//! The place cue in the closed loop (docs/LOOP.md, "The place cue"): a fast, noisy
//! operator (twice the scripted hand's lead, κ 0.3) cuts planar's short line S4 between
//! its two arcs, and the cut looks like an arc starting. Direction symbols alone then read
//! S4 as the first arc going on and S5 as more of it; where the tool is tells them apart.
//! Real processes over real channels, lockstep: the loop's model, then a model trained on
//! the same demonstrations with the cue off.

mod loop_common;

use loop_common::*;
use std::process::{Command, Stdio};
use std::time::Duration;

const FAST_NOISY: [&str; 10] = [
    "--seed",
    "21",
    "--duration",
    "60",
    "--operator-step",
    "0.02",
    "--operator-noise",
    "0.3",
    "--train-runs",
    "3",
];

#[test]
fn a_fast_operator_who_cuts_the_line_between_two_arcs_is_followed_by_place() {
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let f =
        |s: &serde_json::Value, k: &str| s[k].as_f64().unwrap_or_else(|| panic!("no {k} in {s}"));
    let out = out_dir("place_cue");
    let with = demo(&out, &FAST_NOISY, Duration::from_secs(300));
    // Measured 95.7 %, every sub-task change recognised before the next.
    assert!(f(&with, "state_accuracy") > 0.9, "{with}");
    assert_eq!(f(&with, "sub_task_changes_unrecognised"), 0.0, "{with}");

    // The same demonstrations, the loop's model but for the cue.
    let model = out.join("model-without-place.json");
    let trained = Command::new(bin_dir().join("recognizer"))
        .args(["train", "-q", "--preset", "loop", "--seed", "21"])
        .args(["--ends-from-task", "planar", "--place-cue", "off", "--data"])
        .arg(out.join("train.csv"))
        .arg("--out")
        .arg(&model)
        .stderr(Stdio::inherit())
        .status()
        .unwrap();
    assert!(trained.success());
    let model = model.to_str().unwrap();
    let args: Vec<&str> = FAST_NOISY
        .iter()
        .copied()
        .chain(["--model", model])
        .collect();
    let without = demo(&out_dir("place_cue_off"), &args, Duration::from_secs(300));
    // Measured 66.4 %: S4 and S5 of a pass are never named (two changes unrecognised).
    assert!(f(&without, "state_accuracy") < 0.8, "{without}");
    assert!(
        f(&without, "sub_task_changes_unrecognised") >= 1.0,
        "{without}"
    );
}
