//! The bridge as a state source for a tick loop: NMEA in → `StateSample` per tick;
//! command per tick → ROR + TRC out.
//!
//! [`NmeaSource::state`] drains the reader thread's handoff (non-blocking), then samples
//! the assembled state; [`NmeaSource::apply`] encodes the command into fixed buffers
//! and sends it on a non-blocking UDP socket. Neither allocates nor blocks, so both can
//! run on the per-tick path; the plant's tick loop wraps this type in its `StateSource`
//! trait.
//!
//! # NMEA link latency
//!
//! A `$PDPTS,seq,sent_ns` sentence (the simulated vessel sends one after each batch of
//! sensor sentences, stamped with CLOCK_MONOTONIC just before the send) is not vessel
//! state: [`NmeaSource::state`] records `rx_ns − sent_ns` into [`NmeaSource::link`],
//! where `rx_ns` is the reader thread's clock right after the sentence was framed,
//! checksummed and parsed. So the figure is one way, vessel `send` → bridge parse:
//! the UDP loopback, the reader thread's wake-up and the line reader, on one host (the
//! two clocks are the same clock only there). It does not include the wait in the
//! handoff until the next tick (that is the sample's age, bounded by one period).

use serde::Serialize;
use shared::StateSample;

use crate::command::CommandEncoder;
use crate::config::{BridgeConfig, ConfigError};
use crate::geo::LatLon;
use crate::hold::{HoldGuard, ReferenceLost, SAFE_ORDERS};
use crate::io::{CommandSink, Endpoint, IoError, LineSource, SourceOptions};
use crate::nmea::encode::EncodeError;
use crate::nmea::sentences::Data;
use crate::nmea::Counters;
use crate::serve::{NmeaServer, OwnShip, ServeStats};
use crate::state::{Assessment, StateAssembler};

/// How to open an [`NmeaSource`].
#[derive(Debug, Clone)]
pub struct NmeaSourceOptions {
    /// Where NMEA comes from (input 0).
    pub nmea_in: Endpoint,
    /// Further inputs (a second receiver on its own port…): inputs 1, 2, …, each read by
    /// its own reader thread. A reference is told apart by input and talker ID
    /// ([`crate::select::RefKey`]), so two receivers that both speak `GP` on two inputs
    /// are two references.
    pub also_in: Vec<Endpoint>,
    /// Where ROR/TRC go (`None`: commands are only noted, e.g. replaying a file).
    pub commands_out: Option<Endpoint>,
    /// Datum of the local frame (`None`: the first valid fix).
    pub datum: Option<LatLon>,
    /// Limits and thrust map.
    pub config: BridgeConfig,
    /// Reader options (replay speed, checksum policy, handoff size).
    pub source: SourceOptions,
    /// Talker of the command sentences.
    pub talker: [u8; 2],
}

