//! The run description: what each process of a run is running (scenario, vessel, pacing,
//! deadline, controller settings, the real-time settings it actually applied), published
//! by the process itself so that the logger can put it into the run log whoever started
//! the run (`bench run`, or `plant run`, `controller run` and `bench logger` by hand).
//!
//! Each describing process owns an iceoryx2 **blackboard** service
//! `dp/<instance>/describe/<source|controller>` with one entry (key 0) holding a
//! [`DescriptionPayload`]: the description as JSON in a fixed-size byte buffer. A
//! blackboard, not a publish-subscribe service, because the logger may start after the
//! plant (by hand, or a restarted logger): publish-subscribe history reaches a late
//! subscriber only when the publisher next updates its connections, which a process that
//! publishes once never does; a blackboard value can be read at any time.
//!
//! The process publishes once at start-up ([`publish`]), never on the hot path, and keeps
//! the returned [`Describer`] alive for its lifetime; the service goes when the process
//! goes. The logger polls [`read`] (which opens the service, copies the value and drops
//! its ports, so it never keeps a dead process's service alive). JSON inside the payload,
//! with every field defaulted, lets a logger read a description from a process built
//! with fewer or more fields.

use iceoryx2::port::reader::{EntryHandleError, ReaderCreateError};
use iceoryx2::port::writer::{EntryHandleMut, EntryHandleMutError, Writer, WriterCreateError};
use iceoryx2::prelude::*;
use iceoryx2::service::builder::blackboard::{BlackboardCreateError, BlackboardOpenError};
use iceoryx2::service::port_factory::blackboard::PortFactory as BlackboardFactory;
use serde::{Deserialize, Serialize};

use crate::ipc::{IpcNode, Svc};
use crate::rt::RtReport;
use crate::service::{service_name, InstanceNameError, Topic};

/// Largest encoded description (bytes): a scenario and a vessel file fit many times over.
pub const MAX_DESCRIPTION_BYTES: usize = 64 * 1024;

/// The blackboard key of the one entry.
const KEY: u32 = 0;

/// Which process describes itself.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Role {
    /// The simulated plant (the state source).
    #[default]
    Plant,
    /// The NMEA sensor bridge (the state source on a real ship).
    Bridge,
    /// The controller.
    Controller,
}

impl Role {
    /// The description service of this role: the plant and the bridge share one (one
    /// state source per instance).
    pub fn topic(self) -> Topic {
        match self {
            Role::Plant | Role::Bridge => Topic::SourceDescription,
            Role::Controller => Topic::ControllerDescription,
        }
    }

    /// Lower-case name.
    pub fn name(self) -> &'static str {
        match self {
            Role::Plant => "plant",
            Role::Bridge => "bridge",
            Role::Controller => "controller",
        }
    }
}

/// The state source's clock: how ticks are paced and when a command is due.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(default)]
pub struct PacingDescription {
    /// `rate`, `realtime` or `lockstep`.
    pub mode: String,
    /// Tick period (ns); 0 in lock-step.
    pub period_ns: u64,
    /// Deadline after each tick's due time, as a fraction of the period.
    pub deadline_fraction: f64,
    /// Deadline after each tick's due time (ns): `deadline_fraction · period_ns`.
    pub deadline_ns: u64,
    /// Ticks the run is planned to have.
    pub steps_planned: u64,
    /// Consecutive misses before the safe command.
    pub safe_after: u32,
}

/// What one process of a run is running.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(default)]
pub struct RunDescription {
    /// Who describes itself.
    pub role: Role,
    /// Its process id.
    pub pid: u32,
    /// Version of the crate that built it.
    pub crate_version: String,
    /// iceoryx2 instance.
    pub instance: String,
    /// The scenario as TOML text (source; the controller's own copy otherwise).
    pub scenario_toml: String,
    /// The vessel file as TOML text.
    pub vessel_toml: String,
    /// The clock (source only).
    pub pacing: Option<PacingDescription>,
    /// Controller name (`arma`, `pid`; controller only).
    pub controller: String,
    /// Further settings (a JSON object: horizon, search, busy-poll, …).
    pub settings: serde_json::Value,
    /// The real-time knobs as applied (or refused) in this process.
    pub realtime: RtReport,
}

