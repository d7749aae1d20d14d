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
}

fn run(task_name: &str, mode: AssistMode) -> Run {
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
    for tick in 0..ticks {
        let t = tick as f64 * DT;
        let s_ref = speed * t;
        let r = path.point_at(s_ref);
        let reference = Vector3::new(r[0], r[1], r[2]);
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
        let intent = Intent::certain(state, task.states.len(), sim.time);
        let command = sim.step(&mut controller, force(pull + tremor), Some(intent));
        assert_eq!(
            command.mode,
            CommandMode::Velocity,
            "{task_name} {mode:?}: tick {tick} refused"
        );
        let distance = geometry.nearest(&sim.tool()).1.distance;
        if t > 0.5 {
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
    }
}

#[test]
fn the_fixture_cuts_the_distance_to_the_path_on_the_builtin_tasks() {
    for task in ["planar", "five_state", "object3d"] {
        let off = run(task, AssistMode::Off);
        let hard = run(task, AssistMode::Hard);
        let adaptive = run(task, AssistMode::Adaptive);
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
