//! The zero-copy messages of the loop's iceoryx2 channels.
//!
//! Three channels of the loop and one beside it, each with one publisher (see
//! [`crate::services`]):
//!
//! | channel | publisher | message | subscribers |
//! |---|---|---|---|
//! | `state` | the plant (simulator or driver), once per tick | [`PlantStateMsg`] | controller, recogniser |
//! | `command` | the controller, once per state | [`CommandMsg`] | the plant |
//! | `intent` | the recogniser, once per state it processed | [`IntentMsg`] | controller (and the plant, which records it) |
//! | `truth` (optional) | the simulator only, once per tick right after the state | [`GroundTruthMsg`] | tools (the Zenoh bridge, monitors); nothing in the loop |
//!
//! The ground truth is what a simulator knows and a real robot does not (the operator's
//! sub-task and phase, the hand's force): a real driver does not publish it, and no process
//! of the loop reads it — it exists so that tools off the tick path (a monitor, a remote
//! recogniser's host) can score the loop while it runs.
//!
//! Every message is `#[repr(C)]`, fixed-size and free of pointers, so it lives in shared
//! memory as it is (iceoryx2's `ZeroCopySend`). Each type carries an explicit iceoryx2 type
//! name that ends in the contract version ([`CONTRACT_VERSION`]): a peer built against
//! another layout opens the service with another type name and iceoryx2 refuses the
//! connection, instead of reading garbage. The layout tests at the bottom of this file pin
//! size, alignment and every offset, so a change of layout cannot pass unnoticed — change
//! the layout, bump [`CONTRACT_VERSION`] and the type names together.
//!
//! Units are SI, times are nanoseconds of `CLOCK_MONOTONIC` (one clock for all processes of
//! the machine, [`crate::rt::monotonic_ns`]) or simulated seconds where a field says so;
//! the frame is the robot's base frame unless a field says otherwise.
//!
//! ```
//! use shm_types::messages::{command_mode, joint_status, CommandMsg, PlantStateMsg};
//! let mut state = PlantStateMsg::default(); // all zero
//! state.sequence = 42;
//! state.joint_status[2] = joint_status::HALTED | joint_status::BEYOND_LIMIT;
//! let command = CommandMsg { sequence: state.sequence, mode: command_mode::HALT, ..CommandMsg::default() };
//! assert!(!command.is_valid_velocity()); // a halt is not a velocity command
//! assert_eq!(std::mem::size_of::<PlantStateMsg>(), 408);
//! ```

use crate::arm::JOINTS;
use crate::task::{MAX_GESTEMES, MAX_TASK_STATES};
use iceoryx2::prelude::ZeroCopySend;

/// Version of the message contract; part of every type name.
pub const CONTRACT_VERSION: u32 = 3;

/// Ticks after the last command at which a realtime plant halts the arm (the driver's
/// watchdog, docs/DRIVER.md §6): the command answering state *L* drives the steps from
/// states *L* and *L* + 1; the step from *L* + `WATCHDOG_TICKS` is a halt.
pub const WATCHDOG_TICKS: u64 = 2;

/// Joint status bits of [`PlantStateMsg::joint_status`] (PowerCube-style), the single
/// definition used by the plant and the controller.
pub mod joint_status {
    /// The module is halted: by a halt command (or a refused command), or at a limit.
    pub const HALTED: u32 = 1 << 0;
    /// The module is moving (|velocity| > 1e-9 rad/s).
    pub const MOTION: u32 = 1 << 1;
    /// The module stands at (or was driven against) a position limit.
    pub const BEYOND_LIMIT: u32 = 1 << 2;
    /// The tick's command for this module was refused (not finite); it was halted instead.
    pub const ERROR: u32 = 1 << 3;
}

/// Bits of [`PlantStateMsg::sensor_status`] (JR3-style): per axis Fx Fy Fz Mx My Mz, bit
/// *a* saturated, bit 8 + *a* near saturation.
pub mod sensor_status {
    /// Every axis's saturated bit (bits 0–5): the reading is clipped, the wrench unusable.
    pub const SATURATED: u32 = 0x3F;
    /// Every axis's near-saturation bit (bits 8–13).
    pub const NEAR_SATURATION: u32 = 0x3F << 8;

