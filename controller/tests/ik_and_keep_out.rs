//! Damped least squares away from and near singularities, joint-limit steering, and the
//! keep-out in a scripted push.

mod common;

use common::*;
use controller::config::IkConfig;
use controller::{ik, AssistMode, CommandMode, Controller, ControllerConfig};
use nalgebra::{Vector3, Vector6};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use shm_types::arm::ArmDescription;

fn random_twist(rng: &mut ChaCha8Rng, linear: f64, angular: f64) -> Vector6<f64> {
    let mut t = Vector6::zeros();
    for i in 0..3 {
        t[i] = rng.random_range(-1.0..1.0) * linear;
        t[i + 3] = rng.random_range(-1.0..1.0) * angular;
    }
    t
}

#[test]
fn dls_follows_a_twist_away_from_singularities() {
    let arm = ArmDescription::powercube();
    let q = well_conditioned(&arm);
    let config = IkConfig::default();
    assert!(sigma_min(&arm, &q) > config.singular_threshold);
    let j = jacobian(&arm, &q);
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    for _ in 0..200 {
        // Small enough that no joint needs scaling.
        let twist = random_twist(&mut rng, 0.01, 0.02);
        let solution = ik::solve(&arm, &config, &q, &j, &twist).unwrap();
        assert_eq!(solution.damping, 0.0);
        assert_eq!(solution.velocity_scale, 1.0);
        let realised = j * solution.joint_velocities;
        assert!(
            (realised - twist).norm() < 1e-12 * (1.0 + twist.norm()),
            "{realised} vs {twist}"
        );
    }
    // A large twist is scaled uniformly: same direction, within the joint limits.
    let twist = Vector6::new(0.5, -0.4, 0.3, 1.0, 0.0, -1.0);
    let solution = ik::solve(&arm, &config, &q, &j, &twist).unwrap();
    assert!(solution.velocity_scale < 1.0);
    let realised = j * solution.joint_velocities;
    assert!((realised - twist * solution.velocity_scale).norm() < 1e-9);
    for (v, joint) in solution.joint_velocities.iter().zip(&arm.joints) {
        assert!(v.abs() <= config.velocity_fraction * joint.max_velocity + 1e-12);
    }
}

#[test]
fn dls_stays_bounded_near_a_singularity() {
    let arm = ArmDescription::powercube();
    let q = near_singular(&arm);
    let config = IkConfig::default();
    let sigma = sigma_min(&arm, &q);
    assert!(
        sigma < 0.2 * config.singular_threshold,
        "σ_min {sigma} is not near singular"
    );
    let j = jacobian(&arm, &q);
    // The undamped inverse would need this joint speed per unit of twist along the
    // weakest direction; damping caps it at 1/(2λ).
    let undamped_gain = 1.0 / sigma;
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let svd = j.svd(true, true);
    let weakest = (0..6)
        .min_by(|&a, &b| svd.singular_values[a].total_cmp(&svd.singular_values[b]))
        .unwrap();
    let weak_twist = svd.u.unwrap().column(weakest).into_owned() * 0.01;
    let solution = ik::solve(&arm, &config, &q, &j, &weak_twist).unwrap();
    assert!(
        solution.damping > 0.5 * config.max_damping,
        "λ {}",
        solution.damping
    );
    let speed = solution.joint_velocities.norm();
    assert!(speed <= 0.01 / (2.0 * solution.damping) + 1e-12, "{speed}");
    assert!(
        speed < 0.01 * undamped_gain / 5.0,
        "{speed} vs undamped {}",
        0.01 * undamped_gain
    );
    for _ in 0..200 {
        let twist = random_twist(&mut rng, 0.25, 0.5);
        let s = ik::solve(&arm, &config, &q, &j, &twist).unwrap();
        assert!(s.joint_velocities.iter().all(|v| v.is_finite()));
        for (v, joint) in s.joint_velocities.iter().zip(&arm.joints) {
            assert!(v.abs() <= config.velocity_fraction * joint.max_velocity + 1e-12);
        }
        // Away from the weak direction the twist is still followed (to first order).
        let realised = j * s.joint_velocities;
        assert!(
            realised.dot(&twist) > 0.0,
            "damped motion should still go the asked way"
        );
    }
    // On the way from a well-conditioned pose to the singular one the damping follows
    // λ = λ_max·√(1 − (σ_min/σ_0)²) below σ_0 and is zero above: continuous in σ_min.
    let good = well_conditioned(&arm);
    let mut seen_damped = 0;
    for step in 0..=40 {
        let a = step as f64 / 40.0;
        let q_path: [f64; 6] = std::array::from_fn(|i| good[i] * (1.0 - a) + q[i] * a);
        let j = jacobian(&arm, &q_path);
        let s = ik::solve(&arm, &config, &q_path, &j, &weak_twist).unwrap();
        let sigma = sigma_min(&arm, &q_path);
        let expected = if sigma < config.singular_threshold {
            seen_damped += 1;
            config.max_damping * (1.0 - (sigma / config.singular_threshold).powi(2)).sqrt()
        } else {
            0.0
        };
        assert!(
            (s.damping - expected).abs() < 1e-9,
            "σ {sigma}: λ {} vs {expected}",
            s.damping
        );
    }
    assert!(
        seen_damped >= 2,
        "the path should pass through the damped region"
    );
}

