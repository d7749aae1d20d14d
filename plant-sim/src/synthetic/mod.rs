//! The paper's synthetic operator (the paper §4; docs/EXPERIMENTS.md) and random gesteme sets.
//!
//! **The motion rule.** At the current position `q` the operator picks a target point `p` on
//! the reference path that is farther than ξ from `q`, searching forward from its progress
//! along the path (never backwards, so a circle that comes back near itself is not cut
//! short). Its direction of motion is the average of the unit direction towards `p` and its
//! current direction, plus a random error κ·Γ per component, Γ ~ N(0, 1); it then steps
//! δ·(1 + 2κΓ) along that direction (normalised first; a fresh Γ).
//!
//! *Reading of the paper:* the text says Γ ~ N(μ = 1, σ = 1). A mean of 1 would add a
//! constant bias (1, 1, 1)·κ to every direction and lengthen every step by 2κ on average,
//! which is not noise; we read it as μ = 0, σ = 1. A step whose length `δ·(1 + 2κΓ)` comes
//! out negative (Γ < −1/(2κ), rare below κ = 0.3) is clamped to zero: the operator does not
//! walk backwards.
//!
//! The rule is written once, as [`SyntheticOperator::next`], which takes the *current*
//! position: the offline data writer feeds it its own last position, the closed loop's
//! scripted hand feeds it the measured tool position.
//!
//! ```
//! use plant_sim::synthetic::{OperatorParams, SyntheticOperator, walk};
//! use shm_types::task::Primitive;
//! let line = Primitive::Line { start: [0.0; 3], end: [1.5, 0.0, 0.0] };
//! let mut op = SyntheticOperator::new(OperatorParams::paper(), 7).unwrap();
//! let samples = walk(&mut op, &line, line.start());
//! assert!(samples.len() > 20);
//! // Low noise: every sample stays near the line.
//! assert!(samples.iter().all(|s| s.point[1].abs() < 0.3));
//! ```
//!
//! **Random gesteme sets.** [`random_gestemes`] draws a set of line, circle or mixed
//! gestemes in 2D (the xy plane) or 3D from a seed, in the paper's synthetic units (δ = 0.05
//! per step). The ranges are in [`GestemeRanges`]; see its fields.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;
use shm_types::task::{
    add, dot, norm, normalized, scale, sub, Gesteme, Primitive, TaskDescription, TaskError,
    TaskPath, Vec3,
};

/// Something the operator can follow: a curve parametrised by arc length.
pub trait ReferencePath {
    /// Total arc length, m (or synthetic units).
    fn length(&self) -> f64;
    /// The point at arc length `s` (clamped to `[0, length]`).
    fn point_at(&self, s: f64) -> Vec3;
}

impl ReferencePath for Primitive {
    fn length(&self) -> f64 {
        Primitive::length(self)
    }
    fn point_at(&self, s: f64) -> Vec3 {
        Primitive::point_at(self, s)
    }
}

impl ReferencePath for TaskPath {
    fn length(&self) -> f64 {
        TaskPath::length(self)
    }
    fn point_at(&self, s: f64) -> Vec3 {
        TaskPath::point_at(self, s)
    }
}

/// The operator's parameters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OperatorParams {
    /// δ: the nominal step length (paper: 0.05 synthetic units; metres in a task).
    pub step: f64,
    /// κ: the noise level (paper: 0.15 by default, 0.2 in some experiments).
    pub noise: f64,
    /// ξ: a target must be farther than this from the current position. Default 2δ: near
    /// enough that the operator follows the curve, far enough that the target is always
    /// ahead of a full step.
    pub lookahead: f64,
    /// When set, the direction noise is projected onto the plane with this normal, so an
    /// operator on a planar path (a 2D gesteme, a task on a board) stays in its plane.
    pub noise_plane_normal: Option<Vec3>,
    /// Arc-length resolution of the forward searches for the target and the operator's own
    /// position on the path. Default δ/8.
    pub search_resolution: f64,
}

impl OperatorParams {
    /// The paper's values: δ = 0.05, κ = 0.15, ξ = 2δ, noise in all components.
    pub fn paper() -> Self {
        Self::with_step(0.05, 0.15)
    }

    /// Step δ and noise κ, with ξ = 2δ and a search resolution of δ/8.
    pub fn with_step(step: f64, noise: f64) -> Self {
        OperatorParams {
            step,
            noise,
            lookahead: 2.0 * step,
            noise_plane_normal: None,
            search_resolution: step / 8.0,
        }
    }

