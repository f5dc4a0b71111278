//! `bench monitor`: a read-only live view of a running instance.
//!
//! * [`model`]: what is known about the run, fed one sample at a time (pure).
//! * [`attach`]: the monitor's own iceoryx2 node and subscribers, instance discovery.
//! * [`view`]: drawing a snapshot into a ratatui frame (no terminal).
//! * [`terminal`]: the terminal UI loop (crossterm), restored on every way out.

pub mod attach;
pub mod model;
pub mod terminal;
pub mod view;

pub use model::{Model, Snapshot};
