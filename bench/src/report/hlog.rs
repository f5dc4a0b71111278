//! The V2 interval log (`latency.hlog`) that HdrHistogram's tools read
//! (`HistogramLogProcessor`, Python `hdrh`): one interval per second of the run that
//! holds samples, one deflate-compressed histogram per latency name (tag), values in ns.
//!
//! The intervals come from [`crate::analysis::latency::Intervals`], where every sample
//! already sits in exactly one interval by its own timestamp; this writer only encodes
//! them, reusing one histogram per tag (reset between intervals), so its cost is
//! O(samples + intervals).

use hdrhistogram::serialization::interval_log::{IntervalLogWriterBuilder, Tag};
use hdrhistogram::serialization::V2DeflateSerializer;
use hdrhistogram::Histogram;

use crate::analysis::latency::{new_hist, Intervals, INTERVAL_NS, LATENCY_NAMES};

/// The interval log of `intervals`; `created_unix_s` is the log's start and base time.
pub fn hlog_bytes(intervals: &Intervals, created_unix_s: u64) -> Result<Vec<u8>, String> {
    let created = std::time::UNIX_EPOCH + std::time::Duration::from_secs(created_unix_s);
    let mut buf = Vec::new();
    let mut ser = V2DeflateSerializer::new();
    let mut w = IntervalLogWriterBuilder::new()
        .add_comment("DP run latencies; values in ns; one interval per second, one tag per latency")
        .with_start_time(created)
        .with_base_time(created)
        .begin_log_with(&mut buf, &mut ser)
        .map_err(|e| e.to_string())?;
    let mut hists: Vec<Histogram<u64>> = LATENCY_NAMES.iter().map(|_| new_hist()).collect();
    let span = std::time::Duration::from_nanos(INTERVAL_NS);
    for (start, samples) in intervals.iter() {
        for h in &mut hists {
            h.reset();
        }
        for (tag, v) in samples {
            if let Some(h) = hists.get_mut(tag) {
                h.saturating_record(v);
            }
        }
        let start = std::time::Duration::from_nanos(start);
        for (name, h) in LATENCY_NAMES.iter().zip(&hists) {
            w.write_histogram(h, start, span, Tag::new(name))
                .map_err(|e| format!("{e}"))?;
        }
    }
    drop(w);
    Ok(buf)
}
