//! The PowerCube arm: six velocity-commanded modules and a rapier3d multibody.
//!
//! Each joint is a [`PowerCubeModule`]: it takes a velocity command in rad/s, clamps it to
//! the module's maximum velocity, reaches it no faster than the maximum acceleration, stops
//! at its position limits and reports status bits ([`JointStatus`]). A halt command stops
//! every module at once (the PowerCube's halt engages the brake; the velocity drops to zero
//! in the same tick).
//!
//! The joint positions are integrated in `f64` by the modules; they are the truth. The
//! rapier3d multibody (f32, one kinematic revolute joint per DH link, bodies kept awake) is
//! driven to those positions every step and placed by rapier's own forward kinematics, so
//! the link and tool poses come from rapier and are checked against
//! [`shm_types::kinematics::tool_pose`] in a test. Rapier's velocity motors track loosely
//! and its joint impulses read wrong as forces, so neither is used: joints are kinematic, and
//! the sensed wrench is computed from the tool's equations of motion (see [`crate::jr3`]).
//!
//! DH link `i` as a rapier joint: the joint frame on the parent is the DH frame `i−1`
//! turned so that its x axis (rapier's revolute axis) is the DH z axis, with the θ offset
//! folded in; the frame on the child is the inverse of `Tz(d)·Tx(a)·Rx(α)` seen from the
//! same turned frame. Then rapier's `body_to_parent` equals `Rz(q + θ₀)·Tz(d)·Tx(a)·Rx(α)`.

use nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion, Vector3};
use rapier3d::dynamics::{
    GenericJointBuilder, JointAxesMask, MultibodyIndex, MultibodyJointSet, RigidBodyBuilder,
    RigidBodyHandle, RigidBodySet,
};
use rapier3d::math::{Pose, Rotation, Vector};
use rapier3d::parry::mass_properties::MassProperties;
use shm_types::arm::{ArmDescription, Joint, JOINTS};
use shm_types::messages::joint_status;

/// Status bits of one module, as a PowerCube reports them. The bit values are the loop's
/// contract, [`shm_types::messages::joint_status`] (the single definition).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct JointStatus(pub u32);

impl JointStatus {
    /// The module is halted: by a halt command (or a rejected command), or at a limit.
    pub const HALTED: u32 = joint_status::HALTED;
    /// The module is moving (|velocity| > 1e-9 rad/s).
    pub const MOTION: u32 = joint_status::MOTION;
    /// The module stands at (or was driven against) a position limit.
    pub const BEYOND_LIMIT: u32 = joint_status::BEYOND_LIMIT;
    /// The tick's command for this module was refused (not finite); it was halted instead.
    pub const ERROR: u32 = joint_status::ERROR;

    /// Whether all bits of `mask` are set.
    pub fn has(self, mask: u32) -> bool {
        self.0 & mask == mask
    }
}

/// What a module is told to do this tick.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ModuleCommand {
    /// Run at this velocity, rad/s (clamped to the module's limits).
    Velocity(f64),
    /// Stop now.
    Halt,
    /// The tick's command was refused upstream (unknown mode, not finite): stop now and
    /// report [`JointStatus::ERROR`].
    Refused,
}

/// One PowerCube rotary module, simulated.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PowerCubeModule {
    limits: Joint,
    position: f64,
    velocity: f64,
    /// The velocity the module was asked for after clamping to its maximum velocity.
    applied_command: f64,
    status: JointStatus,
}

impl PowerCubeModule {
    /// A module at rest at `position` (clamped into its limits).
    pub fn new(limits: Joint, position: f64) -> Self {
        let mut m = PowerCubeModule {
            limits,
            position: position.clamp(limits.min_position, limits.max_position),
            velocity: 0.0,
            applied_command: 0.0,
            status: JointStatus(0),
        };
        m.update_limit_bits(0.0);
        m
    }

    /// Advances the module by `dt` seconds under `command`. A command that is not finite is
    /// treated as a halt and flagged with [`JointStatus::ERROR`].
    pub fn step(&mut self, command: ModuleCommand, dt: f64) {
        let l = &self.limits;
        let mut bits = 0;
        let target = match command {
            ModuleCommand::Velocity(v) if v.is_finite() => {
                Some(v.clamp(-l.max_velocity, l.max_velocity))
            }
            ModuleCommand::Velocity(_) | ModuleCommand::Refused => {
                bits |= JointStatus::ERROR | JointStatus::HALTED;
                None
            }
            ModuleCommand::Halt => {
                bits |= JointStatus::HALTED;
                None
            }
        };
        match target {
            None => {
                self.velocity = 0.0;
                self.applied_command = 0.0;
            }
            Some(target) => {
                self.applied_command = target;
                let dv = (target - self.velocity)
                    .clamp(-l.max_acceleration * dt, l.max_acceleration * dt);
                self.velocity += dv;
            }
        }
        let next = self.position + self.velocity * dt;
        if next >= l.max_position && self.velocity >= 0.0 {
            self.position = l.max_position;
            self.velocity = 0.0;
        } else if next <= l.min_position && self.velocity <= 0.0 {
            self.position = l.min_position;
            self.velocity = 0.0;
        } else {
            self.position = next;
        }
        self.status = JointStatus(bits);
        self.update_limit_bits(self.applied_command);
    }

