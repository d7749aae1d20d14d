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
use std::path::Path;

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
    /// A plausible PowerCube arm (the paper §5.3; docs/DRIVER.md, "The arm description file"): the a5 offset makes the wrist non-spherical.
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
            // q1 = ±π (docs/PLANT.md).
            home: [0.0, -0.2534, -0.3148, 0.0, -1.0025, 0.0],
        }
    }

    /// Checks the description: every number finite and within ±[`MAX_MAGNITUDE`], every
    /// position range ordered, velocities, accelerations and masses positive, the home pose
    /// inside the limits and not singular (the smallest singular value of the tool Jacobian
    /// at home at least [`MIN_HOME_SINGULAR_VALUE`]).
    pub fn validate(&self) -> Result<(), ArmDescriptionError> {
        use ArmDescriptionError as E;
        for (i, j) in self.joints.iter().enumerate() {
            let joint = i + 1;
            let all = [
                ("a", j.a),
                ("alpha", j.alpha),
                ("d", j.d),
                ("theta_offset", j.theta_offset),
                ("min_position", j.min_position),
                ("max_position", j.max_position),
                ("max_velocity", j.max_velocity),
                ("max_acceleration", j.max_acceleration),
                ("max_torque", j.max_torque),
                ("link_mass", j.link_mass),
            ];
            for (field, value) in all {
                if !value.is_finite() || value.abs() > MAX_MAGNITUDE {
                    return Err(E::NotFinite {
                        field: format!("joints[{i}].{field} (joint {joint})"),
                        value,
                    });
                }
            }
            if j.min_position >= j.max_position {
                return Err(E::LimitsInverted {
                    joint,
                    min: j.min_position,
                    max: j.max_position,
                });
            }
            for (field, value) in [
                ("max_velocity", j.max_velocity),
                ("max_acceleration", j.max_acceleration),
                ("link_mass", j.link_mass),
            ] {
                if value <= 0.0 {
                    return Err(E::NotPositive {
                        field: format!("joints[{i}].{field} (joint {joint})"),
                        value,
                    });
                }
            }
            if !self.home[i].is_finite() || self.home[i].abs() > MAX_MAGNITUDE {
                return Err(E::NotFinite {
                    field: format!("home[{i}] (joint {joint})"),
                    value: self.home[i],
                });
            }
            if !(j.min_position..=j.max_position).contains(&self.home[i]) {
                return Err(E::HomeOutsideLimits {
                    joint,
                    home: self.home[i],
                    min: j.min_position,
                    max: j.max_position,
                });
            }
        }
        for (field, value) in [
            ("sensor_offset", self.sensor_offset),
            ("tool_offset", self.tool_offset),
            ("tool_mass", self.tool_mass),
        ] {
            if !value.is_finite() || value.abs() > MAX_MAGNITUDE {
                return Err(E::NotFinite {
                    field: field.to_string(),
                    value,
                });
            }
            if value < 0.0 {
                return Err(E::Negative {
                    field: field.to_string(),
                    value,
                });
            }
        }
        let sigma = crate::kinematics::tool_jacobian(self, &self.home)
            .singular_values()
            .min();
        if !(sigma >= MIN_HOME_SINGULAR_VALUE) {
            return Err(E::SingularHome { sigma });
        }
        Ok(())
    }

    /// Reads and validates an arm description file (the JSON of this struct; see
    /// `assets/arms/powercube.json` and docs/DRIVER.md, "The arm description file").
    pub fn load(path: &Path) -> Result<ArmDescription, ArmFileError> {
        let text = std::fs::read_to_string(path).map_err(|e| ArmFileError {
            path: path.display().to_string(),
            problem: ArmDescriptionError::Read(e.to_string()),
        })?;
        ArmDescription::from_json(&text).map_err(|problem| ArmFileError {
            path: path.display().to_string(),
            problem,
        })
    }

    /// Parses and validates an arm description from JSON text.
    pub fn from_json(text: &str) -> Result<ArmDescription, ArmDescriptionError> {
        // Parsed with the joints as a list first, so that a wrong count is named as such
        // rather than as serde's "invalid length".
        let raw: ArmFile =
            serde_json::from_str(text).map_err(|e| ArmDescriptionError::Parse(e.to_string()))?;
        let given = raw.joints.len();
        let joints: [Joint; JOINTS] = raw
            .joints
            .try_into()
            .map_err(|_| ArmDescriptionError::JointCount { given })?;
        let arm = ArmDescription {
            joints,
            sensor_offset: raw.sensor_offset,
            tool_offset: raw.tool_offset,
            tool_mass: raw.tool_mass,
            home: raw.home,
        };
        arm.validate()?;
        Ok(arm)
    }

    /// The arm's identity: a 64-bit FNV-1a hash of every number of the description, each
    /// rounded to whole nano-units (`round(v · 1e9)` as a little-endian i64), in the order
    /// joints 1…6 × (a, alpha, d, theta_offset, min_position, max_position, max_velocity,
    /// max_acceleration, max_torque, link_mass), then sensor_offset, tool_offset, tool_mass,
    /// home[0…5]. The plant publishes it in every state
    /// ([`crate::messages::PlantStateMsg::arm_id`]); the controller refuses a plant whose
    /// arm is not its own. Rounding makes it independent of the last bit a JSON parser
    /// produces, so a driver in another language computes the same number from the same
    /// file (the Python binding has `arm_id`). Never 0 (0 means "not filled in").
    pub fn identity(&self) -> u64 {
        const OFFSET: u64 = 0xcbf2_9ce4_8422_2325;
        const PRIME: u64 = 0x0000_0100_0000_01b3;
        let mut h = OFFSET;
        let mut eat = |v: f64| {
            let nano = (v * 1e9).round() as i64;
            for b in nano.to_le_bytes() {
                h ^= u64::from(b);
                h = h.wrapping_mul(PRIME);
            }
        };
        for j in &self.joints {
            for v in [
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
            ] {
                eat(v);
            }
        }
        for v in [self.sensor_offset, self.tool_offset, self.tool_mass] {
            eat(v);
        }
        for v in self.home {
            eat(v);
        }
        h.max(1)
    }
}

