//! Command sentences out: ROR (rudder order) and TRC (thruster control), with checksums.
//!
//! Written into a fixed [`SentenceBuf`] with `core::fmt::Write`: no allocation, so the
//! bridge can encode on its per-tick path.
//!
//! * `$--ROR,x.x,A,x.x,A,a*hh`: starboard (or single) rudder order (deg, negative = bow
//!   to port), status, port rudder order, status, command source location.
//! * `$--TRC,x,x.x,a,x.x,a,x.x,a,a*hh`: thruster number, RPM demand + mode (P = %,
//!   R = rpm), pitch demand + mode (P = %, D = degrees), azimuth demand (deg, 0–359.9),
//!   operating location, sentence status (`C` = command; `R` would be a status report).
//!
//! Sensor sentences, for a simulated vessel that speaks NMEA (the plant's NMEA vessel),
//! with more decimals than the nominal formats so that a ship holding station still
//! changes its last digit (the bridge's frozen-value check must not trip on it):
//!
//! * `$--GGA,hhmmss.sss,ddmm.mmmmmmm,N,dddmm.mmmmmmm,E,1,12,0.8,0.0,M,0.0,M,,*hh`
//!   (7 decimals of a minute ≈ 0.2 mm);
//! * `$--THS,x.xxxxx,A*hh` (true heading, mode A);
//! * `$--ROT,x.xxxx,A*hh` (deg/min, negative = bow to port);
//! * `$--VBW,x.xxxx,x.xxxx,A,,,V*hh` (speeds through the water, kn; no ground speeds);
//! * `$--RSA,x.xxx,A,,V*hh` (single rudder, deg, negative = port);
//! * `$PDPTS,seq,ns*hh`: the project's proprietary link timestamp (CLOCK_MONOTONIC ns of
//!   the send, for the NMEA link latency on one host).

use std::fmt::Write as _;

use super::line::checksum;

/// Longest sentence we write (the nominal NMEA limit is 82 bytes with CR LF).
const CAPACITY: usize = 96;

/// A sentence being built: `$`, body, `*hh`, CR LF, on the stack.
#[derive(Clone)]
pub struct SentenceBuf {
    bytes: [u8; CAPACITY],
    len: usize,
}

impl Default for SentenceBuf {
    fn default() -> Self {
        Self::new()
    }
}

impl std::fmt::Write for SentenceBuf {
    fn write_str(&mut self, s: &str) -> std::fmt::Result {
        let end = self.len + s.len();
        if end > CAPACITY {
            return Err(std::fmt::Error);
        }
        self.bytes[self.len..end].copy_from_slice(s.as_bytes());
        self.len = end;
        Ok(())
    }
}

impl SentenceBuf {
    /// An empty buffer.
    pub fn new() -> Self {
        Self {
            bytes: [0; CAPACITY],
            len: 0,
        }
    }

    /// The finished sentence, CR LF included.
    pub fn as_bytes(&self) -> &[u8] {
        &self.bytes[..self.len]
    }

    /// The finished sentence as text, CR LF included.
    pub fn as_str(&self) -> &str {
        // Only ASCII is ever written.
        std::str::from_utf8(self.as_bytes()).unwrap_or("")
    }

    fn begin(&mut self, talker: [u8; 2], formatter: &str) -> Result<(), EncodeError> {
        if !talker.iter().all(u8::is_ascii_uppercase) {
            return Err(EncodeError::Talker);
        }
        self.len = 0;
        self.bytes[0] = b'$';
        self.bytes[1] = talker[0];
        self.bytes[2] = talker[1];
        self.len = 3;
        self.write_str(formatter).map_err(|_| EncodeError::TooLong)
    }

    fn finish(&mut self) -> Result<(), EncodeError> {
        let cs = checksum(&self.bytes[1..self.len]);
        write!(self, "*{cs:02X}\r\n").map_err(|_| EncodeError::TooLong)
    }
}

