//! The simulated vessel that speaks NMEA: the Mariner simulator behind an NMEA 0183 link,
//! for running the whole loop through the sensor bridge (`plant run --nmea-out …
//! --nmea-cmd-in …`).
//!
//! # What it sends and obeys
//!
//! Each tick it sends one UDP datagram: the sensor sentences of the readings delivered
//! since the last tick, then `$IIRSA` (the rudder in force, exact) and `$PDPTS,seq,ns`
//! (CLOCK_MONOTONIC just before the send: the bridge measures the link latency from it).
//! The readings come from the scenario's sensor model ([`crate::sensors::SensorModel`]) at
//! the instruments' rates in **simulated** time, so a fast-paced run and a real-time one
//! send the same stream: GNSS → `$GPGGA`, gyro → `$HETHS`, rate of turn → `$TIROT`,
//! speed log → `$VDVBW` (speeds through the water). An instrument the scenario leaves out
//! (or every instrument, without a `[sensors]` table) sends its exact value every tick.
//! Positions go through the same flat-earth frame as the bridge's ([`LocalFrame`]) about
//! the datum, with 7 decimals of a minute (≈ 0.2 mm), headings with 5 decimals of a
//! degree: a ship holding station still changes its last digit, so the bridge's
//! frozen-value check does not trip on a held ship.
//!
//! It obeys `ROR` (rudder order, deg) and `TRC` (RPM demand in per cent, status `C`),
//! received on a non-blocking UDP socket and mapped back to X° through the vessel's
//! thrust map ([`ThrustMap::full_scale`]: ±`max_thrust` = ±100 %, as the bridge encodes
//! it). A line that is not a valid order is counted and ignored; a tick without a new
//! order keeps the orders in force, as a real steering gear and engine would.
//!
//! # Clock
//!
//! Until the first order arrives the ship is at its initial state and tick 0's
//! sentences are repeated every 100 ms (so the bridge has a state to show the controller
//! at its tick-0 handshake). The first order starts the clock: tick k ≥ 1 is due at
//! `t_first + P/2 + (k − 1)·P`, absolute (`clock_nanosleep`, `TIMER_ABSTIME`). The half
//! period puts the vessel's ticks midway between the bridge's (which start at its
//! handshake, when that first order went out), so the order the bridge sends at its tick
//! k has half a period to arrive before the vessel integrates with it, and the sentences
//! the vessel sends have half a period to arrive before the bridge's next tick. Each
//! tick: take the orders received, integrate one step `dt` with them (ramping, as the
//! plant does), record the truth, send the sentences. An overrun skips the due times
//! already past (counted), never bursts.
//!
//! # Truth
//!
//! The true state of every tick is kept in memory (allocated before the loop) and
//! written at the end as CSV (`--truth-out FILE`: `seq,t_sim,x,y,psi,u,v,r,rudder,thrust`,
//! SI): the report's hold figures of a bridge run are on this true position, not on the
//! noisy position the bridge received.
//!
//! # IEC 61162-450
//!
//! To a multicast group (`--nmea-out udp://239.192.0.1:60001[?iface=A.B.C.D]`, a
//! transmission group of a ship's network) the datagram is framed as IEC 61162-450
//! specifies: the `UdPbC\0` header, then each sentence behind a checksummed TAG block
//! `\s:GP0001,c:MS*hh\` (source identifier; `c:` the vessel's UTC in milliseconds, as
//! recorders and AIS networks write it), so the bridge takes its clock from the TAG
//! time. Sent from the interface `iface` names (the socket is bound to it), TTL 1.
//!
//! The loop does not allocate, log or lock; its syscalls are the clock, the sleep and the
//! two sockets (the link itself).

use std::io::Write;
use std::net::{Ipv4Addr, SocketAddr, ToSocketAddrs, UdpSocket};
use std::path::Path;

use bridge::config::ThrustMap;
use bridge::geo::{LatLon, LocalFrame};
use bridge::nmea::encode::{
    encode_gga, encode_hdt, encode_pdpts, encode_rmc, encode_rot, encode_rsa, encode_ths,
    encode_vbw, encode_vtg, encode_zda, Date, EncodeError, SentenceBuf,
};
use bridge::nmea::orders::{parse_order, Order};
use bridge::state::KNOT_MPS;
use shared::scenario::Sensors;
use shared::{Scenario, StateSample, VesselConfig};

use crate::sensors::{Reading, SensorModel};
use crate::source::{SimSource, StateSource};
use crate::tick::{Clock, Schedule};