    /// The saturated bit of axis `axis` (0–5).
    pub const fn saturated(axis: usize) -> u32 {
        1 << axis
    }

    /// The near-saturation bit of axis `axis` (0–5).
    pub const fn near_saturation(axis: usize) -> u32 {
        1 << (8 + axis)
    }
}

/// Bits of [`PlantStateMsg::flags`].
pub mod state_flags {
    /// The last state of the run: the plant stops after it (subscribers may exit).
    pub const END_OF_RUN: u32 = 1 << 0;
    /// The plant's emergency stop is pressed.
    pub const EMERGENCY_STOP: u32 = 1 << 1;
    /// The plant halted this tick because the newest command was too old (watchdog).
    pub const WATCHDOG_HALT: u32 = 1 << 2;
}

/// Values of [`GroundTruthMsg::phase`]: what the (simulated) operator is doing.
pub mod truth_phase {
    /// Following the script's path.
    pub const FOLLOWING: u32 = 0;
    /// Off the path on purpose (a deviation episode, the way back included).
    pub const DEVIATING: u32 = 1;
    /// Bringing the tool to the path's start (at start-up, and after the script's end).
    pub const RETURNING: u32 = 2;
    /// Done, holding still (a script that does not repeat).
    pub const DONE: u32 = 3;

    /// The phase as a word (`following`, `deviating`, `returning`, `done`); `unknown` for
    /// a value outside the contract (a reader of the network sees any bits).
    pub const fn name(phase: u32) -> &'static str {
        match phase {
            FOLLOWING => "following",
            DEVIATING => "deviating",
            RETURNING => "returning",
            DONE => "done",
            _ => "unknown",
        }
    }
}

/// Values of [`CommandMsg::mode`].
pub mod command_mode {
    /// Run the joints at the joint velocities.
    pub const VELOCITY: u32 = 0;
    /// Stop every joint now (the joint velocities are zero).
    pub const HALT: u32 = 1;
}

