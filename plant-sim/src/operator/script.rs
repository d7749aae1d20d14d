//! The operator's plan: sub-tasks in order, deviations, repetition, and what is refused.

use crate::synthetic::SynthError;
use shm_types::task::{cross, norm, normalized, scale, sub, TaskDescription, TaskError, Vec3};

/// A planned excursion off the path within one sub-task.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Deviation {
    /// Where on the sub-task the operator leaves the path, as a fraction of its length.
    pub leave_at: f64,
    /// Where the operator is back on the path, as a fraction (> `leave_at`).
    pub return_at: f64,
    /// How far off the path the excursion goes, and in which direction, m (base frame).
    pub offset: Vec3,
}

impl Deviation {
    /// A detour `side` metres to the left of sub-task `entry` of `script` (negative: to the
    /// right), from `leave_at` to `return_at` of it: the offset is square to the chord
    /// between the leave and rejoin points, in the task's plane. So the same flag means a
    /// sideways detour on any task; a fixed base-frame offset (`offset` itself) runs along a
    /// sub-task that happens to point that way, past its end and round the corner.
    ///
    /// "Left" is seen from above: the plane's normal is taken pointing up (+z of the base
    /// frame), and a path in no one plane, or in a vertical one, uses +z itself (a chord
    /// along z has no left: refused). The fractions are checked when the operator is built.
    pub fn sideways(
        task: &TaskDescription,
        script: &Script,
        entry: usize,
        leave_at: f64,
        return_at: f64,
        side: f64,
    ) -> Result<Deviation, ScriptError> {
        let why = |why| ScriptError::Deviation { entry, why };
        let order: Vec<usize> = script.entries.iter().map(|e| e.state).collect();
        let path = task.path(&order)?;
        let seg = path
            .segments()
            .get(entry)
            .ok_or(why("the script has no such entry"))?;
        if !side.is_finite() || side == 0.0 {
            return Err(why("the sideways offset must be finite and non-zero"));
        }
        let at = |f: f64| path.point_at(seg.s_start + f.clamp(0.0, 1.0) * seg.primitive.length());
        let chord = sub(at(return_at), at(leave_at));
        let up = [0.0, 0.0, 1.0];
        let normal = crate::synthetic::planar_normal(&path)
            .map(normalized)
            .filter(|n| n[2].abs() > 1e-6)
            .map_or(up, |n| if n[2] < 0.0 { scale(n, -1.0) } else { n });
        if norm(chord) <= 1e-9 {
            return Err(why(
                "the leave and rejoin points coincide: no direction to be left of",
            ));
        }
        let left = cross(normal, chord);
        if norm(left) <= 1e-6 * norm(chord) {
            return Err(why(
                "the sub-task runs straight up or down there: it has no left",
            ));
        }
        Ok(Deviation {
            leave_at,
            return_at,
            offset: scale(normalized(left), side),
        })
    }
}

/// One entry of a script: a sub-task, optionally with a deviation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ScriptEntry {
    /// Index of the task state performed.
    pub state: usize,
    /// An excursion during it, if any.
    pub deviation: Option<Deviation>,
}

/// The operator's plan: sub-tasks in order, and whether to start over at the end.
#[derive(Debug, Clone, PartialEq)]
pub struct Script {
    /// The sub-tasks in the order performed.
    pub entries: Vec<ScriptEntry>,
    /// Start over (after returning to the start) when done.
    pub repeat: bool,
}

impl Script {
    /// The task's states in their trained order, no deviations, repeating.
    pub fn trained(task: &TaskDescription) -> Script {
        Self::in_order(&(0..task.states.len()).collect::<Vec<_>>())
    }

    /// The states in `order`, no deviations, repeating.
    pub fn in_order(order: &[usize]) -> Script {
        Script {
            entries: order
                .iter()
                .map(|&state| ScriptEntry {
                    state,
                    deviation: None,
                })
                .collect(),
            repeat: true,
        }
    }

    /// The same script with a deviation during entry `entry`.
    pub fn with_deviation(mut self, entry: usize, deviation: Deviation) -> Script {
        if let Some(e) = self.entries.get_mut(entry) {
            e.deviation = Some(deviation);
        }
        self
    }
}

/// What was wrong with a script.
#[derive(Debug, thiserror::Error)]
pub enum ScriptError {
    /// The script names no sub-task, or a state the task lacks.
    #[error(transparent)]
    Task(#[from] TaskError),
    /// The operator's parameters were refused.
    #[error(transparent)]
    Operator(#[from] SynthError),
    /// A deviation's fractions or offset are out of range.
    #[error("deviation of script entry {entry}: {why}")]
    Deviation {
        /// 0-based entry.
        entry: usize,
        /// What is wrong.
        why: &'static str,
    },
    /// A hand parameter is not finite and positive.
    #[error("hand parameter {0} must be finite and positive")]
    Hand(&'static str),
}
