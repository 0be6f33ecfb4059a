//! Command-line options shared by the `master` and `slave` executables, turned into checked
//! [`NodeOptions`]. Exit codes of the front ends: 0 success, 1 a run failure, 2 bad usage, a bad
//! scenario file or an unusable address.

use std::net::SocketAddr;
use std::path::PathBuf;

use clap::Parser;
use teleop_core::SideName;
use teleop_rt::{RuntimeArgs, RuntimeArgsError, RuntimeDefaults};
use teleop_scenario::{ConfigError, PlantSource, Registry, Scenario};
use teleop_wire::{load_key, KeyError};

use crate::node::NodeOptions;

/// The nodes' defaults for the shared runtime flags.
pub const RUNTIME_DEFAULTS: RuntimeDefaults = RuntimeDefaults { rt_priority: 80, spin_us: 100 };

/// Options of a node process.
#[derive(Debug, Parser)]
pub struct NodeArgs {
    /// The scenario file (robot, controller gains, rate, duration, initial states).
    pub scenario: PathBuf,
    /// Local UDP address to bind, e.g. 127.0.0.1:47100 (port 0 picks a free one).
    #[arg(long)]
    pub bind: SocketAddr,
    /// Where to send this side's state: the delay proxy, or the other node directly.
    #[arg(long)]
    pub peer: SocketAddr,
    /// Accept datagrams only from this address (default: any sender).
    #[arg(long)]
    pub accept_from: Option<SocketAddr>,
    /// Output directory: samples.csv while running, summary.json on exit.
    #[arg(long)]
    pub out: PathBuf,
    /// Override the scenario's duration (s).
    #[arg(long)]
    pub duration: Option<f64>,
    /// Override the scenario's rate (Hz); the period must be a whole number of microseconds.
    #[arg(long)]
    pub rate_hz: Option<f64>,
    /// Controller (default: the scenario's).
    #[arg(long)]
    pub controller: Option<String>,
    #[command(flatten)]
    pub runtime: RuntimeArgs,
    /// Pre-shared key (32 bytes, raw or as 64 hex digits) for authenticated datagrams. The file
    /// must not be readable by others (chmod 600).
    #[arg(long)]
    pub key_file: Option<PathBuf>,
    #[command(flatten)]
    pub recording: teleop_live::RecordingArgs,
    /// Where this side's robot runs: `builtin` (the model of docs/MODEL.md) or
    /// `external:HOST:PORT`, a process serving the plant bridge (PLANT-BRIDGE.md), such as
    /// scripts/mujoco_plant.py. Default: the scenario's `[master.plant]` / `[slave.plant]`, else
    /// builtin.
    #[arg(long, value_parser = PlantSource::parse_flag)]
    pub plant: Option<PlantSource>,
}

/// A node's options are unusable (exit code 2 in the front ends).
#[derive(Debug, thiserror::Error)]
pub enum NodeArgsError {
    #[error("{0}")]
    Scenario(#[from] ConfigError),
    #[error("{0}")]
    Runtime(#[from] RuntimeArgsError),
    #[error("--peer {0}: port 0 is not an address to send to")]
    PeerPortZero(SocketAddr),
    #[error("--peer {0}: the unspecified address is not an address to send to")]
    PeerUnspecified(SocketAddr),
    #[error(transparent)]
    Key(#[from] KeyError),
    #[error("--plant external: the scenario gives the {0} a sensor model ({0}.sensor), which is of the built-in plant; an external plant's measurements are its own")]
    SensorWithExternalPlant(&'static str),
}

impl NodeArgs {
    /// Load and check everything, with the controllers of `registry`; errors are for exit code 2.
    pub fn into_options(self, role: SideName, registry: &Registry) -> Result<NodeOptions, NodeArgsError> {
        let mut scenario = Scenario::load_with(&self.scenario, registry)?;
        if let Some(d) = self.duration {
            scenario.set_duration(d)?;
        }
        if let Some(r) = self.rate_hz {
            scenario.set_rate_hz(r)?;
        }
        let controller = self.controller.unwrap_or_else(|| scenario.controller.clone());
        scenario.require_controller(&controller)?;
        let runtime = self.runtime.resolve(RUNTIME_DEFAULTS)?;
        if self.peer.port() == 0 {
            return Err(NodeArgsError::PeerPortZero(self.peer));
        }
        if self.peer.ip().is_unspecified() {
            return Err(NodeArgsError::PeerUnspecified(self.peer));
        }
        let key = match &self.key_file {
            Some(p) => Some(load_key(p)?),
            None => None,
        };
        let plant = self.plant.unwrap_or_else(|| scenario.plant(role).clone());
        let raw_side = match role {
            SideName::Master => &scenario.raw.master,
            SideName::Slave => &scenario.raw.slave,
        };
        if plant.is_external() && raw_side.sensor.is_some() {
            return Err(NodeArgsError::SensorWithExternalPlant(role.as_str()));
        }
        Ok(NodeOptions {
            role,
            plant,
            scenario,
            controller,
            bind: self.bind,
            peer: self.peer,
            accept_from: self.accept_from,
            out_dir: self.out,
            runtime,
            key,
            recording: self.recording,
        })
    }
}
