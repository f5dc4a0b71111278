//! The plant's command-wait overshoot as recorded in a run log: for every missed tick
//! whose state was published before its deadline, `wait_end_ns − deadline_ns` (how far
//! the plant's wait overslept the deadline), and the skipped periods.
//!
//! `cargo run --profile tune -p bench --example wait_overshoot_log -- out/run/run.dplog`

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let path = std::env::args()
        .nth(1)
        .ok_or("usage: wait_overshoot_log RUN.dplog")?;
    let log = bench::recorder::read_log(std::path::Path::new(&path))?;
    let mut v: Vec<u64> = log
        .ticks
        .iter()
        .filter(|t| t.outcome != shared::sample::outcome::IN_TIME && t.state_pub_ns < t.deadline_ns)
        .map(|t| t.wait_end_ns.saturating_sub(t.deadline_ns))
        .collect();
    v.sort_unstable();
    let skipped: u64 = log.ticks.iter().map(|t| t.skipped_before).sum();
    println!("ticks {}, skipped periods {skipped}", log.ticks.len());
    if v.is_empty() {
        println!("no missed tick waited for its deadline");
        return Ok(());
    }
    let q = |f: f64| v[((v.len() - 1) as f64 * f) as usize] as f64 / 1e3;
    println!(
        "wait overshoot past the deadline (missed ticks, n = {}): p50 {:.1} µs, p90 {:.1} µs, p99 {:.1} µs, max {:.1} µs",
        v.len(),
        q(0.5),
        q(0.9),
        q(0.99),
        q(1.0)
    );
    Ok(())
}
