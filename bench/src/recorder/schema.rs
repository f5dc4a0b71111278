//! The run log's on-disk schema: magic, format version, the header, the record kinds,
//! the record framing, and the errors of reading and writing them.
//!
//! # File format (version 6)
//!
//! ```text
//! b"DPLOG"                      5 bytes magic
//! u16 little endian             format version (FORMAT_VERSION = 6)
//! u32 LE length                 header length n
//! n bytes postcard              Header
//! u32 LE CRC-32                 of the length and the header bytes
//! frame                         Record      (repeated)
//! frame                         Record::End (trailer, written on a clean stop)
//!
//! frame = RECORD_SYNC (4 bytes) | u32 LE length n | n bytes postcard | u32 LE CRC-32
//!         (the CRC covers the length and the postcard bytes)
//! ```
//!
//! The CRC (CRC-32/ISO-HDLC, as zlib and gzip compute it) makes a changed byte a bad
//! record instead of a silently changed value; the sync marker lets the reader find the
//! next record after a bad one (see `reader`).
//!
//! Postcard encodes struct fields and enum variants by position. The samples of
//! `shared` are written as they are (they derive serde; their field order is the wire
//! order, so reordering a sample's fields is a format change). **Append** new [`Record`]
//! variants and [`LogTopic`] values at the end only, and bump [`FORMAT_VERSION`] for
//! any change to the types here or to the samples.
//!
//! # Versions
//!
//! * 2: header, the four samples, `Dropped`, `SeqGap`, `End`.
//! * 3: adds [`Record::Description`] (a process's run description as JSON).
//! * 4: a CRC-32 after the header and a sync marker and CRC-32 around every record; the
//!   state sample's per-quantity contract (`StateSample/v2`: `missing`, `held`, the
//!   ages, GNSS quality, time source). Versions 2 and 3 have no checksums and the old
//!   state layout, so this build refuses them with [`RunLogError::BadVersion`], which
//!   names the version found and the one read.
//! * 5: late command receipts in the tick sample (`TickSample/v3`: `late_seq`,
//!   `late_recv_ns`) and preemption evidence in the timing sample (`TimingSample/v3`).
//!   Version 4 has the old layouts and is refused the same way.
//! * 6: the pre-spin knob (`--pre-spin-us`) in the real-time settings of the header
//!   ([`RealtimeSettings::pre_spin`]) and of each process's report (`RtReport`, inside
//!   [`Record::Description`]). Version 5 has the old layouts and is refused the same way.

use serde::{Deserialize, Serialize};

use shared::describe::{Role, RunDescription};
use shared::rt::RtReport;
use shared::{CommandSample, StateSample, TickSample, TimingSample};

/// Magic bytes at the start of every run log.
pub const MAGIC: &[u8; 5] = b"DPLOG";
/// The format version this build writes.
pub const FORMAT_VERSION: u16 = 6;
/// The format versions this build reads.
pub const READABLE_VERSIONS: std::ops::RangeInclusive<u16> = 6..=6;
/// The four bytes in front of every record (since version 4): where the reader picks up again
/// after a bad record.
pub const RECORD_SYNC: [u8; 4] = [0xD7, 0x5C, 0xA9, 0x3E];
/// Bytes a record's framing adds to its postcard body: sync, length, CRC.
pub const FRAME_OVERHEAD: usize = 12;
/// Largest header accepted (bytes): a scenario and a config, far below this.
pub const MAX_HEADER_LEN: u32 = 16 << 20;
/// Largest record accepted (bytes); sample records are ~100 bytes, descriptions a few kB.
pub const MAX_RECORD_LEN: u32 = 1 << 20;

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
    #[error(
        "{path}: run log format version {found}; this build reads version {} only (a log from {})",
        FORMAT_VERSION,
        if *found > FORMAT_VERSION {
            "a newer build: read it with that build"
        } else {
            "an older build: read it with that build"
        }
    )]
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
    /// A value could not be encoded.
    #[error("{path}: cannot encode: {detail}")]
    Encode {
        /// File.
        path: String,
        /// postcard's message.
        detail: String,
    },
}

