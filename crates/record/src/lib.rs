//! `teleop-record`: how runs are written down, shared by the simulation, the nodes and the
//! proxy. `samples.csv` rows in shortest round-trip decimal (so the bytes depend only on the
//! values), the bounded row queue that takes rows off a real-time tick to a writer thread, and
//! `summary.json`; and the MCAP recording ([`mcap`]), written by the same writer thread.
//!
//! Guarantee: [`RowSender::send`] never blocks and never allocates; a full queue drops the row
//! and counts it.

pub mod columns;
pub mod mcap;
pub mod number;
pub mod output;
pub mod rows;
pub mod summary;

pub use columns::{ChannelId, Column, Columns};
pub use output::{write_csv, write_csv_row, write_json, CsvWriter};
pub use rows::{Row, RowSender, RowTap, MAX_COLUMNS};
pub use summary::{SummaryError, Versioned};
