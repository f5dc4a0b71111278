//! Redundant references end to end through the line reader and the state assembly:
//! NMEA streams built with the project's encoders (checksums right), two or three
//! receivers and gyros told apart by input and talker, the selection rule of
//! `bridge::select` judged on the published state against the truth.
//!
//! Randomness: a seeded SplitMix64 with Box–Muller normals; the drift test runs seeds
//! 1..=10 and prints the median and worst deviation (`--nocapture`).

use bridge::config::BridgeConfig;
use bridge::geo::LatLon;
use bridge::nmea::encode::{encode_gga, encode_rot, encode_ths, SentenceBuf};
use bridge::nmea::line::ChecksumPolicy;
use bridge::nmea::Reader;
use bridge::select::RefKey;
use bridge::state::{reason, StateAssembler};
use shared::sample::state_flags;

/// The vessel holds still here: the datum, truth (0, 0).
const LAT: f64 = 55.7;
const LON: f64 = 12.6;
/// Start of the streams, s since midnight UTC.
const UTC0: f64 = 36_000.0;

/// SplitMix64 and standard normals (Box–Muller).
struct Rng(u64);

impl Rng {
    fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    fn uniform(&mut self) -> f64 {
        ((self.next_u64() >> 11) as f64 + 0.5) / (1u64 << 53) as f64
    }
    fn normal(&mut self) -> f64 {
        let (a, b) = (self.uniform(), self.uniform());
        (-2.0 * a.ln()).sqrt() * (2.0 * std::f64::consts::PI * b).cos()
    }
}

/// Metres north/east of the datum → lat/lon (flat earth; ample at these distances).
fn lat_lon(north_m: f64, east_m: f64) -> (f64, f64) {
    let m_per_deg_lat = 111_340.0;
    let m_per_deg_lon = m_per_deg_lat * LAT.to_radians().cos();
    (LAT + north_m / m_per_deg_lat, LON + east_m / m_per_deg_lon)
}

/// The bridge under test: a reader per input and the state assembly.
struct Bridge {
    readers: Vec<Reader>,
    state: StateAssembler,
    buf: SentenceBuf,
}

impl Bridge {
    fn new(inputs: usize, cfg: BridgeConfig) -> Self {
        let datum = LatLon::new(LAT, LON).unwrap();
        Self {
            readers: (0..inputs)
                .map(|_| Reader::new(ChecksumPolicy::Require))
                .collect(),
            state: StateAssembler::new(cfg, Some(datum), 0),
            buf: SentenceBuf::new(),
        }
    }

    /// Feeds the sentence in `self.buf` to input `input`, received at `t` s.
    fn feed(&mut self, input: u8, t: f64) {
        let state = &mut self.state;
        let rx = (t * 1e9) as u64;
        let mut n = 0;
        self.readers[usize::from(input)].feed(self.buf.as_bytes(), &mut |d| {
            state.apply_from(input, &d, rx);
            n += 1;
        });
        assert_eq!(n, 1, "{}", self.buf.as_str());
    }

    fn gga(&mut self, input: u8, talker: &[u8; 2], t: f64, (n, e): (f64, f64), hdop: f64) {
        let (lat, lon) = lat_lon(n, e);
        encode_gga(*talker, UTC0 + t, lat, lon, 12, hdop, &mut self.buf).unwrap();
        self.feed(input, t);
    }

    fn ths(&mut self, input: u8, talker: &[u8; 2], t: f64, deg: f64) {
        encode_ths(*talker, deg, &mut self.buf).unwrap();
        self.feed(input, t);
    }

    fn rot(&mut self, t: f64, deg_per_min: f64) {
        encode_rot(*b"TI", deg_per_min, &mut self.buf).unwrap();
        self.feed(0, t);
    }
}

fn key(input: u8, talker: &[u8; 2]) -> RefKey {
    RefKey {
        input,
        talker: *talker,
    }
}

/// What one drift run gave.
struct DriftRun {
    /// Largest distance of the published position from the truth (m).
    max_dev_m: f64,
    /// Ticks in which the drifting receiver was selected after it was first rejected.
    drifter_selected_after_rejection: u64,
    /// Times the drifting receiver became rejected; rejected ticks.
    rejections: u64,
    rejected_ticks: u64,
    /// The good receiver was selected from the first rejection to the end.
    good_selected_to_the_end: bool,
    /// Every tick VALID.
    all_valid: bool,
}

