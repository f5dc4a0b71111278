//! In-process closed-loop runs: the plant's simulator and a station-keeping controller
//! stepped alternately in one thread, deterministic.
//!
//! This is the reference the multi-process runtime must reproduce: the same scenario,
//! the same integration path ([`plant::simulator::LOOP_INTEGRATION`]), the same
//! controller code.

use controller::station::{observation_from_state, Decision, StationKeeper};
use plant::integrator::IntegrateError;
use plant::sensors::Instruments;
use plant::simulator::{clamp_to_vessel, Simulator};
use shared::{Scenario, VesselConfig};

use crate::metrics::{event_response, quality_with_heading, EventResponse, Quality, Step};
pub use crate::state::{nd_outputs, observe, si_state, state_sample};

/// A finished run.
#[derive(Debug, Clone)]
pub struct Run {
    /// Every step, from t = 0 to the end.
    pub steps: Vec<Step>,
    /// The controller's decision at each step (one fewer than `steps`).
    pub decisions: Vec<Decision>,
    /// Station-keeping figures.
    pub quality: Quality,
}

/// The plant-side simulator of a scenario (see [`Simulator::for_scenario`]).
pub fn scenario_simulator(
    sc: &Scenario,
    vessel: &VesselConfig,
) -> Result<Simulator, shared::ConfigError> {
    Simulator::for_scenario(sc, vessel)
}

/// Runs `keeper` on scenario `sc` for the scenario's duration. The controller sees the
/// state through the scenario's `[sensors]` (exact when absent); the figures are of the
/// true state.
pub fn run(
    sc: &Scenario,
    vessel: &VesselConfig,
    keeper: &mut dyn StationKeeper,
) -> Result<Run, RunError> {
    let mut sim = scenario_simulator(sc, vessel)?;
    let units = vessel.units();
    let dt_s = units.time_to_si(sc.scenario.dt);
    let n = sc.steps() as usize;
    let mut steps = Vec::with_capacity(n + 1);
    let mut decisions = Vec::with_capacity(n);
    let record = |sim: &Simulator| {
        let y = nd_outputs(units, &sim.state);
        Step {
            t: units.time_to_nd(sim.t_s),
            x: y[0],
            y: y[1],
            psi: y[2],
            u: y[3],
            v: y[4],
            r: y[5],
            rudder: sim.inputs.rudder,
            thrust: sim.inputs.thrust,
        }
    };
    let mut instruments = sc.sensors.as_ref().map(Instruments::new);
    for _ in 0..n {
        steps.push(record(&sim));
        let truth = state_sample(units, &sim.state, sim.inputs, sim.t_s);
        let obs = match instruments.as_mut() {
            Some(ins) => observation_from_state(&ins.observe(&truth), units),
            None => observation_from_state(&truth, units),
        };
        let d = keeper.step(&obs);
        decisions.push(d);
        sim.step(clamp_to_vessel(vessel, d.u), dt_s)?;
    }
    steps.push(record(&sim));
    let q = quality_with_heading(&steps, (sc.target.x, sc.target.y), |t| {
        sc.reference_heading_at(t)
    });
    Ok(Run {
        steps,
        decisions,
        quality: q,
    })
}

/// The scenario's event the figures after an event are taken on (L/U0, start and end):
/// its GNSS outage if it has one, else its first scheduled current change.
pub fn scenario_event(sc: &Scenario, units: shared::Units) -> Option<(f64, f64)> {
    let outage = sc
        .sensors
        .as_ref()
        .and_then(|s| s.gnss)
        .filter(|g| g.outage_s > 0.0)
        .map(|g| {
            (
                units.time_to_nd(g.outage_start_s),
                units.time_to_nd(g.outage_start_s + g.outage_s),
            )
        });
    outage.or_else(|| sc.current_change.first().map(|c| (c.t, c.t)))
}

/// The run's [`EventResponse`] to its scenario's [`scenario_event`], if it has one.
pub fn event_of(sc: &Scenario, units: shared::Units, run: &Run) -> Option<EventResponse> {
    scenario_event(sc, units)
        .map(|(a, b)| event_response(&run.steps, (sc.target.x, sc.target.y), a, b))
}

