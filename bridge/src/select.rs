//! Redundant references: choosing one position and one heading among several GNSS
//! receivers and gyros, and rejecting the one that departs from the others.
//!
//! The state assembly ([`crate::state`]) keeps each reference apart, keyed by
//! [`RefKey`] (the input it came on, its talker ID): two receivers on two serial ports
//! that both speak `GP` are two references, and so are a `GN` receiver and an `HE` gyro
//! on one multiplexer. At most [`MAX_REFERENCES`] of each kind are tracked; sentences
//! of a further one are counted as ignored. At each sample it hands this module the
//! fresh references as fixed-size arrays of candidates, and this module decides, without
//! allocating:
//!
//! **Position** ([`vote_position`]):
//! * with three or more candidates, a reference farther than `position.reject_m` from
//!   the component-wise median (north, east) of all of them is **rejected**;
//! * with two, when they are farther apart than `reject_m`, the one that departs more
//!   from its **own track prediction** ([`OwnTrack`]: its previous positions carried on
//!   by the ground velocity, SOG/COG) is rejected, if it departs by at least
//!   `reject_m / 2` more than the other; otherwise neither can be told the outlier: the
//!   sample is flagged (`position_disagree`, degraded) and the previously selected one
//!   is kept. Its own track, not the published one: a receiver that drifts slowly
//!   while selected carries the published position with it, so it agrees with a
//!   prediction from the published track; its own track prediction, carried on by the
//!   ground speed, does not drift with it;
//! * a reference rejected at the last sample is admitted again only within half the
//!   limit (`reject_m / 2`, `disagree_deg / 2`), so one near the limit does not flicker;
//! * among the references not rejected, the best quality: GGA quality / FAA mode
//!   (RTK fixed > float > DGPS > GPS > estimated), then the lower HDOP. The selected one
//!   is kept unless another has a better rank, or the same rank and an HDOP below
//!   [`HDOP_SWITCH_RATIO`] times its own (so two equal receivers do not alternate).
//!
//! **Heading** ([`vote_heading`]): only references of the best class present vote (true
//! headings THS/HDT over a magnetic HDG corrected to true);
//! * with three or more, the **median** (on the circle: the median of the wrapped
//!   differences to the first of them, added to it) is published; a reference farther
//!   than `heading.disagree_deg` from it is rejected; the selected reference (whose age
//!   and marks go with the sample) is kept while not rejected, else the one nearest the
//!   median;
//! * with two, the preferred one (THS over HDT over HDG, then the first seen; the
//!   selected one is kept while they agree); when they disagree by more than
//!   `disagree_deg` the sample is flagged (`heading_disagree`, degraded) and the one
//!   that agrees with its own rate-integrated track (ROT) is kept if that tells them
//!   apart by at least `disagree_deg / 2`, else the previously selected one;
//! * with one, it.
//!
//! A switch of the selected reference sets `position_switched` / `heading_switched` on
//! that sample (not degraded). A position switch between two healthy references (the
//! old one still fresh and not rejected: a better rank or HDOP) is **bumpless**: the
//! published position keeps its value and the offset between the two references decays
//! with the time constant [`POSITION_BLEND_S`]; a switch away from a rejected or silent
//! reference takes the new one at once (its offset is the error being removed). A heading
//! switch steps by the offset between the two gyros (at most `disagree_deg`).

use std::f64::consts::PI;

/// Time constant (s, the instruments' time) of the blend after a bumpless position
/// switch: the published position moves from the old reference's to the new one's as
/// `1 − e^(−t/τ)` (95 % after 3τ). Slow enough that a metre's offset moves the ship's
/// estimate at ~0.1 m/s, far below what the observer takes for motion.
pub const POSITION_BLEND_S: f64 = 10.0;

/// At most this many position references and this many heading references are tracked.
pub const MAX_REFERENCES: usize = 4;

/// The selected position reference is kept unless another of the same rank has an HDOP
/// below this fraction of its own.
pub const HDOP_SWITCH_RATIO: f64 = 0.8;

