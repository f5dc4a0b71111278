//! `bench sweep`: a grid of station-keeping scenarios run in process over all cores,
//! written as CSV and Markdown tables (see [`crate::sweep`]); `--shard I/N` runs one
//! part, `--rows FILE` writes rows as they complete (`--resume` continues such a file),
//! and `bench sweep merge` ([`super::sweep_merge`]) joins shards into the whole table.

use clap::Args;
use std::io::IsTerminal;
use std::path::PathBuf;
use std::time::Instant;

use super::CliError;
use crate::keepers::{Kind, Tuning};
use crate::sweep::journal::{Header, Journal};
use crate::sweep::shard::Shard;
use crate::sweep::{self, ExactStep, Grid, Heading, Row, Setup, CLI_FLAGS, STARTS};
use controller::cost::CostWeights;
use controller::pid::PidGains;
use shared::config::check_range;

/// `bench sweep` arguments. Lists are comma-separated; a flag given overrides the same
/// key of `--grid`.
#[derive(Debug, Args)]
#[command(args_conflicts_with_subcommands = true)]
pub struct SweepArgs {
    /// `merge`: join shards' rows files.
    #[command(subcommand)]
    pub command: Option<SweepCommand>,
    /// Grid file (TOML: currents, directions_deg, starts = [[x, y], …], seeds,
    /// controllers, heading, disturbance, noise, duration, target).
    #[arg(long, value_name = "FILE")]
    pub grid: Option<PathBuf>,
    /// Current speeds (fraction of U0), each in [0, 2].
    #[arg(long, value_delimiter = ',', allow_hyphen_values = true)]
    pub currents: Option<Vec<f64>>,
    /// Directions the current comes from, relative to the initial heading (deg), each in
    /// [-180, 180].
    #[arg(long, value_delimiter = ',', allow_hyphen_values = true)]
    pub directions: Option<Vec<f64>>,
    /// Number of start points, the first N of (0, 4), (0, −4), (−3, −5), (−2, 6), (8, 3),
    /// (2, −7) L.
    #[arg(long, allow_hyphen_values = true)]
    pub starts: Option<i64>,
    /// Number of seeds (1..=N): the sensor noise's seed with `--noise`, the disturbance's
    /// phases with `--disturbance` (seed 1: the paper's).
    #[arg(long, allow_hyphen_values = true)]
    pub seeds: Option<i64>,
    /// Controllers.
    #[arg(long, value_enum, value_delimiter = ',')]
    pub controllers: Option<Vec<Kind>>,
    /// Target heading rule.
    #[arg(long, value_enum)]
    pub heading: Option<Heading>,
    /// Shorthand for `--heading weathervane`: the target heading is "weathervane" wherever
    /// the current is not along the initial heading.
    #[arg(long, conflicts_with = "heading")]
    pub weathervane: bool,
    /// The paper's eq. 23 disturbance on.
    #[arg(long)]
    pub disturbance: bool,
    /// The reference sensor noise on (GNSS σ 1 m 1 Hz with dropouts, heading σ 0.1°, …).
    #[arg(long)]
    pub noise: bool,
    /// Run length (L/U0; 60 = 1500 steps).
    #[arg(long)]
    pub duration: Option<f64>,
    /// Rudder-move cost C4 for `arma` and `exact` in every run, in [0, 1] (default:
    /// `controller::cost::NOISY_INSTRUMENTS_C4` with `--noise`, 0 without, as `bench
    /// sim` decides from the instruments).
    #[arg(long)]
    pub c4: Option<f64>,
    /// Worker threads (default: all cores; 1 = serial).
    #[arg(long)]
    pub threads: Option<usize>,
    /// PID gains file (TOML with the keys of `controller::pid::PidGains`).
    #[arg(long, value_name = "FILE")]
    pub pid_gains: Option<PathBuf>,
    /// Write the CSV table here.
    #[arg(long, value_name = "FILE")]
    pub csv: Option<PathBuf>,
    /// Write the Markdown table here (it is also printed).
    #[arg(long, value_name = "FILE")]
    pub markdown: Option<PathBuf>,
    /// Instead of the table: tune the PID's gains on this grid by a coordinate search of
    /// at most this many rounds (from `--pid-gains` or the defaults); prints the gains as
    /// TOML (see docs/tuning.md).
    #[arg(long, value_name = "ROUNDS")]
    pub tune_pid: Option<usize>,
    /// Run only shard I of N (I from 1 to N: the items whose index is I − 1 modulo N),
    /// or `auto` / `auto/N` to read the index (and count) from the scheduler's
    /// environment: SLURM_ARRAY_TASK_ID (with SLURM_ARRAY_TASK_MIN and
    /// SLURM_ARRAY_TASK_COUNT), JOB_COMPLETION_INDEX or HQ_TASK_ID (0-based, count N
    /// given).
    #[arg(long, value_name = "I/N|auto|auto/N")]
    pub shard: Option<String>,
    /// Append each row to this file the moment its run completes (CSV lines with the item
    /// number; `bench sweep merge` joins such files). Replaced unless `--resume`.
    #[arg(long, value_name = "FILE")]
    pub rows: Option<PathBuf>,
    /// Continue the `--rows` file: run only the items it does not hold yet (a file of
    /// another grid or shard is refused).
    #[arg(long, requires = "rows")]
    pub resume: bool,
    /// The percentile shown beside the median and the worst over seeds, in [0, 100].
    #[arg(long, default_value_t = 90.0)]
    pub percentile: f64,
    /// How `exact` integrates each candidate: `plant` (the plant's own four RKF45
    /// sub-steps) or `rk4` (one RK4 step per plant step, faster).
    #[arg(long, value_enum, default_value_t = ExactStep::Plant)]
    pub exact_step: ExactStep,
    /// No progress bar.
    #[arg(long)]
    pub quiet: bool,
}

