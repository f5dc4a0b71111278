//! The interface every station-keeping controller implements, so that the bench and
//! the controller process can swap them: one observation in, one decision out.
//!
//! Observations are non-dimensional (see the crate docs); the decision is always a
//! feasible successor of the command in force.

use shared::sample::{quantity, rejection, Mode};
use shared::{StateSample, Units};

/// What a controller sees each step (non-dimensional).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Observation {
    /// Time (L/U0).
    pub t: f64,
    /// Outputs `(x_g, y_g, ψ, u, v, r)`.
    pub y: [f64; 6],
    /// The command in force over the step that ended at this observation (δR rad, X°).
    pub applied: [f64; 2],
    /// Quantities with no reading ([`shared::sample::quantity`] bits): their entries
    /// of `y` are 0 and must never be read. 0 = everything measured.
    pub missing: u32,
    /// Quantities whose entry of `y` is an earlier reading (none new this step).
    pub held: u32,
    /// Age of the latest position and heading readings (L/U0), in the source's time.
    pub age: [f64; 2],
}

impl Observation {
    /// Whether output `i` of `y` was measured this step.
    pub fn measured(&self, i: usize) -> bool {
        (self.missing | self.held) & quantity::OF_OUTPUT[i] == 0
    }

    /// Whether output `i` of `y` holds a reading (this step's or an earlier one).
    pub fn has(&self, i: usize) -> bool {
        self.missing & quantity::OF_OUTPUT[i] == 0
    }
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
    ///
    /// The three stage times are read at the stage boundaries only (four clock reads per
    /// step): train | predict | optimise, back to back, so their sum is the core's time.
    pub train_ns: u64,
    /// Time spent in the predictor after training (ns): the free response and the
    /// candidate's effect, computed once per step. With the network's own input response
    /// (`InputResponse::Network`) the predictions depend on the candidate and are made
    /// inside the optimiser: they count in `optimise_ns`, and this is ~0.
    pub predict_ns: u64,
    /// Time spent optimising (ns): the search over the feasible box.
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
    /// Forgets what was learnt of the previous state source (window, trained network,
    /// current estimate, integrators): called when the state sequence restarts, i.e. a
    /// new plant or sensor bridge. No allocation. Default: nothing to forget.
    fn reset(&mut self) {}
    /// Runs the last step's work again on the keeper's own state — the same training on
    /// the same window, the same filter step, prediction and optimisation — and throws
    /// the result away, so that the next step finds its code, its data and the branch
    /// predictors' history warm; what the keeper holds afterwards is bit for bit what it
    /// held before. Allocates nothing. The controller calls it once per wait, as its
    /// pre-spin begins (`--pre-spin-us`): after a 5 ms busy wait the next step takes
    /// about four times as long as back to back (`bench core --gap-us 5000`,
    /// docs/hil-results.md), and reading the buffers back alone did not help — the code
    /// and the branch history go cold too. Default: nothing to rehearse.
    fn rehearse(&mut self) {}
}

/// The observation of a state sample (SI on the wire → non-dimensional). The bench's
/// in-process runs go through this same function, so a run over IPC sees bit-identical
/// observations.
pub fn observation_from_state(s: &StateSample, units: Units) -> Observation {
    Observation {
        t: units.time_to_nd(s.t_sim),
        y: [
            units.length_to_nd(s.x),
            units.length_to_nd(s.y),
            s.psi,
            units.speed_to_nd(s.u),
            units.speed_to_nd(s.v),
            units.yaw_rate_to_nd(s.r),
        ],
        applied: [s.rudder, s.thrust],
        missing: s.missing & quantity::ALL,
        held: s.held & quantity::ALL,
        age: [
            units.time_to_nd(f64::from(s.age_position_s)),
            units.time_to_nd(f64::from(s.age_heading_s)),
        ],
    }
}

/// Whether every observed value is finite.
pub fn is_finite(obs: &Observation) -> bool {
    obs.t.is_finite() && obs.y.iter().chain(&obs.applied).all(|v| v.is_finite())
}

/// Rejection code for a non-finite observation.
pub const NON_FINITE: u32 = rejection::NON_FINITE;
