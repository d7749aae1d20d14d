//! The judge: a record of states and commands against every rule of docs/DRIVER.md.

use crate::{
    velocity_for, Action, Record, Report, RuleResult, Schedule, Timing, BAD_MODE, MARKER_VELOCITY,
};
use shm_types::messages::{joint_status, state_flags, PlantStateMsg, WATCHDOG_TICKS};

/// How many ticks after the watchdog block the resume rule looks for an answer that reached
/// the driver in time.
const RESUME_WINDOW_TICKS: u64 = 8;

/// Collects the first violation of a rule and how often it held.
struct Rule {
    name: &'static str,
    checked: u64,
    first_violation: Option<String>,
    violations: u64,
}

impl Rule {
    fn new(name: &'static str) -> Rule {
        Rule {
            name,
            checked: 0,
            first_violation: None,
            violations: 0,
        }
    }
    fn check(&mut self, ok: bool, why: impl FnOnce() -> String) {
        self.checked += 1;
        if !ok {
            self.violations += 1;
            if self.first_violation.is_none() {
                self.first_violation = Some(why());
            }
        }
    }
    fn result(self, what: &str) -> RuleResult {
        match (self.checked, self.first_violation) {
            (0, _) => RuleResult {
                rule: self.name,
                holds: None,
                detail: format!("not checked ({what}: no state to check)"),
            },
            (n, None) => RuleResult {
                rule: self.name,
                holds: Some(true),
                detail: format!("{what}: {n} checked"),
            },
            (n, Some(v)) => RuleResult {
                rule: self.name,
                holds: Some(false),
                detail: format!("{} of {n} broken; first: {v}", self.violations),
            },
        }
    }
}

fn all_halted(s: &PlantStateMsg, bits: u32) -> bool {
    s.applied_commands.iter().all(|v| *v == 0.0) && s.joint_status.iter().all(|j| j & bits == bits)
}

fn percentile(sorted: &[f64], p: f64) -> f64 {
    if sorted.is_empty() {
        return 0.0;
    }
    let i = ((sorted.len() - 1) as f64 * p).round() as usize;
    sorted[i]
}

