//! `bench capability`'s engine: a DP capability analysis in the manner of DNV-ST-0111
//! Level 3 (time-domain simulation), for the current only: for each direction the
//! current comes from (relative to the target heading) the largest current speed each
//! controller holds within a footprint over every seed, found by bisection on the speed.
//!
//! A probe at speed `s` runs one scenario per seed (the sweep's geometry,
//! [`crate::sweep::Grid::scenario`], started on the station) and passes when every seed's
//! hold (the last third of the run) has RMS position error ≤ the footprint's RMS limit
//! and maximum position error ≤ its excursion limit. The bisection assumes one pass/fail
//! boundary on `[lo, hi]`: it checks `lo` passes (else the controller holds nothing there)
//! and `hi` fails (else the limit is at least `hi`), then halves the bracket until it is
//! narrower than the tolerance and reports its passing end.

use rayon::prelude::*;
use serde::Serialize;

use crate::keepers::Kind;
use crate::sweep::{run_one, Case, Grid, Heading, Setup, SweepError};

/// The footprint a hold must stay within.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Footprint {
    /// Largest hold RMS position error (L).
    #[serde(rename = "max_rms_L")]
    pub max_rms_l: f64,
    /// Largest hold position error, the excursion (L).
    #[serde(rename = "max_excursion_L")]
    pub max_excursion_l: f64,
}

/// How a bisection ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Limit {
    /// The limit lies inside the bracket, to the tolerance.
    Found,
    /// Even the lower end fails: no current in the range is held.
    BelowRange,
    /// Even the upper end passes: the limit is at least the upper end.
    AboveRange,
}

/// A bisection's result.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Bisection {
    /// The largest speed found to pass (`None` when the lower end fails).
    pub max: Option<f64>,
    /// How it ended.
    pub limit: Limit,
    /// Probes made (calls of the pass/fail function).
    pub probes: u32,
}

/// The largest `s` in `[lo, hi]` with `pass(s)`, to within `tol`, assuming `pass` is true
/// below a boundary and false above it. Probes `lo`, then `hi`, then midpoints.
pub fn bisect<E>(
    lo: f64,
    hi: f64,
    tol: f64,
    mut pass: impl FnMut(f64) -> Result<bool, E>,
) -> Result<Bisection, E> {
    let mut probes = 1;
    if !pass(lo)? {
        return Ok(Bisection {
            max: None,
            limit: Limit::BelowRange,
            probes,
        });
    }
    probes += 1;
    if pass(hi)? {
        return Ok(Bisection {
            max: Some(hi),
            limit: Limit::AboveRange,
            probes,
        });
    }
    let (mut a, mut b) = (lo, hi);
    while b - a > tol {
        let m = 0.5 * (a + b);
        probes += 1;
        if pass(m)? {
            a = m;
        } else {
            b = m;
        }
    }
    Ok(Bisection {
        max: Some(a),
        limit: Limit::Found,
        probes,
    })
}

/// What a capability analysis covers.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Spec {
    /// Directions the current comes from, relative to the target heading (deg).
    pub directions_deg: Vec<f64>,
    /// Controllers.
    pub controllers: Vec<Kind>,
    /// Seeds every probe runs (all must hold).
    pub seeds: Vec<u64>,
    /// The footprint.
    pub footprint: Footprint,
    /// Bisection bracket (fraction of U0).
    pub range: [f64; 2],
    /// Bisection tolerance (fraction of U0).
    pub tolerance: f64,
    /// Target heading rule.
    pub heading: Heading,
    /// Disturbance (eq. 23, seeded phases) on.
    pub disturbance: bool,
    /// Reference sensor noise (seeded) on.
    pub noise: bool,
    /// Run length (L/U0).
    pub duration: f64,
    /// Start point (L).
    pub start: [f64; 2],
    /// Target point (L).
    pub target: [f64; 2],
}

/// One controller's capability in one direction.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Point {
    /// Direction the current comes from, off the target heading (deg).
    pub direction_deg: f64,
    /// Largest current held (fraction of U0); `None`: not even the range's lower end.
    pub max_current: Option<f64>,
    /// Seeds each probe ran.
    pub seeds: usize,
    /// How the bisection ended.
    pub limit: Limit,
    /// Probes made.
    pub probes: u32,
    /// Worst hold RMS (L) over the seeds at `max_current`.
    #[serde(rename = "worst_rms_L")]
    pub worst_rms_l: Option<f64>,
    /// Worst hold excursion (L) over the seeds at `max_current`.
    #[serde(rename = "worst_excursion_L")]
    pub worst_excursion_l: Option<f64>,
}

