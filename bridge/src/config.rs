//! The bridge's limits: staleness and frozen-value limits per quantity, the datum-distance
//! flag, and the map from a thrust order (X°) to a TRC demand. Validated with errors that
//! name the field and its range; deserialisable so that a `[bridge]` table of a vessel or
//! scenario file can carry it.

use serde::{Deserialize, Serialize};

/// A configuration value out of range.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ConfigError {
    /// `field` = `value` outside `[min, max]`.
    #[error("{field}: {value} is outside [{min}, {max}]")]
    OutOfRange {
        /// Dotted field name, e.g. `bridge.heading.stale_s`.
        field: String,
        /// The value given.
        value: f64,
        /// Lowest allowed.
        min: f64,
        /// Highest allowed.
        max: f64,
    },
}

fn check(field: &str, value: f64, min: f64, max: f64) -> Result<(), ConfigError> {
    if value.is_finite() && (min..=max).contains(&value) {
        Ok(())
    } else {
        Err(ConfigError::OutOfRange {
            field: field.to_string(),
            value,
            min,
            max,
        })
    }
}

/// Age limits of one quantity.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Limits {
    /// A value older than this (s) is stale.
    pub stale_s: f64,
    /// A value that has not changed for this long (s) while still being received is
    /// frozen (a stuck sensor); `None` disables the check.
    pub frozen_s: Option<f64>,
}

impl Limits {
    fn validate(&self, name: &str) -> Result<(), ConfigError> {
        check(
            &format!("bridge.{name}.stale_s"),
            self.stale_s,
            0.01,
            3600.0,
        )?;
        if let Some(f) = self.frozen_s {
            check(&format!("bridge.{name}.frozen_s"), f, 0.1, 86_400.0)?;
        }
        Ok(())
    }
}

/// Position limits: the age limits, and the rejection limit between redundant receivers.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PositionLimits {
    /// A fix older than this (s) is stale.
    pub stale_s: f64,
    /// A fix unchanged for this long (s) is frozen; `None` disables the check.
    pub frozen_s: Option<f64>,
    /// A receiver farther than this (m) from the others is rejected ([`crate::select`]).
    #[serde(default = "default_reject_m")]
    pub reject_m: f64,
}

/// Heading limits: the age limits, and the disagreement limit between redundant gyros.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct HeadingLimits {
    /// A heading older than this (s) is stale.
    pub stale_s: f64,
    /// A heading unchanged for this long (s) is frozen; `None` disables the check.
    pub frozen_s: Option<f64>,
    /// Two gyros farther apart than this (deg) disagree; with three or more, one this
    /// far from the median is rejected ([`crate::select`]).
    #[serde(default = "default_disagree_deg")]
    pub disagree_deg: f64,
}

fn default_reject_m() -> f64 {
    5.0
}

fn default_disagree_deg() -> f64 {
    3.0
}

impl PositionLimits {
    /// The age limits alone.
    pub fn limits(&self) -> Limits {
        Limits {
            stale_s: self.stale_s,
            frozen_s: self.frozen_s,
        }
    }

    fn validate(&self) -> Result<(), ConfigError> {
        self.limits().validate("position")?;
        check("bridge.position.reject_m", self.reject_m, 0.1, 10_000.0)
    }
}

impl HeadingLimits {
    /// The age limits alone.
    pub fn limits(&self) -> Limits {
        Limits {
            stale_s: self.stale_s,
            frozen_s: self.frozen_s,
        }
    }

    fn validate(&self) -> Result<(), ConfigError> {
        self.limits().validate("heading")?;
        check("bridge.heading.disagree_deg", self.disagree_deg, 0.1, 90.0)
    }
}

/// Map from the controller's thrust order (non-dimensional X°) to one TRC RPM demand in
/// per cent: `demand = clamp(offset_percent + percent_per_unit · X°, ±max_percent)`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ThrustMap {
    /// TRC thruster number (0–9).
    pub thruster: u8,
    /// Demand (%) at X° = 0.
    pub offset_percent: f64,
    /// Demand change (%) per unit of X°.
    pub percent_per_unit: f64,
    /// Demand limit (%).
    pub max_percent: f64,
}

