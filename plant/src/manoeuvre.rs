//! Standard manoeuvring trials: the turning circle (paper §2.4.2) and the zigzag
//! (§2.4.1), with a rate-limited rudder servo.
//!
//! Both start from a steady straight approach at U0 with the **neutral** rudder (the
//! single-screw bias makes zero rudder turn slowly), then put the rudder over at the
//! servo's maximum rate. Every step is recorded for CSV export and for the predictor
//! experiments.

use serde::Serialize;
use shared::config::check_range;
use shared::ConfigError;

use crate::environment::Environment;
use crate::integrator::{IntegrateError, Integration};
use crate::model::{Inputs, Mariner, ShipState};
use crate::simulator::Simulator;

/// Trial failures.
#[derive(Debug, thiserror::Error)]
pub enum TrialError {
    /// An argument is out of range.
    #[error(transparent)]
    Config(#[from] ConfigError),
    /// The integration failed.
    #[error("integration failed: {0}")]
    Integrate(#[from] IntegrateError),
    /// The trial did not reach the heading change it measures within its time limit.
    #[error("the trial did not reach {what} within {limit_s:.0} s")]
    NotReached {
        /// What was not reached.
        what: String,
        /// The time limit (s).
        limit_s: f64,
    },
}

/// Settings common to all trials.
#[derive(Debug, Clone, Copy)]
pub struct TrialConfig {
    /// Sample/step interval (s).
    pub dt_s: f64,
    /// Rudder servo rate (rad/s).
    pub rudder_rate: f64,
    /// Maximum rudder angle of the vessel (rad).
    pub max_rudder: f64,
    /// Straight approach recorded before the rudder is put over (s).
    pub approach_s: f64,
    /// Integration of each step.
    pub integration: Integration,
}

/// One recorded step (SI; rudder positive = starboard).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Record {
    /// Time (s), 0 at the rudder execute.
    pub t_s: f64,
    /// Ground x (m).
    pub x: f64,
    /// Ground y (m).
    pub y: f64,
    /// Heading (rad).
    pub psi: f64,
    /// Surge speed u (m/s, absolute).
    pub u: f64,
    /// Sway speed v (m/s).
    pub v: f64,
    /// Yaw rate (rad/s).
    pub r: f64,
    /// Rudder angle (rad).
    pub rudder: f64,
    /// Thrust increase X°.
    pub thrust: f64,
}

impl Record {
    /// CSV header naming columns and units.
    pub const CSV_HEADER: &'static str =
        "t_s,x_m,y_m,psi_rad,u_mps,v_mps,r_radps,rudder_rad,thrust_nd";

    /// One CSV row.
    pub fn csv_row(&self) -> String {
        format!(
            "{},{},{},{},{},{},{},{},{}",
            self.t_s, self.x, self.y, self.psi, self.u, self.v, self.r, self.rudder, self.thrust
        )
    }
}

/// A rudder that moves toward its order at a limited rate, within ±max.
#[derive(Debug, Clone, Copy)]
pub struct RudderServo {
    /// Current angle (rad).
    pub angle: f64,
    /// Rate limit (rad/s).
    pub rate: f64,
    /// Angle limit (rad).
    pub max: f64,
}

impl RudderServo {
    /// The angle after `dt_s` seconds of moving toward `order`.
    pub fn step(&mut self, order: f64, dt_s: f64) -> f64 {
        let order = order.clamp(-self.max, self.max);
        let max_move = self.rate * dt_s;
        self.angle += (order - self.angle).clamp(-max_move, max_move);
        self.angle
    }
}

/// Which way a turn goes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Side {
    /// Rudder to port: heading decreases.
    Port,
    /// Rudder to starboard: heading increases.
    Starboard,
}

impl Side {
    /// +1 for starboard, −1 for port.
    pub fn sign(self) -> f64 {
        match self {
            Side::Port => -1.0,
            Side::Starboard => 1.0,
        }
    }
}

/// Turning-circle results (lengths in ship lengths).
#[derive(Debug, Clone, Serialize)]
pub struct TurnResult {
    /// Advance at 90° heading change (L).
    pub advance_90_l: f64,
    /// Transfer at 90° heading change (L).
    pub transfer_90_l: f64,
    /// Tactical diameter: transfer at 180° (L).
    pub tactical_diameter_l: f64,
    /// Steady turning diameter 2V/|r| (L).
    pub steady_diameter_l: f64,
    /// Steady speed over U0.
    pub steady_speed_ratio: f64,
    /// Time to 90° heading change (s).
    pub time_to_90_s: f64,
    /// The recorded history.
    #[serde(skip)]
    pub history: Vec<Record>,
}

