//! Liveness: each supervised process's heartbeat block ([`shared::heartbeat`]) as the
//! supervisor sees it, and the watchdog's judgement of it.
//!
//! The supervisor creates one anonymous shared-memory block (`memfd`) per start of a
//! process and hands its descriptor to the child ([`Heartbeat::fd`], passed in
//! [`shared::heartbeat::ENV`]). The child advances the block's beat counter on every
//! turn of its loop. A process whose counter has not moved for the hang limit
//! ([`hang_limit`]: `--hang-timeout-ms`, by default 5 tick periods but at least
//! [`MIN_HANG`]) is **hung** — stopped (SIGSTOP), deadlocked or spinning — whatever the
//! kernel says of it. The limit is counted from the process's first beat: start-up
//! (iceoryx2 set-up, the plant's wait for the controller's first answer) is judged by
//! the start-up timeouts, not by the watchdog.

use std::sync::atomic::Ordering;
use std::time::{Duration, Instant};

/// The shortest hang limit, whatever the tick rate: well above the controller's idle
/// wake-up (20 ms) and the scheduling stalls of a loaded machine.
pub const MIN_HANG: Duration = Duration::from_millis(100);
/// Tick periods without progress after which a process is hung (when that is longer
/// than [`MIN_HANG`]).
pub const HANG_PERIODS: u64 = 5;

/// The default hang limit for a tick period (`period_ns` 0: lock-step).
pub fn hang_limit(period_ns: u64) -> Duration {
    Duration::from_nanos(period_ns.saturating_mul(HANG_PERIODS)).max(MIN_HANG)
}

/// The supervisor's end of one heartbeat block (made and mapped by
/// [`shared::heartbeat::Block`], the one place that maps a block).
pub struct Heartbeat(shared::heartbeat::Block);

impl Heartbeat {
    /// A fresh block (counter and flags 0).
    pub fn new() -> std::io::Result<Self> {
        shared::heartbeat::Block::create().map(Self)
    }

    /// The descriptor to pass to the child (close-on-exec in this process; the child's
    /// copy has it cleared at spawn).
    pub fn fd(&self) -> i32 {
        self.0.fd()
    }

    /// Beats so far.
    pub fn beats(&self) -> u64 {
        self.0.mapping().beats().load(Ordering::Relaxed)
    }

    /// Whether `flag` is set.
    pub fn has(&self, flag: u64) -> bool {
        self.0.mapping().flags().load(Ordering::Acquire) & flag != 0
    }
}

/// What the watchdog concluded at one look.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Verdict {
    /// Progressing (or not yet started beating).
    Alive,
    /// No progress for at least the limit, first seen now; no progress for this long.
    Hung(Duration),
    /// Beating again after a hang that lasted this long.
    Resumed(Duration),
}

/// The watchdog of one process start.
#[derive(Debug, Clone, Copy)]
pub struct Watch {
    limit: Duration,
    last_beats: u64,
    last_change: Option<Instant>,
    hung: bool,
}

impl Watch {
    /// A watch with this hang limit.
    pub fn new(limit: Duration) -> Self {
        Self {
            limit,
            last_beats: 0,
            last_change: None,
            hung: false,
        }
    }

    /// Looks at the counter `beats` read at `now`.
    pub fn look(&mut self, beats: u64, now: Instant) -> Verdict {
        if beats != self.last_beats {
            self.last_beats = beats;
            let since = self.last_change.map(|t| now.saturating_duration_since(t));
            self.last_change = Some(now);
            if std::mem::take(&mut self.hung) {
                return Verdict::Resumed(since.unwrap_or_default());
            }
            return Verdict::Alive;
        }
        let Some(t) = self.last_change else {
            return Verdict::Alive;
        };
        let quiet = now.saturating_duration_since(t);
        if !self.hung && quiet >= self.limit {
            self.hung = true;
            return Verdict::Hung(quiet);
        }
        Verdict::Alive
    }

    /// Whether the process is hung now.
    pub fn hung(&self) -> bool {
        self.hung
    }

    /// How long since the last progress (zero before the first beat).
    pub fn quiet(&self, now: Instant) -> Duration {
        self.last_change
            .map_or(Duration::ZERO, |t| now.saturating_duration_since(t))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Catches a watchdog that judges a process before its first beat, misses a stall
    /// of the limit's length, reports one hang twice, or never reports the resumption
    /// (with the stall's length) that a plant stall's fault needs.
    #[test]
    fn a_stall_of_the_limit_is_one_hang_then_one_resumption() {
        let t0 = Instant::now();
        let ms = |n: u64| t0 + Duration::from_millis(n);
        let mut w = Watch::new(Duration::from_millis(100));
        assert_eq!(
            w.look(0, ms(5_000)),
            Verdict::Alive,
            "not before a first beat"
        );
        assert_eq!(w.look(1, ms(5_000)), Verdict::Alive);
        assert_eq!(w.look(1, ms(5_099)), Verdict::Alive);
        assert_eq!(
            w.look(1, ms(5_100)),
            Verdict::Hung(Duration::from_millis(100))
        );
        assert!(w.hung());
        assert_eq!(w.look(1, ms(5_900)), Verdict::Alive, "reported once");
        assert_eq!(
            w.look(2, ms(8_000)),
            Verdict::Resumed(Duration::from_millis(3_000))
        );
        assert!(!w.hung());
        assert_eq!(w.look(3, ms(8_050)), Verdict::Alive);
    }

    /// Catches a default limit below 100 ms (a loaded machine's stall would kill a
    /// healthy controller) or one that ignores a slow tick rate (a real-time plant beats
    /// once per 0.834 s).
    #[test]
    fn the_default_limit_is_five_periods_but_at_least_100_ms() {
        assert_eq!(hang_limit(5_000_000), Duration::from_millis(100));
        assert_eq!(hang_limit(1_000_000), Duration::from_millis(100));
        assert_eq!(hang_limit(0), Duration::from_millis(100));
        assert_eq!(hang_limit(834_000_000), Duration::from_millis(4_170));
    }

    /// Catches a heartbeat block the supervisor reads at other offsets than the child
    /// writes (`shared::heartbeat`).
    #[test]
    fn the_block_reads_what_the_child_writes() {
        let h = Heartbeat::new().expect("memfd");
        let v = [7u64, shared::heartbeat::FINAL_PUBLISHED];
        // SAFETY: writes 16 bytes at offset 0 of our own memfd.
        let n = unsafe { libc::pwrite(h.fd(), v.as_ptr().cast(), 16, 0) };
        assert_eq!(n, 16);
        assert_eq!(h.beats(), 7);
        assert!(h.has(shared::heartbeat::FINAL_PUBLISHED));
        assert!(!h.has(shared::heartbeat::STEPS_COMPLETE));
    }
}
