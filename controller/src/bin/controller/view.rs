//! `controller demo --view [ADDR]`: the live view (`teleop-view`) beside the loop.
//!
//! Started after the recogniser is trained and before any process of the loop: the view
//! binds its address first and says so on its stdout, so an address in use or not this
//! machine's is one line and a failed demo before the loop starts. The view then waits for
//! the run's channels, serves while the loop runs (its own process, at the lowest priority,
//! read-only on the channels) and leaves after the run's last state.

use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};
use teleop_harness::{Output, Process, Stream};

/// The running view process; stopped and reaped when dropped.
pub struct ViewProcess {
    process: Process,
}

/// Starts `teleop-view` (next to the other binaries in `dir`; built first under cargo
/// when `build`) on run `prefix` at `addr`, its stderr in `<out>/view.log`; returns once it
/// listens.
pub fn start(
    addr: &str,
    build: bool,
    dir: &Path,
    prefix: &str,
    task: &str,
    arm: Option<&Path>,
    out: &Path,
) -> Result<ViewProcess, String> {
    if let (Ok(_), true) = (std::env::var("CARGO"), build) {
        teleop_harness::cargo_build(dir, &["teleop-view"], true)
            .map_err(|_| "building teleop-view failed (see cargo's output)")?;
    }
    let exe = teleop_harness::sibling(dir, "teleop-view").map_err(|e| {
        format!("--view: {e}: build it with `cargo build --release -p teleop-view`")
    })?;
    let log_path = out.join("view.log");
    let mut cmd = Command::new(&exe);
    cmd.args(["--prefix", prefix, "--listen", addr, "--task", task]);
    // The loop's processes start right after; training is done, so a minute is generous.
    cmd.args(["--wait", "60", "--linger", "1"]);
    if let Some(arm) = arm {
        cmd.arg("--arm").arg(arm);
    }
    cmd.stdin(Stdio::null());
    let process = Process::spawn(
        "teleop-view",
        cmd,
        Output::Lines,
        Output::File(log_path.clone()),
    )
    .map_err(|e| e.to_string())?;
    let mut view = ViewProcess { process };
    // Its first line on stdout, or none: it exited, or said nothing for 30 s.
    let until = Instant::now() + Duration::from_secs(30);
    let listening = loop {
        let ended = !view.process.is_running() || Instant::now() > until;
        if let Some((_, line)) = view.process.lines(Stream::Stdout).into_iter().next() {
            break line;
        }
        if ended {
            break String::new();
        }
        std::thread::sleep(Duration::from_millis(10));
    };
    match listening.trim().strip_prefix("teleop-view: listening on ") {
        Some(url) => {
            eprintln!(
                "controller demo: live view on {url} (in Foxglove: Open connection → Foxglove WebSocket → {url})"
            );
            Ok(view)
        }
        None => {
            let _ = view.process.kill();
            let why = view.process.log_tail(1);
            let why = if why.is_empty() {
                "it did not say it listens"
            } else {
                why.trim()
            };
            let why = why.strip_prefix("teleop-view: ").unwrap_or(why);
            // The view names the address it parsed (`--listen A: why`): say it once.
            let why = match why.split_once(": ") {
                Some((listen, rest)) if listen.starts_with("--listen ") => rest,
                _ => why,
            };
            Err(format!("--view {addr}: {why}"))
        }
    }
}

impl Drop for ViewProcess {
    fn drop(&mut self) {
        // It leaves by itself shortly after the run's last state; else (the loop failed)
        // it is killed, and what its node left in shared memory is removed.
        if self.process.wait_for(Duration::from_secs(3)).is_err() {
            shm_types::services::cleanup_dead_nodes();
        }
    }
}
