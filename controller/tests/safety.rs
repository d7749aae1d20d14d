//! Every unsafe input gives a zero command with its reason, counted; no input of any kind
//! gives a non-finite command.

mod common;

use common::*;
use controller::{
    joint_status, reason, AssistMode, CommandMode, Controller, ControllerConfig, ControllerInput,
    Intent,
};
use proptest::prelude::*;
use shm_types::arm::ArmDescription;
use shm_types::task::TaskDescription;

fn setup() -> (Controller, ControllerInput) {
    let arm = ArmDescription::powercube();
    let q = well_conditioned(&arm);
    let task = TaskDescription::builtin("object3d").unwrap();
    let controller = Controller::new(
        ControllerConfig::with_mode(AssistMode::Adaptive),
        arm,
        &task,
    )
    .unwrap();
    let mut input = ControllerInput::at_rest(1, 0.0, q);
    input.wrench = [5.0, -3.0, 2.0, 0.1, 0.0, -0.1];
    input.intent = Some(Intent::certain(1, task.states.len(), 0.0));
    (controller, input)
}

/// Feeds a good tick, then the bad one, then a good one again; returns the bad command.
fn check_rejected(name: &str, spoil: impl Fn(&mut ControllerInput), expected: u32) {
    let (mut controller, mut input) = setup();
    // Some good ticks first, so the command is moving.
    for i in 0..20 {
        input.sequence = 1 + i;
        input.time = i as f64 * DT;
        let command = controller.tick(&input);
        assert_eq!(
            command.mode,
            CommandMode::Velocity,
            "{name}: good input refused"
        );
    }
    assert!(controller
        .command()
        .joint_velocities
        .iter()
        .any(|v| *v != 0.0));
    let mut bad = input;
    bad.sequence += 1;
    bad.time += DT;
    spoil(&mut bad);
    let command = *controller.tick(&bad);
    assert_eq!(command.mode, CommandMode::Halt, "{name}");
    assert_eq!(command.joint_velocities, [0.0; 6], "{name}");
    assert_eq!(
        command.reasons,
        expected,
        "{name}: reasons {:?}",
        reason::names(command.reasons).collect::<Vec<_>>()
    );
    assert_eq!(command.sequence, bad.sequence);
    let counters = *controller.counters();
    assert_eq!(
        counters.of(expected),
        expected.count_ones() as u64,
        "{name}"
    );
    assert_eq!(counters.rejected_ticks, 1, "{name}");
    assert_eq!(counters.ticks, 21);
    // A good state afterwards is answered again.
    let mut good = input;
    good.sequence = bad.sequence.max(input.sequence) + 1;
    good.time = bad.time.max(input.time) + DT;
    if !good.time.is_finite() {
        good.time = input.time + 2.0 * DT;
    }
    assert_eq!(
        controller.tick(&good).mode,
        CommandMode::Velocity,
        "{name}: no recovery"
    );
}

#[test]
fn every_unsafe_input_gives_a_zero_command_with_its_reason() {
    check_rejected(
        "NaN force",
        |i| i.wrench[1] = f64::NAN,
        reason::NONFINITE_WRENCH,
    );
    check_rejected(
        "Inf torque",
        |i| i.wrench[4] = f64::NEG_INFINITY,
        reason::NONFINITE_WRENCH,
    );
    check_rejected(
        "saturation bit",
        |i| i.wrench_saturated = true,
        reason::SATURATED_WRENCH,
    );
    check_rejected(
        "huge force",
        |i| i.wrench[0] = 1e4,
        reason::SATURATED_WRENCH,
    );
    check_rejected(
        "huge torque",
        |i| i.wrench[5] = 50.0,
        reason::SATURATED_WRENCH,
    );
    check_rejected("stale sensor", |i| i.sensor_age = 0.5, reason::STALE_SENSOR);
    check_rejected(
        "NaN sensor age",
        |i| i.sensor_age = f64::NAN,
        reason::STALE_SENSOR,
    );
    check_rejected(
        "halted joint",
        |i| i.joint_status[3] = joint_status::HALTED,
        reason::JOINT_HALTED,
    );
    check_rejected(
        "joint error",
        |i| i.joint_status[0] = joint_status::ERROR,
        reason::JOINT_HALTED,
    );
    check_rejected(
        "beyond hard limit",
        |i| i.joint_status[5] = joint_status::BEYOND_LIMIT,
        reason::JOINT_HALTED,
    );
    check_rejected(
        "emergency stop",
        |i| i.emergency_stop = true,
        reason::EMERGENCY_STOP,
    );
    check_rejected(
        "NaN joint position",
        |i| i.joint_positions[2] = f64::NAN,
        reason::NONFINITE_JOINT_STATE,
    );
    check_rejected(
        "Inf joint velocity",
        |i| i.joint_velocities[1] = f64::INFINITY,
        reason::NONFINITE_JOINT_STATE,
    );
    check_rejected(
        "duplicate sequence",
        |i| i.sequence -= 1,
        reason::OUT_OF_ORDER,
    );
    check_rejected("old sequence", |i| i.sequence -= 5, reason::OUT_OF_ORDER);
    check_rejected("time going back", |i| i.time -= 0.5, reason::OUT_OF_ORDER);
    check_rejected("NaN time", |i| i.time = f64::NAN, reason::OUT_OF_ORDER);
    check_rejected(
        "several at once",
        |i| {
            i.emergency_stop = true;
            i.wrench[0] = f64::NAN;
            i.sensor_age = 1.0;
        },
        reason::EMERGENCY_STOP | reason::NONFINITE_WRENCH | reason::STALE_SENSOR,
    );
    // Informational status bits do not stop the arm.
    let (mut controller, mut input) = setup();
    input.joint_status = [joint_status::MOTION; 6];
    assert_eq!(controller.tick(&input).mode, CommandMode::Velocity);
}

