//! The three tick loop bodies — plant ([`PlantLoop`]), controller ([`ControllerLoop`]) and
//! recogniser ([`RecognizerLoop`]) — allocate nothing per tick of their own, with real
//! iceoryx2 channels (driven in lockstep from one thread, so one counting allocator sees
//! each body alone). The one allocation per *send* that remains is iceoryx2 0.10's own
//! (`Rc` of a loaned sample, see `shm-types/tests/no_alloc.rs`): the controller and the
//! recogniser send one message per tick, the plant two (its state, then the state's
//! ground truth on the optional truth channel), so the test pins exactly one allocation per
//! message sent and none in the plant's collect-and-step. A tool's read-only reader of the
//! truth channel checks that each truth is its tick's.

mod loop_common;

use controller::process::{ControllerLoop, Poll};
use controller::{AssistMode, Controller, ControllerConfig};
use plant_sim::plant::PlantConfig;
use plant_sim::process::{start_at, PlantLoop};
use recognizer::process::RecognizerLoop;
use shm_types::alloc_counter::{count_allocations, CountingAllocator};
use shm_types::arm::ArmDescription;
use shm_types::messages::{CommandMsg, GroundTruthMsg, IntentMsg};
use shm_types::serve::ClockMode;
use shm_types::services::{node, unique_run_prefix, Inbox, Reader, ServiceNames};
use shm_types::task::TaskDescription;

#[global_allocator]
static GLOBAL: CountingAllocator = CountingAllocator;

fn allocations<R>(f: impl FnOnce() -> R) -> (R, u64) {
    count_allocations(f)
}

