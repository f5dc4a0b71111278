//! The tick loop's clock, injected so that the loop can be tested without sleeping.

/// A monotonic nanosecond clock that can sleep until an absolute time.
pub trait Clock {
    /// Now (ns, CLOCK_MONOTONIC for the real clock).
    fn now_ns(&self) -> u64;
    /// Sleeps until `t_ns` (absolute); returns at once if it has passed.
    fn sleep_until(&self, t_ns: u64);
    /// Sleeps until `spin_ns` before `t_ns`, then spins on the clock until `t_ns` (the
    /// pre-spin knob); with `spin_ns` 0 it is [`Clock::sleep_until`].
    fn sleep_then_spin_until(&self, t_ns: u64, spin_ns: u64) {
        if spin_ns == 0 {
            return self.sleep_until(t_ns);
        }
        self.sleep_until(t_ns.saturating_sub(spin_ns));
        while self.now_ns() < t_ns {
            std::hint::spin_loop();
        }
    }
}

/// CLOCK_MONOTONIC with absolute `clock_nanosleep` (`TIMER_ABSTIME`): no drift.
#[derive(Debug, Clone, Copy, Default)]
pub struct MonotonicClock;

impl Clock for MonotonicClock {
    fn now_ns(&self) -> u64 {
        shared::clock::monotonic_ns()
    }

    fn sleep_until(&self, t_ns: u64) {
        shared::rt::sleep_until(t_ns);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Catches a pre-spin that returns before its due time (the spin's end computed from
    /// the wrong end of the window) or one that ignores the spin (then it is just the
    /// sleep, and the thread uses no CPU waiting): the call returns at or after the due
    /// time, and with a 3 ms spin the thread burns CPU for part of the wait.
    #[test]
    fn the_pre_spin_sleeps_then_spins_to_the_due_time() {
        let c = MonotonicClock;
        for spin in [0, 3_000_000] {
            let cpu0 = shared::clock::thread_cpu_ns();
            let due = c.now_ns() + 5_000_000;
            c.sleep_then_spin_until(due, spin);
            assert!(c.now_ns() >= due, "spin {spin}: returned early");
            let cpu = shared::clock::thread_cpu_ns() - cpu0;
            if spin == 0 {
                assert!(cpu < 2_000_000, "sleeping burnt {cpu} ns of CPU");
            } else {
                assert!(cpu > 100_000, "a 3 ms spin burnt only {cpu} ns of CPU");
            }
        }
    }
}
