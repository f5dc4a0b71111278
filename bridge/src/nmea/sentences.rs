//! What one framed sentence says: the sentence-level parsers.
//!
//! RMC, VTG, VHW and HDT are parsed by the `nmea` crate (AeroRust). GGA, GNS and GLL
//! are parsed here, with gpsd 3.22's validity rules, because the crate gets them wrong
//! or cannot read them: it takes a GGA with no satellites as a fix, rejects a GNS mode
//! field of three or more characters (one per constellation) and an NMEA 2.0 GLL
//! without a mode field, and fails on GGA quality codes above 8. THS, HDG, ROT, VBW and
//! RSA, which it does not cover, are parsed here too. Latitude and longitude are always
//! read from the raw fields by [`lat_lon_fields`] (field widths and minutes checked). Either way the
//! result is one [`Decoded`] (plain data, no heap), or a [`SentenceError`] saying why the
//! sentence gives no usable data: its status/quality/mode field says invalid (or its
//! required fields are empty), its fields do not parse or are out of range, or we do not
//! read its type.
//!
//! Every number is checked finite and in range here: the `nmea` crate's float parser
//! accepts `nan` and `inf`, and its lat/lon parser does not bound degrees or minutes.

use chrono::{NaiveTime, Timelike};
use nmea::ParseResult;

use super::line::{checksum, Frame, TagBlock};

/// The sentence types the bridge reads.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SentenceKind {
    /// GNSS fix data (ours: gpsd's satellite-count and quality rules).
    Gga,
    /// Recommended minimum data (`nmea` crate).
    Rmc,
    /// GNSS fix data, multi-constellation (ours: one mode character per system).
    Gns,
    /// Geographic position (ours: NMEA 2.0 GLL without a mode field too).
    Gll,
    /// Course and speed over ground (`nmea` crate).
    Vtg,
    /// Water speed and heading (`nmea` crate).
    Vhw,
    /// Heading, true (`nmea` crate).
    Hdt,
    /// True heading and status (ours).
    Ths,
    /// Heading, deviation and variation (ours).
    Hdg,
    /// Rate of turn (ours).
    Rot,
    /// Dual ground/water speed (ours).
    Vbw,
    /// Rudder sensor angle (ours).
    Rsa,
    /// Time and date (ours): a clock, no vessel state.
    Zda,
    /// The project's proprietary link timestamp `$PDPTS` (ours).
    Pdpts,
}

impl SentenceKind {
    /// The kind for a three-letter sentence formatter, if we read it.
    pub fn from_formatter(kind: &[u8; 3]) -> Option<Self> {
        Some(match kind {
            b"GGA" => Self::Gga,
            b"RMC" => Self::Rmc,
            b"GNS" => Self::Gns,
            b"GLL" => Self::Gll,
            b"VTG" => Self::Vtg,
            b"VHW" => Self::Vhw,
            b"HDT" => Self::Hdt,
            b"THS" => Self::Ths,
            b"HDG" => Self::Hdg,
            b"ROT" => Self::Rot,
            b"VBW" => Self::Vbw,
            b"RSA" => Self::Rsa,
            b"ZDA" => Self::Zda,
            _ => return None,
        })
    }

    /// The three-letter formatter.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Gga => "GGA",
            Self::Rmc => "RMC",
            Self::Gns => "GNS",
            Self::Gll => "GLL",
            Self::Vtg => "VTG",
            Self::Vhw => "VHW",
            Self::Hdt => "HDT",
            Self::Ths => "THS",
            Self::Hdg => "HDG",
            Self::Rot => "ROT",
            Self::Vbw => "VBW",
            Self::Rsa => "RSA",
            Self::Zda => "ZDA",
            Self::Pdpts => "PTS",
        }
    }

    /// Whether the `nmea` crate parses this type (otherwise this crate does).
    pub fn parsed_by_nmea_crate(self) -> bool {
        matches!(self, Self::Rmc | Self::Vtg | Self::Vhw | Self::Hdt)
    }
}

/// Which sensor a true heading came from, in the bridge's order of preference.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum HeadingSource {
    /// THS (true heading with a mode): preferred.
    Ths,
    /// HDT.
    Hdt,
}

/// How good a fix is, by its GGA quality or FAA mode: worst first, so `Ord` ranks them
/// (RTK fixed > RTK float > differential > autonomous GPS > estimated/manual > unknown).
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Default)]
pub enum FixRank {
    /// A quality code the standard does not define (GGA 9+), or none given.
    #[default]
    Unknown,
    /// Dead reckoning or manual input (GGA 6/7, mode E/M).
    Estimated,
    /// Autonomous GNSS (GGA 1 and 8 (simulator), mode A, or a valid fix without a mode).
    Gps,
    /// Differential or precise (GGA 2 DGPS, 3 PPS; mode D, P).
    Dgps,
    /// RTK float (GGA 5, mode F).
    FloatRtk,
    /// RTK fixed, integer ambiguities (GGA 4, mode R).
    FixedRtk,
}

impl FixRank {
    /// The rank's name in reports.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Unknown => "unknown",
            Self::Estimated => "estimated",
            Self::Gps => "gps",
            Self::Dgps => "dgps",
            Self::FloatRtk => "rtk_float",
            Self::FixedRtk => "rtk_fixed",
        }
    }
}

/// What a fix sentence says of its quality: the rank, and the satellites in use and the
/// HDOP where it gives them (GGA, GNS; RMC and GLL give neither).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct FixQuality {
    /// GGA quality / FAA mode, ranked.
    pub rank: FixRank,
    /// Satellites in use.
    pub satellites: Option<u32>,
    /// Horizontal dilution of precision, when given and in [0, 100].
    pub hdop: Option<f64>,
}

