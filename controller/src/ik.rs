//! Joint velocities from a tool twist: damped least squares with task priority.
//!
//! The fixture works on the tool point's position, so the twist's two halves do not count
//! the same: the **linear velocity v is the primary task**, the **angular velocity ω the
//! secondary one**, solved in the null space of the first (Siciliano–Slotine task
//! priority). Holding the tool's orientation while it travels tens of centimetres drives
//! this arm's non-spherical wrist towards its singularity (joint 5 near zero); with
//! priorities the damping there gives up rotation, not the path.
//!
//! ```text
//! J = [J_v; J_ω] S^{1/2}                       (joint scaling S, below)
//! u₁ = J_v⁺_λ₁ v,    N = I − J_v⁺ J_v          (exact projector onto J_v's null space)
//! u₂ = (J_ω N)⁺_λ₂ (ω − J_ω u₁),    q̇ = S^{1/2} (u₁ + u₂)
//! A⁺_λ = Σ_i σ_i/(σ_i² + λ²) · v_i u_iᵀ,   λ² = λ_max² · (1 − (σ_min/σ_0)²) below σ_0, else 0
//! ```
//!
//! Away from singularities both λ are zero and the six joints realise the whole twist
//! exactly; as the smallest singular value of a task's Jacobian falls below its σ_0 that
//! task's damping grows smoothly to its λ_max (Nakamura–Hanafusa / Maciejewski), keeping the
//! joint speeds bounded.
//!
//! **Joint limits.** A joint heading for a limit closer than `joint_limit_margin` (the
//! direction from a first, unscaled solve) is scaled down in S by
//! s = ((d − d_lock)/(margin − d_lock))², a weighted least-norm solution: the position task
//! has three spare joints, so the others take over, and orientation is what yields if
//! anything must. Within `joint_lock_distance` of the limit s = 0: the joint is locked and
//! stops short of the limit (where a PowerCube halts); moving it back out is always free.
//!
//! **Velocity limits:** the whole q̇ is scaled by one factor so that no joint exceeds
//! `velocity_fraction` of its maximum: the direction of the motion is kept.
//!
//! The SVDs are nalgebra's on fixed-size 3×6 matrices (stack storage, no allocation) with a
//! bounded iteration count, so a pathological matrix cannot hang the tick.

use crate::config::IkConfig;
use nalgebra::{Matrix3x6, Matrix6, Vector3, Vector6};
use shm_types::arm::{ArmDescription, Joint, JOINTS};

/// What the solve produced.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IkSolution {
    /// Joint velocities, rad/s.
    pub joint_velocities: Vector6<f64>,
    /// Smallest singular value of the (scaled) position Jacobian J_v, m/rad.
    pub sigma_min_position: f64,
    /// Smallest singular value of the orientation Jacobian in the position task's null
    /// space, J_ω N.
    pub sigma_min_orientation: f64,
    /// Damping λ₁ of the position task.
    pub position_damping: f64,
    /// Damping λ₂ of the orientation task.
    pub orientation_damping: f64,
    /// The uniform factor (≤ 1) applied to respect the joint velocity limits.
    pub velocity_scale: f64,
    /// Whether a joint was scaled down or locked near a limit.
    pub limit_weighted: bool,
}

/// Why no joint velocities came out.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum IkError {
    /// An SVD did not converge within its iteration bound (a non-finite Jacobian).
    #[error("the SVD of the Jacobian did not converge")]
    NoConvergence,
}

/// The damping for a smallest singular value `sigma_min`.
fn damping(sigma_min: f64, threshold: f64, max: f64) -> f64 {
    let ratio = sigma_min / threshold;
    if ratio < 1.0 {
        max * (1.0 - ratio * ratio).sqrt()
    } else {
        0.0
    }
}

