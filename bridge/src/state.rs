//! State assembly: the latest value of each quantity with its receive time, and the
//! [`StateSample`] built from them at a tick.
//!
//! Time is injected (monotonic ns from the caller), so the logic is testable without a
//! clock. Choices, all documented in `docs/nmea.md`:
//!
//! * position and heading per **reference** (a receiver or gyro: the input it came on and
//!   its talker ID, [`RefKey`]); at each sample one is chosen by the rule of
//!   [`crate::select`] (best-quality GNSS, outliers rejected; median of three gyros);
//! * position of one reference from its latest fix of GGA/GNS, else of RMC/GLL: while a
//!   GGA/GNS fix is fresh, RMC/GLL positions are not used, so one receiver's GGA and RMC
//!   of the same epoch make one track, not two alternating ones (see
//!   [`StateAssembler::apply`]); in metres about the datum (the first valid fix when
//!   none is given);
//! * heading of one reference from its freshest-preferred source: THS, else HDT, else
//!   HDG corrected to true (deviation + variation from HDG, else the last RMC variation;
//!   without any variation it is magnetic + deviation and flagged). ψ is unwrapped
//!   (continuous across 0°/360°) so the controller never sees a 2π jump;
//! * r from ROT (deg/min → rad/s; positive = bow to starboard, as ROT's sign);
//! * u, v from VBW water speeds; else VBW ground speeds; else VHW (u only, v = 0); else
//!   SOG/COG resolved on the heading. Every fallback is flagged degraded;
//! * rudder from RSA (single or starboard rudder; the mean of both when two are valid),
//!   else the last commanded rudder (reason flagged, not degraded); thrust is always the
//!   last commanded one (there is no thrust feedback sentence in this slice).
//!
//! Flags: `SOURCE_BRIDGE` always; `VALID` unless position or heading is missing or
//! stale; `STALE` when a used value is older than its limit or frozen; `DEGRADED` for
//! any [`reason`] except [`reason::RUDDER_FROM_COMMAND`], the reference switches
//! ([`reason::INFORMATIVE`]) and what the `missing` mask says (no rate, no speed
//! through the water).

use serde::Serialize;
use shared::sample::{quantity, state_flags};
use shared::StateSample;

use crate::clock::SourceClock;
use crate::config::{BridgeConfig, Limits};
use crate::geo::{LatLon, LocalFrame};
use crate::nmea::sentences::{Data, Decoded, FixQuality, HeadingSource, SentenceKind};
use crate::select::{
    vote_heading, vote_position, wrap_pi, HeadingCandidate, OwnTrack, PositionCandidate, RefCounts,
    RefKey, MAX_REFERENCES, POSITION_BLEND_S,
};

/// Why a sample is not perfect: bits of [`Assessment::reasons`].
pub mod reason {
    /// No position received yet.
    pub const POSITION_MISSING: u32 = 1 << 0;
    /// The position is older than its limit.
    pub const POSITION_STALE: u32 = 1 << 1;
    /// The position has not changed for longer than its frozen limit.
    pub const POSITION_FROZEN: u32 = 1 << 2;
    /// The fix is estimated or manual (GGA 6/7, mode E/M).
    pub const POSITION_ESTIMATED: u32 = 1 << 3;
    /// The position is farther from the datum than `datum_far_m`.
    pub const POSITION_FAR_FROM_DATUM: u32 = 1 << 4;
    /// No heading received yet.
    pub const HEADING_MISSING: u32 = 1 << 5;
    /// Every heading source is older than its limit.
    pub const HEADING_STALE: u32 = 1 << 6;
    /// The heading has not changed for longer than its frozen limit.
    pub const HEADING_FROZEN: u32 = 1 << 7;
    /// The heading is estimated/manual (THS E/M) or magnetic without a known variation.
    pub const HEADING_DEGRADED: u32 = 1 << 8;
    /// No rate of turn received (r = 0).
    pub const RATE_MISSING: u32 = 1 << 9;
    /// The rate of turn is older than its limit.
    pub const RATE_STALE: u32 = 1 << 10;
    /// The rate of turn has not changed for longer than its frozen limit.
    pub const RATE_FROZEN: u32 = 1 << 11;
    /// No speed received (u = v = 0).
    pub const SPEED_MISSING: u32 = 1 << 12;
    /// Every speed source is older than its limit.
    pub const SPEED_STALE: u32 = 1 << 13;
    /// The speed has not changed for longer than its frozen limit.
    pub const SPEED_FROZEN: u32 = 1 << 14;
    /// u, v are not VBW speeds through the water (VBW ground, VHW or SOG/COG instead).
    pub const SPEED_FALLBACK: u32 = 1 << 15;
    /// No rudder feedback: the rudder reported is the last commanded one.
    pub const RUDDER_FROM_COMMAND: u32 = 1 << 16;
    /// Rudder feedback was received but is older than its limit (the commanded rudder
    /// is reported instead).
    pub const RUDDER_STALE: u32 = 1 << 17;
    /// Two position references disagree beyond `position.reject_m` and neither can be
    /// told the outlier (the previously selected one is kept).
    pub const POSITION_DISAGREE: u32 = 1 << 18;
    /// Two heading references disagree beyond `heading.disagree_deg`.
    pub const HEADING_DISAGREE: u32 = 1 << 19;
    /// The selected position reference changed at this sample (the position may step by
    /// the offset between the receivers).
    pub const POSITION_SWITCHED: u32 = 1 << 20;
    /// The selected heading reference changed at this sample.
    pub const HEADING_SWITCHED: u32 = 1 << 21;
    /// How many reasons there are (bits 0 .. COUNT).
    pub const COUNT: usize = 22;

    /// Reasons that leave the sample usable (not `DEGRADED`).
    pub const BENIGN: u32 = RUDDER_FROM_COMMAND;
    /// Reasons that only inform: a switch between references that agree (not
    /// `DEGRADED`, but named in the decoder's output).
    pub const INFORMATIVE: u32 = POSITION_SWITCHED | HEADING_SWITCHED;
    /// Reasons that clear `VALID`.
    pub const INVALIDATING: u32 =
        POSITION_MISSING | POSITION_STALE | HEADING_MISSING | HEADING_STALE;
    /// Reasons that set `STALE`.
    pub const STALENESS: u32 = POSITION_STALE
        | POSITION_FROZEN
        | HEADING_STALE
        | HEADING_FROZEN
        | RATE_STALE
        | RATE_FROZEN
        | SPEED_STALE
        | SPEED_FROZEN
        | RUDDER_STALE;

    /// Names of the set bits, for reports and the decoder.
    pub fn names(bits: u32) -> Vec<&'static str> {
        const NAMES: [&str; COUNT] = [
            "position_missing",
            "position_stale",
            "position_frozen",
            "position_estimated",
            "position_far_from_datum",
            "heading_missing",
            "heading_stale",
            "heading_frozen",
            "heading_degraded",
            "rate_missing",
            "rate_stale",
            "rate_frozen",
            "speed_missing",
            "speed_stale",
            "speed_frozen",
            "speed_fallback",
            "rudder_from_command",
            "rudder_stale",
            "position_disagree",
            "heading_disagree",
            "position_switched",
            "heading_switched",
        ];
        (0..NAMES.len())
            .filter(|i| bits & (1 << i) != 0)
            .map(|i| NAMES[i])
            .collect()
    }
}

/// The latest value of a quantity: its time and the time it last changed, in the
/// bridge's clock ([`SourceClock`]: the instruments' own time where they state one).
#[derive(Debug, Clone, Copy, PartialEq)]
struct Track<T> {
    value: T,
    /// A quality mark that came with it (estimated fix, magnetic-only heading…).
    marked: bool,
    at_s: f64,
    changed_s: f64,
    /// The assembler's count of applied sentences when it arrived (held or new).
    n: u64,
}

