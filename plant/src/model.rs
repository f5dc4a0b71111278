//! The Mariner-class 3-DOF manoeuvring model (paper eqs. 13–19; Chislett & Strøm-Tejsen 1965 coefficients as tabulated in PNA 1989).
//!
//! Chislett & Strøm-Tejsen (1965) hydrodynamic derivatives in the prime system built on
//! the **instantaneous** speed U = sqrt((U0+Δu)² + v²). The coefficients use the
//! hydrodynamic rudder sign (positive δ turns the ship to port); the model's inputs use
//! the project's sign (positive rudder = starboard turn, r > 0), converted here once.
//! Everything outside this module is SI.

use serde::{Deserialize, Serialize};
use shared::config::ThrustModel;
use shared::{ConfigError, Units, VesselConfig};

/// Hydrodynamic coefficients as tabulated: every value ×1e-5 except `xg` (plain).
///
/// Deserialised from a vessel file's `[hydrodynamics]` table; a missing key keeps its
/// Mariner value, an unknown key is an error.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
#[allow(missing_docs)]
pub struct Coefficients {
    /// Mass m' (×1e-5).
    pub m: f64,
    /// Yaw moment of inertia Iz' (×1e-5).
    pub iz: f64,
    /// Longitudinal centre of gravity xG' (plain, not scaled).
    pub xg: f64,
    pub xudot: f64,
    pub xu: f64,
    pub xuu: f64,
    pub xuuu: f64,
    pub xvv: f64,
    pub xrr: f64,
    pub xdd: f64,
    pub xudd: f64,
    pub xrv: f64,
    pub xvd: f64,
    pub xuvd: f64,
    pub yvdot: f64,
    pub yrdot: f64,
    pub yv: f64,
    pub yr: f64,
    pub yvvv: f64,
    pub yvvr: f64,
    pub yvu: f64,
    pub yru: f64,
    pub yd: f64,
    pub yddd: f64,
    pub yud: f64,
    pub yuud: f64,
    pub yvdd: f64,
    pub yvvd: f64,
    pub y0: f64,
    pub y0u: f64,
    pub y0uu: f64,
    pub nvdot: f64,
    pub nrdot: f64,
    pub nv: f64,
    pub nr: f64,
    pub nvvv: f64,
    pub nvvr: f64,
    pub nvu: f64,
    pub nru: f64,
    pub nd: f64,
    pub nddd: f64,
    pub nud: f64,
    pub nuud: f64,
    pub nvdd: f64,
    pub nvvd: f64,
    pub n0: f64,
    pub n0u: f64,
    pub n0uu: f64,
}

impl Default for Coefficients {
    fn default() -> Self {
        Self::mariner()
    }
}

impl Coefficients {
    /// The Mariner table (Chislett & Strøm-Tejsen 1965, PNA 1989; ×1e-5 prime units).
    pub fn mariner() -> Self {
        Self {
            m: 798.0,
            iz: 39.2,
            xg: -0.023,
            xudot: -42.0,
            xu: -184.0,
            xuu: -110.0,
            xuuu: -215.0,
            xvv: -899.0,
            xrr: 18.0,
            xdd: -95.0,
            xudd: -190.0,
            xrv: 798.0,
            xvd: 93.0,
            xuvd: 93.0,
            yvdot: -748.0,
            yrdot: -9.354,
            yv: -1160.0,
            yr: -499.0,
            yvvv: -8078.0,
            yvvr: 15356.0,
            yvu: -1160.0,
            yru: -499.0,
            yd: 278.0,
            yddd: -90.0,
            yud: 556.0,
            yuud: 278.0,
            yvdd: -4.0,
            yvvd: 1190.0,
            y0: -4.0,
            y0u: -8.0,
            y0uu: -4.0,
            nvdot: 4.646,
            nrdot: -43.8,
            nv: -264.0,
            nr: -166.0,
            nvvv: 1636.0,
            nvvr: -5483.0,
            nvu: -264.0,
            nru: -166.0,
            nd: -139.0,
            nddd: 45.0,
            nud: -278.0,
            nuud: -139.0,
            nvdd: 13.0,
            nvvd: -489.0,
            n0: 3.0,
            n0u: 6.0,
            n0uu: 3.0,
        }
    }

    /// The same ship without the single-screw bias terms (Y0…, N0…): port and
    /// starboard become exact mirror images. For symmetry tests.
    pub fn without_bias(mut self) -> Self {
        self.y0 = 0.0;
        self.y0u = 0.0;
        self.y0uu = 0.0;
        self.n0 = 0.0;
        self.n0u = 0.0;
        self.n0uu = 0.0;
        self
    }