/// Why a command could not be encoded (nothing is sent then).
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum EncodeError {
    /// A value is NaN or infinite.
    #[error("{field} is not finite")]
    NonFinite {
        /// The field.
        field: &'static str,
    },
    /// A value is outside its range.
    #[error("{field} = {value} is outside [{min}, {max}]")]
    OutOfRange {
        /// The field.
        field: &'static str,
        /// The value given.
        value: f64,
        /// Lowest allowed.
        min: f64,
        /// Highest allowed.
        max: f64,
    },
    /// The talker is not two upper-case letters.
    #[error("talker must be two upper-case letters")]
    Talker,
    /// The sentence would exceed the buffer.
    #[error("sentence too long")]
    TooLong,
}

fn checked(field: &'static str, value: f64, min: f64, max: f64) -> Result<f64, EncodeError> {
    if !value.is_finite() {
        return Err(EncodeError::NonFinite { field });
    }
    if !(min..=max).contains(&value) {
        return Err(EncodeError::OutOfRange {
            field,
            value,
            min,
            max,
        });
    }
    Ok(value)
}

/// Where a command comes from (ROR field 5, TRC field 7).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Location {
    /// `B`: bridge.
    #[default]
    Bridge,
    /// `P`: port wing.
    PortWing,
    /// `S`: starboard wing.
    StarboardWing,
    /// `C`: engine control room.
    EngineControlRoom,
    /// `E`: engine-side / local.
    EngineSide,
    /// `W`: wing (port or starboard not specified).
    Wing,
}

impl Location {
    fn code(self) -> char {
        match self {
            Self::Bridge => 'B',
            Self::PortWing => 'P',
            Self::StarboardWing => 'S',
            Self::EngineControlRoom => 'C',
            Self::EngineSide => 'E',
            Self::Wing => 'W',
        }
    }
}

/// A rudder order.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RudderOrder {
    /// Starboard (or single) rudder order (deg), positive = bow to starboard.
    pub starboard_deg: f64,
    /// Port rudder order (deg) for twin rudders; `None` leaves the field empty.
    pub port_deg: Option<f64>,
    /// Command source location.
    pub source: Location,
}

/// Writes `$<talker>ROR,…*hh\r\n`. Orders beyond ±90° are refused.
pub fn encode_ror(
    talker: [u8; 2],
    order: &RudderOrder,
    out: &mut SentenceBuf,
) -> Result<(), EncodeError> {
    let stbd = checked("rudder order", order.starboard_deg, -90.0, 90.0)?;
    let port = order
        .port_deg
        .map(|p| checked("port rudder order", p, -90.0, 90.0))
        .transpose()?;
    out.begin(talker, "ROR")?;
    let r = match port {
        Some(p) => write!(out, ",{stbd:.1},A,{p:.1},A,{}", order.source.code()),
        None => write!(out, ",{stbd:.1},A,,V,{}", order.source.code()),
    };
    r.map_err(|_| EncodeError::TooLong)?;
    out.finish()
}

/// How a TRC RPM demand is expressed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RpmMode {
    /// `P`: per cent of maximum.
    Percent,
    /// `R`: revolutions per minute.
    Rpm,
}

/// How a TRC pitch demand is expressed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PitchMode {
    /// `P`: per cent of maximum.
    Percent,
    /// `D`: degrees.
    Degrees,
}

/// A thruster command.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ThrusterOrder {
    /// Thruster number (0–9; the vessel's numbering).
    pub thruster: u8,
    /// RPM demand, or `None` (field sent empty, mode `V`).
    pub rpm: Option<(f64, RpmMode)>,
    /// Pitch demand, or `None` (field sent empty, mode `V`).
    pub pitch: Option<(f64, PitchMode)>,
    /// Azimuth demand (deg, [0, 360)), or `None` for a fixed thruster.
    pub azimuth_deg: Option<f64>,
    /// Operating location.
    pub location: Location,
}

