//! The task description: gesteme shapes, labelled sub-tasks, and the path they make.
//!
//! One file describes a task for all three processes (plant, controller, recogniser) and
//! for the offline tools. A task has
//!
//! - **gestemes**: motion primitives (a line or a circle arc in 3D), each given as a shape
//!   whose placement in space is decided by the task path;
//! - **states**: the operator's sub-tasks, in their trained order; each performs one
//!   gesteme, and one gesteme may serve several states (the paper's l1, c1, l2, c1, l3);
//! - an optional **obstacle** that the tool must not touch (the 3D task).
//!
//! A [`TaskPath`] lays the states out head to tail: the first starts at `origin`, every
//! other starts where the one before ended. The gesteme's shape is translated, never rotated,
//! so a gesteme's direction profile — what the recogniser sees — is the same wherever it
//! stands. Any order of states can be laid out, which is how a script tests an order that
//! was not trained.
//!
//! Units: metres and radians; frame: the robot's base frame (z up). The builtin tasks lie
//! on a table at z = 0.15 m on the base's −x side, centred at (−0.45, 0, 0.15), where the
//! PowerCube arm reaches them with the tool pointing down and every joint far from its
//! limits (checked by plant-sim's reachability test).
//!
//! ```
//! use shm_types::task::TaskDescription;
//! let task = TaskDescription::builtin("planar").unwrap();
//! let path = task.trained_path();
//! assert_eq!(path.segments().len(), task.states.len());
//! let end = path.point_at(path.length());
//! assert!(end.iter().all(|v| v.is_finite()));
//! ```

use serde::{Deserialize, Serialize};
use std::path::Path;

/// A point or vector in the base frame, metres.
pub type Vec3 = [f64; 3];

/// The task file format version this build reads and writes.
pub const TASK_FORMAT_VERSION: u32 = 1;

/// Geometry tolerance for the checks of a task file (metres, or unit-vector components).
const GEOMETRY_TOLERANCE: f64 = 1e-6;

/// A motion primitive: a straight line or a circle arc in 3D.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", deny_unknown_fields)]
pub enum Primitive {
    /// The segment from `start` to `end`.
    Line {
        /// First point, m.
        start: Vec3,
        /// Last point, m.
        end: Vec3,
    },
    /// A circle arc: from `start`, about the axis `normal` through `center`, turning
    /// right-handed by `sweep` radians (0 < sweep ≤ 2π). The radius is |start − center|.
    Arc {
        /// Centre of the circle, m.
        center: Vec3,
        /// First point of the arc, m; `start − center` must be orthogonal to `normal`.
        start: Vec3,
        /// Axis of the circle's plane (normalised when loaded).
        normal: Vec3,
        /// Turned angle, rad, right-handed about `normal`.
        sweep: f64,
    },
}

impl Primitive {
    /// Arc length, m.
    pub fn length(&self) -> f64 {
        match *self {
            Primitive::Line { start, end } => norm(sub(end, start)),
            Primitive::Arc {
                center,
                start,
                sweep,
                ..
            } => norm(sub(start, center)) * sweep,
        }
    }

    /// First point.
    pub fn start(&self) -> Vec3 {
        match *self {
            Primitive::Line { start, .. } | Primitive::Arc { start, .. } => start,
        }
    }

    /// Last point.
    pub fn end(&self) -> Vec3 {
        self.point_at(self.length())
    }

    /// The point at arc length `s` from the start; `s` is clamped to `[0, length]`.
    pub fn point_at(&self, s: f64) -> Vec3 {
        let s = s.clamp(0.0, self.length());
        match *self {
            Primitive::Line { start, end } => {
                let len = norm(sub(end, start));
                if len <= 0.0 {
                    return start;
                }
                add(start, scale(sub(end, start), s / len))
            }
            Primitive::Arc {
                center,
                start,
                normal,
                ..
            } => {
                let (r, u, w) = arc_frame(center, start, normal);
                let theta = s / r;
                add(
                    center,
                    add(scale(u, r * theta.cos()), scale(w, r * theta.sin())),
                )
            }
        }
    }