/// The content of one accepted sentence. Angles in degrees, speeds in knots, as sent.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Data {
    /// A position fix (GGA, RMC, GNS, GLL). RMC also carries SOG, COG and variation.
    Fix {
        /// Latitude (deg, north positive).
        lat_deg: f64,
        /// Longitude (deg, east positive).
        lon_deg: f64,
        /// The fix is estimated (dead reckoning) or manual: usable but degraded.
        degraded: bool,
        /// Speed over ground (kn), RMC only.
        sog_kn: Option<f64>,
        /// Course over ground (deg true), RMC only.
        cog_deg: Option<f64>,
        /// Magnetic variation (deg, east positive), RMC only.
        variation_deg: Option<f64>,
        /// What the sentence says of the fix's quality (for choosing between receivers).
        quality: FixQuality,
    },
    /// A true heading (THS, HDT).
    Heading {
        /// Heading (deg true, clockwise from north, in [0, 360)).
        true_deg: f64,
        /// The sentence it came from.
        source: HeadingSource,
        /// THS mode E (estimated) or M (manual): usable but degraded.
        degraded: bool,
    },
    /// A magnetic sensor heading (HDG), to be corrected to true.
    MagneticHeading {
        /// Magnetic sensor heading (deg).
        magnetic_deg: f64,
        /// Deviation (deg, east positive), if given.
        deviation_deg: Option<f64>,
        /// Variation (deg, east positive), if given.
        variation_deg: Option<f64>,
    },
    /// Rate of turn (ROT).
    RateOfTurn {
        /// Degrees per minute, negative = bow turns to port.
        deg_per_min: f64,
    },
    /// Course and speed over ground (VTG).
    CourseOverGround {
        /// Speed over ground (kn).
        sog_kn: Option<f64>,
        /// Course over ground (deg true).
        cog_deg: Option<f64>,
    },
    /// Speed through the water, longitudinal only (VHW).
    WaterSpeed {
        /// Speed through the water (kn).
        stw_kn: f64,
    },
    /// Body-axis speeds (VBW): each pair is `None` when its status is V or it is empty.
    BodySpeeds {
        /// Longitudinal (ahead +) and transverse (starboard +) speed through the water (kn).
        water_kn: Option<(f64, f64)>,
        /// Longitudinal and transverse speed over ground (kn).
        ground_kn: Option<(f64, f64)>,
    },
    /// The link timestamp `$PDPTS,seq,sent_ns`: when the sender wrote it
    /// (CLOCK_MONOTONIC ns on the sender's host; meaningful only on one host).
    LinkStamp {
        /// The sender's sequence number.
        seq: u64,
        /// Send time (ns).
        sent_ns: u64,
    },
    /// The time and date of a ZDA (the time of day is [`Decoded::utc_s`]): a clock for
    /// the readings' source time, no vessel state.
    Time {
        /// Day, month, year as sent (`None` when the date fields are empty).
        date: Option<(u8, u8, u16)>,
    },
    /// Rudder sensor angles (RSA), `None` when the sensor's status is V or empty.
    Rudder {
        /// Starboard (or single) rudder (deg, negative = bow to port).
        starboard_deg: Option<f64>,
        /// Port rudder (deg).
        port_deg: Option<f64>,
    },
}

/// One accepted sentence.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Decoded {
    /// Talker identifier, e.g. `GP`.
    pub talker: [u8; 2],
    /// Sentence type.
    pub kind: SentenceKind,
    /// UTC time of the fix (s since midnight), for sentences that carry one.
    pub utc_s: Option<f64>,
    /// What it says.
    pub data: Data,
    /// The TAG block that came with it (IEC 61162-450 datagrams, recorder files): its
    /// source and UNIX time, for a later use as the reading's source time. Not used by
    /// the state assembly.
    pub tag: Option<TagBlock>,
}

impl Decoded {
    /// `GPGGA`-style name: talker + type.
    pub fn name(&self) -> String {
        format!(
            "{}{}",
            String::from_utf8_lossy(&self.talker),
            self.kind.as_str()
        )
    }
}

/// Why a framed sentence yields no data.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum SentenceError {
    /// A type the bridge does not read.
    #[error("unsupported sentence type")]
    Unsupported,
    /// The fields do not parse, or a value is non-finite or out of range.
    #[error("malformed fields")]
    Malformed,
    /// The status, quality or mode field says the data is invalid, or the required fields
    /// are empty (no data).
    #[error("status/quality/mode invalid or no data")]
    InvalidStatus,
}

type Result<T> = std::result::Result<T, SentenceError>;

/// Parses a framed sentence.
pub fn parse(frame: &Frame<'_>) -> Result<Decoded> {
    if frame.body.starts_with(super::line::PDPTS) {
        return link_stamp(frame);
    }
    let kind = SentenceKind::from_formatter(&frame.kind).ok_or(SentenceError::Unsupported)?;
    let (utc_s, data) = match kind {
        _ if kind.parsed_by_nmea_crate() => parse_with_nmea_crate(frame, kind)?,
        SentenceKind::Gga | SentenceKind::Gns | SentenceKind::Gll => {
            parse_position(frame.fields, kind)?
        }
        SentenceKind::Zda => parse_zda(frame.fields)?,
        _ => (None, parse_ours(frame.fields, kind)?),
    };
    Ok(Decoded {
        talker: frame.talker,
        kind,
        utc_s,
        data,
        tag: frame.tag,
    })
}

/// `$PDPTS,seq,sent_ns`: two unsigned integers.
fn link_stamp(frame: &Frame<'_>) -> Result<Decoded> {
    let mut it = frame.fields.split(',');
    let mut int = || -> Result<u64> {
        let f = it.next().ok_or(SentenceError::Malformed)?;
        if f.is_empty() || !f.bytes().all(|b| b.is_ascii_digit()) {
            return Err(SentenceError::Malformed);
        }
        f.parse().map_err(|_| SentenceError::Malformed)
    };
    let (seq, sent_ns) = (int()?, int()?);
    if it.next().is_some() {
        return Err(SentenceError::Malformed);
    }
    Ok(Decoded {
        talker: frame.talker,
        kind: SentenceKind::Pdpts,
        utc_s: None,
        data: Data::LinkStamp { seq, sent_ns },
        tag: frame.tag,
    })
}

/// Seconds since midnight of a time of day.
fn seconds_of(t: Option<NaiveTime>) -> Option<f64> {
    t.map(|t| f64::from(t.num_seconds_from_midnight()) + f64::from(t.nanosecond()) * 1e-9)
}

/// The crate parses headings and speeds as `f32`: 41.87 becomes 41.869998931884766 as
/// `f64`. Widen through the shortest decimal that round-trips the `f32` (what was sent),
/// on the stack.
fn widen(x: f32) -> f64 {
    use std::fmt::Write as _;
    struct Stack {
        b: [u8; 48],
        n: usize,
    }
    impl std::fmt::Write for Stack {
        fn write_str(&mut self, s: &str) -> std::fmt::Result {
            let end = self.n + s.len();
            self.b
                .get_mut(self.n..end)
                .ok_or(std::fmt::Error)?
                .copy_from_slice(s.as_bytes());
            self.n = end;
            Ok(())
        }
    }
    let mut st = Stack { b: [0; 48], n: 0 };
    if write!(st, "{x}").is_err() {
        return f64::from(x);
    }
    std::str::from_utf8(&st.b[..st.n])
        .ok()
        .and_then(|t| t.parse::<f64>().ok())
        .unwrap_or(f64::from(x))
}

fn opt_f32(v: Option<f32>) -> Result<Option<f64>> {
    match v {
        None => Ok(None),
        Some(x) if x.is_finite() => Ok(Some(widen(x))),
        Some(_) => Err(SentenceError::Malformed),
    }
}

fn in_range(v: f64, lo: f64, hi: f64) -> Result<f64> {
    if v.is_finite() && (lo..=hi).contains(&v) {
        Ok(v)
    } else {
        Err(SentenceError::Malformed)
    }
}

fn opt_range(v: Option<f64>, lo: f64, hi: f64) -> Result<Option<f64>> {
    v.map(|v| in_range(v, lo, hi)).transpose()
}

/// Speeds above this (kn) are taken as corrupt.
const MAX_SPEED_KN: f64 = 100.0;

