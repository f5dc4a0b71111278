//! The reading side of the run log: record by record ([`LogReader`]) or whole
//! ([`read_log`] → [`RunLog`]).
//!
//! A wrong magic, a version this build does not read, or a header that is cut short,
//! fails its CRC or does not decode is refused. Every record is checked against its
//! CRC-32 before it is decoded, so a changed byte is never a silently changed value: a
//! record that fails its check (or, checked, does not decode) is a **bad record**,
//! counted ([`LogReader::bad_records`]) and skipped, and the reader resynchronises at the
//! next record sync marker whose frame passes its check. One damaged stretch of bytes is
//! one bad record (the reader cannot know how many records the stretch held; a single
//! changed byte damages exactly one).
//!
//! A log whose writer was killed is read up to its last complete record and reported as
//! truncated (a missing `End` trailer also counts as truncated); a cut last record is a
//! truncation, not a bad record. Memory is bounded by the bytes actually present: a
//! length prefix is never trusted for an allocation beyond [`MAX_RECORD_LEN`].

use std::fs::File;
use std::io::{BufReader, Read};
use std::path::Path;

use shared::describe::RunDescription;
use shared::{CommandSample, StateSample, TickSample, TimingSample};

use super::schema::{
    EndSummary, Header, LogTopic, Record, RunLogError, FRAME_OVERHEAD, MAGIC, MAX_HEADER_LEN,
    MAX_RECORD_LEN, READABLE_VERSIONS, RECORD_SYNC,
};
use super::writer::{crc_of, io_err};

/// Bytes read from the file at a time.
const CHUNK: usize = 64 * 1024;

/// Reads a run log record by record.
///
/// Iteration ends at the `End` trailer, at the end of the file, or at a record cut short
/// (then [`LogReader::truncated`] is true). Bad records are skipped and counted
/// ([`LogReader::bad_records`]).
pub struct LogReader<R: Read> {
    inner: R,
    path: String,
    header: Header,
    version: u16,
    /// Bytes read and not yet consumed start at `buf[pos]`, file offset `base + pos`.
    buf: Vec<u8>,
    pos: usize,
    base: u64,
    eof: bool,
    end: Option<EndSummary>,
    truncated: bool,
    done: bool,
    bad: u64,
    first_bad_offset: Option<u64>,
}

impl LogReader<BufReader<File>> {
    /// Opens `path` and reads its header.
    pub fn open(path: &Path) -> Result<Self, RunLogError> {
        let name = path.display().to_string();
        let f = File::open(path).map_err(io_err(&name))?;
        Self::new(BufReader::new(f), &name)
    }
}

/// Reads as many bytes as are there, up to `buf.len()`; returns the count.
fn read_full<R: Read>(r: &mut R, buf: &mut [u8]) -> std::io::Result<usize> {
    let mut n = 0;
    while n < buf.len() {
        match r.read(&mut buf[n..]) {
            Ok(0) => break,
            Ok(k) => n += k,
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
            Err(e) => return Err(e),
        }
    }
    Ok(n)
}

/// Reads up to `len` bytes into `buf` (cleared first), growing it only as bytes arrive.
fn read_exact_or_less<R: Read>(r: &mut R, len: u32, buf: &mut Vec<u8>) -> std::io::Result<usize> {
    buf.clear();
    r.by_ref().take(u64::from(len)).read_to_end(buf)
}

/// A little-endian u32 at `b[at..at + 4]` (the caller checked the length).
fn u32_at(b: &[u8], at: usize) -> u32 {
    u32::from_le_bytes([b[at], b[at + 1], b[at + 2], b[at + 3]])
}

/// What the bytes at a position hold.
enum Frame {
    /// A frame that passed its check: its body is `buf[start..start + len]`, `total`
    /// bytes in all.
    Good { len: usize, total: usize },
    /// Not a frame that passes its check.
    Bad,
    /// The file ends before the frame does (or before its length is known).
    Short,
}

