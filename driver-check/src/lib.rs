//! # driver-check — does a robot driver keep the contract of docs/DRIVER.md?
//!
//! `check-driver --prefix P [--seconds S]` attaches to a running driver (the plant of run
//! `P`) in the controller's place and answers its states as the controller would, with a
//! small joint-6 velocity that encodes the state's sequence — and, on a fixed
//! [`Schedule`], also:
//!
//! - a block of **halt** commands (the arm must stop: zero applied, every module HALTED);
//! - a **malformed** command (a NaN velocity, then an unknown mode), each followed by one
//!   withheld answer so that it is the newest command at one whole step: the driver must
//!   **refuse** it (count it once in `rejected_commands`, halt with HALTED | ERROR);
//! - a **foreign** command (a sequence far ahead: another session's), a **late** one (an
//!   older sequence) and a **duplicate**, each with a marker velocity that must never be
//!   applied (they are *ignored*, not refused: not counted in `rejected_commands`);
//! - a block of **withheld** answers: the driver's watchdog must halt the arm
//!   [`WATCHDOG_TICKS`] ticks after the last command (flag WATCHDOG_HALT on every state
//!   while halted) and obey the next command at once.
//!
//! The binary records every state and every command it sent; [`evaluate`] (pure, unit
//! tested) turns the record into a [`Report`]: one [`RuleResult`] per rule, named, and the
//! timing figures (rate, jitter, drift). `check-driver` exits 0 only if every rule holds.
//!
//! [`WATCHDOG_TICKS`]: shm_types::messages::WATCHDOG_TICKS

use shm_types::messages::{command_mode, CommandMsg, PlantStateMsg};

/// What the checker does with a state (by its index since the first state it saw).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Action {
    /// Answer with the sequence's velocity ([`velocity_for`]).
    Velocity,
    /// Answer with a halt.
    Halt,
    /// Send no answer.
    Withhold,
    /// Answer with a NaN velocity (must be refused).
    BadNan,
    /// Answer with mode 7 (must be refused).
    BadMode,
    /// Send a command for a sequence far ahead (must be ignored), then the answer.
    Foreign,
    /// Answer, then send a late command (the previous sequence) and a duplicate (this
    /// sequence again), both with a marker velocity (must be ignored).
    LateAndDuplicate,
}

impl Action {
    /// Whether the checker answers the state with a valid velocity command.
    pub fn answers_with_velocity(self) -> bool {
        matches!(
            self,
            Action::Velocity | Action::Foreign | Action::LateAndDuplicate
        )
    }
}

/// Joint-6 velocity of a marker command (foreign, late, duplicate), rad/s: never a value
/// of [`velocity_for`].
pub const MARKER_VELOCITY: f64 = 0.05;
/// The mode of the malformed-mode probe.
pub const BAD_MODE: u32 = 7;
/// The checker's reason bit on its halt commands.
pub const CHECKER_HALT_REASON: u32 = 1 << 31;

/// The joint velocities answering state `sequence`: joint 6 at ±(1…16) mrad/s (the value
/// tells which command a step applied; the sign flips every 256 ticks so the arm barely
/// moves), the others 0.
pub fn velocity_for(sequence: u64) -> [f64; 6] {
    let magnitude = 0.001 * (1 + sequence % 16) as f64;
    let sign = if (sequence / 256) % 2 == 0 { 1.0 } else { -1.0 };
    [0.0, 0.0, 0.0, 0.0, 0.0, sign * magnitude]
}

/// The probes' place in the run, in ticks since the first state.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Schedule {
    /// Normal answers between probes.
    pub gap: u64,
    /// Length of the halt block.
    pub halt_ticks: u64,
    /// Length of the withheld block (the watchdog probe).
    pub withhold_ticks: u64,
    /// Ticks in all (the rest is normal answers).
    pub total: u64,
}