impl Default for ThrustMap {
    fn default() -> Self {
        Self {
            thruster: 1,
            offset_percent: 0.0,
            percent_per_unit: 100.0,
            max_percent: 100.0,
        }
    }
}

impl ThrustMap {
    /// Checks every field's range.
    pub fn validate(&self) -> Result<(), ConfigError> {
        check("bridge.thrust.thruster", f64::from(self.thruster), 0.0, 9.0)?;
        check(
            "bridge.thrust.offset_percent",
            self.offset_percent,
            -100.0,
            100.0,
        )?;
        check(
            "bridge.thrust.percent_per_unit",
            self.percent_per_unit,
            -10_000.0,
            10_000.0,
        )?;
        check("bridge.thrust.max_percent", self.max_percent, 0.0, 100.0)
    }

    /// The map that sends ±`max_thrust` (the vessel file's `limits.max_thrust`) to ±100 %
    /// on thruster 1: the finest resolution TRC's one decimal gives (0.1 % of full
    /// scale), used by `sensor-bridge run --vessel` and the simulated NMEA vessel alike.
    pub fn full_scale(max_thrust: f64) -> Self {
        Self {
            thruster: 1,
            offset_percent: 0.0,
            percent_per_unit: if max_thrust.is_finite() && max_thrust > 0.0 {
                100.0 / max_thrust
            } else {
                100.0
            },
            max_percent: 100.0,
        }
    }

    /// The thrust order (X°) of a demand (%): the inverse of [`Self::demand_percent`]
    /// inside the limits.
    pub fn thrust_of(&self, percent: f64) -> f64 {
        if self.percent_per_unit == 0.0 {
            return 0.0;
        }
        (percent.clamp(-self.max_percent, self.max_percent) - self.offset_percent)
            / self.percent_per_unit
    }

    /// The demand (%) for a thrust order.
    pub fn demand_percent(&self, thrust_x0: f64) -> f64 {
        (self.offset_percent + self.percent_per_unit * thrust_x0)
            .clamp(-self.max_percent, self.max_percent)
    }
}

/// Everything the state assembly needs to judge its inputs.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct BridgeConfig {
    /// Position (GGA/RMC/GNS/GLL), and the rejection limit between receivers.
    pub position: PositionLimits,
    /// Heading (THS/HDT/HDG), and the disagreement limit between gyros.
    pub heading: HeadingLimits,
    /// Rate of turn (ROT).
    pub rate_of_turn: Limits,
    /// Speeds (VBW/VHW/RMC/VTG).
    pub speed: Limits,
    /// Rudder feedback (RSA).
    pub rudder: Limits,
    /// Positions farther than this (m) from the datum are flagged degraded: the flat-earth
    /// frame's east scale is off by ≈ d/R·tan φ there.
    pub datum_far_m: f64,
    /// The thrust → TRC demand map.
    pub thrust: ThrustMap,
    /// How long (s of the bridge's clock) the controller's orders are passed on while
    /// no usable (`VALID`) state comes; then the safe orders (see [`crate::hold`]).
    pub hold_limit_s: f64,
}

impl Default for BridgeConfig {
    /// Defaults for GNSS at 1 Hz and heading/rate sensors at ≥ 5 Hz: a position may miss
    /// two fixes, a heading four samples. Frozen checks on position and heading only: a
    /// held ship's rate of turn and speeds can legitimately read 0.0 for minutes.
    fn default() -> Self {
        Self {
            position: PositionLimits {
                stale_s: 3.0,
                frozen_s: Some(60.0),
                reject_m: default_reject_m(),
            },
            heading: HeadingLimits {
                stale_s: 1.0,
                frozen_s: Some(60.0),
                disagree_deg: default_disagree_deg(),
            },
            rate_of_turn: Limits {
                stale_s: 1.0,
                frozen_s: None,
            },
            speed: Limits {
                stale_s: 3.0,
                frozen_s: None,
            },
            rudder: Limits {
                stale_s: 1.0,
                frozen_s: None,
            },
            datum_far_m: 10_000.0,
            thrust: ThrustMap::default(),
            hold_limit_s: 2.0,
        }
    }
}