/// The time of a reading and the count of sentences applied with it.
#[derive(Debug, Clone, Copy)]
struct Stamp {
    at_s: f64,
    n: u64,
}

impl<T: Copy + PartialEq> Track<T> {
    /// The track after `value` arrives, from the previous one (if any).
    fn next(prev: Option<Self>, value: T, marked: bool, at: Stamp) -> Self {
        let changed_s = match prev {
            Some(t) if t.value == value => t.changed_s,
            _ => at.at_s,
        };
        Track {
            value,
            marked,
            at_s: at.at_s,
            changed_s,
            n: at.n,
        }
    }

    fn update(slot: &mut Option<Self>, value: T, marked: bool, at: Stamp) {
        *slot = Some(Self::next(*slot, value, marked, at));
    }

    fn stale(&self, limits: &Limits, now_s: f64) -> bool {
        now_s - self.at_s > limits.stale_s
    }

    fn frozen(&self, limits: &Limits, now_s: f64) -> bool {
        limits.frozen_s.is_some_and(|f| now_s - self.changed_s > f)
    }
}

/// One position reference (a receiver): its latest fix by the one-track-per-epoch rule.
#[derive(Debug, Clone, Copy)]
struct PositionRef {
    key: RefKey,
    fix: Track<(f64, f64)>,
    quality: FixQuality,
    /// When its last GGA/GNS fix was valid (its preferred position sentences).
    preferred_fix_s: Option<f64>,
    /// Its own track, north and east (m), and its latest fix's departure from it.
    track: [OwnTrack; 2],
    departure_m: f64,
    counts: RefCounts,
    rejected: bool,
}

/// One heading reference (a gyro or compass): its latest THS, HDT and HDG.
#[derive(Debug, Clone, Copy)]
struct HeadingRef {
    key: RefKey,
    sources: [Option<Track<f64>>; 3],
    /// Its own rate-integrated track (deg), and its latest reading's departure from it.
    track: Option<OwnTrack>,
    departure_deg: f64,
    counts: RefCounts,
    rejected: bool,
}

impl HeadingRef {
    fn new(key: RefKey) -> Self {
        Self {
            key,
            sources: [None; 3],
            track: None,
            departure_deg: 0.0,
            counts: RefCounts::default(),
            rejected: false,
        }
    }

    /// Its first fresh source in order of preference (THS, HDT, HDG), else its newest;
    /// with the source's index.
    fn current(&self, lim: &Limits, now_s: f64) -> Option<(Track<f64>, u8)> {
        let fresh = (0u8..)
            .zip(self.sources.iter())
            .find_map(|(i, t)| t.filter(|t| !t.stale(lim, now_s)).map(|t| (t, i)));
        fresh.or_else(|| {
            (0u8..)
                .zip(self.sources.iter())
                .filter_map(|(i, t)| t.map(|t| (t, i)))
                .max_by(|a, b| a.0.at_s.total_cmp(&b.0.at_s))
        })
    }
}

/// The index of `key`'s slot in `refs`, or of the first free one; `None` when all are
/// taken by others.
fn slot_of<T>(
    refs: &[Option<T>; MAX_REFERENCES],
    key: RefKey,
    key_of: fn(&T) -> RefKey,
) -> Option<usize> {
    refs.iter()
        .position(|r| r.as_ref().is_some_and(|r| key_of(r) == key))
        .or_else(|| refs.iter().position(Option::is_none))
}

/// What one reference did over the run, for the summary.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct ReferenceReport {
    /// Index of the input it came on.
    pub input: u8,
    /// Talker ID.
    pub talker: String,
    /// Position: its latest fix's quality rank (`rtk_fixed`, `gps`, …); heading: `null`.
    pub quality: Option<&'static str>,
    /// Sentences of it used (positions or headings).
    pub sentences: u64,
    /// Samples (ticks) in which it was the selected reference.
    pub selected_samples: u64,
    /// Samples in which it was rejected (or set aside while two disagreed).
    pub rejected_samples: u64,
    /// Times it became rejected.
    pub rejections: u64,
    /// Times the selection switched to it from another reference.
    pub switches_to: u64,
}

/// Every reference's counts, for the summary (allocates: not for the tick path).
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct References {
    /// Position references (receivers), in the order first seen.
    pub position: Vec<ReferenceReport>,
    /// Heading references (gyros, compasses), in the order first seen.
    pub heading: Vec<ReferenceReport>,
    /// Switches of the selected position reference.
    pub position_switches: u64,
    /// Switches of the selected heading reference.
    pub heading_switches: u64,
    /// Position sentences of references beyond the first [`MAX_REFERENCES`]: ignored.
    pub position_sentences_ignored: u64,
    /// Heading sentences of references beyond the first [`MAX_REFERENCES`]: ignored.
    pub heading_sentences_ignored: u64,
}

fn report(key: RefKey, c: &RefCounts, quality: Option<&'static str>) -> ReferenceReport {
    ReferenceReport {
        input: key.input,
        talker: String::from_utf8_lossy(&key.talker).into_owned(),
        quality,
        sentences: c.sentences,
        selected_samples: c.selected,
        rejected_samples: c.rejected,
        rejections: c.rejections,
        switches_to: c.switches_to,
    }
}

/// Knots → m/s.
pub const KNOT_MPS: f64 = 1852.0 / 3600.0;

/// Why the last sample was as it was.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Assessment {
    /// Bits of [`reason`].
    pub reasons: u32,
    /// The sample's `state_flags`.
    pub flags: u32,
}

/// The latest decoded values, in the units they came in (for the offline decoder).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Latest {
    /// Latitude (deg) of the selected position reference (else the newest).
    pub lat_deg: Option<f64>,
    /// Longitude (deg).
    pub lon_deg: Option<f64>,
    /// North of the datum (m).
    pub x: Option<f64>,
    /// East of the datum (m).
    pub y: Option<f64>,
    /// Heading true (deg) of the selected heading reference (else the first one), from
    /// its preferred source present.
    pub heading_deg: Option<f64>,
    /// Rate of turn (deg/min).
    pub rot_deg_min: Option<f64>,
    /// Speed over ground (kn).
    pub sog_kn: Option<f64>,
    /// Course over ground (deg).
    pub cog_deg: Option<f64>,
}

/// The bridge's state: the latest value of each quantity, turned into a [`StateSample`]
/// on request. No allocation in [`StateAssembler::apply`] or
/// [`StateAssembler::sample_at`].
#[derive(Debug, Clone)]
pub struct StateAssembler {
    cfg: BridgeConfig,
    frame: Option<LocalFrame>,
    clock: SourceClock,
    /// Sentences applied so far, and how many of them the last sample had seen.
    applied: u64,
    sampled: u64,
    /// Position references (receivers) and heading references (gyros), in the order
    /// first seen; the ones selected at the last sample.
    positions: [Option<PositionRef>; MAX_REFERENCES],
    headings: [Option<HeadingRef>; MAX_REFERENCES],
    selected_position: Option<usize>,
    selected_heading: Option<usize>,
    /// The offset (north, east m) still added to the published position after a switch
    /// between two healthy references, and the time it was set ([`POSITION_BLEND_S`]).
    position_blend: Option<(f64, f64, f64)>,
    position_switches: u64,
    heading_switches: u64,
    position_ignored: u64,
    heading_ignored: u64,
    rot: Option<Track<f64>>,
    vbw_water: Option<Track<(f64, f64)>>,
    vbw_ground: Option<Track<(f64, f64)>>,
    vhw: Option<Track<f64>>,
    sog_cog: Option<Track<(f64, f64)>>,
    rudder: Option<Track<f64>>,
    variation_deg: Option<f64>,
    commanded: (f64, f64),
    last_psi: Option<f64>,
    last: Assessment,
}

