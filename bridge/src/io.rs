//! Where NMEA comes from and where commands go.
//!
//! * Line sources `udp://ADDR:PORT` (listen; an IPv4 multicast group ADDR is joined, on
//!   the interface of `?iface=A.B.C.D` or the one the kernel routes the group to: IEC
//!   61162-450 transmission groups), `tcp://HOST:PORT` (connect; reconnects
//!   every second after a disconnect), `serial:DEVICE[?baud=N]` (a serial port, 8N1, 4800
//!   baud by default as NMEA 0183 specifies; reopened every second after an error),
//!   `file:PATH` (replayed at the recorded pace times `--replay-speed`). The file's pace comes from the UTC time of its fixes
//!   (GGA/RMC/GNS/GLL): every sentence is released when the last fix time seen, relative
//!   to the first, has elapsed (÷ speed); sentences before the first time are released
//!   at once. A file without times replays as fast as it can be read.
//! * Commands out: `udp://HOST:PORT`, a non-blocking socket; a send that would block is
//!   dropped and counted.
//!
//! A reader thread owns the socket or file and the [`Reader`]; decoded sentences reach
//! the tick thread through a bounded `std::sync::mpsc::sync_channel` (a lock-free ring:
//! `try_recv` never blocks nor allocates). When it is full the reader drops and counts.

use std::io::Read;
use std::net::{Ipv4Addr, SocketAddrV4, TcpStream, ToSocketAddrs, UdpSocket};
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::mpsc::{sync_channel, Receiver, SyncSender, TrySendError};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::Duration;

use crate::nmea::line::ChecksumPolicy;
use crate::nmea::sentences::Decoded;
use crate::nmea::{Counters, Reader};

/// A parsed `udp://`, `tcp://` or `file:` argument.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Endpoint {
    /// `udp://ADDR:PORT`.
    Udp(String),
    /// `udp://GROUP:PORT[?iface=A.B.C.D]`: an IPv4 multicast group (IEC 61162-450),
    /// joined on `iface` (unspecified: the kernel's choice by route).
    UdpMulticast {
        /// The group and port.
        group: SocketAddrV4,
        /// The interface's address.
        iface: Ipv4Addr,
    },
    /// `tcp://HOST:PORT`.
    Tcp(String),
    /// `serial:DEVICE[?baud=N]`: a serial port (8 data bits, no parity, 1 stop bit).
    Serial {
        /// The device, e.g. `/dev/ttyUSB0`.
        path: String,
        /// Baud rate, one of [`BAUD_RATES`].
        baud: u32,
    },
    /// `file:PATH`.
    File(PathBuf),
}

/// The baud rates `serial:` accepts: NMEA 0183's 4800 (the default), IEC 61162-2's 38400
/// (AIS, high-speed instruments) and the other standard rates receivers are set to.
pub const BAUD_RATES: [u32; 8] = [1200, 2400, 4800, 9600, 19200, 38400, 57600, 115200];

/// A bad endpoint argument (exit code 2).
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum EndpointError {
    /// Unknown scheme.
    #[error(
        "{arg}: {given:?} must be udp://ADDR:PORT, tcp://HOST:PORT, serial:DEVICE[?baud=N] or file:PATH"
    )]
    Scheme {
        /// The option, e.g. `--nmea-in`.
        arg: &'static str,
        /// The value.
        given: String,
    },
    /// `HOST:PORT` malformed.
    #[error("{arg}: {given:?}: {reason}")]
    Address {
        /// The option.
        arg: &'static str,
        /// The value.
        given: String,
        /// What is wrong.
        reason: &'static str,
    },
    /// A repeated option given more often than [`MAX_INPUTS`].
    #[error("{arg}: {given} inputs given, at most {MAX_INPUTS}")]
    TooMany {
        /// The option.
        arg: &'static str,
        /// How many were given.
        given: usize,
    },
    /// A repeated option that needs at least one value got none.
    #[error("{arg}: at least one input is required")]
    NoneGiven {
        /// The option.
        arg: &'static str,
    },
}

/// The most inputs one bridge reads (`--nmea-in` repeated).
pub const MAX_INPUTS: usize = 8;

