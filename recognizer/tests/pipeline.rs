//! End-to-end behaviour of training, evaluation, the online engine and model files.

mod common;

use recognizer::bank::{GestemeBank, OnlineBank, RestartMode};
use recognizer::features::{Features, FrontEndConfig, Kind};
use recognizer::hmm::Hmm;
use recognizer::lhmm::OnlineLhmm;
use recognizer::model;
use recognizer::pipeline::{self, TrainConfig};
use shm_types::task::TaskDescription;

fn config(kind: Kind) -> TrainConfig {
    TrainConfig {
        front: FrontEndConfig {
            resample: Some(0.01),
            ..FrontEndConfig::new(kind, Features::Direction)
        },
        bank: Default::default(),
        restart: RestartMode::default(),
        task: Default::default(),
        task_input: Default::default(),
    }
}

#[test]
fn lhmm_tracks_the_five_state_task_on_held_out_runs() {
    let task = TaskDescription::builtin("five_state").unwrap();
    let order: Vec<usize> = (0..task.states.len()).collect();
    let train = common::dataset(&common::task_csv(&task, &order, 3, 0.004, 0.1, 1));
    let test = common::dataset(&common::task_csv(&task, &order, 2, 0.004, 0.1, 2));
    for kind in [Kind::Od, Kind::Md, Kind::MdFt] {
        let model = pipeline::train(&train, &config(kind), |_| {}).unwrap();
        let report = pipeline::evaluate(&model, &test).unwrap();
        eprintln!("{kind:?}: {report:?}");
        // Five states: chance is 0.2, and without restarts the bank stays on the first
        // gesteme (≈ 0.36). The tuned figures are the experiment suite's business.
        let state = report.state_accuracy.unwrap();
        let floor = if kind == Kind::Od { 0.7 } else { 0.45 };
        assert!(state > floor, "{kind:?}: task-state accuracy {state}");
        assert!(report.online_accuracy.unwrap() > 0.5);
        assert!(report.accuracy.unwrap() >= 0.7);
        assert_eq!(
            report.confusion.iter().flatten().sum::<u64>(),
            report.segments
        );
    }
}

#[test]
fn online_bank_equals_offline_forward_at_every_prefix() {
    let task = TaskDescription::builtin("planar").unwrap();
    let data = common::dataset(&common::gesteme_csv(&task, 3, 0.004, 0.1, 5));
    let model = pipeline::train(
        &data,
        &TrainConfig {
            restart: RestartMode::None,
            ..config(Kind::Od)
        },
        |_| {},
    )
    .unwrap();
    let bank: &GestemeBank = &model.bank;
    for seq in &data.sequences {
        let enc = bank.front.encode(&seq.samples).unwrap();
        let mut online = OnlineBank::new(bank, RestartMode::None);
        for t in 0..enc.source.len() {
            online.push(&enc.symbols[t..t + 1]).unwrap();
            for (k, m) in bank.models.iter().enumerate() {
                let offline = m.log_likelihood(&enc.symbols[..t + 1]);
                assert!(
                    (online.log_likelihoods()[k] - offline).abs() < 1e-9 * offline.abs().max(1.0)
                );
            }
        }
    }
}

#[test]
fn cusum_restarts_near_gesteme_changes() {
    let task = TaskDescription::builtin("five_state").unwrap();
    let order: Vec<usize> = (0..task.states.len()).collect();
    let train = common::dataset(&common::task_csv(&task, &order, 3, 0.004, 0.08, 3));
    let model = pipeline::train(&train, &config(Kind::Od), |_| {}).unwrap();
    let test = common::dataset(&common::task_csv(&task, &order, 1, 0.004, 0.08, 4));
    let seq = &test.sequences[0];
    let enc = model.bank.front.encode(&seq.samples).unwrap();
    // True change times in symbol indices.
    let changes: Vec<u64> = (1..enc.source.len())
        .filter(|&t| seq.labels[enc.source[t]] != seq.labels[enc.source[t - 1]])
        .map(|t| t as u64)
        .collect();
    let mut online = OnlineBank::new(&model.bank, model.restart);
    let mut alarms = Vec::new();
    for t in 0..enc.source.len() {
        if let Some(a) = online.push(&enc.symbols[t..t + 1]).unwrap().alarm {
            alarms.push(a);
        }
    }
    eprintln!("changes {changes:?} alarms {alarms:?}");
    // Every alarm's estimated change time lies near a true change.
    for a in &alarms {
        let nearest = changes
            .iter()
            .map(|&c| c.abs_diff(a.change_time + 1))
            .min()
            .unwrap();
        assert!(
            nearest <= 4,
            "alarm {a:?} is {nearest} symbols from a change {changes:?}"
        );
    }
    assert!(!alarms.is_empty());
}

