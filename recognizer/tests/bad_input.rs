//! Bad input to the recogniser's loop, over real iceoryx2 channels in this process: the
//! test publishes plant states whose tool positions are NaN, infinite, huge or fine (along
//! the task's path), with duplicate, out-of-order and stale sequence numbers and states of
//! older and newer sessions, drives [`RecognizerLoop::poll`] and reads every intent.
//!
//! What must hold for every generated stream: no panic; every published probability
//! finite and the state probabilities a distribution; a state dropped by the session rule
//! gets no intent and is counted under its kind; every other state gets exactly one intent
//! (for its sequence); a bad tool position is counted and not fed to the LHMM; a new
//! session starts the LHMM over (no symbols carried across).

mod common;

use proptest::prelude::*;
use proptest::test_runner::{Config, TestRunner};
use recognizer::features::{Features, FrontEndConfig, Kind};
use recognizer::pipeline::{self, TrainConfig};
use recognizer::process::{Poll, RecognizerLoop, MAX_TOOL_POSITION_M};
use shm_types::messages::{IntentMsg, PlantStateMsg};
use shm_types::serve::ClockMode;
use shm_types::services::{node, unique_run_prefix, Inbox, Outbox, ServiceNames};
use shm_types::task::TaskDescription;
use std::cell::RefCell;

#[derive(Debug, Clone, Copy)]
enum Order {
    Next,
    Gap(u64),
    Duplicate,
    Older(u64),
    OlderSession,
    NewerSession,
}

#[derive(Debug, Clone, Copy)]
enum Tool {
    Fine,
    Value(usize, f64),
}

fn order() -> impl Strategy<Value = Order> {
    prop_oneof![
        8 => Just(Order::Next),
        1 => (2u64..50).prop_map(Order::Gap),
        2 => Just(Order::Duplicate),
        2 => (1u64..20).prop_map(Order::Older),
        1 => Just(Order::OlderSession),
        1 => Just(Order::NewerSession),
    ]
}

fn tool() -> impl Strategy<Value = Tool> {
    prop_oneof![
        6 => Just(Tool::Fine),
        3 => (
            0usize..3,
            prop_oneof![
                Just(f64::NAN),
                Just(f64::INFINITY),
                Just(f64::NEG_INFINITY),
                Just(f64::MAX),
                Just(1e300),
                Just(-1e9),
                Just(MAX_TOOL_POSITION_M * 1.01),
                // Large but allowed: fed to the LHMM, which must stay finite.
                -MAX_TOOL_POSITION_M..MAX_TOOL_POSITION_M,
            ]
        )
            .prop_map(|(i, v)| Tool::Value(i, v)),
    ]
}

