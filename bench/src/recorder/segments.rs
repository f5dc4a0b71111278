//! Log segments: a restarted logger (`bench run --restart-on-crash`) writes a new file
//! next to the first — `run.dplog`, then `run.1.dplog`, `run.2.dplog`, … — and the
//! report reads them as one log.
//!
//! [`join`] appends the segments' records in order and writes the ticks no segment
//! holds (between the last seq of one segment and the first of the next, per topic) as
//! `SeqGap`s, so the report counts them as samples the logger lost and their periods as
//! unknown, never as misses. The joined log is truncated iff its last segment is; its
//! header is the first segment's.

use std::path::{Path, PathBuf};

use super::reader::{read_log, RunLog};
use super::schema::{LogTopic, RunLogError};

/// The path of segment `n` of `base`: `base` itself for 0, `run.1.dplog` for 1, …
pub fn segment_path(base: &Path, n: u32) -> PathBuf {
    if n == 0 {
        return base.to_path_buf();
    }
    let stem = base.file_stem().and_then(|s| s.to_str()).unwrap_or("run");
    let name = match base.extension().and_then(|s| s.to_str()) {
        Some(ext) => format!("{stem}.{n}.{ext}"),
        None => format!("{stem}.{n}"),
    };
    base.with_file_name(name)
}

/// The segments of `base` that exist: `base`, then `base.1`, … up to the first missing.
pub fn segment_paths(base: &Path) -> Vec<PathBuf> {
    let mut v = vec![base.to_path_buf()];
    for n in 1.. {
        let p = segment_path(base, n);
        if !p.exists() {
            break;
        }
        v.push(p);
    }
    v
}

/// What joining found.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct JoinInfo {
    /// Segments joined (1 for a single log).
    pub segments: usize,
    /// Ticks between segments that no segment holds.
    pub gap_ticks: u64,
    /// Later segments that could not be read at all (a restarted logger that could not
    /// write even its header, e.g. on a full disk): left out, each with its error.
    pub unreadable: usize,
}

fn max_min(log: &RunLog, topic: LogTopic) -> (Option<u64>, Option<u64>) {
    let seqs: Box<dyn Iterator<Item = u64>> = match topic {
        LogTopic::State => Box::new(log.states.iter().map(|s| s.seq)),
        LogTopic::Command => Box::new(log.commands.iter().map(|s| s.seq)),
        LogTopic::Timing => Box::new(log.timings.iter().map(|s| s.seq)),
        LogTopic::Tick => Box::new(log.ticks.iter().map(|s| s.seq)),
    };
    seqs.fold((None, None), |(mx, mn), s| {
        (
            Some(mx.map_or(s, |m: u64| m.max(s))),
            Some(mn.map_or(s, |m: u64| m.min(s))),
        )
    })
}

/// Joins segments in order (see the module doc).
pub fn join(segments: Vec<RunLog>) -> (RunLog, JoinInfo) {
    let mut info = JoinInfo {
        segments: segments.len(),
        ..JoinInfo::default()
    };
    let mut it = segments.into_iter();
    let Some(mut log) = it.next() else {
        return (RunLog::default(), info);
    };
    for next in it {
        for topic in LogTopic::ALL {
            let (last, _) = max_min(&log, topic);
            let (_, first) = max_min(&next, topic);
            if let (Some(a), Some(b)) = (last, first) {
                if b > a + 1 {
                    log.gaps.push((topic, a + 1, b - 1));
                    if topic == LogTopic::Tick {
                        info.gap_ticks += b - 1 - a;
                    }
                }
            }
        }
        log.states.extend(next.states);
        log.commands.extend(next.commands);
        log.timings.extend(next.timings);
        log.ticks.extend(next.ticks);
        log.gaps.extend(next.gaps);
        log.dropped.extend(next.dropped);
        log.descriptions.extend(next.descriptions);
        log.bad_descriptions += next.bad_descriptions;
        log.bad_records += next.bad_records;
        log.first_bad_offset = log.first_bad_offset.or(next.first_bad_offset);
        log.records += next.records;
        log.end = next.end;
        log.truncated = next.truncated;
    }
    (log, info)
}

/// Reads `base` and every later segment of it, joined.
///
/// The first segment must be readable; a later one that is not (no header: a restarted
/// logger that could not write, e.g. on a full disk) is left out and counted in
/// [`JoinInfo::unreadable`], and the joined log is then truncated (its end is unknown).
pub fn read_segments(base: &Path) -> Result<(RunLog, JoinInfo), RunLogError> {
    let paths = segment_paths(base);
    let mut logs = Vec::with_capacity(paths.len());
    let mut unreadable = 0;
    for (i, p) in paths.iter().enumerate() {
        match read_log(p) {
            Ok(l) => logs.push(l),
            Err(e) if i == 0 => return Err(e),
            Err(_) => unreadable += 1,
        }
    }
    let (mut log, mut info) = join(logs);
    info.unreadable = unreadable;
    if unreadable > 0 {
        log.truncated = true;
    }
    Ok((log, info))
}

#[cfg(test)]
mod tests {
    use super::*;
    use shared::TickSample;

    fn seg(seqs: std::ops::Range<u64>, truncated: bool) -> RunLog {
        let mut l = RunLog {
            truncated,
            ..RunLog::default()
        };
        for s in seqs {
            l.ticks.push(TickSample {
                seq: s,
                ..Default::default()
            });
        }
        l
    }

    /// Catches a join that loses a segment's records, does not count the ticks between
    /// segments as a gap, or calls the joined log truncated for the killed first segment.
    #[test]
    fn segments_join_with_the_gap_between_them_counted() {
        let (log, info) = join(vec![seg(0..100, true), seg(130..200, false)]);
        assert_eq!(log.ticks.len(), 170);
        assert_eq!(info.segments, 2);
        assert_eq!(info.gap_ticks, 30);
        assert_eq!(log.gaps, vec![(LogTopic::Tick, 100, 129)]);
        assert!(!log.truncated);
    }

    /// Catches a report refused because a restarted logger left an empty segment (a full
    /// disk: it could not write its header): the readable segments are joined, the
    /// empty one counted, the log truncated; an unreadable first segment is still an
    /// error.
    #[test]
    fn an_empty_later_segment_is_left_out_and_counted() {
        let dir = std::env::temp_dir().join(format!("dp-seg-empty-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        let base = dir.join("run.dplog");
        let mut w =
            crate::recorder::LogWriter::create(&base, &crate::recorder::Header::new("x")).unwrap();
        w.write(&crate::recorder::Record::Tick(TickSample::default()))
            .unwrap();
        w.finish().unwrap();
        std::fs::write(segment_path(&base, 1), b"").unwrap();
        let (log, info) = read_segments(&base).unwrap();
        assert_eq!((info.segments, info.unreadable), (1, 1));
        assert_eq!(log.ticks.len(), 1);
        assert!(log.truncated);
        std::fs::write(&base, b"").unwrap();
        assert!(read_segments(&base).is_err());
        let _ = std::fs::remove_dir_all(&dir);
    }

    /// Catches segment names that a restarted logger and the report would disagree on.
    #[test]
    fn segment_paths_follow_the_numbering() {
        let b = Path::new("/x/run.dplog");
        assert_eq!(segment_path(b, 0), b);
        assert_eq!(segment_path(b, 2), Path::new("/x/run.2.dplog"));
    }
}
