//! The per-tick path allocates nothing: a counting global allocator around `tick`, over
//! every branch (all modes, intent switches, keep-out, joint-limit damping, singular pose,
//! rejections). In its own test binary so the allocator affects no other test.

mod common;

use common::*;
use controller::{AssistMode, Controller, ControllerConfig, ControllerInput, Intent};
use shm_types::alloc_counter::{allocations_during, CountingAllocator};
use shm_types::arm::ArmDescription;
use shm_types::task::TaskDescription;

#[global_allocator]
static GLOBAL: CountingAllocator = CountingAllocator;

/// Which branches a run went through.
#[derive(Debug, Default)]
struct Branches {
    switching: bool,
    keep_out: bool,
    limit_damping: bool,
    singular_damping: bool,
}

/// Runs the inputs closed-loop and returns the allocations counted during the ticks.
fn count_during(
    controller: &mut Controller,
    sim: &mut Sim,
    inputs: &[ControllerInput],
    branches: &mut Branches,
) -> u64 {
    allocations_during(|| {
        for input in inputs {
            let mut input = *input;
            input.joint_positions = sim.q;
            let command = *controller.tick(&input);
            sim.apply(&command);
            let report = controller.report();
            branches.switching |= controller.fixture().is_switching();
            branches.keep_out |= report.clearance.is_some_and(|c| c.allowed_fraction < 1.0);
            if let Some(ik) = report.ik {
                branches.limit_damping |= ik.limit_weighted;
                branches.singular_damping |=
                    ik.orientation_damping > 0.0 || ik.position_damping > 0.0;
            }
        }
    })
}

#[test]
fn tick_allocates_nothing_on_any_branch() {
    let arm = ArmDescription::powercube();
    let q = well_conditioned(&arm);
    let start = tool(&arm, &q);
    // A 3-state path through the tool and an obstacle right ahead: the run switches
    // sub-tasks, enters the keep-out margin, and pushes joints towards their limits.
    let task = three_lines_with_obstacle(start, 0.08);
    let object3d = TaskDescription::builtin("object3d").unwrap();
    let mut total_ticks = 0;
    let mut branches = Branches::default();
    for mode in [AssistMode::Off, AssistMode::Hard, AssistMode::Adaptive] {
        for (task, q0) in [
            (&task, q),
            (&object3d, near_singular(&arm)),
            (&task, {
                let mut q = q;
                q[0] = arm.joints[0].max_position - 0.03;
                q
            }),
        ] {
            // Build everything (inputs included) before counting.
            let mut controller =
                Controller::new(ControllerConfig::with_mode(mode), arm, task).unwrap();
            let mut sim = Sim::new(arm, q0);
            let states = task.states.len();
            let mut inputs = Vec::with_capacity(3000);
            for k in 0..3000u64 {
                let t = k as f64 * DT;
                let mut input = ControllerInput::at_rest(k + 1, t, q0);
                input.wrench = [40.0, 20.0 * (t * 3.0).sin(), 10.0, 0.3, -0.2 * t, 0.1];
                let state = ((k / 400) as usize) % states;
                let mut intent = Intent::certain(state, states, t);
                intent.probabilities[(state + 1) % states] = 0.3;
                input.intent = match k % 1000 {
                    0..=700 => Some(intent),
                    _ => None, // the newest intent ages: the fixture fades
                };
                if k % 997 == 5 {
                    input.wrench[2] = f64::NAN; // a rejected tick
                }
                if k % 1499 == 7 {
                    input.sequence -= 1; // out of order
                }
                inputs.push(input);
            }
            let allocations = count_during(&mut controller, &mut sim, &inputs, &mut branches);
            assert_eq!(
                allocations, 0,
                "{mode:?}: {allocations} allocations in the tick path"
            );
            assert!(controller.counters().rejected_ticks >= 3);
            total_ticks += controller.counters().ticks;
        }
    }
    assert_eq!(total_ticks, 9 * 3000);
    assert!(
        branches.switching
            && branches.keep_out
            && branches.limit_damping
            && branches.singular_damping,
        "not every branch was exercised: {branches:?}"
    );
}

#[test]
fn the_counter_sees_allocations() {
    // The test above could not fail if the allocator did not count: check that it does.
    let n = allocations_during(|| std::hint::black_box(vec![1u8; 64]));
    assert!(n >= 1);
}
