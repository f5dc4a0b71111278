//! The arguments `bench sweep` and `bench capability` share, written once: how every run
//! is made ([`JobArgs`]: disturbance, noise, C4, `exact`'s integration, PID gains,
//! threads, progress bar) and how the job is split ([`ShardArgs`]: `--shard`, `--rows`,
//! `--resume`; see [`crate::sweep::shard`] and [`crate::sweep::journal`]), and what both
//! do with them (the [`Setup`], the rows file, the progress bar, writing outputs).

use clap::Args;
use std::io::IsTerminal;
use std::path::PathBuf;

use super::CliError;
use crate::keepers::Tuning;
use crate::sweep::journal::{Header, Journal, JournalError, Record};
use crate::sweep::shard::Shard;
use crate::sweep::{ExactStep, Setup};
use controller::cost::CostWeights;
use controller::pid::PidGains;
use shared::config::check_range;

/// The run arguments of `bench sweep` and `bench capability`.
#[derive(Debug, Clone, Args)]
pub struct JobArgs {
    /// The paper's eq. 23 disturbance on, phases seeded (seed 1: the paper's).
    #[arg(long)]
    pub disturbance: bool,
    /// The reference sensor noise on, seeded (GNSS σ 1 m 1 Hz with dropouts, heading σ
    /// 0.1°, …).
    #[arg(long)]
    pub noise: bool,
    /// Rudder-move cost C4 for `arma` and `exact` in every run, in [0, 1] (default:
    /// `controller::cost::NOISY_INSTRUMENTS_C4` with `--noise`, 0 without, as `bench
    /// sim` decides from the instruments).
    #[arg(long)]
    pub c4: Option<f64>,
    /// How `exact` integrates each candidate: `plant` (the plant's own four RKF45
    /// sub-steps) or `rk4` (one RK4 step per plant step, faster).
    #[arg(long, value_enum, default_value_t = ExactStep::Plant)]
    pub exact_step: ExactStep,
    /// PID gains file (TOML with the keys of `controller::pid::PidGains`).
    #[arg(long, value_name = "FILE")]
    pub pid_gains: Option<PathBuf>,
    /// Worker threads, in [1, 1024] (default: all cores; 1 = serial).
    #[arg(long)]
    pub threads: Option<usize>,
    /// No progress bar.
    #[arg(long)]
    pub quiet: bool,
    /// `--shard`, `--rows`, `--resume`.
    #[command(flatten)]
    pub sharding: ShardArgs,
}

impl JobArgs {
    /// The setup every run of the job uses, on `vessel`; `--threads`, `--c4` and
    /// `--pid-gains` checked.
    pub fn setup<'v>(&self, vessel: &'v shared::VesselConfig) -> Result<Setup<'v>, CliError> {
        if let Some(t) = self.threads {
            check_range("--threads", t as f64, 1.0, 1024.0, false)?;
        }
        if let Some(c4) = self.c4 {
            check_range("--c4", c4, 0.0, 1.0, false)?;
        }
        Ok(Setup {
            vessel,
            tuning: Tuning {
                horizon: super::sim::DEFAULT_HORIZON,
                weights: CostWeights::default(),
                search: controller::arma::ArmaConfig::default().search,
            },
            pid: pid_gains(&self.pid_gains)?,
            c4: self.c4,
            exact_step: self.exact_step,
        })
    }

    /// A progress bar of `len` `what` for `shard` on stderr (hidden with `--quiet` or
    /// when stderr is not a terminal).
    pub fn bar(
        &self,
        len: usize,
        shard: Shard,
        what: &str,
    ) -> Result<indicatif::ProgressBar, CliError> {
        if self.quiet || !std::io::stderr().is_terminal() {
            return Ok(indicatif::ProgressBar::hidden());
        }
        let b = indicatif::ProgressBar::new(len as u64);
        b.set_style(
            indicatif::ProgressStyle::with_template(&format!(
                "shard {shard} {{elapsed_precise}} [{{bar:40}}] {{pos}}/{{len}} {what}, eta {{eta}}"
            ))
            .map_err(|e| CliError::Failed(e.to_string()))?,
        );
        Ok(b)
    }
}