/// The plant's state after one tick: what the plant publishes on `state`.
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(deny_unknown_fields))]
#[type_name("teleop::PlantState::v3")]
#[repr(C)]
pub struct PlantStateMsg {
    /// Tick number, counting from 0 (the start-up state); +1 per tick.
    #[cfg_attr(feature = "serde", serde(with = "crate::json_rules::safe_u64"))]
    pub sequence: u64,
    /// `CLOCK_MONOTONIC` when the state was published, ns.
    #[cfg_attr(feature = "serde", serde(with = "crate::json_rules::safe_u64"))]
    pub publish_ns: u64,
    /// Simulated (plant) time of the state, s: `sequence · period`. The controller's and
    /// recogniser's time base.
    #[cfg_attr(feature = "serde", serde(with = "crate::json_rules::nullable"))]
    pub time: f64,
    /// The plant's tick period, s.
    #[cfg_attr(feature = "serde", serde(with = "crate::json_rules::nullable"))]
    pub period: f64,
    /// Joint positions, rad.
    #[cfg_attr(feature = "serde", serde(with = "crate::json_rules::nullable_array"))]
    pub joint_positions: [f64; JOINTS],
    /// Joint velocities, rad/s.
    #[cfg_attr(feature = "serde", serde(with = "crate::json_rules::nullable_array"))]
    pub joint_velocities: [f64; JOINTS],
    /// The velocity each module was commanded after clamping, rad/s (0 when halted).
    #[cfg_attr(feature = "serde", serde(with = "crate::json_rules::nullable_array"))]
    pub applied_commands: [f64; JOINTS],
    /// The force-torque reading of the output filter: force N then torque N·m, in the
    /// **sensor frame**, about the sensor's measuring point.
    #[cfg_attr(feature = "serde", serde(with = "crate::json_rules::nullable_array"))]
    pub wrench_sensor: [f64; 6],
    /// The same wrench moved to the tool point, in the **base frame**: N, N·m.
    #[cfg_attr(feature = "serde", serde(with = "crate::json_rules::nullable_array"))]
    pub wrench_tool_base: [f64; 6],
    /// Tool point position, base frame, m.
    #[cfg_attr(feature = "serde", serde(with = "crate::json_rules::nullable_array"))]
    pub tool_position: [f64; 3],
    /// Tool orientation (that of the flange), unit quaternion `[x, y, z, w]`, base frame.
    #[cfg_attr(feature = "serde", serde(with = "crate::json_rules::nullable_array"))]
    pub tool_orientation: [f64; 4],
    /// Age of the sensor reading at publication, s.
    #[cfg_attr(feature = "serde", serde(with = "crate::json_rules::nullable"))]
    pub sensor_age: f64,
    /// Joint status bits per module ([`joint_status`]).
    pub joint_status: [u32; JOINTS],
    /// The sensor's status bits ([`sensor_status`]: bit *a* saturated axis *a*, bit 8 + *a*
    /// near saturation, axes Fx Fy Fz Mx My Mz).
    pub sensor_status: u32,
    /// [`state_flags`] bits.
    pub flags: u32,
    /// The output filter's reading in raw counts, sensor frame (±16384 = full scale).
    pub raw_counts: [i16; 6],
    /// Which filter the reading is (JR3 filter 0…6).
    pub filter_id: u8,
    /// Explicit padding (zero).
    #[cfg_attr(feature = "serde", serde(skip))]
    pub _pad: [u8; 3],
    /// Commands the plant refused (non-finite, or in an unknown mode) since start-up.
    #[cfg_attr(feature = "serde", serde(with = "crate::json_rules::safe_u64"))]
    pub rejected_commands: u64,
    /// Identifies the plant's session: `CLOCK_MONOTONIC` ns when the plant (simulator or
    /// driver) started publishing. A restarted plant has a new session and counts its
    /// sequence numbers from 0 again; within one session sequence numbers only grow, so a
    /// reader rejects a smaller or repeated one as out of order or duplicate.
    #[cfg_attr(feature = "serde", serde(with = "crate::json_rules::safe_u64"))]
    pub session: u64,
    /// The identity of the arm the plant drives ([`crate::arm::ArmDescription::identity`]
    /// of its description file; never 0). The controller refuses a plant whose arm is not
    /// its own (contract v3).
    #[cfg_attr(feature = "serde", serde(with = "crate::json_rules::safe_u64"))]
    pub arm_id: u64,
}

/// The controller's answer to one state: what it publishes on `command`.
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(deny_unknown_fields))]
#[type_name("teleop::Command::v3")]
#[repr(C)]
pub struct CommandMsg {
    /// Sequence number of the state this command answers.
    #[cfg_attr(feature = "serde", serde(with = "crate::json_rules::safe_u64"))]
    pub sequence: u64,
    /// Simulated time of that state, s.
    #[cfg_attr(feature = "serde", serde(with = "crate::json_rules::nullable"))]
    pub time: f64,
    /// `CLOCK_MONOTONIC` when the controller received that state, ns.
    #[cfg_attr(feature = "serde", serde(with = "crate::json_rules::safe_u64"))]
    pub receive_ns: u64,
    /// `CLOCK_MONOTONIC` when the command was sent, ns.
    #[cfg_attr(feature = "serde", serde(with = "crate::json_rules::safe_u64"))]
    pub send_ns: u64,
    /// Joint velocities, rad/s; all zero in [`command_mode::HALT`]; always finite.
    #[cfg_attr(feature = "serde", serde(with = "crate::json_rules::nullable_array"))]
    pub joint_velocities: [f64; JOINTS],
    /// [`command_mode`] value ([`CommandMsg::mode`] reads it as a
    /// [`crate::command::CommandMode`]).
    pub mode: u32,
    /// Why the command is a halt ([`crate::command::reason`] bits; [`CommandMsg::reasons`]
    /// reads them as [`crate::command::Reasons`]); 0 for a velocity command.
    pub reasons: u32,
    /// Sequence number of the intent the controller used (`u64::MAX` = none). A refused
    /// intent is never used (see [`CommandMsg::refused_intents`]).
    #[cfg_attr(feature = "serde", serde(with = "crate::json_rules::none_sequence"))]
    pub intent_sequence: u64,
    /// The weight of the virtual fixture in this command as the controller applied it,
    /// 0…1: 0 is plain admittance (no fixture, or its intent faded out), 1 the full
    /// fixture. What a test observes instead of recomputing the fade.
    #[cfg_attr(feature = "serde", serde(with = "crate::json_rules::nullable"))]
    pub fixture_weight: f64,
    /// Intents the controller refused (non-finite or out-of-range probabilities, another
    /// session's, contract-violating counts) since start-up.
    #[cfg_attr(feature = "serde", serde(with = "crate::json_rules::safe_u64"))]
    pub refused_intents: u64,
    /// The controller's ticks whose work went past its per-tick budget, since start-up.
    #[cfg_attr(feature = "serde", serde(with = "crate::json_rules::safe_u64"))]
    pub budget_overruns: u64,
}

