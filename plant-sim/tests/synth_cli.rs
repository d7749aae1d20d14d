//! `plant-sim synth` end to end: the real binary writes files that the recognizer reads.

use std::path::PathBuf;
use std::process::Command;

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_plant-sim"))
}

fn tmp(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("plant-sim-synth-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir.join(name)
}

fn synth(args: &[&str], out: &PathBuf) -> String {
    let status = bin()
        .arg("synth")
        .args(args)
        .arg("--out")
        .arg(out)
        .output()
        .unwrap();
    assert!(
        status.status.success(),
        "{}",
        String::from_utf8_lossy(&status.stderr)
    );
    std::fs::read_to_string(out).unwrap()
}

/// One CSV row: sequence, label, state (or ""), coordinates.
type Row = (usize, String, String, Vec<f64>);

/// The header and the rows.
fn rows(text: &str) -> (Vec<String>, Vec<Row>) {
    let mut lines = text.lines();
    let header: Vec<String> = lines.next().unwrap().split(',').map(String::from).collect();
    let has_state = header.get(2).map(|h| h == "state").unwrap_or(false);
    let body = lines
        .map(|l| {
            let cells: Vec<&str> = l.split(',').collect();
            assert_eq!(cells.len(), header.len(), "{l}");
            let first_num = if has_state { 3 } else { 2 };
            (
                cells[0].parse().unwrap(),
                cells[1].to_string(),
                if has_state {
                    cells[2].to_string()
                } else {
                    String::new()
                },
                cells[first_num..]
                    .iter()
                    .map(|c| c.parse().unwrap())
                    .collect(),
            )
        })
        .collect();
    (header, body)
}

#[test]
fn same_seeds_give_identical_files_and_other_seeds_do_not() {
    let args = [
        "--kind",
        "mixed",
        "--gestemes",
        "4",
        "--samples",
        "3",
        "--set-seed",
        "2",
    ];
    let a = synth(&[&args[..], &["--seed", "7"]].concat(), &tmp("a.csv"));
    let b = synth(&[&args[..], &["--seed", "7"]].concat(), &tmp("b.csv"));
    let c = synth(&[&args[..], &["--seed", "8"]].concat(), &tmp("c.csv"));
    assert_eq!(a, b);
    assert_ne!(a, c);
    let t1 = synth(
        &["--task", "planar", "--runs", "2", "--seed", "1"],
        &tmp("t1.csv"),
    );
    let t2 = synth(
        &["--task", "planar", "--runs", "2", "--seed", "1"],
        &tmp("t2.csv"),
    );
    assert_eq!(t1, t2);
}

#[test]
fn gesteme_files_have_the_recognizer_columns_and_contiguous_sequences() {
    for (dim, header) in [("2", "sequence,label,x,y"), ("3", "sequence,label,x,y,z")] {
        let text = synth(
            &[
                "--dim",
                dim,
                "--gestemes",
                "3",
                "--samples",
                "2",
                "--kind",
                "circle",
            ],
            &tmp(&format!("d{dim}.csv")),
        );
        assert_eq!(text.lines().next().unwrap(), header);
        let (_, body) = rows(&text);
        // Six sequences 0..6, contiguous, each with one label, gesteme-major.
        let mut order = vec![];
        for (seq, label, _, _) in &body {
            if order.last().map(|(s, _)| s != seq).unwrap_or(true) {
                order.push((*seq, label.clone()));
            }
            assert_eq!(order.last().unwrap().1, *label, "one label per sequence");
        }
        let expect: Vec<(usize, String)> = (0..6).map(|k| (k, format!("g{:02}", k / 2))).collect();
        assert_eq!(order, expect);
    }
}

#[test]
fn line_samples_stay_near_their_line_for_low_noise() {
    let set = tmp("lines.json");
    let text = synth(
        &[
            "--kind",
            "line",
            "--gestemes",
            "3",
            "--samples",
            "4",
            "--noise",
            "0.05",
            "--set-seed",
            "5",
            "--set-out",
            set.to_str().unwrap(),
        ],
        &tmp("lines.csv"),
    );
    let task = shm_types::task::TaskDescription::load(&set).unwrap();
    let (_, body) = rows(&text);
    for (_, label, _, xy) in &body {
        let g = &task.gestemes[task.gesteme_index(label).unwrap()];
        let shm_types::task::Primitive::Line { start, end } = g.shape else {
            panic!("line set holds an arc");
        };
        // Distance from (x, y) to the segment.
        let (dx, dy) = (end[0] - start[0], end[1] - start[1]);
        let t = (((xy[0] - start[0]) * dx + (xy[1] - start[1]) * dy) / (dx * dx + dy * dy))
            .clamp(0.0, 1.0);
        let dist =
            ((xy[0] - start[0] - t * dx).powi(2) + (xy[1] - start[1] - t * dy).powi(2)).sqrt();
        assert!(dist < 0.05, "{label}: {dist} from its line");
    }
}

/// The (state, label) of each run of equal states in sequence `run`, in order.
fn segments(body: &[Row], run: usize) -> Vec<(String, String)> {
    let mut out: Vec<(String, String)> = vec![];
    for (_, label, state, _) in body.iter().filter(|r| r.0 == run) {
        if out.last().map(|(s, _)| s != state).unwrap_or(true) {
            out.push((state.clone(), label.clone()));
        }
    }
    out
}

#[test]
fn task_files_label_gesteme_and_state_in_the_given_order() {
    let text = synth(
        &[
            "--task", "planar", "--runs", "2", "--order", "S1,S3,S2", "--seed", "4",
        ],
        &tmp("order.csv"),
    );
    assert_eq!(text.lines().next().unwrap(), "sequence,label,state,x,y,z");
    let (_, body) = rows(&text);
    for run in 0..2 {
        let expect =
            [("S1", "l1"), ("S3", "c1"), ("S2", "l2")].map(|(s, l)| (s.to_string(), l.to_string()));
        assert_eq!(segments(&body, run), expect, "run {run}");
    }
}

#[test]
fn hand_demonstrations_are_labelled_in_order_and_repeat_by_seed() {
    let out = tmp("hand.csv");
    let text = synth(
        &[
            "--task",
            "planar",
            "--runs",
            "2",
            "--operator",
            "hand",
            "--seed",
            "3",
        ],
        &out,
    );
    assert_eq!(text.lines().next().unwrap(), "sequence,label,state,x,y,z");
    let (_, body) = rows(&text);
    for run in 0..2 {
        let states: Vec<String> = segments(&body, run).into_iter().map(|(s, _)| s).collect();
        assert_eq!(states, ["S1", "S2", "S3", "S4", "S5", "S6"], "run {run}");
    }
    // The same seed, the same file.
    assert_eq!(
        synth(
            &[
                "--task",
                "planar",
                "--runs",
                "2",
                "--operator",
                "hand",
                "--seed",
                "3"
            ],
            &tmp("hand2.csv")
        ),
        text
    );
    // Positions every 10 ms of a tool moving at a few cm/s: dense, and never a jump.
    for w in body.windows(2).filter(|w| w[0].0 == w[1].0) {
        let d: f64 = w[0]
            .3
            .iter()
            .zip(&w[1].3)
            .map(|(a, b)| (a - b).powi(2))
            .sum();
        assert!(d.sqrt() < 0.002, "{:?} → {:?}", w[0].3, w[1].3);
    }
}

#[test]
fn the_second_operators_demonstrations_are_labelled_in_order_and_differ_from_the_first() {
    let args = [
        "--task",
        "planar",
        "--runs",
        "1",
        "--operator",
        "hand",
        "--seed",
        "3",
    ];
    let min_jerk = synth(
        &[&args[..], &["--operator-model", "min-jerk"]].concat(),
        &tmp("minjerk.csv"),
    );
    let (_, body) = rows(&min_jerk);
    let states: Vec<String> = segments(&body, 0).into_iter().map(|(s, _)| s).collect();
    assert_eq!(states, ["S1", "S2", "S3", "S4", "S5", "S6"]);
    let scripted = synth(&args, &tmp("scripted.csv"));
    assert_ne!(scripted, min_jerk);
    // It rests at each sub-task's end (consecutive positions that barely move); the
    // scripted operator never stops.
    let still = |body: &[Row]| {
        body.windows(2)
            .filter(|w| {
                let d: f64 = w[0]
                    .3
                    .iter()
                    .zip(&w[1].3)
                    .map(|(a, b)| (a - b).powi(2))
                    .sum();
                d.sqrt() < 2e-5
            })
            .count()
    };
    assert!(still(&body) > 100, "{} still samples", still(&body));
    assert!(still(&rows(&scripted).1) < 10);
}

#[test]
fn bad_options_fail_with_one_line_and_no_panic() {
    for args in [
        vec!["--dim", "4"],
        vec!["--noise", "nan"],
        vec!["--gestemes", "0"],
        vec!["--task", "no_such_task.json"],
        vec!["--task", "planar", "--order", "S1,S9"],
        vec!["--order", "S1"],
        vec!["--operator", "hand"],
        vec!["--task", "planar", "--operator", "hand", "--compliance=0"],
        vec!["--task", "planar", "--operator-model", "min-jerk"],
        vec![
            "--task",
            "planar",
            "--operator",
            "hand",
            "--operator-model",
            "min-jerk",
            "--min-jerk-speed",
            "0",
        ],
    ] {
        let out = bin()
            .arg("synth")
            .args(&args)
            .arg("--out")
            .arg(tmp("bad.csv"))
            .output()
            .unwrap();
        assert!(!out.status.success(), "{args:?}");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(!err.contains("panicked"), "{args:?}: {err}");
        assert!(!err.trim().is_empty());
    }
}

#[test]
fn a_deviation_is_sideways_or_a_base_frame_offset_and_bad_ones_are_named() {
    let check = |dev: &str| {
        bin()
            .args(["run", "--prefix", "devcheck", "--check", "--task", "planar"])
            .args(["--deviation", dev])
            .output()
            .unwrap()
    };
    for good in ["1:0.3:0.8:0.03", "1:0.3:0.8:-0.02", "1:0.3:0.8:0,0.03,0"] {
        let out = check(good);
        assert!(
            out.status.success(),
            "{good}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
    }
    for (bad, needle) in [
        ("1:0.3:0.8:0", "sideways offset must be finite and non-zero"),
        ("1:0.3:0.8:0.01,0.02", "expected ENTRY:LEAVE:RETURN:SIDE"),
        ("1:0.3:0.8:x", "expected ENTRY:LEAVE:RETURN:SIDE"),
        ("9:0.3:0.8:0.03", "the script has 6 entries"),
    ] {
        let out = check(bad);
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success(), "{bad}");
        assert!(!err.contains("panicked"), "{bad}: {err}");
        assert!(err.contains(needle), "{bad}: {err}");
    }
}
