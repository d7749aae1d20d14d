//! The plant's per-tick record ([`TickRecord`]) and its run counters ([`PlantCounters`]):
//! plain data, written by the tick ([`crate::process::PlantLoop`]) and read by the tick
//! file ([`crate::ticks`]), which therefore depend on this module and not on each other.

/// One tick as the plant saw it: the tick file's row (`teleop_record::ticks`, which owns
/// the format both ways).
pub use teleop_record::ticks::TickRecord;

/// Counters of a plant run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct PlantCounters {
    /// Ticks stepped.
    pub ticks: u64,
    /// Ticks whose command was late (after the deadline) or missing.
    pub deadline_misses: u64,
    /// Commands that never arrived.
    pub commands_missing: u64,
    /// Commands refused (not finite, unknown mode) and treated as a halt.
    pub commands_rejected: u64,
    /// Ticks halted by the watchdog.
    pub watchdog_halts: u64,
    /// Commands received that answered no state the plant still waited for (late ones).
    pub late_commands: u64,
    /// Watchdog episodes: times the arm was halted after commands stopped.
    pub watchdog_trips: u64,
    /// The largest delay, in ticks, from the last command's state to the watchdog's halt.
    pub worst_halt_delay_ticks: u64,
    /// The largest wall-clock delay from the last command's deadline (its state's
    /// publication plus one period) to the watchdog's halting step, ns (realtime; 0 when
    /// the watchdog never tripped).
    pub worst_halt_delay_ns: u64,
    /// Commands with the sequence of the newest command already received (ignored).
    pub duplicate_commands: u64,
    /// Commands older than the newest already received (ignored).
    pub out_of_order_commands: u64,
    /// Commands answering a state not yet published (another session's; refused).
    pub foreign_commands: u64,
}

/// The name of a [`crate::operator::Phase`] value in the records: the contract's word for it
/// (one definition for the records, the recording and the truth channel).
pub use teleop_record::phase_name;
