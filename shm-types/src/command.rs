//! The command vocabulary of the contract: how a plant is to treat a command
//! ([`CommandMode`]), the command in domain terms ([`JointCommand`]) and why a command is a
//! halt ([`Reasons`], bits in [`reason`]).
//!
//! [`CommandMsg`] carries these as raw `u32` fields (its layout is the contract); the typed
//! accessors [`CommandMsg::mode`] and [`CommandMsg::reasons`] read them back, refusing an
//! unknown mode instead of guessing.
//!
//! ```
//! use shm_types::command::{CommandMode, JointCommand, Reasons};
//! use shm_types::messages::{command_mode, CommandMsg};
//! let msg = CommandMsg { mode: command_mode::HALT, reasons: Reasons::STALE_SENSOR.bits(), ..CommandMsg::default() };
//! assert_eq!(msg.mode(), Ok(CommandMode::Halt));
//! assert!(msg.reasons().contains(Reasons::STALE_SENSOR));
//! assert_eq!(msg.reasons().names().collect::<Vec<_>>(), ["stale_sensor"]);
//! let garbage = CommandMsg { mode: 7, ..CommandMsg::default() };
//! assert!(garbage.mode().is_err());
//! assert_eq!(JointCommand::halt().mode, CommandMode::Halt);
//! ```

use crate::arm::JOINTS;
use crate::messages::{command_mode, CommandMsg};

/// How the plant is to treat a command.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(rename_all = "snake_case"))]
pub enum CommandMode {
    /// Run the joints at the joint velocities ([`command_mode::VELOCITY`] on the wire).
    #[default]
    Velocity,
    /// Stop every joint now; the joint velocities are zero and the reasons say why
    /// ([`command_mode::HALT`] on the wire).
    Halt,
    /// The command was refused before it reached the motors (an unknown mode, a velocity
    /// that is not finite; docs/DRIVER.md §7): every joint stops and reports `ERROR`. No
    /// controller sends it: it is what a plant makes of a command it refused, and the
    /// refusal is counted by whoever refused it.
    Refused,
}

/// A [`CommandMsg::mode`] that is none of the [`command_mode`] values.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
#[error("command mode {0} is unknown (VELOCITY = 0, HALT = 1)")]
pub struct UnknownCommandMode(pub u32);

impl CommandMode {
    /// The mode of a [`CommandMsg::mode`] value; an unknown value is an error (a plant
    /// refuses such a command, [`CommandMode::Refused`]).
    pub fn from_wire(mode: u32) -> Result<CommandMode, UnknownCommandMode> {
        match mode {
            command_mode::VELOCITY => Ok(CommandMode::Velocity),
            command_mode::HALT => Ok(CommandMode::Halt),
            other => Err(UnknownCommandMode(other)),
        }
    }

    /// The value of [`CommandMsg::mode`] for this mode. [`CommandMode::Refused`] has no
    /// value of its own and goes out as a halt (what it means to the motors).
    pub fn wire(self) -> u32 {
        match self {
            CommandMode::Velocity => command_mode::VELOCITY,
            CommandMode::Halt | CommandMode::Refused => command_mode::HALT,
        }
    }
}

/// Why a command is a halt: a set of the bits of [`reason`] (bitflags-style; bits this
/// build does not know are kept, so a newer controller's reasons survive a round trip).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(transparent))]
#[repr(transparent)]
pub struct Reasons(u32);

impl Reasons {
    /// No reason: a velocity command.
    pub const NONE: Reasons = Reasons(0);
    /// A force or torque component is NaN or infinite.
    pub const NONFINITE_WRENCH: Reasons = Reasons(1 << 0);
    /// The sensor reports saturation, or the wrench exceeds the configured maxima.
    pub const SATURATED_WRENCH: Reasons = Reasons(1 << 1);
    /// The sensor data are older than the configured limit (or the age is not finite).
    pub const STALE_SENSOR: Reasons = Reasons(1 << 2);
    /// A joint reports a status bit of the halted mask (by default halted, error, beyond
    /// limit).
    pub const JOINT_HALTED: Reasons = Reasons(1 << 3);
    /// The emergency stop is pressed.
    pub const EMERGENCY_STOP: Reasons = Reasons(1 << 4);
    /// A joint position or velocity is NaN or infinite.
    pub const NONFINITE_JOINT_STATE: Reasons = Reasons(1 << 5);
    /// The state's sequence number does not increase, or its time is not finite or goes
    /// back.
    pub const OUT_OF_ORDER: Reasons = Reasons(1 << 6);
    /// The computed command was not finite (a defect caught by the last check; never sent).
    pub const NONFINITE_COMMAND: Reasons = Reasons(1 << 7);