/// One coordinate in NMEA's fixed-width form: `deg_digits` digits of degrees, two of
/// whole minutes, then an optional `.` and decimal minutes (`ddmm.mmm` for latitude,
/// `dddmm.mmm` for longitude). Minutes must be below 60 and the result at most `max`.
///
/// gpsd 3.22 (`do_lat_lon`) checks none of this: it reads the field as a number and
/// takes the hundreds as degrees, so a longitude sent without its leading zero
/// (`1131.000` for 11°31′) still reads as 11.52° there, and `4875.0` as 48° 75′. The
/// `nmea` crate instead takes a fixed three degree digits and reads the same
/// `1131.000` as 113.02°. A field of the wrong width is ambiguous between those two
/// readings, so it is rejected here as malformed rather than guessed; minutes of 60 or
/// more are rejected too (no receiver sends them; they mean a corrupt field).
fn coordinate(text: &str, deg_digits: usize, max: f64) -> Result<f64> {
    let b = text.as_bytes();
    let int_len = b.iter().position(|&c| c == b'.').unwrap_or(b.len());
    if int_len != deg_digits + 2
        || !b[..int_len].iter().all(u8::is_ascii_digit)
        || !b[int_len..].iter().skip(1).all(u8::is_ascii_digit)
    {
        return Err(SentenceError::Malformed);
    }
    let deg: f64 = text[..deg_digits]
        .parse()
        .map_err(|_| SentenceError::Malformed)?;
    let minutes_text = &text[deg_digits..];
    let minutes: f64 = minutes_text
        .strip_suffix('.')
        .unwrap_or(minutes_text)
        .parse()
        .map_err(|_| SentenceError::Malformed)?;
    if !(0.0..60.0).contains(&minutes) {
        return Err(SentenceError::Malformed);
    }
    in_range(deg + minutes / 60.0, 0.0, max)
}

/// Latitude and longitude from their four fields (`ddmm.mmm,N,dddmm.mmm,E`), signed
/// north and east positive. `Ok(None)` when any of the four is empty (no position, as in
/// gpsd); a coordinate of the wrong width, minutes ≥ 60, a value beyond 90°/180° or a
/// hemisphere other than N/S, E/W is malformed (gpsd 3.22 checks none of this).
pub fn lat_lon_fields(lat: &str, ns: &str, lon: &str, ew: &str) -> Result<Option<(f64, f64)>> {
    if lat.is_empty() || ns.is_empty() || lon.is_empty() || ew.is_empty() {
        return Ok(None);
    }
    let lat_deg = coordinate(lat, 2, 90.0)?;
    let lon_deg = coordinate(lon, 3, 180.0)?;
    let lat_deg = match ns {
        "N" => lat_deg,
        "S" => -lat_deg,
        _ => return Err(SentenceError::Malformed),
    };
    let lon_deg = match ew {
        "E" => lon_deg,
        "W" => -lon_deg,
        _ => return Err(SentenceError::Malformed),
    };
    Ok(Some((lat_deg, lon_deg)))
}

/// [`lat_lon_fields`] on four consecutive fields starting at `first`; no position is
/// [`SentenceError::InvalidStatus`] (no data).
fn lat_lon_at(fields: &str, first: usize) -> Result<(f64, f64)> {
    let mut it = fields.split(',').skip(first);
    let mut next = || it.next().unwrap_or("");
    let (lat, ns, lon, ew) = (next(), next(), next(), next());
    lat_lon_fields(lat, ns, lon, ew)?.ok_or(SentenceError::InvalidStatus)
}

fn normalise_heading(deg: f64) -> Result<f64> {
    let deg = in_range(deg, 0.0, 360.0)?;
    Ok(if deg >= 360.0 { 0.0 } else { deg })
}

/// A position-only fix (GGA, GNS, GLL): time of day, checked lat/lon, no speed or course.
fn position_fix(
    utc_s: Option<f64>,
    (lat_deg, lon_deg): (f64, f64),
    degraded: bool,
    quality: FixQuality,
) -> Result<(Option<f64>, Data)> {
    Ok((
        utc_s,
        Data::Fix {
            lat_deg,
            lon_deg,
            degraded,
            sog_kn: None,
            cog_deg: None,
            variation_deg: None,
            quality,
        },
    ))
}

/// Rebuilds `$body*hh` in a stack buffer (the frame may have had no checksum, or a
/// lower-case one) and hands it to the `nmea` crate.
fn parse_with_nmea_crate(frame: &Frame<'_>, kind: SentenceKind) -> Result<(Option<f64>, Data)> {
    let body = frame.body.as_bytes();
    let mut buf = [0u8; 128];
    let n = body.len() + 4;
    if n > buf.len() {
        return Err(SentenceError::Malformed);
    }
    buf[0] = b'$';
    buf[1..=body.len()].copy_from_slice(body);
    let cs = checksum(body);
    const HEX: &[u8; 16] = b"0123456789ABCDEF";
    buf[body.len() + 1] = b'*';
    buf[body.len() + 2] = HEX[usize::from(cs >> 4)];
    buf[body.len() + 3] = HEX[usize::from(cs & 0xf)];
    let text = std::str::from_utf8(&buf[..n]).map_err(|_| SentenceError::Malformed)?;
    let parsed = nmea::parse_str(text).map_err(|_| SentenceError::Malformed)?;
    match (kind, parsed) {
        (SentenceKind::Rmc, ParseResult::RMC(r)) => {
            use nmea::sentences::rmc::{RmcNavigationStatus, RmcStatusOfFix};
            use nmea::sentences::FaaMode;
            if r.status_of_fix == RmcStatusOfFix::Invalid
                || r.nav_status == Some(RmcNavigationStatus::NotValid)
                || r.faa_mode == Some(FaaMode::DataNotValid)
            {
                return Err(SentenceError::InvalidStatus);
            }
            let degraded = matches!(r.faa_mode, Some(FaaMode::Estimated | FaaMode::Manual));
            let rank = match r.faa_mode {
                Some(FaaMode::FixedRtk) => FixRank::FixedRtk,
                Some(FaaMode::FloatRtk) => FixRank::FloatRtk,
                Some(FaaMode::Differential | FaaMode::Precise) => FixRank::Dgps,
                Some(FaaMode::Estimated | FaaMode::Manual) => FixRank::Estimated,
                _ => FixRank::Gps,
            };
            let (lat_deg, lon_deg) = lat_lon_at(frame.fields, 2)?;
            Ok((
                seconds_of(r.fix_time),
                Data::Fix {
                    lat_deg,
                    lon_deg,
                    degraded,
                    sog_kn: opt_range(opt_f32(r.speed_over_ground)?, 0.0, MAX_SPEED_KN)?,
                    cog_deg: opt_f32(r.true_course)?.map(normalise_heading).transpose()?,
                    variation_deg: opt_range(opt_f32(r.magnetic_variation)?, -180.0, 180.0)?,
                    quality: FixQuality {
                        rank,
                        satellites: None,
                        hdop: None,
                    },
                },
            ))
        }
        (SentenceKind::Vtg, ParseResult::VTG(v)) => {
            // The crate drops VTG's mode indicator (field 9, NMEA 2.3+): read it here.
            if frame.fields.split(',').nth(8) == Some("N") {
                return Err(SentenceError::InvalidStatus);
            }
            let sog_kn = opt_range(opt_f32(v.speed_over_ground)?, 0.0, MAX_SPEED_KN)?;
            let cog_deg = opt_f32(v.true_course)?.map(normalise_heading).transpose()?;
            if sog_kn.is_none() {
                return Err(SentenceError::InvalidStatus);
            }
            Ok((None, Data::CourseOverGround { sog_kn, cog_deg }))
        }
        (SentenceKind::Vhw, ParseResult::VHW(v)) => {
            let stw = match (v.relative_speed_knots, v.relative_speed_kmph) {
                (Some(kn), _) => kn,
                (None, Some(kmh)) => kmh / 1.852,
                (None, None) => return Err(SentenceError::InvalidStatus),
            };
            Ok((
                None,
                Data::WaterSpeed {
                    stw_kn: in_range(stw, -MAX_SPEED_KN, MAX_SPEED_KN)?,
                },
            ))
        }
        (SentenceKind::Hdt, ParseResult::HDT(h)) => {
            let deg = opt_f32(h.heading)?.ok_or(SentenceError::InvalidStatus)?;
            Ok((
                None,
                Data::Heading {
                    true_deg: normalise_heading(deg)?,
                    source: HeadingSource::Hdt,
                    degraded: false,
                },
            ))
        }
        _ => Err(SentenceError::Malformed),
    }
}

