//! Types and helpers that more than one DP process needs.
//!
//! * [`sample`]: the fixed-layout samples exchanged over iceoryx2 shared memory.
//! * [`fingerprint`]: compile-time layout fingerprints in the samples' type names.
//! * [`service`]: iceoryx2 service names per instance.
//! * [`describe`]: each process's run description, published for the logger.
//! * [`ipc`]: opening the instance's iceoryx2 services with agreed settings.
//! * [`console`]: stdout/stderr writes that count a failure instead of panicking.
//! * [`cli`]: the command-line error and its exit codes, shared by every binary.
//! * [`clock`]: CLOCK_MONOTONIC and thread-CPU clocks in nanoseconds, valid across processes.
//! * [`rt`]: real-time knobs (pinning, SCHED_FIFO, mlockall), absolute sleeps, stop flag.
//! * [`units`]: conversions between SI and the non-dimensional (prime) system of a vessel.
//! * [`config`]: the vessel file (TOML) and its validation.
//! * [`scenario`]: station-keeping scenarios (TOML or built-in).
//!
//! Light dependencies only: this crate is linked by every process.

pub mod alloc_count;
pub mod cli;
pub mod clock;
pub mod config;
pub mod console;
pub mod describe;
pub mod fingerprint;
pub mod heartbeat;
pub mod ipc;
pub mod logstatus;
pub mod rt;
pub mod sample;
pub mod scenario;
pub mod service;
pub mod units;

pub use config::{ConfigError, VesselConfig};
pub use sample::{CommandSample, StateSample, TickSample, TimingSample};
pub use scenario::Scenario;
pub use units::Units;
