//! The per-tick controller: state in, joint velocity command out, on preallocated memory.

use crate::admittance::{limit_speed, WrenchFilter};
use crate::config::{ConfigError, ControllerConfig, RateError};
use crate::fixture::{Fixture, FixtureGeometry, FixtureOutput};
use crate::ik::{self, IkSolution};
use crate::intent::Intent;
use crate::keep_out::{Clearance, KeepOut};
use crate::safety::{reason, RejectionCounters};
use nalgebra::{Vector3, Vector6};
use shm_types::arm::{ArmDescription, JOINTS};
use shm_types::kinematics;
use shm_types::task::{TaskDescription, MAX_TASK_STATES};

pub use shm_types::command::{CommandMode, JointCommand};

/// What the controller reads on each tick: the plant's state and the newest intent.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ControllerInput {
    /// Sequence number of the plant state (must increase from tick to tick).
    pub sequence: u64,
    /// Monotonic time of the state, s.
    pub time: f64,
    /// Joint positions, rad.
    pub joint_positions: [f64; JOINTS],
    /// Joint velocities, rad/s.
    pub joint_velocities: [f64; JOINTS],
    /// Joint status bits ([`crate::joint_status`]).
    pub joint_status: [u32; JOINTS],
    /// The operator's wrench at the tool point in the base frame: force (N) then torque (N·m).
    pub wrench: [f64; 6],
    /// The sensor reports saturation on an axis.
    pub wrench_saturated: bool,
    /// Age of the sensor sample when the state was published, s.
    pub sensor_age: f64,
    /// The emergency stop is pressed.
    pub emergency_stop: bool,
    /// The newest intent received, if any.
    pub intent: Option<Intent>,
}

impl ControllerInput {
    /// A state at rest at joint positions `q`, time `time`, sequence `sequence`: no wrench,
    /// fresh sensor, all joints fine, no intent.
    pub fn at_rest(sequence: u64, time: f64, q: [f64; JOINTS]) -> Self {
        ControllerInput {
            sequence,
            time,
            joint_positions: q,
            joint_velocities: [0.0; JOINTS],
            joint_status: [0; JOINTS],
            wrench: [0.0; 6],
            wrench_saturated: false,
            sensor_age: 0.0,
            emergency_stop: false,
            intent: None,
        }
    }
}

/// What happened inside the last accepted tick (for logs and plots; not needed to control).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TickReport {
    /// Tool point, m, base frame.
    pub tool_position: Vector3<f64>,
    /// The filtered, dead-banded force, N.
    pub force: Vector3<f64>,
    /// The commanded tool twist (v m/s, ω rad/s) after speed limits and keep-out.
    pub twist: Vector6<f64>,
    /// The fixture's part.
    pub fixture: FixtureOutput,
    /// Clearance to the obstacle, if the task has one.
    pub clearance: Option<Clearance>,
    /// The joint-velocity solve.
    pub ik: Option<IkSolution>,
    /// Age of the newest valid intent at this tick, s (infinite if none).
    pub intent_age: f64,
    /// The factor (≤ 1) applied to q̇ so that the realised approach to the obstacle stays
    /// within the keep-out's bound.
    pub keep_out_scale: f64,
}

impl Default for TickReport {
    fn default() -> Self {
        TickReport {
            tool_position: Vector3::zeros(),
            force: Vector3::zeros(),
            twist: Vector6::zeros(),
            fixture: FixtureOutput::default(),
            clearance: None,
            ik: None,
            intent_age: f64::INFINITY,
            keep_out_scale: 1.0,
        }
    }
}