/// Time constant (s) of the own-track prediction: how fast a reference's predicted track
/// follows its readings. A drift of `d` m/s settles at a departure of `d·τ`; a jump `J`
/// departs by `J` and decays over τ.
pub const OWN_TRACK_TAU_S: f64 = 60.0;

/// One reference: the input it came on (index of `--nmea-in`) and its talker ID.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RefKey {
    /// Index of the input (0 for the first or only one).
    pub input: u8,
    /// Talker ID, e.g. `GP`.
    pub talker: [u8; 2],
}

/// Counters of one reference.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct RefCounts {
    /// Sentences of this reference applied (positions or headings).
    pub sentences: u64,
    /// Samples in which it was the selected one.
    pub selected: u64,
    /// Samples in which it was rejected.
    pub rejected: u64,
    /// Times it became rejected (after a sample in which it was not).
    pub rejections: u64,
    /// Times the selection switched to it from another reference.
    pub switches_to: u64,
}

impl RefCounts {
    /// Counts one sample's verdict on this reference.
    pub fn count(&mut self, selected: bool, rejected: bool, was_rejected: bool, switched: bool) {
        self.selected += u64::from(selected);
        self.rejected += u64::from(rejected);
        self.rejections += u64::from(rejected && !was_rejected);
        self.switches_to += u64::from(switched);
    }
}

/// A reference's own track: a prediction carried on at a known rate (ground velocity,
/// rate of turn) and pulled towards the readings with time constant [`OWN_TRACK_TAU_S`];
/// [`OwnTrack::update`] returns how far a reading departs from it. One coordinate.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OwnTrack {
    q: f64,
    at_s: f64,
}

impl OwnTrack {
    /// A track starting at `value` at `at_s`.
    pub fn new(value: f64, at_s: f64) -> Self {
        Self { q: value, at_s }
    }

    /// Takes a reading `value` at `at_s` with the quantity's rate (units/s): returns its
    /// departure from the prediction (signed). `wrap`: the quantity is an angle in
    /// degrees (departures taken in (−180, 180]). After a gap longer than `reset_s` the
    /// track restarts at the reading (departure 0).
    pub fn update(&mut self, value: f64, rate: f64, at_s: f64, reset_s: f64, wrap: bool) -> f64 {
        let dt = at_s - self.at_s;
        if !(0.0..=reset_s).contains(&dt) || !value.is_finite() || !rate.is_finite() {
            *self = Self::new(value, at_s);
            return 0.0;
        }
        let predicted = self.q + rate * dt;
        let mut e = value - predicted;
        if wrap {
            e = wrap_180(e);
        }
        self.q = predicted + (dt / OWN_TRACK_TAU_S).min(1.0) * e;
        self.at_s = at_s;
        e
    }
}

/// Wraps an angle (deg) into (−180, 180].
pub fn wrap_180(a: f64) -> f64 {
    let w = a.rem_euclid(360.0);
    if w > 180.0 {
        w - 360.0
    } else {
        w
    }
}

/// Wraps an angle (rad) into (−π, π].
pub fn wrap_pi(a: f64) -> f64 {
    let w = a.rem_euclid(2.0 * PI);
    if w > PI {
        w - 2.0 * PI
    } else {
        w
    }
}

/// The median of the first `n` values of `v` (sorted in place; the mean of the middle
/// two when `n` is even). `n` ≥ 1.
fn median(v: &mut [f64; MAX_REFERENCES], n: usize) -> f64 {
    let s = &mut v[..n];
    s.sort_unstable_by(f64::total_cmp);
    if n % 2 == 1 {
        s[n / 2]
    } else {
        0.5 * (s[n / 2 - 1] + s[n / 2])
    }
}

/// The rejection limit of a candidate: half of it for one rejected at the last sample.
fn limit(was_rejected: bool, limit: f64) -> f64 {
    if was_rejected {
        0.5 * limit
    } else {
        limit
    }
}