impl StateAssembler {
    /// An empty state. `datum`: the local frame's origin, or `None` for the first valid
    /// fix. `origin_ns`: the monotonic time that is `t_sim = 0`. The configuration is
    /// validated by the caller ([`BridgeConfig::validate`]).
    pub fn new(cfg: BridgeConfig, datum: Option<LatLon>, origin_ns: u64) -> Self {
        Self {
            cfg,
            frame: datum.map(LocalFrame::new),
            clock: SourceClock::new(origin_ns),
            applied: 0,
            sampled: 0,
            positions: [None; MAX_REFERENCES],
            headings: [None; MAX_REFERENCES],
            selected_position: None,
            selected_heading: None,
            position_blend: None,
            position_switches: 0,
            heading_switches: 0,
            position_ignored: 0,
            heading_ignored: 0,
            rot: None,
            vbw_water: None,
            vbw_ground: None,
            vhw: None,
            sog_cog: None,
            rudder: None,
            variation_deg: None,
            commanded: (0.0, 0.0),
            last_psi: None,
            last: Assessment::default(),
        }
    }

    /// The local frame, once the datum is known.
    pub fn frame(&self) -> Option<&LocalFrame> {
        self.frame.as_ref()
    }

    /// Records the command just sent (rudder rad, thrust X°): reported as the applied
    /// actuator state when there is no feedback.
    pub fn note_command(&mut self, rudder_rad: f64, thrust: f64) {
        self.commanded = (rudder_rad, thrust);
    }

    /// Takes one decoded sentence received at `rx_ns` (monotonic) on the first (or only)
    /// input: [`StateAssembler::apply_from`] input 0.
    pub fn apply(&mut self, d: &Decoded, rx_ns: u64) {
        self.apply_from(0, d, rx_ns);
    }

    /// Takes one decoded sentence received at `rx_ns` (monotonic) on input `input` (the
    /// index of its `--nmea-in`). Positions and headings are kept per reference, the
    /// input and the talker ID ([`RefKey`]); the other quantities are shared.
    ///
    /// One track per epoch (per reference): a receiver usually sends GGA and RMC (or
    /// GLL) of the same epoch, whose positions can differ in their last digits
    /// (different decimals, or rounding). Taking each in turn would make the track
    /// alternate between them, so the position comes from GGA/GNS (which carry quality,
    /// satellites and HDOP) while one has arrived within the position's stale limit;
    /// RMC/GLL positions are used only without a fresh GGA/GNS of that reference.
    /// Whatever the order of the sentences in an epoch, the track then follows one
    /// sentence. RMC's speed, course and variation are taken regardless.
    pub fn apply_from(&mut self, input: u8, d: &Decoded, rx_ns: u64) {
        self.applied += 1;
        let at = Stamp {
            at_s: self.clock.stamp(d, rx_ns),
            n: self.applied,
        };
        let key = RefKey {
            input,
            talker: d.talker,
        };
        match d.data {
            Data::Fix {
                lat_deg,
                lon_deg,
                degraded,
                sog_kn,
                cog_deg,
                variation_deg,
                quality,
            } => {
                self.apply_fix(key, d.kind, (lat_deg, lon_deg), degraded, quality, at);
                if let Some(sog) = sog_kn {
                    // A ship at rest may send no course; a moving one must.
                    if let Some(cog) = cog_deg.or((sog == 0.0).then_some(0.0)) {
                        Track::update(&mut self.sog_cog, (sog, cog), false, at);
                    }
                }
                if variation_deg.is_some() {
                    self.variation_deg = variation_deg;
                }
            }
            Data::Heading {
                true_deg,
                source,
                degraded,
            } => {
                let i = match source {
                    HeadingSource::Ths => 0,
                    HeadingSource::Hdt => 1,
                };
                self.apply_heading(key, i, true_deg, degraded, at);
            }
            Data::MagneticHeading {
                magnetic_deg,
                deviation_deg,
                variation_deg,
            } => {
                if variation_deg.is_some() {
                    self.variation_deg = variation_deg;
                }
                let var = variation_deg.or(self.variation_deg);
                let t = (magnetic_deg + deviation_deg.unwrap_or(0.0) + var.unwrap_or(0.0))
                    .rem_euclid(360.0);
                self.apply_heading(key, 2, t, var.is_none(), at);
            }
            Data::RateOfTurn { deg_per_min } => {
                Track::update(&mut self.rot, deg_per_min, false, at);
            }
            Data::CourseOverGround { sog_kn, cog_deg } => {
                if let Some(sog) = sog_kn {
                    if let Some(cog) = cog_deg.or((sog == 0.0).then_some(0.0)) {
                        Track::update(&mut self.sog_cog, (sog, cog), false, at);
                    }
                }
            }
            Data::WaterSpeed { stw_kn } => Track::update(&mut self.vhw, stw_kn, false, at),
            Data::BodySpeeds {
                water_kn,
                ground_kn,
            } => {
                if let Some(w) = water_kn {
                    Track::update(&mut self.vbw_water, w, false, at);
                }
                if let Some(g) = ground_kn {
                    Track::update(&mut self.vbw_ground, g, false, at);
                }
            }
            Data::Rudder {
                starboard_deg,
                port_deg,
            } => {
                let r = match (starboard_deg, port_deg) {
                    (Some(s), Some(p)) => 0.5 * (s + p),
                    (Some(s), None) => s,
                    (None, Some(p)) => p,
                    (None, None) => return,
                };
                Track::update(&mut self.rudder, r, false, at);
            }
            // Link timing and clocks, not vessel state (the clock took ZDA's time).
            Data::LinkStamp { .. } | Data::Time { .. } => {}
        }
    }

    /// The ground velocity (north, east; m/s) from a fresh SOG/COG, else zero.
    fn ground_velocity(&self, now_s: f64) -> (f64, f64) {
        match self.sog_cog {
            Some(t) if !t.stale(&self.cfg.speed, now_s) => {
                let (sog, cog) = (t.value.0 * KNOT_MPS, t.value.1.to_radians());
                (sog * cog.cos(), sog * cog.sin())
            }
            _ => (0.0, 0.0),
        }
    }

    /// A position fix of reference `key` (one track per epoch, its own track updated).
    fn apply_fix(
        &mut self,
        key: RefKey,
        kind: SentenceKind,
        lat_lon: (f64, f64),
        degraded: bool,
        quality: FixQuality,
        at: Stamp,
    ) {
        let Some(i) = slot_of(&self.positions, key, |r| r.key) else {
            self.position_ignored += 1;
            return;
        };
        let lim = self.cfg.position.limits();
        let preferred = matches!(kind, SentenceKind::Gga | SentenceKind::Gns);
        let preferred_fresh = self.positions[i]
            .and_then(|r| r.preferred_fix_s)
            .is_some_and(|t| at.at_s - t <= lim.stale_s);
        if !preferred && preferred_fresh {
            return;
        }
        let frame = match self.frame {
            Some(f) => f,
            None => match LatLon::new(lat_lon.0, lat_lon.1) {
                Ok(datum) => *self.frame.insert(LocalFrame::new(datum)),
                // Polar fixes cannot be a datum: ignore them.
                Err(_) => return,
            },
        };
        let (x, y) = frame.to_local(lat_lon.0, lat_lon.1);
        let (vn, ve) = self.ground_velocity(at.at_s);
        if let Some(r) = &mut self.positions[i] {
            let ex = r.track[0].update(x, vn, at.at_s, lim.stale_s, false);
            let ey = r.track[1].update(y, ve, at.at_s, lim.stale_s, false);
            r.departure_m = ex.hypot(ey);
            r.fix = Track::next(Some(r.fix), lat_lon, degraded, at);
        } else {
            self.positions[i] = Some(PositionRef {
                key,
                fix: Track::next(None, lat_lon, degraded, at),
                quality,
                preferred_fix_s: None,
                track: [OwnTrack::new(x, at.at_s), OwnTrack::new(y, at.at_s)],
                departure_m: 0.0,
                counts: RefCounts::default(),
                rejected: false,
            });
        }
        let Some(r) = &mut self.positions[i] else {
            return;
        };
        r.quality = quality;
        r.counts.sentences += 1;
        if preferred {
            r.preferred_fix_s = Some(at.at_s);
        }
    }

