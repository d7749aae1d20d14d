//! Real-time helpers shared by the loop's processes: one monotonic clock for all of them,
//! absolute sleeps (no drift), waits for a wake-up bounded by an absolute deadline
//! ([`DeadlineTimer`]), the attempt to lock memory and run under `SCHED_FIFO`, and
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

/// A system call of this module failed: which call, and the kernel's `errno`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct OsError {
    /// The call that failed (`mlockall`, `sched_setaffinity`, …).
    pub call: &'static str,
    /// Its `errno`.
    pub errno: i32,
}

impl OsError {
    /// The `errno` the calling thread has now, for `call`.
    fn last(call: &'static str) -> OsError {
        OsError {
            call,
            errno: errno(),
        }
    }
}

impl core::fmt::Display for OsError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        write!(
            f,
            "{} failed: {}",
            self.call,
            std::io::Error::from_raw_os_error(self.errno)
        )
    }
}

impl std::error::Error for OsError {}

/// A CPU list that `taskset -c` would not take either: the list and what is wrong with it.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("CPU list {list:?}: {why} (e.g. 1, 0,2 or 0-3)")]
pub struct CpuListError {
    /// The list as given.
    pub list: String,
    /// What is wrong with it.
    pub why: &'static str,
}

/// Why [`pin_process`] could not pin the process.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum PinError {
    /// The list does not parse.
    #[error("--cpu: {0}")]
    List(#[from] CpuListError),
    /// The kernel refused the CPUs (none exists or none is allowed).
    #[error(
        "--cpu {list}: {process} cannot be pinned to CPU(s) {cpus:?} ({}); this process may \
         run on {allowed:?}",
        std::io::Error::from_raw_os_error(.source.errno)
    )]
    Refused {
        /// The list as given.
        list: String,
        /// The process being pinned.
        process: String,
        /// The CPUs asked for.
        cpus: Vec<usize>,
        /// The kernel's refusal.
        source: OsError,
        /// The CPUs this process may run on.
        allowed: Vec<usize>,
    },
}

/// What ended a [`DeadlineTimer::wait_readable_until`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Wake {
    /// The file descriptor became readable (a wake-up came) before the deadline.
    Ready,
    /// The deadline passed first.
    Deadline,
    /// A signal interrupted the wait (a shutdown request: the loop checks the flag).
    Interrupted,
}

/// Waits for a file descriptor *or an absolute deadline*, whichever comes first: a
/// `timerfd` armed with `TFD_TIMER_ABSTIME` on `CLOCK_MONOTONIC`, polled together with the
/// descriptor without a timeout of its own.
///
/// Why not the listener's timed wait: iceoryx2 0.10 implements it as a socket receive
/// timeout (`SO_RCVTIMEO`), which the kernel rounds to its tick — on a 250 Hz kernel a
/// 1 ms wait returns after 7–8 ms, and a loop that paces itself with it loses its clock as
/// soon as the event it waits for stops coming. A `timerfd` is a high-resolution timer: it
/// fires at the deadline (within the wake-up latency), and an absolute deadline does not
/// drift however late the previous wake-up was.
///
/// Created once at start-up; [`DeadlineTimer::wait_readable_until`] is allocation-free.
#[derive(Debug)]
pub struct DeadlineTimer {
    fd: std::os::fd::OwnedFd,
}

impl DeadlineTimer {
    /// A new timer (`timerfd_create(CLOCK_MONOTONIC)`); the error is the kernel's.
    pub fn new() -> Result<DeadlineTimer, std::io::Error> {
        use std::os::fd::FromRawFd;
        // SAFETY: plain system call; a non-negative result is a new descriptor we own.
        let fd = unsafe {
            libc::timerfd_create(
                libc::CLOCK_MONOTONIC,
                libc::TFD_CLOEXEC | libc::TFD_NONBLOCK,
            )
        };
        if fd < 0 {
            return Err(std::io::Error::last_os_error());
        }
        // SAFETY: `fd` was just created and is owned by nobody else.
        Ok(DeadlineTimer {
            fd: unsafe { std::os::fd::OwnedFd::from_raw_fd(fd) },
        })
    }

