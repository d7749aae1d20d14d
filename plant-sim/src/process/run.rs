//! `plant-sim run`: the plant served ([`run`]) — the peers awaited, the tick as a
//! [`shm_types::serve::Tick`] (see the module documentation of [`crate::process`]), the
//! records and counters written at the end.

use super::{Clock, PlantCounters, PlantLoop, RunError};
use crate::plant::PlantConfig;
use shm_types::messages::state_flags;
use shm_types::rt;
use shm_types::serve::{self, Polled, ServeEnd, ServeError, Spin, Tick, TickCounts, TickTime};
use shm_types::services::{ChannelError, ServiceNames};
use std::path::Path;
use std::time::Duration;

/// Options of a plant run.
#[derive(Debug, Clone)]
pub struct RunOptions {
    /// The run's services.
    pub names: ServiceNames,
    /// Pacing.
    pub clock: Clock,
    /// Ticks to run.
    pub ticks: u64,
    /// How long to wait for the peers to connect, and (lockstep) for an answer before the
    /// plant halts the arm and ends the run.
    pub peer_timeout: Duration,
    /// Where to write `ticks.csv` and `plant.json` (none: no files).
    pub out: Option<std::path::PathBuf>,
    /// Try mlockall and SCHED_FIFO.
    pub realtime_scheduling: bool,
    /// Record the run in MCAP (`--record`).
    pub record: Option<crate::recording::RecordTo>,
}

/// How a plant run ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RunEnd {
    /// Every tick ran.
    Complete,
    /// SIGINT / SIGTERM (or [`rt::request_shutdown`]) asked for a shutdown.
    Shutdown,
    /// Lockstep: an answer did not come within the peer timeout; the arm was halted.
    PeerTimeout,
}

impl RunEnd {
    /// `complete`, `shutdown` or `peer_timeout` (in `plant.json`).
    pub fn name(self) -> &'static str {
        match self {
            RunEnd::Complete => "complete",
            RunEnd::Shutdown => "shutdown",
            RunEnd::PeerTimeout => "peer_timeout",
        }
    }
}

/// Runs the plant for `options.ticks` ticks (or until a shutdown request) and writes its
/// records. In lockstep, an answer missing for `options.peer_timeout` halts the arm, ends
/// the run with its records written, and returns [`RunError::Peer`].
pub fn run(config: PlantConfig, options: &RunOptions) -> Result<PlantCounters, RunError> {
    let node = shm_types::services::node("plant")?;
    let task_json = options.record.as_ref().map(|_| config.task.to_json());
    // The arm in the recording's metadata: its 3D scene and a replay use the arm driven.
    let arm_json = options
        .record
        .as_ref()
        .filter(|_| config.arm != shm_types::arm::ArmDescription::powercube())
        .and_then(|_| serde_json::to_string(&config.arm).ok());
    let rate_hz = 1.0 / config.step_seconds;
    let mut pl = PlantLoop::new(config, &node, &options.names, 0)?;
    pl.set_clock(options.clock);
    if let Some(dir) = &options.out {
        // Before SCHED_FIFO, like the recorder: the writer thread must not inherit it.
        let overflow = match options.clock {
            Clock::Lockstep => crate::ticks::WriterOverflow::Block,
            Clock::Realtime => crate::ticks::WriterOverflow::Drop,
        };
        pl.set_tick_writer(crate::ticks::TickWriter::start(dir, overflow)?);
    }
    if let Some(to) = &options.record {
        // Before SCHED_FIFO: the writer thread must not inherit it.
        let tap = crate::recording::start(to, options.clock, rate_hz, task_json, arm_json)?;
        pl.set_recorder(tap);
    }
    if !wait_for_peers(&pl, options)? {
        return Ok(pl.finish());
    }
    if options.realtime_scheduling {
        if let Some(w) = rt::try_realtime(80).warning("plant-sim") {
            eprintln!("{w}");
        }
    }
    if options.clock == Clock::Realtime {
        if let Err(rt::OsError { errno, .. }) = rt::precise_timers() {
            eprintln!(
                "plant-sim: timer slack not reduced (errno {errno}): ticks may start up to \
                 50 µs late"
            );
        }
    }
    let timer = rt::DeadlineTimer::new().map_err(RunError::Timer)?;
    eprintln!("plant-sim: session {} started", pl.session());
    let period = pl.period_ns();
    let t0 = rt::monotonic_ns() + 5_000_000;
    if options.clock == Clock::Realtime {
        rt::sleep_until_ns(t0);
    }
    pl.publish(0)?;
    let mut served = PlantRun {
        pl: &mut pl,
        ticks: options.ticks,
        n: 0,
        t0,
        period,
        peer_timeout: options.peer_timeout,
        timer,
        answers: (false, false),
        end: RunEnd::Complete,
    };
    let mut peer_error = None;
    if options.ticks > 0 {
        match serve::serve(&mut served, Spin::for_clock(options.clock)) {
            Ok(ServeEnd::EndOfRun) => {}
            Ok(ServeEnd::Shutdown) => served.end = RunEnd::Shutdown,
            Err(ServeError::PeerGone(why)) => {
                served.end = RunEnd::PeerTimeout;
                peer_error = Some(why);
            }
            Err(ServeError::Channel(e)) => return Err(e.into()),
            Err(e) => return Err(RunError::Peer(e.to_string())),
        }
    }
    let end = served.end;
    // Late answers to the last ticks.
    std::thread::sleep(Duration::from_millis(20));
    pl.collect()?;
    let counters = pl.finish();
    if let Some(tap) = pl.take_recorder() {
        crate::recording::finish(tap, options.record.as_ref())?;
    }
    let records_dropped = pl.records_dropped();
    if let Some(writer) = pl.take_tick_writer() {
        writer.finish()?;
    }
    if let Some(dir) = &options.out {
        write_counters(dir, &counters, records_dropped, options, period, end)?;
    }
    if let Some(why) = peer_error {
        return Err(RunError::Peer(format!(
            "{why}; the arm was halted (records written)"
        )));
    }
    Ok(counters)
}