    /// A heading of reference `key` from source `source` (0 THS, 1 HDT, 2 HDG).
    fn apply_heading(&mut self, key: RefKey, source: u8, deg: f64, marked: bool, at: Stamp) {
        let Some(i) = slot_of(&self.headings, key, |r| r.key) else {
            self.heading_ignored += 1;
            return;
        };
        let lim = self.cfg.heading.limits();
        let rate = match self.rot {
            Some(t) if !t.stale(&self.cfg.rate_of_turn, at.at_s) => t.value / 60.0,
            _ => 0.0,
        };
        let r = self.headings[i].get_or_insert_with(|| HeadingRef::new(key));
        Track::update(&mut r.sources[usize::from(source)], deg, marked, at);
        r.counts.sentences += 1;
        // Its own track follows the reading it would publish (THS while fresh, …).
        if r.current(&lim, at.at_s).is_some_and(|(_, s)| s == source) {
            match r
                .track
                .as_mut()
                .map(|t| t.update(deg, rate, at.at_s, lim.stale_s, true))
            {
                Some(departure) => r.departure_deg = departure,
                None => r.track = Some(OwnTrack::new(deg, at.at_s)),
            }
        }
    }

    /// The references selected at the last sample: (position, heading).
    pub fn selected(&self) -> (Option<RefKey>, Option<RefKey>) {
        (
            self.selected_position
                .and_then(|i| self.positions[i].map(|r| r.key)),
            self.selected_heading
                .and_then(|i| self.headings[i].map(|r| r.key)),
        )
    }

    /// Every reference's counts (allocates: for the summary at the end).
    pub fn references(&self) -> References {
        References {
            position: self
                .positions
                .iter()
                .flatten()
                .map(|r| report(r.key, &r.counts, Some(r.quality.rank.as_str())))
                .collect(),
            heading: self
                .headings
                .iter()
                .flatten()
                .map(|r| report(r.key, &r.counts, None))
                .collect(),
            position_switches: self.position_switches,
            heading_switches: self.heading_switches,
            position_sentences_ignored: self.position_ignored,
            heading_sentences_ignored: self.heading_ignored,
        }
    }

    /// The position reference published (the selected one, else the newest).
    fn position_ref(&self) -> Option<&PositionRef> {
        self.selected_position
            .and_then(|i| self.positions[i].as_ref())
            .or_else(|| {
                self.positions
                    .iter()
                    .flatten()
                    .max_by(|a, b| a.fix.at_s.total_cmp(&b.fix.at_s))
            })
    }

    /// The latest values in their own units, whatever their age.
    pub fn latest(&self) -> Latest {
        let position = self.position_ref().map(|r| r.fix);
        let (lat, lon) = match position {
            Some(p) => (Some(p.value.0), Some(p.value.1)),
            None => (None, None),
        };
        let xy = match (position, self.frame) {
            (Some(p), Some(f)) => Some(f.to_local(p.value.0, p.value.1)),
            _ => None,
        };
        let heading = self
            .selected_heading
            .and_then(|i| self.headings[i].as_ref())
            .or(self.headings.iter().flatten().next())
            .and_then(|r| r.sources.iter().flatten().next().map(|t| t.value));
        Latest {
            lat_deg: lat,
            lon_deg: lon,
            x: xy.map(|v| v.0),
            y: xy.map(|v| v.1),
            heading_deg: heading,
            rot_deg_min: self.rot.map(|t| t.value),
            sog_kn: self.sog_cog.map(|t| t.value.0),
            cog_deg: self.sog_cog.map(|t| t.value.1),
        }
    }

    /// Why the last [`StateAssembler::sample_at`] was as it was.
    pub fn assessment(&self) -> Assessment {
        self.last
    }

    /// The state at `now_ns` for tick `seq`. `t_pub_ns` is set to `now_ns`; the tick
    /// loop fills in its own timing fields (`wake_late_ns`, `consecutive_misses`, the
    /// in-time flag) afterwards.
    pub fn sample_at(&mut self, now_ns: u64, seq: u64) -> StateSample {
        let cfg = self.cfg;
        let mut reasons = 0u32;
        // Ages, staleness and frozen checks in the bridge's clock (the instruments' time).
        let now_s = self.clock.at(now_ns);

        // Position: the reference chosen by the rule of `crate::select`.
        let position = self.select_position(now_s, &mut reasons);
        let (x, y) = match (position, self.frame) {
            (Some(p), Some(f)) => {
                let plim = cfg.position.limits();
                let (x, y) = f.to_local(p.value.0, p.value.1);
                let (x, y) = self.blended(x, y, now_s);
                if p.stale(&plim, now_s) {
                    reasons |= reason::POSITION_STALE;
                }
                if p.frozen(&plim, now_s) {
                    reasons |= reason::POSITION_FROZEN;
                }
                if p.marked {
                    reasons |= reason::POSITION_ESTIMATED;
                }
                if x.hypot(y) > cfg.datum_far_m {
                    reasons |= reason::POSITION_FAR_FROM_DATUM;
                }
                (x, y)
            }
            _ => {
                reasons |= reason::POSITION_MISSING;
                (0.0, 0.0)
            }
        };

        // Heading: the reference (or the median of three or more) chosen by the rule of
        // `crate::select`; within a reference the first fresh source, else the newest.
        let hlim = cfg.heading.limits();
        let selected = self.select_heading(now_s, &mut reasons);
        let heading = selected.map(|(t, _)| t);
        let psi = match selected {
            Some((h, deg)) => {
                if h.stale(&hlim, now_s) {
                    reasons |= reason::HEADING_STALE;
                }
                if h.frozen(&hlim, now_s) {
                    reasons |= reason::HEADING_FROZEN;
                }
                if h.marked {
                    reasons |= reason::HEADING_DEGRADED;
                }
                let raw = deg.to_radians();
                // Continuous from the first heading on, and that one in (−π, π] like
                // the plant's ψ: a first 359.9° is −0.1°, not 2π − 0.1° (which the
                // controller's range check, |ψ| ≤ 2π, refused once noise pushed it over).
                let psi = match self.last_psi {
                    Some(last) => last + wrap_pi(raw - last),
                    None => wrap_pi(raw),
                };
                self.last_psi = Some(psi);
                psi
            }
            None => {
                reasons |= reason::HEADING_MISSING;
                0.0
            }
        };

        // Rate of turn.
        let r = match self.rot {
            Some(t) => {
                if t.stale(&cfg.rate_of_turn, now_s) {
                    reasons |= reason::RATE_STALE;
                }
                if t.frozen(&cfg.rate_of_turn, now_s) {
                    reasons |= reason::RATE_FROZEN;
                }
                t.value.to_radians() / 60.0
            }
            None => {
                reasons |= reason::RATE_MISSING;
                0.0
            }
        };

        // Speeds, in order of preference.
        let (u, v, speed_at) = self.speeds(psi, now_s, &mut reasons);

        // Actuators.
        let rudder = match self.rudder {
            Some(t) if !t.stale(&cfg.rudder, now_s) => t.value.to_radians(),
            Some(_) => {
                reasons |= reason::RUDDER_STALE | reason::RUDDER_FROM_COMMAND;
                self.commanded.0
            }
            None => {
                reasons |= reason::RUDDER_FROM_COMMAND;
                self.commanded.0
            }
        };

        let mut flags = state_flags::SOURCE_BRIDGE;
        if reasons & reason::INVALIDATING == 0 {
            flags |= state_flags::VALID;
        }
        if reasons & reason::STALENESS != 0 {
            flags |= state_flags::STALE;
        }
        // Missing rate or speed (or a speed over ground standing in for one through the
        // water) is said per quantity (`missing`), not by DEGRADED: the controller's
        // observer estimates them. DEGRADED is for inputs suspect beyond that.
        let in_masks = reason::RATE_MISSING | reason::SPEED_MISSING | reason::SPEED_FALLBACK;
        if reasons & !(reason::BENIGN | reason::INFORMATIVE | in_masks) != 0 {
            flags |= state_flags::DEGRADED;
        }
        self.last = Assessment { reasons, flags };

        // The per-quantity contract: what has no reading (a fallback speed over ground
        // is not a speed through the water), and the age of each latest reading by the
        // bridge's receive time.
        let mut missing = 0;
        for (why, bits) in [
            (reason::POSITION_MISSING, quantity::POSITION),
            (reason::HEADING_MISSING, quantity::HEADING),
            (reason::RATE_MISSING, quantity::YAW_RATE),
            (
                reason::SPEED_MISSING | reason::SPEED_FALLBACK,
                quantity::SURGE | quantity::SWAY,
            ),
        ] {
            if reasons & why != 0 {
                missing |= bits;
            }
        }
        let age = |at_s: Option<f64>| at_s.map_or(0.0, |a| (now_s - a).max(0.0) as f32);
        // Held: the latest reading came before the last sample (nothing new since).
        let sampled = self.sampled;
        let mut held = 0;
        for (n, bits) in [
            (position.map(|p| p.n), quantity::POSITION),
            (heading.map(|h| h.n), quantity::HEADING),
            (self.rot.map(|t| t.n), quantity::YAW_RATE),
            (speed_at.map(|s| s.n), quantity::SURGE | quantity::SWAY),
        ] {
            if n.is_some_and(|n| n <= sampled) {
                held |= bits;
            }
        }
        held &= !missing;
        self.sampled = self.applied;
        let (u, v) = if missing & quantity::SURGE != 0 {
            (0.0, 0.0)
        } else {
            (u, v)
        };

        StateSample {
            seq,
            t_sim: self.clock.t_sim(now_ns),
            t_pub_ns: now_ns,
            x,
            y,
            psi,
            u,
            v,
            r,
            rudder,
            thrust: self.commanded.1,
            wake_late_ns: 0,
            consecutive_misses: 0,
            flags,
            missing,
            held,
            age_position_s: age(position.map(|p| p.at_s)),
            age_heading_s: age(heading.map(|h| h.at_s)),
            age_yaw_rate_s: age(self.rot.map(|t| t.at_s)),
            age_speed_s: age(speed_at.map(|s| s.at_s)),
            time_source: self.clock.kind(),
            ..StateSample::default()
        }
    }

