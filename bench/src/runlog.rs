//! The versioned binary run log the logger writes and the report reads.
//!
//! # File format (version 2)
//!
//! ```text
//! b"DPLOG"                      5 bytes magic
//! u16 little endian             format version (FORMAT_VERSION = 2)
//! u32 LE length + postcard      Header
//! u32 LE length + postcard      Record      (repeated)
//! u32 LE length + postcard      Record::End (trailer, written on a clean stop)
//! ```
//!
//! Every record is self-delimiting, so a log whose writer was killed is still readable up
//! to the last complete record: [`LogReader`] stops there and reports the log as
//! truncated (a missing `End` trailer also counts as truncated). A wrong magic or an
//! unknown version is refused with [`RunLogError::BadMagic`] / [`RunLogError::BadVersion`].
//!
//! Postcard encodes enum variants and struct fields by position: **append** new `Record`
//! variants and [`LogTopic`] values at the end only, and bump [`FORMAT_VERSION`] for any
//! other change to the types below.
//!
//! The writer flushes at least every [`FLUSH_INTERVAL`] (checked on every write and by
//! [`LogWriter::flush_if_due`]), so a crash loses little.

use serde::{Deserialize, Serialize};
use std::fs::File;
use std::io::{BufReader, BufWriter, Read, Write};
use std::path::Path;
use std::time::{Duration, Instant};

use shared::{CommandSample, StateSample, TickSample, TimingSample};

/// Magic bytes at the start of every run log.
pub const MAGIC: &[u8; 5] = b"DPLOG";
/// The format version this build writes and reads.
pub const FORMAT_VERSION: u16 = 2;
/// Largest header accepted (bytes): a scenario and a config, far below this.
pub const MAX_HEADER_LEN: u32 = 16 << 20;
/// Largest record accepted (bytes); records are ~100 bytes.
pub const MAX_RECORD_LEN: u32 = 1 << 20;
/// The writer flushes at least this often.
pub const FLUSH_INTERVAL: Duration = Duration::from_millis(100);

/// Run-log failures, each naming the file (or `<stream>`) and what is wrong.
#[derive(Debug, thiserror::Error)]
pub enum RunLogError {
    /// The file could not be opened, read or written.
    #[error("{path}: {source}")]
    Io {
        /// File.
        path: String,
        /// OS error.
        source: std::io::Error,
    },
    /// The file does not start with `DPLOG`.
    #[error("{path}: not a DP run log (starts with \"{found}\", expected \"DPLOG\")")]
    BadMagic {
        /// File.
        path: String,
        /// The first bytes found, escaped.
        found: String,
    },
    /// The format version is not one this build reads.
    #[error("{path}: run log format version {found}, this build reads version {FORMAT_VERSION}")]
    BadVersion {
        /// File.
        path: String,
        /// Version found.
        found: u16,
    },
    /// The header is cut short or cannot be decoded.
    #[error("{path}: corrupt run log header: {detail}")]
    BadHeader {
        /// File.
        path: String,
        /// What is wrong.
        detail: String,
    },
    /// A complete record that cannot be decoded (not a truncation).
    #[error("{path}: corrupt record #{index} at byte {offset}: {detail}")]
    Corrupt {
        /// File.
        path: String,
        /// Record number (0-based).
        index: u64,
        /// Byte offset of its length prefix.
        offset: u64,
        /// What is wrong.
        detail: String,
    },
    /// A value could not be encoded.
    #[error("{path}: cannot encode: {detail}")]
    Encode {
        /// File.
        path: String,
        /// postcard's message.
        detail: String,
    },
}

/// One real-time knob as the launcher applied it (or not).
#[derive(Debug, Clone, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(default)]
pub struct Knob {
    /// The run asked for it.
    pub requested: bool,
    /// It is in force.
    pub applied: bool,
    /// What was applied (e.g. `cpu 1`, `priority 80`), or the OS error if refused.
    pub detail: String,
}

impl Knob {
    /// Not asked for.
    pub fn off() -> Self {
        Self::default()
    }

    /// Asked for and in force; `detail` says what (e.g. `cpu 1`).
    pub fn applied(detail: impl Into<String>) -> Self {
        Self {
            requested: true,
            applied: true,
            detail: detail.into(),
        }
    }

    /// Asked for and refused with `error`.
    pub fn refused(error: impl Into<String>) -> Self {
        Self {
            requested: true,
            applied: false,
            detail: error.into(),
        }
    }

