//! The recording's topics in Foxglove's well-known schemas, so that its 3D panel shows the
//! run: the arm along its DH chain, the tool pose, the measured force, the reference path
//! and the active fixture primitive (the most probable sub-task's, its opacity the
//! probability).
//!
//! | topic | schema | what | rate |
//! |---|---|---|---|
//! | `/tf` | `foxglove.FrameTransforms` | `base` → `link1` … `link6` → `sensor` → `tool` | ≤ 60 Hz of simulated time |
//! | `/tool_pose` | `foxglove.PoseInFrame` | the tool pose in `base` | ≤ 60 Hz |
//! | `/scene` | `foxglove.SceneUpdate` | `reference` (once), `fixture` (on a change of state, ≤ 20 Hz), `force` (≤ 60 Hz) | |
//!
//! Timestamps are `{sec, nsec}` on the wall clock, like the log times. The 3D scene is
//! thinned to what a screen shows (60 Hz); the loop's own channels stay at full rate for
//! plots.
//!
//! One code path for the recording and the live view (`teleop-view`): both feed the loop's
//! messages to a [`Scene`] and write what it returns on the topics of [`schemas`]. A
//! recording thins on simulated time ([`Scene::on_state`]); the live view on its own clock
//! ([`Scene::on_state_at`]: a lockstep loop runs faster than real time, a screen does not),
//! at a rate it is given ([`Scene::with_rates`]), and re-sends the still parts of the
//! scene for a client that connected later ([`Scene::refresh`]).

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use serde_json::{json, Value};
use shm_types::arm::ArmDescription;
use shm_types::kinematics::link_frames;
use shm_types::messages::{IntentMsg, PlantStateMsg};
use shm_types::task::TaskDescription;

/// Topic of the arm's frame transforms.
pub const TOPIC_TF: &str = "/tf";
/// Topic of the tool pose.
pub const TOPIC_TOOL_POSE: &str = "/tool_pose";
/// Topic of the scene entities.
pub const TOPIC_SCENE: &str = "/scene";

/// The 3D scene's rate in a recording, per simulated second.
pub const SCENE_HZ: f64 = 60.0;
/// The fixture entity's fastest rate in a recording, per simulated second.
pub const FIXTURE_HZ: f64 = 20.0;
/// Newtons per metre of the force arrow.
const ARROW_M_PER_N: f64 = 0.01;

fn vec3(v: &Vector3<f64>) -> Value {
    json!({"x": v.x, "y": v.y, "z": v.z})
}
fn quat(q: &UnitQuaternion<f64>) -> Value {
    json!({"x": q.i, "y": q.j, "z": q.k, "w": q.w})
}
fn pose(p: &Isometry3<f64>) -> Value {
    json!({"position": vec3(&p.translation.vector), "orientation": quat(&p.rotation)})
}
/// A wall-clock stamp in ns as Foxglove's `Time`.
pub fn time(wall_ns: u64) -> Value {
    json!({"sec": wall_ns / 1_000_000_000, "nsec": wall_ns % 1_000_000_000})
}
fn colour(r: f64, g: f64, b: f64, a: f64) -> Value {
    json!({"r": r, "g": g, "b": b, "a": a})
}

/// An entity with only line strips (`type` 0) through `points`.
fn lines_entity(stamp: &Value, id: &str, points: &[[f64; 3]], width: f64, rgba: Value) -> Value {
    let points: Vec<Value> = points
        .iter()
        .map(|p| json!({"x": p[0], "y": p[1], "z": p[2]}))
        .collect();
    entity(
        stamp,
        id,
        json!({"lines": [{
            "type": 0,
            "pose": pose(&Isometry3::identity()),
            "thickness": width,
            "scale_invariant": false,
            "points": points,
            "color": rgba,
            "colors": [],
            "indices": [],
        }]}),
    )
}

