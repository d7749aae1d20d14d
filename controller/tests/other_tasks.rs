//! The closed loop on task files other than the builtin planar task, with the script
//! repeating: `assets/tasks/staircase.json` (right, up, right, a quarter arc, up) and
//! `assets/tasks/hook.json`, written for these tests (the loop's settings were not tuned
//! on them). Between passes the scripted operator walks from the task's end back to its
//! start — motion that no sub-task explains: the recogniser's free-motion state must take
//! it where no sub-task's gesteme explains it (so the fixture lets go), and the task must
//! start over after it.

mod loop_common;

use loop_common::*;
use std::time::Duration;

fn repeating_run(task: &str, name: &str) -> serde_json::Value {
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let root = env!("CARGO_MANIFEST_DIR");
    let task = format!("{root}/../assets/tasks/{task}");
    let out = out_dir(name);
    demo(
        &out,
        &["--task", &task, "--duration", "60"],
        Duration::from_secs(300),
    )
}

fn check(summary: &serde_json::Value, what: &str, transit_is_free_motion: bool) {
    let f = |k: &str| {
        summary[k]
            .as_f64()
            .unwrap_or_else(|| panic!("{what}: no {k} in {summary}"))
    };
    // The script is shorter than the run: there is a transit.
    assert!(f("transit_seconds") > 5.0, "{what}: {summary}");
    if transit_is_free_motion {
        // Free motion takes most of it (measured 54–88 %; without the free-motion state
        // the task states' probabilities always sum to 1, so this is 0).
        assert!(f("transit_free_motion") > 0.5, "{what}: {summary}");
    }
    // Task-state accuracy while following, both passes: with free motion and the place
    // cue 91.9–96.0 % over seeds 1 and 4–7 of either task (seed 1: staircase 93.4 %, hook
    // 95.6 %); without the place cue 81.9–95.7 %; without free motion the staircase's
    // second pass starts in its last sub-task (68–75 %; the hook: 77–85 %).
    assert!(f("state_accuracy") > 0.9, "{what}: {summary}");
}

#[test]
fn a_repeating_staircase_is_followed_and_its_transit_is_free_motion() {
    let s = repeating_run("staircase.json", "staircase");
    check(&s, "staircase", true);
}

#[test]
fn a_repeating_hook_is_followed_and_its_transit_is_free_motion() {
    let s = repeating_run("hook.json", "hook");
    // The hook's transit (down and left, back along the first diagonal) is close enough
    // to its last sub-task's direction (left) for that gesteme's model to explain it; the
    // place cue tells it apart (the tool is far from where T4 was demonstrated): free
    // motion takes 77 % of it (seeds 4–7: 77–81 %; 0–54 % without the cue).
    check(&s, "hook", true);
}
