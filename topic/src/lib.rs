//! # teleop-topic — look at a running loop without touching it
//!
//! The tools people know from `ros2 topic`, for the loop's iceoryx2 channels:
//!
//! - `teleop-topic list`: the running loops (their run prefixes) and their channels, with
//!   how many live processes each has;
//! - `teleop-topic echo --prefix RUN CHANNEL`: every message as one line of JSON (the
//!   recording's encoding), `--once` for one;
//! - `teleop-topic hz --prefix RUN CHANNEL`: the channel's rate and the jitter of its period,
//!   measured on the messages' own `CLOCK_MONOTONIC` stamps (the publisher's clock, not
//!   this reader's wake-ups), with the messages lost to the reader counted from sequence
//!   gaps.
//!
//! [`status::LoopStatus`] is the one-line status a realtime `controller demo` prints each
//! second (tick, rate, late commands, the recognised state and its probability, the
//! fixture weight applied, a watchdog halt).
//!
//! Read-only by construction: a tool attaches as a subscriber to a channel that must
//! already exist ([`shm_types::services::Reader::attach`]) — it never creates a service,
//! never publishes, and the channels' safe overflow means a slow reader loses its own
//! oldest samples and never slows the loop.
//!
//! ```
//! use teleop_topic::{RateWindow, Stamp};
//! let mut w = RateWindow::default();
//! for k in 0..=100u64 {
//!     // A 1 kHz channel whose every tenth message this reader missed.
//!     if k % 10 != 5 {
//!         w.push(Stamp { sequence: k, ns: 1_000_000 * k });
//!     }
//! }
//! let r = w.report().unwrap();
//! assert!((r.rate_hz - 1000.0).abs() < 1e-9);
//! assert_eq!(r.lost, 10);
//! ```

#![warn(missing_docs)]

pub mod status;

use shm_types::messages::{CommandMsg, IntentMsg, PlantStateMsg};

/// A loop channel a tool can attach to.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Channel {
    /// The plant's state, every tick.
    State,
    /// The controller's command, every tick.
    Command,
    /// The recogniser's intent.
    Intent,
}

impl Channel {
    /// Every channel.
    pub const ALL: [Channel; 3] = [Channel::State, Channel::Command, Channel::Intent];

    /// Its name in the service names (`teleop/<run>/<name>`).
    pub fn name(self) -> &'static str {
        match self {
            Channel::State => "state",
            Channel::Command => "command",
            Channel::Intent => "intent",
        }
    }
}

impl std::str::FromStr for Channel {
    type Err = String;
    fn from_str(s: &str) -> Result<Channel, String> {
        Channel::ALL
            .into_iter()
            .find(|c| c.name() == s)
            .ok_or_else(|| format!("unknown channel {s:?}: one of state, command, intent"))
    }
}

/// What identifies a message in time: its sequence number and the publisher's
/// `CLOCK_MONOTONIC` stamp when it was sent.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Stamp {
    /// The sequence (the state's, or the state's answered).
    pub sequence: u64,
    /// Sent at, ns.
    pub ns: u64,
}

/// A message of a loop channel.
pub trait Stamped {
    /// Its sequence and send time.
    fn stamp(&self) -> Stamp;
}

impl Stamped for PlantStateMsg {
    fn stamp(&self) -> Stamp {
        Stamp {
            sequence: self.sequence,
            ns: self.publish_ns,
        }
    }
}

impl Stamped for CommandMsg {
    fn stamp(&self) -> Stamp {
        Stamp {
            sequence: self.sequence,
            ns: self.send_ns,
        }
    }
}

impl Stamped for IntentMsg {
    fn stamp(&self) -> Stamp {
        Stamp {
            sequence: self.sequence,
            ns: self.send_ns,
        }
    }
}

/// The rate and period jitter of the messages seen in one reporting window.
#[derive(Debug, Clone, Default)]
pub struct RateWindow {
    last: Option<Stamp>,
    /// Per message period, ns (a gap of several sequences spread evenly).
    periods: Vec<f64>,
    lost: u64,
    received: u64,
}