/// How the vessel links and paces.
#[derive(Debug, Clone)]
pub struct VesselOptions {
    /// Where the sensor sentences go (`HOST:PORT`, UDP; a multicast `GROUP:PORT`).
    pub nmea_out: String,
    /// `Some(interface address)`: `nmea_out` is an IPv4 multicast group, sent to from
    /// that interface (unspecified: the kernel's route) with IEC 61162-450 framing.
    pub multicast_iface: Option<Ipv4Addr>,
    /// Where orders are received (`ADDR:PORT`, UDP, bound here).
    pub cmd_in: String,
    /// Datum of the local frame (the bridge must use the same one).
    pub datum: LatLon,
    /// Tick period (ns).
    pub period_ns: u64,
    /// Ticks to run (tick 0 included).
    pub steps: u64,
    /// How long tick 0 waits for the first order (ns).
    pub startup_timeout_ns: u64,
}

/// Vessel failures.
#[derive(Debug, thiserror::Error)]
pub enum VesselError {
    /// A socket could not be bound, resolved or connected (bad argument).
    #[error("{what} {addr}: {source}")]
    Socket {
        /// What was tried.
        what: &'static str,
        /// The address.
        addr: String,
        /// Why.
        source: std::io::Error,
    },
    /// No order arrived within the startup timeout.
    #[error("no order (ROR/TRC) arrived on {0} within the startup timeout")]
    NoOrders(String),
    /// The simulation failed.
    #[error("simulation failed at tick {tick}: {message}")]
    Sim {
        /// Tick.
        tick: u64,
        /// Why.
        message: String,
    },
    /// A sensor sentence could not be encoded (a diverged state).
    #[error("tick {tick}: {source}")]
    Encode {
        /// Tick.
        tick: u64,
        /// Why.
        source: EncodeError,
    },
    /// The truth file could not be written.
    #[error("cannot write {path}: {source}")]
    Truth {
        /// The path.
        path: String,
        /// Why.
        source: std::io::Error,
    },
}

/// Counters of a vessel run.
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize)]
pub struct VesselSummary {
    /// Ticks run (tick 0 included).
    pub ticks: u64,
    /// Due times skipped after overruns.
    pub skipped_periods: u64,
    /// Sentences sent.
    pub sentences: u64,
    /// Datagrams the socket refused (nobody listening yet, buffer full).
    pub datagrams_not_sent: u64,
    /// Rudder orders obeyed.
    pub rudder_orders: u64,
    /// Thrust orders obeyed.
    pub thrust_orders: u64,
    /// Lines received that were not valid orders (or for another thruster).
    pub bad_orders: u64,
    /// Vessel ticks that received no order since the previous one.
    pub ticks_without_order: u64,
}

/// One tick's true state (SI), as written to the truth file.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TruthRow {
    /// Vessel tick.
    pub seq: u64,
    /// The state.
    pub state: StateSample,
}

/// The truth file's header line.
pub const TRUTH_HEADER: &str = "seq,t_sim,x,y,psi,u,v,r,rudder,thrust";

/// Writes `rows` as the truth CSV.
pub fn write_truth(path: &Path, rows: &[TruthRow]) -> Result<(), VesselError> {
    let err = |source| VesselError::Truth {
        path: path.display().to_string(),
        source,
    };
    let f = std::fs::File::create(path).map_err(err)?;
    let mut w = std::io::BufWriter::new(f);
    writeln!(w, "{TRUTH_HEADER}").map_err(err)?;
    for r in rows {
        let s = &r.state;
        writeln!(
            w,
            "{},{},{},{},{},{},{},{},{},{}",
            r.seq, s.t_sim, s.x, s.y, s.psi, s.u, s.v, s.r, s.rudder, s.thrust
        )
        .map_err(err)?;
    }
    w.flush().map_err(err)
}

/// Which instruments the sensor model covers (the rest are sent exact every tick).
#[derive(Debug, Clone, Copy, Default)]
struct Modelled {
    gnss: bool,
    heading: bool,
    rot: bool,
    log: bool,
}

impl Modelled {
    fn of(s: Option<&Sensors>) -> Self {
        // An absent instrument (`[sensors] absent`) is the model's too: it sends nothing,
        // rather than the exact value an instrument left out of the tables sends.
        use shared::scenario::instrument;
        s.map_or_else(Self::default, |s| Self {
            gnss: s.gnss.is_some() || s.absent.contains(instrument::GNSS),
            heading: s.heading.is_some() || s.absent.contains(instrument::HEADING),
            rot: s.rot.is_some() || s.absent.contains(instrument::ROT),
            log: s.log.is_some() || s.absent.contains(instrument::LOG),
        })
    }
}

