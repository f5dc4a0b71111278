//! `sensor-bridge monitor`: run the bridge's input half live and print the assembled
//! `StateSample` at a fixed rate (one JSON object per tick, then the line counters).
//! For checking a sensor feed or a recording before the bridge drives a controller.

use std::io::Write;
use std::time::{Duration, Instant};

use clap::Args;
use serde_json::json;
use shared::cli::CliError;
use shared::sample::state_flags;

use crate::config::BridgeConfig;
use crate::geo::LatLon;
use crate::io::{Endpoint, IoError, SourceOptions};
use crate::nmea::line::ChecksumPolicy;
use crate::source::{NmeaSource, NmeaSourceOptions, SourceError};
use crate::state::reason;

/// Arguments of `monitor`.
#[derive(Debug, Args)]
pub struct MonitorArgs {
    /// NMEA input: udp://ADDR:PORT (listen), tcp://HOST:PORT (connect),
    /// serial:DEVICE[?baud=N] (8N1, 4800 baud by default) or file:PATH. Repeatable (at
    /// most 8): redundant receivers and gyros on several ports.
    #[arg(long, value_name = "URL", required = true)]
    pub nmea_in: Vec<String>,
    /// Replay speed of a file input (1 = recorded pace), in (0, 1000000].
    #[arg(long, default_value_t = 1.0)]
    pub replay_speed: f64,
    /// Datum of the local frame, decimal degrees (default: the first valid fix).
    #[arg(long, value_name = "LAT,LON", allow_hyphen_values = true)]
    pub datum: Option<String>,
    /// Samples per second, in (0, 1000].
    #[arg(long, default_value_t = 10.0)]
    pub rate_hz: f64,
    /// Stop after this many seconds (default: at the end of a file, else never).
    #[arg(long)]
    pub duration_s: Option<f64>,
    /// Accept sentences without a `*hh` checksum.
    #[arg(long)]
    pub accept_missing_checksum: bool,
}

fn in_range(field: &str, v: f64, lo: f64, hi: f64) -> Result<f64, CliError> {
    if v.is_finite() && v > lo && v <= hi {
        Ok(v)
    } else {
        Err(CliError::BadInput(format!(
            "{field}: {v} is outside ({lo}, {hi}]"
        )))
    }
}

/// Runs `monitor` until the duration, the end of a file, or a closed stdout.
pub fn run(a: MonitorArgs) -> Result<(), CliError> {
    let speed = in_range("--replay-speed", a.replay_speed, 0.0, 1e6)?;
    let rate = in_range("--rate-hz", a.rate_hz, 0.0, 1000.0)?;
    let duration = a
        .duration_s
        .map(|d| in_range("--duration-s", d, 0.0, 1e7))
        .transpose()?;
    let datum = a
        .datum
        .as_deref()
        .map(LatLon::parse)
        .transpose()
        .map_err(|e| CliError::BadInput(e.to_string()))?;
    let (nmea_in, inputs) = Endpoint::parse_list("--nmea-in", &a.nmea_in)
        .map_err(|e| CliError::BadInput(e.to_string()))?;
    let opts = NmeaSourceOptions {
        nmea_in,
        also_in: inputs,
        commands_out: None,
        datum,
        config: BridgeConfig::default(),
        source: SourceOptions {
            replay_speed: speed,
            policy: if a.accept_missing_checksum {
                ChecksumPolicy::AcceptMissing
            } else {
                ChecksumPolicy::Require
            },
            ..SourceOptions::default()
        },
        talker: *b"AG",
    };
    let origin = shared::clock::monotonic_ns();
    let mut src = NmeaSource::open(opts, origin).map_err(|e| match e {
        SourceError::Io(IoError::Open { .. })
        | SourceError::Io(IoError::Serial { .. })
        | SourceError::Config(_) => CliError::BadInput(e.to_string()),
        other => CliError::Failed(other.to_string()),
    })?;
    let period = Duration::from_secs_f64(1.0 / rate);
    let start = Instant::now();
    let stdout = std::io::stdout();
    let mut out = std::io::BufWriter::new(stdout.lock());
    let mut seq = 0u64;
    loop {
        let due = start + period * u32::try_from(seq).unwrap_or(u32::MAX);
        if let Some(wait) = due.checked_duration_since(Instant::now()) {
            std::thread::sleep(wait);
        }
        let finished = src.input_finished();
        let s = src.state(seq, shared::clock::monotonic_ns());
        let a = src.assessment();
        let rec = json!({
            "seq": s.seq, "t_sim": s.t_sim, "x": s.x, "y": s.y, "psi": s.psi,
            "u": s.u, "v": s.v, "r": s.r, "rudder": s.rudder,
            "valid": s.flags & state_flags::VALID != 0,
            "stale": s.flags & state_flags::STALE != 0,
            "degraded": s.flags & state_flags::DEGRADED != 0,
            "reasons": reason::names(a.reasons & !reason::BENIGN),
        });
        if writeln!(out, "{rec}").and_then(|_| out.flush()).is_err() {
            return Ok(()); // closed pipe: quiet end
        }
        seq += 1;
        let elapsed = start.elapsed().as_secs_f64();
        if finished || duration.is_some_and(|d| elapsed >= d) {
            break;
        }
    }
    let summary = json!({
        "summary": true,
        "counters": src.counters(),
        "references": src.references(),
    });
    let _ = writeln!(out, "{summary}");
    Ok(())
}
