//! The per-sample path allocates nothing: a counting global allocator watches
//! `OnlineLhmm::push_sample` (encoder, bank with CUSUM restarts and replays, task filter).

mod common;

use recognizer::bank::RestartMode;
use recognizer::features::{Features, FrontEndConfig, Kind};
use recognizer::lhmm::OnlineLhmm;
use recognizer::pipeline::{self, TrainConfig};
use recognizer::task::TaskInput;
use shm_types::task::TaskDescription;
use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};

struct Counting;
static COUNTING: AtomicBool = AtomicBool::new(false);
static ALLOCATIONS: AtomicU64 = AtomicU64::new(0);

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        if COUNTING.load(Ordering::Relaxed) {
            ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        }
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        if COUNTING.load(Ordering::Relaxed) {
            ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        }
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

#[test]
fn push_sample_allocates_nothing_in_every_mode() {
    let task = TaskDescription::builtin("five_state").unwrap();
    let order: Vec<usize> = (0..task.states.len()).collect();
    let train = common::dataset(&common::task_csv(&task, &order, 2, 0.004, 0.1, 1));
    let test = common::dataset(&common::task_csv(&task, &order, 1, 0.004, 0.1, 2));
    for kind in [Kind::Od, Kind::Md, Kind::MdFt] {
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
                    ..FrontEndConfig::new(kind, Features::Direction)
                },
                bank: Default::default(),
                restart,
                task: Default::default(),
                task_input,
            };
            let model = pipeline::train(&train, &cfg, |_| {}).unwrap();
            let mut online = OnlineLhmm::new(&model);
            let samples: Vec<&[f64]> = test.sequences[0].samples.chunks_exact(3).collect();
            let mut symbols = 0;
            ALLOCATIONS.store(0, Ordering::SeqCst);
            COUNTING.store(true, Ordering::SeqCst);
            for s in &samples {
                symbols += online.push_sample(s);
            }
            online.push_sample(&[f64::NAN, 0.0, 0.0]);
            online.reset();
            COUNTING.store(false, Ordering::SeqCst);
            let n = ALLOCATIONS.load(Ordering::SeqCst);
            assert_eq!(
                n,
                0,
                "{kind:?} {restart:?} {task_input:?}: {n} allocations over {} samples",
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
