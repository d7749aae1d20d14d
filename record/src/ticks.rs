//! The tick file, `ticks.csv`: one row per tick as the plant saw it ([`TickRecord`]),
//! written by `plant-sim run` and read back by whatever summarises a run (the demo's
//! summary, the latency gate). One module owns the format both ways, so a column added to
//! the writer is a column the readers know.
//!
//! Columns, in order: `sequence, time, x, y, z, phase, sub_task, hand_fx, hand_fy, hand_fz,
//! latency_ns, controller_ns, recognizer_ns, intent_sequence, intent_state, reasons, missed,
//! command_intent_sequence, p0 … p15, watchdog, halted, applied_max, controller_overruns,
//! recognizer_overruns, recognizer_superseded, recognizer_lost, recognizer_deferred,
//! recognizer_work_ns` (docs/LOOP.md). `phase` is the contract's word
//! ([`shm_types::messages::truth_phase::name`]); an absent figure (`u64::MAX` in the record:
//! no command, no intent) is an empty field; booleans are `0` / `1`.
//!
//! ```
//! use teleop_record::ticks::{header, parse_row, row, Columns, TickRecord};
//! let r = TickRecord { sequence: 3, time: 0.003, latency_ns: 41_000, ..TickRecord::default() };
//! let columns = Columns::from_header(&header()).unwrap();
//! assert_eq!(parse_row(&columns, &row(&r)).unwrap(), r);
//! ```

use shm_types::messages::truth_phase;
use shm_types::task::MAX_TASK_STATES;
use std::io::BufRead;
use std::path::{Path, PathBuf};

/// The file's name in a run folder.
pub const FILE_NAME: &str = "ticks.csv";

/// One tick as the plant saw it.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct TickRecord {
    /// State sequence number.
    pub sequence: u64,
    /// Simulated time, s.
    pub time: f64,
    /// Tool point, base frame, m.
    pub tool: [f64; 3],
    /// Operator phase (ground truth): a [`truth_phase`] value.
    pub phase: u8,
    /// Sub-task performed (ground truth), −1 when none.
    pub sub_task: i32,
    /// Hand force on the tool, base frame, N (ground truth).
    pub hand_force: [f64; 3],
    /// `CLOCK_MONOTONIC` when the state was published, ns (not written to the file).
    pub publish_ns: u64,
    /// State published → its command received, ns (`u64::MAX`: never arrived).
    pub latency_ns: u64,
    /// The controller's compute time for this state, ns (`u64::MAX`: no command).
    pub controller_ns: u64,
    /// The recogniser's compute time of the intent recorded, ns (`u64::MAX`: none).
    pub recognizer_ns: u64,
    /// Sequence of the intent recorded (`u64::MAX`: none yet).
    pub intent_sequence: u64,
    /// Most probable state of that intent (−1: none, or no symbol yet).
    pub intent_state: i32,
    /// The intent's state probabilities.
    pub state_probs: [f32; MAX_TASK_STATES],
    /// The command's reason bits (0 for a velocity command).
    pub reasons: u32,
    /// Sequence of the intent the controller used for this state's command (`u64::MAX`:
    /// none).
    pub command_intent_sequence: u64,
    /// The command for this state came after the tick's deadline (or never).
    pub missed: bool,
    /// This tick's step was a watchdog halt (no fresh command).
    pub watchdog: bool,
    /// The step from this state halted the arm (a halt command, a refused command or the
    /// watchdog).
    pub halted: bool,
    /// Largest |applied joint velocity| of this state (what the previous step applied),
    /// rad/s.
    pub applied_max: f64,
    /// The controller's budget overruns so far, from this state's command (0: none, or
    /// lockstep).
    pub controller_overruns: u64,
    /// From the intent recorded: the recogniser's budget overruns so far.
    pub recognizer_overruns: u64,
    /// From the intent recorded: states the recogniser skipped because a newer one waited.
    pub recognizer_superseded: u64,
    /// From the intent recorded: states lost to the recogniser's buffer overflow.
    pub recognizer_lost: u64,
    /// From the intent recorded: CUSUM replay symbols left for later ticks.
    pub recognizer_deferred: u64,
    /// All work of the recogniser's tick before the intent recorded (update, deferred
    /// replay, warm-up), ns, each intent's once (`u64::MAX`: none) — the figure for a
    /// histogram of all work per tick (`recognizer_ns` stops at the send).
    pub recognizer_work_ns: u64,
}

impl TickRecord {
    /// A figure that may be absent (`u64::MAX`) as an option.
    pub fn present(v: u64) -> Option<u64> {
        (v != u64::MAX).then_some(v)
    }

    /// The operator follows the reference path (ground truth).
    pub fn following(&self) -> bool {
        u32::from(self.phase) == truth_phase::FOLLOWING
    }

