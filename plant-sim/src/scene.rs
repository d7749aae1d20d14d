//! The task scenes (parry3d): what the tool can touch.
//!
//! - **Planar tasks** (the path lies in a horizontal plane): a table, a half-space whose top
//!   lies `table_gap` below the path's plane, so the tool glides just above it and touches
//!   it only when pushed down.
//! - **Tasks with an obstacle** (object3d): the obstacle sphere.
//!
//! The tool is a ball of `tool_radius` at the tool point. Every tick [`Scene::probe`] gives
//! the clearance (the smallest distance from the tool ball to any scene shape), the number
//! of shapes in contact, and the contact force on the tool: a penalty spring-damper along
//! the contact normal, `k·depth + c·(approach speed)`, never pulling. The arm is driven
//! kinematically, so this force does not push it back; it reaches the sensor (through the
//! tool's equations of motion) and the controller reacts to it as it does to the hand.

use crate::synthetic::planar_normal;
use nalgebra::Vector3;
use parry3d::math::{Pose, Vector};
use parry3d::query;
use parry3d::shape::{Ball, HalfSpace, Shape};
use shm_types::task::{TaskDescription, TaskPath};

/// The scene's parameters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SceneConfig {
    /// Radius of the tool's tip ball, m.
    pub tool_radius: f64,
    /// How far below a horizontal path's plane the table top lies, m.
    pub table_gap: f64,
    /// Contact stiffness, N/m.
    pub contact_stiffness: f64,
    /// Contact damping, N·s/m.
    pub contact_damping: f64,
}

impl Default for SceneConfig {
    /// Tip ball 1 cm, table 2 cm below the path (1 cm of clearance on it), 5000 N/m and 50 N·s/m (a stiff rubber
    /// contact: 2 mm of penetration reads 10 N).
    fn default() -> Self {
        SceneConfig {
            tool_radius: 0.01,
            table_gap: 0.02,
            contact_stiffness: 5000.0,
            contact_damping: 50.0,
        }
    }
}

/// One tick's contact report.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SceneContact {
    /// Smallest distance from the tool ball to a scene shape, m (0 when touching;
    /// +∞ when the scene is empty).
    pub clearance: f64,
    /// Shapes the tool ball touches or penetrates.
    pub contacts: u32,
    /// Total contact force on the tool, base frame, N.
    pub force: Vector3<f64>,
    /// Where it acts (the deepest contact's point on the tool), base frame.
    pub point: Vector3<f64>,
}

/// What the tool can touch.
#[derive(Debug, Clone)]
pub struct Scene {
    config: SceneConfig,
    tool: Ball,
    table: Option<(HalfSpace, Pose)>,
    obstacle: Option<(Ball, Pose)>,
}

fn to_vector(v: &Vector3<f64>) -> Vector {
    Vector::new(v.x as f32, v.y as f32, v.z as f32)
}

fn to_na(v: Vector) -> Vector3<f64> {
    Vector3::new(v.x as f64, v.y as f64, v.z as f64)
}

impl Scene {
    /// The scene of `task` laid out along `path`: a table under a horizontal planar path,
    /// the task's obstacle if it has one.
    pub fn for_task(task: &TaskDescription, path: &TaskPath, config: SceneConfig) -> Scene {
        let table = planar_normal(path).filter(|n| n[2].abs() > 0.999).map(|_| {
            let z = path.point_at(0.0)[2] - config.table_gap;
            (
                HalfSpace::new(Vector::Z),
                Pose::from_translation(Vector::new(0.0, 0.0, z as f32)),
            )
        });
        let obstacle = task.obstacle.map(|o| {
            (
                Ball::new(o.radius as f32),
                Pose::from_translation(to_vector(&Vector3::from(o.center))),
            )
        });
        Scene {
            config,
            tool: Ball::new(config.tool_radius as f32),
            table,
            obstacle,
        }
    }

    /// An empty scene.
    pub fn empty(config: SceneConfig) -> Scene {
        Scene {
            config,
            tool: Ball::new(config.tool_radius as f32),
            table: None,
            obstacle: None,
        }
    }

    /// Whether the scene has a table / an obstacle.
    pub fn has_table(&self) -> bool {
        self.table.is_some()
    }

    /// Whether the scene has an obstacle.
    pub fn has_obstacle(&self) -> bool {
        self.obstacle.is_some()
    }

