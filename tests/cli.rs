//! Black-box tests of the `teleop` executable.
mod util;