    /// Checks that every parameter is finite and positive (κ may be 0).
    pub fn validate(&self) -> Result<(), SynthError> {
        let positive = |name: &'static str, v: f64| {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(SynthError::Parameter { name, value: v })
            }
        };
        positive("step", self.step)?;
        positive("lookahead", self.lookahead)?;
        positive("search_resolution", self.search_resolution)?;
        if !(self.noise.is_finite() && self.noise >= 0.0) {
            return Err(SynthError::Parameter {
                name: "noise",
                value: self.noise,
            });
        }
        if let Some(n) = self.noise_plane_normal {
            if !(n.iter().all(|v| v.is_finite()) && norm(n) > 1e-9) {
                return Err(SynthError::Parameter {
                    name: "noise_plane_normal",
                    value: norm(n),
                });
            }
        }
        Ok(())
    }
}

/// What was wrong with a synthetic-data request.
#[derive(Debug, thiserror::Error)]
pub enum SynthError {
    /// A parameter is non-finite or out of range.
    #[error("operator parameter {name} = {value} is out of range")]
    Parameter {
        /// Which parameter.
        name: &'static str,
        /// Its value.
        value: f64,
    },
    /// The dimension is neither 2 nor 3.
    #[error("dimension {0} is not supported (2 or 3)")]
    Dimension(usize),
    /// A gesteme set must have at least one gesteme, and at most 100 (names g00…g99).
    #[error("a gesteme set needs 1 to 100 gestemes, {0} were asked for")]
    GestemeCount(usize),
    /// The task or order is invalid.
    #[error(transparent)]
    Task(#[from] TaskError),
}

/// One decision of the operator.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OperatorStep {
    /// The target point on the path, farther than ξ from the position (or the path's end).
    pub target: Vec3,
    /// Arc length of the target.
    pub target_s: f64,
    /// Unit direction of motion, noise included.
    pub direction: Vec3,
    /// Step length δ·(1 + 2κΓ), ≥ 0.
    pub length: f64,
    /// Arc length of the point of the path nearest the position (searched forward only).
    pub position_s: f64,
    /// The position is within ξ of the path's end: the gesteme or task is done.
    pub finished: bool,
}

impl OperatorStep {
    /// The position after taking this step from `q`.
    pub fn apply(&self, q: Vec3) -> Vec3 {
        add(q, scale(self.direction, self.length))
    }
}

/// The paper's simulated operator: state (progress, current direction) and its noise source.
#[derive(Debug, Clone)]
pub struct SyntheticOperator {
    params: OperatorParams,
    plane_normal: Option<Vec3>,
    rng: ChaCha8Rng,
    /// Arc length of the last target; the next search starts here.
    progress: f64,
    /// Arc length of the nearest path point to the last position.
    position_s: f64,
    /// Current direction of motion (unit), or zero before the first step.
    direction: Vec3,
}

impl SyntheticOperator {
    /// An operator at the start of a path, noise from `seed` (ChaCha8).
    pub fn new(params: OperatorParams, seed: u64) -> Result<Self, SynthError> {
        Self::from_rng(params, ChaCha8Rng::seed_from_u64(seed))
    }

    /// An operator drawing its noise from `rng` (e.g. one stream of a seeded generator).
    pub fn from_rng(params: OperatorParams, rng: ChaCha8Rng) -> Result<Self, SynthError> {
        params.validate()?;
        Ok(SyntheticOperator {
            params,
            plane_normal: params.noise_plane_normal.map(normalized),
            rng,
            progress: 0.0,
            position_s: 0.0,
            direction: [0.0; 3],
        })
    }

    /// The parameters.
    pub fn params(&self) -> &OperatorParams {
        &self.params
    }

    /// Starts over at arc length `s` of a path (a new gesteme, a new sub-task, a return
    /// after a deviation), forgetting the current direction when `forget_direction`.
    pub fn restart_at(&mut self, s: f64, forget_direction: bool) {
        self.progress = s.max(0.0);
        self.position_s = s.max(0.0);
        if forget_direction {
            self.direction = [0.0; 3];
        }
    }

    /// Arc length of the last target.
    pub fn progress(&self) -> f64 {
        self.progress
    }

    /// Arc length of the path point nearest the last position.
    pub fn position_s(&self) -> f64 {
        self.position_s
    }

