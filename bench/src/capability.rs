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
//!
//! One bisection (controller, direction) is one work item, numbered in [`jobs`] order:
//! the sweep's shards ([`crate::sweep::shard`]) and rows files
//! ([`crate::sweep::journal`], records [`Entry`]) split and keep them the same way.

use serde::{Deserialize, Serialize};

use crate::keepers::Kind;
use crate::sweep::journal::{parse_kind, Record};
use crate::sweep::{kind_name, on_pool, run_scenario, Case, Grid, Heading, Setup, SweepError};
use shared::scenario::ConstantForce;

/// The footprint a hold must stay within.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Footprint {
    /// Largest hold RMS position error (L).
    #[serde(rename = "max_rms_L")]
    pub max_rms_l: f64,
    /// Largest hold position error, the excursion (L).
    #[serde(rename = "max_excursion_L")]
    pub max_excursion_l: f64,
}

/// How a bisection ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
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

/// What a capability analysis covers (also the `spec=` of its rows files).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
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
    /// A steady load (a mean wind) on the ship beside the current; absent: none (and
    /// absent from the rows files' spec, so files written before it still resume).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub load: Option<SteadyLoad>,
}

/// A steady load (`[[force]]`: a mean wind or wave drift) in a capability analysis: a
/// fixed force coming from a fixed angle off the current, the same every probe (it is
/// not scaled with the current the bisection varies).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SteadyLoad {
    /// Its size, prime force on U0² like `[[force]]` (3e-4 is roughly a 9–15 m/s beam
    /// wind on the Mariner).
    pub force: f64,
    /// The direction it comes from, off the current's (deg; 0: with the current).
    pub offset_deg: f64,
}

impl SteadyLoad {
    /// The `[[force]]` (ship axes) of this load with the current from `direction_deg`
    /// off the target heading, for a ship on its target heading `target_psi_deg` off
    /// the same reference (the heading rule's). A load from angle θ off the bow pushes
    /// the ship toward θ + 180°: fx = −F cos θ, fy = −F sin θ (fy positive to
    /// starboard); no yaw moment.
    pub fn force_at(&self, direction_deg: f64, target_psi_deg: f64) -> ConstantForce {
        let theta = (direction_deg + self.offset_deg - target_psi_deg).to_radians();
        ConstantForce {
            fx: -self.force * theta.cos(),
            fy: -self.force * theta.sin(),
            mz: 0.0,
        }
    }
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
    load: Option<SteadyLoad>,
) -> Result<(f64, f64), SweepError> {
    let mut worst = (0.0f64, 0.0f64);
    for &seed in &grid.seeds {
        let case = Case {
            current: s,
            direction_deg,
            start: grid.starts[0],
            seed,
        };
        let mut sc = grid.scenario(&case);
        if let Some(l) = load {
            sc.force.push(l.force_at(direction_deg, sc.target.psi_deg));
        }
        let q = run_scenario(&sc, &case, kind, setup)?.quality;
        // NaN (a diverged run) counts as failing.
        let nan_max = |a: f64, b: f64| if b.is_nan() { f64::INFINITY } else { a.max(b) };
        worst = (
            nan_max(worst.0, q.hold_rms_pos_err_l),
            nan_max(worst.1, q.hold_max_pos_err_l),
        );
    }
    Ok(worst)
}

/// One bisection's result: a rows file's record and a CSV line.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Entry {
    /// The controller.
    pub controller: Kind,
    /// Its capability in the direction.
    pub point: Point,
}

impl Limit {
    /// The name written in CSV and JSON.
    pub fn name(self) -> &'static str {
        match self {
            Limit::Found => "found",
            Limit::BelowRange => "below-range",
            Limit::AboveRange => "above-range",
        }
    }
}

/// The CSV columns (no newline).
const COLUMNS: &str =
    "controller,direction_deg,max_current_U0,limit,seeds,probes,worst_rms_L,worst_excursion_L";

impl Record for Entry {
    const MAGIC: &'static str = "# bench-capability-rows v1";
    const SPEC: &'static str = "spec";

    fn columns() -> String {
        COLUMNS.to_string()
    }

    fn fields(&self) -> String {
        let opt = |v: Option<f64>| v.map_or(String::new(), |v| v.to_string());
        let p = &self.point;
        format!(
            "{},{},{},{},{},{},{},{}",
            kind_name(self.controller),
            p.direction_deg,
            opt(p.max_current),
            p.limit.name(),
            p.seeds,
            p.probes,
            opt(p.worst_rms_l),
            opt(p.worst_excursion_l)
        )
    }

