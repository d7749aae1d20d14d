//! The control law through the public per-tick API: c_τ = 0, 1 and in between; guidance
//! back to the path; sub-task switches without jumps; the adaptive fade with intent age.

mod common;

use common::*;
use controller::fixture::{Fixture, FixtureGeometry};
use controller::{AssistMode, CommandMode, Controller, ControllerConfig, Intent};
use nalgebra::{Vector3, Vector6};
use proptest::prelude::*;
use shm_types::arm::ArmDescription;
use shm_types::task::TaskDescription;

/// A frame at the tool: u along the path, n1, n2 across it.
fn frame() -> (Vector3<f64>, Vector3<f64>, Vector3<f64>) {
    let u = Vector3::new(0.2, 1.0, 0.1).normalize();
    let n1 = u.cross(&Vector3::z()).normalize();
    let n2 = u.cross(&n1);
    (u, n1, n2)
}

fn config(mode: AssistMode, c_tau: f64) -> ControllerConfig {
    let mut c = ControllerConfig::with_mode(mode);
    c.fixture.hard_c_tau = c_tau;
    c.admittance.force_deadband = 0.0;
    c.admittance.torque_deadband = 0.0;
    c
}

/// A line path through the tool along u (the tool 0.1 m after its start).
fn line_through(tool: Vector3<f64>, u: Vector3<f64>) -> TaskDescription {
    task_at(tool - u * 0.1, &line(1, [u.x, u.y, u.z], 0.5), None)
}

/// The linear twist after the wrench filter has settled, with the arm held still.
fn settled_twist(controller: &mut Controller, sim: &mut Sim, f: Vector3<f64>) -> Vector6<f64> {
    for _ in 0..1500 {
        let input = sim.input(force(f), None);
        let command = *controller.tick(&input);
        assert_eq!(command.mode, CommandMode::Velocity);
        sim.time += DT;
    }
    let twist = controller.report().twist;
    // The joints realise the twist: the pose is well conditioned, so DLS is exact.
    let qdot = Vector6::from_row_slice(&controller.command().joint_velocities);
    let realised = jacobian(&sim.arm, &sim.q) * qdot;
    assert!(controller.report().ik.unwrap().velocity_scale == 1.0);
    assert!(
        (realised - twist).norm() < 1e-9,
        "J·q̇ {realised} vs twist {twist}"
    );
    twist
}

#[test]
fn c_tau_zero_removes_orthogonal_motion_one_is_plain_admittance_between_scales() {
    let arm = ArmDescription::powercube();
    let q = well_conditioned(&arm);
    let (u, n1, n2) = frame();
    let task = line_through(tool(&arm, &q), u);
    let f = u * 2.0 + n1 * 3.0 - n2 * 1.5;
    let c = config(AssistMode::Hard, 0.0)
        .admittance
        .translational_compliance;
    for c_tau in [0.0, 0.25, 0.6, 1.0] {
        let mut controller = Controller::new(config(AssistMode::Hard, c_tau), arm, &task).unwrap();
        let mut sim = Sim::new(arm, q);
        let v = settled_twist(&mut controller, &mut sim, f)
            .fixed_rows::<3>(0)
            .into_owned();
        let along = v.dot(&u);
        let across = v - u * along;
        assert!(
            (along - c * f.dot(&u)).abs() < 1e-12,
            "c_τ {c_tau}: along {along}"
        );
        let expected_across = (f - u * f.dot(&u)) * (c * c_tau);
        assert!(
            (across - expected_across).norm() < 1e-12,
            "c_τ {c_tau}: across {across} vs {expected_across}"
        );
        if c_tau == 0.0 {
            assert!(
                across.norm() < 1e-14,
                "hard fixture leaks {}",
                across.norm()
            );
        }
        if c_tau == 1.0 {
            assert!((v - f * c).norm() < 1e-14, "plain admittance");
        }
    }
    // `off` is plain admittance whatever the path.
    let mut controller = Controller::new(config(AssistMode::Off, 0.0), arm, &task).unwrap();
    let mut sim = Sim::new(arm, q);
    let v = settled_twist(&mut controller, &mut sim, f)
        .fixed_rows::<3>(0)
        .into_owned();
    assert!((v - f * c).norm() < 1e-14);
}