impl<R: Read> LogReader<R> {
    /// Reads and checks the magic, version and header from `r`; `name` labels errors.
    pub fn new(mut r: R, name: &str) -> Result<Self, RunLogError> {
        let bad_header = |detail: String| RunLogError::BadHeader {
            path: name.to_string(),
            detail,
        };
        let mut pre = [0u8; 11];
        let n = read_full(&mut r, &mut pre).map_err(io_err(name))?;
        if n < MAGIC.len() || &pre[..5] != MAGIC {
            return Err(RunLogError::BadMagic {
                path: name.to_string(),
                found: pre[..n.min(5)].escape_ascii().to_string(),
            });
        }
        if n < 7 {
            return Err(bad_header(format!("file ends after {n} bytes")));
        }
        let version = u16::from_le_bytes([pre[5], pre[6]]);
        if !READABLE_VERSIONS.contains(&version) {
            return Err(RunLogError::BadVersion {
                path: name.to_string(),
                found: version,
            });
        }
        if n < 11 {
            return Err(bad_header(format!("file ends after {n} bytes")));
        }
        let len = u32_at(&pre, 7);
        if len > MAX_HEADER_LEN {
            return Err(bad_header(format!(
                "header length {len} bytes is implausible"
            )));
        }
        let mut body = Vec::new();
        let got =
            read_exact_or_less(&mut r, len.saturating_add(4), &mut body).map_err(io_err(name))?;
        if got < len as usize + 4 {
            return Err(bad_header(format!(
                "cut short: {got} of {} header bytes",
                len as usize + 4
            )));
        }
        let (body, crc) = body.split_at(len as usize);
        if crc_of(&pre[7..11], body) != u32_at(crc, 0) {
            return Err(bad_header(
                "the header fails its CRC-32 check (a changed byte)".to_string(),
            ));
        }
        let header: Header = postcard::from_bytes(body).map_err(|e| bad_header(e.to_string()))?;
        Ok(Self {
            inner: r,
            path: name.to_string(),
            header,
            version,
            buf: Vec::new(),
            pos: 0,
            base: 11 + u64::from(len) + 4,
            eof: false,
            end: None,
            truncated: false,
            done: false,
            bad: 0,
            first_bad_offset: None,
        })
    }

    /// The header as written (descriptions not folded in: see [`read_log`]).
    pub fn header(&self) -> &Header {
        &self.header
    }

    /// The file's format version.
    pub fn version(&self) -> u16 {
        self.version
    }

    /// The trailer's counts, once reached.
    pub fn end(&self) -> Option<EndSummary> {
        self.end
    }

    /// True once iteration stopped at a record cut short, or at the end of the file
    /// without an `End` trailer (the writer did not close the log).
    pub fn truncated(&self) -> bool {
        self.truncated
    }

    /// Bad records skipped so far: stretches of bytes that held no record passing its
    /// CRC-32 check, or a checked record that did not decode (module doc).
    pub fn bad_records(&self) -> u64 {
        self.bad
    }

    /// The file offset of the first bad record, if any.
    pub fn first_bad_offset(&self) -> Option<u64> {
        self.first_bad_offset
    }

    /// Bytes buffered from `pos`.
    fn avail(&self) -> usize {
        self.buf.len() - self.pos
    }

    /// Buffers at least `n` bytes from `pos` (fewer only at the end of the file) and
    /// returns how many are buffered.
    fn fill(&mut self, n: usize) -> Result<usize, RunLogError> {
        if self.avail() >= n || self.eof {
            return Ok(self.avail());
        }
        if self.pos > 0 {
            self.buf.drain(..self.pos);
            self.base += self.pos as u64;
            self.pos = 0;
        }
        while self.buf.len() < n && !self.eof {
            let want = (n - self.buf.len()).max(CHUNK) as u64;
            let got = self
                .inner
                .by_ref()
                .take(want)
                .read_to_end(&mut self.buf)
                .map_err(io_err(&self.path))?;
            if got == 0 {
                self.eof = true;
            }
        }
        Ok(self.avail())
    }

    /// Consumes `n` buffered bytes.
    fn consume(&mut self, n: usize) {
        self.pos = (self.pos + n).min(self.buf.len());
    }

