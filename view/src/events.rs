//! The loop's warnings as log lines, from what its channels say: a watchdog halt, an
//! emergency stop, a halted controller, stale or refused intents, budget overruns, states
//! the recogniser lost, a change of the recognised state, the end of the run.
//!
//! Each condition is said when it starts and when it ends (edges, not every tick), and a
//! counter that grows (overruns, refused intents, lost states) is said at most once per
//! [`LoopEvents::summarise_counters`] call with how much it grew: a loop in trouble at
//! 1 kHz gives a readable log, not a thousand lines a second.

use shm_types::messages::{command_mode, state_flags, CommandMsg, IntentMsg, PlantStateMsg};

/// foxglove.Log's levels.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Level {
    /// Something normal worth a line (a recognised state, the end of the run).
    Info = 2,
    /// The loop degrades (a halt, a stale intent, an overrun).
    Warning = 3,
    /// The loop stops (an emergency stop).
    Error = 4,
}

/// One log line: who says it and what.
#[derive(Debug, Clone, PartialEq)]
pub struct LogLine {
    /// How bad.
    pub level: Level,
    /// The process the condition belongs to (`plant`, `controller`, `recognizer`, `view`).
    pub name: &'static str,
    /// The line.
    pub message: String,
}

/// An intent the controller uses is called stale beyond this age, s (the controller's
/// default stale time of a state: a view-side threshold; the controller fades the fixture
/// on its own configured ages).
pub const STALE_INTENT_S: f64 = 0.05;

/// Watches the loop's messages and says what changed.
#[derive(Debug, Default)]
pub struct LoopEvents {
    state_names: Vec<String>,
    watchdog: bool,
    emergency: bool,
    ended: bool,
    halted: bool,
    stale_intent: bool,
    period: f64,
    recognised: Option<u32>,
    // Counters: the last value seen and the last value said.
    controller_overruns: (u64, u64),
    refused_intents: (u64, u64),
    recognizer_overruns: (u64, u64),
    lost_states: (u64, u64),
}

impl LoopEvents {
    /// Names the task states `state_names` (an index beyond them is `state k`).
    pub fn new(state_names: Vec<String>) -> LoopEvents {
        LoopEvents {
            state_names,
            ..Default::default()
        }
    }

    fn name(&self, k: u32) -> String {
        self.state_names
            .get(k as usize)
            .cloned()
            .unwrap_or_else(|| format!("state {k}"))
    }

    /// What a state says (appended to `out`).
    pub fn on_state(&mut self, s: &PlantStateMsg, out: &mut Vec<LogLine>) {
        if s.period.is_finite() && s.period > 0.0 {
            self.period = s.period;
        }
        let watchdog = s.flags & state_flags::WATCHDOG_HALT != 0;
        if watchdog != self.watchdog {
            self.watchdog = watchdog;
            out.push(if watchdog {
                LogLine {
                    level: Level::Warning,
                    name: "plant",
                    message: format!(
                        "watchdog halt at tick {} (t {:.3} s): the newest command is too old, the arm stops",
                        s.sequence, s.time
                    ),
                }
            } else {
                LogLine {
                    level: Level::Info,
                    name: "plant",
                    message: format!("watchdog released at tick {} (t {:.3} s)", s.sequence, s.time),
                }
            });
        }
        let emergency = s.flags & state_flags::EMERGENCY_STOP != 0;
        if emergency != self.emergency {
            self.emergency = emergency;
            out.push(LogLine {
                level: if emergency { Level::Error } else { Level::Info },
                name: "plant",
                message: format!(
                    "emergency stop {} at tick {} (t {:.3} s)",
                    if emergency { "pressed" } else { "released" },
                    s.sequence,
                    s.time
                ),
            });
        }
        if s.flags & state_flags::END_OF_RUN != 0 && !self.ended {
            self.ended = true;
            out.push(LogLine {
                level: Level::Info,
                name: "plant",
                message: format!("end of run at tick {} (t {:.3} s)", s.sequence, s.time),
            });
        }
    }

    /// True once a state said the run is over.
    pub fn ended(&self) -> bool {
        self.ended
    }

    /// What a command says.
    pub fn on_command(&mut self, c: &CommandMsg, out: &mut Vec<LogLine>) {
        let halted = c.mode == command_mode::HALT;
        if halted != self.halted {
            self.halted = halted;
            out.push(LogLine {
                level: if halted { Level::Warning } else { Level::Info },
                name: "controller",
                message: if halted {
                    format!(
                        "halt at tick {} (t {:.3} s), reason bits {:#x}",
                        c.sequence, c.time, c.reasons
                    )
                } else {
                    format!("moving again at tick {} (t {:.3} s)", c.sequence, c.time)
                },
            });
        }
        // The age of the intent used, from the sequences (an intent carries the sequence of
        // the state it was computed from) and the tick period.
        if c.intent_sequence != u64::MAX && self.period > 0.0 {
            let age = c.sequence.saturating_sub(c.intent_sequence) as f64 * self.period;
            let stale = age > STALE_INTENT_S;
            if stale != self.stale_intent {
                self.stale_intent = stale;
                out.push(LogLine {
                    level: if stale { Level::Warning } else { Level::Info },
                    name: "controller",
                    message: if stale {
                        format!(
                            "stale intent at tick {}: the newest intent is {:.0} ms old (> {:.0} ms)",
                            c.sequence,
                            age * 1e3,
                            STALE_INTENT_S * 1e3
                        )
                    } else {
                        format!("intents fresh again at tick {}", c.sequence)
                    },
                });
            }
        }
        self.controller_overruns.0 = c.budget_overruns;
        self.refused_intents.0 = c.refused_intents;
    }