fn entity(stamp: &Value, id: &str, primitives: Value) -> Value {
    let mut e = json!({
        "timestamp": stamp,
        "frame_id": "base",
        "id": id,
        "lifetime": {"sec": 0, "nsec": 0},
        "frame_locked": false,
        "metadata": [],
        "arrows": [], "cubes": [], "spheres": [], "cylinders": [],
        "lines": [], "triangles": [], "texts": [], "models": [],
    });
    if let (Some(e), Some(p)) = (e.as_object_mut(), primitives.as_object()) {
        for (k, v) in p {
            e.insert(k.clone(), v.clone());
        }
    }
    e
}

/// Builds the 3D topics' messages from the loop's, thinned to the screen's rates.
pub struct Scene {
    arm: ArmDescription,
    scene_hz: f64,
    fixture_hz: f64,
    /// Points along each task state's primitive on the trained path.
    state_paths: Vec<Vec<[f64; 3]>>,
    reference: Vec<[f64; 3]>,
    next_frame: f64,
    next_fixture: f64,
    last_fixture: Option<(u32, u32)>,
    reference_sent: bool,
}

impl Scene {
    /// The scene of `arm` doing `task` (none: no reference path, no fixture), at the
    /// recording's rates ([`SCENE_HZ`], [`FIXTURE_HZ`]).
    pub fn new(arm: ArmDescription, task: Option<&TaskDescription>) -> Scene {
        Scene::with_rates(arm, task, SCENE_HZ, FIXTURE_HZ)
    }

    /// The scene at `scene_hz` frames (arm, tool, force) and at most `fixture_hz` fixture
    /// updates per second of the clock given to [`Scene::on_state_at`] /
    /// [`Scene::on_intent_at`] (a rate that is not finite and positive: every message).
    pub fn with_rates(
        arm: ArmDescription,
        task: Option<&TaskDescription>,
        scene_hz: f64,
        fixture_hz: f64,
    ) -> Scene {
        let (reference, state_paths) = match task {
            Some(task) => {
                let path = task.trained_path();
                let reference = (0..=600)
                    .map(|i| path.point_at(path.length() * i as f64 / 600.0))
                    .collect();
                let mut state_paths = vec![Vec::new(); task.states.len()];
                for seg in path.segments() {
                    let len = seg.primitive.length();
                    let pts: Vec<[f64; 3]> = (0..=60)
                        .map(|i| seg.primitive.point_at(len * i as f64 / 60.0))
                        .collect();
                    if let Some(p) = state_paths.get_mut(seg.state) {
                        p.extend(pts);
                    }
                }
                (reference, state_paths)
            }
            None => (Vec::new(), Vec::new()),
        };
        Scene {
            arm,
            scene_hz,
            fixture_hz,
            state_paths,
            reference,
            next_frame: f64::NEG_INFINITY,
            next_fixture: f64::NEG_INFINITY,
            last_fixture: None,
            reference_sent: false,
        }
    }

    /// The still parts (the reference path, the fixture) go out again with the next
    /// messages: for a viewer that joined after they were sent.
    pub fn refresh(&mut self) {
        self.reference_sent = false;
        self.last_fixture = None;
        self.next_fixture = f64::NEG_INFINITY;
    }

    /// The messages a state adds (topic, JSON), none between two frames of the scene;
    /// thinned on the state's simulated time.
    pub fn on_state(&mut self, s: &PlantStateMsg, wall_ns: u64) -> Vec<(&'static str, Value)> {
        self.on_state_at(s, wall_ns, s.time)
    }

