//! The arm description: kinematics and joint limits, as data.
//!
//! The plant builds its simulated arm from this description and the controller computes
//! forward kinematics and Jacobians from it, so the two agree by construction; a real
//! driver ships its own description in the same format. The kinematics themselves live in
//! the crates that compute with them (this contract stays free of linear algebra).
//!
//! Convention: **standard Denavit–Hartenberg**. Link `i` transforms as
//!
//! ```text
//! T_i = Rz(q_i + theta_offset_i) · Tz(d_i) · Tx(a_i) · Rx(alpha_i)
//! ```
//!
//! and the base frame is the frame before joint 1 (z up along joint 1's axis). After the
//! last link the JR3 sensor and the tool follow along the flange's z axis: the sensor's
//! measuring point is `sensor_offset` from the flange, the tool point `sensor_offset +
//! tool_offset`. The sensor frame is the flange frame translated to the measuring point.
//!
//! ```
//! use shm_types::arm::ArmDescription;
//! let arm = ArmDescription::powercube();
//! assert_eq!(arm.joints.len(), 6);
//! assert!(arm.joints.iter().all(|j| j.max_velocity > 0.0));
//! ```

use serde::{Deserialize, Serialize};

/// The number of joints of the arms this contract carries.
pub const JOINTS: usize = 6;

/// One revolute joint and the link after it.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Joint {
    /// DH link length a, m.
    pub a: f64,
    /// DH link twist α, rad.
    pub alpha: f64,
    /// DH link offset d, m.
    pub d: f64,
    /// Added to the joint position to get the DH angle θ, rad.
    pub theta_offset: f64,
    /// Lowest joint position, rad.
    pub min_position: f64,
    /// Highest joint position, rad.
    pub max_position: f64,
    /// Largest speed the module runs at, rad/s.
    pub max_velocity: f64,
    /// Largest acceleration the module runs at, rad/s².
    pub max_acceleration: f64,
    /// Largest torque, N·m (what the module can hold; used for sizing, not control).
    pub max_torque: f64,
    /// Mass of the link after the joint, kg.
    pub link_mass: f64,
}

/// A 6-joint arm with a wrist force-torque sensor and a tool.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ArmDescription {
    /// The joints from the base outwards.
    pub joints: [Joint; JOINTS],
    /// From the flange to the sensor's measuring point along the flange z axis, m.
    pub sensor_offset: f64,
    /// From the sensor's measuring point to the tool point along the same axis, m.
    pub tool_offset: f64,
    /// Mass of the tool beyond the sensor, kg (what the sensor feels under acceleration).
    pub tool_mass: f64,
    /// A comfortable start configuration with the tool above the table, rad.
    ///
    /// For [`ArmDescription::powercube`]: the tool point 0.10 m above the table's centre
    /// (−0.45, 0, 0.15), pointing straight down, tool x axis along base −x.
    pub home: [f64; JOINTS],
}

impl ArmDescription {
    /// A plausible PowerCube arm (SPEC §3): the a5 offset makes the wrist non-spherical.
    /// Limits from KTH's PowerCube arm: ≈0.7 rad/s and 2.7 rad/s².
    pub fn powercube() -> Self {
        use std::f64::consts::{FRAC_PI_2, PI};
        let joint = |a, alpha, d, theta_offset, limit: f64, max_torque, link_mass| Joint {
            a,
            alpha,
            d,
            theta_offset,
            min_position: -limit,
            max_position: limit,
            max_velocity: 0.7,
            max_acceleration: 2.7,
            max_torque,
            link_mass,
        };
        ArmDescription {
            joints: [
                joint(0.0, -FRAC_PI_2, 0.30, 0.0, PI, 370.0, 3.6),
                joint(0.40, 0.0, 0.0, -FRAC_PI_2, 1.97, 370.0, 3.2),
                joint(0.0, FRAC_PI_2, 0.0, 0.0, 1.97, 176.0, 2.0),
                joint(0.0, -FRAC_PI_2, 0.32, 0.0, PI, 41.6, 1.7),
                joint(0.08, FRAC_PI_2, 0.0, 0.0, 1.97, 41.6, 1.2),
                joint(0.0, 0.0, 0.13, 0.0, PI, 20.1, 0.8),
            ],
            sensor_offset: 0.035,
            tool_offset: 0.10,
            tool_mass: 0.5,
            // The tool at (−0.45, 0, 0.25) pointing down (solved by damped least squares): every
            // joint at least 49 % of its half-range from its limit, smallest singular value of
            // the tool Jacobian 0.21. The work area lies on the base's −x side: there the
            // elbow-up configuration with q1 ≈ 0 reaches down; on +x the same poses need
            // q1 = ±π (see plant-sim's README section).
            home: [0.0, -0.2534, -0.3148, 0.0, -1.0025, 0.0],
        }
    }

    /// Checks that every number is finite and every limit is ordered and positive.
    pub fn validate(&self) -> Result<(), String> {
        for (i, j) in self.joints.iter().enumerate() {
            let all = [
                j.a,
                j.alpha,
                j.d,
                j.theta_offset,
                j.min_position,
                j.max_position,
                j.max_velocity,
                j.max_acceleration,
                j.max_torque,
                j.link_mass,
            ];
            if all.iter().any(|v| !v.is_finite()) {
                return Err(format!("joint {}: a parameter is not finite", i + 1));
            }
            if j.min_position >= j.max_position {
                return Err(format!("joint {}: min_position ≥ max_position", i + 1));
            }
            if j.max_velocity <= 0.0 || j.max_acceleration <= 0.0 || j.link_mass <= 0.0 {
                return Err(format!(
                    "joint {}: velocity, acceleration and mass must be positive",
                    i + 1
                ));
            }
            if !(j.min_position..=j.max_position).contains(&self.home[i]) {
                return Err(format!("joint {}: home position outside the limits", i + 1));
            }
        }
        if ![self.sensor_offset, self.tool_offset, self.tool_mass]
            .iter()
            .all(|v| v.is_finite() && *v >= 0.0)
        {
            return Err("sensor_offset, tool_offset and tool_mass must be finite and ≥ 0".into());
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn powercube_is_valid_and_round_trips() {
        let arm = ArmDescription::powercube();
        arm.validate().unwrap();
        let json = serde_json::to_string(&arm).unwrap();
        let back: ArmDescription = serde_json::from_str(&json).unwrap();
        assert_eq!(back, arm);
        let mut bad = arm;
        bad.joints[2].max_velocity = f64::NAN;
        assert!(bad.validate().unwrap_err().contains("joint 3"));
    }
}
