//! `plant run`: the plant process (simulated vessel) on an iceoryx2 instance.

use clap::Args;
use std::time::Duration;

use super::{CliError, VesselArgs};
use crate::inject::Plan;
use crate::process::{self, Pacing, PlantError, PlantSettings};
use shared::config::check_range;
use shared::describe::{self, Role, RunDescription};
use shared::{Scenario, VesselConfig};

/// `plant run` arguments.
#[derive(Debug, Args)]
pub struct RunArgs {
    /// Built-in scenario (dp-calm, dp-disturbed) or a scenario file.
    #[arg(long, default_value = "dp-disturbed")]
    pub scenario: String,
    #[command(flatten)]
    pub vessel: VesselArgs,
    /// Fixed rate (default 100 Hz), real time or lock-step.
    #[command(flatten)]
    pub pacing: shared::rt::PacingArgs,
    /// Deadline after the due time, as a fraction of the period.
    #[arg(long, default_value_t = 0.8, allow_negative_numbers = true)]
    pub deadline_fraction: f64,
    /// Ticks to run (default: the scenario's duration / dt).
    #[arg(long)]
    pub steps: Option<u64>,
    /// Instance name (services dp/<instance>/...).
    #[arg(long, default_value = shared::service::DEFAULT_INSTANCE)]
    pub instance: String,
    /// Consecutive misses before the safe command (rudder 0, thrust 0).
    #[arg(long, default_value_t = 5)]
    pub safe_after: u32,
    /// Seconds tick 0 waits for a controller (and a lock-step tick for its command).
    #[arg(long, default_value_t = 10.0)]
    pub startup_timeout: f64,
    /// CPU, priority, memory locking, busy-polling, report.
    #[command(flatten)]
    pub rt: shared::rt::RtArgs,
    /// Print a progress line.
    #[arg(long)]
    pub progress: bool,
    /// Be a vessel that speaks NMEA: send the sensor sentences here (udp://HOST:PORT;
    /// to a multicast group udp://GROUP:PORT[?iface=A.B.C.D] framed as IEC 61162-450)
    /// instead of publishing states over iceoryx2 (needs --nmea-cmd-in).
    #[arg(
        long,
        value_name = "URL",
        requires = "nmea_cmd_in",
        conflicts_with = "lockstep"
    )]
    pub nmea_out: Option<String>,
    /// Obey ROR/TRC received here (udp://ADDR:PORT) instead of iceoryx2 commands.
    #[arg(long, value_name = "URL", requires = "nmea_out")]
    pub nmea_cmd_in: Option<String>,
    /// Datum of the NMEA vessel's positions (decimal degrees; give the bridge the same).
    #[arg(
        long,
        value_name = "LAT,LON",
        allow_hyphen_values = true,
        default_value = "55.7,12.6"
    )]
    pub nmea_datum: String,
    /// Write the true state per tick (CSV: seq,t_sim,x,y,psi,u,v,r,rudder,thrust) here at
    /// the end: the NMEA vessel's, or the simulated plant's (whose published states are
    /// the scenario's instruments' when it has `[sensors]`).
    #[arg(long, value_name = "FILE")]
    pub truth_out: Option<std::path::PathBuf>,
    /// FAULT INJECTION FOR TESTS: publish a corrupted state at these ticks
    /// (KIND@TICK[,KIND@TICK…]; kinds nan, inf, range, heading, jump, repeat-seq,
    /// old-seq; ticks from 1).
    #[arg(
        long,
        value_name = "KIND@TICK,...",
        help_heading = "Fault injection (tests only)"
    )]
    pub inject_bad: Option<String>,
}

fn udp_addr(arg: &'static str, url: &str) -> Result<String, CliError> {
    match bridge::io::Endpoint::parse(arg, url) {
        Ok(bridge::io::Endpoint::Udp(a)) => Ok(a),
        Ok(_) => Err(CliError::BadInput(format!(
            "{arg}: {url:?} must be udp://HOST:PORT"
        ))),
        Err(e) => Err(CliError::BadInput(e.to_string())),
    }
}

/// `plant run --nmea-out … --nmea-cmd-in …`: the simulated vessel that speaks NMEA.
fn run_vessel(
    a: &RunArgs,
    sc: &Scenario,
    vessel: &shared::VesselConfig,
    period_ns: u64,
    steps: u64,
) -> Result<(), CliError> {
    use crate::nmea_vessel::{self, VesselError, VesselOptions};
    let (Some(out), Some(cmd)) = (&a.nmea_out, &a.nmea_cmd_in) else {
        return Err(CliError::BadInput("--nmea-out needs --nmea-cmd-in".into()));
    };
    let (nmea_out, multicast_iface) = match bridge::io::Endpoint::parse("--nmea-out", out) {
        Ok(bridge::io::Endpoint::UdpMulticast { group, iface }) => (group.to_string(), Some(iface)),
        _ => (udp_addr("--nmea-out", out)?, None),
    };
    let opts = VesselOptions {
        nmea_out,
        multicast_iface,
        cmd_in: udp_addr("--nmea-cmd-in", cmd)?,
        datum: bridge::geo::LatLon::parse(&a.nmea_datum)
            .map_err(|e| CliError::BadInput(e.to_string()))?,
        period_ns,
        steps,
        startup_timeout_ns: (a.startup_timeout * 1e9) as u64,
    };
    let r = nmea_vessel::run(
        sc,
        vessel,
        &opts,
        &crate::tick::MonotonicClock,
        shared::rt::stop::requested,
    );
    match r {
        Ok((summary, truth)) => {
            if let Some(p) = &a.truth_out {
                nmea_vessel::write_truth(p, &truth).map_err(|e| CliError::Failed(e.to_string()))?;
            }
            shared::outln!("{}", serde_json::to_string(&summary).unwrap_or_default());
            Ok(())
        }
        Err(e @ VesselError::Socket { .. }) => Err(CliError::BadInput(e.to_string())),
        Err(e) => Err(CliError::Failed(e.to_string())),
    }
}

