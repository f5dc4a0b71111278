//! The offline halves of the `sensor-bridge` command line, one module per subcommand.
//! The binary itself lives in the plant crate (`plant/src/sensor_bridge/`), which adds
//! `run` (the bridge on the plant's tick loop) and dispatches `decode` and `monitor`
//! here:
//!
//! * `decode FILE [--json] [--datum LAT,LON] [--accept-missing-checksum]`: the offline
//!   decoder ([`decode`]).
//! * `monitor --nmea-in URL [--nmea-in URL …] [--replay-speed X] [--datum LAT,LON]
//!   [--rate-hz F] [--duration-s S]`: the live input half, printing the state per tick
//!   ([`monitor`]), then the counters and the per-reference counts.

pub mod decode;
pub mod monitor;