/// One window's figures.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RateReport {
    /// Messages received in the window.
    pub received: u64,
    /// Messages the reader missed (sequence gaps).
    pub lost: u64,
    /// Messages per second, from the mean period.
    pub rate_hz: f64,
    /// Mean period, ms.
    pub mean_ms: f64,
    /// Standard deviation of the period, ms.
    pub std_ms: f64,
    /// Shortest period, ms.
    pub min_ms: f64,
    /// Longest period, ms.
    pub max_ms: f64,
}

impl RateWindow {
    /// Counts a received message. A sequence that does not move forward (a restarted
    /// publisher) starts the period chain afresh.
    pub fn push(&mut self, s: Stamp) {
        self.received += 1;
        if let Some(last) = self.last {
            if s.sequence > last.sequence && s.ns >= last.ns {
                let gap = s.sequence - last.sequence;
                self.lost += gap - 1;
                let period = (s.ns - last.ns) as f64 / gap as f64;
                self.periods
                    .extend(std::iter::repeat_n(period, gap as usize));
            }
        }
        self.last = Some(s);
    }

    /// The window's figures; `None` before two messages gave a period.
    pub fn report(&self) -> Option<RateReport> {
        if self.periods.is_empty() {
            return None;
        }
        let n = self.periods.len() as f64;
        let mean = self.periods.iter().sum::<f64>() / n;
        let var = self.periods.iter().map(|p| (p - mean).powi(2)).sum::<f64>() / n;
        let (min, max) = self
            .periods
            .iter()
            .fold((f64::MAX, f64::MIN), |(a, b), &p| (a.min(p), b.max(p)));
        Some(RateReport {
            received: self.received,
            lost: self.lost,
            rate_hz: if mean > 0.0 {
                1e9 / mean
            } else {
                f64::INFINITY
            },
            mean_ms: mean * 1e-6,
            std_ms: var.sqrt() * 1e-6,
            min_ms: min * 1e-6,
            max_ms: max * 1e-6,
        })
    }

    /// Starts the next window (the last stamp is kept, so no period is lost between).
    pub fn next_window(&mut self) {
        self.periods.clear();
        self.lost = 0;
        self.received = 0;
    }
}

impl std::fmt::Display for RateReport {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "average rate: {:.1} Hz  period mean {:.4} ms  std {:.4} ms  min {:.4} ms  max {:.4} ms  ({} received, {} lost to this reader)",
            self.rate_hz, self.mean_ms, self.std_ms, self.min_ms, self.max_ms, self.received, self.lost
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn jitter_is_the_spread_of_the_periods() {
        let mut w = RateWindow::default();
        let mut t = 0u64;
        for k in 0..=4u64 {
            w.push(Stamp { sequence: k, ns: t });
            t += if k % 2 == 0 { 900_000 } else { 1_100_000 };
        }
        let r = w.report().unwrap();
        assert!((r.mean_ms - 1.0).abs() < 1e-12);
        assert!((r.std_ms - 0.1).abs() < 1e-12);
        assert!((r.min_ms - 0.9).abs() < 1e-12 && (r.max_ms - 1.1).abs() < 1e-12);
        assert_eq!((r.received, r.lost), (5, 0));
    }

    #[test]
    fn a_restarted_publisher_starts_the_chain_again() {
        let mut w = RateWindow::default();
        w.push(Stamp {
            sequence: 10,
            ns: 10,
        });
        w.push(Stamp {
            sequence: 11,
            ns: 20,
        });
        w.push(Stamp {
            sequence: 0,
            ns: 30,
        });
        w.push(Stamp {
            sequence: 1,
            ns: 40,
        });
        let r = w.report().unwrap();
        assert_eq!((r.received, r.lost), (4, 0));
        assert!((r.mean_ms - 10e-6).abs() < 1e-15);
        w.next_window();
        assert!(w.report().is_none());
        w.push(Stamp {
            sequence: 3,
            ns: 60,
        });
        assert_eq!(w.report().unwrap().lost, 1);
    }

    #[test]
    fn channels_parse_by_name_and_unknown_ones_are_listed() {
        assert_eq!("intent".parse::<Channel>(), Ok(Channel::Intent));
        let e = "truth".parse::<Channel>().unwrap_err();
        assert!(e.contains("state, command, intent"), "{e}");
    }
}
