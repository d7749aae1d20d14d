//! HdrHistogram interval logs (V2 deflate, values in ns, read back ×1000 as µs by tools):
//! one writer for the latency benchmark's per-block logs and the demo's per-second logs.

use hdrhistogram::serialization::interval_log::{IntervalLogWriterBuilder, Tag};
use hdrhistogram::serialization::V2DeflateSerializer;
use hdrhistogram::Histogram;
use std::path::Path;
use std::time::Duration;

/// Writes `path`: a comment line, then one interval per `(start s, length s, histogram)`,
/// every interval tagged `tag`.
pub fn write_interval_log<'a>(
    path: &Path,
    comment: &str,
    tag: &str,
    intervals: impl IntoIterator<Item = (f64, f64, &'a Histogram<u64>)>,
) -> Result<(), String> {
    let mut buf = Vec::new();
    {
        let mut ser = V2DeflateSerializer::new();
        let mut w = IntervalLogWriterBuilder::new()
            .add_comment(comment)
            .with_base_time(std::time::SystemTime::UNIX_EPOCH)
            .with_max_value_divisor(1000.0)
            .begin_log_with(&mut buf, &mut ser)
            .map_err(|e| e.to_string())?;
        for (start, length, h) in intervals {
            w.write_histogram(
                h,
                Duration::from_secs_f64(start),
                Duration::from_secs_f64(length),
                Tag::new(tag),
            )
            .map_err(|e| format!("{e:?}"))?;
        }
    }
    std::fs::write(path, buf).map_err(|e| format!("cannot write {}: {e}", path.display()))
}
