//! `teleop_front`: what the four executables share, so that each `main` is a few lines: the
//! `main` skeleton and exit codes ([`exit`]), the front ends of the nodes ([`node`]) and the
//! proxy ([`proxy`]), and the whole `teleop` command line ([`teleop`]), which an executable
//! with controllers of its own runs with its registry.

pub mod exit;
pub mod node;
pub mod proxy;
pub mod teleop;

pub use exit::{main, Failure, EXIT_FAILURE, EXIT_USAGE};