impl BridgeConfig {
    /// Checks every field's range.
    pub fn validate(&self) -> Result<(), ConfigError> {
        self.position.validate()?;
        self.heading.validate()?;
        self.rate_of_turn.validate("rate_of_turn")?;
        self.speed.validate("speed")?;
        self.rudder.validate("rudder")?;
        check("bridge.datum_far_m", self.datum_far_m, 100.0, 1_000_000.0)?;
        check("bridge.hold_limit_s", self.hold_limit_s, 0.1, 600.0)?;
        self.thrust.validate()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Catches defaults that fail their own validation, and a validator that lets a bad
    /// value through or names the wrong field.
    #[test]
    fn defaults_validate_and_errors_name_the_field() {
        BridgeConfig::default().validate().unwrap();
        let mut c = BridgeConfig::default();
        c.heading.stale_s = 0.0;
        assert_eq!(
            c.validate().unwrap_err().to_string(),
            "bridge.heading.stale_s: 0 is outside [0.01, 3600]"
        );
        let mut c = BridgeConfig::default();
        c.position.frozen_s = Some(f64::NAN);
        assert!(c
            .validate()
            .unwrap_err()
            .to_string()
            .starts_with("bridge.position.frozen_s"));
        let mut c = BridgeConfig::default();
        c.thrust.thruster = 12;
        assert!(c.validate().is_err());
    }

    /// Catches a negative, zero, non-finite or absurd rejection or disagreement limit
    /// accepted, or refused without the field's name and range.
    #[test]
    fn redundancy_limits_are_validated_with_field_and_range() {
        for bad in [-1.0, 0.0, f64::NAN, 1e6] {
            let mut c = BridgeConfig::default();
            c.position.reject_m = bad;
            let e = c.validate().unwrap_err().to_string();
            assert!(
                e.starts_with("bridge.position.reject_m: ") && e.ends_with("outside [0.1, 10000]"),
                "{e}"
            );
        }
        for bad in [-3.0, 0.0, f64::INFINITY, 180.0] {
            let mut c = BridgeConfig::default();
            c.heading.disagree_deg = bad;
            let e = c.validate().unwrap_err().to_string();
            assert!(
                e.starts_with("bridge.heading.disagree_deg: ") && e.ends_with("outside [0.1, 90]"),
                "{e}"
            );
        }
        let c: BridgeConfig =
            serde_json::from_str(r#"{"position": {"stale_s": 2.0, "reject_m": 12.5}}"#).unwrap();
        assert_eq!((c.position.reject_m, c.heading.disagree_deg), (12.5, 3.0));
        c.validate().unwrap();
        let c: BridgeConfig =
            serde_json::from_str(r#"{"position": {"stale_s": 2.0, "reject_m": -5}}"#).unwrap();
        assert!(c.validate().is_err());
    }

    /// Catches an unclamped or sign-flipped thrust map.
    #[test]
    fn thrust_map_scales_and_clamps() {
        let m = ThrustMap {
            thruster: 1,
            offset_percent: 10.0,
            percent_per_unit: 50.0,
            max_percent: 80.0,
        };
        assert_eq!(m.demand_percent(0.5), 35.0);
        assert_eq!(m.demand_percent(5.0), 80.0);
        assert_eq!(m.demand_percent(-5.0), -80.0);
        assert_eq!(m.thrust_of(35.0), 0.5);
        let f = ThrustMap::full_scale(0.05);
        f.validate().unwrap();
        assert_eq!(f.demand_percent(-0.05), -100.0);
        assert!((f.thrust_of(f.demand_percent(0.0123)) - 0.0123).abs() < 1e-12);
    }

    /// Catches a partial table that cannot be read (missing sections must take their
    /// defaults, a missing `frozen_s` means off) or unknown keys silently ignored.
    #[test]
    fn deserialises_a_partial_table_and_rejects_unknown_keys() {
        let c: BridgeConfig = serde_json::from_str(r#"{"heading": {"stale_s": 0.5}}"#).unwrap();
        assert_eq!(c.heading.stale_s, 0.5);
        assert_eq!(c.heading.frozen_s, None);
        assert_eq!(c.heading.disagree_deg, 3.0);
        assert_eq!(c.position, BridgeConfig::default().position);
        assert!(serde_json::from_str::<BridgeConfig>(r#"{"headng": {"stale_s": 0.5}}"#).is_err());
    }
}
