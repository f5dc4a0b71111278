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
    /// Heading (deg); not allowed with `psi = "weathervane"`.
    #[serde(default)]
    pub psi_deg: f64,
    /// `psi = "weathervane"`: the controller chooses the heading into the current it
    /// estimates (for a ship with rudder and propeller only, the one heading at which it
    /// can hold still in a current). Absent: the fixed heading `psi_deg`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub psi: Option<TargetHeading>,
}

/// A heading the controller chooses itself (`[target] psi = "…"`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum TargetHeading {
    /// Into the current.
    Weathervane,
}

impl Target {
    /// Whether the heading is the weathervane heading.
    pub fn is_weathervane(&self) -> bool {
        self.psi == Some(TargetHeading::Weathervane)
    }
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

/// `[sensors.gnss]`: a satellite position fix (both ground axes).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GnssSensor {
    /// Standard deviation of the white position noise on each axis (m).
    pub sigma_m: f64,
    /// Fixes per second of simulated time.
    pub rate_hz: f64,
    /// Delay from the fix's time of validity to its delivery (s); less than one period.
    #[serde(default)]
    pub latency_s: f64,
    /// Probability that a fix is lost.
    #[serde(default)]
    pub dropout: f64,
    /// Standard deviation (m, each axis, stationary) of the slowly wandering error of a
    /// real receiver (multipath, atmosphere): a first-order Gauss–Markov process added to
    /// the white noise. 0: none.
    #[serde(default)]
    pub wander_sigma_m: f64,
    /// Correlation time of the wandering error (s); required (> 0) with `wander_sigma_m`.
    #[serde(default)]
    pub wander_tau_s: f64,
    /// Start of a scheduled outage (s of simulated time): every fix valid in
    /// `[outage_start_s, outage_start_s + outage_s)` is lost (a receiver lost behind a
    /// crane, a jammed or failed reference).
    #[serde(default)]
    pub outage_start_s: f64,
    /// Length of the scheduled outage (s); 0: none.
    #[serde(default)]
    pub outage_s: f64,
}

/// `[sensors.heading]`: a gyro compass.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct HeadingSensor {
    /// Standard deviation of the white heading noise (deg).
    pub sigma_deg: f64,
    /// Readings per second of simulated time.
    pub rate_hz: f64,
    /// Delivery delay (s); less than one period.
    #[serde(default)]
    pub latency_s: f64,
    /// Constant error added to every reading (deg): a gyro's residual bias.
    #[serde(default)]
    pub bias_deg: f64,
}

/// `[sensors.rot]`: a rate-of-turn indicator.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RotSensor {
    /// Standard deviation of the white rate noise (deg/s).
    pub sigma_deg_s: f64,
    /// Readings per second of simulated time.
    pub rate_hz: f64,
    /// Constant error added to every reading (deg/s).
    #[serde(default)]
    pub bias_deg_s: f64,
}

/// `[sensors.log]`: a two-axis speed log through the water.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LogSensor {
    /// Standard deviation of the white noise on the longitudinal and transverse speed (m/s).
    pub sigma_mps: f64,
    /// Readings per second of simulated time.
    pub rate_hz: f64,
    /// Constant error added to every longitudinal reading (m/s): a log's calibration bias.
    #[serde(default)]
    pub bias_mps: f64,
    /// Constant error added to every transverse reading (m/s).
    #[serde(default)]
    pub bias_transverse_mps: f64,
}

