//! Configuration of the ARMA functional-link predictor, its defaults and its validation.
//!
//! Every numeric field has an allowed range; [`PredictorConfig::validate`] reports the first
//! field outside its range by name, so a bad vessel or scenario file gives a clear message.

use serde::{Deserialize, Serialize};
use thiserror::Error;

/// Largest number of training rows `K`.
pub const MAX_K: usize = 32;
/// Largest input or output memory `m_u`, `m_y`.
pub const MAX_MEM: usize = 8;
/// Largest number of random enhancement nodes `N_f`.
pub const MAX_NF: usize = 16;
/// Number of inputs `U = (δR, X°)`.
pub const N_INPUTS: usize = 2;
/// Number of outputs `Y = (x_g, y_g, ψ, u, v, r)`.
pub const N_OUTPUTS: usize = 6;
/// Largest number of features per training row: `2(m_u+1) + 6 m_y + N_f`.
pub const MAX_FEATURES: usize = N_INPUTS * (MAX_MEM + 1) + N_OUTPUTS * MAX_MEM + MAX_NF;

/// Names of the inputs, for messages.
pub const INPUT_NAMES: [&str; N_INPUTS] = ["rudder", "thrust"];
/// Names of the outputs, for messages.
pub const OUTPUT_NAMES: [&str; N_OUTPUTS] = ["x_g", "y_g", "psi", "u", "v", "r"];

/// How the per-output weights are fitted to the training window.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum TrainingMethod {
    /// Ridge regression on the `atanh`-linearised targets, solved in the `K×K` dual form
    /// (one Cholesky factorisation shared by all six outputs). Cheapest; the default.
    DualRidge,
    /// The same ridge problem solved in the primal (feature) form, `P×P` with `P ≈ 47`.
    /// Mathematically identical to [`TrainingMethod::DualRidge`]; kept as a cross-check and
    /// for configurations with more rows than features.
    PrimalRidge,
    /// The dual ridge solution refined by `gauss_newton_steps` Gauss–Newton steps on the
    /// paper's own cost (eq. 12: squared error of `tanh(õ)` against the scaled target),
    /// with the same ridge penalty.
    GaussNewton,
}

/// Plausibility limits for incoming samples (section 9 of the design).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SampleLimits {
    /// Largest accepted `|δR|` (rad) and `|X°|`.
    pub input_abs_max: [f64; N_INPUTS],
    /// Largest accepted magnitude of each output (non-dimensional; ψ in rad).
    pub output_abs_max: [f64; N_OUTPUTS],
    /// Largest accepted change of each output from the previous accepted sample (ψ compared
    /// modulo 2π). A larger change is rejected as an implausible jump.
    pub max_step: [f64; N_OUTPUTS],
    /// After this many consecutive jump rejections the jump is taken to be real (for example
    /// a position reference was re-datumed): the sample is accepted and the window restarts.
    pub jump_reset_after: u32,
}

impl Default for SampleLimits {
    fn default() -> Self {
        Self {
            input_abs_max: [1.0, 1.0],
            output_abs_max: [1.0e6, 1.0e6, 1.0e6, 10.0, 10.0, 10.0],
            max_step: [1.0, 1.0, 1.0, 0.5, 0.5, 0.5],
            jump_reset_after: 5,
        }
    }
}