/// Largest magnitude of any number in an arm description (m, rad, kg, N·m …): far beyond
/// any arm, small enough that the identity's nano-unit rounding cannot overflow.
pub const MAX_MAGNITUDE: f64 = 1e6;

/// Smallest singular value the tool Jacobian may have at the home pose (m/rad or 1): below
/// it the arm starts in (or next to) a singularity, where the controller's damped least
/// squares can barely move the tool.
pub const MIN_HOME_SINGULAR_VALUE: f64 = 1e-3;

/// The file form: as [`ArmDescription`], with the joints as a list of any length.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct ArmFile {
    joints: Vec<Joint>,
    sensor_offset: f64,
    tool_offset: f64,
    tool_mass: f64,
    home: [f64; JOINTS],
}

/// What is wrong with an arm description.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ArmDescriptionError {
    /// The file could not be read.
    #[error("cannot read: {0}")]
    Read(String),
    /// Not the JSON of an arm description (serde's message names line, column and field).
    #[error("{0}")]
    Parse(String),
    /// Not the number of joints this contract carries.
    #[error("joints: {given} given, the contract carries exactly {JOINTS}")]
    JointCount {
        /// How many joints the file lists.
        given: usize,
    },
    /// A number is NaN, infinite or beyond ±[`MAX_MAGNITUDE`].
    #[error("{field} = {value:?}: must be finite and within ±1e6")]
    NotFinite {
        /// The field, e.g. `joints[2].a (joint 3)`.
        field: String,
        /// Its value.
        value: f64,
    },
    /// A joint's position range is empty or inverted.
    #[error("joint {joint}: min_position {min} ≥ max_position {max} (limits inverted)")]
    LimitsInverted {
        /// The joint, from 1.
        joint: usize,
        /// Its min_position.
        min: f64,
        /// Its max_position.
        max: f64,
    },
    /// A velocity, acceleration or mass that must be positive is not.
    #[error("{field} = {value:?}: must be positive")]
    NotPositive {
        /// The field.
        field: String,
        /// Its value.
        value: f64,
    },
    /// An offset or mass that must be ≥ 0 is negative.
    #[error("{field} = {value:?}: must be ≥ 0")]
    Negative {
        /// The field.
        field: String,
        /// Its value.
        value: f64,
    },
    /// The home pose lies outside a joint's limits.
    #[error("home[{}] = {home} outside joint {joint}'s limits [{min}, {max}]", joint - 1)]
    HomeOutsideLimits {
        /// The joint, from 1.
        joint: usize,
        /// Its home position.
        home: f64,
        /// Its min_position.
        min: f64,
        /// Its max_position.
        max: f64,
    },
    /// The home pose is (next to) a singularity.
    #[error(
        "home pose is singular: smallest singular value of the tool Jacobian {sigma:.3e} \
         < {MIN_HOME_SINGULAR_VALUE:e}"
    )]
    SingularHome {
        /// The smallest singular value at home.
        sigma: f64,
    },
}

