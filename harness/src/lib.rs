//! # teleop-harness — the workspace's one way to run a child process
//!
//! The launcher (`controller demo`), the latency benchmark, the Zenoh bridge's bench and
//! every integration test start real processes: the plant, the controller, the recogniser,
//! the live view, a driver. They all need the same five things, done here once:
//!
//! 1. **Start a named child** ([`Process::spawn`], [`Process::logged`]) with each of its
//!    output streams sent nowhere, inherited, written to a log file, or kept line by line
//!    with each line's arrival time ([`Output`]).
//! 2. **Wait with a deadline** ([`Process::wait_for`], [`wait_all`] for a loop of several):
//!    a child that overruns is killed, reaped and reported with the last lines of its log,
//!    never waited for forever.
//! 3. **End it by pid** ([`Process::signal`], [`Process::terminate`]: SIGTERM, then SIGKILL
//!    after a grace period; [`Process::kill`]). A pid is only signalled while its child is
//!    not reaped, so a recycled pid is never hit.
//! 4. **Always reap**: a [`Process`] is a guard; dropped while its child runs (a returned
//!    error, a failed assertion, a panic), it SIGKILLs and reaps it. No zombie outlives its
//!    owner.
//! 5. **Find the sibling binaries** ([`bin_dir`], [`sibling`], [`cargo_build`]): the
//!    workspace's executables sit together in `target/<profile>/`, a test binary one folder
//!    deeper in `deps/`.
//!
//! And for error messages, the tail of a log ([`tail`], [`Process::log_tail`]): what a
//! failed child said last is usually why.
//!
//! ```
//! use std::process::Command;
//! use std::time::Duration;
//! use teleop_harness::{Output, Process, Stream};
//!
//! let mut cmd = Command::new("sh");
//! cmd.args(["-c", "echo ready; sleep 30"]);
//! let mut p = Process::spawn("sleeper", cmd, Output::Lines, Output::Null)?;
//! p.wait_for_line(Stream::Stdout, "ready", Duration::from_secs(10))?;
//! let status = p.terminate(Duration::from_secs(5))?; // SIGTERM ends `sh` at once
//! assert!(!status.success());
//! # Ok::<(), teleop_harness::HarnessError>(())
//! ```
//!
//! What it is not: a supervisor. It restarts nothing and never decides that a failure is
//! fine; the caller reads the status and the log and decides. It uses only std and libc
//! (kill(2)), so that any crate of the workspace, and any test, can depend on it.
//!
//! Errors are [`HarnessError`]; each names the process (or path) and what went wrong, and
//! its `Debug` is its message, so that `.unwrap()` in a test prints the watchdog's words and
//! the log's tail rather than a struct.
#![warn(missing_docs)]

mod process;
mod siblings;

pub use process::{wait_all, GroupEnd, Output, Process, Stream};
pub use siblings::{bin_dir, bin_dir_of, cargo_build, exe_name, sibling};

use std::path::{Path, PathBuf};
use std::time::Duration;

/// How many lines of a log an error message quotes.
pub const TAIL_LINES: usize = 20;