impl Spec {
    /// The sweep grid whose scenarios the probes run.
    fn grid(&self) -> Grid {
        Grid {
            currents: vec![self.range[0]],
            directions_deg: vec![0.0],
            starts: vec![self.start],
            seeds: self.seeds.clone(),
            controllers: self.controllers.clone(),
            heading: self.heading,
            disturbance: self.disturbance,
            noise: self.noise,
            duration: self.duration,
            target: self.target,
        }
    }
}

/// The worst (RMS, excursion) over the seeds at speed `s`.
fn probe(
    grid: &Grid,
    setup: &Setup<'_>,
    kind: Kind,
    direction_deg: f64,
    s: f64,
) -> Result<(f64, f64), SweepError> {
    let mut worst = (0.0f64, 0.0f64);
    for &seed in &grid.seeds {
        let case = Case {
            current: s,
            direction_deg,
            start: grid.starts[0],
            seed,
        };
        let q = run_one(grid, &case, kind, setup)?.quality;
        // NaN (a diverged run) counts as failing.
        let nan_max = |a: f64, b: f64| if b.is_nan() { f64::INFINITY } else { a.max(b) };
        worst = (
            nan_max(worst.0, q.hold_rms_pos_err_l),
            nan_max(worst.1, q.hold_max_pos_err_l),
        );
    }
    Ok(worst)
}

/// Runs the analysis: one bisection per (controller, direction), in parallel on
/// `threads` (as [`crate::sweep::run_all`]). `done` is called after each bisection.
/// Results per controller in `spec.controllers` order, directions in order.
pub fn run(
    spec: &Spec,
    setup: &Setup<'_>,
    threads: Option<usize>,
    done: &(dyn Fn() + Sync),
) -> Result<Vec<(Kind, Vec<Point>)>, SweepError> {
    let grid = spec.grid();
    let fp = spec.footprint;
    let jobs: Vec<(Kind, f64)> = spec
        .controllers
        .iter()
        .flat_map(|&k| spec.directions_deg.iter().map(move |&d| (k, d)))
        .collect();
    let one = |&(k, d): &(Kind, f64)| -> Result<Point, SweepError> {
        let mut at = std::collections::HashMap::new();
        let b = bisect(spec.range[0], spec.range[1], spec.tolerance, |s| {
            let w = probe(&grid, setup, k, d, s)?;
            at.insert(s.to_bits(), w);
            Ok::<_, SweepError>(w.0 <= fp.max_rms_l && w.1 <= fp.max_excursion_l)
        })?;
        let w = b.max.and_then(|m| at.get(&m.to_bits()).copied());
        done();
        Ok(Point {
            direction_deg: d,
            max_current: b.max,
            seeds: spec.seeds.len(),
            limit: b.limit,
            probes: b.probes,
            worst_rms_l: w.map(|w| w.0),
            worst_excursion_l: w.map(|w| w.1),
        })
    };
    let points: Vec<Point> = match threads {
        Some(1) => jobs.iter().map(one).collect::<Result<_, _>>()?,
        Some(n) => rayon::ThreadPoolBuilder::new()
            .num_threads(n)
            .build()
            .map_err(|e| SweepError::Pool(e.to_string()))?
            .install(|| jobs.par_iter().map(one).collect::<Result<_, _>>())?,
        None => jobs.par_iter().map(one).collect::<Result<_, _>>()?,
    };
    let n = spec.directions_deg.len();
    Ok(spec
        .controllers
        .iter()
        .zip(points.chunks(n.max(1)))
        .map(|(&k, p)| (k, p.to_vec()))
        .collect())
}

/// CSV: one line per (controller, direction); an empty `max_current_U0` where nothing in
/// the range is held.
pub fn csv(result: &[(Kind, Vec<Point>)]) -> String {
    let mut out = String::from(
        "controller,direction_deg,max_current_U0,limit,seeds,probes,worst_rms_L,worst_excursion_L\n",
    );
    let opt = |v: Option<f64>| v.map_or(String::new(), |v| v.to_string());
    for (k, pts) in result {
        for p in pts {
            out += &format!(
                "{},{},{},{},{},{},{},{}\n",
                crate::sweep::kind_name(*k),
                p.direction_deg,
                opt(p.max_current),
                serde_json::to_value(p.limit)
                    .ok()
                    .and_then(|v| v.as_str().map(str::to_string))
                    .unwrap_or_default(),
                p.seeds,
                p.probes,
                opt(p.worst_rms_l),
                opt(p.worst_excursion_l)
            );
        }
    }
    out
}

