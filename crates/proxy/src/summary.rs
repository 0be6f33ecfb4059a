//! The proxy's `summary.json`, typed. Key names and nesting are those the readers use
//! (`teleop report`, the tests, `scripts/bench-realtime.sh`): e.g.
//! `master_to_slave.dropped_by_impairment`, `slave_to_master.release_error_us.p99`,
//! `master_to_slave.applied_minus_profile_us.p99`.

use std::net::SocketAddr;
use std::path::Path;

use serde::{Deserialize, Serialize};
use teleop_rt::{CpuUsage, LatencySummary, RtStatus};

use crate::forward::{EgressStats, IngressCounts};
use crate::impair::Impairments;

/// The version of [`ProxySummary`]'s layout; bumped when a key changes meaning or goes away.
pub const SCHEMA_VERSION: u32 = 2;

/// Which process wrote a summary: always `"proxy"` here.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ProxyRole {
    Proxy,
}

/// `summary.json` of a `delay-proxy` run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ProxySummary {
    /// [`SCHEMA_VERSION`].
    pub schema_version: u32,
    pub role: ProxyRole,
    pub master_to_slave: DirectionSummary,
    pub slave_to_master: DirectionSummary,
    /// The delay profiles, described.
    pub profiles: ProfileNames,
    pub impairments: ImpairmentSettings,
    /// Rows written to `packets.csv`.
    pub packets_logged: u64,
    /// Rows the packet log could not keep up with (dropped, not waited for).
    pub log_rows_dropped: u64,
    pub spin_us: u64,
    /// The real-time settings the scheduler thread got.
    pub rt: RtStatus,
    pub listen_master: SocketAddr,
    pub listen_slave: SocketAddr,
    pub master: SocketAddr,
    pub slave: SocketAddr,
    /// The only source `listen_master` takes datagrams from (`--accept-master-from`, default
    /// `master`).
    pub accept_master_from: SocketAddr,
    /// The only source `listen_slave` takes datagrams from (`--accept-slave-from`, default `slave`).
    pub accept_slave_from: SocketAddr,
    /// A key was given (`--key-file`): only datagrams that verify under it were forwarded.
    pub verifies_tags: bool,
    /// `wall_time_s`, `cpu_time_s`, `cpu_share_of_one_core` at the top level.
    #[serde(flatten)]
    pub cpu: CpuUsage,
    /// The MCAP recording's and the live view's counts (`--mcap`, `--live`; absent without).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub recording: Option<teleop_record::mcap::RecordingSummary>,
}

impl teleop_record::Versioned for ProxySummary {
    const WHAT: &'static str = "proxy summary";
    const SCHEMA_VERSION: u32 = SCHEMA_VERSION;
}

impl ProxySummary {
    /// Write `summary.json`.
    pub fn write(&self, path: &Path) -> std::io::Result<()> {
        teleop_record::summary::write(path, self)
    }

    /// Read a `summary.json` written by a proxy run, with exactly the values written. The
    /// `schema_version` is checked before the rest, so that another layout is reported as such
    /// rather than as a missing key.
    pub fn read(path: &Path) -> Result<ProxySummary, teleop_record::SummaryError> {
        teleop_record::summary::read(path)
    }
}

/// What became of one direction's datagrams.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct DirectionSummary {
    pub received: u64,
    pub dropped_by_impairment: u64,
    pub duplicated_by_impairment: u64,
    /// Refused: without a key, a header that could not be read (with a key such datagrams are
    /// `bad_tag`).
    pub unparsed_header: u64,
    /// Refused: from another address than the direction's node (counted in `received`).
    pub refused_source: u64,
    /// Refused: did not verify under the proxy's key (only with `--key-file`).
    pub bad_tag: u64,
    /// Forwarded with the send time taken at arrival instead of the session's estimate, for any
    /// of the three reasons below (see PROTOCOL.md, the delay proxy's send-time mapping).
    pub mapped_on_arrival: u64,
    /// Of those: the session was in probation (its first second, or its samples contradicted
    /// each other).
    pub probation: u64,
    /// Of those: the session was not tracked (both slots held by live sessions).
    pub untracked_session: u64,
    /// Of those: a timestamp no real clock could produce (not admitted to the estimate).
    pub implausible_timestamp: u64,
    pub forwarded: u64,
    pub send_errors: u64,
    /// `actual - scheduled` release instant.
    pub release_error_us: LatencySummary,
    /// `|applied delay - T(actual)|`.
    pub applied_minus_profile_us: LatencySummary,
    /// The mean of `applied delay - T(actual)`, signed.
    pub applied_minus_profile_signed_mean_us: f64,
}

