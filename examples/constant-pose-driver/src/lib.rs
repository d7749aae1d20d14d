//! # example-driver — a robot driver written against the contract alone
//!
//! A stand-in for the plant of the assistive teleoperation loop that depends on nothing but
//! `shm-types` (and `clap` for its command line): what a real robot driver looks like from
//! the loop's side. Its robot is a **constant-pose PowerCube**: it holds the home pose of
//! [`ArmDescription::powercube`] for ever and *does not integrate* the commanded joint
//! velocities — it reports them as the velocities it would command its motors
//! ([`PlantStateMsg::applied_commands`], clamped to each module's maximum, zero when
//! halted), while its joint velocities stay zero and its pose never changes. Its
//! force-torque sensor reads a constant wrench at the tool point (by default a 5 N push
//! along base +x), given in the base frame and reported in both frames the contract
//! carries.
//!
//! Everything else is what [docs/DRIVER.md](contract) asks of every driver, and is the
//! point of the example: it is the loop's clock (absolute deadlines), it publishes a state
//! every tick with a fresh session and sequence numbers from 0, it applies the newest
//! command, halts when commands stop (the watchdog, [`WATCHDOG_TICKS`]), refuses and counts
//! non-finite or unknown-mode commands, and ends with an `END_OF_RUN` state — also on
//! SIGINT / SIGTERM (`shm_types::rt::install_shutdown_handler`), after halting the motors.
//!
//! The tick logic is [`ConstantPoseRobot`], free of channels and clocks so that it can be
//! tested directly; the `example-driver` binary (`src/main.rs`) adds the iceoryx2 ports
//! and the timing:
//!
//! ```
//! use example_driver::{ConstantPoseRobot, WATCHDOG_TICKS};
//! use shm_types::arm::ArmDescription;
//! use shm_types::messages::{command_mode, joint_status, state_flags, CommandMsg};
//!
//! let mut robot = ConstantPoseRobot::new(ArmDescription::powercube(), [5.0, 0.0, 0.0, 0.0, 0.0, 0.0], 0.001, 1);
//! let state = robot.state(0, 0); // sequence 0: the start-up state
//! assert_eq!(state.sequence, 0);
//! // The controller answers state 0 with a velocity command; the robot applies it.
//! let mut command = CommandMsg { sequence: 0, mode: command_mode::VELOCITY, ..CommandMsg::default() };
//! command.joint_velocities[0] = 0.1;
//! robot.receive_command(&command);
//! robot.step();
//! assert_eq!(robot.state(0, 0).applied_commands[0], 0.1);
//! // No more commands: WATCHDOG_TICKS ticks after the last command the watchdog halts it.
//! for _ in 1..WATCHDOG_TICKS {
//!     robot.step();
//! }
//! assert_eq!(robot.state(0, 0).applied_commands[0], 0.1);
//! robot.step(); // the step from state 0 + WATCHDOG_TICKS
//! let state = robot.state(0, 0);
//! assert_ne!(state.flags & state_flags::WATCHDOG_HALT, 0);
//! assert_eq!(state.applied_commands, [0.0; 6]);
//! assert_ne!(state.joint_status[0] & joint_status::HALTED, 0);
//! ```
#![warn(missing_docs)]

use shm_types::arm::{ArmDescription, JOINTS};
use shm_types::kinematics::{sensor_pose, tool_jacobian, tool_pose};
use shm_types::messages::{command_mode, joint_status, state_flags, CommandMsg, PlantStateMsg};

#[doc = include_str!("../../../docs/DRIVER.md")]
pub mod contract {}

/// Ticks after its last command at which the robot's watchdog halts it: the contract's
/// number (docs/DRIVER.md §6), the same for every driver and for `plant-sim`. The command
/// answering state *L* drives the motors on the steps from states *L* and *L* + 1 (one
/// late command is a deadline miss, not a fault); the step from *L* + `WATCHDOG_TICKS` is a
/// halt unless a newer command came.
pub use shm_types::messages::WATCHDOG_TICKS;

/// The JR3's full scale per axis (Fx Fy Fz in N, Mx My Mz in N·m): ±16384 counts.
pub const FULL_SCALE: [f64; 6] = [100.0, 100.0, 200.0, 5.0, 5.0, 5.0];

/// The JR3 filter the reported reading stands for (filter 3, the paper's "30 Hz").
pub const FILTER_ID: u8 = 3;