    /// The set of `bits`, unknown bits included.
    pub const fn from_bits(bits: u32) -> Reasons {
        Reasons(bits)
    }

    /// The bits, as [`CommandMsg::reasons`] carries them.
    pub const fn bits(self) -> u32 {
        self.0
    }

    /// No reason set.
    pub const fn is_empty(self) -> bool {
        self.0 == 0
    }

    /// Every bit of `other` is set.
    pub const fn contains(self, other: Reasons) -> bool {
        self.0 & other.0 == other.0
    }

    /// Some bit of `other` is set.
    pub const fn intersects(self, other: Reasons) -> bool {
        self.0 & other.0 != 0
    }

    /// The bits set that are none of [`reason::ALL`].
    pub const fn unknown_bits(self) -> u32 {
        let mut known = 0;
        let mut i = 0;
        while i < reason::COUNT {
            known |= reason::ALL[i].0;
            i += 1;
        }
        self.0 & !known
    }

    /// The names of the known reasons set, lowest bit first.
    pub fn names(self) -> impl Iterator<Item = &'static str> {
        reason::names(self.0)
    }
}

impl core::ops::BitOr for Reasons {
    type Output = Reasons;
    fn bitor(self, other: Reasons) -> Reasons {
        Reasons(self.0 | other.0)
    }
}

impl core::ops::BitOrAssign for Reasons {
    fn bitor_assign(&mut self, other: Reasons) {
        self.0 |= other.0;
    }
}

/// The reason bits of [`CommandMsg::reasons`] (and [`JointCommand::reasons`]) as `u32`
/// constants, with their names: the single definition, which [`Reasons`] wraps.
pub mod reason {
    use super::Reasons;

    /// See [`Reasons::NONFINITE_WRENCH`].
    pub const NONFINITE_WRENCH: u32 = Reasons::NONFINITE_WRENCH.bits();
    /// See [`Reasons::SATURATED_WRENCH`].
    pub const SATURATED_WRENCH: u32 = Reasons::SATURATED_WRENCH.bits();
    /// See [`Reasons::STALE_SENSOR`].
    pub const STALE_SENSOR: u32 = Reasons::STALE_SENSOR.bits();
    /// See [`Reasons::JOINT_HALTED`].
    pub const JOINT_HALTED: u32 = Reasons::JOINT_HALTED.bits();
    /// See [`Reasons::EMERGENCY_STOP`].
    pub const EMERGENCY_STOP: u32 = Reasons::EMERGENCY_STOP.bits();
    /// See [`Reasons::NONFINITE_JOINT_STATE`].
    pub const NONFINITE_JOINT_STATE: u32 = Reasons::NONFINITE_JOINT_STATE.bits();
    /// See [`Reasons::OUT_OF_ORDER`].
    pub const OUT_OF_ORDER: u32 = Reasons::OUT_OF_ORDER.bits();
    /// See [`Reasons::NONFINITE_COMMAND`].
    pub const NONFINITE_COMMAND: u32 = Reasons::NONFINITE_COMMAND.bits();

    /// Every reason, in bit order, with its name (for reports and logs).
    pub const ALL: [(u32, &str); COUNT] = [
        (NONFINITE_WRENCH, "nonfinite_wrench"),
        (SATURATED_WRENCH, "saturated_wrench"),
        (STALE_SENSOR, "stale_sensor"),
        (JOINT_HALTED, "joint_halted"),
        (EMERGENCY_STOP, "emergency_stop"),
        (NONFINITE_JOINT_STATE, "nonfinite_joint_state"),
        (OUT_OF_ORDER, "out_of_order"),
        (NONFINITE_COMMAND, "nonfinite_command"),
    ];

    /// The number of reasons.
    pub const COUNT: usize = 8;

    /// The names of the bits set in `reasons`, lowest bit first.
    pub fn names(reasons: u32) -> impl Iterator<Item = &'static str> {
        ALL.iter()
            .filter(move |(bit, _)| reasons & bit != 0)
            .map(|(_, name)| *name)
    }
}