/// The recogniser's estimate after one state: what it publishes on `intent`.
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(deny_unknown_fields))]
#[type_name("teleop::Intent::v3")]
#[repr(C)]
pub struct IntentMsg {
    /// Sequence number of the state this estimate was computed from.
    #[cfg_attr(feature = "serde", serde(with = "crate::json_rules::safe_u64"))]
    pub sequence: u64,
    /// Simulated time of that state, s.
    #[cfg_attr(feature = "serde", serde(with = "crate::json_rules::nullable"))]
    pub time: f64,
    /// `CLOCK_MONOTONIC` when the intent was sent, ns.
    #[cfg_attr(feature = "serde", serde(with = "crate::json_rules::safe_u64"))]
    pub send_ns: u64,
    /// Work done for this sample before it was sent, ns: the LHMM update and any deferred
    /// work (a CUSUM replay's share) done in this tick. The work after the send (the
    /// warm-up) is in the next intent's [`IntentMsg::previous_work_ns`].
    #[cfg_attr(feature = "serde", serde(with = "crate::json_rules::safe_u64"))]
    pub compute_ns: u64,
    /// Probability of each task state; entries at and beyond `state_count` are zero.
    #[cfg_attr(feature = "serde", serde(with = "crate::json_rules::nullable_array"))]
    pub state_probs: [f64; MAX_TASK_STATES],
    /// Normalised probability of each gesteme; entries at and beyond `gesteme_count` are 0.
    #[cfg_attr(feature = "serde", serde(with = "crate::json_rules::nullable_array"))]
    pub gesteme_probs: [f64; MAX_GESTEMES],
    /// The task HMM's c_t, the unnormalised likelihood of the newest symbol (1 before the
    /// first symbol).
    #[cfg_attr(feature = "serde", serde(with = "crate::json_rules::nullable"))]
    pub confidence: f64,
    /// Symbols processed since the stream started.
    #[cfg_attr(feature = "serde", serde(with = "crate::json_rules::safe_u64"))]
    pub symbols: u64,
    /// States superseded, since start-up: skipped because a newer one was already waiting
    /// when the recogniser read (it fell behind).
    #[cfg_attr(feature = "serde", serde(with = "crate::json_rules::safe_u64"))]
    pub superseded_states: u64,
    /// Number of task states of the model.
    pub state_count: u32,
    /// Number of gestemes of the model.
    pub gesteme_count: u32,
    /// Most probable task state. Before the first symbol (`symbols == 0`) it is the task
    /// prior's most probable state, the trained order's first sub-task: the recogniser's
    /// belief with no evidence yet (`state_probs` then hold the prior) — unless the model
    /// has the place cue and the stream began far from the task's start (a recogniser
    /// restarted mid-task): then the sub-task nearest the tool, `state_probs` the place
    /// weights there.
    pub most_probable: u32,
    /// The winning gesteme.
    pub gesteme: u32,
    /// 1 when a CUSUM alarm (a gesteme restart) fired on this state, else 0.
    pub cusum_alarm: u32,
    /// 1 when this sample's work finished within the recogniser's per-tick budget, 0 when
    /// it overran (see [`IntentMsg::budget_overruns`]).
    pub deadline_met: u32,
    /// ln P(O₁…O_t), the task layer's log-likelihood of every symbol so far (Σ ln c_t; 0
    /// before the first symbol). With [`IntentMsg::state_probs`] it gives each state's
    /// unnormalised log-likelihood ln P(O₁…O_t, q_t = i) (the paper's Fig. 13, top).
    #[cfg_attr(feature = "serde", serde(with = "crate::json_rules::nullable"))]
    pub log_likelihood: f64,
    /// The CUSUM detector's statistic g_t ≥ 0, the summed drops of ln c_t below its running
    /// mean (0 when the recogniser restarts gestemes by another scheme); an alarm fires, and
    /// g restarts at 0, when it exceeds the threshold h.
    #[cfg_attr(feature = "serde", serde(with = "crate::json_rules::nullable"))]
    pub cusum_statistic: f64,
    /// The newest state whose sample the estimate has fully taken in: `sequence` unless
    /// work was deferred (a CUSUM replay spread over ticks), or a rejected state repeats an
    /// older estimate. `u64::MAX` before any.
    #[cfg_attr(feature = "serde", serde(with = "crate::json_rules::none_sequence"))]
    pub evidence_sequence: u64,
    /// How old the estimate's evidence is: the simulated time of `sequence` minus that of
    /// `evidence_sequence`, s (0 when up to date).
    #[cfg_attr(feature = "serde", serde(with = "crate::json_rules::nullable"))]
    pub evidence_age: f64,
    /// Ticks whose work went past the per-tick budget, since start-up (each one's intent
    /// has `deadline_met` 0).
    #[cfg_attr(feature = "serde", serde(with = "crate::json_rules::safe_u64"))]
    pub budget_overruns: u64,
    /// States the recogniser never saw, since start-up: lost to the subscriber buffer's
    /// overflow (gaps in the sequence numbers that no superseded state explains).
    #[cfg_attr(feature = "serde", serde(with = "crate::json_rules::safe_u64"))]
    pub lost_states: u64,
    /// Buffered symbols still waiting to be replayed (deferred work) when this intent left.
    #[cfg_attr(feature = "serde", serde(with = "crate::json_rules::safe_u64"))]
    pub deferred_symbols: u64,
    /// All work of the previous processed tick, ns: its update, deferred work and the
    /// warm-up after its send — what the per-tick budget accounts.
    #[cfg_attr(feature = "serde", serde(with = "crate::json_rules::safe_u64"))]
    pub previous_work_ns: u64,
}

