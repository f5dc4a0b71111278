//! `bench sweep merge`: joins the `--rows` files of a sweep's shards into the table an
//! unsharded run gives, row for row (see [`crate::sweep::journal::merge_sweep`]).

use clap::Args;
use std::path::PathBuf;

use super::shard_args::write;
use super::CliError;
use crate::sweep::journal::{merge_sweep, MergeError};
use crate::sweep::tables;
use shared::config::check_range;

/// `bench sweep merge` arguments.
#[derive(Debug, Args)]
pub struct MergeArgs {
    /// The shards' rows files (`bench sweep … --shard I/N --rows FILE`), any order.
    #[arg(required = true, value_name = "FILES")]
    pub files: Vec<PathBuf>,
    /// Write the CSV table here (the same bytes as the unsharded run's `--csv`).
    #[arg(long, value_name = "FILE")]
    pub csv: Option<PathBuf>,
    /// Write the Markdown tables here (they are also printed).
    #[arg(long, value_name = "FILE")]
    pub markdown: Option<PathBuf>,
    /// The percentile shown beside the median and the worst over seeds, in [0, 100].
    #[arg(long, default_value_t = 90.0)]
    pub percentile: f64,
}

/// Runs `bench sweep merge`.
pub fn run(a: MergeArgs) -> Result<(), CliError> {
    check_range("--percentile", a.percentile, 0.0, 100.0, false)?;
    let (grid, rows) = merge_sweep(&a.files).map_err(|e| match e {
        MergeError::Journal(crate::sweep::journal::JournalError::Io { .. }) => {
            CliError::Failed(e.to_string())
        }
        _ => CliError::BadInput(e.to_string()),
    })?;
    if let Some(p) = &a.csv {
        write(p, &crate::sweep::csv(&rows))?;
    }
    let mut md = tables(&rows, &grid, a.percentile);
    md += &format!(
        "\n{} rows of {} files merged: every item of the grid exactly once\n",
        rows.len(),
        a.files.len()
    );
    if let Some(p) = &a.markdown {
        write(p, &md)?;
    }
    print!("{md}");
    Ok(())
}