/// Why the robot halted on a tick.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Halt {
    /// The newest command is a halt.
    Commanded,
    /// The newest command was refused (not finite, or an unknown mode).
    Refused,
    /// No command, or the newest is more than [`WATCHDOG_TICKS`] ticks old.
    Watchdog,
    /// The driver is shutting down (SIGINT / SIGTERM).
    Shutdown,
}

/// What the robot's motors did on the last tick.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Applied {
    /// The modules ran at these velocities, rad/s (clamped to each module's maximum).
    Velocity([f64; JOINTS]),
    /// Every module was halted.
    Halted(Halt),
}

/// The driver's counters since start-up.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct DriverCounters {
    /// Ticks stepped.
    pub ticks: u64,
    /// Commands accepted as the newest (valid or not).
    pub commands: u64,
    /// Commands refused: a non-finite velocity or an unknown mode
    /// ([`PlantStateMsg::rejected_commands`]).
    pub rejected_commands: u64,
    /// Commands ignored because a newer one was already there (late, duplicate or out of
    /// order).
    pub stale_commands: u64,
    /// Commands for a state this session has not published yet (another session's).
    pub foreign_commands: u64,
    /// Ticks halted by the watchdog.
    pub watchdog_halts: u64,
    /// Ticks halted by a halt command.
    pub commanded_halts: u64,
    /// Ticks halted because the newest command was refused.
    pub refused_halts: u64,
}

/// The constant-pose robot: holds its pose, applies (reports) the newest command, halts by
/// watchdog, refuses bad commands. Allocation-free after [`ConstantPoseRobot::new`].
#[derive(Debug, Clone)]
pub struct ConstantPoseRobot {
    arm: ArmDescription,
    template: PlantStateMsg,
    /// State sequence of the tick being stepped (the newest state published).
    sequence: u64,
    newest: Option<CommandMsg>,
    newest_valid: bool,
    applied: Applied,
    counters: DriverCounters,
}

impl ConstantPoseRobot {
    /// A robot holding `arm.home`, its sensor reading `wrench_tool_base` (force N, then
    /// torque N·m, at the tool point, base frame), ticking every `period` s, in session
    /// `session` (`CLOCK_MONOTONIC` ns at start-up).
    pub fn new(
        arm: ArmDescription,
        wrench_tool_base: [f64; 6],
        period: f64,
        session: u64,
    ) -> ConstantPoseRobot {
        let q = arm.home;
        let tool = tool_pose(&arm, &q);
        let sensor = sensor_pose(&arm, &q);
        let p_tool = tool.translation.vector;
        let p_sensor = sensor.translation.vector;
        // The sensor frame is the flange frame at the measuring point: the same rotation R
        // as the tool. The torque about the measuring point adds the lever r × f of the
        // force applied at the tool point; both are then expressed in the sensor frame (Rᵀ).
        let rotation = sensor.rotation.to_rotation_matrix();
        let r = [
            p_tool.x - p_sensor.x,
            p_tool.y - p_sensor.y,
            p_tool.z - p_sensor.z,
        ];
        let f = [
            wrench_tool_base[0],
            wrench_tool_base[1],
            wrench_tool_base[2],
        ];
        let tau = [
            wrench_tool_base[3] + r[1] * f[2] - r[2] * f[1],
            wrench_tool_base[4] + r[2] * f[0] - r[0] * f[2],
            wrench_tool_base[5] + r[0] * f[1] - r[1] * f[0],
        ];
        let mut wrench_sensor = [0.0; 6];
        for i in 0..3 {
            for k in 0..3 {
                wrench_sensor[i] += rotation[(k, i)] * f[k];
                wrench_sensor[3 + i] += rotation[(k, i)] * tau[k];
            }
        }
        let mut raw_counts = [0i16; 6];
        let mut sensor_status = 0;
        for a in 0..6 {
            let counts = wrench_sensor[a] / FULL_SCALE[a] * 16384.0;
            if counts.abs() >= 16384.0 {
                // Bit a: axis a saturated (clamped to full scale).
                sensor_status |= 1 << a;
            }
            raw_counts[a] = counts.clamp(-16384.0, 16384.0).round() as i16;
        }
        let orientation = tool.rotation.coords; // [x, y, z, w]
        let template = PlantStateMsg {
            period,
            joint_positions: q,
            wrench_sensor,
            wrench_tool_base,
            tool_position: [p_tool.x, p_tool.y, p_tool.z],
            tool_orientation: [
                orientation[0],
                orientation[1],
                orientation[2],
                orientation[3],
            ],
            sensor_status,
            raw_counts,
            filter_id: FILTER_ID,
            session,
            arm_id: arm.identity(),
            ..PlantStateMsg::default()
        };
        ConstantPoseRobot {
            arm,
            template,
            sequence: 0,
            newest: None,
            newest_valid: false,
            // Before the first command the motors stand still (as the watchdog would have it).
            applied: Applied::Halted(Halt::Watchdog),
            counters: DriverCounters::default(),
        }
    }

