//! What the channel ends allocate per message once opened (counting global allocator).
//!
//! Our code allocates nothing; iceoryx2 0.10 itself allocates one small `Rc` per loaned
//! sample (`SampleMutUninit::new` → `Rc<ChunkMutInnerSharedState>`, freed when the sample is
//! sent) — every publisher path (`loan_uninit`, `loan`, `send_copy`) goes through it.
//! Receiving and waiting allocate nothing. The test pins exactly that: one allocation per
//! send, none per receive or wait, so any further allocation fails it.

use shm_types::alloc_counter::{count_allocations, CountingAllocator};
use shm_types::messages::PlantStateMsg;
use shm_types::services::{node, unique_run_prefix, Inbox, Outbox, ServiceNames};
use std::time::Duration;

#[global_allocator]
static GLOBAL: CountingAllocator = CountingAllocator;

#[test]
fn a_send_allocates_only_iceoryx2s_sample_rc_and_receive_and_wait_nothing() {
    let names = ServiceNames::new(&unique_run_prefix("alloc")).unwrap();
    let node = node("alloc-test").unwrap();
    let out: Outbox<PlantStateMsg> = Outbox::open(&node, &names.state).unwrap();
    let inbox: Inbox<PlantStateMsg> = Inbox::open(&node, &names.state).unwrap();
    let mut msg = PlantStateMsg::default();
    for _ in 0..100 {
        out.send(&msg).unwrap();
        inbox.wait(Duration::from_millis(10)).unwrap();
        while inbox.receive().unwrap().is_some() {}
    }
    let (received, allocated) = count_allocations(|| {
        let mut received = 0;
        for n in 0..1000 {
            msg.sequence = n;
            out.send(&msg).unwrap();
            assert!(inbox.wait(Duration::from_millis(100)).unwrap());
            while let Some(m) = inbox.receive().unwrap() {
                assert_eq!(m.sequence, n);
                received += 1;
            }
        }
        received
    });
    assert_eq!(received, 1000);
    assert_eq!(
        allocated, 1000,
        "allocations in 1000 send/wait/receive rounds"
    );
}
