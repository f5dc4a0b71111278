//! `bench capability merge`: joins the `--rows` files of a capability analysis's shards
//! into the result an unsharded run gives, bisection for bisection (see
//! [`crate::sweep::journal::merge`]).

use clap::Args;
use std::path::PathBuf;

use super::capability_report::{report, OutputArgs};
use super::CliError;
use crate::capability::{Entry, Spec};
use crate::sweep::journal::{merge, JournalError, MergeError};

/// `bench capability merge` arguments.
#[derive(Debug, Args)]
pub struct MergeArgs {
    /// The shards' rows files (`bench capability … --shard I/N --rows FILE`), any order.
    #[arg(required = true, value_name = "FILES")]
    pub files: Vec<PathBuf>,
    /// Where the result goes (the same bytes as the unsharded run's `--csv`).
    #[command(flatten)]
    pub output: OutputArgs,
}

/// Runs `bench capability merge`.
pub fn run(a: MergeArgs) -> Result<(), CliError> {
    let (header, entries) = merge::<Entry>(&a.files).map_err(|e| match e {
        MergeError::Journal(JournalError::Io { .. }) => CliError::Failed(e.to_string()),
        _ => CliError::BadInput(e.to_string()),
    })?;
    let spec: Spec = header
        .spec()
        .and_then(|v| serde_json::from_value(v).map_err(|e| e.to_string()))
        .map_err(|e| {
            CliError::BadInput(format!(
                "{} line 1: the spec does not read: {e}",
                a.files[0].display()
            ))
        })?;
    let tail = format!(
        "{} bisections of {} files merged: every item exactly once",
        entries.len(),
        a.files.len()
    );
    report(&spec, &entries, &a.output, &tail)
}
