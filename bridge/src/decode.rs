//! The offline decoder: an NMEA file → one record per accepted sentence (the assembled
//! state after it) and a final summary of the line counters.
//!
//! The clock is the file's own ([`FileClock`]: seconds since its first fix time), so
//! staleness is judged as the bridge would have judged it live. Records, in JSON mode
//! one object per line:
//!
//! `{"t", "sentence", "lat", "lon", "x", "y", "heading_deg", "rot_deg_min", "sog_kn",
//! "cog_deg", "valid", "degraded", "reasons"}` (values not yet received are `null`), then
//! `{"summary": true, "lines", "accepted", "bad_checksum", "bad_tag_checksum",
//! "missing_checksum", "malformed", "overlong", "unsupported", "invalid_status",
//! "comments", "over_nominal", "unchecked", "resynced", "skipped_bytes", "tagged"}`.

use std::io::{BufRead, Read, Write};
use std::path::Path;

use serde::Serialize;
use shared::sample::state_flags;

use crate::config::BridgeConfig;
use crate::geo::LatLon;
use crate::io::FileClock;
use crate::nmea::line::ChecksumPolicy;
use crate::nmea::{Counters, Reader};
use crate::state::{reason, StateAssembler};

/// Decoder options.
#[derive(Debug, Clone, Copy, Default)]
pub struct DecodeOptions {
    /// One JSON object per line instead of text columns.
    pub json: bool,
    /// The local frame's datum (default: the first valid fix).
    pub datum: Option<LatLon>,
    /// Missing-checksum policy.
    pub policy: ChecksumPolicy,
}

/// A decoder failure.
#[derive(Debug, thiserror::Error)]
pub enum DecodeError {
    /// The file cannot be opened or read (bad input: exit code 2).
    #[error("cannot read {path}: {source}")]
    Read {
        /// The path.
        path: String,
        /// Why.
        source: std::io::Error,
    },
    /// Writing the output failed (a closed pipe is reported as such, to exit quietly).
    #[error("cannot write output: {0}")]
    Write(std::io::Error),
}

impl DecodeError {
    /// The output's reader went away (`| head`): not a failure.
    pub fn is_broken_pipe(&self) -> bool {
        matches!(self, DecodeError::Write(e) if e.kind() == std::io::ErrorKind::BrokenPipe)
    }
}

#[derive(Serialize)]
struct Record<'a> {
    t: f64,
    sentence: &'a str,
    lat: Option<f64>,
    lon: Option<f64>,
    x: Option<f64>,
    y: Option<f64>,
    heading_deg: Option<f64>,
    rot_deg_min: Option<f64>,
    sog_kn: Option<f64>,
    cog_deg: Option<f64>,
    valid: bool,
    degraded: bool,
    reasons: Vec<&'static str>,
}

#[derive(Serialize)]
struct Summary {
    summary: bool,
    #[serde(flatten)]
    counters: Counters,
}

fn opt(v: Option<f64>, decimals: usize) -> String {
    v.map_or_else(|| "-".to_string(), |v| format!("{v:.decimals$}"))
}

