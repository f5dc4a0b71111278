//! The bridge's clock: the time of each reading and of each tick taken from the
//! instruments' own time when they state one, from the receive time otherwise.
//!
//! Every reading gets a time in **bridge seconds** (the scale of the published `t_sim`):
//!
//! 1. its TAG block's `c:` time (IEC 61162-450, recorder files), else
//! 2. its sentence's UTC time of day (GGA, RMC, GNS, GLL, ZDA), unrolled across midnight
//!    (a time more than 12 h before the last one is the next day: the date RMC or ZDA
//!    would give is not needed for ages, which are differences), else
//! 3. the clock's time at its receive instant (THS, ROT, VBW… carry no time).
//!
//! The clock itself follows the newest stated time: each reading whose own time is not
//! older than the clock's anchor re-anchors it (its time, its receive instant); between
//! anchors it advances at the receive clock's rate. So a simulated vessel running 80×
//! faster than real time moves the bridge's clock 80× faster (its dropouts and
//! staleness are judged in its own time), and a source that falls silent ages at the
//! receive clock's rate (silence is seen within the stale limits, in real time). A
//! source that stamps the same time again (a vessel repeating its initial state)
//! re-anchors the clock at that time.
//!
//! The kinds rank TAG > sentence UTC > receive: the first reading of a higher kind
//! switches the clock to it, shifting its base so that the clock is continuous there;
//! from then on times of lower kinds are ignored (those readings take the clock's time
//! at receipt). `t_sim` is the clock, kept monotone: when the source's time steps back
//! (it resumed after a silence during which the bridge's clock ran on), `t_sim` is
//! shifted to continue from where it was, so a silence counts in `t_sim` at the
//! receive clock's rate while ages stay in the source's own time.
//!
//! No allocation; the caller injects monotonic receive times (ns).

use shared::sample::time_source;

use crate::nmea::sentences::Decoded;

/// Seconds in a day.
const DAY_S: f64 = 86_400.0;

/// The source clock of one bridge.
#[derive(Debug, Clone, Copy)]
pub struct SourceClock {
    origin_ns: u64,
    /// One of [`time_source`]: TAG_BLOCK, SENTENCE_UTC or RECEIVE.
    kind: u32,
    /// Bridge seconds = source seconds + `base` for the current kind.
    base: f64,
    /// (bridge seconds, receive ns) of the newest stated time.
    anchor: Option<(f64, u64)>,
    /// Unrolling of UTC times of day: the last one (s) and the days added.
    last_tod: Option<f64>,
    days: f64,
    /// The last `t_sim` published and the shift that keeps it monotone.
    last_t_sim: f64,
    t_sim_shift: f64,
}

impl SourceClock {
    /// A clock whose receive-time fallback counts from `origin_ns` (monotonic).
    pub fn new(origin_ns: u64) -> Self {
        Self {
            origin_ns,
            kind: time_source::RECEIVE,
            base: 0.0,
            anchor: None,
            last_tod: None,
            days: 0.0,
            last_t_sim: 0.0,
            t_sim_shift: 0.0,
        }
    }

    /// Where the clock's time comes from now: one of [`time_source`].
    pub fn kind(&self) -> u32 {
        self.kind
    }

    /// The clock (bridge seconds) at receive instant `ns`.
    pub fn at(&self, ns: u64) -> f64 {
        match self.anchor {
            Some((t, rx)) => t + secs(ns.saturating_sub(rx)),
            None => secs(ns.saturating_sub(self.origin_ns)),
        }
    }

    /// The time (bridge seconds) of reading `d` received at `rx_ns`; re-anchors the clock
    /// on a stated time that is not older than the anchor.
    pub fn stamp(&mut self, d: &Decoded, rx_ns: u64) -> f64 {
        let stated = if let Some(ms) = d.tag.and_then(|t| t.unix_time_ms) {
            Some((time_source::TAG_BLOCK, ms as f64 * 1e-3))
        } else if let (Some(tod), true) = (d.utc_s, self.kind != time_source::TAG_BLOCK) {
            Some((time_source::SENTENCE_UTC, self.unroll(tod)))
        } else {
            None
        };
        let Some((kind, source_s)) = stated else {
            return self.at(rx_ns);
        };
        if kind_rank(kind) > kind_rank(self.kind) {
            // Switch to the better clock, continuous at this instant.
            self.base = self.at(rx_ns) - source_s;
            self.kind = kind;
            self.anchor = None;
        }
        let t = source_s + self.base;
        match self.anchor {
            Some((a, _)) if t < a => {}
            _ => self.anchor = Some((t, rx_ns)),
        }
        t
    }

    /// The bridge's `t_sim` at `now_ns`: the clock, shifted to stay monotone.
    pub fn t_sim(&mut self, now_ns: u64) -> f64 {
        let c = self.at(now_ns) + self.t_sim_shift;
        if c < self.last_t_sim {
            self.t_sim_shift += self.last_t_sim - c;
        } else {
            self.last_t_sim = c;
        }
        self.last_t_sim
    }