fn host_port(arg: &'static str, given: &str, rest: &str) -> Result<String, EndpointError> {
    let bad = |reason| EndpointError::Address {
        arg,
        given: given.to_string(),
        reason,
    };
    let (host, port) = rest.rsplit_once(':').ok_or(bad("missing :PORT"))?;
    if host.is_empty() {
        return Err(bad("missing host"));
    }
    match port.parse::<u16>() {
        Ok(p) if p > 0 => Ok(rest.to_string()),
        _ => Err(bad("port must be an integer in [1, 65535]")),
    }
}

impl Endpoint {
    /// A repeated option `arg` (`--nmea-in`): 1 to [`MAX_INPUTS`] endpoints, returned as
    /// the first and the rest.
    pub fn parse_list(
        arg: &'static str,
        given: &[String],
    ) -> Result<(Self, Vec<Self>), EndpointError> {
        if given.len() > MAX_INPUTS {
            return Err(EndpointError::TooMany {
                arg,
                given: given.len(),
            });
        }
        let mut all = given
            .iter()
            .map(|u| Self::parse(arg, u))
            .collect::<Result<Vec<_>, _>>()?;
        if all.is_empty() {
            return Err(EndpointError::NoneGiven { arg });
        }
        let first = all.remove(0);
        Ok((first, all))
    }

    /// Parses the argument of option `arg` (named in errors).
    pub fn parse(arg: &'static str, s: &str) -> Result<Self, EndpointError> {
        if let Some(rest) = s.strip_prefix("udp://") {
            let (addr, iface) = match rest.split_once("?iface=") {
                Some((a, i)) => (a, Some(i)),
                None => (rest, None),
            };
            let bad = |reason| EndpointError::Address {
                arg,
                given: s.to_string(),
                reason,
            };
            let addr = host_port(arg, s, addr)?;
            match addr.parse::<SocketAddrV4>() {
                Ok(group) if group.ip().is_multicast() => {
                    let iface = match iface {
                        Some(i) => i
                            .parse()
                            .map_err(|_| bad("iface must be an IPv4 address"))?,
                        None => Ipv4Addr::UNSPECIFIED,
                    };
                    Ok(Self::UdpMulticast { group, iface })
                }
                _ if iface.is_some() => Err(bad("?iface= is for an IPv4 multicast group only")),
                _ => Ok(Self::Udp(addr)),
            }
        } else if let Some(rest) = s.strip_prefix("tcp://") {
            Ok(Self::Tcp(host_port(arg, s, rest)?))
        } else if let Some(rest) = s.strip_prefix("serial:") {
            let bad = |reason| EndpointError::Address {
                arg,
                given: s.to_string(),
                reason,
            };
            let (path, baud) = match rest.split_once('?') {
                None => (rest, 4800),
                Some((p, q)) => {
                    let v = q.strip_prefix("baud=").ok_or(bad(
                        "the only parameter is baud=N (e.g. serial:/dev/ttyUSB0?baud=4800)",
                    ))?;
                    match v.parse::<u32>() {
                        Ok(b) if BAUD_RATES.contains(&b) => (p, b),
                        _ => return Err(bad(
                            "baud must be one of 1200, 2400, 4800, 9600, 19200, 38400, 57600, 115200",
                        )),
                    }
                }
            };
            if path.is_empty() {
                return Err(bad("missing device path"));
            }
            Ok(Self::Serial {
                path: path.to_string(),
                baud,
            })
        } else if let Some(rest) = s.strip_prefix("file:") {
            if rest.is_empty() {
                return Err(EndpointError::Address {
                    arg,
                    given: s.to_string(),
                    reason: "missing path",
                });
            }
            Ok(Self::File(PathBuf::from(rest)))
        } else {
            Err(EndpointError::Scheme {
                arg,
                given: s.to_string(),
            })
        }
    }
}

