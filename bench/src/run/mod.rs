//! The processes of a `bench run`: what to start ([`plan`]), how to start, stop and reap
//! one ([`launcher`]), and who watches and restarts them ([`supervisor`]).

pub mod launcher;
pub mod plan;
pub mod supervisor;