/// The datagram being built: sentences appended into a fixed buffer.
struct Datagram {
    bytes: [u8; 8192],
    len: usize,
    sentences: u64,
    /// The TAG block put before every sentence (IEC 61162-450), `tag[..tag_len]`.
    tag: [u8; 64],
    tag_len: usize,
}

/// The IEC 61162-450 datagram header.
const IEC_450_HEADER: &[u8] = b"UdPbC\0";
/// The vessel's source identifier in TAG blocks (`s:`).
const TAG_SOURCE: &str = "GP0001";

impl Datagram {
    fn push(&mut self, s: &SentenceBuf) {
        let b = s.as_bytes();
        let t = self.tag_len;
        // A full datagram drops the sentence (never happens at the rates modelled:
        // ~40 bytes a sentence (+ 30 of TAG block), 8 KiB a tick).
        if self.len + t + b.len() <= self.bytes.len() {
            self.bytes[self.len..self.len + t].copy_from_slice(&self.tag[..t]);
            self.len += t;
            self.bytes[self.len..self.len + b.len()].copy_from_slice(b);
            self.len += b.len();
            self.sentences += 1;
        }
    }

    /// Starts an IEC 61162-450 datagram: the header, and the TAG block
    /// `\s:GP0001,c:MS*hh\` for every sentence of it (no allocation).
    fn start_iec_450(&mut self, unix_ms: u64) {
        self.bytes[..IEC_450_HEADER.len()].copy_from_slice(IEC_450_HEADER);
        self.len = IEC_450_HEADER.len();
        let mut body = [0u8; 40];
        let n = {
            let mut w = &mut body[..];
            let _ = write!(w, "s:{TAG_SOURCE},c:{unix_ms}");
            40 - w.len()
        };
        let cs = bridge::nmea::line::checksum(&body[..n]);
        let mut w = &mut self.tag[..];
        let _ = w.write_all(b"\\");
        let _ = w.write_all(&body[..n]);
        let _ = write!(w, "*{cs:02X}\\");
        self.tag_len = 64 - w.len();
    }
}

/// The vessel: the simulator, the sensor model, the NMEA encoders and the orders in force.
pub struct NmeaVessel {
    sim: SimSource,
    sensors: Option<SensorModel>,
    modelled: Modelled,
    frame: LocalFrame,
    map: ThrustMap,
    order: [f64; 2],
    sb: SentenceBuf,
    dgram: Datagram,
    /// HDOP of the GNSS sentences (from the modelled noise).
    hdop: f64,
    /// The previous tick's true time and ground position (for the ground velocity).
    prev_ground: Option<(f64, f64, f64)>,
    /// Counters.
    pub summary: VesselSummary,
    got_order: bool,
    /// IEC 61162-450 framing (header + TAG blocks).
    iec_450: bool,
}

/// The UTC date of simulated time 0: the vessel's clock is 2026-01-01T00:00:00Z + t_sim.
pub const SIM_EPOCH_DAYS: i64 = 20_454;

/// The civil date of `t_sim` (s) on the vessel's clock ([`SIM_EPOCH_DAYS`] after
/// 1970-01-01).
pub fn sim_date(t_sim: f64) -> Date {
    Date::of_unix_day(SIM_EPOCH_DAYS + (t_sim / 86_400.0).floor() as i64)
}

/// A receiver's nominal range error (m): the modelled position noise σ over it is the
/// HDOP the vessel reports (σ 1 m → HDOP 0.7).
const NOMINAL_UERE_M: f64 = 1.5;

/// Satellites the simulated receiver reports in use (the model has no constellation).
const SATELLITES: u8 = 12;

/// What the GNSS sentences say beside the position: the ground velocity (m/s, north and
/// east) and the HDOP.
#[derive(Debug, Clone, Copy)]
struct GnssExtras {
    vel: (f64, f64),
    hdop: f64,
}

