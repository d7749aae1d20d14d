//! Labelled sample files (CSV).
//!
//! A header row names the columns. `sequence` and `label` are required, `state` is
//! optional, and every other column is a numeric channel, in file order (one or more; for
//! trajectories x, y[, z]). Rows of one sequence are contiguous and in time order.
//! `label` is the gesteme being performed at that sample, `state` the operator's sub-task.
//!
//! ```text
//! sequence,label,state,x,y,z
//! 0,l1,S1,0.550,-0.220,0.300
//! 0,l1,S1,0.550,-0.215,0.300
//! ```

use std::collections::HashMap;
use std::path::Path;

/// One sequence of samples with per-sample labels.
#[derive(Debug, Clone, PartialEq)]
pub struct Sequence {
    /// The `sequence` column's value.
    pub id: String,
    /// Samples, `channels` values each, flat.
    pub samples: Vec<f64>,
    /// Gesteme label per sample (index into [`Dataset::labels`]).
    pub labels: Vec<usize>,
    /// Task state per sample (index into [`Dataset::states`]), if the file has them.
    pub states: Option<Vec<usize>>,
    /// Line of the file where the sequence starts (1-based, header = line 1).
    pub line: usize,
}

impl Sequence {
    /// Number of samples.
    pub fn len(&self) -> usize {
        self.labels.len()
    }
    /// Whether the sequence has no sample.
    pub fn is_empty(&self) -> bool {
        self.labels.is_empty()
    }
}

/// A whole file.
#[derive(Debug, Clone, PartialEq)]
pub struct Dataset {
    /// Where it came from (for messages).
    pub origin: String,
    /// Channel column names.
    pub channels: Vec<String>,
    /// Label names in order of first appearance.
    pub labels: Vec<String>,
    /// State names in order of first appearance (empty without a `state` column).
    pub states: Vec<String>,
    /// The sequences in file order.
    pub sequences: Vec<Sequence>,
}

/// What was wrong with a data file: where and why.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{origin}:{line}: {message}")]
pub struct DataError {
    /// The file.
    pub origin: String,
    /// 1-based line (0 when the error concerns the whole file).
    pub line: usize,
    /// What is wrong.
    pub message: String,
}

