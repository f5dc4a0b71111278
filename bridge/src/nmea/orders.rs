//! The actuator side of the link: ROR and TRC as a vessel reads them (the simulated NMEA
//! vessel obeys them). The inverse of [`super::encode::encode_ror`] and
//! [`super::encode::encode_trc`].
//!
//! * `$--ROR,x.x,A,x.x,a,a`: the starboard (or single) rudder order must have status `A`;
//!   a port order with status `A` is averaged in (twin rudders on one servo model).
//! * `$--TRC,n,x.x,P,…,C`: the sentence status must be `C` (a command; `R` is a status
//!   report and is ignored) and the RPM demand in per cent (`P`).
//!
//! Anything else framed correctly but unusable is [`OrderError::Invalid`]; values that
//! do not parse are [`OrderError::Malformed`]. Neither ever panics.

use super::line::{classify, ChecksumPolicy, LineClass};

/// An order read from one sentence.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Order {
    /// Rudder order (deg, positive = bow to starboard).
    Rudder {
        /// The angle.
        deg: f64,
    },
    /// Thruster RPM demand (per cent of maximum).
    Thrust {
        /// Thruster number.
        thruster: u8,
        /// Demand (%).
        percent: f64,
    },
}

/// Why a line is not an order.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum OrderError {
    /// Not a checksummed sentence (bad checksum, garbage, too long).
    #[error("not a valid sentence")]
    Framing,
    /// A sentence other than ROR/TRC.
    #[error("not an ROR or TRC sentence")]
    Unsupported,
    /// ROR/TRC whose fields do not parse or are out of range.
    #[error("malformed order")]
    Malformed,
    /// Status not `A` (ROR), not `C` or not a per-cent demand (TRC).
    #[error("order not valid (status, or an RPM demand not in per cent)")]
    Invalid,
}

fn num(s: &str, lo: f64, hi: f64) -> Result<f64, OrderError> {
    if s.is_empty()
        || !s
            .bytes()
            .all(|b| b.is_ascii_digit() || matches!(b, b'.' | b'-' | b'+'))
    {
        return Err(OrderError::Malformed);
    }
    match s.parse::<f64>() {
        Ok(v) if v.is_finite() && (lo..=hi).contains(&v) => Ok(v),
        _ => Err(OrderError::Malformed),
    }
}

/// Parses one line (without its line end) as an order; checksum required.
pub fn parse_order(line: &[u8]) -> Result<Order, OrderError> {
    let frame = match classify(line, ChecksumPolicy::Require) {
        LineClass::Sentence(f) => f,
        _ => return Err(OrderError::Framing),
    };
    let mut f = [""; 10];
    let mut n = 0;
    for x in frame.fields.split(',') {
        if n == f.len() {
            return Err(OrderError::Malformed);
        }
        f[n] = x;
        n += 1;
    }
    match &frame.kind {
        b"ROR" => {
            if f[1] != "A" {
                return Err(OrderError::Invalid);
            }
            let stbd = num(f[0], -90.0, 90.0)?;
            let deg = if f[3] == "A" {
                0.5 * (stbd + num(f[2], -90.0, 90.0)?)
            } else {
                stbd
            };
            Ok(Order::Rudder { deg })
        }
        b"TRC" => {
            if n < 8 {
                return Err(OrderError::Malformed);
            }
            if f[7] != "C" || f[2] != "P" {
                return Err(OrderError::Invalid);
            }
            let thruster = num(f[0], 0.0, 9.0)? as u8;
            Ok(Order::Thrust {
                thruster,
                percent: num(f[1], -100.0, 100.0)?,
            })
        }
        _ => Err(OrderError::Unsupported),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::nmea::encode::{
        encode_ror, encode_trc, Location, RpmMode, RudderOrder, SentenceBuf, ThrusterOrder,
    };

    fn line(b: &SentenceBuf) -> &[u8] {
        b.as_bytes().strip_suffix(b"\r\n").unwrap()
    }

    /// Catches the vessel misreading the bridge's own orders (sign, units, thruster) or
    /// obeying a status report, a bad checksum or a non-per-cent demand.
    #[test]
    fn orders_round_trip_and_bad_ones_are_refused() {
        let mut b = SentenceBuf::new();
        let ror = RudderOrder {
            starboard_deg: -12.34,
            port_deg: None,
            source: Location::Bridge,
        };
        encode_ror(*b"AG", &ror, &mut b).unwrap();
        assert_eq!(parse_order(line(&b)), Ok(Order::Rudder { deg: -12.3 }));
        let trc = ThrusterOrder {
            thruster: 1,
            rpm: Some((-55.5, RpmMode::Percent)),
            pitch: None,
            azimuth_deg: None,
            location: Location::Bridge,
        };
        encode_trc(*b"AG", &trc, &mut b).unwrap();
        assert_eq!(
            parse_order(line(&b)),
            Ok(Order::Thrust {
                thruster: 1,
                percent: -55.5
            })
        );
        let rpm = ThrusterOrder {
            rpm: Some((50.0, RpmMode::Rpm)),
            ..trc
        };
        encode_trc(*b"AG", &rpm, &mut b).unwrap();
        assert_eq!(parse_order(line(&b)), Err(OrderError::Invalid));
        // A status report (R), correctly checksummed.
        let report = "$AGTRC,1,20.0,P,,V,,B,R*";
        let body = &report[1..report.len() - 1];
        let cs = crate::nmea::line::checksum(body.as_bytes());
        let report = format!("{report}{cs:02X}");
        assert_eq!(parse_order(report.as_bytes()), Err(OrderError::Invalid));
        assert_eq!(
            parse_order(b"$AGROR,2.9,A,,V,B*00"),
            Err(OrderError::Framing)
        );
        assert_eq!(
            parse_order(b"$AGROR,2.9,V,,V,B*02"),
            Err(OrderError::Invalid)
        );
        assert_eq!(
            parse_order(b"$HEHDT,41.87,T*25"),
            Err(OrderError::Unsupported)
        );
        assert_eq!(parse_order(b"\xff\x00garbage"), Err(OrderError::Framing));
    }
}