/// Configuration of the ARMA functional-link predictor.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PredictorConfig {
    /// Number of training rows `K` (the window holds `K + max(m_u, m_y)` samples).
    pub k: usize,
    /// Input memory `m_u`: inputs `U(k) … U(k−m_u)` feed output `Y(k)`.
    pub m_u: usize,
    /// Output memory `m_y`: outputs `Y(k−1) … Y(k−m_y)` feed output `Y(k)`.
    pub m_y: usize,
    /// Number of random enhancement nodes `N_f`.
    pub n_f: usize,
    /// Seed of the enhancement nodes' random `A_j`, `b_j`.
    pub seed: u64,
    /// Ridge penalty `λ` on the weights, in units of the normalised features.
    pub ridge: f64,
    /// Training method.
    pub method: TrainingMethod,
    /// Gauss–Newton steps for [`TrainingMethod::GaussNewton`].
    pub gauss_newton_steps: usize,
    /// The largest increment in the window is scaled to this value inside `tanh`'s range.
    pub target_amplitude: f64,
    /// Smallest input spread normalised to 1 (default: the largest one-step command change,
    /// 2° and 0.005). An input constant over the window is divided by this; so a candidate
    /// one command step away from it maps to a normalised value of about 1, not thousands,
    /// which keeps the enhancement nodes out of saturation in directions the window never
    /// explored.
    pub input_spread_floor: [f64; N_INPUTS],
    /// Smallest output spread (and one-step increment) normalised to 1: the outputs' numerical
    /// resolution. An output constant over a window is divided by this, never by zero.
    pub output_spread_floor: [f64; N_OUTPUTS],
    /// Plausibility limits for incoming samples.
    pub limits: SampleLimits,
}

impl Default for PredictorConfig {
    fn default() -> Self {
        Self {
            k: 15,
            m_u: 5,
            m_y: 5,
            n_f: 5,
            seed: 0x5EED_0FA4,
            ridge: 1.0e-6,
            method: TrainingMethod::DualRidge,
            gauss_newton_steps: 2,
            target_amplitude: 0.3,
            input_spread_floor: [2.0 * std::f64::consts::PI / 180.0, 0.005],
            output_spread_floor: [1.0e-7; N_OUTPUTS],
            limits: SampleLimits::default(),
        }
    }
}

/// A configuration value outside its allowed range.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum ConfigError {
    /// The named field is outside the allowed range.
    #[error("predictor config: `{field}` = {value} is out of range (allowed: {allowed})")]
    OutOfRange {
        /// Field name as written in the configuration file.
        field: &'static str,
        /// The value found.
        value: f64,
        /// The allowed range, in words.
        allowed: &'static str,
    },
}

fn check_usize(
    field: &'static str,
    v: usize,
    lo: usize,
    hi: usize,
    allowed: &'static str,
) -> Result<(), ConfigError> {
    if v < lo || v > hi {
        return Err(ConfigError::OutOfRange {
            field,
            value: v as f64,
            allowed,
        });
    }
    Ok(())
}

fn check_f64(
    field: &'static str,
    v: f64,
    ok: impl Fn(f64) -> bool,
    allowed: &'static str,
) -> Result<(), ConfigError> {
    if !v.is_finite() || !ok(v) {
        return Err(ConfigError::OutOfRange {
            field,
            value: v,
            allowed,
        });
    }
    Ok(())
}

