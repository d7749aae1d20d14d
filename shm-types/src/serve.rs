//! One process skeleton for the loop's three processes (plant, controller, recogniser).
//!
//! Each process is a [`Tick`]: a tick **polls** its inputs (non-blocking), does its
//! **work** within the tick's budget, **publishes** its output and **postprocesses**
//! (work that may follow the send: the recogniser's warm-up), all allocation-free and
//! silent. [`tick`] runs one tick with its budget; [`serve`] runs the process: ticks,
//! says what happened between ticks ([`Tick::report`] — the only place that logs),
//! waits when there is nothing to do ([`Tick::wait`]), judges the idle time
//! ([`Tick::idle`]: stale peers, time-outs) and winds down on SIGINT / SIGTERM
//! ([`Tick::shutdown`]). Errors are typed ([`ServeError`]).
//!
//! **One clock type**: [`ClockMode`]. In lockstep the loop has no deadline (no budget is
//! enforced, nothing is deferred: a run repeats exactly); in realtime the plant keeps
//! absolute deadlines and every process keeps its budget.
//!
//! **Lockstep speed.** A lockstep tick is a chain of hand-overs (state → intent and
//! command → next state), each a wake-up of a blocked process — tens of µs on a loaded
//! VM while the work is a few µs. [`serve`] can therefore poll again for a bounded time
//! before it blocks, in lockstep only ([`Spin`]: busy polling, then polling with
//! `sched_yield`, then the blocking wait). It changes when a process looks, never what it
//! computes: a lockstep run stays bit-identical (checked for every setting below).
//! Realtime pacing never spins. Measured with `controller demo` (lockstep, 60 s, seed 1,
//! loop wall time; a 2-vCPU shared VM loaded by five parallel builds, load ≈ 7; two rounds,
//! interleaved): block at once 6.6–7.1 s; busy 3 / 10 / 20 / 50 µs 7.9 / 7.5–7.8 / 7.3 /
//! 8.9 s; yield 200 µs 13.9–14.2 s; busy 20 + yield 200 µs 15.3–15.6 s. On two loaded
//! cores a spinning process takes the CPU from the peer it waits for, so the default is
//! **no spin** ([`Spin::LOCKSTEP`]). `TELEOP_LOCKSTEP_SPIN=BUSY_US,YIELD_US` sets it
//! (read once at start-up, inherited by the processes `controller demo` starts) — for
//! the comparison on a machine with idle cores.
//!
//! ```
//! use shm_types::serve::{ClockMode, Spin};
//! assert_eq!(ClockMode::Lockstep.name(), "lockstep");
//! assert_eq!(Spin::parse("20,200").unwrap(), Spin { busy_ns: 20_000, yield_ns: 200_000 });
//! assert!(Spin::parse("x").unwrap_err().to_string().contains("TELEOP_LOCKSTEP_SPIN"));
//! ```

use crate::rt;
use crate::services::ChannelError;
use std::time::Duration;

/// How the loop is paced: the one clock type of the three processes (defined with the
/// contract's vocabulary, in [`crate::clock`]).
pub use crate::clock::ClockMode;

/// A `TELEOP_LOCKSTEP_SPIN` value that is not `BUSY_US,YIELD_US` (each 0…1 000 000).
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("TELEOP_LOCKSTEP_SPIN {0:?}: must be BUSY_US,YIELD_US (e.g. 0,200)")]
pub struct SpinParseError(pub String);

/// What one [`tick`] did: the one poll result of the three processes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Polled {
    /// Nothing to do yet.
    Idle,
    /// Worked a tick and published its output.
    Worked,
    /// Worked the run's last tick (the plant's `END_OF_RUN` state).
    EndOfRun,
}

/// The times of the tick being worked: when it started (its inputs were taken in) and
/// when its budget ends (`u64::MAX`: no budget — lockstep).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct TickTime {
    /// `CLOCK_MONOTONIC` when the tick's inputs were taken in, ns.
    pub started_ns: u64,
    /// `CLOCK_MONOTONIC` when its budget ends, ns.
    pub budget_end_ns: u64,
}