/// Writes `$<talker>TRC,…,C*hh\r\n` (status `C`: a command).
pub fn encode_trc(
    talker: [u8; 2],
    order: &ThrusterOrder,
    out: &mut SentenceBuf,
) -> Result<(), EncodeError> {
    if order.thruster > 9 {
        return Err(EncodeError::OutOfRange {
            field: "thruster number",
            value: f64::from(order.thruster),
            min: 0.0,
            max: 9.0,
        });
    }
    let rpm = match order.rpm {
        Some((v, RpmMode::Percent)) => Some((checked("RPM demand (%)", v, -100.0, 100.0)?, 'P')),
        Some((v, RpmMode::Rpm)) => Some((checked("RPM demand", v, -10_000.0, 10_000.0)?, 'R')),
        None => None,
    };
    let pitch = match order.pitch {
        Some((v, PitchMode::Percent)) => {
            Some((checked("pitch demand (%)", v, -100.0, 100.0)?, 'P'))
        }
        Some((v, PitchMode::Degrees)) => {
            Some((checked("pitch demand (deg)", v, -90.0, 90.0)?, 'D'))
        }
        None => None,
    };
    let azimuth = order
        .azimuth_deg
        .map(|a| checked("azimuth demand", a, 0.0, 359.95))
        .transpose()?;
    out.begin(talker, "TRC")?;
    let mut r = write!(out, ",{}", order.thruster);
    r = r.and_then(|_| match rpm {
        Some((v, m)) => write!(out, ",{v:.1},{m}"),
        None => write!(out, ",,V"),
    });
    r = r.and_then(|_| match pitch {
        Some((v, m)) => write!(out, ",{v:.1},{m}"),
        None => write!(out, ",,V"),
    });
    r = r.and_then(|_| match azimuth {
        Some(a) => write!(out, ",{a:.1}"),
        None => write!(out, ","),
    });
    r.and_then(|_| write!(out, ",{},C", order.location.code()))
        .map_err(|_| EncodeError::TooLong)?;
    out.finish()
}

/// A UTC time of day as `hhmmss.sss` parts, from seconds (taken modulo one day):
/// milliseconds first, so that 59.9996 s never prints as "60.000".
fn hms(utc_s: f64) -> Result<(u64, u64, f64), EncodeError> {
    let utc = checked("UTC time", utc_s, 0.0, f64::MAX)?.rem_euclid(86_400.0);
    let ms = (utc * 1000.0).round() as u64 % 86_400_000;
    Ok((
        ms / 3_600_000,
        ms / 60_000 % 60,
        (ms % 60_000) as f64 / 1000.0,
    ))
}

/// Writes `,ddmm.mmmmmmm,N,dddmm.mmmmmmm,E` (7 decimals of a minute, ≈ 0.2 mm).
fn write_lat_lon(out: &mut SentenceBuf, lat_deg: f64, lon_deg: f64) -> Result<(), EncodeError> {
    let lat = checked("latitude", lat_deg, -90.0, 90.0)?;
    let lon = checked("longitude", lon_deg, -180.0, 180.0)?;
    let split = |v: f64| {
        let a = v.abs();
        let mut d = a.trunc();
        let mut min = (a - d) * 60.0;
        // Rounding to 7 decimals must not print 60.0000000 minutes.
        if min >= 59.999_999_95 {
            d += 1.0;
            min = 0.0;
        }
        (d as u32, min)
    };
    let (lat_d, lat_m) = split(lat);
    let (lon_d, lon_m) = split(lon);
    write!(
        out,
        ",{lat_d:02}{lat_m:010.7},{},{lon_d:03}{lon_m:010.7},{}",
        if lat < 0.0 { 'S' } else { 'N' },
        if lon < 0.0 { 'W' } else { 'E' },
    )
    .map_err(|_| EncodeError::TooLong)
}

/// A calendar date (day, month, year) for the RMC and ZDA encoders.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Date {
    /// Day of the month (1–31).
    pub day: u8,
    /// Month (1–12).
    pub month: u8,
    /// Year (four digits).
    pub year: u16,
}