    /// A UTC time of day (s) as seconds on the unrolled day count.
    fn unroll(&mut self, tod: f64) -> f64 {
        let day = match self.last_tod {
            Some(last) if tod < last - DAY_S / 2.0 => {
                self.days += DAY_S;
                self.last_tod = Some(tod);
                self.days
            }
            // A time just before midnight arriving after it: the previous day.
            Some(last) if tod > last + DAY_S / 2.0 => self.days - DAY_S,
            _ => {
                self.last_tod = Some(tod);
                self.days
            }
        };
        day + tod
    }
}

fn kind_rank(kind: u32) -> u8 {
    match kind {
        time_source::TAG_BLOCK => 2,
        time_source::SENTENCE_UTC => 1,
        _ => 0,
    }
}

fn secs(ns: u64) -> f64 {
    ns as f64 * 1e-9
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::nmea::line::TagBlock;
    use crate::nmea::sentences::{Data, SentenceKind};

    const S: u64 = 1_000_000_000;

    fn with_time(utc_s: Option<f64>, tag_ms: Option<u64>) -> Decoded {
        Decoded {
            talker: *b"GP",
            kind: SentenceKind::Zda,
            utc_s,
            data: Data::Time { date: None },
            tag: tag_ms.map(|ms| TagBlock {
                source: None,
                unix_time_ms: Some(ms),
            }),
        }
    }

    /// Catches the clock following the receive time when the source states its own:
    /// a source 80× faster than real time moves the clock 80 s per receive second, and
    /// an untimed reading takes the clock's time at receipt.
    #[test]
    fn the_clock_follows_stated_times_not_the_receive_clock() {
        let mut c = SourceClock::new(0);
        assert_eq!(c.kind(), time_source::RECEIVE);
        assert_eq!(c.at(2 * S), 2.0);
        let t0 = c.stamp(&with_time(Some(100.0), None), 2 * S);
        assert_eq!(t0, 2.0, "continuous at the switch");
        assert_eq!(c.kind(), time_source::SENTENCE_UTC);
        let t1 = c.stamp(&with_time(Some(180.0), None), 3 * S);
        assert_eq!(t1, 82.0);
        let untimed = Decoded {
            utc_s: None,
            ..with_time(None, None)
        };
        assert_eq!(c.stamp(&untimed, 3 * S + S / 2), 82.5);
        // An older stated time does not move the clock back.
        assert_eq!(c.stamp(&with_time(Some(150.0), None), 3 * S + S / 2), 52.0);
        assert_eq!(c.at(4 * S), 83.0);
    }

    /// Catches a TAG time ignored or mixed with UTC times of day: once a TAG block's
    /// `c:` time is seen, it is the clock (continuous at the switch) and sentence UTC is
    /// ignored.
    #[test]
    fn tag_time_outranks_sentence_utc() {
        let mut c = SourceClock::new(0);
        c.stamp(&with_time(Some(100.0), None), S);
        let t = c.stamp(&with_time(Some(100.5), Some(1_700_000_000_000)), S);
        assert_eq!(c.kind(), time_source::TAG_BLOCK);
        assert!((t - 1.0).abs() < 1e-6, "{t}");
        let t = c.stamp(&with_time(Some(500.0), Some(1_700_000_002_500)), 2 * S);
        assert!((t - 3.5).abs() < 1e-6, "{t}");
        // A UTC-only reading now takes the clock's time at receipt.
        let t = c.stamp(&with_time(Some(9_000.0), None), 2 * S);
        assert!((t - 3.5).abs() < 1e-6, "{t}");
    }

    /// Catches midnight read as a 24 h step back (every reading stale for a day) and a
    /// late reading from before midnight put on the new day.
    #[test]
    fn utc_is_unrolled_across_midnight() {
        let mut c = SourceClock::new(0);
        let a = c.stamp(&with_time(Some(DAY_S - 1.0), None), 0);
        let b = c.stamp(&with_time(Some(0.5), None), S);
        assert!((b - a - 1.5).abs() < 1e-9, "{a} {b}");
        let late = c.stamp(&with_time(Some(DAY_S - 0.5), None), S);
        assert!((late - a - 0.5).abs() < 1e-9, "{a} {late}");
    }

    /// Catches a published `t_sim` that steps back when the source's time resumes behind
    /// the clock after a silence.
    #[test]
    fn t_sim_is_monotone_after_a_silence() {
        let mut c = SourceClock::new(0);
        c.stamp(&with_time(Some(10.0), None), 0);
        assert_eq!(c.t_sim(0), 0.0);
        // Silent for 5 s: the clock runs on at the receive rate.
        assert_eq!(c.t_sim(5 * S), 5.0);
        // The source resumes 0.1 s after where it stopped.
        c.stamp(&with_time(Some(10.1), None), 5 * S);
        assert!((c.at(5 * S) - 0.1).abs() < 1e-9);
        assert_eq!(c.t_sim(5 * S), 5.0);
        assert!((c.t_sim(6 * S) - 6.0).abs() < 1e-9);
    }
}
