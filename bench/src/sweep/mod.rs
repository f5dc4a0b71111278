//! `bench sweep`'s engine: a family of station-keeping scenarios (current speed ×
//! current direction relative to the initial heading × start point × seed), each run
//! in process for every chosen controller, in parallel over all cores.
//!
//! Each scenario is the paper's case geometry (target (5, 0) L, initial heading 0,
//! 60 L/U0 at the default step, i.e. 1500 steps) with the current coming *from*
//! `direction` degrees off the bow (flowing toward 180° + direction). Work items are
//! (scenario, controller) pairs; they are independent and deterministic, so the
//! parallel result equals the serial one row for row (see the tests).
//!
//! [`shard`] splits the items over machines, [`journal`] writes each row as it completes
//! (and merges shards' files back into the unsharded table), [`stats`] summarises a cell
//! over its seeds.

pub mod journal;
pub mod shard;
pub mod stats;

use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use shared::config::check_range;
use shared::scenario::{
    paper_eq23, Current, Harmonic, Header, Initial, Sensors, Target, TargetHeading,
};
use shared::{ConfigError, Scenario, VesselConfig};

use crate::keepers::{Kind, Tuning};
use crate::metrics::Quality;
use controller::optimiser::ActuatorLimits;
use controller::pid::PidGains;
use controller::station::StationKeeper;

/// The start points `--starts N` takes the first N of (L): the paper's (0, 4), its mirror,
/// then points behind, beside and ahead of the target (5, 0).
pub const STARTS: [(f64, f64); 6] = [
    (0.0, 4.0),
    (0.0, -4.0),
    (-3.0, -5.0),
    (-2.0, 6.0),
    (8.0, 3.0),
    (2.0, -7.0),
];

/// How the target heading is chosen.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "kebab-case")]
pub enum Heading {
    /// Target heading 0 (the initial heading) whatever the current.
    #[default]
    Fixed,
    /// Target heading into the true current (known-current case, as `oblique-current`).
    IntoCurrent,
    /// `psi = "weathervane"` where the current is not along the initial heading (the
    /// controller heads into the current it estimates); heading 0 where it is.
    Weathervane,
}

/// A grid of scenarios (also the schema of a `--grid` TOML file).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Grid {
    /// Current speeds (fraction of U0).
    pub currents: Vec<f64>,
    /// Directions the current comes from, relative to the initial heading (deg).
    pub directions_deg: Vec<f64>,
    /// Start points (x, y) in L.
    pub starts: Vec<[f64; 2]>,
    /// Seeds: the sensor noise's seed (with `noise`) and the disturbance's phases (with
    /// `disturbance`; seed 1 is the paper's phases).
    pub seeds: Vec<u64>,
    /// Controllers to run on every scenario.
    pub controllers: Vec<Kind>,
    /// Target heading rule.
    pub heading: Heading,
    /// The paper's eq. 23 disturbance on.
    pub disturbance: bool,
    /// The reference sensor noise (`Sensors::reference_noise`, seeded) on.
    pub noise: bool,
    /// Run length (L/U0).
    pub duration: f64,
    /// Target position (x, y) in L.
    pub target: [f64; 2],
}

impl Default for Grid {
    fn default() -> Self {
        Self {
            currents: vec![1.0],
            directions_deg: vec![0.0],
            starts: vec![[STARTS[0].0, STARTS[0].1]],
            seeds: vec![1],
            controllers: vec![Kind::Arma, Kind::Exact, Kind::Pid],
            heading: Heading::Fixed,
            disturbance: false,
            noise: false,
            duration: 60.0,
            target: [5.0, 0.0],
        }
    }
}

/// One scenario of the grid.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Case {
    /// Current speed (U0).
    pub current: f64,
    /// Direction the current comes from, off the initial heading (deg).
    pub direction_deg: f64,
    /// Start point (L).
    pub start: [f64; 2],
    /// Seed.
    pub seed: u64,
}

/// One controller's run on one case.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Row {
    /// The scenario.
    pub case: Case,
    /// The controller.
    pub controller: Kind,
    /// Its figures.
    pub quality: Quality,
}

