//! Output decomposition (paper eq. 20): the vessel's known linear one-step response to a
//! change of rudder angle and of thrust increase.
//!
//! Without it, a ship that holds its inputs constant for a whole training window loses all
//! knowledge of how the inputs act (every input column of the training matrix is constant,
//! so regularised training gives them zero weight). With it, the training targets are the
//! measured outputs minus these linear terms, the network learns only the remainder, and the
//! prediction adds the linear terms back for each candidate input.

use glam::{DMat2, DVec2};
use serde::{Deserialize, Serialize};

/// One-step sensitivities of the outputs to the inputs, in the **ship frame**.
///
/// Each array is the one-step increase of `(x_body, y_body, ψ, u, v, r)` per unit change of
/// the input (rudder in rad, `X°` non-dimensional), in the predictor's non-dimensional units.
/// The first two rows are displacements along and across the ship; they are rotated into the
/// ground frame by the heading at the start of the step (paper, below eq. 20).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Decomposition {
    /// One-step response per radian of rudder change.
    pub rudder: [f64; 6],
    /// One-step response per unit change of the thrust increase `X°`.
    pub thrust: [f64; 6],
}

/// Largest magnitude accepted for a one-step sensitivity (anything larger is a unit error).
pub const MAX_SENSITIVITY: f64 = 1.0e3;

const RUDDER_FIELDS: [&str; 6] = [
    "decomposition.rudder[0] (x_body)",
    "decomposition.rudder[1] (y_body)",
    "decomposition.rudder[2] (psi)",
    "decomposition.rudder[3] (u)",
    "decomposition.rudder[4] (v)",
    "decomposition.rudder[5] (r)",
];
const THRUST_FIELDS: [&str; 6] = [
    "decomposition.thrust[0] (x_body)",
    "decomposition.thrust[1] (y_body)",
    "decomposition.thrust[2] (psi)",
    "decomposition.thrust[3] (u)",
    "decomposition.thrust[4] (v)",
    "decomposition.thrust[5] (r)",
];

impl Decomposition {
    /// Checks that every sensitivity is finite and at most [`MAX_SENSITIVITY`] in magnitude.
    /// On failure returns the name of the offending field.
    pub fn validate(&self) -> Result<(), &'static str> {
        let rows = self.rudder.iter().zip(RUDDER_FIELDS);
        let rows = rows.chain(self.thrust.iter().zip(THRUST_FIELDS));
        for (v, name) in rows {
            if !v.is_finite() || v.abs() > MAX_SENSITIVITY {
                return Err(name);
            }
        }
        Ok(())
    }

    /// The sensitivity columns rotated into the ground frame for heading `psi`:
    /// `(∂Y/∂δR, ∂Y/∂X°)` with `Y = (x_g, y_g, ψ, u, v, r)`.
    pub fn ground_frame(&self, psi: f64) -> ([f64; 6], [f64; 6]) {
        // One rotation for both columns: one `sin_cos` instead of two.
        self.ground_frame_rotated(&DMat2::from_angle(psi))
    }

    /// [`ground_frame`](Self::ground_frame) for a heading given by its rotation
    /// `DMat2::from_angle(ψ)` (made once per sample by a caller that needs it often).
    pub fn ground_frame_rotated(&self, rot: &DMat2) -> ([f64; 6], [f64; 6]) {
        (rotate(&self.rudder, rot), rotate(&self.thrust, rot))
    }

    /// The linear part of eq. 20 for an input change `du = (ΔδR, ΔX°)` over a step that
    /// starts at heading `psi`.
    pub fn linear_response(&self, psi: f64, du: [f64; 2]) -> [f64; 6] {
        self.linear_response_rotated(&DMat2::from_angle(psi), du)
    }

    /// [`linear_response`](Self::linear_response) for a heading given by its rotation
    /// `DMat2::from_angle(ψ)`.
    pub fn linear_response_rotated(&self, rot: &DMat2, du: [f64; 2]) -> [f64; 6] {
        let (rud, thr) = self.ground_frame_rotated(rot);
        let mut out = [0.0; 6];
        for ((o, a), b) in out.iter_mut().zip(rud).zip(thr) {
            *o = a * du[0] + b * du[1];
        }
        out
    }
}

/// The ship-frame displacement rows rotated into the ground frame by ψ (a planar
/// rotation, glam's `DMat2::from_angle`); the other rows are frame-independent.
fn rotate(col: &[f64; 6], rot: &DMat2) -> [f64; 6] {
    let g = *rot * DVec2::new(col[0], col[1]);
    [g.x, g.y, col[2], col[3], col[4], col[5]]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rotation_follows_heading() {
        let d = Decomposition {
            rudder: [1.0, 0.0, 0.5, 0.0, 0.0, 2.0],
            thrust: [0.0, 1.0, 0.0, 3.0, 0.0, 0.0],
        };
        let (r, t) = d.ground_frame(std::f64::consts::FRAC_PI_2);
        assert!((r[0]).abs() < 1e-15 && (r[1] - 1.0).abs() < 1e-15);
        assert!((t[0] + 1.0).abs() < 1e-15 && t[1].abs() < 1e-15);
        let lin = d.linear_response(0.0, [0.1, 0.01]);
        assert!((lin[0] - 0.1).abs() < 1e-15 && (lin[1] - 0.01).abs() < 1e-15);
        assert!((lin[5] - 0.2).abs() < 1e-15 && (lin[3] - 0.03).abs() < 1e-15);
    }

    #[test]
    fn validate_names_the_field() {
        let mut d = Decomposition {
            rudder: [0.0; 6],
            thrust: [0.0; 6],
        };
        assert!(d.validate().is_ok());
        d.thrust[4] = f64::NAN;
        assert_eq!(d.validate(), Err("decomposition.thrust[4] (v)"));
    }
}