    /// One-word-plus-detail summary: `yes (cpu 1)`, `REFUSED: EPERM`, `no`.
    pub fn summary(&self) -> String {
        match (self.requested, self.applied, self.detail.is_empty()) {
            (_, true, true) => "yes".to_string(),
            (_, true, false) => format!("yes ({})", self.detail),
            (true, false, true) => "REFUSED".to_string(),
            (true, false, false) => format!("REFUSED: {}", self.detail),
            (false, false, _) => "no".to_string(),
        }
    }
}

/// The real-time settings of a run (DESIGN §4), each applied or not.
#[derive(Debug, Clone, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(default)]
pub struct RealtimeSettings {
    /// CPU pinning of the control processes.
    pub pinned: Knob,
    /// SCHED_FIFO priority.
    pub fifo: Knob,
    /// `mlockall(MCL_CURRENT | MCL_FUTURE)`.
    pub mlock: Knob,
    /// Busy-polling (instead of event wake-ups) in the controller.
    pub busy_poll: Knob,
}

/// The run log's header: what was run, how, with which build.
///
/// The launcher writes it as JSON for `bench logger --header FILE`; missing JSON fields
/// take their defaults, and the logger fills `format_version`, `crate_version` and
/// `created_unix_s` itself when they are unset.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(default)]
pub struct Header {
    /// Format version of the file (= [`FORMAT_VERSION`]).
    pub format_version: u16,
    /// Version of the `bench` crate that wrote the log.
    pub crate_version: String,
    /// Creation time (unix seconds).
    pub created_unix_s: u64,
    /// iceoryx2 instance name of the run.
    pub instance: String,
    /// The scenario, as TOML text ([`shared::Scenario::to_toml_string`]).
    pub scenario_toml: String,
    /// Controller name (e.g. `arma`, `pid`, `exact`).
    pub controller: String,
    /// `rate`, `realtime` or `lockstep`.
    pub mode: String,
    /// Tick period (ns); 0 in lock-step.
    pub period_ns: u64,
    /// Command deadline as an offset from each tick's due time (ns): the deadline is
    /// `due + deadline_fraction · period_ns`.
    pub deadline_ns: u64,
    /// Ticks the run was planned to have.
    pub steps_planned: u64,
    /// Real-time knobs.
    pub realtime: RealtimeSettings,
    /// Free-form configuration (JSON text) for provenance.
    pub config: String,
}

impl Header {
    /// A header for `instance` stamped with this build's version and the current time.
    pub fn new(instance: &str) -> Self {
        let mut h = Self {
            instance: instance.to_string(),
            ..Self::default()
        };
        h.stamp();
        h
    }

    /// Fills `format_version`, `crate_version` and `created_unix_s` where unset.
    pub fn stamp(&mut self) {
        self.format_version = FORMAT_VERSION;
        if self.crate_version.is_empty() {
            self.crate_version = env!("CARGO_PKG_VERSION").to_string();
        }
        if self.created_unix_s == 0 {
            self.created_unix_s = std::time::SystemTime::now()
                .duration_since(std::time::UNIX_EPOCH)
                .map(|d| d.as_secs())
                .unwrap_or(0);
        }
    }
}

/// The four logged topics. Append only (postcard encodes the position).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
pub enum LogTopic {
    /// [`StateSample`].
    State,
    /// [`CommandSample`].
    Command,
    /// [`TimingSample`].
    Timing,
    /// [`TickSample`].
    Tick,
}

impl LogTopic {
    /// All topics in order.
    pub const ALL: [LogTopic; 4] = [
        LogTopic::State,
        LogTopic::Command,
        LogTopic::Timing,
        LogTopic::Tick,
    ];

    /// Lower-case name (`state`, …).
    pub fn name(self) -> &'static str {
        match self {
            LogTopic::State => "state",
            LogTopic::Command => "command",
            LogTopic::Timing => "timing",
            LogTopic::Tick => "tick",
        }
    }
}

/// Serde mirror of [`StateSample`] (same fields, same units).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[allow(missing_docs)]
pub struct StateRecord {
    pub seq: u64,
    pub t_sim: f64,
    pub t_pub_ns: u64,
    pub x: f64,
    pub y: f64,
    pub psi: f64,
    pub u: f64,
    pub v: f64,
    pub r: f64,
    pub rudder: f64,
    pub thrust: f64,
    pub wake_late_ns: u64,
    pub consecutive_misses: u32,
    pub flags: u32,
}