    /// [`Scene::on_state`], thinned on `clock_s` (seconds of any clock that moves forward).
    pub fn on_state_at(
        &mut self,
        s: &PlantStateMsg,
        wall_ns: u64,
        clock_s: f64,
    ) -> Vec<(&'static str, Value)> {
        let mut out = Vec::new();
        let stamp = time(wall_ns);
        if !self.reference_sent && !self.reference.is_empty() {
            out.push((
                TOPIC_SCENE,
                json!({"deletions": [], "entities": [lines_entity(&stamp, "reference", &self.reference, 0.002, colour(0.0, 0.0, 0.0, 1.0))]}),
            ));
            self.reference_sent = true;
        }
        if !(clock_s.is_finite() && clock_s >= self.next_frame) {
            return out;
        }
        self.next_frame = next_at(clock_s, self.scene_hz);
        if s.joint_positions.iter().all(|q| q.is_finite()) {
            let frames = link_frames(&self.arm, &s.joint_positions);
            let mut transforms = Vec::with_capacity(8);
            let mut parent = Isometry3::identity();
            let mut parent_name = "base".to_string();
            for (i, f) in frames.iter().enumerate() {
                let rel = parent.inverse() * f;
                let child = format!("link{}", i + 1);
                transforms.push(json!({
                    "timestamp": stamp, "parent_frame_id": parent_name, "child_frame_id": child,
                    "translation": vec3(&rel.translation.vector), "rotation": quat(&rel.rotation),
                }));
                parent = *f;
                parent_name = child;
            }
            for (child, offset) in [
                ("sensor", self.arm.sensor_offset),
                ("tool", self.arm.tool_offset),
            ] {
                let rel = Isometry3::from_parts(
                    Translation3::new(0.0, 0.0, offset),
                    UnitQuaternion::identity(),
                );
                transforms.push(json!({
                    "timestamp": stamp, "parent_frame_id": parent_name, "child_frame_id": child,
                    "translation": vec3(&rel.translation.vector), "rotation": quat(&rel.rotation),
                }));
                parent_name = child.to_string();
            }
            out.push((TOPIC_TF, json!({ "transforms": transforms })));
        }
        let p = s.tool_position;
        let q = s.tool_orientation;
        if p.iter().chain(q.iter()).all(|v| v.is_finite()) {
            out.push((
                TOPIC_TOOL_POSE,
                json!({"timestamp": stamp, "frame_id": "base", "pose": {
                    "position": {"x": p[0], "y": p[1], "z": p[2]},
                    "orientation": {"x": q[0], "y": q[1], "z": q[2], "w": q[3]}}}),
            ));
            let f = Vector3::new(
                s.wrench_tool_base[0],
                s.wrench_tool_base[1],
                s.wrench_tool_base[2],
            );
            if f.iter().all(|v| v.is_finite()) && f.norm() > 1e-6 {
                // The arrow points along +x of its pose: turn x onto the force.
                let turn =
                    UnitQuaternion::rotation_between(&Vector3::x(), &f).unwrap_or_else(|| {
                        UnitQuaternion::from_axis_angle(&Vector3::z_axis(), std::f64::consts::PI)
                    });
                let length = f.norm() * ARROW_M_PER_N;
                let at = Isometry3::from_parts(Translation3::new(p[0], p[1], p[2]), turn);
                out.push((
                    TOPIC_SCENE,
                    json!({"deletions": [], "entities": [entity(&stamp, "force", json!({"arrows": [{
                        "pose": pose(&at),
                        "shaft_length": 0.8 * length, "shaft_diameter": 0.003,
                        "head_length": 0.2 * length, "head_diameter": 0.008,
                        "color": colour(0.84, 0.15, 0.16, 1.0)}]}))]}),
                ));
            }
        }
        out
    }

    /// The fixture entity an intent brings (on a change of state or probability, ≤ 20 Hz
    /// of simulated time).
    pub fn on_intent(&mut self, i: &IntentMsg, wall_ns: u64) -> Option<(&'static str, Value)> {
        self.on_intent_at(i, wall_ns, i.time)
    }

    /// [`Scene::on_intent`], thinned on `clock_s`.
    pub fn on_intent_at(
        &mut self,
        i: &IntentMsg,
        wall_ns: u64,
        clock_s: f64,
    ) -> Option<(&'static str, Value)> {
        let k = i.most_probable as usize;
        let p = i.state_probs.get(k).copied().filter(|p| p.is_finite())?;
        let key = (i.most_probable, (p * 20.0).round() as u32);
        if self.last_fixture == Some(key) || !(clock_s >= self.next_fixture) {
            return None;
        }
        let points = self.state_paths.get(k).filter(|v| !v.is_empty())?;
        self.last_fixture = Some(key);
        self.next_fixture = next_at(clock_s, self.fixture_hz);
        let stamp = time(wall_ns);
        Some((
            TOPIC_SCENE,
            json!({"deletions": [], "entities": [lines_entity(&stamp, "fixture", points, 0.006,
                colour(0.12, 0.47, 0.71, p.clamp(0.05, 1.0)))]}),
        ))
    }
}

