//! Recording off the tick path: [`BackgroundRecorder`] and the plant's [`TickTap`].
//!
//! The tick copies plain `Copy` messages into a bounded crossbeam channel whose slots are
//! allocated once, when the recorder starts; `try_send` on it neither allocates nor locks.
//! A writer thread serialises and writes them. When the writer falls behind and the channel
//! is full, [`Overflow::Drop`] (real time: the tick never waits) drops the entry and counts
//! it, [`Overflow::Block`] (lockstep: the recording is lossless) retries until there is room.
//! With [`Overflow::Drop`] the writer thread also runs at the lowest priority
//! (`SCHED_IDLE`, [`shm_types::rt::lower_to_idle`]): on a 2-core machine, serialising
//! thousands of messages a second at normal priority delayed the controller's wake-ups
//! (the loop's median sensor-to-command 40 → 21 µs at 1 kHz without the recording).

use crate::write::{RecordCounts, Recorder, WriteError};
use crate::{RecordingInfo, Truth};
use crossbeam_channel::{bounded, Sender, TrySendError};
use shm_types::messages::{CommandMsg, IntentMsg, PlantStateMsg};
use std::path::Path;
use std::thread::JoinHandle;

/// One message for the writer thread.
#[derive(Debug, Clone, Copy, PartialEq)]
#[allow(clippy::large_enum_variant)] // plain copies by design: no boxing on the tick path
pub enum Entry {
    /// A plant state.
    State(PlantStateMsg),
    /// A command.
    Command(CommandMsg),
    /// An intent.
    Intent(IntentMsg),
    /// The ground truth of a state, and when that state was published (ns).
    Truth(Truth, u64),
}

/// What to do when the writer thread falls behind and the channel is full.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Overflow {
    /// Drop the entry and count it (the tick never waits).
    Drop,
    /// Wait for room (lossless; for lockstep, where the tick may wait).
    Block,
}

/// What a background recording wrote and lost.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct RecorderStats {
    /// Messages written per channel.
    pub written: RecordCounts,
    /// Entries dropped because the channel was full (or the writer had failed).
    pub dropped: u64,
}

/// A recording written by a thread of its own.
pub struct BackgroundRecorder {
    tx: Option<Sender<Entry>>,
    handle: Option<JoinHandle<Result<RecordCounts, WriteError>>>,
    overflow: Overflow,
    dropped: u64,
}

impl BackgroundRecorder {
    /// Creates the file at `path` (errors come back here, before the run) and starts the
    /// writer thread with room for `capacity` entries.
    pub fn spawn(
        path: &Path,
        info: &RecordingInfo,
        capacity: usize,
        overflow: Overflow,
    ) -> Result<BackgroundRecorder, WriteError> {
        let mut recorder = Recorder::create(path, info)?;
        let (tx, rx) = bounded::<Entry>(capacity.max(1));
        let handle = std::thread::Builder::new()
            .name("recorder".into())
            .spawn(move || {
                if overflow == Overflow::Drop {
                    // Real time: the writer takes only the CPU time the loop leaves
                    // (`SCHED_IDLE`); behind, it drops (counted) rather than delay a tick.
                    // Refused (not seen on Linux): it runs as before, at normal priority.
                    let _ = shm_types::rt::lower_to_idle();
                }
                for entry in rx {
                    match entry {
                        Entry::State(m) => recorder.state(&m)?,
                        Entry::Command(m) => recorder.command(&m)?,
                        Entry::Intent(m) => recorder.intent(&m)?,
                        Entry::Truth(t, ns) => recorder.truth(&t, ns)?,
                    }
                }
                recorder.finish()
            })
            .map_err(|source| WriteError::Create {
                path: "the recorder thread".into(),
                source,
            })?;
        Ok(BackgroundRecorder {
            tx: Some(tx),
            handle: Some(handle),
            overflow,
            dropped: 0,
        })
    }

    /// Hands `entry` to the writer; returns false when it was dropped. Allocates nothing.
    pub fn send(&mut self, mut entry: Entry) -> bool {
        let Some(tx) = &self.tx else {
            self.dropped += 1;
            return false;
        };
        let mut spins = 0u32;
        loop {
            match tx.try_send(entry) {
                Ok(()) => return true,
                Err(TrySendError::Full(e)) if self.overflow == Overflow::Block => {
                    entry = e;
                    // Give the writer the core (the machine may have only two).
                    spins += 1;
                    if spins < 64 {
                        std::thread::yield_now();
                    } else {
                        std::thread::sleep(std::time::Duration::from_micros(50));
                    }
                }
                // Full (dropping policy), or the writer failed and hung up.
                Err(_) => {
                    self.dropped += 1;
                    return false;
                }
            }
        }
    }

    /// Entries dropped so far.
    pub fn dropped(&self) -> u64 {
        self.dropped
    }

    /// Closes the channel, lets the writer write what is queued and finish the file.
    pub fn finish(mut self) -> Result<RecorderStats, WriteError> {
        self.tx = None;
        let written = match self.handle.take() {
            Some(h) => h.join().map_err(|_| WriteError::Thread)??,
            None => return Err(WriteError::Thread),
        };
        Ok(RecorderStats {
            written,
            dropped: self.dropped,
        })
    }
}

impl Drop for BackgroundRecorder {
    fn drop(&mut self) {
        // Not finished (an error path): still close the file properly.
        self.tx = None;
        if let Some(h) = self.handle.take() {
            let _ = h.join();
        }
    }
}

/// The plant's tap: the plant hands it each state it publishes (with the truth, if known)
/// and each command and intent it receives, as they come.
pub struct TickTap {
    recorder: BackgroundRecorder,
}

impl TickTap {
    /// A tap writing to `recorder`.
    pub fn new(recorder: BackgroundRecorder) -> TickTap {
        TickTap { recorder }
    }

    /// Records a state (and its truth). Allocates nothing.
    pub fn state(&mut self, state: &PlantStateMsg, truth: Option<&Truth>) {
        self.recorder.send(Entry::State(*state));
        if let Some(t) = truth {
            self.recorder.send(Entry::Truth(*t, state.publish_ns));
        }
    }

    /// Records a command received. Allocates nothing.
    pub fn command(&mut self, command: &CommandMsg) {
        self.recorder.send(Entry::Command(*command));
    }

    /// Records an intent received. Allocates nothing.
    pub fn intent(&mut self, intent: &IntentMsg) {
        self.recorder.send(Entry::Intent(*intent));
    }

    /// Entries dropped so far.
    pub fn dropped(&self) -> u64 {
        self.recorder.dropped()
    }

    /// Finishes the recording.
    pub fn finish(self) -> Result<RecorderStats, WriteError> {
        self.recorder.finish()
    }
}