/// Serde mirror of [`CommandSample`].
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[allow(missing_docs)]
pub struct CommandRecord {
    pub seq: u64,
    pub t_state_pub_ns: u64,
    pub t_state_recv_ns: u64,
    pub t_cmd_pub_ns: u64,
    pub rudder: f64,
    pub thrust: f64,
    pub mode: u32,
    pub reserved: u32,
}

/// Serde mirror of [`TimingSample`].
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[allow(missing_docs)]
pub struct TimingRecord {
    pub seq: u64,
    pub train_ns: u64,
    pub predict_ns: u64,
    pub optimise_ns: u64,
    pub core_ns: u64,
    pub core_cpu_ns: u64,
    pub wait_start_ns: u64,
    pub optimiser_iterations: u32,
    pub rejection: u32,
}

/// Serde mirror of [`TickSample`].
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[allow(missing_docs)]
pub struct TickRecord {
    pub seq: u64,
    pub due_ns: u64,
    pub wake_ns: u64,
    pub state_pub_ns: u64,
    pub deadline_ns: u64,
    pub cmd_recv_ns: u64,
    pub wait_end_ns: u64,
    pub period: u64,
    pub skipped_before: u64,
    pub rudder: f64,
    pub thrust: f64,
    pub outcome: u32,
    pub late_dropped: u32,
}

/// Field-by-field conversions between a sample and its record, both ways.
macro_rules! mirror {
    ($sample:ty, $record:ident { $($f:ident),* $(,)? }) => {
        impl From<$sample> for $record {
            fn from(s: $sample) -> Self {
                Self { $($f: s.$f),* }
            }
        }
        impl From<$record> for $sample {
            fn from(r: $record) -> Self {
                Self { $($f: r.$f),* }
            }
        }
    };
}

mirror!(
    StateSample,
    StateRecord {
        seq,
        t_sim,
        t_pub_ns,
        x,
        y,
        psi,
        u,
        v,
        r,
        rudder,
        thrust,
        wake_late_ns,
        consecutive_misses,
        flags,
    }
);
mirror!(
    CommandSample,
    CommandRecord {
        seq,
        t_state_pub_ns,
        t_state_recv_ns,
        t_cmd_pub_ns,
        rudder,
        thrust,
        mode,
        reserved,
    }
);
mirror!(
    TimingSample,
    TimingRecord {
        seq,
        train_ns,
        predict_ns,
        optimise_ns,
        core_ns,
        core_cpu_ns,
        wait_start_ns,
        optimiser_iterations,
        rejection,
    }
);
mirror!(
    TickSample,
    TickRecord {
        seq,
        due_ns,
        wake_ns,
        state_pub_ns,
        deadline_ns,
        cmd_recv_ns,
        wait_end_ns,
        period,
        skipped_before,
        rudder,
        thrust,
        outcome,
        late_dropped,
    }
);

/// One entry of the record stream. Append new variants at the end only.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub enum Record {
    /// A state sample.
    State(StateRecord),
    /// A command sample.
    Command(CommandRecord),
    /// A timing sample.
    Timing(TimingRecord),
    /// A tick sample.
    Tick(TickRecord),
    /// `count` samples of `topic` known lost without a seq gap to show it (e.g. ticks
    /// after the last one received before the logger stopped).
    Dropped {
        /// Topic.
        topic: LogTopic,
        /// Samples lost.
        count: u64,
    },
    /// Samples `from..=to` of `topic` never reached the logger.
    SeqGap {
        /// Topic.
        topic: LogTopic,
        /// First missing seq.
        from: u64,
        /// Last missing seq (inclusive).
        to: u64,
    },
    /// Trailer of a cleanly closed log.
    End {
        /// Records before this one.
        records: u64,
        /// Samples lost in total (gaps plus `Dropped`).
        dropped: u64,
        /// Number of `SeqGap` records.
        seq_gaps: u64,
    },
}

/// Counts of a closed log (the `End` trailer's values).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize)]
pub struct EndSummary {
    /// Records before `End`.
    pub records: u64,
    /// Samples lost in total.
    pub dropped: u64,
    /// `SeqGap` records.
    pub seq_gaps: u64,
}

