//! The simulation's tests of its public API, compiled into the crate's one test binary (`lib.rs`
//! includes this module under `cfg(test)`): they use the crate by its name, as a user would.

mod controllers;
mod simulation;