#[test]
fn models_round_trip_through_json_and_bad_files_are_refused() {
    let task = TaskDescription::builtin("five_state").unwrap();
    let order: Vec<usize> = (0..task.states.len()).collect();
    let train = common::dataset(&common::task_csv(&task, &order, 2, 0.004, 0.1, 9));
    for kind in [Kind::Od, Kind::MdFt] {
        let model = pipeline::train(&train, &config(kind), |_| {}).unwrap();
        let text = model::lhmm_to_json(&model, None);
        let back = model::lhmm_from_json(&text, "m.json").unwrap();
        assert_eq!(back, model);
        // Same numbers online.
        let (mut a, mut b) = (OnlineLhmm::new(&model), OnlineLhmm::new(&back));
        for s in train.sequences[0].samples.chunks_exact(3) {
            a.push_sample(s);
            b.push_sample(s);
        }
        assert_eq!(a.estimate(), b.estimate());
        // Corruptions are named.
        let v: serde_json::Value = serde_json::from_str(&text).unwrap();
        let mut bad = v.clone();
        bad["version"] = 7.into();
        let e = model::lhmm_from_json(&bad.to_string(), "m.json")
            .unwrap_err()
            .to_string();
        assert!(e.contains("version 7"), "{e}");
        let mut bad = v.clone();
        bad["gestemes"][0]["hmm"]["trans"][0][0] = (-0.5).into();
        let e = model::lhmm_from_json(&bad.to_string(), "m.json")
            .unwrap_err()
            .to_string();
        assert!(e.contains("gestemes[0]") && e.contains("-0.5"), "{e}");
        let mut bad = v.clone();
        bad["task"]["hmm"]["emit"][0].as_array_mut().unwrap().pop();
        let e = model::lhmm_from_json(&bad.to_string(), "m.json")
            .unwrap_err()
            .to_string();
        assert!(e.contains("task"), "{e}");
        let mut bad = v.clone();
        bad.as_object_mut().unwrap().remove("front_end");
        assert!(model::lhmm_from_json(&bad.to_string(), "m.json")
            .unwrap_err()
            .to_string()
            .contains("front_end"));
        assert!(model::lhmm_from_json("{", "m.json")
            .unwrap_err()
            .to_string()
            .contains("line 1"));
    }
    // A bank with gesteme lengths keeps them; a length that cannot be, or one on some
    // gestemes only, is refused and named; a file without any (older ones) loads without.
    let gestemes = common::dataset(&common::gesteme_csv(
        &TaskDescription::builtin("planar").unwrap(),
        3,
        0.004,
        0.1,
        5,
    ));
    let with_lengths = TrainConfig {
        bank: recognizer::bank::BankConfig {
            length_model: true,
            ..Default::default()
        },
        ..config(Kind::Od)
    };
    let model = pipeline::train(&gestemes, &with_lengths, |_| {}).unwrap();
    assert!(model.bank.lengths.is_some());
    let text = model::lhmm_to_json(&model, None);
    assert_eq!(model::lhmm_from_json(&text, "m.json").unwrap(), model);
    let v: serde_json::Value = serde_json::from_str(&text).unwrap();
    let mut bad = v.clone();
    bad["gestemes"][1]["length"]["sd"] = (-2.0).into();
    let e = model::lhmm_from_json(&bad.to_string(), "m.json")
        .unwrap_err()
        .to_string();
    assert!(e.contains("gestemes[1]") && e.contains("sd -2"), "{e}");
    let mut bad = v.clone();
    bad["gestemes"][0].as_object_mut().unwrap().remove("length");
    let e = model::lhmm_from_json(&bad.to_string(), "m.json")
        .unwrap_err()
        .to_string();
    assert!(e.contains("all or none"), "{e}");
    let mut old = v.clone();
    for g in old["gestemes"].as_array_mut().unwrap() {
        g.as_object_mut().unwrap().remove("length");
    }
    let old = model::lhmm_from_json(&old.to_string(), "m.json").unwrap();
    assert!(old.bank.lengths.is_none());
    assert_eq!(old.bank.models, model.bank.models);

    // The loop's rest cue and where each state's demonstrations ended: kept; a bad cue,
    // ends of the wrong size or a cue without ends are refused and named; a file without
    // both loads without.
    let looped = TrainConfig {
        task: recognizer::task::TaskConfig {
            rest: Some(recognizer::train::LOOP_REST_CUE),
            place: Some(recognizer::train::LOOP_PLACE_CUE),
            free_motion: Some(recognizer::train::LOOP_FREE_MOTION),
            ..Default::default()
        },
        ..config(Kind::Od)
    };
    let model = pipeline::train(&train, &looped, |_| {}).unwrap();
    let t = model.task.as_ref().unwrap();
    assert_eq!(t.ends.len(), t.states.len());
    // The five-state task's demonstrations: each state ends where the next begins, so
    // the ends differ from state to state.
    assert!(t.ends.windows(2).all(|w| w[0] != w[1]), "{:?}", t.ends);
    // Every state's places: points of three channels, at least one per state.
    assert_eq!(t.places.len(), t.states.len());
    assert!(t.places.iter().all(|p| !p.is_empty() && p.len() % 3 == 0));
    let text = model::lhmm_to_json(&model, None);
    assert_eq!(model::lhmm_from_json(&text, "m.json").unwrap(), model);
    let v: serde_json::Value = serde_json::from_str(&text).unwrap();
    let refused = |edit: &dyn Fn(&mut serde_json::Value), needle: &str| {
        let mut bad = v.clone();
        edit(&mut bad);
        let e = model::lhmm_from_json(&bad.to_string(), "m.json")
            .unwrap_err()
            .to_string();
        assert!(e.contains(needle), "{e} should name {needle}");
    };
    refused(&|b| b["task"]["rest"]["share"] = 2.0.into(), "rest share 2");
    refused(
        &|b| b["task"]["free_motion"]["restart"] = 1.5.into(),
        "free motion restart must be in [0, 1), not 1.5",
    );
    // A file from before the restart share: none.
    let mut before = v.clone();
    before["task"]["free_motion"]
        .as_object_mut()
        .unwrap()
        .remove("restart");
    let before = model::lhmm_from_json(&before.to_string(), "m.json").unwrap();
    assert_eq!(before.task.unwrap().free_motion.unwrap().restart, 0.0);
    refused(
        &|b| b["task"]["rest"]["reach"] = (-1.0).into(),
        "rest reach -1",
    );
    refused(
        &|b| b["task"]["ends"][0] = serde_json::json!([0.0]),
        "`ends` needs 5 rows of 3",
    );
    refused(
        &|b| {
            b["task"].as_object_mut().unwrap().remove("ends");
        },
        "the rest cue needs `ends`",
    );
    refused(
        &|b| b["task"]["place"]["floor"] = 0.0.into(),
        "place floor 0",
    );
    refused(
        &|b| b["task"]["places"][1] = serde_json::json!([0.0, 1.0]),
        "`places` needs 5 rows of finite values, 3 per point",
    );
    refused(
        &|b| {
            b["task"].as_object_mut().unwrap().remove("places");
        },
        "the place cue needs `places`",
    );
    let mut old = v.clone();
    for key in ["ends", "rest", "places", "place"] {
        old["task"].as_object_mut().unwrap().remove(key);
    }
    let old = model::lhmm_from_json(&old.to_string(), "m.json").unwrap();
    assert!(old.task.as_ref().unwrap().rest.is_none());

    let h: Hmm = model::HmmJson::from_hmm(
        &Hmm::new(vec![1.0], vec![vec![1.0]], vec![vec![vec![0.5, 0.5]]]).unwrap(),
    )
    .to_hmm("x")
    .unwrap();
    assert_eq!(h.n_states(), 1);
}