    /// Checks the frame at `pos`.
    fn frame(&mut self) -> Result<Frame, RunLogError> {
        if self.fill(8)? < 8 {
            return Ok(Frame::Short);
        }
        let b = &self.buf[self.pos..];
        if b[..4] != RECORD_SYNC {
            return Ok(Frame::Bad);
        }
        let len = u32_at(b, 4);
        if len == 0 || len > MAX_RECORD_LEN {
            return Ok(Frame::Bad);
        }
        let len = len as usize;
        let total = len + FRAME_OVERHEAD;
        let have = self.fill(total)?;
        let b = &self.buf[self.pos..];
        if have < total {
            // The tail may still be one whole frame whose length field was damaged:
            // then it is a bad record, not a cut one.
            // (Its CRC covers the length as written: the tail's own length.)
            if have >= FRAME_OVERHEAD {
                let written = u32::try_from(have - FRAME_OVERHEAD).unwrap_or(u32::MAX);
                if crc_of(&written.to_le_bytes(), &b[8..have - 4]) == u32_at(b, have - 4) {
                    return Ok(Frame::Bad);
                }
            }
            return Ok(Frame::Short);
        }
        if crc_of(&b[4..8], &b[8..8 + len]) != u32_at(b, 8 + len) {
            return Ok(Frame::Bad);
        }
        Ok(Frame::Good { len, total })
    }

    /// Counts one bad record at the current position.
    fn note_bad(&mut self) {
        self.bad += 1;
        self.first_bad_offset
            .get_or_insert(self.base + self.pos as u64);
    }

    /// Skips ahead from a bad frame at `pos` to the next frame that passes its check;
    /// returns false if the file ends first (everything after `pos` consumed).
    fn resync(&mut self) -> Result<bool, RunLogError> {
        self.consume(1);
        loop {
            if self.fill(RECORD_SYNC.len())? < RECORD_SYNC.len() {
                self.consume(self.avail());
                return Ok(false);
            }
            let b = &self.buf[self.pos..];
            match b.windows(RECORD_SYNC.len()).position(|w| w == RECORD_SYNC) {
                Some(i) => {
                    self.consume(i);
                    match self.frame()? {
                        Frame::Good { .. } => return Ok(true),
                        Frame::Bad | Frame::Short => self.consume(1),
                    }
                }
                // Keep the last bytes: a marker may straddle the next read.
                None => self.consume(b.len() + 1 - RECORD_SYNC.len()),
            }
            if self.avail() < RECORD_SYNC.len() && self.eof {
                self.consume(self.avail());
                return Ok(false);
            }
        }
    }

    /// The next record; `None` at the end. The `End` trailer is returned like any record.
    /// Bad records are skipped and counted.
    pub fn next_record(&mut self) -> Result<Option<Record>, RunLogError> {
        while !self.done {
            let (len, total) = match self.frame()? {
                Frame::Good { len, total } => (len, total),
                Frame::Short if self.avail() == 0 => {
                    // The end of the file at a record boundary: without End, truncated.
                    self.done = true;
                    self.truncated = true;
                    return Ok(None);
                }
                Frame::Short => {
                    // A record cut short, unless a good record follows (then the length
                    // field was damaged: a bad record).
                    let at = self.base + self.pos as u64;
                    if self.resync()? {
                        self.bad += 1;
                        self.first_bad_offset.get_or_insert(at);
                        continue;
                    }
                    self.done = true;
                    self.truncated = true;
                    return Ok(None);
                }
                Frame::Bad => {
                    self.note_bad();
                    if !self.resync()? {
                        self.done = true;
                        self.truncated = true;
                        return Ok(None);
                    }
                    continue;
                }
            };
            let body = &self.buf[self.pos + 8..self.pos + 8 + len];
            let rec: Result<Record, _> = postcard::from_bytes(body);
            let Ok(rec) = rec else {
                // Checked but undecodable (a record kind this build does not know).
                self.note_bad();
                self.consume(total);
                continue;
            };
            self.consume(total);
            if let Record::End {
                records,
                dropped,
                seq_gaps,
            } = rec
            {
                self.end = Some(EndSummary {
                    records,
                    dropped,
                    seq_gaps,
                });
                self.done = true;
            }
            return Ok(Some(rec));
        }
        Ok(None)
    }
}

impl<R: Read> Iterator for LogReader<R> {
    type Item = Result<Record, RunLogError>;

    fn next(&mut self) -> Option<Self::Item> {
        self.next_record().transpose()
    }
}

