//! `teleop-node`: the runtime of the `master` and `slave` executables.
//!
//! A node is sans-I/O, in two pure halves driven with bytes and times and unit-tested on a fake
//! clock. [`Endpoint`] is the link's receiving half (the checks of PROTOCOL.md in their order,
//! the session handshake and its challenge, sequence window, anti-replay, plausibility of remote
//! samples, rejection reasons, the newest remote sample): datagrams in with
//! [`Endpoint::handle`], a `Copy` snapshot out ([`Heard`]). [`NodeCore`] is the whole per-tick
//! behaviour on that snapshot ([`NodeCore::tick`] gives the datagram to send, the row and the
//! events), with the link's sending half ([`Outbox`]) and [`watchdog::Watchdog`] the link state.
//! The shell ([`node::run`]) runs the endpoint on a receiver thread that reads every datagram as
//! it arrives ([`link::Receiver`]) and the core on a dedicated thread at a fixed rate
//! (`teleop-rt`: absolute deadlines, sleep then spin, overruns skipped and counted), the two
//! meeting in a one-value slot the tick takes without waiting ([`link::HeardSlot`]); rows
//! (`teleop-record`) and log events leave the tick through bounded queues. The tick allocates
//! nothing and blocks on nothing, and neither does the receiver per datagram (the
//! counting-allocator tests). A run's `summary.json` is a typed [`NodeSummary`].

pub mod cli;
pub mod columns;
pub mod endpoint;
pub mod link;
pub mod node;
pub mod plant;
pub mod plausible;
pub mod receiver;
pub mod recording;
pub mod summary;
pub mod tick;
pub mod watchdog;

#[cfg(test)]
mod alloc_tests;

pub use endpoint::{
    Echo, Endpoint, Heard, LinkConfig, Outbox, PollOutcome, Received, Reject, RejectSet, Rejections, Transmit,
};
pub use link::Link;
pub use node::{run, NodeOptions, NodeTick};
pub use plant::{ExternalPlant, PlantSummary};
pub use plausible::{Bounds, StateField, Violation};
pub use summary::{NodeSummary, OwnStateImplausible, TickSummary};
pub use teleop_core::SideName;
pub use tick::{CoreConfig, Event, Events, NodeCore, TickOut};