    /// The distance from `q` to the primitive, m (exact: the line's clamped projection; on
    /// an arc the point at q's angle about the axis, or the nearer end when that angle lies
    /// outside the sweep — along a circle the distance to q has one minimum). Allocation-free.
    pub fn distance_to(&self, q: Vec3) -> f64 {
        match *self {
            Primitive::Line { start, end } => {
                let d = sub(end, start);
                let len2 = dot(d, d);
                let t = if len2 > 0.0 {
                    (dot(sub(q, start), d) / len2).clamp(0.0, 1.0)
                } else {
                    0.0
                };
                norm(sub(q, add(start, scale(d, t))))
            }
            Primitive::Arc {
                center,
                start,
                normal,
                sweep,
            } => {
                let (r, u, w) = arc_frame(center, start, normal);
                let rel = sub(q, center);
                let mut theta = dot(rel, w).atan2(dot(rel, u));
                if theta < 0.0 {
                    theta += 2.0 * std::f64::consts::PI;
                }
                if theta <= sweep {
                    norm(sub(q, self.point_at(theta * r)))
                } else {
                    norm(sub(q, self.start())).min(norm(sub(q, self.end())))
                }
            }
        }
    }

    /// The unit tangent (direction of travel) at arc length `s`, clamped to `[0, length]`.
    pub fn tangent_at(&self, s: f64) -> Vec3 {
        let s = s.clamp(0.0, self.length());
        match *self {
            Primitive::Line { start, end } => normalized(sub(end, start)),
            Primitive::Arc {
                center,
                start,
                normal,
                ..
            } => {
                let (r, u, w) = arc_frame(center, start, normal);
                let theta = s / r;
                add(scale(u, -theta.sin()), scale(w, theta.cos()))
            }
        }
    }

    /// The same primitive moved by `offset`.
    pub fn translated(&self, offset: Vec3) -> Primitive {
        match *self {
            Primitive::Line { start, end } => Primitive::Line {
                start: add(start, offset),
                end: add(end, offset),
            },
            Primitive::Arc {
                center,
                start,
                normal,
                sweep,
            } => Primitive::Arc {
                center: add(center, offset),
                start: add(start, offset),
                normal,
                sweep,
            },
        }
    }

    /// Points every `step` metres of arc length, first and last point included.
    pub fn sample(&self, step: f64) -> Vec<Vec3> {
        let len = self.length();
        let n = if step > 0.0 {
            (len / step).ceil().max(1.0) as usize
        } else {
            1
        };
        (0..=n)
            .map(|i| self.point_at(len * i as f64 / n as f64))
            .collect()
    }

    /// Checks that the primitive is finite and well formed; normalises an arc's axis.
    fn validated(self, what: &str) -> Result<Primitive, TaskError> {
        let bad = |why: String| TaskError::Geometry {
            what: what.to_string(),
            why,
        };
        match self {
            Primitive::Line { start, end } => {
                if !finite(start) || !finite(end) {
                    return Err(bad("a coordinate is not finite".into()));
                }
                if norm(sub(end, start)) <= GEOMETRY_TOLERANCE {
                    return Err(bad("the line has zero length".into()));
                }
                Ok(self)
            }
            Primitive::Arc {
                center,
                start,
                normal,
                sweep,
            } => {
                if !finite(center) || !finite(start) || !finite(normal) || !sweep.is_finite() {
                    return Err(bad("a coordinate is not finite".into()));
                }
                let n_len = norm(normal);
                if n_len <= GEOMETRY_TOLERANCE {
                    return Err(bad("the arc's normal is zero".into()));
                }
                let normal = scale(normal, 1.0 / n_len);
                let radial = sub(start, center);
                let r = norm(radial);
                if r <= GEOMETRY_TOLERANCE {
                    return Err(bad("the arc's radius is zero".into()));
                }
                if (dot(radial, normal) / r).abs() > GEOMETRY_TOLERANCE {
                    return Err(bad(format!(
                        "start - center is not orthogonal to the normal (dot = {:.3e})",
                        dot(radial, normal) / r
                    )));
                }
                if !(sweep > 0.0 && sweep <= std::f64::consts::TAU + GEOMETRY_TOLERANCE) {
                    return Err(bad(format!("sweep {sweep} is not in (0, 2π]")));
                }
                Ok(Primitive::Arc {
                    center,
                    start,
                    normal,
                    sweep,
                })
            }
        }
    }
}