/// Waits for the controller and the recogniser to connect; false when a shutdown was
/// asked for meanwhile.
fn wait_for_peers(pl: &PlantLoop, options: &RunOptions) -> Result<bool, RunError> {
    let t_wait = rt::monotonic_ns();
    while !pl.peers_connected() {
        if rt::shutdown_requested() {
            eprintln!(
                "plant-sim: {} before the peers connected: shutting down",
                rt::signal_name(rt::shutdown_signal())
            );
            return Ok(false);
        }
        if rt::monotonic_ns() - t_wait > options.peer_timeout.as_nanos() as u64 {
            return Err(RunError::Peer(format!(
                "the controller and recogniser did not connect within {:?}",
                options.peer_timeout
            )));
        }
        std::thread::sleep(Duration::from_millis(2));
    }
    Ok(true)
}

/// The plant served as a [`Tick`]: state *n* is out; a tick is ready when its answers came
/// (lockstep: the command and the intent) or its deadline passed (realtime); its work is
/// the step, its publication the state *n + 1* (in realtime at its absolute start time
/// t₀ + (n + 1)·T).
struct PlantRun<'a> {
    pl: &'a mut PlantLoop,
    ticks: u64,
    /// The tick whose answers are awaited (state `n` is out).
    n: u64,
    t0: u64,
    period: u64,
    peer_timeout: Duration,
    timer: rt::DeadlineTimer,
    /// What the last poll found: (the tick's command, its intent).
    answers: (bool, bool),
    end: RunEnd,
}

impl PlantRun<'_> {
    /// The tick's absolute deadline: one period after the state went out (what the miss
    /// counter and the latency histogram both measure), but never past the next tick's
    /// start t₀ + (n + 1)·T — a state published late must not push the schedule back
    /// (each tick's step would add its duration to the lag).
    fn deadline(&self) -> u64 {
        (self.pl.published_ns() + self.period).min(self.t0 + (self.n + 1) * self.period)
    }
}

