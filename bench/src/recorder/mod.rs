//! The recorder: the run log and the process that writes it.
//!
//! * [`schema`]: the on-disk format — magic, [`FORMAT_VERSION`], the [`Header`], the
//!   [`Record`] kinds, errors. The samples of `shared` are recorded as they are.
//! * [`writer`]: [`LogWriter`], the writing side (header, records, `End` trailer,
//!   periodic flushes).
//! * [`reader`]: [`LogReader`] (record by record, tolerant of a cut tail) and
//!   [`read_log`] → [`RunLog`] (the whole log, run descriptions folded into the header).
//! * [`events`]: the supervisor record (`faults.jsonl`): process starts, ends, hangs.
//! * [`segments`]: the segments a restarted logger writes, joined for the report.
//! * [`logger`]: the logger process (`bench logger`): subscribes to an instance's
//!   topics and its run descriptions, and writes them.
//!
//! `docs/recorder.md` describes the format and the run descriptions for users.

pub mod events;
pub mod logger;
pub mod reader;
pub mod schema;
pub mod segments;
pub mod writer;

#[cfg(test)]
mod fuzz;

pub use reader::{read_log, read_log_from, LogReader, RunLog};
pub use schema::{
    EndSummary, Header, Knob, LogTopic, RealtimeSettings, Record, RunLogError, FORMAT_VERSION,
    MAGIC, READABLE_VERSIONS,
};
pub use writer::{LogWriter, FLUSH_INTERVAL};
