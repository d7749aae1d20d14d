//! Synthetic data from [`plant_sim::synthetic`] as recognizer [`Dataset`]s.
//!
//! A trial draws one gesteme set (`set_seed`) and two disjoint sets of performances: the
//! training ones from `train_seed`, the test ones from a different `test_seed`, so every
//! accuracy in the suite is measured on performances the models never saw.

use plant_sim::synthetic::{
    gesteme_sequences, random_gestemes, task_runs, GestemeKind, LabelledSequence, OperatorParams,
    SynthError,
};
use recognizer::data::{Dataset, Sequence};
use shm_types::task::TaskDescription;

/// Seeds of one trial: the gesteme set, training and held-out test performances.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct TrialSeeds {
    /// Draws the gesteme shapes.
    pub set: u64,
    /// Draws the training performances.
    pub train: u64,
    /// Draws the test performances (never equal to `train`).
    pub test: u64,
}

impl TrialSeeds {
    /// The seeds of trial `trial` of a suite run with base seed `base`.
    pub fn of(base: u64, trial: usize) -> TrialSeeds {
        let t = base.wrapping_mul(1_000_003).wrapping_add(trial as u64 * 3);
        TrialSeeds {
            set: t,
            train: t.wrapping_add(1),
            test: t.wrapping_add(2),
        }
    }
}

/// Turns labelled sequences into a dataset with the first `dim` coordinates as channels.
pub fn to_dataset(
    origin: &str,
    sequences: &[LabelledSequence],
    labels: Vec<String>,
    states: Option<Vec<String>>,
    dim: usize,
) -> Dataset {
    let axes = ["x", "y", "z"];
    Dataset {
        origin: origin.to_string(),
        channels: axes[..dim].iter().map(|s| s.to_string()).collect(),
        labels,
        sequences: sequences
            .iter()
            .enumerate()
            .map(|(k, s)| Sequence {
                id: k.to_string(),
                samples: s.points.iter().flat_map(|p| p[..dim].to_vec()).collect(),
                labels: s.gestemes.clone(),
                states: states.as_ref().map(|_| s.states.clone()),
                line: 0,
            })
            .collect(),
        states: states.unwrap_or_default(),
    }
}

/// Isolated gestemes: one random set, `train` and `test` performances of each.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GestemeData {
    /// Line, circle or mixed.
    pub kind: GestemeKind,
    /// 2 or 3.
    pub dim: usize,
    /// Number of gestemes K.
    pub gestemes: usize,
    /// Training performances per gesteme.
    pub train: usize,
    /// Test performances per gesteme.
    pub test: usize,
    /// Noise κ.
    pub noise: f64,
}

impl GestemeData {
    /// The training and test datasets of one trial.
    pub fn make(&self, seeds: TrialSeeds) -> Result<(Dataset, Dataset), SynthError> {
        let set = random_gestemes(self.kind, self.dim, self.gestemes, seeds.set)?;
        let labels: Vec<String> = set.iter().map(|g| g.name.clone()).collect();
        let params = OperatorParams::with_step(0.05, self.noise);
        let train = gesteme_sequences(&set, self.train, params, seeds.train)?;
        let test = gesteme_sequences(&set, self.test, params, seeds.test)?;
        Ok((
            to_dataset("train", &train, labels.clone(), None, self.dim),
            to_dataset("test", &test, labels, None, self.dim),
        ))
    }
}

/// Runs of a builtin task in `order` (state indices), with states, as a 3-channel dataset.
/// Step 5 mm (the tasks are in metres), noise κ.
pub fn task_dataset(
    task: &TaskDescription,
    order: &[usize],
    runs: usize,
    noise: f64,
    seed: u64,
) -> Result<Dataset, SynthError> {
    let seqs = task_runs(
        task,
        order,
        runs,
        OperatorParams::with_step(0.005, noise),
        seed,
    )?;
    Ok(to_dataset(
        &task.name,
        &seqs,
        task.gestemes.iter().map(|g| g.name.clone()).collect(),
        Some(task.states.iter().map(|s| s.name.clone()).collect()),
        3,
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn train_and_test_share_the_set_but_not_the_performances() {
        let d = GestemeData {
            kind: GestemeKind::Mixed,
            dim: 2,
            gestemes: 3,
            train: 2,
            test: 2,
            noise: 0.2,
        };
        let (train, test) = d.make(TrialSeeds::of(1, 0)).unwrap();
        assert_eq!(train.labels, test.labels);
        assert_eq!(train.channels, ["x", "y"]);
        assert_eq!(train.sequences.len(), 6);
        assert_ne!(train.sequences[0].samples, test.sequences[0].samples);
        assert_eq!(
            train.sequences[0].samples.len(),
            2 * train.sequences[0].len()
        );
    }
}
