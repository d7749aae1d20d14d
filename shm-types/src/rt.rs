//! Real-time helpers shared by the loop's processes: one monotonic clock for all of them,
//! absolute sleeps (no drift), the attempt to lock memory and run under `SCHED_FIFO`, and
//! the shutdown request of SIGINT / SIGTERM.
//!
//! **Shutdown.** [`install_shutdown_handler`] installs a handler for SIGINT and SIGTERM that
//! only sets an atomic flag (async-signal-safe); the loops check [`shutdown_requested`]
//! between ticks and wind down cleanly: the plant publishes a last state with `END_OF_RUN`
//! and writes its records, every process drops its iceoryx2 ports and node (so nothing is
//! left in shared memory) and exits with status 0. A second signal while shutting down
//! ends the process at once (the default action is restored after the first).

use std::sync::atomic::{AtomicBool, AtomicI32, Ordering};

static SHUTDOWN: AtomicBool = AtomicBool::new(false);
static SHUTDOWN_SIGNAL: AtomicI32 = AtomicI32::new(0);

extern "C" fn on_shutdown_signal(signal: libc::c_int) {
    // Only atomics here: a signal handler may do nothing that is not async-signal-safe.
    SHUTDOWN_SIGNAL.store(signal, Ordering::SeqCst);
    SHUTDOWN.store(true, Ordering::SeqCst);
    // SAFETY: `signal` is the signal being handled; restoring its default action is
    // async-signal-safe, so that a second SIGINT/SIGTERM ends a process that hangs.
    unsafe {
        libc::signal(signal, libc::SIG_DFL);
    }
}

/// Installs the SIGINT / SIGTERM handler that sets the shutdown flag (idempotent). Returns
/// an error (the errno) if the kernel refused it.
pub fn install_shutdown_handler() -> Result<(), std::io::Error> {
    for signal in [libc::SIGINT, libc::SIGTERM] {
        // SAFETY: a zeroed sigaction is valid; the handler is an `extern "C" fn(c_int)`
        // that only touches atomics. No SA_RESTART: a blocking wait returns EINTR and the
        // loop sees the flag at once.
        let rc = unsafe {
            let mut action: libc::sigaction = core::mem::zeroed();
            action.sa_sigaction = on_shutdown_signal as *const () as libc::sighandler_t;
            libc::sigemptyset(&mut action.sa_mask);
            action.sa_flags = 0;
            libc::sigaction(signal, &action, std::ptr::null_mut())
        };
        if rc != 0 {
            return Err(std::io::Error::last_os_error());
        }
    }
    Ok(())
}

/// Whether SIGINT or SIGTERM arrived (after [`install_shutdown_handler`]), or
/// [`request_shutdown`] was called. Allocation-free, lock-free.
pub fn shutdown_requested() -> bool {
    SHUTDOWN.load(Ordering::Relaxed)
}

/// The signal that asked for the shutdown (`SIGINT`, `SIGTERM`), or 0 (none, or asked by
/// [`request_shutdown`]).
pub fn shutdown_signal() -> i32 {
    SHUTDOWN_SIGNAL.load(Ordering::Relaxed)
}

/// The name of a shutdown signal for a log line.
pub fn signal_name(signal: i32) -> &'static str {
    match signal {
        libc::SIGINT => "SIGINT",
        libc::SIGTERM => "SIGTERM",
        0 => "request",
        _ => "signal",
    }
}

/// Asks the loops to shut down as a signal would (for tests and embedding).
pub fn request_shutdown() {
    SHUTDOWN.store(true, Ordering::SeqCst);
}

/// `CLOCK_MONOTONIC` now, ns. The same clock in every process of the machine, so time
/// stamps taken by different processes can be subtracted.
pub fn monotonic_ns() -> u64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: `ts` is a valid, writable timespec; CLOCK_MONOTONIC always exists on Linux.
    unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts) };
    ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64
}