impl RunDescription {
    /// A description of this process (pid and crate version filled in).
    pub fn new(role: Role, instance: &str) -> Self {
        Self {
            role,
            pid: std::process::id(),
            crate_version: env!("CARGO_PKG_VERSION").to_string(),
            instance: instance.to_string(),
            settings: serde_json::Value::Object(Default::default()),
            ..Self::default()
        }
    }
}

/// The blackboard value: a description as JSON, `len` bytes of `bytes`.
#[derive(Clone, Copy, ZeroCopySend)]
#[type_name("dp::DescriptionPayload/v1")]
#[repr(C)]
pub struct DescriptionPayload {
    /// Bytes used (≤ [`MAX_DESCRIPTION_BYTES`]).
    pub len: u32,
    /// Reserved, zero.
    pub reserved: u32,
    /// The JSON text.
    pub bytes: [u8; MAX_DESCRIPTION_BYTES],
}

impl core::fmt::Debug for DescriptionPayload {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        write!(f, "DescriptionPayload {{ len: {} }}", self.len)
    }
}

impl DescriptionPayload {
    /// Encodes `d` as JSON into a payload.
    pub fn encode(d: &RunDescription) -> Result<Box<Self>, DescribeError> {
        let json = serde_json::to_vec(d).map_err(DescribeError::Encode)?;
        if json.len() > MAX_DESCRIPTION_BYTES {
            return Err(DescribeError::TooLarge {
                role: d.role.name(),
                bytes: json.len(),
            });
        }
        let mut p = Box::new(Self {
            len: json.len() as u32,
            reserved: 0,
            bytes: [0; MAX_DESCRIPTION_BYTES],
        });
        p.bytes[..json.len()].copy_from_slice(&json);
        Ok(p)
    }

    /// Decodes the JSON; a length beyond the buffer or bad JSON is an error.
    pub fn decode(&self) -> Result<RunDescription, DescribeError> {
        let len = self.len as usize;
        if len > MAX_DESCRIPTION_BYTES {
            return Err(DescribeError::BadLength { len });
        }
        serde_json::from_slice(&self.bytes[..len]).map_err(DescribeError::Decode)
    }
}

/// Run-description failures. None is fatal to a run: a process that cannot describe
/// itself warns and runs on (the launcher's header is the fallback).
#[derive(Debug, thiserror::Error)]
pub enum DescribeError {
    /// The instance name is not usable.
    #[error(transparent)]
    Instance(#[from] InstanceNameError),
    /// The description does not fit the payload.
    #[error("the {role}'s run description is {bytes} bytes, more than the {MAX_DESCRIPTION_BYTES} allowed (scenario or vessel file too large?)")]
    TooLarge {
        /// Role.
        role: &'static str,
        /// Encoded size.
        bytes: usize,
    },
    /// JSON encoding failed.
    #[error("cannot encode the run description: {0}")]
    Encode(#[source] serde_json::Error),
    /// The payload's JSON does not decode.
    #[error("run description does not decode: {0}")]
    Decode(#[source] serde_json::Error),
    /// The payload's length field is beyond the buffer.
    #[error("run description length {len} exceeds {MAX_DESCRIPTION_BYTES} bytes")]
    BadLength {
        /// The length found.
        len: usize,
    },
    /// The service name is not valid for iceoryx2.
    #[error("{service}: invalid service name")]
    Name {
        /// Service name.
        service: String,
    },
    /// Creating the blackboard failed.
    #[error("{service}: cannot create the description service: {source:?}")]
    Create {
        /// Service name.
        service: String,
        /// iceoryx2's error.
        #[source]
        source: BlackboardCreateError,
    },
    /// Opening the blackboard failed.
    #[error("{service}: cannot open the description service: {source:?}")]
    Open {
        /// Service name.
        service: String,
        /// iceoryx2's error.
        #[source]
        source: BlackboardOpenError,
    },
    /// Creating the writer failed (another process describes this role?).
    #[error("{service}: cannot write the description (another process of this role running on the instance?): {source:?}")]
    Writer {
        /// Service name.
        service: String,
        /// iceoryx2's error.
        #[source]
        source: WriterCreateError,
    },
    /// The writer's entry could not be had.
    #[error("{service}: description entry: {source}")]
    WriterEntry {
        /// Service name.
        service: String,
        /// iceoryx2's error.
        #[source]
        source: EntryHandleMutError,
    },
    /// Creating the reader failed.
    #[error("{service}: cannot read the description: {source:?}")]
    Reader {
        /// Service name.
        service: String,
        /// iceoryx2's error.
        #[source]
        source: ReaderCreateError,
    },
    /// The reader's entry could not be had (a different payload layout).
    #[error(
        "{service}: description entry: {source} (a process built with another description layout?)"
    )]
    ReaderEntry {
        /// Service name.
        service: String,
        /// iceoryx2's error.
        #[source]
        source: EntryHandleError,
    },
}

/// A published description; keep it alive as long as the process runs.
pub struct Describer {
    entry: EntryHandleMut<Svc, u32, DescriptionPayload>,
    _writer: Writer<Svc, u32>,
    _service: BlackboardFactory<Svc, u32>,
}

impl core::fmt::Debug for Describer {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str("Describer")
    }
}