proptest! {
    /// At any point of a line or an arc, with the tool on the primitive, the fixture's
    /// velocity is c·(f_t + c_τ·f_⊥).
    #[test]
    fn fixture_splits_any_force_by_c_tau(
        c_tau in 0.0f64..=1.0,
        fx in -20.0f64..20.0, fy in -20.0f64..20.0, fz in -20.0f64..20.0,
        state in 0usize..6,
        at in 0.05f64..0.95,
    ) {
        let task = TaskDescription::builtin("object3d").unwrap();
        let path = task.trained_path();
        let segment = path.segments()[state];
        let s = at * segment.primitive.length();
        let p = segment.primitive.point_at(s);
        let t = segment.primitive.tangent_at(s);
        let (tool, t) = (Vector3::new(p[0], p[1], p[2]), Vector3::new(t[0], t[1], t[2]));
        let mut config = config(AssistMode::Hard, c_tau).fixture;
        config.mode = AssistMode::Hard;
        let mut fixture = Fixture::new(config, FixtureGeometry::new(&path, config.polyline_step));
        let f = Vector3::new(fx, fy, fz);
        let out = fixture.update(&tool, &f, 0.01, None, DT);
        prop_assert_eq!(out.state, Some(state));
        let expected = (t * f.dot(&t) + (f - t * f.dot(&t)) * c_tau) * 0.01;
        prop_assert!((out.velocity - expected).norm() < 1e-9 * (1.0 + f.norm()),
            "{} vs {}", out.velocity, expected);
    }
}

#[test]
fn guidance_brings_the_tool_back_to_the_path() {
    let arm = ArmDescription::powercube();
    let q = well_conditioned(&arm);
    let (u, n1, _) = frame();
    // The path runs 1 cm beside the tool.
    let task = line_through(tool(&arm, &q) + n1 * 0.01, u);
    let line_start = tool(&arm, &q) + n1 * 0.01 - u * 0.1;
    let distance = |p: Vector3<f64>| {
        let d = p - line_start;
        (d - u * d.dot(&u)).norm()
    };
    let run = |mode: AssistMode| {
        let mut controller = Controller::new(config(mode, 0.0), arm, &task).unwrap();
        let mut sim = Sim::new(arm, q);
        let mut distances = Vec::new();
        // The operator pushes along the path only, 8 N, for 2.5 s.
        for _ in 0..2500 {
            sim.step(&mut controller, force(u * 8.0), None);
            distances.push(distance(sim.tool()));
        }
        (distances, sim.tool())
    };
    let (hard, end) = run(AssistMode::Hard);
    assert!((distance(tool(&arm, &q)) - 0.01).abs() < 1e-12);
    assert!(
        *hard.last().unwrap() < 5e-4,
        "still {} m off the path",
        hard.last().unwrap()
    );
    // It approaches without overshoot.
    assert!(hard.windows(2).all(|w| w[1] <= w[0] + 1e-7));
    assert!(
        (end - tool(&arm, &q)).dot(&u) > 0.05,
        "the tool moved along the path"
    );
    // Without the fixture the tool stays beside the path.
    let (off, _) = run(AssistMode::Off);
    assert!(
        (off.last().unwrap() - 0.01).abs() < 5e-4,
        "{}",
        off.last().unwrap()
    );
}

/// Two states meeting at the tool at a right angle.
fn corner_task(
    arm: &ArmDescription,
    q: &[f64; 6],
) -> (TaskDescription, Vector3<f64>, Vector3<f64>) {
    let (u, n1, _) = frame();
    let p = tool(arm, q);
    let gestemes = format!(
        "{}, {}",
        line(1, [u.x, u.y, u.z], 0.1),
        line(2, [n1.x, n1.y, n1.z], 0.1)
    );
    (task_at(p - u * 0.1, &gestemes, None), u, n1)
}

