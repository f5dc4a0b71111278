//! `bench logger`: the logger process (started by the launcher; see [`crate::recorder::logger`]).

use clap::Args;
use std::path::PathBuf;
use std::time::Duration;

use super::CliError;
use crate::recorder::logger::{install_signal_handlers, Logger, LoggerConfig, LoggerError};
use crate::recorder::Header;

/// `bench logger` arguments.
#[derive(Debug, Args)]
pub struct LoggerArgs {
    /// iceoryx2 instance to log.
    #[arg(long, default_value = shared::service::DEFAULT_INSTANCE)]
    pub instance: String,
    /// Run log to write (truncated if it exists).
    #[arg(long, value_name = "FILE", default_value = "run.dplog")]
    pub out: PathBuf,
    /// Header as JSON (a serialised `bench::recorder::Header`): a file path, or the JSON
    /// text itself if it starts with `{`. Without it, a minimal header is written.
    #[arg(long, value_name = "FILE|JSON")]
    pub header: Option<String>,
    /// Publication rate (Hz), for the subscriber buffers; default from the header's
    /// period, else 1000.
    #[arg(long)]
    pub rate_hz: Option<f64>,
    /// Sleep between polls (ms).
    #[arg(long, default_value_t = 2)]
    pub poll_ms: u64,
    /// Wait after the final state for the last samples (ms).
    #[arg(long, default_value_t = 200)]
    pub grace_ms: u64,
    /// Stop after this many seconds even without a final state.
    #[arg(long)]
    pub max_seconds: Option<f64>,
}

fn load_header(arg: &str) -> Result<Header, CliError> {
    let (text, origin) = if arg.trim_start().starts_with('{') {
        (arg.to_string(), "--header".to_string())
    } else {
        let text = std::fs::read_to_string(arg)
            .map_err(|e| CliError::BadInput(format!("--header {arg}: {e}")))?;
        (text, arg.to_string())
    };
    serde_json::from_str(&text)
        .map_err(|e| CliError::BadInput(format!("{origin}: not a run-log header: {e}")))
}

/// Runs `bench logger`.
pub fn run(a: LoggerArgs) -> Result<(), CliError> {
    shared::service::validate_instance(&a.instance)
        .map_err(|e| CliError::BadInput(format!("--instance: {e}")))?;
    let header = match &a.header {
        Some(h) => load_header(h)?,
        None => Header::new(&a.instance),
    };
    if !header.instance.is_empty() && header.instance != a.instance {
        return Err(CliError::BadInput(format!(
            "--header names instance {:?} but --instance is {:?}",
            header.instance, a.instance
        )));
    }
    let mut cfg = LoggerConfig::new(&a.instance, a.out.clone(), header);
    if let Some(r) = a.rate_hz {
        if !(r.is_finite() && r > 0.0 && r <= 1e7) {
            return Err(CliError::BadInput(format!(
                "--rate-hz: {r} is out of range (0, 1e7]"
            )));
        }
        cfg.rate_hz = r;
    }
    cfg.poll = Duration::from_millis(a.poll_ms.clamp(1, 1000));
    cfg.final_grace = Duration::from_millis(a.grace_ms.min(60_000));
    if let Some(s) = a.max_seconds {
        if !(s.is_finite() && s > 0.0 && s < 1e7) {
            return Err(CliError::BadInput(format!(
                "--max-seconds: {s} is out of range (0, 1e7)"
            )));
        }
        cfg.max_duration = Some(Duration::from_secs_f64(s));
    }
    let stop = install_signal_handlers();
    let fail = |e: LoggerError| match e {
        LoggerError::Invalid { .. } => CliError::BadInput(e.to_string()),
        // The log could not be written (a full disk, an I/O error): the record is lost
        // from here on, which the supervisor tells apart by the exit code.
        LoggerError::Log(crate::recorder::RunLogError::Io { .. }) => {
            CliError::RecordIncomplete(format!("{e} (the run log is incomplete)"))
        }
        other => CliError::Failed(other.to_string()),
    };
    let logger = Logger::open(cfg).map_err(fail)?;
    let s = logger.run(stop).map_err(fail)?;
    shared::errln!(
        "logger: {} records ({} state, {} command, {} timing, {} tick, {} run descriptions), {} samples lost in {} seq gaps, stopped by {:?} -> {}",
        s.end.records,
        s.samples[0],
        s.samples[1],
        s.samples[2],
        s.samples[3],
        s.descriptions,
        s.end.dropped,
        s.end.seq_gaps,
        s.stopped_by,
        a.out.display()
    );
    Ok(())
}