/// Opening a source or sink failed.
#[derive(Debug, thiserror::Error)]
pub enum IoError {
    /// The file cannot be opened (exit code 2: a bad file argument).
    #[error("cannot open {path}: {source}")]
    Open {
        /// The path.
        path: String,
        /// Why.
        source: std::io::Error,
    },
    /// A socket cannot be bound, connected or resolved.
    #[error("{what} {addr}: {source}")]
    Socket {
        /// What was tried.
        what: &'static str,
        /// The address.
        addr: String,
        /// Why.
        source: std::io::Error,
    },
    /// The serial device cannot be opened or configured (exit code 2: a bad argument).
    #[error("--nmea-in: cannot open serial device {path} at {baud} baud: {source}")]
    Serial {
        /// The device.
        path: String,
        /// The baud rate.
        baud: u32,
        /// Why.
        source: serialport::Error,
    },
    /// UDP only for commands.
    #[error("--commands-out must be udp://HOST:PORT")]
    CommandsNotUdp,
    /// TCP only for the own-ship server.
    #[error("--nmea-serve must be tcp://ADDR:PORT")]
    ServeNotTcp,
}

/// A decoded sentence and when the reader thread received it (monotonic ns).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Received {
    /// The sentence.
    pub decoded: Decoded,
    /// Receive time (CLOCK_MONOTONIC ns).
    pub rx_ns: u64,
}

/// Options of a line source.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SourceOptions {
    /// File replay speed (1 = recorded pace); ignored for sockets.
    pub replay_speed: f64,
    /// Missing-checksum policy.
    pub policy: ChecksumPolicy,
    /// Handoff capacity (sentences).
    pub capacity: usize,
}

impl Default for SourceOptions {
    fn default() -> Self {
        Self {
            replay_speed: 1.0,
            policy: ChecksumPolicy::Require,
            capacity: 4096,
        }
    }
}

/// The reader thread's counters, readable from any thread without locks.
#[derive(Debug, Default)]
struct SharedStats {
    counters: [AtomicU64; 15],
    dropped: AtomicU64,
    reconnects: AtomicU64,
    finished: AtomicBool,
}

impl SharedStats {
    fn store(&self, c: &Counters) {
        let v = [
            c.lines,
            c.accepted,
            c.bad_checksum,
            c.missing_checksum,
            c.malformed,
            c.overlong,
            c.unsupported,
            c.invalid_status,
            c.comments,
            c.over_nominal,
            c.unchecked,
            c.bad_tag_checksum,
            c.resynced,
            c.skipped_bytes,
            c.tagged,
        ];
        for (a, v) in self.counters.iter().zip(v) {
            a.store(v, Ordering::Relaxed);
        }
    }

    fn load(&self) -> Counters {
        let l = |i: usize| self.counters[i].load(Ordering::Relaxed);
        Counters {
            lines: l(0),
            accepted: l(1),
            bad_checksum: l(2),
            missing_checksum: l(3),
            malformed: l(4),
            overlong: l(5),
            unsupported: l(6),
            invalid_status: l(7),
            comments: l(8),
            over_nominal: l(9),
            unchecked: l(10),
            bad_tag_checksum: l(11),
            resynced: l(12),
            skipped_bytes: l(13),
            tagged: l(14),
        }
    }
}

/// The file's clock: seconds since its first fix time, from the UTC times of fixes,
/// monotone, across midnight.
#[derive(Debug, Clone, Copy, Default)]
pub struct FileClock {
    first: Option<f64>,
    last_raw: f64,
    days: f64,
    now: f64,
}

impl FileClock {
    /// Takes a UTC time of day (s); returns the clock.
    pub fn observe(&mut self, utc_s: f64) -> f64 {
        match self.first {
            None => {
                self.first = Some(utc_s);
                self.last_raw = utc_s;
            }
            Some(first) => {
                if utc_s < self.last_raw - 43_200.0 {
                    self.days += 86_400.0;
                }
                self.last_raw = utc_s;
                self.now = self.now.max(utc_s + self.days - first);
            }
        }
        self.now
    }

    /// Seconds since the first fix time (0 before it).
    pub fn now(&self) -> f64 {
        self.now
    }
}

/// A running line source: a reader thread and the handoff to the tick thread.
pub struct LineSource {
    rx: Receiver<Received>,
    stop: Arc<AtomicBool>,
    stats: Arc<SharedStats>,
    thread: Option<JoinHandle<()>>,
}