/// The largest tick-to-tick change of the linear twist over a run in which the intent
/// switches between the two states at the given ticks; the arm is held still.
fn largest_step(switch_time: f64, switches: &[(usize, usize)]) -> (f64, f64, Vector3<f64>) {
    let arm = ArmDescription::powercube();
    let q = well_conditioned(&arm);
    let (task, u, n1) = corner_task(&arm, &q);
    let mut c = config(AssistMode::Adaptive, 0.0);
    c.fixture.switch_time = switch_time;
    let mut controller = Controller::new(c, arm, &task).unwrap();
    let mut sim = Sim::new(arm, q);
    let f = (u + n1) * 4.0;
    let mut state = 0;
    let mut last: Option<Vector3<f64>> = None;
    let mut largest = 0.0f64;
    let mut largest_joint = 0.0f64;
    let mut last_qdot = [0.0; 6];
    for tick in 0..800 {
        if let Some(&(_, s)) = switches.iter().find(|(t, _)| *t == tick) {
            state = s;
        }
        let input = sim.input(force(f), Some(Intent::certain(state, 2, sim.time)));
        let command = *controller.tick(&input);
        sim.time += DT;
        let v = controller.report().twist.fixed_rows::<3>(0).into_owned();
        // Skip the filter's rise at the start: switches come after it has settled.
        if tick > 400 {
            largest = largest.max((v - last.unwrap()).norm());
            let dq = command
                .joint_velocities
                .iter()
                .zip(last_qdot)
                .map(|(a, b)| (a - b).abs())
                .fold(0.0, f64::max);
            largest_joint = largest_joint.max(dq);
        }
        last = Some(v);
        last_qdot = command.joint_velocities;
    }
    (largest, largest_joint, last.unwrap())
}

#[test]
fn switching_sub_tasks_does_not_make_the_command_jump() {
    let c = config(AssistMode::Adaptive, 0.0);
    // Without a switch the settled command does not change at all.
    let (steady, _, _) = largest_step(0.1, &[]);
    assert!(steady < 1e-9, "{steady}");
    // An instant switch jumps: the reference the blend is measured against.
    let (instant, instant_joint, end_instant) = largest_step(0.0, &[(500, 1)]);
    let (blended, blended_joint, end_blended) = largest_step(c.fixture.switch_time, &[(500, 1)]);
    assert!(
        instant > 0.01,
        "an instant switch should jump, changed only {instant} m/s"
    );
    assert!(
        blended < instant / 30.0,
        "blended step {blended} vs instant {instant}"
    );
    assert!(blended_joint < instant_joint / 30.0);
    // Both end on the same command: the second state's fixture.
    assert!((end_instant - end_blended).norm() < 1e-9);
    // Switching back in the middle of a blend, and on again while blending: still smooth.
    let (back_and_forth, _, _) =
        largest_step(c.fixture.switch_time, &[(500, 1), (540, 0), (560, 1)]);
    assert!(back_and_forth < instant / 30.0, "{back_and_forth}");
}

