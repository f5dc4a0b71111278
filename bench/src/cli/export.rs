//! `bench export LOG --csv DIR`: one CSV file per sample type of a run log.
//!
//! `state.csv`, `command.csv`, `timing.csv` and `tick.csv`, each with a header row whose
//! column names carry their unit (`_ns`, `_m`, `_rad`, `_mps`, `_radps`, `_s`, `_nd` for
//! non-dimensional; flags, modes and outcomes are the integers of `shared::sample`).
//! The processes' run descriptions go to `descriptions.json` (a JSON array, in log
//! order). Records are written in log order; numbers use Rust's shortest exact decimal form, so
//! pandas (`read_csv`) and spreadsheets read them as numbers.

use clap::Args;
use std::fmt::Write as _;
use std::io::Write as _;
use std::path::{Path, PathBuf};

use super::CliError;
use crate::recorder::{LogReader, Record, RunLogError};

/// `bench export` arguments.
#[derive(Debug, Args)]
pub struct ExportArgs {
    /// Run log (`run.dplog`).
    #[arg(value_name = "LOG")]
    pub log: PathBuf,
    /// Directory for the CSV files (created if missing).
    #[arg(long, value_name = "DIR")]
    pub csv: PathBuf,
}

/// Export failures.
#[derive(Debug, thiserror::Error)]
pub enum ExportError {
    /// The log is missing or corrupt.
    #[error(transparent)]
    Log(#[from] RunLogError),
    /// A CSV file could not be written.
    #[error("{path}: {source}")]
    Write {
        /// File.
        path: String,
        /// OS error.
        source: std::io::Error,
    },
}

/// Column headers of the four files.
pub const STATE_COLUMNS: &str = "seq,t_sim_s,t_pub_ns,x_m,y_m,psi_rad,u_mps,v_mps,r_radps,rudder_rad,thrust_nd,wake_late_ns,consecutive_misses,flags";
/// `command.csv` header.
pub const COMMAND_COLUMNS: &str =
    "seq,t_state_pub_ns,t_state_recv_ns,t_cmd_pub_ns,rudder_rad,thrust_nd,mode";
/// `timing.csv` header.
pub const TIMING_COLUMNS: &str =
    "seq,train_ns,predict_ns,optimise_ns,core_ns,core_cpu_ns,wait_start_ns,optimiser_iterations,rejection";
/// `tick.csv` header.
pub const TICK_COLUMNS: &str = "seq,due_ns,wake_ns,state_pub_ns,deadline_ns,cmd_recv_ns,wait_end_ns,period,skipped_before,rudder_rad,thrust_nd,outcome,late_dropped";

/// What was exported.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct ExportSummary {
    /// Rows per file: state, command, timing, tick.
    pub rows: [u64; 4],
    /// Run descriptions written to `descriptions.json`.
    pub descriptions: u64,
    /// The log was cut short or not closed.
    pub truncated: bool,
}

struct Csv {
    path: PathBuf,
    out: std::io::BufWriter<std::fs::File>,
    line: String,
}

impl Csv {
    fn create(dir: &Path, name: &str, header: &str) -> Result<Self, ExportError> {
        let path = dir.join(name);
        let f = std::fs::File::create(&path).map_err(|source| ExportError::Write {
            path: path.display().to_string(),
            source,
        })?;
        let mut c = Csv {
            path,
            out: std::io::BufWriter::new(f),
            line: String::new(),
        };
        c.line.push_str(header);
        c.emit()?;
        Ok(c)
    }

    fn emit(&mut self) -> Result<(), ExportError> {
        self.line.push('\n');
        let r = self.out.write_all(self.line.as_bytes());
        self.line.clear();
        r.map_err(|source| ExportError::Write {
            path: self.path.display().to_string(),
            source,
        })
    }

    fn row(&mut self, fields: &[&dyn std::fmt::Display]) -> Result<(), ExportError> {
        for (i, f) in fields.iter().enumerate() {
            if i > 0 {
                self.line.push(',');
            }
            let _ = write!(self.line, "{f}");
        }
        self.emit()
    }

    fn finish(mut self) -> Result<(), ExportError> {
        self.out.flush().map_err(|source| ExportError::Write {
            path: self.path.display().to_string(),
            source,
        })
    }
}

