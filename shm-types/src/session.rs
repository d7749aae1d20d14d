//! Which plant states a reader accepts: senders, sessions and sequence numbers.
//!
//! Every [`PlantStateMsg`] carries the plant's *session* (`CLOCK_MONOTONIC` ns when the
//! plant started) and a *sequence* number that counts from 0 within the session; every
//! sample also carries, in the header iceoryx2 writes, the system-wide unique id of the
//! **publisher** that sent it ([`PublisherId`], read by [`Reader::receive_from`]). A reader
//! (controller, recogniser, a monitor) passes each state through a [`SessionGate`], which
//! applies one rule:
//!
//! | the state's publisher … | session | sequence | verdict | the reader |
//! |---|---|---|---|---|
//! | the first one seen | any | any | [`Admit::NewSession`] | starts |
//! | one never seen before (a restarted plant) | any | any | [`Admit::NewSession`] | resets its per-session state (filters, intent, LHMM) and goes on; the previous publisher is retired |
//! | a retired one (a dead plant's leftover) | any | any | [`Admit::StaleSession`] | drops it, counts it |
//! | the current one | newer (larger) | any | [`Admit::NewSession`] | resets |
//! | the current one | older (smaller) | any | [`Admit::StaleSession`] | drops it |
//! | the current one | the current one | larger than the last | [`Admit::Next`] | processes it (a gap is allowed: ticks may be skipped) |
//! | the current one | the current one | equal to the last | [`Admit::Duplicate`] | drops it, counts it |
//! | the current one | the current one | smaller than the last | [`Admit::OutOfOrder`] | drops it, counts it |
//!
//! **Why the publisher and not the session number decides.** A session number is payload:
//! any sender can write any value. When "larger is newer" decided, one forged state with
//! session 2⁶³ (or a driver whose sessions come from another clock) made every later real
//! plant look old, and the readers dropped it for ever. The publisher id is written by
//! iceoryx2 into the sample header, unique on the machine (process id, time, counter),
//! and each state channel admits **one publisher at a time** (`max_publishers(1)`, see
//! [`crate::services`]): while a live plant holds the channel nobody else can send on it,
//! and a plant that starts after a rogue (or after a dead plant) is a publisher never seen
//! before — recognised as a new session whatever its session number. What a retired
//! publisher still has in flight is dropped. The session number only orders the states of
//! one publisher. The gate remembers the last [`RETIRED_PUBLISHERS`] retired publishers
//! (a fixed array: allocation-free); a sample older than that many restarts cannot still
//! be in a subscriber's buffer of 16.
//!
//! A restarted plant therefore starts a new session and its sequence 0 is not out of
//! order. The gate is allocation-free and lock-free (per-tick path).
//!
//! ```
//! use shm_types::services::PublisherId;
//! use shm_types::session::{Admit, SessionGate};
//! let (plant, rogue, restarted) = (PublisherId(1), PublisherId(2), PublisherId(3));
//! let mut gate = SessionGate::default();
//! assert_eq!(gate.admit(plant, 100, 0), Admit::NewSession);
//! assert_eq!(gate.admit(plant, 100, 1), Admit::Next);
//! assert_eq!(gate.admit(plant, 100, 1), Admit::Duplicate);
//! assert_eq!(gate.admit(plant, 100, 0), Admit::OutOfOrder);
//! assert_eq!(gate.admit(rogue, 1 << 63, 0), Admit::NewSession); // a forged session
//! assert_eq!(gate.admit(restarted, 200, 0), Admit::NewSession); // not locked out
//! assert_eq!(gate.admit(plant, 100, 5), Admit::StaleSession);   // the dead plant's leftover
//! let c = gate.counts();
//! assert_eq!((c.accepted, c.duplicates, c.out_of_order, c.stale_sessions, c.sessions), (4, 1, 1, 1, 3));
//! ```
//!
//! [`Reader::receive_from`]: crate::services::Reader::receive_from

use crate::messages::PlantStateMsg;
use crate::services::{ChannelError, PublisherId, Reader};

/// A reader reports the plant's state stale after at least this many of its tick periods
/// without a state (see [`stale_after_ns`]).
pub const STALE_PERIODS: f64 = 5.0;

/// When a reader calls the plant's state stale, ns: the configured time (`--stale-after`,
/// 50 ms by default) or [`STALE_PERIODS`] tick periods of the last state, whichever is
/// longer — so that at a slow rate a normal gap between two states is never "stale".
/// A non-finite or non-positive period counts as none.
pub fn stale_after_ns(configured: std::time::Duration, period: f64) -> u64 {
    let configured = configured.as_nanos().min(u64::MAX as u128) as u64;
    if !(period.is_finite() && period > 0.0) {
        return configured;
    }
    configured.max((STALE_PERIODS * period * 1e9).min(u64::MAX as f64) as u64)
}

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
    /// A state of a retired publisher, or of an older session of the current publisher:
    /// drop it.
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

/// Publishers a [`SessionGate`] remembers after they were replaced.
pub const RETIRED_PUBLISHERS: usize = 8;

