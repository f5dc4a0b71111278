//! The settings the optimising controllers (`arma`, `exact`, `oracle`) share. A module of
//! its own so that the keepers' builder and the model-based keepers both use it without
//! importing each other.

use controller::cost::CostWeights;
use controller::optimiser::Search;

/// Settings shared by the optimising controllers.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Tuning {
    /// Steps each candidate is held for.
    pub horizon: usize,
    /// Cost weights.
    pub weights: CostWeights,
    /// Search method.
    pub search: Search,
}
