//! RT throttling: a busy-polling controller under SCHED_FIFO never sleeps, so the
//! kernel's real-time bandwidth limit (`/proc/sys/kernel/sched_rt_runtime_us` per
//! `sched_rt_period_us`, 950 000 per 1 000 000 µs by default) takes the CPU away from it
//! for the rest of every period once it has used its share: misses in bursts, about
//! once a second. The report warns when a run had both knobs applied and the limit is
//! below 100 % (`-1` runtime: no limit).

use crate::recorder::RealtimeSettings;

/// The limit as read from `/proc` now: `(runtime_us, period_us)`, `None` if unreadable.
pub fn read_limit() -> Option<(i64, i64)> {
    let read = |name: &str| -> Option<i64> {
        std::fs::read_to_string(format!("/proc/sys/kernel/{name}"))
            .ok()?
            .trim()
            .parse()
            .ok()
    };
    Some((read("sched_rt_runtime_us")?, read("sched_rt_period_us")?))
}

/// The warning for a run with `rt` applied under the limit `limit`, if it needs one.
pub fn warning(rt: &RealtimeSettings, limit: Option<(i64, i64)>) -> Option<String> {
    if !(rt.busy_poll.applied && rt.fifo.applied) {
        return None;
    }
    let (runtime, period) = limit?;
    if runtime < 0 || runtime >= period {
        return None;
    }
    Some(format!(
        "busy-poll with SCHED_FIFO under RT throttling: sched_rt_runtime_us {runtime} of sched_rt_period_us {period} ({:.1} %, read when the report was made); the spinning controller is throttled for {} µs of every period, expect misses in bursts about every {:.1} s (dmesg: \"sched: RT throttling activated\"); drop one of the two knobs or raise the limit (docs/timing.md)",
        100.0 * runtime as f64 / period as f64,
        period - runtime,
        period as f64 / 1e6,
    ))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::recorder::Knob;

    fn rt(busy: bool, fifo: bool) -> RealtimeSettings {
        let k = |on: bool| if on { Knob::applied("") } else { Knob::off() };
        RealtimeSettings {
            busy_poll: k(busy),
            fifo: k(fifo),
            ..RealtimeSettings::default()
        }
    }

    /// Catches a warning missing for the throttled combination, given for either knob
    /// alone, given without a limit (`-1`) or at 100 %, and a boundary off by one.
    #[test]
    fn warns_only_for_busy_poll_with_fifo_under_a_limit() {
        let lim = Some((950_000, 1_000_000));
        let w = warning(&rt(true, true), lim).expect("warning");
        assert!(
            w.contains("950000") && w.contains("95.0 %") && w.contains("50000 µs"),
            "{w}"
        );
        assert_eq!(warning(&rt(true, false), lim), None);
        assert_eq!(warning(&rt(false, true), lim), None);
        assert_eq!(warning(&rt(true, true), Some((-1, 1_000_000))), None);
        assert_eq!(warning(&rt(true, true), Some((1_000_000, 1_000_000))), None);
        assert!(warning(&rt(true, true), Some((999_999, 1_000_000))).is_some());
        assert_eq!(warning(&rt(true, true), None), None);
    }
}
