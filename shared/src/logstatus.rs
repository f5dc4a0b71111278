//! The logger's live counts: what it has received and lost per topic, so that a monitor
//! (`bench monitor`) can show the run log's losses while the run goes on.
//!
//! The logger owns an iceoryx2 **blackboard** service `dp/<instance>/logger/status` with
//! one entry (key 0) holding a [`LoggerStatus`], updated after each of its polls (a copy
//! of 96 bytes; the logger is not on the control path). A blackboard, as for the run
//! descriptions ([`crate::describe`]): a monitor that attaches late reads the current
//! value at once, and reading never makes the writer wait. [`read`] opens the service,
//! copies the value and drops its ports, so a reader never keeps a dead logger's service
//! alive.

use iceoryx2::port::reader::{EntryHandleError, ReaderCreateError};
use iceoryx2::port::writer::{EntryHandleMut, EntryHandleMutError, Writer, WriterCreateError};
use iceoryx2::prelude::*;
use iceoryx2::service::builder::blackboard::{BlackboardCreateError, BlackboardOpenError};
use iceoryx2::service::port_factory::blackboard::PortFactory as BlackboardFactory;
use serde::Serialize;

use crate::ipc::{IpcNode, Svc};
use crate::service::{service_name, InstanceNameError, Topic};

/// The blackboard key of the one entry.
const KEY: u32 = 0;

/// The logger's counts, per topic in the order state, command, timing, tick.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, ZeroCopySend)]
#[type_name("dp::LoggerStatus/v1")]
#[repr(C)]
pub struct LoggerStatus {
    /// The logger's process id.
    pub pid: u32,
    /// Reserved, zero.
    #[serde(skip)]
    pub reserved: u32,
    /// Samples received and written.
    pub received: [u64; 4],
    /// Samples lost (gaps in `seq`: the logger's subscriber buffer overflowed).
    pub lost: [u64; 4],
    /// Receive errors (each skipped).
    pub receive_errors: u64,
}

impl LoggerStatus {
    /// Samples lost over all topics.
    pub fn lost_total(&self) -> u64 {
        self.lost.iter().sum()
    }
}

/// Failures of the status service.
#[derive(Debug, thiserror::Error)]
pub enum LogStatusError {
    /// The instance name cannot be part of a service name.
    #[error(transparent)]
    Instance(#[from] InstanceNameError),
    /// The service name is not valid for iceoryx2.
    #[error("{service}: invalid service name")]
    Name {
        /// Service name.
        service: String,
    },
    /// Creating the blackboard failed.
    #[error("{service}: cannot create the logger status service: {source:?}")]
    Create {
        /// Service name.
        service: String,
        /// iceoryx2's error.
        #[source]
        source: BlackboardCreateError,
    },
    /// Opening the blackboard failed.
    #[error("{service}: cannot open the logger status service: {source:?}")]
    Open {
        /// Service name.
        service: String,
        /// iceoryx2's error.
        #[source]
        source: BlackboardOpenError,
    },
    /// Creating the writer failed (another logger on the instance?).
    #[error(
        "{service}: cannot write the logger status (another logger on the instance?): {source:?}"
    )]
    Writer {
        /// Service name.
        service: String,
        /// iceoryx2's error.
        #[source]
        source: WriterCreateError,
    },
    /// The writer's entry could not be had.
    #[error("{service}: logger status entry: {source}")]
    WriterEntry {
        /// Service name.
        service: String,
        /// iceoryx2's error.
        #[source]
        source: EntryHandleMutError,
    },
    /// Creating the reader failed.
    #[error("{service}: cannot read the logger status: {source:?}")]
    Reader {
        /// Service name.
        service: String,
        /// iceoryx2's error.
        #[source]
        source: ReaderCreateError,
    },
    /// The reader's entry could not be had (a logger built with another layout).
    #[error("{service}: logger status entry: {source} (a logger built with another layout?)")]
    ReaderEntry {
        /// Service name.
        service: String,
        /// iceoryx2's error.
        #[source]
        source: EntryHandleError,
    },
}

fn iox_name(instance: &str) -> Result<(String, ServiceName), LogStatusError> {
    let name = service_name(instance, Topic::LoggerStatus)?;
    let sname: ServiceName = name.as_str().try_into().map_err(|_| LogStatusError::Name {
        service: name.clone(),
    })?;
    Ok((name, sname))
}

