//! Measures how far the plant's command wait oversleeps its timeout when no command
//! comes (the controller is absent), for the two ways of waiting on the iceoryx2
//! listener, interleaved in one run:
//!
//! * `timed_wait`: the listener's own `timed_wait` (a Unix-socket receive with
//!   `SO_RCVTIMEO`) — what the plant used before;
//! * `ppoll`: `ppoll` on the listener's file descriptor with the timeout, then a
//!   non-blocking drain — what the plant uses now ([`plant::tick::port`]);
//! * `clock_nanosleep`: an absolute sleep, the machine's wake-up latency, for reference.
//!
//! `cargo run --profile tune -p plant --example wait_overshoot -- [TIMEOUT_US] [N]`
//! (defaults 2200 µs, 200 waits each). The timer slack is set to 1 ns as `plant run`
//! does. Prints p50, p99 and max of (elapsed − timeout) in µs.

use std::time::Duration;

use iceoryx2::prelude::FileDescriptorBased;
use shared::clock::monotonic_ns;
use shared::service::Topic;

fn stats(name: &str, v: &mut [u64]) {
    v.sort_unstable();
    let q = |f: f64| v[((v.len() - 1) as f64 * f) as usize] as f64 / 1e3;
    println!(
        "{name:>16}: overshoot p50 {:8.1} µs  p99 {:8.1} µs  max {:8.1} µs  (n = {})",
        q(0.5),
        q(0.99),
        q(1.0),
        v.len()
    );
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let timeout_us: u64 = args.next().map(|a| a.parse()).transpose()?.unwrap_or(2200);
    let n: usize = args.next().map(|a| a.parse()).transpose()?.unwrap_or(200);
    let timeout_ns = timeout_us * 1000;
    let _ = shared::rt::set_timer_slack_ns(1);
    let inst = format!("overshoot-{}", std::process::id());
    let node = shared::ipc::node("overshoot")?;
    let listener = shared::ipc::listener(&node, &inst, Topic::CommandEvent)?;
    // SAFETY: the listener owns the descriptor and outlives every use here.
    let fd = unsafe { listener.file_descriptor().native_handle() };
    let (mut timed, mut polled, mut slept) = (Vec::new(), Vec::new(), Vec::new());
    for _ in 0..n {
        let t = monotonic_ns();
        let _ = listener.timed_wait(|_| {}, Duration::from_nanos(timeout_ns));
        timed.push((monotonic_ns() - t).saturating_sub(timeout_ns));

        let t = monotonic_ns();
        shared::ipc::poll_readable(fd, timeout_ns);
        let _ = listener.try_wait(|_| {});
        polled.push((monotonic_ns() - t).saturating_sub(timeout_ns));

        let t = monotonic_ns();
        shared::rt::sleep_until(t + timeout_ns);
        slept.push((monotonic_ns() - t).saturating_sub(timeout_ns));
    }
    println!("timeout {timeout_us} µs, no notifier (every wait times out)");
    stats("timed_wait", &mut timed);
    stats("ppoll", &mut polled);
    stats("clock_nanosleep", &mut slept);
    Ok(())
}