/// `[sensors.waves]`: the first-order wave-frequency motion a real ship shows on top of
/// its slow drift, added to the measured position and heading (what a DP observer's
/// wave filter exists to remove). A seeded sum of `components` sinusoids with periods
/// spread evenly over `[period_min_s, period_max_s]` and random phases; each axis of
/// the position gets its own phases. The amplitudes are the motion's standard
/// deviation (each position axis, and heading). The ship's true (low-frequency) state,
/// which the figures judge, does not include it.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WaveMotion {
    /// Standard deviation of the wave-frequency motion on each position axis (m).
    pub position_sigma_m: f64,
    /// Standard deviation of the wave-frequency yaw (deg).
    #[serde(default)]
    pub heading_sigma_deg: f64,
    /// Shortest component period (s).
    #[serde(default = "default_wave_period_min")]
    pub period_min_s: f64,
    /// Longest component period (s).
    #[serde(default = "default_wave_period_max")]
    pub period_max_s: f64,
    /// Number of components (1 to [`MAX_WAVE_COMPONENTS`]).
    #[serde(default = "default_wave_components")]
    pub components: u32,
}

/// Most components of [`WaveMotion`].
pub const MAX_WAVE_COMPONENTS: u32 = 16;

fn default_wave_period_min() -> f64 {
    5.0
}
fn default_wave_period_max() -> f64 {
    20.0
}
fn default_wave_components() -> u32 {
    8
}

/// The instruments a `[sensors]` table can name.
pub mod instrument {
    /// The position reference (GNSS).
    pub const GNSS: u32 = 1 << 0;
    /// The gyro compass.
    pub const HEADING: u32 = 1 << 1;
    /// The rate-of-turn sensor.
    pub const ROT: u32 = 1 << 2;
    /// The two-axis speed log.
    pub const LOG: u32 = 1 << 3;
    /// Names as written in `absent`, with their bits.
    pub const NAMES: [(&str, u32); 4] = [
        ("gnss", GNSS),
        ("heading", HEADING),
        ("rot", ROT),
        ("log", LOG),
    ];
}

/// `[sensors] absent = ["rot", "log"]`: instruments the ship does not have. Their
/// quantities are never measured: the state marks them missing and a controller never
/// reads them. (A ship with GNSS and a gyro only is the common case.)
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Absent(pub u32);

impl Absent {
    /// Whether instrument `bit` (one of [`instrument`]) is absent.
    pub fn contains(&self, bit: u32) -> bool {
        self.0 & bit != 0
    }
    /// Whether no instrument is absent.
    pub fn is_empty(&self) -> bool {
        self.0 == 0
    }
}

impl Serialize for Absent {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        use serde::ser::SerializeSeq;
        let names: Vec<&str> = instrument::NAMES
            .iter()
            .filter(|(_, b)| self.contains(*b))
            .map(|(n, _)| *n)
            .collect();
        let mut seq = s.serialize_seq(Some(names.len()))?;
        for n in names {
            seq.serialize_element(n)?;
        }
        seq.end()
    }
}

impl<'de> Deserialize<'de> for Absent {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let names = Vec::<String>::deserialize(d)?;
        let mut bits = 0;
        for n in &names {
            let Some((_, b)) = instrument::NAMES.iter().find(|(k, _)| k == n) else {
                return Err(serde::de::Error::custom(format!(
                    "unknown instrument {n:?} in sensors.absent (allowed: gnss, heading, rot, log)"
                )));
            };
            bits |= b;
        }
        Ok(Absent(bits))
    }
}

/// `[sensors]`: what the ship's instruments report of the true state. Every instrument
/// left out reports the exact value every tick, so an absent table is today's exact
/// states. Rates and delays are in simulated time; the noise is seeded.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Sensors {
    /// Seed of the noise and dropout streams.
    #[serde(default = "default_seed")]
    pub seed: u64,
    /// Position.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub gnss: Option<GnssSensor>,
    /// Heading.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub heading: Option<HeadingSensor>,
    /// Rate of turn.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rot: Option<RotSensor>,
    /// Speed through the water.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub log: Option<LogSensor>,
    /// Wave-frequency motion on the measured position and heading.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub waves: Option<WaveMotion>,
    /// Instruments the ship does not have.
    #[serde(default, skip_serializing_if = "Absent::is_empty")]
    pub absent: Absent,
}

fn default_seed() -> u64 {
    1
}

