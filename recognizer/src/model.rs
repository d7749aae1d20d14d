//! Model files: versioned JSON for an HMM, a gesteme bank with its front-end, and a full
//! LHMM.
//!
//! **HMM** (what `recognizer hmm` reads and `fit` writes):
//!
//! ```json
//! {"start": [0.6, 0.4], "trans": [[0.7, 0.3], [0.4, 0.6]], "emit": [[0.5, 0.5], [0.1, 0.9]]}
//! ```
//!
//! `start` has N entries, `trans` N rows of N, `emit` N rows of M. A multi-dimensional
//! model gives `emit_dims` instead: one N × M_d matrix per dimension. `version` may be
//! given (it must be 1).
//!
//! **Bank / LHMM** (what `recognizer train` writes):
//!
//! ```json
//! {"format": "lhmm-recognizer", "version": 1, "kind": "bank" | "lhmm",
//!  "front_end": {"kind": "od", "features": "direction", "channels": 2,
//!                "resample_step": 0.05, "quantiser": {"centres": {"centres": [[…]]}}},
//!  "gestemes": [{"label": "g00", "hmm": {HMM}, "length": {"mean": 31.2, "sd": 2.9}}, …],
//!  "restart": {"mode": "cusum", "drift": 0.5, "threshold": 6.0, "lowpass": 0.3,
//!              "min_segment": 4, "buffer": 32},
//!  "task": {"states": ["S1", …], "input": "composed", "hmm": {HMM},
//!           "free_motion": {"enter": 0.002, "leave": 0.1}}}   (lhmm only;
//!  input "winner" | "soft" | "composed", files from before composed inference load as
//!  they were; `free_motion` optional, absent = no free-motion state; `length` optional,
//!  on every gesteme or none, absent = symbols alone classify)
//! ```
//!
//! Loading checks everything a run relies on — rows stochastic within 1e−6, no negative
//! or non-finite entry, consistent sizes, a known version — and says what is wrong and
//! where, never panics.

use crate::bank::{GestemeBank, GestemeLength, RestartMode};
use crate::features::FrontEnd;
use crate::hmm::{Hmm, HmmError};
use crate::lhmm::Lhmm;
use crate::place::PlaceCue;
use crate::rest::RestCue;
use crate::task::{FreeMotion, TaskHmm, TaskInput};
use serde::{Deserialize, Serialize};
use std::path::Path;

/// The model format version this build reads and writes.
pub const MODEL_VERSION: u32 = 1;
/// The `format` tag of bank and LHMM files.
pub const MODEL_FORMAT: &str = "lhmm-recognizer";

/// What was wrong with a model file.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{origin}: {message}")]
pub struct ModelError {
    /// The file.
    pub origin: String,
    /// What is wrong (JSON position, field, value).
    pub message: String,
}

/// Why an [`HmmJson`] is no HMM; each names the model (`what`: "model", "task",
/// "gestemes[2] (reach)").
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum HmmJsonError {
    /// A `version` this build does not read.
    #[error("{what}: version {version} is not supported (this build reads {MODEL_VERSION})")]
    Version {
        /// The model.
        what: String,
        /// The version given.
        version: u32,
    },
    /// Neither `emit` nor `emit_dims`.
    #[error("{what}: missing key `emit` (or `emit_dims`)")]
    NoEmission {
        /// The model.
        what: String,
    },
    /// Both `emit` and `emit_dims`.
    #[error("{what}: give `emit` or `emit_dims`, not both")]
    BothEmissions {
        /// The model.
        what: String,
    },
    /// An emission matrix without rows.
    #[error("{what}: an emission matrix has no rows")]
    EmptyEmission {
        /// The model.
        what: String,
    },
    /// The matrices make no HMM (sizes, rows that do not sum to 1, …).
    #[error("{what}: {source}")]
    Hmm {
        /// The model.
        what: String,
        /// Why not.
        source: HmmError,
    },
}

/// The JSON form of one HMM.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct HmmJson {
    /// Format version (optional in a bare HMM file).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub version: Option<u32>,
    /// π.
    pub start: Vec<f64>,
    /// A, rows.
    pub trans: Vec<Vec<f64>>,
    /// B, rows (one emission dimension).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub emit: Option<Vec<Vec<f64>>>,
    /// B per dimension (multi-dimensional model).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub emit_dims: Option<Vec<Vec<Vec<f64>>>>,
}

impl HmmJson {
    /// The JSON form of a model.
    pub fn from_hmm(hmm: &Hmm) -> HmmJson {
        let d = hmm.dims();
        HmmJson {
            version: None,
            start: hmm.start().to_vec(),
            trans: hmm.trans_rows(),
            emit: (d == 1).then(|| hmm.emit_rows(0)),
            emit_dims: (d > 1).then(|| (0..d).map(|i| hmm.emit_rows(i)).collect()),
        }
    }