#[test]
fn joints_are_steered_away_from_their_limits() {
    let arm = ArmDescription::powercube();
    let mut q = well_conditioned(&arm);
    let config = IkConfig::default();
    // Find a twist that drives joint 1 (the base) positive, and put joint 1 near its limit.
    let j = jacobian(&arm, &q);
    let mut drive = Vector6::zeros();
    drive[0] = 1.0;
    let twist = (j * drive) * 0.05;
    let free = ik::solve(&arm, &config, &q, &j, &twist).unwrap();
    assert!(free.joint_velocities[0] > 0.0 && !free.limit_weighted);
    q[0] = arm.joints[0].max_position - 0.05;
    let j = jacobian(&arm, &q);
    let twist = (j * drive) * 0.05;
    let near = ik::solve(&arm, &config, &q, &j, &twist).unwrap();
    assert!(near.limit_weighted);
    assert!(
        near.joint_velocities[0] < 0.7 * free.joint_velocities[0],
        "joint 1 near its limit moves {} (free {})",
        near.joint_velocities[0],
        free.joint_velocities[0]
    );
    // Integrating the same twist for 3 s never reaches the limit; joint 1 slows down.
    let mut speeds = Vec::new();
    for _ in 0..3000 {
        let j = jacobian(&arm, &q);
        let s = ik::solve(&arm, &config, &q, &j, &twist).unwrap();
        for (q, v) in q.iter_mut().zip(s.joint_velocities.iter()) {
            *q += v * DT;
        }
        speeds.push(s.joint_velocities[0]);
        for (v, joint) in q.iter().zip(&arm.joints) {
            assert!(*v < joint.max_position && *v > joint.min_position, "{q:?}");
        }
    }
    let left = arm.joints[0].max_position - q[0];
    assert!(
        speeds.last().unwrap().abs() < 0.1 * free.joint_velocities[0],
        "{:?}",
        speeds.last()
    );
    assert!(left > 0.0 && left < 0.05, "{left} rad left");
}

#[test]
fn keep_out_never_lets_the_tool_reach_the_object_in_a_scripted_push() {
    let arm = ArmDescription::powercube();
    let q = well_conditioned(&arm);
    let start = tool(&arm, &q);
    let radius = 0.05;
    let config = ControllerConfig::with_mode(AssistMode::Off);
    let margin = config.keep_out.contact_distance;
    for (name, offset, push) in [
        // Straight at it from 8 cm, 30 N.
        (
            "head-on",
            Vector3::new(0.13, 0.0, 0.0),
            Vector3::new(30.0, 0.0, 0.0),
        ),
        // At it and sideways: slides around it.
        (
            "glancing",
            Vector3::new(0.10, 0.02, 0.0),
            Vector3::new(30.0, -3.0, 2.0),
        ),
        // Hard push with the largest force the safety check lets through.
        (
            "full force",
            Vector3::new(0.0, 0.0, -0.12),
            Vector3::new(0.0, 0.0, -85.0),
        ),
    ] {
        let center = start + offset;
        let task = task_at(
            start,
            &line(1, [0.0, 1.0, 0.0], 0.1),
            Some((center, radius)),
        );
        let mut controller = Controller::new(config, arm, &task).unwrap();
        let mut sim = Sim::new(arm, q);
        let mut closest = f64::INFINITY;
        for _ in 0..3000 {
            let command = sim.step(&mut controller, force(push), None);
            assert_eq!(command.mode, CommandMode::Velocity, "{name}");
            closest = closest.min((sim.tool() - center).norm() - radius);
        }
        assert!(
            closest > 0.0,
            "{name}: the tool reached the object ({closest} m)"
        );
        // It gets close (the keep-out does not stop the tool far away) but stays out of
        // the contact distance, to within the joint integration's second-order error.
        if name != "glancing" {
            assert!(closest < margin + 0.005, "{name}: stopped {closest} m away");
        }
        assert!(
            closest > margin - 5e-4,
            "{name}: {closest} m, contact at {margin}"
        );
    }
}