    /// The operator's decision at position `q` on `path`: advances its progress and its
    /// current direction, draws the noise. Allocation-free; bounded work (the forward
    /// searches cover about ξ + the distance moved since the last call).
    pub fn next(&mut self, path: &impl ReferencePath, q: Vec3) -> OperatorStep {
        let p = &self.params;
        let length = path.length();
        let h = p.search_resolution;

        // Own position on the path: nearest point in [position_s, progress + ξ], forward only.
        let window_end = (self.progress + p.lookahead + p.step).min(length);
        let mut best_s = self.position_s;
        let mut best_d = norm(sub(path.point_at(best_s), q));
        let mut s = self.position_s;
        while s < window_end {
            s = (s + h).min(window_end);
            let d = norm(sub(path.point_at(s), q));
            if d < best_d {
                best_d = d;
                best_s = s;
            }
        }
        self.position_s = best_s;

        // Target: the first point at or after the progress farther than ξ from q.
        let mut target_s = self.progress.max(self.position_s);
        let mut target = path.point_at(target_s);
        while norm(sub(target, q)) <= p.lookahead && target_s < length {
            target_s = (target_s + h).min(length);
            target = path.point_at(target_s);
        }
        self.progress = target_s;
        let to_target = sub(target, q);
        let finished = target_s >= length && norm(to_target) <= p.lookahead;

        let towards = normalized(to_target);
        let current = if norm(self.direction) > 0.0 {
            self.direction
        } else {
            towards
        };
        let mut d = scale(add(towards, current), 0.5);
        let mut noise = [0.0; 3];
        for n in noise.iter_mut() {
            let gamma: f64 = self.rng.sample(StandardNormal);
            *n = p.noise * gamma;
        }
        if let Some(n) = self.plane_normal {
            noise = sub(noise, scale(n, dot(noise, n)));
        }
        d = add(d, noise);
        let mut direction = normalized(d);
        if norm(direction) == 0.0 {
            // The target lies exactly behind the current direction and the noise cancelled
            // the rest: head for the target.
            direction = towards;
        }
        let gamma: f64 = self.rng.sample(StandardNormal);
        let step_len = (p.step * (1.0 + 2.0 * p.noise * gamma)).max(0.0);
        if norm(direction) > 0.0 {
            self.direction = direction;
        }
        OperatorStep {
            target,
            target_s,
            direction,
            length: step_len,
            position_s: best_s,
            finished,
        }
    }
}

/// One sample of an operator's walk.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WalkSample {
    /// The operator's position.
    pub point: Vec3,
    /// Arc length of the path point nearest to it (forward search).
    pub position_s: f64,
}

/// Walks `op` along `path` from `start` until it finishes, the start point included.
/// At most `20·length/δ + 100` steps, so a walk always ends.
pub fn walk(op: &mut SyntheticOperator, path: &impl ReferencePath, start: Vec3) -> Vec<WalkSample> {
    let max_steps = (20.0 * path.length() / op.params.step) as usize + 100;
    let mut q = start;
    let mut out = Vec::with_capacity(max_steps.min(4096));
    out.push(WalkSample {
        point: q,
        position_s: op.position_s(),
    });
    for _ in 0..max_steps {
        let step = op.next(path, q);
        if step.finished {
            break;
        }
        q = step.apply(q);
        // The position's arc length is found on the next decision; record the nearest one
        // now so each sample is labelled where it stands.
        out.push(WalkSample {
            point: q,
            position_s: nearest_forward(path, q, step.position_s, step.target_s, op.params),
        });
    }
    out
}

/// The nearest path point to `q` in `[from, to + δ]` (arc length).
fn nearest_forward(
    path: &impl ReferencePath,
    q: Vec3,
    from: f64,
    to: f64,
    p: OperatorParams,
) -> f64 {
    let end = (to + p.step).min(path.length());
    let (mut best_s, mut best_d) = (from, norm(sub(path.point_at(from), q)));
    let mut s = from;
    while s < end {
        s = (s + p.search_resolution).min(end);
        let d = norm(sub(path.point_at(s), q));
        if d < best_d {
            best_d = d;
            best_s = s;
        }
    }
    best_s
}

mod gestemes;
pub use gestemes::{
    gesteme_name, gesteme_set_task, planar_normal, random_gestemes, GestemeKind, GestemeRanges,
};

/// A labelled synthetic sequence: points and, per point, the gesteme and the task state.
#[derive(Debug, Clone, PartialEq)]
pub struct LabelledSequence {
    /// The operator's positions, in time order.
    pub points: Vec<Vec3>,
    /// Per point, the index of the gesteme being performed.
    pub gestemes: Vec<usize>,
    /// Per point, the index of the task state (for isolated gestemes: the gesteme index).
    pub states: Vec<usize>,
}