/// Runs `plant run`.
pub fn run(a: RunArgs) -> Result<(), CliError> {
    let sc = Scenario::resolve(&a.scenario)?;
    let vessel = a.vessel.load()?;
    shared::service::validate_instance(&a.instance)
        .map_err(|e| CliError::BadInput(e.to_string()))?;
    let dt_s = vessel.units().time_to_si(sc.scenario.dt);
    let pacing = match a.pacing.resolve(100.0, dt_s)? {
        p if p.mode == "lockstep" => Pacing::LockStep,
        p => Pacing::Period(p.period_ns),
    };
    check_range("--deadline-fraction", a.deadline_fraction, 0.0, 1.0, true)?;
    check_range(
        "--startup-timeout (s)",
        a.startup_timeout,
        0.0,
        3600.0,
        true,
    )?;
    a.rt.check()?;
    let steps = a.steps.unwrap_or_else(|| sc.steps());
    check_range("--steps", steps as f64, 1.0, 1e15, false)?;
    let inject_bad = match &a.inject_bad {
        Some(spec) => {
            Some(Plan::parse(spec, steps).map_err(|e| CliError::BadInput(e.to_string()))?)
        }
        None => None,
    };
    let settings = PlantSettings {
        instance: a.instance.clone(),
        pacing,
        deadline_fraction: a.deadline_fraction,
        steps,
        safe_after: a.safe_after.max(1),
        safe_command: [0.0, 0.0],
        startup_timeout: Duration::from_secs_f64(a.startup_timeout),
        busy_poll: a.rt.knobs.busy_poll,
        pre_spin_ns: a.rt.knobs.pre_spin_ns(),
        progress: a.progress,
        inject_bad,
    };
    shared::rt::stop::install();
    let rt = a.rt.apply("plant");
    // The plant owns the clock: wake as close to each due time as the OS allows
    // (Linux's default 50 µs timer slack would add up to 50 µs to every tick).
    if let Err(e) = shared::rt::set_timer_slack_ns(1) {
        shared::errln!("warning: timer slack not reduced: {e}");
    }
    a.rt.write_report(&rt)
        .map_err(|e| CliError::Failed(e.to_string()))?;
    if a.nmea_out.is_some() {
        let Pacing::Period(p) = settings.pacing else {
            return Err(CliError::BadInput(
                "--nmea-out needs a clock, not --lockstep".into(),
            ));
        };
        return run_vessel(&a, &sc, &vessel, p, settings.steps);
    }
    // What this plant runs, for the logger's header (kept published while it runs).
    let _described = describe::publish_or_warn(&description(&a, &sc, &vessel, &settings, rt));
    match process::run(&sc, &vessel, &settings, a.truth_out.is_some()) {
        Ok((s, truth)) => {
            if let Some(p) = &a.truth_out {
                crate::nmea_vessel::write_truth(p, &truth)
                    .map_err(|e| CliError::Failed(e.to_string()))?;
            }
            shared::outln!("{}", serde_json::to_string(&s).unwrap_or_default());
            Ok(())
        }
        // Exit 2 for a busy or incompatible instance, 1 for IPC failures during the run.
        Err(PlantError::Ipc(e)) => Err(e.into()),
        Err(PlantError::Config(e)) => Err(e.into()),
        Err(e) => Err(CliError::Failed(e.to_string())),
    }
}

/// The plant's run description: scenario, vessel, pacing and deadline, real-time
/// settings as applied.
fn description(
    a: &RunArgs,
    sc: &Scenario,
    vessel: &VesselConfig,
    settings: &PlantSettings,
    rt: shared::rt::RtReport,
) -> RunDescription {
    let mode = match settings.pacing {
        Pacing::LockStep => "lockstep",
        Pacing::Period(_) if a.pacing.realtime => "realtime",
        Pacing::Period(_) => "rate",
    };
    let mut d = RunDescription::new(Role::Plant, &settings.instance);
    d.scenario_toml = sc.to_toml_string();
    d.vessel_toml = vessel.to_toml_string();
    d.pacing = Some(settings.pacing_description(mode, settings.steps));
    d.settings = serde_json::json!({
        "startup_timeout_s": a.startup_timeout,
        "busy_poll": settings.busy_poll,
    });
    d.realtime = rt;
    d
}