/// The in-plane frame of an arc: radius, unit radial at the start, unit tangent at the start.
fn arc_frame(center: Vec3, start: Vec3, normal: Vec3) -> (f64, Vec3, Vec3) {
    let radial = sub(start, center);
    let r = norm(radial);
    let u = scale(radial, 1.0 / r);
    let w = cross(normalized(normal), u);
    (r, u, w)
}

/// A gesteme: a named motion primitive. Its `shape` is placed by translation.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Gesteme {
    /// Name, unique in the task (e.g. `l1`, `c1`).
    pub name: String,
    /// The primitive; only its shape matters, its position is set by the path.
    pub shape: Primitive,
}

/// A sub-task: one state of the operator's mental model, performing one gesteme.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SubTask {
    /// Name, unique in the task (e.g. `S1`).
    pub name: String,
    /// Name of the gesteme performed in this state.
    pub gesteme: String,
}

/// Something the tool must not touch: a sphere.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Obstacle {
    /// Centre, m, base frame.
    pub center: Vec3,
    /// Radius, m.
    pub radius: f64,
}

/// A whole task file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TaskDescription {
    /// Format version; must equal [`TASK_FORMAT_VERSION`].
    pub version: u32,
    /// Human-readable name.
    pub name: String,
    /// Where the first state of a path starts, m, base frame.
    pub origin: Vec3,
    /// The gesteme vocabulary.
    pub gestemes: Vec<Gesteme>,
    /// The sub-tasks in their trained order; these are the task HMM's states.
    pub states: Vec<SubTask>,
    /// An object the tool must keep clear of, if any.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub obstacle: Option<Obstacle>,
}

/// What was wrong with a task file.
#[derive(Debug, thiserror::Error)]
pub enum TaskError {
    /// The file could not be read.
    #[error("cannot read task file {path}: {source}")]
    Io {
        /// The file.
        path: String,
        /// The cause.
        source: std::io::Error,
    },
    /// The JSON is malformed or does not match the format.
    #[error("{origin}: line {line}, column {column}: {message}")]
    Json {
        /// File name, or `<string>`.
        origin: String,
        /// 1-based line.
        line: usize,
        /// 1-based column.
        column: usize,
        /// serde_json's message.
        message: String,
    },
    /// The file's version is not the one this build reads.
    #[error("task format version {found} is not supported (this build reads version {expected})")]
    Version {
        /// What the file says.
        found: u32,
        /// What this build reads.
        expected: u32,
    },
    /// A primitive is degenerate or not finite.
    #[error("{what}: {why}")]
    Geometry {
        /// Which primitive.
        what: String,
        /// What is wrong.
        why: String,
    },
    /// Names are missing, repeated or refer to nothing; or an order is out of range.
    #[error("{0}")]
    Structure(String),
    /// No built-in task has this name.
    #[error("no built-in task named {0:?} (built in: planar, five_state, object3d)")]
    UnknownBuiltin(String),
    /// A `--task` argument that is neither a built-in task's name nor an existing file.
    #[error("{0}: neither a builtin task (planar, five_state, object3d) nor a task file")]
    NotFound(String),
}

/// The names of the built-in tasks ([`TaskDescription::builtin`]).
pub const BUILTIN_TASKS: [&str; 3] = ["planar", "five_state", "object3d"];