impl Sensors {
    /// The issue-tracker's reference noise: GNSS 1 Hz σ 1 m with 5 % dropouts, heading
    /// 10 Hz σ 0.1°, rate of turn 10 Hz σ 0.02°/s, speed log 1 Hz σ 0.05 m/s.
    pub fn reference_noise() -> Self {
        Self {
            seed: 1,
            gnss: Some(GnssSensor {
                sigma_m: 1.0,
                rate_hz: 1.0,
                latency_s: 0.0,
                dropout: 0.05,
                wander_sigma_m: 0.0,
                wander_tau_s: 0.0,
                outage_start_s: 0.0,
                outage_s: 0.0,
            }),
            heading: Some(HeadingSensor {
                sigma_deg: 0.1,
                rate_hz: 10.0,
                latency_s: 0.0,
                bias_deg: 0.0,
            }),
            rot: Some(RotSensor {
                sigma_deg_s: 0.02,
                rate_hz: 10.0,
                bias_deg_s: 0.0,
            }),
            log: Some(LogSensor {
                sigma_mps: 0.05,
                rate_hz: 1.0,
                bias_mps: 0.0,
                bias_transverse_mps: 0.0,
            }),
            waves: None,
            absent: Absent(0),
        }
    }

    /// Whether every instrument is exact (no table, or a table with no instrument).
    pub fn is_exact(&self) -> bool {
        self.gnss.is_none()
            && self.heading.is_none()
            && self.rot.is_none()
            && self.log.is_none()
            && self.waves.is_none()
            && self.absent.is_empty()
    }

    /// Checks every field against its allowed range.
    pub fn validate(&self) -> Result<(), ConfigError> {
        let rate = |f: &str, v: f64| check_range(f, v, 0.0, 1000.0, true);
        let latency = |f: &str, v: f64, hz: f64| check_range(f, v, 0.0, 1.0 / hz, false);
        if let Some(g) = &self.gnss {
            check_range("sensors.gnss.sigma_m", g.sigma_m, 0.0, 1000.0, false)?;
            rate("sensors.gnss.rate_hz", g.rate_hz)?;
            latency("sensors.gnss.latency_s", g.latency_s, g.rate_hz)?;
            check_range("sensors.gnss.dropout", g.dropout, 0.0, 1.0, false)?;
            check_range(
                "sensors.gnss.wander_sigma_m",
                g.wander_sigma_m,
                0.0,
                1000.0,
                false,
            )?;
            check_range(
                "sensors.gnss.outage_start_s",
                g.outage_start_s,
                0.0,
                1e9,
                false,
            )?;
            check_range("sensors.gnss.outage_s", g.outage_s, 0.0, 1e9, false)?;
            if g.wander_sigma_m > 0.0 {
                check_range("sensors.gnss.wander_tau_s", g.wander_tau_s, 0.0, 1e6, true)?;
            } else {
                check_range("sensors.gnss.wander_tau_s", g.wander_tau_s, 0.0, 1e6, false)?;
            }
        }
        if let Some(h) = &self.heading {
            check_range("sensors.heading.sigma_deg", h.sigma_deg, 0.0, 180.0, false)?;
            rate("sensors.heading.rate_hz", h.rate_hz)?;
            latency("sensors.heading.latency_s", h.latency_s, h.rate_hz)?;
            check_range("sensors.heading.bias_deg", h.bias_deg, -180.0, 180.0, false)?;
        }
        if let Some(r) = &self.rot {
            check_range("sensors.rot.sigma_deg_s", r.sigma_deg_s, 0.0, 100.0, false)?;
            rate("sensors.rot.rate_hz", r.rate_hz)?;
            check_range("sensors.rot.bias_deg_s", r.bias_deg_s, -100.0, 100.0, false)?;
        }
        if let Some(l) = &self.log {
            check_range("sensors.log.sigma_mps", l.sigma_mps, 0.0, 100.0, false)?;
            rate("sensors.log.rate_hz", l.rate_hz)?;
            check_range("sensors.log.bias_mps", l.bias_mps, -100.0, 100.0, false)?;
            check_range(
                "sensors.log.bias_transverse_mps",
                l.bias_transverse_mps,
                -100.0,
                100.0,
                false,
            )?;
        }
        if let Some(w) = &self.waves {
            check_range(
                "sensors.waves.position_sigma_m",
                w.position_sigma_m,
                0.0,
                100.0,
                false,
            )?;
            check_range(
                "sensors.waves.heading_sigma_deg",
                w.heading_sigma_deg,
                0.0,
                30.0,
                false,
            )?;
            check_range(
                "sensors.waves.period_min_s",
                w.period_min_s,
                0.0,
                1000.0,
                true,
            )?;
            check_range(
                "sensors.waves.period_max_s",
                w.period_max_s,
                w.period_min_s,
                1000.0,
                false,
            )?;
            check_range(
                "sensors.waves.components",
                w.components as f64,
                1.0,
                MAX_WAVE_COMPONENTS as f64,
                false,
            )?;
        }
        for (name, bit) in instrument::NAMES {
            let table = match bit {
                instrument::GNSS => self.gnss.is_some(),
                instrument::HEADING => self.heading.is_some(),
                instrument::ROT => self.rot.is_some(),
                _ => self.log.is_some(),
            };
            if self.absent.contains(bit) && table {
                return Err(ConfigError::Invalid {
                    field: "sensors.absent".into(),
                    reason: format!(
                        "{name:?} is listed absent and also has a [sensors.{name}] table: \
                         remove one"
                    ),
                });
            }
        }
        Ok(())
    }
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
    /// What the instruments report (absent: the exact state).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sensors: Option<Sensors>,
    /// Constant environmental loads (a steady wind, a mean wave drift force, a towed
    /// load): `[[force]]` tables, summed.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub force: Vec<ConstantForce>,
}

