//! Reading a recording: [`read`] and [`read_bytes`].

use crate::json::{IntentJson, TruthJson};
use crate::{RecordingInfo, Truth, CONTRACT_VERSION, METADATA_NAME};
use crate::{TOPIC_COMMAND, TOPIC_INTENT, TOPIC_STATE, TOPIC_TRUTH};
use mcap::records::Record;
use serde::de::DeserializeOwned;
use shm_types::messages::{CommandMsg, IntentMsg, PlantStateMsg};
use std::path::Path;

/// Why a recording could not be read.
#[derive(Debug, thiserror::Error)]
pub enum ReadError {
    /// The file could not be read.
    #[error("cannot read {path}: {source}")]
    Io {
        /// The file.
        path: String,
        /// Why.
        source: std::io::Error,
    },
    /// The file does not start with MCAP's magic bytes.
    #[error("not an MCAP file (no MCAP magic at the start)")]
    NotMcap,
    /// The file is MCAP but damaged (truncated, bad CRC, bad record).
    #[error("malformed MCAP file: {0}")]
    Malformed(String),
    /// The file has no `teleop` metadata record: not a recording of this loop.
    #[error("not a teleop recording: no \"teleop\" metadata record")]
    NoMetadata,
    /// The metadata record lacks a field or has an unreadable one.
    #[error("the teleop metadata: {0}")]
    Metadata(String),
    /// The recording was made against another message contract.
    #[error("the recording is of message contract v{found}; this build reads v{expected} only")]
    ContractVersion {
        /// The file's version.
        found: u32,
        /// This build's ([`CONTRACT_VERSION`]).
        expected: u32,
    },
    /// A message on a known topic could not be decoded.
    #[error("{topic} message {index}: {message}")]
    Decode {
        /// The topic.
        topic: String,
        /// Its index on the topic (file order, from 0).
        index: usize,
        /// Why.
        message: String,
    },
}

/// A recording, read back: each channel's messages in log order.
#[derive(Debug, Clone, PartialEq)]
pub struct Recording {
    /// The metadata record.
    pub info: RecordingInfo,
    /// `state` messages.
    pub states: Vec<PlantStateMsg>,
    /// `command` messages.
    pub commands: Vec<CommandMsg>,
    /// `intent` messages.
    pub intents: Vec<IntentMsg>,
    /// `truth` messages (empty when the plant was not the simulator).
    pub truth: Vec<Truth>,
}

/// Reads the recording at `path`.
pub fn read(path: &Path) -> Result<Recording, ReadError> {
    let bytes = std::fs::read(path).map_err(|source| ReadError::Io {
        path: path.display().to_string(),
        source,
    })?;
    read_bytes(&bytes)
}

fn info_from(map: &std::collections::BTreeMap<String, String>) -> Result<RecordingInfo, ReadError> {
    let get = |k: &str| {
        map.get(k)
            .cloned()
            .ok_or_else(|| ReadError::Metadata(format!("no {k:?}")))
    };
    let version = get("contract_version")?;
    let contract_version: u32 = version.parse().map_err(|_| {
        ReadError::Metadata(format!("contract_version {version:?} is not a number"))
    })?;
    if contract_version != CONTRACT_VERSION {
        return Err(ReadError::ContractVersion {
            found: contract_version,
            expected: CONTRACT_VERSION,
        });
    }
    let rate = get("rate_hz")?;
    let rate_hz: f64 = rate
        .parse()
        .map_err(|_| ReadError::Metadata(format!("rate_hz {rate:?} is not a number")))?;
    Ok(RecordingInfo {
        contract_version,
        rate_hz,
        clock: get("clock")?,
        task_name: get("task_name")?,
        task_json: map.get("task_json").cloned(),
        arm_json: map.get("arm_json").cloned(),
        tool: get("tool")?,
        tool_version: get("tool_version")?,
    })
}

/// Reads a recording held in memory.
pub fn read_bytes(bytes: &[u8]) -> Result<Recording, ReadError> {
    if !bytes.starts_with(mcap::MAGIC) {
        return Err(ReadError::NotMcap);
    }
    let malformed = |e: mcap::McapError| ReadError::Malformed(e.to_string());
    // The metadata record lives in the data section, outside the chunks.
    let mut info = None;
    for record in mcap::read::LinearReader::new(bytes).map_err(malformed)? {
        if let Record::Metadata(m) = record.map_err(malformed)? {
            if m.name == METADATA_NAME {
                info = Some(info_from(&m.metadata)?);
            }
        }
    }
    let info = info.ok_or(ReadError::NoMetadata)?;
    let mut states = Vec::new();
    let mut commands = Vec::new();
    let mut intents = Vec::new();
    let mut truth = Vec::new();
    fn decode<J: DeserializeOwned, T: From<J>>(
        data: &[u8],
        topic: &str,
        log_time: u64,
        out: &mut Vec<(u64, T)>,
    ) -> Result<(), ReadError> {
        let j: J = serde_json::from_slice(data).map_err(|e| ReadError::Decode {
            topic: topic.to_string(),
            index: out.len(),
            message: e.to_string(),
        })?;
        out.push((log_time, T::from(j)));
        Ok(())
    }
    for message in mcap::MessageStream::new(bytes).map_err(malformed)? {
        let m = message.map_err(malformed)?;
        let t = m.log_time;
        match m.channel.topic.as_str() {
            TOPIC_STATE => decode::<PlantStateMsg, _>(&m.data, TOPIC_STATE, t, &mut states)?,
            TOPIC_COMMAND => decode::<CommandMsg, _>(&m.data, TOPIC_COMMAND, t, &mut commands)?,
            TOPIC_INTENT => decode::<IntentJson, _>(&m.data, TOPIC_INTENT, t, &mut intents)?,
            TOPIC_TRUTH => decode::<TruthJson, _>(&m.data, TOPIC_TRUTH, t, &mut truth)?,
            // Other topics (a later tool's additions) are not ours to judge.
            _ => {}
        }
    }
    // Log order (the writer writes in arrival order already; a stable sort keeps ties).
    fn in_log_order<T>(mut v: Vec<(u64, T)>) -> Vec<T> {
        v.sort_by_key(|(t, _)| *t);
        v.into_iter().map(|(_, m)| m).collect()
    }
    Ok(Recording {
        info,
        states: in_log_order(states),
        commands: in_log_order(commands),
        intents: in_log_order(intents),
        truth: in_log_order(truth),
    })
}
