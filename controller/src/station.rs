//! The interface every station-keeping controller implements, so that the bench and
//! the controller process can swap them: one observation in, one decision out.
//!
//! Observations are non-dimensional (see the crate docs); the decision is always a
//! feasible successor of the command in force.

use shared::sample::{rejection, Mode};

/// What a controller sees each step (non-dimensional).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Observation {
    /// Time (L/U0).
    pub t: f64,
    /// Outputs `(x_g, y_g, ψ, u, v, r)`.
    pub y: [f64; 6],
    /// The command in force over the step that ended at this observation (δR rad, X°).
    pub applied: [f64; 2],
}

/// What a controller decides.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Decision {
    /// Command for the next step (δR rad, X°).
    pub u: [f64; 2],
    /// Mode the controller is in.
    pub mode: Mode,
    /// Cost evaluations (or iterations) the optimiser spent.
    pub evaluations: u32,
    /// Why the step did not optimise, one of [`rejection`].
    pub rejection: u32,
    /// Time spent training (ns), 0 if none.
    pub train_ns: u64,
    /// Time spent in predictions (ns), inside the optimisation.
    pub predict_ns: u64,
    /// Time spent optimising (ns), predictions included.
    pub optimise_ns: u64,
}

impl Decision {
    /// A decision to hold `u` in `mode`.
    pub fn hold(u: [f64; 2], mode: Mode, why: u32) -> Self {
        Self {
            u,
            mode,
            evaluations: 0,
            rejection: why,
            train_ns: 0,
            predict_ns: 0,
            optimise_ns: 0,
        }
    }
}

/// A station-keeping controller.
pub trait StationKeeper {
    /// Short name for reports (`arma`, `pid`, `exact`).
    fn name(&self) -> &'static str;
    /// One control step.
    fn step(&mut self, obs: &Observation) -> Decision;
}

/// Whether every observed value is finite.
pub fn is_finite(obs: &Observation) -> bool {
    obs.t.is_finite() && obs.y.iter().chain(&obs.applied).all(|v| v.is_finite())
}

/// Rejection code for a non-finite observation.
pub const NON_FINITE: u32 = rejection::NON_FINITE;
