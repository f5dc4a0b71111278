//! The offline decoder: an NMEA file → one record per accepted sentence (the assembled
//! state after it) and a final summary of the line counters.
//!
//! The clock is the file's own ([`FileClock`]: seconds since its first fix time), so
//! staleness is judged as the bridge would have judged it live. Records, in JSON mode
//! one object per line:
//!
//! `{"t", "sentence", "lat", "lon", "x", "y", "heading_deg", "rot_deg_min", "sog_kn",
//! "cog_deg", "valid", "degraded", "reasons", "usable", "missing"}` (values not yet
//! received are `null`; `usable`: the controller acts on this state — [`usable`];
//! `missing`: the quantities with no reading, e.g. `["yaw_rate", "surge", "sway"]` from
//! GNSS + gyro), then `{"summary": true, "lines", "accepted", "bad_checksum",
//! "bad_tag_checksum", "missing_checksum", "malformed", "overlong", "unsupported",
//! "invalid_status", "comments", "over_nominal", "unchecked", "resynced",
//! "skipped_bytes", "tagged", "states", "states_after_first_usable",
//! "usable_after_first_usable", "references"}` (`references`: each position and heading
//! reference's `input`, `talker`, `sentences`, `selected_samples`, `rejected_samples`,
//! `rejections`, `switches_to`, with the switch and ignored totals;
//! [`crate::state::References`]).

use std::io::{BufRead, Read, Write};
use std::path::Path;

use serde::Serialize;
use shared::sample::{quantity, state_flags};
use shared::StateSample;

use crate::config::BridgeConfig;
use crate::geo::LatLon;
use crate::io::FileClock;
use crate::nmea::line::ChecksumPolicy;
use crate::nmea::{Counters, Reader};
use crate::state::{reason, References, StateAssembler};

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
    usable: bool,
    missing: Vec<&'static str>,
}

#[derive(Serialize)]
struct Summary {
    summary: bool,
    #[serde(flatten)]
    counters: Counters,
    #[serde(flatten)]
    usable: UsableCounts,
    /// Per position and heading reference: sentences, states selected and rejected.
    references: References,
}

/// How many decoded states the controller would act on.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize)]
pub struct UsableCounts {
    /// States (one per accepted sentence).
    pub states: u64,
    /// States from the first usable one on (it included).
    pub states_after_first_usable: u64,
    /// Usable states among those.
    pub usable_after_first_usable: u64,
}

