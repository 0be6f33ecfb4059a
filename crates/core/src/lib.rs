//! `teleop-core`: the numeric core of the bilateral teleoperation toolkit.
//!
//! Everything the paper (Zhai and Xia, "Adaptive Control for Teleoperation System With Varying
//! Time Delays and Input Saturation Constraints", IEEE TIE 2016) computes, in pure Rust: robot
//! models, the side plant and its integrator, actuator saturation, the paper's controller, the
//! baseline [34], two classic delay-robust controllers (P+d and wave variables), gain checks,
//! delay profiles and the delay rules, and the run metrics (RMS and max errors, torque
//! statistics), accumulated online. `docs/MODEL.md` (in the repository) is
//! the numeric contract.
//!
//! Guarantees: no I/O, no clock reads (time is always an argument), and no heap allocation inside
//! [`side::Side::step`], [`plant::Plant::step`] or a controller's `command`/`update`.

pub mod chain;
pub mod controller;
pub mod delay;
pub mod exchange;
pub mod gains;
pub mod math;
pub mod metrics;
pub mod pd;
pub mod planar;
pub mod plant;
pub mod robot;
pub mod saturation;
pub mod sensor;
pub mod side;
pub mod wave;

pub use chain::{Chain, ChainJoint, Inertial, JointKind};
pub use controller::{
    AnyController, BaselineController, BaselineGains, Command, Controller, PaperController, PaperGains,
};
pub use delay::{DelayLine, DelayProfile};
pub use exchange::{Channel, ChannelEnergy, Exchange, ExchangeKind};
pub use math::{Matrix, Vector};
pub use metrics::{Accumulator, TorqueStats};
pub use pd::{PdController, PdGains};
pub use planar::PlanarArm;
pub use plant::{Plant, PlantConfig, PlantState};
pub use robot::{Phantom, Robot};
pub use sensor::{Sensor, SensorConfig};
pub use side::{Drive, JointSample, Remote, Side, SideName, Step, TickRecord};
pub use wave::{DelayGain, WaveChannel, WaveController, WaveGains, WaveLink, WaveReceiver};

// The tests of the public API (`tests/`) are compiled into this crate's one test binary, and use
// the crate by its name, as a user would.
#[cfg(test)]
extern crate self as teleop_core;
#[cfg(test)]
#[path = "../tests/mod.rs"]
mod api_tests;