/// The most states a task may have: the capacity of the intent message.
pub const MAX_TASK_STATES: usize = 16;
/// The most gestemes a task may have: the capacity of the intent message.
pub const MAX_GESTEMES: usize = 32;

impl TaskDescription {
    /// Parses and validates a task from JSON text; `origin` names the source in errors.
    pub fn from_json_str(text: &str, origin: &str) -> Result<Self, TaskError> {
        let task: TaskDescription = serde_json::from_str(text).map_err(|e| TaskError::Json {
            origin: origin.to_string(),
            line: e.line(),
            column: e.column(),
            message: e.to_string(),
        })?;
        task.validated()
    }

    /// A built-in task by name ([`BUILTIN_TASKS`]), else the task file at that path: what
    /// every `--task` flag takes.
    pub fn builtin_or_file(name: &str) -> Result<Self, TaskError> {
        if BUILTIN_TASKS.contains(&name) {
            return Self::builtin(name);
        }
        let path = Path::new(name);
        if !path.exists() {
            return Err(TaskError::NotFound(name.to_string()));
        }
        Self::load(path)
    }

    /// Reads, parses and validates a task file.
    pub fn load(path: &Path) -> Result<Self, TaskError> {
        let text = std::fs::read_to_string(path).map_err(|source| TaskError::Io {
            path: path.display().to_string(),
            source,
        })?;
        Self::from_json_str(&text, &path.display().to_string())
    }

    /// One of the tasks shipped with the crate: `planar` (the paper's robot task
    /// l1, l2, c1, l2, c1, l1 on a table), `five_state` (the paper's synthetic task
    /// l1, c1, l2, c1, l3) and `object3d` (a 6-stage path around a sphere).
    pub fn builtin(name: &str) -> Result<Self, TaskError> {
        let text = match name {
            "planar" => include_str!("../tasks/planar.json"),
            "five_state" => include_str!("../tasks/five_state.json"),
            "object3d" => include_str!("../tasks/object3d.json"),
            other => return Err(TaskError::UnknownBuiltin(other.to_string())),
        };
        Self::from_json_str(text, &format!("builtin:{name}"))
    }

    /// Pretty JSON of the task.
    pub fn to_json(&self) -> String {
        serde_json::to_string_pretty(self).expect("a task always serialises")
    }

    fn validated(mut self) -> Result<Self, TaskError> {
        if self.version != TASK_FORMAT_VERSION {
            return Err(TaskError::Version {
                found: self.version,
                expected: TASK_FORMAT_VERSION,
            });
        }
        if !finite(self.origin) {
            return Err(TaskError::Structure("origin is not finite".into()));
        }
        if self.gestemes.is_empty() || self.gestemes.len() > MAX_GESTEMES {
            return Err(TaskError::Structure(format!(
                "a task needs 1 to {MAX_GESTEMES} gestemes, this one has {}",
                self.gestemes.len()
            )));
        }
        if self.states.is_empty() || self.states.len() > MAX_TASK_STATES {
            return Err(TaskError::Structure(format!(
                "a task needs 1 to {MAX_TASK_STATES} states, this one has {}",
                self.states.len()
            )));
        }
        for (i, g) in self.gestemes.iter_mut().enumerate() {
            g.shape = g.shape.validated(&format!("gesteme {:?} (#{i})", g.name))?;
        }
        for (i, g) in self.gestemes.iter().enumerate() {
            if self.gestemes[..i].iter().any(|o| o.name == g.name) {
                return Err(TaskError::Structure(format!(
                    "gesteme name {:?} is used twice",
                    g.name
                )));
            }
        }
        for (i, s) in self.states.iter().enumerate() {
            if self.states[..i].iter().any(|o| o.name == s.name) {
                return Err(TaskError::Structure(format!(
                    "state name {:?} is used twice",
                    s.name
                )));
            }
            if self.gesteme_index(&s.gesteme).is_none() {
                return Err(TaskError::Structure(format!(
                    "state {:?} performs gesteme {:?}, which the task does not define",
                    s.name, s.gesteme
                )));
            }
        }
        if let Some(o) = self.obstacle {
            if !(finite(o.center) && o.radius.is_finite() && o.radius > 0.0) {
                return Err(TaskError::Structure(
                    "obstacle centre must be finite and radius positive".into(),
                ));
            }
        }
        Ok(self)
    }