    /// The blending offset still in force at `now_s` (0 once decayed below 1 mm).
    fn blend_offset(&self, now_s: f64) -> (f64, f64) {
        match self.position_blend {
            Some((dx, dy, t0)) => {
                let w = (-(now_s - t0).max(0.0) / POSITION_BLEND_S).exp();
                (dx * w, dy * w)
            }
            None => (0.0, 0.0),
        }
    }

    /// The published position for the selected reference's (`x`, `y`): with the
    /// blending offset of the last switch added while it lasts.
    fn blended(&mut self, x: f64, y: f64, now_s: f64) -> (f64, f64) {
        let (dx, dy) = self.blend_offset(now_s);
        if dx.hypot(dy) < 1e-3 {
            self.position_blend = None;
        }
        (x + dx, y + dy)
    }

    /// Chooses the position reference for this sample ([`vote_position`]), counts the
    /// verdict per reference and returns the chosen one's fix. Candidates: the fresh
    /// references that are not frozen (the frozen ones too when no other is fresh);
    /// without a fresh one, the newest (stale) is published.
    fn select_position(&mut self, now_s: f64, reasons: &mut u32) -> Option<Track<(f64, f64)>> {
        let cfg = self.cfg;
        let lim = cfg.position.limits();
        let frame = self.frame?;
        let fresh = |r: &PositionRef| !r.fix.stale(&lim, now_s);
        let live = |r: &PositionRef| fresh(r) && !r.fix.frozen(&lim, now_s);
        let any_live = self.positions.iter().flatten().any(live);
        let mut cand = [None; MAX_REFERENCES];
        for (c, r) in cand.iter_mut().zip(&self.positions) {
            if let Some(r) = r.filter(|r| if any_live { live(r) } else { fresh(r) }) {
                let (x, y) = frame.to_local(r.fix.value.0, r.fix.value.1);
                *c = Some(PositionCandidate {
                    x,
                    y,
                    rank: r.quality.rank as u8,
                    hdop: r.quality.hdop.unwrap_or(f64::INFINITY),
                    departure_m: r.departure_m,
                    was_rejected: r.rejected,
                });
            }
        }
        let previous = self.selected_position;
        let verdict = vote_position(&cand, previous, cfg.position.reject_m);
        if verdict.undecided {
            *reasons |= reason::POSITION_DISAGREE;
        }
        let chosen = verdict.selected.or_else(|| {
            (0..MAX_REFERENCES)
                .filter_map(|i| self.positions[i].map(|r| (i, r.fix.at_s)))
                .max_by(|a, b| a.1.total_cmp(&b.1))
                .map(|(i, _)| i)
        });
        let switched = previous.is_some() && chosen.is_some() && chosen != previous;
        if switched {
            *reasons |= reason::POSITION_SWITCHED;
            self.position_switches += 1;
            // Bumpless: from one healthy reference to another, the published position
            // keeps its value and moves to the new reference over POSITION_BLEND_S; from
            // a rejected (or silent) one it takes the new reference at once.
            let from = previous.and_then(|i| cand[i].filter(|_| !verdict.rejected[i]));
            let to = chosen.and_then(|i| cand[i]);
            self.position_blend = match (from, to) {
                (Some(a), Some(b)) => {
                    let (dx, dy) = self.blend_offset(now_s);
                    Some((a.x + dx - b.x, a.y + dy - b.y, now_s))
                }
                _ => None,
            };
        }
        for (i, r) in self.positions.iter_mut().enumerate() {
            if let Some(r) = r {
                let rejected = verdict.rejected[i];
                let sel = chosen == Some(i);
                r.counts.count(sel, rejected, r.rejected, sel && switched);
                r.rejected = rejected;
            }
        }
        self.selected_position = chosen;
        chosen.and_then(|i| self.positions[i].map(|r| r.fix))
    }