/// Encodes one reading into the datagram: GNSS as GGA + RMC + VTG (what a receiver
/// sends each epoch), the gyro as THS + HDT.
fn push_reading(
    d: &mut Datagram,
    sb: &mut SentenceBuf,
    frame: &LocalFrame,
    gnss: GnssExtras,
    r: Reading,
) -> Result<(), EncodeError> {
    match r {
        Reading::Position { t, x, y } => {
            let (lat, lon) = frame.to_geodetic(x, y);
            encode_gga(*b"GP", t, lat, lon, SATELLITES, gnss.hdop, sb)?;
            d.push(sb);
            let sog = gnss.vel.0.hypot(gnss.vel.1) / KNOT_MPS;
            let cog = gnss.vel.1.atan2(gnss.vel.0).to_degrees();
            encode_rmc(*b"GP", t, sim_date(t), (lat, lon), sog, cog, sb)?;
            d.push(sb);
            encode_vtg(*b"GP", sog, cog, sb)?;
        }
        Reading::Heading { psi, .. } => {
            encode_ths(*b"HE", psi.to_degrees(), sb)?;
            d.push(sb);
            encode_hdt(*b"HE", psi.to_degrees(), sb)?;
        }
        Reading::Rot { r, .. } => encode_rot(*b"TI", r.to_degrees() * 60.0, sb)?,
        Reading::Log { u, v, .. } => encode_vbw(*b"VD", u / KNOT_MPS, v / KNOT_MPS, sb)?,
    }
    d.push(sb);
    Ok(())
}

impl NmeaVessel {
    /// The vessel of `sc` on `vessel`, with its local frame about `datum`.
    pub fn new(
        sc: &Scenario,
        vessel: &VesselConfig,
        datum: LatLon,
    ) -> Result<Self, shared::ConfigError> {
        Ok(Self {
            sim: SimSource::for_scenario(sc, vessel)?,
            sensors: sc.sensors.as_ref().map(SensorModel::new),
            modelled: Modelled::of(sc.sensors.as_ref()),
            frame: LocalFrame::new(datum),
            map: ThrustMap::full_scale(vessel.limits.max_thrust),
            order: [0.0, 0.0],
            sb: SentenceBuf::new(),
            dgram: Datagram {
                bytes: [0; 8192],
                len: 0,
                sentences: 0,
                tag: [0; 64],
                tag_len: 0,
            },
            iec_450: false,
            hdop: sc
                .sensors
                .as_ref()
                .and_then(|s| s.gnss)
                .map_or(0.5, |g| (g.sigma_m / NOMINAL_UERE_M).clamp(0.5, 99.9)),
            prev_ground: None,
            summary: VesselSummary::default(),
            got_order: false,
        })
    }

    /// Frames every later datagram as IEC 61162-450 (header, TAG blocks with the
    /// vessel's UTC), for a multicast transmission group.
    pub fn set_iec_61162_450(&mut self, on: bool) {
        self.iec_450 = on;
    }

    /// The true state now (vessel tick `seq`).
    pub fn truth(&mut self, seq: u64) -> StateSample {
        // The simulator's state never fails to read.
        self.sim.state(seq, 0).unwrap_or_default()
    }

    /// Takes one datagram of orders: every valid ROR/TRC line updates the order in force.
    pub fn on_orders(&mut self, bytes: &[u8]) {
        for line in bytes.split(|&b| b == b'\n') {
            let line = line.strip_suffix(b"\r").unwrap_or(line);
            if line.is_empty() {
                continue;
            }
            match parse_order(line) {
                Ok(Order::Rudder { deg }) => {
                    self.order[0] = deg.to_radians();
                    self.summary.rudder_orders += 1;
                    self.got_order = true;
                }
                Ok(Order::Thrust { thruster, percent }) if thruster == self.map.thruster => {
                    self.order[1] = self.map.thrust_of(percent);
                    self.summary.thrust_orders += 1;
                    self.got_order = true;
                }
                _ => self.summary.bad_orders += 1,
            }
        }
    }

    /// The orders in force (rudder rad, thrust X°).
    pub fn order(&self) -> [f64; 2] {
        self.order
    }

    /// Integrates one step `dt` with the orders in force (clamped to the vessel).
    pub fn step(&mut self, tick: u64) -> Result<(), VesselError> {
        self.sim
            .apply(self.order)
            .map(|_| ())
            .map_err(|e| VesselError::Sim {
                tick,
                message: e.to_string(),
            })
    }

