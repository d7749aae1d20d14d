//! Admittance: the operator's wrench at the tool, filtered and dead-banded, to a tool twist.
//!
//! Order of operations (why): the first-order low-pass acts on the wrench, before the
//! fixture's projection, so that the projection is exact on every tick (a filter after it
//! would carry velocity from an earlier direction); the deadband follows the filter so that
//! sensor noise does not chatter across it. The deadband shrinks the magnitude
//! (f ↦ f·max(0, 1 − f_db/|f|)) so the output is continuous in the input.

use crate::config::AdmittanceConfig;
use nalgebra::Vector3;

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
