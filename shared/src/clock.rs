//! Nanosecond clocks that mean the same thing in every process on the host.
//!
//! `std::time::Instant` is CLOCK_MONOTONIC too, but it cannot be sent to another
//! process. These helpers return plain `u64` nanoseconds so timestamps can travel in
//! samples and be subtracted by the receiver.

/// Reads a POSIX clock as nanoseconds.
fn read(clock: libc::clockid_t) -> u64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: `ts` is a valid, writable timespec; clock_gettime only writes into it.
    let rc = unsafe { libc::clock_gettime(clock, &mut ts) };
    if rc != 0 {
        return 0;
    }
    (ts.tv_sec as u64)
        .saturating_mul(1_000_000_000)
        .saturating_add(ts.tv_nsec as u64)
}

/// CLOCK_MONOTONIC in nanoseconds: comparable across processes on this host.
pub fn monotonic_ns() -> u64 {
    read(libc::CLOCK_MONOTONIC)
}

/// CPU time consumed by the calling thread, in nanoseconds (CLOCK_THREAD_CPUTIME_ID).
///
/// A core whose wall time is far above its CPU time was preempted, not slow.
pub fn thread_cpu_ns() -> u64 {
    read(libc::CLOCK_THREAD_CPUTIME_ID)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn monotonic_clock_never_goes_back_and_matches_std_instant_scale() {
        let a = monotonic_ns();
        let t = std::time::Instant::now();
        std::thread::sleep(std::time::Duration::from_millis(20));
        let b = monotonic_ns();
        let elapsed = t.elapsed().as_nanos() as u64;
        assert!(a > 0 && b > a);
        // Same clock as Instant: the two measures of the sleep agree to a few ms.
        assert!(
            (b - a).abs_diff(elapsed) < 5_000_000,
            "{} vs {}",
            b - a,
            elapsed
        );
    }

    #[test]
    fn thread_cpu_clock_advances_with_work_not_with_sleep() {
        let c0 = thread_cpu_ns();
        std::thread::sleep(std::time::Duration::from_millis(30));
        let c1 = thread_cpu_ns();
        let mut acc = 0u64;
        for i in 0..3_000_000u64 {
            acc = acc.wrapping_mul(6364136223846793005).wrapping_add(i);
        }
        std::hint::black_box(acc);
        let c2 = thread_cpu_ns();
        assert!(c1 - c0 < 20_000_000, "sleep consumed {} ns CPU", c1 - c0);
        assert!(c2 > c1);
    }
}