/// A damped least-squares solve of a 3×6 task: (solution, σ_min, λ, null-space projector).
fn damped_task(
    a: &Matrix3x6<f64>,
    target: &Vector3<f64>,
    threshold: f64,
    max_damping: f64,
) -> Result<(Vector6<f64>, f64, f64, Matrix6<f64>), IkError> {
    let svd = nalgebra::SVD::try_new_unordered(*a, true, true, 1e-14, 200)
        .ok_or(IkError::NoConvergence)?;
    let (u, v_t) = match (svd.u, svd.v_t) {
        (Some(u), Some(v_t)) => (u, v_t),
        _ => return Err(IkError::NoConvergence),
    };
    let sigma_min = svd.singular_values.min();
    let lambda = damping(sigma_min, threshold, max_damping);
    let projected = u.transpose() * target;
    let mut solution = Vector6::zeros();
    let mut null_projector = Matrix6::identity();
    // Directions with a singular value this small carry no motion of the task.
    let rank_tolerance = 1e-9 * svd.singular_values.max().max(1e-300);
    for i in 0..3 {
        let s = svd.singular_values[i];
        let row = v_t.row(i).transpose();
        let denominator = s * s + lambda * lambda;
        if denominator > 1e-300 {
            solution += row * (projected[i] * s / denominator);
        }
        if s > rank_tolerance {
            null_projector -= row * row.transpose();
        }
    }
    Ok((solution, sigma_min, lambda, null_projector))
}

/// The prioritised solve with joint scaling `s_sqrt` (diagonal of S^{1/2}).
fn prioritised(
    jacobian: &Matrix6<f64>,
    twist: &Vector6<f64>,
    s_sqrt: &Vector6<f64>,
    config: &IkConfig,
) -> Result<(Vector6<f64>, f64, f64, f64, f64), IkError> {
    let scaled = jacobian * Matrix6::from_diagonal(s_sqrt);
    let j_v: Matrix3x6<f64> = scaled.fixed_rows::<3>(0).into_owned();
    let j_w: Matrix3x6<f64> = scaled.fixed_rows::<3>(3).into_owned();
    let v = twist.fixed_rows::<3>(0).into_owned();
    let w = twist.fixed_rows::<3>(3).into_owned();
    let (u1, sigma_v, lambda_v, null) = damped_task(
        &j_v,
        &v,
        config.position_singular_threshold,
        config.position_max_damping,
    )?;
    let (u2, sigma_w, lambda_w, _) = damped_task(
        &(j_w * null),
        &(w - j_w * u1),
        config.orientation_singular_threshold,
        config.orientation_max_damping,
    )?;
    // u₂ lies in the range of (J_ω N)ᵀ = N J_ωᵀ, inside J_v's null space already.
    Ok((
        (u1 + u2).component_mul(s_sqrt),
        sigma_v,
        sigma_w,
        lambda_v,
        lambda_w,
    ))
}

/// Distance from `q` to the limit that the velocity `qdot` heads for, rad.
fn limit_distance(joint: &Joint, q: f64, qdot: f64) -> f64 {
    if qdot > 0.0 {
        joint.max_position - q
    } else {
        q - joint.min_position
    }
}

/// Joint velocities for `twist` (v in m/s, ω in rad/s) at joint positions `q`, with the
/// tool Jacobian `jacobian` there.
pub fn solve(
    arm: &ArmDescription,
    config: &IkConfig,
    q: &[f64; JOINTS],
    jacobian: &Matrix6<f64>,
    twist: &Vector6<f64>,
) -> Result<IkSolution, IkError> {
    let free = Vector6::repeat(1.0);
    let mut result = prioritised(jacobian, twist, &free, config)?;

    // Scale down the joints heading into a nearby limit, and solve again.
    let margin = config.joint_limit_margin;
    let lock = config.joint_lock_distance;
    let mut s_sqrt = free;
    let mut limit_weighted = false;
    for (i, joint) in arm.joints.iter().enumerate() {
        let distance = limit_distance(joint, q[i], result.0[i]);
        if distance < margin {
            // √s = (d − d_lock)/(margin − d_lock), 0 when locked.
            s_sqrt[i] = ((distance - lock) / (margin - lock)).clamp(0.0, 1.0);
            limit_weighted = true;
        }
    }
    if limit_weighted {
        result = prioritised(jacobian, twist, &s_sqrt, config)?;
    }
    let (qdot, sigma_v, sigma_w, lambda_v, lambda_w) = result;

    let mut velocity_scale: f64 = 1.0;
    for (i, joint) in arm.joints.iter().enumerate() {
        let allowed = config.velocity_fraction * joint.max_velocity;
        if qdot[i].abs() > allowed {
            velocity_scale = velocity_scale.min(allowed / qdot[i].abs());
        }
    }
    Ok(IkSolution {
        joint_velocities: qdot * velocity_scale,
        sigma_min_position: sigma_v,
        sigma_min_orientation: sigma_w,
        position_damping: lambda_v,
        orientation_damping: lambda_w,
        velocity_scale,
        limit_weighted,
    })
}
