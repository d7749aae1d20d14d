//! The tick path allocates nothing: after start-up, `Plant::step` runs thousands of ticks —
//! operator decisions, a deviation episode, the return to the start, scene contacts,
//! refused commands — without one heap allocation. (A counting global allocator; this file
//! is its own test binary so that it counts nothing else.)

use plant_sim::operator::{Deviation, MinJerkParams, OperatorModel, Script};
use plant_sim::plant::{JointCommand, Plant, PlantConfig};
use shm_types::alloc_counter::{allocations_during, CountingAllocator};
use shm_types::kinematics;
use shm_types::task::TaskDescription;

#[global_allocator]
static GLOBAL: CountingAllocator = CountingAllocator;

/// Joint rates for a tool velocity of 0.01 m/s per newton of hand force (orientation held),
/// computed on the stack: a stand-in for the controller.
fn admittance(plant: &Plant) -> JointCommand {
    let s = plant.state();
    let j = kinematics::tool_jacobian(plant.arm().description(), &s.joint_positions);
    let v = nalgebra::Vector3::from(s.truth.hand_force) * 0.01;
    let twist = nalgebra::Vector6::new(v.x, v.y, v.z, 0.0, 0.0, 0.0);
    let jjt = j * j.transpose() + nalgebra::Matrix6::identity() * 1e-3;
    let qd = j.transpose() * jjt.try_inverse().unwrap_or_default() * twist;
    JointCommand::velocity(std::array::from_fn(|i| qd[i]))
}

#[test]
fn plant_steps_allocate_nothing() {
    for task in ["five_state", "object3d"] {
        let task = TaskDescription::builtin(task).unwrap();
        let order: Vec<usize> = vec![0, 1];
        let script = Script::in_order(&order).with_deviation(
            0,
            Deviation {
                leave_at: 0.2,
                return_at: 0.7,
                offset: [0.0, 0.0, 0.03],
            },
        );
        let mut config = PlantConfig::new(task);
        config.script = script;
        let mut plant = Plant::new(config).unwrap();
        // Warm-up tick outside the count (nothing should differ, but start-up is excluded).
        plant.step(&JointCommand::halt());
        let mut phases = [false; 4];
        let allocations = allocations_during(|| {
            for tick in 0..25_000 {
                let mut cmd = admittance(&plant);
                if tick % 5000 == 17 {
                    cmd.joint_velocities[1] = f64::NAN; // refused and counted, still no allocation
                }
                let s = plant.step(&cmd);
                phases[s.truth.phase as usize] = true;
            }
        });
        assert_eq!(allocations, 0, "allocations on the tick path");
        assert!(plant.state().rejected_commands >= 5);
        // The run went through following, deviating and returning.
        assert!(phases[0] && phases[1] && phases[2], "{phases:?}");
    }
}

#[test]
fn the_second_operators_steps_allocate_nothing() {
    let task = TaskDescription::builtin("planar").unwrap();
    let mut config = PlantConfig::new(task);
    config.operator_model = OperatorModel::MinJerk(MinJerkParams {
        // Fast, so that 25 000 ticks hold every sub-task, a rest and the way back.
        mean_speed: 0.2,
        ..MinJerkParams::default()
    });
    let mut plant = Plant::new(config).unwrap();
    plant.step(&JointCommand::halt());
    let mut phases = [false; 4];
    let allocations = allocations_during(|| {
        for _ in 0..25_000 {
            let s = plant.step(&admittance(&plant));
            phases[s.truth.phase as usize] = true;
        }
    });
    assert_eq!(allocations, 0, "allocations on the tick path");
    assert!(
        phases[0] && phases[2],
        "following and returning: {phases:?}"
    );
}

#[test]
fn the_counter_sees_allocations() {
    // The test above could not fail if the allocator did not count: check that it does.
    assert!(allocations_during(|| std::hint::black_box(vec![1u8; 64])) >= 1);
}
