//! The paper's predictor experiments (§2.4): the ARMA-FLN network trained on-line on a
//! manoeuvre, predicting one step ahead at every step, compared with the simulation.
//!
//! Deterministic and in-process: the plant's trial produces the "measured" history
//! (zigzag 15°/10°, turning circle 10°), the predictor sees each sample as it comes,
//! trains, and predicts the next sample given the next input.

use controller::arma::decomposition_from;
use controller::observer::{MeasurementNoise, Observer, ProcessNoise};
use controller::predictor::{Predictor, PredictorConfig, PredictorError};
use controller::station::observation_from_state;
use plant::integrator::Integration;
use plant::manoeuvre::{self, Record, Side, TrialConfig, TrialError};
use plant::sensors::Instruments;
use plant::Mariner;
use serde::Serialize;
use shared::config::DEFAULT_DT_ND;
use shared::scenario::Sensors;
use shared::{StateSample, Units, VesselConfig};

/// One manoeuvre's one-step predictions.
#[derive(Debug, Clone)]
pub struct Predictions {
    /// Time of each compared sample (s).
    pub t_s: Vec<f64>,
    /// Simulated outputs `(x_g, y_g, ψ, u, v, r)` non-dimensional.
    pub actual: Vec<[f64; 6]>,
    /// Predicted outputs, same units.
    pub predicted: Vec<[f64; 6]>,
    /// Rudder in force (rad) at each compared sample.
    pub rudder: Vec<f64>,
    /// The naive baseline's predictions of the same samples: constant-velocity
    /// extrapolation from the last two measured samples, `2·y_k − y_(k−1)`, no learning.
    pub naive: Vec<[f64; 6]>,
}

/// Mean and maximum absolute error of one output.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ErrorStats {
    /// Mean |error|.
    pub avg: f64,
    /// Max |error|.
    pub max: f64,
}

impl Predictions {
    /// Error statistics of output `i` (0 x, 1 y, 2 ψ …), over all compared samples.
    pub fn stats(&self, i: usize) -> ErrorStats {
        Self::stats_of(&self.actual, &self.predicted, i)
    }

    /// As [`Predictions::stats`], of the naive baseline.
    pub fn naive_stats(&self, i: usize) -> ErrorStats {
        Self::stats_of(&self.actual, &self.naive, i)
    }

    fn stats_of(actual: &[[f64; 6]], predicted: &[[f64; 6]], i: usize) -> ErrorStats {
        let e: Vec<f64> = actual
            .iter()
            .zip(predicted)
            .map(|(a, p)| (a[i] - p[i]).abs())
            .collect();
        ErrorStats {
            avg: e.iter().sum::<f64>() / e.len().max(1) as f64,
            max: e.iter().copied().fold(0.0, f64::max),
        }
    }
}