    /// Builds the datagram of vessel tick `seq` for the true state `truth`: the readings
    /// delivered up to `truth.t_sim` (exact values for unmodelled instruments), the
    /// rudder feedback, and the `$PDPTS` stamp (`stamp_ns`, taken by the caller just
    /// before it sends). Returns the bytes.
    pub fn sentences(
        &mut self,
        seq: u64,
        truth: &StateSample,
        stamp_ns: impl FnOnce() -> u64,
    ) -> Result<&[u8], EncodeError> {
        let (d, sb, frame) = (&mut self.dgram, &mut self.sb, &self.frame);
        d.len = 0;
        d.tag_len = 0;
        let m = self.modelled;
        let t = truth.t_sim;
        if self.iec_450 {
            let ms = (SIM_EPOCH_DAYS as f64 * 86_400.0 + t.max(0.0)) * 1000.0;
            d.start_iec_450(ms.round() as u64);
        }
        // The ground velocity over the last step (what a receiver's Doppler measures).
        let vel = match self.prev_ground {
            Some((tp, xp, yp)) if t > tp => ((truth.x - xp) / (t - tp), (truth.y - yp) / (t - tp)),
            Some(_) | None => (0.0, 0.0),
        };
        if self.prev_ground.is_none_or(|(tp, _, _)| t > tp) {
            self.prev_ground = Some((t, truth.x, truth.y));
        }
        let gnss = GnssExtras {
            vel,
            hdop: self.hdop,
        };
        // The receiver's clock first, every tick: the vessel's time in UTC (the bridge
        // takes its clock from it while fixes drop out).
        encode_zda(*b"GP", t, sim_date(t), sb)?;
        d.push(sb);
        let mut err = Ok(());
        if let Some(model) = &mut self.sensors {
            model.advance(truth.t_sim, truth, |r| {
                if err.is_ok() {
                    err = push_reading(d, sb, frame, gnss, r);
                }
            });
        }
        err?;
        if !m.gnss {
            push_reading(
                d,
                sb,
                frame,
                gnss,
                Reading::Position {
                    t,
                    x: truth.x,
                    y: truth.y,
                },
            )?;
        }
        if !m.heading {
            push_reading(d, sb, frame, gnss, Reading::Heading { t, psi: truth.psi })?;
        }
        if !m.rot {
            push_reading(d, sb, frame, gnss, Reading::Rot { t, r: truth.r })?;
        }
        if !m.log {
            push_reading(
                d,
                sb,
                frame,
                gnss,
                Reading::Log {
                    t,
                    u: truth.u,
                    v: truth.v,
                },
            )?;
        }
        encode_rsa(*b"II", truth.rudder.to_degrees(), sb)?;
        d.push(sb);
        encode_pdpts(seq, stamp_ns(), sb)?;
        d.push(sb);
        Ok(&d.bytes[..d.len])
    }
}

fn socket_err<'a>(
    what: &'static str,
    addr: &'a str,
) -> impl FnOnce(std::io::Error) -> VesselError + 'a {
    move |source| VesselError::Socket {
        what,
        addr: addr.to_string(),
        source,
    }
}

fn resolve(addr: &str) -> Result<SocketAddr, VesselError> {
    addr.to_socket_addrs()
        .map_err(socket_err("cannot resolve", addr))?
        .next()
        .ok_or_else(|| {
            socket_err("cannot resolve", addr)(std::io::Error::from(std::io::ErrorKind::NotFound))
        })
}

/// The vessel's two sockets.
struct Link {
    out: UdpSocket,
    cmd: UdpSocket,
    buf: [u8; 2048],
}

impl Link {
    fn open(o: &VesselOptions) -> Result<Self, VesselError> {
        let cmd = UdpSocket::bind(&o.cmd_in).map_err(socket_err("cannot bind", &o.cmd_in))?;
        cmd.set_nonblocking(true)
            .map_err(socket_err("cannot configure", &o.cmd_in))?;
        let target = resolve(&o.nmea_out)?;
        // To a multicast group: bound to the interface's address, which makes Linux send
        // the group's datagrams out of that interface.
        let local = match (o.multicast_iface, target.is_ipv4()) {
            (Some(i), _) => SocketAddr::from((i, 0)),
            (None, true) => SocketAddr::from((Ipv4Addr::UNSPECIFIED, 0)),
            (None, false) => SocketAddr::from((std::net::Ipv6Addr::UNSPECIFIED, 0)),
        };
        let out = UdpSocket::bind(local).map_err(socket_err("cannot bind for", &o.nmea_out))?;
        if o.multicast_iface.is_some() {
            out.set_multicast_ttl_v4(1)
                .and_then(|_| out.set_multicast_loop_v4(true))
                .map_err(socket_err("cannot configure", &o.nmea_out))?;
        }
        out.connect(target)
            .map_err(socket_err("cannot connect to", &o.nmea_out))?;
        out.set_nonblocking(true)
            .map_err(socket_err("cannot configure", &o.nmea_out))?;
        Ok(Self {
            out,
            cmd,
            buf: [0; 2048],
        })
    }

    /// Hands every datagram received so far to the vessel; never blocks.
    fn drain(&mut self, v: &mut NmeaVessel) {
        while let Ok(n) = self.cmd.recv(&mut self.buf) {
            v.on_orders(&self.buf[..n]);
        }
    }

