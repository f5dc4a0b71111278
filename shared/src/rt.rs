//! Real-time knobs of a process: CPU pinning, SCHED_FIFO priority, locked memory, and
//! absolute-time sleeping. Each knob reports whether it was applied, with the OS error if
//! it was refused: a refused knob is reported, never fatal.

use serde::{Deserialize, Serialize};

/// What was asked and what the OS granted.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct RtReport {
    /// Process role (`plant`, `controller`).
    pub role: String,
    /// `None` = not asked; `Some(Ok(cpu))` pinned; `Some(Err(msg))` refused.
    pub pinned: Option<Result<usize, String>>,
    /// SCHED_FIFO priority applied, or the error.
    pub fifo: Option<Result<i32, String>>,
    /// mlockall applied, or the error.
    pub mlock: Option<Result<(), String>>,
    /// Busy-poll instead of event wake-ups (controller).
    pub busy_poll: bool,
}

fn errno() -> String {
    std::io::Error::last_os_error().to_string()
}

/// Pins the calling thread to `cpu`.
pub fn pin_cpu(cpu: usize) -> Result<usize, String> {
    // SAFETY: cpu_set_t is plain data; CPU_ZERO/CPU_SET only write into it.
    unsafe {
        let mut set: libc::cpu_set_t = std::mem::zeroed();
        libc::CPU_ZERO(&mut set);
        if cpu >= libc::CPU_SETSIZE as usize {
            return Err(format!("cpu {cpu} out of range"));
        }
        libc::CPU_SET(cpu, &mut set);
        if libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &set) != 0 {
            return Err(errno());
        }
    }
    Ok(cpu)
}

/// Sets SCHED_FIFO with `priority` (1–99) for the calling thread.
pub fn set_fifo(priority: i32) -> Result<i32, String> {
    let param = libc::sched_param {
        sched_priority: priority,
    };
    // SAFETY: param is a valid sched_param for the duration of the call.
    let rc = unsafe { libc::sched_setscheduler(0, libc::SCHED_FIFO, &param) };
    if rc != 0 {
        return Err(errno());
    }
    Ok(priority)
}

/// Locks current and future memory (no page faults on the hot path).
pub fn mlock_all() -> Result<(), String> {
    // SAFETY: mlockall takes flags only.
    let rc = unsafe { libc::mlockall(libc::MCL_CURRENT | libc::MCL_FUTURE) };
    if rc != 0 {
        return Err(errno());
    }
    Ok(())
}

/// Sets the calling thread's timer slack (ns). Linux's default of 50 µs lets
/// `clock_nanosleep` wake up to 50 µs late for normal (non-FIFO) threads.
pub fn set_timer_slack_ns(ns: u64) -> Result<u64, String> {
    // SAFETY: PR_SET_TIMERSLACK takes an integer argument.
    let rc = unsafe { libc::prctl(libc::PR_SET_TIMERSLACK, ns as libc::c_ulong, 0, 0, 0) };
    if rc != 0 {
        return Err(errno());
    }
    Ok(ns)
}

/// Applies the requested knobs and reports each outcome.
pub fn apply(
    role: &str,
    cpu: Option<usize>,
    priority: Option<i32>,
    mlock: bool,
    busy_poll: bool,
) -> RtReport {
    RtReport {
        role: role.to_string(),
        pinned: cpu.map(pin_cpu),
        fifo: priority.map(set_fifo),
        mlock: mlock.then(mlock_all),
        busy_poll,
    }
}

/// Sleeps until CLOCK_MONOTONIC reaches `deadline_ns` (absolute; no drift).
pub fn sleep_until(deadline_ns: u64) {
    let ts = libc::timespec {
        tv_sec: (deadline_ns / 1_000_000_000) as libc::time_t,
        tv_nsec: (deadline_ns % 1_000_000_000) as libc::c_long,
    };
    loop {
        // SAFETY: ts is valid; a null remainder is allowed with TIMER_ABSTIME.
        let rc = unsafe {
            libc::clock_nanosleep(
                libc::CLOCK_MONOTONIC,
                libc::TIMER_ABSTIME,
                &ts,
                std::ptr::null_mut(),
            )
        };
        if rc != libc::EINTR {
            return;
        }
    }
}

/// A process-wide "stop requested" flag set by SIGINT/SIGTERM.
pub mod stop {
    use std::sync::atomic::{AtomicBool, Ordering};

    static STOP: AtomicBool = AtomicBool::new(false);

    extern "C" fn on_signal(_: libc::c_int) {
        STOP.store(true, Ordering::SeqCst);
    }

    /// Installs the handler for SIGINT and SIGTERM.
    pub fn install() {
        // SAFETY: the handler only stores to an atomic, which is async-signal-safe.
        unsafe {
            libc::signal(libc::SIGINT, on_signal as *const () as libc::sighandler_t);
            libc::signal(libc::SIGTERM, on_signal as *const () as libc::sighandler_t);
        }
    }

    /// Whether a stop was requested.
    pub fn requested() -> bool {
        STOP.load(Ordering::Relaxed)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sleep_until_reaches_an_absolute_deadline() {
        let start = crate::clock::monotonic_ns();
        let due = start + 20_000_000;
        sleep_until(due);
        let now = crate::clock::monotonic_ns();
        assert!(now >= due, "woke {} ns early", due - now);
    }

    #[test]
    fn timer_slack_can_be_set() {
        assert_eq!(set_timer_slack_ns(1), Ok(1));
        // SAFETY: PR_GET_TIMERSLACK takes no argument and returns the slack.
        let now = unsafe { libc::prctl(libc::PR_GET_TIMERSLACK, 0, 0, 0, 0) };
        assert_eq!(now, 1);
        let _ = set_timer_slack_ns(50_000);
    }

    #[test]
    fn knobs_report_success_or_the_os_error() {
        let r = apply("test", Some(0), None, false, false);
        match r.pinned {
            Some(Ok(0)) | Some(Err(_)) => {}
            other => panic!("{other:?}"),
        }
        assert!(pin_cpu(100_000).is_err());
        assert!(set_fifo(1000).is_err(), "priority 1000 must be refused");
    }
}