impl Date {
    /// The civil date `days` after 1970-01-01 (proleptic Gregorian calendar, the
    /// days-to-civil algorithm).
    pub fn of_unix_day(days: i64) -> Self {
        let z = days + 719_468;
        let era = z.div_euclid(146_097);
        let doe = z.rem_euclid(146_097);
        let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
        let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
        let mp = (5 * doy + 2) / 153;
        let day = (doy - (153 * mp + 2) / 5 + 1) as u8;
        let month = if mp < 10 { mp + 3 } else { mp - 9 } as u8;
        let year = (yoe + era * 400 + i64::from(month <= 2)) as u16;
        Self { day, month, year }
    }
}

/// Writes a GGA fix (GPS quality 1, geoid separation 0, altitude 0 m) at `utc_s` seconds
/// since midnight (taken modulo one day), with the satellites in use and the HDOP.
pub fn encode_gga(
    talker: [u8; 2],
    utc_s: f64,
    lat_deg: f64,
    lon_deg: f64,
    satellites: u8,
    hdop: f64,
    out: &mut SentenceBuf,
) -> Result<(), EncodeError> {
    let (h, m, sec) = hms(utc_s)?;
    let hdop = checked("HDOP", hdop, 0.0, 99.9)?;
    out.begin(talker, "GGA")?;
    write!(out, ",{h:02}{m:02}{sec:06.3}").map_err(|_| EncodeError::TooLong)?;
    write_lat_lon(out, lat_deg, lon_deg)?;
    write!(out, ",1,{satellites:02},{hdop:.1},0.0,M,0.0,M,,").map_err(|_| EncodeError::TooLong)?;
    out.finish()
}

/// Writes an RMC (status A, mode A) at `utc_s` on `date`: position, speed over ground
/// (kn, 4 decimals) and course over ground (deg true, 2 decimals), no variation.
pub fn encode_rmc(
    talker: [u8; 2],
    utc_s: f64,
    date: Date,
    (lat_deg, lon_deg): (f64, f64),
    sog_kn: f64,
    cog_deg: f64,
    out: &mut SentenceBuf,
) -> Result<(), EncodeError> {
    let (h, m, sec) = hms(utc_s)?;
    let sog = checked("speed over ground", sog_kn, 0.0, 100.0)?;
    let cog = course(cog_deg)?;
    out.begin(talker, "RMC")?;
    write!(out, ",{h:02}{m:02}{sec:06.3},A").map_err(|_| EncodeError::TooLong)?;
    write_lat_lon(out, lat_deg, lon_deg)?;
    write!(
        out,
        ",{sog:.4},{cog:.2},{:02}{:02}{:02},,,A",
        date.day,
        date.month,
        date.year % 100
    )
    .map_err(|_| EncodeError::TooLong)?;
    out.finish()
}

/// A course (deg) in [0, 360) at 2 decimals.
fn course(deg: f64) -> Result<f64, EncodeError> {
    let c = checked("course", deg, -1e6, 1e6)?.rem_euclid(360.0);
    Ok(if c >= 359.995 { 0.0 } else { c })
}

/// Writes a VTG (mode A): course over ground true (deg), no magnetic course, speed over
/// ground in knots and km/h.
pub fn encode_vtg(
    talker: [u8; 2],
    sog_kn: f64,
    cog_deg: f64,
    out: &mut SentenceBuf,
) -> Result<(), EncodeError> {
    let sog = checked("speed over ground", sog_kn, 0.0, 100.0)?;
    let cog = course(cog_deg)?;
    out.begin(talker, "VTG")?;
    write!(out, ",{cog:.2},T,,M,{sog:.4},N,{:.4},K,A", sog * 1.852)
        .map_err(|_| EncodeError::TooLong)?;
    out.finish()
}

