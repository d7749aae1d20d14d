//! The scripted operator against an admittance tool (v = c·F): paths, deviations, pauses,
//! repetition, refusals.

use super::*;

/// A tool that follows the hand force like an admittance-controlled arm: v = c·F.
fn run(op: &mut ScriptedOperator, seconds: f64) -> Vec<(Vector3<f64>, HandTruth)> {
    run_with(op, seconds, Vector3::new(1.0, 1.0, 1.0))
}

/// The same with the compliance scaled per base axis (a crude fixed fixture).
fn run_with(
    op: &mut ScriptedOperator,
    seconds: f64,
    axes: Vector3<f64>,
) -> Vec<(Vector3<f64>, HandTruth)> {
    let dt = 0.001;
    let c = 0.01; // m/s per N
    let mut p = Vector3::from(op.path().point_at(0.0));
    let mut v = Vector3::zeros();
    let mut out = Vec::new();
    for k in 0..(seconds / dt) as usize {
        let truth = op.update(k as f64 * dt, &p, &v);
        v = truth.force.component_mul(&axes) * c;
        p += v * dt;
        out.push((p, truth));
    }
    out
}

/// The planar task once, with a detour `dx` along base x from 20 % to 80 % of S1.
fn detour_in_s1(task: &TaskDescription, dx: f64) -> Script {
    let deviation = Deviation {
        leave_at: 0.2,
        return_at: 0.8,
        offset: [dx, 0.0, 0.0],
    };
    Script {
        repeat: false,
        ..Script::trained(task).with_deviation(0, deviation)
    }
}

type Trace = Vec<(Vector3<f64>, HandTruth)>;

/// The scripted hand on the planar task with a detour `dx` in S1 ([`detour_in_s1`]),
/// pulling a tool whose compliance is scaled per axis by `axes` for `seconds`: the
/// operator and its trace.
fn s1_detour_run(
    dx: f64,
    seed: u64,
    seconds: f64,
    axes: Vector3<f64>,
) -> (ScriptedOperator, Trace) {
    let task = TaskDescription::builtin("planar").unwrap();
    let mut op = ScriptedOperator::new(
        &task,
        &detour_in_s1(&task, dx),
        OperatorParams::with_step(0.01, 0.05),
        HandParams::default(),
        seed,
    )
    .unwrap();
    let trace = run_with(&mut op, seconds, axes);
    (op, trace)
}

/// The deviating samples of a trace and the index of the last one.
fn deviating(trace: &Trace) -> (Vec<&(Vector3<f64>, HandTruth)>, usize) {
    let dev: Vec<_> = trace
        .iter()
        .filter(|(_, t)| t.phase == Phase::Deviating)
        .collect();
    let last = trace
        .iter()
        .rposition(|(_, t)| t.phase == Phase::Deviating)
        .unwrap_or(0);
    (dev, last)
}

#[test]
fn a_held_back_tool_is_pushed_harder_round_the_same_detour() {
    // S1 runs along +y; the detour goes 3 cm towards −x. One tool moves freely, the
    // other gives 10× less across the line (a hard fixture along S1).
    let task = TaskDescription::builtin("planar").unwrap();
    let start_x = task.path(&[0]).unwrap().point_at(0.0)[0];
    let episode = |axes: Vector3<f64>| {
        let (_, trace) = s1_detour_run(-0.03, 3, 40.0, axes);
        let (dev, last) = deviating(&trace);
        assert!(!dev.is_empty());
        let force = dev.iter().map(|(_, t)| t.force.norm()).sum::<f64>() / dev.len() as f64;
        let out = dev.iter().map(|(p, _)| start_x - p.x).fold(0.0, f64::max);
        // The episode ends and the operator goes on to S2.
        assert!(trace[last..].iter().any(|(_, t)| t.sub_task == 1));
        (force, out)
    };
    let (free_force, free_out) = episode(Vector3::new(1.0, 1.0, 1.0));
    let (held_force, held_out) = episode(Vector3::new(0.1, 1.0, 0.1));
    // Both go round the whole detour (to within the corner tolerance) …
    for out in [free_out, held_out] {
        assert!(out > 0.03 - CORNER_TOLERANCE - 0.002, "{out}");
    }
    // … and the held-back tool needs far more force.
    assert!(
        held_force > 2.0 * free_force,
        "{held_force} vs {free_force}"
    );
    assert!(free_force < 5.0, "{free_force}");
}