/// Two receivers on two inputs, both talker `GP`, 1 Hz, σ = 0.3 m each, the vessel
/// still; a gyro on input 0. For 30 s both are steady; then receiver B (input 1)
/// drifts 20 m north linearly over 60 s; 10 s more at 20 m. B has the lower HDOP (0.7
/// against 1.0), so it is the one selected first: without rejection the published
/// position would follow it the full 20 m. Ticks at 10 Hz.
fn drift_run(seed: u64) -> DriftRun {
    let mut rng = Rng(seed);
    let mut b = Bridge::new(2, BridgeConfig::default());
    let reject_m = BridgeConfig::default().position.reject_m;
    let (good, bad) = (key(0, b"GP"), key(1, b"GP"));
    let mut out = DriftRun {
        max_dev_m: 0.0,
        drifter_selected_after_rejection: 0,
        rejections: 0,
        rejected_ticks: 0,
        good_selected_to_the_end: true,
        all_valid: true,
    };
    let mut rejected_once = false;
    for k in 0..1000u32 {
        let t = f64::from(k) * 0.1;
        if k % 10 == 0 {
            let drift = ((t - 30.0) / 60.0).clamp(0.0, 1.0) * 20.0;
            let sigma = 0.3;
            b.gga(
                0,
                b"GP",
                t,
                (sigma * rng.normal(), sigma * rng.normal()),
                1.0,
            );
            b.gga(
                1,
                b"GP",
                t + 0.01,
                (drift + sigma * rng.normal(), sigma * rng.normal()),
                0.7,
            );
        }
        b.ths(0, b"HE", t, 90.0 + 0.05 * rng.normal());
        let s = b
            .state
            .sample_at((t * 1e9) as u64 + 20_000_000, u64::from(k));
        out.max_dev_m = out.max_dev_m.max(s.x.hypot(s.y));
        out.all_valid &= s.flags & state_flags::VALID != 0;
        let refs = b.state.references();
        let bad_counts = refs.position.iter().find(|r| r.input == 1).unwrap();
        if bad_counts.rejections > 0 {
            rejected_once = true;
        }
        let selected = b.state.selected().0;
        if rejected_once {
            out.drifter_selected_after_rejection += u64::from(selected == Some(bad));
            out.good_selected_to_the_end &= selected == Some(good);
        }
        // The vessel is still: a published position beyond the limit plus noise is the
        // drifting receiver's.
        assert!(
            s.x.hypot(s.y) < reject_m + 1.5,
            "seed {seed} t {t}: published ({:.2}, {:.2})",
            s.x,
            s.y
        );
    }
    let refs = b.state.references();
    let bad_counts = refs.position.iter().find(|r| r.input == 1).unwrap();
    out.rejections = bad_counts.rejections;
    out.rejected_ticks = bad_counts.rejected_samples;
    assert_eq!(refs.position.len(), 2, "two references: {refs:?}");
    out
}

/// Catches the rejection rule missing or choosing the wrong receiver (skipping the
/// rejection lets the drifting receiver, the better-HDOP one, carry the published
/// position 20 m; rejecting by distance alone cannot tell which one drifts; a published
/// prediction would follow the drifter): over seeds 1..=10, one of two GNSS receivers
/// (same talker, two inputs) drifts 20 m in 60 s while the vessel is still; the
/// published position never departs from the truth by more than `reject_m` + 1.5 m
/// (5σ of the noise), the drifter is rejected (counted) and the good receiver stays
/// selected from then to the end, every state VALID.
#[test]
fn one_of_two_gnss_receivers_drifting_20_m_is_rejected() {
    let mut devs = Vec::new();
    for seed in 1..=10u64 {
        let r = drift_run(seed);
        assert!(r.rejections >= 1, "seed {seed}: drifter never rejected");
        assert!(r.rejected_ticks >= 300, "seed {seed}: {}", r.rejected_ticks);
        assert_eq!(r.drifter_selected_after_rejection, 0, "seed {seed}");
        assert!(r.good_selected_to_the_end, "seed {seed}");
        assert!(r.all_valid, "seed {seed}");
        devs.push((r.max_dev_m, r.rejections, r.rejected_ticks));
    }
    devs.sort_by(|a, b| a.0.total_cmp(&b.0));
    println!(
        "drift 20 m / 60 s, reject_m 5, seeds 1..=10: max deviation of the published \
         position from the truth: median {:.2} m, worst {:.2} m; (max dev, rejections, \
         rejected ticks) per seed sorted: {:?}",
        0.5 * (devs[4].0 + devs[5].0),
        devs[9].0,
        devs
    );
}

