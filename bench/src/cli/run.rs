//! `bench run`: the product's main job — plant, controller and logger as separate
//! processes over iceoryx2 on a fresh instance, then the latency and station-keeping
//! report. Also the `plant` / `controller` pass-through subcommands the launcher uses
//! to start its children.

use clap::Args;
use std::path::PathBuf;
use std::time::Duration;

use super::CliError;
use crate::launcher::{self, Proc};
use crate::recorder::{Header, Knob, RealtimeSettings};
use shared::config::check_range;
use shared::rt::RtReport;
use shared::Scenario;

/// Which controller the controller process runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum RunController {
    /// ARMA-FLN predictor + optimiser.
    Arma,
    /// Conventional PID.
    Pid,
}

/// `bench run` arguments.
#[derive(Debug, Args)]
pub struct RunArgs {
    /// Built-in scenario name (dp-calm, dp-disturbed) or a scenario file.
    #[arg(long, default_value = "dp-disturbed")]
    pub scenario: String,
    /// Fixed tick rate (Hz); the default mode, at 200 Hz.
    #[arg(long, conflicts_with_all = ["realtime", "lockstep"], allow_negative_numbers = true)]
    pub rate_hz: Option<f64>,
    /// Real time: one tick per dt of simulated time.
    #[arg(long, conflicts_with = "lockstep")]
    pub realtime: bool,
    /// Lock-step: no clock, the plant waits for each command.
    #[arg(long)]
    pub lockstep: bool,
    /// Wall-clock duration (s); the number of ticks is rate × duration.
    #[arg(long, conflicts_with = "steps", allow_negative_numbers = true)]
    pub duration: Option<f64>,
    /// Number of ticks (default: the scenario's duration / dt).
    #[arg(long)]
    pub steps: Option<u64>,
    /// Controller.
    #[arg(long, value_enum, default_value_t = RunController::Arma)]
    pub controller: RunController,
    /// Horizon of the ARMA controller.
    #[arg(long)]
    pub horizon: Option<usize>,
    /// Deadline as a fraction of the period.
    #[arg(long, default_value_t = 0.8, allow_negative_numbers = true)]
    pub deadline_fraction: f64,
    /// Vessel file for plant, controller and report; the built-in Mariner if omitted.
    #[arg(long, value_name = "FILE")]
    pub vessel: Option<PathBuf>,
    /// Output directory (run log, report, plots).
    #[arg(long, default_value = "out/run")]
    pub out: PathBuf,
    /// Instance name (default: unique per run).
    #[arg(long)]
    pub instance: Option<String>,
    /// Pin the plant to this CPU.
    #[arg(long)]
    pub cpu_plant: Option<usize>,
    /// Pin the controller to this CPU.
    #[arg(long)]
    pub cpu_controller: Option<usize>,
    /// SCHED_FIFO priority for plant and controller (1-99).
    #[arg(long)]
    pub rt_priority: Option<i32>,
    /// mlockall in plant and controller.
    #[arg(long)]
    pub mlock: bool,
    /// Busy-poll in the controller (and the plant's command wait).
    #[arg(long)]
    pub busy_poll: bool,
    /// Print the report as JSON.
    #[arg(long)]
    pub json: bool,
}

fn knob<T: std::fmt::Display>(r: &Option<Result<T, String>>) -> Knob {
    match r {
        None => Knob::default(),
        Some(Ok(v)) => Knob::applied(v.to_string()),
        Some(Err(e)) => Knob::refused(e.clone()),
    }
}

fn read_rt(path: &std::path::Path) -> Option<RtReport> {
    serde_json::from_str(&std::fs::read_to_string(path).ok()?).ok()
}

/// The real-time settings as the two processes reported them.
fn realtime_settings(
    plant: Option<RtReport>,
    ctl: Option<RtReport>,
    busy: bool,
) -> RealtimeSettings {
    let both = |f: &dyn Fn(&RtReport) -> Knob| -> Knob {
        let p = plant.as_ref().map(f).unwrap_or_default();
        let c = ctl.as_ref().map(f).unwrap_or_default();
        match (p.requested, c.requested) {
            (false, false) => Knob::default(),
            _ if p.applied && c.applied => {
                Knob::applied(format!("plant {}, controller {}", p.detail, c.detail))
            }
            _ => Knob::refused(format!(
                "plant: {}; controller: {}",
                p.summary(),
                c.summary()
            )),
        }
    };
    RealtimeSettings {
        pinned: both(&|r| knob(&r.pinned)),
        fifo: both(&|r| knob(&r.fifo)),
        mlock: both(&|r| {
            knob(
                &r.mlock
                    .as_ref()
                    .map(|x| x.as_ref().map(|_| "mlockall").map_err(|e| e.clone())),
            )
        }),
        busy_poll: if busy {
            Knob::applied("controller")
        } else {
            Knob::default()
        },
    }
}

