//! `bench core`: the controller core's stage times, allocations and distance from its
//! arithmetic floor, in process (see [`crate::core`]).

use clap::Args;
use std::path::PathBuf;

use super::CliError;
use crate::core::{self, CoreReport, Stats};
use controller::arma::ArmaConfig;
use shared::config::check_range;
use shared::{Scenario, VesselConfig};

/// `bench core` arguments.
#[derive(Debug, Args)]
pub struct CoreArgs {
    /// Built-in scenario name (dp-calm, dp-disturbed) or a scenario file; restarted as
    /// often as needed.
    #[arg(long, default_value = "dp-disturbed")]
    pub scenario: String,
    /// Steady-state steps to measure (1..=100000000).
    #[arg(long, default_value_t = 100_000)]
    pub steps: u64,
    /// Vessel file; the built-in Mariner if omitted.
    #[arg(long, value_name = "FILE")]
    pub vessel: Option<PathBuf>,
    /// ARMA controller configuration (TOML, as `controller run --config`); defaults if
    /// omitted.
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
    /// With `--rt-priority`: the measuring thread runs SCHED_FIFO at that priority,
    /// pinned to CPU 0, as the controller process does (keeps other work on the machine
    /// from preempting it).
    #[command(flatten)]
    pub rt: shared::rt::RtPriority,
    /// Busy-wait this many µs before each step (0..=100000), as a controller that
    /// busy-polls for a state due every so often: measures the core after its working set
    /// has had that long to go cold. 0: steps back to back.
    #[arg(long, value_name = "US", default_value_t = 0)]
    pub gap_us: u64,
    /// Rehearse the keeper's last step once just before each step (after the gap), as
    /// the controller's pre-spin does (`--pre-spin-us`).
    #[arg(long)]
    pub rehearse: bool,
    /// Print JSON.
    #[arg(long)]
    pub json: bool,
}

fn row(name: &str, s: &Stats) {
    println!(
        "| {name} | {} | {} | {} | {} | {} | {:.0} |",
        s.p50, s.p90, s.p99, s.p999, s.max, s.mean
    );
}

fn print(r: &CoreReport) {
    println!(
        "bench core: {} steps of {} ({} episodes), ControllerTick::on_state with the observer, kernels {}, load {:.2}",
        r.steps,
        r.scenario,
        r.episodes,
        r.kernel_path,
        r.loadavg_1m.unwrap_or(f64::NAN)
    );
    if r.gap_us > 0 || r.rehearsed {
        println!(
            "pacing: a {} µs busy wait before each step{}",
            r.gap_us,
            if r.rehearsed {
                ", then a rehearsal of the last step"
            } else {
                ""
            }
        );
    }
    println!("| stage (ns) | p50 | p90 | p99 | p99.9 | max | mean |");
    println!("|---|---|---|---|---|---|---|");
    row("observe", &r.observe);
    row("train", &r.train);
    row("predict", &r.predict);
    row("optimise", &r.optimise);
    row("core", &r.core);
    match r.allocations_per_step {
        Some(a) => println!("allocations per step: {a}"),
        None => println!("allocations per step: not counted (no counting allocator)"),
    }
    println!(
        "arithmetic: {} flop/step (observer {}, train {}, predict {}, optimise {}; {} tanh at {}, {} atanh at {} flop)",
        r.flops_per_step,
        r.flops.observe,
        r.flops.train,
        r.flops.predict,
        r.flops.optimise,
        r.flops.tanh,
        core::TANH_FLOPS,
        r.flops.atanh,
        core::ATANH_FLOPS
    );
    match r.rates.peak_fma_gflops {
        Some(g) => println!(
            "peak rate: {g:.2} Gflop/s (10 independent AVX2 FMA chains); scalar {:.2} Gflop/s; clock read {:.1} ns, CPU clock read {:.0} ns (twice a step, outside the core)",
            r.rates.scalar_gflops, r.rates.clock_ns, r.rates.cpu_clock_ns
        ),
        None => println!(
            "peak rate: no AVX2/FMA; scalar {:.2} Gflop/s; clock read {:.1} ns, CPU clock read {:.0} ns (twice a step, outside the core)",
            r.rates.scalar_gflops, r.rates.clock_ns, r.rates.cpu_clock_ns
        ),
    }
    println!(
        "floor {:.0} ns ({} flop at {:.2} Gflop/s); core p50 / floor = {:.1}; stage timing costs {:.0} ns/step; the pre-spin's rehearsal {:.0} ns (caches warm)",
        r.floor_ns,
        r.flops_per_step,
        r.floor_gflops,
        r.ratio_p50_to_floor,
        r.instrumentation_ns_per_step,
        r.rehearse_ns
    );
}

/// Runs `bench core`.
pub fn run(a: CoreArgs) -> Result<(), CliError> {
    check_range("--steps", a.steps as f64, 1.0, 1e8, false)?;
    check_range("--gap-us", a.gap_us as f64, 0.0, 1e5, false)?;
    let sc = Scenario::resolve(&a.scenario)?;
    let vessel = match &a.vessel {
        Some(p) => VesselConfig::load(p)?,
        None => VesselConfig::mariner(),
    };
    let cfg = match &a.config {
        Some(p) => controller::cli::load_config(p)?,
        // As `controller run` without `--config`: the scenario's cost weights.
        None => ArmaConfig {
            weights: controller::cost::CostWeights::for_scenario(&sc),
            ..ArmaConfig::default()
        },
    };
    a.rt.check()?;
    if let Some(p) = a.rt.rt_priority {
        let rt = shared::rt::apply("bench-core", Some(0), Some(p), false, false);
        eprintln!(
            "real-time settings: {}",
            serde_json::to_string(&rt).unwrap_or_default()
        );
    }
    let pacing = core::Pacing {
        gap_us: a.gap_us,
        rehearse: a.rehearse,
    };
    let r = core::run(&sc, &vessel, &cfg, a.steps, pacing).map_err(|e| match e {
        crate::sim::RunError::Config(c) => CliError::from(c),
        e => CliError::Failed(e.to_string()),
    })?;
    if a.json {
        let text = serde_json::to_string_pretty(&r).map_err(|e| CliError::Failed(e.to_string()))?;
        println!("{text}");
    } else {
        print(&r);
    }
    Ok(())
}
