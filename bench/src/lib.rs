//! The HIL test bench: in-process closed-loop runs, baselines, metrics and the paper's
//! experiments (the multi-process launcher, logger and report come with the runtime).
//!
//! * [`sim`]: deterministic in-process closed-loop runs.
//! * [`sweep`]: grids of scenarios run in parallel (`bench sweep`).
//! * [`capability`]: largest current held per direction, by bisection (`bench capability`).
//! * [`metrics`]: station-keeping quality figures.
//! * [`exact`]: the model-based keepers `exact` (the plant's model, the observer's
//!   information) and `oracle` (the plant's model and true environment); link the plant.
//! * [`keepers`]: building any controller by name ([`tuning`]: their shared settings).
//! * [`state`]: ship state ↔ state sample ↔ observation conversions.
//! * [`recorder`]: the run log (schema, writer, reader) and the logger process.
//! * [`analysis`]: a run log in, its figures out (misses by cause, latencies); pure.
//! * [`report`]: the report's files (report.json, .hgrm, .hlog, SVG) and text summary.
//! * [`run`]: the processes of a `bench run`: plan, launcher, supervisor.
//! * [`cli`]: the `bench` command line.

pub mod analysis;
pub mod capability;
pub mod cli;
pub mod core;
pub mod dpfigs;
pub mod exact;
pub mod ipc;
pub mod keepers;
pub mod metrics;
pub mod monitor;
pub mod paper;
pub mod plot;
pub mod recorder;
pub mod report;
pub mod run;
pub mod sim;
pub mod state;
pub mod sweep;
pub mod tuning;