/// Field `i` of a comma-separated list; missing trailing fields read as empty.
fn field<'a>(fields: &[&'a str], i: usize) -> &'a str {
    fields.get(i).copied().unwrap_or("")
}

/// An optional number: empty → `None`; otherwise it must parse and be finite.
fn num(s: &str) -> Result<Option<f64>> {
    if s.is_empty() {
        return Ok(None);
    }
    // Only plain decimal notation: `str::parse` would also take `inf`, `NaN`, `1e9`.
    if !s
        .bytes()
        .all(|b| b.is_ascii_digit() || matches!(b, b'.' | b'-' | b'+'))
    {
        return Err(SentenceError::Malformed);
    }
    match s.parse::<f64>() {
        Ok(v) if v.is_finite() => Ok(Some(v)),
        _ => Err(SentenceError::Malformed),
    }
}

/// A signed angle from a value and an `E`/`W` field (east positive).
fn east_west(value: &str, side: &str) -> Result<Option<f64>> {
    let Some(v) = num(value)? else {
        return Ok(None);
    };
    let v = in_range(v, 0.0, 180.0)?;
    match side {
        "E" => Ok(Some(v)),
        "W" => Ok(Some(-v)),
        _ => Err(SentenceError::Malformed),
    }
}

/// A status field: `A` valid, `V` invalid, anything else malformed.
fn status_ok(s: &str) -> Result<bool> {
    match s {
        "A" => Ok(true),
        "V" => Ok(false),
        _ => Err(SentenceError::Malformed),
    }
}

/// A longitudinal/transverse pair with its status; `None` if invalid or empty.
fn speed_pair(long: &str, trans: &str, status: &str) -> Result<Option<(f64, f64)>> {
    let valid = if status.is_empty() {
        false
    } else {
        status_ok(status)?
    };
    let (l, t) = (num(long)?, num(trans)?);
    Ok(match (valid, l, t) {
        (true, Some(l), Some(t)) => Some((
            in_range(l, -MAX_SPEED_KN, MAX_SPEED_KN)?,
            in_range(t, -MAX_SPEED_KN, MAX_SPEED_KN)?,
        )),
        _ => None,
    })
}

/// A rudder angle with its status; `None` if invalid or empty.
fn rudder(value: &str, status: &str) -> Result<Option<f64>> {
    let v = opt_range(num(value)?, -90.0, 90.0)?;
    let valid = if status.is_empty() {
        false
    } else {
        status_ok(status)?
    };
    Ok(if valid { v } else { None })
}

/// Splits the fields into `out` (more than 16 fields is malformed); returns how many.
fn split_fields<'a>(fields_text: &'a str, out: &mut [&'a str; 16]) -> Result<usize> {
    let mut n = 0;
    for f in fields_text.split(',') {
        if n == out.len() {
            return Err(SentenceError::Malformed);
        }
        out[n] = f;
        n += 1;
    }
    Ok(n)
}

/// A UTC time of day, `hhmmss` with optional decimals, in seconds since midnight; empty
/// is `None`. Hours ≥ 24, minutes ≥ 60 or seconds ≥ 61 (60 is a leap second) are
/// malformed.
fn utc_time(s: &str) -> Result<Option<f64>> {
    if s.is_empty() {
        return Ok(None);
    }
    let b = s.as_bytes();
    let Some(hms) = b.get(..6).filter(|h| h.iter().all(u8::is_ascii_digit)) else {
        return Err(SentenceError::Malformed);
    };
    // Six ASCII digits: byte 6 is a character boundary.
    let frac = &s[6..];
    if !(frac.is_empty()
        || (frac.starts_with('.') && frac[1..].bytes().all(|c| c.is_ascii_digit())))
    {
        return Err(SentenceError::Malformed);
    }
    let two = |i: usize| f64::from((hms[i] - b'0') * 10 + (hms[i + 1] - b'0'));
    let (h, m, sec) = (two(0), two(2), two(4));
    if h >= 24.0 || m >= 60.0 || sec >= 61.0 {
        return Err(SentenceError::Malformed);
    }
    let frac = if frac.len() > 1 {
        frac.parse::<f64>().map_err(|_| SentenceError::Malformed)?
    } else {
        0.0
    };
    Ok(Some(h * 3600.0 + m * 60.0 + sec + frac))
}

/// A count (satellites): digits only; empty reads as 0, as gpsd's `atoi` does.
fn count(s: &str) -> Result<u32> {
    if s.is_empty() {
        return Ok(0);
    }
    if s.len() > 3 || !s.bytes().all(|b| b.is_ascii_digit()) {
        return Err(SentenceError::Malformed);
    }
    s.parse().map_err(|_| SentenceError::Malformed)
}

/// What a fix-status field says: a fix (degraded or not) or none.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum FixStatus {
    /// A fix; `true` when estimated (dead reckoning) or manual: usable but degraded.
    Fix(bool),
    /// No fix.
    NoFix,
}

/// GGA fix quality, as gpsd 3.22's `processGGA`: empty is no fix ("no data is no data");
/// 0 no fix; 1 GPS, 2 DGPS, 3 PPS, 4 RTK, 5 float RTK, 8 simulator are fixes; 6 (dead
/// reckoning) and 7 (manual input) are fixes, degraded here; any other number gpsd
/// takes as "status unknown" and still uses the position, so it is a fix here too, but
/// degraded. A field that is not a number is malformed (gpsd's `atoi` would read it as
/// 0, no fix).
fn gga_quality(q: &str) -> Result<FixStatus> {
    if q.is_empty() {
        return Ok(FixStatus::NoFix);
    }
    Ok(match count(q)? {
        0 => FixStatus::NoFix,
        1..=5 | 8 => FixStatus::Fix(false),
        _ => FixStatus::Fix(true),
    })
}

/// The rank of a GGA quality code that is a fix.
fn gga_rank(q: &str) -> FixRank {
    match count(q) {
        Ok(4) => FixRank::FixedRtk,
        Ok(5) => FixRank::FloatRtk,
        Ok(2 | 3) => FixRank::Dgps,
        Ok(1 | 8) => FixRank::Gps,
        Ok(6 | 7) => FixRank::Estimated,
        _ => FixRank::Unknown,
    }
}

