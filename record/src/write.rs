//! Writing a recording: [`Recorder`].

use crate::json::TruthJson;
use crate::{sim_ns, RecordingInfo, Truth, METADATA_NAME, PROFILE};
use mcap::records::{MessageHeader, Metadata};
use shm_types::messages::{CommandMsg, IntentMsg, PlantStateMsg};
use std::collections::BTreeMap;
use std::io::{Seek, Write};

/// Why a recording could not be written.
#[derive(Debug, thiserror::Error)]
pub enum WriteError {
    /// The file could not be created.
    #[error("cannot create {path}: {source}")]
    Create {
        /// The file.
        path: String,
        /// Why.
        source: std::io::Error,
    },
    /// The MCAP writer failed (an I/O error underneath, usually).
    #[error("writing the MCAP recording: {0}")]
    Mcap(#[from] mcap::McapError),
    /// A message could not be serialised.
    #[error("serialising a message: {0}")]
    Json(#[from] serde_json::Error),
    /// The recording's arm description is not valid.
    #[error("the arm description: {0}")]
    Arm(String),
    /// The writer thread panicked or went away.
    #[error("the recording's writer thread failed")]
    Thread,
}

/// Messages written per channel.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct RecordCounts {
    /// `state` messages.
    pub states: u64,
    /// `command` messages.
    pub commands: u64,
    /// `intent` messages.
    pub intents: u64,
    /// `truth` messages.
    pub truths: u64,
    /// Messages of the 3D topics (`/tf`, `/tool_pose`, `/scene`; thinned to 60 Hz).
    pub scene: u64,
}

/// Writes one recording: call a method per message, then [`Recorder::finish`].
pub struct Recorder<W: Write + Seek> {
    writer: mcap::Writer<W>,
    /// The loop's four channels, then `/tf`, `/tool_pose`, `/scene`.
    channels: [u16; 7],
    scene: crate::foxglove::Scene,
    counts: RecordCounts,
    buffer: Vec<u8>,
    /// CLOCK_REALTIME − CLOCK_MONOTONIC at the start, ns: log times are wall-clock.
    wall_offset_ns: i128,
    /// The task's state and gesteme names (empty when the recording names no task).
    state_names: Vec<String>,
    gesteme_names: Vec<String>,
}

/// CLOCK_REALTIME − CLOCK_MONOTONIC now, ns (read back to back; the two reads are ≪ 1 µs
/// apart, which is the error of every converted stamp).
pub fn wall_clock_offset_ns() -> i128 {
    let read = |clock| {
        let mut ts = libc::timespec {
            tv_sec: 0,
            tv_nsec: 0,
        };
        // SAFETY: clock_gettime writes one timespec we own.
        unsafe { libc::clock_gettime(clock, &mut ts) };
        i128::from(ts.tv_sec) * 1_000_000_000 + i128::from(ts.tv_nsec)
    };
    let mono = read(libc::CLOCK_MONOTONIC);
    let wall = read(libc::CLOCK_REALTIME);
    wall - mono
}

impl<W: Write + Seek> Recorder<W> {
    /// Starts a recording on `w`: header, schemas, channels, the metadata record.
    pub fn new(w: W, info: &RecordingInfo) -> Result<Recorder<W>, WriteError> {
        // The 3D scene draws the arm the loop drove (`--arm`), not always the PowerCube;
        // checked before the first byte is written.
        let arm = info.arm().map_err(|e| WriteError::Arm(e.to_string()))?;
        let options = mcap::WriteOptions::new()
            .profile(PROFILE)
            .compression(Some(mcap::Compression::Zstd))
            // One thread: the machine's other cores belong to the loop.
            .compression_threads(0)
            .compression_level(1);
        let mut writer = options.create(w)?;
        let empty = BTreeMap::new();
        let mut channels = [0u16; 7];
        for (i, (topic, name, schema)) in crate::loop_schemas().into_iter().enumerate() {
            let schema_id = writer.add_schema(name, "jsonschema", schema.as_bytes())?;
            channels[i] = writer.add_channel(schema_id, topic, "json", &empty)?;
        }
        for (i, (topic, name, schema)) in crate::foxglove::schemas().into_iter().enumerate() {
            let schema_id = writer.add_schema(name, "jsonschema", schema.as_bytes())?;
            channels[4 + i] = writer.add_channel(schema_id, topic, "json", &empty)?;
        }
        let mut metadata = BTreeMap::new();
        metadata.insert(
            "contract_version".to_string(),
            info.contract_version.to_string(),
        );
        metadata.insert("rate_hz".to_string(), info.rate_hz.to_string());
        metadata.insert("clock".to_string(), info.clock.clone());
        metadata.insert("task_name".to_string(), info.task_name.clone());
        if let Some(j) = &info.task_json {
            metadata.insert("task_json".to_string(), j.clone());
        }
        if let Some(j) = &info.arm_json {
            metadata.insert("arm_json".to_string(), j.clone());
        }
        let task = info.task().ok();
        let scene = crate::foxglove::Scene::new(arm, task.as_ref());
        let (state_names, gesteme_names) = match task {
            Some(task) => (
                task.states
                    .iter()
                    .map(|s| s.name.clone())
                    .collect::<Vec<_>>(),
                task.gestemes
                    .iter()
                    .map(|g| g.name.clone())
                    .collect::<Vec<_>>(),
            ),
            None => (Vec::new(), Vec::new()),
        };
        metadata.insert(
            "state_names".to_string(),
            serde_json::to_string(&state_names)?,
        );
        metadata.insert(
            "gesteme_names".to_string(),
            serde_json::to_string(&gesteme_names)?,
        );
        let wall_offset_ns = wall_clock_offset_ns();
        metadata.insert(
            "log_time".to_string(),
            "CLOCK_REALTIME ns since the epoch (the payloads' *_ns stamps are CLOCK_MONOTONIC)"
                .to_string(),
        );
        metadata.insert(
            "monotonic_to_realtime_ns".to_string(),
            wall_offset_ns.to_string(),
        );
        metadata.insert("tool".to_string(), info.tool.clone());
        metadata.insert("tool_version".to_string(), info.tool_version.clone());
        writer.write_metadata(&Metadata {
            name: METADATA_NAME.to_string(),
            metadata,
        })?;
        Ok(Recorder {
            writer,
            channels,
            scene,
            counts: RecordCounts::default(),
            buffer: Vec::with_capacity(4096),
            wall_offset_ns,
            state_names,
            gesteme_names,
        })
    }

