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

/// σ_min of the position rows, and of the orientation rows in their null space, computed
/// here independently of the solver (nalgebra's pseudo-inverse).
fn task_sigmas(arm: &ArmDescription, q: &[f64; 6]) -> (f64, f64) {
    let j = jacobian(arm, q);
    let j_v = j.fixed_rows::<3>(0).into_owned();
    let j_w = j.fixed_rows::<3>(3).into_owned();
    let null = nalgebra::Matrix6::identity() - j_v.pseudo_inverse(1e-12).unwrap() * j_v;
    (
        j_v.svd(false, false).singular_values.min(),
        (j_w * null).svd(false, false).singular_values.min(),
    )
}

#[test]
fn dls_follows_a_twist_away_from_singularities() {
    let arm = ArmDescription::powercube();
    let q = well_conditioned(&arm);
    let config = IkConfig::default();
    let (sigma_v, sigma_w) = task_sigmas(&arm, &q);
    assert!(sigma_v > config.position_singular_threshold);
    assert!(sigma_w > config.orientation_singular_threshold);
    let j = jacobian(&arm, &q);
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    for _ in 0..200 {
        // Small enough that no joint needs scaling.
        let twist = random_twist(&mut rng, 0.01, 0.02);
        let solution = ik::solve(&arm, &config, &q, &j, &twist).unwrap();
        assert_eq!(solution.position_damping, 0.0);
        assert_eq!(solution.orientation_damping, 0.0);
        assert_eq!(solution.velocity_scale, 1.0);
        assert!((solution.sigma_min_position - sigma_v).abs() < 1e-9);
        assert!((solution.sigma_min_orientation - sigma_w).abs() < 1e-9);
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
fn near_the_wrist_singularity_rotation_yields_and_the_path_does_not() {
    let arm = ArmDescription::powercube();
    let q = near_singular(&arm);
    let config = IkConfig::default();
    let (sigma_v, sigma_w) = task_sigmas(&arm, &q);
    assert!(
        sigma_w < 0.2 * config.orientation_singular_threshold,
        "σ_ω {sigma_w}"
    );
    assert!(
        sigma_v > config.position_singular_threshold,
        "σ_v {sigma_v}"
    );
    let j = jacobian(&arm, &q);
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    for _ in 0..200 {
        let twist = random_twist(&mut rng, 0.02, 0.5);
        let s = ik::solve(&arm, &config, &q, &j, &twist).unwrap();
        assert!(s.orientation_damping > 0.5 * config.orientation_max_damping);
        assert_eq!(s.position_damping, 0.0);
        for (v, joint) in s.joint_velocities.iter().zip(&arm.joints) {
            assert!(v.is_finite());
            assert!(v.abs() <= config.velocity_fraction * joint.max_velocity + 1e-12);
        }
        // The linear velocity is still realised exactly (scaled uniformly at most).
        let realised = j * s.joint_velocities;
        let v = twist.fixed_rows::<3>(0) * s.velocity_scale;
        assert!(
            (realised.fixed_rows::<3>(0) - v).norm() < 1e-12,
            "the path task gave way"
        );
    }
    // A pure rotation: the damped solve bounds the joint speed by |ω|/(2λ₂), where the
    // undamped inverse would need |ω|/σ_ω.
    let omega = Vector6::new(0.0, 0.0, 0.0, 0.0, 0.0, 0.05);
    let s = ik::solve(&arm, &config, &q, &j, &omega).unwrap();
    let speed = s.joint_velocities.norm();
    assert!(
        speed <= 0.05 / (2.0 * s.orientation_damping) + 1e-12,
        "{speed}"
    );
}

#[test]
fn near_a_position_singularity_the_speeds_stay_bounded() {
    let arm = ArmDescription::powercube();
    let config = IkConfig::default();
    // The arm stretched or folded: search joints 2, 3 and 5 over their ranges for the
    // smallest σ of the position rows, then refine around the best.
    let mut q = [0.0; 6];
    let mut best = f64::INFINITY;
    let mut search = |centre: [f64; 6], step: f64, n: i32| {
        for a in -n..=n {
            for b in -n..=n {
                for c in -n..=n {
                    let mut t = centre;
                    t[1] += a as f64 * step;
                    t[2] += b as f64 * step;
                    t[4] += c as f64 * step;
                    let sigma = task_sigmas(&arm, &t).0;
                    if sigma < best {
                        best = sigma;
                        q = t;
                    }
                }
            }
        }
        q
    };
    let coarse = search([0.0, 0.0, 0.0, 0.3, 0.0, 0.0], 0.1, 19);
    search(coarse, 0.005, 10);
    assert!(
        best < 0.1 * config.position_singular_threshold,
        "σ_v {best}"
    );
    let j = jacobian(&arm, &q);
    let mut rng = ChaCha8Rng::seed_from_u64(9);
    for _ in 0..200 {
        let twist = random_twist(&mut rng, 0.25, 0.5);
        let s = ik::solve(&arm, &config, &q, &j, &twist).unwrap();
        assert!(s.position_damping > 0.5 * config.position_max_damping);
        for (v, joint) in s.joint_velocities.iter().zip(&arm.joints) {
            assert!(v.is_finite());
            assert!(v.abs() <= config.velocity_fraction * joint.max_velocity + 1e-12);
        }
        // Damped, the motion still goes the way asked (no sign flip, no blow-up).
        let realised = (j * s.joint_velocities).fixed_rows::<3>(0).into_owned();
        assert!(realised.dot(&twist.fixed_rows::<3>(0)) >= -1e-12);
    }
}

#[test]
fn damping_follows_its_law_on_the_way_into_a_singularity() {
    let arm = ArmDescription::powercube();
    let config = IkConfig::default();
    let good = well_conditioned(&arm);
    let bad = near_singular(&arm);
    let law = |sigma: f64, threshold: f64, max: f64| {
        if sigma < threshold {
            max * (1.0 - (sigma / threshold).powi(2)).sqrt()
        } else {
            0.0
        }
    };
    let mut damped = 0;
    for step in 0..=40 {
        let a = step as f64 / 40.0;
        let q: [f64; 6] = std::array::from_fn(|i| good[i] * (1.0 - a) + bad[i] * a);
        let j = jacobian(&arm, &q);
        let twist = Vector6::new(0.01, 0.0, 0.0, 0.0, 0.0, 0.01);
        let s = ik::solve(&arm, &config, &q, &j, &twist).unwrap();
        let (sigma_v, sigma_w) = task_sigmas(&arm, &q);
        let expected_v = law(
            sigma_v,
            config.position_singular_threshold,
            config.position_max_damping,
        );
        let expected_w = law(
            sigma_w,
            config.orientation_singular_threshold,
            config.orientation_max_damping,
        );
        assert!(
            (s.position_damping - expected_v).abs() < 1e-9,
            "step {step}"
        );
        assert!(
            (s.orientation_damping - expected_w).abs() < 1e-9,
            "step {step}: σ_ω {sigma_w}"
        );
        damped += (expected_w > 0.0) as usize;
    }
    assert!(
        damped >= 2,
        "the path should pass through the damped region"
    );
}

#[test]
fn joints_are_steered_away_from_their_limits() {
    let arm = ArmDescription::powercube();
    let mut q = well_conditioned(&arm);
    let config = IkConfig::default();
    // A twist that only joint 1 (the base) would produce, with joint 1 near its limit.
    let mut drive = Vector6::zeros();
    drive[0] = 1.0;
    let j = jacobian(&arm, &q);
    let free = ik::solve(&arm, &config, &q, &j, &((j * drive) * 0.05)).unwrap();
    assert!((free.joint_velocities - drive * 0.05).norm() < 1e-12 && !free.limit_weighted);
    q[0] = arm.joints[0].max_position - 0.05;
    let j = jacobian(&arm, &q);
    let twist = (j * drive) * 0.05;
    let near = ik::solve(&arm, &config, &q, &j, &twist).unwrap();
    assert!(near.limit_weighted);
    assert!(near.joint_velocities[0] <= free.joint_velocities[0] + 1e-12);
    // Integrating the same twist for 3 s: joint 1 slows as it nears the limit and stops at
    // the lock distance; the position part of the twist is met all along by the others.
    // (The whole twist needs joint 1, so its rotation is what gives.)
    let mut slow_near_the_limit = f64::INFINITY;
    for _ in 0..3000 {
        let j = jacobian(&arm, &q);
        let s = ik::solve(&arm, &config, &q, &j, &twist).unwrap();
        let realised = j * s.joint_velocities;
        let linear_error = (realised.fixed_rows::<3>(0) - twist.fixed_rows::<3>(0)).norm();
        assert!(
            linear_error < 1e-9,
            "position task missed by {linear_error}"
        );
        if arm.joints[0].max_position - q[0] < 0.02 {
            slow_near_the_limit = slow_near_the_limit.min(0.05 - s.joint_velocities[0]);
        }
        for (q, v) in q.iter_mut().zip(s.joint_velocities.iter()) {
            *q += v * DT;
        }
        for (v, joint) in q.iter().zip(&arm.joints) {
            assert!(*v < joint.max_position && *v > joint.min_position, "{q:?}");
        }
    }
    assert!(
        slow_near_the_limit > 0.025,
        "within 0.02 rad joint 1 still ran at {}",
        0.05 - slow_near_the_limit
    );
    let left = arm.joints[0].max_position - q[0];
    assert!(
        left > config.joint_lock_distance - 1e-3 && left < 0.02,
        "{left} rad left"
    );
    // Leaving the limit is free: the reverse twist moves joint 1 back at full speed.
    let j = jacobian(&arm, &q);
    let back = ik::solve(&arm, &config, &q, &j, &((j * drive) * -0.05)).unwrap();
    assert!((back.joint_velocities - drive * -0.05).norm() < 1e-12);
    // A joint beyond its limit is locked, not a reason to stop the others.
    q[0] = arm.joints[0].max_position + 0.02;
    let j = jacobian(&arm, &q);
    let twist = Vector6::new(0.02, 0.01, 0.0, 0.0, 0.0, 0.0);
    let beyond = ik::solve(&arm, &config, &q, &j, &twist).unwrap();
    if beyond.joint_velocities[0] != 0.0 {
        assert!(
            beyond.joint_velocities[0] < 0.0,
            "joint 1 must not go further out"
        );
    }
    assert!(beyond.joint_velocities.iter().all(|v| v.is_finite()));
    let realised = j * beyond.joint_velocities;
    assert!((realised.fixed_rows::<3>(0) - twist.fixed_rows::<3>(0)).norm() < 1e-9);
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