    /// Waits until `fd` is readable or `CLOCK_MONOTONIC` reaches `deadline_ns`
    /// (returns [`Wake::Deadline`] at once if it has passed). Readiness wins a tie. The
    /// caller consumes what made `fd` readable. An error names `timerfd_settime` or `poll`
    /// with its errno.
    pub fn wait_readable_until(&self, fd: i32, deadline_ns: u64) -> Result<Wake, OsError> {
        use std::os::fd::AsRawFd;
        let timer = self.fd.as_raw_fd();
        if monotonic_ns() >= deadline_ns {
            return Ok(Wake::Deadline);
        }
        let spec = libc::itimerspec {
            it_interval: libc::timespec {
                tv_sec: 0,
                tv_nsec: 0,
            },
            it_value: libc::timespec {
                tv_sec: (deadline_ns / 1_000_000_000) as libc::time_t,
                tv_nsec: (deadline_ns % 1_000_000_000) as libc::c_long,
            },
        };
        // SAFETY: `timer` is our timerfd; `spec` is a valid itimerspec; the old value may
        // be null. Setting a new value also clears an expiration not yet read.
        if unsafe {
            libc::timerfd_settime(timer, libc::TFD_TIMER_ABSTIME, &spec, std::ptr::null_mut())
        } != 0
        {
            return Err(OsError::last("timerfd_settime"));
        }
        let mut fds = [
            libc::pollfd {
                fd,
                events: libc::POLLIN,
                revents: 0,
            },
            libc::pollfd {
                fd: timer,
                events: libc::POLLIN,
                revents: 0,
            },
        ];
        // SAFETY: `fds` is a valid array of two pollfd; no timeout (the timer is the clock).
        let rc = unsafe { libc::poll(fds.as_mut_ptr(), 2, -1) };
        if rc < 0 {
            let e = OsError::last("poll");
            return if e.errno == libc::EINTR {
                Ok(Wake::Interrupted)
            } else {
                Err(e)
            };
        }
        if fds[1].revents & libc::POLLIN != 0 {
            let mut expirations = 0u64;
            // SAFETY: reading the 8-byte expiration count into a u64 (non-blocking fd).
            unsafe {
                libc::read(
                    timer,
                    (&mut expirations as *mut u64).cast(),
                    core::mem::size_of::<u64>(),
                )
            };
        }
        Ok(if fds[0].revents != 0 {
            Wake::Ready
        } else {
            Wake::Deadline
        })
    }
}

/// What [`try_realtime`] achieved.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RealtimeReport {
    /// `mlockall(MCL_CURRENT)` succeeded (else why not).
    pub memory_locked: Result<(), OsError>,
    /// `SCHED_FIFO` at the asked priority succeeded (else why not).
    pub fifo: Result<(), OsError>,
}

