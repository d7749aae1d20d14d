//! Joint velocities from a tool twist: weighted damped least squares.
//!
//! ```text
//! q̇ = W^{-1/2} · A⁺_λ · ẋ,   A = J W^{-1/2},   A⁺_λ = Σ_i σ_i/(σ_i² + λ²) · v_i u_iᵀ
//! λ² = λ_max² · (1 − (σ_min/σ_0)²)   when σ_min < σ_0, else 0
//! ```
//!
//! J is the tool-point Jacobian in the base frame (`shm_types::kinematics::tool_jacobian`),
//! ẋ = (v, ω). Away from singularities λ = 0 and the 6×6 solve is exact, so the tool follows
//! the twist; as the smallest singular value σ_min of the weighted Jacobian falls below
//! σ_0 the damping grows smoothly to λ_max (Nakamura–Hanafusa / Maciejewski), trading
//! accuracy for bounded joint speeds.
//!
//! **Joint limits** (a square Jacobian has no null space, so they are a weighting): a first
//! unweighted solve tells the direction each joint would move; a joint heading towards a
//! limit closer than `joint_limit_margin` gets the weight w = (margin/distance)², so the
//! solution moves it less (it slows in proportion to the square of the remaining
//! distance and never reaches the limit) and the other joints take over.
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

/// One damped least-squares solve with the weights `inv_sqrt_w` (diagonal of W^{-1/2}).
fn damped_solve(
    jacobian: &Matrix6<f64>,
    inv_sqrt_w: &Vector6<f64>,
    twist: &Vector6<f64>,
    config: &IkConfig,
) -> Result<(Vector6<f64>, f64, f64), IkError> {
    let a = jacobian * Matrix6::from_diagonal(inv_sqrt_w);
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
    let qdot = (v_t.transpose() * scaled).component_mul(inv_sqrt_w);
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
    let unweighted = Vector6::repeat(1.0);
    let (mut qdot, mut sigma_min, mut damping) = damped_solve(jacobian, &unweighted, twist, config)?;

    // Weight the joints heading into a nearby limit, then solve again.
    let mut inv_sqrt_w = unweighted;
    let mut limit_weighted = false;
    for (i, joint) in arm.joints.iter().enumerate() {
        let distance = if qdot[i] > 0.0 {
            joint.max_position - q[i]
        } else {
            q[i] - joint.min_position
        };
        let margin = config.joint_limit_margin;
        if distance < margin {
            // √w = margin / distance; the floor keeps the weight finite at the limit.
            inv_sqrt_w[i] = distance.max(1e-6 * margin) / margin;
            limit_weighted = true;
        }
    }
    if limit_weighted {
        (qdot, sigma_min, damping) = damped_solve(jacobian, &inv_sqrt_w, twist, config)?;
    }

    let mut velocity_scale: f64 = 1.0;
    for (i, joint) in arm.joints.iter().enumerate() {
        let limit = config.velocity_fraction * joint.max_velocity;
        if qdot[i].abs() > limit {
            velocity_scale = velocity_scale.min(limit / qdot[i].abs());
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
