//! `bench capability`: the largest current each controller holds within a footprint,
//! per direction, by bisection over seeds; JSON, CSV and a polar capability plot (see
//! [`crate::capability`] and docs/envelope.md). `--shard I/N` runs a part, `--rows FILE`
//! writes each bisection as it completes (`--resume` continues such a file), and `bench
//! capability merge` ([`super::capability_merge`]) joins shards into the whole result.

use clap::Args;
use std::time::Instant;

use super::capability_report::{report, OutputArgs};
use super::shard_args::JobArgs;
use super::CliError;
use crate::capability::{self, Entry, Footprint, Spec, SteadyLoad};
use crate::keepers::Kind;
use crate::sweep::journal::Header;
use crate::sweep::shard::Shard;
use crate::sweep::Heading;
use shared::config::check_range;

/// `bench capability` arguments.
#[derive(Debug, Args)]
#[command(args_conflicts_with_subcommands = true)]
pub struct CapabilityArgs {
    /// `merge`: join shards' rows files.
    #[command(subcommand)]
    pub command: Option<CapabilityCommand>,
    /// Directions the current comes from, relative to the target heading (deg), each in
    /// [0, 360) (default 0, 10, …, 350).
    #[arg(long, value_delimiter = ',')]
    pub directions: Option<Vec<f64>>,
    /// Controllers.
    #[arg(
        long,
        value_enum,
        value_delimiter = ',',
        default_value = "arma,exact,pid"
    )]
    pub controllers: Vec<Kind>,
    /// Seeds 1..=N every probe runs; a speed is held only if every seed holds it.
    #[arg(long, default_value_t = 3, allow_hyphen_values = true)]
    pub seeds: i64,
    /// Footprint: largest hold RMS position error (L), in (0, 100].
    #[arg(long, default_value_t = 0.05)]
    pub max_rms: f64,
    /// Footprint: largest hold position error, the excursion (L), in (0, 100].
    #[arg(long, default_value_t = 0.1)]
    pub max_excursion: f64,
    /// Bisection bracket LO,HI on the current (fraction of U0), 0 <= LO < HI <= 2.
    #[arg(long, value_delimiter = ',', default_value = "0.8,1.3")]
    pub range: Vec<f64>,
    /// Bisection tolerance (U0), in [1e-4, 0.5].
    #[arg(long, default_value_t = 0.01)]
    pub tolerance: f64,
    /// Target heading rule (as `bench sweep`).
    #[arg(long, value_enum, default_value_t = Heading::Fixed)]
    pub heading: Heading,
    /// Run length per probe (L/U0); the hold is judged over its last third.
    #[arg(long, default_value_t = 60.0)]
    pub duration: f64,
    /// Start point X,Y (L; default: on the target).
    #[arg(long, value_delimiter = ',', allow_hyphen_values = true)]
    pub start: Option<Vec<f64>>,
    /// A steady load (a mean wind, `[[force]]`) beside the current: its size as a prime
    /// force on U0², in [0, 0.01] (3e-4 is roughly a 9–15 m/s beam wind on the Mariner);
    /// it is the same in every probe. Needs `--heading fixed` or `into-current` (the
    /// load is on the ship's axes, set for the target heading).
    #[arg(long, value_name = "F")]
    pub load: Option<f64>,
    /// The direction the steady load comes from, off the current's (deg, in [-180, 180];
    /// 0: with the current, 90: from 90° clockwise of it).
    #[arg(
        long,
        value_name = "DEG",
        default_value_t = 0.0,
        allow_hyphen_values = true,
        requires = "load"
    )]
    pub load_offset: f64,
    /// Disturbance, noise, C4, `exact`'s integration, PID gains, threads, sharding.
    #[command(flatten)]
    pub job: JobArgs,
    /// Where the result goes.
    #[command(flatten)]
    pub output: OutputArgs,
}

/// `bench capability`'s subcommands.
#[derive(Debug, clap::Subcommand)]
pub enum CapabilityCommand {
    /// Join shards' `--rows` files into the unsharded result (every bisection once).
    Merge(super::capability_merge::MergeArgs),
}

const TARGET: [f64; 2] = [5.0, 0.0];

