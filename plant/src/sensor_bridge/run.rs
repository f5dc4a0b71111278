//! `sensor-bridge run`: the NMEA bridge in place of the simulated plant. The same tick
//! loop as `plant run` (tick-0 handshake, deadline, hold/safe, skipped periods,
//! TickSample) drives [`BridgeSource`]: each tick publishes the state assembled from the
//! NMEA received so far, and sends the controller's command as ROR + TRC.
//!
//! Bad input: malformed or bad-checksum lines are counted and the bridge keeps running;
//! a file that does not exist, a bad datum or a bad option is exit code 2 with the
//! field or path in the message; a runtime failure is exit code 1. A datum far from the
//! fixes is not an error: every sample is flagged `DEGRADED` with the reason
//! `position_far_from_datum`, counted per tick in the stats.
//!
//! At the end the summary (ticks, misses, line counters, commands sent, ticks per
//! flag reason, per-reference counts of the redundant receivers and gyros, NMEA link
//! latency) is printed as one JSON line and, with
//! `--stats-out FILE`, written there (`bench run --bridge` reads it for the report).

use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use bridge::geo::LatLon;
use bridge::io::{Endpoint, IoError, SourceOptions};
use bridge::nmea::line::ChecksumPolicy;
use bridge::source::SourceError as BridgeError;
use bridge::state::reason;
use bridge::{BridgeConfig, NmeaSource, NmeaSourceOptions};
use clap::Args;
use serde_json::json;
use shared::cli::CliError;
use shared::config::check_range;
use shared::describe::{Role, RunDescription};
use shared::{StateSample, VesselConfig};

use crate::bridge_source::BridgeSource;
use crate::process::{self, Pacing, PlantError, PlantSettings};
use crate::source::{SourceError, StateSource};

/// `sensor-bridge run` arguments.
#[derive(Debug, Args)]
pub struct RunArgs {
    /// NMEA input: udp://ADDR:PORT (listen), tcp://HOST:PORT (connect),
    /// serial:DEVICE[?baud=N] (8N1, 4800 baud by default) or file:PATH. Repeatable (at
    /// most 8): redundant receivers and gyros on several ports are told apart by input
    /// and talker ID.
    #[arg(long, value_name = "URL", required = true)]
    pub nmea_in: Vec<String>,
    /// Redundant receivers: one farther than this (m) from the others is rejected, in
    /// [0.1, 10000].
    #[arg(long, value_name = "M", allow_negative_numbers = true)]
    pub position_reject_m: Option<f64>,
    /// Redundant gyros: two farther apart than this (deg) disagree (flagged); with three
    /// or more, one this far from the median is rejected, in [0.1, 90].
    #[arg(long, value_name = "DEG", allow_negative_numbers = true)]
    pub heading_disagree_deg: Option<f64>,
    /// Replay speed of a file input (1 = recorded pace), in (0, 1000000].
    #[arg(long, default_value_t = 1.0, allow_negative_numbers = true)]
    pub replay_speed: f64,
    /// Where ROR + TRC go: udp://HOST:PORT.
    #[arg(long, value_name = "URL")]
    pub commands_out: String,
    /// Serve own-ship RMC + HDT (10 Hz, usable states only) to any number of TCP clients
    /// on tcp://ADDR:PORT (chart plotters use 10110); never blocks the tick loop.
    #[arg(long, value_name = "URL")]
    pub nmea_serve: Option<String>,
    /// Datum of the local frame, decimal degrees (default: the first valid fix).
    #[arg(long, value_name = "LAT,LON", allow_hyphen_values = true)]
    pub datum: Option<String>,
    /// Tick rate (Hz), in (0, 100000].
    #[arg(long, default_value_t = 10.0, allow_negative_numbers = true)]
    pub rate_hz: f64,
    /// Ticks to run (tick 0 included; default: until stopped, or the end of a file).
    #[arg(long)]
    pub steps: Option<u64>,
    /// Instance name (services dp/<instance>/...).
    #[arg(long, default_value = shared::service::DEFAULT_INSTANCE)]
    pub instance: String,
    /// Vessel file (TOML): actuator limits, and the thrust map (±max_thrust = ±100 %).
    #[arg(long, value_name = "FILE")]
    pub vessel: Option<PathBuf>,
    /// Deadline after the due time, as a fraction of the period.
    #[arg(long, default_value_t = 0.8, allow_negative_numbers = true)]
    pub deadline_fraction: f64,
    /// Consecutive misses before the safe command (rudder 0, thrust 0).
    #[arg(long, default_value_t = 5)]
    pub safe_after: u32,
    /// Hold limit (s of the bridge's clock): how long the controller's orders are passed
    /// on while no state is usable (VALID); then the safe orders (rudder 0, thrust 0)
    /// until one is, in [0.1, 600].
    #[arg(long, default_value_t = 2.0, allow_negative_numbers = true)]
    pub hold_limit: f64,
    /// Seconds tick 0 waits for a controller.
    #[arg(long, default_value_t = 10.0, allow_negative_numbers = true)]
    pub startup_timeout: f64,
    /// Accept sentences without a `*hh` checksum.
    #[arg(long)]
    pub accept_missing_checksum: bool,
    /// CPU, priority, memory locking, busy-polling, report.
    #[command(flatten)]
    pub rt: shared::rt::RtArgs,
    /// Write the run's summary (JSON) here.
    #[arg(long, value_name = "FILE")]
    pub stats_out: Option<PathBuf>,
    /// Print a progress line.
    #[arg(long)]
    pub progress: bool,
}

