//! A counting global allocator, for the tests that prove a tick path allocates nothing.
//!
//! A test binary installs it and measures a closure:
//!
//! ```ignore
//! use shm_types::alloc_counter::{allocations_during, CountingAllocator};
//! #[global_allocator]
//! static ALLOCATOR: CountingAllocator = CountingAllocator;
//!
//! assert_eq!(allocations_during(|| plant.step(&command)), 0);
//! ```
//!
//! Only allocations made by the measuring thread count, so tests running in parallel
//! threads of the same binary cannot disturb each other.

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

thread_local! {
    // Const-initialised: reading it never allocates, which matters inside an allocator.
    static COUNT: Cell<Option<u64>> = const { Cell::new(None) };
}

/// The system allocator, counting allocations (and reallocations) of the measuring thread.
pub struct CountingAllocator;

fn note() {
    let _ = COUNT.try_with(|c| {
        if let Some(n) = c.get() {
            c.set(Some(n + 1));
        }
    });
}

// SAFETY: every call is forwarded unchanged to the system allocator.
unsafe impl GlobalAlloc for CountingAllocator {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        note();
        unsafe { System.alloc(layout) }
    }
    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        note();
        unsafe { System.alloc_zeroed(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        note();
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

/// Runs `f` and returns its result and how many heap allocations this thread made
/// meanwhile (only meaningful when [`CountingAllocator`] is the global allocator). Not
/// reentrant.
pub fn count_allocations<R>(f: impl FnOnce() -> R) -> (R, u64) {
    COUNT.with(|c| c.set(Some(0)));
    let result = f();
    let n = COUNT.with(|c| c.replace(None)).unwrap_or(0);
    (result, n)
}

/// [`count_allocations`] without the result: the number of allocations `f` made.
pub fn allocations_during<R>(f: impl FnOnce() -> R) -> u64 {
    count_allocations(f).1
}