/// Zigzag results.
#[derive(Debug, Clone, Serialize)]
pub struct ZigzagResult {
    /// Overshoot angles (deg), in order.
    pub overshoots_deg: Vec<f64>,
    /// Time from the rudder execute to the first rudder reversal (s).
    pub first_reversal_s: f64,
    /// Times of all reversals from the execute (s).
    pub reversals_s: Vec<f64>,
    /// The recorded history.
    #[serde(skip)]
    pub history: Vec<Record>,
}

/// A simulator on a straight course at U0 with the neutral rudder, and its servo.
struct Trial {
    sim: Simulator,
    servo: RudderServo,
    history: Vec<Record>,
    cfg: TrialConfig,
}

impl Trial {
    fn new(model: &Mariner, cfg: TrialConfig) -> Result<Self, TrialError> {
        check_range("dt", cfg.dt_s, 0.0, 60.0, true)?;
        check_range("rudder rate (rad/s)", cfg.rudder_rate, 0.0, 1.0, true)?;
        let (neutral, v) = model.neutral_rudder();
        let state = ShipState {
            v,
            ..Default::default()
        };
        let inputs = Inputs {
            rudder: neutral,
            thrust: 0.0,
        };
        let sim = Simulator::new(
            model.clone(),
            Environment::calm(),
            cfg.integration,
            state,
            inputs,
        );
        let mut t = Self {
            sim,
            servo: RudderServo {
                angle: neutral,
                rate: cfg.rudder_rate,
                max: cfg.max_rudder,
            },
            history: Vec::new(),
            cfg,
        };
        let n_approach = (cfg.approach_s / cfg.dt_s).round() as usize;
        t.sim.t_s = -(n_approach as f64) * cfg.dt_s;
        t.record();
        for _ in 0..n_approach {
            t.sim.step(inputs, cfg.dt_s)?;
            t.record();
        }
        t.sim.t_s = 0.0; // exact zero at the execute
        if let Some(last) = t.history.last_mut() {
            last.t_s = 0.0;
        }
        Ok(t)
    }

    fn record(&mut self) {
        let s = self.sim.state;
        let u0 = self.sim.model.units().speed_mps;
        self.history.push(Record {
            t_s: self.sim.t_s,
            x: s.x,
            y: s.y,
            psi: s.psi,
            u: u0 + s.du,
            v: s.v,
            r: s.r,
            rudder: self.sim.inputs.rudder,
            thrust: self.sim.inputs.thrust,
        });
    }

    fn step(&mut self, order: f64) -> Result<(), TrialError> {
        let angle = self.servo.step(order, self.cfg.dt_s);
        self.sim.step(
            Inputs {
                rudder: angle,
                thrust: 0.0,
            },
            self.cfg.dt_s,
        )?;
        self.record();
        Ok(())
    }
}

fn check_rudder(deg: f64, cfg: &TrialConfig) -> Result<(), ConfigError> {
    // The upper bound is the vessel's limits.max_rudder_deg.
    check_range(
        "--rudder (deg)",
        deg,
        0.0,
        cfg.max_rudder.to_degrees(),
        true,
    )
    .map_err(|e| match e {
        ConfigError::OutOfRange { value, allowed, .. } => ConfigError::OutOfRange {
            field: "--rudder (deg, vessel limit limits.max_rudder_deg)".into(),
            value,
            allowed,
        },
        other => other,
    })
}

/// Linear interpolation of `f` at the first point where `g` reaches `level`.
fn crossing(h: &[Record], g: impl Fn(&Record) -> f64, level: f64) -> Option<(Record, Record, f64)> {
    h.windows(2).find_map(|w| {
        let (a, b) = (g(&w[0]), g(&w[1]));
        (a < level && b >= level).then(|| (w[0], w[1], (level - a) / (b - a)))
    })
}

