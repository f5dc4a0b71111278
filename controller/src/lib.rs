//! The DP controller library: an on-line trained ARMA functional-link neural-network
//! predictor (paper eqs. 9–12) with the output decomposition of eq. 20.
//!
//! * [`predictor`]: the predictor itself — sample window, feature construction,
//!   regularised closed-form training, and allocation-free prediction and roll-out.
//! * [`decomposition`]: the known linear one-step rudder/thrust response of the vessel
//!   (eq. 20), subtracted from the training targets and added back on prediction.
//! * [`tick`]: the controller process's per-tick body (state in, command and timing
//!   out), callable on its own; [`process`]: the process loop around it;
//!   [`validate`]: the checks every received state passes before the keeper sees it.
//!
//! The crate is a black-box learner: it never links the plant's equations of motion.
//! All values it sees are non-dimensional (positions in ship lengths, speeds as fractions
//! of the service speed, yaw rate as `r·L/U0`, rudder in rad, thrust increase `X°`).

pub mod arma;
pub mod cli;
pub mod cost;
pub mod decomposition;
pub mod estimator;
pub mod guidance;
pub mod observer;
pub mod optimiser;
pub mod pid;
pub mod predictor;
pub mod preempt;
pub mod process;
pub mod station;
pub mod tick;
pub mod validate;

pub use decomposition::Decomposition;
pub use predictor::{
    ConfigError, LagState, Predictor, PredictorConfig, PredictorError, Rejection, SampleLimits,
    TrainingMethod,
};