/// The rank of an FAA mode character that is a fix.
fn faa_rank(c: u8) -> FixRank {
    match c {
        b'R' => FixRank::FixedRtk,
        b'F' => FixRank::FloatRtk,
        b'D' | b'P' => FixRank::Dgps,
        b'A' => FixRank::Gps,
        b'E' | b'M' => FixRank::Estimated,
        _ => FixRank::Unknown,
    }
}

/// An HDOP field: a number in [0, 100] (form already checked), else none.
fn hdop(s: &str) -> Option<f64> {
    num(s).ok().flatten().filter(|h| (0.0..=100.0).contains(h))
}

/// GGA needs this many satellites in use for a fix: gpsd 3.22's `processGGA` sets "no
/// fix" below three, whatever the quality field says (an empty count reads as 0).
pub const GGA_MIN_SATELLITES: u32 = 3;

/// One FAA mode character (RMC/GLL/VTG/GNS, NMEA 2.3+), as gpsd 3.22's `faa_mode`:
/// A autonomous, D differential, F float RTK, R RTK, P precise → fix; E estimated (dead
/// reckoning) and M manual → fix, degraded here; N not valid and S simulator → no fix
/// (gpsd: "S" is no fix). gpsd takes any other character as a fix; here it is malformed.
fn faa_mode(c: u8) -> Result<FixStatus> {
    match c {
        b'A' | b'D' | b'F' | b'R' | b'P' => Ok(FixStatus::Fix(false)),
        b'E' | b'M' => Ok(FixStatus::Fix(true)),
        b'N' | b'S' => Ok(FixStatus::NoFix),
        _ => Err(SentenceError::Malformed),
    }
}

/// GNS modes may be this many characters at most (one per constellation: GPS, GLONASS,
/// Galileo, BeiDou, QZSS, NavIC, and room for two more).
pub const GNS_MAX_MODES: usize = 8;

/// The GNS mode field: one FAA mode character per constellation (NMEA 4.x), e.g. `AN`,
/// `AAN`, `AANN`. A fix if any system has one (the best of them: a non-degraded fix
/// wins over an estimated one), no fix if all say N (or S); empty is no fix.
///
/// gpsd 3.22's `processGNS` looks only at the first character: `NA` (a GLONASS-only
/// fix) is no fix there. Here every character counts, as the standard means: a
/// constellation that has no fix does not make the others' solution invalid.
fn gns_modes(modes: &str) -> Result<FixStatus> {
    if modes.len() > GNS_MAX_MODES {
        return Err(SentenceError::Malformed);
    }
    let mut best = FixStatus::NoFix;
    for c in modes.bytes() {
        match faa_mode(c)? {
            FixStatus::Fix(false) => best = FixStatus::Fix(false),
            FixStatus::Fix(true) if best == FixStatus::NoFix => best = FixStatus::Fix(true),
            _ => {}
        }
    }
    Ok(best)
}

/// GGA, GNS and GLL: every field is checked for form first (malformed wins), then the
/// status fields decide whether there is a fix, then the position must be present.
fn parse_position(fields_text: &str, kind: SentenceKind) -> Result<(Option<f64>, Data)> {
    let mut fields = [""; 16];
    let n = split_fields(fields_text, &mut fields)?;
    let f = &fields[..n];
    let (utc, position, status, quality) = match kind {
        // $--GGA,hhmmss.ss,ddmm.mm,a,dddmm.mm,a,q,ss,h.h,a.a,M,g.g,M,x.x,xxxx
        SentenceKind::Gga => {
            let utc = utc_time(field(f, 0))?;
            let position = lat_lon_fields(field(f, 1), field(f, 2), field(f, 3), field(f, 4))?;
            let mut status = gga_quality(field(f, 5))?;
            let satellites = count(field(f, 6))?;
            if satellites < GGA_MIN_SATELLITES {
                status = FixStatus::NoFix;
            }
            num(field(f, 7))?; // HDOP
            num(field(f, 8))?; // altitude
            let quality = FixQuality {
                rank: gga_rank(field(f, 5)),
                satellites: Some(satellites),
                hdop: hdop(field(f, 7)),
            };
            (utc, position, status, quality)
        }
        // $--GNS,hhmmss.ss,ddmm.mm,a,dddmm.mm,a,c--c,ss,h.h,a.a,g.g,x.x,xxxx,s
        SentenceKind::Gns => {
            let utc = utc_time(field(f, 0))?;
            let position = lat_lon_fields(field(f, 1), field(f, 2), field(f, 3), field(f, 4))?;
            let mut status = gns_modes(field(f, 5))?;
            let satellites = count(field(f, 6))?;
            num(field(f, 7))?; // HDOP
            let quality = FixQuality {
                rank: field(f, 5)
                    .bytes()
                    .filter(|&c| !matches!(c, b'N' | b'S'))
                    .map(faa_rank)
                    .max()
                    .unwrap_or_default(),
                satellites: Some(satellites),
                hdop: hdop(field(f, 7)),
            };
            // NMEA 4.1 navigational status: S safe, C caution are usable; U unsafe and
            // V not valid are no fix, as in gpsd's `processGNS`.
            match field(f, 12) {
                "" | "S" | "C" => {}
                "U" | "V" => status = FixStatus::NoFix,
                _ => return Err(SentenceError::Malformed),
            }
            (utc, position, status, quality)
        }
        // $--GLL,ddmm.mm,a,dddmm.mm,a,hhmmss.ss,A[,m]: status A/V; the mode (NMEA 2.3+)
        // may be absent (NMEA 2.0), and then status A alone is a fix, as in gpsd's
        // `processGLL`.
        SentenceKind::Gll => {
            let position = lat_lon_fields(field(f, 0), field(f, 1), field(f, 2), field(f, 3))?;
            let utc = utc_time(field(f, 4))?;
            let valid = match field(f, 5) {
                "A" => true,
                "V" | "" => false,
                _ => return Err(SentenceError::Malformed),
            };
            let (mode, rank) = match field(f, 6).as_bytes() {
                [] => (FixStatus::Fix(false), FixRank::Gps),
                [c] => (faa_mode(*c)?, faa_rank(*c)),
                _ => return Err(SentenceError::Malformed),
            };
            let quality = FixQuality {
                rank,
                satellites: None,
                hdop: None,
            };
            (
                utc,
                position,
                if valid { mode } else { FixStatus::NoFix },
                quality,
            )
        }
        _ => return Err(SentenceError::Unsupported),
    };
    let FixStatus::Fix(degraded) = status else {
        return Err(SentenceError::InvalidStatus);
    };
    position_fix(
        utc,
        position.ok_or(SentenceError::InvalidStatus)?,
        degraded,
        quality,
    )
}