/// What the simulator knows about one state and a real plant does not: what it publishes
/// on `truth`, once per tick right after the state it belongs to (optional: a real driver
/// need not publish it, and nothing in the loop reads it).
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(deny_unknown_fields))]
#[type_name("teleop::GroundTruth::v3")]
#[repr(C)]
pub struct GroundTruthMsg {
    /// Sequence number of the state this truth belongs to ([`PlantStateMsg::sequence`]).
    #[cfg_attr(feature = "serde", serde(with = "crate::json_rules::safe_u64"))]
    pub sequence: u64,
    /// The session of that state ([`PlantStateMsg::session`]): a reader pairs truth and
    /// state by (session, sequence).
    #[cfg_attr(feature = "serde", serde(with = "crate::json_rules::safe_u64"))]
    pub session: u64,
    /// Simulated time of that state, s.
    #[cfg_attr(feature = "serde", serde(with = "crate::json_rules::nullable"))]
    pub time: f64,
    /// The operator's hand force on the tool, **base frame**, N.
    #[cfg_attr(feature = "serde", serde(with = "crate::json_rules::nullable_array"))]
    pub hand_force: [f64; 3],
    /// The point the hand pulls the tool towards, **base frame**, m.
    #[cfg_attr(feature = "serde", serde(with = "crate::json_rules::nullable_array"))]
    pub intent_point: [f64; 3],
    /// The true wrench on the sensor this tick (no bias, noise or filter): force N then
    /// torque N·m, **sensor frame**, about the sensor's measuring point.
    #[cfg_attr(feature = "serde", serde(with = "crate::json_rules::nullable_array"))]
    pub true_wrench: [f64; 6],
    /// The scene's contact force on the tool, **base frame**, N (0 without contact).
    #[cfg_attr(feature = "serde", serde(with = "crate::json_rules::nullable_array"))]
    pub contact_force: [f64; 3],
    /// Smallest distance from the tool ball to the scene, m (+∞ when the scene is empty).
    #[cfg_attr(feature = "serde", serde(with = "crate::json_rules::nullable"))]
    pub clearance: f64,
    /// Ticks with at least one contact, since the plant started.
    #[cfg_attr(feature = "serde", serde(with = "crate::json_rules::safe_u64"))]
    pub contact_ticks: u64,
    /// Touches since the plant started: ticks whose contact follows a tick without one.
    #[cfg_attr(feature = "serde", serde(with = "crate::json_rules::safe_u64"))]
    pub contact_events: u64,
    /// The task state (sub-task) the operator performs: an index into the task
    /// description's states, −1 when none (returning, done).
    pub sub_task: i32,
    /// The gesteme the operator performs (an index into the task's gestemes), −1 when none.
    pub gesteme: i32,
    /// The operator script's entry, −1 when none.
    pub script_entry: i32,
    /// The operator's phase ([`truth_phase`]).
    pub phase: u32,
    /// Scene shapes the tool touches this tick.
    pub contacts: u32,
    /// Explicit padding (zero).
    #[cfg_attr(feature = "serde", serde(skip))]
    pub _pad: [u8; 4],
}