    fn parse(f: &[&str]) -> Result<Self, String> {
        if f.len() != 8 {
            return Err(format!("{} fields, expected 9", f.len() + 1));
        }
        let num = |i: usize| -> Result<f64, String> {
            f[i].parse::<f64>()
                .map_err(|_| format!("field {} = {:?} is not a number", i + 2, f[i]))
        };
        let opt = |i: usize| -> Result<Option<f64>, String> {
            if f[i].is_empty() {
                Ok(None)
            } else {
                num(i).map(Some)
            }
        };
        let int = |i: usize| -> Result<u64, String> {
            f[i].parse::<u64>()
                .map_err(|_| format!("field {} = {:?} is not a whole number", i + 2, f[i]))
        };
        let limit = [Limit::Found, Limit::BelowRange, Limit::AboveRange]
            .into_iter()
            .find(|l| l.name() == f[3])
            .ok_or_else(|| format!("limit {:?}", f[3]))?;
        Ok(Entry {
            controller: parse_kind(f[0])?,
            point: Point {
                direction_deg: num(1)?,
                max_current: opt(2)?,
                limit,
                seeds: usize::try_from(int(4)?).map_err(|e| e.to_string())?,
                probes: u32::try_from(int(5)?).map_err(|e| e.to_string())?,
                worst_rms_l: opt(6)?,
                worst_excursion_l: opt(7)?,
            },
        })
    }
}

/// Every bisection of the analysis, in item order: controllers in `spec.controllers`
/// order, directions in order within a controller. A bisection's index here is its item
/// number (the unit a shard owns).
pub fn jobs(spec: &Spec) -> Vec<(Kind, f64)> {
    spec.controllers
        .iter()
        .flat_map(|&k| spec.directions_deg.iter().map(move |&d| (k, d)))
        .collect()
}

/// One bisection: controller `k`, current from `d`.
pub fn bisect_one(
    spec: &Spec,
    grid: &Grid,
    setup: &Setup<'_>,
    k: Kind,
    d: f64,
) -> Result<Entry, SweepError> {
    let fp = spec.footprint;
    let mut at = std::collections::HashMap::new();
    let b = bisect(spec.range[0], spec.range[1], spec.tolerance, |s| {
        let w = probe(grid, setup, k, d, s, spec.load)?;
        at.insert(s.to_bits(), w);
        Ok::<_, SweepError>(w.0 <= fp.max_rms_l && w.1 <= fp.max_excursion_l)
    })?;
    let w = b.max.and_then(|m| at.get(&m.to_bits()).copied());
    Ok(Entry {
        controller: k,
        point: Point {
            direction_deg: d,
            max_current: b.max,
            seeds: spec.seeds.len(),
            limit: b.limit,
            probes: b.probes,
            worst_rms_l: w.map(|w| w.0),
            worst_excursion_l: w.map(|w| w.1),
        },
    })
}

/// Runs the numbered bisections given (a shard's, or those a resumed analysis still
/// lacks) on `threads` (as [`crate::sweep::run_items`]) and returns them in the order
/// given. `done` is called on the worker thread as each completes (the rows file is
/// written there); an error from it stops the analysis.
pub fn run_items(
    spec: &Spec,
    setup: &Setup<'_>,
    threads: Option<usize>,
    items: &[(usize, Kind, f64)],
    done: &(dyn Fn(usize, &Entry) -> Result<(), SweepError> + Sync),
) -> Result<Vec<(usize, Entry)>, SweepError> {
    let grid = spec.grid();
    on_pool(threads, items, |&(i, k, d)| {
        let e = bisect_one(spec, &grid, setup, k, d)?;
        done(i, &e)?;
        Ok((i, e))
    })
}

/// Runs the whole analysis: every bisection of [`jobs`], in that order.
pub fn run(
    spec: &Spec,
    setup: &Setup<'_>,
    threads: Option<usize>,
    done: &(dyn Fn(usize, &Entry) -> Result<(), SweepError> + Sync),
) -> Result<Vec<Entry>, SweepError> {
    let items: Vec<(usize, Kind, f64)> = jobs(spec)
        .into_iter()
        .enumerate()
        .map(|(i, (k, d))| (i, k, d))
        .collect();
    Ok(run_items(spec, setup, threads, &items, done)?
        .into_iter()
        .map(|(_, e)| e)
        .collect())
}