    fn send(&self, v: &mut NmeaVessel, seq: u64, truth: &StateSample) -> Result<(), VesselError> {
        let out = &self.out;
        let bytes = v
            .sentences(seq, truth, shared::clock::monotonic_ns)
            .map_err(|source| VesselError::Encode { tick: seq, source })?;
        let ok = out.send(bytes).is_ok();
        let n = v.dgram.sentences;
        v.dgram.sentences = 0;
        if ok {
            v.summary.sentences += n;
        } else {
            v.summary.datagrams_not_sent += 1;
        }
        Ok(())
    }
}

/// How often tick 0 is re-sent while waiting for the first order.
const WAIT_RESEND_NS: u64 = 100_000_000;

/// Runs the vessel: `opts.steps` ticks (or until `stop`), then returns the counters and
/// the truth rows.
pub fn run(
    sc: &Scenario,
    vessel: &VesselConfig,
    opts: &VesselOptions,
    clock: &dyn Clock,
    stop: fn() -> bool,
) -> Result<(VesselSummary, Vec<TruthRow>), VesselError> {
    let mut v = NmeaVessel::new(sc, vessel, opts.datum).map_err(|e| VesselError::Sim {
        tick: 0,
        message: e.to_string(),
    })?;
    v.set_iec_61162_450(opts.multicast_iface.is_some());
    let mut link = Link::open(opts)?;
    let steps = opts.steps.max(1);
    let mut truth = Vec::with_capacity(usize::try_from(steps).unwrap_or(1 << 20).min(1 << 24));
    // Tick 0: the initial state, re-sent until the first order arrives.
    let s0 = v.truth(0);
    truth.push(TruthRow { seq: 0, state: s0 });
    let give_up = clock.now_ns().saturating_add(opts.startup_timeout_ns);
    let mut resend = 0;
    while !v.got_order {
        let now = clock.now_ns();
        if now >= resend {
            // Fresh sensor readings at t = 0 only once: the model has no later ones.
            link.send(&mut v, 0, &s0)?;
            resend = now + WAIT_RESEND_NS;
        }
        if now >= give_up || stop() {
            return Err(VesselError::NoOrders(opts.cmd_in.clone()));
        }
        clock.sleep_until((now + 1_000_000).min(resend));
        link.drain(&mut v);
    }
    v.summary.ticks = 1;
    let period = opts.period_ns.max(1);
    // Tick k ≥ 1 at t_first + P/2 + (k − 1)·P: the schedule's period p is due at
    // t0 + p·P, so t0 = t_first + P/2 − P.
    let first = clock.now_ns() + period / 2;
    // No command deadline here: a period is skipped once its due time has passed.
    let mut schedule = Schedule::new(first.saturating_sub(period), period, 0);
    for k in 1..steps {
        if stop() {
            break;
        }
        let slot = schedule.plan(clock.now_ns());
        clock.sleep_until(slot.due_ns);
        v.summary.skipped_periods += slot.skipped_before;
        let before = v.summary.rudder_orders + v.summary.thrust_orders;
        link.drain(&mut v);
        if v.summary.rudder_orders + v.summary.thrust_orders == before {
            v.summary.ticks_without_order += 1;
        }
        v.step(k)?;
        let s = v.truth(k);
        if truth.len() < truth.capacity() {
            truth.push(TruthRow { seq: k, state: s });
        }
        link.send(&mut v, k, &s)?;
        v.summary.ticks += 1;
    }
    Ok((v.summary, truth))
}

#[cfg(test)]
mod tests {
    use super::*;

    use bridge::nmea::sentences::Data;
    use bridge::nmea::{line::ChecksumPolicy, Reader};
    use bridge::state::StateAssembler;
    use bridge::BridgeConfig;

    fn datum() -> LatLon {
        LatLon::new(55.7, 12.6).unwrap()
    }

    /// Catches a wrong epoch or calendar in the vessel's date (RMC, ZDA): simulated time
    /// 0 is 2026-01-01, day 59 is 1 March (2026 is not a leap year), 2028-02-29 exists.
    #[test]
    fn the_vessels_date_follows_the_calendar() {
        let d = |t: f64| {
            let d = sim_date(t);
            (d.day, d.month, d.year)
        };
        assert_eq!(d(0.0), (1, 1, 2026));
        assert_eq!(d(86_399.9), (1, 1, 2026));
        assert_eq!(d(59.0 * 86_400.0), (1, 3, 2026));
        assert_eq!(d((365.0 + 365.0 + 31.0 + 28.0) * 86_400.0), (29, 2, 2028));
    }