/// Opening or running the source failed.
#[derive(Debug, thiserror::Error)]
pub enum SourceError {
    /// Bad configuration (exit code 2).
    #[error(transparent)]
    Config(#[from] ConfigError),
    /// Opening the input or output failed.
    #[error(transparent)]
    Io(#[from] IoError),
    /// The command could not be encoded (nothing was sent).
    #[error("command not sent: {0}")]
    Encode(#[from] EncodeError),
}

/// The NMEA bridge as a state source.
pub struct NmeaSource {
    /// Input 0 first; at most 255 (the input index is a `u8`).
    inputs: Vec<LineSource>,
    state: StateAssembler,
    encoder: CommandEncoder,
    sink: Option<CommandSink>,
    hold: HoldGuard,
    server: Option<NmeaServer>,
    received: u64,
    link: hdrhistogram::Histogram<u64>,
    link_unordered: u64,
}

/// The NMEA link latency so far (ns), from `$PDPTS` stamps.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct LinkLatency {
    /// Stamps measured.
    pub count: u64,
    /// Median (ns).
    pub p50: u64,
    /// 90th percentile (ns).
    pub p90: u64,
    /// 99th percentile (ns).
    pub p99: u64,
    /// 99.9th percentile (ns).
    pub p999: u64,
    /// Largest (ns).
    pub max: u64,
    /// Mean (ns).
    pub mean: f64,
    /// Stamps received before they were sent (another host's clock): not measured.
    pub unordered: u64,
}

impl NmeaSource {
    /// Validates the configuration, opens input and output, starts the reader thread.
    /// `origin_ns` (monotonic) is `t_sim = 0`.
    pub fn open(opts: NmeaSourceOptions, origin_ns: u64) -> Result<Self, SourceError> {
        opts.config.validate()?;
        let mut inputs = Vec::with_capacity(1 + opts.also_in.len());
        for ep in std::iter::once(&opts.nmea_in)
            .chain(&opts.also_in)
            .take(255)
        {
            inputs.push(LineSource::spawn(ep, opts.source)?);
        }
        let sink = opts
            .commands_out
            .as_ref()
            .map(CommandSink::open)
            .transpose()?;
        Ok(Self {
            inputs,
            state: StateAssembler::new(opts.config, opts.datum, origin_ns),
            encoder: CommandEncoder::new(opts.talker, opts.config.thrust),
            sink,
            hold: HoldGuard::new(opts.config.hold_limit_s),
            server: None,
            received: 0,
            // 1 ns .. 10 s, 3 significant digits: allocated here, never while recording.
            link: hdrhistogram::Histogram::new_with_bounds(1, 10_000_000_000, 3).map_err(|e| {
                IoError::Socket {
                    what: "cannot create the link histogram",
                    addr: e.to_string(),
                    source: std::io::Error::other("histogram bounds"),
                }
            })?,
            link_unordered: 0,
        })
    }

    /// The state for tick `seq` at `now_ns`: everything received so far is applied
    /// first. Never blocks.
    pub fn state(&mut self, seq: u64, now_ns: u64) -> StateSample {
        let state = &mut self.state;
        let (link, unordered) = (&mut self.link, &mut self.link_unordered);
        let mut n = 0u64;
        for (index, input) in (0u8..).zip(self.inputs.iter_mut()) {
            input.drain(|r| {
                if let Data::LinkStamp { sent_ns, .. } = r.decoded.data {
                    match r.rx_ns.checked_sub(sent_ns) {
                        Some(d) => link.saturating_record(d),
                        None => *unordered += 1,
                    }
                } else {
                    state.apply_from(index, &r.decoded, r.rx_ns);
                }
                n += 1;
            });
        }
        self.received += n;
        let s = self.state.sample_at(now_ns, seq);
        let usable = s.flags & shared::sample::state_flags::VALID != 0;
        self.hold.observe(seq, s.t_sim, usable);
        if let (Some(server), Some(frame), true) = (&mut self.server, self.state.frame(), usable) {
            let l = self.state.latest();
            let heading_deg = s.psi.to_degrees();
            server.offer(
                OwnShip {
                    lat_lon: frame.to_geodetic(s.x, s.y),
                    heading_deg,
                    sog_kn: l.sog_kn.unwrap_or(0.0),
                    cog_deg: l.cog_deg.unwrap_or(heading_deg),
                },
                now_ns,
            );
        }
        s
    }

    /// Serves own-ship sentences (RMC, HDT) to TCP clients from now on ([`crate::serve`]).
    pub fn serve(&mut self, server: NmeaServer) {
        self.server = Some(server);
    }

    /// The own-ship server's counters, if one serves.
    pub fn serve_stats(&self) -> Option<ServeStats> {
        self.server.as_ref().map(NmeaServer::stats)
    }

    /// Sends the command (rudder rad, thrust X°) as ROR + TRC and notes it as the
    /// applied actuator state; past the hold limit without a usable state the safe
    /// orders go instead ([`crate::hold`]). Returns the orders sent. A send that fails
    /// is counted by the sink, not an error.
    pub fn apply(&mut self, command: [f64; 2]) -> Result<[f64; 2], SourceError> {
        let command = if self.hold.lost() {
            SAFE_ORDERS
        } else {
            command
        };
        self.encoder.encode(command[0], command[1])?;
        self.state.note_command(command[0], command[1]);
        if let Some(sink) = &mut self.sink {
            sink.send(self.encoder.ror());
            sink.send(self.encoder.trc());
        }
        Ok(command)
    }

    /// Episodes of the safe orders after the hold limit (`reference_lost`).
    pub fn reference_lost(&self) -> &ReferenceLost {
        self.hold.record()
    }

    /// The NMEA link latency measured so far.
    pub fn link(&self) -> LinkLatency {
        let h = &self.link;
        if h.is_empty() {
            return LinkLatency {
                unordered: self.link_unordered,
                ..LinkLatency::default()
            };
        }
        LinkLatency {
            count: h.len(),
            p50: h.value_at_quantile(0.5),
            p90: h.value_at_quantile(0.9),
            p99: h.value_at_quantile(0.99),
            p999: h.value_at_quantile(0.999),
            max: h.max(),
            mean: h.mean(),
            unordered: self.link_unordered,
        }
    }

    /// The NMEA link latency histogram (ns).
    pub fn link_histogram(&self) -> &hdrhistogram::Histogram<u64> {
        &self.link
    }

    /// Why the last sample was flagged as it was.
    pub fn assessment(&self) -> Assessment {
        self.state.assessment()
    }

    /// The readers' line counters, summed over the inputs.
    pub fn counters(&self) -> Counters {
        self.inputs
            .iter()
            .fold(Counters::default(), |acc, i| acc.plus(&i.counters()))
    }

    /// The line counters of each input (input 0 first).
    pub fn counters_per_input(&self) -> Vec<Counters> {
        self.inputs.iter().map(LineSource::counters).collect()
    }

    /// Every position and heading reference's counts (allocates: for the summary).
    pub fn references(&self) -> crate::state::References {
        self.state.references()
    }

    /// Decoded sentences applied so far, and dropped because a handoff was full.
    pub fn received_and_dropped(&self) -> (u64, u64) {
        (
            self.received,
            self.inputs.iter().map(LineSource::dropped).sum(),
        )
    }

    /// Command datagrams sent and not sent.
    pub fn commands_sent_and_dropped(&self) -> (u64, u64) {
        self.sink
            .as_ref()
            .map_or((0, 0), |s| (s.sent(), s.dropped()))
    }

    /// Every input has been read to its end (only file inputs ever are).
    pub fn input_finished(&self) -> bool {
        self.inputs.iter().all(LineSource::finished)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use shared::sample::state_flags;
    use std::net::UdpSocket;
    use std::time::{Duration, Instant};

    /// Catches the two halves not being wired: sentences sent to the input must reach
    /// the sample, a `$PDPTS` stamp must be measured as link latency (not dropped as
    /// proprietary), and a command must come out as ROR + TRC on the output.
    #[test]
    fn nmea_in_state_out_command_in_nmea_out() {
        let free = |s: &UdpSocket| s.local_addr().unwrap().to_string();
        let probe = UdpSocket::bind("127.0.0.1:0").unwrap();
        let in_addr = free(&probe);
        drop(probe);
        let vessel_cmd = UdpSocket::bind("127.0.0.1:0").unwrap();
        vessel_cmd
            .set_read_timeout(Some(Duration::from_secs(5)))
            .unwrap();
        let opts = NmeaSourceOptions {
            nmea_in: Endpoint::parse("--nmea-in", &format!("udp://{in_addr}")).unwrap(),
            also_in: Vec::new(),
            commands_out: Some(
                Endpoint::parse("--commands-out", &format!("udp://{}", free(&vessel_cmd))).unwrap(),
            ),
            datum: None,
            config: BridgeConfig::default(),
            source: SourceOptions::default(),
            talker: *b"AG",
        };
        let mut src = NmeaSource::open(opts, shared::clock::monotonic_ns()).unwrap();
        let vessel = UdpSocket::bind("127.0.0.1:0").unwrap();
        // Real sentences (MediaTek GGA, iXblue THS): position and heading → VALID.
        vessel
            .send_to(
                format!(
                    "$GNGGA,201153.000,5543.5012,N,01221.2129,E,1,15,0.77,68.8,M,41.7,M,,*4F\r\n\
                     $HETHS,191.75,A*16\r\n{}",
                    {
                        let mut b = crate::nmea::encode::SentenceBuf::new();
                        crate::nmea::encode::encode_pdpts(0, shared::clock::monotonic_ns(), &mut b)
                            .unwrap();
                        b.as_str().to_string()
                    }
                )
                .as_bytes(),
                &in_addr,
            )
            .unwrap();
        let t0 = Instant::now();
        let mut s = src.state(0, shared::clock::monotonic_ns());
        while s.flags & state_flags::VALID == 0 && t0.elapsed() < Duration::from_secs(5) {
            std::thread::sleep(Duration::from_millis(5));
            s = src.state(0, shared::clock::monotonic_ns());
        }
        assert_ne!(s.flags & state_flags::VALID, 0, "{:?}", src.counters());
        // The stamp sent with them is measured (on this host: received after it was sent).
        while src.link().count == 0 && t0.elapsed() < Duration::from_secs(5) {
            std::thread::sleep(Duration::from_millis(5));
            src.state(0, shared::clock::monotonic_ns());
        }
        let link = src.link();
        assert_eq!((link.count, link.unordered), (1, 0), "{link:?}");
        assert!(link.max > 0 && link.max < 5_000_000_000, "{link:?}");
        // THS 191.75° is the first heading: published in (−180°, 180°], as −168.25°.
        assert!(
            (s.psi.to_degrees() - (191.75 - 360.0)).abs() < 1e-9,
            "{}",
            s.psi
        );
        src.apply([0.05, 0.2]).unwrap();
        let mut buf = [0u8; 128];
        let n = vessel_cmd.recv(&mut buf).unwrap();
        assert!(buf[..n].starts_with(b"$AGROR,2.9,A,,V,B*"));
        let n = vessel_cmd.recv(&mut buf).unwrap();
        assert!(buf[..n].starts_with(b"$AGTRC,1,20.0,P,,V,,B,C*"));
        assert_eq!(src.state(1, shared::clock::monotonic_ns()).rudder, 0.05);
        assert!(src.apply([f64::NAN, 0.0]).is_err());
    }

    /// Catches a second `--nmea-in` not read, or its sentences merged with the first
    /// input's (the input index lost): the same `GPGGA` talker on two UDP inputs makes
    /// two position references, inputs 0 and 1, and the summed line counters count both.
    #[test]
    fn two_inputs_with_one_talker_are_two_references() {
        let free = || {
            let p = UdpSocket::bind("127.0.0.1:0").unwrap();
            p.local_addr().unwrap().to_string()
        };
        let (a, b) = (free(), free());
        let opts = NmeaSourceOptions {
            nmea_in: Endpoint::parse("--nmea-in", &format!("udp://{a}")).unwrap(),
            also_in: vec![Endpoint::parse("--nmea-in", &format!("udp://{b}")).unwrap()],
            commands_out: None,
            datum: None,
            config: BridgeConfig::default(),
            source: SourceOptions::default(),
            talker: *b"AG",
        };
        let mut src = NmeaSource::open(opts, shared::clock::monotonic_ns()).unwrap();
        let tx = UdpSocket::bind("127.0.0.1:0").unwrap();
        let mut gga = crate::nmea::encode::SentenceBuf::new();
        let t0 = Instant::now();
        while src.references().position.len() < 2 && t0.elapsed() < Duration::from_secs(5) {
            for (addr, lon) in [(&a, 12.6), (&b, 12.600_01)] {
                crate::nmea::encode::encode_gga(*b"GP", 36_000.0, 55.7, lon, 12, 0.9, &mut gga)
                    .unwrap();
                tx.send_to(gga.as_bytes(), addr.as_str()).unwrap();
            }
            std::thread::sleep(Duration::from_millis(20));
            src.state(0, shared::clock::monotonic_ns());
        }
        let refs = src.references();
        let keys: Vec<(u8, &str)> = refs
            .position
            .iter()
            .map(|r| (r.input, r.talker.as_str()))
            .collect();
        assert!(
            keys.contains(&(0, "GP")) && keys.contains(&(1, "GP")),
            "{refs:?}"
        );
        let per_input = src.counters_per_input();
        assert_eq!(per_input.len(), 2);
        assert!(per_input.iter().all(|c| c.accepted >= 1), "{per_input:?}");
        // Read after the per-input counters (which only grow): at least their sum.
        assert!(src.counters().accepted >= per_input[0].accepted + per_input[1].accepted);
    }
}
