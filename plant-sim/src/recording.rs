//! `--record FILE.mcap`: the plant's run recorded in MCAP, off the tick path.
//!
//! The tick hands copies of each state it publishes with its ground truth, and of each
//! command and intent it receives, to a [`teleop_record::TickTap`]; a writer thread started before the loop (so that it
//! does not inherit SCHED_FIFO) serialises and writes them. In lockstep the recording is
//! lossless (the tick waits when the channel is full); in real time a full channel drops
//! the entry, and the drops are counted and reported at the end.

use shm_types::serve::ClockMode;
use std::path::PathBuf;
use teleop_record::{BackgroundRecorder, Overflow, RecordingInfo, TickTap};

/// Why the recording could not be written.
#[derive(Debug, thiserror::Error)]
pub enum RecordError {
    /// The recording's folder could not be created.
    #[error("cannot write {path}: {source}")]
    Folder {
        /// The folder.
        path: String,
        /// Why.
        source: std::io::Error,
    },
    /// Writing the MCAP file failed.
    #[error(transparent)]
    Write(#[from] teleop_record::WriteError),
}

/// Where and what to record.
#[derive(Debug, Clone, PartialEq)]
pub struct RecordTo {
    /// The MCAP file.
    pub path: PathBuf,
    /// The task's name in the metadata (builtin name or task file).
    pub task_name: String,
    /// The recording tool, e.g. `plant-sim run`.
    pub tool: String,
}

/// Entries the channel holds: one second of ticks (four entries a tick), at least 4096.
pub fn capacity(rate_hz: f64) -> usize {
    ((rate_hz * 4.0) as usize).max(4096)
}

/// Starts the writer thread and returns the tick's tap.
pub fn start(
    to: &RecordTo,
    clock: ClockMode,
    rate_hz: f64,
    task_json: Option<String>,
    arm_json: Option<String>,
) -> Result<TickTap, RecordError> {
    let mut info = RecordingInfo::new(&to.tool, clock.name(), rate_hz, &to.task_name);
    info.task_json = task_json;
    info.arm_json = arm_json;
    if let Some(dir) = to.path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).map_err(|source| RecordError::Folder {
            path: dir.display().to_string(),
            source,
        })?;
    }
    let overflow = match clock {
        ClockMode::Lockstep => Overflow::Block,
        ClockMode::Realtime => Overflow::Drop,
    };
    let recorder = BackgroundRecorder::spawn(&to.path, &info, capacity(rate_hz), overflow)?;
    Ok(TickTap::new(recorder))
}

/// Finishes the file and says what was written and dropped (on stderr).
pub fn finish(
    tap: TickTap,
    to: Option<&RecordTo>,
) -> Result<teleop_record::RecorderStats, RecordError> {
    let stats = tap.finish()?;
    let w = stats.written;
    let file = to.map_or_else(String::new, |t| t.path.display().to_string());
    eprintln!(
        "plant-sim: recorded {} states, {} commands, {} intents, {} truths to {file}{}",
        w.states,
        w.commands,
        w.intents,
        w.truths,
        if stats.dropped > 0 {
            format!(
                "; {} records DROPPED (the writer fell behind)",
                stats.dropped
            )
        } else {
            String::new()
        }
    );
    Ok(stats)
}