fn distance_to_path(path: &TaskPath, p: &Vector3<f64>) -> f64 {
    let n = 2000;
    (0..=n)
        .map(|i| (Vector3::from(path.point_at(path.length() * i as f64 / n as f64)) - p).norm())
        .fold(f64::INFINITY, f64::min)
}

#[test]
fn an_admittance_tool_pulled_by_the_hand_performs_the_task_in_order() {
    let task = TaskDescription::builtin("five_state").unwrap();
    let script = Script {
        repeat: false,
        ..Script::trained(&task)
    };
    let params = OperatorParams::with_step(0.01, 0.1);
    let mut op = ScriptedOperator::new(&task, &script, params, HandParams::default(), 2).unwrap();
    let trace = run(&mut op, 40.0);
    assert_eq!(op.phase(), Phase::Done, "the script ends");
    let mut states = vec![];
    for (k, (p, t)) in trace.iter().enumerate() {
        if t.phase == Phase::Following {
            if k % 25 == 0 {
                assert!(distance_to_path(op.path(), p) < 0.02, "{p}");
            }
            if states.last() != Some(&t.sub_task) {
                states.push(t.sub_task);
            }
            assert!(t.force.norm() <= 40.0 + 1e-9);
        }
    }
    assert_eq!(states, vec![0, 1, 2, 3, 4]);
    let end = Vector3::from(op.path().point_at(op.path().length()));
    assert!((trace.last().unwrap().0 - end).norm() < 0.03);
}

#[test]
fn a_deviation_leaves_the_path_by_its_offset_and_returns() {
    let (op, trace) = s1_detour_run(-0.05, 1, 45.0, Vector3::new(1.0, 1.0, 1.0));
    let (dev, last_dev) = deviating(&trace);
    assert!(!dev.is_empty());
    assert!(dev.iter().all(|(_, t)| t.sub_task == 0));
    let farthest = dev
        .iter()
        .step_by(10)
        .map(|(p, _)| distance_to_path(op.path(), p))
        .fold(0.0, f64::max);
    assert!(farthest > 0.035 && farthest < 0.07, "{farthest}");
    // After the episode the operator follows again, through the rest of the task.
    let after: Vec<_> = trace[last_dev..]
        .iter()
        .filter(|(_, t)| t.phase == Phase::Following)
        .collect();
    assert!(after.iter().any(|(_, t)| t.sub_task == 5));
    // The way back belongs to the episode: the truth says Following again only once
    // the tool is back within the tolerance of the path.
    let back = &trace[last_dev + 1].0;
    assert!(
        distance_to_path(op.path(), back) <= REJOIN_TOLERANCE + 1e-3,
        "{}",
        distance_to_path(op.path(), back)
    );
}

#[test]
fn a_repeating_script_returns_to_the_start_and_goes_again() {
    let task = TaskDescription::builtin("five_state").unwrap();
    let order = task.parse_order("S1,S2").unwrap();
    let mut op = ScriptedOperator::new(
        &task,
        &Script::in_order(&order),
        OperatorParams::with_step(0.01, 0.1),
        HandParams::default(),
        3,
    )
    .unwrap();
    let trace = run(&mut op, 30.0);
    let phases: Vec<Phase> = trace.iter().map(|(_, t)| t.phase).collect();
    let first_return = phases.iter().position(|p| *p == Phase::Returning).unwrap();
    let again = first_return
        + trace[first_return..]
            .iter()
            .position(|(_, t)| t.phase == Phase::Following && t.sub_task == 0)
            .expect("goes again");
    // The next pass starts at the start, not ξ short of it (where the rule's walk ends).
    let start = Vector3::from(op.path().point_at(0.0));
    let off = (trace[again].0 - start).norm();
    assert!(off <= CORNER_TOLERANCE + 1e-3, "{off}");
    assert!(trace
        .iter()
        .all(|(_, t)| t.phase != Phase::Returning || t.sub_task == -1));
}