impl GroundTruthMsg {
    /// Whether the operator follows a sub-task: phase [`truth_phase::FOLLOWING`] with a
    /// sub-task (the ticks on which a recogniser is scored).
    pub fn is_following(&self) -> bool {
        self.phase == truth_phase::FOLLOWING && self.sub_task >= 0
    }
}

macro_rules! zeroed_default {
    ($($t:ty),*) => {$(
        impl Default for $t {
            fn default() -> Self {
                // SAFETY: every field is an integer, a float or an array of them; the
                // all-zero bit pattern is a valid value of each.
                unsafe { core::mem::zeroed() }
            }
        }
    )*};
}
zeroed_default!(PlantStateMsg, CommandMsg, IntentMsg, GroundTruthMsg);

impl CommandMsg {
    /// Whether this is a velocity command whose velocities are all finite.
    pub fn is_valid_velocity(&self) -> bool {
        self.mode == command_mode::VELOCITY && self.joint_velocities.iter().all(|v| v.is_finite())
    }
}

impl PlantStateMsg {
    /// The sensor reports a saturated axis ([`sensor_status::SATURATED`]).
    pub fn wrench_saturated(&self) -> bool {
        self.sensor_status & sensor_status::SATURATED != 0
    }

    /// A [`state_flags`] bit (or any of several) is set.
    pub fn has_flag(&self, flag: u32) -> bool {
        self.flags & flag != 0
    }
}

impl IntentMsg {
    /// The task states' probabilities: the first `state_count` entries (all of
    /// [`IntentMsg::state_probs`] if the count is out of range — a reader checks the count
    /// against its task before trusting these).
    pub fn probabilities(&self) -> &[f64] {
        let n = self.state_count as usize;
        &self.state_probs[..if n <= MAX_TASK_STATES {
            n
        } else {
            MAX_TASK_STATES
        }]
    }

    /// The gestemes' probabilities: the first `gesteme_count` entries (all of
    /// [`IntentMsg::gesteme_probs`] if the count is out of range).
    pub fn gesteme_probabilities(&self) -> &[f64] {
        let n = self.gesteme_count as usize;
        &self.gesteme_probs[..if n <= MAX_GESTEMES { n } else { MAX_GESTEMES }]
    }