/// Writes a ZDA: UTC time of day `utc_s` (taken modulo one day) and `date`, local zone 0.
pub fn encode_zda(
    talker: [u8; 2],
    utc_s: f64,
    date: Date,
    out: &mut SentenceBuf,
) -> Result<(), EncodeError> {
    let (h, m, sec) = hms(utc_s)?;
    out.begin(talker, "ZDA")?;
    write!(
        out,
        ",{h:02}{m:02}{sec:06.3},{:02},{:02},{:04},00,00",
        date.day, date.month, date.year
    )
    .map_err(|_| EncodeError::TooLong)?;
    out.finish()
}

/// Writes an HDT true heading (deg, 2 decimals; wrapped into [0, 360)), for receivers
/// that read HDT rather than THS (gpsd, chart plotters).
pub fn encode_hdt(
    talker: [u8; 2],
    heading_deg: f64,
    out: &mut SentenceBuf,
) -> Result<(), EncodeError> {
    let h = course(heading_deg)?;
    out.begin(talker, "HDT")?;
    write!(out, ",{h:.2},T").map_err(|_| EncodeError::TooLong)?;
    out.finish()
}

/// Writes a THS true heading (mode A); the heading is wrapped into [0, 360).
pub fn encode_ths(
    talker: [u8; 2],
    heading_deg: f64,
    out: &mut SentenceBuf,
) -> Result<(), EncodeError> {
    let mut h = checked("heading", heading_deg, -1e6, 1e6)?.rem_euclid(360.0);
    if h >= 359.999_995 {
        h = 0.0;
    }
    out.begin(talker, "THS")?;
    write!(out, ",{h:.5},A").map_err(|_| EncodeError::TooLong)?;
    out.finish()
}

/// Writes a ROT rate of turn (deg/min, status A).
pub fn encode_rot(
    talker: [u8; 2],
    deg_per_min: f64,
    out: &mut SentenceBuf,
) -> Result<(), EncodeError> {
    let r = checked("rate of turn", deg_per_min, -9999.0, 9999.0)?;
    out.begin(talker, "ROT")?;
    write!(out, ",{r:.4},A").map_err(|_| EncodeError::TooLong)?;
    out.finish()
}

/// Writes a VBW with the speeds through the water (kn, status A) and no ground speeds.
pub fn encode_vbw(
    talker: [u8; 2],
    long_kn: f64,
    trans_kn: f64,
    out: &mut SentenceBuf,
) -> Result<(), EncodeError> {
    let l = checked("longitudinal speed", long_kn, -100.0, 100.0)?;
    let t = checked("transverse speed", trans_kn, -100.0, 100.0)?;
    out.begin(talker, "VBW")?;
    write!(out, ",{l:.4},{t:.4},A,,,V").map_err(|_| EncodeError::TooLong)?;
    out.finish()
}

/// Writes an RSA with a single (starboard) rudder angle (deg, status A).
pub fn encode_rsa(
    talker: [u8; 2],
    rudder_deg: f64,
    out: &mut SentenceBuf,
) -> Result<(), EncodeError> {
    let r = checked("rudder angle", rudder_deg, -90.0, 90.0)?;
    out.begin(talker, "RSA")?;
    write!(out, ",{r:.3},A,,V").map_err(|_| EncodeError::TooLong)?;
    out.finish()
}

