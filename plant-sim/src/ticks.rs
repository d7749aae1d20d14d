//! The plant's per-tick records in constant memory: a short window on the tick path, a
//! writer thread that streams them to `ticks.csv`.
//!
//! A run of any length — a day at 8 kHz is 7·10⁸ ticks — keeps the same memory: the plant
//! holds the newest [`WINDOW`] records in a ring allocated once ([`RecordWindow`]), where
//! a command that arrives late (after its tick) still finds its record and fills in its
//! latency. A record leaving the window is final: it is counted (a command that never
//! came) and handed to the [`TickWriter`], whose thread formats and writes it — the tick
//! only copies it into a bounded crossbeam channel (allocated when the writer starts;
//! `try_send` neither allocates nor locks). In lockstep the hand-over waits for room (the
//! file is lossless); in realtime a full channel drops the record and counts it
//! (`records_dropped` in `plant.json`) rather than delay a tick, and the writer runs at
//! `SCHED_IDLE` like the recording's (see `teleop_record::background`).
//!
//! Before, the plant reserved room for every tick of `--duration` up front and locked it
//! with `mlockall`: ≈ 200 B per tick, so `--duration 1e6` asked for 200 GB and aborted,
//! and a restart took 43 / 209 / 562 ms for 60 / 1500 / 6000 s runs.

use crate::records::TickRecord;
use crossbeam_channel::{bounded, Sender, TrySendError};
use std::io::Write;
use std::path::{Path, PathBuf};
use std::thread::JoinHandle;

/// Records kept on the tick path: a command later than this many ticks is counted late
/// but no longer fills in its tick's latency (≥ 0.128 s at 8 kHz, ≥ 1 s at 1 kHz; the
/// watchdog halts the arm two ticks after the last command).
pub const WINDOW: usize = 1024;

/// Records in flight to the writer thread (a few hundred KB; 0.5 s at 8 kHz).
pub const CHANNEL: usize = 4096;

/// The newest [`WINDOW`] records, a ring allocated once.
#[derive(Debug, Clone)]
pub struct RecordWindow {
    ring: Vec<TickRecord>,
    /// Index of the oldest record.
    start: usize,
    len: usize,
}

impl Default for RecordWindow {
    fn default() -> Self {
        RecordWindow {
            ring: vec![TickRecord::default(); WINDOW],
            start: 0,
            len: 0,
        }
    }
}

impl RecordWindow {
    /// Adds `record`; returns the oldest one when the window was full (it leaves it).
    /// Allocation-free.
    pub fn push(&mut self, record: TickRecord) -> Option<TickRecord> {
        if self.len < WINDOW {
            self.ring[(self.start + self.len) % WINDOW] = record;
            self.len += 1;
            None
        } else {
            let oldest = self.ring[self.start];
            self.ring[self.start] = record;
            self.start = (self.start + 1) % WINDOW;
            Some(oldest)
        }
    }

    /// The record of state `sequence`, if still in the window. The plant pushes one record
    /// per tick with consecutive sequence numbers, so the record is found by its distance
    /// from the oldest (no search on the tick path); a slot that holds another sequence
    /// (not the plant's order) finds nothing.
    pub fn find_mut(&mut self, sequence: u64) -> Option<&mut TickRecord> {
        if self.len == 0 {
            return None;
        }
        let k = sequence.checked_sub(self.ring[self.start].sequence)? as usize;
        if k >= self.len {
            return None;
        }
        let i = (self.start + k) % WINDOW;
        if self.ring[i].sequence == sequence {
            Some(&mut self.ring[i])
        } else {
            None
        }
    }

    /// Takes the oldest record out. Allocation-free.
    pub fn pop_oldest(&mut self) -> Option<TickRecord> {
        if self.len == 0 {
            return None;
        }
        let r = self.ring[self.start];
        self.start = (self.start + 1) % WINDOW;
        self.len -= 1;
        Some(r)
    }

    /// Records in the window, oldest first.
    pub fn iter(&self) -> impl Iterator<Item = &TickRecord> {
        (0..self.len).map(move |i| &self.ring[(self.start + i) % WINDOW])
    }

    /// How many records it holds.
    pub fn len(&self) -> usize {
        self.len
    }

    /// Whether it holds none.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }
}

/// What to do when the writer falls behind and its channel is full.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum WriterOverflow {
    /// Wait for room (lockstep: lossless).
    Block,
    /// Drop the record and count it (realtime: the tick never waits).
    Drop,
}

/// Why the tick file could not be written.
#[derive(Debug, thiserror::Error)]
pub enum TickWriteError {
    /// Creating or writing the file failed.
    #[error("cannot write {path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
    /// The writer thread could not be started or panicked.
    #[error("the tick writer thread of {0} failed")]
    Thread(PathBuf),
}

/// `ticks.csv` written by a thread of its own, record by record.
pub struct TickWriter {
    tx: Option<Sender<TickRecord>>,
    handle: Option<JoinHandle<Result<u64, TickWriteError>>>,
    path: PathBuf,
    overflow: WriterOverflow,
    dropped: u64,
}

/// The header of `ticks.csv` ([`teleop_record::ticks::header`]).
pub use teleop_record::ticks::header as csv_header;
/// One record as a `ticks.csv` line ([`teleop_record::ticks::row`]).
pub use teleop_record::ticks::row as csv_row;