impl TickTime {
    /// Whether `now_ns` is past the budget.
    pub fn over_budget(&self, now_ns: u64) -> bool {
        now_ns > self.budget_end_ns
    }
}

/// The budget counts, the same for the three processes ([`Tick::tick_counts`]); each
/// process's own counters hold the rest ([`Tick::counters`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct TickCounts {
    /// Ticks worked (an output published for each).
    pub worked: u64,
    /// Inputs superseded by a newer one before they were worked (the process fell behind).
    pub superseded: u64,
    /// Inputs never seen: lost to the subscriber buffer's overflow.
    pub lost: u64,
    /// Ticks whose work went past the budget (realtime).
    pub budget_overruns: u64,
    /// Ticks that left work for later ticks (the recogniser's deferred CUSUM replay).
    pub deferred: u64,
}

/// A process of the loop, tick by tick. The four steps run in this order in [`tick`];
/// each is non-blocking (except where a process documents a bounded wait), allocation-free
/// and silent.
pub trait Tick {
    /// The process's own counters.
    type Counters: Copy + core::fmt::Debug;
    /// The process's name in log lines (`controller`, `recognizer`, `plant-sim`).
    fn process(&self) -> &'static str;
    /// The pacing.
    fn clock(&self) -> ClockMode;
    /// Takes in what arrived, without blocking; true when there is a tick to work.
    fn poll_inputs(&mut self) -> Result<bool, ChannelError>;
    /// The budget of the tick just polled, ns (`None`: no budget — lockstep).
    fn budget_ns(&self) -> Option<u64>;
    /// The tick's work, within `time`'s budget.
    fn work(&mut self, time: &TickTime) -> Result<(), ChannelError>;
    /// Sends the tick's output; [`Polled::EndOfRun`] after the run's last tick.
    fn publish(&mut self, time: &TickTime) -> Result<Polled, ChannelError>;
    /// Work after the send, within what is left of the budget.
    fn postprocess(&mut self, time: &TickTime);
    /// Blocks until an input may have arrived (bounded: the caller checks time-outs and
    /// the shutdown flag between waits).
    fn wait(&mut self) -> Result<(), ChannelError>;
    /// The process's counters so far.
    fn counters(&self) -> Self::Counters;
    /// The budget counts so far.
    fn tick_counts(&self) -> TickCounts;
    /// After each tick or idle poll, outside the tick: say what changed (once per
    /// episode), or end the run with an error.
    fn report(&mut self, _polled: Polled) -> Result<(), ServeError> {
        Ok(())
    }
    /// Nothing to do for `idle_ns` since the last tick worked (or since [`serve`]
    /// started): report stale peers, end on a time-out.
    fn idle(&mut self, _idle_ns: u64) -> Result<(), ServeError> {
        Ok(())
    }
    /// A shutdown was asked for (SIGINT / SIGTERM): wind down (the plant's last state).
    fn shutdown(&mut self) -> Result<(), ServeError> {
        Ok(())
    }
}

/// Runs one tick: poll → work → publish → postprocess, with the budget. Allocation-free
/// when the process's steps are.
pub fn tick<T: Tick + ?Sized>(t: &mut T) -> Result<Polled, ChannelError> {
    if !t.poll_inputs()? {
        return Ok(Polled::Idle);
    }
    let started_ns = rt::monotonic_ns();
    let time = TickTime {
        started_ns,
        budget_end_ns: t
            .budget_ns()
            .map_or(u64::MAX, |b| started_ns.saturating_add(b)),
    };
    t.work(&time)?;
    let polled = t.publish(&time)?;
    t.postprocess(&time);
    Ok(polled)
}