impl DirectionSummary {
    /// From the ingress counters and the release statistics of one direction.
    pub fn new(counts: IngressCounts, stats: &EgressStats) -> Self {
        DirectionSummary {
            received: counts.received,
            dropped_by_impairment: counts.dropped,
            duplicated_by_impairment: counts.duplicated,
            unparsed_header: counts.unparsed,
            refused_source: counts.refused_source,
            bad_tag: counts.bad_tag,
            mapped_on_arrival: counts.mapped_on_arrival,
            probation: counts.probation,
            untracked_session: counts.untracked_session,
            implausible_timestamp: counts.implausible_timestamp,
            forwarded: stats.forwarded,
            send_errors: stats.send_errors,
            release_error_us: stats.release_error().summary(),
            applied_minus_profile_us: stats.applied_minus_profile().summary(),
            applied_minus_profile_signed_mean_us: stats.applied_minus_profile_signed_mean_us(),
        }
    }
}

/// The delay profiles as [`teleop_core::delay::DelayProfile::describe`] puts them.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct ProfileNames {
    pub master_to_slave: String,
    pub slave_to_master: String,
}

/// The impairment settings per direction, and the seed.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ImpairmentSettings {
    pub master_to_slave: Impairments,
    pub slave_to_master: Impairments,
    pub seed: u64,
}

#[cfg(test)]
mod tests {
    use super::*;
    use teleop_record::SummaryError;

    fn latency(base: f64) -> LatencySummary {
        LatencySummary { p50: base, p99: base * 2.0, p999: base * 4.0, max: base * 8.0, count: 1000 }
    }

    fn direction(k: u64) -> DirectionSummary {
        DirectionSummary {
            received: 1000 + k,
            dropped_by_impairment: 50 + k,
            duplicated_by_impairment: 3 + k,
            unparsed_header: k,
            refused_source: 10 + k,
            bad_tag: 20 + k,
            mapped_on_arrival: 600 + k,
            probation: 500,
            untracked_session: 96,
            implausible_timestamp: 4 + k,
            forwarded: 953,
            send_errors: 0,
            release_error_us: latency(1.5 + k as f64),
            applied_minus_profile_us: latency(2.25 + k as f64),
            applied_minus_profile_signed_mean_us: -0.5,
        }
    }

    fn sample() -> ProxySummary {
        ProxySummary {
            schema_version: SCHEMA_VERSION,
            role: ProxyRole::Proxy,
            master_to_slave: direction(0),
            slave_to_master: direction(1),
            profiles: ProfileNames {
                master_to_slave: "0.6 sin^2(1 t) s".into(),
                slave_to_master: "0.4 cos^2(2 t) s".into(),
            },
            impairments: ImpairmentSettings {
                master_to_slave: Impairments { loss: 0.25, burst_loss: 50, burst_start: 1000, ..Default::default() },
                slave_to_master: Impairments { duplicate: 0.5, jitter_us: 100.0, ..Default::default() },
                seed: 7,
            },
            packets_logged: 1906,
            log_rows_dropped: 0,
            spin_us: 40,
            rt: RtStatus { sched_fifo: true, priority: 85, warnings: vec!["no mlockall".into()], ..Default::default() },
            listen_master: "127.0.0.1:47102".parse().expect("address"),
            listen_slave: "127.0.0.1:47103".parse().expect("address"),
            master: "127.0.0.1:47100".parse().expect("address"),
            slave: "127.0.0.1:47101".parse().expect("address"),
            accept_master_from: "127.0.0.1:47100".parse().expect("address"),
            accept_slave_from: "10.77.0.2:47101".parse().expect("address"),
            verifies_tags: true,
            cpu: CpuUsage { wall_time_s: 10.5, cpu_time_s: 1.25, cpu_share_of_one_core: 0.125 },
            recording: None,
        }
    }

    fn keys(v: &serde_json::Value) -> Vec<&str> {
        let mut k: Vec<&str> = v.as_object().expect("an object").keys().map(String::as_str).collect();
        k.sort_unstable();
        k
    }

