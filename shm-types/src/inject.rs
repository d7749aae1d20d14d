//! A test-only slowdown: a busy wait added to one stage's work in each tick, so that the
//! latency gate (`controller latency --inject STAGE:MICROS`) can show it catches a real
//! slowdown. Each process sets it once from its hidden `--inject-busy-ns` flag; the tick
//! calls [`busy_wait`] at the one place its stage's time is measured. Zero (the default)
//! costs one relaxed atomic load per tick.

use std::sync::atomic::{AtomicU64, Ordering};

static BUSY_NS: AtomicU64 = AtomicU64::new(0);

/// Sets this process's injected busy wait, ns (0: none). Not for production use.
pub fn set_busy_wait_ns(nanos: u64) {
    BUSY_NS.store(nanos, Ordering::Relaxed);
}

/// The injected busy wait, ns.
pub fn busy_wait_ns() -> u64 {
    BUSY_NS.load(Ordering::Relaxed)
}

/// Spins for the injected busy wait (returns at once when none). Allocation-free and
/// lock-free: it may sit in the tick.
#[inline]
pub fn busy_wait() {
    let ns = BUSY_NS.load(Ordering::Relaxed);
    if ns == 0 {
        return;
    }
    let until = crate::rt::monotonic_ns() + ns;
    while crate::rt::monotonic_ns() < until {
        std::hint::spin_loop();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_busy_wait_lasts_at_least_its_time_and_nothing_by_default() {
        let t = crate::rt::monotonic_ns();
        busy_wait();
        let none = crate::rt::monotonic_ns() - t;
        set_busy_wait_ns(200_000);
        assert_eq!(busy_wait_ns(), 200_000);
        let t = crate::rt::monotonic_ns();
        busy_wait();
        let waited = crate::rt::monotonic_ns() - t;
        set_busy_wait_ns(0);
        assert!(waited >= 200_000, "{waited} ns");
        assert!(none < 200_000, "{none} ns");
    }
}
