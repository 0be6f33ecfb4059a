//! `teleop-sweep`: experiments at scale. A sweep file names a base scenario and axes over any of
//! its fields (by dotted path); the axes are combined as a product, with optional zip groups that
//! move together. Every point is validated like a scenario file before anything runs, then the
//! points run in parallel (rayon), each the same deterministic simulation as `teleop sim`, and
//! `results.csv` grows by one whole row as each point finishes, so an interrupted sweep resumes
//! where it stopped. `--shard K/N` runs a deterministic share; [`merge`] joins the shards.
//!
//! Module map: [`spec`] (the file schema, axes, expansion), [`path`] (dotted paths into TOML),
//! [`point`] (the one place that calls the scenario and simulation crates), [`diverged`] (the
//! rule), [`results`] (columns, rows, the append-only writer, recovery), [`manifest`]
//! (`sweep.json`), [`runner`] (the parallel run, resume, shards), [`progress`], [`merge`],
//! [`table`], [`plot`].

pub mod diverged;
pub mod manifest;
pub mod merge;
pub mod path;
pub mod plot;
pub mod point;
pub mod progress;
pub mod results;
pub mod runner;
pub mod spec;
pub mod table;

mod csv;

use std::path::PathBuf;

pub use diverged::{ThresholdError, Thresholds};
pub use path::PathError;
pub use runner::{run, RunOptions, RunReport, Shard};
pub use spec::Sweep;

/// Everything that can go wrong with a sweep. [`SweepError::is_bad_input`] tells the errors that
/// a bad sweep file or bad arguments cause (exit code 2) from run failures (exit code 1).
#[derive(Debug, thiserror::Error)]
pub enum SweepError {
    /// The sweep file itself is unusable (syntax, unknown key, missing base, bad range).
    #[error("{}: {reason}", file.display())]
    File { file: PathBuf, reason: String },
    /// One axis (or `[set]` entry) cannot take one of its values.
    #[error("{}: axis `{axis}`, value {value}: {reason}", file.display())]
    Axis { file: PathBuf, axis: String, value: String, reason: String },
    /// A point does not validate as a scenario.
    #[error("{}: point {id} ({values}): {reason}", file.display())]
    Point { file: PathBuf, id: usize, values: String, reason: String },
    /// The output directory does not fit the request (results of another sweep, no `--resume`).
    #[error("{}: {reason}", dir.display())]
    OutDir { dir: PathBuf, reason: String },
    /// Bad arguments (a shard spec, a metric name, a point id).
    #[error("{0}")]
    Usage(String),
    /// A `results.csv` or `sweep.json` that cannot be read as one.
    #[error("{}: {reason}", path.display())]
    Results { path: PathBuf, reason: String },
    /// A file could not be read or written. (The cause is the `source`.)
    #[error("cannot access {}", path.display())]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// A figure could not be drawn.
    #[error(transparent)]
    Plot(#[from] teleop_plot::PlotError),
}

impl SweepError {
    /// True for errors caused by the input (the sweep file, the arguments, the output directory
    /// chosen): the command line maps these to exit code 2.
    pub fn is_bad_input(&self) -> bool {
        matches!(
            self,
            SweepError::File { .. }
                | SweepError::Axis { .. }
                | SweepError::Point { .. }
                | SweepError::OutDir { .. }
                | SweepError::Usage(_)
        )
    }

    pub(crate) fn io(path: impl Into<PathBuf>) -> impl FnOnce(std::io::Error) -> SweepError {
        let path = path.into();
        move |source| SweepError::Io { path, source }
    }
}

/// FNV-1a, 64 bit: a hash that is the same on every platform and toolchain (the sweep's
/// fingerprint must be stable between the runs of a resume and the shards of a cluster job).
#[derive(Debug, Clone, Copy)]
pub(crate) struct Fnv(u64);

impl Fnv {
    pub(crate) fn new() -> Fnv {
        Fnv(0xcbf2_9ce4_8422_2325)
    }

    pub(crate) fn add(&mut self, bytes: &[u8]) -> &mut Fnv {
        for b in bytes {
            self.0 ^= u64::from(*b);
            self.0 = self.0.wrapping_mul(0x0000_0100_0000_01b3);
        }
        // A separator, so that ("ab", "c") and ("a", "bc") differ.
        self.0 ^= 0xff;
        self.0 = self.0.wrapping_mul(0x0000_0100_0000_01b3);
        self
    }

    pub(crate) fn hex(&self) -> String {
        format!("{:016x}", self.0)
    }
}