/// One fresh position reference at a sample.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PositionCandidate {
    /// North of the datum (m).
    pub x: f64,
    /// East of the datum (m).
    pub y: f64,
    /// Fix quality rank (higher is better).
    pub rank: u8,
    /// HDOP (`INFINITY` when not given).
    pub hdop: f64,
    /// Departure of its latest reading from its own track prediction (m).
    pub departure_m: f64,
    /// It was rejected at the previous sample: it is admitted again only within half
    /// the limit (hysteresis, so a receiver near the limit does not flicker in and out).
    pub was_rejected: bool,
}

/// What [`vote_position`] decided.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct PositionVerdict {
    /// The index of the selected candidate (`None` without candidates).
    pub selected: Option<usize>,
    /// Candidates rejected.
    pub rejected: [bool; MAX_REFERENCES],
    /// Two (or all) references disagree beyond the limit and none could be told the
    /// outlier.
    pub undecided: bool,
}

/// The position rule (module doc). `previous`: the index selected at the last sample.
pub fn vote_position(
    c: &[Option<PositionCandidate>; MAX_REFERENCES],
    previous: Option<usize>,
    reject_m: f64,
) -> PositionVerdict {
    let mut v = PositionVerdict::default();
    let n = c.iter().flatten().count();
    if n >= 3 {
        let (mut xs, mut ys) = ([0.0; MAX_REFERENCES], [0.0; MAX_REFERENCES]);
        for (k, p) in c.iter().flatten().enumerate() {
            xs[k] = p.x;
            ys[k] = p.y;
        }
        let (mx, my) = (median(&mut xs, n), median(&mut ys, n));
        let mut closest = None::<(usize, f64)>;
        for (i, p) in c.iter().enumerate() {
            if let Some(p) = p {
                let d = (p.x - mx).hypot(p.y - my);
                v.rejected[i] = d > limit(p.was_rejected, reject_m);
                if closest.is_none_or(|(_, best)| d < best) {
                    closest = Some((i, d));
                }
            }
        }
        if (0..MAX_REFERENCES).all(|i| c[i].is_none() || v.rejected[i]) {
            // All spread beyond the limit: keep the one nearest the median, flagged.
            v.undecided = true;
            if let Some((i, _)) = closest {
                v.rejected[i] = false;
            }
        }
    } else if n == 2 {
        let mut it = c.iter().enumerate().filter_map(|(i, p)| p.map(|p| (i, p)));
        if let (Some((i, a)), Some((j, b))) = (it.next(), it.next()) {
            let apart = (a.x - b.x).hypot(a.y - b.y);
            if apart <= reject_m && apart > 0.5 * reject_m && a.was_rejected != b.was_rejected {
                // Not yet back within half the limit: the rejected one stays rejected.
                v.rejected[if a.was_rejected { i } else { j }] = true;
            } else if apart > reject_m {
                let margin = 0.5 * reject_m;
                if a.departure_m > b.departure_m + margin {
                    v.rejected[i] = true;
                } else if b.departure_m > a.departure_m + margin {
                    v.rejected[j] = true;
                } else {
                    v.undecided = true;
                    // Keep the previous one: the other is not a candidate this time.
                    match previous {
                        Some(p) if p == i => v.rejected[j] = true,
                        Some(p) if p == j => v.rejected[i] = true,
                        _ => {}
                    }
                }
            }
        }
    }
    let better = |a: &PositionCandidate, b: &PositionCandidate| {
        a.rank > b.rank || (a.rank == b.rank && a.hdop < b.hdop)
    };
    let mut best = None::<usize>;
    for (i, p) in c.iter().enumerate() {
        if let (Some(p), false) = (p, v.rejected[i]) {
            if best.is_none_or(|b| c[b].is_some_and(|q| better(p, &q))) {
                best = Some(i);
            }
        }
    }
    // Hysteresis: keep the previous one unless the best is clearly better.
    v.selected = match (previous, best) {
        (Some(p), Some(b)) if p != b && !v.rejected[p] => match (c[p], c[b]) {
            (Some(pc), Some(bc))
                if bc.rank > pc.rank
                    || (bc.rank == pc.rank && bc.hdop < HDOP_SWITCH_RATIO * pc.hdop) =>
            {
                Some(b)
            }
            (Some(_), _) => Some(p),
            _ => Some(b),
        },
        _ => best,
    };
    v
}

