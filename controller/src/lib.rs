//! # controller — admittance control with a probability-weighted virtual fixture
//!
//! The control law of the assistive teleoperation loop (docs/CONTROLLER.md). The operator pushes the
//! tool; the [`Controller`] turns the measured wrench into joint velocities, one plant state
//! at a time:
//!
//! 1. **Safety** ([`safety`]): a non-finite or saturated wrench, stale sensor data, a halted
//!    joint, an emergency stop, a non-finite joint state or an out-of-order state give a
//!    zero-velocity [`CommandMode::Halt`] with [`reason`] bits; every rejection is counted.
//! 2. **Admittance** ([`admittance`]): the wrench at the tool point in the base frame,
//!    low-passed (first order) and dead-banded, times a translational and a rotational
//!    compliance; linear and angular speed limits.
//! 3. **Virtual fixture** ([`fixture`]): v = c(\[D\] + c_τ⟨D⟩)f with
//!    \[D\] = D(DᵀD)⁺Dᵀ and D = t + k_e·e along the primitive (line or arc) of the
//!    sub-task being followed; closest point by parry3d in an arc-length window around the
//!    previous one. [`AssistMode`]: `off` (c_τ = 1), `hard` (fixed c_τ, sub-task from
//!    geometry) and `adaptive` (c_τ from the recogniser's probability of the fixture's
//!    sub-task, fading to `off` as the intent ages; sub-task = the most probable one).
//!    Switching sub-tasks blends the two fixtures so the command does not jump.
//! 4. **Keep-out** ([`keep_out`]): the approach speed to the task's obstacle is reduced
//!    inside a margin and removed at contact distance.
//! 5. **Joint velocities** ([`ik`]): damped least squares on the tool Jacobian of
//!    `shm_types::kinematics` with task priority (the tool point's velocity first, the
//!    rotation in its null space), damping growing near singularities, joints scaled down
//!    and locked near their limits, uniformly scaled to the velocity limits.
//!
//! [`process`] is the controller process of the closed loop (`controller run`): one answer
//! per plant state over iceoryx2, the newest intent, never waiting for the recogniser. The
//! `controller` binary also holds the launcher of the whole loop (`controller demo`).
//!
//! [`Controller::tick`] is the whole per-tick path: it allocates nothing (a test with a
//! counting allocator proves it), and its command is always finite.
//!
//! ```
//! use controller::{AssistMode, CommandMode, Controller, ControllerConfig, ControllerInput, Intent};
//! use shm_types::{arm::ArmDescription, task::TaskDescription};
//!
//! let arm = ArmDescription::powercube();
//! let task = TaskDescription::builtin("planar").unwrap();
//! let mut controller =
//!     Controller::new(ControllerConfig::with_mode(AssistMode::Adaptive), arm, &task).unwrap();
//!
//! // The operator pushes 10 N along +y; the recogniser is sure of state 0.
//! let mut input = ControllerInput::at_rest(1, 0.0, arm.home);
//! input.wrench = [0.0, 10.0, 0.0, 0.0, 0.0, 0.0];
//! input.intent = Some(Intent::certain(0, task.states.len(), 0.0));
//! let command = controller.tick(&input);
//! assert_eq!(command.mode, CommandMode::Velocity);
//! assert!(command.joint_velocities.iter().all(|v| v.is_finite()));
//!
//! // A NaN in the wrench: a zero command with the reason, counted.
//! input.sequence = 2;
//! input.time = 0.001;
//! input.wrench[2] = f64::NAN;
//! let command = controller.tick(&input);
//! assert_eq!(command.mode, CommandMode::Halt);
//! assert_eq!(command.joint_velocities, [0.0; 6]);
//! assert_eq!(command.reasons, controller::reason::NONFINITE_WRENCH);
//! assert_eq!(controller.counters().of(controller::reason::NONFINITE_WRENCH), 1);
//! ```
#![warn(missing_docs)]

pub mod admittance;
pub mod config;
mod controller;
pub mod fixture;
pub mod ik;
mod intent;
pub mod keep_out;
pub mod process;
pub mod safety;

pub use crate::config::{
    AssistMode, ConfigError, ControllerConfig, ParseAssistModeError, RateError,
};
pub use crate::controller::{
    CommandMode, Controller, ControllerCreateError, ControllerInput, JointCommand, TickReport,
};
pub use crate::intent::Intent;
pub use crate::safety::{joint_status, reason, RejectionCounters};