/// `$--ZDA,hhmmss.ss,dd,mm,yyyy,zh,zm`: UTC time of day and date (local zone fields
/// checked for form, not used). An empty time is no data; the date fields must be all
/// empty or all valid (day 1–31, month 1–12, four-digit year).
fn parse_zda(fields_text: &str) -> Result<(Option<f64>, Data)> {
    let mut fields = [""; 16];
    let n = split_fields(fields_text, &mut fields)?;
    let f = &fields[..n];
    let utc = utc_time(field(f, 0))?.ok_or(SentenceError::InvalidStatus)?;
    let (d, m, y) = (field(f, 1), field(f, 2), field(f, 3));
    let date = if d.is_empty() && m.is_empty() && y.is_empty() {
        None
    } else {
        let day = count(d)?;
        let month = count(m)?;
        if y.len() != 4 || !y.bytes().all(|b| b.is_ascii_digit()) {
            return Err(SentenceError::Malformed);
        }
        let year: u16 = y.parse().map_err(|_| SentenceError::Malformed)?;
        if !(1..=31).contains(&day) || !(1..=12).contains(&month) {
            return Err(SentenceError::Malformed);
        }
        Some((day as u8, month as u8, year))
    };
    for zone in [field(f, 4), field(f, 5)] {
        let digits = zone.strip_prefix('-').unwrap_or(zone);
        if digits.len() > 2 || !digits.bytes().all(|b| b.is_ascii_digit()) {
            return Err(SentenceError::Malformed);
        }
    }
    Ok((Some(utc), Data::Time { date }))
}