/// Why a sweep failed.
#[derive(Debug, thiserror::Error)]
pub enum SweepError {
    /// A grid value out of its range (names the flag or key).
    #[error(transparent)]
    Config(#[from] ConfigError),
    /// A run failed.
    #[error("{scenario} with {controller:?}: {source}")]
    Run {
        /// The scenario's name.
        scenario: String,
        /// The controller.
        controller: Kind,
        /// What went wrong.
        source: crate::sim::RunError,
    },
    /// The thread pool could not be built.
    #[error("thread pool: {0}")]
    Pool(String),
    /// The rows file could not be written.
    #[error(transparent)]
    Journal(#[from] journal::JournalError),
}

impl Grid {
    /// Checks every value; `flag` names how each list was given (`--currents` or
    /// `currents`), so the error says where to look.
    pub fn validate(&self, flags: &GridFlags) -> Result<(), ConfigError> {
        let empty = |f: &str| ConfigError::Invalid {
            field: f.into(),
            reason: "must list at least one value".into(),
        };
        if self.currents.is_empty() {
            return Err(empty(flags.currents));
        }
        for &c in &self.currents {
            check_range(flags.currents, c, 0.0, 2.0, false)?;
        }
        if self.directions_deg.is_empty() {
            return Err(empty(flags.directions));
        }
        for &d in &self.directions_deg {
            check_range(flags.directions, d, -180.0, 180.0, false)?;
        }
        if self.starts.is_empty() {
            return Err(empty(flags.starts));
        }
        for s in &self.starts {
            for v in s {
                check_range(flags.starts, *v, -100.0, 100.0, false)?;
            }
        }
        if self.seeds.is_empty() {
            return Err(empty(flags.seeds));
        }
        if self.controllers.is_empty() {
            return Err(empty(flags.controllers));
        }
        // At least one control step.
        check_range(
            flags.duration,
            self.duration,
            shared::config::DEFAULT_DT_ND,
            10_000.0,
            false,
        )?;
        for v in self.target {
            check_range("target", v, -100.0, 100.0, false)?;
        }
        Ok(())
    }

    /// Every case, currents outermost, then directions, starts, seeds.
    pub fn cases(&self) -> Vec<Case> {
        let mut out = Vec::new();
        for &current in &self.currents {
            for &direction_deg in &self.directions_deg {
                for &start in &self.starts {
                    for &seed in &self.seeds {
                        out.push(Case {
                            current,
                            direction_deg,
                            start,
                            seed,
                        });
                    }
                }
            }
        }
        out
    }

    /// Every work item, in the order of the table: [`Grid::cases`] order, the grid's
    /// controllers within a case. A row's index in this list is its `item` number (the
    /// unit [`shard::Shard`] partitions).
    pub fn items(&self) -> Vec<(Case, Kind)> {
        self.cases()
            .into_iter()
            .flat_map(|c| self.controllers.iter().map(move |&k| (c, k)))
            .collect()
    }

    /// The scenario of one case.
    pub fn scenario(&self, c: &Case) -> Scenario {
        let (psi_deg, psi) = match self.heading {
            Heading::Fixed => (0.0, None),
            Heading::IntoCurrent => (c.direction_deg, None),
            Heading::Weathervane if c.direction_deg != 0.0 => {
                (0.0, Some(TargetHeading::Weathervane))
            }
            Heading::Weathervane => (0.0, None),
        };
        Scenario {
            scenario: Header {
                name: format!(
                    "sweep-c{}-d{}-s{},{}-seed{}",
                    c.current, c.direction_deg, c.start[0], c.start[1], c.seed
                ),
                duration: self.duration,
                dt: shared::config::DEFAULT_DT_ND,
            },
            initial: Initial {
                x: c.start[0],
                y: c.start[1],
                psi_deg: 0.0,
                u: 1.0,
                v: 0.0,
                r: 0.0,
            },
            target: Target {
                x: self.target[0],
                y: self.target[1],
                psi_deg,
                psi,
            },
            current: Current {
                speed: c.current,
                direction_deg: 180.0 + c.direction_deg,
            },
            current_change: Vec::new(),
            disturbance: if self.disturbance {
                seeded_disturbance(c.seed)
            } else {
                Vec::new()
            },
            sensors: self.noise.then(|| Sensors {
                seed: c.seed,
                ..Sensors::reference_noise()
            }),
            force: Vec::new(),
        }
    }
}

/// Names of the grid's inputs, for error messages.
#[derive(Debug, Clone, Copy)]
pub struct GridFlags {
    /// Currents.
    pub currents: &'static str,
    /// Directions.
    pub directions: &'static str,
    /// Start points.
    pub starts: &'static str,
    /// Seeds.
    pub seeds: &'static str,
    /// Controllers.
    pub controllers: &'static str,
    /// Duration.
    pub duration: &'static str,
}

/// The command line's flag names.
pub const CLI_FLAGS: GridFlags = GridFlags {
    currents: "--currents",
    directions: "--directions",
    starts: "--starts",
    seeds: "--seeds",
    controllers: "--controllers",
    duration: "--duration",
};

/// The paper's eq. 23 with every harmonic's phase shifted by a seeded angle (seed 1: the
/// paper's phases). SplitMix64, so the same seed gives the same phases on every machine.
pub fn seeded_disturbance(seed: u64) -> Vec<Harmonic> {
    let mut h = paper_eq23();
    if seed == 1 {
        return h;
    }
    let mut z = seed;
    for d in &mut h {
        z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut x = z;
        x = (x ^ (x >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        x = (x ^ (x >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        x ^= x >> 31;
        let unit = (x >> 11) as f64 / (1u64 << 53) as f64;
        d.phase_rad = (d.phase_rad + std::f64::consts::TAU * unit) % std::f64::consts::TAU;
    }
    h
}

/// What every run of a sweep shares.
#[derive(Debug, Clone, Copy)]
pub struct Setup<'a> {
    /// The vessel.
    pub vessel: &'a VesselConfig,
    /// The optimising controllers' settings.
    pub tuning: Tuning,
    /// The PID's gains.
    pub pid: PidGains,
    /// The rudder-move cost C4 for every run; `None`: the scenario's instruments decide
    /// (`CostWeights::for_scenario`: on with noise, off with exact instruments).
    pub c4: Option<f64>,
    /// How `exact` and `oracle` integrate their candidates.
    pub exact_step: ExactStep,
}

impl Setup<'_> {
    /// What a rows file records of these settings (the vessel is the built-in one, the
    /// tuning fixed): `c4`, `exact_step`, `pid`.
    pub fn describe(&self) -> serde_json::Value {
        serde_json::json!({
            "c4": self.c4,
            "exact_step": self.exact_step,
            "pid": self.pid,
        })
    }
}

/// How the `exact` controller integrates each candidate over its horizon.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "kebab-case")]
pub enum ExactStep {
    /// The plant's own integration (four RKF45 sub-steps per step): the model is the
    /// plant to rounding.
    #[default]
    Plant,
    /// One classic RK4 step per plant step: about 1/6 of the derivative evaluations.
    Rk4,
}

/// Builds controller `kind` for `sc` (the PID with `setup.pid`).
pub fn keeper(
    kind: Kind,
    sc: &Scenario,
    setup: &Setup<'_>,
) -> Result<Box<dyn StationKeeper>, ConfigError> {
    match kind {
        Kind::Pid => Ok(Box::new(controller::cli::build_pid(
            setup.pid,
            ActuatorLimits::default(),
            sc,
            controller::arma::ArmaConfig::default().estimator,
        ))),
        // With noisy instruments the rudder- and thrust-move costs and the heading
        // weight for noise, as `bench sim` applies them.
        _ => {
            let mut tuning = setup.tuning;
            let for_instruments = controller::cost::CostWeights::for_scenario(sc);
            tuning.weights.c4 = setup.c4.unwrap_or(for_instruments.c4);
            if sc.sensors.as_ref().is_some_and(|s| !s.is_exact()) {
                tuning.weights.c5 = for_instruments.c5;
                tuning.weights.cpsi = for_instruments.cpsi;
                tuning.weights.c2 = for_instruments.c2;
            }
            let integration = match setup.exact_step {
                ExactStep::Rk4 => Some(crate::exact::RK4_AT_PLANT_STEP),
                ExactStep::Plant => None,
            };
            crate::keepers::build_integrated(
                kind,
                sc,
                setup.vessel,
                tuning,
                controller::arma::ArmaConfig::default(),
                integration,
            )
        }
    }
}

/// The tables printed after a sweep (and after a merge): per case, per controller, and
/// with more than one seed the spread over seeds (median, `percentile`, worst).
pub fn tables(rows: &[Row], grid: &Grid, percentile: f64) -> String {
    let mut md = markdown(rows, &grid.controllers);
    md += "\n";
    md += &summary(rows, &grid.controllers);
    if grid.seeds.len() > 1 {
        md += "\nOver seeds:\n\n";
        md += &stats::markdown(rows, &grid.controllers, percentile);
    }
    md
}

/// Runs one work item.
pub fn run_one(grid: &Grid, case: &Case, kind: Kind, setup: &Setup<'_>) -> Result<Row, SweepError> {
    run_scenario(&grid.scenario(case), case, kind, setup)
}

/// Runs controller `kind` on `sc`, the scenario of `case` (perhaps with more in it, as a
/// capability probe's steady load): the row of `case`.
pub fn run_scenario(
    sc: &Scenario,
    case: &Case,
    kind: Kind,
    setup: &Setup<'_>,
) -> Result<Row, SweepError> {
    let mut k = keeper(kind, sc, setup)?;
    let r = crate::sim::run(sc, setup.vessel, k.as_mut()).map_err(|source| SweepError::Run {
        scenario: sc.scenario.name.clone(),
        controller: kind,
        source,
    })?;
    Ok(Row {
        case: *case,
        controller: kind,
        quality: r.quality,
    })
}

/// Runs every (case, controller) pair, cases in [`Grid::cases`] order and controllers in
/// the grid's order within a case. `threads`: `Some(1)` runs serially in this thread,
/// `Some(n)` on a pool of n, `None` on rayon's global pool (all cores). `tick` is called
/// once per finished item with its controller and the CPU time the item took on its thread (ns): the
/// progress bar, and a throughput figure that does not depend on what else the machine
/// runs.
pub fn run_all(
    grid: &Grid,
    setup: &Setup<'_>,
    threads: Option<usize>,
    tick: &(dyn Fn(Kind, u64) + Sync),
) -> Result<Vec<Row>, SweepError> {
    let items: Vec<(usize, Case, Kind)> = grid
        .items()
        .into_iter()
        .enumerate()
        .map(|(i, (c, k))| (i, c, k))
        .collect();
    let rows = run_items(grid, setup, threads, &items, &|_, r, ns| {
        tick(r.controller, ns);
        Ok(())
    })?;
    Ok(rows.into_iter().map(|(_, r)| r).collect())
}

/// Runs the numbered items given (a shard's, or those a resumed sweep still lacks) and
/// returns their rows in the order given. `done` is called on the worker thread as each
/// row completes, with its item number and the run's thread CPU time (ns): the rows file
/// is written there, so a kill loses at most the runs in flight. An error from `done`
/// stops the sweep.
pub fn run_items(
    grid: &Grid,
    setup: &Setup<'_>,
    threads: Option<usize>,
    items: &[(usize, Case, Kind)],
    done: &(dyn Fn(usize, &Row, u64) -> Result<(), SweepError> + Sync),
) -> Result<Vec<(usize, Row)>, SweepError> {
    on_pool(threads, items, |(i, c, k)| {
        let t0 = thread_cpu_ns();
        let r = run_one(grid, c, *k, setup)?;
        done(*i, &r, thread_cpu_ns().saturating_sub(t0))?;
        Ok((*i, r))
    })
}

/// `f` over `items`, results in the order of `items`: `threads` `Some(1)` serially in
/// this thread, `Some(n)` on a pool of n, `None` on rayon's global pool (all cores). The
/// first error stops the work.
pub fn on_pool<T: Sync, R: Send>(
    threads: Option<usize>,
    items: &[T],
    f: impl Fn(&T) -> Result<R, SweepError> + Sync,
) -> Result<Vec<R>, SweepError> {
    // A shared reference to a Sync closure is Send: every worker calls the same one.
    let f = &f;
    match threads {
        Some(1) => items.iter().map(f).collect(),
        Some(n) => rayon::ThreadPoolBuilder::new()
            .num_threads(n)
            .build()
            .map_err(|e| SweepError::Pool(e.to_string()))?
            .install(|| items.par_iter().map(f).collect()),
        None => items.par_iter().map(f).collect(),
    }
}

/// The PID tuning objective over a sweep's rows: mean hold RMS (L) + 0.1 · mean E (E
/// rewards a fast approach, the hold RMS a tight hold).
pub fn pid_objective(rows: &[Row]) -> f64 {
    let n = rows.len().max(1) as f64;
    let rms = rows
        .iter()
        .map(|r| r.quality.hold_rms_pos_err_l)
        .sum::<f64>()
        / n;
    let e = rows
        .iter()
        .map(|r| r.quality.mean_pose_error_e)
        .sum::<f64>()
        / n;
    let j = rms + 0.1 * e;
    if j.is_finite() {
        j
    } else {
        f64::INFINITY
    }
}

/// Access to one gain of [`PidGains`].
pub type GainField = fn(&mut PidGains) -> &mut f64;

/// The gains the coordinate search moves, by name.
pub const PID_PARAMS: [(&str, GainField); 9] = [
    ("kp_psi", |g| &mut g.kp_psi),
    ("kd_psi", |g| &mut g.kd_psi),
    ("ki_psi", |g| &mut g.ki_psi),
    ("kp_x", |g| &mut g.kp_x),
    ("kd_x", |g| &mut g.kd_x),
    ("ki_x", |g| &mut g.ki_x),
    ("x_ahead", |g| &mut g.x_ahead),
    ("tf_x", |g| &mut g.tf_x),
    ("kff_x", |g| &mut g.kff_x),
];

/// Multiplicative coordinate search of the PID's gains on `grid` (its controllers are
/// ignored: only the PID runs): each round tries every gain ×f and ÷f (a gain at 0 is
/// tried at 0.01 too), keeps any improvement of [`pid_objective`], and halves f's
/// logarithm when a round improves nothing; stops after `rounds` rounds or when f < 1.05.
/// A run that fails counts as an infinite objective. `log` gets one line per accepted
/// move. Returns the best gains and their objective.
pub fn tune_pid(
    grid: &Grid,
    setup: &Setup<'_>,
    threads: Option<usize>,
    rounds: usize,
    log: &mut dyn FnMut(&str),
) -> (PidGains, f64) {
    let grid = Grid {
        controllers: vec![Kind::Pid],
        ..grid.clone()
    };
    let eval = |g: PidGains| {
        let s = Setup { pid: g, ..*setup };
        run_all(&grid, &s, threads, &|_, _| {}).map_or(f64::INFINITY, |rows| pid_objective(&rows))
    };
    let mut best = setup.pid;
    let mut best_j = eval(best);
    log(&format!("start: J = {best_j:.5}"));
    let mut f = 2.0f64;
    for round in 0..rounds {
        if f < 1.05 {
            break;
        }
        let mut improved = false;
        for (name, field) in PID_PARAMS {
            let v = *field(&mut best);
            let mut tries = vec![v * f, v / f];
            if v == 0.0 {
                tries = vec![0.01];
            }
            for t in tries {
                let mut g = best;
                *field(&mut g) = t;
                let j = eval(g);
                if j < best_j {
                    log(&format!(
                        "round {round} f {f:.3}: {name} {v:.5} -> {t:.5}, J {best_j:.5} -> {j:.5}"
                    ));
                    best = g;
                    best_j = j;
                    improved = true;
                    break;
                }
            }
        }
        if !improved {
            f = f.sqrt();
        }
    }
    (best, best_j)
}

/// CPU time of the calling thread (ns; 0 if the clock is unavailable).
pub fn thread_cpu_ns() -> u64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: a valid clock id and a pointer to a timespec we own.
    let rc = unsafe { libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &mut ts) };
    if rc != 0 {
        return 0;
    }
    ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64
}

fn settle(q: &Quality) -> String {
    q.settling_time
        .map_or_else(|| "never".to_string(), |t| format!("{t:.1}"))
}

/// The CSV table's column line.
pub const CSV_HEADER: &str =
    "current_U0,direction_deg,start_x_L,start_y_L,seed,controller,hold_rms_pos_err_L,\
     hold_max_pos_err_L,hold_max_heading_err_deg,settling_time,mean_pose_error_E,\
     final_pos_err_L,max_abs_rudder_deg,rudder_reversals\n";

/// One row's CSV fields (no newline); numbers in Rust's shortest round-trip form.
pub fn csv_fields(r: &Row) -> String {
    let q = &r.quality;
    format!(
        "{},{},{},{},{},{},{},{},{},{},{},{},{},{}",
        r.case.current,
        r.case.direction_deg,
        r.case.start[0],
        r.case.start[1],
        r.case.seed,
        kind_name(r.controller),
        q.hold_rms_pos_err_l,
        q.hold_max_pos_err_l,
        q.hold_max_heading_err_deg,
        q.settling_time.map_or(String::new(), |t| t.to_string()),
        q.mean_pose_error_e,
        q.final_pos_err_l,
        q.max_abs_rudder_deg,
        q.rudder_reversals
    )
}

/// CSV: one line per (case, controller).
pub fn csv(rows: &[Row]) -> String {
    let mut out = String::from(CSV_HEADER);
    for r in rows {
        out += &csv_fields(r);
        out.push('\n');
    }
    out
}

/// The controller's name as on the command line.
pub fn kind_name(k: Kind) -> &'static str {
    k.name()
}

/// Markdown: one line per case, for each controller hold RMS / max (L), settling time
/// (L/U0) and E; with `arma` and `exact` (and/or `oracle`), `arma`'s E over theirs.
pub fn markdown(rows: &[Row], controllers: &[Kind]) -> String {
    let mut out = String::from("| current (U0) | from (deg) | start (L) | seed |");
    let mut rule = String::from("|---|---|---|---|");
    for k in controllers {
        let n = kind_name(*k);
        out += &format!(" {n} hold RMS / max (L) | {n} settling | {n} E |");
        rule += "---|---|---|";
    }
    let baselines: &[Kind] = if controllers.contains(&Kind::Arma) {
        &[Kind::Exact, Kind::Oracle]
    } else {
        &[]
    };
    let baselines: Vec<Kind> = baselines
        .iter()
        .copied()
        .filter(|b| controllers.contains(b))
        .collect();
    for b in &baselines {
        out += &format!(" arma/{} E |", kind_name(*b));
        rule += "---|";
    }
    out += "\n";
    out += &rule;
    out += "\n";
    // Rows of one case are consecutive (item order); a shard may hold only some of a
    // case's controllers: the others are shown as "–".
    let mut i = 0;
    while i < rows.len() {
        let c = rows[i].case;
        let n = rows[i..].iter().take_while(|r| r.case == c).count();
        let chunk = &rows[i..i + n];
        i += n;
        out += &format!(
            "| {} | {} | ({}, {}) | {} |",
            c.current, c.direction_deg, c.start[0], c.start[1], c.seed
        );
        for k in controllers {
            match chunk.iter().find(|r| r.controller == *k) {
                Some(r) => {
                    let q = &r.quality;
                    out += &format!(
                        " {:.3} / {:.3} | {} | {:.3} |",
                        q.hold_rms_pos_err_l,
                        q.hold_max_pos_err_l,
                        settle(q),
                        q.mean_pose_error_e
                    );
                }
                None => out += " – | – | – |",
            }
        }
        let e = |k| {
            chunk
                .iter()
                .find(|r| r.controller == k)
                .map_or(f64::NAN, |r| r.quality.mean_pose_error_e)
        };
        for b in &baselines {
            out += &format!(" {:.3} |", e(Kind::Arma) / e(*b));
        }
        out += "\n";
    }
    out
}

/// Per controller: cases settled, hold RMS < 0.05 L, worst and median hold RMS, mean E.
pub fn summary(rows: &[Row], controllers: &[Kind]) -> String {
    let mut out = String::from(
        "| controller | runs | settled | hold RMS < 0.05 L | median hold RMS (L) | worst hold RMS (L) | mean E |\n|---|---|---|---|---|---|---|\n",
    );
    for &k in controllers {
        let mut rms: Vec<f64> = rows
            .iter()
            .filter(|r| r.controller == k)
            .map(|r| r.quality.hold_rms_pos_err_l)
            .collect();
        let n = rms.len();
        let settled = rows
            .iter()
            .filter(|r| r.controller == k && r.quality.settling_time.is_some())
            .count();
        let held = rms.iter().filter(|&&v| v < 0.05).count();
        rms.sort_by(f64::total_cmp);
        let e = rows
            .iter()
            .filter(|r| r.controller == k)
            .map(|r| r.quality.mean_pose_error_e)
            .sum::<f64>()
            / n.max(1) as f64;
        out += &format!(
            "| {} | {n} | {settled} | {held} | {:.4} | {:.4} | {e:.3} |\n",
            kind_name(k),
            rms.get(n / 2).copied().unwrap_or(f64::NAN),
            rms.last().copied().unwrap_or(f64::NAN),
        );
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use controller::cost::CostWeights;

    fn setup(v: &VesselConfig) -> Setup<'_> {
        Setup {
            vessel: v,
            tuning: Tuning {
                horizon: 1,
                weights: CostWeights::default(),
                search: controller::arma::ArmaConfig::default().search,
            },
            pid: PidGains::default(),
            c4: None,
            exact_step: ExactStep::Plant,
        }
    }

    /// Catches shared mutable state between parallel runs, or an order of results that
    /// depends on scheduling: the rows of a 4-thread run must equal a serial run's, bit
    /// for bit, in the same order. Short runs (10 L/U0) with noise and disturbance on, so
    /// the seeded parts are exercised too.
    #[test]
    fn parallel_rows_equal_serial_rows() {
        let v = VesselConfig::mariner();
        let grid = Grid {
            currents: vec![0.9, 1.0],
            directions_deg: vec![0.0, 15.0],
            starts: vec![[0.0, 4.0]],
            seeds: vec![1, 2],
            controllers: vec![Kind::Arma, Kind::Pid],
            disturbance: true,
            noise: true,
            duration: 10.0,
            ..Grid::default()
        };
        let s = setup(&v);
        let serial = run_all(&grid, &s, Some(1), &|_, _| {}).unwrap();
        let parallel = run_all(&grid, &s, Some(4), &|_, _| {}).unwrap();
        assert_eq!(serial.len(), 16);
        assert_eq!(serial, parallel);
        // The cases differ (a sweep of identical runs would pass the equality trivially).
        assert_ne!(serial[0].quality, serial[2].quality);
    }

    /// Catches a grid value outside its range being accepted, or an error that does not
    /// name the flag the value came from.
    #[test]
    fn bad_grid_values_name_the_flag_and_range() {
        let bad = Grid {
            currents: vec![1.0, 2.5],
            ..Grid::default()
        };
        let e = bad.validate(&CLI_FLAGS).unwrap_err().to_string();
        assert!(e.contains("--currents") && e.contains("[0, 2]"), "{e}");
        let bad = Grid {
            directions_deg: vec![200.0],
            ..Grid::default()
        };
        let e = bad.validate(&CLI_FLAGS).unwrap_err().to_string();
        assert!(
            e.contains("--directions") && e.contains("[-180, 180]"),
            "{e}"
        );
        let bad = Grid {
            seeds: vec![],
            ..Grid::default()
        };
        let e = bad.validate(&CLI_FLAGS).unwrap_err().to_string();
        assert!(e.contains("--seeds"), "{e}");
        assert!(Grid::default().validate(&CLI_FLAGS).is_ok());
    }

    /// Catches the grid's geometry drifting from its documentation: the current comes
    /// from `direction` off the bow (flows toward 180° + direction), the into-current
    /// target heading points into it, and seed 1 keeps the paper's disturbance.
    #[test]
    fn scenario_of_a_case() {
        let g = Grid {
            heading: Heading::IntoCurrent,
            disturbance: true,
            ..Grid::default()
        };
        let c = Case {
            current: 0.9,
            direction_deg: -30.0,
            start: [0.0, -4.0],
            seed: 1,
        };
        let sc = g.scenario(&c);
        sc.validate().unwrap();
        assert_eq!(sc.current.direction_deg, 150.0);
        assert_eq!(sc.target.psi_deg, -30.0);
        assert_eq!(sc.disturbance, paper_eq23());
        assert_eq!(sc.steps(), 1500);
        assert_ne!(seeded_disturbance(2), paper_eq23());
        assert_eq!(seeded_disturbance(2), seeded_disturbance(2));
    }
}