#[test]
fn composed_inference_tracks_the_task_better_than_winner_takes_all() {
    use recognizer::task::TaskInput;
    let task = TaskDescription::builtin("five_state").unwrap();
    let order: Vec<usize> = (0..task.states.len()).collect();
    let train = common::dataset(&common::task_csv(&task, &order, 3, 0.005, 0.15, 21));
    let test = common::dataset(&common::task_csv(&task, &order, 4, 0.005, 0.15, 22));
    let accuracy = |input| {
        let cfg = TrainConfig {
            task_input: input,
            front: FrontEndConfig::new(Kind::Od, Features::Direction),
            ..config(Kind::Od)
        };
        let model = pipeline::train(&train, &cfg, |_| {}).unwrap();
        let report = pipeline::evaluate(&model, &test).unwrap();
        report.state_accuracy.unwrap()
    };
    let (winner, composed) = (accuracy(TaskInput::Winner), accuracy(TaskInput::Composed));
    eprintln!("task-state accuracy: winner {winner:.3}, composed {composed:.3}");
    assert!(composed > 0.85, "composed {composed}");
    assert!(
        composed > winner + 0.05,
        "composed {composed} vs winner {winner}"
    );
    assert_eq!(TaskInput::default(), TaskInput::Composed);
}

#[test]
fn a_deferred_cusum_replay_spread_over_samples_gives_the_same_estimates() {
    let task = TaskDescription::builtin("five_state").unwrap();
    let order: Vec<usize> = (0..task.states.len()).collect();
    let train = common::dataset(&common::task_csv(&task, &order, 3, 0.004, 0.08, 3));
    let model = pipeline::train(&train, &config(Kind::Od), |_| {}).unwrap();
    assert!(matches!(model.restart, RestartMode::Cusum { .. }));
    let test = common::dataset(&common::task_csv(&task, &order, 1, 0.004, 0.08, 4));
    let (mut now, mut spread) = (OnlineLhmm::new(&model), OnlineLhmm::new(&model));
    spread.set_deferred_replay(true);
    let (mut deferred_ticks, mut max_backlog) = (0, 0);
    for s in test.sequences[0].samples.chunks_exact(3) {
        now.push_sample(s);
        // The budgeted process: one buffered symbol per sample, before and after it.
        spread.continue_deferred(1);
        spread.push_sample(s);
        if !spread.continue_deferred(1) {
            deferred_ticks += 1;
            max_backlog = max_backlog.max(spread.deferred_symbols());
        } else {
            // Caught up: the same numbers as the engine that replays at once.
            assert_eq!(spread.estimate(), now.estimate());
        }
    }
    assert!(now.estimate().restarts > 0, "the test stream raises alarms");
    assert!(
        deferred_ticks > 0 && max_backlog > 1,
        "{deferred_ticks} {max_backlog}"
    );
    while !spread.continue_deferred(1) {}
    assert_eq!(spread.estimate(), now.estimate());
}