#[test]
fn bad_states_are_dropped_or_refused_and_counted_never_a_nan_probability() {
    let task = TaskDescription::builtin("five_state").unwrap();
    let order_all: Vec<usize> = (0..task.states.len()).collect();
    let train = common::dataset(&common::task_csv(&task, &order_all, 2, 0.004, 0.1, 1));
    let cfg = TrainConfig {
        front: FrontEndConfig {
            resample: Some(0.01),
            ..FrontEndConfig::new(Kind::Od, Features::Direction)
        },
        bank: Default::default(),
        restart: Default::default(),
        task: Default::default(),
        task_input: Default::default(),
    };
    let model = pipeline::train(&train, &cfg, |_| {}).unwrap();
    let path: Vec<[f64; 3]> = common::walk(&task.trained_path(), 0.004, 0.1, 9)
        .into_iter()
        .map(|(q, _)| q)
        .collect();

    let names = ServiceNames::new(&unique_run_prefix("recbad")).unwrap();
    let node = node("recognizer-bad-input").unwrap();
    let rl = RefCell::new(RecognizerLoop::new(&model, &node, &names, ClockMode::Lockstep).unwrap());
    let state_out: Outbox<PlantStateMsg> = Outbox::open(&node, &names.state).unwrap();
    let intents: Inbox<IntentMsg> = Inbox::open(&node, &names.intent).unwrap();
    let session = RefCell::new(1_000u64);
    let walked = RefCell::new(0usize);
    let symbols_seen = RefCell::new(0u64);
    let expected = RefCell::new((0u64, 0u64, 0u64, 0u64, 0u64, 0u64));

    let mut runner = TestRunner::new(Config {
        cases: 64,
        ..Config::default()
    });
    let stream = prop::collection::vec((order(), tool()), 1..120);
    runner
        .run(&stream, |events| {
            let mut rl = rl.borrow_mut();
            let mut e = expected.borrow_mut();
            let mut s_now = session.borrow_mut();
            *s_now += 10;
            let mut current = (*s_now, 0u64);
            let events = std::iter::once((Order::NewerSession, Tool::Fine)).chain(events);
            for (order, tool) in events {
                let (sess, seq, accepted) = match order {
                    Order::Next => (current.0, current.1 + 1, true),
                    Order::Gap(g) => (current.0, current.1 + g, true),
                    Order::Duplicate => (current.0, current.1, false),
                    Order::Older(k) if current.1 >= k => (current.0, current.1 - k, false),
                    Order::Older(_) => (current.0, current.1 + 1, true),
                    Order::OlderSession => (current.0 - 5, current.1 + 1, false),
                    Order::NewerSession => (current.0 + 1, 0, true),
                };
                match order {
                    Order::Duplicate => e.0 += 1,
                    Order::Older(k) if current.1 >= k => e.1 += 1,
                    Order::OlderSession => e.2 += 1,
                    Order::NewerSession => e.3 += 1,
                    _ => {}
                }
                if accepted {
                    current = (sess, seq);
                    e.5 += 1;
                }
                *s_now = (*s_now).max(current.0);
                let mut w = walked.borrow_mut();
                let mut position = path[*w % path.len()];
                *w += 1;
                let mut bad = false;
                if let Tool::Value(i, v) = tool {
                    position[i] = v;
                    bad = !(v.is_finite() && v.abs() <= MAX_TOOL_POSITION_M);
                }
                if accepted && bad {
                    e.4 += 1;
                }
                let state = PlantStateMsg {
                    sequence: seq,
                    session: sess,
                    time: seq as f64 * 0.001,
                    period: 0.001,
                    tool_position: position,
                    ..PlantStateMsg::default()
                };
                state_out.send(&state).unwrap();
                let polled = rl.poll().unwrap();
                let mut got = Vec::new();
                while let Some(i) = intents.receive().unwrap() {
                    got.push(i);
                }
                for i in &got {
                    let n = i.state_count as usize;
                    prop_assert!(i.state_probs.iter().all(|p| p.is_finite()), "{i:?}");
                    prop_assert!(i.gesteme_probs.iter().all(|p| p.is_finite()), "{i:?}");
                    prop_assert!(i.confidence.is_finite() && i.log_likelihood.is_finite());
                    prop_assert!(i.cusum_statistic.is_finite());
                    let sum: f64 = i.state_probs[..n].iter().sum();
                    prop_assert!((sum - 1.0).abs() < 1e-6, "state probabilities sum to {sum}");
                    prop_assert!(i.state_probs[..n]
                        .iter()
                        .all(|p| (0.0..=1.0 + 1e-9).contains(p)));
                }
                if accepted {
                    prop_assert_eq!(polled, Poll::Worked, "{:?} {:?}", order, tool);
                    prop_assert_eq!(got.len(), 1);
                    prop_assert_eq!(got[0].sequence, seq);
                    if matches!(order, Order::NewerSession) {
                        // The stream started over: no symbol of the old session is carried.
                        prop_assert!(got[0].symbols <= 1, "{} symbols", got[0].symbols);
                    }
                    let mut seen = symbols_seen.borrow_mut();
                    *seen = (*seen).max(got[0].symbols);
                } else {
                    prop_assert_eq!(polled, Poll::Idle, "{:?} must be dropped", order);
                    prop_assert!(got.is_empty());
                }
            }
            let c = rl.counters();
            prop_assert_eq!(
                (
                    c.duplicates,
                    c.out_of_order,
                    c.stale_sessions,
                    c.sessions,
                    c.rejected_states,
                    c.processed
                ),
                *e
            );
            prop_assert_eq!(c.nonfinite_estimates, 0);
            Ok(())
        })
        .unwrap();
    let c = rl.borrow().counters();
    let (dup, ooo, stale, sessions, rejected, processed) = (
        c.duplicates,
        c.out_of_order,
        c.stale_sessions,
        c.sessions,
        c.rejected_states,
        c.processed,
    );
    println!(
        "recogniser: {processed} processed, {rejected} bad tool positions, {dup} duplicates, \
         {ooo} out of order, {stale} stale-session states, {sessions} sessions; up to {} \
         symbols in a session",
        symbols_seen.borrow()
    );
    // The streams exercised the LHMM, not only the refusals.
    assert!(*symbols_seen.borrow() > 3);
    assert!(dup > 0 && ooo > 0 && stale > 0 && rejected > 0);
}