enum Input {
    Udp(UdpSocket),
    Tcp(String, Option<TcpStream>),
    Serial(String, u32, Option<Box<dyn serialport::SerialPort>>),
    File(std::fs::File),
}

const POLL: Duration = Duration::from_millis(100);

impl LineSource {
    /// Opens the endpoint (errors now, not later) and starts the reader thread.
    pub fn spawn(ep: &Endpoint, opts: SourceOptions) -> Result<Self, IoError> {
        let input = match ep {
            Endpoint::Udp(addr) => {
                let s = UdpSocket::bind(addr).map_err(|source| IoError::Socket {
                    what: "cannot bind",
                    addr: addr.clone(),
                    source,
                })?;
                s.set_read_timeout(Some(POLL))
                    .map_err(|source| IoError::Socket {
                        what: "cannot configure",
                        addr: addr.clone(),
                        source,
                    })?;
                Input::Udp(s)
            }
            Endpoint::UdpMulticast { group, iface } => {
                let err = |what, source| IoError::Socket {
                    what,
                    addr: format!("{group} (interface {iface})"),
                    source,
                };
                // Bound to the group's address: only that group's datagrams arrive.
                let s = UdpSocket::bind(group).map_err(|e| err("cannot bind", e))?;
                s.join_multicast_v4(group.ip(), iface)
                    .map_err(|e| err("cannot join the multicast group", e))?;
                s.set_read_timeout(Some(POLL))
                    .map_err(|e| err("cannot configure", e))?;
                Input::Udp(s)
            }
            Endpoint::Tcp(addr) => {
                let s = connect(addr)?;
                Input::Tcp(addr.clone(), Some(s))
            }
            Endpoint::Serial { path, baud } => {
                let p = open_serial(path, *baud)?;
                Input::Serial(path.clone(), *baud, Some(p))
            }
            Endpoint::File(p) => {
                let f = std::fs::File::open(p).map_err(|source| IoError::Open {
                    path: p.display().to_string(),
                    source,
                })?;
                Input::File(f)
            }
        };
        let (tx, rx) = sync_channel(opts.capacity.max(1));
        let stop = Arc::new(AtomicBool::new(false));
        let stats = Arc::new(SharedStats::default());
        let (stop2, stats2) = (stop.clone(), stats.clone());
        let thread = std::thread::Builder::new()
            .name("nmea-reader".into())
            .spawn(move || run_reader(input, opts, tx, &stop2, &stats2))
            .map_err(|source| IoError::Socket {
                what: "cannot start the reader thread for",
                addr: String::new(),
                source,
            })?;
        Ok(Self {
            rx,
            stop,
            stats,
            thread: Some(thread),
        })
    }

    /// Hands every sentence received so far to `f`; never blocks. Returns how many.
    pub fn drain(&mut self, mut f: impl FnMut(Received)) -> usize {
        let mut n = 0;
        while let Ok(r) = self.rx.try_recv() {
            f(r);
            n += 1;
        }
        n
    }

    /// Line counters so far.
    pub fn counters(&self) -> Counters {
        self.stats.load()
    }

    /// Sentences dropped because the handoff was full.
    pub fn dropped(&self) -> u64 {
        self.stats.dropped.load(Ordering::Relaxed)
    }

    /// TCP reconnections so far.
    pub fn reconnects(&self) -> u64 {
        self.stats.reconnects.load(Ordering::Relaxed)
    }

    /// The file has been read to its end (never true for sockets).
    pub fn finished(&self) -> bool {
        self.stats.finished.load(Ordering::Acquire)
    }
}

