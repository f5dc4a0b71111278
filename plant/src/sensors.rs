//! What the ship's instruments report of the true state: the sensor model of a scenario's
//! `[sensors]` table.
//!
//! Each instrument samples the true state at its own rate in **simulated** time (so a
//! fast-paced run and a real-time one see the same stream), adds seeded white Gaussian
//! noise, loses readings with its dropout probability and delivers each reading after
//! its latency. Between two plant ticks the true state is interpolated linearly, so an
//! instrument faster than the tick still samples distinct states.
//!
//! Two consumers share the model, so the same noise is studied in-process and end to
//! end: [`SensorModel::advance`] hands every reading to a callback (the NMEA vessel
//! encodes each as a sentence), and [`Instruments`] keeps the latest reading of each
//! quantity and turns it into the [`StateSample`] a controller sees (`bench sim`,
//! `plant run`). Instruments left out of the table report the exact value every tick.
//!
//! Nothing here allocates after construction: the model runs inside the plant's tick.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use shared::sample::state_flags;
use shared::scenario::Sensors;
use shared::StateSample;

/// A reading: the instrument, its value and its time of validity (simulated s).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Reading {
    /// GNSS fix: ground position (m).
    Position {
        /// Time of validity (s).
        t: f64,
        /// Ground x (m).
        x: f64,
        /// Ground y (m).
        y: f64,
    },
    /// Gyro heading (rad).
    Heading {
        /// Time of validity (s).
        t: f64,
        /// Heading (rad), clockwise from +x.
        psi: f64,
    },
    /// Rate of turn (rad/s).
    Rot {
        /// Time of validity (s).
        t: f64,
        /// Yaw rate (rad/s).
        r: f64,
    },
    /// Speed log through the water (m/s).
    Log {
        /// Time of validity (s).
        t: f64,
        /// Longitudinal speed (m/s).
        u: f64,
        /// Transverse speed (m/s), to starboard.
        v: f64,
    },
}

impl Reading {
    /// Time of validity (s).
    pub fn t(&self) -> f64 {
        match *self {
            Reading::Position { t, .. }
            | Reading::Heading { t, .. }
            | Reading::Rot { t, .. }
            | Reading::Log { t, .. } => t,
        }
    }
}

/// The four instruments, in a fixed order.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Kind {
    Gnss,
    Heading,
    Rot,
    Log,
}

/// One instrument's schedule and delivery queue.
#[derive(Debug, Clone)]
struct Channel {
    kind: Kind,
    period_s: f64,
    latency_s: f64,
    sigma: f64,
    dropout: f64,
    /// Index of the next reading (its validity time is `next · period`).
    next: u64,
    /// A reading taken but not yet delivered (latency < period: at most one).
    pending: Option<Reading>,
}

/// The seeded sensor model of one `[sensors]` table.
#[derive(Debug, Clone)]
pub struct SensorModel {
    channels: [Option<Channel>; 4],
    rng: ChaCha8Rng,
    prev: Option<(f64, StateSample)>,
}

fn lerp(a: f64, b: f64, s: f64) -> f64 {
    a + (b - a) * s
}

impl SensorModel {
    /// The model of `cfg` (validated by the scenario), at t = 0.
    pub fn new(cfg: &Sensors) -> Self {
        let ch = |kind, rate_hz: f64, latency_s, sigma, dropout| Channel {
            kind,
            period_s: 1.0 / rate_hz,
            latency_s,
            sigma,
            dropout,
            next: 0,
            pending: None,
        };
        Self {
            channels: [
                cfg.gnss
                    .map(|g| ch(Kind::Gnss, g.rate_hz, g.latency_s, g.sigma_m, g.dropout)),
                cfg.heading.map(|h| {
                    ch(
                        Kind::Heading,
                        h.rate_hz,
                        h.latency_s,
                        h.sigma_deg.to_radians(),
                        0.0,
                    )
                }),
                cfg.rot
                    .map(|r| ch(Kind::Rot, r.rate_hz, 0.0, r.sigma_deg_s.to_radians(), 0.0)),
                cfg.log
                    .map(|l| ch(Kind::Log, l.rate_hz, 0.0, l.sigma_mps, 0.0)),
            ],
            rng: ChaCha8Rng::seed_from_u64(cfg.seed),
            prev: None,
        }
    }

    /// Whether the instrument for position/heading/rate/log is modelled (else exact).
    fn has(&self, kind: Kind) -> bool {
        self.channels[kind as usize].is_some()
    }