fn spec_of(a: &CapabilityArgs) -> Result<Spec, CliError> {
    let directions = a
        .directions
        .clone()
        .unwrap_or_else(|| (0..36).map(|k| 10.0 * k as f64).collect());
    if directions.is_empty() {
        return Err(CliError::BadInput(
            "--directions: must list at least one value".into(),
        ));
    }
    for &d in &directions {
        check_range("--directions", d, 0.0, 360.0, false)?;
        if d >= 360.0 {
            return Err(CliError::BadInput(format!(
                "--directions = {d} is out of range: allowed [0, 360)"
            )));
        }
    }
    if a.controllers.is_empty() {
        return Err(CliError::BadInput(
            "--controllers: must list at least one".into(),
        ));
    }
    check_range("--seeds", a.seeds as f64, 1.0, 10_000.0, false)?;
    check_range("--max-rms", a.max_rms, 1e-9, 100.0, false)?;
    check_range("--max-excursion", a.max_excursion, 1e-9, 100.0, false)?;
    let [lo, hi] = a.range[..] else {
        return Err(CliError::BadInput(format!(
            "--range: expected LO,HI, got {} values",
            a.range.len()
        )));
    };
    check_range("--range", lo, 0.0, 2.0, false)?;
    check_range("--range", hi, 0.0, 2.0, false)?;
    if lo >= hi {
        return Err(CliError::BadInput(format!(
            "--range {lo},{hi}: LO must be below HI"
        )));
    }
    check_range("--tolerance", a.tolerance, 1e-4, 0.5, false)?;
    check_range(
        "--duration",
        a.duration,
        shared::config::DEFAULT_DT_ND,
        10_000.0,
        false,
    )?;
    let start = match a.start.as_deref() {
        None => TARGET,
        Some(&[x, y]) => {
            check_range("--start", x, -100.0, 100.0, false)?;
            check_range("--start", y, -100.0, 100.0, false)?;
            [x, y]
        }
        Some(v) => {
            return Err(CliError::BadInput(format!(
                "--start: expected X,Y, got {} values",
                v.len()
            )))
        }
    };
    let load = match a.load {
        None => None,
        Some(f) => {
            check_range("--load", f, 0.0, 0.01, false)?;
            check_range("--load-offset", a.load_offset, -180.0, 180.0, false)?;
            if a.heading == Heading::Weathervane {
                return Err(CliError::BadInput(
                    "--load needs --heading fixed or into-current: the load is on the ship's \
                     axes, set for a known target heading"
                        .into(),
                ));
            }
            Some(SteadyLoad {
                force: f,
                offset_deg: a.load_offset,
            })
        }
    };
    Ok(Spec {
        directions_deg: directions,
        controllers: a.controllers.clone(),
        seeds: (1..=a.seeds as u64).collect(),
        footprint: Footprint {
            max_rms_l: a.max_rms,
            max_excursion_l: a.max_excursion,
        },
        range: [lo, hi],
        tolerance: a.tolerance,
        heading: a.heading,
        disturbance: a.job.disturbance,
        noise: a.job.noise,
        duration: a.duration,
        start,
        target: TARGET,
        load,
    })
}

/// Runs `bench capability`.
pub fn run(a: CapabilityArgs) -> Result<(), CliError> {
    if let Some(CapabilityCommand::Merge(m)) = a.command {
        return super::capability_merge::run(m);
    }
    let spec = spec_of(&a)?;
    let shard = a.job.sharding.shard()?;
    let vessel = shared::VesselConfig::mariner();
    let setup = a.job.setup(&vessel)?;
    let jobs = capability::jobs(&spec);
    let header = Header {
        shard,
        items: jobs.len(),
        // A spec of numbers, lists and enums always serialises.
        spec_json: crate::sweep::journal::with_settings(
            serde_json::to_value(&spec).unwrap_or_default(),
            &setup.describe(),
        ),
    };
    let work = a.job.sharding.work::<Entry, _>(&header, &jobs)?;
    let (journal, mut done) = (work.journal, work.done);
    let todo: Vec<(usize, Kind, f64)> =
        work.todo.into_iter().map(|(i, (k, d))| (i, k, d)).collect();
    let bar = a.job.bar(todo.len(), shard, "directions × controllers")?;
    if !done.is_empty() && !a.job.quiet {
        eprintln!(
            "--resume: {} bisections already in the file, {} to run",
            done.len(),
            todo.len()
        );
    }
    let t0 = Instant::now();
    let new = capability::run_items(&spec, &setup, a.job.threads, &todo, &|i, e| {
        if let Some(j) = &journal {
            j.append(i, e)?;
        }
        bar.inc(1);
        Ok(())
    })
    .map_err(|e| CliError::Failed(e.to_string()))?;
    bar.finish_and_clear();
    let wall = t0.elapsed().as_secs_f64();
    let probes: u32 = new.iter().map(|(_, e)| e.point.probes).sum();
    let runs = probes as usize * spec.seeds.len();
    let mut tail = format!(
        "{} bisections, {probes} probes × {} seeds = {runs} runs of {} steps in {wall:.1} s ({:.0} runs/min)",
        new.len(),
        spec.seeds.len(),
        (spec.duration / shared::config::DEFAULT_DT_ND).round(),
        runs as f64 / wall * 60.0
    );
    if shard != Shard::ALL {
        tail = format!(
            "shard {shard}: {} of {} bisections; {tail}",
            done.len() + new.len(),
            jobs.len()
        );
    }
    done.extend(new);
    done.sort_by_key(|(i, _)| *i);
    let entries: Vec<Entry> = done.into_iter().map(|(_, e)| e).collect();
    report(&spec, &entries, &a.output, &tail)
}
