//! `controller demo --view [ADDR]`: the live view (`teleop-view`) beside the loop.
//!
//! Started after the recogniser is trained and before any process of the loop: the view
//! binds its address first and says so on its stdout, so an address in use or not this
//! machine's is one line and a failed demo before the loop starts. The view then waits for
//! the run's channels, serves while the loop runs (its own process, at the lowest priority,
//! read-only on the channels) and leaves after the run's last state.

use std::io::BufRead;
use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// The running view process; stopped and reaped when dropped.
pub struct ViewProcess {
    child: Child,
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
    let exe = dir.join(format!("teleop-view{}", std::env::consts::EXE_SUFFIX));
    if let (Ok(cargo), true) = (std::env::var("CARGO"), build) {
        let release = dir.file_name().is_some_and(|n| n == "release");
        let mut cmd = Command::new(cargo);
        cmd.args(["build", "-q", "-p", "teleop-view"]);
        if release {
            cmd.arg("--release");
        }
        let status = cmd
            .stdout(Stdio::null())
            .status()
            .map_err(|e| format!("cannot run cargo: {e}"))?;
        if !status.success() {
            return Err("building teleop-view failed (see cargo's output)".into());
        }
    }
    if !exe.exists() {
        return Err(format!(
            "--view: {} not found: build it with `cargo build --release -p teleop-view`",
            exe.display()
        ));
    }
    let log_path = out.join("view.log");
    let log = std::fs::File::create(&log_path)
        .map_err(|e| format!("cannot create {}: {e}", log_path.display()))?;
    let mut cmd = Command::new(&exe);
    cmd.args(["--prefix", prefix, "--listen", addr, "--task", task]);
    // The loop's processes start right after; training is done, so a minute is generous.
    cmd.args(["--wait", "60", "--linger", "1"]);
    if let Some(arm) = arm {
        cmd.arg("--arm").arg(arm);
    }
    let mut child = cmd
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::from(log))
        .spawn()
        .map_err(|e| format!("cannot start teleop-view: {e}"))?;
    let stdout = child.stdout.take().ok_or("teleop-view has no stdout")?;
    let (tx, rx) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        let mut line = String::new();
        let _ = std::io::BufReader::new(stdout).read_line(&mut line);
        let _ = tx.send(line);
    });
    let mut view = ViewProcess { child };
    let line = rx.recv_timeout(Duration::from_secs(30)).unwrap_or_default();
    match line.trim().strip_prefix("teleop-view: listening on ") {
        Some(url) => {
            eprintln!(
                "controller demo: live view on {url} (in Foxglove: Open connection → Foxglove WebSocket → {url})"
            );
            Ok(view)
        }
        None => {
            let _ = view.child.kill();
            let _ = view.child.wait();
            let why = std::fs::read_to_string(&log_path).unwrap_or_default();
            let why = why
                .lines()
                .last()
                .unwrap_or("it did not say it listens")
                .trim();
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
        let since = Instant::now();
        while since.elapsed() < Duration::from_secs(3) {
            if let Ok(Some(_)) = self.child.try_wait() {
                return;
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        let _ = self.child.kill();
        let _ = self.child.wait();
        shm_types::services::cleanup_dead_nodes();
    }
}