    /// Chooses the heading for this sample ([`vote_heading`]), counts the verdict per
    /// reference and returns the chosen reference's reading with the heading to publish
    /// (deg; the median with three or more). Only the best class present votes: true
    /// headings (THS, HDT) over magnetic ones (HDG); fresh, not frozen (frozen too when
    /// no other is fresh); without a fresh one, the newest (stale) is published.
    fn select_heading(&mut self, now_s: f64, reasons: &mut u32) -> Option<(Track<f64>, f64)> {
        let cfg = self.cfg;
        let lim = cfg.heading.limits();
        let mut current = [None; MAX_REFERENCES];
        for (c, r) in current.iter_mut().zip(&self.headings) {
            *c = r.and_then(|r| r.current(&lim, now_s));
        }
        let fresh = |c: &(Track<f64>, u8)| !c.0.stale(&lim, now_s);
        let any_true = current.iter().flatten().any(|c| fresh(c) && c.1 < 2);
        let in_class = |c: &(Track<f64>, u8)| fresh(c) && (c.1 < 2) == any_true;
        let live = |c: &(Track<f64>, u8)| in_class(c) && !c.0.frozen(&lim, now_s);
        let any_live = current.iter().flatten().any(live);
        let mut cand = [None; MAX_REFERENCES];
        for i in 0..MAX_REFERENCES {
            if let (Some(c), Some(r)) = (current[i], self.headings[i]) {
                if (any_live && live(&c)) || (!any_live && in_class(&c)) {
                    cand[i] = Some(HeadingCandidate {
                        deg: c.0.value,
                        source: c.1,
                        departure_deg: r.departure_deg,
                        was_rejected: r.rejected,
                    });
                }
            }
        }
        let previous = self.selected_heading;
        let verdict = vote_heading(&cand, previous, cfg.heading.disagree_deg);
        if verdict.disagree {
            *reasons |= reason::HEADING_DISAGREE;
        }
        let (chosen, deg) = match verdict.selected {
            Some(i) => (Some(i), verdict.deg),
            None => {
                let newest = (0..MAX_REFERENCES)
                    .filter_map(|i| current[i].map(|c| (i, c.0)))
                    .max_by(|a, b| a.1.at_s.total_cmp(&b.1.at_s));
                (newest.map(|n| n.0), newest.map_or(0.0, |n| n.1.value))
            }
        };
        let switched = previous.is_some() && chosen.is_some() && chosen != previous;
        if switched {
            *reasons |= reason::HEADING_SWITCHED;
            self.heading_switches += 1;
        }
        for (i, r) in self.headings.iter_mut().enumerate() {
            if let Some(r) = r {
                let rejected = verdict.rejected[i];
                let sel = chosen == Some(i);
                r.counts.count(sel, rejected, r.rejected, sel && switched);
                r.rejected = rejected;
            }
        }
        self.selected_heading = chosen;
        chosen.and_then(|i| current[i].map(|c| (c.0, deg)))
    }

    /// u, v (m/s) from the preferred fresh speed source, and that source's reading;
    /// reasons updated.
    fn speeds(&self, psi: f64, now_s: f64, reasons: &mut u32) -> (f64, f64, Option<Stamp>) {
        let lim = &self.cfg.speed;
        let cand = |t: &Track<(f64, f64)>, uv_kn: (f64, f64)| SpeedCandidate {
            at: Stamp {
                at_s: t.at_s,
                n: t.n,
            },
            stale: t.stale(lim, now_s),
            frozen: t.frozen(lim, now_s),
            uv_kn,
        };
        let over_ground = |sog: f64, cog_deg: f64| {
            let rel = cog_deg.to_radians() - psi;
            (sog * rel.cos(), sog * rel.sin())
        };
        // In order of preference: VBW water, VBW ground, VHW, SOG/COG.
        let candidates = [
            self.vbw_water.map(|t| cand(&t, t.value)),
            self.vbw_ground.map(|t| cand(&t, t.value)),
            self.vhw.map(|t| {
                let as_pair = Track {
                    value: (t.value, 0.0),
                    marked: t.marked,
                    at_s: t.at_s,
                    changed_s: t.changed_s,
                    n: t.n,
                };
                cand(&as_pair, (t.value, 0.0))
            }),
            self.sog_cog
                .map(|t| cand(&t, over_ground(t.value.0, t.value.1))),
        ];
        let fresh = candidates
            .iter()
            .enumerate()
            .find_map(|(i, c)| c.filter(|c| !c.stale).map(|c| (i, c)));
        let chosen = fresh.or_else(|| {
            candidates
                .iter()
                .enumerate()
                .filter_map(|(i, c)| c.map(|c| (i, c)))
                .max_by(|(_, a), (_, b)| a.at.at_s.total_cmp(&b.at.at_s))
        });
        match chosen {
            Some((i, c)) => {
                if c.stale {
                    *reasons |= reason::SPEED_STALE;
                }
                if c.frozen {
                    *reasons |= reason::SPEED_FROZEN;
                }
                if i != 0 {
                    *reasons |= reason::SPEED_FALLBACK;
                }
                (c.uv_kn.0 * KNOT_MPS, c.uv_kn.1 * KNOT_MPS, Some(c.at))
            }
            None => {
                *reasons |= reason::SPEED_MISSING;
                (0.0, 0.0, None)
            }
        }
    }
}

/// One speed source's state at a sample.
#[derive(Debug, Clone, Copy)]
struct SpeedCandidate {
    at: Stamp,
    stale: bool,
    frozen: bool,
    /// (ahead, starboard) in knots.
    uv_kn: (f64, f64),
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::PI;

    const S: u64 = 1_000_000_000;

    fn dec(kind: SentenceKind, data: Data) -> Decoded {
        Decoded {
            talker: *b"GP",
            kind,
            utc_s: None,
            data,
            tag: None,
        }
    }
    fn fix(lat: f64, lon: f64) -> Decoded {
        dec(
            SentenceKind::Gga,
            Data::Fix {
                lat_deg: lat,
                lon_deg: lon,
                degraded: false,
                sog_kn: None,
                cog_deg: None,
                variation_deg: None,
                quality: FixQuality::default(),
            },
        )
    }
    fn heading(deg: f64, source: HeadingSource) -> Decoded {
        dec(
            SentenceKind::Ths,
            Data::Heading {
                true_deg: deg,
                source,
                degraded: false,
            },
        )
    }
    fn rot(d: f64) -> Decoded {
        dec(SentenceKind::Rot, Data::RateOfTurn { deg_per_min: d })
    }
    fn vbw(l: f64, t: f64) -> Decoded {
        dec(
            SentenceKind::Vbw,
            Data::BodySpeeds {
                water_kn: Some((l, t)),
                ground_kn: None,
            },
        )
    }
    fn full(a: &mut StateAssembler, at: u64) {
        a.apply(&fix(60.0, 5.0), at);
        a.apply(&heading(90.0, HeadingSource::Ths), at);
        a.apply(&rot(-6.0), at);
        a.apply(&vbw(2.0, -0.5), at);
    }

    /// Catches wrong units or signs: ROT −6 °/min = bow to port → r < 0, VBW knots →
    /// m/s, heading degrees → rad; and flags not exactly SOURCE_BRIDGE | VALID when
    /// everything is fresh (rudder feedback aside).
    #[test]
    fn fresh_inputs_give_a_valid_sample_in_si_units() {
        let mut a = StateAssembler::new(BridgeConfig::default(), None, 0);
        full(&mut a, S);
        a.apply(
            &dec(
                SentenceKind::Rsa,
                Data::Rudder {
                    starboard_deg: Some(-10.0),
                    port_deg: None,
                },
            ),
            S,
        );
        let s = a.sample_at(S + S / 2, 7);
        assert_eq!(s.flags, state_flags::SOURCE_BRIDGE | state_flags::VALID);
        assert_eq!((s.seq, s.t_sim), (7, 1.5));
        assert_eq!((s.x, s.y), (0.0, 0.0), "first fix is the datum");
        assert!((s.psi - PI / 2.0).abs() < 1e-12);
        assert!((s.r - (-6.0f64).to_radians() / 60.0).abs() < 1e-15 && s.r < 0.0);
        assert!((s.u - 2.0 * KNOT_MPS).abs() < 1e-12 && (s.v + 0.5 * KNOT_MPS).abs() < 1e-12);
        assert!((s.rudder + 10f64.to_radians()).abs() < 1e-12);
        // A fix 0.001° north moves x, not y.
        a.apply(&fix(60.001, 5.0), 2 * S);
        let s = a.sample_at(2 * S, 8);
        assert!(
            (s.x - 111.4).abs() < 0.5 && s.y.abs() < 1e-9,
            "{} {}",
            s.x,
            s.y
        );
    }