/// A whole run log in memory, sorted by kind.
#[derive(Debug, Clone, Default)]
pub struct RunLog {
    /// The header, with the processes' run descriptions folded in
    /// ([`Header::apply_descriptions`]).
    pub header: Header,
    /// The file's format version.
    pub version: u16,
    /// State samples in file order.
    pub states: Vec<StateSample>,
    /// Command samples in file order.
    pub commands: Vec<CommandSample>,
    /// Timing samples in file order.
    pub timings: Vec<TimingSample>,
    /// Tick samples in file order.
    pub ticks: Vec<TickSample>,
    /// `SeqGap` records as (topic, from, to).
    pub gaps: Vec<(LogTopic, u64, u64)>,
    /// `Dropped` records as (topic, count).
    pub dropped: Vec<(LogTopic, u64)>,
    /// The processes' run descriptions in file order.
    pub descriptions: Vec<RunDescription>,
    /// Description records whose JSON did not decode (skipped).
    pub bad_descriptions: u64,
    /// Records read, `End` excluded.
    pub records: u64,
    /// The trailer, if the log was closed cleanly.
    pub end: Option<EndSummary>,
    /// The log was cut short or not closed.
    pub truncated: bool,
    /// Bad records skipped: failed their CRC-32 check or did not decode
    /// ([`LogReader::bad_records`]).
    pub bad_records: u64,
    /// The file offset of the first bad record (of the first segment that has one).
    pub first_bad_offset: Option<u64>,
}

impl RunLog {
    /// Samples lost: the trailer's count, or the sum over gap and drop records.
    pub fn lost(&self) -> u64 {
        // Gaps in the plant's topics (state, tick) are samples the logger lost. Gaps in
        // the controller's topics (command, timing) are usually states the controller
        // skipped because a newer one was pending: see [`RunLog::unanswered`].
        let plant = |t: &LogTopic| matches!(t, LogTopic::State | LogTopic::Tick);
        self.gaps
            .iter()
            .filter(|(t, _, _)| plant(t))
            .map(|&(_, f, t)| t.saturating_sub(f).saturating_add(1))
            .sum::<u64>()
            + self
                .dropped
                .iter()
                .filter(|(t, _)| plant(t))
                .map(|&(_, c)| c)
                .sum::<u64>()
    }

    /// Commands missing between the first and last command seen: states the controller
    /// did not answer (it skips a state when a newer one is already pending) or commands
    /// the logger lost.
    pub fn unanswered(&self) -> u64 {
        self.gaps
            .iter()
            .filter(|(t, _, _)| matches!(t, LogTopic::Command))
            .map(|&(_, f, t)| t.saturating_sub(f).saturating_add(1))
            .sum()
    }

    /// Adds one record to the log (the `End` trailer is not counted).
    pub fn push(&mut self, rec: Record) {
        match rec {
            Record::State(s) => self.states.push(s),
            Record::Command(c) => self.commands.push(c),
            Record::Timing(t) => self.timings.push(t),
            Record::Tick(t) => self.ticks.push(t),
            Record::SeqGap { topic, from, to } => self.gaps.push((topic, from, to)),
            Record::Dropped { topic, count } => self.dropped.push((topic, count)),
            Record::Description { json } => match serde_json::from_str(&json) {
                Ok(d) => self.descriptions.push(d),
                Err(_) => self.bad_descriptions += 1,
            },
            Record::End { .. } => return,
        }
        self.records += 1;
    }
}

/// Reads every record of a log from `r` (`name` labels errors) and folds the run
/// descriptions into the header.
pub fn read_log_from<R: Read>(r: R, name: &str) -> Result<RunLog, RunLogError> {
    let mut r = LogReader::new(r, name)?;
    let mut log = RunLog {
        header: r.header().clone(),
        version: r.version(),
        ..RunLog::default()
    };
    while let Some(rec) = r.next_record()? {
        log.push(rec);
    }
    log.end = r.end();
    log.truncated = r.truncated();
    log.bad_records = r.bad_records();
    log.first_bad_offset = r.first_bad_offset();
    let descriptions = std::mem::take(&mut log.descriptions);
    log.header.apply_descriptions(&descriptions);
    log.descriptions = descriptions;
    Ok(log)
}

