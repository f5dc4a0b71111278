//! The predictor's lag state: the recent inputs and outputs that feed the next prediction.
//!
//! A [`LagState`] is a small `Copy` value. A receding-horizon controller takes one from
//! [`Predictor::lag_state`](super::Predictor::lag_state) and advances it with
//! [`Predictor::rollout_step`](super::Predictor::rollout_step) to predict several steps
//! ahead recursively, without touching the trained weights and without allocating.

use super::config::{MAX_MEM, N_INPUTS, N_OUTPUTS};
use super::window::PSI;

/// Recent inputs and outputs, newest first, in the predictor's internal frame (ψ unwrapped).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LagState {
    /// `u[i] = U(k − i)`: `u[0]` is the command in force over the step that ended at `Y(k)`.
    pub(crate) u: [[f64; N_INPUTS]; MAX_MEM],
    /// `y[i] = Y(k − i)`, ψ unwrapped.
    pub(crate) y: [[f64; N_OUTPUTS]; MAX_MEM],
    /// Caller's ψ minus the internal (unwrapped) ψ: a multiple of 2π.
    pub(crate) psi_offset: f64,
}

impl LagState {
    /// The latest output `Y(k)`, ψ in the caller's frame.
    pub fn latest_output(&self) -> [f64; N_OUTPUTS] {
        let mut y = self.y[0];
        y[PSI] += self.psi_offset;
        y
    }

    /// The latest input `U(k)`.
    pub fn latest_input(&self) -> [f64; N_INPUTS] {
        self.u[0]
    }

    /// Shifts in a new step: input `u` over the step and internal-frame output `y` at its end.
    pub(crate) fn shift(&mut self, u: [f64; N_INPUTS], y: [f64; N_OUTPUTS]) {
        self.u.copy_within(0..MAX_MEM - 1, 1);
        self.y.copy_within(0..MAX_MEM - 1, 1);
        self.u[0] = u;
        self.y[0] = y;
    }
}
