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
use shared::sample::{quantity, state_flags, time_source};
use shared::scenario::{instrument, Absent, Sensors, WaveMotion, MAX_WAVE_COMPONENTS};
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
    /// Constant reading errors (heading rad, rate rad/s, log m/s on both axes).
    bias: [f64; 2],
    /// A scheduled outage `[start, end)` of validity times (s): readings lost.
    outage: Option<(f64, f64)>,
    /// Index of the next reading (its validity time is `next · period`).
    next: u64,
    /// A reading taken but not yet delivered (latency < period: at most one).
    pending: Option<Reading>,
}

/// The first-order Gauss–Markov wander of a GNSS receiver's error, per axis.
#[derive(Debug, Clone, Copy)]
struct Wander {
    sigma: f64,
    tau_s: f64,
    /// Current error (m), x and y; `None` until the first fix draws it.
    w: Option<[f64; 2]>,
}

/// The wave-frequency motion: fixed components, drawn once from the seed.
#[derive(Debug, Clone, Copy)]
struct Waves {
    n: usize,
    omega: [f64; MAX_WAVE_COMPONENTS as usize],
    amp_pos: f64,
    amp_psi: f64,
    /// Phases per component: x, y, ψ.
    phase: [[f64; 3]; MAX_WAVE_COMPONENTS as usize],
}

impl Waves {
    fn new(w: &WaveMotion, seed: u64) -> Self {
        // A stream of its own, so adding waves never changes the other instruments' noise.
        let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x7761_7665_735f_7766);
        let n = (w.components.clamp(1, MAX_WAVE_COMPONENTS)) as usize;
        let mut omega = [0.0; MAX_WAVE_COMPONENTS as usize];
        let mut phase = [[0.0; 3]; MAX_WAVE_COMPONENTS as usize];
        for i in 0..n {
            let period = if n == 1 {
                w.period_min_s
            } else {
                w.period_min_s + (w.period_max_s - w.period_min_s) * i as f64 / (n - 1) as f64
            };
            omega[i] = std::f64::consts::TAU / period;
            for p in &mut phase[i] {
                *p = rand::Rng::random::<f64>(&mut rng) * std::f64::consts::TAU;
            }
        }
        // Each component's amplitude a gives variance a²/2; n of them: σ² = n·a²/2.
        let scale = (2.0 / n as f64).sqrt();
        Self {
            n,
            omega,
            amp_pos: w.position_sigma_m * scale,
            amp_psi: w.heading_sigma_deg.to_radians() * scale,
            phase,
        }
    }

    /// The motion `(x, y, ψ)` at time `t` (s).
    fn at(&self, t: f64) -> [f64; 3] {
        let mut out = [0.0; 3];
        for i in 0..self.n {
            let wt = self.omega[i] * t;
            out[0] += self.amp_pos * (wt + self.phase[i][0]).sin();
            out[1] += self.amp_pos * (wt + self.phase[i][1]).sin();
            out[2] += self.amp_psi * (wt + self.phase[i][2]).sin();
        }
        out
    }
}

/// The seeded sensor model of one `[sensors]` table.
#[derive(Debug, Clone)]
pub struct SensorModel {
    channels: [Option<Channel>; 4],
    rng: ChaCha8Rng,
    prev: Option<(f64, StateSample)>,
    wander: Option<Wander>,
    waves: Option<Waves>,
    absent: Absent,
}

fn lerp(a: f64, b: f64, s: f64) -> f64 {
    a + (b - a) * s
}

