//! `--nmea-serve tcp://ADDR:PORT`: own-ship sentences for chart plotters and other
//! clients (OpenCPN, Signal K and gpsd read port 10110), to any number of TCP clients,
//! never blocking the tick loop.
//!
//! The tick thread offers the own-ship state ([`OwnShip`]) through a bounded handoff
//! (`try_send`: no blocking, no allocation; a full handoff drops and counts), at most
//! every [`SERVE_INTERVAL_NS`]. A server thread accepts clients (non-blocking), encodes
//! `RMC` (UTC and date of the host's clock, position, speed and course over ground) and
//! `HDT` and writes them to every client on a non-blocking socket. A client that stops
//! reading fills its socket buffer and then its own pending buffer ([`PENDING_MAX`]
//! bytes); after that its sentences are dropped and counted (`dropped_slow_client`)
//! while the other clients and the loop go on. A client that closes is removed.

use std::io::Write;
use std::net::{TcpListener, TcpStream};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::mpsc::{sync_channel, Receiver, RecvTimeoutError, SyncSender, TrySendError};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::Duration;

use serde::Serialize;

use crate::io::{Endpoint, IoError};
use crate::nmea::encode::{encode_hdt, encode_rmc, Date, SentenceBuf};

/// The own ship is offered at most this often (ns): 10 Hz.
pub const SERVE_INTERVAL_NS: u64 = 100_000_000;

/// Bytes kept for a client whose socket is full; beyond, its sentences are dropped.
pub const PENDING_MAX: usize = 16 * 1024;

/// What the server says about the own ship.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OwnShip {
    /// Latitude, longitude (deg).
    pub lat_lon: (f64, f64),
    /// True heading (deg).
    pub heading_deg: f64,
    /// Speed over ground (kn).
    pub sog_kn: f64,
    /// Course over ground (deg true).
    pub cog_deg: f64,
}

/// The server's counters.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize)]
pub struct ServeStats {
    /// Clients accepted.
    pub clients_accepted: u64,
    /// Clients connected now.
    pub clients_connected: u64,
    /// Sentences handed to client sockets (each client counted).
    pub sentences_sent: u64,
    /// Sentences dropped for a client that does not read.
    pub dropped_slow_client: u64,
    /// Own-ship states the server thread had no room for.
    pub handoff_dropped: u64,
}

#[derive(Debug, Default)]
struct Shared {
    accepted: AtomicU64,
    connected: AtomicU64,
    sent: AtomicU64,
    dropped_slow: AtomicU64,
    handoff_dropped: AtomicU64,
}

/// The TCP server of own-ship sentences.
pub struct NmeaServer {
    tx: SyncSender<OwnShip>,
    shared: Arc<Shared>,
    stop: Arc<AtomicBool>,
    thread: Option<JoinHandle<()>>,
    last_offer_ns: Option<u64>,
    local: std::net::SocketAddr,
}

struct Client {
    stream: TcpStream,
    pending: Vec<u8>,
}

impl NmeaServer {
    /// Binds `tcp://ADDR:PORT` and starts the server thread.
    pub fn bind(ep: &Endpoint) -> Result<Self, IoError> {
        let Endpoint::Tcp(addr) = ep else {
            return Err(IoError::ServeNotTcp);
        };
        let err = |what, source| IoError::Socket {
            what,
            addr: addr.clone(),
            source,
        };
        let listener = TcpListener::bind(addr).map_err(|e| err("cannot listen on", e))?;
        listener
            .set_nonblocking(true)
            .map_err(|e| err("cannot configure", e))?;
        let local = listener
            .local_addr()
            .map_err(|e| err("cannot read the address of", e))?;
        let (tx, rx) = sync_channel(64);
        let shared = Arc::new(Shared::default());
        let stop = Arc::new(AtomicBool::new(false));
        let (shared2, stop2) = (shared.clone(), stop.clone());
        let thread = std::thread::Builder::new()
            .name("nmea-serve".into())
            .spawn(move || serve(listener, rx, &shared2, &stop2))
            .map_err(|e| err("cannot start the server thread for", e))?;
        Ok(Self {
            tx,
            shared,
            stop,
            thread: Some(thread),
            last_offer_ns: None,
            local,
        })
    }

    /// The address listened on (the port chosen when 0 was asked).
    pub fn local_addr(&self) -> std::net::SocketAddr {
        self.local
    }

    /// Offers the own ship at `now_ns`; never blocks, never allocates.
    pub fn offer(&mut self, ship: OwnShip, now_ns: u64) {
        if self
            .last_offer_ns
            .is_some_and(|t| now_ns.saturating_sub(t) < SERVE_INTERVAL_NS)
        {
            return;
        }
        self.last_offer_ns = Some(now_ns);
        if let Err(TrySendError::Full(_)) = self.tx.try_send(ship) {
            self.shared.handoff_dropped.fetch_add(1, Ordering::Relaxed);
        }
    }

    /// The counters so far.
    pub fn stats(&self) -> ServeStats {
        let l = |a: &AtomicU64| a.load(Ordering::Relaxed);
        ServeStats {
            clients_accepted: l(&self.shared.accepted),
            clients_connected: l(&self.shared.connected),
            sentences_sent: l(&self.shared.sent),
            dropped_slow_client: l(&self.shared.dropped_slow),
            handoff_dropped: l(&self.shared.handoff_dropped),
        }
    }
}

impl Drop for NmeaServer {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

/// The host's UTC now: (seconds of the day, date).
fn utc_now() -> (f64, Date) {
    let t = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0.0, |d| d.as_secs_f64());
    let days = (t / 86_400.0).floor();
    (t - days * 86_400.0, Date::of_unix_day(days as i64))
}

