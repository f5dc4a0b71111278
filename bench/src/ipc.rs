//! `bench ipc`: the state → command round trip over five transports, against a trivial
//! echo peer in another process, compared like with like: the two busy-polled transports
//! against each other, the three blocking ones against each other.
//!
//! The peer is this same executable re-entered as `bench ipc-echo` (as `bench run` starts
//! its roles). Each request carries a [`StateSample`]-sized payload and each answer a
//! [`CommandSample`]-sized one:
//!
//! * `iceoryx2_busy`: iceoryx2 publish–subscribe, both sides spinning on `receive`;
//! * `udp_busy`: UDP datagrams on loopback, both sockets non-blocking and both sides
//!   spinning on `recv` (`WouldBlock` → spin): the socket counterpart of `iceoryx2_busy`;
//! * `iceoryx2_event`: the iceoryx2 services, each side blocking on its event listener
//!   until the other notifies, the runtime's default wake-up: `ppoll` on the listener's
//!   descriptor, then a non-blocking drain ([`shared::ipc::EventWait`]; on Linux the
//!   listener is itself a Unix datagram socket, and the notification one datagram);
//! * `udp`: UDP datagrams on loopback (`127.0.0.1`), blocking `recv`;
//! * `uds`: Unix datagram sockets, blocking `recv`.
//!
//! The transports are interleaved in one run: round-robin batches, so that machine noise
//! (other processes, frequency changes) hits all of them alike. The peer is one thread
//! that serves the current transport only (the last request of a batch tells it to move
//! on), so a spinning transport never steals CPU from a blocking one. Every run uses a
//! unique iceoryx2 instance and socket directory.

use std::net::UdpSocket;
use std::os::unix::net::UnixDatagram;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use hdrhistogram::Histogram;
use serde::Serialize;
use shared::ipc::{self, EventWait, IpcError, Notif, Pub, Sub};
use shared::service::Topic;
use shared::{CommandSample, StateSample};

use crate::run::launcher::{unique_instance, Proc};

/// The transports, in their round-robin order.
pub const TRANSPORTS: [&str; 5] = ["iceoryx2_busy", "udp_busy", "iceoryx2_event", "udp", "uds"];
const ICE_BUSY: usize = 0;
const UDP_BUSY: usize = 1;
const ICE_EVENT: usize = 2;
const UDP: usize = 3;

/// Bytes of a request (a state sample).
pub const REQUEST_BYTES: usize = std::mem::size_of::<StateSample>();
/// Bytes of an answer (a command sample).
pub const ANSWER_BYTES: usize = std::mem::size_of::<CommandSample>();

/// Requests per batch of one transport.
pub const BATCH: u64 = 200;

/// Marker in `t_sim` (and in the datagram's second word): after answering, move on to
/// the next transport.
const NEXT: f64 = -1.0;
/// Marker: after answering, exit.
const QUIT: f64 = -2.0;

/// How long either side waits for the other before giving up.
const TIMEOUT: Duration = Duration::from_secs(5);