fn io_err(path: &str) -> impl FnOnce(std::io::Error) -> RunLogError + '_ {
    move |source| RunLogError::Io {
        path: path.to_string(),
        source,
    }
}

/// Writes a run log: the header at creation, then records, then `End` on [`finish`].
///
/// [`finish`]: LogWriter::finish
pub struct LogWriter<W: Write> {
    out: BufWriter<W>,
    path: String,
    buf: Vec<u8>,
    last_flush: Instant,
    counts: EndSummary,
}

impl LogWriter<File> {
    /// Creates (truncates) `path` and writes the header.
    pub fn create(path: &Path, header: &Header) -> Result<Self, RunLogError> {
        let name = path.display().to_string();
        let f = File::create(path).map_err(io_err(&name))?;
        Self::new(f, &name, header)
    }
}

impl<W: Write> LogWriter<W> {
    /// Writes the magic, version and `header` to `w`; `name` labels errors.
    pub fn new(w: W, name: &str, header: &Header) -> Result<Self, RunLogError> {
        let mut out = BufWriter::with_capacity(64 * 1024, w);
        let body = postcard::to_stdvec(header).map_err(|e| RunLogError::Encode {
            path: name.to_string(),
            detail: e.to_string(),
        })?;
        let len = u32::try_from(body.len())
            .ok()
            .filter(|&l| l <= MAX_HEADER_LEN)
            .ok_or_else(|| RunLogError::Encode {
                path: name.to_string(),
                detail: format!("header of {} bytes is too large", body.len()),
            })?;
        let mut write = || -> std::io::Result<()> {
            out.write_all(MAGIC)?;
            out.write_all(&FORMAT_VERSION.to_le_bytes())?;
            out.write_all(&len.to_le_bytes())?;
            out.write_all(&body)?;
            out.flush()
        };
        write().map_err(io_err(name))?;
        Ok(Self {
            out,
            path: name.to_string(),
            buf: Vec::with_capacity(256),
            last_flush: Instant::now(),
            counts: EndSummary::default(),
        })
    }

    /// Appends one record (an `End` passed here is written like any other record; use
    /// [`LogWriter::finish`] for the trailer). Flushes if the last flush is
    /// [`FLUSH_INTERVAL`] old.
    pub fn write(&mut self, r: &Record) -> Result<(), RunLogError> {
        self.buf.clear();
        self.buf.extend_from_slice(&[0; 4]);
        let encoded = postcard::to_extend(r, std::mem::take(&mut self.buf)).map_err(|e| {
            RunLogError::Encode {
                path: self.path.clone(),
                detail: e.to_string(),
            }
        })?;
        self.buf = encoded;
        let len = (self.buf.len() - 4) as u32;
        self.buf[..4].copy_from_slice(&len.to_le_bytes());
        self.out.write_all(&self.buf).map_err(io_err(&self.path))?;
        self.counts.records += 1;
        match *r {
            Record::SeqGap { from, to, .. } => {
                self.counts.seq_gaps += 1;
                self.counts.dropped += to.saturating_sub(from).saturating_add(1);
            }
            Record::Dropped { count, .. } => self.counts.dropped += count,
            _ => {}
        }
        self.flush_if_due()
    }

    /// Flushes if the last flush is at least [`FLUSH_INTERVAL`] old.
    pub fn flush_if_due(&mut self) -> Result<(), RunLogError> {
        if self.last_flush.elapsed() >= FLUSH_INTERVAL {
            self.flush()?;
        }
        Ok(())
    }

    /// Flushes buffered records to the file.
    pub fn flush(&mut self) -> Result<(), RunLogError> {
        self.last_flush = Instant::now();
        self.out.flush().map_err(io_err(&self.path))
    }

    /// Counts so far.
    pub fn counts(&self) -> EndSummary {
        self.counts
    }

    /// Writes the `End` trailer, flushes, and returns the counts and the inner writer.
    pub fn finish(mut self) -> Result<(EndSummary, W), RunLogError> {
        let c = self.counts;
        self.write(&Record::End {
            records: c.records,
            dropped: c.dropped,
            seq_gaps: c.seq_gaps,
        })?;
        self.flush()?;
        let path = self.path.clone();
        let w = self
            .out
            .into_inner()
            .map_err(|e| io_err(&path)(e.into_error()))?;
        Ok((c, w))
    }
}