impl Schedule {
    /// A schedule for `seconds` at period `period` s: gaps of max(20 ticks, 0.2 s), halt and
    /// withheld blocks of max(10 ticks, 50 ms); at least long enough for every probe.
    pub fn new(period: f64, seconds: f64) -> Schedule {
        let ticks = |s: f64| (s / period).ceil() as u64;
        let gap = ticks(0.2).max(20);
        let block = ticks(0.05).max(10);
        let minimum = 8 * gap + 2 * block + 8;
        Schedule {
            gap,
            halt_ticks: block,
            withhold_ticks: block,
            total: ticks(seconds).max(minimum),
        }
    }

    /// What to do with the state `k` ticks after the first.
    pub fn action(&self, k: u64) -> Action {
        let g = self.gap;
        let mut at = g;
        if k < at {
            return Action::Velocity;
        }
        // Halt block.
        if k < at + self.halt_ticks {
            return Action::Halt;
        }
        at += self.halt_ticks + g;
        // Malformed: NaN, withheld; then after a gap the unknown mode, withheld.
        for bad in [Action::BadNan, Action::BadMode] {
            if k < at {
                return Action::Velocity;
            }
            if k == at {
                return bad;
            }
            if k == at + 1 {
                return Action::Withhold;
            }
            at += 2 + g;
        }
        if k < at {
            return Action::Velocity;
        }
        if k == at {
            return Action::Foreign;
        }
        at += 1 + g;
        if k < at {
            return Action::Velocity;
        }
        if k == at {
            return Action::LateAndDuplicate;
        }
        at += 1 + g;
        if k < at {
            return Action::Velocity;
        }
        if k < at + self.withhold_ticks {
            return Action::Withhold;
        }
        Action::Velocity
    }
}

/// A state as received.
#[derive(Debug, Clone, Copy)]
pub struct Received {
    /// The message.
    pub state: PlantStateMsg,
    /// `CLOCK_MONOTONIC` when the checker took it, ns.
    pub receive_ns: u64,
}

/// A command as sent.
#[derive(Debug, Clone, Copy)]
pub struct Sent {
    /// The message.
    pub command: CommandMsg,
    /// `CLOCK_MONOTONIC` when sent, ns.
    pub sent_ns: u64,
}

/// Everything the checker saw and did.
#[derive(Debug, Clone, Default)]
pub struct Record {
    /// States in the order received.
    pub states: Vec<Received>,
    /// Commands in the order sent.
    pub sent: Vec<Sent>,
    /// The first state's sequence (k = sequence − first).
    pub first_sequence: u64,
    /// The schedule the checker followed.
    pub schedule: Option<Schedule>,
    /// The arm identity expected (`--arm FILE`), if any.
    pub expected_arm: Option<u64>,
    /// Whether the end of the run was waited for, and how it went: `Some(true)` an
    /// END_OF_RUN state came (and nothing of its session after it), `Some(false)` not.
    pub end_of_run: Option<bool>,
    /// States of the same session that came after END_OF_RUN.
    pub states_after_end: u64,
}

/// One rule's verdict.
#[derive(Debug, Clone, PartialEq)]
pub struct RuleResult {
    /// The rule's name (stable; the tests and docs/DRIVER.md use it).
    pub rule: &'static str,
    /// `None`: not checked (and why in `detail`); `Some(true)` holds; `Some(false)` broken.
    pub holds: Option<bool>,
    /// What was measured, or the first violation.
    pub detail: String,
}

/// The timing figures.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Timing {
    /// The driver's period, s.
    pub period: f64,
    /// States received.
    pub states: u64,
    /// Mean publication interval over the run, s.
    pub mean_interval: f64,
    /// Median, 99th percentile and largest |interval − period|, s.
    pub jitter_p50: f64,
    /// 99th percentile of |interval − period|, s.
    pub jitter_p99: f64,
    /// Largest |interval − period|, s.
    pub jitter_max: f64,
    /// Watchdog: ticks from the last command's step to the halting step.
    pub watchdog_delay_ticks: Option<u64>,
    /// Watchdog: from sending the last command to the first state reporting the halt, s.
    pub watchdog_delay_seconds: Option<f64>,
}