/// Set when a file input has been read to its end and handed over: the loop stops.
static INPUT_DONE: AtomicBool = AtomicBool::new(false);

fn stop() -> bool {
    shared::rt::stop::requested() || INPUT_DONE.load(Ordering::Relaxed)
}

/// The bridge source with the run's bookkeeping: ticks per flag reason, end of file.
struct Counted {
    inner: BridgeSource,
    by_reason: [u64; reason::COUNT],
    degraded: u64,
    invalid: u64,
    ticks: u64,
}

impl StateSource for Counted {
    fn state(&mut self, seq: u64, now_ns: u64) -> Result<StateSample, SourceError> {
        // Read before draining: everything the reader handed over is then applied.
        let finished = self.inner.nmea.input_finished();
        let s = self.inner.state(seq, now_ns)?;
        let a = self.inner.nmea.assessment();
        for (i, n) in self.by_reason.iter_mut().enumerate() {
            *n += u64::from(a.reasons & (1 << i) != 0);
        }
        use shared::sample::state_flags as f;
        self.degraded += u64::from(s.flags & f::DEGRADED != 0);
        self.invalid += u64::from(s.flags & f::VALID == 0);
        self.ticks += 1;
        if finished {
            INPUT_DONE.store(true, Ordering::Relaxed);
        }
        Ok(s)
    }

    fn apply(&mut self, command: [f64; 2]) -> Result<[f64; 2], SourceError> {
        self.inner.apply(command)
    }
}

fn bad(e: impl std::fmt::Display) -> CliError {
    CliError::BadInput(e.to_string())
}

