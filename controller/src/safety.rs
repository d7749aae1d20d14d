//! Safety: why a tick was answered with a zero-velocity command, and how often.
//!
//! A tick is *rejected* when any check fails; the command is then zero joint velocity in
//! [`CommandMode::Halt`](crate::CommandMode::Halt) and its `reasons` field holds every
//! failed check as a bit (constants in [`reason`]). Each reason is counted separately in
//! [`RejectionCounters`], so a tick with two reasons counts once under each and once in
//! `rejected_ticks`.

/// Reason bits of a zero-velocity command (bitflags-style `u32` constants).
pub mod reason {
    /// A force or torque component is NaN or infinite.
    pub const NONFINITE_WRENCH: u32 = 1 << 0;
    /// The sensor reports saturation, or the wrench exceeds the configured maxima.
    pub const SATURATED_WRENCH: u32 = 1 << 1;
    /// The sensor data are older than the configured limit (or the age is not finite).
    pub const STALE_SENSOR: u32 = 1 << 2;
    /// A joint reports a status bit of the halted mask (by default halted, error, beyond limit).
    pub const JOINT_HALTED: u32 = 1 << 3;
    /// The emergency stop is pressed.
    pub const EMERGENCY_STOP: u32 = 1 << 4;
    /// A joint position or velocity is NaN or infinite.
    pub const NONFINITE_JOINT_STATE: u32 = 1 << 5;
    /// The state's sequence number does not increase, or its time is not finite or goes back.
    pub const OUT_OF_ORDER: u32 = 1 << 6;
    /// The computed command was not finite (a defect caught by the last check; never sent).
    pub const NONFINITE_COMMAND: u32 = 1 << 7;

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

/// Joint status bits the controller reads: the single definition of the loop's contract
/// (`shm_types::messages::joint_status`), re-exported.
pub use shm_types::messages::joint_status;

/// How many ticks were answered, and how many were rejected for each reason.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct RejectionCounters {
    /// Ticks answered (accepted or rejected).
    pub ticks: u64,
    /// Ticks answered with a zero command.
    pub rejected_ticks: u64,
    /// Per reason, in the bit order of [`reason::ALL`].
    pub by_reason: [u64; reason::COUNT],
    /// Intents refused as malformed (the fixture then keeps the last valid one, ageing).
    pub rejected_intents: u64,
}

impl RejectionCounters {
    /// Counts one tick with the given reasons (0 = accepted).
    pub(crate) fn count(&mut self, reasons: u32) {
        self.ticks += 1;
        if reasons != 0 {
            self.rejected_ticks += 1;
            for (i, (bit, _)) in reason::ALL.iter().enumerate() {
                if reasons & bit != 0 {
                    self.by_reason[i] += 1;
                }
            }
        }
    }

    /// The count of one reason bit (the sum if `bits` has several).
    pub fn of(&self, bits: u32) -> u64 {
        reason::ALL
            .iter()
            .enumerate()
            .filter(|(_, (bit, _))| bits & bit != 0)
            .map(|(i, _)| self.by_reason[i])
            .sum()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reasons_are_distinct_bits_and_counted_each() {
        let mut all = 0;
        for (bit, _) in reason::ALL {
            assert_eq!(bit.count_ones(), 1);
            assert_eq!(all & bit, 0);
            all |= bit;
        }
        let mut c = RejectionCounters::default();
        c.count(0);
        c.count(reason::STALE_SENSOR | reason::EMERGENCY_STOP);
        c.count(reason::STALE_SENSOR);
        assert_eq!((c.ticks, c.rejected_ticks), (3, 2));
        assert_eq!(c.of(reason::STALE_SENSOR), 2);
        assert_eq!(c.of(reason::EMERGENCY_STOP), 1);
        assert_eq!(c.of(reason::NONFINITE_WRENCH), 0);
        let names: Vec<_> = reason::names(reason::STALE_SENSOR | reason::OUT_OF_ORDER).collect();
        assert_eq!(names, ["stale_sensor", "out_of_order"]);
    }
}