#[test]
fn in_a_pause_the_hand_lets_go_and_the_sub_task_stays() {
    let task = TaskDescription::builtin("planar").unwrap();
    let hand = HandParams {
        pause_every: 4.0,
        ..HandParams::default()
    };
    let params = OperatorParams::with_step(0.01, 0.1);
    let mut op = ScriptedOperator::new(&task, &Script::trained(&task), params, hand, 3).unwrap();
    let trace = run(&mut op, 12.0);
    // Seconds 3–4, 7–8, 11–12 are pauses: the spring rests at the tool (only the
    // damping pushes, against the motion), so the tool slows down; the truth goes on.
    for (k, (_, t)) in trace.iter().enumerate() {
        let time = k as f64 * 0.001;
        if time.rem_euclid(4.0) >= 3.0 && time.rem_euclid(4.0) < 3.999 {
            assert!(t.force.norm() < 1.0, "{time}: {}", t.force.norm());
            assert!(t.sub_task >= 0 && t.phase == Phase::Following);
        }
    }
    let speed = |k: usize| (trace[k + 1].0 - trace[k].0).norm() / 0.001;
    assert!(
        speed(3900) < 0.1 * speed(2900),
        "{} vs {}",
        speed(3900),
        speed(2900)
    );
    // After a pause it pushes on.
    assert!(speed(5500) > 0.5 * speed(2900));
    let bad = HandParams {
        pause_every: 1.0,
        ..HandParams::default()
    };
    assert!(ScriptedOperator::new(&task, &Script::trained(&task), params, bad, 0).is_err());
}

#[test]
fn a_tool_away_from_the_start_is_brought_there_first_without_a_sub_task() {
    let task = TaskDescription::builtin("five_state").unwrap();
    let script = Script {
        repeat: false,
        ..Script::trained(&task)
    };
    let mut op = ScriptedOperator::new(
        &task,
        &script,
        OperatorParams::with_step(0.01, 0.1),
        HandParams::default(),
        5,
    )
    .unwrap();
    let start = Vector3::from(op.path().point_at(0.0));
    let dt = 0.001;
    let mut p = start + Vector3::new(0.05, 0.05, 0.1);
    let mut v = Vector3::zeros();
    let mut first_following = None;
    for k in 0..20_000 {
        let t = op.update(k as f64 * dt, &p, &v);
        if t.phase == Phase::Following {
            first_following.get_or_insert((k, p));
            assert!(t.sub_task >= 0);
        } else if first_following.is_none() {
            assert_eq!((t.phase, t.sub_task, t.gesteme), (Phase::Returning, -1, -1));
        }
        v = t.force * 0.01;
        p += v * dt;
    }
    let (_, at) = first_following.expect("reaches the start");
    assert!(
        (at - start).norm() <= CORNER_TOLERANCE + 1e-3,
        "{}",
        (at - start).norm()
    );
}