/// One fresh heading reference at a sample.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HeadingCandidate {
    /// Heading true (deg).
    pub deg: f64,
    /// Preference of its source: 0 THS, 1 HDT, 2 HDG (lower is preferred).
    pub source: u8,
    /// Departure of its latest reading from its own rate-integrated track (deg).
    pub departure_deg: f64,
    /// It was rejected at the previous sample: admitted again only within half the
    /// limit.
    pub was_rejected: bool,
}

/// What [`vote_heading`] decided.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct HeadingVerdict {
    /// The heading to publish (deg; the median with three or more).
    pub deg: f64,
    /// The index of the selected candidate (the one nearest the median with three or
    /// more); `None` without candidates.
    pub selected: Option<usize>,
    /// Candidates rejected.
    pub rejected: [bool; MAX_REFERENCES],
    /// Two references disagree beyond the limit.
    pub disagree: bool,
}

/// The heading rule (module doc). `previous`: the index selected at the last sample.
pub fn vote_heading(
    c: &[Option<HeadingCandidate>; MAX_REFERENCES],
    previous: Option<usize>,
    disagree_deg: f64,
) -> HeadingVerdict {
    let mut v = HeadingVerdict::default();
    let n = c.iter().flatten().count();
    let preferred = |i: usize, j: usize| match (c[i], c[j]) {
        (Some(a), Some(b)) if b.source < a.source => j,
        _ => i,
    };
    let present: [Option<usize>; MAX_REFERENCES] = {
        let mut p = [None; MAX_REFERENCES];
        for (k, i) in (0..MAX_REFERENCES).filter(|&i| c[i].is_some()).enumerate() {
            p[k] = Some(i);
        }
        p
    };
    match n {
        0 => {}
        1 => {
            v.selected = present[0];
        }
        2 => {
            let (Some(i), Some(j)) = (present[0], present[1]) else {
                return v;
            };
            let (Some(a), Some(b)) = (c[i], c[j]) else {
                return v;
            };
            let keep_previous = match previous {
                Some(p) if p == i || p == j => Some(p),
                _ => None,
            };
            let apart = wrap_180(a.deg - b.deg).abs();
            if apart <= disagree_deg
                && apart > 0.5 * disagree_deg
                && a.was_rejected != b.was_rejected
            {
                // Not yet back within half the limit: the rejected one stays rejected.
                let (kept, out) = if a.was_rejected { (j, i) } else { (i, j) };
                v.selected = Some(kept);
                v.rejected[out] = true;
            } else if apart <= disagree_deg {
                v.selected = keep_previous.or(Some(preferred(i, j)));
            } else {
                v.disagree = true;
                let margin = 0.5 * disagree_deg;
                let (da, db) = (a.departure_deg.abs(), b.departure_deg.abs());
                let chosen = if da > db + margin {
                    j
                } else if db > da + margin {
                    i
                } else {
                    keep_previous.unwrap_or(preferred(i, j))
                };
                v.selected = Some(chosen);
                v.rejected[if chosen == i { j } else { i }] = true;
            }
        }
        _ => {
            let Some(first) = present[0] else {
                return v;
            };
            let Some(h0) = c[first].map(|h| h.deg) else {
                return v;
            };
            let mut d = [0.0; MAX_REFERENCES];
            for (k, h) in c.iter().flatten().enumerate() {
                d[k] = wrap_180(h.deg - h0);
            }
            let med = median(&mut d, n);
            v.deg = (h0 + med).rem_euclid(360.0);
            let mut closest = None::<(usize, f64)>;
            for (i, h) in c.iter().enumerate() {
                if let Some(h) = h {
                    let off = wrap_180(h.deg - v.deg).abs();
                    v.rejected[i] = off > limit(h.was_rejected, disagree_deg);
                    if closest.is_none_or(|(_, best)| off < best) {
                        closest = Some((i, off));
                    }
                }
            }
            // The selected one (whose age and marks go with the median) is kept while it
            // is not rejected, so the middle of three does not switch with the noise.
            v.selected = match previous {
                Some(p) if c[p].is_some() && !v.rejected[p] => Some(p),
                _ => closest.map(|(i, _)| i),
            };
            if let Some(i) = v.selected {
                v.rejected[i] = false;
            }
            return v;
        }
    }
    if let Some(h) = v.selected.and_then(|i| c[i]) {
        v.deg = h.deg;
    }
    v
}