    /// Advances to simulated time `t_s`, where the true state is `truth`: every reading
    /// delivered in (previous call, `t_s`] is passed to `deliver`, in time order per
    /// instrument.
    pub fn advance(&mut self, t_s: f64, truth: &StateSample, mut deliver: impl FnMut(Reading)) {
        let (t_prev, prev) = self.prev.unwrap_or((t_s, *truth));
        let span = t_s - t_prev;
        let at = |t: f64| -> StateSample {
            let s = if span > 0.0 {
                ((t - t_prev) / span).clamp(0.0, 1.0)
            } else {
                1.0
            };
            StateSample {
                x: lerp(prev.x, truth.x, s),
                y: lerp(prev.y, truth.y, s),
                psi: lerp(prev.psi, truth.psi, s),
                u: lerp(prev.u, truth.u, s),
                v: lerp(prev.v, truth.v, s),
                r: lerp(prev.r, truth.r, s),
                ..*truth
            }
        };
        for ch in self.channels.iter_mut().flatten() {
            if let Some(p) = ch.pending {
                if p.t() + ch.latency_s <= t_s {
                    deliver(p);
                    ch.pending = None;
                }
            }
            loop {
                let t = ch.next as f64 * ch.period_s;
                if t > t_s {
                    break;
                }
                ch.next += 1;
                let lost = ch.dropout > 0.0 && rand::Rng::random::<f64>(&mut self.rng) < ch.dropout;
                let mut n = || -> f64 {
                    let z: f64 = StandardNormal.sample(&mut self.rng);
                    z * ch.sigma
                };
                let s = at(t);
                let reading = match ch.kind {
                    Kind::Gnss => Reading::Position {
                        t,
                        x: s.x + n(),
                        y: s.y + n(),
                    },
                    Kind::Heading => Reading::Heading {
                        t,
                        psi: s.psi + n(),
                    },
                    Kind::Rot => Reading::Rot { t, r: s.r + n() },
                    Kind::Log => Reading::Log {
                        t,
                        u: s.u + n(),
                        v: s.v + n(),
                    },
                };
                if lost {
                    continue;
                }
                if t + ch.latency_s <= t_s {
                    deliver(reading);
                } else {
                    ch.pending = Some(reading);
                }
            }
        }
        self.prev = Some((t_s, *truth));
    }
}

/// How old a reading may be, in update periods of its instrument, before the state
/// built from it is flagged stale (three lost GNSS fixes in a row at 5 % dropout happen
/// about once a day at 1 Hz).
pub const STALE_AFTER_PERIODS: f64 = 3.5;

/// The latest reading of each quantity, and the state sample a controller sees.
#[derive(Debug, Clone)]
pub struct Instruments {
    model: SensorModel,
    position: Option<(f64, f64, f64)>,
    heading: Option<(f64, f64)>,
    rot: Option<(f64, f64)>,
    log: Option<(f64, f64, f64)>,
}

impl Instruments {
    /// The instruments of `cfg`, with no readings yet.
    pub fn new(cfg: &Sensors) -> Self {
        Self {
            model: SensorModel::new(cfg),
            position: None,
            heading: None,
            rot: None,
            log: None,
        }
    }

    /// Advances to the tick at `truth.t_sim` and returns what the instruments report:
    /// `truth` with each modelled quantity replaced by its latest delivered reading.
    /// A quantity with no reading yet clears `VALID`; one older than
    /// [`STALE_AFTER_PERIODS`] of its instrument sets `STALE` and `DEGRADED`. The
    /// actuator feedback (rudder, thrust) and the timing fields pass through.
    pub fn observe(&mut self, truth: &StateSample) -> StateSample {
        self.observe_with(truth, |_| {})
    }