#[test]
fn the_three_loop_bodies_allocate_nothing_beyond_iceoryx2s_one_per_send() {
    let _g = loop_common::SERIAL
        .lock()
        .unwrap_or_else(|e| e.into_inner());
    let dir = loop_common::out_dir("no-alloc");
    let model_path = loop_common::train_planar_model(&dir);
    let model = recognizer::model::load_lhmm(&model_path).unwrap();

    let task = TaskDescription::builtin("planar").unwrap();
    let names = ServiceNames::new(&unique_run_prefix("noalloc")).unwrap();
    let node = node("no-alloc-test").unwrap();
    let mut config = PlantConfig::new(task.clone());
    config.start = start_at(&config.arm, task.trained_path().point_at(0.0));
    assert!(config.start.is_some());
    let ticks = 6000;
    let mut plant = PlantLoop::new(config, &node, &names, ticks).unwrap();
    // With `--record`: the tick also hands its copies to the recorder's writer thread.
    let recording = dir.join("run.mcap");
    let info = teleop_record::RecordingInfo::new("no-alloc test", "lockstep", 1000.0, "planar");
    let recorder = teleop_record::BackgroundRecorder::spawn(
        &recording,
        &info,
        4096,
        teleop_record::Overflow::Block,
    )
    .unwrap();
    plant.set_recorder(teleop_record::TickTap::new(recorder));
    let ctl = Controller::new(
        ControllerConfig::with_mode(AssistMode::Adaptive),
        ArmDescription::powercube(),
        &task,
    )
    .unwrap();
    let mut ctl = ControllerLoop::new(ctl, &node, &names, ClockMode::Lockstep).unwrap();
    let mut rec = RecognizerLoop::new(&model, &node, &names, ClockMode::Lockstep).unwrap();
    // A tool on the truth channel, attached read-only once the plant has created it.
    let truths = Reader::<GroundTruthMsg>::attach(&node, &names.truth).unwrap();
    let mut truth_seen = 0u64;
    let mut phases_seen = [false; 4];

    let mut counted = [0u64; 4];
    for n in 0..ticks {
        let measure = n >= 1000;
        let (r, a_pub) = allocations(|| plant.publish(0));
        r.unwrap();
        // The truth of this very state, and nothing else, is waiting.
        let t = truths.receive().unwrap().expect("a truth after each state");
        assert_eq!(
            (t.sequence, t.session),
            (plant.sequence(), plant.session()),
            "tick {n}"
        );
        assert_eq!(truths.receive().unwrap(), None, "one truth per state");
        phases_seen[t.phase as usize] = true;
        truth_seen += 1;
        let (r, a_ctl) = allocations(|| ctl.poll());
        assert_eq!(r.unwrap(), Poll::Worked, "tick {n}");
        let (r, a_rec) = allocations(|| rec.poll());
        r.unwrap();
        let (r, a_col) = allocations(|| {
            let got = plant.collect();
            plant.step();
            got
        });
        assert_eq!(r.unwrap(), (true, true), "tick {n}");
        if measure {
            counted[0] += a_pub;
            counted[1] += a_ctl;
            counted[2] += a_rec;
            counted[3] += a_col;
        }
    }
    assert_eq!(
        counted,
        [10000, 5000, 5000, 0],
        "allocations in 5000 ticks: plant publish (state and truth), controller, recogniser, \
         plant collect+step (one per send is iceoryx2's)"
    );
    assert_eq!(truth_seen, ticks);
    let stats = plant.take_recorder().unwrap().finish().unwrap();
    assert_eq!(
        (stats.written.states, stats.dropped),
        (ticks, 0),
        "lossless in lockstep"
    );
    assert_eq!(
        teleop_record::read(&recording).unwrap().commands.len() as u64,
        ticks
    );
    let records = plant.records();
    assert_eq!(records.len() as u64, ticks);
    // The truth channel says what the plant's own records say (the last tick's here), and
    // the operator was seen following the path on it.
    let last = records[records.len() - 1];
    let t = plant.truth();
    assert_eq!(t.sequence, last.sequence);
    assert_eq!((t.sub_task, t.phase as u8), (last.sub_task, last.phase));
    assert_eq!(t.hand_force, last.hand_force);
    assert!(
        phases_seen[0],
        "following seen on the truth channel: {phases_seen:?}"
    );
    // The loop did something: the tool moved, the recogniser produced symbols.
    let first = records[0].tool;
    let last = records[records.len() - 1].tool;
    let moved = ((first[0] - last[0]).powi(2) + (first[1] - last[1]).powi(2)).sqrt();
    assert!(moved > 0.01, "the tool moved {moved} m");
    assert!(records.iter().any(|r| r.intent_state >= 0));
    assert_eq!(ctl.counters().answered, ticks);
    assert_eq!(
        (rec.counters().processed, rec.counters().overruns),
        (ticks, 0)
    );

    // What iceoryx2 allocates when a publisher meets a new subscriber (its connection is
    // set up on the next send): a monitor subscribes to `command` and `intent`, one tick.
    let tick = |plant: &mut PlantLoop, ctl: &mut ControllerLoop, rec: &mut RecognizerLoop| {
        let (r, a_pub) = allocations(|| plant.publish(0));
        r.unwrap();
        let (r, a_ctl) = allocations(|| ctl.poll());
        assert_eq!(r.unwrap(), Poll::Worked);
        let (r, a_rec) = allocations(|| rec.poll());
        r.unwrap();
        let (r, a_col) = allocations(|| {
            let got = plant.collect();
            plant.step();
            got
        });
        assert_eq!(r.unwrap(), (true, true));
        [a_pub, a_ctl, a_rec, a_col]
    };
    let monitor_commands: Inbox<CommandMsg> = Inbox::open(&node, &names.command).unwrap();
    let monitor_intents: Inbox<IntentMsg> = Inbox::open(&node, &names.intent).unwrap();
    let connect = tick(&mut plant, &mut ctl, &mut rec);
    assert!(connect[1] > 1 && connect[2] > 1, "{connect:?}");
    assert_eq!(
        tick(&mut plant, &mut ctl, &mut rec),
        [2, 1, 1, 0],
        "after the connect"
    );
    drop((monitor_commands, monitor_intents));

    // A restarted plant (a new session): the controller's and the recogniser's session
    // resets, and the ticks after them, allocate nothing of their own: the first tick costs
    // exactly iceoryx2's connection to the new plant's subscribers, then one per send.
    drop(plant);
    let mut config = PlantConfig::new(task.clone());
    config.start = start_at(&config.arm, task.trained_path().point_at(0.0));
    let mut plant = PlantLoop::new(config, &node, &names, 2000).unwrap();
    // The first tick's sends connect to the new plant's subscribers (and drop the dead
    // one's): iceoryx2's, like the monitor's connect above; the resets themselves are
    // measured alone below (the recogniser's `OnlineLhmm::reset` in recognizer/tests/no_alloc.rs).
    let first = tick(&mut plant, &mut ctl, &mut rec);
    assert!(first[0] == 2 && first[3] == 0, "{first:?}");
    assert!(first[1] > 1 && first[2] > 1, "{first:?}");
    let mut counted = [0u64; 4];
    for _ in 1..2000 {
        for (c, a) in counted.iter_mut().zip(tick(&mut plant, &mut ctl, &mut rec)) {
            *c += a;
        }
    }
    assert_eq!(
        counted,
        [2 * 1999, 1999, 1999, 0],
        "after the session change"
    );
    assert_eq!(ctl.counters().sessions, 2);
    assert_eq!(rec.counters().sessions, 2);
    assert_eq!(ctl.counters().out_of_order + ctl.counters().duplicates, 0);

    // The controller's session reset alone, after it has run.
    let mut alone = Controller::new(
        ControllerConfig::with_mode(AssistMode::Adaptive),
        ArmDescription::powercube(),
        &task,
    )
    .unwrap();
    let input = controller::ControllerInput::at_rest(1, 0.001, ArmDescription::powercube().home);
    alone.tick(&input);
    let ((), n) = allocations(|| alone.reset());
    assert_eq!(n, 0, "Controller::reset allocates");
}
