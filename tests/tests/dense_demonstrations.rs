//! `recognizer train`'s default on demonstrations as the closed loop records them: the
//! scripted hand pulling an admittance-controlled tool, a position every 10 ms — samples
//! a fraction of a millimetre apart.

use plant_sim::operator::{admittance_runs, AdmittanceRunConfig, HandParams};
use plant_sim::synthetic::OperatorParams;
use recognizer::data::Dataset;
use recognizer::pipeline;
use recognizer::train::{SelectMode, TrainOptions};
use shm_types::task::TaskDescription;
use teleop_tests::synth::to_dataset;

fn demonstrations(task: &TaskDescription, seed: u64) -> Dataset {
    let order: Vec<usize> = (0..task.states.len()).collect();
    let runs = admittance_runs(
        task,
        &order,
        3,
        OperatorParams::with_step(0.01, 0.15),
        HandParams::default(),
        AdmittanceRunConfig::default(),
        seed,
    )
    .unwrap();
    to_dataset(
        &task.name,
        &runs,
        task.gestemes.iter().map(|g| g.name.clone()).collect(),
        Some(task.states.iter().map(|s| s.name.clone()).collect()),
        3,
    )
}

#[test]
fn densely_recorded_demonstrations_are_resampled_at_the_motions_scale() {
    // The staircase (a task file of ours): short sub-tasks, 7–9 cm.
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../assets/tasks/staircase.json"
    );
    let task = TaskDescription::load(std::path::Path::new(path)).unwrap();
    let (train, test) = (demonstrations(&task, 61), demonstrations(&task, 62));
    let options = TrainOptions {
        select: SelectMode::Off,
        ..TrainOptions::default()
    };
    let cfg = options.resolve(&train).unwrap().config;
    let step = cfg.front.resample.unwrap();
    // About 40 steps of 1.5–2.5 mm per sub-task, not chords of a fraction of a millimetre.
    assert!((0.001..0.004).contains(&step), "resampled every {step} m");
    let accuracy = |cfg: &pipeline::TrainConfig| {
        let model = pipeline::train(&train, cfg, |_| {}).unwrap();
        pipeline::evaluate(&model, &test)
            .unwrap()
            .state_accuracy
            .unwrap()
    };
    let mut at_spacing = cfg;
    at_spacing.front.resample = None;
    let (scaled, dense) = (accuracy(&cfg), accuracy(&at_spacing));
    eprintln!(
        "task-state accuracy: every {:.1} mm {scaled:.3}, at the median sample spacing {dense:.3}",
        step * 1000.0
    );
    assert!(scaled > dense + 0.02, "{scaled} vs {dense}");
}
