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
//! - [`alloc_counter`] (for tests): a counting global allocator that proves a tick path
//!   allocates nothing.
//!
//! - [`messages`]: the zero-copy `#[repr(C)]` messages of the closed loop's iceoryx2
//!   channels (plant state, command, intent), versioned by their type names, and the joint
//!   status bits.
//! - [`command`]: the command vocabulary — [`command::CommandMode`],
//!   [`command::JointCommand`], the halt [`command::Reasons`] — and the typed accessors of
//!   [`messages::CommandMsg`].
//! - [`clock`]: how the plant paces the loop ([`clock::ClockMode`], lockstep or realtime).
//! - [`layout`]: the messages' layout and the contract's constants as data, from which the
//!   C header, the Python module and docs/DRIVER.md's layout tables are generated.
//! - [`services`]: the service names under a per-run prefix and the channel ends
//!   ([`services::Outbox`], [`services::Inbox`] — a [`services::Reader`] and the channel's
//!   [`services::WakeUps`]) every process opens.
//! - [`rt`]: one monotonic clock for all processes, absolute sleeps, `mlockall` and
//!   `SCHED_FIFO`, precise timers, `SCHED_IDLE` for background work, CPU pinning, the
//!   SIGINT / SIGTERM shutdown flag.
//! - [`serve`]: the one process skeleton of the three processes — the [`serve::Tick`]
//!   trait (poll → work → publish → postprocess, with the budget), [`serve::serve`] with its
//!   typed [`serve::ServeError`], the one clock type [`serve::ClockMode`], the lockstep spin.
//! - [`session`]: the rule by which a reader of the state channel accepts, drops or
//!   restarts on a state (plant sessions, duplicate and out-of-order sequence numbers).
//!
//! With the `serde` feature, the messages and the vocabulary types derive `Serialize` and
//! `Deserialize` (the recording's JSON is built on them), by the rules of [`json_rules`].
//!
//! Units are SI (metres, radians, newtons, seconds) and the frame is the robot's base frame
//! unless a field says otherwise.
#![warn(missing_docs)]

pub mod alloc_counter;
pub mod arm;
pub mod budget;
pub mod clock;
pub mod command;
pub mod inject;
#[cfg(feature = "serde")]
pub mod json_rules;
pub mod kinematics;
pub mod layout;
pub mod messages;
pub mod rt;
pub mod serve;
pub mod services;
pub mod session;
pub mod task;