    /// Builds and checks the model; `what` prefixes messages.
    pub fn to_hmm(&self, what: &str) -> Result<Hmm, HmmJsonError> {
        let what = || what.to_string();
        if let Some(version) = self.version {
            if version != MODEL_VERSION {
                return Err(HmmJsonError::Version {
                    what: what(),
                    version,
                });
            }
        }
        let emit = match (&self.emit, &self.emit_dims) {
            (Some(e), None) => vec![e.clone()],
            (None, Some(d)) => d.clone(),
            (None, None) => return Err(HmmJsonError::NoEmission { what: what() }),
            (Some(_), Some(_)) => return Err(HmmJsonError::BothEmissions { what: what() }),
        };
        if emit.iter().any(|b| b.is_empty()) {
            return Err(HmmJsonError::EmptyEmission { what: what() });
        }
        Hmm::new(self.start.clone(), self.trans.clone(), emit).map_err(|source| HmmJsonError::Hmm {
            what: what(),
            source,
        })
    }
}

/// Parses JSON text into `T`, with the position of a syntax or shape error.
pub fn parse_json<T: for<'de> Deserialize<'de>>(text: &str, origin: &str) -> Result<T, ModelError> {
    serde_json::from_str(text).map_err(|e| ModelError {
        origin: origin.to_string(),
        message: format!("line {}, column {}: {e}", e.line(), e.column()),
    })
}

/// Reads a file to a string, with the path in the error.
pub fn read_text(path: &Path) -> Result<String, ModelError> {
    std::fs::read_to_string(path).map_err(|e| ModelError {
        origin: path.display().to_string(),
        message: format!("cannot read: {e}"),
    })
}

