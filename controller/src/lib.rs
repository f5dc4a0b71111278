//! The controller: ARMA functional-link predictor and optimal controller (in progress).