impl Tick for PlantRun<'_> {
    type Counters = PlantCounters;

    fn process(&self) -> &'static str {
        "plant-sim"
    }

    fn clock(&self) -> Clock {
        self.pl.clock()
    }

    fn poll_inputs(&mut self) -> Result<bool, ChannelError> {
        self.answers = self.pl.collect()?;
        let (command, intent) = self.answers;
        Ok(match self.pl.clock() {
            Clock::Lockstep => command && intent,
            Clock::Realtime => command || rt::monotonic_ns() >= self.deadline(),
        })
    }

    /// The plant's tick has no work budget: its deadline is the clock itself.
    fn budget_ns(&self) -> Option<u64> {
        None
    }

    fn work(&mut self, _time: &TickTime) -> Result<(), ChannelError> {
        self.pl.step();
        Ok(())
    }

    /// The next state, at its absolute start time in realtime; `END_OF_RUN` on the last.
    fn publish(&mut self, _time: &TickTime) -> Result<Polled, ChannelError> {
        if self.pl.clock() == Clock::Realtime {
            rt::sleep_until_ns(self.t0 + (self.n + 1) * self.period);
        }
        self.n += 1;
        let last = self.n == self.ticks;
        self.pl
            .publish(if last { state_flags::END_OF_RUN } else { 0 })?;
        Ok(if last {
            Polled::EndOfRun
        } else {
            Polled::Worked
        })
    }

    fn postprocess(&mut self, _time: &TickTime) {}

    /// Lockstep: the missing answer's wake-up (10 ms at most); realtime: the command's
    /// wake-up or the high-resolution timer at the deadline — never a listener timeout,
    /// which rounds to the kernel tick (docs/DRIVER.md, "Pacing").
    fn wait(&mut self) -> Result<(), ChannelError> {
        let inbox_wait = Duration::from_millis(10);
        match self.pl.clock() {
            Clock::Lockstep if !self.answers.0 => self.pl.ports().command.wait(inbox_wait)?,
            Clock::Lockstep => self.pl.ports().intent.wait(inbox_wait)?,
            Clock::Realtime => {
                let deadline = self.deadline();
                self.pl.ports().command.wait_until(&self.timer, deadline)?
            }
        };
        Ok(())
    }

    fn counters(&self) -> PlantCounters {
        self.pl.counters()
    }

    fn tick_counts(&self) -> TickCounts {
        let c = self.pl.counters();
        TickCounts {
            worked: c.ticks,
            superseded: 0,
            lost: 0,
            budget_overruns: c.deadline_misses,
            deferred: 0,
        }
    }

    fn report(&mut self, _polled: Polled) -> Result<(), ServeError> {
        if let Some((last, halted, late_ns)) = self.pl.take_watchdog_trip() {
            eprintln!(
                "plant-sim: watchdog: no command since state {last}; arm halted at state \
                 {halted} ({} ticks later, {:.2} ms after its deadline; the controller is \
                 gone or late)",
                halted - last,
                late_ns as f64 / 1e6
            );
        }
        Ok(())
    }

    /// Lockstep: an answer missing for the peer time-out halts the arm (the watchdog's
    /// step: no stale command is applied) and sends a last state that says so.
    fn idle(&mut self, idle_ns: u64) -> Result<(), ServeError> {
        if self.pl.clock() != Clock::Lockstep || idle_ns <= self.peer_timeout.as_nanos() as u64 {
            return Ok(());
        }
        let c = self.answers.0;
        let why = format!(
            "tick {}: no {} within {:?} (the {} is gone?)",
            self.n,
            if c { "intent" } else { "command" },
            self.peer_timeout,
            if c { "recogniser" } else { "controller" }
        );
        self.pl.halt_step();
        eprintln!(
            "plant-sim: {why}: arm halted (watchdog), run ended at state {}",
            self.pl.sequence() + 1
        );
        self.pl.publish(state_flags::END_OF_RUN)?;
        Err(ServeError::PeerGone(why))
    }

    /// Stop the arm; the last state (a new sequence number, not a repeat the peers would
    /// drop as a duplicate) tells the peers to end.
    fn shutdown(&mut self) -> Result<(), ServeError> {
        eprintln!(
            "plant-sim: {} at tick {}: arm halted, last state sent",
            rt::signal_name(rt::shutdown_signal()),
            self.n
        );
        self.pl.final_halt_step();
        self.pl.publish(state_flags::END_OF_RUN)?;
        Ok(())
    }
}

fn write_counters(
    dir: &Path,
    counters: &PlantCounters,
    records_dropped: u64,
    options: &RunOptions,
    period_ns: u64,
    end: RunEnd,
) -> Result<(), RunError> {
    let werr = |path: &Path| {
        let path = path.display().to_string();
        move |source| RunError::Write { path, source }
    };
    std::fs::create_dir_all(dir).map_err(werr(dir))?;
    let json = serde_json::json!({
        "clock": options.clock.name(),
        "rate_hz": 1e9 / period_ns as f64,
        "period_ns": period_ns,
        "ticks": counters.ticks,
        "deadline_misses": counters.deadline_misses,
        "commands_missing": counters.commands_missing,
        "commands_rejected": counters.commands_rejected,
        "watchdog_halts": counters.watchdog_halts,
        "late_commands": counters.late_commands,
        "watchdog_trips": counters.watchdog_trips,
        "worst_halt_delay_ticks": counters.worst_halt_delay_ticks,
        "worst_halt_delay_ns": counters.worst_halt_delay_ns,
        "duplicate_commands": counters.duplicate_commands,
        "out_of_order_commands": counters.out_of_order_commands,
        "foreign_commands": counters.foreign_commands,
        "records_dropped": records_dropped,
        "ended": end.name(),
    });
    let path = dir.join("plant.json");
    std::fs::write(
        &path,
        serde_json::to_string_pretty(&json).unwrap_or_default() + "\n",
    )
    .map_err(werr(&path))?;
    Ok(())
}
