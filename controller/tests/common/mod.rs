//! Helpers shared by the controller's integration tests: test poses found by search (so
//! the tests do not depend on the arm's home values), tasks placed at the tool, and a
//! kinematic simulation that integrates the commanded joint velocities.
#![allow(dead_code)]

use controller::{Controller, ControllerInput, Intent, JointCommand};
use nalgebra::{Matrix6, Vector3};
use shm_types::arm::{ArmDescription, JOINTS};
use shm_types::kinematics;
use shm_types::task::TaskDescription;

pub const DT: f64 = 0.001;

pub fn sigma_min(arm: &ArmDescription, q: &[f64; JOINTS]) -> f64 {
    kinematics::tool_jacobian(arm, q)
        .svd(false, false)
        .singular_values
        .min()
}

pub fn jacobian(arm: &ArmDescription, q: &[f64; JOINTS]) -> Matrix6<f64> {
    kinematics::tool_jacobian(arm, q)
}

pub fn tool(arm: &ArmDescription, q: &[f64; JOINTS]) -> Vector3<f64> {
    kinematics::tool_pose(arm, q).translation.vector
}

fn within_limits(arm: &ArmDescription, q: &[f64; JOINTS], margin: f64) -> bool {
    arm.joints
        .iter()
        .zip(q)
        .all(|(j, &v)| v > j.min_position + margin && v < j.max_position - margin)
}

/// The best-conditioned pose of a grid over joints 2, 3, 4, 5 with the tool above a table
/// in front of the base, every joint at least 0.4 rad from its limits.
pub fn well_conditioned(arm: &ArmDescription) -> [f64; JOINTS] {
    let mut best = (0.0, [0.0; JOINTS]);
    let n = 12;
    for a in 0..=n {
        for b in 0..=n {
            for c in 0..=n {
                for d in 0..=4 {
                    let f = |i: usize, lo: f64, hi: f64, steps: usize| {
                        lo + (hi - lo) * i as f64 / steps as f64
                    };
                    let q = [
                        -0.3,
                        f(a, -1.5, 1.5, n),
                        f(b, -1.5, 1.5, n),
                        f(d, -1.0, 1.0, 4),
                        f(c, -1.5, 1.5, n),
                        0.2,
                    ];
                    if !within_limits(arm, &q, 0.4) {
                        continue;
                    }
                    let p = tool(arm, &q);
                    if !(0.1..=0.4).contains(&p.z) || !(0.3..=0.8).contains(&p.x) {
                        continue;
                    }
                    let s = sigma_min(arm, &q);
                    if s > best.0 {
                        best = (s, q);
                    }
                }
            }
        }
    }
    assert!(best.0 > 0.05, "no well-conditioned pose found: {best:?}");
    best.1
}

/// The pose with the wrist aligned (joint 5 at zero) that is closest to singular over a
/// grid of joints 2 and 3.
pub fn near_singular(arm: &ArmDescription) -> [f64; JOINTS] {
    let mut best = (f64::INFINITY, [0.0; JOINTS]);
    for a in 0..=30 {
        for b in 0..=30 {
            let q = [
                0.0,
                -1.5 + 3.0 * a as f64 / 30.0,
                -1.5 + 3.0 * b as f64 / 30.0,
                0.0,
                0.0,
                0.0,
            ];
            let s = sigma_min(arm, &q);
            if s < best.0 {
                best = (s, q);
            }
        }
    }
    best.1
}

/// A task file (validated) whose path starts at `origin` with the given gestemes, one
/// state per gesteme in order, and an optional obstacle.
pub fn task_at(
    origin: Vector3<f64>,
    gestemes: &str,
    obstacle: Option<(Vector3<f64>, f64)>,
) -> TaskDescription {
    let count = gestemes.matches("\"name\"").count();
    let states: Vec<String> = (0..count)
        .map(|i| format!(r#"{{"name": "S{}", "gesteme": "g{}"}}"#, i + 1, i + 1))
        .collect();
    let obstacle = obstacle
        .map(|(c, r)| {
            format!(
                r#", "obstacle": {{"center": [{}, {}, {}], "radius": {r}}}"#,
                c.x, c.y, c.z
            )
        })
        .unwrap_or_default();
    let json = format!(
        r#"{{"version": 1, "name": "test", "origin": [{}, {}, {}], "gestemes": [{gestemes}], "states": [{}]{obstacle}}}"#,
        origin.x,
        origin.y,
        origin.z,
        states.join(", ")
    );
    TaskDescription::from_json_str(&json, "test").unwrap()
}

/// Three 5 cm lines along +x, +y, +z starting at `start`, with a 3 cm sphere `ahead` metres
/// along +x: the scenario that switches sub-tasks, enters the keep-out margin and pushes
/// joints towards their limits (shared by the allocation test and the tick benchmark).
pub fn three_lines_with_obstacle(start: Vector3<f64>, ahead: f64) -> TaskDescription {
    let gestemes = format!(
        "{}, {}, {}",
        line(1, [1.0, 0.0, 0.0], 0.05),
        line(2, [0.0, 1.0, 0.0], 0.05),
        line(3, [0.0, 0.0, 1.0], 0.05)
    );
    task_at(
        start,
        &gestemes,
        Some((start + Vector3::new(ahead, 0.0, 0.0), 0.03)),
    )
}

/// A line gesteme `g{i}` along `dir` of length `len`.
pub fn line(i: usize, dir: [f64; 3], len: f64) -> String {
    format!(
        r#"{{"name": "g{i}", "shape": {{"line": {{"start": [0, 0, 0], "end": [{}, {}, {}]}}}}}}"#,
        dir[0] * len,
        dir[1] * len,
        dir[2] * len
    )
}

/// A kinematic arm: integrates the commanded joint velocities exactly as commanded.
pub struct Sim {
    pub arm: ArmDescription,
    pub q: [f64; JOINTS],
    pub sequence: u64,
    pub time: f64,
}

impl Sim {
    pub fn new(arm: ArmDescription, q: [f64; JOINTS]) -> Self {
        Sim {
            arm,
            q,
            sequence: 0,
            time: 0.0,
        }
    }

    pub fn tool(&self) -> Vector3<f64> {
        tool(&self.arm, &self.q)
    }

    /// The next state with this wrench and intent.
    pub fn input(&mut self, wrench: [f64; 6], intent: Option<Intent>) -> ControllerInput {
        self.sequence += 1;
        let mut input = ControllerInput::at_rest(self.sequence, self.time, self.q);
        input.wrench = wrench;
        input.intent = intent;
        input
    }

    /// Applies a command for one tick.
    pub fn apply(&mut self, command: &JointCommand) {
        for (q, v) in self.q.iter_mut().zip(command.joint_velocities) {
            *q += v * DT;
        }
        self.time += DT;
    }

    /// One closed-loop tick.
    pub fn step(
        &mut self,
        controller: &mut Controller,
        wrench: [f64; 6],
        intent: Option<Intent>,
    ) -> JointCommand {
        let input = self.input(wrench, intent);
        let command = *controller.tick(&input);
        self.apply(&command);
        command
    }
}

pub fn force(f: Vector3<f64>) -> [f64; 6] {
    [f.x, f.y, f.z, 0.0, 0.0, 0.0]
}
