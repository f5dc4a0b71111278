//! What reading the preemption evidence costs: `N` [`Probe::mark`] calls, timed.
//!
//! `cargo run --release -p controller --example preempt_cost -- [N]`

use controller::preempt::Probe;
use shared::clock::monotonic_ns;

fn main() {
    let n: u64 = std::env::args()
        .nth(1)
        .and_then(|a| a.parse().ok())
        .unwrap_or(100_000);
    let p = Probe::new();
    let mut costs: Vec<u64> = Vec::with_capacity(n as usize);
    for _ in 0..n {
        let t = monotonic_ns();
        std::hint::black_box(p.mark());
        costs.push(monotonic_ns() - t);
    }
    costs.sort_unstable();
    let q = |f: f64| costs[((costs.len() - 1) as f64 * f) as usize] as f64 / 1e3;
    println!(
        "Probe::mark (schedstat pread + getrusage), n = {n}: p50 {:.2} µs, p99 {:.2} µs, max {:.2} µs; evidence bits {}",
        q(0.5),
        q(0.99),
        q(1.0),
        p.evidence()
    );
}