    /// Catches the heading preference being ignored (HDT winning over a fresh THS) and
    /// a stale preferred source not falling back.
    #[test]
    fn heading_prefers_ths_then_hdt_while_fresh() {
        let mut a = StateAssembler::new(BridgeConfig::default(), None, 0);
        full(&mut a, S);
        a.apply(&heading(80.0, HeadingSource::Hdt), S);
        assert!((a.sample_at(S, 0).psi.to_degrees() - 90.0).abs() < 1e-9);
        // THS goes quiet; HDT keeps coming.
        a.apply(&heading(80.0, HeadingSource::Hdt), 3 * S);
        a.apply(&fix(60.0, 5.0), 3 * S);
        let s = a.sample_at(3 * S, 1);
        assert!((s.psi.to_degrees() - 80.0).abs() < 1e-9);
        assert_eq!(a.assessment().reasons & reason::HEADING_STALE, 0);
    }

    /// Catches missing/stale position or heading left VALID, and staleness not flagged.
    #[test]
    fn missing_or_stale_position_or_heading_clears_valid() {
        let mut a = StateAssembler::new(BridgeConfig::default(), None, 0);
        let s = a.sample_at(S, 0);
        assert_eq!(s.flags & state_flags::VALID, 0);
        let r = a.assessment().reasons;
        assert_ne!(r & reason::POSITION_MISSING, 0);
        assert_ne!(r & reason::HEADING_MISSING, 0);
        full(&mut a, S);
        // 3.5 s later: position (3 s) and heading (1 s) stale.
        let s = a.sample_at(S + 3_500_000_000, 1);
        assert_eq!(s.flags & state_flags::VALID, 0);
        assert_ne!(s.flags & state_flags::STALE, 0);
        assert_ne!(s.flags & state_flags::DEGRADED, 0);
        let r = a.assessment().reasons;
        assert_ne!(r & reason::POSITION_STALE, 0);
        assert_ne!(r & reason::HEADING_STALE, 0);
        assert_ne!(r & reason::RATE_STALE, 0);
        assert_ne!(r & reason::SPEED_STALE, 0);
    }

    /// Catches a stuck sensor (same value, still arriving) going unnoticed, and a
    /// changing value being called frozen.
    #[test]
    fn frozen_heading_is_flagged_stale_but_changing_one_is_not() {
        let mut a = StateAssembler::new(BridgeConfig::default(), None, 0);
        for k in 0..=62 {
            let t = k * S;
            a.apply(&fix(60.0, 5.0 + k as f64 * 1e-6), t);
            a.apply(&heading(45.0, HeadingSource::Ths), t);
            a.apply(&rot(0.0), t);
            a.apply(&vbw(0.0, 0.0), t);
        }
        let s = a.sample_at(62 * S, 0);
        let r = a.assessment().reasons;
        assert_ne!(r & reason::HEADING_FROZEN, 0);
        assert_eq!(r & reason::POSITION_FROZEN, 0);
        assert_eq!(r & (reason::RATE_FROZEN | reason::SPEED_FROZEN), 0);
        assert_ne!(s.flags & state_flags::STALE, 0);
        assert_ne!(s.flags & state_flags::VALID, 0, "frozen ≠ missing");
    }

    /// Catches SOG/COG resolved on the wrong axis (course 90° with heading 0° is pure
    /// sway to starboard), the fallback not being flagged, and a speed over ground
    /// passed off as one through the water in the state.
    #[test]
    fn sog_cog_fallback_is_resolved_on_heading_and_flagged() {
        let mut a = StateAssembler::new(BridgeConfig::default(), None, 0);
        a.apply(&fix(60.0, 5.0), S);
        a.apply(&heading(0.0, HeadingSource::Hdt), S);
        a.apply(&rot(0.0), S);
        a.apply(
            &dec(
                SentenceKind::Vtg,
                Data::CourseOverGround {
                    sog_kn: Some(1.0),
                    cog_deg: Some(90.0),
                },
            ),
            S,
        );
        let mut why = 0;
        let (u, v, _) = a.speeds(0.0, 1.0, &mut why);
        assert!(u.abs() < 1e-12 && (v - KNOT_MPS).abs() < 1e-12, "{u} {v}");
        assert_ne!(why & reason::SPEED_FALLBACK, 0);
        // In the state, a speed over ground is not a speed through the water: surge and
        // sway are missing (fields 0) for the controller's observer to estimate, which
        // is said by the mask, not by DEGRADED.
        let s = a.sample_at(S, 0);
        assert_ne!(a.assessment().reasons & reason::SPEED_FALLBACK, 0);
        assert_eq!(
            s.missing & (quantity::SURGE | quantity::SWAY),
            quantity::SURGE | quantity::SWAY
        );
        assert_eq!((s.u, s.v), (0.0, 0.0));
        assert_eq!(s.flags & state_flags::DEGRADED, 0);
        assert_ne!(s.flags & state_flags::VALID, 0);
    }

    /// Catches HDG used as true without variation (must be flagged), a variation from
    /// RMC not being applied, and deviation/variation added with the wrong sign.
    #[test]
    fn hdg_is_corrected_with_known_variation() {
        let hdg = |m, dev, var| {
            dec(
                SentenceKind::Hdg,
                Data::MagneticHeading {
                    magnetic_deg: m,
                    deviation_deg: dev,
                    variation_deg: var,
                },
            )
        };
        let mut a = StateAssembler::new(BridgeConfig::default(), None, 0);
        full(&mut a, S);
        if let Some(r) = a.headings[0].as_mut() {
            r.sources[0] = None;
        }
        a.apply(&hdg(100.0, Some(1.0), None), S);
        a.sample_at(S, 0);
        assert_ne!(a.assessment().reasons & reason::HEADING_DEGRADED, 0);
        // RMC brings variation 10.2° W.
        a.apply(
            &dec(
                SentenceKind::Rmc,
                Data::Fix {
                    lat_deg: 60.0,
                    lon_deg: 5.0,
                    degraded: false,
                    sog_kn: None,
                    cog_deg: None,
                    variation_deg: Some(-10.2),
                    quality: FixQuality::default(),
                },
            ),
            S,
        );
        a.apply(&hdg(100.0, Some(1.0), None), S);
        let s = a.sample_at(S, 1);
        assert!(
            (s.psi.to_degrees() - 90.8).abs() < 1e-9,
            "{}",
            s.psi.to_degrees()
        );
        assert_eq!(a.assessment().reasons & reason::HEADING_DEGRADED, 0);
    }

    /// Catches a first heading just west of north published as ~2π (the plant's ψ and
    /// the target are ~0; a noisy heading then drifted past 2π and the controller
    /// rejected every state of a `bench run --bridge` on noisy instruments as out of
    /// range): 359.9° first is −0.1°, and stays continuous from there.
    #[test]
    fn first_heading_is_near_zero_not_two_pi() {
        let mut a = StateAssembler::new(BridgeConfig::default(), None, 0);
        full(&mut a, S);
        a.apply(&heading(359.9, HeadingSource::Ths), S);
        let p1 = a.sample_at(S, 0).psi;
        assert!((p1 + 0.1f64.to_radians()).abs() < 1e-12, "{p1}");
        a.apply(&heading(0.1, HeadingSource::Ths), S);
        let p2 = a.sample_at(S, 1).psi;
        assert!((p2 - 0.1f64.to_radians()).abs() < 1e-12, "{p2}");
    }

    /// Catches a 2π jump in ψ when the heading crosses north.
    #[test]
    fn psi_is_continuous_across_north() {
        let mut a = StateAssembler::new(BridgeConfig::default(), None, 0);
        full(&mut a, S);
        a.apply(&heading(359.0, HeadingSource::Ths), S);
        let p1 = a.sample_at(S, 0).psi;
        a.apply(&heading(1.0, HeadingSource::Ths), S);
        let p2 = a.sample_at(S, 1).psi;
        assert!((p2 - p1 - 2f64.to_radians()).abs() < 1e-12, "{p1} {p2}");
    }

