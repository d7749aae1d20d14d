//! The per-sample path allocates nothing: a counting global allocator watches
//! `OnlineLhmm::push_sample_at` (encoder, bank with CUSUM restarts and replays, task filter,
//! the rest cue's detector and hand-on, a stream joined mid-task) and the realtime recogniser's `WarmUp::run` after
//! each sample.

mod common;

use recognizer::bank::RestartMode;
use recognizer::features::{Features, FrontEndConfig, Kind};
use recognizer::lhmm::{OnlineLhmm, WarmUp};
use recognizer::pipeline::{self, TrainConfig};
use recognizer::task::{TaskConfig, TaskInput};
use recognizer::train::{LOOP_PLACE_CUE, LOOP_REST_CUE};
use shm_types::alloc_counter::{allocations_during, CountingAllocator};
use shm_types::task::TaskDescription;

#[global_allocator]
static GLOBAL: CountingAllocator = CountingAllocator;

#[test]
fn push_sample_allocates_nothing_in_every_mode() {
    let task = TaskDescription::builtin("five_state").unwrap();
    let order: Vec<usize> = (0..task.states.len()).collect();
    let train = common::dataset(&common::task_csv(&task, &order, 2, 0.004, 0.1, 1));
    let test = common::dataset(&common::task_csv(&task, &order, 1, 0.004, 0.1, 2));
    for (kind, features) in [
        (Kind::Od, Features::Direction),
        (Kind::Md, Features::Direction),
        (Kind::MdFt, Features::Direction),
        (Kind::Md, Features::RawSlope),
        (Kind::MdFt, Features::RawSlope),
        (Kind::Md, Features::RawCurve),
    ] {
        for (restart, task_input) in [
            (RestartMode::default(), TaskInput::Composed),
            (RestartMode::StarterReset, TaskInput::Composed),
            (RestartMode::None, TaskInput::Composed),
            (RestartMode::default(), TaskInput::Winner),
            (RestartMode::StarterReset, TaskInput::Soft),
        ] {
            let cfg = TrainConfig {
                front: FrontEndConfig {
                    resample: Some(0.01),
                    ..FrontEndConfig::new(kind, features)
                },
                bank: Default::default(),
                restart,
                // The loop's rest cue (composed inference uses it in `push_sample_at`).
                task: TaskConfig {
                    rest: Some(LOOP_REST_CUE),
                    place: Some(LOOP_PLACE_CUE),
                    ..Default::default()
                },
                task_input,
            };
            let model = pipeline::train(&train, &cfg, |_| {}).unwrap();
            let mut online = OnlineLhmm::new(&model);
            let mut warm_up = WarmUp::new(&model);
            let samples: Vec<&[f64]> = test.sequences[0].samples.chunks_exact(3).collect();
            let mut symbols = 0;
            let mut joined = None;
            let n = allocations_during(|| {
                for (i, s) in samples.iter().enumerate() {
                    symbols += online.push_sample_at(s, 0.01 * i as f64);
                    warm_up.run(&online);
                }
                // A rest: the last sample held for a second, 1 ms apart.
                let last = samples[samples.len() - 1];
                for i in 0..1000 {
                    online.push_sample_at(last, 0.01 * samples.len() as f64 + 0.001 * i as f64);
                }
                online.push_sample(&[f64::NAN, 0.0, 0.0]);
                online.reset();
                // A stream that starts in the middle of the task: joined there.
                let mid = samples.len() / 2;
                for (i, s) in samples[mid..].iter().enumerate() {
                    online.push_sample_at(s, 0.01 * i as f64);
                    if i == 0 {
                        joined = online.estimate().state;
                    }
                }
                online.reset();
            });
            if task_input == TaskInput::Composed {
                // The join ran inside the counted region (it names a later sub-task).
                assert!(joined.is_some_and(|q| q > 0), "{kind:?}: {joined:?}");
            }
            // The warm-up (the realtime recogniser's, after every tick) changes no estimate
            // and completes a symbol step each time.
            let (mut plain, mut warmed) = (OnlineLhmm::new(&model), OnlineLhmm::new(&model));
            for s in &samples {
                plain.push_sample(s);
                warmed.push_sample(s);
                warm_up.run(&warmed);
                assert_eq!(warmed.estimate(), plain.estimate());
            }
            // One symbol per run with the loop's front end (OD directions); others (MD-FT
            // waits for a window) fewer, but some.
            let runs = (2 * samples.len() as u64) % 4096;
            let wanted = if kind == Kind::Od { runs } else { runs / 4 };
            assert!(
                warm_up.symbols() >= wanted,
                "{kind:?}: the warm-up completed {} symbols in {runs} runs",
                warm_up.symbols(),
            );
            assert_eq!(
                n,
                0,
                "{kind:?} {features:?} {restart:?} {task_input:?}: {n} allocations over {} samples",
                samples.len()
            );
            assert!(symbols > 10, "{kind:?}: {symbols} symbols");
            if kind == Kind::Od && matches!(restart, RestartMode::Cusum { .. }) {
                // The restart-and-replay path ran inside the counted region.
                assert!(online.bank().restarts() > 0);
            }
        }
    }
}

#[test]
fn the_counter_sees_allocations() {
    // The test above could not fail if the allocator did not count: check that it does.
    assert!(allocations_during(|| std::hint::black_box(vec![1u8; 64])) >= 1);
}
