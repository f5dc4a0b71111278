//! The NMEA sensor bridge ([`bridge::NmeaSource`]) as a [`StateSource`] of the tick
//! loop: the second source beside the simulator, so that the clock, the deadline, the
//! handshake, hold/safe and the TickSample are the same code for both.
//!
//! `state` is the bridge's assembled sample (flags `SOURCE_BRIDGE`, `VALID`, `DEGRADED`,
//! `STALE` as the bridge judged them); `apply` clamps the command to the vessel's limits
//! (as the simulator does: a non-finite order becomes 0) and sends it as ROR + TRC.

use bridge::NmeaSource;
use shared::{StateSample, VesselConfig};

use crate::simulator::clamp_to_vessel;
use crate::source::{SourceError, StateSource};

/// The bridge on the tick loop.
pub struct BridgeSource {
    /// The bridge (input thread, state assembly, command encoder and sink).
    pub nmea: NmeaSource,
    vessel: VesselConfig,
}

impl BridgeSource {
    /// The bridge `nmea`, clamping commands to `vessel`'s limits.
    pub fn new(nmea: NmeaSource, vessel: VesselConfig) -> Self {
        Self { nmea, vessel }
    }
}

impl StateSource for BridgeSource {
    fn state(&mut self, seq: u64, now_ns: u64) -> Result<StateSample, SourceError> {
        Ok(self.nmea.state(seq, now_ns))
    }

    fn apply(&mut self, command: [f64; 2]) -> Result<[f64; 2], SourceError> {
        let c = clamp_to_vessel(&self.vessel, command);
        // Clamped and finite, the order always encodes; an error would be a bug of the
        // encoder's ranges, and the link cannot carry it: the run stops with it.
        // Past the bridge's hold limit without a usable state, the safe orders go
        // instead: those are what is applied.
        self.nmea
            .apply([c.rudder, c.thrust])
            .map_err(|e| SourceError::Link(e.to_string()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use bridge::io::{Endpoint, SourceOptions};
    use bridge::{BridgeConfig, NmeaSourceOptions};
    use std::net::UdpSocket;
    use std::time::Duration;

    /// Catches an adapter that passes unclamped or non-finite orders to the wire, or
    /// reports something other than what it sent as applied.
    #[test]
    fn the_bridge_source_clamps_and_sends() {
        let probe = UdpSocket::bind("127.0.0.1:0").unwrap();
        let in_addr = probe.local_addr().unwrap().to_string();
        drop(probe);
        let rx = UdpSocket::bind("127.0.0.1:0").unwrap();
        rx.set_read_timeout(Some(Duration::from_secs(5))).unwrap();
        let vessel = VesselConfig::mariner();
        let opts = NmeaSourceOptions {
            nmea_in: Endpoint::parse("--nmea-in", &format!("udp://{in_addr}")).unwrap(),
            also_in: Vec::new(),
            commands_out: Some(
                Endpoint::parse(
                    "--commands-out",
                    &format!("udp://{}", rx.local_addr().unwrap()),
                )
                .unwrap(),
            ),
            datum: None,
            config: BridgeConfig::default(),
            source: SourceOptions::default(),
            talker: *b"AG",
        };
        let nmea = NmeaSource::open(opts, shared::clock::monotonic_ns()).unwrap();
        let mut src = BridgeSource::new(nmea, vessel.clone());
        let s = src.state(0, shared::clock::monotonic_ns()).unwrap();
        assert_ne!(s.flags & shared::sample::state_flags::SOURCE_BRIDGE, 0);
        let applied = src.apply([1.0, f64::NAN]).unwrap();
        assert_eq!(applied, [vessel.limits.max_rudder_deg.to_radians(), 0.0]);
        let mut buf = [0u8; 128];
        let n = rx.recv(&mut buf).unwrap();
        assert!(buf[..n].starts_with(b"$AGROR,40.0,A"), "{:?}", &buf[..n]);
        let _dyn: &mut dyn StateSource = &mut src;
    }
}
