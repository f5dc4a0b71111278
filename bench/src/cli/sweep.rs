//! `bench sweep`: a grid of station-keeping scenarios run in process over all cores,
//! written as CSV and Markdown tables (see [`crate::sweep`]); `--shard I/N` runs one
//! part, `--rows FILE` writes rows as they complete (`--resume` continues such a file),
//! and `bench sweep merge` ([`super::sweep_merge`]) joins shards into the whole table.

use clap::Args;
use std::path::PathBuf;
use std::time::Instant;

use super::shard_args::{write, JobArgs};
use super::CliError;
use crate::keepers::Kind;
use crate::sweep::journal::Header;
use crate::sweep::shard::Shard;
use crate::sweep::{self, Grid, Heading, Row, CLI_FLAGS, STARTS};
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
    /// Run length (L/U0; 60 = 1500 steps).
    #[arg(long)]
    pub duration: Option<f64>,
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
    /// The percentile shown beside the median and the worst over seeds, in [0, 100].
    #[arg(long, default_value_t = 90.0)]
    pub percentile: f64,
    /// Disturbance, noise, C4, `exact`'s integration, PID gains, threads, sharding.
    #[command(flatten)]
    pub job: JobArgs,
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
    g.disturbance |= a.job.disturbance;
    g.noise |= a.job.noise;
    if let Some(d) = a.duration {
        g.duration = d;
    }
    g.validate(&CLI_FLAGS)?;
    Ok(g)
}

/// Runs `bench sweep`.
pub fn run(a: SweepArgs) -> Result<(), CliError> {
    if let Some(SweepCommand::Merge(m)) = a.command {
        return super::sweep_merge::run(m);
    }
    let grid = grid_of(&a)?;
    check_range("--percentile", a.percentile, 0.0, 100.0, false)?;
    let shard = a.job.sharding.shard()?;
    let vessel = shared::VesselConfig::mariner();
    let setup = a.job.setup(&vessel)?;
    if let Some(rounds) = a.tune_pid {
        let t0 = Instant::now();
        let (g, j) = sweep::tune_pid(&grid, &setup, a.job.threads, rounds, &mut |l| {
            if !a.job.quiet {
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
    let header = Header::of(&grid, &setup.describe(), shard);
    let work = a.job.sharding.work::<Row, _>(&header, &grid.items())?;
    let (journal, mut done) = (work.journal, work.done);
    let todo: Vec<(usize, sweep::Case, Kind)> =
        work.todo.into_iter().map(|(i, (c, k))| (i, c, k)).collect();
    let n_runs = todo.len();
    let bar = a.job.bar(n_runs, shard, "runs")?;
    if !done.is_empty() && !a.job.quiet {
        eprintln!(
            "--resume: {} rows already in the file, {n_runs} to run",
            done.len()
        );
    }
    let threads = a.job.threads.unwrap_or_else(rayon::current_num_threads);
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
    let mut md = sweep::tables(&rows, &grid, a.percentile);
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