/// The outcome of a check.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Report {
    /// Every rule, in order.
    pub rules: Vec<RuleResult>,
    /// The figures.
    pub timing: Timing,
}

impl Report {
    /// Whether every checked rule holds (and at least one was checked).
    pub fn passed(&self) -> bool {
        self.rules.iter().all(|r| r.holds != Some(false))
            && self.rules.iter().any(|r| r.holds == Some(true))
    }

    /// The rules that are broken.
    pub fn broken(&self) -> Vec<&'static str> {
        self.rules
            .iter()
            .filter(|r| r.holds == Some(false))
            .map(|r| r.rule)
            .collect()
    }

    /// The report as text, one line per rule and figure.
    pub fn text(&self) -> String {
        let t = &self.timing;
        let mut s = format!(
            "rate: period {:.6} s ({:.1} Hz), {} states, mean interval {:.6} s; jitter |interval − period| p50 {:.1} µs, p99 {:.1} µs, max {:.1} µs\n",
            t.period,
            1.0 / t.period,
            t.states,
            t.mean_interval,
            t.jitter_p50 * 1e6,
            t.jitter_p99 * 1e6,
            t.jitter_max * 1e6
        );
        if let (Some(k), Some(sec)) = (t.watchdog_delay_ticks, t.watchdog_delay_seconds) {
            s.push_str(&format!(
                "watchdog: halted {k} ticks after the last command's step, {:.2} ms after it was sent\n",
                sec * 1e3
            ));
        }
        for r in &self.rules {
            let verdict = match r.holds {
                Some(true) => "PASS",
                Some(false) => "FAIL",
                None => "SKIP",
            };
            s.push_str(&format!("{verdict} {}: {}\n", r.rule, r.detail));
        }
        s.push_str(if self.passed() {
            "every rule holds\n"
        } else {
            "rules broken\n"
        });
        s
    }

    /// The report as JSON.
    pub fn json(&self) -> serde_json::Value {
        let t = &self.timing;
        serde_json::json!({
            "passed": self.passed(),
            "broken": self.broken(),
            "rules": self.rules.iter().map(|r| serde_json::json!({
                "rule": r.rule, "holds": r.holds, "detail": r.detail,
            })).collect::<Vec<_>>(),
            "timing": {
                "period": t.period, "states": t.states, "mean_interval": t.mean_interval,
                "jitter_p50": t.jitter_p50, "jitter_p99": t.jitter_p99, "jitter_max": t.jitter_max,
                "watchdog_delay_ticks": t.watchdog_delay_ticks,
                "watchdog_delay_seconds": t.watchdog_delay_seconds,
            },
        })
    }
}

mod evaluate;
pub use evaluate::evaluate;

/// The command the checker sends for state `seq` under action `a` (the first of them;
/// [`extra_commands`] the probes that follow).
pub fn answer(a: Action, state: &PlantStateMsg, receive_ns: u64) -> Option<CommandMsg> {
    let base = CommandMsg {
        sequence: state.sequence,
        time: state.time,
        receive_ns,
        send_ns: 0,
        joint_velocities: velocity_for(state.sequence),
        mode: command_mode::VELOCITY,
        reasons: 0,
        intent_sequence: u64::MAX,
        // A checker applies no fixture: plain commands.
        fixture_weight: 0.0,
        refused_intents: 0,
        budget_overruns: 0,
    };
    match a {
        Action::Withhold => None,
        Action::Velocity | Action::Foreign | Action::LateAndDuplicate => Some(base),
        Action::Halt => Some(CommandMsg {
            joint_velocities: [0.0; 6],
            mode: command_mode::HALT,
            reasons: CHECKER_HALT_REASON,
            ..base
        }),
        Action::BadNan => {
            let mut c = base;
            c.joint_velocities[5] = f64::NAN;
            Some(c)
        }
        Action::BadMode => Some(CommandMsg {
            mode: BAD_MODE,
            ..base
        }),
    }
}

