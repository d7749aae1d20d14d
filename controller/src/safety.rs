//! Safety: why a tick was answered with a zero-velocity command, and how often.
//!
//! A tick is *rejected* when any check fails; the command is then zero joint velocity in
//! [`CommandMode::Halt`](crate::CommandMode::Halt) and its `reasons` field holds every
//! failed check as a bit (constants in [`reason`]). Each reason is counted separately in
//! [`RejectionCounters`], so a tick with two reasons counts once under each and once in
//! `rejected_ticks`.

/// Reason bits of a zero-velocity command: the contract's definition
/// (`shm_types::command::reason`, typed as `shm_types::command::Reasons`), re-exported.
pub use shm_types::command::reason;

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