/// Reads every record of `path` ([`read_log_from`]).
pub fn read_log(path: &Path) -> Result<RunLog, RunLogError> {
    let name = path.display().to_string();
    let f = File::open(path).map_err(io_err(&name))?;
    read_log_from(BufReader::new(f), &name)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::recorder::schema::{Knob, FORMAT_VERSION};
    use crate::recorder::writer::crc_of;
    use crate::recorder::writer::LogWriter;
    use shared::describe::{PacingDescription, Role};

    fn header() -> Header {
        let mut h = Header::new("t-runlog");
        h.controller = "arma".into();
        h.mode = "rate".into();
        h.period_ns = 1_000_000;
        h.deadline_ns = 500_000;
        h.steps_planned = 3;
        h.scenario_toml = "[scenario]\nname = \"x\"\n".into();
        h.realtime.fifo = Knob::refused("EPERM");
        h.realtime.pinned = Knob::applied("cpu 1");
        h.config = "{\"a\":1}".into();
        h
    }

    fn records() -> Vec<Record> {
        vec![
            Record::State(StateSample {
                seq: 0,
                x: 1.5,
                flags: 7,
                ..Default::default()
            }),
            Record::Command(CommandSample {
                seq: 0,
                rudder: -0.1,
                ..Default::default()
            }),
            Record::Timing(TimingSample {
                seq: 0,
                core_ns: 1234,
                ..Default::default()
            }),
            Record::Tick(TickSample {
                seq: 0,
                outcome: 1,
                ..Default::default()
            }),
            Record::SeqGap {
                topic: LogTopic::State,
                from: 1,
                to: 2,
            },
            Record::Dropped {
                topic: LogTopic::Tick,
                count: 4,
            },
        ]
    }

    pub(crate) fn write_log(recs: &[Record], finish: bool) -> Vec<u8> {
        let mut w = LogWriter::new(Vec::new(), "<mem>", &header()).unwrap();
        for r in recs {
            w.write(r).unwrap();
        }
        if finish {
            w.finish().unwrap().1
        } else {
            w.abandon().unwrap()
        }
    }

    fn read_all(bytes: &[u8]) -> Result<(Header, Vec<Record>, bool), RunLogError> {
        let mut r = LogReader::new(bytes, "<mem>")?;
        let mut v = Vec::new();
        while let Some(x) = r.next_record()? {
            v.push(x);
        }
        Ok((r.header().clone(), v, r.truncated()))
    }

    /// Catches a writer/reader mismatch: header, every record kind and the trailer's
    /// counts must come back as written, through memory and through a file.
    #[test]
    fn round_trip_keeps_header_records_and_trailer() {
        let recs = records();
        let bytes = write_log(&recs, true);
        assert_eq!(&bytes[..5], b"DPLOG");
        assert_eq!(u16::from_le_bytes([bytes[5], bytes[6]]), FORMAT_VERSION);
        let (h, got, truncated) = read_all(&bytes).unwrap();
        assert_eq!(h, header());
        assert!(!truncated);
        assert_eq!(&got[..recs.len()], &recs[..]);
        assert_eq!(
            got.last(),
            Some(&Record::End {
                records: 6,
                dropped: 6,
                seq_gaps: 1
            })
        );
        let dir = std::env::temp_dir().join(format!("runlog-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join("run.dplog");
        let mut w = LogWriter::create(&p, &header()).unwrap();
        for r in &recs {
            w.write(r).unwrap();
        }
        w.finish().unwrap();
        let log = read_log(&p).unwrap();
        assert_eq!((log.states.len(), log.ticks.len(), log.records), (1, 1, 6));
        assert_eq!(log.states[0].x, 1.5);
        assert_eq!(log.lost(), 6);
        assert_eq!(log.version, FORMAT_VERSION);
        assert!(!log.truncated && log.end.is_some());
        std::fs::remove_dir_all(&dir).ok();
    }

    /// Catches a reader that fails (or drops good records) on a log whose writer was
    /// killed: cut at a boundary, inside a record, inside a length prefix.
    #[test]
    fn a_truncated_last_record_is_tolerated() {
        let recs = records();
        let full = write_log(&recs, false);
        let (_, got, truncated) = read_all(&full).unwrap();
        assert_eq!(got, recs);
        assert!(truncated);
        for cut in [1, 3, 5] {
            let (_, got, truncated) = read_all(&full[..full.len() - cut]).unwrap();
            assert_eq!(got, recs[..recs.len() - 1], "cut {cut}");
            assert!(truncated);
        }
        let log = read_log_from(&full[..full.len() - 3], "<mem>").unwrap();
        assert!(log.truncated && log.end.is_none());
        assert_eq!(log.records, recs.len() as u64 - 1);
    }

    /// Catches a wrong file or an unknown version being misread instead of refused, and
    /// the version message not naming the version found and the version read.
    #[test]
    fn bad_magic_and_old_or_unknown_versions_are_refused_by_name() {
        let e = read_all(b"PK\x03\x04 not a log").unwrap_err();
        assert!(matches!(e, RunLogError::BadMagic { .. }), "{e}");
        assert!(e.to_string().contains("not a DP run log"), "{e}");
        assert!(matches!(
            read_all(b"").unwrap_err(),
            RunLogError::BadMagic { .. }
        ));
        for (v, words) in [
            (1u16, "an older build"),
            (3, "an older build"),
            (5, "an older build"),
            (9, "a newer build"),
        ] {
            let mut bytes = write_log(&records(), true);
            bytes[5..7].copy_from_slice(&v.to_le_bytes());
            let e = read_all(&bytes).unwrap_err();
            assert!(
                matches!(e, RunLogError::BadVersion { found, .. } if found == v),
                "{e}"
            );
            let msg = e.to_string();
            assert!(msg.contains(&format!("version {v};")), "{msg}");
            assert!(
                msg.contains("reads version 6 only") && msg.contains(words),
                "{msg}"
            );
        }
        let good = write_log(&records(), true);
        let e = read_all(&good[..14]).unwrap_err();
        assert!(matches!(e, RunLogError::BadHeader { .. }), "{e}");
    }

    /// Catches a log of an older, unchecked format (a committed version-2 log) being
    /// read instead of refused, and the refusal not naming both versions.
    #[test]
    fn a_version_2_log_is_refused_naming_both_versions() {
        let bytes = include_bytes!("testdata/v2.dplog");
        assert_eq!(u16::from_le_bytes([bytes[5], bytes[6]]), 2);
        let e = read_log_from(&bytes[..], "v2.dplog").unwrap_err();
        let msg = e.to_string();
        assert!(
            msg.starts_with("v2.dplog: run log format version 2; this build reads version 6"),
            "{msg}"
        );
    }

    /// Catches a changed header byte being read as a (different) header.
    #[test]
    fn a_changed_header_byte_is_refused() {
        let good = write_log(&records(), true);
        let mut bytes = good.clone();
        bytes[20] ^= 0x04;
        let e = read_all(&bytes).unwrap_err();
        assert!(matches!(e, RunLogError::BadHeader { .. }), "{e}");
        assert!(e.to_string().contains("CRC-32"), "{e}");
    }

    /// Where each frame of `bytes` (a log written by [`write_log`]) starts, and the end.
    fn frame_starts(bytes: &[u8]) -> Vec<usize> {
        let mut at = 11 + u32_at(bytes, 7) as usize + 4;
        let mut v = vec![at];
        while at < bytes.len() {
            at += u32_at(bytes, at + 4) as usize + FRAME_OVERHEAD;
            v.push(at);
        }
        v
    }

    /// Catches a damaged record costing more than itself (the reader stopping, or
    /// skipping good records after it) or being read with a changed value: every bit
    /// of every byte of one record (sync, length, body, CRC) is flipped in turn, and
    /// each time exactly that record is counted bad and every other record, the
    /// trailer included, reads as written.
    #[test]
    fn one_flipped_bit_in_a_record_is_one_bad_record_and_the_rest_read() {
        let recs = records();
        let good = write_log(&recs, true);
        let starts = frame_starts(&good);
        let victim = 2; // the Timing record
        for at in starts[victim]..starts[victim + 1] {
            for bit in 0..8 {
                let mut bytes = good.clone();
                bytes[at] ^= 1 << bit;
                let mut r = LogReader::new(&bytes[..], "<mem>").unwrap();
                let mut got = Vec::new();
                while let Some(x) = r.next_record().unwrap() {
                    got.push(x);
                }
                let mut want = recs.clone();
                want.remove(victim);
                assert_eq!(&got[..want.len()], &want[..], "byte {at} bit {bit}");
                assert!(matches!(got.last(), Some(Record::End { .. })), "byte {at}");
                assert_eq!(r.bad_records(), 1, "byte {at} bit {bit}");
                assert_eq!(r.first_bad_offset(), Some(starts[victim] as u64));
                assert!(!r.truncated());
            }
        }
        // The trailer damaged anywhere (its length made longer than the file is still
        // one bad record, not a cut one): the log then counts as not closed.
        let last = starts[recs.len()];
        for at in last..good.len() {
            for bit in 0..8 {
                let mut bytes = good.clone();
                bytes[at] ^= 1 << bit;
                let log = read_log_from(&bytes[..], "<mem>").unwrap();
                assert_eq!(
                    (log.records, log.bad_records),
                    (recs.len() as u64, 1),
                    "trailer byte {at} bit {bit}"
                );
                assert!(log.truncated && log.end.is_none());
            }
        }
    }

    /// Catches a flipped bit in a state's `x` being read as another position (before
    /// the checksum, `x` 1.5 read as 1.5000000000000002 or as 3.0 without a word): the
    /// state is a bad record and no state with a changed `x` comes out.
    #[test]
    fn a_flipped_bit_in_a_states_x_is_a_bad_record_not_a_changed_value() {
        let recs = records();
        let good = write_log(&recs, true);
        let x = 1.5f64.to_le_bytes();
        let at = good
            .windows(8)
            .position(|w| w == x)
            .expect("the state's x is in the log");
        for (byte, bit) in [(0, 0), (6, 7), (7, 6)] {
            let mut bytes = good.clone();
            bytes[at + byte] ^= 1 << bit;
            let log = read_log_from(&bytes[..], "<mem>").unwrap();
            assert_eq!(log.bad_records, 1);
            assert!(log.states.is_empty(), "a state came out: {:?}", log.states);
            assert_eq!(log.records, recs.len() as u64 - 1);
            assert_eq!(
                (log.commands.len(), log.timings.len(), log.ticks.len()),
                (1, 1, 1)
            );
        }
    }

    /// Catches a record that passes its check but does not decode (a record kind of a
    /// newer build) failing the read instead of being one bad record, and an absurd
    /// length prefix being trusted.
    #[test]
    fn a_checked_but_undecodable_record_or_an_absurd_length_is_a_bad_record() {
        let mut bytes = write_log(&[], false);
        let body = [0xff, 0xff];
        let len = 2u32.to_le_bytes();
        bytes.extend_from_slice(&RECORD_SYNC);
        bytes.extend_from_slice(&len);
        bytes.extend_from_slice(&body);
        bytes.extend_from_slice(&crc_of(&len, &body).to_le_bytes());
        let tail = write_log(&records()[..1], true);
        let first = frame_starts(&tail)[0];
        bytes.extend_from_slice(&tail[first..]);
        let log = read_log_from(&bytes[..], "<mem>").unwrap();
        assert_eq!((log.bad_records, log.states.len()), (1, 1));
        assert!(!log.truncated);
        let mut bytes = write_log(&[], false);
        bytes.extend_from_slice(&RECORD_SYNC);
        bytes.extend_from_slice(&u32::MAX.to_le_bytes());
        bytes.extend_from_slice(&[0; 8]);
        let log = read_log_from(&bytes[..], "<mem>").unwrap();
        assert_eq!((log.bad_records, log.records), (1, 0));
    }

    /// Catches description records not reaching the header `read_log` returns, and a
    /// bad description's JSON failing the whole log instead of being counted.
    #[test]
    fn descriptions_in_the_log_fill_the_header() {
        let mut plant = RunDescription::new(Role::Plant, "t-runlog");
        plant.scenario_toml = "[scenario]\nname = \"described\"\n".into();
        plant.pacing = Some(PacingDescription {
            mode: "realtime".into(),
            period_ns: 2_000_000,
            deadline_fraction: 0.5,
            deadline_ns: 1_000_000,
            steps_planned: 9,
            safe_after: 5,
        });
        let mut ctl = RunDescription::new(Role::Controller, "t-runlog");
        ctl.controller = "pid".into();
        let mut recs = records();
        recs.push(Record::Description {
            json: serde_json::to_string(&plant).unwrap(),
        });
        recs.push(Record::Description {
            json: "{not json".into(),
        });
        recs.push(Record::Description {
            json: serde_json::to_string(&ctl).unwrap(),
        });
        let log = read_log_from(&write_log(&recs, true)[..], "<mem>").unwrap();
        assert_eq!(log.descriptions, vec![plant, ctl]);
        assert_eq!(log.bad_descriptions, 1);
        assert_eq!(log.header.controller, "pid");
        assert_eq!(log.header.mode, "realtime");
        assert_eq!(log.header.period_ns, 2_000_000);
        assert!(log.header.scenario_toml.contains("described"));
    }
}
