//! Real processes for the bridge's tests and its latency bench, on the workspace's one
//! process harness (`teleop-harness`): the loop's binaries found next to this one, children
//! whose stderr lines are kept with their arrival time, killed and reaped however the
//! caller leaves, and free loopback ports.

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};
use teleop_harness::{Output, Process, Stream};

/// The folder of the workspace's binaries (`plant-sim`, `controller`, `recognizer`,
/// `teleop-bridge`): the folder of `exe`, or its parent when `exe` is a test in `deps`.
/// Missing siblings are built with cargo (release when the folder is `release`).
pub fn bin_dir(exe: &Path) -> Result<PathBuf, String> {
    let dir = teleop_harness::bin_dir_of(exe).ok_or("the executable has no folder")?;
    let loop_packages = ["plant-sim", "recognizer", "controller"];
    let missing = loop_packages
        .iter()
        .any(|n| teleop_harness::sibling(&dir, n).is_err());
    if missing {
        teleop_harness::cargo_build(&dir, &loop_packages, false).map_err(|e| e.to_string())?;
    }
    Ok(dir)
}

/// A free TCP port on 127.0.0.1 (the kernel's choice; released before it is returned, so
/// another process could take it in between — rare enough for tests).
pub fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .map(|a| a.port())
        .unwrap_or(0)
}

/// A child process whose stderr lines are kept with the time each arrived; killed and
/// reaped when dropped, then what dead nodes left in shared memory is removed.
pub struct Proc {
    /// Its name in messages.
    pub name: String,
    process: Process,
}

impl Proc {
    /// Starts `cmd` (stdout discarded, stderr kept).
    pub fn spawn(name: &str, cmd: Command) -> Result<Proc, String> {
        let process =
            Process::spawn(name, cmd, Output::Null, Output::Lines).map_err(|e| e.to_string())?;
        Ok(Proc {
            name: name.to_string(),
            process,
        })
    }

    /// Its process id.
    pub fn pid(&self) -> u32 {
        self.process.pid()
    }

    /// The stderr lines so far.
    pub fn lines(&self) -> Vec<(Instant, String)> {
        self.process.lines(Stream::Stderr)
    }

    /// All of stderr so far, one string.
    pub fn stderr(&self) -> String {
        self.process.log_text()
    }

    /// The first line after `since` that contains `pattern`, waiting up to `timeout`.
    pub fn wait_line(
        &self,
        pattern: &str,
        since: Instant,
        timeout: Duration,
    ) -> Option<(Instant, String)> {
        self.process
            .wait_for_line_after(Stream::Stderr, pattern, since, timeout)
            .ok()
    }

    /// Sends `signal` (e.g. `libc::SIGKILL`); nothing once it has been reaped.
    pub fn signal(&self, signal: i32) {
        let _ = self.process.signal(signal);
    }

    /// Its exit status if it has exited (not waiting, not killing).
    pub fn exited(&mut self) -> Option<std::process::ExitStatus> {
        self.process.exited().ok().flatten()
    }

    /// Waits up to `timeout` for the exit; None if it is still running (then killed).
    pub fn wait(&mut self, timeout: Duration) -> Option<std::process::ExitStatus> {
        self.process.wait_for(timeout).ok()
    }
}

impl Drop for Proc {
    fn drop(&mut self) {
        let _ = self.process.kill();
        shm_types::services::cleanup_dead_nodes();
    }
}

/// Trains a recogniser model for the planar task into `dir` (three scripted
/// demonstrations, the paper preset with composed task input, no model selection: the
/// light model the loop's own tests use); returns its path.
pub fn train_planar_model(bins: &Path, dir: &Path) -> Result<PathBuf, String> {
    std::fs::create_dir_all(dir).map_err(|e| format!("{}: {e}", dir.display()))?;
    let train = dir.join("train.csv");
    let model = dir.join("model.json");
    let ok = Command::new(bins.join("plant-sim"))
        .args([
            "synth", "--task", "planar", "--runs", "3", "--seed", "1", "--out",
        ])
        .arg(&train)
        .stderr(Stdio::null())
        .status()
        .map_err(|e| e.to_string())?;
    if !ok.success() {
        return Err("plant-sim synth failed".into());
    }
    let ok = Command::new(bins.join("recognizer"))
        .arg("train")
        .arg("--data")
        .arg(&train)
        .arg("--out")
        .arg(&model)
        .args([
            "--preset",
            "paper",
            "--task-input",
            "composed",
            "--select",
            "off",
        ])
        .stderr(Stdio::null())
        .status()
        .map_err(|e| e.to_string())?;
    if !ok.success() {
        return Err("recognizer train failed".into());
    }
    Ok(model)
}

/// The commands of one loop's processes on run prefix `prefix`, realtime, no real-time
/// scheduling requests (the tests' machine grants none).
pub struct LoopCommands<'a> {
    /// The binaries' folder.
    pub bins: &'a Path,
    /// The run prefix.
    pub prefix: &'a str,
}

impl LoopCommands<'_> {
    /// `plant-sim run` for `seconds`, writing its records to `out`.
    pub fn plant(&self, seconds: f64, seed: u64, out: &Path) -> Command {
        let mut c = Command::new(self.bins.join("plant-sim"));
        c.args([
            "run",
            "--prefix",
            self.prefix,
            "--clock",
            "realtime",
            "--no-rt",
        ])
        .arg("--duration")
        .arg(seconds.to_string())
        .arg("--seed")
        .arg(seed.to_string())
        .arg("--out")
        .arg(out);
        c
    }

    /// `controller run` (adaptive assist).
    pub fn controller(&self) -> Command {
        let mut c = Command::new(self.bins.join("controller"));
        c.args([
            "run",
            "--prefix",
            self.prefix,
            "--clock",
            "realtime",
            "--no-rt",
        ]);
        c
    }

    /// `recognizer run`, woken by each state (`--clock lockstep`: it reads each state as
    /// it arrives instead of half a period later).
    pub fn recognizer(&self, model: &Path) -> Command {
        let mut c = Command::new(self.bins.join("recognizer"));
        c.args([
            "run",
            "--prefix",
            self.prefix,
            "--clock",
            "lockstep",
            "--no-rt",
            "--model",
        ])
        .arg(model);
        c
    }
}