/// Loads a bare HMM file.
pub fn load_hmm(path: &Path) -> Result<Hmm, ModelError> {
    let origin = path.display().to_string();
    let json: HmmJson = parse_json(&read_text(path)?, &origin)?;
    json.to_hmm("model").map_err(|e| ModelError {
        origin,
        message: e.to_string(),
    })
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct GestemeJson {
    label: String,
    hmm: HmmJson,
    /// The gesteme's length model (absent: symbols alone classify; every gesteme has one
    /// or none does).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    length: Option<GestemeLength>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct TaskJson {
    states: Vec<String>,
    input: TaskInput,
    hmm: HmmJson,
    /// Composed inference's free-motion state (absent: none).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    free_motion: Option<FreeMotion>,
    /// Composed inference's rest cue (absent: none).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    rest: Option<RestCue>,
    /// Where each state's demonstrations ended (absent: not known).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    ends: Vec<Vec<f64>>,
    /// Composed inference's place cue (absent: none).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    place: Option<PlaceCue>,
    /// Per state, points along its demonstrations, flat (absent: not known).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    places: Vec<Vec<f64>>,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
enum ModelKind {
    Bank,
    Lhmm,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct ModelJson {
    format: String,
    version: u32,
    kind: ModelKind,
    front_end: FrontEnd,
    gestemes: Vec<GestemeJson>,
    restart: RestartMode,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    task: Option<TaskJson>,
    /// Free-form notes on how the model was made (ignored when loading).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    provenance: Option<serde_json::Value>,
}

/// Serialises a bank or LHMM; `provenance` (e.g. the training command) is stored as is.
pub fn lhmm_to_json(model: &Lhmm, provenance: Option<serde_json::Value>) -> String {
    let json = ModelJson {
        format: MODEL_FORMAT.to_string(),
        version: MODEL_VERSION,
        kind: if model.task.is_some() {
            ModelKind::Lhmm
        } else {
            ModelKind::Bank
        },
        front_end: model.bank.front.clone(),
        gestemes: model
            .bank
            .labels
            .iter()
            .zip(&model.bank.models)
            .enumerate()
            .map(|(k, (label, hmm))| GestemeJson {
                label: label.clone(),
                hmm: HmmJson::from_hmm(hmm),
                length: model.bank.lengths.as_ref().and_then(|l| l.get(k).copied()),
            })
            .collect(),
        restart: model.restart,
        task: model.task.as_ref().map(|t| TaskJson {
            states: t.states.clone(),
            input: t.input,
            hmm: HmmJson::from_hmm(&t.hmm),
            free_motion: t.free_motion,
            rest: t.rest,
            ends: t.ends.clone(),
            place: t.place,
            places: t.places.clone(),
        }),
        provenance,
    };
    serde_json::to_string_pretty(&json).expect("a model always serialises")
}

/// Parses and validates a bank or LHMM from JSON text.
pub fn lhmm_from_json(text: &str, origin: &str) -> Result<Lhmm, ModelError> {
    let fail = |message: String| ModelError {
        origin: origin.to_string(),
        message,
    };
    let json: ModelJson = parse_json(text, origin)?;
    if json.format != MODEL_FORMAT {
        return Err(fail(format!(
            "format {:?} is not {MODEL_FORMAT:?}",
            json.format
        )));
    }
    if json.version != MODEL_VERSION {
        return Err(fail(format!(
            "version {} is not supported (this build reads {MODEL_VERSION})",
            json.version
        )));
    }
    json.front_end.validate().map_err(|e| fail(e.to_string()))?;
    if json.gestemes.is_empty() {
        return Err(fail("no gestemes".into()));
    }
    let symbols = json.front_end.symbols();
    let mut labels = Vec::new();
    let mut models = Vec::new();
    for (i, g) in json.gestemes.iter().enumerate() {
        if labels.contains(&g.label) {
            return Err(fail(format!("gesteme label {:?} appears twice", g.label)));
        }
        let hmm = g
            .hmm
            .to_hmm(&format!("gestemes[{i}] ({})", g.label))
            .map_err(|e| fail(e.to_string()))?;
        if hmm.symbols() != symbols {
            return Err(fail(format!(
                "gestemes[{i}] ({}): emits {:?} symbols per dimension, the front-end makes {:?}",
                g.label,
                hmm.symbols(),
                symbols
            )));
        }
        if let Some(length) = &g.length {
            length
                .check()
                .map_err(|e| fail(format!("gestemes[{i}] ({}): {e}", g.label)))?;
        }
        labels.push(g.label.clone());
        models.push(hmm);
    }
    let lengths: Option<Vec<GestemeLength>> = json.gestemes.iter().map(|g| g.length).collect();
    if lengths.is_none() && json.gestemes.iter().any(|g| g.length.is_some()) {
        return Err(fail(
            "some gestemes have a length and some do not (all or none)".into(),
        ));
    }
    if let RestartMode::Cusum { config, buffer } = json.restart {
        config.validate().map_err(|e| fail(e.to_string()))?;
        if buffer == 0 {
            return Err(fail("restart buffer must be at least 1".into()));
        }
    }
    let task = match (&json.task, json.kind) {
        (None, ModelKind::Bank) => None,
        (Some(_), ModelKind::Bank) => {
            return Err(fail("kind \"bank\" must not have a task".into()))
        }
        (None, ModelKind::Lhmm) => return Err(fail("kind \"lhmm\" needs a task".into())),
        (Some(t), ModelKind::Lhmm) => {
            let hmm = t.hmm.to_hmm("task").map_err(|e| fail(e.to_string()))?;
            if hmm.dims() != 1 || hmm.symbols()[0] != models.len() {
                return Err(fail(format!(
                    "task: emits {:?} symbols, there are {} gestemes",
                    hmm.symbols(),
                    models.len()
                )));
            }
            if t.states.len() != hmm.n_states() {
                return Err(fail(format!(
                    "task: {} state names for {} states",
                    t.states.len(),
                    hmm.n_states()
                )));
            }
            if let Some(f) = &t.free_motion {
                f.check().map_err(|e| fail(format!("task: {e}")))?;
            }
            if let Some(r) = &t.rest {
                r.check().map_err(|e| fail(format!("task: {e}")))?;
                if t.ends.is_empty() {
                    return Err(fail("task: the rest cue needs `ends`".into()));
                }
            }
            let width = json.front_end.channels;
            let bad_end = |e: &Vec<f64>| e.len() != width || e.iter().any(|v| !v.is_finite());
            if !t.ends.is_empty() && (t.ends.len() != hmm.n_states() || t.ends.iter().any(bad_end))
            {
                return Err(fail(format!(
                    "task: `ends` needs {} rows of {width} finite values",
                    hmm.n_states()
                )));
            }
            if let Some(p) = &t.place {
                p.check().map_err(|e| fail(format!("task: {e}")))?;
                if t.places.is_empty() {
                    return Err(fail("task: the place cue needs `places`".into()));
                }
            }
            let bad_places =
                |p: &Vec<f64>| p.len() % width != 0 || p.iter().any(|v| !v.is_finite());
            if !t.places.is_empty()
                && (t.places.len() != hmm.n_states() || t.places.iter().any(bad_places))
            {
                return Err(fail(format!(
                    "task: `places` needs {} rows of finite values, {width} per point",
                    hmm.n_states()
                )));
            }
            Some(TaskHmm {
                states: t.states.clone(),
                hmm,
                input: t.input,
                free_motion: t.free_motion,
                rest: t.rest,
                ends: t.ends.clone(),
                place: t.place,
                places: t.places.clone(),
            })
        }
    };
    Ok(Lhmm {
        bank: GestemeBank {
            front: json.front_end,
            labels,
            models,
            lengths,
        },
        restart: json.restart,
        task,
    })
}

/// Loads a bank or LHMM file.
pub fn load_lhmm(path: &Path) -> Result<Lhmm, ModelError> {
    lhmm_from_json(&read_text(path)?, &path.display().to_string())
}