impl SensorModel {
    /// The model of `cfg` (validated by the scenario), at t = 0.
    pub fn new(cfg: &Sensors) -> Self {
        let ch = |kind, rate_hz: f64, latency_s, sigma, dropout, bias| Channel {
            kind,
            period_s: 1.0 / rate_hz,
            latency_s,
            sigma,
            dropout,
            bias,
            outage: None,
            next: 0,
            pending: None,
        };
        Self {
            channels: [
                cfg.gnss.map(|g| Channel {
                    outage: (g.outage_s > 0.0)
                        .then_some((g.outage_start_s, g.outage_start_s + g.outage_s)),
                    ..ch(
                        Kind::Gnss,
                        g.rate_hz,
                        g.latency_s,
                        g.sigma_m,
                        g.dropout,
                        [0.0; 2],
                    )
                }),
                cfg.heading.map(|h| {
                    ch(
                        Kind::Heading,
                        h.rate_hz,
                        h.latency_s,
                        h.sigma_deg.to_radians(),
                        0.0,
                        [h.bias_deg.to_radians(), 0.0],
                    )
                }),
                cfg.rot.map(|r| {
                    ch(
                        Kind::Rot,
                        r.rate_hz,
                        0.0,
                        r.sigma_deg_s.to_radians(),
                        0.0,
                        [r.bias_deg_s.to_radians(), 0.0],
                    )
                }),
                cfg.log.map(|l| {
                    ch(
                        Kind::Log,
                        l.rate_hz,
                        0.0,
                        l.sigma_mps,
                        0.0,
                        [l.bias_mps, l.bias_transverse_mps],
                    )
                }),
            ],
            rng: ChaCha8Rng::seed_from_u64(cfg.seed),
            prev: None,
            wander: cfg
                .gnss
                .filter(|g| g.wander_sigma_m > 0.0 && g.wander_tau_s > 0.0)
                .map(|g| Wander {
                    sigma: g.wander_sigma_m,
                    tau_s: g.wander_tau_s,
                    w: None,
                }),
            waves: cfg.waves.map(|w| Waves::new(&w, cfg.seed)),
            absent: cfg.absent,
        }
    }

    /// Whether the instrument for position/heading/rate/log is modelled (else exact).
    fn has(&self, kind: Kind) -> bool {
        self.channels[kind as usize].is_some()
    }

