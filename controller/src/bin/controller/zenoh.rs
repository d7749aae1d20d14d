//! `controller demo --zenoh ENDPOINT [--zenoh-namespace NS]`: the run's channels on Zenoh,
//! through a `teleop-bridge` process of its own listening on ENDPOINT under the key prefix
//! NS (its `--namespace`; default `teleop/<run prefix>`) (docs/DISTRIBUTED.md). Started
//! before the loop, so that an endpoint that does not parse or cannot be bound is one line
//! and a failed demo before any loop process runs; stopped (killed and reaped) with the demo.

use std::path::Path;
use std::process::Command;
use std::time::{Duration, Instant};
use teleop_harness::Process;

/// The running bridge; killed and reaped when dropped.
pub struct Bridge(Process);

impl Drop for Bridge {
    fn drop(&mut self) {
        // The bridge ends by itself after the plant's last state (and then writes its
        // summary to its log); a bridge still running after that is killed.
        let _ = self.0.wait_for(Duration::from_secs(2));
    }
}

/// Starts `teleop-bridge --prefix PREFIX --listen ENDPOINT [--namespace NS]` (from `dir`,
/// built first when run under cargo), its stderr in `out/bridge.log`, and waits until its
/// Zenoh session is open. None without `--zenoh`.
pub fn start(
    endpoint: Option<&str>,
    namespace: Option<&str>,
    dir: &Path,
    prefix: &str,
    task: &str,
    out: &Path,
) -> Result<Option<Bridge>, String> {
    let Some(endpoint) = endpoint else {
        return Ok(None);
    };
    if let (Err(_), Ok(_)) = (
        teleop_harness::sibling(dir, "teleop-bridge"),
        std::env::var("CARGO"),
    ) {
        teleop_harness::cargo_build(dir, &["teleop-bridge"], false)
            .map_err(|_| "building teleop-bridge failed (see cargo's output)")?;
    }
    let exe = teleop_harness::sibling(dir, "teleop-bridge").map_err(|e| {
        format!("--zenoh: {e}: build it with `cargo build --release -p teleop-bridge`")
    })?;
    let log_path = out.join("bridge.log");
    let namespace = namespace.map_or_else(|| format!("teleop/{prefix}"), str::to_string);
    let mut cmd = Command::new(&exe);
    cmd.args(["--prefix", prefix, "--listen", endpoint, "--task", task])
        .args(["--namespace", &namespace])
        // The demo trains its model after the bridge has started: the loop's channels may
        // take a while to appear. The bridge ends with the run, or is killed with the demo.
        .args(["--wait", "3600"]);
    let mut child = Process::logged("teleop-bridge", cmd, &log_path).map_err(|e| e.to_string())?;
    let until = Instant::now() + Duration::from_secs(20);
    loop {
        let text = child.log_text();
        if let Some(status) = child.exited().map_err(|e| e.to_string())? {
            // The bridge's one line names its own flag: say it as the demo's.
            let line = text
                .lines()
                .last()
                .unwrap_or("")
                .trim_start_matches("teleop-bridge: ");
            let line = line
                .strip_prefix(&format!("--listen {endpoint:?}: "))
                .unwrap_or(line);
            return Err(format!(
                "--zenoh {endpoint}: {line} (teleop-bridge {status})"
            ));
        }
        if text.contains("teleop-bridge: zenoh ") {
            eprintln!("controller demo: the run's channels are on Zenoh at {endpoint} (namespace {namespace})");
            return Ok(Some(Bridge(child)));
        }
        if Instant::now() > until {
            let _ = child.kill();
            return Err(format!(
                "--zenoh {endpoint}: teleop-bridge did not open its session within 20 s"
            ));
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}