/// `--shard`, `--rows`, `--resume`.
#[derive(Debug, Clone, Args)]
pub struct ShardArgs {
    /// Run only shard I of N (I from 1 to N: the items whose index is I − 1 modulo N),
    /// or `auto` / `auto/N` to read the index (and count) from the scheduler's
    /// environment: SLURM_ARRAY_TASK_ID (with SLURM_ARRAY_TASK_MIN and
    /// SLURM_ARRAY_TASK_COUNT), JOB_COMPLETION_INDEX or HQ_TASK_ID (0-based, count N
    /// given).
    #[arg(long, value_name = "I/N|auto|auto/N")]
    pub shard: Option<String>,
    /// Append each result to this file the moment it completes (CSV lines with the item
    /// number; the command's `merge` joins such files). Replaced unless `--resume`.
    #[arg(long, value_name = "FILE")]
    pub rows: Option<PathBuf>,
    /// Continue the `--rows` file: run only the items it does not hold yet (a file of
    /// other arguments or another shard is refused).
    #[arg(long, requires = "rows")]
    pub resume: bool,
}

/// The work of one shard: the journal to append to, the records it already holds, and
/// the numbered items still to run.
pub struct ShardWork<R, T> {
    /// The rows file (none without `--rows`).
    pub journal: Option<Journal<R>>,
    /// Records already in the file (`--resume`), in file order.
    pub done: Vec<(usize, R)>,
    /// The shard's items not yet done, with their item numbers, in item order.
    pub todo: Vec<(usize, T)>,
}

impl ShardArgs {
    /// The shard of `--shard` (the whole job without it).
    pub fn shard(&self) -> Result<Shard, CliError> {
        match &self.shard {
            None => Ok(Shard::ALL),
            Some(t) => Shard::parse(t, &|k| std::env::var(k).ok())
                .map_err(|e| CliError::BadInput(e.to_string())),
        }
    }

    /// The rows file to append to (none without `--rows`) and the records it already
    /// holds (with `--resume`). A file of another job or shard is bad input.
    #[allow(clippy::type_complexity)]
    pub fn open<R: Record>(
        &self,
        header: &Header,
    ) -> Result<(Option<Journal<R>>, Vec<(usize, R)>), CliError> {
        let failed = |e: JournalError| CliError::Failed(e.to_string());
        match (&self.rows, self.resume) {
            (None, _) => Ok((None, Vec::new())),
            (Some(p), false) => Ok((
                Some(Journal::create(p, header).map_err(failed)?),
                Vec::new(),
            )),
            (Some(p), true) => {
                let (j, rows) = Journal::resume(p, header).map_err(|e| match e {
                    JournalError::Io { .. } => failed(e),
                    _ => CliError::BadInput(format!("--resume: {e}")),
                })?;
                Ok((Some(j), rows))
            }
        }
    }

    /// Opens the rows file of `header` (as [`ShardArgs::open`]) and picks, of the job's
    /// `items` (in item order), those `header.shard` owns that the file does not hold yet.
    pub fn work<R: Record, T: Clone>(
        &self,
        header: &Header,
        items: &[T],
    ) -> Result<ShardWork<R, T>, CliError> {
        let (journal, done) = self.open::<R>(header)?;
        let have: std::collections::HashSet<usize> = done.iter().map(|(i, _)| *i).collect();
        let todo = items
            .iter()
            .enumerate()
            .filter(|(i, _)| header.shard.owns(*i) && !have.contains(i))
            .map(|(i, t)| (i, t.clone()))
            .collect();
        Ok(ShardWork {
            journal,
            done,
            todo,
        })
    }
}

/// Loads `--pid-gains` or the defaults.
pub fn pid_gains(p: &Option<PathBuf>) -> Result<PidGains, CliError> {
    let Some(p) = p else {
        return Ok(PidGains::default());
    };
    let text = std::fs::read_to_string(p)
        .map_err(|e| CliError::BadInput(format!("--pid-gains {}: {e}", p.display())))?;
    toml::from_str(&text).map_err(|e| {
        CliError::BadInput(format!(
            "--pid-gains {}: {}",
            p.display(),
            e.message().trim()
        ))
    })
}

/// Writes an output file.
pub fn write(p: &PathBuf, text: &str) -> Result<(), CliError> {
    std::fs::write(p, text)
        .map_err(|e| CliError::Failed(format!("cannot write {}: {e}", p.display())))
}