/// Catches a good receiver that is already selected being switched away from (or the
/// drifter not counted as rejected) when the drifter is the worse-HDOP one, and the
/// two-talker key (`GP` and `GN` on one input) not telling them apart.
#[test]
fn a_drifting_second_talker_is_rejected_while_the_good_one_stays_selected() {
    let mut rng = Rng(42);
    let mut b = Bridge::new(1, BridgeConfig::default());
    for k in 0..900u32 {
        let t = f64::from(k) * 0.1;
        if k % 10 == 0 {
            let drift = ((t - 20.0) / 60.0).clamp(0.0, 1.0) * 20.0;
            b.gga(0, b"GP", t, (0.3 * rng.normal(), 0.3 * rng.normal()), 0.8);
            b.gga(0, b"GN", t, (0.3 * rng.normal(), drift), 1.2);
        }
        b.ths(0, b"HE", t, 10.0 + 0.05 * rng.normal());
        let s = b.state.sample_at((t * 1e9) as u64 + 1, u64::from(k));
        assert!(s.x.hypot(s.y) < 2.0, "t {t}: ({}, {})", s.x, s.y);
        if k > 0 {
            assert_eq!(b.state.selected().0, Some(key(0, b"GP")), "t {t}");
        }
    }
    let refs = b.state.references();
    assert_eq!(refs.position_switches, 0, "{refs:?}");
    let gn = refs.position.iter().find(|r| r.talker == "GN").unwrap();
    assert!(gn.rejections >= 1 && gn.rejected_samples > 300, "{gn:?}");
    assert_eq!(gn.selected_samples, 0, "{gn:?}");
}

/// Catches a mean (or the first gyro) published instead of the median, the median not
/// taken on the circle, and the outlier not rejected: three gyros (two inputs, talkers
/// `HE`/`HN`) around north, one biased +10°; then one stuck while the ship turns.
#[test]
fn three_gyros_one_biased_or_stuck_publish_the_median() {
    let mut rng = Rng(7);
    let mut b = Bridge::new(2, BridgeConfig::default());
    let biased = key(1, b"HE");
    for k in 0..300u32 {
        let t = f64::from(k) * 0.1;
        let truth = 359.5;
        b.ths(0, b"HE", t, truth + 0.05 * rng.normal());
        b.ths(0, b"HN", t, truth + 0.05 * rng.normal());
        b.ths(1, b"HE", t, truth + 10.0 + 0.05 * rng.normal());
        if k % 10 == 0 {
            b.gga(0, b"GP", t, (0.3 * rng.normal(), 0.3 * rng.normal()), 1.0);
        }
        let s = b.state.sample_at((t * 1e9) as u64 + 1, u64::from(k));
        let err = (s.psi.to_degrees() - (truth - 360.0)).abs();
        assert!(err < 0.3, "t {t}: psi {}°", s.psi.to_degrees());
        assert_ne!(b.state.selected().1, Some(biased));
        assert_eq!(s.flags & state_flags::DEGRADED, 0, "t {t}");
    }
    let refs = b.state.references();
    let h = refs.heading.iter().find(|r| r.input == 1).unwrap();
    assert!(h.rejections >= 1 && h.rejected_samples == 300, "{h:?}");
    assert_eq!(h.selected_samples, 0);

    // A stuck gyro while the ship turns at 6°/min (0.1°/s): the other two's median is
    // published, the stuck one rejected once it is 3° (the limit) behind.
    let mut b = Bridge::new(1, BridgeConfig::default());
    for k in 0..600u32 {
        let t = f64::from(k) * 0.1;
        let truth = 45.0 + 0.1 * t;
        b.ths(0, b"HE", t, truth + 0.05 * rng.normal());
        b.ths(0, b"HN", t, truth + 0.05 * rng.normal());
        b.ths(0, b"HC", t, 45.0);
        b.rot(t, 6.0);
        if k % 10 == 0 {
            b.gga(0, b"GP", t, (0.3 * rng.normal(), 0.3 * rng.normal()), 1.0);
        }
        let s = b.state.sample_at((t * 1e9) as u64 + 1, u64::from(k));
        // With three, the median is the middle of (stuck, a, b): within the two good.
        assert!(
            (s.psi.to_degrees() - truth).abs() < 0.3,
            "t {t}: psi {}° truth {truth}°",
            s.psi.to_degrees()
        );
        if t > 31.0 {
            assert_ne!(b.state.selected().1, Some(key(0, b"HC")), "t {t}");
        }
    }
    let refs = b.state.references();
    let stuck = refs.heading.iter().find(|r| r.talker == "HC").unwrap();
    // 3° behind after 30 s: rejected for the second half of the run.
    assert!(
        stuck.rejections >= 1 && stuck.rejected_samples > 250,
        "{stuck:?}"
    );
}