/// The sentences the `nmea` crate does not read, other than the position sentences.
fn parse_ours(fields_text: &str, kind: SentenceKind) -> Result<Data> {
    let mut fields = [""; 16];
    let n = split_fields(fields_text, &mut fields)?;
    let f = &fields[..n];
    match kind {
        // $--THS,x.x,a: heading true, mode A autonomous, E estimated, M manual,
        // S simulator, V invalid. (`D` is seen from real sensors and read as valid.)
        SentenceKind::Ths => {
            let degraded = match field(f, 1) {
                "V" => return Err(SentenceError::InvalidStatus),
                "A" | "D" | "S" => false,
                "E" | "M" => true,
                _ => return Err(SentenceError::Malformed),
            };
            let deg = num(field(f, 0))?.ok_or(SentenceError::InvalidStatus)?;
            Ok(Data::Heading {
                true_deg: normalise_heading(deg)?,
                source: HeadingSource::Ths,
                degraded,
            })
        }
        // $--HDG,x.x,x.x,a,x.x,a: magnetic sensor heading, deviation E/W, variation E/W.
        SentenceKind::Hdg => {
            let magnetic_deg = num(field(f, 0))?.ok_or(SentenceError::InvalidStatus)?;
            Ok(Data::MagneticHeading {
                magnetic_deg: normalise_heading(magnetic_deg)?,
                deviation_deg: east_west(field(f, 1), field(f, 2))?,
                variation_deg: east_west(field(f, 3), field(f, 4))?,
            })
        }
        // $--ROT,x.x,A: deg/min, negative = bow to port; status A valid, V invalid.
        SentenceKind::Rot => {
            // A missing status (seen in old talkers) cannot vouch for the value.
            if field(f, 1).is_empty() || !status_ok(field(f, 1))? {
                return Err(SentenceError::InvalidStatus);
            }
            let r = num(field(f, 0))?.ok_or(SentenceError::InvalidStatus)?;
            Ok(Data::RateOfTurn {
                deg_per_min: in_range(r, -9999.0, 9999.0)?,
            })
        }
        // $--VBW,x.x,x.x,A,x.x,x.x,A[,x.x,A,x.x,A]: water long/trans + status, ground
        // long/trans + status (NMEA 3 adds stern transverse speeds, ignored).
        SentenceKind::Vbw => {
            let water_kn = speed_pair(field(f, 0), field(f, 1), field(f, 2))?;
            let ground_kn = speed_pair(field(f, 3), field(f, 4), field(f, 5))?;
            if water_kn.is_none() && ground_kn.is_none() {
                return Err(SentenceError::InvalidStatus);
            }
            Ok(Data::BodySpeeds {
                water_kn,
                ground_kn,
            })
        }
        // $--RSA,x.x,A,x.x,A: starboard (or single) rudder + status, port rudder + status.
        SentenceKind::Rsa => {
            let starboard_deg = rudder(field(f, 0), field(f, 1))?;
            let port_deg = rudder(field(f, 2), field(f, 3))?;
            if starboard_deg.is_none() && port_deg.is_none() {
                return Err(SentenceError::InvalidStatus);
            }
            Ok(Data::Rudder {
                starboard_deg,
                port_deg,
            })
        }
        _ => Err(SentenceError::Unsupported),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::nmea::line::{classify, ChecksumPolicy, LineClass};
    use nmea::sentences::FixType as FixTypeOfCrate;

    fn parse_line(s: &str) -> Result<Decoded> {
        match classify(s.as_bytes(), ChecksumPolicy::AcceptMissing) {
            LineClass::Sentence(f) => parse(&f),
            other => panic!("{s}: framing {other:?}"),
        }
    }

    /// Documents (and re-checks on a crate upgrade) what the `nmea` crate 0.8 itself does
    /// with hostile fields, i.e. why its values are re-checked here: it returns NaN for
    /// `nan`, latitudes beyond 90°, and `f32` headings.
    #[test]
    fn nmea_crate_raw_behaviour_we_guard_against() {
        let framed = |body: &str| format!("${body}*{:02X}", checksum(body.as_bytes()));
        match nmea::parse_str(&framed("GPHDT,nan,T")) {
            Ok(ParseResult::HDT(h)) => assert!(h.heading.is_some_and(f32::is_nan)),
            other => panic!("crate behaviour changed: {other:?}"),
        }
        match nmea::parse_str(&framed("GPGLL,9930.00,N,00000.00,E,120000,A,A")) {
            Ok(ParseResult::GLL(g)) => assert_eq!(g.latitude, Some(99.5)),
            other => panic!("crate behaviour changed: {other:?}"),
        }
        match nmea::parse_str("$HEHDT,41.87,T*25") {
            Ok(ParseResult::HDT(h)) => assert_ne!(f64::from(h.heading.unwrap()), 41.87),
            other => panic!("crate behaviour changed: {other:?}"),
        }
    }

    /// Catches the `nmea` crate's `nan`/`inf` floats reaching the state (its float parser
    /// accepts them), which a plain `Option<f32>` copy would let through.
    #[test]
    fn non_finite_values_are_malformed_not_data() {
        assert_eq!(parse_line("$GPHDT,nan,T"), Err(SentenceError::Malformed));
        assert_eq!(parse_line("$GPHDT,inf,T"), Err(SentenceError::Malformed));
        assert_eq!(parse_line("$HETHS,inf,A"), Err(SentenceError::Malformed));
        assert_eq!(parse_line("$HEROT,NaN,A"), Err(SentenceError::Malformed));
    }

    /// Catches the crate's `f32` headings reaching the state with float noise
    /// (41.87 → 41.869998931884766).
    #[test]
    fn f32_fields_are_widened_to_the_sent_decimal() {
        // iXblue HDT quoted in a public parser's tests.
        let d = parse_line("$HEHDT,41.87,T*25").unwrap();
        assert!(matches!(d.data, Data::Heading { true_deg, .. } if true_deg == 41.87));
        assert_eq!(widen(0.1), 0.1);
        assert_eq!(widen(359.99), 359.99);
    }

    /// Catches lat/lon accepted outside the globe (the crate does not bound them).
    #[test]
    fn out_of_range_positions_are_malformed() {
        // The same sentence in range is accepted, so the rejection below is the range check.
        assert!(parse_line("$GPGLL,4930.00,N,00000.00,E,120000,A,A").is_ok());
        assert_eq!(
            parse_line("$GPGLL,9930.00,N,00000.00,E,120000,A,A"),
            Err(SentenceError::Malformed)
        );
        assert_eq!(
            parse_line("$GPGLL,4930.00,N,20000.00,E,120000,A,A"),
            Err(SentenceError::Malformed)
        );
    }

    /// Catches HDG sign errors: deviation/variation west must be negative.
    #[test]
    fn hdg_signs() {
        let d = parse_line("$HCHDG,98.3,0.5,E,12.6,W").unwrap();
        assert_eq!(
            d.data,
            Data::MagneticHeading {
                magnetic_deg: 98.3,
                deviation_deg: Some(0.5),
                variation_deg: Some(-12.6)
            }
        );
    }

    /// Catches coordinates of the wrong width being read anyway: a longitude without its
    /// leading zero (`1131.000`, which the `nmea` crate reads as 113.02° and gpsd as
    /// 11.52°), a latitude with three degree digits, and minutes of 60 or more, in every
    /// position sentence (RMC's lat/lon come from the crate otherwise).
    #[test]
    fn coordinates_must_have_their_fixed_widths_and_minutes_below_60() {
        let framed = |body: &str| format!("${body}*{:02X}", checksum(body.as_bytes()));
        // The `nmea` crate alone takes the short longitude as 113°: why we check here.
        match nmea::parse_str(&framed("GPGLL,4807.038,N,1131.000,E,123519,A,A")) {
            Ok(ParseResult::GLL(g)) => {
                assert!((g.longitude.unwrap() - (113.0 + 1.0 / 60.0)).abs() < 1e-9)
            }
            other => panic!("crate behaviour changed: {other:?}"),
        }
        // The well-formed sentences are accepted, so each rejection below is the check.
        for good in [
            "$GPGGA,123519,4807.038,N,01131.000,E,1,08,0.9,545.4,M,46.9,M,,",
            "$GPRMC,123519,A,4807.038,N,01131.000,E,0.5,54.7,191194,,",
            "$GPGLL,4807.038,N,01131.000,E,123519,A,A",
            "$GPGNS,123519,4807.038,N,01131.000,E,A,08,0.9,545.4,46.9,,,",
            "$GPGLL,4807,N,01131,E,123519,A,A",
            "$GPGLL,4807.,N,01131.,E,123519,A,A",
        ] {
            let d = parse_line(good).unwrap_or_else(|e| panic!("{good}: {e:?}"));
            assert!(
                matches!(d.data, Data::Fix { lat_deg, lon_deg, .. }
                if (lat_deg - (48.0 + 7.038 / 60.0)).abs() < 1e-3
                    && (lon_deg - (11.0 + 31.0 / 60.0)).abs() < 1e-3),
                "{good}"
            );
        }
        for bad in [
            // Longitude missing its leading zero (two degree digits).
            "$GPGGA,123519,4807.038,N,1131.000,E,1,08,0.9,545.4,M,46.9,M,,",
            "$GPRMC,123519,A,4807.038,N,1131.000,E,0.5,54.7,191194,,",
            "$GPGLL,4807.038,N,1131.000,E,123519,A,A",
            "$GPGNS,123519,4807.038,N,1131.000,E,A,08,0.9,545.4,46.9,,,",
            // Latitude with three degree digits, or one.
            "$GPGLL,04807.038,N,01131.000,E,123519,A,A",
            "$GPGLL,807.038,N,01131.000,E,123519,A,A",
            // Minutes of 60 or more.
            "$GPGLL,4860.000,N,01131.000,E,123519,A,A",
            "$GPGLL,4807.038,N,01175.000,E,123519,A,A",
            "$GPRMC,123519,A,4899.999,N,01131.000,E,0.5,54.7,191194,,",
            // Signs, exponents, hemisphere letters.
            "$GPGLL,-4807.03,N,01131.000,E,123519,A,A",
            "$GPGLL,4807.038,N,01131.0e0,E,123519,A,A",
            "$GPGLL,4807.038,X,01131.000,E,123519,A,A",
            "$GPGLL,4807.038,N,01131.000,N,123519,A,A",
            // Beyond the poles / the antimeridian.
            "$GPGLL,9000.001,N,01131.000,E,123519,A,A",
            "$GPGLL,4807.038,N,18000.001,E,123519,A,A",
        ] {
            assert_eq!(parse_line(bad), Err(SentenceError::Malformed), "{bad}");
        }
        assert!(parse_line("$GPGLL,9000.000,S,18000.000,W,123519,A,A").is_ok());
    }

    fn fix_degraded(s: &str) -> bool {
        match parse_line(s) {
            Ok(Decoded {
                data: Data::Fix { degraded, .. },
                ..
            }) => degraded,
            other => panic!("{s}: not a fix: {other:?}"),
        }
    }

    /// Catches a GGA whose quality says fix but which has no (or too few) satellites
    /// being taken as a fix: gpsd 3.22 sets "no fix" below three satellites in use, and
    /// an empty count reads as none. Also what the `nmea` crate alone does (a fix).
    #[test]
    fn gga_without_satellites_is_no_fix() {
        let body = "GPGGA,123519,4807.038,N,01131.000,E,1,00,0.9,545.4,M,46.9,M,,";
        let framed = format!("${body}*{:02X}", checksum(body.as_bytes()));
        match nmea::parse_str(&framed) {
            Ok(ParseResult::GGA(g)) => assert_eq!(g.fix_type, Some(FixTypeOfCrate::Gps)),
            other => panic!("crate behaviour changed: {other:?}"),
        }
        for sats in ["00", "0", "", "2", "02"] {
            let s = format!("$GPGGA,123519,4807.038,N,01131.000,E,1,{sats},0.9,545.4,M,46.9,M,,");
            assert_eq!(parse_line(&s), Err(SentenceError::InvalidStatus), "{s}");
            let s = format!("$GPGGA,123519,4807.038,N,01131.000,E,2,{sats},0.9,545.4,M,46.9,M,,");
            assert_eq!(parse_line(&s), Err(SentenceError::InvalidStatus), "{s}");
        }
        assert!(!fix_degraded(
            "$GPGGA,123519,4807.038,N,01131.000,E,1,03,0.9,545.4,M,46.9,M,,"
        ));
        assert_eq!(
            parse_line("$GPGGA,123519,4807.038,N,01131.000,E,1,x8,0.9,545.4,M,46.9,M,,"),
            Err(SentenceError::Malformed)
        );
    }

    /// Catches the fix quality lost or misranked (the redundant-receiver rule picks the
    /// best one by it): GGA 4 is RTK fixed with its satellites and HDOP, GNS takes the
    /// best of its per-system modes, RMC's FAA mode D is differential, GLL without a
    /// mode is autonomous, and an HDOP out of range is none (the fix still accepted).
    #[test]
    fn fixes_carry_their_quality() {
        let q = |body: &str| match parse_line(&format!("${body}")) {
            Ok(Decoded {
                data: Data::Fix { quality, .. },
                ..
            }) => quality,
            other => panic!("{body}: {other:?}"),
        };
        let g = q("GPGGA,120000.00,5543.5012,N,01221.2129,E,4,15,0.6,10.0,M,41.7,M,,");
        assert_eq!(
            (g.rank, g.satellites, g.hdop),
            (FixRank::FixedRtk, Some(15), Some(0.6))
        );
        let g = q("GPGGA,120000.00,5543.5012,N,01221.2129,E,5,09,1.3,10.0,M,41.7,M,,");
        assert_eq!(g.rank, FixRank::FloatRtk);
        let g = q("GPGGA,120000.00,5543.5012,N,01221.2129,E,1,09,150,10.0,M,41.7,M,,");
        assert_eq!((g.rank, g.hdop), (FixRank::Gps, None));
        let n = q("GNGNS,120000.00,5543.5012,N,01221.2129,E,NFA,12,0.9,10.0,41.7,,,S");
        assert_eq!((n.rank, n.hdop), (FixRank::FloatRtk, Some(0.9)));
        let r = q("GPRMC,120000.00,A,5543.5012,N,01221.2129,E,0.1,10.0,020126,,,D");
        assert_eq!((r.rank, r.satellites), (FixRank::Dgps, None));
        let l = q("GPGLL,5543.5012,N,01221.2129,E,120000.00,A");
        assert_eq!(l.rank, FixRank::Gps);
        assert!(FixRank::FixedRtk > FixRank::FloatRtk && FixRank::Dgps > FixRank::Gps);
        assert!(FixRank::Gps > FixRank::Estimated);
    }

    /// Catches GGA quality codes handled unlike gpsd 3.22: 0 and empty are no fix, 1–5
    /// and 8 fixes, 6/7 (estimated/manual) degraded fixes, and an unknown number (the
    /// `nmea` crate fails on it) a fix whose status is unknown, taken as degraded; text
    /// is malformed.
    #[test]
    fn gga_quality_codes_as_gpsd() {
        let gga =
            |q: &str| format!("$GPGGA,123519,4807.038,N,01131.000,E,{q},08,0.9,545.4,M,46.9,M,,");
        for q in ["0", ""] {
            assert_eq!(
                parse_line(&gga(q)),
                Err(SentenceError::InvalidStatus),
                "{q}"
            );
        }
        for q in ["1", "2", "3", "4", "5", "8"] {
            assert!(!fix_degraded(&gga(q)), "{q}");
        }
        for q in ["6", "7", "9", "12"] {
            assert!(fix_degraded(&gga(q)), "{q}");
        }
        for q in ["X", "-1", "1.0"] {
            assert_eq!(parse_line(&gga(q)), Err(SentenceError::Malformed), "{q}");
        }
    }

    /// Catches a GNS mode field of one character per constellation being rejected when
    /// it has three or more characters (the `nmea` crate reads at most two: `AAN` was
    /// malformed), and the fix decision: any system with a fix makes a fix, all N (or
    /// S) is no fix, E/M alone a degraded fix; unknown characters are malformed.
    #[test]
    fn gns_modes_one_character_per_constellation() {
        let gns =
            |m: &str| format!("$GNGNS,123519,4807.038,N,01131.000,E,{m},08,0.9,545.4,46.9,,,S");
        let framed = |body: &str| format!("${body}*{:02X}", checksum(body.as_bytes()));
        assert!(
            nmea::parse_str(&framed(&gns("AAN")[1..])).is_err(),
            "crate behaviour changed"
        );
        for m in [
            "A", "AN", "AAN", "AANN", "NNNA", "NR", "NNF", "DDDDDD", "NP", "AE",
        ] {
            assert!(!fix_degraded(&gns(m)), "{m}");
        }
        for m in ["E", "NNE", "MN", "NNNNM"] {
            assert!(fix_degraded(&gns(m)), "{m}");
        }
        for m in ["N", "NN", "NNN", "NNNN", "S", "NS", ""] {
            assert_eq!(
                parse_line(&gns(m)),
                Err(SentenceError::InvalidStatus),
                "{m}"
            );
        }
        for m in ["AX", "a", "AAAAAAAAA", "A1"] {
            assert_eq!(parse_line(&gns(m)), Err(SentenceError::Malformed), "{m}");
        }
        // Navigational status U (unsafe) and V (not valid) are no fix, as in gpsd.
        let nav =
            |s: &str| format!("$GNGNS,123519,4807.038,N,01131.000,E,AAN,08,0.9,545.4,46.9,,,{s}");
        assert!(parse_line(&nav("C")).is_ok() && parse_line(&nav("")).is_ok());
        assert_eq!(parse_line(&nav("U")), Err(SentenceError::InvalidStatus));
        assert_eq!(parse_line(&nav("V")), Err(SentenceError::InvalidStatus));
    }

    /// Catches a panic on a non-ASCII time field (a `Frame` can be built by hand with any
    /// text; slicing it at byte 6 must not split a character) and bad times accepted.
    #[test]
    fn utc_times_are_checked_without_slicing_characters() {
        assert_eq!(utc_time("12345é"), Err(SentenceError::Malformed));
        assert_eq!(utc_time("123456é"), Err(SentenceError::Malformed));
        assert_eq!(utc_time("235960.25"), Ok(Some(86_400.25)));
        assert_eq!(utc_time("240000"), Err(SentenceError::Malformed));
        assert_eq!(utc_time("120000."), Ok(Some(43_200.0)));
        assert_eq!(utc_time(""), Ok(None));
    }

    /// Catches an NMEA 2.0 GLL (status A/V, no mode field) being rejected as malformed
    /// (the `nmea` crate requires the mode), and its status being ignored.
    #[test]
    fn gll_without_mode_field_uses_its_status() {
        let framed = |body: &str| format!("${body}*{:02X}", checksum(body.as_bytes()));
        assert!(
            nmea::parse_str(&framed("GPGLL,4916.45,N,12311.12,W,225444,A")).is_err(),
            "crate behaviour changed"
        );
        assert!(!fix_degraded("$GPGLL,4916.45,N,12311.12,W,225444,A"));
        assert!(!fix_degraded("$GPGLL,4916.45,N,12311.12,W,225444,A,"));
        let d = parse_line("$GPGLL,4916.45,N,12311.12,W,225444.5,A").unwrap();
        assert_eq!(d.utc_s, Some(22.0 * 3600.0 + 54.0 * 60.0 + 44.5));
        for s in [
            "$GPGLL,4916.45,N,12311.12,W,225444,V",
            "$GPGLL,4916.45,N,12311.12,W,225444,",
            "$GPGLL,4916.45,N,12311.12,W,225444,A,N",
            "$GPGLL,,,,,225444,A",
        ] {
            assert_eq!(parse_line(s), Err(SentenceError::InvalidStatus), "{s}");
        }
        assert!(fix_degraded("$GPGLL,4916.45,N,12311.12,W,225444,A,E"));
        for s in [
            "$GPGLL,4916.45,N,12311.12,W,225444,X",
            "$GPGLL,4916.45,N,12311.12,W,225444,A,AA",
            "$GPGLL,4916.45,N,12311.12,W,256444,A",
            "$GPGLL,4916.45,N,12311.12,W,2254,A",
        ] {
            assert_eq!(parse_line(s), Err(SentenceError::Malformed), "{s}");
        }
    }
}
