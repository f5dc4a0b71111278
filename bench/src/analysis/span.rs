//! The run's time span, and the records whose timestamps lie outside it (bad records).
//!
//! A corrupted timestamp (e.g. 10¹⁸ ns in one tick) must neither make a figure nonsense
//! nor make the report loop over the empty time between it and the run. The span is found
//! robustly from the plant's tick wake-up times (falling back to command publication and
//! state publication times when the log holds no ticks):
//!
//! 1. the median `m` of those anchor times (O(n), `select_nth_unstable`);
//! 2. the anchors within `m ± slack` are plausible, with `slack = max(1 h, 2 × planned
//!    duration)` (planned duration = `steps_planned × period_ns`);
//! 3. the span runs from the earliest to the latest plausible anchor, widened by
//!    [`GRACE_NS`] on each side (the controller starts waiting before the plant's first
//!    tick; the final state and the last commands follow the last tick).
//!
//! A record is **bad** when any of its non-zero timestamps lies outside the span, or when
//! a field the plant always fills is zero or inconsistent (see [`Span::tick_ok`]). Bad
//! records are counted and left out of every figure; a bad tick's period counts as
//! unknown, like a tick the logger lost.

use crate::recorder::RunLog;

use shared::{CommandSample, StateSample, TickSample, TimingSample};

/// Widening of the span on each side (ns).
pub const GRACE_NS: u64 = 60_000_000_000;
/// Smallest plausibility half-width around the median (ns): one hour.
pub const MIN_SLACK_NS: u64 = 3_600_000_000_000;

/// The run's span of CLOCK_MONOTONIC time, `[lo, hi]` (ns).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Span {
    /// Earliest plausible time.
    pub lo: u64,
    /// Latest plausible time.
    pub hi: u64,
    /// Earliest plausible tick wake-up (the first tick), the hlog's time origin.
    pub origin: u64,
    /// Tick period (ns), 0 in lock-step.
    period_ns: u64,
}

impl Span {
    /// The span of `log` (module doc). `None` when the log holds no timestamp at all.
    pub fn of(log: &RunLog) -> Option<Self> {
        // The ticks' wake-ups, else the commands', else the states' publications.
        let nonzero =
            |it: &mut dyn Iterator<Item = u64>| -> Vec<u64> { it.filter(|&t| t != 0).collect() };
        let mut anchors = nonzero(&mut log.ticks.iter().map(|t| t.wake_ns));
        if anchors.is_empty() {
            anchors = nonzero(&mut log.commands.iter().map(|c| c.t_cmd_pub_ns));
        }
        if anchors.is_empty() {
            anchors = nonzero(&mut log.states.iter().map(|s| s.t_pub_ns));
        }
        if anchors.is_empty() {
            return None;
        }
        let mid = anchors.len() / 2;
        let (_, &mut median, _) = anchors.select_nth_unstable(mid);
        let h = &log.header;
        let slack = h
            .steps_planned
            .saturating_mul(h.period_ns)
            .saturating_mul(2)
            .max(MIN_SLACK_NS);
        let (wlo, whi) = (median.saturating_sub(slack), median.saturating_add(slack));
        let (mut lo, mut hi) = (u64::MAX, 0);
        for &a in anchors.iter().filter(|&&a| a >= wlo && a <= whi) {
            lo = lo.min(a);
            hi = hi.max(a);
        }
        // The median itself is always plausible, so lo ≤ hi here.
        Some(Self {
            lo: lo.saturating_sub(GRACE_NS),
            hi: hi.saturating_add(GRACE_NS),
            origin: lo,
            period_ns: if h.mode == "lockstep" { 0 } else { h.period_ns },
        })
    }

    /// A non-zero timestamp inside the span (zero means "not set" and passes).
    pub fn holds(&self, t: u64) -> bool {
        t == 0 || (t >= self.lo && t <= self.hi)
    }

