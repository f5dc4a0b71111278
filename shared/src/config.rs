//! The vessel file: particulars, actuator limits, thrust reading and the one-step
//! input sensitivities, as TOML.
//!
//! The `[hydrodynamics]` table is carried through uninterpreted: only the plant reads it
//! (the controller is a black-box learner and never sees the equations of motion); each
//! of its values must still be a finite number in range.
//! Every numeric field is validated; an error names the field and its allowed range.

use serde::{Deserialize, Serialize};
use std::path::Path;

use crate::units::Units;

/// Non-dimensional time step used when none is configured: 0.04·L/U0 (0.834 s for
/// the Mariner), so that the paper's 2°/step rudder limit is 2.4°/s, a realistic
/// steering-gear rate (SOLAS asks for 35° to 30° the other side in 28 s, 2.3°/s).
pub const DEFAULT_DT_ND: f64 = 0.04;

/// Errors from reading or validating configuration.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    /// The file could not be read.
    #[error("cannot read {path}: {source}")]
    Io {
        /// The file.
        path: String,
        /// The OS error.
        source: std::io::Error,
    },
    /// The file is not valid TOML or does not match the schema (unknown key, wrong type).
    #[error("{path}: {message}")]
    Parse {
        /// The file (or `<built-in>`).
        path: String,
        /// The parser's message, which names the key and line.
        message: String,
    },
    /// A value lies outside its allowed range.
    #[error("{field} = {value} is out of range: allowed {allowed}")]
    OutOfRange {
        /// Dotted path of the field, e.g. `limits.max_rudder_deg`.
        field: String,
        /// The offending value.
        value: f64,
        /// The allowed range, human readable.
        allowed: String,
    },
    /// A value is not acceptable for another reason.
    #[error("{field}: {reason}")]
    Invalid {
        /// Dotted path of the field.
        field: String,
        /// Why.
        reason: String,
    },
}

/// Checks `lo < value <= hi` (`lo_open`) or `lo <= value <= hi`, and finiteness.
pub fn check_range(
    field: &str,
    value: f64,
    lo: f64,
    hi: f64,
    lo_open: bool,
) -> Result<(), ConfigError> {
    let ok = value.is_finite() && value <= hi && if lo_open { value > lo } else { value >= lo };
    if ok {
        Ok(())
    } else {
        Err(ConfigError::OutOfRange {
            field: field.to_string(),
            value,
            allowed: format!("{}{lo}, {hi}]", if lo_open { "(" } else { "[" }),
        })
    }
}

/// A one-line parse error: `origin: line L, column C: message`.
pub fn parse_error(text: &str, origin: &str, e: &toml::de::Error) -> ConfigError {
    let message = e.message().trim().replace('\n', "; ");
    let message = match e.span() {
        Some(span) => {
            let before = &text[..span.start.min(text.len())];
            let line = before.matches('\n').count() + 1;
            let line_start = before.rfind('\n').map_or(0, |i| i + 1);
            let col = before.len() - line_start + 1;
            let src = text[line_start..].lines().next().unwrap_or("").trim();
            format!("line {line}, column {col} (`{src}`): {message}")
        }
        None => message,
    };
    ConfigError::Parse {
        path: origin.to_string(),
        message,
    }
}

/// Main particulars.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Particulars {
    /// Name, for reports.
    pub name: String,
    /// Length L (m).
    pub length_m: f64,
    /// Service speed U0 (m/s), the speed the prime system is built on.
    pub speed_mps: f64,
}

/// Physical actuator limits of the vessel (the controller may use tighter ones).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Limits {
    /// Maximum rudder angle either side (deg).
    pub max_rudder_deg: f64,
    /// Maximum rudder rate of the steering gear (deg/s).
    pub max_rudder_rate_deg_s: f64,
    /// Maximum thrust increase |X°| (non-dimensional).
    pub max_thrust: f64,
}

/// How the thrust increase X° enters the surge equation.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ThrustModel {
    /// X° is a thrust increase divided by the ship's mass, in units of U0²/L:
    /// u̇ gains X°·U0²/L. The default: it makes the paper's limits (0.05,
    /// 0.005/step) physically plausible.
    Acceleration,
    /// X° is a prime-system force added to X (25× the surge damping at 0.05).
    PrimeForce,
}

/// One-step linear effect of the inputs (paper eq. 20), ship frame, SI:
/// increase of (x_body m, y_body m, ψ rad, u m/s, v m/s, r rad/s) over one step
/// of `dt_nd` per unit change of the input, starting from steady sailing at U0.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Sensitivity {
    /// Step (non-dimensional time) the sensitivities were measured over.
    pub dt_nd: f64,
    /// Per radian of rudder (positive = starboard).
    pub rudder: [f64; 6],
    /// Per unit of X°.
    pub thrust: [f64; 6],
}

