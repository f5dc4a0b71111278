//! The run plan: the processes a `bench run` starts, as data.
//!
//! [`RunPlan::from_spec`] turns the command line into the run's header and an ordered
//! list of [`ProcSpec`]s (role, arguments, restart policy, how to tell it is ready,
//! whether the run ends when it ends). The [supervisor](super::supervisor) starts the
//! list in order and restarts from it; nothing else knows how a child's command line is
//! built. A new process set (e.g. a sensor bridge with a vessel) is a new list.

use std::path::{Path, PathBuf};
use std::time::Duration;

use super::launcher::{self, Stderr};
use super::spec::{RunController, RunSpec};
use crate::recorder::Header;
use shared::cli::CliError;
use shared::config::check_range;
use shared::Scenario;

/// The role of one process of a run (also its `bench` subcommand).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Role {
    /// The run logger (`bench logger`).
    Logger,
    /// The controller (`bench controller run`).
    Controller,
    /// The simulated plant (`bench plant run`).
    Plant,
    /// The simulated vessel that speaks NMEA (`bench vessel run --nmea-out …`).
    Vessel,
    /// The NMEA sensor bridge in the plant's place (`bench sensor-bridge run`).
    SensorBridge,
}

impl Role {
    /// The `bench` subcommand, also used in file names (`controller.err`).
    pub fn name(self) -> &'static str {
        match self {
            Role::Logger => "logger",
            Role::Controller => "controller",
            Role::Plant => "plant",
            Role::Vessel => "vessel",
            Role::SensorBridge => "sensor-bridge",
        }
    }
}

impl std::fmt::Display for Role {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// Delays between restarts: `first`, doubling each time up to `max`, at most
/// `max_restarts` restarts of one process.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Backoff {
    /// Delay before the first restart.
    pub first: Duration,
    /// Largest delay.
    pub max: Duration,
    /// Restarts allowed for one process over the run.
    pub max_restarts: u32,
}

impl Default for Backoff {
    /// 100 ms, doubling to 2 s, at most 5 restarts.
    fn default() -> Self {
        Self {
            first: Duration::from_millis(100),
            max: Duration::from_secs(2),
            max_restarts: 5,
        }
    }
}

impl Backoff {
    /// The delay before restart number `n` (1 for the first restart).
    pub fn delay(&self, n: u32) -> Duration {
        let shift = n.saturating_sub(1).min(20);
        self.first.saturating_mul(1 << shift).min(self.max)
    }
}

/// What the supervisor does when a process ends before the run does.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Restart {
    /// Leave it ended (record it).
    Never,
    /// Restart it after a crash (any end before the run's end), with this back-off.
    OnCrash(Backoff),
}

/// One process of a run.
#[derive(Debug, Clone, PartialEq)]
pub struct ProcSpec {
    /// Role (the `bench` subcommand).
    pub role: Role,
    /// Arguments after the subcommand, for the first start.
    pub args: Vec<String>,
    /// Restart policy.
    pub restart: Restart,
    /// Where its stderr goes.
    pub stderr: Stderr,
    /// A file whose appearance says the process is ready (the next one is started then).
    pub ready_file: Option<PathBuf>,
    /// The run ends when this process ends (the plant: it owns the tick count).
    pub ends_run: bool,
    /// Index in `args` of a run-log path that each restart replaces by a new segment's
    /// path ([`segment_path`]), so that a restarted logger never overwrites the log.
    pub segment_arg: Option<usize>,
    /// Its hang limit: without progress for this long it is hung ([`super::liveness`]).
    /// The run's limit ([`RunPlan::hang_limit`], `--hang-timeout-ms`); the logger's is
    /// `--logger-hang-timeout-ms`, by default the run's but at least [`LOGGER_MIN_HANG`].
    pub hang_limit: Duration,
}

/// The shortest hang limit of the logger: it writes the record, never touches control,
/// and a loaded machine stalls its file writes beyond 100 ms (seen in CI: 104 ms, a
/// healthy logger killed as hung), so it gets a longer limit than the loop's roles.
pub const LOGGER_MIN_HANG: Duration = Duration::from_secs(1);