/// Why `bench ipc` failed.
#[derive(Debug, thiserror::Error)]
pub enum IpcBenchError {
    /// iceoryx2.
    #[error(transparent)]
    Ipc(#[from] IpcError),
    /// A socket or the peer process.
    #[error("{what}: {source}")]
    Io {
        /// What failed.
        what: &'static str,
        /// The error.
        source: std::io::Error,
    },
    /// The peer did not answer in time.
    #[error("the echo peer did not answer over {0} within {TIMEOUT:?}")]
    Timeout(&'static str),
    /// An answer did not match its request.
    #[error("{transport}: answer {got} to request {want}")]
    Mismatch {
        /// Transport.
        transport: &'static str,
        /// Request seq.
        want: u64,
        /// Answer seq.
        got: u64,
    },
}

fn io(what: &'static str) -> impl FnOnce(std::io::Error) -> IpcBenchError {
    move |source| IpcBenchError::Io { what, source }
}

/// Percentiles of one transport's round trip (ns).
#[derive(Debug, Clone, Copy, Serialize)]
pub struct RoundTrip {
    /// Median.
    pub p50: u64,
    /// 90th percentile.
    pub p90: u64,
    /// 99th percentile.
    pub p99: u64,
    /// 99.9th percentile.
    pub p999: u64,
    /// Largest.
    pub max: u64,
}

/// What `bench ipc` measured.
#[derive(Debug, Clone, Serialize)]
pub struct IpcReport {
    /// iceoryx2, busy-polling both ways.
    pub iceoryx2_busy: RoundTrip,
    /// UDP on loopback, non-blocking, busy-polled both ways.
    pub udp_busy: RoundTrip,
    /// iceoryx2 with event wake-ups both ways.
    pub iceoryx2_event: RoundTrip,
    /// UDP on loopback, blocking.
    pub udp: RoundTrip,
    /// Unix datagram socket, blocking.
    pub uds: RoundTrip,
    /// Busy against busy: `udp_busy.p50 / iceoryx2_busy.p50`.
    pub busy_udp_over_iceoryx2_p50: f64,
    /// Busy against busy: `udp_busy.p99 / iceoryx2_busy.p99`.
    pub busy_udp_over_iceoryx2_p99: f64,
    /// Blocking against blocking: `iceoryx2_event.p50 / uds.p50`.
    pub event_over_uds_p50: f64,
    /// Blocking against blocking: `iceoryx2_event.p50 / udp.p50`.
    pub event_over_udp_p50: f64,
    /// Round trips measured per transport.
    pub samples: u64,
    /// The pause before each request (µs).
    pub gap_us: u64,
    /// Requests per round-robin batch.
    pub batch: u64,
    /// Request and answer sizes (bytes).
    pub request_bytes: usize,
    /// Answer size (bytes).
    pub answer_bytes: usize,
    /// `/proc/loadavg`'s 1-minute load when the run ended.
    pub loadavg_1m: Option<f64>,
    /// SCHED_FIFO priority of both sides, if asked for.
    pub rt_priority: Option<i32>,
}

/// One side's endpoints of every transport.
struct Ends {
    publ: Pub<StateSample>,
    sub: Sub<CommandSample>,
    notifier: Notif,
    listener: EventWait,
    udp: UdpSocket,
    uds: UnixDatagram,
}

fn datagram(seq: u64, marker: f64, len: usize) -> [u8; 256] {
    let mut b = [0u8; 256];
    b[..8].copy_from_slice(&seq.to_le_bytes());
    b[8..16].copy_from_slice(&marker.to_le_bytes());
    debug_assert!(len <= b.len());
    b
}

fn seq_of(b: &[u8]) -> (u64, f64) {
    let mut s = [0u8; 8];
    let mut m = [0u8; 8];
    s.copy_from_slice(&b[..8]);
    m.copy_from_slice(&b[8..16]);
    (u64::from_le_bytes(s), f64::from_le_bytes(m))
}

/// Spins on `receive` until a sample arrives (or the timeout passes).
fn spin_receive<T>(mut receive: impl FnMut() -> Option<T>) -> Option<T> {
    let start = Instant::now();
    let mut n = 0u32;
    loop {
        if let Some(s) = receive() {
            return Some(s);
        }
        n = n.wrapping_add(1);
        if n & 4095 == 0 && start.elapsed() > TIMEOUT {
            return None;
        }
        std::hint::spin_loop();
    }
}

/// Blocks on `listener` until `receive` has a sample (or the timeout passes);
/// `pending` says whether the queue holds one without taking it.
fn event_receive<T>(
    listener: &EventWait,
    pending: impl Fn() -> bool,
    mut receive: impl FnMut() -> Option<T>,
) -> Option<T> {
    let start = Instant::now();
    loop {
        if let Some(s) = receive() {
            return Some(s);
        }
        if start.elapsed() > TIMEOUT {
            return None;
        }
        listener.wait(100_000_000, &pending);
    }
}

/// Runs `bench ipc` with `samples` round trips per transport. With `rt_priority`, both
/// sides run SCHED_FIFO at that priority, this process pinned to CPU 0 and the peer to
/// CPU 1 (the runtime's real-time settings; on a busy machine a spinning side that is
/// preempted otherwise waits for the scheduler, not for the transport).
pub fn run(
    samples: u64,
    gap_us: u64,
    rt_priority: Option<i32>,
) -> Result<IpcReport, IpcBenchError> {
    let instance = unique_instance("ipcb");
    let dir = std::env::temp_dir().join(&instance);
    std::fs::create_dir_all(&dir).map_err(io("socket directory"))?;
    if rt_priority.is_some() {
        let _ = shared::rt::apply("bench-ipc", Some(0), rt_priority, false, true);
    }
    let result = run_in(samples, gap_us, rt_priority, &instance, &dir);
    let _ = std::fs::remove_dir_all(&dir);
    result
}

fn run_in(
    samples: u64,
    gap_us: u64,
    rt_priority: Option<i32>,
    instance: &str,
    dir: &Path,
) -> Result<IpcReport, IpcBenchError> {
    let node = ipc::node("bench-ipc")?;
    // Requests travel on the state topic, answers on the command topic.
    let publ = ipc::publisher::<StateSample>(&node, instance, Topic::State)?;
    let sub = ipc::subscriber::<CommandSample>(&node, instance, Topic::Command, 4)?;
    let notifier = ipc::notifier(&node, instance, Topic::StateEvent)?;
    let listener = EventWait::new(ipc::listener(&node, instance, Topic::CommandEvent)?);
    let udp = UdpSocket::bind("127.0.0.1:0").map_err(io("udp bind"))?;
    let udp_port = udp.local_addr().map_err(io("udp address"))?.port();
    let uds_path = dir.join("ping.sock");
    let uds = UnixDatagram::bind(&uds_path).map_err(io("uds bind"))?;
    for (what, r) in [
        ("udp timeout", udp.set_read_timeout(Some(TIMEOUT))),
        ("uds timeout", uds.set_read_timeout(Some(TIMEOUT))),
    ] {
        r.map_err(io(what))?;
    }
    let mut args = vec![
        "--instance".into(),
        instance.into(),
        "--udp-port".into(),
        udp_port.to_string(),
        "--dir".into(),
        dir.display().to_string(),
    ];
    if let Some(p) = rt_priority {
        args.extend(["--rt-priority".into(), p.to_string()]);
    }
    let mut peer = Proc::spawn("ipc-echo", &args, dir).map_err(io("spawn the echo peer"))?;
    // The peer says hello on both sockets once all its endpoints exist.
    let mut buf = [0u8; 256];
    let (_, peer_udp) = udp.recv_from(&mut buf).map_err(io("udp hello"))?;
    udp.connect(peer_udp).map_err(io("udp connect"))?;
    uds.recv(&mut buf).map_err(io("uds hello"))?;
    uds.connect(dir.join("pong.sock"))
        .map_err(io("uds connect"))?;
    let ends = Ends {
        publ,
        sub,
        notifier,
        listener,
        udp,
        uds,
    };
    let mut hist: Vec<Histogram<u64>> = (0..TRANSPORTS.len())
        .map(|_| {
            Histogram::new_with_bounds(1, 100_000_000_000, 3).unwrap_or_else(|_| unreachable!())
        })
        .collect();
    let rounds = samples.div_ceil(BATCH) + 1; // the first round warms up
    let mut seq = 0u64;
    for round in 0..rounds {
        let last_round = round + 1 == rounds;
        for (t, h) in hist.iter_mut().enumerate() {
            udp_mode(&ends.udp, t)?;
            for i in 0..BATCH {
                seq += 1;
                let marker = if i + 1 < BATCH {
                    0.0
                } else if last_round && t + 1 == TRANSPORTS.len() {
                    QUIT
                } else {
                    NEXT
                };
                if gap_us > 0 {
                    shared::rt::sleep_until(shared::clock::monotonic_ns() + gap_us * 1_000);
                }
                let rtt = round_trip(&ends, t, seq, marker)?;
                // Round 0 warms up; the rest count until `samples` are in.
                if round > 0 && (round - 1) * BATCH + i < samples {
                    h.saturating_record(rtt.max(1));
                }
            }
        }
    }
    let _ = peer.stop(Duration::from_secs(2));
    let rt = |h: &Histogram<u64>| RoundTrip {
        p50: h.value_at_quantile(0.5),
        p90: h.value_at_quantile(0.9),
        p99: h.value_at_quantile(0.99),
        p999: h.value_at_quantile(0.999),
        max: h.max(),
    };
    let (busy, udp_busy, event, udp, uds) = (
        rt(&hist[ICE_BUSY]),
        rt(&hist[UDP_BUSY]),
        rt(&hist[ICE_EVENT]),
        rt(&hist[UDP]),
        rt(&hist[4]),
    );
    let ratio = |a: u64, b: u64| a as f64 / b.max(1) as f64;
    Ok(IpcReport {
        busy_udp_over_iceoryx2_p50: ratio(udp_busy.p50, busy.p50),
        busy_udp_over_iceoryx2_p99: ratio(udp_busy.p99, busy.p99),
        event_over_uds_p50: ratio(event.p50, uds.p50),
        event_over_udp_p50: ratio(event.p50, udp.p50),
        iceoryx2_busy: busy,
        udp_busy,
        iceoryx2_event: event,
        udp,
        uds,
        samples,
        gap_us,
        batch: BATCH,
        request_bytes: REQUEST_BYTES,
        answer_bytes: ANSWER_BYTES,
        loadavg_1m: crate::core::loadavg(),
        rt_priority,
    })
}

/// Receives on a non-blocking socket by spinning on `WouldBlock` (or until the timeout
/// passes: then `TimedOut`).
fn spin_recv(sock: &UdpSocket, buf: &mut [u8]) -> std::io::Result<usize> {
    let start = Instant::now();
    let mut n = 0u32;
    loop {
        match sock.recv(buf) {
            Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => {
                n = n.wrapping_add(1);
                if n & 4095 == 0 && start.elapsed() > TIMEOUT {
                    return Err(std::io::ErrorKind::TimedOut.into());
                }
                std::hint::spin_loop();
            }
            r => return r,
        }
    }
}

/// Puts the UDP socket in the mode transport `t` needs (non-blocking for `udp_busy`).
fn udp_mode(sock: &UdpSocket, t: usize) -> Result<(), IpcBenchError> {
    sock.set_nonblocking(t == UDP_BUSY)
        .map_err(io("udp non-blocking mode"))
}

/// One request and its answer over transport `t`; the round trip in ns.
fn round_trip(e: &Ends, t: usize, seq: u64, marker: f64) -> Result<u64, IpcBenchError> {
    let name = TRANSPORTS[t];
    let state = StateSample {
        seq,
        t_sim: marker,
        ..Default::default()
    };
    let t0 = Instant::now();
    let got = match t {
        ICE_BUSY | ICE_EVENT => {
            ipc::send(&e.publ, state)?;
            let recv = || e.sub.receive().ok().flatten().map(|c| c.payload().seq);
            if t == ICE_EVENT {
                let _ = e.notifier.notify();
                event_receive(&e.listener, || e.sub.has_samples().unwrap_or(true), recv)
            } else {
                spin_receive(recv)
            }
        }
        _ => {
            let d = datagram(seq, marker, REQUEST_BYTES);
            let mut buf = [0u8; 256];
            let (sent, got) = if t == UDP_BUSY {
                (e.udp.send(&d[..REQUEST_BYTES]), spin_recv(&e.udp, &mut buf))
            } else if t == UDP {
                (e.udp.send(&d[..REQUEST_BYTES]), e.udp.recv(&mut buf))
            } else {
                (e.uds.send(&d[..REQUEST_BYTES]), e.uds.recv(&mut buf))
            };
            sent.map_err(io("send"))?;
            match got {
                Ok(n) if n >= 16 => Some(seq_of(&buf).0),
                Ok(_) => None,
                Err(e)
                    if matches!(
                        e.kind(),
                        std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut
                    ) =>
                {
                    None
                }
                Err(err) => return Err(io("recv")(err)),
            }
        }
    };
    let rtt = t0.elapsed().as_nanos() as u64;
    match got {
        None => Err(IpcBenchError::Timeout(name)),
        Some(s) if s != seq => Err(IpcBenchError::Mismatch {
            transport: name,
            want: seq,
            got: s,
        }),
        Some(_) => Ok(rtt),
    }
}

/// The echo peer (`bench ipc-echo`): answers every request on the current transport
/// with a command sample carrying the request's `seq`, moving to the next transport when
/// a request says so, until told to quit (or nothing arrives for the timeout).
pub fn echo(
    instance: &str,
    udp_port: u16,
    dir: &Path,
    rt_priority: Option<i32>,
) -> Result<(), IpcBenchError> {
    if rt_priority.is_some() {
        let _ = shared::rt::apply("bench-ipc-echo", Some(1), rt_priority, false, true);
    }
    let node = ipc::node("bench-ipc-echo")?;
    let sub = ipc::subscriber::<StateSample>(&node, instance, Topic::State, 4)?;
    let publ = ipc::publisher::<CommandSample>(&node, instance, Topic::Command)?;
    let notifier = ipc::notifier(&node, instance, Topic::CommandEvent)?;
    let listener = EventWait::new(ipc::listener(&node, instance, Topic::StateEvent)?);
    let udp = UdpSocket::bind("127.0.0.1:0").map_err(io("udp bind"))?;
    udp.connect(("127.0.0.1", udp_port))
        .map_err(io("udp connect"))?;
    let pong: PathBuf = dir.join("pong.sock");
    let uds = UnixDatagram::bind(&pong).map_err(io("uds bind"))?;
    uds.connect(dir.join("ping.sock"))
        .map_err(io("uds connect"))?;
    for (what, r) in [
        ("udp timeout", udp.set_read_timeout(Some(TIMEOUT))),
        ("uds timeout", uds.set_read_timeout(Some(TIMEOUT))),
    ] {
        r.map_err(io(what))?;
    }
    let hello = datagram(0, 0.0, 16);
    udp.send(&hello[..16]).map_err(io("udp hello"))?;
    uds.send(&hello[..16]).map_err(io("uds hello"))?;
    let mut t = 0usize;
    let mut buf = [0u8; 256];
    loop {
        let (seq, marker) = match t {
            ICE_BUSY | ICE_EVENT => {
                let recv = || sub.receive().ok().flatten().map(|s| *s.payload());
                let s = if t == ICE_EVENT {
                    event_receive(&listener, || sub.has_samples().unwrap_or(true), recv)
                } else {
                    spin_receive(recv)
                }
                .ok_or(IpcBenchError::Timeout(TRANSPORTS[t]))?;
                let c = CommandSample {
                    seq: s.seq,
                    ..Default::default()
                };
                ipc::send(&publ, c)?;
                if t == ICE_EVENT {
                    let _ = notifier.notify();
                }
                (s.seq, s.t_sim)
            }
            _ => {
                let r = if t == UDP_BUSY {
                    spin_recv(&udp, &mut buf)
                } else if t == UDP {
                    udp.recv(&mut buf)
                } else {
                    uds.recv(&mut buf)
                };
                let n = r.map_err(io("recv"))?;
                if n < 16 {
                    continue;
                }
                let (seq, marker) = seq_of(&buf);
                let d = datagram(seq, 0.0, ANSWER_BYTES);
                let sent = if t == UDP_BUSY || t == UDP {
                    udp.send(&d[..ANSWER_BYTES])
                } else {
                    uds.send(&d[..ANSWER_BYTES])
                };
                sent.map_err(io("send"))?;
                (seq, marker)
            }
        };
        let _ = seq;
        if marker == QUIT {
            return Ok(());
        }
        if marker == NEXT {
            t = (t + 1) % TRANSPORTS.len();
            udp_mode(&udp, t)?;
        }
    }
}