/// Decodes `path`, writing records and the summary to `out`; notices go to `notices`.
pub fn decode_file(
    path: &Path,
    opts: DecodeOptions,
    out: &mut impl Write,
    notices: &mut impl Write,
) -> Result<Counters, DecodeError> {
    let read_err = |source| DecodeError::Read {
        path: path.display().to_string(),
        source,
    };
    let file = std::fs::File::open(path).map_err(read_err)?;
    let mut input = std::io::BufReader::new(file);
    let mut reader = Reader::new(opts.policy);
    let mut state = StateAssembler::new(BridgeConfig::default(), opts.datum, 0);
    let mut clock = FileClock::default();
    let mut seq = 0u64;
    if !opts.json {
        writeln!(
            out,
            "{:>9} {:<7} {:>12} {:>13} {:>10} {:>10} {:>7} {:>8} {:>6} {:>6} valid",
            "t_s", "sent", "lat", "lon", "x_m", "y_m", "hdg", "rot", "sog", "cog"
        )
        .map_err(DecodeError::Write)?;
    }
    let mut em = Emitter {
        json: opts.json,
        state: &mut state,
        clock: &mut clock,
        seq: &mut seq,
        err: None,
    };
    let mut buf = Vec::with_capacity(8192);
    loop {
        buf.clear();
        let n = input
            .by_ref()
            .take(8192)
            .read_until(b'\n', &mut buf)
            .map_err(read_err)?;
        if n == 0 {
            break;
        }
        reader.feed(&buf, &mut |d| em.emit(&d, out));
        if let Some(notice) = reader.take_notice() {
            let _ = writeln!(notices, "sensor-bridge: {}", notice.text());
        }
        if let Some(e) = em.err.take() {
            return Err(DecodeError::Write(e));
        }
    }
    reader.finish(&mut |d| em.emit(&d, out));
    if let Some(e) = em.err.take() {
        return Err(DecodeError::Write(e));
    }
    let c = reader.counters();
    if opts.json {
        serde_json::to_writer(
            &mut *out,
            &Summary {
                summary: true,
                counters: c,
            },
        )
        .map_err(|e| DecodeError::Write(e.into()))?;
        writeln!(out).map_err(DecodeError::Write)?;
    } else {
        writeln!(
            out,
            "lines {} accepted {} bad_checksum {} bad_tag_checksum {} missing_checksum {} \
             malformed {} overlong {} unsupported {} invalid_status {} comments {} \
             over_nominal {} unchecked {} resynced {} skipped_bytes {} tagged {}",
            c.lines,
            c.accepted,
            c.bad_checksum,
            c.bad_tag_checksum,
            c.missing_checksum,
            c.malformed,
            c.overlong,
            c.unsupported,
            c.invalid_status,
            c.comments,
            c.over_nominal,
            c.unchecked,
            c.resynced,
            c.skipped_bytes,
            c.tagged
        )
        .map_err(DecodeError::Write)?;
    }
    out.flush().map_err(DecodeError::Write)?;
    Ok(c)
}

struct Emitter<'a> {
    json: bool,
    state: &'a mut StateAssembler,
    clock: &'a mut FileClock,
    seq: &'a mut u64,
    err: Option<std::io::Error>,
}

impl Emitter<'_> {
    fn emit(&mut self, d: &crate::nmea::sentences::Decoded, out: &mut impl Write) {
        if self.err.is_some() {
            return;
        }
        if let Some(t) = d.utc_s {
            self.clock.observe(t);
        }
        let t = self.clock.now();
        let now_ns = (t * 1e9) as u64;
        self.state.apply(d, now_ns);
        self.state.sample_at(now_ns, *self.seq);
        *self.seq += 1;
        let a = self.state.assessment();
        let l = self.state.latest();
        let name = d.name();
        let valid = a.flags & state_flags::VALID != 0;
        let r = if self.json {
            let rec = Record {
                t,
                sentence: &name,
                lat: l.lat_deg,
                lon: l.lon_deg,
                x: l.x,
                y: l.y,
                heading_deg: l.heading_deg,
                rot_deg_min: l.rot_deg_min,
                sog_kn: l.sog_kn,
                cog_deg: l.cog_deg,
                valid,
                degraded: a.flags & state_flags::DEGRADED != 0,
                reasons: reason::names(a.reasons & !reason::BENIGN),
            };
            serde_json::to_writer(&mut *out, &rec)
                .map_err(std::io::Error::from)
                .and_then(|_| out.write_all(b"\n"))
        } else {
            writeln!(
                out,
                "{:>9.2} {:<7} {:>12} {:>13} {:>10} {:>10} {:>7} {:>8} {:>6} {:>6} {}",
                t,
                name,
                opt(l.lat_deg, 7),
                opt(l.lon_deg, 7),
                opt(l.x, 2),
                opt(l.y, 2),
                opt(l.heading_deg, 2),
                opt(l.rot_deg_min, 1),
                opt(l.sog_kn, 2),
                opt(l.cog_deg, 1),
                if valid { "yes" } else { "no" }
            )
        };
        if let Err(e) = r {
            self.err = Some(e);
        }
    }
}
