//! Admittance: the operator's wrench at the tool, filtered and dead-banded, to a tool twist.
//!
//! Order of operations (why): the first-order low-pass acts on the wrench, before the
//! fixture's projection, so that the projection is exact on every tick (a filter after it
//! would carry velocity from an earlier direction); the deadband follows the filter so that
//! sensor noise does not chatter across it. The deadband shrinks the magnitude
//! (f ↦ f·max(0, 1 − f_db/|f|)) so the output is continuous in the input.

use crate::config::AdmittanceConfig;
use nalgebra::Vector3;
use shm_types::arm::{ArmDescription, JOINTS};
use shm_types::kinematics;

/// The wrench measured in the sensor frame (force N, torque N·m about the sensor's measuring
/// point) expressed at the tool point in the base frame, which is what the controller takes:
/// f = R·f_s, τ = R·τ_s + (p_sensor − p_tool) × f.
///
/// For a plant or driver that publishes only the sensor-frame wrench.
pub fn wrench_at_tool(
    arm: &ArmDescription,
    q: &[f64; JOINTS],
    sensor_wrench: &[f64; 6],
) -> [f64; 6] {
    let sensor = kinematics::sensor_pose(arm, q);
    let tool = kinematics::tool_pose(arm, q);
    let w = sensor_wrench;
    let force = sensor.rotation * Vector3::new(w[0], w[1], w[2]);
    let torque = sensor.rotation * Vector3::new(w[3], w[4], w[5])
        + (sensor.translation.vector - tool.translation.vector).cross(&force);
    [force.x, force.y, force.z, torque.x, torque.y, torque.z]
}

/// The low-pass filtered operator wrench (force and torque at the tool, base frame).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WrenchFilter {
    force: Vector3<f64>,
    torque: Vector3<f64>,
}

impl Default for WrenchFilter {
    fn default() -> Self {
        WrenchFilter {
            force: Vector3::zeros(),
            torque: Vector3::zeros(),
        }
    }
}

impl WrenchFilter {
    /// Feeds one wrench sample taken `dt` seconds after the previous one; returns the
    /// filtered, dead-banded force (N) and torque (N·m).
    pub fn update(
        &mut self,
        config: &AdmittanceConfig,
        force: Vector3<f64>,
        torque: Vector3<f64>,
        dt: f64,
    ) -> (Vector3<f64>, Vector3<f64>) {
        let tau = 1.0 / (std::f64::consts::TAU * config.low_pass_cutoff_hz);
        // Exact discretisation of the first-order lag for any dt ≥ 0.
        let alpha = 1.0 - (-dt.max(0.0) / tau).exp();
        self.force += (force - self.force) * alpha;
        self.torque += (torque - self.torque) * alpha;
        (
            deadband(self.force, config.force_deadband),
            deadband(self.torque, config.torque_deadband),
        )
    }

    /// Forgets the filter state (after a rejected tick the operator's push restarts from 0).
    pub fn reset(&mut self) {
        *self = WrenchFilter::default();
    }
}

/// Shrinks `v`'s magnitude by `width`, never below zero.
pub fn deadband(v: Vector3<f64>, width: f64) -> Vector3<f64> {
    let n = v.norm();
    if n <= width {
        Vector3::zeros()
    } else {
        v * (1.0 - width / n)
    }
}

/// Scales `v` down to at most `max` in magnitude, keeping its direction.
pub fn limit_speed(v: Vector3<f64>, max: f64) -> Vector3<f64> {
    let n = v.norm();
    if n > max {
        v * (max / n)
    } else {
        v
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn low_pass_settles_to_the_input_with_the_configured_time_constant() {
        let config = AdmittanceConfig {
            force_deadband: 0.0,
            torque_deadband: 0.0,
            ..Default::default()
        };
        let mut f = WrenchFilter::default();
        let tau = 1.0 / (std::f64::consts::TAU * config.low_pass_cutoff_hz);
        let step = Vector3::new(10.0, 0.0, 0.0);
        let dt = 0.001;
        let n = (tau / dt).round() as usize;
        let mut out = Vector3::zeros();
        for _ in 0..n {
            out = f.update(&config, step, Vector3::zeros(), dt).0;
        }
        // After one time constant a first-order lag has reached 1 − 1/e of the step.
        let expected = 10.0 * (1.0 - (-(n as f64) * dt / tau).exp());
        assert!((out.x - expected).abs() < 1e-9, "{} vs {expected}", out.x);
        assert!((expected - 10.0 * (1.0 - (-1.0f64).exp())).abs() < 0.2);
        for _ in 0..2000 {
            out = f.update(&config, step, Vector3::zeros(), dt).0;
        }
        assert!((out - step).norm() < 1e-9);
    }

    #[test]
    fn sensor_wrench_moves_to_the_tool_point() {
        let arm = ArmDescription::powercube();
        let q = [0.3, 0.5, 1.1, -0.4, 0.9, 0.2];
        let sensor = kinematics::sensor_pose(&arm, &q);
        // A pure force along the flange axis: no torque about the tool point (it is on
        // that axis), the force turned into the base frame.
        let w = wrench_at_tool(&arm, &q, &[0.0, 0.0, 5.0, 0.0, 0.0, 0.0]);
        let axis = sensor.rotation * Vector3::z();
        assert!((Vector3::new(w[0], w[1], w[2]) - axis * 5.0).norm() < 1e-12);
        assert!(Vector3::new(w[3], w[4], w[5]).norm() < 1e-12);
        // A sideways force at the sensor: about the tool point (tool_offset further along
        // z) it has the moment tool_offset·|f| about the third axis.
        let w = wrench_at_tool(&arm, &q, &[2.0, 0.0, 0.0, 0.0, 0.0, 0.0]);
        let torque = Vector3::new(w[3], w[4], w[5]);
        let expected = (sensor.rotation * Vector3::new(0.0, 0.0, -arm.tool_offset))
            .cross(&(sensor.rotation * Vector3::new(2.0, 0.0, 0.0)));
        assert!((torque - expected).norm() < 1e-12);
        assert!((torque.norm() - 2.0 * arm.tool_offset).abs() < 1e-12);
    }

    #[test]
    fn deadband_is_continuous_and_removes_small_forces() {
        let v = Vector3::new(0.3, 0.4, 0.0); // |v| = 0.5
        assert_eq!(deadband(v, 0.5), Vector3::zeros());
        assert_eq!(deadband(v, 1.0), Vector3::zeros());
        let out = deadband(v * 2.0, 0.5);
        assert!((out.norm() - 0.5).abs() < 1e-12);
        assert!((out.normalize() - v.normalize()).norm() < 1e-12);
        assert!(deadband(v * 1.000001, 0.5).norm() < 1e-6);
        assert!((limit_speed(v * 10.0, 1.0).norm() - 1.0).abs() < 1e-12);
        assert_eq!(limit_speed(v, 1.0), v);
    }
}