/// What went wrong while starting, waiting for, signalling or finding a process.
pub enum HarnessError {
    /// The child could not be started (the executable is missing or not executable).
    Spawn {
        /// The child's name.
        name: String,
        /// Why.
        source: std::io::Error,
    },
    /// A log file could not be created.
    Log {
        /// The log file.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
    /// Asking the OS for the child's status failed.
    Wait {
        /// The child's name.
        name: String,
        /// Why.
        source: std::io::Error,
    },
    /// kill(2) failed.
    Signal {
        /// The child's name.
        name: String,
        /// The signal.
        signal: i32,
        /// Why.
        source: std::io::Error,
    },
    /// A signal for a child that was already reaped (its pid may belong to another
    /// process by now, so nothing was sent).
    Reaped {
        /// The child's name.
        name: String,
    },
    /// The child did not exit within the deadline; it was killed and reaped.
    Timeout {
        /// The child's name.
        name: String,
        /// The deadline, from the wait's start.
        limit: Duration,
        /// The last lines of its log.
        tail: String,
    },
    /// The child did not print a line containing `pattern` within the deadline (it is left
    /// running).
    NeverSaid {
        /// The child's name.
        name: String,
        /// What was waited for.
        pattern: String,
        /// The deadline.
        limit: Duration,
        /// The last lines of the stream.
        tail: String,
    },
    /// The stream was not kept line by line ([`Output::Lines`]): no arrival times.
    NotCaptured {
        /// The child's name.
        name: String,
        /// The stream.
        stream: Stream,
    },
    /// The running executable's own path is unknown.
    OwnExecutable(std::io::Error),
    /// A sibling binary is not where it should be.
    Missing {
        /// Where it was looked for.
        path: PathBuf,
    },
    /// `cargo build` of the siblings failed or could not run.
    Build {
        /// The packages, space-separated.
        packages: String,
        /// Why.
        why: String,
    },
}

impl std::fmt::Display for HarnessError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let with_tail = |f: &mut std::fmt::Formatter<'_>, tail: &str| {
            if tail.trim().is_empty() {
                Ok(())
            } else {
                write!(f, "; its last lines:\n{tail}")
            }
        };
        match self {
            HarnessError::Spawn { name, source } => write!(f, "cannot start {name}: {source}"),
            HarnessError::Log { path, source } => {
                write!(f, "cannot create {}: {source}", path.display())
            }
            HarnessError::Wait { name, source } => {
                write!(f, "cannot get the status of {name}: {source}")
            }
            HarnessError::Signal {
                name,
                signal,
                source,
            } => write!(f, "cannot send signal {signal} to {name}: {source}"),
            HarnessError::Reaped { name } => {
                write!(
                    f,
                    "{name} has already exited and been reaped: no signal sent"
                )
            }
            HarnessError::Timeout { name, limit, tail } => {
                write!(f, "watchdog: {name} did not exit within {limit:?}; killed")?;
                with_tail(f, tail)
            }
            HarnessError::NeverSaid {
                name,
                pattern,
                limit,
                tail,
            } => {
                write!(
                    f,
                    "watchdog: {name} did not say {pattern:?} within {limit:?}"
                )?;
                with_tail(f, tail)
            }
            HarnessError::NotCaptured { name, stream } => write!(
                f,
                "the {} of {name} is not kept line by line (Output::Lines)",
                stream.name()
            ),
            HarnessError::OwnExecutable(e) => write!(f, "cannot find own executable: {e}"),
            HarnessError::Missing { path } => write!(f, "{} not found", path.display()),
            HarnessError::Build { packages, why } => {
                write!(f, "building {packages} failed: {why}")
            }
        }
    }
}

// The message, not the struct: tests `.unwrap()` these.
impl std::fmt::Debug for HarnessError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        std::fmt::Display::fmt(self, f)
    }
}

impl std::error::Error for HarnessError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            HarnessError::Spawn { source, .. }
            | HarnessError::Log { source, .. }
            | HarnessError::Wait { source, .. }
            | HarnessError::Signal { source, .. }
            | HarnessError::OwnExecutable(source) => Some(source),
            _ => None,
        }
    }
}

/// The last `lines` non-empty lines of `text`, joined with newlines.
pub fn tail(text: &str, lines: usize) -> String {
    let kept: Vec<&str> = text.lines().filter(|l| !l.trim().is_empty()).collect();
    kept[kept.len().saturating_sub(lines)..].join("\n")
}

/// The last `lines` non-empty lines of the file at `path` (empty when it cannot be read).
pub fn file_tail(path: &Path, lines: usize) -> String {
    tail(&read_lossy(path), lines)
}

/// A log file's text, invalid UTF-8 replaced; empty when it cannot be read (a log that is
/// not there yet says nothing).
pub(crate) fn read_lossy(path: &Path) -> String {
    std::fs::read(path)
        .map(|b| String::from_utf8_lossy(&b).into_owned())
        .unwrap_or_default()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_tail_keeps_the_last_non_empty_lines() {
        assert_eq!(tail("a\nb\n\nc\n", 2), "b\nc");
        assert_eq!(tail("a\n", 5), "a");
        assert_eq!(tail("", 3), "");
    }

    #[test]
    fn a_timeout_names_the_child_and_quotes_its_log() {
        let e = HarnessError::Timeout {
            name: "plant".into(),
            limit: Duration::from_secs(2),
            tail: "plant-sim: tick 5".into(),
        };
        assert_eq!(
            format!("{e:?}"),
            "watchdog: plant did not exit within 2s; killed; its last lines:\nplant-sim: tick 5"
        );
        let quiet = HarnessError::Timeout {
            name: "plant".into(),
            limit: Duration::from_secs(2),
            tail: String::new(),
        };
        assert_eq!(
            quiet.to_string(),
            "watchdog: plant did not exit within 2s; killed"
        );
    }
}
