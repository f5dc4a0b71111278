//! A controller command (rudder rad, thrust X°) → the ROR and TRC sentences sent to the
//! vessel. Fixed buffers: callable on the per-tick path.

use crate::config::ThrustMap;
use crate::nmea::encode::{
    encode_ror, encode_trc, EncodeError, Location, RpmMode, RudderOrder, SentenceBuf, ThrusterOrder,
};

/// Encodes commands with one talker and thrust map.
#[derive(Clone)]
pub struct CommandEncoder {
    talker: [u8; 2],
    map: ThrustMap,
    ror: SentenceBuf,
    trc: SentenceBuf,
}

impl CommandEncoder {
    /// Talker `AG` (autopilot, general) is a sensible default; `map` must be validated.
    pub fn new(talker: [u8; 2], map: ThrustMap) -> Self {
        Self {
            talker,
            map,
            ror: SentenceBuf::new(),
            trc: SentenceBuf::new(),
        }
    }

    /// Encodes one command; on success [`CommandEncoder::ror`] and
    /// [`CommandEncoder::trc`] hold the sentences (CR LF included). On error neither is
    /// meant to be sent.
    pub fn encode(&mut self, rudder_rad: f64, thrust_x0: f64) -> Result<(), EncodeError> {
        if !thrust_x0.is_finite() {
            return Err(EncodeError::NonFinite {
                field: "thrust order",
            });
        }
        encode_ror(
            self.talker,
            &RudderOrder {
                starboard_deg: rudder_rad.to_degrees(),
                port_deg: None,
                source: Location::Bridge,
            },
            &mut self.ror,
        )?;
        encode_trc(
            self.talker,
            &ThrusterOrder {
                thruster: self.map.thruster,
                rpm: Some((self.map.demand_percent(thrust_x0), RpmMode::Percent)),
                pitch: None,
                azimuth_deg: None,
                location: Location::Bridge,
            },
            &mut self.trc,
        )
    }

    /// The last encoded ROR sentence.
    pub fn ror(&self) -> &[u8] {
        self.ror.as_bytes()
    }

    /// The last encoded TRC sentence.
    pub fn trc(&self) -> &[u8] {
        self.trc.as_bytes()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Catches radians sent as degrees and the thrust map not being applied.
    #[test]
    fn command_becomes_ror_and_trc() {
        let mut e = CommandEncoder::new(*b"AG", ThrustMap::default());
        e.encode(-0.1, 0.25).unwrap();
        let ror = std::str::from_utf8(e.ror()).unwrap();
        let trc = std::str::from_utf8(e.trc()).unwrap();
        assert!(ror.starts_with("$AGROR,-5.7,A,,V,B*"), "{ror}");
        assert!(trc.starts_with("$AGTRC,1,25.0,P,,V,,B,C*"), "{trc}");
        assert!(e.encode(f64::NAN, 0.0).is_err());
        assert!(e.encode(0.0, f64::INFINITY).is_err());
    }
}