/// The JSON document of `bench capability --json`.
pub fn json(spec: &Spec, result: &[(Kind, Vec<Point>)]) -> serde_json::Value {
    let mut controllers = serde_json::Map::new();
    for (k, pts) in result {
        controllers.insert(
            crate::sweep::kind_name(*k).to_string(),
            serde_json::to_value(pts).unwrap_or_default(),
        );
    }
    serde_json::json!({
        "controllers": controllers,
        "footprint": spec.footprint,
        "seeds": spec.seeds,
        "range_U0": spec.range,
        "tolerance_U0": spec.tolerance,
        "heading": spec.heading,
        "disturbance": spec.disturbance,
        "noise": spec.noise,
        "duration": spec.duration,
        "start_L": spec.start,
        "target_L": spec.target,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Catches a bisection that converges to the wrong end, stops early, or misreads the
    /// bracket's ends: a synthetic pass/fail with a known limit is found to within the
    /// tolerance (from below: the answer always passes), a limit outside the bracket is
    /// reported as such, and errors from the function are passed through.
    #[test]
    fn bisection_finds_a_known_limit() {
        for limit in [0.731, 0.9, 1.0, 1.2345] {
            let b = bisect(0.5, 1.5, 1e-3, |s| Ok::<_, ()>(s <= limit)).unwrap();
            let m = b.max.unwrap();
            assert_eq!(b.limit, Limit::Found);
            assert!(m <= limit && limit - m <= 1e-3, "{limit}: {m}");
            // lo, hi and ceil(log2(1 / 1e-3)) = 10 halvings.
            assert_eq!(b.probes, 12);
        }
        let b = bisect(0.5, 1.5, 1e-3, |s| Ok::<_, ()>(s <= 0.4)).unwrap();
        assert_eq!((b.max, b.limit, b.probes), (None, Limit::BelowRange, 1));
        let b = bisect(0.5, 1.5, 1e-3, |s| Ok::<_, ()>(s <= 2.0)).unwrap();
        assert_eq!((b.max, b.limit), (Some(1.5), Limit::AboveRange));
        let mut calls = 0;
        let e = bisect(0.5, 1.5, 1e-3, |s| {
            calls += 1;
            if s > 0.9 && s < 1.1 {
                Err("boom")
            } else {
                Ok(s < 1.0)
            }
        });
        assert_eq!(e, Err("boom"));
        assert_eq!(calls, 3);
    }

    /// Catches a probe that judges another direction or speed than asked, or a footprint
    /// applied the wrong way round: on the Mariner with a fixed heading a current from
    /// dead ahead is held from on station at 1 U0 while a beam current is not, for both a
    /// seeded disturbance's seeds.
    #[test]
    fn probe_holds_head_current_not_beam_current() {
        let v = shared::VesselConfig::mariner();
        let setup = Setup {
            vessel: &v,
            tuning: crate::keepers::Tuning {
                horizon: 1,
                weights: controller::cost::CostWeights::default(),
                search: controller::arma::ArmaConfig::default().search,
            },
            pid: controller::pid::PidGains::default(),
            c4: None,
            exact_step: crate::sweep::ExactStep::Plant,
        };
        let spec = Spec {
            directions_deg: vec![0.0, 90.0],
            controllers: vec![Kind::Pid],
            seeds: vec![1, 2],
            footprint: Footprint {
                max_rms_l: 0.1,
                max_excursion_l: 0.2,
            },
            range: [0.9, 1.1],
            tolerance: 0.1,
            heading: Heading::Fixed,
            disturbance: true,
            noise: false,
            duration: 20.0,
            start: [5.0, 0.0],
            target: [5.0, 0.0],
        };
        let g = spec.grid();
        let ahead = probe(&g, &setup, Kind::Pid, 0.0, 1.0).unwrap();
        let beam = probe(&g, &setup, Kind::Pid, 90.0, 1.0).unwrap();
        assert!(ahead.0 < 0.1 && ahead.1 < 0.2, "{ahead:?}");
        assert!(beam.1 > 0.2, "{beam:?}");
    }
}