/// The entries (any subset, in item order) per controller of `spec`, directions in
/// order; a controller without entries has an empty list.
pub fn by_controller(spec: &Spec, entries: &[Entry]) -> Vec<(Kind, Vec<Point>)> {
    spec.controllers
        .iter()
        .map(|&k| {
            (
                k,
                entries
                    .iter()
                    .filter(|e| e.controller == k)
                    .map(|e| e.point)
                    .collect(),
            )
        })
        .collect()
}

/// CSV: one line per (controller, direction) in item order; an empty `max_current_U0`
/// where nothing in the range is held.
pub fn csv(entries: &[Entry]) -> String {
    let mut out = format!("{COLUMNS}\n");
    for e in entries {
        out += &e.fields();
        out.push('\n');
    }
    out
}

/// The JSON document of `bench capability --json`.
pub fn json(spec: &Spec, entries: &[Entry]) -> serde_json::Value {
    let mut controllers = serde_json::Map::new();
    for (k, pts) in by_controller(spec, entries) {
        controllers.insert(
            kind_name(k).to_string(),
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
        "steady_load": spec.load,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The default tuning at horizon 1, default PID gains, no C4, the plant's integrator.
    fn default_setup(v: &shared::VesselConfig) -> Setup<'_> {
        Setup {
            vessel: v,
            tuning: crate::keepers::Tuning {
                horizon: 1,
                weights: controller::cost::CostWeights::default(),
                search: controller::arma::ArmaConfig::default().search,
            },
            pid: controller::pid::PidGains::default(),
            c4: None,
            exact_step: crate::sweep::ExactStep::Plant,
        }
    }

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
        let setup = default_setup(&v);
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
            load: None,
        };
        let g = spec.grid();
        let ahead = probe(&g, &setup, Kind::Pid, 0.0, 1.0, None).unwrap();
        let beam = probe(&g, &setup, Kind::Pid, 90.0, 1.0, None).unwrap();
        assert!(ahead.0 < 0.1 && ahead.1 < 0.2, "{ahead:?}");
        assert!(beam.1 > 0.2, "{beam:?}");
    }

    /// Catches a steady load put on the wrong axis or with the wrong sign: a load from
    /// ahead pushes astern (fx < 0), one from starboard pushes to port (fy < 0); the
    /// direction is the current's plus the offset, taken off the target heading (so with
    /// the heading into a beam current a load with the current comes from ahead).
    #[test]
    fn steady_load_comes_from_the_current_plus_its_offset() {
        let close = |f: ConstantForce, want: [f64; 2]| {
            assert!(
                (f.fx - want[0]).abs() < 1e-12 && (f.fy - want[1]).abs() < 1e-12 && f.mz == 0.0,
                "{f:?} vs {want:?}"
            );
        };
        let with = SteadyLoad {
            force: 3e-4,
            offset_deg: 0.0,
        };
        close(with.force_at(0.0, 0.0), [-3e-4, 0.0]);
        close(with.force_at(90.0, 0.0), [0.0, -3e-4]);
        close(with.force_at(90.0, 90.0), [-3e-4, 0.0]);
        let beam = SteadyLoad {
            force: 2e-4,
            offset_deg: -90.0,
        };
        close(beam.force_at(0.0, 0.0), [0.0, 2e-4]);
        close(beam.force_at(180.0, 0.0), [0.0, -2e-4]);
    }

    /// Catches a steady load that never reaches the plant: a PID hold the head current
    /// alone keeps within the footprint is pushed out of it by a large beam load.
    #[test]
    fn a_beam_load_breaks_a_hold_the_current_alone_keeps() {
        let v = shared::VesselConfig::mariner();
        let setup = default_setup(&v);
        let g = Grid {
            currents: vec![1.0],
            directions_deg: vec![0.0],
            starts: vec![[5.0, 0.0]],
            seeds: vec![1],
            controllers: vec![Kind::Pid],
            heading: Heading::Fixed,
            disturbance: false,
            noise: false,
            duration: 20.0,
            target: [5.0, 0.0],
        };
        let load = SteadyLoad {
            force: 3e-3,
            offset_deg: 90.0,
        };
        let calm = probe(&g, &setup, Kind::Pid, 0.0, 1.0, None).unwrap();
        let loaded = probe(&g, &setup, Kind::Pid, 0.0, 1.0, Some(load)).unwrap();
        assert!(calm.1 < 0.2, "{calm:?}");
        assert!(
            loaded.1 > 0.2 && loaded.1 > 2.0 * calm.1,
            "{loaded:?} vs {calm:?}"
        );
    }
}
