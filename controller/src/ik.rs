//! Joint velocities from a tool twist: damped least squares with joint-limit damping.
//!
//! ```text
//! q̇ = A⁺_λ ẋ = Σ_i σ_i/(σ_i² + λ²) · v_i u_iᵀ ẋ          (J = U Σ Vᵀ)
//! λ² = λ_max² · (1 − (σ_min/σ_0)²)   when σ_min < σ_0, else 0
//! ```
//!
//! J is the tool-point Jacobian in the base frame (`shm_types::kinematics::tool_jacobian`),
//! ẋ = (v, ω). Away from singularities λ = 0 and the 6×6 solve is exact, so the tool follows
//! the twist; as the smallest singular value σ_min falls below σ_0 the damping grows
//! smoothly to λ_max (Nakamura–Hanafusa / Maciejewski), trading accuracy for bounded joint
//! speeds.
//!
//! **Joint limits.** The arm has six joints for a six-dimensional twist: there is no null
//! space to move in, so avoiding a limit must cost some twist accuracy. A joint heading
//! towards a limit closer than `joint_limit_margin` (direction from the first solve) gets
//! its own damping μ² = μ₀²·((margin/d)² − 1), and the regularised normal equations
//! (JᵀJ + λ²I + diag μ²) q̇ = Jᵀẋ are solved (Cholesky): that joint moves less, the others
//! take over as far as they can. In the final scaling its approach speed is also capped at
//! d / `joint_limit_horizon`, so it never reaches the limit (where a PowerCube halts).
//!
//! **Velocity limits:** the whole q̇ is scaled by one factor so that no joint exceeds
//! `velocity_fraction` of its maximum: the direction of the motion is kept.
//!
//! The SVD is nalgebra's on a fixed-size `Matrix6` (stack storage, no allocation) with a
//! bounded iteration count, so a pathological matrix cannot hang the tick.

use crate::config::IkConfig;
use nalgebra::{Matrix6, Vector6};
use shm_types::arm::{ArmDescription, JOINTS};

/// What the solve produced.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IkSolution {
    /// Joint velocities, rad/s.
    pub joint_velocities: Vector6<f64>,
    /// Smallest singular value of the (weighted) Jacobian.
    pub sigma_min: f64,
    /// The damping λ used.
    pub damping: f64,
    /// The uniform factor (≤ 1) applied to respect the joint velocity limits.
    pub velocity_scale: f64,
    /// Whether a joint-limit weight was active.
    pub limit_weighted: bool,
}

/// Why no joint velocities came out.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum IkError {
    /// The SVD did not converge within its iteration bound (a non-finite Jacobian).
    #[error("the SVD of the Jacobian did not converge")]
    NoConvergence,
}

/// One damped least-squares solve: q̇, σ_min, λ.
fn damped_solve(
    jacobian: &Matrix6<f64>,
    twist: &Vector6<f64>,
    config: &IkConfig,
) -> Result<(Vector6<f64>, f64, f64), IkError> {
    let a = *jacobian;
    let svd = nalgebra::SVD::try_new_unordered(a, true, true, 1e-14, 200)
        .ok_or(IkError::NoConvergence)?;
    let (u, v_t) = match (svd.u, svd.v_t) {
        (Some(u), Some(v_t)) => (u, v_t),
        _ => return Err(IkError::NoConvergence),
    };
    let sigma_min = svd.singular_values.min();
    let ratio = sigma_min / config.singular_threshold;
    let damping_sq = if ratio < 1.0 {
        config.max_damping * config.max_damping * (1.0 - ratio * ratio)
    } else {
        0.0
    };
    let projected = u.transpose() * twist;
    let mut scaled = Vector6::zeros();
    for i in 0..JOINTS {
        let s = svd.singular_values[i];
        let denominator = s * s + damping_sq;
        if denominator > 1e-300 {
            scaled[i] = projected[i] * s / denominator;
        }
    }
    let qdot = v_t.transpose() * scaled;
    Ok((qdot, sigma_min, damping_sq.sqrt()))
}

/// Joint velocities for `twist` (v in m/s, ω in rad/s) at joint positions `q`.
pub fn solve(
    arm: &ArmDescription,
    config: &IkConfig,
    q: &[f64; JOINTS],
    jacobian: &Matrix6<f64>,
    twist: &Vector6<f64>,
) -> Result<IkSolution, IkError> {
    let (mut qdot, sigma_min, damping) = damped_solve(jacobian, twist, config)?;

    // Joints heading into a nearby limit get their own damping μ_i², then solve the
    // regularised normal equations (JᵀJ + λ²I + diag μ²) q̇ = Jᵀẋ.
    let margin = config.joint_limit_margin;
    let mut joint_damping = Vector6::zeros();
    let mut limit_weighted = false;
    for (i, joint) in arm.joints.iter().enumerate() {
        let distance = limit_distance(joint, q[i], qdot[i]);
        if distance < margin {
            let ratio = margin / distance.max(1e-6 * margin);
            joint_damping[i] = config.joint_limit_damping.powi(2) * (ratio * ratio - 1.0);
            limit_weighted = true;
        }
    }
    if limit_weighted {
        let normal = jacobian.transpose() * jacobian
            + Matrix6::from_diagonal(&(joint_damping.add_scalar(damping * damping)));
        // SPD whenever μ_i² > 0 or λ > 0 covers the weak directions; if not (a singular
        // Jacobian with no damping), the unweighted solution stands.
        if let Some(cholesky) = normal.cholesky() {
            qdot = cholesky.solve(&(jacobian.transpose() * twist));
        }
    }

    // One factor for all joints: the velocity limits, and the approach to a limit slowed
    // so that it would take `joint_limit_horizon` to reach it (an exponential approach
    // that a discrete step shorter than the horizon never crosses).
    let mut velocity_scale: f64 = 1.0;
    for (i, joint) in arm.joints.iter().enumerate() {
        let speed = qdot[i].abs();
        let mut allowed = config.velocity_fraction * joint.max_velocity;
        let distance = limit_distance(joint, q[i], qdot[i]);
        if distance < margin {
            allowed = allowed.min(distance.max(0.0) / config.joint_limit_horizon);
        }
        if speed > allowed {
            velocity_scale = velocity_scale.min(allowed / speed);
        }
    }
    Ok(IkSolution {
        joint_velocities: qdot * velocity_scale,
        sigma_min,
        damping,
        velocity_scale,
        limit_weighted,
    })
}

/// Distance from `q` to the limit that the velocity `qdot` heads for, rad.
fn limit_distance(joint: &shm_types::arm::Joint, q: f64, qdot: f64) -> f64 {
    if qdot > 0.0 {
        joint.max_position - q
    } else {
        q - joint.min_position
    }
}