    /// The operator is off the path on purpose (a deviation episode).
    pub fn deviating(&self) -> bool {
        u32::from(self.phase) == truth_phase::DEVIATING
    }

    /// The operator brings the tool to the path's start (start-up, between passes).
    pub fn returning(&self) -> bool {
        u32::from(self.phase) == truth_phase::RETURNING
    }

    /// |hand force|, N.
    pub fn hand_force_norm(&self) -> f64 {
        self.hand_force.iter().map(|f| f * f).sum::<f64>().sqrt()
    }
}

/// The header line (without the newline).
pub fn header() -> String {
    let mut text = String::from(
        "sequence,time,x,y,z,phase,sub_task,hand_fx,hand_fy,hand_fz,latency_ns,controller_ns,\
         recognizer_ns,intent_sequence,intent_state,reasons,missed,command_intent_sequence",
    );
    for k in 0..MAX_TASK_STATES {
        text.push_str(&format!(",p{k}"));
    }
    // Added by the fault handling; last, so that the columns before keep their places.
    text.push_str(",watchdog,halted,applied_max");
    // Added by the per-tick budget, last again.
    text.push_str(
        ",controller_overruns,recognizer_overruns,recognizer_superseded,recognizer_lost,\
         recognizer_deferred,recognizer_work_ns",
    );
    text
}

/// One record as a line (without the newline).
pub fn row(r: &TickRecord) -> String {
    let opt = |v: u64| TickRecord::present(v).map_or_else(String::new, |v| v.to_string());
    let mut line = format!(
        "{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{}",
        r.sequence,
        r.time,
        r.tool[0],
        r.tool[1],
        r.tool[2],
        truth_phase::name(u32::from(r.phase)),
        r.sub_task,
        r.hand_force[0],
        r.hand_force[1],
        r.hand_force[2],
        opt(r.latency_ns),
        opt(r.controller_ns),
        opt(r.recognizer_ns),
        opt(r.intent_sequence),
        r.intent_state,
        r.reasons,
        r.missed as u8,
        opt(r.command_intent_sequence)
    );
    for p in r.state_probs {
        line.push_str(&format!(",{p}"));
    }
    line.push_str(&format!(
        ",{},{},{}",
        r.watchdog as u8, r.halted as u8, r.applied_max
    ));
    line.push_str(&format!(
        ",{},{},{},{},{},{}",
        r.controller_overruns,
        r.recognizer_overruns,
        r.recognizer_superseded,
        r.recognizer_lost,
        r.recognizer_deferred,
        opt(r.recognizer_work_ns)
    ));
    line
}

/// What was wrong with a tick file.
#[derive(Debug, thiserror::Error)]
pub enum TickFileError {
    /// The file could not be read.
    #[error("cannot read {path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
    /// The file has no header line.
    #[error("{0} is empty (no header line)")]
    Empty(PathBuf),
    /// The header lacks a column this build writes (a file of another version, or not a
    /// tick file).
    #[error("{path} lacks column {column}")]
    MissingColumn {
        /// The file.
        path: PathBuf,
        /// The column.
        column: &'static str,
    },
    /// A field is not what its column holds.
    #[error("{path} line {line}, column {column}: {value:?} is not {expected}")]
    Malformed {
        /// The file.
        path: PathBuf,
        /// 1-based line (the header is line 1).
        line: usize,
        /// The column.
        column: &'static str,
        /// The field as written.
        value: String,
        /// What it must be.
        expected: &'static str,
    },
}

/// A row's problem before the file and line are known.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct FieldError {
    /// The column.
    pub column: &'static str,
    /// The field as written.
    pub value: String,
    /// What it must be.
    pub expected: &'static str,
}

/// Where each field of a [`TickRecord`] sits in a file's rows, from its header (columns are
/// found by name, so their order is the file's business).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Columns {
    index: Vec<usize>,
    names: Vec<&'static str>,
}

/// The column names this build writes, in order, as `&'static str`.
fn column_names() -> Vec<&'static str> {
    const FIXED: [&str; 18] = [
        "sequence",
        "time",
        "x",
        "y",
        "z",
        "phase",
        "sub_task",
        "hand_fx",
        "hand_fy",
        "hand_fz",
        "latency_ns",
        "controller_ns",
        "recognizer_ns",
        "intent_sequence",
        "intent_state",
        "reasons",
        "missed",
        "command_intent_sequence",
    ];
    const PROBS: [&str; 16] = [
        "p0", "p1", "p2", "p3", "p4", "p5", "p6", "p7", "p8", "p9", "p10", "p11", "p12", "p13",
        "p14", "p15",
    ];
    const LATER: [&str; 9] = [
        "watchdog",
        "halted",
        "applied_max",
        "controller_overruns",
        "recognizer_overruns",
        "recognizer_superseded",
        "recognizer_lost",
        "recognizer_deferred",
        "recognizer_work_ns",
    ];
    const _: () = assert!(MAX_TASK_STATES <= PROBS.len());
    let mut names = FIXED.to_vec();
    names.extend_from_slice(&PROBS[..MAX_TASK_STATES]);
    names.extend_from_slice(&LATER);
    names
}

