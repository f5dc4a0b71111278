//! The controller process (placeholder): the predictor and optimiser live in the
//! `controller` library; the process wiring comes later.

fn main() {}