    /// Clearance, contacts and contact force for the tool ball at `tool_point` moving at
    /// `tool_velocity`. Allocation-free.
    pub fn probe(&self, tool_point: &Vector3<f64>, tool_velocity: &Vector3<f64>) -> SceneContact {
        let mut report = SceneContact {
            clearance: f64::INFINITY,
            contacts: 0,
            force: Vector3::zeros(),
            point: *tool_point,
        };
        let tool_pose = Pose::from_translation(to_vector(tool_point));
        let mut deepest = f64::INFINITY;
        let shapes: [Option<(&dyn Shape, &Pose)>; 2] = [
            self.table.as_ref().map(|(s, p)| (s as &dyn Shape, p)),
            self.obstacle.as_ref().map(|(s, p)| (s as &dyn Shape, p)),
        ];
        for (shape, pose) in shapes.into_iter().flatten() {
            // The scene shape goes first: parry3d 0.31 answers a ball-then-half-space query
            // with a wrong distance (the flipped case), the half-space-then-ball one right.
            // The prediction is large enough that the clearance is always measured.
            let Ok(Some(c)) = query::contact(pose, shape, &tool_pose, &self.tool, 1.0e3) else {
                continue;
            };
            let dist = c.dist as f64;
            report.clearance = report.clearance.min(dist.max(0.0));
            if dist <= 0.0 {
                report.contacts += 1;
                // normal1 points out of the scene shape, into the tool: the push's direction.
                let n = to_na(c.normal1);
                let approach = -tool_velocity.dot(&n);
                let magnitude = (self.config.contact_stiffness * -dist
                    + self.config.contact_damping * approach)
                    .max(0.0);
                report.force += n * magnitude;
                if dist < deepest {
                    deepest = dist;
                    report.point = to_na(c.point2);
                }
            }
        }
        report
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn obstacle_clearance_contact_and_force() {
        let task = TaskDescription::builtin("object3d").unwrap();
        let path = task.trained_path();
        let scene = Scene::for_task(&task, &path, SceneConfig::default());
        assert!(scene.has_obstacle() && !scene.has_table());
        let o = task.obstacle.unwrap();
        let c = Vector3::from(o.center);
        // 5 cm above the sphere's top: clearance 5 cm − tool radius.
        let above = c + Vector3::new(0.0, 0.0, o.radius + 0.05);
        let r = scene.probe(&above, &Vector3::zeros());
        assert!((r.clearance - 0.04).abs() < 1e-5, "{}", r.clearance);
        assert_eq!(r.contacts, 0);
        assert_eq!(r.force, Vector3::zeros());
        // 2 mm into it: pushed up with 5000 · 0.002 = 10 N.
        let inside = c + Vector3::new(0.0, 0.0, o.radius + 0.01 - 0.002);
        let r = scene.probe(&inside, &Vector3::zeros());
        assert_eq!(r.contacts, 1);
        assert_eq!(r.clearance, 0.0);
        assert!(
            (r.force - Vector3::new(0.0, 0.0, 10.0)).norm() < 0.01,
            "{}",
            r.force
        );
        // Moving in adds damping; moving out never pulls.
        let r_in = scene.probe(&inside, &Vector3::new(0.0, 0.0, -0.1));
        assert!((r_in.force.z - 15.0).abs() < 0.01);
        let r_out = scene.probe(&inside, &Vector3::new(0.0, 0.0, 1.0));
        assert!(r_out.force.z >= 0.0);
        // The trained path keeps clear of it all along.
        let n = 1000;
        for i in 0..=n {
            let p = Vector3::from(path.point_at(path.length() * i as f64 / n as f64));
            assert!(scene.probe(&p, &Vector3::zeros()).clearance > 0.01);
        }
    }

    #[test]
    fn planar_task_has_a_table_just_below_its_path() {
        let task = TaskDescription::builtin("planar").unwrap();
        let path = task.trained_path();
        let scene = Scene::for_task(&task, &path, SceneConfig::default());
        assert!(scene.has_table() && !scene.has_obstacle());
        let on_path = Vector3::from(path.point_at(0.3));
        let r = scene.probe(&on_path, &Vector3::zeros());
        // The tip ball (1 cm) keeps 1 cm above a table 2 cm below.
        assert!((r.clearance - 0.01).abs() < 1e-5, "{}", r.clearance);
        assert_eq!(r.contacts, 0);
        let pushed = on_path - Vector3::new(0.0, 0.0, 0.013);
        let r = scene.probe(&pushed, &Vector3::zeros());
        assert_eq!(r.contacts, 1);
        assert!((r.force.z - 15.0).abs() < 0.05, "{}", r.force);
        let lifted = on_path + Vector3::new(0.0, 0.0, 0.02);
        assert!((scene.probe(&lifted, &Vector3::zeros()).clearance - 0.03).abs() < 1e-5);
    }
}