    /// Catches a vessel whose exact sentences do not decode, through the bridge's own
    /// reader and state assembly, back to the true state (frame, units, signs, the
    /// heading wrap), and whose stamp is missing.
    #[test]
    fn exact_sentences_reassemble_to_the_true_state() {
        let sc = Scenario::builtin("dp-disturbed").unwrap();
        let vessel = VesselConfig::mariner();
        let mut v = NmeaVessel::new(&sc, &vessel, datum()).unwrap();
        v.order = [0.1, 0.01];
        for k in 1..20 {
            v.step(k).unwrap();
        }
        let truth = v.truth(20);
        let bytes = v.sentences(20, &truth, || 42).unwrap().to_vec();
        let mut reader = Reader::new(ChecksumPolicy::Require);
        let mut st = StateAssembler::new(BridgeConfig::default(), Some(datum()), 0);
        let mut stamp = None;
        reader.feed(&bytes, &mut |d| {
            if let Data::LinkStamp { seq, sent_ns } = d.data {
                stamp = Some((seq, sent_ns));
            }
            st.apply(&d, 1_000);
        });
        let c = reader.counters();
        // ZDA, GGA + RMC + VTG, THS + HDT, ROT, VBW, RSA, PDPTS.
        assert_eq!((c.lines, c.accepted), (10, 10), "{c:?}");
        assert_eq!(stamp, Some((20, 42)));
        let s = st.sample_at(2_000, 20);
        assert_ne!(s.flags & shared::sample::state_flags::VALID, 0);
        assert!((s.x - truth.x).abs() < 1e-3, "{} {}", s.x, truth.x);
        assert!((s.y - truth.y).abs() < 1e-3, "{} {}", s.y, truth.y);
        let dpsi = (s.psi - truth.psi).rem_euclid(std::f64::consts::TAU);
        assert!(
            dpsi.min(std::f64::consts::TAU - dpsi) < 1e-6,
            "{} {}",
            s.psi,
            truth.psi
        );
        assert!((s.u - truth.u).abs() < 1e-4 && (s.v - truth.v).abs() < 1e-4);
        assert!((s.r - truth.r).abs() < 1e-6);
        assert!((s.rudder - truth.rudder).abs() < 1e-4);
    }

    /// Catches orders that do not reach the simulator (or reach it unscaled), and
    /// garbage that changes the order in force instead of being counted.
    #[test]
    fn orders_from_the_bridge_encoder_are_obeyed_and_garbage_counted() {
        let sc = Scenario::builtin("dp-disturbed").unwrap();
        let vessel = VesselConfig::mariner();
        let mut v = NmeaVessel::new(&sc, &vessel, datum()).unwrap();
        let mut enc = bridge::command::CommandEncoder::new(
            *b"AG",
            ThrustMap::full_scale(vessel.limits.max_thrust),
        );
        enc.encode(-0.2, 0.0123).unwrap();
        let mut dg = enc.ror().to_vec();
        dg.extend_from_slice(enc.trc());
        dg.extend_from_slice(b"garbage\r\n$AGROR,5.0,A,,V,B*00\r\n");
        v.on_orders(&dg);
        let o = v.order();
        // -0.2 rad = -11.459° goes out as "-11.5" (one decimal).
        assert!((o[0] - (-11.5f64).to_radians()).abs() < 1e-12, "{o:?}");
        assert!((o[1] - 0.0123).abs() < 1e-6, "{o:?}");
        assert_eq!(
            (
                v.summary.rudder_orders,
                v.summary.thrust_orders,
                v.summary.bad_orders
            ),
            (1, 1, 2)
        );
    }

