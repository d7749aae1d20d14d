//! The builtin tasks are reachable from the home pose with the tool held pointing down:
//! damped-least-squares tracking along every trained path keeps each joint at least 15 % of
//! its half-range from its limits and the tool Jacobian well away from singular.

use nalgebra::{Isometry3, Matrix6, Vector3, Vector6};
use shm_types::arm::{ArmDescription, JOINTS};
use shm_types::kinematics::{tool_jacobian, tool_pose};
use shm_types::task::{TaskDescription, Vec3};

/// Moves `q` until the tool reaches `target` with orientation `goal`'s; returns the error.
fn solve(arm: &ArmDescription, q: &mut [f64; JOINTS], target: Vec3, goal: &Isometry3<f64>) -> f64 {
    let mut err = f64::INFINITY;
    for _ in 0..100 {
        let pose = tool_pose(arm, q);
        let dp = Vector3::from(target) - pose.translation.vector;
        let dr = (goal.rotation * pose.rotation.inverse()).scaled_axis();
        let e = Vector6::new(dp.x, dp.y, dp.z, dr.x, dr.y, dr.z);
        err = e.norm();
        if err < 1e-10 {
            break;
        }
        let j = tool_jacobian(arm, q);
        let lambda2 = 1e-4;
        let dq = j.transpose()
            * (j * j.transpose() + Matrix6::identity() * lambda2)
                .try_inverse()
                .unwrap()
            * e;
        for i in 0..JOINTS {
            q[i] += dq[i];
        }
    }
    err
}

#[test]
fn builtin_tasks_are_reachable_with_margin_from_home() {
    let arm = ArmDescription::powercube();
    let home_pose = tool_pose(&arm, &arm.home);
    // Home points the tool straight down.
    let axis = home_pose.rotation * Vector3::z();
    assert!(
        (axis - Vector3::new(0.0, 0.0, -1.0)).norm() < 1e-3,
        "{axis}"
    );
    for name in ["planar", "five_state", "object3d"] {
        let task = TaskDescription::builtin(name).unwrap();
        let path = task.trained_path();
        let mut q = arm.home;
        let (mut worst_margin, mut worst_sigma) = (f64::INFINITY, f64::INFINITY);
        let start = home_pose.translation.vector;
        // Approach the origin in a straight line, then follow the path, 2 mm at a time.
        let approach = (Vector3::from(task.origin) - start).norm();
        let n_app = (approach / 0.002).ceil() as usize;
        let n_path = (path.length() / 0.002).ceil() as usize;
        let points = (0..=n_app)
            .map(|k| {
                let p = start + (Vector3::from(task.origin) - start) * (k as f64 / n_app as f64);
                [p.x, p.y, p.z]
            })
            .chain((0..=n_path).map(|k| path.point_at(path.length() * k as f64 / n_path as f64)));
        for (k, p) in points.enumerate() {
            let err = solve(&arm, &mut q, p, &home_pose);
            assert!(err < 1e-8, "{name}: point {k} not reached ({err})");
            for (i, j) in arm.joints.iter().enumerate() {
                let half = 0.5 * (j.max_position - j.min_position);
                let margin = (j.max_position - q[i]).min(q[i] - j.min_position) / half;
                worst_margin = worst_margin.min(margin);
            }
            let sv = tool_jacobian(&arm, &q).svd(false, false).singular_values;
            worst_sigma = worst_sigma.min(sv.min());
        }
        println!("{name}: worst joint margin {worst_margin:.3}, smallest singular value {worst_sigma:.3}");
        assert!(worst_margin >= 0.15, "{name}: margin {worst_margin}");
        assert!(
            worst_sigma >= 0.08,
            "{name}: near a singularity ({worst_sigma})"
        );
    }
}
