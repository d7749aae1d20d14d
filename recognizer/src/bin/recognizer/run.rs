//! `recognizer run`: the recogniser process of the closed loop.

use clap::Args;
use recognizer::model;
use std::path::PathBuf;

#[derive(Args)]
pub struct RunArgs {
    /// Run prefix of the iceoryx2 services (teleop/<prefix>/...).
    #[arg(long)]
    prefix: String,
    /// Model JSON written by `recognizer train` (with a task layer, x,y,z channels).
    #[arg(long)]
    model: PathBuf,
    /// Exit with an error when no plant state comes for this many seconds (the plant is
    /// gone and did not come back).
    #[arg(long, default_value_t = 30.0)]
    idle_timeout: f64,
    /// Report the plant's state as stale (once, on stderr) after this many seconds without
    /// a state.
    #[arg(long, default_value_t = 0.05)]
    stale_after: f64,
    /// The plant's pacing: lockstep (woken by each state: the plant waits for the intent)
    /// or realtime (reads each state half a period after it was due, off the controller's
    /// state → command path).
    #[arg(long, value_enum, default_value = "lockstep")]
    clock: ClockArg,
    /// Pin the process to these CPUs (`taskset -c` syntax: 1, 0,2, 0-3) before it opens
    /// its channels; `controller demo` chooses them in realtime (`--cpus`).
    #[arg(long, value_name = "LIST")]
    cpu: Option<String>,
    /// Do not try mlockall and SCHED_FIFO.
    #[arg(long)]
    no_rt: bool,
    /// Per-tick work budget as a fraction of the plant's period, in (0, 1] (realtime:
    /// a CUSUM replay that does not fit is spread over the next ticks, and every tick
    /// over the budget is counted; lockstep has no deadline).
    #[arg(long, default_value_t = shm_types::budget::Budget::DEFAULT_FRACTION)]
    budget: f64,
    /// Test only (`controller latency --inject`): a busy wait of this many ns added to
    /// every tick's compute (inside its measured compute time).
    #[arg(long, hide = true, default_value_t = 0)]
    inject_busy_ns: u64,
    /// Check every option (the model above all) and exit without running (`controller
    /// demo` does this before it starts anything).
    #[arg(long)]
    check: bool,
}

/// The loop's pacing (`plant-sim run --clock`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum ClockArg {
    /// The plant steps when the tick's command and intent arrived.
    Lockstep,
    /// Wall clock, absolute deadlines.
    Realtime,
}

pub fn run_process(a: &RunArgs) -> Result<(), String> {
    use recognizer::process::{self, RecognizerLoop};
    if let (Some(list), false) = (&a.cpu, a.check) {
        shm_types::rt::pin_process("recognizer", list).map_err(|e| e.to_string())?;
    }
    let budget = shm_types::budget::Budget::from_fraction("--budget", a.budget)
        .map_err(|e| e.to_string())?;
    let idle_timeout =
        teleop_cli::seconds("--idle-timeout", a.idle_timeout).map_err(|e| e.to_string())?;
    let stale_after =
        teleop_cli::seconds("--stale-after", a.stale_after).map_err(|e| e.to_string())?;
    let started = std::time::Instant::now();
    let model = model::load_lhmm(&a.model).map_err(|e| format!("--model: {e}"))?;
    let loaded = started.elapsed();
    let names =
        shm_types::services::ServiceNames::new(&a.prefix).map_err(|e| format!("--prefix: {e}"))?;
    if a.check {
        return Ok(());
    }
    shm_types::inject::set_busy_wait_ns(a.inject_busy_ns);
    shm_types::rt::install_shutdown_handler()
        .map_err(|e| format!("cannot install the SIGINT/SIGTERM handler: {e}"))?;
    let node = shm_types::services::node("recognizer").map_err(|e| e.to_string())?;
    let schedule = match a.clock {
        ClockArg::Lockstep => shm_types::serve::ClockMode::Lockstep,
        ClockArg::Realtime => shm_types::serve::ClockMode::Realtime,
    };
    let mut rl = RecognizerLoop::new(&model, &node, &names, schedule).map_err(|e| e.to_string())?;
    rl.set_budget(budget);
    // Said once, before the first tick: how long a (re)started recogniser took to join.
    let ms = |d: std::time::Duration| d.as_secs_f64() * 1e3;
    eprintln!(
        "recognizer: ready in {:.1} ms (model {:.1} ms, node and channels {:.1} ms)",
        ms(started.elapsed()),
        ms(loaded),
        ms(started.elapsed() - loaded)
    );
    let c =
        process::run_with(rl, idle_timeout, stale_after, !a.no_rt).map_err(|e| e.to_string())?;
    eprintln!(
        "recognizer: {} states processed, {} superseded, {} lost to the buffer's overflow, {} \
         rejected (tool position); budget {}: {} ticks over, {} intents late, {} ticks \
         deferring replay work ({} replays forced), {} warm-ups skipped; dropped: {} \
         duplicate, {} out-of-order, {} stale-session states; {} sessions, {} non-finite \
         estimates",
        c.processed,
        c.overruns,
        c.lost_states,
        c.rejected_states,
        a.budget,
        c.budget_overruns,
        c.deadline_misses,
        c.deferred_ticks,
        c.forced_replays,
        c.warmups_skipped,
        c.duplicates,
        c.out_of_order,
        c.stale_sessions,
        c.sessions,
        c.nonfinite_estimates
    );
    Ok(())
}
