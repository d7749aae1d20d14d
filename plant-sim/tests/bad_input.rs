//! Bad commands to the plant's loop, over real iceoryx2 channels in this process: the test
//! plays the controller and sends, tick by tick, fine, non-finite (NaN / ±Inf), unknown-mode,
//! duplicate, out-of-order and future (another session's) commands, or none at all, then
//! reads the next state the plant publishes.
//!
//! What must hold for every generated stream: no panic; every applied joint velocity
//! finite; a refused command halts the arm (zero applied velocity) and is counted; a
//! duplicate, out-of-order or future command never replaces the newest one and is counted;
//! without a fresh command the watchdog halts the arm on the second tick.

use plant_sim::plant::PlantConfig;
use plant_sim::process::{PlantLoop, WATCHDOG_TICKS};
use proptest::prelude::*;
use proptest::test_runner::{Config, TestRunner};
use shm_types::messages::{command_mode, state_flags, CommandMsg, PlantStateMsg};
use shm_types::services::{node, unique_run_prefix, Inbox, Outbox, ServiceNames};
use shm_types::task::TaskDescription;
use std::cell::RefCell;

#[derive(Debug, Clone, Copy, PartialEq)]
enum Kind {
    Fine(f64),
    Value(usize, f64),
    UnknownMode,
    Halt,
}

#[derive(Debug, Clone, Copy)]
enum Send {
    /// The command for this tick's state.
    Current(Kind),
    /// The command for this tick twice.
    Twice(Kind),
    /// This tick's, then an older one (k ticks back).
    ThenOlder(Kind, u64),
    /// One for a state not yet published (another session's), then maybe this tick's.
    Future(u64, Option<Kind>),
    /// Nothing (the controller is late or gone).
    Nothing,
}

fn kind() -> impl Strategy<Value = Kind> {
    prop_oneof![
        4 => (-0.05f64..0.05).prop_map(Kind::Fine),
        2 => (0usize..6, prop_oneof![Just(f64::NAN), Just(f64::INFINITY), Just(f64::NEG_INFINITY)])
            .prop_map(|(i, v)| Kind::Value(i, v)),
        1 => Just(Kind::UnknownMode),
        1 => Just(Kind::Halt),
    ]
}

fn send() -> impl Strategy<Value = Send> {
    prop_oneof![
        6 => kind().prop_map(Send::Current),
        1 => kind().prop_map(Send::Twice),
        1 => (kind(), 1u64..5).prop_map(|(k, b)| Send::ThenOlder(k, b)),
        1 => (1u64..1000, prop::option::of(kind())).prop_map(|(a, k)| Send::Future(a, k)),
        2 => Just(Send::Nothing),
    ]
}

fn command(sequence: u64, kind: Kind) -> CommandMsg {
    let mut c = CommandMsg {
        sequence,
        mode: command_mode::VELOCITY,
        ..CommandMsg::default()
    };
    match kind {
        Kind::Fine(v) => c.joint_velocities = [v; 6],
        Kind::Value(i, v) => c.joint_velocities[i] = v,
        Kind::UnknownMode => c.mode = 7,
        Kind::Halt => c.mode = command_mode::HALT,
    }
    c
}

fn refused(kind: Kind) -> bool {
    matches!(kind, Kind::Value(..) | Kind::UnknownMode)
}

#[derive(Debug, Default, Clone, Copy, PartialEq, Eq)]
struct Expected {
    rejected: u64,
    duplicates: u64,
    out_of_order: u64,
    foreign: u64,
    watchdog_halts: u64,
}