#[test]
fn a_sideways_deviation_is_square_to_its_sub_task_on_any_task() {
    // planar's S2 runs along +x: 3 cm to its left is +y (the demo's old offset).
    let planar = TaskDescription::builtin("planar").unwrap();
    let script = Script::trained(&planar);
    let d = Deviation::sideways(&planar, &script, 1, 0.3, 0.8, 0.03).unwrap();
    assert!((Vector3::from(d.offset) - Vector3::new(0.0, 0.03, 0.0)).norm() < 1e-12);
    assert_eq!((d.leave_at, d.return_at), (0.3, 0.8));
    // A task written for the test: up, then right. Left of "up" is −x, right of it +x;
    // left of "right" is +y.
    let json = r#"{"version": 1, "name": "ell", "origin": [-0.5, -0.1, 0.15],
      "gestemes": [
        {"name": "up", "shape": {"line": {"start": [0, 0, 0], "end": [0, 0.08, 0]}}},
        {"name": "right", "shape": {"line": {"start": [0, 0, 0], "end": [0.08, 0, 0]}}}],
      "states": [{"name": "A", "gesteme": "up"}, {"name": "B", "gesteme": "right"}]}"#;
    let ell = TaskDescription::from_json_str(json, "test").unwrap();
    let script = Script::trained(&ell);
    let off = |entry, side| {
        Vector3::from(
            Deviation::sideways(&ell, &script, entry, 0.3, 0.8, side)
                .unwrap()
                .offset,
        )
    };
    assert!((off(0, 0.03) - Vector3::new(-0.03, 0.0, 0.0)).norm() < 1e-12);
    assert!((off(0, -0.02) - Vector3::new(0.02, 0.0, 0.0)).norm() < 1e-12);
    assert!((off(1, 0.03) - Vector3::new(0.0, 0.03, 0.0)).norm() < 1e-12);
    // An arc: square to the chord between the leave and rejoin points.
    let d = Deviation::sideways(&planar, &Script::trained(&planar), 2, 0.25, 0.75, 0.03).unwrap();
    let path = planar.trained_path();
    let seg = path.segments()[2];
    let at = |f: f64| Vector3::from(path.point_at(seg.s_start + f * seg.primitive.length()));
    let chord = at(0.75) - at(0.25);
    assert!(Vector3::from(d.offset).dot(&chord).abs() < 1e-12);
    assert!((Vector3::from(d.offset).norm() - 0.03).abs() < 1e-12);
    // Refused: no such entry, a zero or non-finite side, a chord straight up.
    assert!(Deviation::sideways(&ell, &script, 2, 0.3, 0.8, 0.03).is_err());
    assert!(Deviation::sideways(&ell, &script, 0, 0.3, 0.8, 0.0).is_err());
    assert!(Deviation::sideways(&ell, &script, 0, 0.3, 0.8, f64::NAN).is_err());
    let json = r#"{"version": 1, "name": "lift", "origin": [-0.5, -0.1, 0.15],
      "gestemes": [{"name": "lift", "shape": {"line": {"start": [0, 0, 0], "end": [0, 0, 0.05]}}}],
      "states": [{"name": "A", "gesteme": "lift"}]}"#;
    let lift = TaskDescription::from_json_str(json, "test").unwrap();
    let err = Deviation::sideways(&lift, &Script::trained(&lift), 0, 0.3, 0.8, 0.03)
        .unwrap_err()
        .to_string();
    assert!(err.contains("no left"), "{err}");
}

#[test]
fn bad_scripts_are_refused() {
    let task = TaskDescription::builtin("planar").unwrap();
    let p = OperatorParams::with_step(0.01, 0.1);
    let h = HandParams::default();
    assert!(ScriptedOperator::new(&task, &Script::in_order(&[9]), p, h, 0).is_err());
    assert!(ScriptedOperator::new(&task, &Script::in_order(&[]), p, h, 0).is_err());
    let bad = Script::trained(&task).with_deviation(
        1,
        Deviation {
            leave_at: 0.5,
            return_at: 0.4,
            offset: [0.0, 0.0, 0.05],
        },
    );
    assert!(ScriptedOperator::new(&task, &bad, p, h, 0).is_err());
    let hand = HandParams {
        stiffness: f64::NAN,
        ..h
    };
    assert!(ScriptedOperator::new(&task, &Script::trained(&task), p, hand, 0).is_err());
}