fn serve(listener: TcpListener, rx: Receiver<OwnShip>, shared: &Shared, stop: &AtomicBool) {
    let mut clients: Vec<Client> = Vec::new();
    let mut sb = SentenceBuf::new();
    let mut out = Vec::with_capacity(256);
    while !stop.load(Ordering::Relaxed) {
        while let Ok((stream, _)) = listener.accept() {
            if stream.set_nonblocking(true).is_ok() {
                let _ = stream.set_nodelay(true);
                clients.push(Client {
                    stream,
                    pending: Vec::new(),
                });
                shared.accepted.fetch_add(1, Ordering::Relaxed);
            }
        }
        let ship = match rx.recv_timeout(Duration::from_millis(50)) {
            Ok(s) => Some(s),
            Err(RecvTimeoutError::Timeout) => None,
            Err(RecvTimeoutError::Disconnected) => return,
        };
        out.clear();
        let mut n_sentences = 0;
        if let Some(s) = ship {
            let (tod, date) = utc_now();
            if encode_rmc(*b"GP", tod, date, s.lat_lon, s.sog_kn, s.cog_deg, &mut sb).is_ok() {
                out.extend_from_slice(sb.as_bytes());
                n_sentences += 1;
            }
            if encode_hdt(*b"HE", s.heading_deg, &mut sb).is_ok() {
                out.extend_from_slice(sb.as_bytes());
                n_sentences += 1;
            }
        }
        clients.retain_mut(|c| {
            if !c.pending.is_empty() {
                match c.stream.write(&c.pending) {
                    Ok(0) => return false,
                    Ok(n) => {
                        c.pending.drain(..n);
                    }
                    Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => {}
                    Err(_) => return false,
                }
            }
            if out.is_empty() {
                return true;
            }
            if c.pending.is_empty() {
                match c.stream.write(&out) {
                    Ok(n) => c.pending.extend_from_slice(&out[n..]),
                    Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => {
                        c.pending.extend_from_slice(&out)
                    }
                    Err(_) => return false,
                }
                shared.sent.fetch_add(n_sentences, Ordering::Relaxed);
            } else if c.pending.len() + out.len() <= PENDING_MAX {
                c.pending.extend_from_slice(&out);
                shared.sent.fetch_add(n_sentences, Ordering::Relaxed);
            } else {
                shared
                    .dropped_slow
                    .fetch_add(n_sentences, Ordering::Relaxed);
            }
            true
        });
        shared
            .connected
            .store(clients.len() as u64, Ordering::Relaxed);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::io::{BufRead, BufReader};

    /// Catches a server that does not stream RMC and HDT to every client, or one whose
    /// offers block when a client stops reading: one client reads RMC + HDT while a
    /// second connects and never reads. Offered as fast as a loop can, past the silent
    /// client's socket buffer, the offers never wait (the handoff is `try_send`; what
    /// the server had no room for is counted), the reading client stays connected and
    /// served, and the silent client's sentences are dropped and counted.
    #[test]
    fn clients_get_rmc_and_hdt_and_a_client_that_stops_reading_is_dropped_not_waited_for() {
        let mut srv = NmeaServer::bind(&Endpoint::Tcp("127.0.0.1:0".into())).unwrap();
        let addr = srv.local_addr();
        let reader = TcpStream::connect(addr).unwrap();
        reader
            .set_read_timeout(Some(Duration::from_secs(5)))
            .unwrap();
        let _stalled = TcpStream::connect(addr).unwrap();
        let ship = OwnShip {
            lat_lon: (55.7, 12.6),
            heading_deg: 91.5,
            sog_kn: 2.5,
            cog_deg: 85.0,
        };
        let t0 = std::time::Instant::now();
        while srv.stats().clients_connected < 2 && t0.elapsed() < Duration::from_secs(5) {
            srv.offer(ship, 0);
            srv.last_offer_ns = None;
            std::thread::sleep(Duration::from_millis(10));
        }
        let mut lines = BufReader::new(reader);
        let (mut rmc, mut hdt) = (false, false);
        let mut line = String::new();
        for _ in 0..40 {
            line.clear();
            if lines.read_line(&mut line).unwrap_or(0) == 0 {
                break;
            }
            rmc |= line.starts_with("$GPRMC,")
                && line.contains(",A,5542.0000000,N,01236.0000000,E,2.5000,85.00,");
            hdt |= line.starts_with("$HEHDT,91.50,T*");
            if rmc && hdt {
                break;
            }
            srv.offer(ship, 0);
            srv.last_offer_ns = None;
        }
        assert!(rmc && hdt, "last line {line:?}");
        // Flood at the server's pace: each offer, then a blocking read of what the
        // reading client was sent (the loop waits on the server, it does not spin),
        // until the silent client's buffers are full and its sentences are dropped.
        let mut reader = lines.into_inner();
        reader
            .set_read_timeout(Some(Duration::from_secs(2)))
            .unwrap();
        let mut buf = [0u8; 65536];
        let t1 = std::time::Instant::now();
        for k in 1..=2_000_000u64 {
            if srv.stats().dropped_slow_client > 0 || t1.elapsed() > Duration::from_secs(30) {
                break;
            }
            srv.offer(ship, k * SERVE_INTERVAL_NS);
            if matches!(std::io::Read::read(&mut reader, &mut buf), Ok(0)) {
                break;
            }
        }
        let st = srv.stats();
        assert!(st.dropped_slow_client > 0, "{st:?}");
        assert_eq!(st.clients_connected, 2, "{st:?}");
        assert!(st.sentences_sent > 100, "{st:?}");
    }
}