#[test]
fn adaptive_fixture_follows_probability_and_fades_with_intent_age() {
    let arm = ArmDescription::powercube();
    let q = well_conditioned(&arm);
    let (u, n1, _) = frame();
    let task = line_through(tool(&arm, &q), u);
    let c = config(AssistMode::Adaptive, 0.0);
    let fc = c.fixture;

    // Probability → c_τ, fresh intents, after settling. The operator pushes mostly along
    // the line (a push straight across it would be a deviation, which softens the fixture).
    let c_tau_for = |p: f64| {
        let mut controller = Controller::new(c, arm, &task).unwrap();
        let mut sim = Sim::new(arm, q);
        for _ in 0..50 {
            let mut intent = Intent::certain(0, 1, sim.time);
            intent.probabilities[0] = p;
            let input = sim.input(force(u * 5.0 + n1 * 1.0), Some(intent));
            controller.tick(&input);
            sim.time += DT;
        }
        controller.report().fixture.c_tau
    };
    let sure = c_tau_for(1.0);
    let middle = c_tau_for((fc.p_sure + fc.p_unsure) / 2.0);
    let unsure = c_tau_for(0.2);
    assert!((sure - fc.c_tau_sure).abs() < 1e-12, "{sure}");
    assert!((unsure - fc.c_tau_unsure).abs() < 1e-12, "{unsure}");
    assert!((middle - (fc.c_tau_sure + fc.c_tau_unsure) / 2.0).abs() < 1e-12);

    // One intent, then none: c_τ stays stiff to fade_start_age, reaches 1 by fade_end_age.
    let mut controller = Controller::new(c, arm, &task).unwrap();
    let mut sim = Sim::new(arm, q);
    let intent = Intent::certain(0, 1, 0.0);
    let mut by_age = Vec::new();
    for _ in 0..20 {
        let input = sim.input(force(u * 5.0 + n1 * 1.0), Some(intent));
        controller.tick(&input);
        by_age.push((sim.time, controller.report().fixture.c_tau));
        sim.time += DT;
    }
    for &(age, c_tau) in &by_age {
        if age <= fc.fade_start_age + 1e-12 {
            assert!((c_tau - fc.c_tau_sure).abs() < 1e-12, "age {age}: {c_tau}");
        }
        if age >= fc.fade_end_age - 1e-12 {
            assert_eq!(c_tau, 1.0, "age {age}");
        }
    }
    assert!(
        by_age.windows(2).all(|w| w[1].1 >= w[0].1),
        "fade is monotone: {by_age:?}"
    );
    // In between it follows the documented linear fade exactly.
    let mut inside = 0;
    for &(age, c_tau) in &by_age {
        let expected = 1.0 - controller::fixture::age_gain(&fc, age) * (1.0 - fc.c_tau_sure);
        assert!(
            (c_tau - expected).abs() < 1e-9,
            "age {age}: {c_tau} vs {expected}"
        );
        if age > fc.fade_start_age && age < fc.fade_end_age {
            assert!(c_tau > fc.c_tau_sure && c_tau < 1.0);
            inside += 1;
        }
    }
    assert!(inside >= 3, "the fade was sampled inside: {by_age:?}");

    // No intent ever: off.
    let mut controller = Controller::new(c, arm, &task).unwrap();
    let mut sim = Sim::new(arm, q);
    sim.step(&mut controller, force(u * 5.0 + n1 * 1.0), None);
    assert_eq!(controller.report().fixture.c_tau, 1.0);
}

#[test]
fn hard_fixture_takes_the_corner_onto_the_next_segment_without_a_jump() {
    let arm = ArmDescription::powercube();
    let q = well_conditioned(&arm);
    let (u, n1, _) = frame();
    let p = tool(&arm, &q);
    // S1 runs along u to 3 cm ahead of the tool, S2 turns along n1 from there.
    let gestemes = format!(
        "{}, {}",
        line(1, [u.x, u.y, u.z], 0.13),
        line(2, [n1.x, n1.y, n1.z], 0.1)
    );
    let task = task_at(p - u * 0.1, &gestemes, None);
    let corner = p + u * 0.03;
    let mut controller = Controller::new(config(AssistMode::Hard, 0.1), arm, &task).unwrap();
    let mut sim = Sim::new(arm, q);
    // The operator pushes along the path: first along u, then turning to n1 (smoothly,
    // over 0.2 s, once the tool is near the corner).
    let mut last: Option<Vector3<f64>> = None;
    let mut largest = 0.0f64;
    let mut turned_at = None;
    let mut switched_at = None;
    // 1.4 s: far enough along S2 while the arm stays clear of the singularity it heads
    // for along n1 (near it the damping costs tracking accuracy, by design).
    let off_s2 = |p: Vector3<f64>| {
        let d = p - corner;
        (d - n1 * d.dot(&n1)).norm()
    };
    let mut worst_on_s2 = 0.0f64;
    for tick in 0..1400 {
        let reached = (sim.tool() - corner).dot(&u) > -0.002;
        if reached && turned_at.is_none() {
            turned_at = Some(tick);
        }
        let a = turned_at.map_or(0.0, |t| ((tick - t) as f64 / 200.0).min(1.0));
        let f = (u * (1.0 - a) + n1 * a) * 6.0;
        sim.step(&mut controller, force(f), None);
        if controller.report().fixture.state == Some(1) {
            switched_at.get_or_insert(tick);
            worst_on_s2 = worst_on_s2.max(off_s2(sim.tool()));
        }
        let v = controller.report().twist.fixed_rows::<3>(0).into_owned();
        if tick > 200 {
            largest = largest.max((v - last.unwrap()).norm());
        }
        last = Some(v);
    }
    assert!(turned_at.is_some(), "the tool never reached the corner");
    assert!(switched_at.is_some(), "the fixture never moved on to S2");
    // The corner is cut by a few millimetres (the push turns late); then the fixture pulls
    // the tool onto S2 and along it past the corner.
    let end = off_s2(sim.tool());
    assert!(worst_on_s2 < 5e-3, "cut the corner by {worst_on_s2} m");
    assert!(
        end < 0.5 * worst_on_s2,
        "{end} m off S2 at the end, {worst_on_s2} at worst"
    );
    assert!((sim.tool() - corner).dot(&n1) > 0.02);
    // No jump: the largest tick-to-tick change stays far below the speed (≈ 0.06 m/s).
    assert!(largest < 2e-3, "largest step {largest} m/s");
}

