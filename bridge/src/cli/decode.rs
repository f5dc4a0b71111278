//! `sensor-bridge decode`: arguments and the run.

use std::path::PathBuf;

use clap::Args;
use shared::cli::CliError;

use crate::decode::{decode_file, DecodeError, DecodeOptions};
use crate::geo::LatLon;
use crate::nmea::line::ChecksumPolicy;

/// Arguments of `decode`.
#[derive(Debug, Args)]
pub struct DecodeArgs {
    /// The NMEA 0183 file (one sentence per line; `#` lines are comments).
    pub file: PathBuf,
    /// One JSON object per line instead of text columns.
    #[arg(long)]
    pub json: bool,
    /// Datum of the local frame, decimal degrees (default: the first valid fix).
    #[arg(long, value_name = "LAT,LON", value_parser = parse_datum, allow_hyphen_values = true)]
    pub datum: Option<LatLon>,
    /// Accept sentences without a `*hh` checksum (counted as `unchecked`).
    #[arg(long)]
    pub accept_missing_checksum: bool,
}

fn parse_datum(s: &str) -> Result<LatLon, String> {
    LatLon::parse(s).map_err(|e| e.to_string())
}

/// Runs `decode` to stdout; a closed pipe ends it quietly.
pub fn run(a: DecodeArgs) -> Result<(), CliError> {
    let opts = DecodeOptions {
        json: a.json,
        datum: a.datum,
        policy: if a.accept_missing_checksum {
            ChecksumPolicy::AcceptMissing
        } else {
            ChecksumPolicy::Require
        },
    };
    let stdout = std::io::stdout();
    let mut out = std::io::BufWriter::new(stdout.lock());
    let mut err = std::io::stderr();
    match decode_file(&a.file, opts, &mut out, &mut err) {
        Ok(_) => Ok(()),
        Err(e) if e.is_broken_pipe() => Ok(()),
        Err(e @ DecodeError::Read { .. }) => Err(CliError::BadInput(e.to_string())),
        Err(e) => Err(CliError::Failed(e.to_string())),
    }
}