    /// Index of the gesteme called `name`.
    pub fn gesteme_index(&self, name: &str) -> Option<usize> {
        self.gestemes.iter().position(|g| g.name == name)
    }

    /// Index of the gesteme state `state` performs. Panics if `state` is out of range.
    pub fn gesteme_of_state(&self, state: usize) -> usize {
        self.gesteme_index(&self.states[state].gesteme)
            .expect("validated task: every state's gesteme exists")
    }

    /// The path of the states in their trained order.
    pub fn trained_path(&self) -> TaskPath {
        let order: Vec<usize> = (0..self.states.len()).collect();
        self.path(&order)
            .expect("the trained order is always valid")
    }

    /// The path of the states in `order` (state indices, repeats allowed), laid head to tail
    /// from `origin`.
    pub fn path(&self, order: &[usize]) -> Result<TaskPath, TaskError> {
        if order.is_empty() {
            return Err(TaskError::Structure(
                "an order needs at least one state".into(),
            ));
        }
        let mut at = self.origin;
        let mut s_start = 0.0;
        let mut segments = Vec::with_capacity(order.len());
        for &state in order {
            if state >= self.states.len() {
                return Err(TaskError::Structure(format!(
                    "order names state #{state}, the task has {} states",
                    self.states.len()
                )));
            }
            let gesteme = self.gesteme_of_state(state);
            let shape = self.gestemes[gesteme].shape;
            let primitive = shape.translated(sub(at, shape.start()));
            at = primitive.end();
            segments.push(PathSegment {
                state,
                gesteme,
                primitive,
                s_start,
            });
            s_start += primitive.length();
        }
        Ok(TaskPath {
            segments,
            length: s_start,
        })
    }

    /// Parses an order written as state names separated by commas (`S1,S2,S6`) or as
    /// 0-based indices (`0,1,5`).
    pub fn parse_order(&self, text: &str) -> Result<Vec<usize>, TaskError> {
        text.split(',')
            .map(|item| {
                let item = item.trim();
                if let Some(i) = self.states.iter().position(|s| s.name == item) {
                    return Ok(i);
                }
                match item.parse::<usize>() {
                    Ok(i) if i < self.states.len() => Ok(i),
                    _ => Err(TaskError::Structure(format!(
                        "{item:?} is neither a state name nor a state index below {}",
                        self.states.len()
                    ))),
                }
            })
            .collect()
    }
}

/// One placed state of a path.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PathSegment {
    /// Index into [`TaskDescription::states`].
    pub state: usize,
    /// Index into [`TaskDescription::gestemes`].
    pub gesteme: usize,
    /// The gesteme's shape where it stands on this path.
    pub primitive: Primitive,
    /// Arc length along the whole path where this segment starts, m.
    pub s_start: f64,
}

/// A sequence of placed primitives, parametrised by arc length.
#[derive(Debug, Clone, PartialEq)]
pub struct TaskPath {
    segments: Vec<PathSegment>,
    length: f64,
}

impl TaskPath {
    /// The placed states, in order.
    pub fn segments(&self) -> &[PathSegment] {
        &self.segments
    }

    /// Total arc length, m.
    pub fn length(&self) -> f64 {
        self.length
    }

    /// Index of the segment that holds arc length `s` (clamped to the path).
    pub fn segment_index_at(&self, s: f64) -> usize {
        // The segment whose start is the last one ≤ s.
        let idx = self.segments.partition_point(|seg| seg.s_start <= s);
        idx.saturating_sub(1).min(self.segments.len() - 1)
    }

    /// The point at arc length `s` along the whole path (clamped).
    pub fn point_at(&self, s: f64) -> Vec3 {
        let seg = &self.segments[self.segment_index_at(s)];
        seg.primitive.point_at(s - seg.s_start)
    }

