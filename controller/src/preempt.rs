//! Preemption evidence per step: what the kernel says about the controller thread
//! between two stage boundaries.
//!
//! Two counters are read at the stage boundaries only (the state's receipt and the end
//! of the core; the end of one step is the start of the next wait), never inside a stage:
//!
//! * the thread's **run-queue delay** — the second field of `/proc/thread-self/schedstat`,
//!   the total ns the thread was runnable but waiting for a CPU (needs `CONFIG_SCHED_INFO`,
//!   on in every distribution kernel). The descriptor is opened once and read with
//!   `pread`, so a read is one syscall and no allocation;
//! * its **voluntary and involuntary context switches** (`getrusage(RUSAGE_THREAD)`:
//!   `ru_nvcsw`, `ru_nivcsw`).
//!
//! Differences between two [`Mark`]s say how a stage lost time: on the run queue
//! (preempted or woken but not run), switched out involuntarily, or switched out
//! voluntarily (blocked or stopped: a SIGSTOP is a voluntary switch, since the stopped
//! thread leaves the run queue). A pair of reads costs about 2–4 µs on the development
//! VM (`cargo run -p controller --example preempt_cost`, see `docs/timing.md`).

use std::fs::File;
use std::os::unix::fs::FileExt;

/// The counters at one instant.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Mark {
    /// Total run-queue delay (ns); 0 when schedstat is not available.
    pub run_delay_ns: u64,
    /// Voluntary context switches so far.
    pub vol: u64,
    /// Involuntary context switches so far.
    pub invol: u64,
}

/// Which counters could be read: bits of `TimingSample::evidence`.
pub mod evidence {
    /// The run-queue delay was read (`/proc/thread-self/schedstat`).
    pub const RUN_DELAY: u32 = 1;
    /// The context switch counts were read (`getrusage(RUSAGE_THREAD)`).
    pub const SWITCHES: u32 = 2;
}

/// Reads [`Mark`]s of the calling thread. Create it on the thread it measures.
#[derive(Debug)]
pub struct Probe {
    schedstat: Option<File>,
}

impl Probe {
    /// Opens the calling thread's schedstat (missing: no run-queue delay, the switch
    /// counts still work).
    pub fn new() -> Self {
        Self {
            schedstat: File::open("/proc/thread-self/schedstat").ok(),
        }
    }

    /// Which counters this probe reads ([`evidence`] bits).
    pub fn evidence(&self) -> u32 {
        let rd = if self.schedstat.is_some() {
            evidence::RUN_DELAY
        } else {
            0
        };
        rd | evidence::SWITCHES
    }

    /// Reads the counters now. No allocation, two syscalls.
    pub fn mark(&self) -> Mark {
        let mut m = Mark::default();
        if let Some(f) = &self.schedstat {
            let mut buf = [0u8; 96];
            if let Ok(n) = f.read_at(&mut buf, 0) {
                m.run_delay_ns = parse_run_delay(&buf[..n]).unwrap_or(0);
            }
        }
        // SAFETY: getrusage fills the zeroed struct we own; RUSAGE_THREAD is valid on Linux.
        let mut ru: libc::rusage = unsafe { std::mem::zeroed() };
        if unsafe { libc::getrusage(libc::RUSAGE_THREAD, &mut ru) } == 0 {
            m.vol = ru.ru_nvcsw.max(0) as u64;
            m.invol = ru.ru_nivcsw.max(0) as u64;
        }
        m
    }
}

impl Default for Probe {
    fn default() -> Self {
        Self::new()
    }
}

impl Mark {
    /// `self − earlier`, each counter saturating (a counter never runs backwards).
    pub fn since(&self, earlier: &Mark) -> Mark {
        Mark {
            run_delay_ns: self.run_delay_ns.saturating_sub(earlier.run_delay_ns),
            vol: self.vol.saturating_sub(earlier.vol),
            invol: self.invol.saturating_sub(earlier.invol),
        }
    }
}

/// The second whitespace-separated field of a schedstat line (`cpu_ns run_delay_ns
/// timeslices`), `None` if it is missing or not a number.
pub fn parse_run_delay(line: &[u8]) -> Option<u64> {
    let mut fields = line
        .split(|b| b.is_ascii_whitespace())
        .filter(|f| !f.is_empty());
    let f = fields.nth(1)?;
    let mut v: u64 = 0;
    for &b in f {
        if !b.is_ascii_digit() {
            return None;
        }
        v = v.checked_mul(10)?.checked_add(u64::from(b - b'0'))?;
    }
    Some(v)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Catches reading the wrong field (the CPU time or the timeslice count) and
    /// accepting garbage as a number.
    #[test]
    fn the_run_delay_is_the_second_field() {
        assert_eq!(parse_run_delay(b"123456 7890 12\n"), Some(7890));
        assert_eq!(parse_run_delay(b"  1   2 3"), Some(2));
        assert_eq!(parse_run_delay(b"123456\n"), None);
        assert_eq!(parse_run_delay(b"1 x2 3"), None);
        assert_eq!(parse_run_delay(b"1 99999999999999999999999 3"), None);
    }

    /// Catches a probe whose counters do not move: a thread that sleeps switches
    /// voluntarily, and the difference of two marks is never negative.
    #[test]
    fn a_sleep_is_a_voluntary_switch() {
        let p = Probe::new();
        let a = p.mark();
        std::thread::sleep(std::time::Duration::from_millis(2));
        let d = p.mark().since(&a);
        assert!(d.vol >= 1, "{d:?}");
        assert_eq!(p.evidence() & evidence::SWITCHES, evidence::SWITCHES);
        assert_eq!(a.since(&p.mark()), Mark::default());
    }
}