    /// What an intent says.
    pub fn on_intent(&mut self, i: &IntentMsg, out: &mut Vec<LogLine>) {
        if self.recognised != Some(i.most_probable) {
            self.recognised = Some(i.most_probable);
            let p = i
                .state_probs
                .get(i.most_probable as usize)
                .copied()
                .unwrap_or(f64::NAN);
            out.push(LogLine {
                level: Level::Info,
                name: "recognizer",
                message: format!(
                    "recognised {} (p {:.2}) at t {:.3} s",
                    self.name(i.most_probable),
                    p,
                    i.time
                ),
            });
        }
        self.recognizer_overruns.0 = i.budget_overruns;
        self.lost_states.0 = i.lost_states;
    }

    /// One line per counter that grew since the last call (call it about once a second).
    pub fn summarise_counters(&mut self, out: &mut Vec<LogLine>) {
        let counters: [(&mut (u64, u64), &'static str, &str); 4] = [
            (
                &mut self.controller_overruns,
                "controller",
                "ticks over the per-tick budget",
            ),
            (
                &mut self.refused_intents,
                "controller",
                "intents refused (bad values or another session's)",
            ),
            (
                &mut self.recognizer_overruns,
                "recognizer",
                "ticks over the per-tick budget",
            ),
            (
                &mut self.lost_states,
                "recognizer",
                "states lost to its subscriber buffer",
            ),
        ];
        for ((now, said), name, what) in counters.map(|(c, n, w)| ((c.0, &mut c.1), n, w)) {
            if now > *said {
                out.push(LogLine {
                    level: Level::Warning,
                    name,
                    message: format!("{} {what} ({} since start-up)", now - *said, now),
                });
            }
            *said = now;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn state(sequence: u64, flags: u32) -> PlantStateMsg {
        PlantStateMsg {
            sequence,
            time: sequence as f64 * 1e-3,
            period: 1e-3,
            flags,
            ..Default::default()
        }
    }

    #[test]
    fn a_watchdog_halt_is_said_when_it_starts_and_when_it_ends() {
        let mut e = LoopEvents::new(vec![]);
        let mut out = Vec::new();
        e.on_state(&state(1, 0), &mut out);
        e.on_state(&state(2, state_flags::WATCHDOG_HALT), &mut out);
        e.on_state(&state(3, state_flags::WATCHDOG_HALT), &mut out);
        e.on_state(&state(4, 0), &mut out);
        assert_eq!(out.len(), 2, "{out:?}");
        assert_eq!(out[0].level, Level::Warning);
        assert!(
            out[0].message.contains("watchdog halt at tick 2"),
            "{out:?}"
        );
        assert_eq!(out[1].level, Level::Info);
        assert!(!e.ended());
        e.on_state(&state(5, state_flags::END_OF_RUN), &mut out);
        assert!(e.ended() && out[2].message.starts_with("end of run"));
    }

    #[test]
    fn an_intent_older_than_the_threshold_is_stale() {
        let mut e = LoopEvents::new(vec![]);
        let mut out = Vec::new();
        e.on_state(&state(100, 0), &mut out);
        let command = |sequence, intent_sequence| CommandMsg {
            sequence,
            intent_sequence,
            ..Default::default()
        };
        e.on_command(&command(100, u64::MAX), &mut out);
        e.on_command(&command(101, 99), &mut out);
        assert!(out.is_empty(), "{out:?}");
        // 51 ticks of 1 ms: 51 ms > 50 ms.
        e.on_command(&command(150, 99), &mut out);
        assert_eq!(out.len(), 1);
        assert!(out[0].message.contains("51 ms old"), "{out:?}");
        e.on_command(&command(151, 150), &mut out);
        assert!(out[1].message.contains("fresh again"), "{out:?}");
    }

    #[test]
    fn counters_are_said_once_per_summary_with_their_growth() {
        let mut e = LoopEvents::new(vec!["S1".into(), "S2".into()]);
        let mut out = Vec::new();
        let mut i = IntentMsg {
            symbols: 1,
            most_probable: 1,
            ..Default::default()
        };
        i.state_probs[1] = 0.75;
        e.on_intent(&i, &mut out);
        assert_eq!(out.len(), 1);
        assert!(
            out[0].message.starts_with("recognised S2 (p 0.75)"),
            "{out:?}"
        );
        i.lost_states = 3;
        e.on_intent(&i, &mut out);
        i.lost_states = 7;
        e.on_intent(&i, &mut out);
        e.summarise_counters(&mut out);
        assert_eq!(out.len(), 2, "{out:?}");
        assert!(out[1].message.starts_with("7 states lost"), "{out:?}");
        e.summarise_counters(&mut out);
        assert_eq!(out.len(), 2, "nothing grew: nothing said");
    }
}
