//! `bench report DIR`: the report of a run directory (see [`crate::report`]).

use clap::Args;
use std::path::PathBuf;

use super::CliError;
use crate::report::{build_report, print_report, ReportError};

/// `bench report` arguments.
#[derive(Debug, Args)]
pub struct ReportArgs {
    /// Run directory holding `run.dplog` (or the log file itself); files are written there.
    #[arg(value_name = "DIR")]
    pub dir: PathBuf,
    /// Print `report.json` instead of the text summary.
    #[arg(long)]
    pub json: bool,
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

/// Runs `bench report`.
pub fn run(a: ReportArgs) -> Result<(), CliError> {
    let r = build_report(&a.dir)?;
    if a.json {
        let text = serde_json::to_string_pretty(&r).map_err(|e| CliError::Failed(e.to_string()))?;
        println!("{text}");
    } else {
        print_report(&r);
    }
    Ok(())
}