impl Drop for LineSource {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

/// The first socket address `addr` resolves to.
fn resolve(addr: &str) -> Result<std::net::SocketAddr, IoError> {
    let err = |source| IoError::Socket {
        what: "cannot resolve",
        addr: addr.to_string(),
        source,
    };
    addr.to_socket_addrs()
        .map_err(err)?
        .next()
        .ok_or_else(|| err(std::io::Error::from(std::io::ErrorKind::NotFound)))
}

fn connect(addr: &str) -> Result<TcpStream, IoError> {
    let err = |what, source| IoError::Socket {
        what,
        addr: addr.to_string(),
        source,
    };
    let sa = resolve(addr)?;
    let s = TcpStream::connect_timeout(&sa, Duration::from_secs(2))
        .map_err(|e| err("cannot connect to", e))?;
    s.set_read_timeout(Some(POLL))
        .map_err(|e| err("cannot configure", e))?;
    Ok(s)
}

fn open_serial(path: &str, baud: u32) -> Result<Box<dyn serialport::SerialPort>, IoError> {
    serialport::new(path, baud)
        .data_bits(serialport::DataBits::Eight)
        .parity(serialport::Parity::None)
        .stop_bits(serialport::StopBits::One)
        .flow_control(serialport::FlowControl::None)
        .timeout(POLL)
        .open()
        .map_err(|source| IoError::Serial {
            path: path.to_string(),
            baud,
            source,
        })
}

fn run_reader(
    mut input: Input,
    opts: SourceOptions,
    tx: SyncSender<Received>,
    stop: &AtomicBool,
    stats: &SharedStats,
) {
    let mut reader = Reader::new(opts.policy);
    let mut buf = [0u8; 4096];
    let mut clock = FileClock::default();
    let start = std::time::Instant::now();
    let speed = if opts.replay_speed.is_finite() && opts.replay_speed > 0.0 {
        opts.replay_speed
    } else {
        1.0
    };
    let send = |d: Decoded, pace: bool, clock: &mut FileClock| {
        if pace {
            if let Some(t) = d.utc_s {
                let target = Duration::from_secs_f64(clock.observe(t) / speed);
                // Sleep in short steps so a stop request is seen.
                while !stop.load(Ordering::Relaxed) {
                    let el = start.elapsed();
                    if el >= target {
                        break;
                    }
                    std::thread::sleep((target - el).min(POLL));
                }
            }
        }
        let r = Received {
            decoded: d,
            rx_ns: shared::clock::monotonic_ns(),
        };
        if let Err(TrySendError::Full(_)) = tx.try_send(r) {
            stats.dropped.fetch_add(1, Ordering::Relaxed);
        }
    };
    while !stop.load(Ordering::Relaxed) {
        match &mut input {
            Input::Udp(s) => match s.recv(&mut buf) {
                Ok(n) => {
                    reader.feed(&buf[..n], &mut |d| send(d, false, &mut clock));
                    // A datagram ends its last line.
                    reader.finish(&mut |d| send(d, false, &mut clock));
                }
                Err(_) => continue,
            },
            Input::Tcp(addr, stream) => match stream {
                Some(s) => match s.read(&mut buf) {
                    Ok(0) => {
                        reader.finish(&mut |d| send(d, false, &mut clock));
                        *stream = None;
                    }
                    Ok(n) => reader.feed(&buf[..n], &mut |d| send(d, false, &mut clock)),
                    Err(e)
                        if matches!(
                            e.kind(),
                            std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut
                        ) => {}
                    Err(_) => *stream = None,
                },
                None => {
                    std::thread::sleep(Duration::from_secs(1));
                    if let Ok(s) = connect(addr) {
                        stats.reconnects.fetch_add(1, Ordering::Relaxed);
                        *stream = Some(s);
                    }
                }
            },
            Input::Serial(path, baud, port) => match port {
                Some(p) => match p.read(&mut buf) {
                    Ok(0) => {}
                    Ok(n) => reader.feed(&buf[..n], &mut |d| send(d, false, &mut clock)),
                    Err(e)
                        if matches!(
                            e.kind(),
                            std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut
                        ) => {}
                    Err(_) => {
                        // Device gone (unplugged, the pty's other end closed): reopen.
                        reader.finish(&mut |d| send(d, false, &mut clock));
                        *port = None;
                    }
                },
                None => {
                    std::thread::sleep(Duration::from_secs(1));
                    if let Ok(p) = open_serial(path, *baud) {
                        stats.reconnects.fetch_add(1, Ordering::Relaxed);
                        *port = Some(p);
                    }
                }
            },
            Input::File(f) => match f.read(&mut buf) {
                Ok(0) | Err(_) => {
                    reader.finish(&mut |d| send(d, true, &mut clock));
                    stats.store(&reader.counters());
                    stats.finished.store(true, Ordering::Release);
                    return;
                }
                Ok(n) => reader.feed(&buf[..n], &mut |d| send(d, true, &mut clock)),
            },
        }
        if let Some(notice) = reader.take_notice() {
            // The reader thread is not the tick path: a one-time notice may print.
            shared::errln!("sensor-bridge: {}", notice.text());
        }
        stats.store(&reader.counters());
    }
}

/// The UDP command sink.
pub struct CommandSink {
    socket: UdpSocket,
    sent: u64,
    dropped: u64,
}

impl CommandSink {
    /// Opens a non-blocking UDP socket connected to the endpoint.
    pub fn open(ep: &Endpoint) -> Result<Self, IoError> {
        let Endpoint::Udp(addr) = ep else {
            return Err(IoError::CommandsNotUdp);
        };
        let err = |what, source| IoError::Socket {
            what,
            addr: addr.clone(),
            source,
        };
        let target = resolve(addr)?;
        let local = if target.is_ipv4() {
            "0.0.0.0:0"
        } else {
            "[::]:0"
        };
        let socket = UdpSocket::bind(local).map_err(|e| err("cannot bind for", e))?;
        socket
            .connect(target)
            .map_err(|e| err("cannot connect to", e))?;
        socket
            .set_nonblocking(true)
            .map_err(|e| err("cannot configure", e))?;
        Ok(Self {
            socket,
            sent: 0,
            dropped: 0,
        })
    }

