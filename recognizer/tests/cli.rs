//! The `recognizer` command: outputs, and one-line errors (never a panic) for bad input.

mod common;

use serde_json::Value;
use std::path::PathBuf;
use std::process::{Command, Output};

fn dir(name: &str) -> PathBuf {
    let d = PathBuf::from(env!("CARGO_TARGET_TMPDIR"))
        .join("cli")
        .join(name);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn run(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_recognizer"))
        .args(args)
        .output()
        .unwrap()
}

fn ok_json(args: &[&str]) -> Value {
    serde_json::from_str(&succeeds(args)).unwrap()
}

/// Runs a command that must succeed (its stderr in the failure message); its stdout.
fn succeeds(args: &[&str]) -> String {
    let out = run(args);
    assert!(
        out.status.success(),
        "{args:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout).into_owned()
}

/// A JSON file, parsed.
fn read_json(path: &str) -> Value {
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

/// Fails with exit code 1 and one line on stderr that contains `needle`.
fn fails(args: &[&str], needle: &str) {
    let out = run(args);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{args:?} should fail: {err}");
    assert!(!err.contains("panicked"), "{args:?} panicked: {err}");
    assert_eq!(
        err.trim_end().lines().count(),
        1,
        "{args:?}: one line expected: {err}"
    );
    assert!(
        err.contains(needle),
        "{args:?}: {err:?} should mention {needle:?}"
    );
}

const MODEL: &str =
    r#"{"start":[0.6,0.4],"trans":[[0.7,0.3],[0.4,0.6]],"emit":[[0.5,0.4,0.1],[0.1,0.3,0.6]]}"#;

#[test]
fn hmm_subcommands_print_the_documented_json() {
    let d = dir("hmm");
    let (m, o) = (d.join("m.json"), d.join("o.json"));
    std::fs::write(&m, MODEL).unwrap();
    std::fs::write(&o, r#"{"sequences":[[0,1,2,2],[2,0]]}"#).unwrap();
    let (m, o) = (m.to_str().unwrap(), o.to_str().unwrap());
    let v = ok_json(&["hmm", "score", "--model", m, "--obs", o]);
    assert_eq!(v["log_likelihood"].as_array().unwrap().len(), 2);
    let v = ok_json(&["hmm", "decode", "--model", m, "--obs", o]);
    assert_eq!(v["paths"][0].as_array().unwrap().len(), 4);
    assert_eq!(v["log_prob"].as_array().unwrap().len(), 2);
    let v = ok_json(&["hmm", "posterior", "--model", m, "--obs", o]);
    assert_eq!(v["posteriors"][1].as_array().unwrap().len(), 2);
    let v = ok_json(&[
        "hmm",
        "fit",
        "--model",
        m,
        "--obs",
        o,
        "--iterations",
        "3",
        "--fixed",
        "emit",
    ]);
    assert_eq!(v["log_likelihood_history"].as_array().unwrap().len(), 3);
    let orig: Value = serde_json::from_str(MODEL).unwrap();
    assert_eq!(v["model"]["emit"], orig["emit"]);
    assert_ne!(v["model"]["trans"], orig["trans"]);
    // fit from a seeded random model
    let a = ok_json(&[
        "hmm",
        "fit",
        "--obs",
        o,
        "--states",
        "2",
        "--seed",
        "4",
        "--iterations",
        "5",
    ]);
    let b = ok_json(&[
        "hmm",
        "fit",
        "--obs",
        o,
        "--states",
        "2",
        "--seed",
        "4",
        "--iterations",
        "5",
    ]);
    assert_eq!(a, b);
}

#[test]
fn malformed_hmm_input_is_one_clear_line() {
    let d = dir("bad-hmm");
    let write = |name: &str, text: &str| {
        let p = d.join(name);
        std::fs::write(&p, text).unwrap();
        p.to_str().unwrap().to_string()
    };
    let good_obs = write("o.json", r#"{"sequences":[[0,1]]}"#);
    let good_model = write("m.json", MODEL);
    for (model, needle) in [
        ("{", "line 1"),
        (
            r#"{"start":[0.6,0.6],"trans":[[0.7,0.3],[0.4,0.6]],"emit":[[1,0],[0,1]]}"#,
            "start sums to 1.2",
        ),
        (
            r#"{"start":[0.6,0.4],"trans":[[1.3,-0.3],[0.4,0.6]],"emit":[[1,0],[0,1]]}"#,
            "trans row 0: entry 1 is -0.3",
        ),
        (
            r#"{"start":[0.6,0.4],"trans":[[1.0],[0.4,0.6]],"emit":[[1,0],[0,1]]}"#,
            "trans row 0: expected 2",
        ),
        (
            r#"{"start":[0.6,0.4],"trans":[[0.7,0.3],[0.4,0.6]]}"#,
            "missing key `emit`",
        ),
        (
            r#"{"start":[0.6,0.4],"trans":[[0.7,0.3],[0.4,0.6]],"emit":[[1,0],[0,1]],"version":3}"#,
            "version 3",
        ),
        (
            r#"{"start":[0.6,0.4],"trans":[[0.7,0.3],[0.4,0.6]],"emit":[[1,0],[0,1]],"bogus":1}"#,
            "bogus",
        ),
    ] {
        let p = write("bad.json", model);
        fails(&["hmm", "score", "--model", &p, "--obs", &good_obs], needle);
    }
    for (obs, needle) in [
        (r#"{"sequences":[[0,7]]}"#, "symbol 7 is out of range"),
        (r#"{"sequences":[[0,-1]]}"#, "is not a symbol"),
        (r#"{"sequences":[[0,1.5]]}"#, "is not a symbol"),
        (r#"{"seqs":[[0]]}"#, "missing key `sequences`"),
        (r#"{"sequences":[0]}"#, "sequences[0] is not an array"),
    ] {
        let p = write("bad-obs.json", obs);
        fails(
            &["hmm", "decode", "--model", &good_model, "--obs", &p],
            needle,
        );
    }
    fails(
        &[
            "hmm",
            "score",
            "--model",
            "/nonexistent/m.json",
            "--obs",
            &good_obs,
        ],
        "cannot read",
    );
    fails(&["hmm", "score", "--obs", &good_obs], "--model is required");
}

#[test]
fn train_and_eval_round_trip_and_bad_csv_names_file_and_line() {
    let d = dir("train");
    let task = shm_types::task::TaskDescription::builtin("five_state").unwrap();
    let order: Vec<usize> = (0..task.states.len()).collect();
    let (train, test, model) = (
        d.join("train.csv"),
        d.join("test.csv"),
        d.join("model.json"),
    );
    std::fs::write(&train, common::task_csv(&task, &order, 2, 0.004, 0.1, 1)).unwrap();
    std::fs::write(&test, common::task_csv(&task, &order, 1, 0.004, 0.1, 2)).unwrap();
    let (train, test, model) = (
        train.to_str().unwrap(),
        test.to_str().unwrap(),
        model.to_str().unwrap(),
    );
    let out = run(&[
        "train",
        "--data",
        train,
        "--out",
        model,
        "--resample",
        "0.01",
        "-v",
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(
        String::from_utf8_lossy(&out.stderr).contains("gesteme 1/4"),
        "-v shows every step"
    );
    let v = ok_json(&["eval", "--model", model, "--data", test, "--json"]);
    for key in [
        "accuracy",
        "online_accuracy",
        "state_accuracy",
        "labels",
        "confusion",
    ] {
        assert!(v.get(key).is_some(), "missing {key}");
    }
    assert!(v["state_accuracy"].as_f64().unwrap() > 0.4);
    // Bad CSVs.
    let write = |name: &str, text: &str| {
        let p = d.join(name);
        std::fs::write(&p, text).unwrap();
        p.to_str().unwrap().to_string()
    };
    let p = write("nolabel.csv", "sequence,x,y\n0,1,2\n");
    fails(
        &["train", "--data", &p, "--out", model],
        "nolabel.csv:1: missing column `label`",
    );
    let p = write("nan.csv", "sequence,label,x\n0,a,1\n0,a,oops\n");
    fails(
        &["train", "--data", &p, "--out", model],
        "nan.csv:3: column `x`",
    );
    let p = write("one.csv", "sequence,label,x,y\n0,a,0,0\n0,a,1,1\n0,a,2,2\n");
    fails(
        &["train", "--data", &p, "--out", model],
        "a classifier needs at least two",
    );
    let p = write(
        "other.csv",
        "sequence,label,x,y,z\n0,zz,0,0,0\n0,zz,1,1,1\n",
    );
    fails(
        &["eval", "--model", model, "--data", &p],
        "label \"zz\" is not a gesteme",
    );
    let p = write("bad-model.json", "{\"format\":\"lhmm-recognizer\"}");
    fails(&["eval", "--model", &p, "--data", test], "bad-model.json");
    // More channels than an encoder holds: named, not a panic.
    let wide = |rows: usize| {
        let names: Vec<String> = (0..33).map(|c| format!("c{c}")).collect();
        let mut text = format!("sequence,label,{}\n", names.join(","));
        for (seq, label) in [(0, "a"), (1, "b")] {
            for t in 0..rows {
                let values: Vec<String> = (0..33).map(|c| format!("{}", t * c)).collect();
                text.push_str(&format!("{seq},{label},{}\n", values.join(",")));
            }
        }
        text
    };
    let p = write("wide.csv", &wide(5));
    fails(
        &[
            "-q",
            "train",
            "--data",
            &p,
            "--out",
            model,
            "--features",
            "raw",
        ],
        "33 channels: the front-end takes 1 to 32",
    );
}

#[test]
fn raw_signals_train_with_slopes_in_md_bins_and_positions_with_lengths() {
    let d = dir("raw");
    // Two kinds of one-channel series, 60 samples: a bump and a dip, each with a little
    // deterministic jitter per series.
    let csv = |first: usize, count: usize| {
        let mut text = String::from("sequence,label,v\n");
        for i in first..first + count {
            for (label, sign) in [("bump", 1.0), ("dip", -1.0)] {
                for t in 0..60 {
                    let x = t as f64 / 59.0;
                    let jitter = 0.05 * ((i * 7 + t * 13) as f64).sin();
                    let v = sign * (std::f64::consts::PI * x).sin() + jitter;
                    text.push_str(&format!("{label}{i},{label},{v}\n"));
                }
            }
        }
        text
    };
    let (train, test, model) = (d.join("train.csv"), d.join("test.csv"), d.join("m.json"));
    std::fs::write(&train, csv(0, 4)).unwrap();
    std::fs::write(&test, csv(10, 3)).unwrap();
    let (train, test, model) = (
        train.to_str().unwrap(),
        test.to_str().unwrap(),
        model.to_str().unwrap(),
    );
    for (features, saved, width) in [("raw-slope", "raw_slope", 2), ("raw-curve", "raw_curve", 3)] {
        let stdout = succeeds(&[
            "train",
            "--data",
            train,
            "--out",
            model,
            "--features",
            features,
            "--jobs",
            "1",
        ]);
        assert!(stdout.contains("selected: states"), "{stdout}");
        let m = read_json(model);
        assert_eq!(m["front_end"]["kind"], "md");
        assert_eq!(m["front_end"]["features"], saved);
        // One bin range per value and change of the one channel.
        assert_eq!(
            m["front_end"]["quantiser"]["bins"]["lo"]
                .as_array()
                .map(Vec::len),
            Some(width)
        );
        assert!(m["gestemes"][0].get("length").is_none(), "raw: no length");
        let v = ok_json(&["eval", "--model", model, "--data", test, "--json"]);
        assert_eq!(v["accuracy"].as_f64(), Some(1.0), "{features}: {v}");
    }
    // Positions (the default features): the gestemes preset fits a length per gesteme.
    let task = shm_types::task::TaskDescription::builtin("planar").unwrap();
    let p = d.join("gestemes.csv");
    std::fs::write(&p, common::gesteme_csv(&task, 3, 0.004, 0.1, 5)).unwrap();
    let p = p.to_str().unwrap();
    let train_positions = |extra: &[&str]| {
        let mut args = vec![
            "-q", "train", "--data", p, "--out", model, "--select", "off",
        ];
        args.extend_from_slice(extra);
        succeeds(&args);
        read_json(model)
    };
    let m = train_positions(&[]);
    let length = &m["gestemes"][0]["length"];
    assert!(length["mean"].as_f64().unwrap() > 1.0 && length["sd"].as_f64().unwrap() > 0.0);
    let m = train_positions(&["--gesteme-length", "off"]);
    assert!(m["gestemes"][0].get("length").is_none());
}

#[test]
fn ends_from_the_task_are_its_primitives_end_points() {
    let d = dir("ends_from_task");
    let task = shm_types::task::TaskDescription::builtin("five_state").unwrap();
    let order: Vec<usize> = (0..task.states.len()).collect();
    let train = d.join("train.csv");
    std::fs::write(&train, common::task_csv(&task, &order, 2, 0.004, 0.1, 1)).unwrap();
    let (train, model) = (
        train.to_str().unwrap().to_string(),
        d.join("model.json").to_str().unwrap().to_string(),
    );
    let args = |task: &str| {
        [
            "train",
            "--data",
            &train,
            "--out",
            &model,
            "--preset",
            "loop",
            "-q",
            "--ends-from-task",
            task,
        ]
        .map(str::to_string)
    };
    let a = args("five_state");
    succeeds(&a.iter().map(String::as_str).collect::<Vec<_>>());
    let m = read_json(&model);
    let ends = m["task"]["ends"].as_array().expect("ends stored");
    let path = task.trained_path();
    assert_eq!(ends.len(), task.states.len());
    for (k, seg) in path.segments().iter().enumerate() {
        let want = path.point_at(seg.s_start + seg.primitive.length());
        let got: Vec<f64> = ends[seg.state]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_f64().unwrap())
            .collect();
        for (g, w) in got.iter().zip(want) {
            assert!((g - w).abs() < 1e-12, "state {k}: {got:?} vs {want:?}");
        }
    }
    assert_eq!(m["provenance"]["ends_from_task"], task.name.as_str());
    // A task with other states than the data's, and a name that is neither.
    let a = args("planar");
    fails(
        &a.iter().map(String::as_str).collect::<Vec<_>>(),
        "the data have 5 states (S1, S2, S3, S4, S5), the task",
    );
    let a = args("no-such-task.json");
    fails(
        &a.iter().map(String::as_str).collect::<Vec<_>>(),
        "--ends-from-task no-such-task.json: neither a builtin task",
    );
}
