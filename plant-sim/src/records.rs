//! The plant's per-tick record ([`TickRecord`]) and its run counters ([`PlantCounters`]):
//! plain data, written by the tick ([`crate::process::PlantLoop`]) and read by the tick
//! file ([`crate::ticks`]), which therefore depend on this module and not on each other.

use shm_types::task::MAX_TASK_STATES;

/// One tick as the plant saw it.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct TickRecord {
    /// State sequence number.
    pub sequence: u64,
    /// Simulated time, s.
    pub time: f64,
    /// Tool point, base frame, m.
    pub tool: [f64; 3],
    /// Operator phase (ground truth).
    pub phase: u8,
    /// Sub-task performed (ground truth), −1 when none.
    pub sub_task: i32,
    /// Hand force on the tool, base frame, N (ground truth).
    pub hand_force: [f64; 3],
    /// `CLOCK_MONOTONIC` when the state was published, ns.
    pub publish_ns: u64,
    /// State published → its command received, ns (`u64::MAX`: never arrived).
    pub latency_ns: u64,
    /// The controller's compute time for this state, ns (`u64::MAX`: no command).
    pub controller_ns: u64,
    /// The recogniser's compute time of the intent recorded, ns (`u64::MAX`: none).
    pub recognizer_ns: u64,
    /// Sequence of the intent recorded (`u64::MAX`: none yet).
    pub intent_sequence: u64,
    /// Most probable state of that intent (−1: none, or no symbol yet).
    pub intent_state: i32,
    /// The intent's state probabilities.
    pub state_probs: [f32; MAX_TASK_STATES],
    /// The command's reason bits (0 for a velocity command).
    pub reasons: u32,
    /// Sequence of the intent the controller used for this state's command (`u64::MAX`:
    /// none).
    pub command_intent_sequence: u64,
    /// The command for this state came after the tick's deadline (or never).
    pub missed: bool,
    /// This tick's step was a watchdog halt (no fresh command).
    pub watchdog: bool,
    /// The step from this state halted the arm (a halt command, a refused command or the
    /// watchdog).
    pub halted: bool,
    /// Largest |applied joint velocity| of this state (what the previous step applied),
    /// rad/s.
    pub applied_max: f64,
    /// The controller's budget overruns so far, from this state's command (0: none, or
    /// lockstep).
    pub controller_overruns: u64,
    /// From the intent recorded: the recogniser's budget overruns so far.
    pub recognizer_overruns: u64,
    /// From the intent recorded: states the recogniser skipped because a newer one waited.
    pub recognizer_superseded: u64,
    /// From the intent recorded: states lost to the recogniser's buffer overflow.
    pub recognizer_lost: u64,
    /// From the intent recorded: CUSUM replay symbols left for later ticks.
    pub recognizer_deferred: u64,
    /// All work of the recogniser's tick before the intent recorded (update, deferred
    /// replay, warm-up), ns, each intent's once (`u64::MAX`: none) — the figure for a
    /// histogram of all work per tick (`recognizer_ns` stops at the send).
    pub recognizer_work_ns: u64,
}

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
/// ([`shm_types::messages::truth_phase::name`], one definition for the records, the
/// recording and the truth channel).
pub fn phase_name(phase: u8) -> &'static str {
    shm_types::messages::truth_phase::name(u32::from(phase))
}