    /// Catches the commanded rudder not being reported without feedback, or stale
    /// feedback kept as if fresh.
    #[test]
    fn rudder_falls_back_to_the_command() {
        let mut a = StateAssembler::new(BridgeConfig::default(), None, 0);
        full(&mut a, S);
        a.note_command(0.1, 0.3);
        let s = a.sample_at(S, 0);
        assert_eq!((s.rudder, s.thrust), (0.1, 0.3));
        assert_ne!(a.assessment().reasons & reason::RUDDER_FROM_COMMAND, 0);
        assert_eq!(s.flags & state_flags::DEGRADED, 0, "no RSA is not degraded");
        a.apply(
            &dec(
                SentenceKind::Rsa,
                Data::Rudder {
                    starboard_deg: Some(5.0),
                    port_deg: Some(7.0),
                },
            ),
            S,
        );
        assert!((a.sample_at(S, 1).rudder - 6f64.to_radians()).abs() < 1e-12);
        let s = a.sample_at(3 * S, 2);
        assert_eq!(s.rudder, 0.1);
        assert_ne!(a.assessment().reasons & reason::RUDDER_STALE, 0);
    }

    /// Catches a datum 100 km away silently giving wrong metres: x must match the
    /// meridian arc (≈ 111.4 km per degree at 60° N) to 0.1 %, and the sample must be
    /// flagged degraded with the reason named.
    #[test]
    fn far_datum_still_maps_but_is_flagged() {
        let datum = LatLon::new(59.1, 5.0).unwrap();
        let mut a = StateAssembler::new(BridgeConfig::default(), Some(datum), 0);
        full(&mut a, S);
        let s = a.sample_at(S, 0);
        // Meridian arc from 59.1° to 60.0° on WGS-84, integrated numerically: 100 264.1 m.
        assert!((s.x - 100_264.1).abs() < 100.0, "{}", s.x);
        assert_ne!(a.assessment().reasons & reason::POSITION_FAR_FROM_DATUM, 0);
        assert_ne!(s.flags & state_flags::DEGRADED, 0);
        assert_ne!(s.flags & state_flags::VALID, 0);
    }

    /// Catches the position alternating between GGA and RMC of the same epoch (e.g.
    /// different decimals from one receiver), in either order within the epoch: while a
    /// GGA/GNS is fresh the track follows it, RMC still gives speed and course, and RMC
    /// (or GLL) positions are used again once GGA/GNS has gone stale.
    #[test]
    fn one_track_per_epoch_from_gga_not_alternating_with_rmc() {
        let rmc = |lat: f64, lon: f64, kind: SentenceKind| {
            dec(
                kind,
                Data::Fix {
                    lat_deg: lat,
                    lon_deg: lon,
                    degraded: false,
                    sog_kn: Some(1.5),
                    cog_deg: Some(90.0),
                    variation_deg: None,
                    quality: FixQuality::default(),
                },
            )
        };
        let mut a = StateAssembler::new(BridgeConfig::default(), None, 0);
        // u-blox order: RMC first in each epoch, then GGA; RMC rounded differently.
        a.apply(&rmc(55.000_01, 12.000_01, SentenceKind::Rmc), 0);
        a.apply(&fix(55.0, 12.0), 10_000_000);
        let mut track = Vec::new();
        for k in 1..5u64 {
            let t = k * S;
            a.apply(&rmc(55.000_01, 12.000_01, SentenceKind::Rmc), t);
            track.push(a.latest().lat_deg);
            a.apply(&rmc(55.000_01, 12.000_01, SentenceKind::Gll), t + 1);
            track.push(a.latest().lat_deg);
            a.apply(&fix(55.0, 12.0), t + 10_000_000);
            track.push(a.latest().lat_deg);
        }
        assert!(track.iter().all(|&l| l == Some(55.0)), "{track:?}");
        assert_eq!(a.latest().sog_kn, Some(1.5), "RMC's speed is still used");
        // GGA stops: once it is stale (3 s), RMC positions are used again.
        a.apply(&rmc(55.000_02, 12.0, SentenceKind::Rmc), 6 * S);
        assert_eq!(a.latest().lat_deg, Some(55.0));
        a.apply(&rmc(55.000_03, 12.0, SentenceKind::Rmc), 8 * S);
        assert_eq!(a.latest().lat_deg, Some(55.000_03));
        // GNS counts as preferred too.
        a.apply(&dec(SentenceKind::Gns, fix(54.0, 12.0).data), 9 * S);
        a.apply(&rmc(55.0, 12.0, SentenceKind::Rmc), 9 * S + 1);
        assert_eq!(a.latest().lat_deg, Some(54.0));
    }

    /// Catches staleness judged by the receive clock when the instruments state their
    /// own time: a vessel whose clock runs 80× real time sends ZDA every 10 ms of
    /// receive time (0.8 s of its time) and GGA only once; 50 ms of receive time later
    /// the fix is 4 s old in the vessel's time, so the position is stale (by receive
    /// time it would be 0.05 s old and fresh), with its age and the time source said.
    #[test]
    fn staleness_is_judged_in_the_instruments_time() {
        let ms = 1_000_000u64;
        let zda = |t: f64| Decoded {
            utc_s: Some(t),
            ..dec(SentenceKind::Zda, Data::Time { date: None })
        };
        let gga = |t: f64| Decoded {
            utc_s: Some(t),
            ..fix(60.0, 5.0)
        };
        let mut a = StateAssembler::new(BridgeConfig::default(), None, 0);
        a.apply(&zda(1000.0), 0);
        a.apply(&gga(1000.0), 0);
        a.apply(&heading(10.0, HeadingSource::Ths), 0);
        let s = a.sample_at(0, 0);
        assert_ne!(s.flags & state_flags::VALID, 0);
        assert_eq!(s.time_source, shared::sample::time_source::SENTENCE_UTC);
        for k in 1..=5u64 {
            a.apply(&zda(1000.0 + 0.8 * k as f64), 10 * ms * k);
            a.apply(&heading(10.0 + k as f64, HeadingSource::Ths), 10 * ms * k);
        }
        let s = a.sample_at(50 * ms, 1);
        assert_ne!(a.assessment().reasons & reason::POSITION_STALE, 0);
        assert_eq!(a.assessment().reasons & reason::HEADING_STALE, 0);
        assert_ne!(s.flags & state_flags::STALE, 0);
        assert!(
            (s.age_position_s - 4.0).abs() < 1e-3,
            "{}",
            s.age_position_s
        );
        assert!(
            (s.t_sim - 4.0).abs() < 1e-6,
            "t_sim follows the source: {}",
            s.t_sim
        );
        // The position has not been received since the last sample: held, not new.
        assert_eq!(s.held & quantity::POSITION, quantity::POSITION);
        assert_eq!(s.held & quantity::HEADING, 0);
    }

    /// Catches the frozen check counted in receive time: a heading unchanged over 61 s
    /// of the vessel's own time (0.61 s of receive time) is frozen.
    #[test]
    fn frozen_check_uses_the_instruments_time() {
        let mut a = StateAssembler::new(BridgeConfig::default(), None, 0);
        for k in 0..=61u64 {
            let rx = k * 10_000_000;
            let t = Decoded {
                utc_s: Some(k as f64),
                ..fix(60.0, 5.0 + k as f64 * 1e-6)
            };
            a.apply(&t, rx);
            a.apply(&heading(45.0, HeadingSource::Ths), rx);
        }
        a.sample_at(610_000_000, 0);
        let r = a.assessment().reasons;
        assert_ne!(r & reason::HEADING_FROZEN, 0);
        assert_eq!(r & reason::POSITION_FROZEN, 0);
    }
}