    /// Reads the `[hydrodynamics]` table of a vessel file (empty = Mariner).
    pub fn from_table(table: &toml::Table) -> Result<Self, ConfigError> {
        let c: Self =
            toml::Value::Table(table.clone())
                .try_into()
                .map_err(|e: toml::de::Error| ConfigError::Parse {
                    path: "[hydrodynamics]".into(),
                    message: e.message().trim().replace('\n', "; "),
                })?;
        // The mass in prime units x 1e-5 (the Mariner's is 798): below 1 it is no ship.
        shared::config::check_range("hydrodynamics.m", c.m, 1.0, 1e6, false)?;
        shared::config::check_range("hydrodynamics.iz", c.iz, 0.0, 1e6, true)?;
        shared::config::check_range("hydrodynamics.xg", c.xg, -0.5, 0.5, false)?;
        Ok(c)
    }
}

/// Ship state, SI: ground position, heading, and body velocities through the water.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct ShipState {
    /// Ground x (m).
    pub x: f64,
    /// Ground y (m), to starboard of x.
    pub y: f64,
    /// Heading ψ (rad), clockwise from +x.
    pub psi: f64,
    /// Surge speed perturbation Δu = u − U0 (m/s).
    pub du: f64,
    /// Sway speed v (m/s).
    pub v: f64,
    /// Yaw rate r (rad/s).
    pub r: f64,
}

impl ShipState {
    /// As the integrator's vector `[x, y, ψ, Δu, v, r]`.
    pub fn to_array(self) -> [f64; 6] {
        [self.x, self.y, self.psi, self.du, self.v, self.r]
    }

    /// From the integrator's vector `[x, y, ψ, Δu, v, r]`.
    pub fn from_array(a: [f64; 6]) -> Self {
        Self {
            x: a[0],
            y: a[1],
            psi: a[2],
            du: a[3],
            v: a[4],
            r: a[5],
        }
    }
}

/// Actuator inputs in the project's convention.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Inputs {
    /// Rudder angle (rad), positive = starboard turn.
    pub rudder: f64,
    /// Thrust increase X° (non-dimensional, see [`ThrustModel`]).
    pub thrust: f64,
}

impl Inputs {
    /// Linear interpolation from `self` (s = 0) to `to` (s = 1).
    pub fn lerp(self, to: Inputs, s: f64) -> Inputs {
        Inputs {
            rudder: self.rudder + (to.rudder - self.rudder) * s,
            thrust: self.thrust + (to.thrust - self.thrust) * s,
        }
    }
}

/// Hydrodynamic forces in the prime system (X, Y, N).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PrimeForces {
    /// Surge force X'.
    pub x: f64,
    /// Sway force Y'.
    pub y: f64,
    /// Yaw moment N'.
    pub n: f64,
}

/// External disturbance force/moment in the prime system (on U0), for [`Mariner::derivatives`].
pub type Disturbance = PrimeForces;

/// The Mariner model for one vessel configuration.
#[derive(Debug, Clone)]
pub struct Mariner {
    c: Coefficients,
    units: Units,
    thrust_model: ThrustModel,
    m11: f64,
    m22: f64,
    m23: f64,
    m32: f64,
    m33: f64,
    det: f64,
}

const S: f64 = 1e-5;

impl Mariner {
    /// Builds the model of a vessel file (its `[hydrodynamics]`, or the Mariner table).
    pub fn from_config(cfg: &VesselConfig) -> Result<Self, ConfigError> {
        let c = Coefficients::from_table(&cfg.hydrodynamics)?;
        Ok(Self::new(c, cfg.units(), cfg.thrust_model))
    }

    /// The built-in Mariner.
    pub fn builtin() -> Self {
        let cfg = VesselConfig::mariner();
        Self::new(Coefficients::mariner(), cfg.units(), cfg.thrust_model)
    }

    /// A model from explicit coefficients.
    pub fn new(c: Coefficients, units: Units, thrust_model: ThrustModel) -> Self {
        let m = c.m * S;
        let m11 = m - c.xudot * S;
        let m22 = m - c.yvdot * S;
        let m23 = m * c.xg - c.yrdot * S;
        let m32 = m * c.xg - c.nvdot * S;
        let m33 = c.iz * S - c.nrdot * S;
        Self {
            det: m22 * m33 - m23 * m32,
            c,
            units,
            thrust_model,
            m11,
            m22,
            m23,
            m32,
            m33,
        }
    }

    /// The prime-system scales.
    pub fn units(&self) -> Units {
        self.units
    }