    /// Catches a noisy vessel that sends the exact state instead of its sensor model's
    /// readings, or GNSS fixes at the tick rate instead of the instrument's 1 Hz.
    #[test]
    fn the_sensor_model_sets_what_and_how_often() {
        let sc = Scenario::resolve(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../scenarios/dp-disturbed-noisy.toml"
        ))
        .unwrap();
        let vessel = VesselConfig::mariner();
        let dt = vessel.units().time_to_si(sc.scenario.dt);
        let mut v = NmeaVessel::new(&sc, &vessel, datum()).unwrap();
        let (mut gga, mut ths) = (0, 0);
        let ticks = 200;
        for k in 0..ticks {
            if k > 0 {
                v.step(k).unwrap();
            }
            let t = v.truth(k);
            let b = v.sentences(k, &t, || 0).unwrap();
            let text = String::from_utf8_lossy(b);
            gga += text.matches("GPGGA").count();
            ths += text.matches("HETHS").count();
        }
        let sim_s = dt * (ticks - 1) as f64;
        // 1 Hz with 5 % dropouts, 10 Hz without.
        assert!(
            gga as f64 <= sim_s + 1.0 && gga as f64 >= 0.85 * sim_s,
            "{gga} in {sim_s} s"
        );
        assert!(
            (ths as f64 - 10.0 * sim_s).abs() <= 2.0,
            "{ths} in {sim_s} s"
        );
    }

    /// Catches a vessel that sends exact rate-of-turn and log sentences for instruments
    /// the scenario says the ship lacks (`absent = ["rot", "log"]`, GNSS + gyro only):
    /// the bridge would then report a rate and speeds no such ship measures. Here GGA
    /// and THS are sent, TIROT and VDVBW never.
    #[test]
    fn absent_instruments_send_no_sentences() {
        let sc = Scenario::resolve(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../scenarios/dp-disturbed-gnss-gyro.toml"
        ))
        .unwrap();
        let vessel = VesselConfig::mariner();
        let mut v = NmeaVessel::new(&sc, &vessel, datum()).unwrap();
        let mut text = String::new();
        for k in 0..200 {
            if k > 0 {
                v.step(k).unwrap();
            }
            let t = v.truth(k);
            text += &String::from_utf8_lossy(v.sentences(k, &t, || 0).unwrap());
        }
        assert!(text.contains("$GPGGA") && text.contains("$HETHS"), "{text}");
        assert!(!text.contains("ROT,") && !text.contains("VBW,"), "{text}");
    }

    /// Catches a vessel whose IEC 61162-450 output does not reach a multicast group or
    /// does not decode: datagrams sent to a group on the loopback interface arrive at a
    /// bridge source that joined it there, every sentence behind a TAG block with the
    /// vessel's source and its UTC (2026-01-01 + t_sim, in ms), none with a bad TAG
    /// checksum, and the state assembled from them is on the TAG clock.
    #[test]
    fn iec_61162_450_to_a_multicast_group_on_loopback_decodes_with_tag_time() {
        use bridge::io::{Endpoint, LineSource, SourceOptions};
        let port = UdpSocket::bind("127.0.0.1:0")
            .unwrap()
            .local_addr()
            .unwrap()
            .port();
        let group = format!("239.192.0.64:{port}");
        let ep = Endpoint::parse("--nmea-in", &format!("udp://{group}?iface=127.0.0.1")).unwrap();
        let mut src = LineSource::spawn(&ep, SourceOptions::default()).unwrap();
        let sc = Scenario::resolve("dp-calm").unwrap();
        let mut v = NmeaVessel::new(&sc, &VesselConfig::mariner(), datum()).unwrap();
        v.set_iec_61162_450(true);
        let opts = VesselOptions {
            nmea_out: group,
            multicast_iface: Some(Ipv4Addr::LOCALHOST),
            cmd_in: "127.0.0.1:0".into(),
            datum: datum(),
            period_ns: 10_000_000,
            steps: 1,
            startup_timeout_ns: 0,
        };
        let link = Link::open(&opts).unwrap();
        let t0 = v.truth(0);
        let mut got = Vec::new();
        let start = std::time::Instant::now();
        while got.len() < 5 && start.elapsed() < std::time::Duration::from_secs(5) {
            link.send(&mut v, 0, &t0).unwrap();
            std::thread::sleep(std::time::Duration::from_millis(20));
            src.drain(|r| got.push(r));
        }
        assert!(got.len() >= 5, "{:?}", src.counters());
        let epoch_ms = SIM_EPOCH_DAYS as u64 * 86_400_000;
        for r in &got {
            let tag = r.decoded.tag.expect("every sentence has a TAG block");
            assert_eq!(tag.unix_time_ms, Some(epoch_ms), "{tag:?}");
            assert_eq!(
                tag.source.map(|s| s.as_str().to_string()).as_deref(),
                Some("GP0001")
            );
        }
        let c = src.counters();
        assert_eq!((c.bad_tag_checksum, c.malformed), (0, 0), "{c:?}");
        let mut st = StateAssembler::new(BridgeConfig::default(), Some(datum()), 0);
        for r in &got {
            st.apply(&r.decoded, r.rx_ns);
        }
        let s = st.sample_at(got[got.len() - 1].rx_ns, 0);
        assert_eq!(s.time_source, shared::sample::time_source::TAG_BLOCK);
    }
}