/// Before the first symbol the estimate is the task prior's — the trained order's first
/// sub-task, the state probabilities π — and `reset` brings that back mid-stream.
#[test]
fn before_the_first_symbol_the_estimate_is_the_prior() {
    let task = TaskDescription::builtin("five_state").unwrap();
    let order: Vec<usize> = (0..task.states.len()).collect();
    let train = common::dataset(&common::task_csv(&task, &order, 3, 0.005, 0.15, 21));
    let model = pipeline::train(&train, &config(Kind::Od), |_| {}).unwrap();
    let prior = model.task.as_ref().unwrap().hmm.start().to_vec();
    let mut online = OnlineLhmm::new(&model);
    let fresh = online.estimate().clone();
    assert_eq!(fresh.symbols, 0);
    assert_eq!(
        fresh.state,
        Some(0),
        "the trained order starts at its first state"
    );
    assert_eq!(fresh.state_probs, prior);
    // Into the stream until the estimate has left the first state, then back.
    let c = model.bank.front.channels;
    let samples = &train.sequences[0].samples;
    let mut left = false;
    for sample in samples.chunks_exact(c) {
        online.push_sample(sample);
        if online.estimate().state.is_some_and(|s| s > 0) {
            left = true;
            break;
        }
    }
    assert!(left, "the run reaches a later sub-task");
    online.reset();
    let again = online.estimate();
    assert_eq!((again.symbols, again.state), (0, Some(0)));
    assert_eq!(again.state_probs, prior);
    assert_eq!(again.task_log_likelihood, 0.0);
}