#[cfg(test)]
mod tests {
    use super::*;

    fn pos(x: f64, y: f64, departure_m: f64) -> Option<PositionCandidate> {
        Some(PositionCandidate {
            x,
            y,
            rank: 2,
            hdop: 1.0,
            departure_m,
            was_rejected: false,
        })
    }

    fn hdg(deg: f64, departure_deg: f64) -> Option<HeadingCandidate> {
        Some(HeadingCandidate {
            deg,
            source: 0,
            departure_deg,
            was_rejected: false,
        })
    }

    /// Catches the median vote not rejecting the outlier of three (or rejecting a good
    /// one), and the outlier being selected.
    #[test]
    fn three_positions_reject_the_one_far_from_the_median() {
        let c = [
            pos(0.0, 0.0, 0.0),
            pos(20.0, 0.0, 0.0),
            pos(0.5, 0.3, 0.0),
            None,
        ];
        let v = vote_position(&c, Some(1), 5.0);
        assert_eq!(v.rejected, [false, true, false, false]);
        assert_eq!(v.selected, Some(0), "{v:?}");
        assert!(!v.undecided);
    }

    /// Catches the two-reference rule rejecting by position alone (it cannot say which
    /// one is off), rejecting the reference that keeps to its own track, or deciding
    /// when the departures do not tell them apart.
    #[test]
    fn two_positions_reject_the_one_off_its_own_track() {
        // The selected one (0) has drifted 6 m; its departure from its own track is 4 m.
        let c = [pos(6.0, 0.0, 4.0), pos(0.0, 0.0, 0.2), None, None];
        let v = vote_position(&c, Some(0), 5.0);
        assert_eq!(
            (v.selected, v.rejected[0], v.undecided),
            (Some(1), true, false)
        );
        // Departures alike: undecided, the previous one kept.
        let c = [pos(6.0, 0.0, 0.5), pos(0.0, 0.0, 0.2), None, None];
        let v = vote_position(&c, Some(0), 5.0);
        assert_eq!((v.selected, v.undecided), (Some(0), true));
        // Within the limit: no rejection.
        let c = [pos(3.0, 0.0, 3.0), pos(0.0, 0.0, 0.2), None, None];
        assert_eq!(vote_position(&c, Some(0), 5.0).rejected, [false; 4]);
    }

    /// Catches a rejected receiver re-admitted as soon as it is back inside the limit
    /// (it would flicker in and out, and be re-selected for its better HDOP): it stays
    /// rejected until within half the limit.
    #[test]
    fn a_rejected_reference_comes_back_only_within_half_the_limit() {
        let mut c = [pos(4.0, 0.0, 3.0), pos(0.0, 0.0, 0.2), None, None];
        if let Some(p) = c[0].as_mut() {
            p.was_rejected = true;
            p.hdop = 0.5;
        }
        let v = vote_position(&c, Some(1), 5.0);
        assert_eq!((v.selected, v.rejected[0]), (Some(1), true));
        if let Some(p) = c[0].as_mut() {
            p.x = 2.0;
        }
        let v = vote_position(&c, Some(1), 5.0);
        assert_eq!((v.selected, v.rejected[0]), (Some(0), false));
        let mut h = [hdg(0.0, 0.0), hdg(2.0, 0.0), hdg(0.1, 0.0), None];
        if let Some(x) = h[1].as_mut() {
            x.was_rejected = true;
        }
        assert!(vote_heading(&h, Some(0), 3.0).rejected[1]);
    }