#[test]
fn at_100_hz_the_adaptive_fixture_acts_on_intents_one_period_old() {
    // At 100 Hz each intent the controller uses is one 10 ms period old. With the fade in
    // seconds only (3 → 8 ms, the old rule) the adaptive fixture was off on every tick,
    // and `--assist adaptive` equalled `--assist off`; resolved for the period it is
    // fully on, and it still fades after the intents stop (from 3 to 8 periods).
    let arm = ArmDescription::powercube();
    let q = well_conditioned(&arm);
    let (u, n1, _) = frame();
    let task = line_through(tool(&arm, &q), u);
    let period = 0.01;
    let run = |c: ControllerConfig, resolve: bool, intents_until: f64| {
        let mut controller = Controller::new(c, arm, &task).unwrap();
        if resolve {
            controller.set_period(period).unwrap();
        }
        let mut sim = Sim::new(arm, q);
        let mut last_intent = None;
        let mut c_tau = Vec::new();
        for tick in 0..40 {
            let input = sim.input(force(u * 5.0 + n1 * 1.0), last_intent);
            controller.tick(&input);
            c_tau.push((sim.time, controller.report().fixture.c_tau));
            // The recogniser answers this state; the next tick uses it (lockstep).
            if sim.time < intents_until {
                last_intent = Some(Intent::certain(0, 1, sim.time));
            }
            sim.time = (tick + 1) as f64 * period;
        }
        c_tau
    };
    let adaptive = config(AssistMode::Adaptive, 0.0);
    let mut seconds_only = adaptive;
    seconds_only.fixture.fade_start_periods = 0.0;
    seconds_only.fixture.fade_end_periods = 0.0;
    let old = run(seconds_only, false, f64::INFINITY);
    assert!(
        old.iter().all(|&(_, c)| c == 1.0),
        "the seconds-only fade is off at 100 Hz: {old:?}"
    );
    // The same configuration is refused at this period, with the reason.
    let mut refused = Controller::new(seconds_only, arm, &task).unwrap();
    let err = refused.set_period(period).unwrap_err();
    assert!(err.to_string().contains("100 Hz"), "{err}");

    let fc = adaptive.fixture;
    let on = run(adaptive, true, f64::INFINITY);
    // The stiffness ramps at c_tau_rate per second from 1, then holds at c_tau_sure.
    let settled = &on[20..];
    assert!(
        settled
            .iter()
            .all(|&(_, c)| (c - fc.c_tau_sure).abs() < 1e-12),
        "fully on with fresh intents: {settled:?}"
    );
    // The intents stop at 0.2 s: full effect while the last one is ≤ 3 periods old, gone
    // from 8 periods.
    let faded = run(adaptive, true, 0.2);
    let last_intent = 0.2 - 1e-9;
    let last_intent = (last_intent / period).floor() * period;
    for &(t, c) in &faded[20..] {
        let age = t - last_intent;
        if age <= 3.0 * period + 1e-9 {
            assert!((c - fc.c_tau_sure).abs() < 1e-12, "age {age}: {c}");
        } else if age >= 8.0 * period - 1e-9 {
            assert_eq!(c, 1.0, "age {age}");
        } else {
            assert!(c > fc.c_tau_sure && c < 1.0, "age {age}: {c}");
        }
    }
}