/// The turning circle: rudder put over to `rudder_deg` to `side` at the servo's rate
/// and held until the turn is steady (two full circles).
pub fn turning_circle(
    model: &Mariner,
    cfg: TrialConfig,
    rudder_deg: f64,
    side: Side,
) -> Result<TurnResult, TrialError> {
    check_rudder(rudder_deg, &cfg)?;
    let mut trial = Trial::new(model, cfg)?;
    let sgn = side.sign();
    let order = sgn * rudder_deg.to_radians();
    let psi0 = trial.sim.state.psi;
    let limit_s = 20_000.0;
    while sgn * (trial.sim.state.psi - psi0) < 4.0 * std::f64::consts::PI {
        if trial.sim.t_s > limit_s {
            return Err(TrialError::NotReached {
                what: "two full circles".into(),
                limit_s,
            });
        }
        trial.step(order)?;
    }
    let l = model.units().length_m;
    let start = trial.history.iter().position(|r| r.t_s >= 0.0).unwrap_or(0);
    let h = &trial.history[start..];
    let (x0, y0) = (h[0].x, h[0].y);
    let (c0, s0) = (psi0.cos(), psi0.sin());
    let change = |r: &Record| sgn * (r.psi - psi0);
    let at = |deg: f64| {
        crossing(h, change, deg.to_radians()).map(|(a, b, s)| {
            let (x, y) = (a.x + (b.x - a.x) * s, a.y + (b.y - a.y) * s);
            let adv = (x - x0) * c0 + (y - y0) * s0;
            let tr = sgn * (-(x - x0) * s0 + (y - y0) * c0);
            (adv / l, tr / l, a.t_s + (b.t_s - a.t_s) * s)
        })
    };
    let not_reached = |what: &str| TrialError::NotReached {
        what: what.into(),
        limit_s,
    };
    let (adv90, tr90, t90) = at(90.0).ok_or_else(|| not_reached("90° heading change"))?;
    let (_, tr180, _) = at(180.0).ok_or_else(|| not_reached("180° heading change"))?;
    let last = h[h.len() - 1];
    let speed = (last.u * last.u + last.v * last.v).sqrt();
    Ok(TurnResult {
        advance_90_l: adv90,
        transfer_90_l: tr90,
        tactical_diameter_l: tr180,
        steady_diameter_l: 2.0 * speed / last.r.abs() / l,
        steady_speed_ratio: speed / model.units().speed_mps,
        time_to_90_s: t90,
        history: trial.history,
    })
}

/// The zigzag: rudder to ±`rudder_deg` (starboard first) at the servo's rate,
/// reversed each time the heading has changed by ±`heading_deg`, until `n_overshoots`
/// overshoot angles have been measured.
pub fn zigzag(
    model: &Mariner,
    cfg: TrialConfig,
    rudder_deg: f64,
    heading_deg: f64,
    n_overshoots: usize,
) -> Result<ZigzagResult, TrialError> {
    check_rudder(rudder_deg, &cfg)?;
    check_range("--heading (deg)", heading_deg, 0.0, 90.0, true)?;
    let mut trial = Trial::new(model, cfg)?;
    let psi0 = trial.sim.state.psi;
    let (delta, trigger) = (rudder_deg.to_radians(), heading_deg.to_radians());
    let mut side = 1.0; // starboard first
    let mut reversals_s = Vec::new();
    let mut overshoots_deg = Vec::new();
    let mut peak: Option<f64> = None; // max of prev_side·Δψ since the last reversal
    let limit_s = 20_000.0;
    while overshoots_deg.len() < n_overshoots {
        if trial.sim.t_s > limit_s {
            return Err(TrialError::NotReached {
                what: format!("{n_overshoots} overshoots"),
                limit_s,
            });
        }
        trial.step(side * delta)?;
        let s = trial.sim.state;
        let dpsi = s.psi - psi0;
        if let Some(p) = peak.as_mut() {
            // After a reversal to `side`, the heading keeps going toward −side until
            // the yaw rate changes sign: that extreme is the overshoot.
            let prev = -side;
            *p = p.max(prev * dpsi);
            if prev * s.r <= 0.0 {
                overshoots_deg.push((*p - trigger).to_degrees());
                peak = None;
            }
        }
        if side * dpsi >= trigger {
            side = -side;
            reversals_s.push(trial.sim.t_s);
            peak = Some(-side * dpsi);
        }
    }
    Ok(ZigzagResult {
        overshoots_deg,
        first_reversal_s: reversals_s.first().copied().unwrap_or(f64::NAN),
        reversals_s,
        history: trial.history,
    })
}

