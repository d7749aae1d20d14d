//! The operator's plan: sub-tasks in order, deviations, repetition, and what is refused.

use crate::synthetic::SynthError;
use shm_types::task::{TaskDescription, TaskError, Vec3};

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