/// The logger's side: keep it alive as long as the logger runs.
pub struct StatusWriter {
    entry: EntryHandleMut<Svc, u32, LoggerStatus>,
    _writer: Writer<Svc, u32>,
    _service: BlackboardFactory<Svc, u32>,
}

impl core::fmt::Debug for StatusWriter {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str("StatusWriter")
    }
}

impl StatusWriter {
    /// Creates the status service of `instance` on `node` (or takes over one left by a
    /// dead logger), holding `initial`.
    pub fn create(
        node: &IpcNode,
        instance: &str,
        initial: LoggerStatus,
    ) -> Result<Self, LogStatusError> {
        let (name, sname) = iox_name(instance)?;
        let created = node
            .service_builder(&sname)
            .blackboard_creator::<u32>()
            .max_readers(8)
            .add::<LoggerStatus>(KEY, initial)
            .create();
        let service = match created {
            Ok(s) => s,
            Err(BlackboardCreateError::AlreadyExists) => node
                .service_builder(&sname)
                .blackboard_opener::<u32>()
                .open()
                .map_err(|source| LogStatusError::Open {
                    service: name.clone(),
                    source,
                })?,
            Err(source) => {
                return Err(LogStatusError::Create {
                    service: name,
                    source,
                })
            }
        };
        let writer =
            service
                .writer_builder()
                .create()
                .map_err(|source| LogStatusError::Writer {
                    service: name.clone(),
                    source,
                })?;
        let entry =
            writer
                .entry::<LoggerStatus>(&KEY)
                .map_err(|source| LogStatusError::WriterEntry {
                    service: name.clone(),
                    source,
                })?;
        entry.update_with_copy(initial);
        Ok(Self {
            entry,
            _writer: writer,
            _service: service,
        })
    }

    /// Replaces the value (a copy, no allocation).
    pub fn update(&self, s: &LoggerStatus) {
        self.entry.update_with_copy(*s);
    }
}

/// Reads the logger status of `instance`: `None` while no logger publishes one.
pub fn read(node: &IpcNode, instance: &str) -> Result<Option<LoggerStatus>, LogStatusError> {
    let (name, sname) = iox_name(instance)?;
    let service = match node
        .service_builder(&sname)
        .blackboard_opener::<u32>()
        .open()
    {
        Ok(s) => s,
        Err(
            BlackboardOpenError::DoesNotExist
            | BlackboardOpenError::IsMarkedForDestruction
            | BlackboardOpenError::HangsInCreation,
        ) => return Ok(None),
        Err(source) => {
            return Err(LogStatusError::Open {
                service: name,
                source,
            })
        }
    };
    let reader = service
        .reader_builder()
        .create()
        .map_err(|source| LogStatusError::Reader {
            service: name.clone(),
            source,
        })?;
    let entry =
        reader
            .entry::<LoggerStatus>(&KEY)
            .map_err(|source| LogStatusError::ReaderEntry {
                service: name.clone(),
                source,
            })?;
    Ok(Some(*entry.get()))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn unique(tag: &str) -> String {
        format!(
            "t-{tag}-{}-{}",
            std::process::id(),
            crate::clock::monotonic_ns() % 1_000_000_007
        )
    }

    /// Catches a status that does not reach a reader (wrong service, stale value not
    /// replaced by an update) and a reader that sees a status where no logger runs.
    #[test]
    fn a_reader_sees_the_latest_update_and_nothing_without_a_logger() {
        let inst = unique("ls");
        let node = crate::ipc::node("t-logstatus").unwrap();
        assert_eq!(read(&node, &inst).unwrap(), None);
        let w = StatusWriter::create(&node, &inst, LoggerStatus::default()).unwrap();
        assert_eq!(read(&node, &inst).unwrap(), Some(LoggerStatus::default()));
        let s = LoggerStatus {
            pid: 7,
            received: [10, 9, 9, 8],
            lost: [1, 0, 0, 2],
            ..LoggerStatus::default()
        };
        w.update(&s);
        let got = read(&node, &inst).unwrap().unwrap();
        assert_eq!(got, s);
        assert_eq!(got.lost_total(), 3);
        drop(w);
        assert_eq!(read(&node, &inst).unwrap(), None);
    }
}