/// Whether the controller acts on `s` (`controller::validate`'s flag rules): `VALID`
/// (fresh position and heading), not `DEGRADED`, and not `STALE` unless the `held` mask
/// says which readings are old. What is not measured (rate, speeds through the water)
/// is in `missing` and left to the controller's observer.
pub fn usable(s: &StateSample) -> bool {
    let f = s.flags;
    f & state_flags::VALID != 0
        && s.has(quantity::POSITION)
        && s.has(quantity::HEADING)
        && f & state_flags::DEGRADED == 0
        && (f & state_flags::STALE == 0 || s.held != 0)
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
        usable: UsableCounts::default(),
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
    let u = em.usable;
    let references = em.state.references();
    if opts.json {
        serde_json::to_writer(
            &mut *out,
            &Summary {
                summary: true,
                counters: c,
                usable: u,
                references,
            },
        )
        .map_err(|e| DecodeError::Write(e.into()))?;
        writeln!(out).map_err(DecodeError::Write)?;
    } else {
        writeln!(
            out,
            "lines {} accepted {} bad_checksum {} bad_tag_checksum {} missing_checksum {} \
             malformed {} overlong {} unsupported {} invalid_status {} comments {} \
             over_nominal {} unchecked {} resynced {} skipped_bytes {} tagged {} \
             states {} usable {} of {} after the first usable",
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
            c.tagged,
            u.states,
            u.usable_after_first_usable,
            u.states_after_first_usable
        )
        .map_err(DecodeError::Write)?;
        for (kind, refs) in [
            ("position", &references.position),
            ("heading", &references.heading),
        ] {
            for r in refs {
                writeln!(
                    out,
                    "{kind} reference input {} talker {}: sentences {} selected {} \
                     rejected {} (rejections {}) switches_to {}",
                    r.input,
                    r.talker,
                    r.sentences,
                    r.selected_samples,
                    r.rejected_samples,
                    r.rejections,
                    r.switches_to
                )
                .map_err(DecodeError::Write)?;
            }
        }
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
    usable: UsableCounts,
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
        let sample = self.state.sample_at(now_ns, *self.seq);
        *self.seq += 1;
        let usable = usable(&sample);
        let u = &mut self.usable;
        u.states += 1;
        if usable || u.states_after_first_usable > 0 {
            u.states_after_first_usable += 1;
            u.usable_after_first_usable += u64::from(usable);
        }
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
                usable,
                missing: quantity::names(sample.missing).collect(),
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::nmea::line::checksum;

    fn framed(body: &str) -> String {
        format!("${body}*{:02X}\r\n", checksum(body.as_bytes()))
    }

    /// Catches a GNSS + gyro stream (no rate of turn, no log: most real vessels) decoded
    /// as unusable, or usable without saying what it lacks: after the first fix and
    /// heading every state is `usable`, with `missing` = yaw rate, surge, sway, and the
    /// summary counts them; a state without a heading yet is not usable; and the
    /// summary's per-reference counts missing or wrong.
    #[test]
    fn gnss_and_gyro_alone_make_usable_states_that_list_what_is_missing() {
        let mut text = String::new();
        for k in 0..20u32 {
            // CONSTRUCTED: GGA at 2 Hz (the field layout of the MediaTek line in
            // tests/data), the position moving 0.0001' a fix, and a gyro's HDT after it.
            let lon = 1221.2129 + f64::from(k) * 0.0001;
            let secs = 10.0 + f64::from(k) * 0.5;
            text += &framed(&format!(
                "GNGGA,2011{secs:04.1},5543.5012,N,0{lon:.4},E,1,15,0.77,68.8,M,41.7,M,,"
            ));
            if k > 0 {
                text += &framed(&format!("HEHDT,{:.2},T", 41.87 + f64::from(k) * 0.01));
            }
        }
        let p = std::env::temp_dir().join(format!("bridge-usable-{}.nmea", std::process::id()));
        std::fs::write(&p, text).unwrap();
        let mut out = Vec::new();
        let opts = DecodeOptions {
            json: true,
            ..DecodeOptions::default()
        };
        decode_file(&p, opts, &mut out, &mut std::io::sink()).unwrap();
        std::fs::remove_file(&p).unwrap();
        let lines: Vec<serde_json::Value> = String::from_utf8(out)
            .unwrap()
            .lines()
            .map(|l| serde_json::from_str(l).unwrap())
            .collect();
        let (summary, records) = lines.split_last().unwrap();
        assert_eq!(records[0]["usable"], false, "{}", records[0]);
        let first = records.iter().position(|r| r["usable"] == true).unwrap();
        assert!(records[first..].iter().all(|r| r["usable"] == true));
        assert_eq!(
            records[first]["missing"],
            serde_json::json!(["yaw_rate", "surge", "sway"]),
            "{}",
            records[first]
        );
        assert_eq!(summary["states"], records.len(), "{summary}");
        assert_eq!(
            summary["usable_after_first_usable"],
            records.len() - first,
            "{summary}"
        );
        assert_eq!(
            summary["states_after_first_usable"],
            summary["usable_after_first_usable"]
        );
        // One receiver and one gyro: each a reference, selected in every state after
        // its first sentence, never rejected.
        let refs = &summary["references"];
        let gnss = &refs["position"][0];
        assert_eq!(
            (&gnss["talker"], &gnss["sentences"], &gnss["quality"]),
            (
                &serde_json::json!("GN"),
                &serde_json::json!(20),
                &serde_json::json!("gps")
            ),
            "{refs}"
        );
        assert_eq!(gnss["selected_samples"], records.len(), "{refs}");
        assert_eq!(refs["heading"][0]["talker"], "HE", "{refs}");
        assert_eq!(refs["heading"][0]["rejected_samples"], 0, "{refs}");
        assert_eq!(refs["position_switches"], 0, "{refs}");
    }
}