/// Sleeps until `CLOCK_MONOTONIC` reaches `deadline_ns` (an absolute deadline: a late
/// wake-up does not shift later deadlines). Returns at once if the deadline has passed.
pub fn sleep_until_ns(deadline_ns: u64) {
    let ts = libc::timespec {
        tv_sec: (deadline_ns / 1_000_000_000) as libc::time_t,
        tv_nsec: (deadline_ns % 1_000_000_000) as libc::c_long,
    };
    loop {
        // SAFETY: `ts` is a valid timespec; the remaining-time pointer may be null with
        // TIMER_ABSTIME.
        let rc = unsafe {
            libc::clock_nanosleep(
                libc::CLOCK_MONOTONIC,
                libc::TIMER_ABSTIME,
                &ts,
                std::ptr::null_mut(),
            )
        };
        // A shutdown signal interrupts the sleep: return, the loop checks the flag.
        if rc != libc::EINTR || shutdown_requested() {
            return;
        }
    }
}

/// What [`try_realtime`] achieved.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RealtimeReport {
    /// `mlockall(MCL_CURRENT)` succeeded (else the errno).
    pub memory_locked: Result<(), i32>,
    /// `SCHED_FIFO` at the asked priority succeeded (else the errno).
    pub fifo: Result<(), i32>,
}

impl RealtimeReport {
    /// One line for the process's log, or `None` when everything was granted.
    pub fn warning(&self, process: &str) -> Option<String> {
        let mut parts = Vec::new();
        if let Err(e) = self.memory_locked {
            parts.push(format!(
                "mlockall not permitted ({})",
                std::io::Error::from_raw_os_error(e)
            ));
        }
        if let Err(e) = self.fifo {
            parts.push(format!(
                "SCHED_FIFO not permitted ({})",
                std::io::Error::from_raw_os_error(e)
            ));
        }
        (!parts.is_empty()).then(|| format!("{process}: {}; carrying on without", parts.join(", ")))
    }
}

/// Tries to lock the pages mapped now (call it after every buffer is allocated and every
/// channel opened: `MCL_FUTURE` is not asked for, so a later mapping can never fail because
/// of the lock limit) and to switch the calling thread to `SCHED_FIFO` at `priority`
/// (1–99). Neither failure is fatal: the caller says so once and carries on.
pub fn try_realtime(priority: i32) -> RealtimeReport {
    // SAFETY: plain system calls without pointers (sched_param is a valid local).
    let memory_locked = if unsafe { libc::mlockall(libc::MCL_CURRENT) } == 0 {
        Ok(())
    } else {
        Err(errno())
    };
    let param = libc::sched_param {
        sched_priority: priority,
    };
    // SAFETY: `param` is a valid sched_param; pid 0 = the calling thread.
    let fifo = if unsafe { libc::sched_setscheduler(0, libc::SCHED_FIFO, &param) } == 0 {
        Ok(())
    } else {
        Err(errno())
    };
    RealtimeReport {
        memory_locked,
        fifo,
    }
}

fn errno() -> i32 {
    std::io::Error::last_os_error().raw_os_error().unwrap_or(0)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_clock_advances_and_absolute_sleeps_reach_their_deadline() {
        let t0 = monotonic_ns();
        sleep_until_ns(t0 + 2_000_000);
        let t1 = monotonic_ns();
        assert!(t1 >= t0 + 2_000_000);
        // A past deadline returns at once.
        sleep_until_ns(t0);
        assert!(monotonic_ns() >= t1);
    }

    #[test]
    fn a_sigterm_sets_the_shutdown_flag_and_does_not_end_the_process() {
        install_shutdown_handler().unwrap();
        assert!(!shutdown_requested());
        // SAFETY: raising a signal at the own process; the handler is installed.
        unsafe { libc::raise(libc::SIGTERM) };
        assert!(shutdown_requested());
        assert_eq!(shutdown_signal(), libc::SIGTERM);
        assert_eq!(signal_name(shutdown_signal()), "SIGTERM");
    }
}