/// Runs `bench run`.
pub fn run(a: RunArgs) -> Result<(), CliError> {
    let sc = Scenario::resolve(&a.scenario)?;
    let vessel = match &a.vessel {
        Some(p) => shared::VesselConfig::load(p)?,
        None => shared::VesselConfig::mariner(),
    };
    let dt_s = vessel.units().time_to_si(sc.scenario.dt);
    let (mode, period_ns, pacing): (&str, u64, Vec<String>) = if a.lockstep {
        ("lockstep", 0, vec!["--lockstep".into()])
    } else if a.realtime {
        ("realtime", (dt_s * 1e9) as u64, vec!["--realtime".into()])
    } else {
        let hz = a.rate_hz.unwrap_or(200.0);
        check_range("--rate-hz", hz, 0.0, 100_000.0, true)?;
        (
            "rate",
            (1e9 / hz) as u64,
            vec!["--rate-hz".into(), hz.to_string()],
        )
    };
    check_range("--deadline-fraction", a.deadline_fraction, 0.0, 1.0, true)?;
    let steps = match (a.steps, a.duration) {
        (Some(n), _) => n,
        (None, Some(d)) => {
            check_range("--duration (s)", d, 0.0, 86_400.0, true)?;
            if period_ns == 0 {
                return Err(CliError::BadInput(
                    "--duration needs a clock: use --steps with --lockstep".into(),
                ));
            }
            (d * 1e9 / period_ns as f64).round().max(1.0) as u64
        }
        (None, None) => sc.steps(),
    };
    let instance = a
        .instance
        .clone()
        .unwrap_or_else(|| launcher::unique_instance("run"));
    shared::service::validate_instance(&instance).map_err(|e| CliError::BadInput(e.to_string()))?;
    std::fs::create_dir_all(&a.out)
        .map_err(|e| CliError::Failed(format!("cannot create {}: {e}", a.out.display())))?;
    let out = a.out.clone();
    let io = |e: std::io::Error| CliError::Failed(e.to_string());
    for f in ["run.dplog", "rt-plant.json", "rt-controller.json"] {
        let _ = std::fs::remove_file(out.join(f));
    }
    let ctl_name = match a.controller {
        RunController::Arma => "arma",
        RunController::Pid => "pid",
    };
    // Header (the real-time settings are filled in after the run from what the processes report).
    let mut header = Header::new(&instance);
    header.scenario_toml = sc.to_toml_string();
    header.controller = ctl_name.into();
    header.mode = mode.into();
    header.period_ns = period_ns;
    header.deadline_ns = (period_ns as f64 * a.deadline_fraction) as u64;
    header.steps_planned = steps;
    header.config = serde_json::json!({
        "horizon": a.horizon, "deadline_fraction": a.deadline_fraction,
        "cpu_plant": a.cpu_plant, "cpu_controller": a.cpu_controller,
        "rt_priority": a.rt_priority, "mlock": a.mlock, "busy_poll": a.busy_poll,
        "vessel_toml": vessel.to_toml_string(),
    })
    .to_string();
    let header_path = out.join("header.json");
    std::fs::write(
        &header_path,
        serde_json::to_string_pretty(&header).unwrap_or_default(),
    )
    .map_err(io)?;
    let s = |v: &str| v.to_string();
    let rate_hz = if period_ns == 0 {
        1000.0
    } else {
        1e9 / period_ns as f64
    };
    // 1. Logger, and wait until it is subscribed (it creates the log then).
    let mut logger = Proc::spawn(
        "logger",
        &[
            s("--instance"),
            instance.clone(),
            s("--out"),
            launcher::log_path(&out).display().to_string(),
            s("--header"),
            header_path.display().to_string(),
            s("--rate-hz"),
            rate_hz.to_string(),
        ],
        &out,
    )
    .map_err(io)?;
    if !launcher::wait_for_file(&launcher::log_path(&out), Duration::from_secs(10)) {
        logger.stop(Duration::ZERO);
        return Err(CliError::Failed(format!(
            "the logger did not start; see {}",
            out.join("logger.err").display()
        )));
    }
    // 2. Controller.
    let mut ctl_args = vec![
        s("run"),
        s("--instance"),
        instance.clone(),
        s("--scenario"),
        a.scenario.clone(),
        s("--controller"),
        s(ctl_name),
        s("--rt-report"),
        out.join("rt-controller.json").display().to_string(),
    ];
    if let Some(h) = a.horizon {
        ctl_args.extend([s("--horizon"), h.to_string()]);
    }
    if let Some(v) = &a.vessel {
        ctl_args.extend([s("--vessel"), v.display().to_string()]);
    }
    if let Some(c) = a.cpu_controller {
        ctl_args.extend([s("--cpu"), c.to_string()]);
    }
    if let Some(p) = a.rt_priority {
        ctl_args.extend([s("--rt-priority"), p.to_string()]);
    }
    if a.mlock {
        ctl_args.push(s("--mlock"));
    }
    if a.busy_poll {
        ctl_args.push(s("--busy-poll"));
    }
    let mut controller = Proc::spawn("controller", &ctl_args, &out).map_err(io)?;
    // 3. Plant (its tick 0 waits for the controller).
    let mut plant_args = vec![
        s("run"),
        s("--instance"),
        instance.clone(),
        s("--scenario"),
        a.scenario.clone(),
        s("--steps"),
        steps.to_string(),
        s("--deadline-fraction"),
        a.deadline_fraction.to_string(),
        s("--rt-report"),
        out.join("rt-plant.json").display().to_string(),
        s("--progress"),
    ];
    plant_args.extend(pacing);
    if let Some(v) = &a.vessel {
        plant_args.extend([s("--vessel"), v.display().to_string()]);
    }
    if let Some(c) = a.cpu_plant {
        plant_args.extend([s("--cpu"), c.to_string()]);
    }
    if let Some(p) = a.rt_priority {
        plant_args.extend([s("--rt-priority"), p.to_string()]);
    }
    if a.mlock {
        plant_args.push(s("--mlock"));
    }
    if a.busy_poll {
        plant_args.push(s("--busy-poll"));
    }
    eprintln!(
        "bench run: {} on {} ({mode}{}), {steps} ticks, instance {instance}, pids logger {} controller {}",
        ctl_name,
        sc.scenario.name,
        if period_ns > 0 { format!(" at {rate_hz:.0} Hz") } else { String::new() },
        logger.pid(),
        controller.pid()
    );
    let mut plant = Proc::spawn("plant", &plant_args, &out).map_err(io)?;
    let budget = Duration::from_nanos(period_ns.saturating_mul(steps).saturating_mul(3))
        + Duration::from_secs(60);
    let plant_code = plant
        .wait_for(budget)
        .unwrap_or_else(|| plant.stop(Duration::ZERO));
    let ctl_code = controller.stop(Duration::from_secs(5));
    let log_code = logger.stop(Duration::from_secs(5));
    if plant_code != 0 {
        return Err(CliError::Failed(format!(
            "the plant exited with code {plant_code} (controller {ctl_code}, logger {log_code}); see {}",
            out.display()
        )));
    }
    let rt = realtime_settings(
        read_rt(&out.join("rt-plant.json")),
        read_rt(&out.join("rt-controller.json")),
        a.busy_poll,
    );
    std::fs::write(
        out.join("realtime.json"),
        serde_json::to_string_pretty(&rt).unwrap_or_default(),
    )
    .map_err(io)?;
    let report = crate::report::build_report(&out, &crate::analysis::Settings::default())
        .map_err(|e| CliError::Failed(e.to_string()))?;
    if a.json {
        println!(
            "{}",
            std::fs::read_to_string(out.join("report.json")).unwrap_or_default()
        );
    } else {
        crate::report::print_report(&report);
    }
    Ok(())
}