/// Catches two gyros that disagree beyond `heading.disagree_deg` not being flagged
/// degraded (reason `heading_disagree`), and the one that steps away from its own
/// rate-integrated track kept instead of the one that stayed on it.
#[test]
fn two_gyros_disagreeing_are_flagged_degraded() {
    let mut b = Bridge::new(1, BridgeConfig::default());
    let mut flagged = 0;
    for k in 0..200u32 {
        let t = f64::from(k) * 0.1;
        let step = if t >= 10.0 { 7.0 } else { 0.0 };
        // HN is preferred while they agree (first seen); it then steps 7°.
        b.ths(0, b"HN", t, 120.0 + step + 0.01 * f64::from(k % 3));
        b.ths(0, b"HE", t, 120.0 + 0.01 * f64::from(k % 5));
        b.rot(t, 0.0);
        if k % 10 == 0 {
            b.gga(0, b"GP", t, (0.01 * f64::from(k % 7), 0.0), 1.0);
        }
        let s = b.state.sample_at((t * 1e9) as u64 + 1, u64::from(k));
        let why = b.state.assessment().reasons;
        if t >= 10.0 {
            assert_ne!(why & reason::HEADING_DISAGREE, 0, "t {t}");
            assert_ne!(s.flags & state_flags::DEGRADED, 0, "t {t}");
            assert!((s.psi.to_degrees() - 120.0).abs() < 0.1, "t {t}: {}", s.psi);
            flagged += 1;
        } else {
            assert_eq!(why & reason::HEADING_DISAGREE, 0, "t {t}");
            assert_eq!(s.flags & state_flags::DEGRADED, 0, "t {t}: {why:b}");
        }
    }
    assert_eq!(flagged, 100);
    let refs = b.state.references();
    assert_eq!(refs.heading_switches, 1, "{refs:?}");
    // Disagreeing from the start, neither steps: flagged, the first one kept.
    let mut b = Bridge::new(1, BridgeConfig::default());
    for k in 0..50u32 {
        let t = f64::from(k) * 0.1;
        b.ths(0, b"HE", t, 200.0 + 0.01 * f64::from(k % 3));
        b.ths(0, b"HN", t, 210.0 + 0.01 * f64::from(k % 3));
        if k % 10 == 0 {
            b.gga(0, b"GP", t, (0.01 * f64::from(k % 7), 0.0), 1.0);
        }
        let s = b.state.sample_at((t * 1e9) as u64 + 1, u64::from(k));
        assert_ne!(s.flags & state_flags::DEGRADED, 0);
        assert_eq!(b.state.selected().1, Some(key(0, b"HE")));
    }
}

