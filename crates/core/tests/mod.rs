//! The core's tests of its public API, compiled into the crate's one test binary (`lib.rs`
//! includes this module under `cfg(test)`): they use the crate by its name, as a user would.

mod common;

mod chain;
mod controller;
mod delay;
mod pd;
mod plant;
mod robot;
mod saturation;
mod sensor;
mod wave;