/// One tick's command in domain terms: the controller's answer to one state, and what a
/// plant applies. Its wire form is [`CommandMsg`] (which adds time stamps and counters).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct JointCommand {
    /// Sequence number of the state this answers (0 for a command built by hand).
    #[cfg_attr(feature = "serde", serde(with = "crate::json_rules::safe_u64"))]
    pub sequence: u64,
    /// Simulated time of that state, s.
    #[cfg_attr(feature = "serde", serde(with = "crate::json_rules::nullable"))]
    pub time: f64,
    /// Velocity, halt, or refused.
    pub mode: CommandMode,
    /// Joint velocities, rad/s (all zero unless [`CommandMode::Velocity`]).
    #[cfg_attr(feature = "serde", serde(with = "crate::json_rules::nullable_array"))]
    pub joint_velocities: [f64; JOINTS],
    /// Why the command is a halt ([`reason`] bits; [`JointCommand::reason_set`]); 0 for a
    /// velocity command.
    pub reasons: u32,
    /// The fixture's weight in this command as applied, 0…1 (0 on a halt).
    #[cfg_attr(feature = "serde", serde(with = "crate::json_rules::nullable"))]
    pub fixture_weight: f64,
}

impl JointCommand {
    /// A velocity command.
    pub fn velocity(joint_velocities: [f64; JOINTS]) -> JointCommand {
        JointCommand {
            mode: CommandMode::Velocity,
            joint_velocities,
            ..JointCommand::default()
        }
    }

    /// A halt (no reason given).
    pub fn halt() -> JointCommand {
        JointCommand {
            mode: CommandMode::Halt,
            ..JointCommand::default()
        }
    }

    /// A refused command: a halt whose joints report `ERROR`.
    pub fn refused() -> JointCommand {
        JointCommand {
            mode: CommandMode::Refused,
            ..JointCommand::default()
        }
    }

    /// [`JointCommand::reasons`] as a typed set.
    pub fn reason_set(&self) -> Reasons {
        Reasons::from_bits(self.reasons)
    }
}

impl CommandMsg {
    /// The mode, or why it is none (an unknown value is refused, never guessed).
    pub fn mode(&self) -> Result<CommandMode, UnknownCommandMode> {
        CommandMode::from_wire(self.mode)
    }

    /// Why the command is a halt, as a typed set.
    pub fn reasons(&self) -> Reasons {
        Reasons::from_bits(self.reasons)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn modes_round_trip_through_the_wire_and_unknown_ones_are_refused() {
        for mode in [CommandMode::Velocity, CommandMode::Halt] {
            assert_eq!(CommandMode::from_wire(mode.wire()), Ok(mode));
        }
        assert_eq!(CommandMode::Refused.wire(), command_mode::HALT);
        assert_eq!(CommandMode::from_wire(2), Err(UnknownCommandMode(2)));
        assert_eq!(
            UnknownCommandMode(9).to_string(),
            "command mode 9 is unknown (VELOCITY = 0, HALT = 1)"
        );
    }

    #[test]
    fn reasons_are_distinct_bits_with_names_and_unknown_bits_are_kept() {
        let mut all = 0;
        for (bit, _) in reason::ALL {
            assert_eq!(bit.count_ones(), 1);
            assert_eq!(all & bit, 0);
            all |= bit;
        }
        assert_eq!(all, 0xFF);
        let mut r = Reasons::STALE_SENSOR;
        r |= Reasons::OUT_OF_ORDER;
        assert!(r.contains(Reasons::STALE_SENSOR) && !r.contains(Reasons::EMERGENCY_STOP));
        assert!(r.intersects(Reasons::STALE_SENSOR | Reasons::EMERGENCY_STOP));
        assert_eq!(
            r.names().collect::<Vec<_>>(),
            ["stale_sensor", "out_of_order"]
        );
        let odd = Reasons::from_bits(1 << 20 | reason::JOINT_HALTED);
        assert_eq!(odd.unknown_bits(), 1 << 20);
        assert_eq!(odd.names().collect::<Vec<_>>(), ["joint_halted"]);
        assert!(Reasons::NONE.is_empty() && Reasons::NONE.unknown_bits() == 0);
    }

    #[test]
    fn constructors_say_what_they_build() {
        assert_eq!(JointCommand::halt().joint_velocities, [0.0; JOINTS]);
        assert_eq!(JointCommand::refused().mode, CommandMode::Refused);
        let v = JointCommand::velocity([0.1; JOINTS]);
        assert_eq!(
            (v.mode, v.reasons, v.reason_set()),
            (CommandMode::Velocity, 0, Reasons::NONE)
        );
    }
}
