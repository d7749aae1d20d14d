//! Bad input to the controller's loop, over real iceoryx2 channels in this process: the
//! test publishes states and intents (NaN / Inf / saturated / huge wrenches, non-finite
//! joint states and tool positions, duplicate, out-of-order and stale sequence numbers,
//! states of older and newer sessions, malformed intents), drives
//! [`ControllerLoop::poll`] and reads every command it sends.
//!
//! What must hold for every generated stream: no panic; every command finite; a state
//! dropped by the session rule is not answered and is counted under its kind; every other
//! state is answered exactly once, with a halt (and the reason bit) when its content is bad.

mod loop_common;

use controller::process::{ControllerLoop, Poll};
use controller::{reason, AssistMode, Controller, ControllerConfig};
use proptest::prelude::*;
use proptest::test_runner::{Config, TestRunner};
use shm_types::arm::ArmDescription;
use shm_types::messages::{command_mode, CommandMsg, IntentMsg, PlantStateMsg};
use shm_types::serve::ClockMode;
use shm_types::services::{node, unique_run_prefix, Inbox, Outbox, ServiceNames};
use shm_types::task::TaskDescription;
use std::cell::RefCell;

/// How a state's sequence number relates to the stream.
#[derive(Debug, Clone, Copy)]
enum Order {
    Next,
    Gap(u64),
    Duplicate,
    Older(u64),
    OlderSession,
    NewerSession,
}

/// What is wrong with a state's content.
#[derive(Debug, Clone, Copy)]
enum Content {
    Fine,
    WrenchValue(usize, f64),
    Saturated,
    JointValue(usize, f64),
    ToolValue(usize, f64),
    SensorAge(f64),
}

/// What is wrong with the intent sent before the state (if one is sent).
#[derive(Debug, Clone, Copy)]
enum IntentKind {
    None,
    Fine,
    Probability(usize, f64),
    StateCount(u32),
    FarAhead,
}

fn bad_value() -> impl Strategy<Value = f64> {
    prop_oneof![
        Just(f64::NAN),
        Just(f64::INFINITY),
        Just(f64::NEG_INFINITY),
        Just(f64::MAX),
        Just(1e12),
        Just(-1e300),
    ]
}

fn order() -> impl Strategy<Value = Order> {
    prop_oneof![
        6 => Just(Order::Next),
        1 => (2u64..50).prop_map(Order::Gap),
        2 => Just(Order::Duplicate),
        2 => (1u64..20).prop_map(Order::Older),
        1 => Just(Order::OlderSession),
        1 => Just(Order::NewerSession),
    ]
}

fn content() -> impl Strategy<Value = Content> {
    prop_oneof![
        5 => Just(Content::Fine),
        2 => (0usize..6, bad_value()).prop_map(|(i, v)| Content::WrenchValue(i, v)),
        1 => Just(Content::Saturated),
        2 => (0usize..12, bad_value()).prop_map(|(i, v)| Content::JointValue(i, v)),
        1 => (0usize..3, bad_value()).prop_map(|(i, v)| Content::ToolValue(i, v)),
        1 => prop_oneof![Just(f64::NAN), Just(f64::INFINITY), Just(1.0)].prop_map(Content::SensorAge),
    ]
}

fn intent() -> impl Strategy<Value = IntentKind> {
    prop_oneof![
        3 => Just(IntentKind::None),
        3 => Just(IntentKind::Fine),
        2 => (0usize..6, prop_oneof![bad_value(), Just(-0.5), Just(1.5)])
            .prop_map(|(i, v)| IntentKind::Probability(i, v)),
        1 => prop_oneof![Just(0u32), Just(99)].prop_map(IntentKind::StateCount),
        1 => Just(IntentKind::FarAhead),
    ]
}

#[derive(Default, Debug, PartialEq, Eq, Clone, Copy)]
struct Expected {
    duplicates: u64,
    out_of_order: u64,
    stale_sessions: u64,
    sessions: u64,
    foreign_intents: u64,
    answered: u64,
}

