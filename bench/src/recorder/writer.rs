//! The writing side of the run log: magic, version and header (with its CRC-32) at
//! creation, then framed records (sync marker, length, postcard, CRC-32), then the `End`
//! trailer on [`LogWriter::finish`].
//!
//! The writer flushes at least every [`FLUSH_INTERVAL`] (checked on every write and by
//! [`LogWriter::flush_if_due`]), so a killed logger loses little; every record is
//! self-delimiting and checked, so what was flushed stays readable and a damaged record
//! is found as such.

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::Path;
use std::time::{Duration, Instant};

use super::schema::{
    EndSummary, Header, Record, RunLogError, FORMAT_VERSION, MAGIC, MAX_HEADER_LEN, MAX_RECORD_LEN,
    RECORD_SYNC,
};

/// The writer flushes at least this often.
pub const FLUSH_INTERVAL: Duration = Duration::from_millis(100);

pub(crate) fn io_err(path: &str) -> impl FnOnce(std::io::Error) -> RunLogError + '_ {
    move |source| RunLogError::Io {
        path: path.to_string(),
        source,
    }
}

/// The CRC-32 of a frame: its length bytes, then its body.
pub(crate) fn crc_of(len: &[u8], body: &[u8]) -> u32 {
    let mut h = crc32fast::Hasher::new();
    h.update(len);
    h.update(body);
    h.finalize()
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
        Self::with_version(w, name, header, FORMAT_VERSION)
    }

    /// As [`LogWriter::new`] but stamps `version` in the preamble (tests of old and
    /// unknown versions).
    pub(crate) fn with_version(
        w: W,
        name: &str,
        header: &Header,
        version: u16,
    ) -> Result<Self, RunLogError> {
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
            out.write_all(&version.to_le_bytes())?;
            out.write_all(&len.to_le_bytes())?;
            out.write_all(&body)?;
            out.write_all(&crc_of(&len.to_le_bytes(), &body).to_le_bytes())?;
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
        self.buf.extend_from_slice(&RECORD_SYNC);
        self.buf.extend_from_slice(&[0; 4]);
        let encoded = postcard::to_extend(r, std::mem::take(&mut self.buf)).map_err(|e| {
            RunLogError::Encode {
                path: self.path.clone(),
                detail: e.to_string(),
            }
        })?;
        self.buf = encoded;
        let len = u32::try_from(self.buf.len() - 8)
            .ok()
            .filter(|&l| l <= MAX_RECORD_LEN)
            .ok_or_else(|| RunLogError::Encode {
                path: self.path.clone(),
                detail: format!("record of {} bytes is too large", self.buf.len() - 8),
            })?;
        self.buf[4..8].copy_from_slice(&len.to_le_bytes());
        let crc = crc_of(&self.buf[4..8], &self.buf[8..]);
        self.buf.extend_from_slice(&crc.to_le_bytes());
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

    /// Flushes and returns the inner writer without a trailer (as a killed logger
    /// leaves the file).
    pub fn abandon(mut self) -> Result<W, RunLogError> {
        self.flush()?;
        let path = self.path.clone();
        self.out
            .into_inner()
            .map_err(|e| io_err(&path)(e.into_error()))
    }

    /// Writes the `End` trailer, flushes, and returns the counts and the inner writer.
    pub fn finish(mut self) -> Result<(EndSummary, W), RunLogError> {
        let c = self.counts;
        self.write(&Record::End {
            records: c.records,
            dropped: c.dropped,
            seq_gaps: c.seq_gaps,
        })?;
        let w = self.abandon()?;
        Ok((c, w))
    }
}
