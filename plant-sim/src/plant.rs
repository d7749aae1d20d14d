//! The plant: arm + sensor + operator + scene, stepped at a fixed rate.
//!
//! [`Plant::step`] is the tick: it applies one [`JointCommand`], advances the arm by one
//! step (1 ms by default), lets the scripted operator's hand act on the tool, probes the
//! scene, samples the JR3 at 8 kHz over the step (8 samples per millisecond, the loads
//! interpolated linearly across the step) and fills the preallocated [`PlantState`]. It
//! allocates nothing, locks nothing, logs nothing.
//!
//! A command with a non-finite velocity is refused whole: it is counted in
//! [`PlantState::rejected_commands`] and treated as a halt (the bad joints' status shows
//! `ERROR`), so no NaN ever reaches a motor.
//!
//! Start-up: the arm stands at its home pose (or `start`), the sensor is settled on the
//! resting tool and, by default, re-zeroed there, so its reading is the operator's and the
//! scene's forces plus the tool's inertia and the change of its weight with orientation.

use crate::arm::{Arm, ArmError, JointStatus, ModuleCommand};
use crate::jr3::{tool_wrench, Jr3, Jr3Config, Jr3ConfigError, ToolLoads, AXES, SAMPLE_RATE_HZ};
use crate::operator::{HandParams, Operator, OperatorModel, Phase, Script, ScriptError};
use crate::scene::{Scene, SceneConfig};
use crate::synthetic::OperatorParams;
use nalgebra::{Translation3, Vector3};
use shm_types::arm::{ArmDescription, JOINTS};
use shm_types::task::TaskDescription;

/// Everything a plant is built from.
#[derive(Debug, Clone)]
pub struct PlantConfig {
    /// The arm.
    pub arm: ArmDescription,
    /// Start joint positions; `None` = the arm's home pose.
    pub start: Option<[f64; JOINTS]>,
    /// Length of one step, s (default 0.001). Must hold a whole number of 8 kHz samples.
    pub step_seconds: f64,
    /// The sensor.
    pub sensor: Jr3Config,
    /// Re-zero the sensor on the resting tool at start-up (default true).
    pub rezero_at_start: bool,
    /// The scene's contact parameters.
    pub scene: SceneConfig,
    /// The task (path, obstacle).
    pub task: TaskDescription,
    /// The operator's script.
    pub script: Script,
    /// The operator's motion rule; `step` is how far the hand leads the tool, m.
    pub operator: OperatorParams,
    /// The hand.
    pub hand: HandParams,
    /// Which operator pushes the tool (default: the scripted one, with `operator` and
    /// `hand`).
    pub operator_model: OperatorModel,
    /// Gravity, base frame, m/s².
    pub gravity: [f64; 3],
    /// Seed of every random thing (sensor bias and noise, operator noise).
    pub seed: u64,
}

impl PlantConfig {
    /// Defaults for `task`: the PowerCube arm at home, 1 ms steps, the default JR3, the
    /// trained script repeating, hand leading by δ = 1 cm with κ = 0.15, seed 0.
    pub fn new(task: TaskDescription) -> PlantConfig {
        PlantConfig {
            arm: ArmDescription::powercube(),
            start: None,
            step_seconds: 0.001,
            sensor: Jr3Config::default(),
            rezero_at_start: true,
            scene: SceneConfig::default(),
            script: Script::trained(&task),
            task,
            operator: OperatorParams::with_step(0.01, 0.15),
            hand: HandParams::default(),
            operator_model: OperatorModel::Scripted,
            gravity: [0.0, 0.0, -9.81],
            seed: 0,
        }
    }
}

