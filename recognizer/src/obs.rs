//! Observation files for `recognizer hmm`: `{"sequences": [[0, 3, 1], [2, 2]]}`, or for a
//! model of D emission dimensions `{"sequences": [[[0, 1], [2, 0]]]}` (one array of D
//! symbols per step).
//!
//! A typed single-pass parser straight into one flat symbol buffer: no intermediate JSON
//! tree, one allocation growth pattern for all sequences, and a digit loop for the
//! symbols (a million symbols parse in a few milliseconds, where building a
//! `serde_json::Value` first took longer than scoring them). Other top-level keys are
//! skipped (they may hold anything valid). Every error names the file, the line and
//! column, and the element (`sequences[s][t]`).

use crate::model::ModelError;

/// Sequences of observations, flat: sequence `i` is `symbols[ends[i-1]..ends[i]]`
/// (D symbols per step).
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct Observations {
    /// Every symbol of every sequence, in order.
    pub symbols: Vec<usize>,
    /// End offset (into `symbols`) of each sequence.
    pub ends: Vec<usize>,
}

impl Observations {
    /// Number of sequences.
    pub fn len(&self) -> usize {
        self.ends.len()
    }

    /// Whether there is no sequence.
    pub fn is_empty(&self) -> bool {
        self.ends.is_empty()
    }

    /// Sequence `i` (flat, D symbols per step).
    pub fn sequence(&self, i: usize) -> &[usize] {
        let start = if i == 0 { 0 } else { self.ends[i - 1] };
        &self.symbols[start..self.ends[i]]
    }

    /// Every sequence in order.
    pub fn iter(&self) -> impl Iterator<Item = &[usize]> + '_ {
        (0..self.len()).map(|i| self.sequence(i))
    }
}

/// Reads and parses an observation file (see [`parse`]).
pub fn load(path: &std::path::Path, dims: Option<usize>) -> Result<Observations, ModelError> {
    let origin = path.display().to_string();
    let bytes = std::fs::read(path).map_err(|e| ModelError {
        origin: origin.clone(),
        message: format!("cannot read: {e}"),
    })?;
    parse(&bytes, &origin, dims)
}

/// Parses observation JSON. `dims`: the model's emission dimensions, when known (a step
/// given as an array must then hold exactly that many symbols).
pub fn parse(text: &[u8], origin: &str, dims: Option<usize>) -> Result<Observations, ModelError> {
    let mut p = Parser {
        text,
        pos: 0,
        origin,
        sink: None,
    };
    p.parse(dims)
}

/// What [`stream`] hands over: the index of the chunk's first sequence, and the chunk.
pub type ChunkSink<'a> = dyn FnMut(usize, &Observations) -> Result<(), ModelError> + 'a;

/// Reads an observation file and hands it to `each` in chunks of whole sequences, each
/// chunk as soon as it holds `chunk_symbols` symbols or more (and the rest at the end),
/// with the index of its first sequence; returns the number of sequences. The chunk's
/// buffer is reused, so a file of any size needs the memory of one chunk beside its text
/// — for `recognizer hmm score`, no file-sized symbol buffer to fault in and write, and
/// each chunk is scored while it is still in cache. Errors are [`parse`]'s, and those of
/// `each`; chunks before an error have been handed over.
pub fn stream(
    path: &std::path::Path,
    dims: Option<usize>,
    chunk_symbols: usize,
    each: &mut ChunkSink<'_>,
) -> Result<usize, ModelError> {
    let origin = path.display().to_string();
    let bytes = std::fs::read(path).map_err(|e| ModelError {
        origin: origin.clone(),
        message: format!("cannot read: {e}"),
    })?;
    let mut p = Parser {
        text: &bytes,
        pos: 0,
        origin: &origin,
        sink: Some(Sink {
            chunk_symbols: chunk_symbols.max(1),
            first: 0,
            each,
        }),
    };
    let rest = p.parse(dims)?;
    let sink = p.sink.as_mut().expect("set above");
    let first = sink.first;
    if !rest.is_empty() {
        (sink.each)(first, &rest)?;
    }
    Ok(first + rest.len())
}

struct Sink<'s, 'f> {
    chunk_symbols: usize,
    /// Sequences handed over so far.
    first: usize,
    each: &'s mut ChunkSink<'f>,
}