/// Catches a silent receiver kept selected past its stale limit (the state would go
/// stale although another receiver is fresh), the switch not counted or not flagged on
/// its tick, and the state not VALID throughout.
#[test]
fn a_receiver_going_silent_hands_over_to_the_other() {
    let mut b = Bridge::new(2, BridgeConfig::default());
    let mut switched_at = Vec::new();
    for k in 0..600u32 {
        let t = f64::from(k) * 0.1;
        if k % 10 == 0 {
            let wiggle = 0.01 * f64::from(k % 7);
            if t < 30.0 {
                b.gga(0, b"GP", t, (wiggle, 0.0), 0.6);
            }
            b.gga(1, b"GP", t, (1.0 + wiggle, 0.5), 1.4);
        }
        b.ths(0, b"HE", t, 33.0 + 0.01 * f64::from(k % 3));
        let s = b.state.sample_at((t * 1e9) as u64 + 1, u64::from(k));
        assert_ne!(s.flags & state_flags::VALID, 0, "t {t}");
        assert_eq!(
            b.state.assessment().reasons & reason::POSITION_STALE,
            0,
            "t {t}"
        );
        if b.state.assessment().reasons & reason::POSITION_SWITCHED != 0 {
            switched_at.push(t);
        }
        // The last fix of input 0 is at 29 s: stale 3 s later (the boundary tick may go
        // either way by rounding).
        let selected = b.state.selected().0;
        if t < 31.95 {
            assert_eq!(selected, Some(key(0, b"GP")), "t {t}");
        } else if t > 32.05 {
            assert_eq!(selected, Some(key(1, b"GP")), "t {t}");
        }
    }
    assert_eq!(switched_at.len(), 1, "{switched_at:?}");
    assert!(
        (31.95..=32.15).contains(&switched_at[0]),
        "after the 3 s stale limit: {switched_at:?}"
    );
    let refs = b.state.references();
    assert_eq!(refs.position_switches, 1);
    let second = refs.position.iter().find(|r| r.input == 1).unwrap();
    assert_eq!(second.switches_to, 1, "{second:?}");
}

/// Two healthy receivers 1.0 m north and 0.5 m east apart, 1 Hz; receiver A (HDOP 0.6)
/// is selected until its HDOP worsens to 2.0 at 30 s while it keeps sending, and the
/// selection switches to B (HDOP 1.4). Catches the published position stepping by the
/// receivers' offset at the switch (1.1 m before the bumpless transfer: a jump the
/// observer takes for motion), a blend that never ends (still off B after 5τ), and a
/// blend applied when the old reference was the faulty one (that switch is the
/// correction: `one_of_two_gnss_receivers_drifting_20_m_is_rejected` would then exceed
/// its 5 m).
#[test]
fn a_switch_between_healthy_receivers_is_bumpless() {
    use bridge::select::POSITION_BLEND_S;
    let mut b = Bridge::new(2, BridgeConfig::default());
    let mut last: Option<(f64, f64)> = None;
    let mut largest_step = 0.0f64;
    let mut switched_at = None;
    let end_s = 30.0 + 6.0 * POSITION_BLEND_S;
    let mut k = 0u32;
    loop {
        let t = f64::from(k) * 0.1;
        if t > end_s {
            break;
        }
        if k.is_multiple_of(10) {
            let hdop_a = if t < 30.0 { 0.6 } else { 2.0 };
            b.gga(0, b"GP", t, (0.0, 0.0), hdop_a);
            b.gga(1, b"GP", t, (1.0, 0.5), 1.4);
        }
        b.ths(0, b"HE", t, 33.0);
        let s = b.state.sample_at((t * 1e9) as u64 + 1, u64::from(k));
        if b.state.assessment().reasons & reason::POSITION_SWITCHED != 0 {
            switched_at.get_or_insert(t);
        }
        if let Some((x, y)) = last {
            largest_step = largest_step.max((s.x - x).hypot(s.y - y));
        }
        last = Some((s.x, s.y));
        k += 1;
    }
    let t_switch = switched_at.expect("no switch");
    assert!((30.0..30.2).contains(&t_switch), "switched at {t_switch}");
    assert_eq!(b.state.selected().0, Some(key(1, b"GP")));
    // A 1 Hz fix of a still ship moves nothing; the blend moves at most 1.1 m / τ · 0.1 s.
    assert!(
        largest_step < 0.05,
        "the published position stepped {largest_step} m"
    );
    let (x, y) = last.unwrap_or_default();
    // After 6τ the offset is e^-6 ≈ 0.25 % of 1.1 m: on B's fix.
    assert!(
        (x - 1.0).hypot(y - 0.5) < 0.01,
        "not on the new reference after 6τ: ({x}, {y})"
    );
    eprintln!("bumpless switch at {t_switch} s: largest step {largest_step:.4} m");
}