/// Why a process's run ended with an error.
#[derive(Debug, thiserror::Error)]
pub enum ServeError {
    /// A channel could not be used.
    #[error(transparent)]
    Channel(#[from] ChannelError),
    /// No input for the idle time-out: the peer is gone and did not come back.
    #[error("no plant state for {timeout:?}{detail}")]
    NoInput {
        /// The time-out.
        timeout: Duration,
        /// What was seen (e.g. ` (answered 120)`), may be empty.
        detail: String,
    },
    /// Only refused peers came within the start-up time-out (e.g. a plant of another arm).
    #[error("{0}")]
    Refused(String),
    /// Lockstep: a peer stopped answering (the plant: the arm was halted).
    #[error("{0}")]
    PeerGone(String),
}

/// How [`serve`] ended without an error.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ServeEnd {
    /// The run's last tick was worked.
    EndOfRun,
    /// SIGINT / SIGTERM (or [`rt::request_shutdown`]).
    Shutdown,
}

/// Lockstep only: how long [`serve`] keeps polling before it blocks — `busy_ns` of busy
/// polling, then up to `yield_ns` more of polling with `sched_yield` between polls (on a
/// machine with few cores a busy poller must let the peer it waits for run).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Spin {
    /// Busy polling, ns.
    pub busy_ns: u64,
    /// Polling with `sched_yield`, ns (after the busy part).
    pub yield_ns: u64,
}

impl Spin {
    /// Never spin: block at once (realtime).
    pub const NONE: Spin = Spin {
        busy_ns: 0,
        yield_ns: 0,
    };
    /// The lockstep default: no spin — every spin tried lost on the loaded 2-core VM
    /// (see the module documentation).
    pub const LOCKSTEP: Spin = Spin::NONE;

    /// `BUSY_US,YIELD_US` (microseconds, each at most 1 s), as `TELEOP_LOCKSTEP_SPIN`
    /// takes it.
    pub fn parse(text: &str) -> Result<Spin, SpinParseError> {
        let bad = || SpinParseError(text.to_string());
        let (a, b) = text.split_once(',').ok_or_else(bad)?;
        let us = |s: &str| s.trim().parse::<u64>().ok().filter(|v| *v <= 1_000_000);
        Ok(Spin {
            busy_ns: us(a).ok_or_else(bad)? * 1000,
            yield_ns: us(b).ok_or_else(bad)? * 1000,
        })
    }

    /// The spin for `clock`: none in realtime; in lockstep [`Spin::LOCKSTEP`] or
    /// `TELEOP_LOCKSTEP_SPIN` (a bad value is said once and the default kept).
    pub fn for_clock(clock: ClockMode) -> Spin {
        if !clock.is_lockstep() {
            return Spin::NONE;
        }
        match std::env::var("TELEOP_LOCKSTEP_SPIN") {
            Ok(text) => Spin::parse(&text).unwrap_or_else(|e| {
                eprintln!("{e}; using the default");
                Spin::LOCKSTEP
            }),
            Err(_) => Spin::LOCKSTEP,
        }
    }

    /// Called while waiting since `since_ns`: pauses briefly and returns true while the
    /// spin lasts (poll again), false when it is over (block). Allocation-free.
    pub fn keep_polling(&self, since_ns: u64) -> bool {
        let spun = rt::monotonic_ns().saturating_sub(since_ns);
        if spun < self.busy_ns {
            for _ in 0..32 {
                core::hint::spin_loop();
            }
            true
        } else if spun < self.busy_ns + self.yield_ns {
            std::thread::yield_now();
            true
        } else {
            false
        }
    }
}

