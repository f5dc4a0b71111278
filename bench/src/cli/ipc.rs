//! `bench ipc`: state → command round trips over iceoryx2 (busy-poll and event wake-up),
//! UDP on loopback and a Unix datagram socket, interleaved (see [`crate::ipc`]); and
//! `bench ipc-echo`, its peer process (launcher use).

use clap::Args;
use std::path::PathBuf;

use super::CliError;
use crate::ipc::{self, IpcReport, RoundTrip, TRANSPORTS};
use shared::config::check_range;

/// `bench ipc` arguments.
#[derive(Debug, Args)]
pub struct IpcArgs {
    /// Round trips measured per transport (1..=10000000), after a warm-up batch each.
    #[arg(long, default_value_t = 20_000)]
    pub samples: u64,
    /// A pause before each request, µs (0..=100000): with a pause both sides are asleep
    /// when the request comes, as in the control loop (whose period is 1–5 ms);
    /// without it the round trips run back to back and the event wake-up's drain may
    /// find the answer already there.
    #[arg(long, default_value_t = 0)]
    pub gap_us: u64,
    /// With `--rt-priority`: both sides run SCHED_FIFO at that priority, pinned to
    /// CPUs 0 and 1.
    #[command(flatten)]
    pub rt: shared::rt::RtPriority,
    /// Print JSON.
    #[arg(long)]
    pub json: bool,
}

/// `bench ipc-echo` arguments (started by `bench ipc`).
#[derive(Debug, Args)]
pub struct EchoArgs {
    /// iceoryx2 instance.
    #[arg(long)]
    pub instance: String,
    /// The measuring side's UDP port on 127.0.0.1.
    #[arg(long)]
    pub udp_port: u16,
    /// Directory of the Unix sockets.
    #[arg(long)]
    pub dir: PathBuf,
    /// SCHED_FIFO (pinned to CPU 1).
    #[command(flatten)]
    pub rt: shared::rt::RtPriority,
}

fn failed(e: ipc::IpcBenchError) -> CliError {
    CliError::Failed(e.to_string())
}

fn row(name: &str, r: &RoundTrip) {
    println!(
        "| {name} | {} | {} | {} | {} | {} |",
        r.p50, r.p90, r.p99, r.p999, r.max
    );
}

fn print(r: &IpcReport) {
    println!(
        "bench ipc: {} round trips per transport ({} B → {} B), batches of {}, a {} µs pause before each, load {:.2}",
        r.samples,
        r.request_bytes,
        r.answer_bytes,
        r.batch,
        r.gap_us,
        r.loadavg_1m.unwrap_or(f64::NAN)
    );
    println!("| transport (ns) | p50 | p90 | p99 | p99.9 | max |");
    println!("|---|---|---|---|---|---|");
    for (name, rt) in TRANSPORTS.iter().zip([
        &r.iceoryx2_busy,
        &r.udp_busy,
        &r.iceoryx2_event,
        &r.udp,
        &r.uds,
    ]) {
        row(name, rt);
    }
    println!(
        "busy vs busy: udp_busy / iceoryx2_busy {:.1}x at p50, {:.1}x at p99",
        r.busy_udp_over_iceoryx2_p50, r.busy_udp_over_iceoryx2_p99
    );
    println!(
        "blocking vs blocking: iceoryx2_event / uds {:.2}x, iceoryx2_event / udp {:.2}x at p50",
        r.event_over_uds_p50, r.event_over_udp_p50
    );
}

/// Runs `bench ipc`.
pub fn run(a: IpcArgs) -> Result<(), CliError> {
    check_range("--samples", a.samples as f64, 1.0, 1e7, false)?;
    check_range("--gap-us", a.gap_us as f64, 0.0, 1e5, false)?;
    a.rt.check()?;
    let r = ipc::run(a.samples, a.gap_us, a.rt.rt_priority).map_err(failed)?;
    if a.json {
        let text = serde_json::to_string_pretty(&r).map_err(|e| CliError::Failed(e.to_string()))?;
        println!("{text}");
    } else {
        print(&r);
    }
    Ok(())
}

/// Runs `bench ipc-echo`.
pub fn echo(a: EchoArgs) -> Result<(), CliError> {
    shared::service::validate_instance(&a.instance)
        .map_err(|e| CliError::BadInput(e.to_string()))?;
    a.rt.check()?;
    ipc::echo(&a.instance, a.udp_port, &a.dir, a.rt.rt_priority).map_err(failed)
}
