//! `bench capability`: the largest current each controller holds within a footprint,
//! per direction, by bisection over seeds; JSON, CSV and a polar capability plot (see
//! [`crate::capability`] and docs/envelope.md).

use clap::Args;
use std::io::IsTerminal;
use std::path::PathBuf;
use std::time::Instant;

use super::sweep::{pid_gains, write};
use super::CliError;
use crate::capability::{self, Footprint, Spec};
use crate::keepers::{Kind, Tuning};
use crate::sweep::{ExactStep, Heading, Setup};
use controller::cost::CostWeights;
use shared::config::check_range;

/// `bench capability` arguments.
#[derive(Debug, Args)]
pub struct CapabilityArgs {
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
    /// The paper's eq. 23 disturbance on, phases seeded (seed 1: the paper's).
    #[arg(long)]
    pub disturbance: bool,
    /// The reference sensor noise on, seeded.
    #[arg(long)]
    pub noise: bool,
    /// Run length per probe (L/U0); the hold is judged over its last third.
    #[arg(long, default_value_t = 60.0)]
    pub duration: f64,
    /// Start point X,Y (L; default: on the target).
    #[arg(long, value_delimiter = ',', allow_hyphen_values = true)]
    pub start: Option<Vec<f64>>,
    /// How `exact` integrates its candidates (as `bench sweep --exact-step`).
    #[arg(long, value_enum, default_value_t = ExactStep::Plant)]
    pub exact_step: ExactStep,
    /// PID gains file (TOML, as `bench sweep --pid-gains`).
    #[arg(long, value_name = "FILE")]
    pub pid_gains: Option<PathBuf>,
    /// Worker threads (default: all cores).
    #[arg(long)]
    pub threads: Option<usize>,
    /// Print the result as JSON instead of the table.
    #[arg(long)]
    pub json: bool,
    /// Write the CSV table here.
    #[arg(long, value_name = "FILE")]
    pub csv: Option<PathBuf>,
    /// Write the polar capability plot here (SVG, one curve per controller).
    #[arg(long, value_name = "FILE")]
    pub svg: Option<PathBuf>,
    /// No progress bar.
    #[arg(long)]
    pub quiet: bool,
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
        disturbance: a.disturbance,
        noise: a.noise,
        duration: a.duration,
        start,
        target: TARGET,
    })
}

/// Runs `bench capability`.
pub fn run(a: CapabilityArgs) -> Result<(), CliError> {
    let spec = spec_of(&a)?;
    if let Some(t) = a.threads {
        check_range("--threads", t as f64, 1.0, 1024.0, false)?;
    }
    let vessel = shared::VesselConfig::mariner();
    let setup = Setup {
        vessel: &vessel,
        tuning: Tuning {
            horizon: super::sim::DEFAULT_HORIZON,
            weights: CostWeights::default(),
            search: controller::arma::ArmaConfig::default().search,
        },
        pid: pid_gains(&a.pid_gains)?,
        c4: None,
        exact_step: a.exact_step,
    };
    let jobs = spec.controllers.len() * spec.directions_deg.len();
    let bar = if a.quiet || !std::io::stderr().is_terminal() {
        indicatif::ProgressBar::hidden()
    } else {
        let b = indicatif::ProgressBar::new(jobs as u64);
        b.set_style(
            indicatif::ProgressStyle::with_template(
                "{elapsed_precise} [{bar:40}] {pos}/{len} directions × controllers, eta {eta}",
            )
            .map_err(|e| CliError::Failed(e.to_string()))?,
        );
        b
    };
    let t0 = Instant::now();
    let result = capability::run(&spec, &setup, a.threads, &|| bar.inc(1))
        .map_err(|e| CliError::Failed(e.to_string()))?;
    bar.finish_and_clear();
    let wall = t0.elapsed().as_secs_f64();
    if let Some(p) = &a.csv {
        write(p, &capability::csv(&result))?;
    }
    if let Some(p) = &a.svg {
        let labels: Vec<String> = result
            .iter()
            .map(|(k, _)| crate::sweep::kind_name(*k).to_string())
            .collect();
        let curves: Vec<crate::plot::PolarCurve<'_>> = result
            .iter()
            .zip(&labels)
            .map(|((_, pts), l)| crate::plot::PolarCurve {
                label: l,
                points: pts
                    .iter()
                    .map(|p| (p.direction_deg, p.max_current.unwrap_or(0.0)))
                    .collect(),
            })
            .collect();
        let title = format!(
            "Mariner current capability: hold RMS ≤ {} L, excursion ≤ {} L, {} seeds",
            spec.footprint.max_rms_l,
            spec.footprint.max_excursion_l,
            spec.seeds.len()
        );
        crate::plot::polar_svg(
            p,
            &title,
            "largest current held (U0), from direction off the target heading",
            spec.range[1],
            &curves,
        )
        .map_err(|e| CliError::Failed(e.to_string()))?;
    }
    let probes: u32 = result
        .iter()
        .flat_map(|(_, p)| p.iter().map(|p| p.probes))
        .sum();
    let runs = probes as usize * spec.seeds.len();
    let tail = format!(
        "{jobs} bisections, {probes} probes × {} seeds = {runs} runs of {} steps in {wall:.1} s ({:.0} runs/min)",
        spec.seeds.len(),
        (spec.duration / shared::config::DEFAULT_DT_ND).round(),
        runs as f64 / wall * 60.0
    );
    if a.json {
        println!("{}", capability::json(&spec, &result));
        eprintln!("{tail}");
        return Ok(());
    }
    let mut md = String::from("| direction (deg) |");
    let mut rule = String::from("|---|");
    for (k, _) in &result {
        md += &format!(" {} max current (U0) |", crate::sweep::kind_name(*k));
        rule += "---|";
    }
    md += "\n";
    md += &rule;
    md += "\n";
    for (i, d) in spec.directions_deg.iter().enumerate() {
        md += &format!("| {d} |");
        for (_, pts) in &result {
            let p = &pts[i];
            md += &match (p.max_current, p.limit) {
                (None, _) => format!(" < {} |", spec.range[0]),
                (Some(m), capability::Limit::AboveRange) => format!(" ≥ {m} |"),
                (Some(m), _) => format!(" {m:.3} |"),
            };
        }
        md += "\n";
    }
    md += &format!("\n{tail}\n");
    print!("{md}");
    Ok(())
}
