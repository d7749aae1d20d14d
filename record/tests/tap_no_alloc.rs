//! The plant's tick hands its messages to the recorder without one heap allocation (a
//! counting global allocator; its own test binary so that it counts nothing else).

use shm_types::alloc_counter::{allocations_during, CountingAllocator};
use shm_types::messages::{CommandMsg, IntentMsg, PlantStateMsg};
use teleop_record::{BackgroundRecorder, Overflow, RecordingInfo, TickTap, Truth};

#[global_allocator]
static GLOBAL: CountingAllocator = CountingAllocator;

#[test]
fn handing_a_tick_to_the_recorder_allocates_nothing() {
    let dir = std::env::temp_dir().join(format!("teleop-tap-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    for (overflow, capacity) in [(Overflow::Block, 8), (Overflow::Drop, 8)] {
        let path = dir.join(format!("{overflow:?}.mcap"));
        let info = RecordingInfo::new("no-alloc test", "lockstep", 1000.0, "planar");
        let mut tap =
            TickTap::new(BackgroundRecorder::spawn(&path, &info, capacity, overflow).unwrap());
        let mut state = PlantStateMsg::default();
        let mut command = CommandMsg::default();
        let mut intent = IntentMsg::default();
        let allocations = allocations_during(|| {
            for k in 0..5000 {
                state.sequence = k;
                command.sequence = k;
                intent.sequence = k;
                let truth = Truth {
                    sequence: k,
                    ..Truth::default()
                };
                tap.state(&state, Some(&truth));
                tap.command(&command);
                tap.intent(&intent);
            }
        });
        assert_eq!(allocations, 0, "{overflow:?}: allocations on the tick path");
        let stats = tap.finish().unwrap();
        let w = stats.written;
        assert_eq!(
            w.states + w.commands + w.intents + w.truths + stats.dropped,
            4 * 5000
        );
        if overflow == Overflow::Block {
            assert_eq!(stats.written.states, 5000);
            assert_eq!(stats.dropped, 0);
        }
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn the_counter_sees_allocations() {
    assert!(allocations_during(|| std::hint::black_box(vec![1u8; 64])) >= 1);
}