/// `[[force]]`: a steady load on the ship, prime-system force/moment scaled on U0² like
/// the disturbance harmonics (fy = 3e-4 is roughly a 9–15 m/s beam wind on the Mariner).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ConstantForce {
    /// Surge force (prime).
    #[serde(default)]
    pub fx: f64,
    /// Sway force (prime), positive to starboard.
    #[serde(default)]
    pub fy: f64,
    /// Yaw moment (prime), positive turning to starboard.
    #[serde(default)]
    pub mz: f64,
}

impl ConstantForce {
    /// The load as a harmonic of frequency 0 (amplitude · sin(π/2)), which the plant's
    /// disturbance sum already integrates.
    pub fn as_harmonic(&self) -> Harmonic {
        Harmonic {
            fx: self.fx,
            fy: self.fy,
            mz: self.mz,
            omega: 0.0,
            phase_rad: std::f64::consts::FRAC_PI_2,
        }
    }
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
                psi: None,
            },
            current: Current {
                speed: 1.0,
                direction_deg: 180.0,
            },
            current_change: Vec::new(),
            disturbance: Vec::new(),
            sensors: None,
            force: Vec::new(),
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

    /// The current in force at non-dimensional time `t`: `(speed, direction_deg)`.
    pub fn current_at(&self, t: f64) -> (f64, f64) {
        self.current_change
            .iter()
            .rev()
            .find(|c| c.t <= t)
            .map_or((self.current.speed, self.current.direction_deg), |c| {
                (c.speed, c.direction_deg)
            })
    }

    /// The heading (rad) the station is judged against at time `t`: the target's fixed
    /// heading, or with `psi = "weathervane"` the heading into the true current then
    /// (the direction it comes from).
    pub fn reference_heading_at(&self, t: f64) -> f64 {
        if self.target.is_weathervane() {
            (self.current_at(t).1 + 180.0).to_radians()
        } else {
            self.target.psi_deg.to_radians()
        }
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
        // At least one control step.
        check_range("scenario.duration", h.duration, h.dt, 100_000.0, false)?;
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
        if t.is_weathervane() && t.psi_deg != 0.0 {
            return Err(ConfigError::Invalid {
                field: "target.psi_deg".into(),
                reason: "must be left out with target.psi = \"weathervane\" (the controller \
                         chooses the heading)"
                    .into(),
            });
        }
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
        if let Some(sensors) = &self.sensors {
            sensors.validate()?;
        }
        for (k, f) in self.force.iter().enumerate() {
            for (name, v) in [("fx", f.fx), ("fy", f.fy), ("mz", f.mz)] {
                check_range(&format!("force[{k}].{name}"), v, -0.01, 0.01, false)?;
            }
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
        // A run shorter than one step (it once ran zero steps and reported NaN figures).
        let e = Scenario::from_toml_str(&text.replace("duration = 60.0", "duration = 0.01"), "s")
            .unwrap_err()
            .to_string();
        assert_eq!(
            e,
            "scenario.duration = 0.01 is out of range: allowed [0.04, 100000]"
        );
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

    /// Catches a weathervane target that is lost through TOML, accepted with a fixed
    /// heading beside it, or judged against the wrong heading (with the current instead of
    /// into it, or not following a current change).
    #[test]
    fn weathervane_target_parses_and_is_judged_into_the_current() {
        let mut s = Scenario::builtin("dp-calm").unwrap();
        s.target.psi = Some(TargetHeading::Weathervane);
        s.current_change.push(CurrentChange {
            t: 30.0,
            speed: 0.9,
            direction_deg: 185.0,
        });
        let text = s.to_toml_string();
        assert!(text.contains("psi = \"weathervane\""), "{text}");
        let back = Scenario::from_toml_str(&text, "s").unwrap();
        assert!(back.target.is_weathervane());
        assert!((back.reference_heading_at(10.0) - 2.0 * std::f64::consts::PI).abs() < 1e-12);
        assert!((back.reference_heading_at(31.0) - 365f64.to_radians()).abs() < 1e-12);
        assert_eq!(back.current_at(31.0), (0.9, 185.0));
        let mut both = back.clone();
        both.target.psi_deg = 10.0;
        let e = both.validate().unwrap_err().to_string();
        assert!(e.starts_with("target.psi_deg"), "{e}");
        let e = Scenario::from_toml_str(&text.replace("weathervane", "downwind"), "s")
            .unwrap_err()
            .to_string();
        assert!(e.contains("downwind"), "{e}");
    }

    /// Catches a `[sensors]` table that is dropped on the way through TOML, or whose
    /// ranges are not checked (a latency longer than the update period, a dropout > 1).
    #[test]
    fn sensors_round_trip_and_bad_values_are_named() {
        let mut s = Scenario::builtin("dp-disturbed").unwrap();
        s.sensors = Some(Sensors::reference_noise());
        let text = s.to_toml_string();
        assert!(text.contains("[sensors.gnss]"), "{text}");
        assert_eq!(Scenario::from_toml_str(&text, "s").unwrap(), s);
        let e = Scenario::from_toml_str(&text.replace("dropout = 0.05", "dropout = 1.5"), "s")
            .unwrap_err()
            .to_string();
        assert_eq!(
            e,
            "sensors.gnss.dropout = 1.5 is out of range: allowed [0, 1]"
        );
        let e =
            Scenario::from_toml_str(&text.replacen("latency_s = 0.0", "latency_s = 2.0", 1), "s")
                .unwrap_err()
                .to_string();
        assert!(e.starts_with("sensors.gnss.latency_s = 2"), "{e}");
        let e = Scenario::from_toml_str(&text.replace("[sensors.rot]", "[sensors.rott]"), "s")
            .unwrap_err()
            .to_string();
        assert!(e.contains("rott"), "{e}");
        assert!(Sensors::default().is_exact());
        assert!(!Sensors::reference_noise().is_exact());
    }
}