    /// The unit tangent at arc length `s` along the whole path (clamped).
    pub fn tangent_at(&self, s: f64) -> Vec3 {
        let seg = &self.segments[self.segment_index_at(s)];
        seg.primitive.tangent_at(s - seg.s_start)
    }

    /// The distance from `q` to the nearest point of the path, m (allocation-free).
    pub fn distance_to(&self, q: Vec3) -> f64 {
        self.segments
            .iter()
            .map(|seg| seg.primitive.distance_to(q))
            .fold(f64::INFINITY, f64::min)
    }
}

// Small vector helpers: the contract stays free of a linear-algebra dependency.

/// a − b.
pub fn sub(a: Vec3, b: Vec3) -> Vec3 {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}
/// a + b.
pub fn add(a: Vec3, b: Vec3) -> Vec3 {
    [a[0] + b[0], a[1] + b[1], a[2] + b[2]]
}
/// k·a.
pub fn scale(a: Vec3, k: f64) -> Vec3 {
    [a[0] * k, a[1] * k, a[2] * k]
}
/// a · b.
pub fn dot(a: Vec3, b: Vec3) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}
/// a × b.
pub fn cross(a: Vec3, b: Vec3) -> Vec3 {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}
/// |a|.
pub fn norm(a: Vec3) -> f64 {
    dot(a, a).sqrt()
}
/// a / |a|, or zero for a zero vector.
pub fn normalized(a: Vec3) -> Vec3 {
    let n = norm(a);
    if n > 0.0 {
        scale(a, 1.0 / n)
    } else {
        [0.0; 3]
    }
}
fn finite(a: Vec3) -> bool {
    a.iter().all(|v| v.is_finite())
}

#[cfg(test)]
mod tests {

    #[test]
    fn distance_to_a_primitive_equals_the_densest_sampling() {
        let mut worst = 0.0f64;
        let mut arcs = 0;
        for name in ["planar", "five_state", "object3d"] {
            let path = TaskDescription::builtin(name).unwrap().trained_path();
            arcs += path
                .segments()
                .iter()
                .filter(|s| matches!(s.primitive, Primitive::Arc { .. }))
                .count();
            for (k, q) in [
                [-0.45, 0.0, 0.15],
                [-0.52, 0.07, 0.18],
                [-0.40, -0.1, 0.10],
                [-0.6, 0.2, 0.3],
                [-0.47, -0.05, 0.151],
            ]
            .into_iter()
            .enumerate()
            {
                for seg in path.segments() {
                    let p = seg.primitive;
                    let n = 20_000;
                    let sampled = (0..=n)
                        .map(|i| norm(sub(q, p.point_at(p.length() * i as f64 / n as f64))))
                        .fold(f64::INFINITY, f64::min);
                    let exact = p.distance_to(q);
                    assert!(exact <= sampled + 1e-12, "point {k}: {exact} > {sampled}");
                    worst = worst.max(sampled - exact);
                }
            }
        }
        assert!(arcs > 0);
        // Sampling at length/20000 overestimates by at most a few µm.
        assert!(worst < 1e-5, "{worst}");
    }

    use super::*;
    use std::f64::consts::PI;

    fn close(a: Vec3, b: Vec3) -> bool {
        norm(sub(a, b)) < 1e-9
    }