    /// The state to publish now: sequence (the tick number), time = sequence · period, the
    /// last tick's applied commands and status bits, `flags` (e.g. `END_OF_RUN`; the robot
    /// adds `WATCHDOG_HALT` itself) and the publication time `publish_ns`.
    pub fn state(&self, flags: u32, publish_ns: u64) -> PlantStateMsg {
        let mut s = self.template;
        s.sequence = self.sequence;
        s.time = self.sequence as f64 * s.period;
        s.publish_ns = publish_ns;
        s.flags = flags;
        s.rejected_commands = self.counters.rejected_commands;
        match self.applied {
            Applied::Velocity(v) => s.applied_commands = v,
            Applied::Halted(why) => {
                let bits = match why {
                    Halt::Refused => joint_status::HALTED | joint_status::ERROR,
                    _ => joint_status::HALTED,
                };
                s.joint_status = [bits; JOINTS];
                if why == Halt::Watchdog && self.counters.ticks > 0 {
                    s.flags |= state_flags::WATCHDOG_HALT;
                }
            }
        }
        s
    }

    /// Takes a command off the `command` channel (call it for every one received, in any
    /// order). The newest by sequence wins; one for a state not yet published (another
    /// session's), an older one or a duplicate is ignored and counted. A refused command
    /// (non-finite, unknown mode) is counted and replaces the newest: the controller's
    /// newest word is "something is wrong", so the robot halts.
    pub fn receive_command(&mut self, command: &CommandMsg) {
        if command.sequence > self.sequence {
            self.counters.foreign_commands += 1;
            return;
        }
        if self.newest.is_some_and(|n| command.sequence <= n.sequence) {
            self.counters.stale_commands += 1;
            return;
        }
        let valid = command.mode == command_mode::HALT || command.is_valid_velocity();
        if !valid {
            self.counters.rejected_commands += 1;
        }
        self.counters.commands += 1;
        self.newest = Some(*command);
        self.newest_valid = valid;
    }

    /// The newest command taken (valid or not).
    pub fn newest_command(&self) -> Option<&CommandMsg> {
        self.newest.as_ref()
    }

    /// Halts every module now (shut-down): the next state reports them standing.
    pub fn halt(&mut self) {
        self.applied = Applied::Halted(Halt::Shutdown);
    }

    /// Ends the tick of the newest state: applies the newest command (or halts) and moves on
    /// to the next state's sequence number.
    pub fn step(&mut self) {
        let seq = self.sequence;
        self.applied = match &self.newest {
            Some(c) if c.sequence + WATCHDOG_TICKS > seq => {
                if !self.newest_valid {
                    self.counters.refused_halts += 1;
                    Applied::Halted(Halt::Refused)
                } else if c.mode == command_mode::HALT {
                    self.counters.commanded_halts += 1;
                    Applied::Halted(Halt::Commanded)
                } else {
                    let mut v = c.joint_velocities;
                    for (v, j) in v.iter_mut().zip(self.arm.joints.iter()) {
                        *v = v.clamp(-j.max_velocity, j.max_velocity);
                    }
                    Applied::Velocity(v)
                }
            }
            _ => {
                self.counters.watchdog_halts += 1;
                Applied::Halted(Halt::Watchdog)
            }
        };
        self.counters.ticks += 1;
        self.sequence += 1;
    }

    /// What the motors did on the last tick.
    pub fn applied(&self) -> Applied {
        self.applied
    }

    /// Sequence number of the next state (the tick being stepped).
    pub fn sequence(&self) -> u64 {
        self.sequence
    }

    /// The counters so far.
    pub fn counters(&self) -> DriverCounters {
        self.counters
    }