impl ProcSpec {
    fn new(role: Role, args: Vec<String>) -> Self {
        Self {
            role,
            args,
            restart: Restart::Never,
            stderr: Stderr::File,
            ready_file: None,
            ends_run: false,
            segment_arg: None,
            hang_limit: Duration::ZERO,
        }
    }

    /// The arguments for start number `attempt` (0 first, n for restart n).
    pub fn args_for(&self, attempt: u32) -> Vec<String> {
        let mut args = self.args.clone();
        if let Some(i) = self.segment_arg {
            if let Some(a) = args.get_mut(i) {
                *a = segment_path(Path::new(a.as_str()), attempt)
                    .display()
                    .to_string();
            }
        }
        args
    }

    /// The ready file for start number `attempt` (a restarted logger's new segment).
    pub fn ready_file_for(&self, attempt: u32) -> Option<PathBuf> {
        let f = self.ready_file.as_ref()?;
        match self.segment_arg {
            Some(i) if self.args.get(i).map(Path::new) == Some(f.as_path()) => {
                Some(segment_path(f, attempt))
            }
            _ => Some(f.clone()),
        }
    }
}

pub use crate::recorder::segments::segment_path;

/// Everything a run starts, built from the command line before anything is started.
#[derive(Debug, Clone)]
pub struct RunPlan {
    /// iceoryx2 instance.
    pub instance: String,
    /// Output directory.
    pub out: PathBuf,
    /// The run log's header (real-time settings filled in after the run).
    pub header: Header,
    /// `rate`, `realtime` or `lockstep`.
    pub mode: &'static str,
    /// Tick period (ns); 0 in lock-step.
    pub period_ns: u64,
    /// Ticks planned.
    pub steps: u64,
    /// Controller name (`arma`, `pid`).
    pub controller: &'static str,
    /// Scenario name, for the banner.
    pub scenario_name: String,
    /// Busy-polling requested (for the real-time settings).
    pub busy_poll: bool,
    /// The processes, in start order.
    pub procs: Vec<ProcSpec>,
    /// Longest the run may take before the plant is stopped.
    pub budget: Duration,
    /// A process without progress for this long is hung ([`super::liveness`]).
    pub hang_limit: Duration,
}

/// A free UDP port on the loopback, chosen now (bound, read, released).
fn free_udp_port() -> Result<u16, CliError> {
    std::net::UdpSocket::bind("127.0.0.1:0")
        .and_then(|s| s.local_addr())
        .map(|a| a.port())
        .map_err(|e| CliError::Failed(format!("no free UDP port on 127.0.0.1: {e}")))
}