    #[test]
    fn summary_keeps_the_key_paths_and_round_trips() {
        let s = sample();
        let v = serde_json::to_value(&s).expect("serializes");
        // The paths the readers use.
        assert_eq!(v.pointer("/schema_version"), Some(&serde_json::json!(SCHEMA_VERSION)));
        assert_eq!(v.pointer("/role"), Some(&serde_json::json!("proxy")));
        assert_eq!(v.pointer("/master_to_slave/dropped_by_impairment"), Some(&serde_json::json!(50)));
        assert_eq!(v.pointer("/master_to_slave/forwarded"), Some(&serde_json::json!(953)));
        assert_eq!(v.pointer("/slave_to_master/release_error_us/p99"), Some(&serde_json::json!(5.0)));
        assert_eq!(v.pointer("/master_to_slave/release_error_us/p50"), Some(&serde_json::json!(1.5)));
        assert_eq!(v.pointer("/master_to_slave/applied_minus_profile_us/p99"), Some(&serde_json::json!(4.5)));
        assert_eq!(v.pointer("/slave_to_master/applied_minus_profile_us/max"), Some(&serde_json::json!(26.0)));
        assert_eq!(v.pointer("/master_to_slave/applied_minus_profile_signed_mean_us"), Some(&serde_json::json!(-0.5)));
        assert_eq!(v.pointer("/profiles/slave_to_master"), Some(&serde_json::json!("0.4 cos^2(2 t) s")));
        assert_eq!(v.pointer("/impairments/seed"), Some(&serde_json::json!(7)));
        assert_eq!(v.pointer("/impairments/master_to_slave/burst_loss"), Some(&serde_json::json!(50)));
        assert_eq!(v.pointer("/impairments/slave_to_master/jitter_us"), Some(&serde_json::json!(100.0)));
        assert_eq!(v.pointer("/rt/priority"), Some(&serde_json::json!(85)));
        assert_eq!(v.pointer("/listen_master"), Some(&serde_json::json!("127.0.0.1:47102")));
        assert_eq!(v.pointer("/slave"), Some(&serde_json::json!("127.0.0.1:47101")));
        assert_eq!(v.pointer("/accept_slave_from"), Some(&serde_json::json!("10.77.0.2:47101")));
        assert_eq!(v.pointer("/verifies_tags"), Some(&serde_json::json!(true)));
        assert_eq!(v.pointer("/master_to_slave/refused_source"), Some(&serde_json::json!(10)));
        assert_eq!(v.pointer("/slave_to_master/bad_tag"), Some(&serde_json::json!(21)));
        assert_eq!(v.pointer("/master_to_slave/implausible_timestamp"), Some(&serde_json::json!(4)));
        // The CPU meter is flattened into the top level.
        assert_eq!(v.pointer("/cpu_share_of_one_core"), Some(&serde_json::json!(0.125)));
        // Exactly these keys, no more.
        assert_eq!(
            keys(&v),
            [
                "accept_master_from",
                "accept_slave_from",
                "cpu_share_of_one_core",
                "cpu_time_s",
                "impairments",
                "listen_master",
                "listen_slave",
                "log_rows_dropped",
                "master",
                "master_to_slave",
                "packets_logged",
                "profiles",
                "role",
                "rt",
                "schema_version",
                "slave",
                "slave_to_master",
                "spin_us",
                "verifies_tags",
                "wall_time_s",
            ]
        );
        assert_eq!(
            keys(&v["slave_to_master"]),
            [
                "applied_minus_profile_signed_mean_us",
                "applied_minus_profile_us",
                "bad_tag",
                "dropped_by_impairment",
                "duplicated_by_impairment",
                "forwarded",
                "implausible_timestamp",
                "mapped_on_arrival",
                "probation",
                "received",
                "refused_source",
                "release_error_us",
                "send_errors",
                "unparsed_header",
                "untracked_session",
            ]
        );
        assert_eq!(keys(&v["master_to_slave"]["release_error_us"]), ["count", "max", "p50", "p99", "p999"]);
        assert_eq!(keys(&v["impairments"]), ["master_to_slave", "seed", "slave_to_master"]);
        assert_eq!(keys(&v["profiles"]), ["master_to_slave", "slave_to_master"]);
        // And back, through the text a file holds.
        let text = serde_json::to_string_pretty(&s).expect("serializes");
        let back: ProxySummary = serde_json::from_str(&text).expect("deserializes");
        assert_eq!(back, s);
    }

    #[test]
    fn written_and_read_back_from_a_file() {
        let dir = std::env::temp_dir().join(format!("teleop-proxy-summary-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("temp dir");
        let path = dir.join("summary.json");
        let s = sample();
        s.write(&path).expect("writes");
        assert_eq!(ProxySummary::read(&path).expect("reads"), s);
        // Another version is reported as such, even when the rest no longer parses.
        let mut v = serde_json::to_value(&s).expect("serializes");
        v["schema_version"] = serde_json::json!(1);
        v.as_object_mut().expect("map").remove("master_to_slave");
        std::fs::write(&path, v.to_string()).expect("writes");
        let e = ProxySummary::read(&path).expect_err("version 1");
        assert!(matches!(e, SummaryError::Version { found: 1, .. }), "{e}");
        assert!(e.to_string().starts_with(&format!("{}: proxy summary schema version 1", path.display())), "{e}");
        std::fs::write(&path, "{\"role\": \"proxy\"}").expect("writes");
        assert!(matches!(ProxySummary::read(&path), Err(SummaryError::NoVersion { .. })));
        std::fs::write(&path, format!("{{\"schema_version\": {SCHEMA_VERSION}}}")).expect("writes");
        let e = ProxySummary::read(&path).expect_err("no fields");
        assert!(matches!(e, SummaryError::Parse { .. }), "{e}");
        assert!(e.to_string().contains("not a proxy summary"), "{e}");
        std::fs::write(&path, "not json").expect("writes");
        assert!(matches!(ProxySummary::read(&path), Err(SummaryError::Parse { .. })));
        std::fs::remove_dir_all(&dir).expect("clean up");
        assert!(matches!(ProxySummary::read(&path), Err(SummaryError::Read { .. })));
    }

    #[test]
    fn a_summary_of_another_role_is_refused() {
        let mut v = serde_json::to_value(sample()).expect("serializes");
        v["role"] = serde_json::json!("master");
        assert!(serde_json::from_value::<ProxySummary>(v).is_err());
    }
}
