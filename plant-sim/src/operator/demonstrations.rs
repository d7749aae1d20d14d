//! Demonstrations as the closed loop makes them: the scripted hand pulling an
//! admittance-controlled tool (v = c·F), recorded while it follows the path.

use super::{all_positive, HandParams, Operator, OperatorModel, Phase, Script, ScriptError};
use crate::synthetic::{LabelledSequence, OperatorParams};
use nalgebra::Vector3;
use shm_types::task::TaskDescription;

/// Settings of [`admittance_runs`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AdmittanceRunConfig {
    /// The tool's compliance c: velocity per hand force, (m/s)/N (the controller's default
    /// translational compliance is 0.01).
    pub compliance: f64,
    /// Simulation step, s (the loop's tick).
    pub step_seconds: f64,
    /// Keep one tool position per this many seconds.
    pub sample_period: f64,
    /// Give up on a run after this long, s.
    pub max_seconds: f64,
    /// Who performs (default: the scripted operator, with the `params` and `hand` given).
    pub operator_model: OperatorModel,
}

impl Default for AdmittanceRunConfig {
    /// c = 0.01 (m/s)/N, 1 ms steps, a position every 10 ms, at most 600 s a run.
    fn default() -> Self {
        AdmittanceRunConfig {
            compliance: 0.01,
            step_seconds: 0.001,
            sample_period: 0.01,
            max_seconds: 600.0,
            operator_model: OperatorModel::Scripted,
        }
    }
}

/// Demonstrations as the closed loop makes them: `runs` performances of `task` in `order`
/// by the scripted operator's hand pulling a tool that moves as an admittance-controlled
/// arm with the assist off would, v = c·F, without the arm's dynamics. These — not the
/// paper's synthetic walk — are what a recogniser for the loop should learn from: the
/// hand's lead, its decision period and its spring shape the directions the recogniser
/// sees. Each run starts at the path's start; a position is kept every `sample_period`
/// while the operator follows the path, labelled with its sub-task and gesteme. Run `k`
/// seeds its operator from `seed` and `k`.
pub fn admittance_runs(
    task: &TaskDescription,
    order: &[usize],
    runs: usize,
    params: OperatorParams,
    hand: HandParams,
    config: AdmittanceRunConfig,
    seed: u64,
) -> Result<Vec<LabelledSequence>, ScriptError> {
    all_positive(&[
        ("compliance", config.compliance),
        ("step_seconds", config.step_seconds),
        ("sample_period", config.sample_period),
        ("max_seconds", config.max_seconds),
    ])?;
    let script = Script {
        repeat: false,
        ..Script::in_order(order)
    };
    let every = ((config.sample_period / config.step_seconds).round() as usize).max(1);
    let steps = (config.max_seconds / config.step_seconds).ceil() as usize;
    let mut out = Vec::with_capacity(runs);
    for k in 0..runs {
        let run_seed = seed
            .wrapping_mul(0x9E37_79B9_7F4A_7C15)
            .wrapping_add(k as u64);
        let mut op = Operator::new(config.operator_model, task, &script, params, hand, run_seed)?;
        let mut p = Vector3::from(op.path().point_at(0.0));
        let mut v = Vector3::zeros();
        let mut run = LabelledSequence {
            points: Vec::new(),
            gestemes: Vec::new(),
            states: Vec::new(),
        };
        for i in 0..steps {
            let truth = op.update(i as f64 * config.step_seconds, &p, &v);
            if truth.phase == Phase::Done {
                break;
            }
            if i % every == 0 && truth.phase == Phase::Following && truth.sub_task >= 0 {
                run.points.push([p.x, p.y, p.z]);
                run.gestemes.push(truth.gesteme as usize);
                run.states.push(truth.sub_task as usize);
            }
            v = truth.force * config.compliance;
            p += v * config.step_seconds;
        }
        out.push(run);
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn admittance_runs_perform_the_task_in_order_and_repeat_by_seed() {
        let task = TaskDescription::builtin("five_state").unwrap();
        let order: Vec<usize> = (0..task.states.len()).collect();
        let make = |seed| {
            admittance_runs(
                &task,
                &order,
                2,
                OperatorParams::with_step(0.01, 0.15),
                HandParams::default(),
                AdmittanceRunConfig::default(),
                seed,
            )
            .unwrap()
        };
        let runs = make(7);
        assert_eq!(runs.len(), 2);
        assert_ne!(runs[0].points, runs[1].points);
        for run in &runs {
            assert_eq!(run.points.len(), run.states.len());
            assert_eq!(run.points.len(), run.gestemes.len());
            // Every state, in order, each with its own gesteme.
            let mut seen: Vec<usize> = run.states.clone();
            seen.dedup();
            assert_eq!(seen, order);
            for (&q, &g) in run.states.iter().zip(&run.gestemes) {
                assert_eq!(task.gesteme_index(&task.states[q].gesteme), Some(g));
            }
            // It starts at the path's start and stays near the path.
            let path = task.path(&order).unwrap();
            let p0 = Vector3::from(path.point_at(0.0));
            assert!((Vector3::from(run.points[0]) - p0).norm() < 1e-9);
            for p in &run.points {
                assert!(path.distance_to(*p) < 0.02);
            }
        }
        assert_eq!(make(7), runs);
        assert_ne!(make(8)[0].points, runs[0].points);
        let bad = AdmittanceRunConfig {
            compliance: f64::NAN,
            ..AdmittanceRunConfig::default()
        };
        let refused = admittance_runs(
            &task,
            &order,
            1,
            OperatorParams::with_step(0.01, 0.15),
            HandParams::default(),
            bad,
            0,
        );
        assert!(matches!(refused, Err(ScriptError::Hand("compliance"))));
    }
}
