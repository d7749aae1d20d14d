//! `controller demo --zenoh ENDPOINT [--zenoh-namespace NS]`: the run's channels on Zenoh,
//! through a `teleop-bridge` process of its own listening on ENDPOINT under the key prefix
//! NS (its `--namespace`; default `teleop/<run prefix>`) (docs/DISTRIBUTED.md). Started
//! before the loop, so that an endpoint that does not parse or cannot be bound is one line
//! and a failed demo before any loop process runs; stopped (killed and reaped) with the demo.

use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// The running bridge; killed and reaped when dropped.
pub struct Bridge(Child);

impl Drop for Bridge {
    fn drop(&mut self) {
        // The bridge ends by itself after the plant's last state (and then writes its
        // summary to its log); a bridge still running after that is killed.
        let until = Instant::now() + Duration::from_secs(2);
        while Instant::now() < until {
            if let Ok(Some(_)) = self.0.try_wait() {
                return;
            }
            std::thread::sleep(Duration::from_millis(10));
        }
        let _ = self.0.kill();
        let _ = self.0.wait();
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
    let exe = dir.join(format!("teleop-bridge{}", std::env::consts::EXE_SUFFIX));
    if let (false, Ok(cargo)) = (exe.exists(), std::env::var("CARGO")) {
        let mut cmd = Command::new(cargo);
        cmd.args(["build", "-p", "teleop-bridge"]);
        if dir.ends_with("release") {
            cmd.arg("--release");
        }
        let ok = cmd
            .stdout(Stdio::null())
            .status()
            .map_err(|e| e.to_string())?;
        if !ok.success() {
            return Err("building teleop-bridge failed (see cargo's output)".into());
        }
    }
    if !exe.exists() {
        return Err(format!(
            "--zenoh: {} not found: build it with `cargo build --release -p teleop-bridge`",
            exe.display()
        ));
    }
    let log_path = out.join("bridge.log");
    let log = std::fs::File::create(&log_path)
        .map_err(|e| format!("cannot create {}: {e}", log_path.display()))?;
    let namespace = namespace.map_or_else(|| format!("teleop/{prefix}"), str::to_string);
    let mut child = Command::new(&exe)
        .args(["--prefix", prefix, "--listen", endpoint, "--task", task])
        .args(["--namespace", &namespace])
        // The demo trains its model after the bridge has started: the loop's channels may
        // take a while to appear. The bridge ends with the run, or is killed with the demo.
        .args(["--wait", "3600"])
        .stdout(Stdio::null())
        .stderr(log)
        .spawn()
        .map_err(|e| format!("cannot start teleop-bridge: {e}"))?;
    let until = Instant::now() + Duration::from_secs(20);
    loop {
        let text = std::fs::read_to_string(&log_path).unwrap_or_default();
        if let Some(status) = child.try_wait().map_err(|e| e.to_string())? {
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
            let _ = child.wait();
            return Err(format!(
                "--zenoh {endpoint}: teleop-bridge did not open its session within 20 s"
            ));
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}
