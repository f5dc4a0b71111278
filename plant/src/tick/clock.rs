//! The tick loop's clock, injected so that the loop can be tested without sleeping.

/// A monotonic nanosecond clock that can sleep until an absolute time.
pub trait Clock {
    /// Now (ns, CLOCK_MONOTONIC for the real clock).
    fn now_ns(&self) -> u64;
    /// Sleeps until `t_ns` (absolute); returns at once if it has passed.
    fn sleep_until(&self, t_ns: u64);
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
