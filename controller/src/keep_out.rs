//! The keep-out: a forbidden-region fixture around the task's obstacle (a sphere).
//!
//! With d the tool point's distance to the obstacle's surface (parry3d) and n the unit
//! vector from the tool towards the obstacle, the approach speed v·n (when positive) is
//! scaled by
//!
//! ```text
//! k(d) = clamp((d − d_contact) / (margin − d_contact), 0, 1)
//! ```
//!
//! so it is untouched beyond the margin, reduced inside it and zero at the contact
//! distance; motion along the surface or away from it is never reduced. Because the allowed
//! approach speed shrinks in proportion to the remaining distance, a discrete-time
//! integration with v_max·dt < margin − d_contact approaches d_contact geometrically and
//! never crosses it. The controller applies the same bound again to the twist the joint
//! velocities really produce (J·q̇), since damped least squares is not an exact inverse.

use crate::config::KeepOutConfig;
use nalgebra::Vector3;
use parry3d::query::PointQuery;
use parry3d::shape::Ball;
use shm_types::task::Obstacle;

/// The keep-out around one spherical obstacle.
#[derive(Debug, Clone)]
pub struct KeepOut {
    config: KeepOutConfig,
    center: Vector3<f64>,
    ball: Ball,
}

/// Where the tool is with respect to the obstacle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Clearance {
    /// Distance from the tool point to the obstacle's surface, m (negative inside).
    pub distance: f64,
    /// Unit vector from the tool towards the obstacle's centre.
    pub towards: Vector3<f64>,
    /// The fraction k(d) of the approach speed that is allowed.
    pub allowed_fraction: f64,
}

impl KeepOut {
    /// A keep-out around `obstacle`.
    pub fn new(config: KeepOutConfig, obstacle: &Obstacle) -> Self {
        KeepOut {
            config,
            center: Vector3::new(obstacle.center[0], obstacle.center[1], obstacle.center[2]),
            ball: Ball::new(obstacle.radius as f32),
        }
    }

    /// The clearance of the tool at `tool`.
    pub fn clearance(&self, tool: &Vector3<f64>) -> Clearance {
        let offset = self.center - tool;
        let local = -offset; // the tool in the ball's frame
        let distance = self.ball.distance_to_local_point(
            parry3d::math::Vector::new(local.x as f32, local.y as f32, local.z as f32),
            false,
        ) as f64;
        let norm = offset.norm();
        let towards = if norm > 1e-12 {
            offset / norm
        } else {
            Vector3::zeros()
        };
        let k = &self.config;
        Clearance {
            distance,
            towards,
            allowed_fraction: ((distance - k.contact_distance) / (k.margin - k.contact_distance))
                .clamp(0.0, 1.0),
        }
    }

    /// `velocity` with its approach component reduced for the tool at `tool`.
    pub fn limit(&self, tool: &Vector3<f64>, velocity: &Vector3<f64>) -> (Vector3<f64>, Clearance) {
        let c = self.clearance(tool);
        let approach = velocity.dot(&c.towards);
        let limited = if approach > 0.0 {
            velocity - c.towards * (approach * (1.0 - c.allowed_fraction))
        } else {
            *velocity
        };
        (limited, c)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn approach_is_reduced_in_the_margin_and_removed_at_contact() {
        let config = KeepOutConfig::default();
        let keep_out = KeepOut::new(
            config,
            &Obstacle {
                center: [0.0; 3],
                radius: 0.1,
            },
        );
        let towards = Vector3::new(-1.0, 0.0, 0.0);
        let along = Vector3::new(0.0, 1.0, 0.0);
        let v = towards * 0.2 + along * 0.1;
        // Beyond the margin: untouched.
        let far = Vector3::new(0.1 + config.margin + 0.01, 0.0, 0.0);
        assert!((keep_out.limit(&far, &v).0 - v).norm() < 1e-12);
        // Half-way into the margin: half the approach, all of the sideways motion.
        let mid = Vector3::new(
            0.1 + (config.margin + config.contact_distance) / 2.0,
            0.0,
            0.0,
        );
        let (out, c) = keep_out.limit(&mid, &v);
        assert!((c.allowed_fraction - 0.5).abs() < 1e-5);
        assert!((out.dot(&towards) - 0.1).abs() < 1e-5);
        assert!((out.dot(&along) - 0.1).abs() < 1e-12);
        // At contact: no approach; leaving is allowed.
        let contact = Vector3::new(0.1 + config.contact_distance, 0.0, 0.0);
        let (out, _) = keep_out.limit(&contact, &v);
        assert!(out.dot(&towards).abs() < 1e-6);
        let away = -v;
        assert_eq!(keep_out.limit(&contact, &away).0, away);
    }
}