/// An arm description file that cannot be used: the file and what is wrong.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("arm file {path}: {problem}")]
pub struct ArmFileError {
    /// The file.
    pub path: String,
    /// What is wrong with it.
    pub problem: ArmDescriptionError,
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
        assert!(bad.validate().unwrap_err().to_string().contains("joint 3"));
    }

    #[test]
    fn the_shipped_powercube_file_is_powercube() {
        let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../assets/arms/powercube.json");
        let arm = ArmDescription::load(Path::new(path)).unwrap();
        assert_eq!(arm, ArmDescription::powercube());
        assert_eq!(arm.identity(), ArmDescription::powercube().identity());
    }

    fn file_error(edit: impl Fn(&mut serde_json::Value)) -> String {
        let mut v = serde_json::to_value(ArmDescription::powercube()).unwrap();
        edit(&mut v);
        ArmDescription::from_json(&v.to_string())
            .unwrap_err()
            .to_string()
    }

    #[test]
    fn bad_descriptions_are_named_in_one_line() {
        let e = file_error(|v| {
            v["joints"].as_array_mut().unwrap().pop();
        });
        assert_eq!(e, "joints: 5 given, the contract carries exactly 6");
        let e = file_error(|v| v["joints"][1]["min_position"] = 2.5.into());
        assert!(
            e.contains("joint 2: min_position 2.5 ≥ max_position 1.97"),
            "{e}"
        );
        // JSON has no NaN: a huge number stands for a non-finite one.
        let e = file_error(|v| v["joints"][3]["d"] = 1e300.into());
        assert!(e.contains("joints[3].d (joint 4) = 1e300"), "{e}");
        let e = file_error(|v| v["tool_mass"] = (-1.0).into());
        assert!(e.contains("tool_mass = -1.0: must be ≥ 0"), "{e}");
        let e = file_error(|v| v["joints"][0]["max_velocity"] = 0.0.into());
        assert!(
            e.contains("joints[0].max_velocity (joint 1) = 0.0: must be positive"),
            "{e}"
        );
        let e = file_error(|v| v["home"][4] = 2.5.into());
        assert!(e.contains("home[4] = 2.5 outside joint 5's limits"), "{e}");
        // A spherical wrist (a5 = 0) with joint 5 at zero: joints 4 and 6 turn about one axis.
        let e = file_error(|v| {
            v["joints"][4]["a"] = 0.0.into();
            v["home"][4] = 0.0.into();
        });
        assert!(e.starts_with("home pose is singular"), "{e}");
        let e = file_error(|v| v["joints"][0]["stiffness"] = 1.0.into());
        assert!(e.contains("unknown field `stiffness`"), "{e}");
        for e in [e] {
            assert!(!e.contains('\n'), "{e}");
        }
        let mut nan = ArmDescription::powercube();
        nan.sensor_offset = f64::NAN;
        assert!(nan
            .validate()
            .unwrap_err()
            .to_string()
            .starts_with("sensor_offset = NaN"));
    }

    #[test]
    fn identity_changes_with_any_number_and_ignores_the_last_bits() {
        let arm = ArmDescription::powercube();
        let id = arm.identity();
        assert_ne!(id, 0);
        let mut other = arm;
        other.tool_offset += 0.001;
        assert_ne!(other.identity(), id);
        let mut other = arm;
        other.joints[5].link_mass += 0.01;
        assert_ne!(other.identity(), id);
        let mut other = arm;
        other.joints[1].theta_offset = f64::from_bits(other.joints[1].theta_offset.to_bits() + 1);
        assert_eq!(other.identity(), id);
    }
}