    /// Prime hydrodynamic forces for prime velocities u' = Δu/U, v' = v/U, r' = rL/U
    /// and hydrodynamic rudder angle δ (rad, positive = port turn).
    pub fn prime_forces(&self, u: f64, v: f64, r: f64, d: f64) -> PrimeForces {
        let c = &self.c;
        let x = c.xu * u
            + c.xuu * u * u
            + c.xuuu * u * u * u
            + c.xvv * v * v
            + c.xrr * r * r
            + c.xrv * r * v
            + c.xdd * d * d
            + c.xudd * u * d * d
            + c.xvd * v * d
            + c.xuvd * u * v * d;
        let y = c.yv * v
            + c.yr * r
            + c.yvvv * v * v * v
            + c.yvvr * v * v * r
            + c.yvu * v * u
            + c.yru * r * u
            + c.yd * d
            + c.yddd * d * d * d
            + c.yud * u * d
            + c.yuud * u * u * d
            + c.yvdd * v * d * d
            + c.yvvd * v * v * d
            + (c.y0 + c.y0u * u + c.y0uu * u * u);
        let n = c.nv * v
            + c.nr * r
            + c.nvvv * v * v * v
            + c.nvvr * v * v * r
            + c.nvu * v * u
            + c.nru * r * u
            + c.nd * d
            + c.nddd * d * d * d
            + c.nud * u * d
            + c.nuud * u * u * d
            + c.nvdd * v * d * d
            + c.nvvd * v * v * d
            + (c.n0 + c.n0u * u + c.n0uu * u * u);
        PrimeForces {
            x: x * S,
            y: y * S,
            n: n * S,
        }
    }

    /// Dimensional state derivative d/dt [x, y, ψ, Δu, v, r] (SI) for the given inputs,
    /// current (m/s, ground frame) and external disturbance (prime, scaled on U0).
    pub fn derivatives(
        &self,
        s: &ShipState,
        inp: Inputs,
        current: [f64; 2],
        dist: Disturbance,
    ) -> [f64; 6] {
        let l = self.units.length_m;
        let u0 = self.units.speed_mps;
        let u_abs = u0 + s.du;
        let big_u = (u_abs * u_abs + s.v * s.v).sqrt().max(1e-6);
        let (up, vp, rp) = (s.du / big_u, s.v / big_u, s.r * l / big_u);
        let delta = -inp.rudder; // project sign → hydrodynamic sign
        let f = self.prime_forces(up, vp, rp, delta);
        let (q, q0) = (big_u * big_u, u0 * u0);
        let mut fx = f.x * q + dist.x * q0;
        let fy = f.y * q + dist.y * q0;
        let fn_ = f.n * q + dist.n * q0;
        let mut thrust_acc = 0.0;
        match self.thrust_model {
            ThrustModel::Acceleration => thrust_acc = inp.thrust * q0 / l,
            ThrustModel::PrimeForce => fx += inp.thrust * q,
        }
        let du_dot = fx / l / self.m11 + thrust_acc;
        let v_dot = (self.m33 * fy - self.m23 * fn_) / l / self.det;
        let r_dot = (-self.m32 * fy + self.m22 * fn_) / (l * l) / self.det;
        let (sn, cs) = s.psi.sin_cos();
        [
            cs * u_abs - sn * s.v + current[0],
            sn * u_abs + cs * s.v + current[1],
            s.r,
            du_dot,
            v_dot,
            r_dot,
        ]
    }