    /// A `CLOCK_MONOTONIC` stamp on the wall clock (ns since the epoch).
    fn wall(&self, monotonic_ns: u64) -> u64 {
        (i128::from(monotonic_ns) + self.wall_offset_ns).clamp(0, i128::from(u64::MAX)) as u64
    }

    fn put(
        &mut self,
        channel: usize,
        monotonic_ns: u64,
        publish_time: u64,
    ) -> Result<(), WriteError> {
        let log_time = self.wall(monotonic_ns);
        let sequence = match channel {
            0 => self.counts.states,
            1 => self.counts.commands,
            2 => self.counts.intents,
            3 => self.counts.truths,
            _ => self.counts.scene,
        };
        self.writer.write_to_known_channel(
            &MessageHeader {
                channel_id: self.channels[channel],
                // MCAP's per-channel counter (wraps after 2³² messages; ours is in the JSON).
                sequence: sequence as u32,
                log_time,
                publish_time,
            },
            &self.buffer,
        )?;
        match channel {
            0 => self.counts.states += 1,
            1 => self.counts.commands += 1,
            2 => self.counts.intents += 1,
            3 => self.counts.truths += 1,
            _ => self.counts.scene += 1,
        }
        Ok(())
    }

    /// Records a plant state.
    pub fn state(&mut self, m: &PlantStateMsg) -> Result<(), WriteError> {
        self.buffer.clear();
        serde_json::to_writer(&mut self.buffer, m)?;
        self.put(0, m.publish_ns, sim_ns(m.time))?;
        let wall = self.wall(m.publish_ns);
        for (topic, message) in self.scene.on_state(m, wall) {
            self.put_scene(topic, &message, m.publish_ns, sim_ns(m.time))?;
        }
        Ok(())
    }

    /// Writes a message of a 3D topic.
    fn put_scene(
        &mut self,
        topic: &str,
        message: &serde_json::Value,
        monotonic_ns: u64,
        publish_time: u64,
    ) -> Result<(), WriteError> {
        let channel = match topic {
            crate::foxglove::TOPIC_TF => 4,
            crate::foxglove::TOPIC_TOOL_POSE => 5,
            _ => 6,
        };
        self.buffer.clear();
        serde_json::to_writer(&mut self.buffer, message)?;
        self.put(channel, monotonic_ns, publish_time)
    }

    /// Records a command.
    pub fn command(&mut self, m: &CommandMsg) -> Result<(), WriteError> {
        self.buffer.clear();
        serde_json::to_writer(&mut self.buffer, m)?;
        self.put(1, m.send_ns, sim_ns(m.time))
    }

    /// Records an intent.
    pub fn intent(&mut self, m: &IntentMsg) -> Result<(), WriteError> {
        self.buffer.clear();
        crate::write_intent_json(&mut self.buffer, m, &self.state_names, &self.gesteme_names)?;
        self.put(2, m.send_ns, sim_ns(m.time))?;
        let wall = self.wall(m.send_ns);
        if let Some((topic, message)) = self.scene.on_intent(m, wall) {
            self.put_scene(topic, &message, m.send_ns, sim_ns(m.time))?;
        }
        Ok(())
    }

    /// Records the ground truth of a state published at `log_ns` (`CLOCK_MONOTONIC`).
    pub fn truth(&mut self, t: &Truth, log_ns: u64) -> Result<(), WriteError> {
        self.buffer.clear();
        serde_json::to_writer(&mut self.buffer, &TruthJson::from(t))?;
        self.put(3, log_ns, sim_ns(t.time))
    }

    /// Messages written so far.
    pub fn counts(&self) -> RecordCounts {
        self.counts
    }

    /// Writes the summary section and the footer; returns the counts.
    pub fn finish(mut self) -> Result<RecordCounts, WriteError> {
        self.writer.finish()?;
        let mut w = self.writer.into_inner();
        w.flush().map_err(mcap::McapError::from)?;
        Ok(self.counts)
    }
}

impl Recorder<std::io::BufWriter<std::fs::File>> {
    /// Starts a recording in a new file at `path`.
    pub fn create(path: &std::path::Path, info: &RecordingInfo) -> Result<Self, WriteError> {
        info.arm().map_err(|e| WriteError::Arm(e.to_string()))?;
        let file = std::fs::File::create(path).map_err(|source| WriteError::Create {
            path: path.display().to_string(),
            source,
        })?;
        Recorder::new(std::io::BufWriter::new(file), info)
    }
}