impl RealtimeReport {
    /// One line for the process's log, or `None` when everything was granted.
    pub fn warning(&self, process: &str) -> Option<String> {
        let mut parts = Vec::new();
        if let Err(e) = self.memory_locked {
            parts.push(format!(
                "mlockall not permitted ({})",
                std::io::Error::from_raw_os_error(e.errno)
            ));
        }
        if let Err(e) = self.fifo {
            parts.push(format!(
                "SCHED_FIFO not permitted ({})",
                std::io::Error::from_raw_os_error(e.errno)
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
        Err(OsError::last("mlockall"))
    };
    let param = libc::sched_param {
        sched_priority: priority,
    };
    // SAFETY: `param` is a valid sched_param; pid 0 = the calling thread.
    let fifo = if unsafe { libc::sched_setscheduler(0, libc::SCHED_FIFO, &param) } == 0 {
        Ok(())
    } else {
        Err(OsError::last("sched_setscheduler(SCHED_FIFO)"))
    };
    RealtimeReport {
        memory_locked,
        fifo,
    }
}

/// Makes the calling thread's timed sleeps wake on time: its timer slack to 1 ns
/// (`prctl(PR_SET_TIMERSLACK)`). Linux lets the sleeps of a normal (not `SCHED_FIFO`)
/// thread end up to 50 µs late by default so that wake-ups can be grouped — 40 % of an
/// 8 kHz period. A thread that keeps a clock (the plant) or reads at a time of its own
/// choosing (the realtime recogniser) asks for this whether or not it may run
/// `SCHED_FIFO` (whose threads have no slack anyway). No privilege needed.
pub fn precise_timers() -> Result<(), OsError> {
    // SAFETY: PR_SET_TIMERSLACK takes one integer argument; no pointers.
    if unsafe { libc::prctl(libc::PR_SET_TIMERSLACK, 1 as libc::c_ulong, 0, 0, 0) } == 0 {
        Ok(())
    } else {
        Err(OsError::last("prctl(PR_SET_TIMERSLACK)"))
    }
}

/// The CPUs this process may run on (`sched_getaffinity`), in increasing order; empty if
/// the call fails.
pub fn allowed_cpus() -> Vec<usize> {
    // SAFETY: a zeroed cpu_set_t is a valid empty set; the size passed is its size.
    unsafe {
        let mut set: libc::cpu_set_t = core::mem::zeroed();
        if libc::sched_getaffinity(0, core::mem::size_of::<libc::cpu_set_t>(), &mut set) != 0 {
            return Vec::new();
        }
        (0..libc::CPU_SETSIZE as usize)
            .filter(|&c| libc::CPU_ISSET(c, &set))
            .collect()
    }
}

/// Pins the calling thread — and so every thread it starts afterwards — to `cpus`
/// (`sched_setaffinity`). Called first thing in a process, it pins the process. An error
/// carries the errno (`EINVAL`: none of the CPUs exists or is allowed).
pub fn pin_to_cpus(cpus: &[usize]) -> Result<(), OsError> {
    // SAFETY: a zeroed cpu_set_t is a valid empty set; CPU_SET is bounded by the check.
    unsafe {
        let mut set: libc::cpu_set_t = core::mem::zeroed();
        for &c in cpus {
            if c >= libc::CPU_SETSIZE as usize {
                return Err(OsError {
                    call: "sched_setaffinity",
                    errno: libc::EINVAL,
                });
            }
            libc::CPU_SET(c, &mut set);
        }
        if libc::sched_setaffinity(0, core::mem::size_of::<libc::cpu_set_t>(), &set) == 0 {
            Ok(())
        } else {
            Err(OsError::last("sched_setaffinity"))
        }
    }
}

/// Parses a CPU list as `taskset -c` and Linux's `cpuset` files write it: `3`, `0,2`,
/// `0-3,6`. Each CPU once, in increasing order.
pub fn parse_cpu_list(text: &str) -> Result<Vec<usize>, CpuListError> {
    let bad = |why: &'static str| CpuListError {
        list: text.to_string(),
        why,
    };
    let mut cpus = Vec::new();
    for part in text.split(',') {
        let part = part.trim();
        let (a, b) = match part.split_once('-') {
            Some((a, b)) => (a.trim(), b.trim()),
            None => (part, part),
        };
        let a: usize = a.parse().map_err(|_| bad("not a CPU number"))?;
        let b: usize = b.parse().map_err(|_| bad("not a CPU number"))?;
        if a > b {
            return Err(bad("a range runs backwards"));
        }
        if b >= 1024 {
            return Err(bad("CPU numbers stop at 1023"));
        }
        cpus.extend(a..=b);
    }
    cpus.sort_unstable();
    cpus.dedup();
    Ok(cpus)
}

/// `--cpu LIST` of the loop's processes: parses the list and pins the calling thread (so,
/// called before any thread is started, the process) to it; the error names the process
/// and says what was wrong.
pub fn pin_process(process: &str, list: &str) -> Result<(), PinError> {
    let cpus = parse_cpu_list(list)?;
    pin_to_cpus(&cpus).map_err(|source| PinError::Refused {
        list: list.to_string(),
        process: process.to_string(),
        cpus: cpus.clone(),
        source,
        allowed: allowed_cpus(),
    })
}

/// Switches the calling thread to `SCHED_IDLE`: it then runs only on CPU time no other
/// thread wants, and yields at once to any that wakes. For work beside the loop that may
/// fall behind (a real-time run's recording writer drops what it cannot keep up with),
/// so that it never delays the loop on a machine with few cores. Any thread may lower
/// itself (no privilege needed).
pub fn lower_to_idle() -> Result<(), OsError> {
    let param = libc::sched_param { sched_priority: 0 };
    // SAFETY: `param` is a valid sched_param; pid 0 = the calling thread.
    if unsafe { libc::sched_setscheduler(0, libc::SCHED_IDLE, &param) } == 0 {
        Ok(())
    } else {
        Err(OsError::last("sched_setscheduler(SCHED_IDLE)"))
    }
}

fn errno() -> i32 {
    std::io::Error::last_os_error().raw_os_error().unwrap_or(0)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn precise_timers_take_the_slack_to_a_nanosecond_and_idle_is_the_lowest_policy() {
        // Threads of their own: both settings are per thread.
        let slack = std::thread::spawn(|| {
            precise_timers().unwrap();
            // SAFETY: PR_GET_TIMERSLACK takes no argument and returns the slack.
            unsafe { libc::prctl(libc::PR_GET_TIMERSLACK, 0, 0, 0, 0) }
        })
        .join()
        .unwrap();
        assert_eq!(slack, 1);
        let policy = std::thread::spawn(|| {
            lower_to_idle().unwrap();
            // SAFETY: pid 0 = the calling thread.
            unsafe { libc::sched_getscheduler(0) }
        })
        .join()
        .unwrap();
        assert_eq!(policy, libc::SCHED_IDLE);
    }

    #[test]
    fn cpu_lists_parse_as_taskset_writes_them() {
        assert_eq!(parse_cpu_list("3").unwrap(), vec![3]);
        assert_eq!(parse_cpu_list("2,0").unwrap(), vec![0, 2]);
        assert_eq!(parse_cpu_list("0-3,6, 2").unwrap(), vec![0, 1, 2, 3, 6]);
        for bad in ["", "x", "3-1", "1,,2", "-1", "5000"] {
            let e = parse_cpu_list(bad).unwrap_err();
            assert_eq!(e.list, bad);
            assert!(e.to_string().starts_with("CPU list"), "{bad:?}: {e}");
        }
    }

    #[test]
    fn pinning_to_an_allowed_cpu_sticks_and_an_absent_one_is_refused() {
        let allowed = allowed_cpus();
        assert!(!allowed.is_empty());
        // In a thread of its own, so the test harness's threads keep their affinity.
        let last = *allowed.last().unwrap();
        let seen = std::thread::spawn(move || {
            pin_to_cpus(&[last]).unwrap();
            allowed_cpus()
        })
        .join()
        .unwrap();
        assert_eq!(seen, vec![last]);
        assert_eq!(pin_to_cpus(&[1023]).unwrap_err().errno, libc::EINVAL);
        let refused = pin_process("test", "1023").unwrap_err();
        assert!(matches!(refused, PinError::Refused { ref cpus, .. } if cpus == &[1023]));
        assert!(refused
            .to_string()
            .starts_with("--cpu 1023: test cannot be pinned"));
        let bad = pin_process("test", "3-1").unwrap_err();
        assert_eq!(
            bad.to_string(),
            "--cpu: CPU list \"3-1\": a range runs backwards (e.g. 1, 0,2 or 0-3)"
        );
    }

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
    fn a_deadline_wait_ends_at_the_deadline_or_when_the_descriptor_is_readable() {
        precise_timers().unwrap();
        let timer = DeadlineTimer::new().unwrap();
        let mut pipe = [0i32; 2];
        // SAFETY: `pipe` is a valid array of two descriptors.
        assert_eq!(unsafe { libc::pipe(pipe.as_mut_ptr()) }, 0);
        // Nothing to read: the deadline ends it, on time (not rounded to a kernel tick;
        // a 3 ms median is generous for a loaded 2-core VM and far below the 7-8 ms a socket
        // timeout of 1 ms takes there).
        let mut late = Vec::new();
        for _ in 0..20 {
            let deadline = monotonic_ns() + 1_000_000;
            assert_eq!(
                timer.wait_readable_until(pipe[0], deadline),
                Ok(Wake::Deadline)
            );
            let now = monotonic_ns();
            assert!(now >= deadline);
            late.push(now - deadline);
        }
        late.sort_unstable();
        assert!(late[10] < 3_000_000, "median {} ns late", late[10]);
        // A past deadline returns at once.
        assert_eq!(timer.wait_readable_until(pipe[0], 0), Ok(Wake::Deadline));
        // Readable: returns at once although the deadline is 10 s away.
        // SAFETY: writing one byte from a valid buffer to the pipe's write end.
        assert_eq!(unsafe { libc::write(pipe[1], [1u8].as_ptr().cast(), 1) }, 1);
        let t = monotonic_ns();
        assert_eq!(
            timer.wait_readable_until(pipe[0], t + 10_000_000_000),
            Ok(Wake::Ready)
        );
        assert!(monotonic_ns() - t < 1_000_000_000);
        // SAFETY: closing the two descriptors created above.
        unsafe {
            libc::close(pipe[0]);
            libc::close(pipe[1]);
        }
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