impl PredictorConfig {
    /// Checks every field against its allowed range.
    pub fn validate(&self) -> Result<(), ConfigError> {
        check_usize("k", self.k, 2, MAX_K, "2..=32")?;
        check_usize("m_u", self.m_u, 0, MAX_MEM, "0..=8")?;
        check_usize("m_y", self.m_y, 1, MAX_MEM, "1..=8")?;
        check_usize("n_f", self.n_f, 0, MAX_NF, "0..=16")?;
        check_usize("gauss_newton_steps", self.gauss_newton_steps, 1, 8, "1..=8")?;
        check_f64(
            "ridge",
            self.ridge,
            |v| (1.0e-12..=1.0e3).contains(&v),
            "1e-12 ..= 1e3",
        )?;
        check_f64(
            "target_amplitude",
            self.target_amplitude,
            |v| v > 0.0 && v <= 0.9,
            "0 < value <= 0.9",
        )?;
        const IN_RES: [&str; N_INPUTS] = ["input_spread_floor[0]", "input_spread_floor[1]"];
        for (v, f) in self.input_spread_floor.iter().zip(IN_RES) {
            check_f64(f, *v, |v| v > 0.0 && v <= 1.0, "0 < value <= 1")?;
        }
        const OUT_RES: [&str; N_OUTPUTS] = [
            "output_spread_floor[0]",
            "output_spread_floor[1]",
            "output_spread_floor[2]",
            "output_spread_floor[3]",
            "output_spread_floor[4]",
            "output_spread_floor[5]",
        ];
        for (v, f) in self.output_spread_floor.iter().zip(OUT_RES) {
            check_f64(f, *v, |v| v > 0.0 && v <= 1.0, "0 < value <= 1")?;
        }
        let l = &self.limits;
        const IN_MAX: [&str; N_INPUTS] = ["limits.input_abs_max[0]", "limits.input_abs_max[1]"];
        for (v, f) in l.input_abs_max.iter().zip(IN_MAX) {
            check_f64(f, *v, |v| v > 0.0, "finite, > 0")?;
        }
        const OUT_MAX: [&str; N_OUTPUTS] = [
            "limits.output_abs_max[0]",
            "limits.output_abs_max[1]",
            "limits.output_abs_max[2]",
            "limits.output_abs_max[3]",
            "limits.output_abs_max[4]",
            "limits.output_abs_max[5]",
        ];
        for (v, f) in l.output_abs_max.iter().zip(OUT_MAX) {
            check_f64(f, *v, |v| v > 0.0, "finite, > 0")?;
        }
        const STEP: [&str; N_OUTPUTS] = [
            "limits.max_step[0]",
            "limits.max_step[1]",
            "limits.max_step[2]",
            "limits.max_step[3]",
            "limits.max_step[4]",
            "limits.max_step[5]",
        ];
        for (v, f) in l.max_step.iter().zip(STEP) {
            check_f64(f, *v, |v| v > 0.0, "finite, > 0")?;
        }
        check_usize(
            "limits.jump_reset_after",
            l.jump_reset_after as usize,
            1,
            1000,
            "1..=1000",
        )?;
        Ok(())
    }

    /// Memory depth `max(m_u, m_y)`: samples a training row looks back.
    pub fn memory(&self) -> usize {
        self.m_u.max(self.m_y)
    }

    /// Samples held in the training window: `K + max(m_u, m_y)`.
    pub fn window_len(&self) -> usize {
        self.k + self.memory()
    }

    /// Features per training row: `2(m_u+1) + 6 m_y + N_f` (plus an unpenalised bias).
    pub fn n_features(&self) -> usize {
        N_INPUTS * (self.m_u + 1) + N_OUTPUTS * self.m_y + self.n_f
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn default_is_valid_and_has_paper_sizes() {
        let c = PredictorConfig::default();
        c.validate().unwrap();
        assert_eq!((c.k, c.m_u, c.m_y, c.n_f), (15, 5, 5, 5));
        assert_eq!(c.window_len(), 20);
        assert_eq!(c.n_features(), 47);
    }

    #[test]
    fn out_of_range_fields_are_named() {
        let mut c = PredictorConfig {
            k: 40,
            ..Default::default()
        };
        let e = c.validate().unwrap_err();
        assert!(matches!(e, ConfigError::OutOfRange { field: "k", .. }));
        assert!(e.to_string().contains("2..=32"), "{e}");
        c.k = 15;
        c.m_y = 0;
        assert!(matches!(
            c.validate(),
            Err(ConfigError::OutOfRange { field: "m_y", .. })
        ));
        c.m_y = 5;
        c.output_spread_floor[2] = 0.0;
        assert!(matches!(
            c.validate(),
            Err(ConfigError::OutOfRange {
                field: "output_spread_floor[2]",
                ..
            })
        ));
        c.output_spread_floor[2] = 1e-7;
        c.ridge = f64::NAN;
        assert!(matches!(
            c.validate(),
            Err(ConfigError::OutOfRange { field: "ridge", .. })
        ));
    }

    #[test]
    fn deserialises_with_defaults_and_rejects_unknown_fields() {
        let c: PredictorConfig =
            serde_json::from_str(r#"{"k": 20, "method": "gauss_newton"}"#).unwrap();
        assert_eq!(c.k, 20);
        assert_eq!(c.method, TrainingMethod::GaussNewton);
        assert_eq!(c.m_u, 5);
        assert!(serde_json::from_str::<PredictorConfig>(r#"{"kk": 20}"#).is_err());
        assert!(serde_json::from_str::<PredictorConfig>(r#"{"limits": {"bogus": 1}}"#).is_err());
    }
}
