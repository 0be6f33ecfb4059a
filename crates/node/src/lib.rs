//! `teleop-node`: the runtime of the `master` and `slave` executables.
//!
//! A node is sans-I/O: [`NodeCore`] is the whole per-tick behaviour (datagrams in with
//! [`NodeCore::handle`], then [`NodeCore::tick`] giving the datagram to send, the row and the
//! events), driven with bytes and times and unit-tested on a fake clock. Inside it, [`Endpoint`]
//! holds the link's protocol state (the checks of PROTOCOL.md in their order, the session
//! handshake, sequence window, anti-replay, plausibility of remote samples, rejection reasons,
//! the newest remote sample) and [`watchdog::Watchdog`] the link state. The shell
//! ([`node::run`]) runs the core on a dedicated thread at a fixed rate (`teleop-rt`: absolute
//! deadlines, sleep then spin, overruns skipped and counted) with a non-blocking socket
//! ([`Link`]); rows (`teleop-record`) and log events leave the tick through bounded queues. The
//! tick allocates nothing and blocks on nothing (the counting-allocator tests). A run's
//! `summary.json` is a typed [`NodeSummary`].

pub mod cli;
pub mod columns;
pub mod endpoint;
pub mod link;
pub mod node;
pub mod plausible;
pub mod receiver;
pub mod recording;
pub mod summary;
pub mod tick;
pub mod watchdog;

#[cfg(test)]
mod alloc_tests;

pub use endpoint::{Endpoint, LinkConfig, PollOutcome, Received, Reject, RejectSet, Rejections, Transmit};
pub use link::Link;
pub use node::{run, NodeOptions, NodeTick};
pub use plausible::{Bounds, StateField, Violation};
pub use summary::{NodeSummary, OwnStateImplausible, TickSummary};
pub use teleop_core::SideName;
pub use tick::{CoreConfig, Event, Events, NodeCore, TickOut};