/// `samples` noisy performances of each gesteme (gesteme-major order), sequence `k` drawing
/// its noise from stream `k` of ChaCha8 seeded with `seed`, so each sequence is fixed by
/// (seed, its index) alone. A 2D set (all shapes with z = 0) keeps its noise in the xy plane.
pub fn gesteme_sequences(
    gestemes: &[Gesteme],
    samples: usize,
    params: OperatorParams,
    seed: u64,
) -> Result<Vec<LabelledSequence>, SynthError> {
    params.validate()?;
    let flat = gestemes.iter().all(|g| match g.shape {
        Primitive::Line { start, end } => start[2] == 0.0 && end[2] == 0.0,
        Primitive::Arc { center, start, .. } => center[2] == 0.0 && start[2] == 0.0,
    });
    let mut params = params;
    if flat && params.noise_plane_normal.is_none() {
        params.noise_plane_normal = Some([0.0, 0.0, 1.0]);
    }
    let mut out = Vec::with_capacity(gestemes.len() * samples);
    for (g, gesteme) in gestemes.iter().enumerate() {
        for k in 0..samples {
            let mut rng = ChaCha8Rng::seed_from_u64(seed);
            rng.set_stream((g * samples + k) as u64);
            let mut op = SyntheticOperator::from_rng(params, rng)?;
            let walked = walk(&mut op, &gesteme.shape, gesteme.shape.start());
            let n = walked.len();
            out.push(LabelledSequence {
                points: walked.iter().map(|w| w.point).collect(),
                gestemes: vec![g; n],
                states: vec![g; n],
            });
        }
    }
    Ok(out)
}

/// `runs` noisy performances of `task` along the states in `order`, each labelled per point
/// with the state (segment) it stands in and that state's gesteme. Run `k` draws from stream
/// `k` of ChaCha8 seeded with `seed`. A planar task keeps its noise in its plane.
pub fn task_runs(
    task: &TaskDescription,
    order: &[usize],
    runs: usize,
    params: OperatorParams,
    seed: u64,
) -> Result<Vec<LabelledSequence>, SynthError> {
    params.validate()?;
    let path = task.path(order)?;
    let mut params = params;
    if params.noise_plane_normal.is_none() {
        params.noise_plane_normal = planar_normal(&path);
    }
    let mut out = Vec::with_capacity(runs);
    for k in 0..runs {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        rng.set_stream(k as u64);
        let mut op = SyntheticOperator::from_rng(params, rng)?;
        let walked = walk(&mut op, &path, path.point_at(0.0));
        let segs = path.segments();
        let idx: Vec<usize> = walked
            .iter()
            .map(|w| path.segment_index_at(w.position_s))
            .collect();
        out.push(LabelledSequence {
            points: walked.iter().map(|w| w.point).collect(),
            gestemes: idx.iter().map(|&i| segs[i].gesteme).collect(),
            states: idx.iter().map(|&i| segs[i].state).collect(),
        });
    }
    Ok(out)
}