    /// The neutral rudder: the angle (project sign, rad) and sway speed (m/s) at which
    /// the ship sails straight (r = 0) at U0, found by Newton's method on Y = N = 0.
    pub fn neutral_rudder(&self) -> (f64, f64) {
        // Unknowns: v' and hydrodynamic δ, at u' = 0, r' = 0.
        let (mut v, mut d) = (0.0f64, 0.0f64);
        for _ in 0..50 {
            let f = self.prime_forces(0.0, v, 0.0, d);
            let h = 1e-7;
            let fv = self.prime_forces(0.0, v + h, 0.0, d);
            let fd = self.prime_forces(0.0, v, 0.0, d + h);
            let (a, b) = ((fv.y - f.y) / h, (fd.y - f.y) / h);
            let (c, e) = ((fv.n - f.n) / h, (fd.n - f.n) / h);
            let det = a * e - b * c;
            if det.abs() < 1e-30 {
                break;
            }
            let dv = (f.y * e - b * f.n) / det;
            let dd = (a * f.n - c * f.y) / det;
            v -= dv;
            d -= dd;
            if dv.abs() < 1e-15 && dd.abs() < 1e-15 {
                break;
            }
        }
        // v' = v/U with U ≈ U0 to first order; refine with U = sqrt(U0² + v²).
        let u0 = self.units.speed_mps;
        let v_mps = v * u0 / (1.0 - v * v).max(1e-12).sqrt();
        (-d, v_mps)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rel(a: f64, b: f64) -> f64 {
        (a - b).abs() / b.abs().max(1e-300)
    }

    fn check(state: ShipState, delta_hydro: f64, expect: [f64; 5]) {
        let m = Mariner::builtin();
        let inp = Inputs {
            rudder: -delta_hydro,
            thrust: 0.0,
        };
        let d = m.derivatives(
            &state,
            inp,
            [0.0, 0.0],
            Disturbance {
                x: 0.0,
                y: 0.0,
                n: 0.0,
            },
        );
        let got = [d[3], d[4], d[5], d[0], d[1]];
        for (i, (g, e)) in got.iter().zip(expect).enumerate() {
            assert!(
                rel(*g, e) < 1e-9,
                "component {i}: got {g:e}, expected {e:e}"
            );
        }
        assert_eq!(d[2], state.r);
    }

    #[test]
    fn reproduces_design_derivative_vector_1() {
        let s = ShipState {
            x: 0.0,
            y: 0.0,
            psi: 0.1,
            du: 0.5,
            v: 0.3,
            r: 0.002,
        };
        check(
            s,
            -0.1,
            [
                -6.551645558470507e-03,
                -2.745_908_916_947_81e-2,
                7.027998058516258e-06,
                8.146496703178128,
                1.118882350878718,
            ],
        );
    }

    #[test]
    fn reproduces_design_derivative_vector_2() {
        let s = ShipState {
            x: 0.0,
            y: 0.0,
            psi: 2.0,
            du: -1.2,
            v: -0.8,
            r: -0.004,
        };
        check(
            s,
            0.3,
            [
                6.194_648_888_648_53e-3,
                3.568872250521189e-02,
                4.155364041015752e-04,
                -1.984799065735455,
                6.259263448574094,
            ],
        );
    }

    #[test]
    fn positive_rudder_turns_to_starboard() {
        let m = Mariner::builtin();
        let s = ShipState::default();
        let d = m.derivatives(
            &s,
            Inputs {
                rudder: 0.2,
                thrust: 0.0,
            },
            [0.0, 0.0],
            Disturbance {
                x: 0.0,
                y: 0.0,
                n: 0.0,
            },
        );
        assert!(d[5] > 0.0, "r_dot = {}", d[5]);
    }

    #[test]
    fn neutral_rudder_is_about_minus_1_1_degrees() {
        let (rudder, v) = Mariner::builtin().neutral_rudder();
        assert!(
            (rudder.to_degrees() + 1.108).abs() < 0.01,
            "{}",
            rudder.to_degrees()
        );
        let m = Mariner::builtin();
        let s = ShipState {
            v,
            ..Default::default()
        };
        let d = m.derivatives(
            &s,
            Inputs {
                rudder,
                thrust: 0.0,
            },
            [0.0, 0.0],
            Disturbance {
                x: 0.0,
                y: 0.0,
                n: 0.0,
            },
        );
        assert!(d[4].abs() < 1e-12 && d[5].abs() < 1e-14, "{d:?}");
    }

    #[test]
    fn thrust_readings_differ_by_the_prime_scaling() {
        let cfg = VesselConfig::mariner();
        let acc = Mariner::new(
            Coefficients::mariner(),
            cfg.units(),
            ThrustModel::Acceleration,
        );
        let pf = Mariner::new(
            Coefficients::mariner(),
            cfg.units(),
            ThrustModel::PrimeForce,
        );
        let s = ShipState::default();
        let zero = Disturbance {
            x: 0.0,
            y: 0.0,
            n: 0.0,
        };
        let i = Inputs {
            rudder: 0.0,
            thrust: 0.05,
        };
        let a = acc.derivatives(&s, i, [0.0, 0.0], zero)[3];
        let p = pf.derivatives(&s, i, [0.0, 0.0], zero)[3];
        let scale = cfg.units().accel_scale();
        assert!(rel(a, 0.05 * scale) < 1e-12);
        assert!(rel(p, 0.05 * scale / ((798.0 + 42.0) * 1e-5)) < 1e-12);
    }

    #[test]
    fn shipped_vessel_file_matches_the_builtin_coefficients() {
        let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../vessels/mariner.toml");
        let cfg = VesselConfig::load(std::path::Path::new(path)).unwrap();
        assert_eq!(
            Coefficients::from_table(&cfg.hydrodynamics).unwrap(),
            Coefficients::mariner()
        );
        let mut builtin = VesselConfig::mariner();
        builtin.hydrodynamics = cfg.hydrodynamics.clone();
        assert_eq!(cfg, builtin);
    }

    #[test]
    fn hydrodynamics_table_overrides_and_rejects_unknown_keys() {
        let mut t = toml::Table::new();
        t.insert("nd".into(), toml::Value::Float(-150.0));
        let c = Coefficients::from_table(&t).unwrap();
        assert_eq!(c.nd, -150.0);
        assert_eq!(c.yd, 278.0);
        t.insert("nq".into(), toml::Value::Float(1.0));
        let e = Coefficients::from_table(&t).unwrap_err().to_string();
        assert!(e.contains("nq"), "{e}");
    }
}