    /// The tool point's linear velocity, base frame, m/s, that `joint_velocities` would give
    /// at the held pose (J·q̇, the upper three rows of the tool Jacobian).
    pub fn tool_velocity(&self, joint_velocities: &[f64; JOINTS]) -> [f64; 3] {
        let j = tool_jacobian(&self.arm, &self.arm.home);
        let mut v = [0.0; 3];
        for (r, vr) in v.iter_mut().enumerate() {
            for (c, q) in joint_velocities.iter().enumerate() {
                *vr += j[(r, c)] * q;
            }
        }
        v
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn robot() -> ConstantPoseRobot {
        ConstantPoseRobot::new(
            ArmDescription::powercube(),
            [5.0, 0.0, 0.0, 0.0, 0.0, 0.0],
            0.001,
            7,
        )
    }

    fn velocity(seq: u64, v: f64) -> CommandMsg {
        CommandMsg {
            sequence: seq,
            mode: command_mode::VELOCITY,
            joint_velocities: [v; JOINTS],
            ..CommandMsg::default()
        }
    }

    #[test]
    fn the_state_holds_the_home_pose_and_counts_time_from_the_sequence() {
        let mut r = robot();
        let arm = ArmDescription::powercube();
        let s = r.state(0, 99);
        assert_eq!(s.sequence, 0);
        assert_eq!(s.session, 7);
        assert_eq!(s.publish_ns, 99);
        assert_eq!(s.joint_positions, arm.home);
        assert_eq!(s.joint_velocities, [0.0; JOINTS]);
        let p = tool_pose(&arm, &arm.home).translation.vector;
        assert_eq!(s.tool_position, [p.x, p.y, p.z]);
        let q = s.tool_orientation;
        let norm = (q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]).sqrt();
        assert!((norm - 1.0).abs() < 1e-12);
        // Before any command: halted, but not a watchdog report (nothing was ever late).
        assert_eq!(s.flags, 0);
        assert_eq!(s.joint_status, [joint_status::HALTED; JOINTS]);
        for n in 1..=5 {
            r.step();
            let s = r.state(0, 0);
            assert_eq!(s.sequence, n);
            assert!((s.time - n as f64 * 0.001).abs() < 1e-15);
        }
    }

    #[test]
    fn the_sensor_frame_wrench_is_the_base_wrench_rotated_with_the_lever_added() {
        let arm = ArmDescription::powercube();
        let r = robot();
        let s = r.state(0, 0);
        // The home pose points the tool straight down: |f| is kept, and the force along
        // base +x appears along a horizontal sensor axis.
        let f = &s.wrench_sensor[..3];
        assert!(((f[0] * f[0] + f[1] * f[1] + f[2] * f[2]).sqrt() - 5.0).abs() < 1e-12);
        assert!(
            f[2].abs() < 0.05,
            "the flange z axis is near vertical at home: {f:?}"
        );
        // The lever from the measuring point to the tool point is tool_offset along the
        // sensor's z axis: τ = (0, 0, l) × f in the sensor frame, i.e. (−l·f_y, l·f_x, 0).
        let t = &s.wrench_sensor[3..];
        let l = arm.tool_offset;
        for (got, want) in t.iter().zip([-l * f[1], l * f[0], 0.0]) {
            assert!((got - want).abs() < 1e-12, "{t:?}");
        }
        // Counts against full scale.
        for ((counts, value), full_scale) in
            s.raw_counts.iter().zip(s.wrench_sensor).zip(FULL_SCALE)
        {
            assert_eq!(*counts, (value / full_scale * 16384.0).round() as i16);
        }
        assert_eq!(s.sensor_status, 0);
        // 300 N along z saturates axis 2 (full scale 200 N).
        let big = ConstantPoseRobot::new(arm, [0.0, 0.0, 300.0, 0.0, 0.0, 0.0], 0.001, 1);
        let s = big.state(0, 0);
        assert_eq!(s.sensor_status, 1 << 2);
        assert_eq!(s.raw_counts[2].unsigned_abs(), 16384);
    }