/// Writes sequences as the recognizer CLI's labelled CSV: a header row, then one row per
/// point, rows of a sequence contiguous and in time order, `sequence` numbered from 0.
///
/// Columns: `sequence,label,x,y` (`dim` 2) or `sequence,label,x,y,z` (`dim` 3) for isolated
/// gestemes; `sequence,label,state,x,y,z` when `state_names` is given (task runs; `label` is
/// the gesteme, `state` the task state). Coordinates are written with Rust's shortest
/// round-trip formatting, so a file is fixed by its inputs bit for bit.
pub fn write_csv(
    out: &mut impl std::io::Write,
    sequences: &[LabelledSequence],
    gesteme_names: &[String],
    state_names: Option<&[String]>,
    dim: usize,
) -> std::io::Result<()> {
    let dim = if state_names.is_some() { 3 } else { dim };
    let axes = &["x", "y", "z"][..dim];
    write!(out, "sequence,label")?;
    if state_names.is_some() {
        write!(out, ",state")?;
    }
    writeln!(out, ",{}", axes.join(","))?;
    for (k, seq) in sequences.iter().enumerate() {
        for (i, p) in seq.points.iter().enumerate() {
            write!(out, "{k},{}", gesteme_names[seq.gestemes[i]])?;
            if let Some(states) = state_names {
                write!(out, ",{}", states[seq.states[i]])?;
            }
            for v in &p[..dim] {
                write!(out, ",{v}")?;
            }
            writeln!(out)?;
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::PI;

    fn distance_to_line(q: Vec3, a: Vec3, b: Vec3) -> f64 {
        let ab = sub(b, a);
        let t = (dot(sub(q, a), ab) / dot(ab, ab)).clamp(0.0, 1.0);
        norm(sub(q, add(a, scale(ab, t))))
    }

    #[test]
    fn noiseless_operator_follows_a_line_exactly_and_ends_near_its_end() {
        let line = Primitive::Line {
            start: [0.0; 3],
            end: [1.0, 1.0, 0.0],
        };
        let mut op = SyntheticOperator::new(OperatorParams::with_step(0.05, 0.0), 1).unwrap();
        let w = walk(&mut op, &line, line.start());
        for s in &w {
            assert!(distance_to_line(s.point, line.start(), line.end()) < 1e-9);
        }
        let last = w.last().unwrap().point;
        assert!(norm(sub(last, line.end())) <= 0.1 + 1e-9, "{last:?}");
        // √2 / 0.05 ≈ 28 steps, minus the last ξ.
        assert!((24..=30).contains(&w.len()), "{}", w.len());
    }

    #[test]
    fn operator_follows_a_circle_forward_without_cutting_it_short() {
        // Nearly closed circle: a backward search would jump to the end at once.
        let arc = Primitive::Arc {
            center: [0.0, 0.5, 0.0],
            start: [0.0; 3],
            normal: [0.0, 0.0, 1.0],
            sweep: 1.9 * PI,
        };
        let mut op = SyntheticOperator::new(OperatorParams::paper(), 3).unwrap();
        let w = walk(&mut op, &arc, arc.start());
        assert!(w.len() as f64 > 0.7 * arc.length() / 0.05, "{}", w.len());
        let s: Vec<f64> = w.iter().map(|x| x.position_s).collect();
        assert!(s.windows(2).all(|p| p[1] >= p[0]), "never backwards");
        assert!(*s.last().unwrap() > 0.9 * arc.length());
        for x in &w {
            let r = norm(sub(x.point, [0.0, 0.5, 0.0]));
            assert!((r - 0.5).abs() < 0.2, "radius {r}");
        }
    }

    #[test]
    fn same_seed_same_walk_other_seed_other_walk() {
        let line = Primitive::Line {
            start: [0.0; 3],
            end: [0.0, 0.0, 2.0],
        };
        let run = |seed| {
            let mut op = SyntheticOperator::new(OperatorParams::paper(), seed).unwrap();
            walk(&mut op, &line, line.start())
        };
        assert_eq!(run(5), run(5));
        assert_ne!(run(5), run(6));
    }

    #[test]
    fn noise_stays_in_the_plane_when_asked() {
        let arc = Primitive::Arc {
            center: [0.5, 0.0, 0.0],
            start: [0.0; 3],
            normal: [0.0, 0.0, -1.0],
            sweep: PI,
        };
        let mut params = OperatorParams::with_step(0.05, 0.4);
        params.noise_plane_normal = Some([0.0, 0.0, 2.0]);
        let mut op = SyntheticOperator::new(params, 11).unwrap();
        assert!(walk(&mut op, &arc, arc.start())
            .iter()
            .all(|s| s.point[2] == 0.0));
    }

    #[test]
    fn bad_parameters_are_refused() {
        for p in [
            OperatorParams::with_step(f64::NAN, 0.1),
            OperatorParams::with_step(0.05, -0.1),
            OperatorParams::with_step(0.0, 0.1),
        ] {
            assert!(SyntheticOperator::new(p, 0).is_err());
        }
        assert!(random_gestemes(GestemeKind::Line, 4, 3, 0).is_err());
        assert!(random_gestemes(GestemeKind::Line, 2, 0, 0).is_err());
    }

    #[test]
    fn task_runs_label_every_state_in_order() {
        let task = TaskDescription::builtin("five_state").unwrap();
        let order: Vec<usize> = (0..task.states.len()).collect();
        let runs = task_runs(&task, &order, 3, OperatorParams::with_step(0.005, 0.15), 4).unwrap();
        for run in &runs {
            // States appear in the trained order, each for a while, never going back.
            let mut seen = vec![run.states[0]];
            for &s in &run.states {
                if s != *seen.last().unwrap() {
                    seen.push(s);
                }
            }
            assert_eq!(seen, order);
            for (s, g) in run.states.iter().zip(&run.gestemes) {
                assert_eq!(*g, task.gesteme_of_state(*s));
            }
        }
        assert_ne!(runs[0], runs[1]);
    }
}