    /// At a limit and not commanded out of it: halted, beyond limit.
    fn update_limit_bits(&mut self, command: f64) {
        let l = &self.limits;
        let at_max = self.position >= l.max_position && command >= 0.0;
        let at_min = self.position <= l.min_position && command <= 0.0;
        if at_max || at_min {
            self.status.0 |= JointStatus::HALTED | JointStatus::BEYOND_LIMIT;
        }
        if self.velocity.abs() > 1e-9 {
            self.status.0 |= JointStatus::MOTION;
        }
    }

    /// Position, rad.
    pub fn position(&self) -> f64 {
        self.position
    }
    /// Velocity, rad/s.
    pub fn velocity(&self) -> f64 {
        self.velocity
    }
    /// The commanded velocity after clamping, rad/s (0 when halted).
    pub fn applied_command(&self) -> f64 {
        self.applied_command
    }
    /// Status bits.
    pub fn status(&self) -> JointStatus {
        self.status
    }
}

/// What was wrong with an arm.
#[derive(Debug, thiserror::Error)]
pub enum ArmError {
    /// The description failed its own validation.
    #[error("invalid arm description: {0}")]
    Description(String),
    /// A start position is not finite.
    #[error("start position of joint {joint} is not finite")]
    StartPosition {
        /// 1-based joint number.
        joint: usize,
    },
    /// Rapier refused to build the multibody.
    #[error("rapier refused the multibody joint of link {0}")]
    Multibody(usize),
}

/// The simulated arm: six modules and the multibody that carries the links' poses.
pub struct Arm {
    description: ArmDescription,
    modules: [PowerCubeModule; JOINTS],
    bodies: RigidBodySet,
    multibodies: MultibodyJointSet,
    multibody: MultibodyIndex,
    links: [RigidBodyHandle; JOINTS],
    /// Scratch for the displacement handed to rapier (preallocated: no allocation per step).
    displacement: [f32; JOINTS],
}

impl std::fmt::Debug for Arm {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Arm")
            .field("modules", &self.modules)
            .finish_non_exhaustive()
    }
}

fn to_f32_pose(p: &Isometry3<f64>) -> Pose {
    let t = p.translation.vector;
    let q = p.rotation.quaternion();
    Pose::from_parts(
        Vector::new(t.x as f32, t.y as f32, t.z as f32),
        Rotation::from_xyzw(q.i as f32, q.j as f32, q.k as f32, q.w as f32).normalize(),
    )
}

fn to_f64_pose(p: &Pose) -> Isometry3<f64> {
    let t = p.translation;
    let r = p.rotation;
    Isometry3::from_parts(
        Translation3::new(t.x as f64, t.y as f64, t.z as f64),
        UnitQuaternion::from_quaternion(Quaternion::new(
            r.w as f64, r.x as f64, r.y as f64, r.z as f64,
        )),
    )
}

