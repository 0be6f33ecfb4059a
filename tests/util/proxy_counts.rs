//! The proxy's refusal counters, from its typed `summary.json` (`teleop_proxy::ProxySummary`),
//! by direction name.

use std::path::Path;

use teleop_proxy::{DirectionSummary, ProxySummary};

/// The counters of one run of `delay-proxy`.
#[derive(Debug, Clone)]
pub struct ProxyCounts(ProxySummary);

impl ProxyCounts {
    /// `dir/summary.json`.
    pub fn of_run(dir: &Path) -> ProxyCounts {
        ProxyCounts(ProxySummary::read(&dir.join("summary.json")).unwrap_or_else(|e| panic!("{e}")))
    }

    /// `master_to_slave` or `slave_to_master`.
    #[track_caller]
    fn direction(&self, dir: &str) -> &DirectionSummary {
        match dir {
            "master_to_slave" => &self.0.master_to_slave,
            "slave_to_master" => &self.0.slave_to_master,
            other => panic!("no direction {other:?}"),
        }
    }

    /// Datagrams of direction `dir` (`master_to_slave`, `slave_to_master`) refused for coming
    /// from another address than the direction's node.
    #[track_caller]
    pub fn refused_source(&self, dir: &str) -> u64 {
        self.direction(dir).refused_source
    }

    /// Refused for not verifying under the proxy's key.
    #[track_caller]
    pub fn bad_tag(&self, dir: &str) -> u64 {
        self.direction(dir).bad_tag
    }

    /// Refused by a keyless proxy: from the direction's node, but no readable header.
    #[track_caller]
    pub fn unparsed_header(&self, dir: &str) -> u64 {
        self.direction(dir).unparsed_header
    }

    /// Forwarded mapped at arrival for a timestamp no real clock could produce.
    #[track_caller]
    pub fn implausible_timestamp(&self, dir: &str) -> u64 {
        self.direction(dir).implausible_timestamp
    }

    /// Forwarded mapped at arrival: its session was not tracked (both slots held by live ones).
    #[track_caller]
    pub fn untracked_session(&self, dir: &str) -> u64 {
        self.direction(dir).untracked_session
    }

    #[track_caller]
    pub fn received(&self, dir: &str) -> u64 {
        self.direction(dir).received
    }

    /// The proxy was given a key.
    pub fn verifies_tags(&self) -> bool {
        self.0.verifies_tags
    }
}