    /// Sends one datagram; never blocks. A failed send (would block, nobody listening)
    /// is counted in [`CommandSink::dropped`], not an error: the next tick sends again.
    pub fn send(&mut self, bytes: &[u8]) -> bool {
        match self.socket.send(bytes) {
            Ok(_) => {
                self.sent += 1;
                true
            }
            Err(_) => {
                self.dropped += 1;
                false
            }
        }
    }

    /// Datagrams sent.
    pub fn sent(&self) -> u64 {
        self.sent
    }

    /// Datagrams not sent.
    pub fn dropped(&self) -> u64 {
        self.dropped
    }
}

#[cfg(test)]
mod tests {

    /// Catches a repeated `--nmea-in` list that accepts none or more than eight inputs,
    /// or loses its order: the first is the primary input, the rest follow as given.
    #[test]
    fn an_input_list_has_one_to_eight_endpoints_in_order() {
        let l = |v: &[&str]| v.iter().map(|s| s.to_string()).collect::<Vec<_>>();
        let (first, rest) =
            Endpoint::parse_list("--nmea-in", &l(&["file:a.nmea", "file:b.nmea"])).unwrap();
        assert_eq!(first, Endpoint::parse("--nmea-in", "file:a.nmea").unwrap());
        assert_eq!(
            rest,
            vec![Endpoint::parse("--nmea-in", "file:b.nmea").unwrap()]
        );
        let e = Endpoint::parse_list("--nmea-in", &[]).unwrap_err();
        assert_eq!(e.to_string(), "--nmea-in: at least one input is required");
        let e = Endpoint::parse_list("--nmea-in", &l(&["file:a"; 9])).unwrap_err();
        assert_eq!(e.to_string(), "--nmea-in: 9 inputs given, at most 8");
    }

    use super::*;
    use std::io::Write;