#[test]
fn bad_states_and_intents_are_dropped_or_halted_and_counted_never_a_nan_command() {
    let _g = loop_common::SERIAL
        .lock()
        .unwrap_or_else(|e| e.into_inner());
    let task = TaskDescription::builtin("planar").unwrap();
    let states = task.states.len();
    let arm = ArmDescription::powercube();
    let names = ServiceNames::new(&unique_run_prefix("badinput")).unwrap();
    let node = node("bad-input-test").unwrap();
    let ctl = Controller::new(
        ControllerConfig::with_mode(AssistMode::Adaptive),
        arm,
        &task,
    )
    .unwrap();
    let cl = RefCell::new(ControllerLoop::new(ctl, &node, &names, ClockMode::Realtime).unwrap());
    let state_out: Outbox<PlantStateMsg> = Outbox::open(&node, &names.state).unwrap();
    let intent_out: Outbox<IntentMsg> = Outbox::open(&node, &names.intent).unwrap();
    let commands: Inbox<CommandMsg> = Inbox::open(&node, &names.command).unwrap();
    // Sessions only grow across cases (a new plant each case), as they do in time.
    let session = RefCell::new(1_000u64);
    let expected = RefCell::new(Expected::default());

    let mut runner = TestRunner::new(Config {
        cases: 96,
        ..Config::default()
    });
    let stream = prop::collection::vec((order(), content(), intent()), 1..60);
    runner
        .run(&stream, |events| {
            let mut cl = cl.borrow_mut();
            let mut exp = expected.borrow_mut();
            let mut session_now = session.borrow_mut();
            *session_now += 10;
            let mut current = (*session_now, 0u64);
            // Every case starts with a fine first state of a new session.
            let events = std::iter::once((Order::NewerSession, Content::Fine, IntentKind::None))
                .chain(events);
            for (order, content, intent) in events {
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
                    Order::Duplicate => exp.duplicates += 1,
                    Order::Older(k) if current.1 >= k => exp.out_of_order += 1,
                    Order::OlderSession => exp.stale_sessions += 1,
                    Order::NewerSession => exp.sessions += 1,
                    _ => {}
                }
                if accepted {
                    current = (sess, seq);
                }
                *session_now = (*session_now).max(current.0);
                let time = seq as f64 * 0.001;
                let mut state = PlantStateMsg {
                    sequence: seq,
                    session: sess,
                    time,
                    period: 0.001,
                    joint_positions: arm.home,
                    tool_position: [0.5, 0.0, 0.3],
                    arm_id: arm.identity(),
                    ..PlantStateMsg::default()
                };
                state.wrench_tool_base[0] = 2.0;
                let mut bad_reason = 0;
                match content {
                    Content::Fine => {}
                    Content::WrenchValue(i, v) => {
                        state.wrench_tool_base[i] = v;
                        bad_reason = if v.is_finite() {
                            reason::SATURATED_WRENCH
                        } else {
                            reason::NONFINITE_WRENCH
                        };
                    }
                    Content::Saturated => {
                        state.sensor_status = 1 << 2;
                        bad_reason = reason::SATURATED_WRENCH;
                    }
                    Content::JointValue(i, v) => {
                        if i < 6 {
                            state.joint_positions[i] = v;
                        } else {
                            state.joint_velocities[i - 6] = v;
                        }
                        // A huge finite joint value is not caught as non-finite; whatever
                        // the law makes of it, the command must be finite.
                        if !v.is_finite() {
                            bad_reason = reason::NONFINITE_JOINT_STATE;
                        }
                    }
                    // The controller computes the tool from the joints: the reported tool
                    // position is not used, and must not matter.
                    Content::ToolValue(i, v) => state.tool_position[i] = v,
                    Content::SensorAge(a) => {
                        state.sensor_age = a;
                        bad_reason = reason::STALE_SENSOR;
                    }
                }
                if !matches!(intent, IntentKind::None) {
                    let mut msg = IntentMsg {
                        sequence: seq,
                        time,
                        state_count: states as u32,
                        symbols: 5,
                        most_probable: 1,
                        confidence: 0.1,
                        ..IntentMsg::default()
                    };
                    for p in &mut msg.state_probs[..states] {
                        *p = 1.0 / states as f64;
                    }
                    match intent {
                        IntentKind::Probability(i, v) => msg.state_probs[i] = v,
                        IntentKind::StateCount(c) => msg.state_count = c,
                        IntentKind::FarAhead => {
                            msg.sequence = seq + 1000;
                            if accepted {
                                exp.foreign_intents += 1;
                            }
                        }
                        _ => {}
                    }
                    // With a dropped state it waits in the inbox for the next answered one.
                    intent_out.send(&msg).unwrap();
                }
                state_out.send(&state).unwrap();
                let polled = cl.poll().unwrap();
                let mut answers = Vec::new();
                while let Some(c) = commands.receive().unwrap() {
                    answers.push(c);
                }
                for c in &answers {
                    prop_assert!(
                        c.joint_velocities.iter().all(|v| v.is_finite()),
                        "a non-finite command left the controller: {c:?}"
                    );
                    prop_assert!(c.mode == command_mode::VELOCITY || c.mode == command_mode::HALT);
                    if c.mode == command_mode::HALT {
                        prop_assert!(c.joint_velocities.iter().all(|v| *v == 0.0));
                    }
                }
                if accepted {
                    exp.answered += 1;
                    prop_assert_eq!(polled, Poll::Worked, "{:?} {:?}", order, content);
                    prop_assert_eq!(answers.len(), 1);
                    let c = answers[0];
                    prop_assert_eq!(c.sequence, seq);
                    if bad_reason != 0 {
                        prop_assert_eq!(c.mode, command_mode::HALT, "{:?}", content);
                        prop_assert!(
                            c.reasons & bad_reason != 0,
                            "{content:?}: reasons {:#x}",
                            c.reasons
                        );
                    }
                } else {
                    prop_assert_eq!(polled, Poll::Idle, "{:?} must be dropped", order);
                    prop_assert!(answers.is_empty(), "a dropped state was answered");
                }
            }
            let got = cl.counters();
            let want = *exp;
            prop_assert_eq!(
                (
                    got.duplicates,
                    got.out_of_order,
                    got.stale_sessions,
                    got.sessions,
                    got.answered
                ),
                (
                    want.duplicates,
                    want.out_of_order,
                    want.stale_sessions,
                    want.sessions,
                    want.answered
                )
            );
            prop_assert!(got.foreign_intents >= want.foreign_intents);
            prop_assert_eq!(got.nonfinite_commands_blocked, 0);
            Ok(())
        })
        .unwrap();
    let cl = cl.into_inner();
    let c = cl.controller().counters();
    // Malformed intents were refused on receipt by the loop, once each (never used, never
    // reported as used), so none reached the controller.
    assert!(cl.counters().invalid_intents > 0, "{:?}", cl.counters());
    assert_eq!(c.rejected_intents, 0, "{c:?}");
    assert!(c.of(reason::NONFINITE_WRENCH) > 0 && c.of(reason::NONFINITE_JOINT_STATE) > 0);
    println!(
        "controller counters after the streams: {:?}; loop: {:?}",
        c,
        cl.counters()
    );
}