impl Describer {
    /// Replaces the description (e.g. once real-time settings are known). Not for the
    /// hot path: it copies the whole payload.
    pub fn update(&self, d: &RunDescription) -> Result<(), DescribeError> {
        let p = DescriptionPayload::encode(d)?;
        self.entry.update_with_copy(*p);
        Ok(())
    }
}

fn iox_name(instance: &str, topic: Topic) -> Result<(String, ServiceName), DescribeError> {
    let name = service_name(instance, topic)?;
    let sname: ServiceName = name.as_str().try_into().map_err(|_| DescribeError::Name {
        service: name.clone(),
    })?;
    Ok((name, sname))
}

/// Publishes `d` on its role's description service of `d.instance`, creating the service
/// (or taking over one left by a dead process of the same role).
pub fn publish(node: &IpcNode, d: &RunDescription) -> Result<Describer, DescribeError> {
    let payload = DescriptionPayload::encode(d)?;
    let (name, sname) = iox_name(&d.instance, d.role.topic())?;
    let created = node
        .service_builder(&sname)
        .blackboard_creator::<u32>()
        .max_readers(8)
        .add::<DescriptionPayload>(KEY, *payload)
        .create();
    let service = match created {
        Ok(s) => s,
        Err(BlackboardCreateError::AlreadyExists) => node
            .service_builder(&sname)
            .blackboard_opener::<u32>()
            .open()
            .map_err(|source| DescribeError::Open {
                service: name.clone(),
                source,
            })?,
        Err(source) => {
            return Err(DescribeError::Create {
                service: name,
                source,
            })
        }
    };
    let writer = service
        .writer_builder()
        .create()
        .map_err(|source| DescribeError::Writer {
            service: name.clone(),
            source,
        })?;
    let entry =
        writer
            .entry::<DescriptionPayload>(&KEY)
            .map_err(|source| DescribeError::WriterEntry {
                service: name.clone(),
                source,
            })?;
    entry.update_with_copy(*payload);
    Ok(Describer {
        entry,
        _writer: writer,
        _service: service,
    })
}

/// A description published on a node of its own (for a process whose ports are opened
/// elsewhere); dropping it withdraws the description.
#[derive(Debug)]
pub struct Published {
    /// The publication (update it if the description changes).
    pub describer: Describer,
    _node: IpcNode,
}

/// Publishes `d` on a node of its own; on failure prints a warning naming the cause and
/// returns `None` (the run goes on, described by its launcher's header only).
pub fn publish_or_warn(d: &RunDescription) -> Option<Published> {
    let name = format!("{}-describe", d.role.name());
    let node = match crate::ipc::node(&name) {
        Ok(n) => n,
        Err(e) => {
            crate::errln!(
                "warning: {}: run description not published: {e}",
                d.role.name()
            );
            return None;
        }
    };
    match publish(&node, d) {
        Ok(describer) => Some(Published {
            describer,
            _node: node,
        }),
        Err(e) => {
            crate::errln!(
                "warning: {}: run description not published: {e}",
                d.role.name()
            );
            None
        }
    }
}