    /// Catches endpoint arguments accepted with a bad scheme, host or port.
    #[test]
    fn endpoints_parse_or_say_why_not() {
        assert_eq!(
            Endpoint::parse("--nmea-in", "udp://0.0.0.0:10110"),
            Ok(Endpoint::Udp("0.0.0.0:10110".into()))
        );
        assert_eq!(
            Endpoint::parse("--nmea-in", "file:log.nmea"),
            Ok(Endpoint::File("log.nmea".into()))
        );
        assert_eq!(
            Endpoint::parse("--nmea-in", "serial:/dev/ttyS0"),
            Ok(Endpoint::Serial {
                path: "/dev/ttyS0".into(),
                baud: 4800
            })
        );
        assert_eq!(
            Endpoint::parse("--nmea-in", "serial:/dev/ttyUSB0?baud=38400"),
            Ok(Endpoint::Serial {
                path: "/dev/ttyUSB0".into(),
                baud: 38400
            })
        );
        let e = Endpoint::parse("--nmea-in", "serial:/dev/ttyS0?baud=4801").unwrap_err();
        assert!(e.to_string().contains("baud must be one of"), "{e}");
        let e = Endpoint::parse("--nmea-in", "serial:/dev/ttyS0?speed=4800").unwrap_err();
        assert!(e.to_string().contains("baud=N"), "{e}");
        assert!(Endpoint::parse("--nmea-in", "serial:?baud=4800").is_err());
        assert!(matches!(
            Endpoint::parse("--nmea-in", "com1"),
            Err(EndpointError::Scheme { .. })
        ));
        let e = Endpoint::parse("--nmea-in", "tcp://host:99999").unwrap_err();
        assert!(e.to_string().contains("[1, 65535]"), "{e}");
        assert!(Endpoint::parse("--nmea-in", "udp://:10").is_err());
        assert!(Endpoint::parse("--nmea-in", "file:").is_err());
    }

    /// Catches a missing serial device accepted (or reported without its path) at open.
    #[test]
    fn a_missing_serial_device_is_an_error_naming_it() {
        let ep = Endpoint::parse("--nmea-in", "serial:/dev/nonexistent-tty-bridge").unwrap();
        let e = LineSource::spawn(&ep, SourceOptions::default())
            .err()
            .expect("a missing device must not open");
        let m = e.to_string();
        assert!(
            m.contains("/dev/nonexistent-tty-bridge") && m.contains("4800"),
            "{m}"
        );
    }

    /// Catches a file clock that stops at midnight or runs backwards on an out-of-order
    /// time.
    #[test]
    fn file_clock_crosses_midnight_and_is_monotone() {
        let mut c = FileClock::default();
        assert_eq!(c.observe(86_399.0), 0.0);
        assert_eq!(c.observe(1.0), 2.0);
        assert_eq!(c.observe(0.5), 2.0);
        assert_eq!(c.observe(3.0), 4.0);
    }

    /// Catches a UDP source that loses datagrams' last lines (no trailing newline) or
    /// blocks the draining side; and a command sink that cannot reach it.
    #[test]
    fn udp_round_trip_through_the_reader_thread() {
        let probe = UdpSocket::bind("127.0.0.1:0").unwrap();
        let addr = probe.local_addr().unwrap().to_string();
        drop(probe);
        let ep = Endpoint::parse("--nmea-in", &format!("udp://{addr}")).unwrap();
        let mut src = LineSource::spawn(&ep, SourceOptions::default()).unwrap();
        let mut sink = CommandSink::open(&ep).unwrap();
        // Real sentence (compass HDG) without a trailing newline, plus garbage.
        assert!(sink.send(b"$HCHDG,98.3,0.0,E,12.6,W*57"));
        assert!(sink.send(b"\x00\x01garbage\n"));
        let mut got = Vec::new();
        let t0 = std::time::Instant::now();
        while got.is_empty() && t0.elapsed() < Duration::from_secs(5) {
            src.drain(|r| got.push(r));
            std::thread::sleep(Duration::from_millis(5));
        }
        assert_eq!(got.len(), 1);
        while src.counters().lines < 2 && t0.elapsed() < Duration::from_secs(5) {
            std::thread::sleep(Duration::from_millis(5));
        }
        let c = src.counters();
        assert_eq!((c.lines, c.accepted, c.malformed), (2, 1, 1), "{c:?}");
    }

