//! The NMEA 0183 sensor bridge: what replaces the simulated plant on a real vessel.
//!
//! * [`nmea`]: framing, checksums, resynchronisation and IEC 61162-450 TAG blocks
//!   ([`nmea::line`]), sentence parsers ([`nmea::sentences`]; RMC/VTG/VHW/HDT through
//!   the `nmea` crate, GGA/GNS/GLL and THS/HDG/ROT/VBW/RSA here), ROR/TRC encoders
//!   ([`nmea::encode`]), and the counting [`nmea::Reader`].
//! * [`geo`]: latitude/longitude ↔ local metres about a datum (WGS-84).
//! * [`state`]: the latest value and age of each quantity → a `StateSample`, with
//!   staleness and frozen-value checks; positions and headings per reference.
//! * [`select`]: several GNSS receivers and gyros: voting, rejection, selection.
//! * [`config`]: the limits, validated.
//! * [`command`]: a controller command → ROR + TRC sentences.
//! * [`io`]: line sources (UDP, TCP, file replay) on a reader thread with a lock-free
//!   handoff, and the UDP command sink.
//! * [`source`]: the bridge as a tick loop's state source (`state`, `apply`).
//! * [`decode`]: the offline decoder behind `sensor-bridge decode`.
//! * [`cli`]: the `sensor-bridge` command line.
//!
//! Depends on `shared` only: the plant's tick loop uses it as a state source.

pub mod cli;
pub mod clock;
pub mod command;
pub mod config;
pub mod decode;
pub mod geo;
pub mod hold;
pub mod io;
pub mod nmea;
pub mod select;
pub mod serve;
pub mod source;
pub mod state;

pub use config::BridgeConfig;
pub use source::{NmeaSource, NmeaSourceOptions};
pub use state::StateAssembler;
