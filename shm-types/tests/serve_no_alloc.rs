//! The process skeleton itself allocates nothing: [`serve`] running a process — ticks,
//! reports, idle polls, the lockstep spin (busy and yielding) and the waits — over a
//! real iceoryx2 channel counts zero allocations of its own (counting global allocator).
//! The process here receives on a real inbox; the one allocation per send iceoryx2 makes
//! (see no_alloc.rs) is the sender thread's, outside the (per-thread) count.

use shm_types::alloc_counter::{count_allocations, CountingAllocator};
use shm_types::messages::PlantStateMsg;
use shm_types::serve::{
    serve, ClockMode, Polled, ServeEnd, ServeError, Spin, Tick, TickCounts, TickTime,
};
use shm_types::services::{node, unique_run_prefix, ChannelError, Inbox, Outbox, ServiceNames};
use std::time::Duration;

#[global_allocator]
static GLOBAL: CountingAllocator = CountingAllocator;

/// Works every state of the inbox; ends on the state with `END_OF_RUN`.
struct Reader {
    inbox: Inbox<PlantStateMsg>,
    current: Option<PlantStateMsg>,
    worked: u64,
    idle_reports: u64,
    last_sequence: u64,
}

impl Tick for Reader {
    type Counters = u64;
    fn process(&self) -> &'static str {
        "reader"
    }
    fn clock(&self) -> ClockMode {
        ClockMode::Lockstep
    }
    fn poll_inputs(&mut self) -> Result<bool, ChannelError> {
        self.current = self.inbox.receive()?;
        Ok(self.current.is_some())
    }
    fn budget_ns(&self) -> Option<u64> {
        Some(1_000_000)
    }
    fn work(&mut self, _: &TickTime) -> Result<(), ChannelError> {
        self.last_sequence = self.current.map_or(0, |s| s.sequence);
        Ok(())
    }
    fn publish(&mut self, _: &TickTime) -> Result<Polled, ChannelError> {
        self.worked += 1;
        Ok(match self.current {
            Some(s) if s.flags != 0 => Polled::EndOfRun,
            _ => Polled::Worked,
        })
    }
    fn postprocess(&mut self, _: &TickTime) {}
    fn wait(&mut self) -> Result<(), ChannelError> {
        self.inbox.wait(Duration::from_millis(1))?;
        Ok(())
    }
    fn counters(&self) -> u64 {
        self.worked
    }
    fn tick_counts(&self) -> TickCounts {
        TickCounts {
            worked: self.worked,
            ..TickCounts::default()
        }
    }
    fn report(&mut self, polled: Polled) -> Result<(), ServeError> {
        if polled == Polled::Idle {
            self.idle_reports += 1;
        }
        Ok(())
    }
}

#[test]
fn serving_a_process_allocates_nothing_of_its_own() {
    let names = ServiceNames::new(&unique_run_prefix("servealloc")).unwrap();
    let node = node("serve-alloc-test").unwrap();
    let mut reader = Reader {
        inbox: Inbox::open(&node, &names.state).unwrap(),
        current: None,
        worked: 0,
        idle_reports: 0,
        last_sequence: 0,
    };
    // A plant-like sender thread (its allocations are its own: the counter is per
    // thread): three states a round, 2 ms apart, so that the reader goes idle, spins and
    // waits between them.
    let rounds = 16u64;
    let (go, go_rx) = std::sync::mpsc::channel::<()>();
    let (ready, ready_rx) = std::sync::mpsc::channel::<()>();
    let sender_names = names.clone();
    let sender = std::thread::spawn(move || {
        let node = shm_types::services::node("serve-alloc-sender").unwrap();
        let out: Outbox<PlantStateMsg> = Outbox::open(&node, &sender_names.state).unwrap();
        ready.send(()).unwrap();
        for round in 0..rounds {
            go_rx.recv().unwrap();
            for k in 0..3 {
                std::thread::sleep(Duration::from_millis(2));
                out.send(&PlantStateMsg {
                    sequence: round * 3 + k,
                    flags: (k == 2) as u32,
                    ..PlantStateMsg::default()
                })
                .unwrap();
            }
        }
    });
    ready_rx.recv().unwrap();
    for round in 0..rounds {
        let spin = match round % 3 {
            0 => Spin::NONE,
            1 => Spin {
                busy_ns: 500_000,
                yield_ns: 0,
            },
            _ => Spin {
                busy_ns: 0,
                yield_ns: 500_000,
            },
        };
        go.send(()).unwrap();
        let (end, allocated) = count_allocations(|| serve(&mut reader, spin));
        assert_eq!(end.unwrap(), ServeEnd::EndOfRun);
        // Round 0 connects the reader to the sender (iceoryx2's own set-up).
        if round > 0 {
            assert_eq!(allocated, 0, "round {round}");
        }
        assert_eq!(reader.last_sequence, round * 3 + 2);
    }
    sender.join().unwrap();
    assert_eq!(reader.worked, 3 * rounds);
    // It went idle between the states (and polled, spun and waited there).
    assert!(reader.idle_reports > 2 * rounds, "{}", reader.idle_reports);
}