impl Columns {
    /// The columns of a header line; the first column this build writes that the header
    /// lacks is the error.
    pub fn from_header(line: &str) -> Result<Columns, &'static str> {
        let header: Vec<&str> = line.trim_end_matches('\r').split(',').collect();
        let names = column_names();
        let index = names
            .iter()
            .map(|name| header.iter().position(|h| h == name).ok_or(*name))
            .collect::<Result<Vec<_>, _>>()?;
        Ok(Columns { index, names })
    }
}

/// One row read with the columns of its file's header.
pub fn parse_row(columns: &Columns, line: &str) -> Result<TickRecord, FieldError> {
    let fields: Vec<&str> = line.trim_end_matches('\r').split(',').collect();
    let mut k = 0;
    // Each getter takes the next column of `column_names()`, in order.
    let mut next = || {
        let (i, name) = (columns.index[k], columns.names[k]);
        k += 1;
        (fields.get(i).copied().unwrap_or(""), name)
    };
    fn bad(column: &'static str, value: &str, expected: &'static str) -> FieldError {
        FieldError {
            column,
            value: value.to_string(),
            expected,
        }
    }
    fn num<T: std::str::FromStr>(
        (v, c): (&str, &'static str),
        expected: &'static str,
    ) -> Result<T, FieldError> {
        v.parse().map_err(|_| bad(c, v, expected))
    }
    fn opt((v, c): (&str, &'static str)) -> Result<u64, FieldError> {
        if v.is_empty() {
            Ok(u64::MAX)
        } else {
            num((v, c), "a whole number or empty")
        }
    }
    fn flag((v, c): (&str, &'static str)) -> Result<bool, FieldError> {
        match v {
            "0" => Ok(false),
            "1" => Ok(true),
            _ => Err(bad(c, v, "0 or 1")),
        }
    }
    const REAL: &str = "a number";
    const WHOLE: &str = "a whole number";
    let sequence = num(next(), WHOLE)?;
    let time = num(next(), REAL)?;
    let tool = [num(next(), REAL)?, num(next(), REAL)?, num(next(), REAL)?];
    let (word, column) = next();
    let phase = (0..=truth_phase::DONE)
        .find(|&p| truth_phase::name(p) == word)
        .ok_or_else(|| bad(column, word, "following, deviating, returning or done"))?
        as u8;
    let sub_task = num(next(), WHOLE)?;
    let hand_force = [num(next(), REAL)?, num(next(), REAL)?, num(next(), REAL)?];
    let latency_ns = opt(next())?;
    let controller_ns = opt(next())?;
    let recognizer_ns = opt(next())?;
    let intent_sequence = opt(next())?;
    let intent_state = num(next(), WHOLE)?;
    let reasons = num(next(), WHOLE)?;
    let missed = flag(next())?;
    let command_intent_sequence = opt(next())?;
    let mut state_probs = [0.0f32; MAX_TASK_STATES];
    for p in &mut state_probs {
        *p = num(next(), REAL)?;
    }
    Ok(TickRecord {
        sequence,
        time,
        tool,
        phase,
        sub_task,
        hand_force,
        publish_ns: 0,
        latency_ns,
        controller_ns,
        recognizer_ns,
        intent_sequence,
        intent_state,
        state_probs,
        reasons,
        command_intent_sequence,
        missed,
        watchdog: flag(next())?,
        halted: flag(next())?,
        applied_max: num(next(), REAL)?,
        controller_overruns: num(next(), WHOLE)?,
        recognizer_overruns: num(next(), WHOLE)?,
        recognizer_superseded: num(next(), WHOLE)?,
        recognizer_lost: num(next(), WHOLE)?,
        recognizer_deferred: num(next(), WHOLE)?,
        recognizer_work_ns: opt(next())?,
    })
}

/// The records of a tick file, one at a time (constant memory: a day-long run's file is
/// read as easily as a minute's).
pub struct TickReader {
    path: PathBuf,
    lines: std::io::Lines<std::io::BufReader<std::fs::File>>,
    columns: Columns,
    line: usize,
}

impl TickReader {
    /// Opens `path` and reads its header.
    pub fn open(path: &Path) -> Result<TickReader, TickFileError> {
        let io = |source| TickFileError::Io {
            path: path.to_path_buf(),
            source,
        };
        let file = std::fs::File::open(path).map_err(io)?;
        let mut lines = std::io::BufReader::new(file).lines();
        let first = lines
            .next()
            .ok_or_else(|| TickFileError::Empty(path.to_path_buf()))?
            .map_err(io)?;
        let columns =
            Columns::from_header(&first).map_err(|column| TickFileError::MissingColumn {
                path: path.to_path_buf(),
                column,
            })?;
        Ok(TickReader {
            path: path.to_path_buf(),
            lines,
            columns,
            line: 1,
        })
    }
}

impl Iterator for TickReader {
    type Item = Result<TickRecord, TickFileError>;

    fn next(&mut self) -> Option<Self::Item> {
        let text = match self.lines.next()? {
            Ok(text) => text,
            Err(source) => {
                return Some(Err(TickFileError::Io {
                    path: self.path.clone(),
                    source,
                }))
            }
        };
        self.line += 1;
        Some(
            parse_row(&self.columns, &text).map_err(|e| TickFileError::Malformed {
                path: self.path.clone(),
                line: self.line,
                column: e.column,
                value: e.value,
                expected: e.expected,
            }),
        )
    }
}

/// Every record of the run folder `dir`'s tick file.
pub fn read_run(dir: &Path) -> Result<Vec<TickRecord>, TickFileError> {
    TickReader::open(&dir.join(FILE_NAME))?.collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample(sequence: u64) -> TickRecord {
        let mut state_probs = [0.0f32; MAX_TASK_STATES];
        state_probs[1] = 0.1;
        state_probs[2] = 0.7 + sequence as f32 * 1e-3;
        TickRecord {
            sequence,
            time: sequence as f64 * 1e-3,
            tool: [0.1 + 1e-17, -0.3, 1.0 / 3.0],
            phase: (sequence % 4) as u8,
            sub_task: sequence as i32 % 5 - 1,
            hand_force: [1.5, -2.25e-7, 0.0],
            latency_ns: if sequence % 3 == 0 {
                u64::MAX
            } else {
                40_000 + sequence
            },
            controller_ns: 7_000,
            recognizer_ns: u64::MAX,
            intent_sequence: sequence.saturating_sub(1),
            intent_state: 2,
            state_probs,
            reasons: 5,
            command_intent_sequence: u64::MAX,
            missed: sequence % 2 == 0,
            watchdog: sequence % 5 == 0,
            halted: true,
            applied_max: 0.125,
            controller_overruns: 3,
            recognizer_overruns: 1,
            recognizer_superseded: 2,
            recognizer_lost: 4,
            recognizer_deferred: 6,
            recognizer_work_ns: 900,
            ..TickRecord::default()
        }
    }

    fn folder(tag: &str) -> PathBuf {
        let dir = std::env::temp_dir().join(format!("ticks-{tag}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        dir
    }

    #[test]
    fn every_field_written_reads_back_exactly() {
        let dir = folder("round");
        let records: Vec<TickRecord> = (0..50).map(sample).collect();
        let mut text = header();
        for r in &records {
            text.push('\n');
            text.push_str(&row(r));
        }
        std::fs::write(dir.join(FILE_NAME), text + "\n").unwrap();
        assert_eq!(read_run(&dir).unwrap(), records);
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn columns_are_found_by_name_whatever_their_order() {
        let names = column_names();
        let mut reversed = names.clone();
        reversed.reverse();
        let columns = Columns::from_header(&reversed.join(",")).unwrap();
        let r = sample(7);
        let written = row(&r);
        let line: Vec<&str> = written.split(',').rev().collect();
        assert_eq!(parse_row(&columns, &line.join(",")).unwrap(), r);
    }

    #[test]
    fn a_bad_file_is_an_error_that_says_where() {
        let dir = folder("bad");
        let path = dir.join(FILE_NAME);
        let err = |text: &str| {
            std::fs::write(&path, text).unwrap();
            read_run(&dir).unwrap_err().to_string()
        };
        assert!(err("").contains("is empty"));
        assert!(err("sequence,time\n0,0.3\n").ends_with("lacks column x"));
        // sample(1) is deviating.
        let line = row(&sample(1)).replacen("deviating", "walking", 1);
        let e = err(&format!("{}\n{}\n{line}\n", header(), row(&sample(2))));
        assert!(e.contains("line 3, column phase: \"walking\""), "{e}");
        let e = err(&format!(
            "{}\n{}\n",
            header(),
            row(&sample(2)).replacen("0.002", "x", 1)
        ));
        assert!(e.contains("line 2, column time"), "{e}");
        let short = format!("{}\n1,0.001\n", header());
        assert!(err(&short).contains("line 2, column x: \"\""));
        assert!(read_run(Path::new("/no/such/run"))
            .unwrap_err()
            .to_string()
            .contains("/no/such/run/ticks.csv"));
        let _ = std::fs::remove_dir_all(&dir);
    }
}