/// Why an experiment failed.
#[derive(Debug, thiserror::Error)]
pub enum PaperError {
    /// The manoeuvre failed.
    #[error(transparent)]
    Trial(#[from] TrialError),
    /// The predictor could not be built or trained.
    #[error(transparent)]
    Predictor(#[from] PredictorError),
    /// The vessel has no sensitivities.
    #[error("the vessel file has no [sensitivity] table: run `plant identify`")]
    NoSensitivity,
}

/// The trial settings of the paper's experiments for `vessel`.
pub fn trial_config(vessel: &VesselConfig) -> TrialConfig {
    let units = vessel.units();
    TrialConfig {
        dt_s: units.time_to_si(DEFAULT_DT_ND),
        rudder_rate: vessel.limits.max_rudder_rate_deg_s.to_radians(),
        max_rudder: vessel.limits.max_rudder_deg.to_radians(),
        approach_s: units.time_to_si(1.0),
        integration: Integration::default(),
    }
}

fn outputs(units: Units, r: &Record) -> [f64; 6] {
    [
        units.length_to_nd(r.x),
        units.length_to_nd(r.y),
        r.psi,
        units.speed_to_nd(r.u),
        units.speed_to_nd(r.v),
        units.yaw_rate_to_nd(r.r),
    ]
}

/// Runs the predictor along a recorded history, one step ahead at every step.
pub fn predict_history(
    history: &[Record],
    units: Units,
    cfg: &PredictorConfig,
    vessel: &VesselConfig,
    decomposition: bool,
) -> Result<Predictions, PaperError> {
    predict_history_with(history, units, cfg, vessel, decomposition, Seen::Truth)
}

/// What the predictor and the naive baseline are given of the history.
#[derive(Debug, Clone, Copy)]
pub enum Seen<'a> {
    /// The true states.
    Truth,
    /// The states measured through these instruments (noise, rates, dropouts).
    Measured(&'a Sensors),
    /// The DP observer's estimate (`controller::observer`, its default process noise and
    /// the vessel's input response) from the states measured through these instruments:
    /// what the controller's `filter` mode acts on.
    Observed(&'a Sensors),
}

/// The measured sample of a true record through `instruments` (noise, rates, dropouts).
fn measure(ins: &mut Instruments, r: &Record) -> StateSample {
    ins.observe(&StateSample {
        t_sim: r.t_s,
        x: r.x,
        y: r.y,
        psi: r.psi,
        u: r.u,
        v: r.v,
        r: r.r,
        rudder: r.rudder,
        thrust: r.thrust,
        ..Default::default()
    })
}

/// As [`predict_history`], the predictor (and the naive baseline) seeing the history as
/// `seen` says; the errors are always against the true next sample.
pub fn predict_history_with(
    history: &[Record],
    units: Units,
    cfg: &PredictorConfig,
    vessel: &VesselConfig,
    decomposition: bool,
    seen: Seen<'_>,
) -> Result<Predictions, PaperError> {
    let d = if decomposition {
        let s = vessel
            .sensitivity
            .as_ref()
            .ok_or(PaperError::NoSensitivity)?;
        Some(decomposition_from(s, units))
    } else {
        None
    };
    let mut p = Predictor::new(cfg.clone(), d)?;
    let mut out = Predictions {
        t_s: Vec::new(),
        actual: Vec::new(),
        predicted: Vec::new(),
        rudder: Vec::new(),
        naive: Vec::new(),
    };
    let (mut ins, mut observer) = match seen {
        Seen::Truth => (None, None),
        Seen::Measured(s) => (Some(Instruments::new(s)), None),
        Seen::Observed(s) => {
            let noise = MeasurementNoise::of_scenario(Some(s), units);
            let o = Observer::new(noise, ProcessNoise::default(), DEFAULT_DT_ND);
            let o = match &vessel.sensitivity {
                Some(sens) => o.with_inputs(decomposition_from(sens, units)),
                None => o,
            };
            (Some(Instruments::new(s)), Some(o))
        }
    };
    let mut last: Option<[f64; 6]> = None;
    for w in history.windows(2) {
        let (now, next) = (&w[0], &w[1]);
        let seen = match (ins.as_mut(), observer.as_mut()) {
            (Some(ins), Some(o)) => o.step(&observation_from_state(&measure(ins, now), units)),
            (Some(ins), None) => {
                let m = measure(ins, now);
                outputs(
                    units,
                    &Record {
                        x: m.x,
                        y: m.y,
                        psi: m.psi,
                        u: m.u,
                        v: m.v,
                        r: m.r,
                        ..*now
                    },
                )
            }
            _ => outputs(units, now),
        };
        let prev = last.replace(seen);
        // The rudder recorded at a sample is the value reached at the end of the ramp
        // over the step that ended there: the input in force for that step.
        let _ = p.push([now.rudder, now.thrust], seen);
        if !p.is_ready() {
            continue;
        }
        p.train()?;
        let pred = p.predict([next.rudder, next.thrust]);
        let prev = prev.unwrap_or(seen);
        out.t_s.push(next.t_s);
        out.actual.push(outputs(units, next));
        out.predicted.push(pred);
        out.naive
            .push(std::array::from_fn(|i| 2.0 * seen[i] - prev[i]));
        out.rudder.push(next.rudder);
    }
    Ok(out)
}

/// The zigzag history of the paper (rudder `rudder_deg`, heading `heading_deg`), long
/// enough for `overshoots` overshoots.
pub fn zigzag_history(
    vessel: &VesselConfig,
    rudder_deg: f64,
    heading_deg: f64,
    overshoots: usize,
) -> Result<Vec<Record>, PaperError> {
    let model = Mariner::from_config(vessel).map_err(TrialError::from)?;
    Ok(manoeuvre::zigzag(
        &model,
        trial_config(vessel),
        rudder_deg,
        heading_deg,
        overshoots,
    )?
    .history)
}

/// The turning-circle history of the paper (rudder `rudder_deg` to starboard).
pub fn turning_history(vessel: &VesselConfig, rudder_deg: f64) -> Result<Vec<Record>, PaperError> {
    let model = Mariner::from_config(vessel).map_err(TrialError::from)?;
    Ok(
        manoeuvre::turning_circle(&model, trial_config(vessel), rudder_deg, Side::Starboard)?
            .history,
    )
}

/// The paper's error table for one predictor configuration.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ErrorTable {
    /// Zigzag |y_g| error (% of L).
    pub zigzag_y_pct_l: ErrorStats,
    /// Zigzag |ψ| error (rad).
    pub zigzag_psi_rad: ErrorStats,
    /// Turning |x_g| error (% of L).
    pub turning_x_pct_l: ErrorStats,
    /// Turning |y_g| error (% of L).
    pub turning_y_pct_l: ErrorStats,
    /// Turning |ψ| error (rad).
    pub turning_psi_rad: ErrorStats,
}

fn pct(s: ErrorStats) -> ErrorStats {
    ErrorStats {
        avg: 100.0 * s.avg,
        max: 100.0 * s.max,
    }
}

/// The paper's figures: avg and max of each error in the table.
pub const PAPER: [(&str, &str, f64, f64); 5] = [
    ("zigzag", "|y_g| error, % of L", 0.29, 1.0),
    ("zigzag", "|psi| error, rad", 0.0038, 0.045),
    ("turning", "|x_g| error, % of L", 0.16, 1.5),
    ("turning", "|y_g| error, % of L", 0.15, 3.0),
    ("turning", "|psi| error, rad", 0.0016, 0.008),
];

impl ErrorTable {
    /// Rows in the order of [`PAPER`].
    pub fn rows(&self) -> [ErrorStats; 5] {
        [
            self.zigzag_y_pct_l,
            self.zigzag_psi_rad,
            self.turning_x_pct_l,
            self.turning_y_pct_l,
            self.turning_psi_rad,
        ]
    }

    /// Figure by figure, `a` over `b` (avg over avg, max over max).
    pub fn ratio(a: &ErrorTable, b: &ErrorTable) -> ErrorTable {
        let r = |x: ErrorStats, y: ErrorStats| ErrorStats {
            avg: x.avg / y.avg,
            max: x.max / y.max,
        };
        ErrorTable {
            zigzag_y_pct_l: r(a.zigzag_y_pct_l, b.zigzag_y_pct_l),
            zigzag_psi_rad: r(a.zigzag_psi_rad, b.zigzag_psi_rad),
            turning_x_pct_l: r(a.turning_x_pct_l, b.turning_x_pct_l),
            turning_y_pct_l: r(a.turning_y_pct_l, b.turning_y_pct_l),
            turning_psi_rad: r(a.turning_psi_rad, b.turning_psi_rad),
        }
    }

    /// Whether every figure is at or below the paper's.
    pub fn meets_paper(&self) -> bool {
        self.rows()
            .iter()
            .zip(PAPER)
            .all(|(s, (_, _, avg, max))| s.avg <= avg && s.max <= max)
    }
}

/// Both manoeuvres' predictions and the table.
pub struct Experiments {
    /// Zigzag 15°/10° predictions.
    pub zigzag: Predictions,
    /// Turning 10° predictions.
    pub turning: Predictions,
    /// The table.
    pub table: ErrorTable,
    /// The same table of the naive baseline (constant-velocity extrapolation).
    pub naive: ErrorTable,
}

fn table_of(zz: &Predictions, tc: &Predictions, naive: bool) -> ErrorTable {
    let st = |p: &Predictions, i| if naive { p.naive_stats(i) } else { p.stats(i) };
    ErrorTable {
        zigzag_y_pct_l: pct(st(zz, 1)),
        zigzag_psi_rad: st(zz, 2),
        turning_x_pct_l: pct(st(tc, 0)),
        turning_y_pct_l: pct(st(tc, 1)),
        turning_psi_rad: st(tc, 2),
    }
}

/// Runs both experiments with predictor configuration `cfg`, with the output
/// decomposition (eq. 20) on or off.
pub fn experiments(
    vessel: &VesselConfig,
    cfg: &PredictorConfig,
    decomposition: bool,
) -> Result<Experiments, PaperError> {
    experiments_with(vessel, cfg, decomposition, Seen::Truth)
}

/// As [`experiments`], the history seen as `seen` says (errors against the true next
/// sample).
pub fn experiments_with(
    vessel: &VesselConfig,
    cfg: &PredictorConfig,
    decomposition: bool,
    sensors: Seen<'_>,
) -> Result<Experiments, PaperError> {
    let units = vessel.units();
    let zz = zigzag_history(vessel, 15.0, 10.0, 5)?;
    let zz = predict_history_with(&zz, units, cfg, vessel, decomposition, sensors)?;
    let tc = turning_history(vessel, 10.0)?;
    let tc = predict_history_with(&tc, units, cfg, vessel, decomposition, sensors)?;
    Ok(Experiments {
        table: table_of(&zz, &tc, false),
        naive: table_of(&zz, &tc, true),
        zigzag: zz,
        turning: tc,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_error_is_at_or_below_the_papers() {
        let e = experiments(&VesselConfig::mariner(), &PredictorConfig::default(), true).unwrap();
        assert!(e.table.meets_paper(), "{:?}", e.table);
        assert!(e.zigzag.t_s.len() > 300 && e.turning.t_s.len() > 1000);
    }

    /// Catches a naive baseline that is not the constant-velocity extrapolation of the
    /// samples the predictor saw: on the noise-free zigzag each naive prediction must be
    /// 2·y_k − y_(k−1) of the true history; with the sensor noise on, the table must
    /// differ from the noise-free one and both must stay finite.
    #[test]
    fn naive_baseline_is_constant_velocity_extrapolation() {
        let v = VesselConfig::mariner();
        let units = v.units();
        let h = zigzag_history(&v, 15.0, 10.0, 2).unwrap();
        let p = predict_history(&h, units, &PredictorConfig::default(), &v, true).unwrap();
        let k = h.iter().position(|r| r.t_s == p.t_s[10]).unwrap();
        let (a, b) = (outputs(units, &h[k - 1]), outputs(units, &h[k - 2]));
        for i in 0..6 {
            assert!((p.naive[10][i] - (2.0 * a[i] - b[i])).abs() < 1e-12, "{i}");
        }
        let clean = experiments(&v, &PredictorConfig::default(), true).unwrap();
        let noisy = experiments_with(
            &v,
            &PredictorConfig::default(),
            true,
            Seen::Measured(&Sensors::reference_noise()),
        )
        .unwrap();
        assert_ne!(clean.naive, noisy.naive);
        assert_ne!(clean.table, noisy.table);
        assert!(noisy.table.rows().iter().all(|s| s.avg.is_finite()));
    }

    /// Catches the DP observer missing from the `noisy_observed` table's path (the
    /// predictor fed raw measurements, or the truth): with the reference noise the
    /// observer's estimate cuts the zigzag's one-step position error to below half of
    /// the raw measurements' (measured 0.445 against 1.48 % of L) and stays above the
    /// noise-free error (3.5e-4 % of L).
    #[test]
    fn the_observer_smooths_what_the_predictor_sees() {
        let v = VesselConfig::mariner();
        let noise = Sensors::reference_noise();
        let cfg = PredictorConfig::default();
        let raw = experiments_with(&v, &cfg, true, Seen::Measured(&noise)).unwrap();
        let obs = experiments_with(&v, &cfg, true, Seen::Observed(&noise)).unwrap();
        let clean = experiments(&v, &cfg, true).unwrap();
        let (r, o, c) = (
            raw.table.zigzag_y_pct_l.avg,
            obs.table.zigzag_y_pct_l.avg,
            clean.table.zigzag_y_pct_l.avg,
        );
        assert!(o < 0.5 * r, "observed {o} raw {r}");
        assert!(o > 10.0 * c, "observed {o} clean {c}");
        assert!(obs.table.rows().iter().all(|s| s.avg.is_finite()));
    }

    #[test]
    fn ten_times_below_the_paper_on_average() {
        let e = experiments(&VesselConfig::mariner(), &PredictorConfig::default(), true).unwrap();
        for (s, (case, q, avg, _)) in e.table.rows().iter().zip(PAPER) {
            assert!(s.avg * 10.0 <= avg, "{case} {q}: {} vs paper {avg}", s.avg);
        }
    }

    /// The paper's failure and cure (§2.4, eq. 20) on the Mariner: after the inputs were
    /// held constant for longer than the window, the network alone predicts no response to
    /// a rudder step; with the decomposition the predicted response matches the plant's.
    #[test]
    fn decomposition_restores_the_rudder_response_after_a_long_hold() {
        use plant::environment::Environment;
        use plant::simulator::Simulator;
        use plant::{Inputs, ShipState};
        let v = VesselConfig::mariner();
        let units = v.units();
        let model = Mariner::from_config(&v).unwrap();
        let (neutral, sway) = model.neutral_rudder();
        let hold = Inputs {
            rudder: neutral,
            thrust: 0.0,
        };
        let start = ShipState {
            v: sway,
            ..Default::default()
        };
        let mut sim = Simulator::new(
            model,
            Environment::calm(),
            Integration::default(),
            start,
            hold,
        );
        let dt_s = units.time_to_si(DEFAULT_DT_ND);
        let cfg = PredictorConfig::default();
        let d = decomposition_from(v.sensitivity.as_ref().unwrap(), units);
        let mut on = Predictor::new(cfg.clone(), Some(d)).unwrap();
        let mut off = Predictor::new(cfg.clone(), None).unwrap();
        let nd = |s: &ShipState| {
            [
                units.length_to_nd(s.x),
                units.length_to_nd(s.y),
                s.psi,
                units.speed_to_nd(units.speed_mps + s.du),
                units.speed_to_nd(s.v),
                units.yaw_rate_to_nd(s.r),
            ]
        };
        for _ in 0..2 * cfg.window_len() {
            sim.step(hold, dt_s).unwrap();
            for p in [&mut on, &mut off] {
                p.push([hold.rudder, 0.0], nd(&sim.state)).unwrap();
                if p.is_ready() {
                    p.train().unwrap();
                }
            }
        }
        // True one-step response of r to a 2° starboard rudder step.
        let step = 2f64.to_radians();
        let mut a = sim.clone();
        let mut b = sim.clone();
        a.step(hold, dt_s).unwrap();
        b.step(
            Inputs {
                rudder: neutral + step,
                thrust: 0.0,
            },
            dt_s,
        )
        .unwrap();
        let truth = nd(&b.state)[5] - nd(&a.state)[5];
        let resp =
            |p: &Predictor| p.predict([neutral + step, 0.0])[5] - p.predict([neutral, 0.0])[5];
        assert!(truth > 0.0);
        assert!(
            resp(&off).abs() < 1e-3 * truth,
            "off: {} vs {truth}",
            resp(&off)
        );
        assert!(
            (resp(&on) - truth).abs() < 0.05 * truth,
            "on: {} vs {truth}",
            resp(&on)
        );
    }

    #[test]
    fn errors_stay_bounded_over_a_twenty_minute_zigzag() {
        let v = VesselConfig::mariner();
        let h = zigzag_history(&v, 15.0, 10.0, 16).unwrap();
        assert!(h.last().unwrap().t_s > 1200.0, "{}", h.last().unwrap().t_s);
        let p = predict_history(&h, v.units(), &PredictorConfig::default(), &v, true).unwrap();
        // Mean |ψ| and |y| error per quarter of the run: the last is no worse than twice the
        // first (the on-line training keeps the error bounded).
        let n = p.actual.len() / 4;
        let quarter = |q: usize, i: usize| {
            let r = q * n..(q + 1) * n;
            r.clone()
                .map(|k| (p.actual[k][i] - p.predicted[k][i]).abs())
                .sum::<f64>()
                / n as f64
        };
        for i in [1, 2] {
            let (first, last) = (quarter(0, i), quarter(3, i));
            assert!(
                last <= 2.0 * first + 1e-12,
                "output {i}: first {first:e}, last {last:e}"
            );
        }
    }
}