    #[test]
    fn the_newest_command_drives_the_motors_clamped_to_their_maximum() {
        let mut r = robot();
        r.receive_command(&velocity(0, 0.2));
        r.step();
        assert_eq!(r.applied(), Applied::Velocity([0.2; JOINTS]));
        r.receive_command(&velocity(1, 5.0));
        r.step();
        assert_eq!(r.applied(), Applied::Velocity([0.7; JOINTS]));
        let s = r.state(0, 0);
        assert_eq!(s.applied_commands, [0.7; JOINTS]);
        assert_eq!(s.joint_status, [0; JOINTS]);
        // An older command and a duplicate are ignored; one for an unpublished state too.
        r.receive_command(&velocity(0, 0.1));
        r.receive_command(&velocity(1, 0.1));
        r.receive_command(&velocity(9, 0.1));
        let c = r.counters();
        assert_eq!(
            (c.stale_commands, c.foreign_commands, c.commands),
            (2, 1, 2)
        );
        r.step();
        assert_eq!(r.applied(), Applied::Velocity([0.7; JOINTS]));
    }

    #[test]
    fn the_watchdog_halts_two_ticks_after_the_last_command() {
        let mut r = robot();
        r.receive_command(&velocity(0, 0.2));
        // The steps from states 0 and 1 run on command 0; the step from state 2 halts.
        for seq in 0..WATCHDOG_TICKS {
            r.step();
            assert!(matches!(r.applied(), Applied::Velocity(_)), "tick {seq}");
        }
        r.step();
        assert_eq!(r.applied(), Applied::Halted(Halt::Watchdog));
        let s = r.state(0, 0);
        assert_eq!(s.flags, state_flags::WATCHDOG_HALT);
        assert_eq!(s.applied_commands, [0.0; JOINTS]);
        assert_eq!(r.counters().watchdog_halts, 1);
        // A fresh command lifts the halt.
        r.receive_command(&velocity(r.sequence(), 0.1));
        r.step();
        assert_eq!(r.applied(), Applied::Velocity([0.1; JOINTS]));
        assert_eq!(r.state(0, 0).flags, 0);
    }

    #[test]
    fn non_finite_and_unknown_mode_commands_are_refused_counted_and_halt() {
        let mut r = robot();
        let mut bad = velocity(0, 0.1);
        bad.joint_velocities[3] = f64::NAN;
        r.receive_command(&bad);
        r.step();
        assert_eq!(r.applied(), Applied::Halted(Halt::Refused));
        let s = r.state(0, 0);
        assert_eq!(s.rejected_commands, 1);
        assert_eq!(
            s.joint_status,
            [joint_status::HALTED | joint_status::ERROR; JOINTS]
        );
        assert_eq!(s.applied_commands, [0.0; JOINTS]);
        let mut odd = velocity(1, 0.1);
        odd.mode = 7;
        r.receive_command(&odd);
        r.step();
        let mut inf = velocity(2, 0.1);
        inf.joint_velocities[0] = f64::INFINITY;
        r.receive_command(&inf);
        r.step();
        assert_eq!(r.state(0, 0).rejected_commands, 3);
        assert_eq!(r.counters().refused_halts, 3);
        // A halt command halts without an error; a good command runs again.
        r.receive_command(&CommandMsg {
            sequence: 3,
            mode: command_mode::HALT,
            ..CommandMsg::default()
        });
        r.step();
        assert_eq!(r.applied(), Applied::Halted(Halt::Commanded));
        assert_eq!(r.state(0, 0).joint_status, [joint_status::HALTED; JOINTS]);
        r.receive_command(&velocity(4, 0.1));
        r.step();
        assert_eq!(r.applied(), Applied::Velocity([0.1; JOINTS]));
        assert_eq!(r.state(0, 0).rejected_commands, 3);
    }

    #[test]
    fn the_tool_velocity_is_the_jacobian_times_the_joint_rates() {
        let r = robot();
        let arm = ArmDescription::powercube();
        // Finite differences of the forward kinematics along q̇.
        let qd = [0.1, -0.2, 0.05, 0.3, -0.1, 0.2];
        let h = 1e-6;
        let mut q = arm.home;
        for (q, d) in q.iter_mut().zip(qd.iter()) {
            *q += d * h;
        }
        let a = tool_pose(&arm, &arm.home).translation.vector;
        let b = tool_pose(&arm, &q).translation.vector;
        let v = r.tool_velocity(&qd);
        for (k, fd) in [(b.x - a.x) / h, (b.y - a.y) / h, (b.z - a.z) / h]
            .iter()
            .enumerate()
        {
            assert!((v[k] - fd).abs() < 1e-5, "{k}: {} vs {fd}", v[k]);
        }
    }
}