/// `bench run --bridge`: the plant's place taken by the simulated NMEA vessel (a support
/// process: it waits for the first order) and the sensor bridge (which owns the tick
/// count and ends the run), linked over two UDP loopback ports chosen now. The vessel
/// gets the plant's arguments plus the NMEA link, the datum and its truth file
/// (`truth.csv`); the bridge the same rate, steps, deadline and real-time options, and
/// writes its summary to `bridge.json` (both read by the report).
fn bridge_procs(
    a: &RunSpec,
    plant: &ProcSpec,
    instance: &str,
    out: &Path,
    steps: u64,
    rate_hz: f64,
) -> Result<Vec<ProcSpec>, CliError> {
    if a.pacing.lockstep {
        return Err(CliError::BadInput(
            "--bridge needs a clock: the NMEA vessel runs on its own; use --rate-hz or --realtime"
                .into(),
        ));
    }
    let s = |v: &str| v.to_string();
    let path = |p: &Path| p.display().to_string();
    let (nmea, cmd) = (free_udp_port()?, free_udp_port()?);
    let datum = "55.7,12.6";
    // The vessel: the plant's command line (scenario, pacing, steps, vessel) without
    // iceoryx2 or real-time options, plus the NMEA link.
    let mut v: Vec<String> = Vec::new();
    let mut it = plant.args.iter();
    while let Some(x) = it.next() {
        match x.as_str() {
            "--instance" | "--rt-report" | "--cpu" | "--rt-priority" | "--deadline-fraction" => {
                it.next();
            }
            "--mlock" | "--busy-poll" | "--progress" => {}
            _ => v.push(x.clone()),
        }
    }
    v.extend([
        s("--nmea-out"),
        format!("udp://127.0.0.1:{nmea}"),
        s("--nmea-cmd-in"),
        format!("udp://127.0.0.1:{cmd}"),
        s("--nmea-datum"),
        s(datum),
        s("--truth-out"),
        path(&out.join(crate::analysis::truth::TRUTH_FILE)),
        // Long enough for the controller's start-up and the bridge's handshake.
        s("--startup-timeout"),
        s("60"),
    ]);
    let vessel = ProcSpec::new(Role::Vessel, v);
    let mut b = vec![
        s("run"),
        s("--nmea-in"),
        format!("udp://127.0.0.1:{nmea}"),
        s("--commands-out"),
        format!("udp://127.0.0.1:{cmd}"),
        s("--datum"),
        s(datum),
        s("--rate-hz"),
        rate_hz.to_string(),
        s("--steps"),
        steps.to_string(),
        s("--instance"),
        s(instance),
        s("--deadline-fraction"),
        a.deadline_fraction.to_string(),
        s("--rt-report"),
        path(&out.join("rt-plant.json")),
        s("--stats-out"),
        path(&out.join(crate::report::BRIDGE_FILE)),
        s("--progress"),
    ];
    if let Some(f) = &a.vessel {
        b.extend([s("--vessel"), path(f)]);
    }
    b.extend(rt_args(a, a.cpu_plant));
    let mut bridge = ProcSpec::new(Role::SensorBridge, b);
    bridge.stderr = Stderr::Inherit;
    bridge.ends_run = true;
    Ok(vec![vessel, bridge])
}

/// A child's real-time flags: its CPU and the run's knobs (`--rt-report` is the
/// caller's).
fn rt_args(a: &RunSpec, cpu: Option<usize>) -> Vec<String> {
    shared::rt::RtArgs {
        cpu,
        knobs: a.rt.clone(),
        rt_report: None,
    }
    .to_args()
}