impl TickWriter {
    /// Creates `dir/ticks.csv` with its header (errors come back here, before the run) and
    /// starts the writer thread. Start it before the process takes `SCHED_FIFO` (the
    /// thread must not inherit it).
    pub fn start(dir: &Path, overflow: WriterOverflow) -> Result<TickWriter, TickWriteError> {
        let io = |path: &Path| {
            let path = path.to_path_buf();
            move |source| TickWriteError::Io { path, source }
        };
        std::fs::create_dir_all(dir).map_err(io(dir))?;
        let path = dir.join("ticks.csv");
        let file = std::fs::File::create(&path).map_err(io(&path))?;
        let mut w = std::io::BufWriter::with_capacity(1 << 16, file);
        writeln!(w, "{}", csv_header()).map_err(io(&path))?;
        let (tx, rx) = bounded::<TickRecord>(CHANNEL);
        let thread_path = path.clone();
        let handle = std::thread::Builder::new()
            .name("tick-writer".into())
            .spawn(move || {
                if overflow == WriterOverflow::Drop {
                    // Real time: only the CPU time the loop leaves.
                    let _ = shm_types::rt::lower_to_idle();
                }
                let mut written = 0u64;
                for r in rx {
                    writeln!(w, "{}", csv_row(&r)).map_err(io(&thread_path))?;
                    written += 1;
                }
                w.flush().map_err(io(&thread_path))?;
                Ok(written)
            })
            .map_err(|_| TickWriteError::Thread(path.clone()))?;
        Ok(TickWriter {
            tx: Some(tx),
            handle: Some(handle),
            path,
            overflow,
            dropped: 0,
        })
    }

    /// Hands a final record to the writer; false when it was dropped. Allocation-free.
    pub fn send(&mut self, mut record: TickRecord) -> bool {
        let Some(tx) = &self.tx else {
            self.dropped += 1;
            return false;
        };
        let mut spins = 0u32;
        loop {
            match tx.try_send(record) {
                Ok(()) => return true,
                Err(TrySendError::Full(r)) if self.overflow == WriterOverflow::Block => {
                    record = r;
                    spins += 1;
                    if spins < 64 {
                        std::thread::yield_now();
                    } else {
                        std::thread::sleep(std::time::Duration::from_micros(50));
                    }
                }
                Err(_) => {
                    self.dropped += 1;
                    return false;
                }
            }
        }
    }

    /// Records dropped so far (realtime, the writer behind; or the writer failed).
    pub fn dropped(&self) -> u64 {
        self.dropped
    }

    /// Closes the channel and waits until everything queued is written; returns how many
    /// records the file holds.
    pub fn finish(mut self) -> Result<u64, TickWriteError> {
        self.tx = None;
        match self.handle.take() {
            Some(h) => h
                .join()
                .map_err(|_| TickWriteError::Thread(self.path.clone()))?,
            None => Err(TickWriteError::Thread(self.path.clone())),
        }
    }
}

impl Drop for TickWriter {
    fn drop(&mut self) {
        self.tx = None;
        if let Some(h) = self.handle.take() {
            let _ = h.join();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn record(sequence: u64) -> TickRecord {
        TickRecord {
            sequence,
            latency_ns: u64::MAX,
            ..TickRecord::default()
        }
    }

    #[test]
    fn the_window_keeps_the_newest_and_hands_out_the_oldest_in_order() {
        let mut w = RecordWindow::default();
        let mut out = Vec::new();
        for s in 0..(WINDOW as u64 + 10) {
            if let Some(r) = w.push(record(s)) {
                out.push(r.sequence);
            }
        }
        assert_eq!(out, (0..10).collect::<Vec<_>>());
        assert_eq!(w.len(), WINDOW);
        assert!(w.find_mut(5).is_none(), "left the window");
        w.find_mut(WINDOW as u64 + 3).unwrap().latency_ns = 7;
        assert_eq!(
            w.iter()
                .find(|r| r.sequence == WINDOW as u64 + 3)
                .unwrap()
                .latency_ns,
            7
        );
        let rest: Vec<u64> = std::iter::from_fn(|| w.pop_oldest().map(|r| r.sequence)).collect();
        assert_eq!(rest, (10..WINDOW as u64 + 10).collect::<Vec<_>>());
        assert!(w.is_empty());
    }

    #[test]
    fn the_writer_streams_every_record_in_order_with_the_header() {
        let dir = std::env::temp_dir().join(format!("tick-writer-{}", std::process::id()));
        let mut w = TickWriter::start(&dir, WriterOverflow::Block).unwrap();
        for s in 0..20_000 {
            assert!(w.send(record(s)));
        }
        assert_eq!(w.finish().unwrap(), 20_000);
        let text = std::fs::read_to_string(dir.join("ticks.csv")).unwrap();
        let mut lines = text.lines();
        assert_eq!(lines.next().unwrap(), csv_header());
        for (s, line) in lines.enumerate() {
            assert!(line.starts_with(&format!("{s},")), "{line}");
            assert_eq!(line.split(',').count(), csv_header().split(',').count());
        }
        let _ = std::fs::remove_dir_all(&dir);
        // A folder that cannot be created: an error naming it, before any tick.
        let err = match TickWriter::start(Path::new("/proc/no/such/dir"), WriterOverflow::Drop) {
            Ok(_) => panic!("created a writer under /proc"),
            Err(e) => e,
        };
        assert!(err.to_string().contains("/proc/no/such/dir"), "{err}");
    }
}
