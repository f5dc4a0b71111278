//! Fuzzing the run-log reader with proptest: arbitrary bytes, valid logs cut anywhere,
//! and valid logs with bits flipped must each give a log or a [`RunLogError`], never a
//! panic, and in bounded time (the reader never trusts a length prefix for memory).
//!
//! The case count is proptest's `PROPTEST_CASES` (default here: 512 per property), so
//! CI can run a short budget and a long soak can run many:
//! `PROPTEST_CASES=20000 cargo test -p bench --lib recorder::fuzz`.

use std::time::{Duration, Instant};

use proptest::prelude::*;
use proptest::test_runner::Config;

use super::reader::read_log_from;
use super::schema::{Header, LogTopic, Record, FORMAT_VERSION, MAGIC};
use super::writer::LogWriter;
use shared::describe::{Role, RunDescription};
use shared::{CommandSample, StateSample, TickSample, TimingSample};

/// Longest a single read may take on any input of these sizes.
const BUDGET: Duration = Duration::from_secs(2);

fn config() -> Config {
    let cases = std::env::var("PROPTEST_CASES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(512);
    Config {
        cases,
        failure_persistence: None,
        ..Config::default()
    }
}

/// A valid log of `n` records of every kind, closed or not.
fn valid_log(n: u64, closed: bool) -> Vec<u8> {
    let mut h = Header::new("fuzz");
    h.scenario_toml = "[scenario]\nname = \"fuzz\"\n".into();
    h.config = r#"{"vessel_toml":"x"}"#.into();
    let mut w = LogWriter::new(Vec::new(), "<fuzz>", &h).expect("header encodes");
    let desc = RunDescription::new(Role::Controller, "fuzz");
    let json = serde_json::to_string(&desc).expect("description encodes");
    for k in 0..n {
        let recs = [
            Record::State(StateSample {
                seq: k,
                x: k as f64,
                ..Default::default()
            }),
            Record::Command(CommandSample {
                seq: k,
                ..Default::default()
            }),
            Record::Timing(TimingSample {
                seq: k,
                ..Default::default()
            }),
            Record::Tick(TickSample {
                seq: k,
                ..Default::default()
            }),
        ];
        for r in &recs {
            w.write(r).expect("record encodes");
        }
        if k % 5 == 0 {
            w.write(&Record::SeqGap {
                topic: LogTopic::State,
                from: k,
                to: k + 2,
            })
            .expect("gap encodes");
            w.write(&Record::Description { json: json.clone() })
                .expect("description encodes");
        }
    }
    if closed {
        w.finish().expect("trailer").1
    } else {
        w.abandon().expect("flush")
    }
}

/// Frames in [`valid_log`]`(n, true)`, the trailer included.
fn valid_log_frames(n: u64) -> u64 {
    4 * n + 2 * n.div_ceil(5) + 1
}

/// Reads `bytes` and checks the outcome is bounded: no panic (proptest reports one),
/// within [`BUDGET`], and no more records than the bytes can hold.
fn read_bounded(bytes: &[u8]) -> Result<(), TestCaseError> {
    let t = Instant::now();
    let got = read_log_from(bytes, "<fuzz>");
    let took = t.elapsed();
    prop_assert!(took < BUDGET, "read took {took:?} on {} bytes", bytes.len());
    if let Ok(log) = got {
        // Every record costs at least its 12-byte frame and one byte.
        prop_assert!(log.records <= bytes.len() as u64 / 13);
    }
    Ok(())
}

proptest! {
    #![proptest_config(config())]

    /// Catches panics and unbounded work on input that is not a log at all.
    #[test]
    fn arbitrary_bytes_never_panic(bytes in proptest::collection::vec(any::<u8>(), 0..4096)) {
        read_bounded(&bytes)?;
    }

    /// Catches panics on bytes behind a valid preamble (magic and a readable version),
    /// where the header and record decoders see the garbage.
    #[test]
    fn garbage_after_a_valid_preamble_never_panics(
        version in FORMAT_VERSION..=FORMAT_VERSION,
        tail in proptest::collection::vec(any::<u8>(), 0..4096),
    ) {
        let mut bytes = MAGIC.to_vec();
        bytes.extend_from_slice(&version.to_le_bytes());
        bytes.extend_from_slice(&tail);
        read_bounded(&bytes)?;
    }

    /// Catches a valid log cut anywhere failing or losing records before the cut.
    #[test]
    fn a_valid_log_cut_anywhere_reads_up_to_the_cut(n in 0u64..40, closed: bool, cut in any::<prop::sample::Index>()) {
        let full = valid_log(n, closed);
        let at = cut.index(full.len() + 1);
        let bytes = &full[..at];
        read_bounded(bytes)?;
        let header_end = 15 + u32::from_le_bytes([full[7], full[8], full[9], full[10]]) as usize;
        if at >= header_end {
            let log = read_log_from(bytes, "<fuzz>");
            prop_assert!(log.is_ok(), "a cut log must read: {:?}", log.err());
            let log = log.expect("checked");
            prop_assert!(at == full.len() && closed || log.truncated);
            prop_assert_eq!(log.bad_records, 0, "a cut is not a bad record");
        }
    }

    /// Catches one changed byte after the header costing more than one record, or
    /// going unnoticed: exactly one bad record, every other record read (the trailer
    /// counts as a record here; without it the log reads as not closed).
    #[test]
    fn one_changed_byte_is_exactly_one_bad_record(
        n in 1u64..30,
        at in any::<prop::sample::Index>(),
        xor in 1u8..=255,
    ) {
        let mut bytes = valid_log(n, true);
        let frames = valid_log_frames(n);
        let header_end = 15 + u32::from_le_bytes([bytes[7], bytes[8], bytes[9], bytes[10]]) as usize;
        let i = header_end + at.index(bytes.len() - header_end);
        bytes[i] ^= xor;
        let log = read_log_from(&bytes[..], "<fuzz>");
        prop_assert!(log.is_ok(), "{:?}", log.err());
        let log = log.expect("checked");
        prop_assert_eq!(log.bad_records, 1);
        prop_assert_eq!(log.records + u64::from(log.end.is_some()), frames - 1);
    }

    /// Catches panics and unbounded work on a valid log with bits flipped (lengths,
    /// variant tags, varints, JSON inside descriptions).
    #[test]
    fn a_valid_log_with_flipped_bits_never_panics(
        n in 1u64..30,
        flips in proptest::collection::vec((any::<prop::sample::Index>(), 0u8..8), 1..8),
    ) {
        let mut bytes = valid_log(n, true);
        let len = bytes.len();
        for (i, bit) in flips {
            bytes[i.index(len)] ^= 1 << bit;
        }
        read_bounded(&bytes)?;
    }
}