/// Why a [`Controller`] could not be built.
#[derive(Debug, thiserror::Error)]
pub enum ControllerCreateError {
    /// A parameter is out of range.
    #[error(transparent)]
    Config(#[from] ConfigError),
    /// The arm description is inconsistent.
    #[error("arm description: {0}")]
    Arm(String),
    /// The task has more states than the intent can carry.
    #[error("the task has {0} states; at most {MAX_TASK_STATES} fit the intent")]
    TooManyStates(usize),
}

/// The admittance controller with its fixture, keep-out, IK and safety, for one arm and task.
#[derive(Debug, Clone)]
pub struct Controller {
    /// The parameters as given (fade ages before [`Controller::set_period`]).
    configured: ControllerConfig,
    /// The parameters as they act at the current tick period.
    config: ControllerConfig,
    arm: ArmDescription,
    state_count: usize,
    filter: WrenchFilter,
    fixture: Fixture,
    keep_out: Option<KeepOut>,
    intent: Option<Intent>,
    last_sequence: Option<u64>,
    last_time: Option<f64>,
    command: JointCommand,
    report: TickReport,
    counters: RejectionCounters,
}

impl Controller {
    /// Builds the controller: validates the parameters and lays down the task's fixture
    /// geometry (the trained path, one primitive per task state). All memory the ticks
    /// use is allocated here.
    pub fn new(
        config: ControllerConfig,
        arm: ArmDescription,
        task: &TaskDescription,
    ) -> Result<Self, ControllerCreateError> {
        config.validate()?;
        arm.validate()
            .map_err(|e| ControllerCreateError::Arm(e.to_string()))?;
        if task.states.len() > MAX_TASK_STATES {
            return Err(ControllerCreateError::TooManyStates(task.states.len()));
        }
        let geometry = FixtureGeometry::new(&task.trained_path(), config.fixture.polyline_step);
        Ok(Controller {
            configured: config,
            config,
            arm,
            state_count: task.states.len(),
            filter: WrenchFilter::default(),
            fixture: Fixture::new(config.fixture, geometry),
            keep_out: task.obstacle.map(|o| KeepOut::new(config.keep_out, &o)),
            intent: None,
            last_sequence: None,
            last_time: None,
            command: JointCommand {
                sequence: 0,
                time: 0.0,
                mode: CommandMode::Halt,
                joint_velocities: [0.0; JOINTS],
                reasons: 0,
                fixture_weight: 0.0,
            },
            report: TickReport::default(),
            counters: RejectionCounters::default(),
        })
    }

    /// The parameters as they act at the current tick period (the fade ages resolved by
    /// [`Controller::set_period`]; as given before it is called).
    pub fn config(&self) -> &ControllerConfig {
        &self.config
    }

    /// The intent the controller holds (the newest valid one it was given), if any.
    pub fn intent(&self) -> Option<&Intent> {
        self.intent.as_ref()
    }

    /// The task's number of states (what a valid intent must have).
    pub fn state_count(&self) -> usize {
        self.state_count
    }

    /// The arm it controls.
    pub fn arm(&self) -> &ArmDescription {
        &self.arm
    }

    /// The last command.
    pub fn command(&self) -> &JointCommand {
        &self.command
    }

    /// Diagnostics of the last accepted tick.
    pub fn report(&self) -> &TickReport {
        &self.report
    }

    /// Ticks and rejections so far.
    pub fn counters(&self) -> &RejectionCounters {
        &self.counters
    }

    /// The fixture (its geometry and switching state).
    pub fn fixture(&self) -> &Fixture {
        &self.fixture
    }

    /// Sets the loop's tick period (s), which the plant's states carry: the fixture's
    /// intent-age fade resolves to it ([`ControllerConfig::at_period`]) and it is the dt of
    /// a session's first tick. On an error nothing changes. Allocation-free; the process
    /// calls it for each plant session, before the session's first tick.
    pub fn set_period(&mut self, period: f64) -> Result<(), RateError> {
        let resolved = self.configured.at_period(period)?;
        self.config = resolved;
        self.fixture.set_config(resolved.fixture);
        Ok(())
    }

    /// Starts over with a new plant session (for instance a restarted plant whose sequence
    /// numbers begin again): forgets the last sequence number and time, the wrench filter,
    /// the tracked sub-task and the intent. The counters are kept. Not for the tick path of
    /// a running session: an out-of-order state there is rejected, not a restart.
    pub fn reset(&mut self) {
        self.last_sequence = None;
        self.last_time = None;
        self.filter.reset();
        self.fixture.reset();
        self.intent = None;
        self.report = TickReport::default();
    }

    /// Answers one plant state. Timing role: this is the whole per-tick path; it allocates
    /// nothing, locks nothing and logs nothing, and its work is bounded (two 6×6 SVDs at
    /// most, a fixed-window search on the fixture's polyline).
    ///
    /// Any failed safety check gives a zero-velocity `Halt` with the reasons set (and
    /// counted); otherwise a `Velocity` command. The command is always finite.
    pub fn tick(&mut self, input: &ControllerInput) -> &JointCommand {
        self.take_intent(input.intent.as_ref());
        let mut reasons = self.check(input);
        let dt = match self.last_time {
            Some(t) if reasons & reason::OUT_OF_ORDER == 0 => input.time - t,
            _ => self.config.nominal_period,
        };
        if reasons & reason::OUT_OF_ORDER == 0 {
            self.last_sequence = Some(input.sequence);
            self.last_time = Some(input.time);
        }
        let mut joint_velocities = [0.0; JOINTS];
        if reasons == 0 {
            match self.control(input, dt) {
                Some(qdot) if qdot.iter().all(|v| v.is_finite()) => {
                    joint_velocities.copy_from_slice(qdot.as_slice());
                }
                _ => reasons |= reason::NONFINITE_COMMAND,
            }
        }
        if reasons != 0 {
            joint_velocities = [0.0; JOINTS];
            // A push that was interrupted restarts from zero rather than from a stale filter.
            self.filter.reset();
        }
        self.counters.count(reasons);
        self.command = JointCommand {
            sequence: input.sequence,
            time: input.time,
            mode: if reasons == 0 {
                CommandMode::Velocity
            } else {
                CommandMode::Halt
            },
            joint_velocities,
            reasons,
            fixture_weight: if reasons == 0 {
                self.report.fixture.weight
            } else {
                0.0
            },
        };
        &self.command
    }

