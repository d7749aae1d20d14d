//! The whole law on the built-in tasks, in a kinematic closed loop: a scripted operator
//! follows the trained path with a spring-like pull towards a moving reference point and a
//! hand tremor across it; the recogniser is replaced by the ground-truth sub-task. The
//! fixture should cut the distance to the path, the keep-out keep the tool off the object,
//! and nothing should be rejected along the way.

mod common;

use common::*;
use controller::fixture::FixtureGeometry;
use controller::{AssistMode, CommandMode, Controller, ControllerConfig, Intent};
use nalgebra::Vector3;
use shm_types::arm::ArmDescription;
use shm_types::task::TaskDescription;

/// Joint positions with the tool at `target`, by damped Gauss–Newton on the position rows
/// of the Jacobian from `q0` (the orientation is left free, and the spare joints are
/// drawn towards the middle of their ranges).
fn reach(arm: &ArmDescription, q0: [f64; 6], target: Vector3<f64>) -> [f64; 6] {
    let mut q = q0;
    for iteration in 0..3000 {
        let e = target - tool(arm, &q);
        if e.norm() < 1e-10 && iteration >= 1500 {
            return q;
        }
        let j = jacobian(arm, &q).fixed_rows::<3>(0).into_owned();
        let inverse = (j * j.transpose() + nalgebra::Matrix3::identity() * 1e-4)
            .try_inverse()
            .unwrap();
        let pinv = j.transpose() * inverse;
        let middle = nalgebra::Vector6::from_fn(|i, _| {
            let joint = &arm.joints[i];
            ((joint.min_position + joint.max_position) / 2.0 - q[i]) * 0.02
        });
        let null = nalgebra::Matrix6::identity() - pinv * j;
        // Then polish without the pull, which the damped inverse does not fully hide.
        let pull = if iteration < 1500 {
            null * middle
        } else {
            nalgebra::Vector6::zeros()
        };
        let step = pinv * e.cap_magnitude(0.01) + pull;
        for (q, v) in q.iter_mut().zip(step.iter()) {
            *q += v;
        }
    }
    panic!("could not reach {target} from {q0:?}");
}

/// A built-in task moved so that the middle of its path's bounding box is at the tool of
/// a well-conditioned pose (the built-in placements belong to the plant's scene and may
/// change; the shapes are what this test is about), and a pose at the path's start.
fn placed(name: &str) -> (TaskDescription, [f64; 6]) {
    let arm = ArmDescription::powercube();
    let q = well_conditioned(&arm);
    let mut task = TaskDescription::builtin(name).unwrap();
    let path = task.trained_path();
    let (mut lo, mut hi) = (
        Vector3::repeat(f64::INFINITY),
        Vector3::repeat(f64::NEG_INFINITY),
    );
    for i in 0..=1000 {
        let p = Vector3::from(path.point_at(path.length() * i as f64 / 1000.0));
        lo = lo.inf(&p);
        hi = hi.sup(&p);
    }
    let offset = tool(&arm, &q) - (lo + hi) / 2.0;
    let shift = |p: [f64; 3]| [p[0] + offset.x, p[1] + offset.y, p[2] + offset.z];
    task.origin = shift(task.origin);
    if let Some(o) = task.obstacle.as_mut() {
        o.center = shift(o.center);
    }
    let task = TaskDescription::from_json_str(&task.to_json(), name).unwrap();
    let start = reach(&arm, q, Vector3::from(task.origin));
    for (v, joint) in start.iter().zip(&arm.joints) {
        assert!(
            *v > joint.min_position && *v < joint.max_position,
            "{start:?}"
        );
    }
    (task, start)
}

struct Run {
    rms: f64,
    max: f64,
    closest_to_object: f64,
    progress: f64,
    /// Mean operator force while the reference is held off the path, N.
    deviation_force: f64,
    /// Mean distance of the tool from the path then, m.
    deviation_distance: f64,
}

/// Where the operator's reference leaves the path (arc length, m) and how far (m): off to
/// the side by `DEVIATION` between 0.40 and 0.50 m, ramping over 2 cm at each end. During
/// it the scripted recogniser is unsure (p = 0.2), as the real one is for motions it has
/// not seen.
const DEVIATION: f64 = 0.03;
fn deviation(s: f64) -> f64 {
    let ramp = |x: f64| {
        let x = x.clamp(0.0, 1.0);
        x * x * (3.0 - 2.0 * x)
    };
    DEVIATION * ramp((s - 0.38) / 0.02) * ramp((0.52 - s) / 0.02)
}