/// `bench plant ARGS…`: the `plant` binary's command line, in this executable.
#[derive(Debug, Args)]
pub struct PassThrough {
    /// Arguments for the role's own command line.
    #[arg(trailing_var_arg = true, allow_hyphen_values = true)]
    pub args: Vec<String>,
}

/// Runs `bench plant …` as the `plant` binary would.
pub fn plant(a: PassThrough) -> Result<(), CliError> {
    use clap::Parser;
    let cli = plant::cli::Cli::try_parse_from(std::iter::once("plant".to_string()).chain(a.args))
        .map_err(|e| CliError::BadInput(e.to_string()))?;
    plant::cli::run(cli).map_err(|e| match e.exit_code() {
        2 => CliError::BadInput(e.to_string()),
        _ => CliError::Failed(e.to_string()),
    })
}

/// Runs `bench controller …` as the `controller` binary would.
pub fn controller(a: PassThrough) -> Result<(), CliError> {
    use clap::Parser;
    let cli = controller::cli::Cli::try_parse_from(
        std::iter::once("controller".to_string()).chain(a.args),
    )
    .map_err(|e| CliError::BadInput(e.to_string()))?;
    controller::cli::run(cli).map_err(|e| match e.exit_code() {
        2 => CliError::BadInput(e.to_string()),
        _ => CliError::Failed(e.to_string()),
    })
}