/// Reads a run log record by record.
///
/// Iteration ends at the `End` trailer, at the end of the file, or at a record cut short
/// (then [`LogReader::truncated`] is true). A complete record that does not decode is a
/// [`RunLogError::Corrupt`] error.
pub struct LogReader<R: Read> {
    inner: R,
    path: String,
    header: Header,
    offset: u64,
    index: u64,
    end: Option<EndSummary>,
    truncated: bool,
    done: bool,
    buf: Vec<u8>,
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
        if version != FORMAT_VERSION {
            return Err(RunLogError::BadVersion {
                path: name.to_string(),
                found: version,
            });
        }
        if n < 11 {
            return Err(bad_header(format!("file ends after {n} bytes")));
        }
        let len = u32::from_le_bytes([pre[7], pre[8], pre[9], pre[10]]);
        if len > MAX_HEADER_LEN {
            return Err(bad_header(format!(
                "header length {len} bytes is implausible"
            )));
        }
        let mut body = vec![0u8; len as usize];
        let got = read_full(&mut r, &mut body).map_err(io_err(name))?;
        if got < body.len() {
            return Err(bad_header(format!(
                "cut short: {got} of {len} header bytes"
            )));
        }
        let header: Header = postcard::from_bytes(&body).map_err(|e| bad_header(e.to_string()))?;
        Ok(Self {
            inner: r,
            path: name.to_string(),
            header,
            offset: 11 + u64::from(len),
            index: 0,
            end: None,
            truncated: false,
            done: false,
            buf: Vec::with_capacity(256),
        })
    }

    /// The header.
    pub fn header(&self) -> &Header {
        &self.header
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

    /// The next record; `None` at the end. The `End` trailer is returned like any record.
    pub fn next_record(&mut self) -> Result<Option<Record>, RunLogError> {
        if self.done {
            return Ok(None);
        }
        let start = self.offset;
        let mut len_bytes = [0u8; 4];
        let n = read_full(&mut self.inner, &mut len_bytes).map_err(io_err(&self.path))?;
        if n < 4 {
            // n == 0: end of file at a record boundary; without End it is still truncated.
            self.done = true;
            self.truncated = true;
            return Ok(None);
        }
        let len = u32::from_le_bytes(len_bytes);
        let corrupt = |detail: String, index| RunLogError::Corrupt {
            path: self.path.clone(),
            index,
            offset: start,
            detail,
        };
        if len == 0 || len > MAX_RECORD_LEN {
            self.done = true;
            return Err(corrupt(format!("implausible length {len}"), self.index));
        }
        self.buf.resize(len as usize, 0);
        let got = read_full(&mut self.inner, &mut self.buf).map_err(io_err(&self.path))?;
        if got < self.buf.len() {
            self.done = true;
            self.truncated = true;
            return Ok(None);
        }
        let rec: Record = match postcard::from_bytes(&self.buf) {
            Ok(r) => r,
            Err(e) => {
                self.done = true;
                return Err(corrupt(e.to_string(), self.index));
            }
        };
        self.offset += 4 + u64::from(len);
        self.index += 1;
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
        Ok(Some(rec))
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
    /// The header.
    pub header: Header,
    /// State records in file order.
    pub states: Vec<StateRecord>,
    /// Command records in file order.
    pub commands: Vec<CommandRecord>,
    /// Timing records in file order.
    pub timings: Vec<TimingRecord>,
    /// Tick records in file order.
    pub ticks: Vec<TickRecord>,
    /// `SeqGap` records as (topic, from, to).
    pub gaps: Vec<(LogTopic, u64, u64)>,
    /// `Dropped` records as (topic, count).
    pub dropped: Vec<(LogTopic, u64)>,
    /// Records read, `End` excluded.
    pub records: u64,
    /// The trailer, if the log was closed cleanly.
    pub end: Option<EndSummary>,
    /// The log was cut short or not closed.
    pub truncated: bool,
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
}

/// Reads every record of `path`.
pub fn read_log(path: &Path) -> Result<RunLog, RunLogError> {
    let mut r = LogReader::open(path)?;
    let mut log = RunLog {
        header: r.header().clone(),
        ..RunLog::default()
    };
    while let Some(rec) = r.next_record()? {
        match rec {
            Record::State(s) => log.states.push(s),
            Record::Command(c) => log.commands.push(c),
            Record::Timing(t) => log.timings.push(t),
            Record::Tick(t) => log.ticks.push(t),
            Record::SeqGap { topic, from, to } => log.gaps.push((topic, from, to)),
            Record::Dropped { topic, count } => log.dropped.push((topic, count)),
            Record::End { .. } => continue,
        }
        log.records += 1;
    }
    log.end = r.end();
    log.truncated = r.truncated();
    Ok(log)
}

#[cfg(test)]
mod tests {
    use super::*;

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
            Record::State(StateRecord {
                seq: 0,
                x: 1.5,
                flags: 7,
                ..Default::default()
            }),
            Record::Command(CommandRecord {
                seq: 0,
                rudder: -0.1,
                ..Default::default()
            }),
            Record::Timing(TimingRecord {
                seq: 0,
                core_ns: 1234,
                ..Default::default()
            }),
            Record::Tick(TickRecord {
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

    fn write_log(recs: &[Record], finish: bool) -> Vec<u8> {
        let mut w = LogWriter::new(Vec::new(), "<mem>", &header()).unwrap();
        for r in recs {
            w.write(r).unwrap();
        }
        if finish {
            w.finish().unwrap().1
        } else {
            w.flush().unwrap();
            w.out.into_inner().unwrap()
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
        // Samples convert both ways.
        let s = StateSample {
            seq: 9,
            psi: 0.25,
            ..Default::default()
        };
        assert_eq!(StateSample::from(StateRecord::from(s)), s);
        // And through a file.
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
        assert_eq!(log.lost(), 6);
        assert!(!log.truncated && log.end.is_some());
        std::fs::remove_dir_all(&dir).ok();
    }

    #[test]
    fn a_truncated_last_record_is_tolerated() {
        let recs = records();
        let full = write_log(&recs, false);
        // Unclosed but complete: every record, truncated (no End).
        let (_, got, truncated) = read_all(&full).unwrap();
        assert_eq!(got, recs);
        assert!(truncated);
        // Cut inside the last record and inside its length prefix.
        for cut in [1, 3, 5] {
            let (_, got, truncated) = read_all(&full[..full.len() - cut]).unwrap();
            assert_eq!(got, recs[..recs.len() - 1], "cut {cut}");
            assert!(truncated);
        }
    }

    #[test]
    fn bad_magic_and_bad_version_are_refused() {
        let mut bytes = write_log(&records(), true);
        let e = read_all(b"PK\x03\x04 not a log").unwrap_err();
        assert!(matches!(e, RunLogError::BadMagic { .. }), "{e}");
        assert!(e.to_string().contains("not a DP run log"), "{e}");
        assert!(matches!(
            read_all(b"").unwrap_err(),
            RunLogError::BadMagic { .. }
        ));
        bytes[5] = 9;
        let e = read_all(&bytes).unwrap_err();
        assert!(matches!(e, RunLogError::BadVersion { found: 9, .. }), "{e}");
        assert!(e.to_string().contains("version 9"), "{e}");
        // A header cut short.
        let good = write_log(&records(), true);
        let e = read_all(&good[..14]).unwrap_err();
        assert!(matches!(e, RunLogError::BadHeader { .. }), "{e}");
    }

    #[test]
    fn a_complete_but_undecodable_record_is_corrupt() {
        let mut bytes = write_log(&[], false);
        bytes.extend_from_slice(&2u32.to_le_bytes());
        bytes.extend_from_slice(&[0xff, 0xff]);
        let e = read_all(&bytes).unwrap_err();
        assert!(matches!(e, RunLogError::Corrupt { index: 0, .. }), "{e}");
        let mut bytes = write_log(&[], false);
        bytes.extend_from_slice(&u32::MAX.to_le_bytes());
        assert!(matches!(
            read_all(&bytes).unwrap_err(),
            RunLogError::Corrupt { .. }
        ));
    }

    #[test]
    fn header_reads_from_partial_json_and_knobs_summarise() {
        let h: Header = serde_json::from_str(r#"{"instance":"x","mode":"lockstep"}"#).unwrap();
        assert_eq!(h.mode, "lockstep");
        assert_eq!(h.format_version, 0);
        assert_eq!(Knob::applied("cpu 1").summary(), "yes (cpu 1)");
        assert_eq!(Knob::refused("EPERM").summary(), "REFUSED: EPERM");
        assert_eq!(Knob::off().summary(), "no");
    }
}