    /// Whether a CUSUM alarm (a gesteme restart) fired on this state.
    pub fn cusum_alarmed(&self) -> bool {
        self.cusum_alarm != 0
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use core::mem::{align_of, offset_of, size_of};
    use iceoryx2::prelude::ZeroCopySend;

    #[test]
    fn plant_state_layout_is_pinned() {
        type M = PlantStateMsg;
        assert_eq!(size_of::<M>(), 408);
        assert_eq!(align_of::<M>(), 8);
        let offsets = [
            offset_of!(M, sequence),
            offset_of!(M, publish_ns),
            offset_of!(M, time),
            offset_of!(M, period),
            offset_of!(M, joint_positions),
            offset_of!(M, joint_velocities),
            offset_of!(M, applied_commands),
            offset_of!(M, wrench_sensor),
            offset_of!(M, wrench_tool_base),
            offset_of!(M, tool_position),
            offset_of!(M, tool_orientation),
            offset_of!(M, sensor_age),
            offset_of!(M, joint_status),
            offset_of!(M, sensor_status),
            offset_of!(M, flags),
            offset_of!(M, raw_counts),
            offset_of!(M, filter_id),
            offset_of!(M, _pad),
            offset_of!(M, rejected_commands),
            offset_of!(M, session),
            offset_of!(M, arm_id),
        ];
        assert_eq!(
            offsets,
            [
                0, 8, 16, 24, 32, 80, 128, 176, 224, 272, 296, 328, 336, 360, 364, 368, 380, 381,
                384, 392, 400
            ]
        );
    }

    #[test]
    fn command_layout_is_pinned() {
        type M = CommandMsg;
        assert_eq!(size_of::<M>(), 120);
        assert_eq!(align_of::<M>(), 8);
        let offsets = [
            offset_of!(M, sequence),
            offset_of!(M, time),
            offset_of!(M, receive_ns),
            offset_of!(M, send_ns),
            offset_of!(M, joint_velocities),
            offset_of!(M, mode),
            offset_of!(M, reasons),
            offset_of!(M, intent_sequence),
            offset_of!(M, fixture_weight),
            offset_of!(M, refused_intents),
            offset_of!(M, budget_overruns),
        ];
        assert_eq!(offsets, [0, 8, 16, 24, 32, 80, 84, 88, 96, 104, 112]);
    }

    #[test]
    fn intent_layout_is_pinned() {
        type M = IntentMsg;
        assert_eq!(size_of::<M>(), 528);
        assert_eq!(align_of::<M>(), 8);
        let offsets = [
            offset_of!(M, sequence),
            offset_of!(M, time),
            offset_of!(M, send_ns),
            offset_of!(M, compute_ns),
            offset_of!(M, state_probs),
            offset_of!(M, gesteme_probs),
            offset_of!(M, confidence),
            offset_of!(M, symbols),
            offset_of!(M, superseded_states),
            offset_of!(M, state_count),
            offset_of!(M, gesteme_count),
            offset_of!(M, most_probable),
            offset_of!(M, gesteme),
            offset_of!(M, cusum_alarm),
            offset_of!(M, deadline_met),
            offset_of!(M, log_likelihood),
            offset_of!(M, cusum_statistic),
            offset_of!(M, evidence_sequence),
            offset_of!(M, evidence_age),
            offset_of!(M, budget_overruns),
            offset_of!(M, lost_states),
            offset_of!(M, deferred_symbols),
            offset_of!(M, previous_work_ns),
        ];
        assert_eq!(
            offsets,
            [
                0, 8, 16, 24, 32, 160, 416, 424, 432, 440, 444, 448, 452, 456, 460, 464, 472, 480,
                488, 496, 504, 512, 520
            ]
        );
    }

    #[test]
    fn ground_truth_layout_is_pinned() {
        type M = GroundTruthMsg;
        assert_eq!(size_of::<M>(), 192);
        assert_eq!(align_of::<M>(), 8);
        let offsets = [
            offset_of!(M, sequence),
            offset_of!(M, session),
            offset_of!(M, time),
            offset_of!(M, hand_force),
            offset_of!(M, intent_point),
            offset_of!(M, true_wrench),
            offset_of!(M, contact_force),
            offset_of!(M, clearance),
            offset_of!(M, contact_ticks),
            offset_of!(M, contact_events),
            offset_of!(M, sub_task),
            offset_of!(M, gesteme),
            offset_of!(M, script_entry),
            offset_of!(M, phase),
            offset_of!(M, contacts),
            offset_of!(M, _pad),
        ];
        assert_eq!(
            offsets,
            [0, 8, 16, 24, 48, 72, 120, 144, 152, 160, 168, 172, 176, 180, 184, 188]
        );
    }

    #[test]
    fn truth_phases_have_words_and_following_needs_a_sub_task() {
        let words = [
            truth_phase::FOLLOWING,
            truth_phase::DEVIATING,
            truth_phase::RETURNING,
            truth_phase::DONE,
            7,
        ]
        .map(truth_phase::name);
        assert_eq!(
            words,
            ["following", "deviating", "returning", "done", "unknown"]
        );
        let mut t = GroundTruthMsg {
            sub_task: 2,
            ..GroundTruthMsg::default()
        };
        assert!(t.is_following());
        t.sub_task = -1; // following nothing (between sub-tasks): not scored
        assert!(!t.is_following());
        t.sub_task = 2;
        t.phase = truth_phase::DEVIATING;
        assert!(!t.is_following());
    }

    #[test]
    fn type_names_carry_the_contract_version() {
        // SAFETY: type_name only returns the derive's string literal.
        let names = unsafe {
            [
                PlantStateMsg::type_name(),
                CommandMsg::type_name(),
                IntentMsg::type_name(),
                GroundTruthMsg::type_name(),
            ]
        };
        for name in names {
            assert!(name.starts_with("teleop::"), "{name}");
            assert!(name.ends_with(&format!("::v{CONTRACT_VERSION}")), "{name}");
        }
    }

    #[test]
    fn joint_status_bits_are_distinct() {
        let bits = [
            joint_status::HALTED,
            joint_status::MOTION,
            joint_status::BEYOND_LIMIT,
            joint_status::ERROR,
        ];
        assert_eq!(bits.iter().fold(0, |a, b| a | b), 0b1111);
    }

    #[test]
    fn accessors_read_the_counted_entries_and_the_bits() {
        let mut i = IntentMsg {
            state_count: 3,
            gesteme_count: 2,
            ..IntentMsg::default()
        };
        i.state_probs[..4].copy_from_slice(&[0.2, 0.3, 0.5, 9.0]);
        assert_eq!(i.probabilities(), [0.2, 0.3, 0.5]);
        assert_eq!(i.gesteme_probabilities().len(), 2);
        i.state_count = u32::MAX; // out of range: clamped, never a panic
        assert_eq!(i.probabilities().len(), MAX_TASK_STATES);
        let mut s = PlantStateMsg::default();
        assert!(!s.wrench_saturated());
        s.sensor_status = sensor_status::near_saturation(2);
        assert!(!s.wrench_saturated());
        s.sensor_status |= sensor_status::saturated(5);
        assert!(s.wrench_saturated());
        s.flags = state_flags::EMERGENCY_STOP;
        assert!(s.has_flag(state_flags::EMERGENCY_STOP) && !s.has_flag(state_flags::END_OF_RUN));
    }

    #[test]
    fn defaults_are_zero_and_validity_checks_mode_and_finiteness() {
        let mut c = CommandMsg::default();
        assert_eq!(c.sequence, 0);
        assert!(c.is_valid_velocity());
        c.joint_velocities[2] = f64::NAN;
        assert!(!c.is_valid_velocity());
        c.joint_velocities[2] = 0.0;
        c.mode = command_mode::HALT;
        assert!(!c.is_valid_velocity());
    }
}
