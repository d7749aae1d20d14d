//! Same seed → bit-identical states; another seed → other states.

use plant_sim::plant::{JointCommand, Plant, PlantConfig, PlantState};
use shm_types::task::TaskDescription;

fn run(seed: u64) -> Vec<PlantState> {
    let mut config = PlantConfig::new(TaskDescription::builtin("planar").unwrap());
    config.seed = seed;
    let mut plant = Plant::new(config).unwrap();
    let mut out = Vec::with_capacity(2001);
    out.push(*plant.state());
    for tick in 0..2000 {
        // A command that depends on the state, so any difference would grow.
        let s = plant.state();
        let f = s.wrench_tool_base;
        let mut v = [0.0; 6];
        for (i, vi) in v.iter_mut().enumerate() {
            *vi = 0.02 * f[i % 3] + 0.05 * ((tick as f64) * 0.003 + i as f64).sin();
        }
        out.push(*plant.step(&JointCommand::velocity(v)));
    }
    out
}

#[test]
fn same_seed_gives_bit_identical_states() {
    let (a, b) = (run(11), run(11));
    for (k, (x, y)) in a.iter().zip(&b).enumerate() {
        // Compare bit patterns, so that even −0.0 against 0.0 would count.
        let bits = |s: &PlantState| {
            let mut v: Vec<u64> = Vec::new();
            v.extend(s.joint_positions.iter().map(|x| x.to_bits()));
            v.extend(s.joint_velocities.iter().map(|x| x.to_bits()));
            v.extend(s.wrench_sensor.iter().map(|x| x.to_bits()));
            v.extend(s.wrench_tool_base.iter().map(|x| x.to_bits()));
            v.extend(s.truth.hand_force.iter().map(|x| x.to_bits()));
            v.extend(s.truth.true_wrench.iter().map(|x| x.to_bits()));
            v.extend(s.tool_position.iter().map(|x| x.to_bits()));
            v
        };
        assert_eq!(bits(x), bits(y), "tick {k}");
        assert_eq!(x, y, "tick {k}");
    }
    let c = run(12);
    assert_ne!(
        a.last().unwrap().wrench_sensor,
        c.last().unwrap().wrench_sensor
    );
}
