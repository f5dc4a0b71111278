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

/// Runs both experiments with predictor configuration `cfg`.
pub fn experiments(
    vessel: &VesselConfig,
    cfg: &PredictorConfig,
) -> Result<Experiments, PaperError> {
    let units = vessel.units();
    let zz = predict_history(
        &zigzag_history(vessel, 15.0, 10.0, 5)?,
        units,
        cfg,
        vessel,
        true,
    )?;
    let tc = predict_history(&turning_history(vessel, 10.0)?, units, cfg, vessel, true)?;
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
        let e = experiments(&VesselConfig::mariner(), &PredictorConfig::default()).unwrap();
        assert!(e.table.meets_paper(), "{:?}", e.table);
        assert!(e.zigzag.t_s.len() > 300 && e.turning.t_s.len() > 1000);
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