struct Parser<'a, 's, 'f> {
    text: &'a [u8],
    pos: usize,
    origin: &'a str,
    /// Streaming ([`stream`]): where full chunks go.
    sink: Option<Sink<'s, 'f>>,
}

impl Parser<'_, '_, '_> {
    fn error(&self, at: usize, message: String) -> ModelError {
        let at = at.min(self.text.len());
        let before = &self.text[..at];
        let line = before.iter().filter(|&&b| b == b'\n').count() + 1;
        let column = at
            - before
                .iter()
                .rposition(|&b| b == b'\n')
                .map_or(0, |i| i + 1)
            + 1;
        ModelError {
            origin: self.origin.to_string(),
            message: format!("line {line}, column {column}: {message}"),
        }
    }

    fn ws(&mut self) {
        while let Some(b' ' | b'\n' | b'\r' | b'\t') = self.text.get(self.pos) {
            self.pos += 1;
        }
    }

    fn peek(&mut self) -> Option<u8> {
        self.ws();
        self.text.get(self.pos).copied()
    }

    fn expect(&mut self, byte: u8, what: &str) -> Result<(), ModelError> {
        if self.peek() == Some(byte) {
            self.pos += 1;
            Ok(())
        } else {
            Err(self.error(self.pos, format!("expected {what}, found {}", self.found())))
        }
    }

    /// The token at the cursor, for messages.
    fn found(&self) -> String {
        let rest = &self.text[self.pos.min(self.text.len())..];
        if rest.is_empty() {
            return "the end of the file".into();
        }
        let end = rest
            .iter()
            .position(|b| matches!(b, b',' | b']' | b'}' | b' ' | b'\n' | b'\r' | b'\t'))
            .unwrap_or(rest.len())
            .clamp(1, 24);
        format!("`{}`", String::from_utf8_lossy(&rest[..end]))
    }

    fn string(&mut self) -> Result<&[u8], ModelError> {
        self.expect(b'"', "a string")?;
        let start = self.pos;
        while let Some(&b) = self.text.get(self.pos) {
            match b {
                b'"' => {
                    self.pos += 1;
                    return Ok(&self.text[start..self.pos - 1]);
                }
                b'\\' => self.pos += 2,
                _ => self.pos += 1,
            }
        }
        Err(self.error(start, "unterminated string".into()))
    }

    /// Skips any JSON value (for keys other than `sequences`).
    fn skip_value(&mut self) -> Result<(), ModelError> {
        match self.peek() {
            Some(b'"') => self.string().map(|_| ()),
            Some(open @ (b'[' | b'{')) => {
                let close = if open == b'[' { b']' } else { b'}' };
                self.pos += 1;
                if self.peek() == Some(close) {
                    self.pos += 1;
                    return Ok(());
                }
                loop {
                    if open == b'{' {
                        self.string()?;
                        self.expect(b':', "`:`")?;
                    }
                    self.skip_value()?;
                    match self.peek() {
                        Some(b',') => self.pos += 1,
                        Some(b) if b == close => {
                            self.pos += 1;
                            return Ok(());
                        }
                        _ => {
                            return Err(self.error(
                                self.pos,
                                format!(
                                    "expected `,` or `{}`, found {}",
                                    close as char,
                                    self.found()
                                ),
                            ))
                        }
                    }
                }
            }
            Some(_) => {
                let start = self.pos;
                while let Some(b) = self.text.get(self.pos) {
                    if matches!(b, b',' | b']' | b'}' | b' ' | b'\n' | b'\r' | b'\t') {
                        break;
                    }
                    self.pos += 1;
                }
                let token = &self.text[start..self.pos];
                let literal = matches!(token, b"true" | b"false" | b"null");
                let number = !token.is_empty()
                    && token.iter().all(|b| {
                        b.is_ascii_digit() || matches!(b, b'-' | b'+' | b'.' | b'e' | b'E')
                    });
                if literal || number {
                    Ok(())
                } else {
                    Err(self.error(
                        start,
                        format!("`{}` is not JSON", String::from_utf8_lossy(token)),
                    ))
                }
            }
            None => Err(self.error(self.pos, "unexpected end of the file".into())),
        }
    }

    /// The common shape of a sequence, fast: symbols of 1–18 digits, each followed by
    /// blanks and a comma. Takes whole `symbol,` pairs and stops before the first symbol
    /// that is not one (the last of the sequence, a nested step, anything wrong), which
    /// the general path then reads with its checks and messages; what it takes, the
    /// general path would have taken alike. Returns how many symbols it pushed.
    #[inline(always)]
    fn symbol_run(&mut self, out: &mut Vec<usize>) -> usize {
        // One pass over the bytes, a state per byte: in a number (`digits` > 0, no blank
        // seen after it yet), after a number's blanks, after a comma's.
        let rest = &self.text[self.pos..];
        let mut taken = 0;
        let (mut v, mut digits, mut after_number) = (0u64, 0usize, false);
        // Where the symbol being read starts (what the general path gets back).
        let mut symbol_at = 0;
        for (i, &b) in rest.iter().enumerate() {
            match b {
                b'0'..=b'9' if !after_number && digits < 18 => {
                    if digits == 0 {
                        symbol_at = i;
                    }
                    v = v * 10 + u64::from(b - b'0');
                    digits += 1;
                }
                b',' if digits > 0 => {
                    out.push(usize::try_from(v).unwrap_or(usize::MAX));
                    taken += 1;
                    (v, digits, after_number) = (0, 0, false);
                }
                b' ' | b'\n' | b'\r' | b'\t' => after_number = digits > 0,
                _ => {
                    self.pos += if digits > 0 { symbol_at } else { i };
                    return taken;
                }
            }
        }
        self.pos += if digits > 0 { symbol_at } else { rest.len() };
        taken
    }

    /// One symbol: a whole number ≥ 0 (at most 18 digits: any larger value is out of
    /// range for every model anyway). The hot loop of the parser: a digit loop without
    /// overflow checks, whitespace skipped inline.
    #[inline(always)]
    fn symbol(&mut self, s: usize, t: usize) -> Result<usize, ModelError> {
        let text = self.text;
        let mut pos = self.pos;
        while let Some(b' ' | b'\n' | b'\r' | b'\t') = text.get(pos) {
            pos += 1;
        }
        let start = pos;
        let mut v: u64 = 0;
        while let Some(&b) = text.get(pos) {
            let d = b.wrapping_sub(b'0');
            if d > 9 || pos - start == 18 {
                break;
            }
            v = v * 10 + u64::from(d);
            pos += 1;
        }
        self.pos = pos;
        let whole = pos > start
            && !matches!(
                text.get(pos),
                Some(
                    b'.'
                    | b'e'
                    | b'E'
                    | b'0'..=b'9'
                    | b'a'..=b'z'
                    | b'A'..=b'Z'
                    | b'-'
                    | b'+'
                    | b'"',
                )
            );
        if !whole {
            self.pos = start;
            return Err(self.error(
                start,
                format!(
                    "sequences[{s}][{t}]: {} is not a symbol (a whole number ≥ 0 below 10^18)",
                    self.found()
                ),
            ));
        }
        // Out of range on a 32-bit target: the model's range check reports it.
        Ok(usize::try_from(v).unwrap_or(usize::MAX))
    }

    fn sequences(&mut self, dims: Option<usize>, out: &mut Observations) -> Result<(), ModelError> {
        if self.peek() != Some(b'[') {
            return Err(self.error(
                self.pos,
                format!(
                    "`sequences` must be an array of arrays, found {}",
                    self.found()
                ),
            ));
        }
        self.pos += 1;
        if self.peek() == Some(b']') {
            self.pos += 1;
            return Ok(());
        }
        for s in 0.. {
            if self.peek() != Some(b'[') {
                return Err(self.error(
                    self.pos,
                    format!("sequences[{s}] is not an array (found {})", self.found()),
                ));
            }
            self.pos += 1;
            if self.peek() == Some(b']') {
                self.pos += 1;
            } else {
                let mut t = 0;
                loop {
                    t += self.symbol_run(&mut out.symbols);
                    if self.peek() == Some(b'[') {
                        // A multi-dimensional step: one symbol per dimension.
                        let at = self.pos;
                        self.pos += 1;
                        let before = out.symbols.len();
                        if self.peek() == Some(b']') {
                            self.pos += 1;
                        } else {
                            loop {
                                let v = self.symbol(s, t)?;
                                out.symbols.push(v);
                                match self.peek() {
                                    Some(b',') => self.pos += 1,
                                    Some(b']') => {
                                        self.pos += 1;
                                        break;
                                    }
                                    _ => {
                                        return Err(self.error(
                                            self.pos,
                                            format!(
                                            "sequences[{s}][{t}]: expected `,` or `]`, found {}",
                                            self.found()
                                        ),
                                        ))
                                    }
                                }
                            }
                        }
                        let got = out.symbols.len() - before;
                        if let Some(d) = dims {
                            if got != d {
                                return Err(self.error(
                                    at,
                                    format!("sequences[{s}][{t}] has {got} symbols, the model has {d} dimensions"),
                                ));
                            }
                        }
                    } else {
                        let v = self.symbol(s, t)?;
                        out.symbols.push(v);
                    }
                    match self.peek() {
                        Some(b',') => self.pos += 1,
                        Some(b']') => {
                            self.pos += 1;
                            break;
                        }
                        _ => {
                            return Err(self.error(
                                self.pos,
                                format!(
                                    "sequences[{s}]: expected `,` or `]` after step {t}, found {}",
                                    self.found()
                                ),
                            ))
                        }
                    }
                    t += 1;
                }
            }
            out.ends.push(out.symbols.len());
            if let Some(sink) = &mut self.sink {
                if out.symbols.len() >= sink.chunk_symbols {
                    (sink.each)(sink.first, out)?;
                    sink.first += out.len();
                    out.symbols.clear();
                    out.ends.clear();
                }
            }
            match self.peek() {
                Some(b',') => self.pos += 1,
                Some(b']') => {
                    self.pos += 1;
                    return Ok(());
                }
                _ => {
                    return Err(self.error(
                        self.pos,
                        format!(
                            "`sequences`: expected `,` or `]` after sequence {s}, found {}",
                            self.found()
                        ),
                    ))
                }
            }
        }
        Ok(())
    }

    fn parse(&mut self, dims: Option<usize>) -> Result<Observations, ModelError> {
        let mut out = Observations::default();
        // Roughly one symbol per three bytes: one reservation instead of many regrowths
        // (streaming: a chunk's, and the sequence that completes it).
        out.symbols.reserve(match &self.sink {
            Some(sink) => (sink.chunk_symbols * 2).min(self.text.len() / 3),
            None => self.text.len() / 3,
        });
        let mut found = false;
        self.expect(b'{', "a JSON object `{\"sequences\": [...]}`")?;
        if self.peek() == Some(b'}') {
            self.pos += 1;
        } else {
            loop {
                let key_at = self.pos;
                let is_sequences = self.string()? == b"sequences";
                self.expect(b':', "`:`")?;
                if is_sequences {
                    if found {
                        return Err(self.error(key_at, "duplicate key `sequences`".into()));
                    }
                    found = true;
                    self.sequences(dims, &mut out)?;
                } else {
                    self.skip_value()?;
                }
                match self.peek() {
                    Some(b',') => self.pos += 1,
                    Some(b'}') => {
                        self.pos += 1;
                        break;
                    }
                    _ => {
                        return Err(self.error(
                            self.pos,
                            format!("expected `,` or `}}`, found {}", self.found()),
                        ))
                    }
                }
            }
        }
        if self.peek().is_some() {
            return Err(self.error(
                self.pos,
                format!("trailing characters after the object: {}", self.found()),
            ));
        }
        if !found {
            return Err(ModelError {
                origin: self.origin.to_string(),
                message: "missing key `sequences`".into(),
            });
        }
        Ok(out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ok(text: &str, dims: Option<usize>) -> Observations {
        parse(text.as_bytes(), "o.json", dims).unwrap()
    }

    fn err(text: &str, dims: Option<usize>) -> String {
        parse(text.as_bytes(), "o.json", dims)
            .unwrap_err()
            .to_string()
    }

    #[test]
    fn parses_flat_and_multi_dimensional_sequences() {
        let o = ok(
            r#" { "model": {"a": [1, 2.5e3, "x\"]"], "b": null}, "sequences" : [[0, 3,1], [], [2 ,2]] } "#,
            None,
        );
        assert_eq!(o.len(), 3);
        assert_eq!(o.sequence(0), [0, 3, 1]);
        assert!(o.sequence(1).is_empty());
        assert_eq!(o.sequence(2), [2, 2]);
        let o = ok("{\"sequences\":[[[0,1],[2,0]]]}", Some(2));
        assert_eq!(o.sequence(0), [0, 1, 2, 0]);
        assert_eq!(ok(r#"{"sequences":[]}"#, None).len(), 0);
    }

    #[test]
    fn agrees_with_serde_json_on_random_files() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        for _ in 0..50 {
            let seqs: Vec<Vec<u64>> = (0..rng.random_range(0..5))
                .map(|_| {
                    (0..rng.random_range(0..30))
                        .map(|_| rng.random_range(0..200))
                        .collect()
                })
                .collect();
            let text =
                serde_json::to_string_pretty(&serde_json::json!({ "sequences": seqs, "x": 1 }))
                    .unwrap();
            let o = ok(&text, None);
            let back: Vec<Vec<u64>> = o
                .iter()
                .map(|s| s.iter().map(|&v| v as u64).collect())
                .collect();
            assert_eq!(back, seqs);
        }
    }

    #[test]
    fn errors_name_line_column_and_element() {
        let e = err("{\"sequences\": [[0, 1],\n [2, -1]]}", None);
        assert!(
            e.contains("o.json: line 2, column 6: sequences[1][1]: `-1` is not a symbol"),
            "{e}"
        );
        assert!(err(r#"{"sequences":[[0,1.5]]}"#, None)
            .contains("sequences[0][1]: `1.5` is not a symbol"));
        assert!(err(r#"{"sequences":[[0,"a"]]}"#, None).contains("is not a symbol"));
        assert!(err(r#"{"sequences":[[0,true]]}"#, None).contains("is not a symbol"));
        assert!(
            err(r#"{"sequences":[[0,99999999999999999999999]]}"#, None).contains("is not a symbol")
        );
        assert!(err(r#"{"seqs":[[0]]}"#, None).contains("missing key `sequences`"));
        assert!(err(r#"{"sequences":[0]}"#, None).contains("sequences[0] is not an array"));
        assert!(err(r#"{"sequences":3}"#, None).contains("must be an array of arrays"));
        assert!(err(r#"{"sequences":[[0,1]"#, None).contains("the end of the file"));
        assert!(err(r#"{"sequences":[[0 1]]}"#, None).contains("expected `,` or `]`"));
        assert!(
            err(r#"{"sequences":[[[0,1]]]}"#, Some(3)).contains("has 2 symbols, the model has 3")
        );
        assert!(err(r#"{"sequences":[[0]]} x"#, None).contains("trailing"));
        assert!(err(r#"{"sequences":[[0]],"sequences":[]}"#, None).contains("duplicate"));
        assert!(err(r#"{"a": nope, "sequences":[[0]]}"#, None).contains("`nope` is not JSON"));
        assert!(err("", None).contains("expected a JSON object"));
    }

    #[test]
    fn the_fast_path_takes_what_the_general_path_takes_and_names_the_same_element() {
        // Mid-sequence (where the fast path runs) and at a sequence's end (where it stops).
        let cases = [
            ("[[1 ,2 , 3]]", vec![vec![1, 2, 3]]),
            ("[[1,\n 2,\t3\r\n]]", vec![vec![1, 2, 3]]),
            (
                "[[123456789012345678, 7]]",
                vec![vec![123456789012345678, 7]],
            ),
            ("[[5], [6, 7], []]", vec![vec![5], vec![6, 7], vec![]]),
        ];
        for (seqs, want) in cases {
            let o = ok(&format!("{{\"sequences\": {seqs}}}"), None);
            let got: Vec<Vec<usize>> = o.iter().map(<[usize]>::to_vec).collect();
            assert_eq!(got, want, "{seqs}");
        }
        for (seqs, element) in [
            ("[[1, 2, -3, 4]]", "sequences[0][2]: `-3`"),
            ("[[1, 2x, 3]]", "sequences[0][1]: `2x`"),
            ("[[1, 1234567890123456789, 3]]", "sequences[0][1]"),
            ("[[1, 2.5, 3]]", "sequences[0][1]: `2.5`"),
            ("[[0], [1, 2, \"3\", 4]]", "sequences[1][2]"),
        ] {
            let e = err(&format!("{{\"sequences\": {seqs}}}"), None);
            assert!(
                e.contains(element) && e.contains("is not a symbol"),
                "{seqs}: {e}"
            );
        }
        assert!(err(r#"{"sequences":[[1,,2]]}"#, None).contains("sequences[0][1]"));
        assert!(err(r#"{"sequences":[[1 2, 3]]}"#, None).contains("expected `,` or `]`"));
    }

    fn stream_text(
        text: &str,
        chunk: usize,
    ) -> (Result<usize, ModelError>, Vec<(usize, Observations)>) {
        let path = std::env::temp_dir().join(format!(
            "obs-stream-{}-{chunk}-{}.json",
            std::process::id(),
            text.len()
        ));
        std::fs::write(&path, text).unwrap();
        let mut chunks = Vec::new();
        let mut each = |first: usize, o: &Observations| {
            chunks.push((first, o.clone()));
            Ok(())
        };
        let n = stream(&path, None, chunk, &mut each);
        let _ = std::fs::remove_file(&path);
        (n, chunks)
    }

    #[test]
    fn streaming_hands_over_every_sequence_once_in_order_in_chunks() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(4);
        for round in 0..30 {
            let seqs: Vec<Vec<u64>> = (0..rng.random_range(0..12))
                .map(|_| {
                    (0..rng.random_range(0..40))
                        .map(|_| rng.random_range(0..300))
                        .collect()
                })
                .collect();
            let text = serde_json::to_string(&serde_json::json!({ "sequences": seqs })).unwrap();
            let whole = ok(&text, None);
            for chunk in [1, 7, 50, 1 << 20] {
                let (n, chunks) = stream_text(&text, chunk);
                assert_eq!(n.unwrap(), seqs.len(), "round {round}, chunk {chunk}");
                let mut next = 0;
                let mut back = Vec::new();
                for (k, (first, o)) in chunks.iter().enumerate() {
                    assert_eq!(*first, next, "chunks in order, none lost");
                    assert!(!o.is_empty());
                    // A chunk is handed over once it holds `chunk` symbols: every one but
                    // the last holds that many, and would not without its last sequence.
                    if k + 1 < chunks.len() {
                        let before_last = o.sequence(o.len() - 1).len();
                        assert!(o.symbols.len() >= chunk);
                        assert!(o.symbols.len() - before_last < chunk);
                    }
                    next += o.len();
                    back.extend(o.iter().map(<[usize]>::to_vec));
                }
                let want: Vec<Vec<usize>> = whole.iter().map(<[usize]>::to_vec).collect();
                assert_eq!(back, want, "round {round}, chunk {chunk}");
            }
        }
    }

    #[test]
    fn streaming_errors_name_the_whole_files_element_and_what_came_before_was_handed_over() {
        let text = "{\"sequences\": [[0, 1], [2, 3], [4, 5],\n [6, -7]]}";
        let (n, chunks) = stream_text(text, 2);
        let e = n.unwrap_err().to_string();
        assert!(
            e.contains("line 2") && e.contains("sequences[3][1]: `-7`"),
            "{e}"
        );
        assert_eq!(chunks.len(), 3);
        assert_eq!(chunks[2].0, 2);
        // A sink's own error stops the stream and comes back as it is.
        let path = std::env::temp_dir().join(format!("obs-sink-{}.json", std::process::id()));
        std::fs::write(&path, "{\"sequences\": [[0], [1], [2]]}").unwrap();
        let mut each = |first: usize, _: &Observations| {
            if first == 1 {
                Err(ModelError {
                    origin: "sink".into(),
                    message: "sequence 1 refused".into(),
                })
            } else {
                Ok(())
            }
        };
        let e = stream(&path, None, 1, &mut each).unwrap_err();
        assert_eq!(e.message, "sequence 1 refused");
        let _ = std::fs::remove_file(&path);
        let missing = stream(
            std::path::Path::new("/no/such.json"),
            None,
            1,
            &mut |_, _| Ok(()),
        );
        assert!(missing.unwrap_err().to_string().contains("cannot read"));
    }
}