    /// Most periods that can have elapsed within the span.
    fn max_period(&self) -> u64 {
        (self.hi - self.lo)
            .checked_div(self.period_ns)
            .map_or(u64::MAX, |p| p.saturating_add(1))
    }

    /// A tick is good when wake, publication and deadline are set and every timestamp is
    /// in the span, and (timed modes) its period index is consistent: at least its seq
    /// (the plant never reuses a period), at most the periods the span can hold, and
    /// `skipped_before ≤ period`.
    pub fn tick_ok(&self, t: &TickSample) -> bool {
        let set = t.wake_ns != 0 && t.state_pub_ns != 0 && t.deadline_ns != 0;
        let times = [
            t.due_ns,
            t.wake_ns,
            t.state_pub_ns,
            t.deadline_ns,
            t.cmd_recv_ns,
            t.wait_end_ns,
        ]
        .iter()
        .all(|&x| self.holds(x));
        let period = self.period_ns == 0
            || (t.period >= t.seq && t.period <= self.max_period() && t.skipped_before <= t.period);
        set && times && period
    }

    /// Every timestamp of the command is in the span.
    pub fn command_ok(&self, c: &CommandSample) -> bool {
        [c.t_state_pub_ns, c.t_state_recv_ns, c.t_cmd_pub_ns]
            .iter()
            .all(|&x| self.holds(x))
    }

    /// The timing's wait start is in the span (its durations saturate in the histograms).
    pub fn timing_ok(&self, t: &TimingSample) -> bool {
        self.holds(t.wait_start_ns)
    }

    /// The state's publication time is in the span.
    pub fn state_ok(&self, s: &StateSample) -> bool {
        self.holds(s.t_pub_ns)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::recorder::RunLog;

    fn log_with_wakes(wakes: &[u64]) -> RunLog {
        let mut log = RunLog::default();
        log.header.period_ns = 1_000_000;
        log.header.steps_planned = wakes.len() as u64;
        log.header.mode = "rate".into();
        for (i, &w) in wakes.iter().enumerate() {
            log.ticks.push(TickSample {
                seq: i as u64,
                period: i as u64,
                wake_ns: w,
                state_pub_ns: w + 1,
                deadline_ns: w + 800_000,
                ..Default::default()
            });
        }
        log
    }

    /// Catches a span that follows an outlier: one tick at 10¹⁸ ns must be outside it
    /// and every ordinary tick inside.
    #[test]
    fn one_corrupted_timestamp_is_outside_the_span() {
        let mut wakes: Vec<u64> = (0..100).map(|k| 5_000_000_000 + k * 1_000_000).collect();
        wakes[40] = 1_000_000_000_000_000_000;
        let log = log_with_wakes(&wakes);
        let span = Span::of(&log).unwrap();
        assert_eq!(span.origin, 5_000_000_000);
        assert!(span.hi < 5_000_000_000 + 2 * GRACE_NS);
        let bad: Vec<u64> = log
            .ticks
            .iter()
            .filter(|t| !span.tick_ok(t))
            .map(|t| t.seq)
            .collect();
        assert_eq!(bad, [40]);
    }

    /// Catches period indices that would make the schedule absurd (a corrupted `period`
    /// would otherwise count 10¹⁸ unknown periods).
    #[test]
    fn an_absurd_period_index_makes_a_tick_bad() {
        let wakes: Vec<u64> = (0..10).map(|k| 5_000_000_000 + k * 1_000_000).collect();
        let mut log = log_with_wakes(&wakes);
        log.ticks[3].period = 1 << 60;
        log.ticks[4].period = 2; // below its seq
        log.ticks[5].skipped_before = 6; // more than its period
        let span = Span::of(&log).unwrap();
        let bad: Vec<u64> = log
            .ticks
            .iter()
            .filter(|t| !span.tick_ok(t))
            .map(|t| t.seq)
            .collect();
        assert_eq!(bad, [3, 4, 5]);
    }
}