impl Arm {
    /// Builds the arm of `description` standing still at joint positions `start`.
    pub fn new(description: &ArmDescription, start: [f64; JOINTS]) -> Result<Arm, ArmError> {
        description
            .validate()
            .map_err(|e| ArmError::Description(e.to_string()))?;
        if let Some(j) = start.iter().position(|q| !q.is_finite()) {
            return Err(ArmError::StartPosition { joint: j + 1 });
        }
        let mut bodies = RigidBodySet::new();
        let mut multibodies = MultibodyJointSet::new();
        let base = bodies.insert(RigidBodyBuilder::fixed().can_sleep(false));
        let mut parent = base;
        let mut links = [base; JOINTS];
        let x_to_z =
            UnitQuaternion::from_axis_angle(&Vector3::y_axis(), -std::f64::consts::FRAC_PI_2);
        for (i, joint) in description.joints.iter().enumerate() {
            // Link masses sit at the link frames' origins; the inertia is nominal (the arm is
            // driven kinematically, so its dynamics never enter the motion).
            let mass = joint.link_mass as f32;
            let body = bodies.insert(
                RigidBodyBuilder::dynamic()
                    .can_sleep(false)
                    .additional_mass_properties(MassProperties::new(
                        Vector::ZERO,
                        mass,
                        Vector::splat(0.01 * mass),
                    )),
            );
            let frame1 = Isometry3::from_parts(
                Translation3::identity(),
                UnitQuaternion::from_axis_angle(&Vector3::z_axis(), joint.theta_offset) * x_to_z,
            );
            let fixed = Isometry3::from_parts(
                Translation3::new(joint.a, 0.0, joint.d),
                UnitQuaternion::from_axis_angle(&Vector3::x_axis(), joint.alpha),
            );
            let frame2 = (Isometry3::from_parts(Translation3::identity(), x_to_z.inverse())
                * fixed)
                .inverse();
            let data = GenericJointBuilder::new(JointAxesMask::LOCKED_REVOLUTE_AXES)
                .local_frame1(to_f32_pose(&frame1))
                .local_frame2(to_f32_pose(&frame2))
                .build();
            multibodies
                .insert_kinematic(parent, body, data, true)
                .ok_or(ArmError::Multibody(i + 1))?;
            links[i] = body;
            parent = body;
        }
        let multibody = multibodies
            .rigid_body_link(links[0])
            .ok_or(ArmError::Multibody(1))?
            .multibody;
        let modules =
            std::array::from_fn(|i| PowerCubeModule::new(description.joints[i], start[i]));
        let mut arm = Arm {
            description: *description,
            modules,
            bodies,
            multibodies,
            multibody,
            links,
            displacement: [0.0; JOINTS],
        };
        arm.sync_multibody();
        Ok(arm)
    }

    /// Advances every module by `dt` under its command, then places the multibody.
    /// Allocation-free.
    pub fn step(&mut self, commands: &[ModuleCommand; JOINTS], dt: f64) {
        for (m, c) in self.modules.iter_mut().zip(commands) {
            m.step(*c, dt);
        }
        self.sync_multibody();
    }

    /// Drives rapier's joint coordinates to the modules' positions and runs its forward
    /// kinematics. The displacement is taken against rapier's own (f32) coordinates, so
    /// rounding never accumulates.
    fn sync_multibody(&mut self) {
        let Some(mb) = self.multibodies.get_multibody_mut(self.multibody) else {
            return;
        };
        if mb.ndofs() != JOINTS {
            // A new multibody counts a free root until its first forward kinematics notices
            // that the base is fixed.
            mb.forward_kinematics(&self.bodies, true);
        }
        for (i, link) in mb.links().skip(1).enumerate().take(JOINTS) {
            let have = link.joint().coords()[3];
            self.displacement[i] = (self.modules[i].position() - have as f64) as f32;
        }
        mb.apply_displacements(&self.displacement);
        // Velocities too, so that rapier's bodies carry the true link velocities.
        for (i, v) in mb
            .generalized_velocity_mut()
            .iter_mut()
            .enumerate()
            .take(JOINTS)
        {
            *v = self.modules[i].velocity() as f32;
        }
        mb.forward_kinematics(&self.bodies, false);
        mb.update_rigid_bodies(&mut self.bodies, false);
    }

    /// The modules.
    pub fn modules(&self) -> &[PowerCubeModule; JOINTS] {
        &self.modules
    }

    /// Joint positions, rad.
    pub fn positions(&self) -> [f64; JOINTS] {
        std::array::from_fn(|i| self.modules[i].position())
    }

    /// Joint velocities, rad/s.
    pub fn velocities(&self) -> [f64; JOINTS] {
        std::array::from_fn(|i| self.modules[i].velocity())
    }

    /// The description the arm was built from.
    pub fn description(&self) -> &ArmDescription {
        &self.description
    }

    /// Pose of link `i + 1`'s frame (DH frame `i + 1`) as rapier places it, base frame.
    pub fn link_pose(&self, i: usize) -> Isometry3<f64> {
        to_f64_pose(self.bodies[self.links[i.min(JOINTS - 1)]].position())
    }

    /// Pose of the sensor frame (the flange frame at the sensor's measuring point).
    pub fn sensor_pose(&self) -> Isometry3<f64> {
        self.link_pose(JOINTS - 1) * Translation3::new(0.0, 0.0, self.description.sensor_offset)
    }

    /// The geometric Jacobian at the tool point for the current joint positions, base
    /// frame (rows: linear then angular velocity), from [`shm_types::kinematics`] — the same
    /// the controller uses.
    pub fn tool_jacobian(&self) -> nalgebra::Matrix6<f64> {
        shm_types::kinematics::tool_jacobian(&self.description, &self.positions())
    }

