//! `bench report DIR`: the report of a run directory (see [`crate::report`]; the miss
//! rules and stage budgets are in [`crate::analysis::misses`]).

use clap::Args;
use std::path::PathBuf;

use super::CliError;
use crate::analysis::{Budgets, Settings};
use crate::report::{build_report_to, print_report, run_dir_of, ReportError};

/// `bench report` arguments.
#[derive(Debug, Args)]
pub struct ReportArgs {
    /// Run directory holding `run.dplog` (or the log file itself); files are written there
    /// (unless `--out`). A run folder that cannot be written is still reported: the
    /// report is printed, no files are written, and a warning says so.
    #[arg(value_name = "DIR")]
    pub dir: PathBuf,
    /// Write the report files (report.json, the histograms, the figures) into this folder
    /// (created if needed) instead of the run folder, e.g. for a read-only run folder.
    #[arg(long, value_name = "OUT")]
    pub out: Option<PathBuf>,
    /// Print `report.json` instead of the text summary.
    #[arg(long)]
    pub json: bool,
    /// Share of the deadline offset the plant's wake-up and publication may take, (0, 1].
    #[arg(long, value_name = "F", default_value_t = Budgets::default().plant_wake)]
    pub budget_plant_wake: f64,
    /// Share of the deadline offset the state's path to the controller may take, (0, 1].
    #[arg(long, value_name = "F", default_value_t = Budgets::default().state_delivery)]
    pub budget_state_delivery: f64,
    /// Share of the deadline offset the controller's core may take (its own time for
    /// core_overrun, wall time for preemption), (0, 1].
    #[arg(long, value_name = "F", default_value_t = Budgets::default().core)]
    pub budget_core: f64,
    /// Share of the deadline offset the command's path to the plant may take, (0, 1].
    #[arg(long, value_name = "F", default_value_t = Budgets::default().command_delivery)]
    pub budget_command_delivery: f64,
    /// Share of the deadline offset the plant's wait may overshoot the deadline, (0, 1].
    #[arg(long, value_name = "F", default_value_t = Budgets::default().plant_wait)]
    pub budget_plant_wait: f64,
    /// Position alarm limit (L from the station): beyond it, once on station, the run
    /// has a `position_lost` fault (and `bench run` fails).
    #[arg(long, value_name = "L", default_value_t = crate::analysis::alarms::POSITION_ALARM_L)]
    pub position_alarm_l: f64,
    /// Heading warning limit (degrees from the reference heading): an excursion beyond
    /// it, once on heading, is a `heading_warning` alarm.
    #[arg(long, value_name = "DEG", default_value_t = crate::analysis::alarms::HEADING_WARNING_DEG,
          allow_negative_numbers = true)]
    pub heading_warning_deg: f64,
    /// Heading alarm limit (degrees from the reference heading): an excursion beyond it,
    /// once on heading, is a `heading_alarm` alarm.
    #[arg(long, value_name = "DEG", default_value_t = crate::analysis::alarms::HEADING_ALARM_DEG,
          allow_negative_numbers = true)]
    pub heading_alarm_deg: f64,
}

impl ReportArgs {
    /// The analysis settings of these arguments.
    pub fn settings(&self) -> Settings {
        Settings {
            budgets: Budgets {
                plant_wake: self.budget_plant_wake,
                state_delivery: self.budget_state_delivery,
                core: self.budget_core,
                command_delivery: self.budget_command_delivery,
                plant_wait: self.budget_plant_wait,
            },
            faults: crate::analysis::FaultRules {
                position_alarm_l: self.position_alarm_l,
                ..crate::analysis::FaultRules::default()
            },
            alarms: crate::analysis::alarms::AlarmLimits {
                heading_warning_deg: self.heading_warning_deg,
                heading_alarm_deg: self.heading_alarm_deg,
            },
        }
    }
}

impl From<ReportError> for CliError {
    fn from(e: ReportError) -> Self {
        if e.is_bad_input() {
            CliError::BadInput(e.to_string())
        } else {
            CliError::Failed(e.to_string())
        }
    }
}

/// Whether files can be created in `dir` (tried, not inferred from permission bits,
/// which do not stop root, nor from a read-only mount's flags).
fn writable(dir: &std::path::Path) -> Result<(), std::io::Error> {
    let probe = dir.join(".bench-report-write-check");
    match std::fs::OpenOptions::new()
        .write(true)
        .create_new(true)
        .open(&probe)
    {
        // A probe left by a report that was killed between the two calls.
        Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => {}
        Err(e) => return Err(e),
        Ok(_) => {}
    }
    std::fs::remove_file(&probe)
}

/// Runs `bench report`.
pub fn run(a: ReportArgs) -> Result<(), CliError> {
    let settings = a.settings();
    // Checked before the log is read: a bad setting is a usage error (exit 2).
    settings.budgets.validate().map_err(CliError::BadInput)?;
    settings.alarms.validate().map_err(CliError::BadInput)?;
    let run_dir = run_dir_of(&a.dir);
    let (out, unwritable) = match &a.out {
        Some(o) if o.exists() && !o.is_dir() => {
            return Err(CliError::BadInput(format!(
                "--out {}: exists and is not a folder",
                o.display()
            )))
        }
        Some(o) => (Some(o.clone()), None),
        None => match writable(&run_dir) {
            Ok(()) => (Some(run_dir.clone()), None),
            Err(e) => (None, Some(e)),
        },
    };
    let mut r = build_report_to(&a.dir, out.as_deref(), &settings)?;
    if let Some(e) = unwritable {
        r.warnings.push(format!(
            "the run folder {} cannot be written ({e}): no report files written; give --out DIR to write them elsewhere",
            run_dir.display()
        ));
    }
    if a.json {
        let text = serde_json::to_string_pretty(&r).map_err(|e| CliError::Failed(e.to_string()))?;
        println!("{text}");
    } else {
        print_report(&r);
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::Parser;

    #[derive(Parser)]
    struct Cli {
        #[command(flatten)]
        a: ReportArgs,
    }

    /// Catches a budget flag that is not range-checked (or checked only after reading
    /// the log): an out-of-range share is bad input naming the flag, even for a
    /// directory that holds no log.
    #[test]
    fn an_out_of_range_budget_is_bad_input_naming_the_flag() {
        let a = Cli::try_parse_from(["report", "/nonexistent", "--budget-core", "1.5"])
            .unwrap()
            .a;
        assert_eq!(a.settings().budgets.core, 1.5);
        match run(a) {
            Err(CliError::BadInput(m)) => assert!(m.contains("--budget-core"), "{m}"),
            other => panic!("{other:?}"),
        }
        let d = Cli::try_parse_from(["report", "x"]).unwrap().a;
        assert_eq!(d.settings(), Settings::default());
    }
}
