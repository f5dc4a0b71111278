//! `bench run`: the product's main job — plant, controller and logger as separate
//! processes over iceoryx2 on a fresh instance, then the latency and station-keeping
//! report. Also the `plant` / `controller` pass-through subcommands the launcher uses
//! to start its children.

use clap::Args;

use super::CliError;
use crate::recorder::RealtimeSettings;
use crate::run::plan::{Role, RunPlan};
use crate::run::spec::RunSpec;
use crate::run::supervisor::{RunEnd, Supervisor, SupervisorError};
use shared::config::check_range;
use shared::rt::RtReport;

fn read_rt(path: &std::path::Path) -> Option<RtReport> {
    serde_json::from_str(&std::fs::read_to_string(path).ok()?).ok()
}

/// Runs `bench run`: the [plan](crate::run::plan) from the arguments, the header, then
/// the [supervisor](crate::run::supervisor) until the plant ends, then the report (also
/// of a run that failed, from what was logged). Fails (exit 1) when the plant did not
/// end cleanly or the controller was lost and automatic control never resumed.
pub fn run(a: RunSpec) -> Result<(), CliError> {
    let plan = RunPlan::from_spec(&a)?;
    check_range("--position-alarm-l", a.position_alarm_l, 0.0, 1e6, true)?;
    let alarm_limits = crate::analysis::alarms::AlarmLimits {
        heading_warning_deg: a.heading_warning_deg,
        heading_alarm_deg: a.heading_alarm_deg,
    };
    alarm_limits.validate().map_err(CliError::BadInput)?;
    // Another run's processes on this instance would take this run's samples and its
    // report would hold theirs: refuse at once, before any child starts or a file of
    // the output folder is touched. Records that cannot be read are no sign of another
    // run: say so and go on (a second plant would still be refused at its publisher).
    let users = shared::ipc::instance_users(&plan.instance).unwrap_or_else(|e| {
        shared::errln!("warning: bench run: cannot tell whether the instance is in use: {e}");
        Vec::new()
    });
    if !users.is_empty() {
        let list: Vec<String> = users.iter().map(|u| u.to_string()).collect();
        return Err(CliError::BadInput(format!(
            "instance {} is in use by another run ({}): give another --instance (or none, \
             for a fresh one) or wait for that run to end",
            plan.instance,
            list.join(", ")
        )));
    }
    let out = plan.out.clone();
    // Before any child starts, a folder that cannot be made, cleared or written
    // (read-only, full) is a bad --out: exit 2, the path named.
    std::fs::create_dir_all(&out)
        .map_err(|e| CliError::BadInput(format!("--out: cannot create {}: {e}", out.display())))?;
    // An earlier run's files in a reused folder would mix into this run's report (a
    // stale run.1.dplog is joined as a later log segment): remove them all first.
    crate::run::outputs::clear_previous(&out).map_err(|e| {
        CliError::BadInput(format!(
            "--out: cannot clear the earlier run's files in {}: {e}",
            out.display()
        ))
    })?;
    let header = out.join("header.json");
    std::fs::write(
        &header,
        serde_json::to_string_pretty(&plan.header).unwrap_or_default(),
    )
    .map_err(|e| {
        CliError::BadInput(format!(
            "--out: cannot write {}: {e} (the run's folder must be writable)",
            header.display()
        ))
    })?;
    let failed = |e: SupervisorError| CliError::Failed(e.to_string());
    let mut sup = Supervisor::new(&plan).map_err(failed)?;
    sup.start_support().map_err(failed)?;
    shared::errln!(
        "bench run: {} on {} ({}{}), {} ticks, instance {}, pids logger {} controller {}",
        plan.controller,
        plan.scenario_name,
        plan.mode,
        if plan.period_ns > 0 {
            format!(" at {:.0} Hz", plan.rate_hz())
        } else {
            String::new()
        },
        plan.steps,
        plan.instance,
        sup.pid(Role::Logger).unwrap_or(0),
        sup.pid(Role::Controller).unwrap_or(0),
    );
    sup.start_main().map_err(failed)?;
    let outcome = sup.supervise();
    let code = |r: Role| outcome.exit(r).map(|e| e.to_string()).unwrap_or_default();
    let main_role = if a.bridge { "sensor bridge" } else { "plant" };
    // A run that did not end well still gets the report of what was logged; the error
    // comes after it.
    let failure = match outcome.end {
        RunEnd::Ended(e) if e.success() => None,
        // An operator's stop is a stop: the report says so, and the run does not fail.
        RunEnd::Stopped => None,
        end => Some(format!(
            "the {main_role} ended by {} (controller {}, logger {}{}); see {}",
            match end {
                RunEnd::Ended(e) => e.to_string(),
                RunEnd::EndedEarly(e) => format!("{e} before its planned ticks"),
                RunEnd::Budget => "the time budget running out".into(),
                RunEnd::Stopped => "a stop signal to bench run".into(),
            },
            code(Role::Controller),
            code(Role::Logger),
            if a.bridge {
                format!(", vessel {}", code(Role::Vessel))
            } else {
                String::new()
            },
            out.display()
        )),
    };
    if let Some(f) = &failure {
        if !crate::run::launcher::log_path(&out).exists() {
            return Err(CliError::Failed(f.clone()));
        }
    }
    let rt = RealtimeSettings::from_reports(
        read_rt(&out.join("rt-plant.json")).as_ref(),
        read_rt(&out.join("rt-controller.json")).as_ref(),
    );
    // A full disk costs the record, never the report: what cannot be written is said.
    let mut unwritten: Vec<String> = Vec::new();
    let realtime = out.join("realtime.json");
    let rt_written = std::fs::write(
        &realtime,
        serde_json::to_string_pretty(&rt).unwrap_or_default(),
    );
    if let Err(e) = &rt_written {
        unwritten.push(format!("cannot write {}: {e}", realtime.display()));
    }
    let settings = crate::analysis::Settings {
        faults: crate::analysis::FaultRules {
            position_alarm_l: a.position_alarm_l,
            ..crate::analysis::FaultRules::default()
        },
        alarms: alarm_limits,
        ..crate::analysis::Settings::default()
    };
    let (mut report, files) = match crate::report::build_report(&out, &settings) {
        Ok(r) => (r, true),
        Err(e @ crate::report::ReportError::Write { .. }) => {
            unwritten.push(format!("{e}: no report files written"));
            let r = crate::report::build_report_to(&out, None, &settings)
                .map_err(|e| CliError::Failed(e.to_string()))?;
            (r, false)
        }
        Err(e) => return Err(CliError::Failed(e.to_string())),
    };
    if rt_written.is_err() {
        report.realtime = rt.clone();
    }
    for w in &unwritten {
        report
            .warnings
            .push(format!("the run folder is not writable: {w}"));
    }
    if a.json {
        let text = if files && unwritten.is_empty() {
            std::fs::read_to_string(out.join("report.json")).unwrap_or_default()
        } else {
            serde_json::to_string_pretty(&report).unwrap_or_default()
        };
        shared::outln!("{text}");
    } else {
        crate::report::print_report(&report);
    }
    // A run whose controller was lost for good did not keep station under control: it
    // fails, and says so.
    let never = report.faults.iter().find(|f| {
        f.kind == crate::analysis::FaultKind::ControllerLost && f.recovered_after_ticks.is_none()
    });
    let never = never.or_else(|| {
        report.faults.iter().find(|f| {
            f.kind == crate::analysis::FaultKind::ControllerHung
                && f.recovered_after_ticks.is_none()
        })
    });
    let failure =
        failure.or_else(|| {
            never.map(|f| {
                format!(
                "the controller was {} at tick {} and automatic control never resumed (see faults)",
                if f.kind == crate::analysis::FaultKind::ControllerHung { "hung" } else { "lost" },
                f.tick
            )
            })
        });
    // Loss of position is a failure, whatever else went well.
    let failure = failure.or_else(|| {
        report
            .faults
            .iter()
            .find(|f| f.kind == crate::analysis::FaultKind::PositionLost)
            .map(|f| {
                format!(
                    "position lost: {} (tick {}; --position-alarm-l {})",
                    f.detail, f.tick, a.position_alarm_l
                )
            })
    });
    if let Some(st) = &report.stopped {
        shared::errln!(
            "bench run: stopped by a signal after tick {} of {} planned",
            st.tick,
            plan.steps
        );
    }
    // A run that kept station but whose record misses ticks (the logger lost, hung or
    // unable to write) ends with its own exit code: the data are incomplete.
    let incomplete = report.faults.iter().find(|f| {
        use crate::analysis::FaultKind as K;
        matches!(f.kind, K::LogLost | K::LoggerLost | K::LoggerHung)
    });
    match (failure, incomplete) {
        (Some(f), _) => Err(CliError::Failed(f)),
        (None, Some(f)) => Err(CliError::RecordIncomplete(format!(
            "the record is incomplete: {} at tick {} (see faults; control was not affected)",
            f.kind.name(),
            f.tick
        ))),
        (None, None) if !unwritten.is_empty() => Err(CliError::RecordIncomplete(format!(
            "the record is incomplete: {}",
            unwritten.join("; ")
        ))),
        (None, None) => Ok(()),
    }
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
    shared::cli::run_role("plant", a.args, plant::cli::run)
}

/// Runs `bench sensor-bridge …` as the `sensor-bridge` binary would.
pub fn sensor_bridge(a: PassThrough) -> Result<(), CliError> {
    shared::cli::run_role("sensor-bridge", a.args, plant::sensor_bridge::run)
}

/// Runs `bench controller …` as the `controller` binary would.
pub fn controller(a: PassThrough) -> Result<(), CliError> {
    shared::cli::run_role("controller", a.args, controller::cli::run)
}