    /// Keeps the newest valid intent; counts a malformed one and keeps the previous.
    fn take_intent(&mut self, intent: Option<&Intent>) {
        if let Some(intent) = intent {
            if intent.is_valid_for(self.state_count) {
                self.intent = Some(*intent);
            } else {
                self.counters.rejected_intents += 1;
            }
        }
    }

    /// The safety checks of one state.
    fn check(&self, input: &ControllerInput) -> u32 {
        let s = &self.config.safety;
        let mut reasons = 0;
        let in_order = self.last_sequence.is_none_or(|last| input.sequence > last)
            && input.time.is_finite()
            && self.last_time.is_none_or(|last| input.time >= last);
        if !in_order {
            reasons |= reason::OUT_OF_ORDER;
        }
        if !input.wrench.iter().all(|v| v.is_finite()) {
            reasons |= reason::NONFINITE_WRENCH;
        } else {
            let w = &input.wrench;
            let force = Vector3::new(w[0], w[1], w[2]).norm();
            let torque = Vector3::new(w[3], w[4], w[5]).norm();
            if input.wrench_saturated || force > s.max_force || torque > s.max_torque {
                reasons |= reason::SATURATED_WRENCH;
            }
        }
        if !(input.sensor_age.is_finite() && input.sensor_age <= s.max_sensor_age) {
            reasons |= reason::STALE_SENSOR;
        }
        if input
            .joint_status
            .iter()
            .any(|status| status & s.halted_status_mask != 0)
        {
            reasons |= reason::JOINT_HALTED;
        }
        if input.emergency_stop {
            reasons |= reason::EMERGENCY_STOP;
        }
        if !input
            .joint_positions
            .iter()
            .chain(input.joint_velocities.iter())
            .all(|v| v.is_finite())
        {
            reasons |= reason::NONFINITE_JOINT_STATE;
        }
        reasons
    }

    /// The control law of an accepted state; `None` if the IK could not be solved.
    fn control(&mut self, input: &ControllerInput, dt: f64) -> Option<Vector6<f64>> {
        let q = &input.joint_positions;
        let a = &self.config.admittance;
        let tool = kinematics::tool_pose(&self.arm, q).translation.vector;
        let jacobian = kinematics::tool_jacobian(&self.arm, q);
        let w = &input.wrench;
        let (force, torque) = self.filter.update(
            a,
            Vector3::new(w[0], w[1], w[2]),
            Vector3::new(w[3], w[4], w[5]),
            dt,
        );

        let intent_age = self
            .intent
            .map_or(f64::INFINITY, |i| (input.time - i.time).max(0.0));
        let fixture = self.fixture.update(
            &tool,
            &force,
            a.translational_compliance,
            self.intent.as_ref().map(|i| (i, intent_age)),
            dt,
        );

        let mut linear = limit_speed(fixture.velocity, a.max_linear_speed);
        let angular = limit_speed(torque * a.rotational_compliance, a.max_angular_speed);
        let mut clearance = None;
        if let Some(keep_out) = &self.keep_out {
            let (limited, c) = keep_out.limit(&tool, &linear);
            linear = limited;
            clearance = Some(c);
        }
        let twist = Vector6::new(
            linear.x, linear.y, linear.z, angular.x, angular.y, angular.z,
        );
        let solution = ik::solve(&self.arm, &self.config.ik, q, &jacobian, &twist).ok()?;
        let mut qdot = solution.joint_velocities;

        // The keep-out's bound again, on the twist q̇ really produces: damping and joint
        // weights make J·q̇ differ from the twist asked for.
        let mut keep_out_scale = 1.0;
        if let Some(c) = clearance {
            let realised = (jacobian * qdot).fixed_rows::<3>(0).into_owned();
            let approach = realised.dot(&c.towards);
            let bound = c.allowed_fraction * a.max_linear_speed;
            if approach > bound {
                keep_out_scale = bound / approach;
                qdot *= keep_out_scale;
            }
        }

        self.report = TickReport {
            tool_position: tool,
            force,
            twist,
            fixture,
            clearance,
            ik: Some(solution),
            intent_age,
            keep_out_scale,
        };
        Some(qdot)
    }
}