/// The sender, session and sequence check of a state reader (see the module documentation).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct SessionGate {
    /// The current publisher, session and last accepted sequence number.
    current: Option<(PublisherId, u64, u64)>,
    /// Replaced publishers, a ring (`retired_count` of them valid, newest at `next - 1`).
    retired: [PublisherId; RETIRED_PUBLISHERS],
    retired_count: usize,
    next: usize,
    counts: GateCounts,
}

impl SessionGate {
    /// Judges a state of `session` with `sequence` sent by `publisher`, and remembers it if
    /// accepted.
    pub fn admit(&mut self, publisher: PublisherId, session: u64, sequence: u64) -> Admit {
        let verdict = match self.current {
            None => Admit::NewSession,
            Some((p, _, _)) if p != publisher => {
                if self.is_retired(publisher) {
                    Admit::StaleSession
                } else {
                    Admit::NewSession
                }
            }
            Some((_, s, _)) if session > s => Admit::NewSession,
            Some((_, s, _)) if session < s => Admit::StaleSession,
            Some((_, _, last)) if sequence > last => Admit::Next,
            Some((_, _, last)) if sequence == last => Admit::Duplicate,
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
            if let Some((p, _, _)) = self.current {
                if p != publisher {
                    self.retire(p);
                }
            }
            self.current = Some((publisher, session, sequence));
        }
        verdict
    }

    fn is_retired(&self, publisher: PublisherId) -> bool {
        self.retired[..self.retired_count].contains(&publisher)
    }

    fn retire(&mut self, publisher: PublisherId) {
        self.retired[self.next] = publisher;
        self.next = (self.next + 1) % RETIRED_PUBLISHERS;
        self.retired_count = (self.retired_count + 1).min(RETIRED_PUBLISHERS);
    }

    /// The publisher of the current session, if any.
    pub fn publisher(&self) -> Option<PublisherId> {
        self.current.map(|(p, _, _)| p)
    }

    /// The current session and the last accepted sequence number, if any.
    pub fn current(&self) -> Option<(u64, u64)> {
        self.current
            .map(|(_, session, sequence)| (session, sequence))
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
        while let Some((s, publisher)) = inbox.receive_from()? {
            match self.admit(publisher, s.session, s.sequence) {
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
    fn stale_after_is_the_longer_of_the_setting_and_five_periods() {
        let ms = std::time::Duration::from_millis;
        assert_eq!(stale_after_ns(ms(50), 0.001), 50_000_000);
        assert_eq!(stale_after_ns(ms(50), 1.0 / 8000.0), 50_000_000);
        assert_eq!(stale_after_ns(ms(50), 0.1), 500_000_000);
        assert_eq!(stale_after_ns(ms(50), f64::NAN), 50_000_000);
        assert_eq!(stale_after_ns(ms(50), -1.0), 50_000_000);
    }

    #[test]
    fn gaps_are_accepted_and_every_drop_is_counted_once() {
        let p = PublisherId(10);
        let mut g = SessionGate::default();
        assert_eq!(g.admit(p, 7, 3), Admit::NewSession);
        assert_eq!(g.admit(p, 7, 10), Admit::Next);
        assert_eq!(g.admit(p, 7, 10), Admit::Duplicate);
        assert_eq!(g.admit(p, 7, 9), Admit::OutOfOrder);
        assert_eq!(g.admit(p, 6, 11), Admit::StaleSession);
        assert_eq!(g.current(), Some((7, 10)));
        assert_eq!(g.admit(p, 8, 0), Admit::NewSession);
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

    #[test]
    fn no_session_number_locks_out_a_new_publisher_and_retired_ones_stay_out() {
        let mut g = SessionGate::default();
        // A rogue's forged session, then a real plant whose session is far smaller.
        let rogue = PublisherId(0xdead);
        assert_eq!(g.admit(rogue, u64::MAX, u64::MAX), Admit::NewSession);
        let plant = PublisherId(0xbeef);
        assert_eq!(g.admit(plant, 5, 0), Admit::NewSession);
        assert_eq!(g.admit(plant, 5, 1), Admit::Next);
        // What the rogue still has in flight is dropped, whatever it claims.
        assert_eq!(g.admit(rogue, u64::MAX, 2), Admit::StaleSession);
        assert_eq!(g.admit(plant, 5, 2), Admit::Next);
        assert_eq!(g.publisher(), Some(plant));
        // More restarts than the ring remembers: the newest retired ones are still out,
        // every new publisher is in.
        for i in 0..(3 * RETIRED_PUBLISHERS as u128) {
            assert_eq!(g.admit(PublisherId(1000 + i), 1, 0), Admit::NewSession);
        }
        let last = 1000 + 3 * RETIRED_PUBLISHERS as u128 - 1;
        for i in 1..=RETIRED_PUBLISHERS as u128 {
            assert_eq!(g.admit(PublisherId(last - i), 99, 99), Admit::StaleSession);
        }
        assert_eq!(g.admit(PublisherId(last), 1, 1), Admit::Next);
    }
}
