//! The plant's schedule: period `p` is due at `t0 + p·P` with its deadline at
//! `due + D`, and an overrun skips only the periods whose **deadline** has already
//! passed: the next tick runs in the first period whose deadline is not in the past —
//! at once if its due time has passed (it is late, not lost), else at its due time.
//! Never a burst of catch-up ticks.

/// Where the next tick sits in the schedule.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Slot {
    /// Period index (due = t0 + period·P).
    pub period: u64,
    /// Due time (ns, absolute).
    pub due_ns: u64,
    /// Periods skipped immediately before this one (they run no tick: deadline misses).
    pub skipped_before: u64,
}

/// A fixed-period schedule starting at `t0` (the end of the tick-0 handshake).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Schedule {
    t0: u64,
    period_ns: u64,
    deadline_off: u64,
    next: u64,
}

impl Schedule {
    /// Period 0 is the handshake at `t0`; the first planned tick is period 1.
    /// `period_ns` must be positive; `deadline_off` is the deadline's offset from the due
    /// time (`⌊deadline_fraction · P⌋`).
    pub fn new(t0: u64, period_ns: u64, deadline_off: u64) -> Self {
        Self {
            t0,
            period_ns: period_ns.max(1),
            deadline_off,
            next: 1,
        }
    }

    /// Due time of period `p`.
    pub fn due(&self, p: u64) -> u64 {
        self.t0.saturating_add(p.saturating_mul(self.period_ns))
    }

    /// Plans the next tick, deciding at `now_ns` (before sleeping): the next period if its
    /// deadline has not passed (`due + D ≥ now`), else the first period whose deadline is
    /// not in the past, with the periods in between counted as skipped. The slot's due
    /// time may be in the past: the tick then runs at once, late.
    pub fn plan(&mut self, now_ns: u64) -> Slot {
        let mut p = self.next;
        let mut skipped = 0;
        if self.due(p).saturating_add(self.deadline_off) < now_ns {
            // First period whose deadline is not in the past: ceil((now − D − t0) / P).
            let q = (now_ns - self.deadline_off - self.t0).div_ceil(self.period_ns);
            skipped = q - p;
            p = q;
        }
        self.next = p + 1;
        Slot {
            period: p,
            due_ns: self.due(p),
            skipped_before: skipped,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Catches a schedule that drifts (relative sleeps) or skips on time.
    #[test]
    fn on_time_ticks_follow_the_absolute_grid() {
        let mut s = Schedule::new(1_000, 100, 80);
        for p in 1..=5 {
            let slot = s.plan(1_000 + p * 100 - 30);
            assert_eq!(
                slot,
                Slot {
                    period: p,
                    due_ns: 1_000 + p * 100,
                    skipped_before: 0
                }
            );
        }
    }

    /// Catches catch-up bursts and off-by-one skip counts: a decision taken 3.5 periods
    /// after period 1's due time (deadline offset 80) skips periods 1–3, whose deadlines
    /// have passed, and runs period 4 at once (due 50 ago, deadline 30 ahead).
    #[test]
    fn a_late_decision_skips_only_the_periods_whose_deadline_passed() {
        let mut s = Schedule::new(0, 100, 80);
        let slot = s.plan(100 + 350);
        assert_eq!(
            slot,
            Slot {
                period: 4,
                due_ns: 400,
                skipped_before: 3
            }
        );
        // And the schedule continues from there, on the grid.
        assert_eq!(s.plan(480).period, 5);
    }

    /// The boundary: a period whose deadline is exactly now is still run (late), one
    /// whose deadline passed 1 ns ago is skipped. Catches `≤` for `<` in the skip test
    /// and a skip decided from the due time instead of the deadline.
    #[test]
    fn a_period_is_skipped_only_once_its_deadline_has_passed() {
        let mut s = Schedule::new(0, 100, 80);
        // Period 1: due 100, deadline 180.
        assert_eq!(
            s.plan(180),
            Slot {
                period: 1,
                due_ns: 100,
                skipped_before: 0
            }
        );
        let mut s = Schedule::new(0, 100, 80);
        assert_eq!(
            s.plan(181),
            Slot {
                period: 2,
                due_ns: 200,
                skipped_before: 1
            }
        );
        // Due passed but deadline ahead: not skipped.
        let mut s = Schedule::new(0, 100, 80);
        assert_eq!(s.plan(150).skipped_before, 0);
        // Exactly on a later period's deadline: that period runs.
        let mut s = Schedule::new(0, 100, 80);
        assert_eq!(
            s.plan(380),
            Slot {
                period: 3,
                due_ns: 300,
                skipped_before: 2
            }
        );
    }
}
