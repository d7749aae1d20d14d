//! # shm-types — the contract of the assistive teleoperation loop
//!
//! Every process of the loop — the plant (simulator or a real robot driver), the controller
//! and the recogniser — links this crate and nothing heavier. It holds:
//!
//! - [`task`]: the task description (gesteme shapes, labelled sub-tasks, an optional
//!   obstacle) that all three load from one JSON file, and the path those sub-tasks make.
//! - [`arm`]: the arm description (standard DH kinematics, joint limits, sensor and tool
//!   offsets) from which the plant builds its arm and the controller its Jacobian.
//! - [`kinematics`]: forward kinematics and the tool-point Jacobian of that description
//!   (nalgebra, fixed-size, allocation-free).
//! - `alloc_counter` (feature `alloc-counter`, for tests): a counting global allocator that
//!   proves a tick path allocates nothing.
//!
//! The zero-copy message types and service names of the iceoryx2 channels join here with
//! the closed loop.
//!
//! Units are SI (metres, radians, newtons, seconds) and the frame is the robot's base frame
//! unless a field says otherwise.
#![warn(missing_docs)]

#[cfg(feature = "alloc-counter")]
pub mod alloc_counter;
pub mod arm;
pub mod kinematics;
pub mod task;