    /// Catches a file replay that ignores the recorded pace: two fixes 1 s apart replayed
    /// at speed 4 cannot finish before 0.25 s (only a lower bound: no timing is asserted
    /// beyond "it waited").
    #[test]
    fn file_replay_follows_fix_times_scaled_by_speed() {
        let dir = std::env::temp_dir().join(format!("bridge-replay-{}", std::process::id()));
        let mut f = std::fs::File::create(&dir).unwrap();
        // Two real GGA lines from the `nmea` crate's test data (a MediaTek receiver).
        writeln!(
            f,
            "$GPGGA,171725.000,6847.2473,N,03245.8351,E,1,08,1.0,87.7,M,18.5,M,,0000*66\n\
             $GPGGA,171726.000,6847.2473,N,03245.8352,E,1,08,1.0,87.8,M,18.5,M,,0000*69"
        )
        .unwrap();
        drop(f);
        let opts = SourceOptions {
            replay_speed: 4.0,
            ..SourceOptions::default()
        };
        let t0 = std::time::Instant::now();
        let mut src = LineSource::spawn(&Endpoint::File(dir.clone()), opts).unwrap();
        let mut n = 0;
        while !src.finished() && t0.elapsed() < Duration::from_secs(5) {
            std::thread::sleep(Duration::from_millis(2));
        }
        let el = t0.elapsed();
        src.drain(|_| n += 1);
        std::fs::remove_file(&dir).unwrap();
        assert_eq!(n, 2);
        assert!(el >= Duration::from_millis(240), "{el:?}");
    }

    /// Catches IEC 61162-450 over UDP multicast not received or not decoded: a
    /// `UdPbC\0` datagram with a TAG block (`s:` source, `c:` time), sent to a group on
    /// the loopback interface, is received by a source that joined the group there, its
    /// sentence decoded with the TAG time, and the state assembled from it takes its
    /// clock from the TAG block.
    #[test]
    fn iec_61162_450_multicast_is_received_on_loopback_with_its_tag_time() {
        use crate::nmea::line::checksum;
        use crate::state::StateAssembler;
        use std::os::fd::AsRawFd;
        let port = UdpSocket::bind("127.0.0.1:0")
            .unwrap()
            .local_addr()
            .unwrap()
            .port();
        let ep = Endpoint::parse(
            "--nmea-in",
            &format!("udp://239.192.0.62:{port}?iface=127.0.0.1"),
        )
        .unwrap();
        assert!(matches!(ep, Endpoint::UdpMulticast { .. }), "{ep:?}");
        let mut src = LineSource::spawn(&ep, SourceOptions::default()).unwrap();
        let tx = UdpSocket::bind("127.0.0.1:0").unwrap();
        let lo = libc::in_addr {
            s_addr: u32::from(Ipv4Addr::LOCALHOST).to_be(),
        };
        // SAFETY: a valid socket and a pointer to an in_addr of the size passed.
        let rc = unsafe {
            libc::setsockopt(
                tx.as_raw_fd(),
                libc::IPPROTO_IP,
                libc::IP_MULTICAST_IF,
                (&lo as *const libc::in_addr).cast(),
                std::mem::size_of::<libc::in_addr>() as libc::socklen_t,
            )
        };
        assert_eq!(rc, 0);
        let tag = "s:GP0001,c:1700000000123";
        let gga = "GPGGA,120000.00,5543.5012,N,01221.2129,E,1,15,0.77,68.8,M,41.7,M,,";
        let dgram = format!(
            "UdPbC\0\\{tag}*{:02X}\\${gga}*{:02X}\r\n",
            checksum(tag.as_bytes()),
            checksum(gga.as_bytes())
        );
        let mut got = Vec::new();
        let t0 = std::time::Instant::now();
        while got.is_empty() && t0.elapsed() < Duration::from_secs(5) {
            tx.send_to(dgram.as_bytes(), ("239.192.0.62", port))
                .unwrap();
            std::thread::sleep(Duration::from_millis(20));
            src.drain(|r| got.push(r));
        }
        let r = got
            .first()
            .copied()
            .unwrap_or_else(|| panic!("{:?}", src.counters()));
        let t = r.decoded.tag.unwrap();
        assert_eq!(t.unix_time_ms, Some(1_700_000_000_123));
        assert_eq!(
            t.source.map(|s| s.as_str().to_string()).as_deref(),
            Some("GP0001")
        );
        assert!(src.counters().tagged >= 1);
        let mut st = StateAssembler::new(crate::BridgeConfig::default(), None, 0);
        st.apply(&r.decoded, r.rx_ns);
        let s = st.sample_at(r.rx_ns, 0);
        assert_eq!(s.time_source, shared::sample::time_source::TAG_BLOCK);
    }
}