/// Runs `sensor-bridge run`.
pub fn run(a: RunArgs) -> Result<(), CliError> {
    check_range("--replay-speed", a.replay_speed, 0.0, 1e6, true)?;
    check_range("--rate-hz", a.rate_hz, 0.0, 100_000.0, true)?;
    check_range("--deadline-fraction", a.deadline_fraction, 0.0, 1.0, true)?;
    check_range("--hold-limit (s)", a.hold_limit, 0.1, 600.0, false)?;
    check_range(
        "--startup-timeout (s)",
        a.startup_timeout,
        0.0,
        3600.0,
        true,
    )?;
    a.rt.check()?;
    shared::service::validate_instance(&a.instance).map_err(bad)?;
    if let Some(n) = a.steps {
        check_range("--steps", n as f64, 1.0, 1e15, false)?;
    }
    let datum = a
        .datum
        .as_deref()
        .map(LatLon::parse)
        .transpose()
        .map_err(bad)?;
    let (nmea_in, inputs) = Endpoint::parse_list("--nmea-in", &a.nmea_in).map_err(bad)?;
    let commands_out = Endpoint::parse("--commands-out", &a.commands_out).map_err(bad)?;
    let nmea_serve = a
        .nmea_serve
        .as_deref()
        .map(|u| Endpoint::parse("--nmea-serve", u))
        .transpose()
        .map_err(bad)?;
    let vessel = match &a.vessel {
        Some(p) => VesselConfig::load(p)?,
        None => VesselConfig::mariner(),
    };
    let mut config = BridgeConfig {
        thrust: bridge::config::ThrustMap::full_scale(vessel.limits.max_thrust),
        hold_limit_s: a.hold_limit,
        ..BridgeConfig::default()
    };
    if let Some(m) = a.position_reject_m {
        config.position.reject_m = m;
    }
    if let Some(d) = a.heading_disagree_deg {
        config.heading.disagree_deg = d;
    }
    // Refused here (exit 2, the field and its range named) before anything is opened.
    config.validate().map_err(bad)?;
    let opts = NmeaSourceOptions {
        nmea_in,
        also_in: inputs,
        commands_out: Some(commands_out),
        datum,
        config,
        source: SourceOptions {
            replay_speed: a.replay_speed,
            policy: if a.accept_missing_checksum {
                ChecksumPolicy::AcceptMissing
            } else {
                ChecksumPolicy::Require
            },
            ..SourceOptions::default()
        },
        talker: *b"AG",
    };
    shared::rt::stop::install();
    let nmea = NmeaSource::open(opts, shared::clock::monotonic_ns()).map_err(|e| match e {
        BridgeError::Io(IoError::Open { .. })
        | BridgeError::Io(IoError::Serial { .. })
        | BridgeError::Io(IoError::CommandsNotUdp)
        | BridgeError::Config(_) => bad(&e),
        // A socket that cannot be bound (address in use, bad host) is a bad argument too.
        BridgeError::Io(IoError::Socket { .. }) => bad(&e),
        other => CliError::Failed(other.to_string()),
    })?;
    let mut nmea = nmea;
    if let Some(ep) = &nmea_serve {
        nmea.serve(bridge::serve::NmeaServer::bind(ep).map_err(bad)?);
    }
    let mut source = Counted {
        inner: BridgeSource::new(nmea, vessel.clone()),
        by_reason: [0; reason::COUNT],
        degraded: 0,
        invalid: 0,
        ticks: 0,
    };
    let settings = PlantSettings {
        instance: a.instance.clone(),
        pacing: Pacing::Period((1e9 / a.rate_hz) as u64),
        deadline_fraction: a.deadline_fraction,
        steps: a.steps.unwrap_or(u64::MAX),
        safe_after: a.safe_after.max(1),
        safe_command: [0.0, 0.0],
        startup_timeout: Duration::from_secs_f64(a.startup_timeout),
        busy_poll: a.rt.knobs.busy_poll,
        pre_spin_ns: a.rt.knobs.pre_spin_ns(),
        progress: a.progress,
        inject_bad: None,
    };
    let rt = a.rt.apply("sensor-bridge");
    if let Err(e) = shared::rt::set_timer_slack_ns(1) {
        shared::errln!("warning: timer slack not reduced: {e}");
    }
    a.rt.write_report(&rt)
        .map_err(|e| CliError::Failed(e.to_string()))?;
    // What this bridge runs, for the logger's header (kept published while it runs):
    // without it a run started by hand was reported as lock-step with no deadline.
    let _described = shared::describe::publish_or_warn(&description(&a, &vessel, &settings, rt));
    let result = process::run_source(&mut source, &settings, stop);
    let nmea = &source.inner.nmea;
    let (received, handoff_dropped) = nmea.received_and_dropped();
    let (sent, send_failed) = nmea.commands_sent_and_dropped();
    let names = reason::names(u32::MAX);
    let by_reason: serde_json::Map<String, serde_json::Value> = names
        .iter()
        .zip(source.by_reason)
        .map(|(n, c)| (n.to_string(), json!(c)))
        .collect();
    let summary = json!({
        "ticks": result.as_ref().ok(),
        "state_ticks": source.ticks,
        "degraded_ticks": source.degraded,
        "invalid_ticks": source.invalid,
        "ticks_by_reason": by_reason,
        "lines": nmea.counters(),
        "lines_per_input": nmea.counters_per_input(),
        "references": nmea.references(),
        "sentences_received": received,
        "handoff_dropped": handoff_dropped,
        "commands_sent": sent,
        "commands_not_sent": send_failed,
        "reference_lost": nmea.reference_lost(),
        "nmea_serve": nmea.serve_stats(),
        "nmea_link_ns": nmea.link(),
        "nmea_link_measures": "one way, vessel send (CLOCK_MONOTONIC in $PDPTS) to the bridge reader's parse, same host",
    });
    let text = summary.to_string();
    if let Some(p) = &a.stats_out {
        std::fs::write(p, &text)
            .map_err(|e| CliError::Failed(format!("cannot write {}: {e}", p.display())))?;
    }
    match result {
        Ok(_) => {
            shared::outln!("{text}");
            Ok(())
        }
        Err(PlantError::Ipc(e)) => Err(CliError::BadInput(e.to_string())),
        Err(PlantError::Config(e)) => Err(e.into()),
        Err(e) => Err(CliError::Failed(e.to_string())),
    }
}

/// The bridge's run description: its clock and deadline, the vessel file, its NMEA
/// endpoints and datum, the real-time settings as applied. No scenario: the controller's
/// description carries it (the logger takes the scenario from there).
fn description(
    a: &RunArgs,
    vessel: &VesselConfig,
    settings: &PlantSettings,
    rt: shared::rt::RtReport,
) -> RunDescription {
    let mut d = RunDescription::new(Role::Bridge, &settings.instance);
    d.vessel_toml = vessel.to_toml_string();
    d.pacing = Some(settings.pacing_description("rate", a.steps.unwrap_or(0)));
    d.settings = json!({
        "nmea_in": match a.nmea_in.as_slice() {
            [one] => json!(one),
            more => json!(more),
        },
        "position_reject_m": a.position_reject_m,
        "heading_disagree_deg": a.heading_disagree_deg,
        "commands_out": a.commands_out,
        "nmea_serve": a.nmea_serve,
        "datum": a.datum,
        "replay_speed": a.replay_speed,
        "startup_timeout_s": a.startup_timeout,
        "hold_limit_s": a.hold_limit,
        "busy_poll": settings.busy_poll,
    });
    d.realtime = rt;
    d
}
