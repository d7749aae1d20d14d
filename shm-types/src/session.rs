//! Which plant states a reader accepts: sessions and sequence numbers.
//!
//! Every [`PlantStateMsg`] carries the plant's *session*
//! (`CLOCK_MONOTONIC` ns when the plant started) and a *sequence* number that counts from
//! 0 within the session. A reader (controller, recogniser, a monitor) passes each state
//! through a [`SessionGate`], which applies one rule:
//!
//! | the state's session … | sequence | verdict | the reader |
//! |---|---|---|---|
//! | the first one seen | any | [`Admit::NewSession`] | starts |
//! | newer than the current (larger) | any | [`Admit::NewSession`] | resets its per-session state (filters, intent, LHMM) and goes on |
//! | older than the current (smaller) | any | [`Admit::StaleSession`] | drops it (a dead plant's leftover), counts it |
//! | the current one | larger than the last | [`Admit::Next`] | processes it (a gap is allowed: ticks may be skipped) |
//! | the current one | equal to the last | [`Admit::Duplicate`] | drops it, counts it |
//! | the current one | smaller than the last | [`Admit::OutOfOrder`] | drops it, counts it |
//!
//! A restarted plant therefore has a new session and its sequence 0 is not out of order.
//! The gate is allocation-free and lock-free (per-tick path).
//!
//! ```
//! use shm_types::session::{Admit, SessionGate};
//! let mut gate = SessionGate::default();
//! assert_eq!(gate.admit(100, 0), Admit::NewSession);
//! assert_eq!(gate.admit(100, 1), Admit::Next);
//! assert_eq!(gate.admit(100, 1), Admit::Duplicate);
//! assert_eq!(gate.admit(100, 0), Admit::OutOfOrder);
//! assert_eq!(gate.admit(200, 0), Admit::NewSession); // the plant restarted
//! assert_eq!(gate.admit(100, 5), Admit::StaleSession);
//! let c = gate.counts();
//! assert_eq!((c.accepted, c.duplicates, c.out_of_order, c.stale_sessions, c.sessions), (3, 1, 1, 1, 2));
//! ```

use crate::messages::PlantStateMsg;
use crate::services::{ChannelError, Reader};

/// The verdict on one state.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Admit {
    /// The first state of a session (the first ever, or a restarted plant): reset the
    /// per-session state, then process it.
    NewSession,
    /// The next state of the current session: process it.
    Next,
    /// The same sequence number as the last accepted state: drop it.
    Duplicate,
    /// A smaller sequence number than the last accepted state: drop it.
    OutOfOrder,
    /// A state of an older session than the current one: drop it.
    StaleSession,
}

impl Admit {
    /// Whether the state is to be processed.
    pub fn accepted(self) -> bool {
        matches!(self, Admit::NewSession | Admit::Next)
    }
}

/// What a [`SessionGate`] has seen.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct GateCounts {
    /// States accepted ([`Admit::NewSession`] or [`Admit::Next`]).
    pub accepted: u64,
    /// States dropped as duplicates.
    pub duplicates: u64,
    /// States dropped as out of order.
    pub out_of_order: u64,
    /// States dropped because they belong to an older session.
    pub stale_sessions: u64,
    /// Sessions started (1 for a plant that never restarted).
    pub sessions: u64,
}

/// The session and sequence check of a state reader (see the module documentation).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct SessionGate {
    current: Option<(u64, u64)>,
    counts: GateCounts,
}

impl SessionGate {
    /// Judges a state of `session` with `sequence` and remembers it if accepted.
    pub fn admit(&mut self, session: u64, sequence: u64) -> Admit {
        let verdict = match self.current {
            None => Admit::NewSession,
            Some((s, _)) if session > s => Admit::NewSession,
            Some((s, _)) if session < s => Admit::StaleSession,
            Some((_, last)) if sequence > last => Admit::Next,
            Some((_, last)) if sequence == last => Admit::Duplicate,
            Some(_) => Admit::OutOfOrder,
        };
        let c = &mut self.counts;
        match verdict {
            Admit::NewSession => c.sessions += 1,
            Admit::Duplicate => c.duplicates += 1,
            Admit::OutOfOrder => c.out_of_order += 1,
            Admit::StaleSession => c.stale_sessions += 1,
            Admit::Next => {}
        }
        if verdict.accepted() {
            c.accepted += 1;
            self.current = Some((session, sequence));
        }
        verdict
    }

    /// The current session and the last accepted sequence number, if any.
    pub fn current(&self) -> Option<(u64, u64)> {
        self.current
    }

    /// The counts so far.
    pub fn counts(&self) -> GateCounts {
        self.counts
    }

    /// Drains `inbox` (non-blocking), passing every state through the gate: the newest
    /// accepted state, whether a session started among them, and how many accepted states
    /// a newer one superseded (the reader fell behind). The drops are in [`Self::counts`].
    /// Allocation-free (the reader's tick path).
    pub fn newest(&mut self, inbox: &Reader<PlantStateMsg>) -> Result<Newest, ChannelError> {
        let mut newest = Newest::default();
        while let Some(s) = inbox.receive()? {
            match self.admit(s.session, s.sequence) {
                Admit::NewSession => newest.new_session = true,
                Admit::Next => {}
                Admit::Duplicate | Admit::OutOfOrder | Admit::StaleSession => continue,
            }
            if newest.state.is_some() {
                newest.superseded += 1;
            }
            newest.state = Some(s);
        }
        Ok(newest)
    }
}

/// What [`SessionGate::newest`] found in an inbox.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Newest {
    /// The newest accepted state, if any.
    pub state: Option<PlantStateMsg>,
    /// A new session started among the accepted states (reset per-session state first).
    pub new_session: bool,
    /// Accepted states superseded by a newer one in the same drain.
    pub superseded: u64,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gaps_are_accepted_and_every_drop_is_counted_once() {
        let mut g = SessionGate::default();
        assert_eq!(g.admit(7, 3), Admit::NewSession);
        assert_eq!(g.admit(7, 10), Admit::Next);
        assert_eq!(g.admit(7, 10), Admit::Duplicate);
        assert_eq!(g.admit(7, 9), Admit::OutOfOrder);
        assert_eq!(g.admit(6, 11), Admit::StaleSession);
        assert_eq!(g.current(), Some((7, 10)));
        assert_eq!(g.admit(8, 0), Admit::NewSession);
        assert_eq!(g.current(), Some((8, 0)));
        let c = g.counts();
        assert_eq!(
            (
                c.accepted,
                c.duplicates,
                c.out_of_order,
                c.stale_sessions,
                c.sessions
            ),
            (3, 1, 1, 1, 2)
        );
    }
}
