//! The paper's predictor experiments (§2.4): the ARMA-FLN network trained on-line on a
//! manoeuvre, predicting one step ahead at every step, compared with the simulation.
//!
//! Deterministic and in-process: the plant's trial produces the "measured" history
//! (zigzag 15°/10°, turning circle 10°), the predictor sees each sample as it comes,
//! trains, and predicts the next sample given the next input.

use controller::arma::decomposition_from;
use controller::predictor::{Predictor, PredictorConfig, PredictorError};
use plant::integrator::Integration;
use plant::manoeuvre::{self, Record, Side, TrialConfig, TrialError};
use plant::Mariner;
use serde::Serialize;
use shared::config::DEFAULT_DT_ND;
use shared::{Units, VesselConfig};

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
        let e: Vec<f64> = self
            .actual
            .iter()
            .zip(&self.predicted)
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
    };
    for w in history.windows(2) {
        let (now, next) = (&w[0], &w[1]);
        // The rudder recorded at a sample is the value reached at the end of the ramp
        // over the step that ended there: the input in force for that step.
        let _ = p.push([now.rudder, now.thrust], outputs(units, now));
        if !p.is_ready() {
            continue;
        }
        p.train()?;
        let pred = p.predict([next.rudder, next.thrust]);
        out.t_s.push(next.t_s);
        out.actual.push(outputs(units, next));
        out.predicted.push(pred);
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
}

/// Runs both experiments with predictor configuration `cfg`, with the output
/// decomposition (eq. 20) on or off.
pub fn experiments(
    vessel: &VesselConfig,
    cfg: &PredictorConfig,
    decomposition: bool,
) -> Result<Experiments, PaperError> {
    let units = vessel.units();
    let zz = zigzag_history(vessel, 15.0, 10.0, 5)?;
    let zz = predict_history(&zz, units, cfg, vessel, decomposition)?;
    let tc = turning_history(vessel, 10.0)?;
    let tc = predict_history(&tc, units, cfg, vessel, decomposition)?;
    let table = ErrorTable {
        zigzag_y_pct_l: pct(zz.stats(1)),
        zigzag_psi_rad: zz.stats(2),
        turning_x_pct_l: pct(tc.stats(0)),
        turning_y_pct_l: pct(tc.stats(1)),
        turning_psi_rad: tc.stats(2),
    };
    Ok(Experiments {
        zigzag: zz,
        turning: tc,
        table,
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
