//! Station-keeping scenarios: start, target, current, disturbances, duration.
//!
//! A scenario is a TOML file or one of the built-ins ([`Scenario::builtin`]). Lengths
//! are in ship lengths, speeds as fractions of U0, times non-dimensional (L/U0), angles
//! in degrees unless the key says `_rad`. Unknown keys and out-of-range values are
//! rejected with the key's name and the allowed range.

use serde::{Deserialize, Serialize};
use std::path::Path;

use crate::config::{check_range, parse_error, ConfigError, DEFAULT_DT_ND};

/// One disturbance harmonic (paper eq. 23 generalised): amplitude · sin(ω·t' + φ) on each
/// axis, prime-system force/moment scaled on U0², t' non-dimensional time.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Harmonic {
    /// Surge force amplitude (prime).
    pub fx: f64,
    /// Sway force amplitude (prime).
    pub fy: f64,
    /// Yaw moment amplitude (prime).
    pub mz: f64,
    /// Angular frequency (rad per non-dimensional time unit).
    pub omega: f64,
    /// Phase (rad).
    #[serde(default)]
    pub phase_rad: f64,
}

/// The paper's eq. (23): ω1 = 1, ω2 = 2, the second term phased by π/6.
pub fn paper_eq23() -> Vec<Harmonic> {
    vec![
        Harmonic {
            fx: 0.0001,
            fy: 0.0002,
            mz: 0.00005,
            omega: 1.0,
            phase_rad: 0.0,
        },
        Harmonic {
            fx: 0.0002,
            fy: 0.0004,
            mz: 0.0001,
            omega: 2.0,
            phase_rad: std::f64::consts::FRAC_PI_6,
        },
    ]
}

/// `[scenario]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Header {
    /// Name, for reports.
    pub name: String,
    /// Run length (non-dimensional time).
    pub duration: f64,
    /// Control step (non-dimensional time).
    #[serde(default = "default_dt")]
    pub dt: f64,
}

fn default_dt() -> f64 {
    DEFAULT_DT_ND
}

/// `[initial]`: the ship's state at t = 0.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Initial {
    /// Ground x (L).
    pub x: f64,
    /// Ground y (L).
    pub y: f64,
    /// Heading (deg).
    #[serde(default)]
    pub psi_deg: f64,
    /// Surge speed through the water (fraction of U0; 1 = service speed).
    #[serde(default = "one")]
    pub u: f64,
    /// Sway speed (fraction of U0).
    #[serde(default)]
    pub v: f64,
    /// Yaw rate, non-dimensional r·L/U0.
    #[serde(default)]
    pub r: f64,
}

fn one() -> f64 {
    1.0
}

/// `[target]`: where to keep station.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Target {
    /// Ground x (L).
    pub x: f64,
    /// Ground y (L).
    pub y: f64,
    /// Heading (deg).
    #[serde(default)]
    pub psi_deg: f64,
}

/// `[current]`: a uniform current.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Current {
    /// Speed (fraction of U0).
    pub speed: f64,
    /// Direction the water flows toward (deg, 0 = +x, 90 = +y).
    pub direction_deg: f64,
}

/// `[[current_change]]`: from non-dimensional time `t` on, the current becomes this.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CurrentChange {
    /// When (non-dimensional time).
    pub t: f64,
    /// New speed (fraction of U0).
    pub speed: f64,
    /// New direction (deg).
    pub direction_deg: f64,
}

/// A scenario file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scenario {
    /// Name, duration, step.
    pub scenario: Header,
    /// Start state.
    pub initial: Initial,
    /// Station to keep.
    pub target: Target,
    /// Current at t = 0.
    pub current: Current,
    /// Later changes of the current, in time order.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub current_change: Vec<CurrentChange>,
    /// Disturbance harmonics.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub disturbance: Vec<Harmonic>,
}

/// Names of the built-in scenarios.
pub const BUILTIN: [&str; 2] = ["dp-calm", "dp-disturbed"];

impl Scenario {
    /// A built-in scenario by name: `dp-calm` (paper case 1: start (0, 4), target (5, 0),
    /// heading 0, current U0 toward −x) or `dp-disturbed` (case 2: the same with eq. 23).
    pub fn builtin(name: &str) -> Option<Self> {
        let calm = Scenario {
            scenario: Header {
                name: "dp-calm".into(),
                duration: 60.0,
                dt: DEFAULT_DT_ND,
            },
            initial: Initial {
                x: 0.0,
                y: 4.0,
                psi_deg: 0.0,
                u: 1.0,
                v: 0.0,
                r: 0.0,
            },
            target: Target {
                x: 5.0,
                y: 0.0,
                psi_deg: 0.0,
            },
            current: Current {
                speed: 1.0,
                direction_deg: 180.0,
            },
            current_change: Vec::new(),
            disturbance: Vec::new(),
        };
        match name {
            "dp-calm" => Some(calm),
            "dp-disturbed" => Some(Scenario {
                scenario: Header {
                    name: "dp-disturbed".into(),
                    ..calm.scenario
                },
                disturbance: paper_eq23(),
                ..calm
            }),
            _ => None,
        }
    }

    /// A built-in name or a file path.
    pub fn resolve(name_or_path: &str) -> Result<Self, ConfigError> {
        if let Some(s) = Self::builtin(name_or_path) {
            return Ok(s);
        }
        let p = Path::new(name_or_path);
        if p.exists() || name_or_path.ends_with(".toml") {
            return Self::load(p);
        }
        Err(ConfigError::Invalid {
            field: "--scenario".into(),
            reason: format!(
                "unknown scenario {name_or_path:?}: use one of {} or a .toml file",
                BUILTIN.join(", ")
            ),
        })
    }

