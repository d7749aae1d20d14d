//! Real processes for the bridge's tests and its latency bench: the loop's binaries found
//! next to this one, children whose stderr lines are kept with their arrival time, killed
//! and reaped however the caller leaves, and free loopback ports.

use std::io::BufRead;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// The folder of the workspace's binaries (`plant-sim`, `controller`, `recognizer`,
/// `teleop-bridge`): the folder of `exe`, or its parent when `exe` is a test in `deps`.
/// Missing siblings are built with cargo (release when the folder is `release`).
pub fn bin_dir(exe: &Path) -> Result<PathBuf, String> {
    let mut dir = exe
        .parent()
        .ok_or("the executable has no folder")?
        .to_path_buf();
    if dir.ends_with("deps") {
        dir.pop();
    }
    let missing = ["plant-sim", "recognizer", "controller"]
        .iter()
        .any(|n| !dir.join(n).exists());
    if missing {
        let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
        let mut cmd = Command::new(cargo);
        cmd.args([
            "build",
            "-p",
            "plant-sim",
            "-p",
            "recognizer",
            "-p",
            "controller",
        ]);
        if dir.ends_with("release") {
            cmd.arg("--release");
        }
        let ok = cmd.status().map_err(|e| format!("cannot run cargo: {e}"))?;
        if !ok.success() {
            return Err("building plant-sim, recognizer and controller failed".into());
        }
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

/// A child process whose stderr lines are kept with the time each arrived.
pub struct Proc {
    /// Its name in messages.
    pub name: String,
    child: Child,
    lines: Arc<Mutex<Vec<(Instant, String)>>>,
}

impl Proc {
    /// Starts `cmd` (stdout discarded, stderr kept).
    pub fn spawn(name: &str, mut cmd: Command) -> Result<Proc, String> {
        let mut child = cmd
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .map_err(|e| format!("cannot start {name}: {e}"))?;
        let lines = Arc::new(Mutex::new(Vec::new()));
        let stderr = child.stderr.take().ok_or("no stderr pipe")?;
        let keep = lines.clone();
        std::thread::spawn(move || {
            for line in std::io::BufReader::new(stderr)
                .lines()
                .map_while(Result::ok)
            {
                if let Ok(mut l) = keep.lock() {
                    l.push((Instant::now(), line));
                }
            }
        });
        Ok(Proc {
            name: name.to_string(),
            child,
            lines,
        })
    }

    /// Its process id.
    pub fn pid(&self) -> u32 {
        self.child.id()
    }

    /// The stderr lines so far.
    pub fn lines(&self) -> Vec<(Instant, String)> {
        self.lines.lock().map(|l| l.clone()).unwrap_or_default()
    }

    /// All of stderr so far, one string.
    pub fn stderr(&self) -> String {
        let l: Vec<String> = self.lines().into_iter().map(|(_, s)| s).collect();
        l.join("\n")
    }

    /// The first line after `since` that contains `pattern`, waiting up to `timeout`.
    pub fn wait_line(
        &self,
        pattern: &str,
        since: Instant,
        timeout: Duration,
    ) -> Option<(Instant, String)> {
        let until = Instant::now() + timeout;
        loop {
            if let Some(hit) = self
                .lines()
                .into_iter()
                .find(|(t, l)| *t >= since && l.contains(pattern))
            {
                return Some(hit);
            }
            if Instant::now() > until {
                return None;
            }
            std::thread::sleep(Duration::from_millis(2));
        }
    }

    /// Sends `signal` (e.g. `libc::SIGKILL`).
    pub fn signal(&self, signal: i32) {
        // SAFETY: kill(2) on our own child's pid.
        unsafe {
            libc::kill(self.child.id() as i32, signal);
        }
    }

    /// Its exit status if it has exited (not waiting, not killing).
    pub fn exited(&mut self) -> Option<std::process::ExitStatus> {
        self.child.try_wait().ok().flatten()
    }

    /// Waits up to `timeout` for the exit; None if it is still running (then killed).
    pub fn wait(&mut self, timeout: Duration) -> Option<std::process::ExitStatus> {
        let until = Instant::now() + timeout;
        loop {
            if let Ok(Some(status)) = self.child.try_wait() {
                // Let the reader thread take the last lines.
                std::thread::sleep(Duration::from_millis(50));
                return Some(status);
            }
            if Instant::now() > until {
                let _ = self.child.kill();
                let _ = self.child.wait();
                return None;
            }
            std::thread::sleep(Duration::from_millis(5));
        }
    }
}

impl Drop for Proc {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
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