    #[test]
    fn a_task_argument_is_a_builtin_name_or_a_file() {
        assert_eq!(
            TaskDescription::builtin_or_file("planar").unwrap(),
            TaskDescription::builtin("planar").unwrap()
        );
        let dir = std::env::temp_dir().join(format!("task-arg-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let file = dir.join("planar.json");
        std::fs::write(&file, TaskDescription::builtin("planar").unwrap().to_json()).unwrap();
        let loaded = TaskDescription::builtin_or_file(file.to_str().unwrap()).unwrap();
        assert_eq!(
            loaded.states,
            TaskDescription::builtin("planar").unwrap().states
        );
        let err = TaskDescription::builtin_or_file("plannar")
            .unwrap_err()
            .to_string();
        assert_eq!(
            err,
            "plannar: neither a builtin task (planar, five_state, object3d) nor a task file"
        );
        std::fs::remove_dir_all(&dir).ok();
    }

    #[test]
    fn builtin_tasks_load_and_paths_are_continuous() {
        for name in ["planar", "five_state", "object3d"] {
            let task = TaskDescription::builtin(name).unwrap();
            let path = task.trained_path();
            assert!(close(path.point_at(0.0), task.origin), "{name}");
            for pair in path.segments().windows(2) {
                assert!(close(pair[0].primitive.end(), pair[1].primitive.start()));
                assert!(
                    (pair[0].s_start + pair[0].primitive.length() - pair[1].s_start).abs() < 1e-12
                );
            }
            // Round trip through JSON.
            let again = TaskDescription::from_json_str(&task.to_json(), "rt").unwrap();
            assert_eq!(again, task);
        }
    }

    #[test]
    fn arc_geometry_matches_hand_values() {
        // Quarter circle of radius 2 about +z from (2,0,0): ends at (0,2,0).
        let arc = Primitive::Arc {
            center: [0.0; 3],
            start: [2.0, 0.0, 0.0],
            normal: [0.0, 0.0, 1.0],
            sweep: PI / 2.0,
        };
        assert!((arc.length() - PI).abs() < 1e-12);
        assert!(close(arc.end(), [0.0, 2.0, 0.0]));
        assert!(close(arc.tangent_at(0.0), [0.0, 1.0, 0.0]));
        assert!(close(arc.tangent_at(arc.length()), [-1.0, 0.0, 0.0]));
        let pts = arc.sample(0.1);
        assert!(close(pts[0], [2.0, 0.0, 0.0]) && close(*pts.last().unwrap(), arc.end()));
    }

    #[test]
    fn obstacle_clearance_of_object3d_path() {
        let task = TaskDescription::builtin("object3d").unwrap();
        let obstacle = task.obstacle.unwrap();
        let path = task.trained_path();
        let n = 2000;
        let min = (0..=n)
            .map(|i| {
                norm(sub(
                    path.point_at(path.length() * i as f64 / n as f64),
                    obstacle.center,
                ))
            })
            .fold(f64::INFINITY, f64::min);
        assert!(min > obstacle.radius + 0.02, "clearance {min}");
    }

    #[test]
    fn bad_files_are_refused_with_a_reason() {
        let good = TaskDescription::builtin("planar").unwrap().to_json();
        let cases = [
            (good.replace("\"version\": 1", "\"version\": 9"), "version"),
            (
                good.replacen("\"gesteme\": \"l1\"", "\"gesteme\": \"zz\"", 1),
                "does not define",
            ),
            ("{".to_string(), "line"),
            (good.replacen("\"sweep\": ", "\"sweep\": -", 1), "sweep"),
        ];
        for (text, needle) in cases {
            let err = TaskDescription::from_json_str(&text, "t.json")
                .unwrap_err()
                .to_string();
            assert!(err.contains(needle), "{err:?} should mention {needle:?}");
        }
        assert!(TaskDescription::builtin("nope").is_err());
    }

    #[test]
    fn orders_parse_and_lay_out() {
        let task = TaskDescription::builtin("planar").unwrap();
        let order = task.parse_order("S1,S2,S3,S6,S5,S4").unwrap();
        assert_eq!(order, vec![0, 1, 2, 5, 4, 3]);
        let path = task.path(&order).unwrap();
        assert_eq!(
            path.segments()[3].gesteme,
            task.gesteme_index("l1").unwrap()
        );
        assert!(task.parse_order("S1,S9").is_err());
        assert_eq!(path.segment_index_at(-1.0), 0);
        assert_eq!(path.segment_index_at(1e9), 5);
    }
}