impl Dataset {
    /// Reads a CSV file.
    pub fn load(path: &Path) -> Result<Dataset, DataError> {
        let origin = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|e| DataError {
            origin: origin.clone(),
            line: 0,
            message: format!("cannot read: {e}"),
        })?;
        Dataset::parse(&text, &origin)
    }

    /// Parses CSV text; `origin` names it in errors.
    pub fn parse(text: &str, origin: &str) -> Result<Dataset, DataError> {
        let err = |line: usize, message: String| DataError {
            origin: origin.to_string(),
            line,
            message,
        };
        let mut reader = csv::ReaderBuilder::new()
            .has_headers(true)
            .trim(csv::Trim::All)
            .from_reader(text.as_bytes());
        let header = reader
            .headers()
            .map_err(|e| err(1, format!("cannot read the header: {e}")))?
            .clone();
        let find = |name: &str| header.iter().position(|h| h == name);
        let seq_col = find("sequence").ok_or_else(|| err(1, "missing column `sequence`".into()))?;
        let label_col = find("label").ok_or_else(|| err(1, "missing column `label`".into()))?;
        let state_col = find("state");
        let channel_cols: Vec<usize> = (0..header.len())
            .filter(|&i| i != seq_col && i != label_col && Some(i) != state_col)
            .collect();
        if channel_cols.is_empty() {
            return Err(err(1, "no numeric channel column (e.g. x, y)".into()));
        }
        let channels: Vec<String> = channel_cols
            .iter()
            .map(|&i| header[i].to_string())
            .collect();
        let mut labels: Vec<String> = Vec::new();
        let mut states: Vec<String> = Vec::new();
        let mut label_index: HashMap<String, usize> = HashMap::new();
        let mut state_index: HashMap<String, usize> = HashMap::new();
        let mut sequences: Vec<Sequence> = Vec::new();
        let mut seen_ids: HashMap<String, usize> = HashMap::new();
        for (row_no, record) in reader.records().enumerate() {
            let line = row_no + 2;
            let record = record.map_err(|e| err(line, format!("malformed row: {e}")))?;
            if record.len() != header.len() {
                return Err(err(
                    line,
                    format!("{} cells, the header has {}", record.len(), header.len()),
                ));
            }
            let id = &record[seq_col];
            if id.is_empty() {
                return Err(err(line, "empty `sequence` cell".into()));
            }
            let new_sequence = sequences.last().is_none_or(|s| s.id != id);
            if new_sequence {
                if let Some(first) = seen_ids.get(id) {
                    return Err(err(
                        line,
                        format!("sequence {id:?} continues here but its rows started at line {first} and another sequence came between (rows of a sequence must be contiguous)"),
                    ));
                }
                seen_ids.insert(id.to_string(), line);
                sequences.push(Sequence {
                    id: id.to_string(),
                    samples: Vec::new(),
                    labels: Vec::new(),
                    states: state_col.map(|_| Vec::new()),
                    line,
                });
            }
            let seq = sequences.last_mut().expect("just pushed");
            let label = &record[label_col];
            if label.is_empty() {
                return Err(err(line, "empty `label` cell".into()));
            }
            let next = labels.len();
            let li = *label_index.entry(label.to_string()).or_insert_with(|| {
                labels.push(label.to_string());
                next
            });
            seq.labels.push(li);
            if let (Some(col), Some(st)) = (state_col, seq.states.as_mut()) {
                let state = &record[col];
                if state.is_empty() {
                    return Err(err(line, "empty `state` cell".into()));
                }
                let next = states.len();
                let si = *state_index.entry(state.to_string()).or_insert_with(|| {
                    states.push(state.to_string());
                    next
                });
                st.push(si);
            }
            for (&col, name) in channel_cols.iter().zip(&channels) {
                let cell = &record[col];
                let value: f64 = cell
                    .parse()
                    .map_err(|_| err(line, format!("column `{name}`: {cell:?} is not a number")))?;
                if !value.is_finite() {
                    return Err(err(
                        line,
                        format!("column `{name}`: {cell:?} is not a finite number"),
                    ));
                }
                seq.samples.push(value);
            }
        }
        if sequences.is_empty() {
            return Err(err(0, "no data rows".into()));
        }
        Ok(Dataset {
            origin: origin.to_string(),
            channels,
            labels,
            states,
            sequences,
        })
    }

    /// Number of channels.
    pub fn channel_count(&self) -> usize {
        self.channels.len()
    }

    /// Writes the dataset back as CSV text (same columns).
    pub fn to_csv(&self) -> String {
        let mut out = String::from("sequence,label");
        if !self.states.is_empty() {
            out.push_str(",state");
        }
        for c in &self.channels {
            out.push(',');
            out.push_str(c);
        }
        out.push('\n');
        let c = self.channel_count();
        for seq in &self.sequences {
            for (t, &l) in seq.labels.iter().enumerate() {
                out.push_str(&format!("{},{}", seq.id, self.labels[l]));
                if let Some(st) = &seq.states {
                    out.push_str(&format!(",{}", self.states[st[t]]));
                }
                for v in &seq.samples[t * c..(t + 1) * c] {
                    out.push_str(&format!(",{v}"));
                }
                out.push('\n');
            }
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_labels_states_and_channels() {
        let text = "sequence,label,state,x,y\n0,l1,S1,0,0\n0,l1,S1,1,0\n0,c1,S2,2,1\n1,l1,S1,5,5\n";
        let d = Dataset::parse(text, "t.csv").unwrap();
        assert_eq!(d.channels, vec!["x", "y"]);
        assert_eq!(d.labels, vec!["l1", "c1"]);
        assert_eq!(d.states, vec!["S1", "S2"]);
        assert_eq!(d.sequences.len(), 2);
        assert_eq!(d.sequences[0].labels, vec![0, 0, 1]);
        assert_eq!(d.sequences[0].samples, vec![0.0, 0.0, 1.0, 0.0, 2.0, 1.0]);
        assert_eq!(d.sequences[1].line, 5);
        let again = Dataset::parse(&d.to_csv(), "rt").unwrap();
        assert_eq!(again.sequences, d.sequences);
    }

    #[test]
    fn bad_files_name_the_line() {
        let cases = [
            ("label,x\na,1\n", ":1: missing column `sequence`"),
            ("sequence,x\n0,1\n", "missing column `label`"),
            ("sequence,label\n0,a\n", "no numeric channel"),
            (
                "sequence,label,x\n0,a,1\n0,a,zz\n",
                ":3: column `x`: \"zz\" is not a number",
            ),
            (
                "sequence,label,x\n0,a,1\n0,a,NaN\n",
                ":3: column `x`: \"NaN\" is not a finite",
            ),
            (
                "sequence,label,x\n0,a,1\n1,a,2\n0,a,3\n",
                ":4: sequence \"0\" continues",
            ),
            ("sequence,label,x\n0,a,1\n0,a\n", ":3:"),
            ("sequence,label,x\n", "no data rows"),
        ];
        for (text, needle) in cases {
            let e = Dataset::parse(text, "f.csv").unwrap_err().to_string();
            assert!(e.contains(needle), "{e:?} should contain {needle:?}");
            assert!(e.starts_with("f.csv:"), "{e}");
        }
    }
}
