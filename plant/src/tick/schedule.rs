//! The plant's schedule: period `p` is due at `t0 + p·P`, and an overrun skips the
//! periods whose due time has already passed (ros2_control semantics): the next tick is
//! due at the first due time that is not in the past, never a burst of catch-up ticks.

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
    next: u64,
}

impl Schedule {
    /// Period 0 is the handshake at `t0`; the first planned tick is period 1.
    /// `period_ns` must be positive.
    pub fn new(t0: u64, period_ns: u64) -> Self {
        Self {
            t0,
            period_ns: period_ns.max(1),
            next: 1,
        }
    }

    /// Due time of period `p`.
    pub fn due(&self, p: u64) -> u64 {
        self.t0.saturating_add(p.saturating_mul(self.period_ns))
    }

    /// Plans the next tick, deciding at `now_ns` (before sleeping): the next period if its
    /// due time has not passed, else the first period due at or after `now_ns`, with the
    /// periods in between counted as skipped.
    pub fn plan(&mut self, now_ns: u64) -> Slot {
        let mut p = self.next;
        let mut skipped = 0;
        if self.due(p) < now_ns {
            // First period whose due time is not in the past: ceil((now − t0) / P).
            let q = (now_ns - self.t0).div_ceil(self.period_ns);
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
        let mut s = Schedule::new(1_000, 100);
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
    /// after period 1's due time runs period 5 (the first due time not in the past) and
    /// skips periods 1–4.
    #[test]
    fn a_late_decision_skips_to_the_first_due_time_in_the_future() {
        let mut s = Schedule::new(0, 100);
        let slot = s.plan(100 + 350);
        assert_eq!(
            slot,
            Slot {
                period: 5,
                due_ns: 500,
                skipped_before: 4
            }
        );
        // And the schedule continues from there, on the grid.
        assert_eq!(s.plan(480).period, 6);
        // A decision exactly at a due time runs that period.
        assert_eq!(
            s.plan(700),
            Slot {
                period: 7,
                due_ns: 700,
                skipped_before: 0
            }
        );
    }
}