/// Writes the project's proprietary link timestamp `$PDPTS,seq,sent_ns*hh`.
pub fn encode_pdpts(seq: u64, sent_ns: u64, out: &mut SentenceBuf) -> Result<(), EncodeError> {
    out.begin(*b"PD", "PTS")?;
    write!(out, ",{seq},{sent_ns}").map_err(|_| EncodeError::TooLong)?;
    out.finish()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::nmea::line::{classify, ChecksumPolicy, LineClass};
    use crate::nmea::sentences::{parse, Data};

    fn decode(b: &SentenceBuf) -> Data {
        let line = b.as_bytes().strip_suffix(b"\r\n").unwrap();
        match classify(line, ChecksumPolicy::Require) {
            LineClass::Sentence(f) => parse(&f).unwrap().data,
            other => panic!("{other:?}: {}", b.as_str()),
        }
    }

    /// Catches sensor encoders whose output our own parsers read back as something else
    /// (sign, hemisphere, minutes, units, precision lost below the frozen check's needs).
    #[test]
    fn sensor_sentences_round_trip_through_our_parsers() {
        let mut b = SentenceBuf::new();
        encode_gga(
            *b"GP",
            86_399.999_6,
            -33.123_456_789,
            -70.987_654_321,
            12,
            0.8,
            &mut b,
        )
        .unwrap();
        assert!(
            b.as_str()
                .starts_with("$GPGGA,000000.000,3307.4074073,S,07059.2592593,W,1,"),
            "{}",
            b.as_str()
        );
        match decode(&b) {
            Data::Fix {
                lat_deg, lon_deg, ..
            } => {
                assert!((lat_deg + 33.123_456_789).abs() < 2e-9, "{lat_deg}");
                assert!((lon_deg + 70.987_654_321).abs() < 2e-9, "{lon_deg}");
            }
            d => panic!("{d:?}"),
        }
        encode_ths(*b"HE", -0.5, &mut b).unwrap();
        assert_eq!(
            decode(&b),
            Data::Heading {
                true_deg: 359.5,
                source: crate::nmea::sentences::HeadingSource::Ths,
                degraded: false
            }
        );
        encode_rot(*b"TI", -12.34567, &mut b).unwrap();
        assert_eq!(
            decode(&b),
            Data::RateOfTurn {
                deg_per_min: -12.3457
            }
        );
        encode_vbw(*b"VD", 15.00004, -0.25, &mut b).unwrap();
        assert_eq!(
            decode(&b),
            Data::BodySpeeds {
                water_kn: Some((15.0, -0.25)),
                ground_kn: None
            }
        );
        encode_rsa(*b"II", -3.21, &mut b).unwrap();
        assert_eq!(
            decode(&b),
            Data::Rudder {
                starboard_deg: Some(-3.21),
                port_deg: None
            }
        );
        encode_pdpts(7, 123_456_789_012, &mut b).unwrap();
        assert_eq!(
            b.as_str(),
            format!(
                "$PDPTS,7,123456789012*{:02X}\r\n",
                checksum(b"PDPTS,7,123456789012")
            )
        );
        assert_eq!(
            decode(&b),
            Data::LinkStamp {
                seq: 7,
                sent_ns: 123_456_789_012
            }
        );
        assert!(encode_rot(*b"TI", f64::NAN, &mut b).is_err());
    }

    /// Catches the ship-like sentences of the simulated vessel (RMC with date, VTG, ZDA,
    /// HDT) not reading back through our parsers as what was meant: date, time, speed,
    /// course, heading; and a GGA's satellites/HDOP not written as given.
    #[test]
    fn ship_sentences_round_trip_with_time_date_speed_and_course() {
        use crate::nmea::sentences::parse as parse_decoded;
        let decoded = |b: &SentenceBuf| {
            let line = b.as_bytes().strip_suffix(b"\r\n").unwrap();
            match classify(line, ChecksumPolicy::Require) {
                LineClass::Sentence(f) => parse_decoded(&f).unwrap(),
                other => panic!("{other:?}: {}", b.as_str()),
            }
        };
        let date = Date {
            day: 2,
            month: 1,
            year: 2026,
        };
        let mut b = SentenceBuf::new();
        encode_rmc(*b"GP", 3_661.25, date, (55.5, 12.25), 3.5, 359.999, &mut b).unwrap();
        assert!(b.as_bytes().len() <= 82, "{}", b.as_str());
        assert!(b.as_str().contains(",020126,"), "{}", b.as_str());
        let d = decoded(&b);
        assert_eq!(d.utc_s, Some(3_661.25));
        match d.data {
            Data::Fix {
                lat_deg,
                sog_kn,
                cog_deg,
                ..
            } => {
                assert!((lat_deg - 55.5).abs() < 1e-9);
                assert_eq!((sog_kn, cog_deg), (Some(3.5), Some(0.0)));
            }
            other => panic!("{other:?}"),
        }
        encode_vtg(*b"GP", 1.25, 90.5, &mut b).unwrap();
        assert_eq!(
            decoded(&b).data,
            Data::CourseOverGround {
                sog_kn: Some(1.25),
                cog_deg: Some(90.5)
            }
        );
        encode_zda(*b"GP", 86_399.5, date, &mut b).unwrap();
        assert!(b
            .as_str()
            .starts_with("$GPZDA,235959.500,02,01,2026,00,00*"));
        let d = decoded(&b);
        assert_eq!(d.utc_s, Some(86_399.5));
        assert_eq!(
            d.data,
            Data::Time {
                date: Some((2, 1, 2026))
            }
        );
        encode_hdt(*b"HE", -0.25, &mut b).unwrap();
        match decoded(&b).data {
            Data::Heading { true_deg, .. } => assert!((true_deg - 359.75).abs() < 1e-4),
            other => panic!("{other:?}"),
        }
        encode_gga(*b"GP", 0.0, 55.0, 12.0, 9, 1.7, &mut b).unwrap();
        assert!(b.as_str().contains(",1,09,1.7,"), "{}", b.as_str());
    }

    /// Catches a checksum over the wrong bytes (e.g. including `$`) or lower-case hex:
    /// the expected strings are constructed by hand and their checksums computed
    /// independently (Python XOR over the text between `$` and `*`).
    #[test]
    fn ror_and_trc_text_and_checksums() {
        let mut b = SentenceBuf::new();
        let ror = RudderOrder {
            starboard_deg: -12.34,
            port_deg: None,
            source: Location::Bridge,
        };
        encode_ror(*b"AG", &ror, &mut b).unwrap();
        assert_eq!(b.as_str(), "$AGROR,-12.3,A,,V,B*03\r\n");
        let trc = ThrusterOrder {
            thruster: 1,
            rpm: Some((55.0, RpmMode::Percent)),
            pitch: None,
            azimuth_deg: None,
            location: Location::Bridge,
        };
        encode_trc(*b"AG", &trc, &mut b).unwrap();
        assert_eq!(b.as_str(), "$AGTRC,1,55.0,P,,V,,B,C*6B\r\n");
    }

    /// Catches encoded sentences our own reader would reject (framing/checksum drift).
    #[test]
    fn encoded_sentences_pass_our_reader() {
        let mut b = SentenceBuf::new();
        let trc = ThrusterOrder {
            thruster: 2,
            rpm: Some((-30.5, RpmMode::Rpm)),
            pitch: Some((12.0, PitchMode::Degrees)),
            azimuth_deg: Some(359.9),
            location: Location::EngineControlRoom,
        };
        encode_trc(*b"AG", &trc, &mut b).unwrap();
        let line = b.as_bytes().strip_suffix(b"\r\n").unwrap();
        assert!(matches!(
            classify(line, ChecksumPolicy::Require),
            LineClass::Sentence(_)
        ));
    }

    /// Catches NaN or out-of-range orders leaking onto the wire.
    #[test]
    fn bad_orders_are_refused() {
        let mut b = SentenceBuf::new();
        let mut ror = RudderOrder {
            starboard_deg: f64::NAN,
            port_deg: None,
            source: Location::Bridge,
        };
        assert!(matches!(
            encode_ror(*b"AG", &ror, &mut b),
            Err(EncodeError::NonFinite { .. })
        ));
        ror.starboard_deg = 95.0;
        assert!(matches!(
            encode_ror(*b"AG", &ror, &mut b),
            Err(EncodeError::OutOfRange { .. })
        ));
        assert_eq!(
            encode_ror(
                *b"ag",
                &RudderOrder {
                    starboard_deg: 1.0,
                    ..ror
                },
                &mut b
            ),
            Err(EncodeError::Talker)
        );
    }
}