fn run(task_name: &str, mode: AssistMode, deviate: bool) -> Run {
    let arm = ArmDescription::powercube();
    let (task, q0) = placed(task_name);
    let path = task.trained_path();
    let mut controller = Controller::new(ControllerConfig::with_mode(mode), arm, &task).unwrap();
    let geometry = FixtureGeometry::new(&path, 0.002);
    let mut sim = Sim::new(arm, q0);
    let speed = 0.04; // m/s along the path
    let ticks = (path.length() / speed / DT) as usize;
    let (mut sum_sq, mut count, mut max) = (0.0, 0, 0.0f64);
    let mut closest_to_object = f64::INFINITY;
    let (mut deviation_force, mut deviation_distance, mut deviation_ticks) = (0.0, 0.0, 0);
    for tick in 0..ticks {
        let t = tick as f64 * DT;
        let s_ref = speed * t;
        let r = path.point_at(s_ref);
        let offset = if deviate { deviation(s_ref) } else { 0.0 };
        let reference = if offset > 0.0 {
            // To the side, in the table's plane (the planar task is horizontal).
            let tangent = Vector3::from(path.tangent_at(s_ref));
            let side = tangent.cross(&Vector3::z()).normalize();
            Vector3::new(r[0], r[1], r[2]) + side * offset
        } else {
            Vector3::new(r[0], r[1], r[2])
        };
        // Pull towards the reference (stiff arm of a human, limited), plus tremor.
        let pull = (reference - sim.tool()) * 1000.0;
        let pull = if pull.norm() > 15.0 {
            pull * (15.0 / pull.norm())
        } else {
            pull
        };
        let tremor = Vector3::new(
            (t * 2.0 * std::f64::consts::PI * 0.7).sin(),
            (t * 2.0 * std::f64::consts::PI * 1.1 + 1.0).sin(),
            (t * 2.0 * std::f64::consts::PI * 0.9 + 2.0).sin(),
        ) * 4.0;
        let state = path.segments()[path.segment_index_at(s_ref)].state;
        let mut intent = Intent::certain(state, task.states.len(), sim.time);
        if offset > 0.002 {
            intent.probabilities[state] = 0.2;
        }
        let command = sim.step(&mut controller, force(pull + tremor), Some(intent));
        assert_eq!(
            command.mode,
            CommandMode::Velocity,
            "{task_name} {mode:?}: tick {tick} refused"
        );
        let distance = geometry.nearest(&sim.tool()).1.distance;
        if offset >= DEVIATION * 0.999 {
            deviation_force += pull.norm();
            deviation_distance += distance;
            deviation_ticks += 1;
        }
        if t > 0.5 && offset == 0.0 {
            sum_sq += distance * distance;
            count += 1;
            max = max.max(distance);
        }
        if let Some(o) = task.obstacle {
            let c = Vector3::new(o.center[0], o.center[1], o.center[2]);
            closest_to_object = closest_to_object.min((sim.tool() - c).norm() - o.radius);
        }
    }
    let end = path.point_at(path.length());
    let progress = 1.0 - (sim.tool() - Vector3::new(end[0], end[1], end[2])).norm() / path.length();
    Run {
        rms: (sum_sq / count as f64).sqrt(),
        max,
        closest_to_object,
        progress,
        deviation_force: deviation_force / deviation_ticks.max(1) as f64,
        deviation_distance: deviation_distance / deviation_ticks.max(1) as f64,
    }
}

#[test]
fn the_fixture_cuts_the_distance_to_the_path_on_the_builtin_tasks() {
    for task in ["planar", "five_state", "object3d"] {
        let off = run(task, AssistMode::Off, false);
        let hard = run(task, AssistMode::Hard, false);
        let adaptive = run(task, AssistMode::Adaptive, false);
        eprintln!(
            "{task}: RMS off {:.2} mm, hard {:.2} mm, adaptive {:.2} mm; max off {:.2} mm, adaptive {:.2} mm",
            off.rms * 1e3,
            hard.rms * 1e3,
            adaptive.rms * 1e3,
            off.max * 1e3,
            adaptive.max * 1e3
        );
        for r in [&off, &hard, &adaptive] {
            assert!(
                r.progress > 0.95,
                "{task}: the tool did not get to the end ({})",
                r.progress
            );
            assert!(r.closest_to_object > 0.0);
        }
        assert!(
            adaptive.rms < 0.5 * off.rms,
            "{task}: adaptive {} vs off {}",
            adaptive.rms,
            off.rms
        );
        assert!(
            hard.rms < 0.5 * off.rms,
            "{task}: hard {} vs off {}",
            hard.rms,
            off.rms
        );
    }
}

#[test]
fn the_adaptive_fixture_lets_the_operator_leave_the_path_with_little_force() {
    // The planar task's shape; the operator swerves 3 cm to the side for 10 cm of path.
    let hard = run("planar", AssistMode::Hard, true);
    let adaptive = run("planar", AssistMode::Adaptive, true);
    let off = run("planar", AssistMode::Off, true);
    eprintln!(
        "deviation of {} mm: mean force off {:.2} N, hard {:.2} N, adaptive {:.2} N; \
         tool off the path off {:.1} mm, hard {:.1} mm, adaptive {:.1} mm",
        DEVIATION * 1e3,
        off.deviation_force,
        hard.deviation_force,
        adaptive.deviation_force,
        off.deviation_distance * 1e3,
        hard.deviation_distance * 1e3,
        adaptive.deviation_distance * 1e3,
    );
    // Adaptive: the operator gets as far from the path as without a fixture, with about
    // the same force. (The distance is to the nearest point of the whole path, which on
    // this winding path can be another part of it: below the 30 mm asked for.)
    assert!(adaptive.deviation_distance > 0.9 * off.deviation_distance);
    assert!(adaptive.deviation_force < 1.2 * off.deviation_force);
    // Hard: the fixture holds the tool much nearer the path against a much larger force.
    assert!(hard.deviation_distance < 0.5 * adaptive.deviation_distance);
    assert!(
        hard.deviation_force > 1.8 * adaptive.deviation_force,
        "hard {} N vs adaptive {} N",
        hard.deviation_force,
        adaptive.deviation_force
    );
    // Outside the deviation adaptive still tracks better than off.
    assert!(adaptive.rms < 0.5 * off.rms);
}