/// Runs `t` until its last tick, a shutdown request, or an error: ticks, reports, and
/// when there is nothing to do judges the idle time, spins (lockstep, `spin`) and waits.
pub fn serve<T: Tick + ?Sized>(t: &mut T, spin: Spin) -> Result<ServeEnd, ServeError> {
    let mut last_work = rt::monotonic_ns();
    let mut idle_since: Option<u64> = None;
    loop {
        if rt::shutdown_requested() {
            eprintln!(
                "{}: {}: shutting down",
                t.process(),
                rt::signal_name(rt::shutdown_signal())
            );
            t.shutdown()?;
            return Ok(ServeEnd::Shutdown);
        }
        let polled = tick(t)?;
        t.report(polled)?;
        match polled {
            Polled::EndOfRun => return Ok(ServeEnd::EndOfRun),
            Polled::Worked => {
                last_work = rt::monotonic_ns();
                idle_since = None;
            }
            Polled::Idle => {
                let now = rt::monotonic_ns();
                t.idle(now - last_work)?;
                let since = *idle_since.get_or_insert(now);
                if !spin.keep_polling(since) {
                    t.wait()?;
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A process that works every third poll and ends after `ticks`.
    struct Counting {
        polls: u64,
        worked: u64,
        ticks: u64,
        steps: Vec<&'static str>,
        budget: Option<u64>,
        waits: u64,
    }

    impl Tick for Counting {
        type Counters = u64;
        fn process(&self) -> &'static str {
            "counting"
        }
        fn clock(&self) -> ClockMode {
            ClockMode::Lockstep
        }
        fn poll_inputs(&mut self) -> Result<bool, ChannelError> {
            self.polls += 1;
            Ok(self.polls % 3 == 0)
        }
        fn budget_ns(&self) -> Option<u64> {
            self.budget
        }
        fn work(&mut self, time: &TickTime) -> Result<(), ChannelError> {
            assert_eq!(
                time.budget_end_ns,
                self.budget.map_or(u64::MAX, |b| time.started_ns + b)
            );
            self.steps.push("work");
            Ok(())
        }
        fn publish(&mut self, _: &TickTime) -> Result<Polled, ChannelError> {
            self.steps.push("publish");
            self.worked += 1;
            Ok(if self.worked == self.ticks {
                Polled::EndOfRun
            } else {
                Polled::Worked
            })
        }
        fn postprocess(&mut self, _: &TickTime) {
            self.steps.push("postprocess");
        }
        fn wait(&mut self) -> Result<(), ChannelError> {
            self.waits += 1;
            Ok(())
        }
        fn counters(&self) -> u64 {
            self.worked
        }
        fn tick_counts(&self) -> TickCounts {
            TickCounts {
                worked: self.worked,
                ..TickCounts::default()
            }
        }
    }

    #[test]
    fn a_tick_runs_its_steps_in_order_and_serve_ends_on_the_last_tick() {
        let mut c = Counting {
            polls: 0,
            worked: 0,
            ticks: 4,
            steps: Vec::new(),
            budget: Some(1000),
            waits: 0,
        };
        assert_eq!(tick(&mut c).unwrap(), Polled::Idle);
        assert_eq!(tick(&mut c).unwrap(), Polled::Idle);
        assert_eq!(tick(&mut c).unwrap(), Polled::Worked);
        assert_eq!(c.steps, ["work", "publish", "postprocess"]);
        c.budget = None;
        // Without spinning every idle poll waits once.
        assert_eq!(serve(&mut c, Spin::NONE).unwrap(), ServeEnd::EndOfRun);
        assert_eq!(c.counters(), 4);
        assert_eq!(c.tick_counts().worked, 4);
        assert_eq!(c.polls, 12);
        assert_eq!(c.waits, 6);
        // A long spin polls again instead of waiting.
        c.ticks = 6;
        assert_eq!(
            serve(
                &mut c,
                Spin {
                    busy_ns: 1_000_000_000,
                    yield_ns: 0
                }
            )
            .unwrap(),
            ServeEnd::EndOfRun
        );
        assert_eq!(c.waits, 6);
    }

    #[test]
    fn spin_settings_parse_and_realtime_never_spins() {
        assert_eq!(Spin::parse("0,0").unwrap(), Spin::NONE);
        assert_eq!(
            Spin::parse(" 5 , 7 ").unwrap(),
            Spin {
                busy_ns: 5000,
                yield_ns: 7000
            }
        );
        for bad in ["", "1", "a,b", "-1,2", "1,2000000"] {
            assert!(Spin::parse(bad).is_err(), "{bad:?}");
        }
        assert_eq!(Spin::for_clock(ClockMode::Realtime), Spin::NONE);
        assert!(!Spin::NONE.keep_polling(rt::monotonic_ns()));
    }
}