    /// [`Self::observe`], also handing every reading to `each` (the NMEA vessel).
    pub fn observe_with(
        &mut self,
        truth: &StateSample,
        mut each: impl FnMut(Reading),
    ) -> StateSample {
        let t_s = truth.t_sim;
        let (mut pos, mut hdg, mut rot, mut log) =
            (self.position, self.heading, self.rot, self.log);
        self.model.advance(t_s, truth, |r| {
            match r {
                Reading::Position { t, x, y } => pos = Some((t, x, y)),
                Reading::Heading { t, psi } => hdg = Some((t, psi)),
                Reading::Rot { t, r } => rot = Some((t, r)),
                Reading::Log { t, u, v } => log = Some((t, u, v)),
            }
            each(r);
        });
        (self.position, self.heading, self.rot, self.log) = (pos, hdg, rot, log);
        let mut out = *truth;
        let mut missing = false;
        let mut stale = false;
        let mut age = |kind: Kind, t: Option<f64>| {
            if let Some(ch) = &self.model.channels[kind as usize] {
                match t {
                    None => missing = true,
                    Some(t) => stale |= t_s - t > STALE_AFTER_PERIODS * ch.period_s,
                }
            }
        };
        age(Kind::Gnss, pos.map(|p| p.0));
        age(Kind::Heading, hdg.map(|h| h.0));
        age(Kind::Rot, rot.map(|r| r.0));
        age(Kind::Log, log.map(|l| l.0));
        if self.model.has(Kind::Gnss) {
            if let Some((_, x, y)) = pos {
                (out.x, out.y) = (x, y);
            }
        }
        if let Some((_, psi)) = hdg.filter(|_| self.model.has(Kind::Heading)) {
            out.psi = psi;
        }
        if let Some((_, r)) = rot.filter(|_| self.model.has(Kind::Rot)) {
            out.r = r;
        }
        if let Some((_, u, v)) = log.filter(|_| self.model.has(Kind::Log)) {
            (out.u, out.v) = (u, v);
        }
        if missing {
            out.flags &= !state_flags::VALID;
            out.flags |= state_flags::DEGRADED;
        }
        if stale {
            out.flags |= state_flags::STALE | state_flags::DEGRADED;
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use shared::scenario::{GnssSensor, HeadingSensor};

    fn truth(t: f64) -> StateSample {
        StateSample {
            t_sim: t,
            x: 10.0 * t,
            y: -2.0 * t,
            psi: 0.01 * t,
            u: 7.0,
            v: 0.1,
            r: 0.001,
            flags: state_flags::VALID | state_flags::SOURCE_SIM,
            ..Default::default()
        }
    }

    fn run(cfg: &Sensors, ticks: usize, dt: f64) -> Vec<StateSample> {
        let mut ins = Instruments::new(cfg);
        (0..ticks)
            .map(|k| ins.observe(&truth(k as f64 * dt)))
            .collect()
    }

    /// Catches a sensor model that changes the state when no instrument is configured
    /// (the default must be today's exact states, bit for bit).
    #[test]
    fn no_instruments_is_the_exact_state() {
        for (k, s) in run(&Sensors::default(), 50, 0.834).iter().enumerate() {
            assert_eq!(*s, truth(k as f64 * 0.834));
        }
    }

    /// Catches noise that is not seeded (two runs differ) or ignores the seed.
    #[test]
    fn same_seed_same_stream_other_seed_other_stream() {
        let cfg = Sensors::reference_noise();
        assert_eq!(run(&cfg, 200, 0.834), run(&cfg, 200, 0.834));
        let other = Sensors { seed: 2, ..cfg };
        assert_ne!(run(&cfg, 200, 0.834), run(&other, 200, 0.834));
    }

    /// Catches a wrong noise level or a biased noise: the GNSS error's mean and standard
    /// deviation over 20 000 fixes match the configured σ within sampling error, and the
    /// heading noise is in radians of the configured degrees.
    #[test]
    fn noise_has_the_configured_sigma() {
        let cfg = Sensors {
            seed: 7,
            gnss: Some(GnssSensor {
                sigma_m: 2.0,
                rate_hz: 1.0,
                latency_s: 0.0,
                dropout: 0.0,
            }),
            heading: Some(HeadingSensor {
                sigma_deg: 0.5,
                rate_hz: 1.0,
                latency_s: 0.0,
            }),
            ..Default::default()
        };
        let mut ins = Instruments::new(&cfg);
        let (mut ex, mut ex2, mut eh2) = (0.0, 0.0, 0.0);
        let n = 20_000;
        for k in 0..n {
            let t = truth(k as f64);
            let o = ins.observe(&t);
            ex += o.x - t.x;
            ex2 += (o.x - t.x).powi(2);
            eh2 += (o.psi - t.psi).powi(2);
        }
        let mean = ex / n as f64;
        let sd = (ex2 / n as f64).sqrt();
        let sdh = (eh2 / n as f64).sqrt().to_degrees();
        assert!(mean.abs() < 0.05, "mean {mean}");
        assert!((sd - 2.0).abs() < 0.05, "sd {sd}");
        assert!((sdh - 0.5).abs() < 0.02, "heading sd {sdh}°");
    }

    /// Catches rates taken per tick instead of in simulated time: a 10 Hz compass over
    /// ticks of 0.834 s delivers 10 readings per simulated second, a 1 Hz GNSS one, and
    /// the fixes between ticks interpolate the true track.
    #[test]
    fn rates_are_in_simulated_time() {
        let cfg = Sensors {
            seed: 1,
            gnss: Some(GnssSensor {
                sigma_m: 0.0,
                rate_hz: 1.0,
                latency_s: 0.0,
                dropout: 0.0,
            }),
            heading: Some(HeadingSensor {
                sigma_deg: 0.0,
                rate_hz: 10.0,
                latency_s: 0.0,
            }),
            ..Default::default()
        };
        let mut m = SensorModel::new(&cfg);
        let (mut fixes, mut headings) = (Vec::new(), 0);
        for k in 0..=120 {
            let t = k as f64 * 0.834;
            m.advance(t, &truth(t), |r| match r {
                Reading::Position { t, x, .. } => fixes.push((t, x)),
                Reading::Heading { .. } => headings += 1,
                _ => {}
            });
        }
        let span: f64 = 120.0 * 0.834;
        assert_eq!(fixes.len(), span.floor() as usize + 1);
        assert_eq!(headings, (span * 10.0).floor() as usize + 1);
        for (t, x) in fixes {
            assert!((x - 10.0 * t).abs() < 1e-9, "fix at {t}: {x}");
        }
    }

    /// Catches latency ignored (a reading delivered before its time + latency) and
    /// dropouts ignored (every fix delivered) or overdone (no fix survives).
    #[test]
    fn latency_delays_and_dropout_loses_readings() {
        let g = GnssSensor {
            sigma_m: 0.0,
            rate_hz: 1.0,
            latency_s: 0.6,
            dropout: 0.0,
        };
        let cfg = Sensors {
            seed: 3,
            gnss: Some(g),
            ..Default::default()
        };
        let mut m = SensorModel::new(&cfg);
        let mut got = Vec::new();
        for k in 0..=100 {
            let t = k as f64 * 0.25;
            m.advance(t, &truth(t), |r| got.push((t, r.t())));
        }
        assert_eq!(got.len(), 25);
        for (delivered, valid) in &got {
            assert!(delivered - valid >= 0.6 - 1e-12 && delivered - valid < 0.6 + 0.25);
        }
        let lossy = Sensors {
            seed: 3,
            gnss: Some(GnssSensor { dropout: 0.3, ..g }),
            ..Default::default()
        };
        let mut m = SensorModel::new(&lossy);
        let mut n = 0;
        for k in 0..=4000 {
            let t = k as f64;
            m.advance(t, &truth(t), |_| n += 1);
        }
        let kept = n as f64 / 4001.0;
        assert!((kept - 0.7).abs() < 0.03, "kept {kept}");
    }

    /// Catches a state built before any fix passing as valid, and old fixes passing as
    /// fresh: with the GNSS lost for good, the state goes stale and degraded.
    #[test]
    fn missing_and_stale_readings_are_flagged() {
        let cfg = Sensors {
            seed: 1,
            gnss: Some(GnssSensor {
                sigma_m: 0.0,
                rate_hz: 1.0,
                latency_s: 0.5,
                dropout: 0.0,
            }),
            ..Default::default()
        };
        let mut ins = Instruments::new(&cfg);
        let first = ins.observe(&truth(0.0));
        assert_eq!(first.flags & state_flags::VALID, 0, "no fix yet");
        let fresh = ins.observe(&truth(1.0));
        assert_ne!(fresh.flags & state_flags::VALID, 0);
        assert_eq!(fresh.flags & state_flags::STALE, 0);
        assert_eq!(fresh.x, 0.0, "the fix valid at t = 0");
        let mut dead = Instruments::new(&Sensors {
            gnss: Some(GnssSensor {
                dropout: 1.0,
                latency_s: 0.0,
                ..cfg.gnss.unwrap()
            }),
            ..cfg
        });
        let s = dead.observe(&truth(0.0));
        assert_eq!(s.flags & state_flags::VALID, 0);
        assert_ne!(s.flags & state_flags::DEGRADED, 0);
        // 90 % of the fixes lost: some ticks see a fix older than 3.5 periods, and
        // those (only those) are stale; the held fix is the latest delivered one.
        let mut lossy = Instruments::new(&Sensors {
            gnss: Some(GnssSensor {
                dropout: 0.9,
                latency_s: 0.0,
                ..cfg.gnss.unwrap()
            }),
            ..cfg
        });
        let (mut stale, mut fresh) = (0, 0);
        for k in 0..2000 {
            let s = lossy.observe(&truth(k as f64));
            if s.flags & state_flags::VALID == 0 {
                continue;
            }
            let age = k as f64 - s.x / 10.0;
            if s.flags & state_flags::STALE != 0 {
                stale += 1;
                assert!(
                    age > STALE_AFTER_PERIODS,
                    "tick {k}: age {age} flagged stale"
                );
            } else {
                fresh += 1;
                assert!(
                    age <= STALE_AFTER_PERIODS,
                    "tick {k}: age {age} not flagged"
                );
            }
        }
        assert!(stale > 100 && fresh > 100, "stale {stale} fresh {fresh}");
    }
}