/// Writes the four CSV files of `log` into `dir`.
pub fn export_csv(log: &Path, dir: &Path) -> Result<ExportSummary, ExportError> {
    let mut reader = LogReader::open(log)?;
    std::fs::create_dir_all(dir).map_err(|source| ExportError::Write {
        path: dir.display().to_string(),
        source,
    })?;
    let mut state = Csv::create(dir, "state.csv", STATE_COLUMNS)?;
    let mut command = Csv::create(dir, "command.csv", COMMAND_COLUMNS)?;
    let mut timing = Csv::create(dir, "timing.csv", TIMING_COLUMNS)?;
    let mut tick = Csv::create(dir, "tick.csv", TICK_COLUMNS)?;
    let mut sum = ExportSummary::default();
    let mut descriptions = Vec::new();
    while let Some(rec) = reader.next_record()? {
        match rec {
            Record::State(s) => {
                sum.rows[0] += 1;
                state.row(&[
                    &s.seq,
                    &s.t_sim,
                    &s.t_pub_ns,
                    &s.x,
                    &s.y,
                    &s.psi,
                    &s.u,
                    &s.v,
                    &s.r,
                    &s.rudder,
                    &s.thrust,
                    &s.wake_late_ns,
                    &s.consecutive_misses,
                    &s.flags,
                ])?;
            }
            Record::Command(c) => {
                sum.rows[1] += 1;
                command.row(&[
                    &c.seq,
                    &c.t_state_pub_ns,
                    &c.t_state_recv_ns,
                    &c.t_cmd_pub_ns,
                    &c.rudder,
                    &c.thrust,
                    &c.mode,
                ])?;
            }
            Record::Timing(t) => {
                sum.rows[2] += 1;
                timing.row(&[
                    &t.seq,
                    &t.train_ns,
                    &t.predict_ns,
                    &t.optimise_ns,
                    &t.core_ns,
                    &t.core_cpu_ns,
                    &t.wait_start_ns,
                    &t.optimiser_iterations,
                    &t.rejection,
                ])?;
            }
            Record::Tick(t) => {
                sum.rows[3] += 1;
                tick.row(&[
                    &t.seq,
                    &t.due_ns,
                    &t.wake_ns,
                    &t.state_pub_ns,
                    &t.deadline_ns,
                    &t.cmd_recv_ns,
                    &t.wait_end_ns,
                    &t.period,
                    &t.skipped_before,
                    &t.rudder,
                    &t.thrust,
                    &t.outcome,
                    &t.late_dropped,
                ])?;
            }
            Record::Description { json } => {
                sum.descriptions += 1;
                // Kept as written; a description that is not JSON is kept as a string.
                descriptions
                    .push(serde_json::from_str(&json).unwrap_or(serde_json::Value::String(json)));
            }
            Record::Dropped { .. } | Record::SeqGap { .. } | Record::End { .. } => {}
        }
    }
    sum.truncated = reader.truncated();
    let path = dir.join("descriptions.json");
    let text = serde_json::to_string_pretty(&descriptions).unwrap_or_default() + "\n";
    std::fs::write(&path, text).map_err(|source| ExportError::Write {
        path: path.display().to_string(),
        source,
    })?;
    for c in [state, command, timing, tick] {
        c.finish()?;
    }
    Ok(sum)
}

/// Runs `bench export`.
pub fn run(a: ExportArgs) -> Result<(), CliError> {
    let s = export_csv(&a.log, &a.csv).map_err(|e| match e {
        ExportError::Log(_) => CliError::BadInput(e.to_string()),
        ExportError::Write { .. } => CliError::Failed(e.to_string()),
    })?;
    println!(
        "exported {} state, {} command, {} timing, {} tick rows and {} run descriptions to {}{}",
        s.rows[0],
        s.rows[1],
        s.rows[2],
        s.rows[3],
        s.descriptions,
        a.csv.display(),
        if s.truncated {
            " (the log is truncated: rows up to the last complete record)"
        } else {
            ""
        }
    );
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::recorder::{Header, LogWriter};
    use shared::{StateSample, TickSample};

    /// Catches a sample field going to the wrong column or missing, a unit-less header,
    /// a run description not exported, and a missing log not being an input error.
    #[test]
    fn csv_files_have_unit_headers_and_one_row_per_record() {
        let dir = std::env::temp_dir().join(format!("export-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        let log = dir.join("run.dplog");
        let mut w = LogWriter::create(&log, &Header::new("t-export")).unwrap();
        for k in 0..3 {
            w.write(&Record::State(StateSample {
                seq: k,
                x: 0.5 * k as f64,
                psi: -1e-9,
                ..Default::default()
            }))
            .unwrap();
        }
        w.write(&Record::Tick(TickSample {
            seq: 0,
            wait_end_ns: 5,
            period: 7,
            skipped_before: 2,
            outcome: 1,
            ..Default::default()
        }))
        .unwrap();
        let mut d =
            shared::describe::RunDescription::new(shared::describe::Role::Plant, "t-export");
        d.scenario_toml = "[scenario]\n".into();
        w.write(&Record::Description {
            json: serde_json::to_string(&d).unwrap(),
        })
        .unwrap();
        w.finish().unwrap();
        let out = dir.join("csv");
        let s = export_csv(&log, &out).unwrap();
        assert_eq!(s.rows, [3, 0, 0, 1]);
        assert_eq!(s.descriptions, 1);
        let ds: Vec<shared::describe::RunDescription> =
            serde_json::from_str(&std::fs::read_to_string(out.join("descriptions.json")).unwrap())
                .unwrap();
        assert_eq!(ds, vec![d]);
        assert!(!s.truncated);
        let read = |n: &str| std::fs::read_to_string(out.join(n)).unwrap();
        let state = read("state.csv");
        let lines: Vec<&str> = state.lines().collect();
        assert_eq!(lines[0], STATE_COLUMNS);
        assert_eq!(lines.len(), 4);
        assert_eq!(lines[2], "1,0,0,0.5,0,-0.000000001,0,0,0,0,0,0,0,0");
        let cols = lines[0].split(',').count();
        assert!(lines.iter().all(|l| l.split(',').count() == cols));
        assert!(lines[0].contains("x_m") && lines[0].contains("psi_rad"));
        assert_eq!(read("command.csv").trim_end(), COMMAND_COLUMNS);
        assert_eq!(read("timing.csv").trim_end(), TIMING_COLUMNS);
        let tick = read("tick.csv");
        assert_eq!(tick.lines().next(), Some(TICK_COLUMNS));
        // The v2 fields (wait end, period, periods skipped) are exported in their columns.
        assert_eq!(tick.lines().nth(1), Some("0,0,0,0,0,0,5,7,2,0,0,1,0"));
        // A missing log is a log error (exit code 2 in the CLI).
        let e = export_csv(&dir.join("nope.dplog"), &out).unwrap_err();
        assert!(matches!(e, ExportError::Log(_)), "{e}");
        std::fs::remove_dir_all(&dir).ok();
    }
}