#[test]
fn states_from_the_gesteme_lengths_hand_over_on_time_where_a_line_runs_into_an_arc() {
    use recognizer::select::Preset;
    // l1 runs tangentially into c1, and c1 into l2: for their first samples the new
    // sub-task looks like the old one, and only how long the old one lasts can tell.
    let task = TaskDescription::builtin("five_state").unwrap();
    let order: Vec<usize> = (0..task.states.len()).collect();
    let train = common::dataset(&common::task_csv(&task, &order, 3, 0.005, 0.15, 31));
    let test = common::dataset(&common::task_csv(&task, &order, 6, 0.005, 0.15, 32));
    let preset = Preset::Task.config(Kind::Od, Features::Direction, 3, 5);
    assert_eq!(preset.bank.length_states, Some(1.0));
    let accuracy = |length_states| {
        let mut cfg = preset;
        cfg.bank.length_states = length_states;
        let model = pipeline::train(&train, &cfg, |_| {}).unwrap();
        let states: Vec<usize> = model.bank.models.iter().map(Hmm::n_states).collect();
        let report = pipeline::evaluate(&model, &test).unwrap();
        (report.state_accuracy.unwrap(), states)
    };
    let (fixed, fixed_states) = accuracy(None);
    let (by_length, length_states) = accuracy(Some(1.0));
    eprintln!(
        "task-state accuracy: 20 states {fixed:.4} ({fixed_states:?}), \
         by length {by_length:.4} ({length_states:?})"
    );
    assert_eq!(fixed_states, [20; 4]);
    // l1 0.12 m, c1 0.157 m, l2 0.10 m, l3 0.113 m at 5 mm steps, less a step or two of
    // the shortest demonstration.
    for (n, path_m) in length_states.iter().zip([0.12, 0.157, 0.10, 0.113]) {
        let steps = path_m / 0.005;
        assert!(
            (*n as f64) <= steps + 1.0 && (*n as f64) > steps - 4.0,
            "{n} states for {steps} steps"
        );
    }
    assert!(
        by_length > fixed + 0.005,
        "by length {by_length} vs fixed {fixed}"
    );
}

#[test]
fn a_stream_that_starts_mid_task_is_joined_where_the_tool_is() {
    // A recogniser restarted during a run sees its first position in the middle of the
    // task. With the place cue it names the sub-task the tool is in at once (not the
    // prior's first one) and follows from there; at the task's start the prior holds.
    let task = TaskDescription::builtin("planar").unwrap();
    let order: Vec<usize> = (0..task.states.len()).collect();
    let train = common::dataset(&common::task_csv(&task, &order, 3, 0.001, 0.15, 41));
    let test = common::dataset(&common::task_csv(&task, &order, 1, 0.001, 0.15, 42));
    let loop_options = recognizer::train::TrainOptions {
        preset: recognizer::train::PresetChoice::Loop,
        ..Default::default()
    };
    let cfg = loop_options.resolve(&train).unwrap().config;
    assert!(
        cfg.task.place.is_some(),
        "the loop's model has the place cue"
    );
    let model = pipeline::train(&train, &cfg, |_| {}).unwrap();
    let c = model.bank.front.channels;
    let run = &test.sequences[0];
    let states = run.states.as_ref().unwrap();
    // The estimate at the stream's first sample, and the accuracy over its next 400
    // samples (40 cm of path) once symbols come.
    let follow = |from: usize| -> (Option<usize>, usize, f64) {
        let mut online = OnlineLhmm::new(&model);
        let mut first = None;
        let (mut right, mut judged) = (0usize, 0usize);
        for (t, sample) in run.samples.chunks_exact(c).enumerate().skip(from) {
            online.push_sample(sample);
            let est = online.estimate();
            if t == from {
                first = est.state;
            }
            if est.symbols > 0 && t < from + 400 {
                judged += 1;
                right += usize::from(est.state == Some(states[t]));
            }
        }
        (first, judged, right as f64 / judged.max(1) as f64)
    };
    // From the start: the prior, the first sub-task.
    let (first, _, from_start) = follow(0);
    assert_eq!(first, Some(0));
    // From the middle of S4 (planar's second l2, the same gesteme as S2).
    let s4 = states.iter().position(|&q| q == 3).unwrap();
    let s4_end = states.iter().rposition(|&q| q == 3).unwrap();
    let mid = (s4 + s4_end) / 2;
    let (first, judged, joined) = follow(mid);
    assert_eq!(first, Some(3), "joined where the tool is");
    assert!(judged > 100);
    eprintln!("accuracy from the start {from_start:.3}; from S4's middle, joined {joined:.3}");
    assert!(joined > 0.9, "joined mid-task: {joined}");
}
