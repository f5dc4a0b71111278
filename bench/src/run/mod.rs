//! The processes of a `bench run`: what is asked ([`spec`]), what to start ([`plan`]), how to start, stop and reap
//! one ([`launcher`]), and who watches and restarts them ([`supervisor`], with the watchdog of [`liveness`]); the files a run
//! writes and clearing an earlier run's ([`outputs`]).

pub mod launcher;
pub mod liveness;
pub mod outputs;
pub mod plan;
pub mod spec;
pub mod supervisor;