/// Writes a trial history as CSV with a header naming columns and units.
pub fn write_csv(path: &std::path::Path, history: &[Record]) -> std::io::Result<()> {
    use std::io::Write;
    let mut f = std::io::BufWriter::new(std::fs::File::create(path)?);
    writeln!(f, "{}", Record::CSV_HEADER)?;
    for r in history {
        writeln!(f, "{}", r.csv_row())?;
    }
    f.flush()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::Coefficients;
    use shared::config::ThrustModel;
    use shared::VesselConfig;

    fn cfg() -> TrialConfig {
        TrialConfig {
            dt_s: 0.834,
            rudder_rate: 5f64.to_radians(),
            max_rudder: 40f64.to_radians(),
            approach_s: 10.0,
            integration: Integration::default(),
        }
    }

    fn unbiased() -> Mariner {
        let u = VesselConfig::mariner().units();
        Mariner::new(
            Coefficients::mariner().without_bias(),
            u,
            ThrustModel::Acceleration,
        )
    }

    #[test]
    fn servo_respects_rate_and_limit() {
        let mut s = RudderServo {
            angle: 0.0,
            rate: 0.1,
            max: 0.5,
        };
        assert!((s.step(1.0, 1.0) - 0.1).abs() < 1e-15);
        for _ in 0..10 {
            s.step(1.0, 1.0);
        }
        assert_eq!(s.angle, 0.5);
        assert!((s.step(-1.0, 2.0) - 0.3).abs() < 1e-15);
    }

    #[test]
    fn unbiased_port_and_starboard_turns_are_exact_mirrors() {
        let m = unbiased();
        let p = turning_circle(&m, cfg(), 20.0, Side::Port).unwrap();
        let s = turning_circle(&m, cfg(), 20.0, Side::Starboard).unwrap();
        assert_eq!(p.history.len(), s.history.len());
        for (a, b) in p.history.iter().zip(&s.history) {
            assert!((a.x - b.x).abs() < 1e-9, "{a:?} {b:?}");
            assert!((a.y + b.y).abs() < 1e-9 && (a.psi + b.psi).abs() < 1e-12);
            assert!((a.v + b.v).abs() < 1e-12 && (a.r + b.r).abs() < 1e-14);
        }
        assert!((p.tactical_diameter_l - s.tactical_diameter_l).abs() < 1e-9);
    }

    #[test]
    fn biased_turns_differ_but_only_slightly() {
        let m = Mariner::builtin();
        let p = turning_circle(&m, cfg(), 20.0, Side::Port).unwrap();
        let s = turning_circle(&m, cfg(), 20.0, Side::Starboard).unwrap();
        let rel = (p.tactical_diameter_l - s.tactical_diameter_l).abs() / s.tactical_diameter_l;
        let (pt, st) = (p.tactical_diameter_l, s.tactical_diameter_l);
        assert!(rel > 1e-3 && rel < 0.15, "port {pt} stbd {st}");
    }

    #[test]
    fn turn_loses_speed_and_tightens_with_rudder() {
        let m = Mariner::builtin();
        let mut last: Option<TurnResult> = None;
        for deg in [10.0, 15.0, 20.0, 35.0] {
            let t = turning_circle(&m, cfg(), deg, Side::Starboard).unwrap();
            let show = format!("{deg}: {}", serde_json::to_string(&t).unwrap_or_default());
            assert!(
                t.steady_speed_ratio < 0.95 && t.steady_speed_ratio > 0.5,
                "{show}"
            );
            assert!(
                t.tactical_diameter_l > 3.0 && t.tactical_diameter_l < 12.0,
                "{show}"
            );
            assert!(t.advance_90_l > t.transfer_90_l, "{show}");
            if let Some(p) = &last {
                assert!(t.tactical_diameter_l < p.tactical_diameter_l, "{show}");
                assert!(t.steady_diameter_l < p.steady_diameter_l, "{show}");
                assert!(t.advance_90_l < p.advance_90_l, "{show}");
                assert!(t.steady_speed_ratio < p.steady_speed_ratio, "{show}");
            }
            last = Some(t);
        }
    }

    #[test]
    fn steady_diameter_matches_the_geometry_of_the_last_circle() {
        let m = Mariner::builtin();
        let t = turning_circle(&m, cfg(), 20.0, Side::Starboard).unwrap();
        let n = t.history.len();
        let period = 2.0 * std::f64::consts::PI / t.history[n - 1].r.abs();
        let steps = (period / cfg().dt_s) as usize;
        let last = &t.history[n - steps..];
        let (lo, hi) = last
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), r| {
                (lo.min(r.y), hi.max(r.y))
            });
        let geometric = (hi - lo) / 160.93;
        assert!(
            (geometric - t.steady_diameter_l).abs() / geometric < 0.01,
            "{geometric} {}",
            t.steady_diameter_l
        );
    }

    #[test]
    fn neutral_rudder_holds_a_straight_course() {
        let m = Mariner::builtin();
        let (rudder, v) = m.neutral_rudder();
        let mut sim = Simulator::new(
            m,
            Environment::calm(),
            Integration::default(),
            ShipState {
                v,
                ..Default::default()
            },
            Inputs {
                rudder,
                thrust: 0.0,
            },
        );
        for _ in 0..2000 {
            sim.step(
                Inputs {
                    rudder,
                    thrust: 0.0,
                },
                0.834,
            )
            .unwrap();
        }
        // 28 minutes: heading within 0.01°, no drift off the line beyond the sway drift.
        assert!(sim.state.psi.to_degrees().abs() < 0.01, "{:?}", sim.state);
        assert!(sim.state.r.abs() < 1e-7);
        // With zero rudder instead, the bias turns the ship measurably.
        let m = Mariner::builtin();
        let mut zero = Simulator::new(
            m,
            Environment::calm(),
            Integration::default(),
            ShipState::default(),
            Inputs::default(),
        );
        for _ in 0..2000 {
            zero.step(Inputs::default(), 0.834).unwrap();
        }
        assert!(zero.state.psi.to_degrees().abs() > 1.0, "{:?}", zero.state);
    }

    #[test]
    fn ship_at_u0_without_rudder_keeps_its_speed() {
        // Unbiased hull, zero rudder, zero current: X = Y = N = 0, an exact equilibrium.
        let m = unbiased();
        let mut sim = Simulator::new(
            m,
            Environment::calm(),
            Integration::default(),
            ShipState::default(),
            Inputs::default(),
        );
        for _ in 0..1000 {
            sim.step(Inputs::default(), 0.834).unwrap();
        }
        assert!(
            sim.state.du.abs() < 1e-12 && sim.state.psi.abs() < 1e-12,
            "{:?}",
            sim.state
        );
        assert!((sim.state.x - 1000.0 * 0.834 * 7.7175).abs() < 1e-6);
        // The biased ship at its neutral rudder loses under 0.5 % of its speed in 14 min.
        let m = Mariner::builtin();
        let (rudder, v) = m.neutral_rudder();
        let mut sim = Simulator::new(
            m,
            Environment::calm(),
            Integration::default(),
            ShipState {
                v,
                ..Default::default()
            },
            Inputs {
                rudder,
                thrust: 0.0,
            },
        );
        for _ in 0..1000 {
            sim.step(
                Inputs {
                    rudder,
                    thrust: 0.0,
                },
                0.834,
            )
            .unwrap();
        }
        assert!(sim.state.du.abs() / 7.7175 < 0.005, "{:?}", sim.state);
    }

    #[test]
    fn zigzag_overshoots_are_positive_and_reversals_alternate() {
        let m = Mariner::builtin();
        let z = zigzag(&m, cfg(), 10.0, 10.0, 5).unwrap();
        assert_eq!(z.overshoots_deg.len(), 5);
        let show = serde_json::to_string(&z).unwrap_or_default();
        assert!(
            z.overshoots_deg.iter().all(|o| *o > 0.0 && *o < 20.0),
            "{show}"
        );
        assert!(
            z.first_reversal_s > 10.0 && z.first_reversal_s < 200.0,
            "{show}"
        );
        assert!(z.reversals_s.windows(2).all(|w| w[1] > w[0]));
        // Bigger rudder, bigger overshoot.
        let z20 = zigzag(&m, cfg(), 20.0, 20.0, 4).unwrap();
        assert!(
            z20.overshoots_deg[0] > z.overshoots_deg[0],
            "{:?}",
            z20.overshoots_deg
        );
    }

    #[test]
    fn rudder_beyond_the_vessel_maximum_is_rejected() {
        let m = Mariner::builtin();
        let e = turning_circle(&m, cfg(), 90.0, Side::Port)
            .unwrap_err()
            .to_string();
        assert!(e.contains("--rudder") && e.contains("(0, 40"), "{e}");
        let mut c = cfg();
        c.rudder_rate = -1.0;
        let e = zigzag(&m, c, 10.0, 10.0, 4).unwrap_err().to_string();
        assert!(e.contains("rudder rate"), "{e}");
    }
}