/// `bench sweep`'s subcommands.
#[derive(Debug, clap::Subcommand)]
pub enum SweepCommand {
    /// Join shards' `--rows` files into the unsharded table (every item exactly once).
    Merge(super::sweep_merge::MergeArgs),
}

fn count(flag: &str, n: i64, max: usize) -> Result<usize, CliError> {
    check_range(flag, n as f64, 1.0, max as f64, false)?;
    Ok(n as usize)
}

/// The grid of the file and flags.
pub fn grid_of(a: &SweepArgs) -> Result<Grid, CliError> {
    let mut g = match &a.grid {
        Some(p) => {
            let text = std::fs::read_to_string(p)
                .map_err(|e| CliError::BadInput(format!("--grid {}: {e}", p.display())))?;
            toml::from_str::<Grid>(&text).map_err(|e| {
                CliError::BadInput(format!("--grid {}: {}", p.display(), e.message().trim()))
            })?
        }
        None => Grid::default(),
    };
    if a.grid.is_some() {
        // Errors in the file's own values name the file's keys.
        g.validate(&sweep::GridFlags {
            currents: "currents",
            directions: "directions_deg",
            starts: "starts",
            seeds: "seeds",
            controllers: "controllers",
            duration: "duration",
        })?;
    }
    if let Some(v) = &a.currents {
        g.currents = v.clone();
    }
    if let Some(v) = &a.directions {
        g.directions_deg = v.clone();
    }
    if let Some(n) = a.starts {
        let n = count("--starts", n, STARTS.len())?;
        g.starts = STARTS[..n].iter().map(|&(x, y)| [x, y]).collect();
    }
    if let Some(n) = a.seeds {
        let n = count("--seeds", n, 1_000_000)?;
        g.seeds = (1..=n as u64).collect();
    }
    if let Some(v) = &a.controllers {
        g.controllers = v.clone();
    }
    if let Some(h) = a.heading {
        g.heading = h;
    }
    if a.weathervane {
        g.heading = Heading::Weathervane;
    }
    g.disturbance |= a.disturbance;
    g.noise |= a.noise;
    if let Some(d) = a.duration {
        g.duration = d;
    }
    g.validate(&CLI_FLAGS)?;
    Ok(g)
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

pub(super) fn write(p: &PathBuf, text: &str) -> Result<(), CliError> {
    std::fs::write(p, text)
        .map_err(|e| CliError::Failed(format!("cannot write {}: {e}", p.display())))
}

/// The shard of `--shard` (the whole grid without it).
pub fn shard_of(a: &Option<String>) -> Result<Shard, CliError> {
    match a {
        None => Ok(Shard::ALL),
        Some(t) => Shard::parse(t, &|k| std::env::var(k).ok())
            .map_err(|e| CliError::BadInput(e.to_string())),
    }
}

/// The tables printed after a sweep (and after a merge): per case, per controller, and
/// with more than one seed the spread over seeds.
pub fn tables(rows: &[Row], grid: &Grid, percentile: f64) -> String {
    let mut md = sweep::markdown(rows, &grid.controllers);
    md += "\n";
    md += &sweep::summary(rows, &grid.controllers);
    if grid.seeds.len() > 1 {
        md += "\nOver seeds:\n\n";
        md += &sweep::stats::markdown(rows, &grid.controllers, percentile);
    }
    md
}

/// Runs `bench sweep`.
pub fn run(a: SweepArgs) -> Result<(), CliError> {
    if let Some(SweepCommand::Merge(m)) = a.command {
        return super::sweep_merge::run(m);
    }
    let grid = grid_of(&a)?;
    if let Some(t) = a.threads {
        check_range("--threads", t as f64, 1.0, 1024.0, false)?;
    }
    check_range("--percentile", a.percentile, 0.0, 100.0, false)?;
    let shard = shard_of(&a.shard)?;
    let vessel = shared::VesselConfig::mariner();
    let setup = Setup {
        vessel: &vessel,
        tuning: Tuning {
            horizon: super::sim::DEFAULT_HORIZON,
            weights: CostWeights::default(),
            search: controller::arma::ArmaConfig::default().search,
        },
        pid: pid_gains(&a.pid_gains)?,
        c4: a.c4,
        exact_step: a.exact_step,
    };
    if let Some(c4) = a.c4 {
        check_range("--c4", c4, 0.0, 1.0, false)?;
    }
    if let Some(rounds) = a.tune_pid {
        let t0 = Instant::now();
        let (g, j) = sweep::tune_pid(&grid, &setup, a.threads, rounds, &mut |l| {
            if !a.quiet {
                eprintln!("{l}")
            }
        });
        eprintln!("tuned in {:.1} s, J = {j:.5}", t0.elapsed().as_secs_f64());
        print!(
            "{}",
            toml::to_string(&g).map_err(|e| CliError::Failed(e.to_string()))?
        );
        return Ok(());
    }
    let header = Header::of(&grid, shard);
    let (journal, mut done) = match (&a.rows, a.resume) {
        (None, _) => (None, Vec::new()),
        (Some(p), false) => (Some(Journal::create(p, &header)), Vec::new()),
        (Some(p), true) => {
            let (j, rows) = Journal::resume(p, &header).map_err(|e| match e {
                sweep::journal::JournalError::Io { .. } => CliError::Failed(e.to_string()),
                _ => CliError::BadInput(format!("--resume: {e}")),
            })?;
            (Some(Ok(j)), rows)
        }
    };
    let journal = journal
        .transpose()
        .map_err(|e| CliError::Failed(e.to_string()))?;
    let have: std::collections::HashSet<usize> = done.iter().map(|(i, _)| *i).collect();
    let todo: Vec<(usize, sweep::Case, Kind)> = grid
        .items()
        .into_iter()
        .enumerate()
        .filter(|(i, _)| shard.owns(*i) && !have.contains(i))
        .map(|(i, (c, k))| (i, c, k))
        .collect();
    let n_runs = todo.len();
    let bar = if a.quiet || !std::io::stderr().is_terminal() {
        indicatif::ProgressBar::hidden()
    } else {
        let b = indicatif::ProgressBar::new(n_runs as u64);
        b.set_style(
            indicatif::ProgressStyle::with_template(&format!(
                "shard {shard} {{elapsed_precise}} [{{bar:40}}] {{pos}}/{{len}} runs, eta {{eta}}"
            ))
            .map_err(|e| CliError::Failed(e.to_string()))?,
        );
        b
    };
    if !done.is_empty() && !a.quiet {
        eprintln!(
            "--resume: {} rows already in the file, {n_runs} to run",
            done.len()
        );
    }
    let threads = a.threads.unwrap_or_else(rayon::current_num_threads);
    let t0 = Instant::now();
    use std::sync::atomic::{AtomicU64, Ordering};
    let per_kind: Vec<AtomicU64> = grid.controllers.iter().map(|_| AtomicU64::new(0)).collect();
    let new = sweep::run_items(&grid, &setup, Some(threads), &todo, &|i, r, ns| {
        if let Some(j) = &journal {
            j.append(i, r)?;
        }
        if let Some(k) = grid.controllers.iter().position(|&c| c == r.controller) {
            per_kind[k].fetch_add(ns, Ordering::Relaxed);
        }
        bar.inc(1);
        Ok(())
    })
    .map_err(|e| CliError::Failed(e.to_string()))?;
    let per_kind: Vec<f64> = per_kind
        .into_iter()
        .map(|a| a.into_inner() as f64 / 1e9)
        .collect();
    let cpu_s: f64 = per_kind.iter().sum();
    let wall = t0.elapsed().as_secs_f64();
    bar.finish_and_clear();
    done.extend(new);
    done.sort_by_key(|(i, _)| *i);
    let rows: Vec<Row> = done.into_iter().map(|(_, r)| r).collect();
    if let Some(p) = &a.csv {
        write(p, &sweep::csv(&rows))?;
    }
    let mut md = tables(&rows, &grid, a.percentile);
    let n_k = grid.controllers.len().max(1);
    // Scenarios run now: runs over controllers (a shard may split a case's controllers).
    let n_cases = n_runs as f64 / n_k as f64;
    let steps = (grid.duration / shared::config::DEFAULT_DT_ND).round();
    let per_core = n_cases / wall / threads as f64;
    if shard != Shard::ALL {
        md += &format!("\nshard {shard}: {} of {} runs\n", rows.len(), header.items);
    }
    md += &format!(
        "\n{n_cases} scenarios × {n_k} controllers = {n_runs} runs of {steps} steps in {wall:.2} s on {threads} threads: \
         {:.1} scenarios/min ({per_core:.3} scenarios/s/core), {:.1} runs/min\n",
        n_cases / wall * 60.0,
        n_runs as f64 / wall * 60.0,
    );
    md += &format!(
        "CPU time {cpu_s:.2} s ({:.1} ms per run): {:.0} scenarios/min on 2 cores at full use \
         ({:.0} runs/min), whatever else the machine runs\n",
        cpu_s / n_runs.max(1) as f64 * 1e3,
        2.0 * 60.0 * n_cases / cpu_s,
        2.0 * 60.0 * n_runs as f64 / cpu_s,
    );
    for (k, s) in grid.controllers.iter().zip(&per_kind) {
        md += &format!(
            "  {}: {:.1} ms CPU per run of {steps} steps ({:.0} runs/min on 2 cores)\n",
            sweep::kind_name(*k),
            s / n_cases.max(1.0) * 1e3,
            2.0 * 60.0 * n_cases / s,
        );
    }
    if let Some(p) = &a.markdown {
        write(p, &md)?;
    }
    print!("{md}");
    Ok(())
}
