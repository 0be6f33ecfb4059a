//! The proxy's refusal counters, read from its `summary.json` by key path. Apart from
//! [`super::summary`] so that the proxy tests do not depend on how that module reads the rest;
//! a missing key (a proxy that does not count refusals) fails naming the file and the key.

use std::path::{Path, PathBuf};

use serde_json::Value;

/// The counters of one run of `delay-proxy`.
#[derive(Debug, Clone)]
pub struct ProxyCounts {
    path: PathBuf,
    v: Value,
}

impl ProxyCounts {
    /// `dir/summary.json`.
    pub fn of_run(dir: &Path) -> ProxyCounts {
        let path = dir.join("summary.json");
        let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("read {}: {e}", path.display()));
        let v = serde_json::from_str(&text).unwrap_or_else(|e| panic!("parse {}: {e}", path.display()));
        ProxyCounts { path, v }
    }

    #[track_caller]
    fn u64(&self, pointer: &str) -> u64 {
        self.v
            .pointer(pointer)
            .and_then(Value::as_u64)
            .unwrap_or_else(|| panic!("{} has no unsigned `{pointer}`:\n{:#}", self.path.display(), self.v))
    }

    /// Datagrams of direction `dir` (`master_to_slave`, `slave_to_master`) refused for coming
    /// from another address than the direction's node.
    #[track_caller]
    pub fn refused_source(&self, dir: &str) -> u64 {
        self.u64(&format!("/{dir}/refused_source"))
    }

    /// Refused for not verifying under the proxy's key.
    #[track_caller]
    pub fn bad_tag(&self, dir: &str) -> u64 {
        self.u64(&format!("/{dir}/bad_tag"))
    }

    /// Refused for a timestamp no real clock could produce.
    #[track_caller]
    pub fn implausible_timestamp(&self, dir: &str) -> u64 {
        self.u64(&format!("/{dir}/implausible_timestamp"))
    }

    #[track_caller]
    pub fn received(&self, dir: &str) -> u64 {
        self.u64(&format!("/{dir}/received"))
    }

    /// The proxy was given a key.
    #[track_caller]
    pub fn verifies_tags(&self) -> bool {
        self.v
            .pointer("/verifies_tags")
            .and_then(Value::as_bool)
            .unwrap_or_else(|| panic!("{} has no boolean `verifies_tags`", self.path.display()))
    }
}