    /// Whether the ship lacks the instrument of `kind` (`[sensors] absent`).
    fn is_absent(&self, kind: Kind) -> bool {
        let bit = match kind {
            Kind::Gnss => instrument::GNSS,
            Kind::Heading => instrument::HEADING,
            Kind::Rot => instrument::ROT,
            Kind::Log => instrument::LOG,
        };
        self.absent.contains(bit)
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
        let waves = self.waves;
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
                let rng = &mut self.rng;
                let mut n = |sigma: f64| -> f64 {
                    let z: f64 = StandardNormal.sample(rng);
                    z * sigma
                };
                let s = at(t);
                let wf = waves.map_or([0.0; 3], |w| w.at(t));
                let reading = match ch.kind {
                    Kind::Gnss => {
                        let (ex, ey) = (n(ch.sigma), n(ch.sigma));
                        // The receiver's slow error evolves at every fix, lost or not.
                        let w = match self.wander.as_mut() {
                            Some(wd) => {
                                let (wx, wy) = match wd.w {
                                    None => (n(wd.sigma), n(wd.sigma)),
                                    Some([wx, wy]) => {
                                        let a = (-ch.period_s / wd.tau_s).exp();
                                        let q = wd.sigma * (1.0 - a * a).sqrt();
                                        (a * wx + n(q), a * wy + n(q))
                                    }
                                };
                                wd.w = Some([wx, wy]);
                                [wx, wy]
                            }
                            None => [0.0; 2],
                        };
                        Reading::Position {
                            t,
                            x: s.x + wf[0] + w[0] + ex,
                            y: s.y + wf[1] + w[1] + ey,
                        }
                    }
                    Kind::Heading => Reading::Heading {
                        t,
                        psi: s.psi + wf[2] + ch.bias[0] + n(ch.sigma),
                    },
                    Kind::Rot => Reading::Rot {
                        t,
                        r: s.r + ch.bias[0] + n(ch.sigma),
                    },
                    Kind::Log => {
                        let (eu, ev) = (n(ch.sigma), n(ch.sigma));
                        Reading::Log {
                            t,
                            u: s.u + ch.bias[0] + eu,
                            v: s.v + ch.bias[1] + ev,
                        }
                    }
                };
                let in_outage = ch.outage.is_some_and(|(a, b)| (a..b).contains(&t));
                if lost || in_outage {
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

/// The latest reading of each quantity (its time of validity and value), and whether it
/// arrived since the previous tick.
#[derive(Debug, Clone, Copy, Default)]
struct Latest<T> {
    reading: Option<(f64, T)>,
    fresh: bool,
}

impl<T: Copy> Latest<T> {
    /// The same reading, no longer fresh (a new tick began).
    fn aged(self) -> Self {
        Self {
            fresh: false,
            ..self
        }
    }

    /// A reading valid at `t` that arrived this tick.
    fn arrived(&mut self, t: f64, value: T) {
        *self = Self {
            reading: Some((t, value)),
            fresh: true,
        };
    }
}

/// The latest reading of each quantity, and the state sample a controller sees.
#[derive(Debug, Clone)]
pub struct Instruments {
    model: SensorModel,
    position: Latest<(f64, f64)>,
    heading: Latest<f64>,
    rot: Latest<f64>,
    log: Latest<(f64, f64)>,
}

impl Instruments {
    /// The instruments of `cfg`, with no readings yet.
    pub fn new(cfg: &Sensors) -> Self {
        Self {
            model: SensorModel::new(cfg),
            position: Latest::default(),
            heading: Latest::default(),
            rot: Latest::default(),
            log: Latest::default(),
        }
    }

    /// Advances to the tick at `truth.t_sim` and returns what the instruments report:
    /// `truth` with each modelled quantity replaced by its latest delivered reading, and
    /// the state's per-quantity contract filled ([`StateSample::missing`], `held`, the
    /// ages in simulated time, the GNSS quality). An absent instrument's quantities are
    /// missing (fields 0); a modelled quantity with no reading yet is missing, clears
    /// `VALID` and sets `DEGRADED`; one older than [`STALE_AFTER_PERIODS`] of its
    /// instrument is held and sets `STALE`. The actuator feedback (rudder, thrust) and
    /// the timing fields pass through.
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
        let (mut pos, mut hdg, mut rot, mut log) = (
            self.position.aged(),
            self.heading.aged(),
            self.rot.aged(),
            self.log.aged(),
        );
        self.model.advance(t_s, truth, |r| {
            match r {
                Reading::Position { t, x, y } => pos.arrived(t, (x, y)),
                Reading::Heading { t, psi } => hdg.arrived(t, psi),
                Reading::Rot { t, r } => rot.arrived(t, r),
                Reading::Log { t, u, v } => log.arrived(t, (u, v)),
            }
            each(r);
        });
        (self.position, self.heading, self.rot, self.log) = (pos, hdg, rot, log);
        let mut out = *truth;
        out.time_source = time_source::SIMULATED;
        let mut not_yet = false;
        let mut stale = false;
        // Per instrument: (missing, held, age) of its latest reading.
        let mut contract = |kind: Kind, reading: Option<f64>, fresh: bool| -> (bool, bool, f32) {
            if self.model.is_absent(kind) {
                return (true, false, 0.0);
            }
            let Some(ch) = &self.model.channels[kind as usize] else {
                return (false, false, 0.0); // exact: measured every tick
            };
            match reading {
                None => {
                    not_yet = true;
                    (true, false, 0.0)
                }
                Some(t) => {
                    stale |= t_s - t > STALE_AFTER_PERIODS * ch.period_s;
                    (false, !fresh, (t_s - t) as f32)
                }
            }
        };
        let cp = contract(Kind::Gnss, pos.reading.map(|p| p.0), pos.fresh);
        let ch = contract(Kind::Heading, hdg.reading.map(|p| p.0), hdg.fresh);
        let cr = contract(Kind::Rot, rot.reading.map(|p| p.0), rot.fresh);
        let cl = contract(Kind::Log, log.reading.map(|p| p.0), log.fresh);
        let mut mark = |c: (bool, bool, f32), bits: u32| {
            if c.0 {
                out.missing |= bits;
            } else if c.1 {
                out.held |= bits;
            }
        };
        mark(cp, quantity::POSITION);
        mark(ch, quantity::HEADING);
        mark(cr, quantity::YAW_RATE);
        mark(cl, quantity::SURGE | quantity::SWAY);
        (
            out.age_position_s,
            out.age_heading_s,
            out.age_yaw_rate_s,
            out.age_speed_s,
        ) = (cp.2, ch.2, cr.2, cl.2);
        if self.model.has(Kind::Gnss) && out.missing & quantity::POSITION == 0 {
            out.gnss_quality = 1; // a GNSS fix (the simulated receiver states no more)
        }
        if let Some((_, (x, y))) = pos.reading.filter(|_| self.model.has(Kind::Gnss)) {
            (out.x, out.y) = (x, y);
        }
        if let Some((_, psi)) = hdg.reading.filter(|_| self.model.has(Kind::Heading)) {
            out.psi = psi;
        }
        if let Some((_, r)) = rot.reading.filter(|_| self.model.has(Kind::Rot)) {
            out.r = r;
        }
        if let Some((_, (u, v))) = log.reading.filter(|_| self.model.has(Kind::Log)) {
            (out.u, out.v) = (u, v);
        }
        // A missing quantity's field holds nothing: never the truth.
        if out.missing & quantity::POSITION != 0 {
            (out.x, out.y) = (0.0, 0.0);
        }
        if out.missing & quantity::HEADING != 0 {
            out.psi = 0.0;
        }
        if out.missing & quantity::YAW_RATE != 0 {
            out.r = 0.0;
        }
        if out.missing & quantity::SURGE != 0 {
            out.u = 0.0;
        }
        if out.missing & quantity::SWAY != 0 {
            out.v = 0.0;
        }
        if not_yet {
            out.flags &= !state_flags::VALID;
            out.flags |= state_flags::DEGRADED;
        }
        // An absent instrument is said by `missing`, a stale reading by `held` and its
        // age: neither is DEGRADED (an input suspect beyond what the masks say).
        if stale {
            out.flags |= state_flags::STALE;
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use shared::scenario::{GnssSensor, HeadingSensor, LogSensor, RotSensor};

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
                ..Default::default()
            }),
            heading: Some(HeadingSensor {
                sigma_deg: 0.5,
                rate_hz: 1.0,
                latency_s: 0.0,
                ..Default::default()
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
                ..Default::default()
            }),
            heading: Some(HeadingSensor {
                sigma_deg: 0.0,
                rate_hz: 10.0,
                latency_s: 0.0,
                ..Default::default()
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
            ..Default::default()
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
                ..Default::default()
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

    fn gnss(sigma_m: f64) -> GnssSensor {
        GnssSensor {
            sigma_m,
            rate_hz: 1.0,
            ..Default::default()
        }
    }

    /// Catches an absent instrument that reports anyway, or a missing quantity whose
    /// field leaks the truth: with the rate of turn and the log absent, every state
    /// marks yaw rate, surge and sway missing, their fields are 0, the state stays
    /// VALID (position and heading are there) and is not DEGRADED.
    #[test]
    fn absent_instruments_are_missing_and_never_report_the_truth() {
        let cfg = Sensors {
            gnss: Some(gnss(1.0)),
            heading: Some(HeadingSensor {
                sigma_deg: 0.1,
                rate_hz: 10.0,
                ..Default::default()
            }),
            absent: Absent(instrument::ROT | instrument::LOG),
            ..Default::default()
        };
        let all_missing = quantity::YAW_RATE | quantity::SURGE | quantity::SWAY;
        for (k, s) in run(&cfg, 100, 0.834).iter().enumerate() {
            assert_eq!(s.missing, all_missing, "tick {k}");
            assert_eq!((s.r, s.u, s.v), (0.0, 0.0, 0.0), "tick {k}");
            assert_ne!(s.flags & state_flags::VALID, 0);
            assert_eq!(s.flags & state_flags::DEGRADED, 0);
            assert_eq!(s.gnss_quality, 1);
        }
    }

    /// Catches held readings reported as fresh and wrong ages: a 1 Hz GNSS read every
    /// 0.25 s is measured on one tick in four and held on the other three, with the age
    /// of its fix.
    #[test]
    fn held_readings_carry_their_age() {
        let cfg = Sensors {
            gnss: Some(gnss(0.0)),
            ..Default::default()
        };
        let states = run(&cfg, 40, 0.25);
        for (k, s) in states.iter().enumerate() {
            let t = k as f64 * 0.25;
            let age = t - t.floor();
            assert!((f64::from(s.age_position_s) - age).abs() < 1e-6, "tick {k}");
            assert_eq!(s.held & quantity::POSITION != 0, k % 4 != 0, "tick {k}");
        }
    }

    /// Catches biases not applied (or applied to the wrong instrument): the mean error
    /// of each instrument is its configured bias.
    #[test]
    fn instrument_biases_are_the_mean_errors() {
        let cfg = Sensors {
            seed: 4,
            heading: Some(HeadingSensor {
                sigma_deg: 0.1,
                rate_hz: 1.0,
                bias_deg: 0.5,
                ..Default::default()
            }),
            rot: Some(RotSensor {
                sigma_deg_s: 0.01,
                rate_hz: 1.0,
                bias_deg_s: -0.05,
            }),
            log: Some(LogSensor {
                sigma_mps: 0.05,
                rate_hz: 1.0,
                bias_mps: 0.2,
                bias_transverse_mps: -0.1,
            }),
            ..Default::default()
        };
        let mut ins = Instruments::new(&cfg);
        let n = 5000;
        let mut e = [0.0; 4];
        for k in 0..n {
            let t = truth(k as f64);
            let o = ins.observe(&t);
            e[0] += o.psi - t.psi;
            e[1] += o.r - t.r;
            e[2] += o.u - t.u;
            e[3] += o.v - t.v;
        }
        let m: Vec<f64> = e.iter().map(|x| x / n as f64).collect();
        assert!((m[0].to_degrees() - 0.5).abs() < 0.01, "{m:?}");
        assert!((m[1].to_degrees() + 0.05).abs() < 0.002, "{m:?}");
        assert!(
            (m[2] - 0.2).abs() < 0.005 && (m[3] + 0.1).abs() < 0.005,
            "{m:?}"
        );
    }

    /// Catches a GNSS wander that is white (no correlation) or of the wrong size: the
    /// error of a receiver with only the wander has the configured σ, and its lag-1
    /// autocorrelation at 1 Hz is exp(−1/τ).
    #[test]
    fn gnss_wander_is_gauss_markov_with_its_sigma_and_time_constant() {
        let cfg = Sensors {
            seed: 11,
            gnss: Some(GnssSensor {
                wander_sigma_m: 2.0,
                wander_tau_s: 20.0,
                ..gnss(0.0)
            }),
            ..Default::default()
        };
        let mut ins = Instruments::new(&cfg);
        let errs: Vec<f64> = (0..40_000)
            .map(|k| {
                let t = truth(k as f64);
                ins.observe(&t).x - t.x
            })
            .collect();
        let n = errs.len() as f64;
        let var = errs.iter().map(|e| e * e).sum::<f64>() / n;
        let lag1 = errs.windows(2).map(|w| w[0] * w[1]).sum::<f64>() / (n - 1.0) / var;
        assert!((var.sqrt() - 2.0).abs() < 0.15, "sd {}", var.sqrt());
        assert!((lag1 - (-1.0f64 / 20.0).exp()).abs() < 0.02, "lag-1 {lag1}");
    }

    /// Catches wave motion of the wrong size, missing from the heading, or leaking into
    /// the instruments it does not touch: the position and heading errors have the
    /// configured σ; the yaw rate (exact) is untouched.
    #[test]
    fn wave_motion_has_its_sigma() {
        let cfg = Sensors {
            seed: 2,
            gnss: Some(gnss(0.0)),
            heading: Some(HeadingSensor {
                rate_hz: 1.0,
                ..Default::default()
            }),
            waves: Some(WaveMotion {
                position_sigma_m: 1.5,
                heading_sigma_deg: 0.4,
                period_min_s: 5.0,
                period_max_s: 20.0,
                components: 8,
            }),
            ..Default::default()
        };
        let mut ins = Instruments::new(&cfg);
        let (mut ex2, mut eh2, n) = (0.0, 0.0, 20_000);
        for k in 0..n {
            let t = truth(k as f64 * 0.37);
            let o = ins.observe(&t);
            assert_eq!(o.r, t.r);
            // Against the truth at each reading's own time (the readings are held
            // between fixes while the ship moves).
            let fix = truth(t.t_sim - f64::from(o.age_position_s));
            let hdg = truth(t.t_sim - f64::from(o.age_heading_s));
            ex2 += (o.x - fix.x).powi(2);
            eh2 += (o.psi - hdg.psi).powi(2);
        }
        let sx = (ex2 / n as f64).sqrt();
        let sh = (eh2 / n as f64).sqrt().to_degrees();
        assert!((sx - 1.5).abs() < 0.15, "position sd {sx}");
        assert!((sh - 0.4).abs() < 0.04, "heading sd {sh}");
    }

    /// Catches a scheduled outage ignored or misplaced: no fix valid inside it arrives,
    /// every other one does, and the state's position age grows through it.
    #[test]
    fn a_scheduled_outage_loses_exactly_its_fixes() {
        let cfg = Sensors {
            gnss: Some(GnssSensor {
                outage_start_s: 10.0,
                outage_s: 5.0,
                ..gnss(0.0)
            }),
            ..Default::default()
        };
        let mut m = SensorModel::new(&cfg);
        let mut got = Vec::new();
        for k in 0..=30 {
            let t = k as f64;
            m.advance(t, &truth(t), |r| got.push(r.t()));
        }
        let expected: Vec<f64> = (0..=30)
            .map(f64::from)
            .filter(|t| !(10.0..15.0).contains(t))
            .collect();
        assert_eq!(got, expected);
        let mut ins = Instruments::new(&cfg);
        let ages: Vec<f32> = (0..20)
            .map(|k| ins.observe(&truth(k as f64)).age_position_s)
            .collect();
        assert_eq!(ages[14], 5.0);
        assert_eq!(ages[15], 0.0);
    }
}