/// What was wrong with a plant's configuration.
#[derive(Debug, thiserror::Error)]
pub enum PlantError {
    /// The arm could not be built.
    #[error(transparent)]
    Arm(#[from] ArmError),
    /// The sensor configuration is invalid.
    #[error(transparent)]
    Sensor(#[from] Jr3ConfigError),
    /// The script or operator is invalid.
    #[error(transparent)]
    Script(#[from] ScriptError),
    /// The step is not a positive whole number of 8 kHz sensor samples.
    #[error("step of {0} s is not a positive whole number of 8 kHz sensor samples (125 µs)")]
    StepSeconds(f64),
    /// Gravity is not finite.
    #[error("gravity must be finite")]
    Gravity,
    /// A scene parameter is negative or not finite (the tool radius must be positive).
    #[error("scene parameter {0} must be finite and ≥ 0 (tool_radius > 0)")]
    Scene(&'static str),
}

/// What the plant is told each tick: the contract's command vocabulary, re-exported.
pub use shm_types::command::{CommandMode, JointCommand};

/// What the simulation knows and a real plant would not: the operator's intention and the
/// scene's contacts.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct GroundTruth {
    /// Task state (sub-task) the operator performs, −1 when none.
    pub sub_task: i32,
    /// Gesteme the operator performs, −1 when none.
    pub gesteme: i32,
    /// Script entry, −1 when none.
    pub script_entry: i32,
    /// The operator's phase (following, deviating, returning, done).
    pub phase: Phase,
    /// The hand's force on the tool, base frame, N.
    pub hand_force: [f64; 3],
    /// The hand's intent point, base frame, m.
    pub intent: [f64; 3],
    /// The true wrench on the sensor this tick (no bias, noise, filter), sensor frame.
    pub true_wrench: [f64; AXES],
    /// Smallest distance from the tool ball to the scene, m (+∞ when the scene is empty).
    pub clearance: f64,
    /// Scene shapes the tool touches this tick.
    pub contacts: u32,
    /// Ticks with at least one contact since start-up.
    pub contact_ticks: u64,
    /// Touches since start-up: ticks whose contact follows a tick without one.
    pub contact_events: u64,
    /// Contact force on the tool, base frame, N.
    pub contact_force: [f64; 3],
}

/// The plant's state after a tick: what issue 6's state message carries, plus ground truth.
/// Fixed-size, `Copy`.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct PlantState {
    /// Ticks stepped so far (0 = the start-up state).
    pub sequence: u64,
    /// Simulated time, s: `sequence · step`.
    pub time: f64,
    /// Joint positions, rad.
    pub joint_positions: [f64; JOINTS],
    /// Joint velocities, rad/s.
    pub joint_velocities: [f64; JOINTS],
    /// The velocity each module was commanded after clamping, rad/s (0 when halted).
    pub applied_commands: [f64; JOINTS],
    /// Each module's status bits ([`JointStatus`]).
    pub joint_status: [u32; JOINTS],
    /// The sensor's reading of its output filter, sensor frame: N, N·m.
    pub wrench_sensor: [f64; AXES],
    /// The same wrench moved to the tool point and turned into the base frame: N, N·m.
    pub wrench_tool_base: [f64; AXES],
    /// The output filter's reading in counts (±16384 = full scale).
    pub raw_counts: [i16; AXES],
    /// Which filter the reading is (0…6).
    pub filter: u8,
    /// The sensor's status bits ([`crate::jr3::SensorStatus`]) of the tick's last sample.
    pub sensor_status: u32,
    /// Tool point, base frame, m.
    pub tool_position: [f64; 3],
    /// Tool orientation (that of the flange), unit quaternion `[x, y, z, w]`, base frame.
    pub tool_orientation: [f64; 4],
    /// Commands refused (not finite) since start-up; each was treated as a halt.
    pub rejected_commands: u64,
    /// Ground truth.
    pub truth: GroundTruth,
}

/// The simulated plant.
#[derive(Debug)]
pub struct Plant {
    arm: Arm,
    sensor: Jr3,
    scene: Scene,
    operator: Operator,
    dt: f64,
    samples_per_step: usize,
    gravity: Vector3<f64>,
    tool_mass: f64,
    com_offset: f64,
    prev_com: Vector3<f64>,
    prev_com_velocity: Vector3<f64>,
    prev_tool: Vector3<f64>,
    prev_loads: ToolLoads,
    contact_ticks: u64,
    contact_events: u64,
    in_contact: bool,
    state: PlantState,
}

impl Plant {
    /// Builds the plant and its start-up state (sequence 0).
    pub fn new(config: PlantConfig) -> Result<Plant, PlantError> {
        let samples = config.step_seconds * SAMPLE_RATE_HZ;
        if !(samples.is_finite()
            && samples >= 1.0 - 1e-9
            && (samples - samples.round()).abs() < 1e-6)
        {
            return Err(PlantError::StepSeconds(config.step_seconds));
        }
        if !config.gravity.iter().all(|g| g.is_finite()) {
            return Err(PlantError::Gravity);
        }
        let sc = &config.scene;
        for (name, v, positive) in [
            ("tool_radius", sc.tool_radius, true),
            ("table_gap", sc.table_gap, false),
            ("contact_stiffness", sc.contact_stiffness, false),
            ("contact_damping", sc.contact_damping, false),
        ] {
            if !(v.is_finite() && v >= 0.0 && (!positive || v > 0.0)) {
                return Err(PlantError::Scene(name));
            }
        }
        let start = config.start.unwrap_or(config.arm.home);
        let arm = Arm::new(&config.arm, start)?;
        // One seed, two independent streams: the sensor's and the operator's.
        let sensor = Jr3::new(config.sensor, config.seed.wrapping_mul(2))?;
        let operator = Operator::new(
            config.operator_model,
            &config.task,
            &config.script,
            config.operator,
            config.hand,
            config.seed.wrapping_mul(2).wrapping_add(1),
        )?;
        let scene = Scene::for_task(&config.task, operator.path(), config.scene);
        let gravity = Vector3::from(config.gravity);
        let com_offset = config.arm.sensor_offset + 0.5 * config.arm.tool_offset;
        let mut plant = Plant {
            arm,
            sensor,
            scene,
            operator,
            dt: config.step_seconds,
            samples_per_step: samples.round() as usize,
            gravity,
            tool_mass: config.arm.tool_mass,
            com_offset,
            prev_com: Vector3::zeros(),
            prev_com_velocity: Vector3::zeros(),
            prev_tool: Vector3::zeros(),
            prev_loads: ToolLoads {
                hand_force: Vector3::zeros(),
                contact_force: Vector3::zeros(),
                contact_point: Vector3::zeros(),
                com_acceleration: Vector3::zeros(),
                gravity,
            },
            contact_ticks: 0,
            contact_events: 0,
            in_contact: false,
            state: PlantState::default(),
        };
        let sensor_pose = plant.arm.sensor_pose();
        let com = (sensor_pose
            * Translation3::new(0.0, 0.0, plant.com_offset - config.arm.sensor_offset))
        .translation
        .vector;
        let tool = plant.arm.tool_pose().translation.vector;
        plant.prev_com = com;
        plant.prev_tool = tool;
        plant.prev_loads.contact_point = tool;
        // Settle the sensor on the resting tool, then zero it there.
        let contact = plant.scene.probe(&tool, &Vector3::zeros());
        plant.prev_loads.contact_force = contact.force;
        plant.prev_loads.contact_point = contact.point;
        let loads = plant.prev_loads;
        let resting = tool_wrench(&sensor_pose, &tool, &com, plant.tool_mass, &loads);
        for _ in 0..plant.samples_per_step * 64 {
            plant.sensor.sample(&resting);
        }
        if config.rezero_at_start {
            plant.sensor.rezero();
        }
        plant.fill_state(resting, &contact, None);
        Ok(plant)
    }

    /// The state of the last tick.
    pub fn state(&self) -> &PlantState {
        &self.state
    }

    /// The operator (its path, phase).
    pub fn operator(&self) -> &Operator {
        &self.operator
    }

    /// The arm.
    pub fn arm(&self) -> &Arm {
        &self.arm
    }

    /// The scene.
    pub fn scene(&self) -> &Scene {
        &self.scene
    }

    /// Re-zeroes the sensor on its current reading (the JR3's offset command).
    pub fn rezero_sensor(&mut self) {
        self.sensor.rezero();
    }

    /// One tick: applies `command`, advances arm, operator, scene and sensor by one step,
    /// and returns the new state. Allocation-free.
    pub fn step(&mut self, command: &JointCommand) -> &PlantState {
        let mut modules = [ModuleCommand::Halt; JOINTS];
        let finite = command.joint_velocities.iter().all(|v| v.is_finite());
        match command.mode {
            CommandMode::Velocity if finite => {
                for (m, v) in modules.iter_mut().zip(&command.joint_velocities) {
                    *m = ModuleCommand::Velocity(*v);
                }
            }
            CommandMode::Velocity => {
                self.state.rejected_commands += 1;
                for (m, v) in modules.iter_mut().zip(&command.joint_velocities) {
                    // The bad joints report an error; every joint halts.
                    if !v.is_finite() {
                        *m = ModuleCommand::Velocity(*v);
                    }
                }
            }
            CommandMode::Halt => {}
            CommandMode::Refused => modules = [ModuleCommand::Refused; JOINTS],
        }
        self.arm.step(&modules, self.dt);
        self.state.sequence += 1;

        let sensor_pose = self.arm.sensor_pose();
        let tool_pose = self.arm.tool_pose();
        let tool = tool_pose.translation.vector;
        let com = (sensor_pose
            * Translation3::new(
                0.0,
                0.0,
                self.com_offset - self.arm.description().sensor_offset,
            ))
        .translation
        .vector;
        let com_velocity = (com - self.prev_com) / self.dt;
        let com_acceleration = (com_velocity - self.prev_com_velocity) / self.dt;
        let tool_velocity = (tool - self.prev_tool) / self.dt;
        self.prev_com = com;
        self.prev_com_velocity = com_velocity;
        self.prev_tool = tool;

        let time = self.state.sequence as f64 * self.dt;
        let hand = self.operator.update(time, &tool, &tool_velocity);
        let contact = self.scene.probe(&tool, &tool_velocity);
        if contact.contacts > 0 {
            self.contact_ticks += 1;
            if !self.in_contact {
                self.contact_events += 1;
            }
        }
        self.in_contact = contact.contacts > 0;
        let loads = ToolLoads {
            hand_force: hand.force,
            contact_force: contact.force,
            contact_point: contact.point,
            com_acceleration,
            gravity: self.gravity,
        };
        let n = self.samples_per_step;
        let mut truth_wrench = [0.0; AXES];
        for j in 0..n {
            // The loads move linearly across the step; the poses are the step's.
            let t = (j + 1) as f64 / n as f64;
            let lerp = |a: Vector3<f64>, b: Vector3<f64>| a + (b - a) * t;
            let sub = ToolLoads {
                hand_force: lerp(self.prev_loads.hand_force, loads.hand_force),
                contact_force: lerp(self.prev_loads.contact_force, loads.contact_force),
                contact_point: loads.contact_point,
                com_acceleration: lerp(self.prev_loads.com_acceleration, loads.com_acceleration),
                gravity: self.gravity,
            };
            truth_wrench = tool_wrench(&sensor_pose, &tool, &com, self.tool_mass, &sub);
            self.sensor.sample(&truth_wrench);
        }
        self.prev_loads = loads;
        self.fill_state(truth_wrench, &contact, Some(&hand));
        &self.state
    }

    fn fill_state(
        &mut self,
        true_wrench: [f64; AXES],
        contact: &crate::scene::SceneContact,
        hand: Option<&crate::operator::HandTruth>,
    ) {
        let s = &mut self.state;
        s.time = s.sequence as f64 * self.dt;
        for (i, m) in self.arm.modules().iter().enumerate() {
            s.joint_positions[i] = m.position();
            s.joint_velocities[i] = m.velocity();
            s.applied_commands[i] = m.applied_command();
            s.joint_status[i] = m.status().0;
        }
        let k = self.sensor.config().output_filter;
        s.filter = k as u8;
        s.wrench_sensor = self.sensor.wrench(k);
        s.raw_counts = self.sensor.counts(k);
        s.sensor_status = self.sensor.status().0;
        let sensor_pose = self.arm.sensor_pose();
        let tool_pose = self.arm.tool_pose();
        let f = sensor_pose.rotation
            * Vector3::new(s.wrench_sensor[0], s.wrench_sensor[1], s.wrench_sensor[2]);
        let m = sensor_pose.rotation
            * Vector3::new(s.wrench_sensor[3], s.wrench_sensor[4], s.wrench_sensor[5]);
        // Moment about the tool point: M_tool = M_sensor + (o_sensor − p_tool) × F.
        let m_tool = m + (sensor_pose.translation.vector - tool_pose.translation.vector).cross(&f);
        s.wrench_tool_base = [f.x, f.y, f.z, m_tool.x, m_tool.y, m_tool.z];
        let p = tool_pose.translation.vector;
        s.tool_position = [p.x, p.y, p.z];
        let q = tool_pose.rotation.quaternion();
        s.tool_orientation = [q.i, q.j, q.k, q.w];
        let t = &mut s.truth;
        match hand {
            Some(h) => {
                t.sub_task = h.sub_task;
                t.gesteme = h.gesteme;
                t.script_entry = h.entry;
                t.phase = h.phase;
                t.hand_force = [h.force.x, h.force.y, h.force.z];
                t.intent = h.intent;
            }
            None => {
                t.sub_task = -1;
                t.gesteme = -1;
                t.script_entry = -1;
                t.phase = Phase::Following;
                t.hand_force = [0.0; 3];
                t.intent = s.tool_position;
            }
        }
        t.true_wrench = true_wrench;
        t.clearance = contact.clearance;
        t.contacts = contact.contacts;
        t.contact_ticks = self.contact_ticks;
        t.contact_events = self.contact_events;
        t.contact_force = [contact.force.x, contact.force.y, contact.force.z];
    }
}

/// Whether every joint of `state` reports `mask` in its status.
pub fn all_joints_have(state: &PlantState, mask: u32) -> bool {
    state.joint_status.iter().all(|s| JointStatus(*s).has(mask))
}

#[cfg(test)]
mod tests {
    use super::*;
    use shm_types::kinematics;

    fn plant(task: &str, seed: u64) -> Plant {
        let mut config = PlantConfig::new(TaskDescription::builtin(task).unwrap());
        config.seed = seed;
        Plant::new(config).unwrap()
    }

    /// A plain admittance controller for tests: tool velocity = c·(hand force), joint rates
    /// by damped least squares on the position rows, orientation held.
    fn admittance(p: &Plant) -> JointCommand {
        let arm = p.arm().description();
        let s = p.state();
        let j = kinematics::tool_jacobian(arm, &s.joint_positions);
        let f = Vector3::from(s.truth.hand_force);
        let v = f * 0.01;
        let twist = nalgebra::Vector6::new(v.x, v.y, v.z, 0.0, 0.0, 0.0);
        let jjt = j * j.transpose() + nalgebra::Matrix6::identity() * 1e-3;
        let qd = j.transpose() * jjt.try_inverse().unwrap() * twist;
        JointCommand::velocity(std::array::from_fn(|i| qd[i]))
    }

    #[test]
    fn start_up_state_is_at_home_with_a_zeroed_sensor() {
        let p = plant("planar", 1);
        let s = p.state();
        assert_eq!(s.sequence, 0);
        assert_eq!(s.joint_positions, ArmDescription::powercube().home);
        assert_eq!(s.filter, 3);
        for a in 0..3 {
            assert!(s.wrench_sensor[a].abs() < 0.05, "{:?}", s.wrench_sensor);
        }
        let fk = kinematics::tool_pose(&ArmDescription::powercube(), &s.joint_positions);
        assert!((Vector3::from(s.tool_position) - fk.translation.vector).norm() < 1e-4);
    }

    #[test]
    fn the_sensor_feels_the_hand_and_the_loop_performs_the_task() {
        let mut p = plant("five_state", 2);
        let mut states = Vec::new();
        for _ in 0..20000 {
            let cmd = admittance(&p);
            states.push(*p.step(&cmd));
        }
        // The sensor's reading (moved to the tool, base frame) follows the hand force, up
        // to the filter's lag and the tool's small inertia.
        let mut err = 0.0;
        let mut n = 0.0;
        for w in states.windows(40).step_by(97) {
            let (old, s) = (&w[0], &w[39]);
            let _ = old;
            for a in 0..3 {
                err += (s.wrench_tool_base[a] - s.truth.hand_force[a]).powi(2);
                n += 1.0;
            }
        }
        let rms = (err / n).sqrt();
        assert!(rms < 0.5, "rms sensor error {rms} N");
        // Sub-tasks come in order while following.
        let mut seen = vec![];
        for s in &states {
            if s.truth.phase == Phase::Following && seen.last() != Some(&s.truth.sub_task) {
                seen.push(s.truth.sub_task);
            }
        }
        assert!(seen.starts_with(&[0, 1, 2]), "{seen:?}");
        assert_eq!(states.last().unwrap().rejected_commands, 0);
    }

    #[test]
    fn non_finite_commands_are_counted_and_halt_the_arm() {
        let mut p = plant("planar", 3);
        for _ in 0..200 {
            p.step(&JointCommand::velocity([0.2; JOINTS]));
        }
        assert!(p.state().joint_velocities.iter().all(|v| *v > 0.1));
        let mut bad = [0.2; JOINTS];
        bad[2] = f64::NAN;
        let s = *p.step(&JointCommand::velocity(bad));
        assert_eq!(s.rejected_commands, 1);
        assert!(s.joint_velocities.iter().all(|v| *v == 0.0));
        assert!(all_joints_have(&s, JointStatus::HALTED));
        assert!(JointStatus(s.joint_status[2]).has(JointStatus::ERROR));
        assert!(!JointStatus(s.joint_status[1]).has(JointStatus::ERROR));
        let s = *p.step(&JointCommand::velocity([f64::INFINITY; JOINTS]));
        assert_eq!(s.rejected_commands, 2);
        let s = *p.step(&JointCommand::halt());
        assert_eq!(s.rejected_commands, 2);
        assert!(s.joint_positions.iter().all(|q| q.is_finite()));
    }

    #[test]
    fn contact_with_the_obstacle_reaches_the_sensor() {
        // Drive the tool straight down onto the object3d sphere and watch the sensor.
        let task = TaskDescription::builtin("object3d").unwrap();
        let o = task.obstacle.unwrap();
        let mut config = PlantConfig::new(task);
        config.hand.stiffness = 1e-9; // The hand lets go: only the contact acts.
        config.hand.damping = 0.0;
        let mut p = Plant::new(config).unwrap();
        let arm = *p.arm().description();
        let mut touched = None;
        for k in 0..6000 {
            let s = *p.state();
            let target = Vector3::new(o.center[0], o.center[1], o.center[2] + o.radius + 0.005);
            let e = target - Vector3::from(s.tool_position);
            let v = if e.norm() > 1e-3 {
                e.normalize() * 0.03
            } else {
                Vector3::new(0.0, 0.0, -0.01)
            };
            let j = kinematics::tool_jacobian(&arm, &s.joint_positions);
            let jjt = j * j.transpose() + nalgebra::Matrix6::identity() * 1e-3;
            let qd = j.transpose()
                * jjt.try_inverse().unwrap()
                * nalgebra::Vector6::new(v.x, v.y, v.z, 0.0, 0.0, 0.0);
            let s = *p.step(&JointCommand::velocity(std::array::from_fn(|i| qd[i])));
            if s.truth.contacts > 0 && touched.is_none() {
                touched = Some(k);
            }
            if let Some(k0) = touched {
                if k > k0 + 300 {
                    break;
                }
            }
        }
        assert!(touched.is_some(), "the tool never reached the sphere");
        let s = p.state();
        assert!(s.truth.contact_ticks > 100);
        assert_eq!(s.truth.contact_events, 1, "one touch, held");
        assert_eq!(s.truth.clearance, 0.0);
        // The sphere pushes the tool up; the sensor, moved to the tool, reads it.
        assert!(
            s.truth.contact_force[2] > 2.0,
            "{:?}",
            s.truth.contact_force
        );
        assert!(
            (s.wrench_tool_base[2] - s.truth.contact_force[2]).abs()
                < 0.1 * s.truth.contact_force[2] + 0.3,
            "sensor {:?} contact {:?}",
            s.wrench_tool_base,
            s.truth.contact_force
        );
    }

    #[test]
    fn the_sensor_feels_the_tools_inertia() {
        // No hand: turn the base at a constant 0.7 rad/s. The tool (pointing down, so its
        // weight is unchanged) runs on a circle; the sensor, zeroed at rest, reads the
        // reaction to the centripetal acceleration: m·ω²·r, outwards.
        let mut c = PlantConfig::new(TaskDescription::builtin("planar").unwrap());
        c.hand.stiffness = 1e-9;
        c.hand.damping = 0.0;
        let arm = c.arm;
        let mut p = Plant::new(c).unwrap();
        let omega = 0.7;
        let mut sum = Vector3::zeros();
        let mut expected = Vector3::zeros();
        for k in 0..2000 {
            let s = *p.step(&JointCommand::velocity([omega, 0.0, 0.0, 0.0, 0.0, 0.0]));
            if k >= 1500 {
                let sensor = kinematics::sensor_pose(&arm, &s.joint_positions);
                let com = sensor * nalgebra::Point3::new(0.0, 0.0, 0.5 * arm.tool_offset);
                let radial = Vector3::new(com.x, com.y, 0.0);
                expected += radial * (arm.tool_mass * omega * omega);
                sum += Vector3::new(
                    s.wrench_tool_base[0],
                    s.wrench_tool_base[1],
                    s.wrench_tool_base[2],
                );
            }
        }
        let (got, want) = (sum / 500.0, expected / 500.0);
        assert!(want.norm() > 0.08, "{want}");
        assert!((got - want).norm() < 0.02, "sensor {got} vs m·ω²·r {want}");
    }

    #[test]
    fn an_8_khz_plant_takes_one_sensor_sample_per_step() {
        let mut c = PlantConfig::new(TaskDescription::builtin("planar").unwrap());
        c.step_seconds = 1.0 / 8000.0;
        let mut p = Plant::new(c).unwrap();
        let mut updates = 0;
        let mut last = p.state().raw_counts;
        for _ in 0..800 {
            let s = p.step(&JointCommand::velocity([0.0, 0.0, 0.0, 0.0, 0.0, 0.3]));
            if s.raw_counts != last {
                updates += 1;
                last = s.raw_counts;
            }
        }
        assert!((p.state().time - 0.1).abs() < 1e-12);
        // filter3 updates every 16 samples: at most 50 changes in 800 steps.
        assert!(updates > 5 && updates <= 50, "{updates}");
    }

    #[test]
    fn bad_configurations_are_refused() {
        let task = TaskDescription::builtin("planar").unwrap();
        let mut c = PlantConfig::new(task.clone());
        c.step_seconds = 0.0003;
        assert!(matches!(Plant::new(c), Err(PlantError::StepSeconds(_))));
        let mut c = PlantConfig::new(task.clone());
        c.sensor.output_filter = 9;
        assert!(matches!(Plant::new(c), Err(PlantError::Sensor(_))));
        let mut c = PlantConfig::new(task.clone());
        c.gravity[0] = f64::NAN;
        assert!(matches!(Plant::new(c), Err(PlantError::Gravity)));
        let mut c = PlantConfig::new(task.clone());
        c.scene.contact_stiffness = f64::INFINITY;
        assert!(matches!(
            Plant::new(c),
            Err(PlantError::Scene("contact_stiffness"))
        ));
        let mut c = PlantConfig::new(task);
        c.hand.max_force = -1.0;
        assert!(matches!(Plant::new(c), Err(PlantError::Script(_))));
    }
}