impl RunPlan {
    /// The plan for `bench run ARGS`: validates the arguments and files (exit 2 on bad
    /// input) and lays out logger → controller → plant.
    pub fn from_spec(a: &RunSpec) -> Result<Self, CliError> {
        let sc = Scenario::resolve(&a.scenario)?;
        let vessel = match &a.vessel {
            Some(p) => shared::VesselConfig::load(p)?,
            None => shared::VesselConfig::mariner(),
        };
        let dt_s = vessel.units().time_to_si(sc.scenario.dt);
        let paced = a.pacing.resolve(200.0, dt_s)?;
        let (mode, period_ns, pacing) = (paced.mode, paced.period_ns, paced.to_args());
        check_range("--deadline-fraction", a.deadline_fraction, 0.0, 1.0, true)?;
        // Flags a child checks too, checked here first: a bad value is one line and exit 2
        // at once, not a controller that exits 2 while the plant waits out its start-up
        // timeout and `bench run` ends with exit 1.
        if let Some(h) = a.horizon {
            check_range("--horizon", h as f64, 1.0, 200.0, false)?;
        }
        a.rt.check()?;
        // What the children refuse at start-up, refused here first with the field named:
        // the plant's model of the vessel (`hydrodynamics.m`), and the ARMA controller's
        // use of the vessel's sensitivities with this scenario (`sensitivity.dt_nd` must
        // be the scenario's dt). Otherwise the plant would wait out its start-up timeout
        // for a controller that had already exited 2.
        plant::model::Mariner::from_config(&vessel)?;
        if a.controller == RunController::Arma {
            let mut cfg = controller::arma::ArmaConfig {
                weights: controller::cost::CostWeights::for_scenario(&sc),
                ..controller::arma::ArmaConfig::default()
            };
            if let Some(h) = a.horizon {
                cfg.horizon = h;
            }
            controller::cli::build_arma(cfg, &sc, &vessel)?;
        }
        let steps = match (a.steps, a.duration) {
            (Some(n), _) => {
                check_range("--steps", n as f64, 1.0, 1e15, false)?;
                n
            }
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
        shared::service::validate_instance(&instance)
            .map_err(|e| CliError::BadInput(e.to_string()))?;
        let out = a.out.clone();
        let controller = match a.controller {
            RunController::Arma => "arma",
            RunController::Pid => "pid",
        };
        let mut header = Header::new(&instance);
        header.scenario_toml = sc.to_toml_string();
        header.controller = controller.into();
        header.mode = mode.into();
        header.period_ns = period_ns;
        header.deadline_ns = (period_ns as f64 * a.deadline_fraction) as u64;
        header.steps_planned = steps;
        header.config = serde_json::json!({
            "horizon": a.horizon, "deadline_fraction": a.deadline_fraction,
            "cpu_plant": a.cpu_plant, "cpu_controller": a.cpu_controller,
            "rt_priority": a.rt.priority.rt_priority, "mlock": a.rt.mlock, "busy_poll": a.rt.busy_poll,
            "vessel_toml": vessel.to_toml_string(),
        })
        .to_string();
        let s = |v: &str| v.to_string();
        let path = |p: &Path| p.display().to_string();
        let rate_hz = if period_ns == 0 {
            1000.0
        } else {
            1e9 / period_ns as f64
        };
        let log = launcher::log_path(&out);

        // 1. Logger; ready once it has created the log (it is subscribed then).
        let mut logger = ProcSpec::new(
            Role::Logger,
            vec![
                s("--instance"),
                instance.clone(),
                s("--out"),
                path(&log),
                s("--header"),
                path(&out.join("header.json")),
                s("--rate-hz"),
                rate_hz.to_string(),
            ],
        );
        logger.ready_file = Some(log.clone());
        logger.segment_arg = Some(3);

        // 2. Controller.
        let mut ctl = vec![
            s("run"),
            s("--instance"),
            instance.clone(),
            s("--scenario"),
            a.scenario.clone(),
            s("--controller"),
            s(controller),
            s("--rt-report"),
            path(&out.join("rt-controller.json")),
        ];
        if let Some(h) = a.horizon {
            ctl.extend([s("--horizon"), h.to_string()]);
        }
        if let Some(v) = &a.vessel {
            ctl.extend([s("--vessel"), path(v)]);
        }
        ctl.extend(rt_args(a, a.cpu_controller));
        let controller_spec = ProcSpec::new(Role::Controller, ctl);

        // 3. Plant (its tick 0 waits for the controller); the run ends with it.
        let mut pl = vec![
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
            path(&out.join("rt-plant.json")),
            s("--progress"),
        ];
        pl.extend(pacing);
        if let Some(v) = &a.vessel {
            pl.extend([s("--vessel"), path(v)]);
        }
        // With instruments the published states are measured ones: the report judges
        // the station keeping on the plant's truth file instead (as in a bridge run).
        if sc.sensors.is_some() && !a.bridge {
            pl.extend([
                s("--truth-out"),
                path(&out.join(crate::analysis::truth::TRUTH_FILE)),
            ]);
        }
        pl.extend(rt_args(a, a.cpu_plant));
        let mut plant = ProcSpec::new(Role::Plant, pl);
        plant.stderr = Stderr::Inherit;
        plant.ends_run = true;
        let mut procs = vec![logger, controller_spec];
        if a.bridge {
            procs.extend(bridge_procs(a, &plant, &instance, &out, steps, rate_hz)?);
            header.config = {
                let mut c: serde_json::Value =
                    serde_json::from_str(&header.config).unwrap_or_default();
                c["bridge"] = serde_json::json!(true);
                c.to_string()
            };
        } else {
            procs.push(plant);
        }

        if a.restart_on_crash {
            check_range(
                "--restart-backoff-ms",
                a.restart_backoff_ms as f64,
                1.0,
                60_000.0,
                false,
            )?;
            let b = Backoff {
                first: Duration::from_millis(a.restart_backoff_ms),
                max_restarts: a.max_restarts,
                ..Backoff::default()
            };
            let b = Backoff {
                max: b.max.max(b.first),
                ..b
            };
            // Only the controller and the logger are restarted: the plant (or the bridge and
            // its vessel) is the run itself.
            for p in procs
                .iter_mut()
                .filter(|p| matches!(p.role, Role::Controller | Role::Logger))
            {
                p.restart = Restart::OnCrash(b);
            }
        }
        let budget = Duration::from_nanos(period_ns.saturating_mul(steps).saturating_mul(3))
            + Duration::from_secs(60);
        let hang_limit = match a.hang_timeout_ms {
            Some(ms) => {
                check_range("--hang-timeout-ms", ms as f64, 50.0, 600_000.0, false)?;
                Duration::from_millis(ms)
            }
            None => super::liveness::hang_limit(period_ns),
        };
        let logger_hang_limit = match a.logger_hang_timeout_ms {
            Some(ms) => {
                check_range(
                    "--logger-hang-timeout-ms",
                    ms as f64,
                    50.0,
                    600_000.0,
                    false,
                )?;
                Duration::from_millis(ms)
            }
            None => hang_limit.max(LOGGER_MIN_HANG),
        };
        for p in &mut procs {
            p.hang_limit = match p.role {
                Role::Logger => logger_hang_limit,
                _ => hang_limit,
            };
        }
        Ok(Self {
            instance,
            out,
            header,
            mode,
            period_ns,
            steps,
            controller,
            scenario_name: sc.scenario.name.clone(),
            busy_poll: a.rt.busy_poll,
            procs,
            budget,
            hang_limit,
        })
    }

    /// The spec of `role`, if the plan has one.
    pub fn spec(&self, role: Role) -> Option<&ProcSpec> {
        self.procs.iter().find(|p| p.role == role)
    }

    /// The spec of `role`, to change it (e.g. its restart policy).
    pub fn spec_mut(&mut self, role: Role) -> Option<&mut ProcSpec> {
        self.procs.iter_mut().find(|p| p.role == role)
    }

    /// The run's tick rate (Hz); 1 kHz for lock-step (the logger's buffer sizing).
    pub fn rate_hz(&self) -> f64 {
        if self.period_ns == 0 {
            1000.0
        } else {
            1e9 / self.period_ns as f64
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::Parser;

    #[derive(Parser)]
    struct T {
        #[command(flatten)]
        run: RunSpec,
    }

    fn plan(args: &[&str]) -> Result<RunPlan, CliError> {
        let t = T::try_parse_from(std::iter::once("t").chain(args.iter().copied()))
            .map_err(|e| CliError::BadInput(e.to_string()))?;
        RunPlan::from_spec(&t.run)
    }

    fn value<'a>(args: &'a [String], flag: &str) -> Option<&'a str> {
        let i = args.iter().position(|a| a == flag)?;
        args.get(i + 1).map(String::as_str)
    }

    /// Catches a bad value for a flag only a child checks reaching the child: `bench run
    /// --horizon 0` once waited 15 s for a controller that had exited 2, then ended with
    /// exit 1 and the cause hidden in controller.err. Each is refused up front, naming the
    /// flag and its range.
    #[test]
    fn flags_the_children_check_are_checked_before_any_start() {
        for (args, flag) in [
            (&["--horizon", "0"][..], "--horizon"),
            (&["--horizon", "500"][..], "--horizon"),
            (&["--rt-priority", "200"][..], "--rt-priority"),
            (&["--steps", "0"][..], "--steps"),
        ] {
            match plan(args) {
                Err(CliError::BadInput(m)) => assert!(m.contains(flag), "{args:?}: {m}"),
                other => panic!("{args:?}: {:?}", other.map(|_| ())),
            }
        }
        assert!(plan(&["--horizon", "5", "--steps", "3"]).is_ok());
    }

    /// Catches a plan that starts the processes in the wrong order, lets the run end
    /// with the wrong one, or drops pacing or real-time options on the way to a child.
    #[test]
    fn the_default_plan_is_logger_controller_plant_with_the_options_passed_on() {
        let p = plan(&[
            "--rate-hz",
            "1000",
            "--steps",
            "50",
            "--instance",
            "p1",
            "--out",
            "/tmp/x",
            "--cpu-controller",
            "1",
            "--busy-poll",
        ])
        .unwrap();
        let roles: Vec<Role> = p.procs.iter().map(|s| s.role).collect();
        assert_eq!(roles, [Role::Logger, Role::Controller, Role::Plant]);
        assert_eq!(p.procs.iter().filter(|s| s.ends_run).count(), 1);
        assert!(p.spec(Role::Plant).unwrap().ends_run);
        let plant = &p.spec(Role::Plant).unwrap().args;
        assert_eq!(value(plant, "--rate-hz"), Some("1000"));
        assert_eq!(value(plant, "--steps"), Some("50"));
        assert_eq!(value(plant, "--instance"), Some("p1"));
        let ctl = &p.spec(Role::Controller).unwrap().args;
        assert_eq!(value(ctl, "--cpu"), Some("1"));
        assert!(ctl.iter().any(|a| a == "--busy-poll"));
        assert_eq!(p.period_ns, 1_000_000);
        assert_eq!(p.header.steps_planned, 50);
        assert_eq!(
            p.spec(Role::Logger).unwrap().ready_file.as_deref(),
            Some(Path::new("/tmp/x/run.dplog"))
        );
        assert!(p.procs.iter().all(|s| s.restart == Restart::Never));
    }

    /// Catches a bridge plan that still starts the plant, lets the vessel end the run,
    /// links vessel and bridge on different ports, or loses the files the report reads.
    #[test]
    fn the_bridge_plan_links_vessel_and_bridge() {
        let p = plan(&[
            "--bridge",
            "--rate-hz",
            "100",
            "--steps",
            "40",
            "--out",
            "/tmp/b",
        ])
        .unwrap();
        let roles: Vec<Role> = p.procs.iter().map(|s| s.role).collect();
        assert_eq!(
            roles,
            [
                Role::Logger,
                Role::Controller,
                Role::Vessel,
                Role::SensorBridge
            ]
        );
        assert!(p.spec(Role::SensorBridge).unwrap().ends_run);
        assert!(!p.spec(Role::Vessel).unwrap().ends_run);
        let v = &p.spec(Role::Vessel).unwrap().args;
        let b = &p.spec(Role::SensorBridge).unwrap().args;
        assert_eq!(value(v, "--nmea-out"), value(b, "--nmea-in"));
        assert_eq!(value(v, "--nmea-cmd-in"), value(b, "--commands-out"));
        assert_eq!(value(v, "--nmea-datum"), value(b, "--datum"));
        assert_eq!(value(v, "--rate-hz"), Some("100"));
        assert_eq!(value(b, "--rate-hz"), Some("100"));
        assert_eq!(value(b, "--steps"), Some("40"));
        assert_eq!(
            value(v, "--instance"),
            None,
            "the vessel is not on iceoryx2"
        );
        assert_eq!(value(v, "--truth-out"), Some("/tmp/b/truth.csv"));
        assert_eq!(value(b, "--stats-out"), Some("/tmp/b/bridge.json"));
        assert!(matches!(
            plan(&["--bridge", "--lockstep"]),
            Err(CliError::BadInput(_))
        ));
    }

    /// Catches a restarted logger that would overwrite the first segment of the log.
    #[test]
    fn a_restarted_logger_writes_a_new_segment() {
        let p = plan(&["--steps", "5", "--out", "/tmp/y"]).unwrap();
        let l = p.spec(Role::Logger).unwrap();
        assert_eq!(value(&l.args_for(0), "--out"), Some("/tmp/y/run.dplog"));
        assert_eq!(value(&l.args_for(2), "--out"), Some("/tmp/y/run.2.dplog"));
        assert_eq!(
            l.ready_file_for(1).as_deref(),
            Some(Path::new("/tmp/y/run.1.dplog"))
        );
        let c = p.spec(Role::Controller).unwrap();
        assert_eq!(c.args_for(3), c.args);
    }

    /// Catches `--restart-on-crash` not reaching the controller and logger (or reaching
    /// the plant, whose end is the run's end).
    #[test]
    fn restart_on_crash_covers_controller_and_logger_only() {
        let p = plan(&[
            "--steps",
            "5",
            "--restart-on-crash",
            "--restart-backoff-ms",
            "50",
            "--max-restarts",
            "3",
        ])
        .unwrap();
        let want = Restart::OnCrash(Backoff {
            first: Duration::from_millis(50),
            max: Duration::from_secs(2),
            max_restarts: 3,
        });
        assert_eq!(p.spec(Role::Controller).unwrap().restart, want);
        assert_eq!(p.spec(Role::Logger).unwrap().restart, want);
        assert_eq!(p.spec(Role::Plant).unwrap().restart, Restart::Never);
    }

    /// Catches a hang limit that ignores `--hang-timeout-ms`, accepts one so short a
    /// healthy controller (idle wake-up 20 ms) would be killed, or a default that is not
    /// five periods with a 100 ms floor.
    #[test]
    fn the_hang_limit_is_settable_and_defaults_to_five_periods() {
        assert_eq!(
            plan(&["--rate-hz", "200"]).unwrap().hang_limit,
            Duration::from_millis(100)
        );
        assert_eq!(
            plan(&["--rate-hz", "10"]).unwrap().hang_limit,
            Duration::from_millis(500)
        );
        assert_eq!(
            plan(&["--hang-timeout-ms", "250"]).unwrap().hang_limit,
            Duration::from_millis(250)
        );
        assert!(matches!(
            plan(&["--hang-timeout-ms", "10"]),
            Err(CliError::BadInput(e)) if e.contains("--hang-timeout-ms")
        ));
    }

    /// Catches the logger judged on the loop's 100 ms (a loaded machine's file writes
    /// stall it that long: a healthy logger killed as hung), a longer limit shortened,
    /// a process of the plan left without its limit, `--logger-hang-timeout-ms` ignored
    /// (or applied to the loop's roles) or not range-checked.
    #[test]
    fn each_process_has_its_hang_limit_the_loggers_at_least_one_second() {
        let limit = |args: &[&str], role| {
            plan(args)
                .unwrap()
                .spec(role)
                .map(|p| p.hang_limit)
                .unwrap()
        };
        let ms = Duration::from_millis;
        assert_eq!(limit(&["--rate-hz", "200"], Role::Logger), LOGGER_MIN_HANG);
        assert_eq!(limit(&["--rate-hz", "200"], Role::Controller), ms(100));
        assert_eq!(limit(&["--rate-hz", "200"], Role::Plant), ms(100));
        let long = ["--hang-timeout-ms", "5000"];
        assert_eq!(limit(&long, Role::Logger), ms(5000));
        assert_eq!(limit(&long, Role::Controller), ms(5000));
        let own = ["--logger-hang-timeout-ms", "3000"];
        assert_eq!(limit(&own, Role::Logger), ms(3000));
        assert_eq!(limit(&own, Role::Controller), ms(100));
        let short = ["--logger-hang-timeout-ms", "200"];
        assert_eq!(
            limit(&short, Role::Logger),
            ms(200),
            "set, not raised to 1 s"
        );
        assert!(matches!(
            plan(&["--logger-hang-timeout-ms", "10"]),
            Err(CliError::BadInput(e)) if e.contains("--logger-hang-timeout-ms")
        ));
    }

    /// Catches a back-off that does not grow, overflows, or exceeds its cap.
    #[test]
    fn backoff_doubles_up_to_its_cap() {
        let b = Backoff::default();
        assert_eq!(b.delay(1), Duration::from_millis(100));
        assert_eq!(b.delay(2), Duration::from_millis(200));
        assert_eq!(b.delay(4), Duration::from_millis(800));
        assert_eq!(b.delay(9), Duration::from_secs(2));
        assert_eq!(b.delay(u32::MAX), Duration::from_secs(2));
    }

    /// Catches bad arguments that would only fail once children are running.
    #[test]
    fn bad_arguments_fail_before_anything_starts() {
        assert!(matches!(
            plan(&["--rate-hz", "0"]),
            Err(CliError::BadInput(e)) if e.contains("--rate-hz")
        ));
        assert!(matches!(
            plan(&["--lockstep", "--duration", "3"]),
            Err(CliError::BadInput(_))
        ));
    }
}