/// Reads the description on `topic` ([`Topic::SourceDescription`] or
/// [`Topic::ControllerDescription`]) of `instance`: `None` while no process publishes one.
pub fn read(
    node: &IpcNode,
    instance: &str,
    topic: Topic,
) -> Result<Option<RunDescription>, DescribeError> {
    let (name, sname) = iox_name(instance, topic)?;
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
            return Err(DescribeError::Open {
                service: name,
                source,
            })
        }
    };
    let reader = service
        .reader_builder()
        .create()
        .map_err(|source| DescribeError::Reader {
            service: name.clone(),
            source,
        })?;
    let entry =
        reader
            .entry::<DescriptionPayload>(&KEY)
            .map_err(|source| DescribeError::ReaderEntry {
                service: name.clone(),
                source,
            })?;
    let value = entry.get();
    value.decode().map(Some)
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

    fn plant_description(instance: &str) -> RunDescription {
        let mut d = RunDescription::new(Role::Plant, instance);
        d.scenario_toml = "[scenario]\nname = \"x\"\n".into();
        d.pacing = Some(PacingDescription {
            mode: "rate".into(),
            period_ns: 5_000_000,
            deadline_fraction: 0.8,
            deadline_ns: 4_000_000,
            steps_planned: 100,
            safe_after: 5,
        });
        d.realtime.pinned = Some(Ok(1));
        d.realtime.fifo = Some(Err("EPERM".into()));
        d
    }

    /// Catches a description that does not survive the payload (lost fields, wrong
    /// length handling) and a corrupt length field read past the buffer.
    #[test]
    fn a_description_round_trips_through_its_payload() {
        let d = plant_description("x");
        let p = DescriptionPayload::encode(&d).unwrap();
        assert_eq!(p.decode().unwrap(), d);
        let mut bad = *p;
        bad.len = u32::MAX;
        assert!(matches!(bad.decode(), Err(DescribeError::BadLength { .. })));
        bad.len = 3;
        assert!(matches!(bad.decode(), Err(DescribeError::Decode(_))));
    }

    /// Catches an oversized description being cut (it must be refused, naming the role).
    #[test]
    fn an_oversized_description_is_refused() {
        let mut d = plant_description("x");
        d.scenario_toml = "#".repeat(MAX_DESCRIPTION_BYTES);
        let e = DescriptionPayload::encode(&d).unwrap_err();
        assert!(e.to_string().contains("plant"), "{e}");
    }

    /// Catches the late-reader case the blackboard is for: a reader that opens the
    /// service after the description was published still gets it, sees updates, and
    /// sees nothing once the describing process has gone.
    #[test]
    fn a_reader_started_after_the_publisher_gets_the_description() {
        let inst = unique("describe");
        let pub_node = crate::ipc::node("t-describe-pub").unwrap();
        let read_node = crate::ipc::node("t-describe-read").unwrap();
        assert_eq!(
            read(&read_node, &inst, Topic::SourceDescription).unwrap(),
            None
        );
        let mut d = plant_description(&inst);
        let describer = publish(&pub_node, &d).unwrap();
        let got = read(&read_node, &inst, Topic::SourceDescription).unwrap();
        assert_eq!(got.as_ref(), Some(&d));
        assert_eq!(
            read(&read_node, &inst, Topic::ControllerDescription).unwrap(),
            None
        );
        d.realtime.mlock = Some(Ok(()));
        describer.update(&d).unwrap();
        let got = read(&read_node, &inst, Topic::SourceDescription).unwrap();
        assert_eq!(got.and_then(|g| g.realtime.mlock), Some(Ok(())));
        drop(describer);
        assert_eq!(
            read(&read_node, &inst, Topic::SourceDescription).unwrap(),
            None
        );
    }
}
