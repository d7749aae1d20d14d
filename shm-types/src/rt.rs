//! Real-time helpers shared by the loop's processes: one monotonic clock for all of them,
//! absolute sleeps (no drift), and the attempt to lock memory and run under `SCHED_FIFO`.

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
        if rc != libc::EINTR {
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
}