#[test]
fn after_a_reset_a_restarted_plant_is_answered_again() {
    let (mut controller, mut input) = setup();
    for k in 0..10 {
        input.sequence = 100 + k;
        input.time = 5.0 + k as f64 * DT;
        assert_eq!(controller.tick(&input).mode, CommandMode::Velocity);
    }
    // The plant restarts: its sequence numbers and clock begin again.
    input.sequence = 1;
    input.time = 0.0;
    assert_eq!(controller.tick(&input).reasons, reason::OUT_OF_ORDER);
    controller.reset();
    assert_eq!(controller.tick(&input).mode, CommandMode::Velocity);
    assert_eq!(controller.counters().of(reason::OUT_OF_ORDER), 1);
    assert_eq!(controller.counters().ticks, 12);
}

#[test]
fn malformed_intents_are_counted_and_ignored() {
    let (mut controller, mut input) = setup();
    let good = input.intent.unwrap();
    let bad_intents = [
        Intent {
            state_count: 3,
            ..good
        }, // another task's model
        Intent {
            most_probable: 9,
            ..good
        }, // out of range
        Intent {
            time: f64::NAN,
            ..good
        },
        {
            let mut i = good;
            i.probabilities[0] = f64::NAN;
            i
        },
        {
            let mut i = good;
            i.probabilities[2] = 1.5;
            i
        },
    ];
    controller.tick(&input);
    for (k, bad) in bad_intents.iter().enumerate() {
        input.sequence += 1;
        input.time += DT;
        input.intent = Some(*bad);
        let command = controller.tick(&input);
        // The intent is refused, not the state: the arm keeps moving under the last good one.
        assert_eq!(command.mode, CommandMode::Velocity);
        assert_eq!(controller.counters().rejected_intents, k as u64 + 1);
    }
}

fn wrench_component() -> impl Strategy<Value = f64> {
    prop_oneof![
        4 => -120.0f64..120.0,
        1 => Just(f64::NAN),
        1 => Just(f64::INFINITY),
        1 => Just(f64::NEG_INFINITY),
        1 => Just(f64::MAX),
        1 => Just(-1e300),
        1 => Just(f64::MIN_POSITIVE),
    ]
}

fn joint_value() -> impl Strategy<Value = f64> {
    prop_oneof![
        8 => -3.5f64..3.5,
        1 => Just(f64::NAN),
        1 => Just(f64::INFINITY),
        1 => Just(1e300),
    ]
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 400, ..ProptestConfig::default() })]

    /// Random wrenches (NaN, Inf, huge included) at random joint positions (some outside the
    /// limits or not finite), random ages and intents: the command is always finite, zero
    /// when halted, and a non-finite wrench always halts.
    #[test]
    fn no_input_gives_a_nonfinite_command(
        wrenches in proptest::collection::vec(proptest::array::uniform6(wrench_component()), 1..20),
        q in proptest::array::uniform6(joint_value()),
        age in prop_oneof![0.0f64..0.01, Just(f64::NAN)],
        intent_state in 0usize..8,
        p in prop_oneof![0.0f64..1.0, Just(f64::NAN)],
        mode in prop_oneof![Just(AssistMode::Off), Just(AssistMode::Hard), Just(AssistMode::Adaptive)],
    ) {
        let arm = ArmDescription::powercube();
        let task = TaskDescription::builtin("object3d").unwrap();
        let mut controller = Controller::new(ControllerConfig::with_mode(mode), arm, &task).unwrap();
        for (k, wrench) in wrenches.iter().enumerate() {
            let mut input = ControllerInput::at_rest(k as u64 + 1, k as f64 * DT, q);
            input.wrench = *wrench;
            input.sensor_age = age;
            let mut intent = Intent::certain(intent_state, task.states.len(), input.time);
            intent.probabilities[intent_state.min(15)] = p;
            input.intent = Some(intent);
            let command = *controller.tick(&input);
            prop_assert!(command.joint_velocities.iter().all(|v| v.is_finite()), "{:?}", command);
            if command.mode == CommandMode::Halt {
                prop_assert_eq!(command.joint_velocities, [0.0; 6]);
                prop_assert!(command.reasons != 0);
            } else {
                prop_assert_eq!(command.reasons, 0);
                for (v, joint) in command.joint_velocities.iter().zip(&arm.joints) {
                    prop_assert!(v.abs() <= joint.max_velocity);
                }
            }
            if wrench.iter().any(|v| !v.is_finite()) {
                prop_assert!(command.reasons & reason::NONFINITE_WRENCH != 0);
            }
        }
        let counters = controller.counters();
        prop_assert_eq!(counters.ticks, wrenches.len() as u64);
    }
}
