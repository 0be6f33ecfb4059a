//! The one reader and writer of the runs' `summary.json` files (the simulation's, a node's, the
//! proxy's): each is a typed serde struct with a `schema_version`, which is read and checked
//! before the rest, so that a summary of another layout is refused as such rather than as
//! malformed.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::de::DeserializeOwned;
use serde::{Deserialize, Serialize};

/// A summary type: what it is called in errors, and the layout version this build writes and
/// reads.
pub trait Versioned: Serialize + DeserializeOwned {
    /// What the file is, in errors ("simulation summary").
    const WHAT: &'static str;
    /// The layout version (`schema_version` in the file).
    const SCHEMA_VERSION: u32;
}

/// A summary could not be read.
#[derive(Debug, thiserror::Error)]
pub enum SummaryError {
    #[error("cannot read {path}: {source}")]
    Read { path: PathBuf, source: std::io::Error },
    #[error("{path}: not a {what}: {source}")]
    Parse { path: PathBuf, what: &'static str, source: serde_json::Error },
    #[error("{path}: not a {what}: no schema_version")]
    NoVersion { path: PathBuf, what: &'static str },
    #[error("{path}: {what} schema version {found}, this build reads {expected}")]
    Version { path: PathBuf, what: &'static str, found: u64, expected: u32 },
}

/// Only the version, read first.
#[derive(Deserialize)]
struct Version {
    schema_version: Option<u64>,
}

fn check<T: Versioned>(path: &Path, v: Version) -> Result<(), SummaryError> {
    match v.schema_version {
        Some(found) if found == u64::from(T::SCHEMA_VERSION) => Ok(()),
        Some(found) => {
            Err(SummaryError::Version { path: path.into(), what: T::WHAT, found, expected: T::SCHEMA_VERSION })
        }
        None => Err(SummaryError::NoVersion { path: path.into(), what: T::WHAT }),
    }
}

fn text(path: &Path) -> Result<String, SummaryError> {
    std::fs::read_to_string(path).map_err(|source| SummaryError::Read { path: path.into(), source })
}

fn parse<T: DeserializeOwned>(path: &Path, what: &'static str, text: &str) -> Result<T, SummaryError> {
    serde_json::from_str(text).map_err(|source| SummaryError::Parse { path: path.into(), what, source })
}

/// Parse a summary's JSON text (`path` names it in errors): the version first, then the rest.
pub fn from_json<T: Versioned>(path: &Path, text: &str) -> Result<T, SummaryError> {
    check::<T>(path, parse(path, T::WHAT, text)?)?;
    parse(path, T::WHAT, text)
}

/// Read a summary file.
pub fn read<T: Versioned>(path: &Path) -> Result<T, SummaryError> {
    from_json(path, &text(path)?)
}

/// Read a file of summaries by name (`teleop compare`'s `comparison.json`): every one must have
/// this build's version.
pub fn read_map<T: Versioned>(path: &Path) -> Result<BTreeMap<String, T>, SummaryError> {
    let text = text(path)?;
    let versions: BTreeMap<String, Version> = parse(path, T::WHAT, &text)?;
    for v in versions.into_values() {
        check::<T>(path, v)?;
    }
    parse(path, T::WHAT, &text)
}

/// Write a summary (pretty JSON, a trailing newline).
pub fn write<T: Versioned>(path: &Path, summary: &T) -> std::io::Result<()> {
    crate::write_json(path, summary)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(Debug, PartialEq, Serialize, Deserialize)]
    struct S {
        schema_version: u32,
        x: f64,
    }

    impl Versioned for S {
        const WHAT: &'static str = "test summary";
        const SCHEMA_VERSION: u32 = 3;
    }

    #[test]
    fn the_version_is_checked_before_the_rest() {
        let dir = tempfile::tempdir().expect("a temp dir");
        let path = dir.path().join("summary.json");
        write(&path, &S { schema_version: 3, x: 0.1 + 0.2 }).expect("writes");
        assert_eq!(read::<S>(&path).expect("reads").x, 0.1 + 0.2, "bit-exact");
        std::fs::write(&path, r#"{"schema_version": 4, "y": "another layout"}"#).expect("writes");
        assert!(matches!(read::<S>(&path), Err(SummaryError::Version { found: 4, expected: 3, .. })));
        std::fs::write(&path, r#"{"x": 1.0}"#).expect("writes");
        assert!(matches!(read::<S>(&path), Err(SummaryError::NoVersion { .. })));
        std::fs::write(&path, "{ not json").expect("writes");
        assert!(matches!(read::<S>(&path), Err(SummaryError::Parse { .. })));
        assert!(matches!(read::<S>(&dir.path().join("absent.json")), Err(SummaryError::Read { .. })));
        std::fs::write(&path, r#"{"a": {"schema_version": 3, "x": 1.0}, "b": {"schema_version": 2, "x": 2.0}}"#)
            .expect("writes");
        assert!(matches!(read_map::<S>(&path), Err(SummaryError::Version { found: 2, .. })));
    }
}