/// Refuses a sensitivity matrix the controller cannot decompose: an all-zero column
/// (that input would have no effect) or two parallel columns (the 6×2 matrix is
/// singular: the effects of rudder and thrust cannot be told apart). Parallel columns
/// stay parallel under any scaling of the rows, so the test does not depend on the
/// rows' units; "parallel" is |cos θ| > 1 − 1e-9.
fn check_sensitivity_rank(s: &Sensitivity) -> Result<(), ConfigError> {
    let norm = |v: &[f64; 6]| v.iter().map(|x| x * x).sum::<f64>().sqrt();
    let (nr, nt) = (norm(&s.rudder), norm(&s.thrust));
    for (name, n) in [("sensitivity.rudder", nr), ("sensitivity.thrust", nt)] {
        // Squares of values below ~1e-154 underflow to 0: such a column is zero too.
        if n == 0.0 || !n.is_normal() {
            return Err(ConfigError::Invalid {
                field: name.into(),
                reason: "is all zero: that input would have no effect (measure it with \
                         `plant identify`)"
                    .into(),
            });
        }
    }
    let dot: f64 = s.rudder.iter().zip(&s.thrust).map(|(a, b)| a * b).sum();
    let cos = dot / (nr * nt);
    if !cos.is_finite() || cos.abs() > 1.0 - 1e-9 {
        return Err(ConfigError::Invalid {
            field: "sensitivity".into(),
            reason: "the rudder and thrust columns are parallel, so the matrix is singular \
                     (the effects of the two inputs cannot be told apart): measure it with \
                     `plant identify`"
                .into(),
        });
    }
    Ok(())
}

/// A vessel file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct VesselConfig {
    /// Main particulars.
    pub vessel: Particulars,
    /// Actuator limits.
    pub limits: Limits,
    /// Thrust reading.
    #[serde(default = "default_thrust_model")]
    pub thrust_model: ThrustModel,
    /// Input sensitivities for the output decomposition, if measured.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sensitivity: Option<Sensitivity>,
    /// Hydrodynamic coefficients, read by the plant only. Empty = built-in Mariner.
    #[serde(default, skip_serializing_if = "toml::Table::is_empty")]
    pub hydrodynamics: toml::Table,
}

fn default_thrust_model() -> ThrustModel {
    ThrustModel::Acceleration
}

impl VesselConfig {
    /// The built-in Mariner-class vessel (Chislett & Strøm-Tejsen 1965).
    pub fn mariner() -> Self {
        Self {
            vessel: Particulars {
                name: "Mariner".to_string(),
                length_m: 160.93,
                speed_mps: 7.7175,
            },
            limits: Limits {
                max_rudder_deg: 40.0,
                max_rudder_rate_deg_s: 5.0,
                max_thrust: 0.05,
            },
            thrust_model: ThrustModel::Acceleration,
            // Measured by `plant identify` on the built-in Mariner (a plant test checks
            // these against a fresh measurement).
            sensitivity: Some(Sensitivity {
                dt_nd: DEFAULT_DT_ND,
                rudder: [
                    0.000_181_638_771_333_569_7,
                    -0.006_792_260_569_227_985_5,
                    0.000_426_452_193_515_136_6,
                    0.000_656_701_355_431_775_4,
                    -0.027_108_912_383_190_752,
                    0.001_525_126_303_966_202_6,
                ],
                thrust: [
                    0.042_820_757_693_906_586,
                    0.000_000_795_329_022_258_706_2,
                    0.000_000_020_908_388_966_059_49,
                    0.153_899_851_238_555_26,
                    0.000_003_666_446_521_388_7,
                    0.000_000_099_659_828_076_986_1,
                ],
            }),
            hydrodynamics: toml::Table::new(),
        }
    }

    /// The vessel's prime-system scales.
    pub fn units(&self) -> Units {
        Units::new(self.vessel.length_m, self.vessel.speed_mps)
    }

    /// Parses and validates a vessel file's text; `origin` names it in errors.
    pub fn from_toml_str(text: &str, origin: &str) -> Result<Self, ConfigError> {
        let cfg: Self = toml::from_str(text).map_err(|e| parse_error(text, origin, &e))?;
        cfg.validate()?;
        Ok(cfg)
    }