/// Why a run failed.
#[derive(Debug, thiserror::Error)]
pub enum RunError {
    /// Bad vessel or scenario.
    #[error(transparent)]
    Config(#[from] shared::ConfigError),
    /// The plant's integration failed (the state blew up).
    #[error("plant integration failed: {0}")]
    Integrate(#[from] IntegrateError),
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::keepers::{build, Kind, Tuning};
    use controller::cost::CostWeights;
    use controller::optimiser::Search;

    fn run_kind(kind: Kind, scenario: &str) -> Run {
        let sc = Scenario::builtin(scenario).unwrap();
        let v = VesselConfig::mariner();
        let tuning = Tuning {
            horizon: 1,
            weights: CostWeights::default(),
            search: Search::default(),
        };
        let mut k = build(kind, &sc, &v, tuning).unwrap();
        run(&sc, &v, k.as_mut()).unwrap()
    }

    fn scenario_file(name: &str) -> Scenario {
        let p = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../scenarios")
            .join(name);
        Scenario::load(&p).unwrap()
    }

    fn run_on(kind: Kind, sc: &Scenario) -> Run {
        let v = VesselConfig::mariner();
        let tuning = Tuning {
            horizon: 1,
            weights: CostWeights::default(),
            search: Search::Exact,
        };
        let mut k = build(kind, sc, &v, tuning).unwrap();
        run(sc, &v, k.as_mut()).unwrap()
    }

    /// `arma` on `sc` with `weights`, horizon 1, the exact search, the Mariner.
    fn run_arma(sc: &Scenario, weights: CostWeights) -> Run {
        let v = VesselConfig::mariner();
        let tuning = Tuning {
            horizon: 1,
            weights,
            search: Search::Exact,
        };
        let mut k = build(Kind::Arma, sc, &v, tuning).unwrap();
        run(sc, &v, k.as_mut()).unwrap()
    }

    /// Catches a current estimate that does not follow a change of the current (or a
    /// weathervane heading that does not turn into it): on `current-change` (1.0 U0 from
    /// ahead → 0.9 U0 from 5° off the bow at t = 30) `arma` settles again and holds within
    /// 0.05 L RMS over the last third. With the paper's assumed u1 = 1 it held 0.96 L off.
    #[test]
    fn estimator_follows_a_current_change() {
        let sc = scenario_file("current-change.toml");
        assert!(sc.target.is_weathervane());
        let q = run_on(Kind::Arma, &sc).quality;
        assert!(q.settling_time.is_some_and(|t| t < 50.0), "{q:?}");
        assert!(q.hold_rms_pos_err_l < 0.05, "{q:?}");
        assert!(q.final_pos_err_l < 0.05, "{q:?}");
    }

    /// Catches the load heading (the steady-load axis of the guidance) breaking: with a
    /// constant side force fy = 3e-4 under weathervane (`side-force`), `arma` ends within
    /// 0.01 L of the station (measured 0.0036 L; 0.0001 L with the reverted weathervane Cψ 15),
    /// and with the load heading switched off
    /// (`kb = 0`, the heading into the current alone) the standing offset of
    /// X_ahead·tan β returns (measured 0.047 L; 0.056 L at Cψ 5). A wrong sign winds the heading to its
    /// 30° bound and fails the first bound.
    #[test]
    fn a_steady_side_force_is_held_without_offset_by_turning_into_the_total_load() {
        let sc = scenario_file("side-force.toml");
        let run_kb = |kb: f64| {
            let w = CostWeights {
                kb,
                ..CostWeights::for_scenario(&sc)
            };
            run_arma(&sc, w).quality
        };
        let with = run_kb(CostWeights::default().kb);
        let without = run_kb(0.0);
        assert!(with.final_pos_err_l < 0.01, "{with:?}");
        assert!(with.hold_rms_pos_err_l < 0.02, "{with:?}");
        assert!(without.final_pos_err_l > 0.03, "{without:?}");
    }

    /// Catches the estimator (or the guidance around it) degrading the paper's two cases:
    /// `arma` must hold them at RMS ≤ 0.015 / 0.018 L as with the assumed u1 = 1
    /// (measured 0.011 / 0.015 then, 0.006 / 0.014 now), and the weaker current — where
    /// u1 = 1 held 0.34 L off — within 0.05 L.
    #[test]
    fn paper_cases_and_weaker_current_hold_with_the_estimate() {
        for (sc, bound) in [
            (Scenario::builtin("dp-calm").unwrap(), 0.015),
            (Scenario::builtin("dp-disturbed").unwrap(), 0.018),
            (scenario_file("weaker-current.toml"), 0.05),
        ] {
            let q = run_on(Kind::Arma, &sc).quality;
            assert!(q.hold_rms_pos_err_l <= bound, "{}: {q:?}", sc.scenario.name);
        }
    }

    /// Catches non-determinism in a noisy run (unseeded noise, state carried between
    /// runs, iteration over unordered containers): the same seed gives a bit-identical
    /// trajectory and decisions; another seed gives another run.
    #[test]
    fn same_seed_same_noisy_run() {
        let sc = scenario_file("dp-disturbed-noisy.toml");
        let a = run_on(Kind::Arma, &sc);
        let b = run_on(Kind::Arma, &sc);
        assert_eq!(a.steps, b.steps);
        assert_eq!(
            a.decisions.iter().map(|d| d.u).collect::<Vec<_>>(),
            b.decisions.iter().map(|d| d.u).collect::<Vec<_>>()
        );
        let mut other = sc.clone();
        if let Some(s) = other.sensors.as_mut() {
            s.seed += 1;
        }
        assert_ne!(run_on(Kind::Arma, &other).steps, a.steps);
    }

    /// Catches the noise cure breaking (C4, C5 or the noisy heading weight lost on the
    /// way from the scenario's `[sensors]` to the cost, or a change that lets the rudder
    /// or the thrust follow the noise again): on `dp-disturbed-noisy` (sensor seed 1),
    /// with the weights `bench sim` and `controller run` derive from the scenario,
    /// `arma` holds at RMS < 0.03 L with at most twice the rudder reversals and 1.5× the
    /// thrust total variation of the same case with exact instruments (C4 = 0 gave 552
    /// reversals against 43; C5 = 0 a thrust TV of 1.9× the exact run's; measured now
    /// 0.0227 L, 58 reversals, TV 1.32×).
    #[test]
    fn noisy_instruments_hold_without_the_rudder_following_the_noise() {
        let noisy_sc = scenario_file("dp-disturbed-noisy.toml");
        let mut exact_sc = noisy_sc.clone();
        exact_sc.sensors = None;
        let run_with = |sc: &Scenario| run_arma(sc, CostWeights::for_scenario(sc)).quality;
        let (noisy, exact) = (run_with(&noisy_sc), run_with(&exact_sc));
        assert!(noisy.hold_rms_pos_err_l < 0.03, "{noisy:?}");
        assert!(
            noisy.rudder_reversals <= 2 * exact.rudder_reversals,
            "noisy {noisy:?} exact {exact:?}"
        );
        assert!(
            noisy.thrust_total_variation <= 1.5 * exact.thrust_total_variation,
            "noisy {noisy:?} exact {exact:?}"
        );
    }

    /// Catches dead reckoning through a GNSS outage that lets the ship drift, or a
    /// recovery figure that reads the wrong window: on `gnss-outage` (a 30 s outage from
    /// 60 L/U0, sensor seed 1) the event's pre-event band is a settled hold's (below
    /// 0.1 L, measured 0.040 L), the excursion stays below 0.1 L (measured 0.048 L) and
    /// the ship is back within the pre-event band within 5 L/U0 of the outage's end
    /// (measured 0.01 L/U0: the first step after it).
    #[test]
    fn a_gnss_outage_in_the_hold_is_weathered_and_recovered_from() {
        let v = VesselConfig::mariner();
        let sc = scenario_file("gnss-outage.toml");
        let r = run_arma(&sc, CostWeights::for_scenario(&sc));
        let e = event_of(&sc, v.units(), &r).expect("the outage is the event");
        assert!((e.start - 60.0).abs() < 0.01, "{e:?}");
        assert!(e.pre_event_max_l < 0.1, "{e:?}");
        assert!(e.excursion_l < 0.1, "{e:?}");
        assert!(e.recovered_after.is_some_and(|t| t <= 5.0), "{e:?}");
    }

    /// Catches the turn response breaking (the weathervane heading's lead on the turning
    /// estimate or the heading weight's stiffening while the load turns lost, or acting
    /// the wrong way): on `current-turn` (1.0 U0 turning 20° at t = 60 after settling)
    /// `arma` is pushed at most 0.7 L off and is last above 0.1 L within 10 L/U0 of the
    /// turn (measured 0.512 L, 7.2 L/U0), and without both (`cpsi_turn` and `turn_lead`
    /// 0, the weights before) it is pushed more than 1 L off (measured 1.127 L).
    #[test]
    fn a_turning_current_is_followed_under_weathervane() {
        let sc = scenario_file("current-turn.toml");
        let v = VesselConfig::mariner();
        let turn = |weights: CostWeights| {
            let r = run_arma(&sc, weights);
            let e = event_of(&sc, v.units(), &r).expect("the current change is the event");
            let last_out = r
                .steps
                .iter()
                .filter(|s| s.t >= e.start && (s.x - sc.target.x).hypot(s.y - sc.target.y) > 0.1)
                .map(|s| s.t - e.start)
                .fold(0.0, f64::max);
            (e.excursion_l, last_out)
        };
        let w = CostWeights::for_scenario(&sc);
        let (excursion, settled) = turn(w);
        assert!(excursion <= 0.7, "excursion {excursion} L");
        assert!(settled <= 10.0, "last above 0.1 L after {settled} L/U0");
        let (before, _) = turn(CostWeights {
            cpsi_turn: 0.0,
            turn_lead: 0.0,
            ..w
        });
        assert!(
            before > 1.0,
            "excursion without the turn response {before} L"
        );
    }

    /// Catches the GNSS + gyro hold breaking (the observer's yaw model lost or wrong,
    /// or the weights for a ship without a rate-of-turn sensor lost on the way from the
    /// scenario's `absent` to the cost): on `dp-disturbed-gnss-gyro` (sensor seed 1)
    /// `arma` holds at RMS < 0.04 L (measured 0.0313 L, 0.0336 L before the no-log C5;
    /// without the yaw model 0.597 L).
    #[test]
    fn gnss_and_gyro_only_hold_with_the_yaw_model() {
        let sc = scenario_file("dp-disturbed-gnss-gyro.toml");
        let q = run_arma(&sc, CostWeights::for_scenario(&sc)).quality;
        assert!(q.hold_rms_pos_err_l < 0.04, "{q:?}");
    }

    #[test]
    fn runs_are_deterministic() {
        let a = run_kind(Kind::Arma, "dp-disturbed");
        let b = run_kind(Kind::Arma, "dp-disturbed");
        assert_eq!(a.steps, b.steps);
    }

    #[test]
    fn arma_paper_method_reaches_the_station_and_tracks_the_oracle() {
        for sc in ["dp-calm", "dp-disturbed"] {
            let arma = run_kind(Kind::Arma, sc).quality;
            let oracle = run_kind(Kind::Oracle, sc).quality;
            assert!(arma.final_pos_err_l < 0.2, "{sc}: {arma:?}");
            assert!(arma.max_abs_rudder_deg <= 30.0 + 1e-9, "{sc}: {arma:?}");
            let ratio = arma.mean_pose_error_e / oracle.mean_pose_error_e;
            assert!(ratio < 1.1, "{sc}: arma {arma:?} oracle {oracle:?}");
        }
    }

    /// Catches a `[sensors]` table that never reaches the controller in `bench sim`
    /// (noisy and exact runs identical) or that changes the truth the figures are
    /// computed on (the first recorded step differs).
    #[test]
    fn sensors_reach_the_controller_not_the_truth() {
        let v = VesselConfig::mariner();
        let tuning = Tuning {
            horizon: 1,
            weights: CostWeights::default(),
            search: Search::default(),
        };
        let exact_sc = Scenario::builtin("dp-disturbed").unwrap();
        let mut noisy_sc = exact_sc.clone();
        noisy_sc.sensors = Some(shared::scenario::Sensors::reference_noise());
        let mut k = build(Kind::Arma, &exact_sc, &v, tuning).unwrap();
        let exact = run(&exact_sc, &v, k.as_mut()).unwrap();
        let mut k = build(Kind::Arma, &noisy_sc, &v, tuning).unwrap();
        let noisy = run(&noisy_sc, &v, k.as_mut()).unwrap();
        assert_eq!(exact.steps[0], noisy.steps[0]);
        assert_ne!(exact.steps, noisy.steps);
    }
}