/// Judges a record against every rule of the contract.
pub fn evaluate(record: &Record) -> Report {
    let mut report = Report::default();
    let states = &record.states;
    let Some(first) = states.first() else {
        report.rules.push(RuleResult {
            rule: "attach",
            holds: Some(false),
            detail: "no state received".into(),
        });
        return report;
    };
    let schedule = record
        .schedule
        .unwrap_or(Schedule::new(first.state.period.max(1e-6), 0.0));
    let first_seq = record.first_sequence;
    let k_of = |seq: u64| seq.checked_sub(first_seq);
    let action = |seq: u64| k_of(seq).map(|k| schedule.action(k));
    let sent_answer = |seq: u64| {
        record
            .sent
            .iter()
            .find(|s| s.command.sequence == seq && s.command.joint_velocities[5] != MARKER_VELOCITY)
    };
    let period = first.state.period;

    // --- Sequence, time, session, period, publication time.
    let mut sequence = Rule::new("sequence: +1 per tick, never repeated or back");
    let mut time = Rule::new("time = sequence · period");
    let mut session = Rule::new("session: constant, non-zero, not in the future");
    let mut period_rule = Rule::new("period: positive, finite, constant");
    let mut publish = Rule::new("publish_ns: increasing, before the state was received");
    let mut values = Rule::new("state values finite, orientation a unit quaternion");
    let mut flags = Rule::new("flags: only END_OF_RUN, EMERGENCY_STOP, WATCHDOG_HALT");
    let mut arm = Rule::new("arm_id: non-zero (and the --arm file's identity)");
    for (i, r) in states.iter().enumerate() {
        let s = &r.state;
        if i > 0 {
            let p = &states[i - 1].state;
            sequence.check(s.sequence == p.sequence + 1, || {
                format!("state {} after state {}", s.sequence, p.sequence)
            });
            publish.check(s.publish_ns > p.publish_ns, || {
                format!(
                    "state {} published at {} ns, the one before at {} ns",
                    s.sequence, s.publish_ns, p.publish_ns
                )
            });
        }
        time.check(
            (s.time - s.sequence as f64 * s.period).abs() <= 1e-9 * (1.0 + s.time.abs()),
            || {
                format!(
                    "state {}: time {} ≠ {} · {}",
                    s.sequence, s.time, s.sequence, s.period
                )
            },
        );
        session.check(
            s.session == first.state.session && s.session != 0 && s.session <= r.receive_ns,
            || {
                format!(
                    "state {}: session {} (first {})",
                    s.sequence, s.session, first.state.session
                )
            },
        );
        period_rule.check(
            s.period.is_finite() && s.period > 0.0 && s.period == period,
            || format!("state {}: period {} (first {period})", s.sequence, s.period),
        );
        publish.check(s.publish_ns <= r.receive_ns, || {
            format!(
                "state {}: publish_ns {} after it was received ({})",
                s.sequence, s.publish_ns, r.receive_ns
            )
        });
        let finite = s
            .joint_positions
            .iter()
            .chain(&s.joint_velocities)
            .chain(&s.applied_commands)
            .chain(&s.wrench_sensor)
            .chain(&s.wrench_tool_base)
            .chain(&s.tool_position)
            .chain(&s.tool_orientation)
            .all(|v| v.is_finite())
            && s.sensor_age.is_finite()
            && s.sensor_age >= 0.0;
        let norm = s.tool_orientation.iter().map(|v| v * v).sum::<f64>().sqrt();
        values.check(finite && (norm - 1.0).abs() < 1e-6, || {
            format!(
                "state {}: a non-finite value or |orientation| = {norm}",
                s.sequence
            )
        });
        let known =
            state_flags::END_OF_RUN | state_flags::EMERGENCY_STOP | state_flags::WATCHDOG_HALT;
        flags.check(s.flags & !known == 0, || {
            format!("state {}: flags {:#x}", s.sequence, s.flags)
        });
        arm.check(
            s.arm_id != 0 && record.expected_arm.is_none_or(|a| a == s.arm_id),
            || match record.expected_arm {
                Some(a) if s.arm_id != 0 => format!(
                    "state {}: arm_id {:#018x}, the --arm file's is {a:#018x}",
                    s.sequence, s.arm_id
                ),
                _ => format!("state {}: arm_id 0 (not filled in)", s.sequence),
            },
        );
    }

    // --- Timing.
    let mut intervals: Vec<f64> = states
        .windows(2)
        .filter(|w| w[1].state.sequence == w[0].state.sequence + 1)
        .map(|w| (w[1].state.publish_ns - w[0].state.publish_ns) as f64 * 1e-9)
        .collect();
    let last = states.last().unwrap();
    let span_ticks = last.state.sequence.saturating_sub(first.state.sequence);
    let mean_interval = if span_ticks > 0 {
        (last.state.publish_ns.saturating_sub(first.state.publish_ns)) as f64 * 1e-9
            / span_ticks as f64
    } else {
        0.0
    };
    let mut jitter: Vec<f64> = intervals.iter().map(|i| (i - period).abs()).collect();
    jitter.sort_by(f64::total_cmp);
    intervals.clear();
    report.timing = Timing {
        period,
        states: states.len() as u64,
        mean_interval,
        jitter_p50: percentile(&jitter, 0.5),
        jitter_p99: percentile(&jitter, 0.99),
        jitter_max: jitter.last().copied().unwrap_or(0.0),
        watchdog_delay_ticks: None,
        watchdog_delay_seconds: None,
    };
    let mut rate =
        Rule::new("rate: mean interval within 1 % of the period (absolute deadlines, no drift)");
    if span_ticks >= 100 {
        rate.check((mean_interval - period).abs() <= 0.01 * period, || {
            format!(
                "mean interval {:.3} µs over {span_ticks} ticks, period {:.3} µs: the driver drifts (sleep to absolute deadlines t0 + n·T)",
                mean_interval * 1e6,
                period * 1e6
            )
        });
    }

    // --- Commands: applied, halts, refusals, ignored markers, watchdog.
    let by_seq = |seq: u64| {
        states
            .iter()
            .find(|r| r.state.sequence == seq)
            .map(|r| &r.state)
    };
    let mut applied =
        Rule::new("velocity commands applied (the newest, or the one before after a late answer)");
    let mut halt = Rule::new("halt obeyed: zero applied, every module HALTED");
    let mut refusal = Rule::new("malformed command refused: halted with HALTED | ERROR");
    let mut refused_count = Rule::new("rejected_commands: +1 per malformed command, nothing else");
    let mut ignored = Rule::new("foreign, late and duplicate commands never applied");
    let mut watchdog =
        Rule::new("watchdog: halt ≤ 2 ticks after the last command, WATCHDOG_HALT while halted");
    let mut resume = Rule::new("watchdog: the next command moves the arm at once");
    let mut spurious = Rule::new("no WATCHDOG_HALT while commands come");
    // The watchdog block: the only run of two or more withheld answers.
    let block_first = (first_seq..first_seq + schedule.total)
        .find(|&s| action(s) == Some(Action::Withhold) && action(s + 1) == Some(Action::Withhold));
    for r in states.iter() {
        let s = &r.state;
        let m = s.sequence;
        if m < first_seq + 2 {
            continue;
        }
        let (Some(a1), Some(a2)) = (action(m - 1), action(m - 2)) else {
            continue;
        };
        // What the checker actually sent (it answers only the newest state when it fell
        // behind): a withheld answer was meant, any other missing one is the checker's.
        let sent = |seq: u64, a: Action| (a == Action::Withhold) == sent_answer(seq).is_none();
        let as_planned = sent(m - 1, a1) && sent(m - 2, a2);
        let in_watchdog_window =
            block_first.is_some_and(|b| m >= b && m <= b + schedule.withhold_ticks + 3);
        let v = s.applied_commands[5];
        let (a1, a2) = if as_planned {
            (a1, a2)
        } else {
            // Judged by the marker and spurious-halt rules only.
            (Action::Withhold, Action::Withhold)
        };
        ignored.check(v != MARKER_VELOCITY, || {
            format!("state {m}: applied the marker velocity {MARKER_VELOCITY} of a foreign, late or duplicate command")
        });
        if s.flags & state_flags::END_OF_RUN != 0 {
            continue;
        }
        // A watchdog halt after late answers is judged by the spurious-halt rule below.
        if a1.answers_with_velocity()
            && a2.answers_with_velocity()
            && s.flags & state_flags::WATCHDOG_HALT == 0
        {
            let ok = (v == velocity_for(m - 1)[5] || v == velocity_for(m - 2)[5])
                && s.applied_commands[..5].iter().all(|x| *x == 0.0)
                && s.joint_status
                    .iter()
                    .all(|j| j & joint_status::HALTED == 0 || j & joint_status::BEYOND_LIMIT != 0);
            applied.check(ok, || {
                format!(
                    "state {m}: applied {:?}, status {:?}, flags {:#x}; the commands for {} and {} were {:?} and {:?} (sent: {}, {})",
                    s.applied_commands, s.joint_status, s.flags, m - 1, m - 2, velocity_for(m - 1)[5], velocity_for(m - 2)[5],
                    sent_answer(m - 1).is_some(), sent_answer(m - 2).is_some()
                )
            });
        }
        if a1 == Action::Halt && a2 == Action::Halt {
            halt.check(
                all_halted(s, joint_status::HALTED) && s.flags & state_flags::WATCHDOG_HALT == 0,
                || {
                    format!(
                        "state {m}: after two halt commands applied {:?}, status {:?}, flags {:#x}",
                        s.applied_commands, s.joint_status, s.flags
                    )
                },
            );
        }
        if a1 == Action::Withhold && matches!(a2, Action::BadNan | Action::BadMode) {
            refusal.check(
                all_halted(s, joint_status::HALTED | joint_status::ERROR) && s.flags & state_flags::WATCHDOG_HALT == 0,
                || format!("state {m}: the newest command ({} for state {}) was malformed, yet applied {:?}, status {:?}, flags {:#x}", if a2 == Action::BadNan { "a NaN velocity" } else { "mode 7" }, m - 2, s.applied_commands, s.joint_status, s.flags),
            );
        }
        if !in_watchdog_window && s.flags & state_flags::WATCHDOG_HALT != 0 {
            // Spurious only if the answer to m − 2 had a whole period before the step
            // from m − 1 (≈ when state m was published).
            let in_time = sent_answer(m - 2)
                .is_some_and(|c| c.sent_ns + (period * 1e9) as u64 <= s.publish_ns)
                && a2.answers_with_velocity();
            spurious.check(!in_time, || {
                format!("state {m}: WATCHDOG_HALT although the command for state {} was sent a period before the step", m - 2)
            });
        } else if !in_watchdog_window {
            spurious.check(true, String::new);
        }
    }
    // Refusal count: over the whole record, exactly two more.
    if let (Some(a), Some(b)) = (
        states.first(),
        states
            .iter()
            .rev()
            .find(|r| r.state.flags & state_flags::END_OF_RUN == 0),
    ) {
        let probes_sent = record
            .sent
            .iter()
            .filter(|c| {
                c.command.mode == BAD_MODE || c.command.joint_velocities.iter().any(|v| v.is_nan())
            })
            .count() as u64;
        if probes_sent > 0 {
            let rise = b
                .state
                .rejected_commands
                .saturating_sub(a.state.rejected_commands);
            refused_count.check(rise == probes_sent, || {
                format!("rejected_commands rose by {rise} for {probes_sent} malformed commands (count each once; foreign, late and duplicate ones are ignored, not refused)")
            });
        }
    }
    // Watchdog episode.
    if let Some(b) = block_first {
        let last_cmd = b - 1;
        let end = b + schedule.withhold_ticks; // first answered again
        let first_halted = (b..=end + 1)
            .find(|&m| by_seq(m).is_some_and(|s| s.flags & state_flags::WATCHDOG_HALT != 0));
        match first_halted {
            None => watchdog.check(false, || {
                format!(
                    "no state carried WATCHDOG_HALT after the commands stopped at state {last_cmd}"
                )
            }),
            Some(h) => {
                let delay = h - 1 - last_cmd;
                report.timing.watchdog_delay_ticks = Some(delay);
                if let (Some(c), Some(s)) = (sent_answer(last_cmd), by_seq(h)) {
                    report.timing.watchdog_delay_seconds =
                        Some(s.publish_ns.saturating_sub(c.sent_ns) as f64 * 1e-9);
                }
                watchdog.check((1..=WATCHDOG_TICKS).contains(&delay), || {
                    format!("the last command answered state {last_cmd}; the arm halted on the step from state {} ({delay} ticks later; the rule is {WATCHDOG_TICKS})", h - 1)
                });
                for m in h..end {
                    if let Some(s) = by_seq(m) {
                        watchdog.check(all_halted(s, joint_status::HALTED) && s.flags & state_flags::WATCHDOG_HALT != 0, || {
                            format!("state {m} (no command since {last_cmd}): applied {:?}, status {:?}, flags {:#x}", s.applied_commands, s.joint_status, s.flags)
                        });
                    }
                }
            }
        }
        // Resumed: on the first step that had an answer in time — from state end + 1 when
        // the answer to `end` reached the driver a period before, else the next one whose
        // answer did (a checker or a machine that stalled makes an answer late, and a late
        // answer is rightly not applied; the spurious-halt rule's measure of "in time").
        let judged = (end + 2..=end + 2 + RESUME_WINDOW_TICKS).find_map(|m| {
            let s = by_seq(m)?;
            let in_time = action(m - 2).is_some_and(|a| a.answers_with_velocity())
                && sent_answer(m - 2)
                    .is_some_and(|c| c.sent_ns + (period * 1e9) as u64 <= s.publish_ns);
            in_time.then_some((m, s))
        });
        match judged {
            Some((m, s)) => {
                resume.check(s.flags & state_flags::WATCHDOG_HALT == 0 && !all_halted(s, joint_status::HALTED), || {
                    format!("state {m}: commands came again from state {end} (the one for state {} a period before this step), yet flags {:#x}, applied {:?}", m - 2, s.flags, s.applied_commands)
                });
            }
            None => resume.check(false, || {
                format!("no answer after the watchdog block (from state {end}) was sent a period before its step within {RESUME_WINDOW_TICKS} ticks: the checker fell behind, the rule cannot be judged")
            }),
        }
    }

    let mut end_rule = Rule::new("end of run: a last state with END_OF_RUN, nothing after it");
    match record.end_of_run {
        Some(came) => end_rule.check(came && record.states_after_end == 0, || {
            if came {
                format!(
                    "{} states of the session came after END_OF_RUN",
                    record.states_after_end
                )
            } else {
                "no END_OF_RUN state came within the end timeout".into()
            }
        }),
        None => {}
    }

    report.rules = vec![
        sequence.result("consecutive states"),
        time.result("states"),
        session.result("states"),
        period_rule.result("states"),
        publish.result("states"),
        values.result("states"),
        flags.result("states"),
        arm.result("states"),
        rate.result("runs of ≥ 100 ticks"),
        applied.result("steps after two velocity commands"),
        halt.result("steps after two halt commands"),
        refusal.result("steps after a malformed command"),
        refused_count.result("runs with malformed commands"),
        ignored.result("states"),
        watchdog.result("states of the watchdog episode"),
        resume.result("the state after the episode"),
        spurious.result("states outside the watchdog episode"),
        end_rule.result("--until-end"),
    ];
    if let Some(r) = report.rules.last_mut() {
        if r.holds.is_none() {
            r.detail = "not checked (run with --until-end)".into();
        }
    }
    report
}