    /// Reads and validates a vessel file.
    pub fn load(path: &Path) -> Result<Self, ConfigError> {
        let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Io {
            path: path.display().to_string(),
            source,
        })?;
        Self::from_toml_str(&text, &path.display().to_string())
    }

    /// Checks every numeric field against its allowed range.
    pub fn validate(&self) -> Result<(), ConfigError> {
        if self.vessel.name.trim().is_empty() {
            return Err(ConfigError::Invalid {
                field: "vessel.name".into(),
                reason: "must not be empty".into(),
            });
        }
        check_range("vessel.length_m", self.vessel.length_m, 1.0, 500.0, false)?;
        check_range("vessel.speed_mps", self.vessel.speed_mps, 0.0, 30.0, true)?;
        check_range(
            "limits.max_rudder_deg",
            self.limits.max_rudder_deg,
            0.0,
            45.0,
            true,
        )?;
        check_range(
            "limits.max_rudder_rate_deg_s",
            self.limits.max_rudder_rate_deg_s,
            0.0,
            20.0,
            true,
        )?;
        check_range("limits.max_thrust", self.limits.max_thrust, 0.0, 1.0, true)?;
        if let Some(s) = &self.sensitivity {
            check_range("sensitivity.dt_nd", s.dt_nd, 0.0, 1.0, true)?;
            for (name, row) in [
                ("sensitivity.rudder", &s.rudder),
                ("sensitivity.thrust", &s.thrust),
            ] {
                if let Some(i) = row.iter().position(|x| !x.is_finite()) {
                    return Err(ConfigError::Invalid {
                        field: format!("{name}[{i}]"),
                        reason: "must be a finite number".into(),
                    });
                }
            }
            check_sensitivity_rank(s)?;
        }
        // The coefficients are the plant's to interpret, but each must be a number in
        // a sane range (prime units ×1e-5: the Mariner's largest is 15 356).
        for (key, v) in &self.hydrodynamics {
            let field = format!("hydrodynamics.{key}");
            let x = match v {
                toml::Value::Float(f) => *f,
                toml::Value::Integer(i) => *i as f64,
                _ => {
                    return Err(ConfigError::Invalid {
                        field,
                        reason: "must be a number".into(),
                    })
                }
            };
            check_range(&field, x, -1e6, 1e6, false)?;
        }
        Ok(())
    }

    /// Serialises to TOML (for `plant identify` and run-log headers).
    pub fn to_toml_string(&self) -> String {
        toml::to_string(self).unwrap_or_default()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn builtin_mariner_is_valid_and_round_trips() {
        let m = VesselConfig::mariner();
        m.validate().unwrap();
        let back = VesselConfig::from_toml_str(&m.to_toml_string(), "test").unwrap();
        assert_eq!(back, m);
    }

    #[test]
    fn out_of_range_names_field_and_range() {
        let mut m = VesselConfig::mariner();
        m.limits.max_rudder_deg = 90.0;
        let e = m.validate().unwrap_err().to_string();
        assert_eq!(
            e,
            "limits.max_rudder_deg = 90 is out of range: allowed (0, 45]"
        );
        let mut m = VesselConfig::mariner();
        m.vessel.speed_mps = f64::NAN;
        assert!(m
            .validate()
            .unwrap_err()
            .to_string()
            .contains("vessel.speed_mps"));
    }

    #[test]
    fn unknown_keys_and_wrong_types_are_named() {
        let text = VesselConfig::mariner()
            .to_toml_string()
            .replace("max_thrust", "max_thrusst");
        let e = VesselConfig::from_toml_str(&text, "v.toml")
            .unwrap_err()
            .to_string();
        assert!(e.contains("max_thrusst"), "{e}");
        let text = VesselConfig::mariner()
            .to_toml_string()
            .replace("length_m = 160.93", "length_m = \"long\"");
        let e = VesselConfig::from_toml_str(&text, "v.toml")
            .unwrap_err()
            .to_string();
        assert!(e.starts_with("v.toml:") && e.contains("length_m"), "{e}");
    }

    #[test]
    fn thrust_model_defaults_to_acceleration_reading() {
        let text = VesselConfig::mariner()
            .to_toml_string()
            .replace("thrust_model = \"acceleration\"\n", "");
        let cfg = VesselConfig::from_toml_str(&text, "t").unwrap();
        assert_eq!(cfg.thrust_model, ThrustModel::Acceleration);
    }

    /// Catches a sensitivity matrix the controller cannot use being accepted: an
    /// all-zero matrix or column, and parallel (singular) columns, each refused naming
    /// the field; the Mariner's nearly orthogonal columns stay accepted.
    #[test]
    fn a_zero_or_singular_sensitivity_matrix_is_refused_by_name() {
        let base = VesselConfig::mariner();
        let with = |f: &dyn Fn(&mut Sensitivity)| {
            let mut m = base.clone();
            if let Some(s) = m.sensitivity.as_mut() {
                f(s);
            }
            m.validate().map_err(|e| e.to_string())
        };
        let zero = with(&|s| {
            s.rudder = [0.0; 6];
            s.thrust = [0.0; 6];
        });
        assert!(
            zero.as_ref()
                .is_err_and(|e| e.starts_with("sensitivity.rudder: is all zero")),
            "{zero:?}"
        );
        let thrust = with(&|s| s.thrust = [0.0; 6]);
        assert!(
            thrust
                .as_ref()
                .is_err_and(|e| e.starts_with("sensitivity.thrust:")),
            "{thrust:?}"
        );
        let parallel = with(&|s| s.thrust = s.rudder.map(|x| -3.0 * x));
        assert!(
            parallel.as_ref().is_err_and(
                |e| e.starts_with("sensitivity: the rudder and thrust columns are parallel")
            ),
            "{parallel:?}"
        );
        assert!(with(&|_| {}).is_ok());
    }

    #[test]
    fn missing_file_is_an_io_error_naming_the_path() {
        let e = VesselConfig::load(Path::new("/nonexistent/v.toml")).unwrap_err();
        assert!(e.to_string().contains("/nonexistent/v.toml"));
    }
}