/// Probes sent before (`before = true`) or after the answer.
pub fn extra_commands(a: Action, state: &PlantStateMsg, before: bool) -> Vec<CommandMsg> {
    let mut marker = CommandMsg {
        sequence: state.sequence,
        time: state.time,
        joint_velocities: [0.0, 0.0, 0.0, 0.0, 0.0, MARKER_VELOCITY],
        mode: command_mode::VELOCITY,
        intent_sequence: u64::MAX,
        ..CommandMsg::default()
    };
    match (a, before) {
        (Action::Foreign, true) => {
            marker.sequence = state.sequence + 1_000_000;
            vec![marker]
        }
        (Action::LateAndDuplicate, false) => {
            let late = CommandMsg {
                sequence: state.sequence.saturating_sub(1),
                ..marker
            };
            vec![late, marker]
        }
        _ => Vec::new(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use shm_types::messages::{joint_status, state_flags, WATCHDOG_TICKS};

    /// A simulated driver that keeps every rule (or, with `defect`, breaks one), fed with
    /// the checker's commands, every command in time.
    fn simulate(defect: Option<&str>) -> Record {
        let period = 0.001;
        let schedule = Schedule::new(period, 0.0);
        let mut rec = Record {
            first_sequence: 0,
            schedule: Some(schedule),
            ..Record::default()
        };
        let mut newest: Option<CommandMsg> = None;
        let mut state = PlantStateMsg {
            period,
            session: 5,
            arm_id: 9,
            tool_orientation: [0.0, 0.0, 0.0, 1.0],
            ..PlantStateMsg::default()
        };
        let mut watchdog = false;
        for n in 0..schedule.total {
            state.sequence = n;
            state.time = n as f64 * period;
            state.publish_ns = 1_000_000 + n * 1_000_000;
            state.flags = if watchdog {
                state_flags::WATCHDOG_HALT
            } else {
                0
            };
            rec.states.push(Received {
                state,
                receive_ns: state.publish_ns + 10_000,
            });
            let a = schedule.action(n);
            let mut cmds = extra_commands(a, &state, true);
            cmds.extend(answer(a, &state, 0));
            cmds.extend(extra_commands(a, &state, false));
            for c in cmds {
                rec.sent.push(Sent {
                    command: c,
                    sent_ns: state.publish_ns + 20_000,
                });
                if c.sequence > n || newest.is_some_and(|m| c.sequence <= m.sequence) {
                    continue;
                }
                if c.mode != command_mode::HALT && !c.is_valid_velocity() {
                    state.rejected_commands += 1;
                }
                newest = Some(c);
            }
            // The step.
            watchdog = false;
            state.applied_commands = [0.0; 6];
            state.joint_status = [joint_status::HALTED; 6];
            match newest {
                Some(c) if c.sequence + WATCHDOG_TICKS > n || defect == Some("no-watchdog") => {
                    if c.mode == command_mode::HALT && defect != Some("ignore-halt") {
                    } else if c.mode == command_mode::HALT {
                        state.joint_status = [0; 6];
                        state.applied_commands = velocity_for(n);
                    } else if !c.is_valid_velocity() {
                        state.joint_status = [joint_status::HALTED | joint_status::ERROR; 6];
                    } else {
                        state.applied_commands = c.joint_velocities;
                        state.joint_status = [0; 6];
                    }
                }
                _ => watchdog = newest.is_some(),
            }
        }
        rec
    }

    #[test]
    fn a_driver_that_keeps_the_rules_passes_every_rule() {
        let report = evaluate(&simulate(None));
        assert!(report.passed(), "{}", report.text());
        assert_eq!(report.timing.watchdog_delay_ticks, Some(2));
        let checked = report
            .rules
            .iter()
            .filter(|r| r.holds == Some(true))
            .count();
        assert_eq!(checked, report.rules.len() - 1, "{}", report.text()); // all but end-of-run
    }

    #[test]
    fn a_driver_that_ignores_the_halt_fails_the_halt_rule() {
        let report = evaluate(&simulate(Some("ignore-halt")));
        assert!(!report.passed());
        assert!(
            report.broken().iter().any(|r| r.starts_with("halt obeyed")),
            "{}",
            report.text()
        );
    }

    #[test]
    fn a_driver_without_a_watchdog_fails_the_watchdog_rule() {
        let report = evaluate(&simulate(Some("no-watchdog")));
        assert!(
            report
                .broken()
                .iter()
                .any(|r| r.starts_with("watchdog: halt")),
            "{}",
            report.text()
        );
    }

    /// The first state answered again after the watchdog block of `rec`.
    fn resumed_at(rec: &Record) -> u64 {
        let s = rec.schedule.unwrap();
        let first = (0..s.total)
            .find(|&n| s.action(n) == Action::Withhold && s.action(n + 1) == Action::Withhold)
            .unwrap();
        first + s.withhold_ticks
    }

    #[test]
    fn the_resume_is_judged_on_the_first_step_with_an_answer_in_time() {
        // The answer to the first state after the watchdog block left late (the checker
        // stalled): the driver rightly stayed halted one step more — no violation.
        let mut rec = simulate(None);
        let end = resumed_at(&rec);
        let publish = |rec: &Record, m: u64| rec.states[m as usize].state.publish_ns;
        let late = publish(&rec, end + 2) - 100_000;
        for c in rec.sent.iter_mut().filter(|c| c.command.sequence == end) {
            c.sent_ns = late;
        }
        let halted = rec.states[end as usize].state;
        rec.states[end as usize + 2].state.applied_commands = halted.applied_commands;
        rec.states[end as usize + 2].state.joint_status = halted.joint_status;
        rec.states[end as usize + 2].state.flags = halted.flags;
        let report = evaluate(&rec);
        assert!(report.passed(), "{}", report.text());
        // A driver that stays halted after the commands came back fails, naming the state.
        let mut rec = simulate(None);
        let end = resumed_at(&rec);
        let halted = rec.states[end as usize].state;
        for m in end + 2..end + 2 + RESUME_CHECK_SPAN {
            let s = &mut rec.states[m as usize].state;
            s.applied_commands = halted.applied_commands;
            s.joint_status = halted.joint_status;
            s.flags = halted.flags;
        }
        let report = evaluate(&rec);
        let broken = report.broken();
        assert!(
            broken
                .iter()
                .any(|r| r.starts_with("watchdog: the next command moves the arm")),
            "{}",
            report.text()
        );
    }

    /// States after the watchdog block that a never-resuming driver is simulated over.
    const RESUME_CHECK_SPAN: u64 = 12;

    #[test]
    fn a_drifting_driver_fails_the_rate_rule() {
        let mut rec = simulate(None);
        for (i, r) in rec.states.iter_mut().enumerate() {
            // 5 % slower than its period: a relative sleep of T after each tick's work.
            r.state.publish_ns = 1_000_000 + i as u64 * 1_050_000;
            r.receive_ns = r.state.publish_ns + 10_000;
        }
        let report = evaluate(&rec);
        assert!(
            report.broken().iter().any(|r| r.starts_with("rate")),
            "{}",
            report.text()
        );
    }

    #[test]
    fn the_schedule_has_every_probe() {
        let s = Schedule::new(0.001, 0.0);
        let actions: Vec<Action> = (0..s.total).map(|k| s.action(k)).collect();
        for a in [
            Action::Halt,
            Action::BadNan,
            Action::BadMode,
            Action::Foreign,
            Action::LateAndDuplicate,
            Action::Withhold,
        ] {
            assert!(actions.contains(&a), "{a:?}");
        }
        assert_eq!(
            actions.iter().filter(|a| **a == Action::Withhold).count() as u64,
            2 + s.withhold_ticks
        );
    }
}