/// When the next frame is due at `hz` after one at `now` (not a finite positive rate: at
/// once).
fn next_at(now: f64, hz: f64) -> f64 {
    if hz.is_finite() && hz > 0.0 {
        now + 1.0 / hz
    } else {
        f64::NEG_INFINITY
    }
}

/// The JSON Schemas of the three topics as (topic, schema name, schema) (the fields
/// written; Foxglove knows the schemas by name).
pub fn schemas() -> [(&'static str, &'static str, String); 3] {
    let t = json!({"type": "object", "properties": {"sec": {"type": "integer"}, "nsec": {"type": "integer"}}, "required": ["sec", "nsec"]});
    let v3 = json!({"type": "object", "properties": {"x": {"type": "number"}, "y": {"type": "number"}, "z": {"type": "number"}}, "required": ["x", "y", "z"]});
    let q = json!({"type": "object", "properties": {"x": {"type": "number"}, "y": {"type": "number"}, "z": {"type": "number"}, "w": {"type": "number"}}, "required": ["x", "y", "z", "w"]});
    let pose = json!({"type": "object", "properties": {"position": v3, "orientation": q}, "required": ["position", "orientation"]});
    let tf = json!({"type": "object", "properties": {
        "timestamp": t, "parent_frame_id": {"type": "string"}, "child_frame_id": {"type": "string"},
        "translation": v3, "rotation": q},
        "required": ["timestamp", "parent_frame_id", "child_frame_id", "translation", "rotation"]});
    let frame_transforms = json!({"$schema": "https://json-schema.org/draft/2020-12/schema",
        "title": "foxglove.FrameTransforms", "type": "object",
        "properties": {"transforms": {"type": "array", "items": tf}}, "required": ["transforms"]});
    let pose_in_frame = json!({"$schema": "https://json-schema.org/draft/2020-12/schema",
        "title": "foxglove.PoseInFrame", "type": "object",
        "properties": {"timestamp": t, "frame_id": {"type": "string"}, "pose": pose},
        "required": ["timestamp", "frame_id", "pose"]});
    let scene_update = json!({"$schema": "https://json-schema.org/draft/2020-12/schema",
        "title": "foxglove.SceneUpdate", "type": "object",
        "properties": {"deletions": {"type": "array"}, "entities": {"type": "array", "items": {
            "type": "object",
            "properties": {"timestamp": t, "frame_id": {"type": "string"}, "id": {"type": "string"},
                "lifetime": t, "frame_locked": {"type": "boolean"}, "metadata": {"type": "array"},
                "arrows": {"type": "array"}, "cubes": {"type": "array"}, "spheres": {"type": "array"},
                "cylinders": {"type": "array"}, "lines": {"type": "array"}, "triangles": {"type": "array"},
                "texts": {"type": "array"}, "models": {"type": "array"}},
            "required": ["timestamp", "frame_id", "id", "lifetime", "frame_locked", "metadata",
                "arrows", "cubes", "spheres", "cylinders", "lines", "triangles", "texts", "models"]}}},
        "required": ["deletions", "entities"]});
    [
        (
            TOPIC_TF,
            "foxglove.FrameTransforms",
            frame_transforms.to_string(),
        ),
        (
            TOPIC_TOOL_POSE,
            "foxglove.PoseInFrame",
            pose_in_frame.to_string(),
        ),
        (
            TOPIC_SCENE,
            "foxglove.SceneUpdate",
            scene_update.to_string(),
        ),
    ]
}