    /// Catches quality ignored (RTK must win over GPS), HDOP ignored, and no hysteresis
    /// (a slightly lower HDOP must not switch).
    #[test]
    fn best_quality_then_hdop_with_hysteresis() {
        let q = |rank, hdop| {
            Some(PositionCandidate {
                x: 0.0,
                y: 0.0,
                rank,
                hdop,
                departure_m: 0.0,
                was_rejected: false,
            })
        };
        let c = [q(2, 0.8), q(5, 1.5), None, None];
        assert_eq!(vote_position(&c, Some(0), 5.0).selected, Some(1));
        let c = [q(2, 1.0), q(2, 0.9), None, None];
        assert_eq!(vote_position(&c, Some(0), 5.0).selected, Some(0));
        assert_eq!(vote_position(&c, None, 5.0).selected, Some(1));
        let c = [q(2, 1.0), q(2, 0.7), None, None];
        assert_eq!(vote_position(&c, Some(0), 5.0).selected, Some(1));
    }

    /// Catches the median of headings taken on raw degrees (359°, 1°, 3° must give 1°,
    /// not 3°) and the outlier not rejected.
    #[test]
    fn heading_median_is_on_the_circle() {
        let c = [
            hdg(359.0, 0.0),
            hdg(1.0, 0.0),
            hdg(3.0, 0.0),
            hdg(40.0, 0.0),
        ];
        let v = vote_heading(&c, None, 5.0);
        // Four: the mean of the middle two differences (2°, 4° from 359°) → 2°.
        assert!((wrap_180(v.deg - 2.0)).abs() < 1e-9, "{v:?}");
        assert_eq!(v.rejected, [false, false, false, true]);
        let c = [hdg(359.0, 0.0), hdg(1.0, 0.0), hdg(11.0, 0.0), None];
        let v = vote_heading(&c, Some(2), 3.0);
        assert!((v.deg - 1.0).abs() < 1e-9, "{v:?}");
        assert_eq!(
            (v.selected, v.rejected),
            (Some(1), [false, false, true, false])
        );
    }

    /// Catches two disagreeing headings not flagged, and the own-track check not used to
    /// pick the one that kept to its track.
    #[test]
    fn two_headings_disagreeing_are_flagged() {
        let c = [hdg(10.0, 0.1), hdg(20.0, 0.2), None, None];
        let v = vote_heading(&c, Some(1), 3.0);
        assert!(v.disagree);
        assert_eq!(v.selected, Some(1), "undecided: the previous one");
        let c = [hdg(10.0, 0.1), hdg(20.0, 9.0), None, None];
        let v = vote_heading(&c, Some(1), 3.0);
        assert_eq!((v.selected, v.deg), (Some(0), 10.0));
        let c = [hdg(10.0, 0.1), hdg(11.0, 0.2), None, None];
        let v = vote_heading(&c, None, 3.0);
        assert!(!v.disagree);
        assert_eq!(v.selected, Some(0));
    }

    /// Catches an own track that does not carry on at its rate (a steady turn must not
    /// depart), follows a drift instantly, or forgets a jump.
    #[test]
    fn own_track_follows_its_rate_and_reports_departures() {
        let mut t = OwnTrack::new(0.0, 0.0);
        for k in 1..=100 {
            let e = t.update(2.0 * f64::from(k), 2.0, f64::from(k), 3.0, false);
            assert!(e.abs() < 1e-9, "{e}");
        }
        let e = t.update(210.0, 2.0, 101.0, 3.0, false);
        assert!((e - 8.0).abs() < 1e-9, "{e}");
        // Angles: 359° → 1° at rate 2°/s is on track.
        let mut h = OwnTrack::new(359.0, 0.0);
        assert!(h.update(1.0, 2.0, 1.0, 3.0, true).abs() < 1e-9);
        // A gap restarts the track.
        assert_eq!(h.update(90.0, 0.0, 10.0, 3.0, true), 0.0);
    }
}