    /// Pose of the tool point (orientation of the flange), base frame.
    pub fn tool_pose(&self) -> Isometry3<f64> {
        self.link_pose(JOINTS - 1)
            * Translation3::new(
                0.0,
                0.0,
                self.description.sensor_offset + self.description.tool_offset,
            )
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use shm_types::kinematics;

    #[test]
    fn rapier_tool_pose_equals_the_dh_forward_kinematics() {
        let desc = ArmDescription::powercube();
        let mut arm = Arm::new(&desc, desc.home).unwrap();
        let mut commands = [ModuleCommand::Velocity(0.0); JOINTS];
        for (k, c) in commands.iter_mut().enumerate() {
            *c = ModuleCommand::Velocity(0.3 * if k % 2 == 0 { 1.0 } else { -1.0 });
        }
        for tick in 0..1500 {
            arm.step(&commands, 0.001);
            if tick % 100 == 0 {
                let q = arm.positions();
                let want = kinematics::tool_pose(&desc, &q);
                let got = arm.tool_pose();
                let dp = (want.translation.vector - got.translation.vector).norm();
                let dr = want.rotation.angle_to(&got.rotation);
                assert!(dp < 5e-5, "tick {tick}: {dp} m");
                assert!(dr < 1e-4, "tick {tick}: {dr} rad");
                let frames = kinematics::link_frames(&desc, &q);
                for (i, f) in frames.iter().enumerate() {
                    let d = (f.translation.vector - arm.link_pose(i).translation.vector).norm();
                    assert!(d < 5e-5, "link {i}: {d}");
                }
            }
        }
        assert!(arm.positions()[0] > desc.home[0] + 0.4, "the arm moved");
        // The Jacobian maps the joint rates to the tool point's velocity rapier shows.
        let before = arm.tool_pose().translation.vector;
        let qd = arm.velocities();
        let jac = arm.tool_jacobian();
        arm.step(&commands, 0.001);
        let moved = (arm.tool_pose().translation.vector - before) / 0.001;
        let predicted = jac.fixed_view::<3, 6>(0, 0) * nalgebra::Vector6::from(qd);
        assert!(
            (moved - predicted).norm() < 0.01 * predicted.norm() + 1e-3,
            "{moved} vs {predicted}"
        );
    }

    #[test]
    fn modules_respect_velocity_and_acceleration_limits() {
        let joint = ArmDescription::powercube().joints[1];
        let mut m = PowerCubeModule::new(joint, 0.0);
        let dt = 0.001;
        let mut last = 0.0;
        for _ in 0..1000 {
            m.step(ModuleCommand::Velocity(5.0), dt);
            assert!(m.velocity() - last <= joint.max_acceleration * dt + 1e-12);
            last = m.velocity();
        }
        assert!((m.velocity() - joint.max_velocity).abs() < 1e-12);
        assert_eq!(m.applied_command(), joint.max_velocity);
        assert!(m.status().has(JointStatus::MOTION));
        m.step(ModuleCommand::Halt, dt);
        assert_eq!(m.velocity(), 0.0);
        assert!(m.status().has(JointStatus::HALTED));
        m.step(ModuleCommand::Velocity(f64::NAN), dt);
        assert_eq!(m.velocity(), 0.0);
        assert!(m.status().has(JointStatus::ERROR | JointStatus::HALTED));
    }

    #[test]
    fn modules_halt_at_their_limits_and_may_back_out() {
        let joint = ArmDescription::powercube().joints[2];
        let mut m = PowerCubeModule::new(joint, joint.max_position - 0.01);
        for _ in 0..500 {
            m.step(ModuleCommand::Velocity(0.7), 0.001);
        }
        assert_eq!(m.position(), joint.max_position);
        assert_eq!(m.velocity(), 0.0);
        assert!(m
            .status()
            .has(JointStatus::HALTED | JointStatus::BEYOND_LIMIT));
        for _ in 0..100 {
            m.step(ModuleCommand::Velocity(-0.5), 0.001);
        }
        assert!(m.position() < joint.max_position);
        assert!(!m.status().has(JointStatus::HALTED));
        assert!(!m.status().has(JointStatus::BEYOND_LIMIT));
    }

    #[test]
    fn bad_start_is_refused() {
        let desc = ArmDescription::powercube();
        let mut q = desc.home;
        q[3] = f64::INFINITY;
        assert!(matches!(
            Arm::new(&desc, q),
            Err(ArmError::StartPosition { joint: 4 })
        ));
    }
}