/// One real-time knob as the run applied it (or not).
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

    /// A knob from one process's report entry (`None` = not asked).
    pub fn from_result<T: std::fmt::Display>(r: &Option<Result<T, String>>) -> Self {
        match r {
            None => Self::off(),
            Some(Ok(v)) => Self::applied(v.to_string()),
            Some(Err(e)) => Self::refused(e.clone()),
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
    /// The pre-spin before each due time (plant) and expected state (controller).
    pub pre_spin: Knob,
}

impl RealtimeSettings {
    /// The run's settings from what the state source (`plant`) and the controller each
    /// reported applying: a knob is applied when every process that asked for it got it,
    /// else refused with both processes' outcome.
    pub fn from_reports(plant: Option<&RtReport>, ctl: Option<&RtReport>) -> Self {
        let both = |f: &dyn Fn(&RtReport) -> Knob| -> Knob {
            let p = plant.map(f).unwrap_or_default();
            let c = ctl.map(f).unwrap_or_default();
            match (p.requested, c.requested) {
                (false, false) => Knob::default(),
                _ if p.applied && c.applied => {
                    Knob::applied(format!("plant {}, controller {}", p.detail, c.detail))
                }
                _ => Knob::refused(format!(
                    "plant: {}; controller: {}",
                    p.summary(),
                    c.summary()
                )),
            }
        };
        Self {
            pinned: both(&|r| Knob::from_result(&r.pinned)),
            fifo: both(&|r| Knob::from_result(&r.fifo)),
            mlock: both(&|r| {
                Knob::from_result(
                    &r.mlock
                        .as_ref()
                        .map(|x| x.as_ref().map(|_| "mlockall").map_err(|e| e.clone())),
                )
            }),
            busy_poll: if ctl.is_some_and(|c| c.busy_poll) {
                Knob::applied("controller")
            } else {
                Knob::default()
            },
            pre_spin: {
                let us = |r: Option<&RtReport>| r.and_then(|r| r.pre_spin_us);
                match (us(plant), us(ctl)) {
                    (None, None) => Knob::default(),
                    (p, c) => {
                        let say =
                            |v: Option<u32>| v.map_or("off".to_string(), |u| format!("{u} µs"));
                        Knob::applied(format!("plant {}, controller {}", say(p), say(c)))
                    }
                }
            },
        }
    }
}

/// The run log's header: what was run, how, with which build.
///
/// The launcher writes it as JSON for `bench logger --header FILE`; missing JSON fields
/// take their defaults, and the logger fills `format_version`, `crate_version` and
/// `created_unix_s` itself when they are unset. The processes' own run descriptions
/// ([`Record::Description`]) are folded into it by the reader
/// ([`Header::apply_descriptions`]) and take precedence over what the launcher wrote.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(default)]
pub struct Header {
    /// Format version of the file (= [`FORMAT_VERSION`] when written).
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
    /// Free-form configuration (JSON text) for provenance; `vessel_toml` in it is the
    /// vessel file the report uses.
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

    /// Folds the processes' run descriptions (in log order; the last of each role wins)
    /// into the header: the state source's scenario, vessel and pacing, the controller's
    /// name and settings, and the real-time settings both applied. A field a description
    /// leaves empty keeps the launcher's value.
    pub fn apply_descriptions(&mut self, descriptions: &[RunDescription]) {
        let last = |f: &dyn Fn(Role) -> bool| descriptions.iter().rev().find(|d| f(d.role));
        let source = last(&|r| matches!(r, Role::Plant | Role::Bridge));
        let ctl = last(&|r| r == Role::Controller);
        let mut config: serde_json::Map<String, serde_json::Value> =
            serde_json::from_str(&self.config).unwrap_or_default();
        if let Some(s) = source {
            if !s.scenario_toml.trim().is_empty() {
                self.scenario_toml = s.scenario_toml.clone();
            }
            if let Some(p) = &s.pacing {
                if !p.mode.is_empty() {
                    self.mode = p.mode.clone();
                }
                self.period_ns = p.period_ns;
                self.deadline_ns = p.deadline_ns;
                self.steps_planned = p.steps_planned;
                config.insert("deadline_fraction".into(), p.deadline_fraction.into());
                config.insert("safe_after".into(), p.safe_after.into());
            }
            config.insert("source".into(), s.role.name().into());
            config.insert("source_pid".into(), s.pid.into());
        }
        if let Some(c) = ctl {
            if !c.controller.is_empty() {
                self.controller = c.controller.clone();
            }
            if self.scenario_toml.trim().is_empty() && !c.scenario_toml.trim().is_empty() {
                self.scenario_toml = c.scenario_toml.clone();
            }
            config.insert("controller_settings".into(), c.settings.clone());
            config.insert("controller_pid".into(), c.pid.into());
        }
        let vessel = source
            .map(|s| &s.vessel_toml)
            .filter(|v| !v.trim().is_empty())
            .or(ctl.map(|c| &c.vessel_toml).filter(|v| !v.trim().is_empty()));
        if let Some(v) = vessel {
            config.insert("vessel_toml".into(), v.clone().into());
        }
        if source.is_some() || ctl.is_some() {
            self.realtime = RealtimeSettings::from_reports(
                source.map(|s| &s.realtime),
                ctl.map(|c| &c.realtime),
            );
            self.config = serde_json::Value::Object(config).to_string();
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

/// One entry of the record stream. Append new variants at the end only.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum Record {
    /// A state sample.
    State(StateSample),
    /// A command sample.
    Command(CommandSample),
    /// A timing sample.
    Timing(TimingSample),
    /// A tick sample.
    Tick(TickSample),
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
    /// A process's run description ([`shared::describe::RunDescription`]) as JSON,
    /// written when the logger first sees it or sees it change (version 3).
    Description {
        /// The JSON text.
        json: String,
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

#[cfg(test)]
mod tests {
    use super::*;
    use shared::describe::PacingDescription;

    /// Catches a partial JSON header (as the launcher writes it) no longer defaulting
    /// its missing fields, and knob summaries changing wording.
    #[test]
    fn header_reads_from_partial_json_and_knobs_summarise() {
        let h: Header = serde_json::from_str(r#"{"instance":"x","mode":"lockstep"}"#).unwrap();
        assert_eq!(h.mode, "lockstep");
        assert_eq!(h.format_version, 0);
        assert_eq!(Knob::applied("cpu 1").summary(), "yes (cpu 1)");
        assert_eq!(Knob::refused("EPERM").summary(), "REFUSED: EPERM");
        assert_eq!(Knob::off().summary(), "no");
    }

    /// Catches a description not reaching the header (scenario, pacing, controller,
    /// vessel, real-time settings) or overriding a launcher field with an empty value.
    #[test]
    fn descriptions_fill_the_header_and_the_last_of_each_role_wins() {
        let mut h = Header::new("x");
        h.controller = "launcher-said".into();
        h.config = r#"{"horizon":3}"#.into();
        let mut plant = RunDescription::new(Role::Plant, "x");
        plant.scenario_toml = "[scenario]\nname = \"old\"\n".into();
        let mut plant2 = plant.clone();
        plant2.scenario_toml = "[scenario]\nname = \"new\"\n".into();
        plant2.vessel_toml = "[vessel]\n".into();
        plant2.pacing = Some(PacingDescription {
            mode: "rate".into(),
            period_ns: 1_000_000,
            deadline_fraction: 0.8,
            deadline_ns: 800_000,
            steps_planned: 42,
            safe_after: 5,
        });
        plant2.realtime.pinned = Some(Ok(0));
        let mut ctl = RunDescription::new(Role::Controller, "x");
        ctl.controller = "arma".into();
        ctl.realtime.pinned = Some(Err("EINVAL".into()));
        ctl.realtime.busy_poll = true;
        h.apply_descriptions(&[plant, ctl, plant2]);
        assert!(h.scenario_toml.contains("new"));
        assert_eq!(
            (h.mode.as_str(), h.period_ns, h.deadline_ns, h.steps_planned),
            ("rate", 1_000_000, 800_000, 42)
        );
        assert_eq!(h.controller, "arma");
        let cfg: serde_json::Value = serde_json::from_str(&h.config).unwrap();
        assert_eq!(cfg["vessel_toml"], "[vessel]\n");
        assert_eq!(cfg["horizon"], 3, "the launcher's config is kept");
        assert!(!h.realtime.pinned.applied && h.realtime.pinned.requested);
        assert!(h.realtime.pinned.detail.contains("EINVAL"));
        assert!(h.realtime.busy_poll.applied);
        // No descriptions: the launcher's header as it was.
        let mut bare = Header::new("x");
        bare.controller = "pid".into();
        let before = bare.clone();
        bare.apply_descriptions(&[]);
        assert_eq!(bare, before);
    }
}