    /// Reads and validates a scenario file.
    pub fn load(path: &Path) -> Result<Self, ConfigError> {
        let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Io {
            path: path.display().to_string(),
            source,
        })?;
        Self::from_toml_str(&text, &path.display().to_string())
    }

    /// Parses and validates scenario text; `origin` names it in errors.
    pub fn from_toml_str(text: &str, origin: &str) -> Result<Self, ConfigError> {
        let s: Self = toml::from_str(text).map_err(|e| parse_error(text, origin, &e))?;
        s.validate()?;
        Ok(s)
    }

    /// Serialises to TOML.
    pub fn to_toml_string(&self) -> String {
        toml::to_string(self).unwrap_or_default()
    }

    /// Number of control steps in the run.
    pub fn steps(&self) -> u64 {
        (self.scenario.duration / self.scenario.dt).round() as u64
    }

    /// Checks every field against its allowed range.
    pub fn validate(&self) -> Result<(), ConfigError> {
        let h = &self.scenario;
        if h.name.trim().is_empty() {
            return Err(ConfigError::Invalid {
                field: "scenario.name".into(),
                reason: "must not be empty".into(),
            });
        }
        check_range("scenario.duration", h.duration, 0.0, 100_000.0, true)?;
        check_range("scenario.dt", h.dt, 0.0, 1.0, true)?;
        let i = &self.initial;
        for (f, v) in [("initial.x", i.x), ("initial.y", i.y)] {
            check_range(f, v, -1000.0, 1000.0, false)?;
        }
        check_range("initial.psi_deg", i.psi_deg, -360.0, 360.0, false)?;
        check_range("initial.u", i.u, -0.5, 2.0, false)?;
        check_range("initial.v", i.v, -1.0, 1.0, false)?;
        check_range("initial.r", i.r, -2.0, 2.0, false)?;
        let t = &self.target;
        for (f, v) in [("target.x", t.x), ("target.y", t.y)] {
            check_range(f, v, -1000.0, 1000.0, false)?;
        }
        check_range("target.psi_deg", t.psi_deg, -360.0, 360.0, false)?;
        check_range("current.speed", self.current.speed, 0.0, 2.0, false)?;
        check_range(
            "current.direction_deg",
            self.current.direction_deg,
            -360.0,
            360.0,
            false,
        )?;
        let mut last_t = 0.0;
        for (k, c) in self.current_change.iter().enumerate() {
            check_range(
                &format!("current_change[{k}].t"),
                c.t,
                last_t,
                h.duration,
                false,
            )?;
            check_range(
                &format!("current_change[{k}].speed"),
                c.speed,
                0.0,
                2.0,
                false,
            )?;
            check_range(
                &format!("current_change[{k}].direction_deg"),
                c.direction_deg,
                -360.0,
                360.0,
                false,
            )?;
            last_t = c.t;
        }
        for (k, d) in self.disturbance.iter().enumerate() {
            for (name, v) in [("fx", d.fx), ("fy", d.fy), ("mz", d.mz)] {
                check_range(&format!("disturbance[{k}].{name}"), v, -0.01, 0.01, false)?;
            }
            check_range(
                &format!("disturbance[{k}].omega"),
                d.omega,
                0.0,
                100.0,
                false,
            )?;
            check_range(
                &format!("disturbance[{k}].phase_rad"),
                d.phase_rad,
                -10.0,
                10.0,
                false,
            )?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn builtins_are_valid_and_round_trip_through_toml() {
        for name in BUILTIN {
            let s = Scenario::builtin(name).unwrap();
            s.validate().unwrap();
            assert_eq!(s.scenario.name, name);
            let back = Scenario::from_toml_str(&s.to_toml_string(), name).unwrap();
            assert_eq!(back, s);
        }
        let d = Scenario::builtin("dp-disturbed").unwrap();
        assert_eq!(d.disturbance, paper_eq23());
        assert_eq!(d.steps(), 1500);
    }

    #[test]
    fn unknown_scenario_names_the_choices() {
        let e = Scenario::resolve("dp-stormy").unwrap_err().to_string();
        assert!(e.contains("dp-calm") && e.contains("dp-stormy"), "{e}");
    }

    #[test]
    fn unknown_keys_and_bad_values_are_named() {
        let text = Scenario::builtin("dp-calm").unwrap().to_toml_string();
        let e = Scenario::from_toml_str(&text.replace("psi_deg = 0.0\n", "psi_dg = 0.0\n"), "s")
            .unwrap_err()
            .to_string();
        assert!(e.contains("psi_dg"), "{e}");
        let e = Scenario::from_toml_str(&text.replace("speed = 1.0", "speed = 7.0"), "s")
            .unwrap_err()
            .to_string();
        assert_eq!(e, "current.speed = 7 is out of range: allowed [0, 2]");
        let e = Scenario::from_toml_str(&text.replace("dt = 0.04", "dt = 0.0"), "s")
            .unwrap_err()
            .to_string();
        assert!(e.starts_with("scenario.dt = 0"), "{e}");
    }

    #[test]
    fn current_changes_must_be_in_time_order_within_the_run() {
        let mut s = Scenario::builtin("dp-calm").unwrap();
        s.current_change = vec![
            CurrentChange {
                t: 30.0,
                speed: 0.8,
                direction_deg: 170.0,
            },
            CurrentChange {
                t: 20.0,
                speed: 0.8,
                direction_deg: 170.0,
            },
        ];
        let e = s.validate().unwrap_err().to_string();
        assert!(e.starts_with("current_change[1].t"), "{e}");
    }
}
