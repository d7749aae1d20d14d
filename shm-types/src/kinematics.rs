//! Forward kinematics and the geometric Jacobian of an [`ArmDescription`].
//!
//! One definition for every process: the controller maps twists to joint velocities with
//! this Jacobian, the plant checks its simulated arm against this forward kinematics, and a
//! real driver can report the tool pose it computes the same way.
//!
//! Allocation-free: everything is fixed-size (`Matrix6` for six joints), so these functions
//! may run on a tick path.
//!
//! ```
//! use shm_types::{arm::ArmDescription, kinematics};
//! let arm = ArmDescription::powercube();
//! let pose = kinematics::tool_pose(&arm, &arm.home);
//! let jac = kinematics::tool_jacobian(&arm, &arm.home);
//! assert!(pose.translation.vector.iter().all(|v| v.is_finite()));
//! assert_eq!(jac.nrows(), 6);
//! ```

use crate::arm::{ArmDescription, JOINTS};
use nalgebra::{Isometry3, Matrix6, Translation3, UnitQuaternion, Vector3};

/// The transform of one standard-DH link: Rz(θ) · Tz(d) · Tx(a) · Rx(α).
fn dh_link(theta: f64, d: f64, a: f64, alpha: f64) -> Isometry3<f64> {
    let rz = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), theta);
    let rx = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), alpha);
    // Rz(θ)·Tz(d)·Tx(a) = translation Rz(θ)·(a, 0, d), rotation Rz(θ); then Rx(α).
    let t = rz * Vector3::new(a, 0.0, d);
    Isometry3::from_parts(Translation3::from(t), rz * rx)
}

/// The frames after each joint's link, in the base frame: `frames[i]` is the frame of
/// link `i + 1` (the flange is `frames[5]`).
pub fn link_frames(arm: &ArmDescription, q: &[f64; JOINTS]) -> [Isometry3<f64>; JOINTS] {
    let mut frames = [Isometry3::identity(); JOINTS];
    let mut t = Isometry3::identity();
    for (i, joint) in arm.joints.iter().enumerate() {
        t *= dh_link(q[i] + joint.theta_offset, joint.d, joint.a, joint.alpha);
        frames[i] = t;
    }
    frames
}

/// The flange frame translated along its z axis by `offset` metres.
fn along_flange(flange: &Isometry3<f64>, offset: f64) -> Isometry3<f64> {
    flange * Translation3::new(0.0, 0.0, offset)
}

/// Pose of the sensor frame (the flange frame at the sensor's measuring point) in the base.
pub fn sensor_pose(arm: &ArmDescription, q: &[f64; JOINTS]) -> Isometry3<f64> {
    along_flange(&link_frames(arm, q)[JOINTS - 1], arm.sensor_offset)
}

/// Pose of the tool point (orientation of the flange) in the base frame.
pub fn tool_pose(arm: &ArmDescription, q: &[f64; JOINTS]) -> Isometry3<f64> {
    along_flange(
        &link_frames(arm, q)[JOINTS - 1],
        arm.sensor_offset + arm.tool_offset,
    )
}

/// The geometric Jacobian at the tool point, in the base frame: rows 0–2 map joint rates to
/// the tool point's linear velocity (m/s), rows 3–5 to the angular velocity (rad/s).
pub fn tool_jacobian(arm: &ArmDescription, q: &[f64; JOINTS]) -> Matrix6<f64> {
    let frames = link_frames(arm, q);
    let tip = along_flange(&frames[JOINTS - 1], arm.sensor_offset + arm.tool_offset)
        .translation
        .vector;
    let mut jac = Matrix6::zeros();
    for i in 0..JOINTS {
        // Joint i turns about the z axis of the frame before it (the base for joint 1).
        let (axis, origin) = if i == 0 {
            (Vector3::z(), Vector3::zeros())
        } else {
            (
                frames[i - 1].rotation * Vector3::z(),
                frames[i - 1].translation.vector,
            )
        };
        let linear = axis.cross(&(tip - origin));
        jac.fixed_view_mut::<3, 1>(0, i).copy_from(&linear);
        jac.fixed_view_mut::<3, 1>(3, i).copy_from(&axis);
    }
    jac
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn jacobian_matches_finite_differences_of_the_pose() {
        let arm = ArmDescription::powercube();
        let q = [0.3, 0.5, 1.1, -0.4, 0.9, 0.2];
        let jac = tool_jacobian(&arm, &q);
        let h = 1e-6;
        for i in 0..JOINTS {
            let mut qp = q;
            let mut qm = q;
            qp[i] += h;
            qm[i] -= h;
            let (pp, pm) = (tool_pose(&arm, &qp), tool_pose(&arm, &qm));
            let lin = (pp.translation.vector - pm.translation.vector) / (2.0 * h);
            let rot = (pp.rotation * pm.rotation.inverse()).scaled_axis() / (2.0 * h);
            for r in 0..3 {
                assert!(
                    (jac[(r, i)] - lin[r]).abs() < 1e-6,
                    "linear row {r} joint {i}"
                );
                assert!(
                    (jac[(r + 3, i)] - rot[r]).abs() < 1e-6,
                    "angular row {r} joint {i}"
                );
            }
        }
    }

    #[test]
    fn zero_pose_matches_the_dh_table_by_hand() {
        // All joints at zero: θ = offsets. Joint 2's −π/2 offset turns the upper arm
        // so that link 2 points straight up from the shoulder (height d1 = 0.30).
        let arm = ArmDescription::powercube();
        let frames = link_frames(&arm, &[0.0; JOINTS]);
        let shoulder = frames[0].translation.vector;
        assert!((shoulder - Vector3::new(0.0, 0.0, 0.30)).norm() < 1e-12);
        let elbow = frames[1].translation.vector;
        assert!(
            (elbow - Vector3::new(0.0, 0.0, 0.70)).norm() < 1e-12,
            "{elbow}"
        );
    }
}
