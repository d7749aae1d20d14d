//! Cost of one `OnlineLhmm::push_sample` on the 5-state task, per task input, as
//! median and p99 over 200 000 samples (a measurement aid, not a test; the criterion
//! benchmarks of the recognizer are the reference).
use recognizer::lhmm::OnlineLhmm;
use recognizer::pipeline::train;
use recognizer::task::TaskInput;
use shm_types::task::TaskDescription;
use std::time::Instant;
use teleop_tests::experiments::{task_config, Variant};
use teleop_tests::synth::task_dataset;

fn main() {
    let task = TaskDescription::builtin("five_state").unwrap();
    let order: Vec<usize> = (0..5).collect();
    let train_set = task_dataset(&task, &order, 3, 0.15, 1).unwrap();
    let test_set = task_dataset(&task, &order, 10, 0.15, 2).unwrap();
    for (name, variant, input, by_length) in [
        (
            "paper (winner, 4 states)",
            Variant::Paper,
            TaskInput::Winner,
            false,
        ),
        (
            "task preset, 20 states for every gesteme, 40 symbols",
            Variant::Ours,
            TaskInput::Composed,
            false,
        ),
        (
            "task preset (composed, states from the gesteme lengths, 40 symbols)",
            Variant::Ours,
            TaskInput::Composed,
            true,
        ),
    ] {
        let mut cfg = task_config(variant, 0);
        cfg.task_input = input;
        if !by_length {
            cfg.bank.length_states = None;
        }
        let model = train(&train_set, &cfg, |_| {}).unwrap();
        let mut online = OnlineLhmm::new(&model);
        let mut times = Vec::with_capacity(200_000);
        while times.len() < 200_000 {
            for seq in &test_set.sequences {
                online.reset();
                for s in seq.samples.chunks_exact(3) {
                    let t0 = Instant::now();
                    online.push_sample(s);
                    times.push(t0.elapsed().as_nanos() as f64);
                }
            }
        }
        times.sort_by(f64::total_cmp);
        let q = |p: f64| times[((times.len() - 1) as f64 * p) as usize] / 1000.0;
        println!(
            "{name}: push_sample median {:.2} µs, p99 {:.2} µs, max {:.1} µs",
            q(0.5),
            q(0.99),
            q(1.0)
        );
    }
}