#[test]
fn bad_commands_are_refused_and_counted_and_never_reach_a_joint() {
    let task = TaskDescription::builtin("planar").unwrap();
    let names = ServiceNames::new(&unique_run_prefix("plantbad")).unwrap();
    let node = node("plant-bad-input").unwrap();
    let pl = RefCell::new(PlantLoop::new(PlantConfig::new(task), &node, &names, 100_000).unwrap());
    let commands: Outbox<CommandMsg> = Outbox::open(&node, &names.command).unwrap();
    let states: Inbox<PlantStateMsg> = Inbox::open(&node, &names.state).unwrap();
    let expected = RefCell::new(Expected::default());
    // The newest command the plant holds (sequence, kind), as the test expects it.
    let newest: RefCell<Option<(u64, Kind)>> = RefCell::new(None);
    pl.borrow_mut().publish(0).unwrap();

    let mut runner = TestRunner::new(Config {
        cases: 48,
        ..Config::default()
    });
    runner
        .run(&prop::collection::vec(send(), 1..80), |ticks| {
            let mut pl = pl.borrow_mut();
            let mut e = expected.borrow_mut();
            let mut newest = newest.borrow_mut();
            for send in ticks {
                while states.receive().unwrap().is_some() {}
                let seq = pl.sequence();
                let mut sent: Vec<CommandMsg> = Vec::new();
                match send {
                    Send::Current(k) => sent.push(command(seq, k)),
                    Send::Twice(k) => {
                        sent.push(command(seq, k));
                        sent.push(command(seq, k));
                    }
                    Send::ThenOlder(k, back) => {
                        sent.push(command(seq, k));
                        sent.push(command(seq.saturating_sub(back), Kind::Fine(0.01)));
                    }
                    Send::Future(ahead, k) => {
                        sent.push(command(seq + ahead, Kind::Fine(0.04)));
                        if let Some(k) = k {
                            sent.push(command(seq, k));
                        }
                    }
                    Send::Nothing => {}
                }
                for c in &sent {
                    commands.send(c).unwrap();
                    let kind = match send {
                        Send::Current(k) | Send::Twice(k) | Send::ThenOlder(k, _) => k,
                        Send::Future(_, Some(k)) if c.sequence == seq => k,
                        _ => Kind::Fine(0.0),
                    };
                    if c.sequence > seq {
                        e.foreign += 1;
                    } else if newest.is_some_and(|(n, _)| c.sequence == n) {
                        e.duplicates += 1;
                    } else if newest.is_some_and(|(n, _)| c.sequence < n) {
                        e.out_of_order += 1;
                    } else {
                        let kind = if c.sequence == seq {
                            kind
                        } else {
                            Kind::Fine(0.01)
                        };
                        // Refused once per command received (DRIVER.md §7).
                        if refused(kind) {
                            e.rejected += 1;
                        }
                        *newest = Some((c.sequence, kind));
                    }
                }
                pl.collect().unwrap();
                pl.step();
                let expect_halt = match *newest {
                    Some((n, k)) if n + WATCHDOG_TICKS > seq => refused(k) || k == Kind::Halt,
                    _ => {
                        e.watchdog_halts += 1;
                        true
                    }
                };
                pl.publish(0).unwrap();
                let state = states.receive().unwrap().expect("the next state");
                prop_assert_eq!(state.sequence, seq + 1);
                prop_assert!(
                    state.applied_commands.iter().all(|v| v.is_finite()),
                    "{:?}",
                    state.applied_commands
                );
                prop_assert!(state.joint_positions.iter().all(|v| v.is_finite()));
                if expect_halt {
                    prop_assert!(
                        state.applied_commands.iter().all(|v| *v == 0.0),
                        "{send:?}: halted, yet applied {:?}",
                        state.applied_commands
                    );
                }
                prop_assert_eq!(state.rejected_commands, e.rejected, "the state's own count");
                let watchdog = !matches!(*newest, Some((n, _)) if n + WATCHDOG_TICKS > seq);
                prop_assert_eq!(state.flags & state_flags::WATCHDOG_HALT != 0, watchdog);
            }
            let c = pl.counters();
            prop_assert_eq!(
                Expected {
                    rejected: c.commands_rejected,
                    duplicates: c.duplicate_commands,
                    out_of_order: c.out_of_order_commands,
                    foreign: c.foreign_commands,
                    watchdog_halts: c.watchdog_halts,
                },
                *e
            );
            Ok(())
        })
        .unwrap();
    let c = pl.borrow().counters();
    println!("plant counters after the streams: {c:?}");
    assert!(c.commands_rejected > 0 && c.duplicate_commands > 0 && c.foreign_commands > 0);
    assert!(c.out_of_order_commands > 0 && c.watchdog_trips > 0);
    assert!(c.worst_halt_delay_ticks == WATCHDOG_TICKS);
}
