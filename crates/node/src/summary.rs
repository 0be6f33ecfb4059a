//! A node run's `summary.json`, typed. The key names and the nesting are those of the untyped
//! maps this replaces (read by `teleop report`, the tests and the scripts); two structs are
//! flattened into the top level ([`CpuUsage`] and the tick's own [`TickSummary`]), and the
//! tracking errors carry the side in their key names ([`TrackingError`]).

use std::net::SocketAddr;
use std::path::Path;

use serde::{Deserialize, Serialize};
use teleop_core::SideName;
use teleop_rt::{CpuUsage, LatencySummary, RtStatus};

use crate::endpoint::Rejections;
use crate::plausible::StateField;
use crate::watchdog::LinkState;

/// The version of [`NodeSummary`]'s layout. 2: `config` is the scenario document (every
/// controller table included).
pub const NODE_SUMMARY_SCHEMA_VERSION: u32 = 2;

/// What `summary.json` holds for a `master` or `slave` run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct NodeSummary {
    pub schema_version: u32,
    #[serde(with = "side_name")]
    pub role: SideName,
    pub scenario: String,
    pub controller: String,
    pub rate_hz: f64,
    pub duration_s: f64,
    pub tau_max_nm: f64,
    /// This run's session id (16 hex digits in the file).
    #[serde(with = "hex_u64")]
    pub session_id: u64,
    /// The bound local address.
    pub bind: SocketAddr,
    pub peer: SocketAddr,
    /// The real-time settings applied to the tick thread.
    pub rt: RtStatus,
    pub spin_us: u64,
    pub stopped_by_signal: bool,
    pub rows_written: u64,
    /// `wall_time_s`, `cpu_time_s`, `cpu_share_of_one_core` at the top level.
    #[serde(flatten)]
    pub cpu: CpuUsage,
    /// Timing, packets, tracking and link state, at the top level.
    #[serde(flatten)]
    pub tick: TickSummary,
    /// The scenario as run (flags and defaults applied, every controller table).
    pub config: toml::Table,
    /// The MCAP recording's and the live view's counts (`--mcap`, `--live`; absent without).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub recording: Option<teleop_record::mcap::RecordingSummary>,
}

impl teleop_record::Versioned for NodeSummary {
    const WHAT: &'static str = "node summary";
    const SCHEMA_VERSION: u32 = NODE_SUMMARY_SCHEMA_VERSION;
}

impl NodeSummary {
    /// Write `summary.json`.
    pub fn write(&self, path: &Path) -> std::io::Result<()> {
        teleop_record::summary::write(path, self)
    }

    /// Read a `summary.json` written by a node run, with exactly the values written; another
    /// `schema_version` is refused.
    pub fn read(path: &Path) -> Result<NodeSummary, teleop_record::SummaryError> {
        teleop_record::summary::read(path)
    }
}

/// What the tick itself measured ([`crate::NodeCore::summary`]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TickSummary {
    /// Executed ticks (deadlines skipped are not ticks).
    pub ticks: u64,
    pub tick_lateness_us: LatencySummary,
    /// Deadlines skipped.
    pub overruns: u64,
    pub packets: PacketSummary,
    pub success_rate_last_100: f64,
    /// `rms_error_{side}_rad` and `max_error_{side}_rad`.
    #[serde(flatten)]
    pub tracking_error: TrackingError,
    pub max_abs_torque_nm: Vec<f64>,
    pub saturated_fraction: f64,
    pub dropped_rows: u64,
    pub dropped_log_events: u64,
    pub plant_failed: bool,
    /// Set when the node's own plant left the plausibility bounds (`[plausibility]`): the first
    /// such tick, joint and value. From that tick on the node is safe for the rest of the run.
    /// `null` otherwise (and in files written before it existed).
    #[serde(default)]
    pub own_state_implausible: Option<OwnStateImplausible>,
    pub link: LinkSummary,
    pub final_link_state: LinkState,
    /// The wave channel's accounts at this receiver at the end of the run (wave controller only).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub wave_channel: Option<WaveChannel>,
    /// The external plant's bridge (PLANT-BRIDGE.md, "Counters"); absent with the built-in
    /// plant.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub plant: Option<crate::plant::PlantSummary>,
}

/// A wave node's channel accounts per joint (J) at the end of the run. Two directions meet here:
/// `e_sent_j` is this node's outgoing direction, the other three its incoming one.
///
/// - `e_sent_j`: `E_sent = sum 1/2 u^2 dt` of the waves this node sent (what its datagrams
///   claimed, the last one through its last tick);
/// - `peer_e_sent_j`: the credit, what the peer's datagrams claimed it had sent (the claim of the
///   newest one taken, plus the last claims of the peer's earlier sessions);
/// - `e_recv_j`: `E_recv = sum 1/2 y^2 dt` of the incoming waves this node used (after the rate
///   gain and the energy guard);
/// - `reservoir_j`: the guard's reservoir, `peer_e_sent_j - e_recv_j`.
///
/// The guard promises `e_recv_j <= peer_e_sent_j` (reservoir `>= 0`); this node's `e_recv_j` and
/// its own `e_sent_j` are of opposite directions and need not compare (a master that pushes
/// sends more than it receives). Compare a node's `e_recv_j` with the *peer's* `e_sent_j`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct WaveChannel {
    pub e_sent_j: Vec<f64>,
    /// Empty in files written before it existed.
    #[serde(default)]
    pub peer_e_sent_j: Vec<f64>,
    pub e_recv_j: Vec<f64>,
    pub reservoir_j: Vec<f64>,
    /// The largest wave per joint a genuine sender sends (sqrt(W)): this node's outgoing waves
    /// saturate there, and an incoming one beyond it is `implausible` (`null` in files written
    /// before it existed, or unbounded).
    #[serde(default)]
    pub wave_bound: Option<f64>,
}

/// The node's own joint state outside the plausibility bounds (`own_state_implausible`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct OwnStateImplausible {
    pub tick: u64,
    /// `tick` times the period.
    pub t_s: f64,
    /// 1-based joint number.
    pub joint: usize,
    /// `q` (a position, rad) or `qd` (a velocity, rad/s).
    pub field: StateField,
    /// The value (`null` when it is not finite).
    pub value: Option<f64>,
}

/// The delayed tracking error per joint over the second half of the run, under the keys of the
/// node's side: `rms_error_master_rad`/`max_error_master_rad` for the master, `..._slave_rad`
/// for the slave (the names `teleop sim` uses for the same quantities).
///
/// An untagged enum flattened into the summary: exactly one side's pair is written, and reading
/// picks the variant by the keys present, so a summary cannot hold both or neither.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum TrackingError {
    Master { rms_error_master_rad: Vec<f64>, max_error_master_rad: Vec<f64> },
    Slave { rms_error_slave_rad: Vec<f64>, max_error_slave_rad: Vec<f64> },
}

impl TrackingError {
    pub fn new(side: SideName, rms_rad: Vec<f64>, max_rad: Vec<f64>) -> Self {
        match side {
            SideName::Master => TrackingError::Master { rms_error_master_rad: rms_rad, max_error_master_rad: max_rad },
            SideName::Slave => TrackingError::Slave { rms_error_slave_rad: rms_rad, max_error_slave_rad: max_rad },
        }
    }

    pub fn side(&self) -> SideName {
        match self {
            TrackingError::Master { .. } => SideName::Master,
            TrackingError::Slave { .. } => SideName::Slave,
        }
    }

    /// RMS per joint (rad).
    pub fn rms_rad(&self) -> &[f64] {
        match self {
            TrackingError::Master { rms_error_master_rad: r, .. }
            | TrackingError::Slave { rms_error_slave_rad: r, .. } => r,
        }
    }

    /// Largest absolute value per joint (rad).
    pub fn max_rad(&self) -> &[f64] {
        match self {
            TrackingError::Master { max_error_master_rad: m, .. }
            | TrackingError::Slave { max_error_slave_rad: m, .. } => m,
        }
    }
}

/// The link's datagram counters (`packets`), over every peer session.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct PacketSummary {
    pub sent: u64,
    pub send_errors: u64,
    /// Distinct sequence numbers accepted.
    pub received: u64,
    /// Sequence numbers never received between the first and the newest of each session.
    pub lost: u64,
    pub duplicate: u64,
    pub reordered: u64,
    /// Datagrams heard before any peer session was adopted, from a session that had not yet
    /// proved it heard this run (the session handshake: not used, not a rejection; 0 in files
    /// written before it existed).
    #[serde(default)]
    pub handshake: u64,
    /// All rejections; `rejected_by_reason` splits them.
    pub rejected: u64,
    pub rejected_by_reason: Rejections,
    pub peer_sessions_seen: u64,
    /// A key was configured.
    pub authenticated: bool,
    /// Datagrams the kernel dropped at this node's socket because its receive buffer was full
    /// (`/proc/net/udp`'s `drops` at the end of the run; `null` where the kernel does not say,
    /// and in files written before it existed). These never reached the node's checks.
    #[serde(default)]
    pub kernel_drops: Option<u64>,
}

/// The watchdog's record (`link`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LinkSummary {
    pub states: PerState<StateSummary>,
    /// All transitions made (only the first [`crate::watchdog::KEPT_TRANSITIONS`] are listed).
    pub transitions: u64,
    pub first_transitions: Vec<TransitionRecord>,
}

/// One value per link state, keyed by the state's name.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct PerState<T> {
    pub tracking: T,
    pub hold: T,
    pub safe: T,
    pub recovering: T,
}

impl<T> PerState<T> {
    pub fn get(&self, s: LinkState) -> &T {
        match s {
            LinkState::Tracking => &self.tracking,
            LinkState::Hold => &self.hold,
            LinkState::Safe => &self.safe,
            LinkState::Recovering => &self.recovering,
        }
    }

    /// Built from a function of the state.
    pub fn from_fn(mut f: impl FnMut(LinkState) -> T) -> Self {
        PerState {
            tracking: f(LinkState::Tracking),
            hold: f(LinkState::Hold),
            safe: f(LinkState::Safe),
            recovering: f(LinkState::Recovering),
        }
    }
}

/// Time spent in one link state.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct StateSummary {
    pub ticks: u64,
    pub seconds: f64,
    /// Times the state was entered (tracking counts the start).
    pub entries: u64,
}

/// One watchdog transition.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct TransitionRecord {
    pub tick: u64,
    /// `tick` times the period.
    pub t_s: f64,
    pub from: LinkState,
    pub to: LinkState,
}

/// [`SideName`] as `"master"` / `"slave"`.
mod side_name {
    use serde::{Deserialize, Deserializer, Serializer};
    use teleop_core::SideName;

    pub fn serialize<S: Serializer>(side: &SideName, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(side.as_str())
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<SideName, D::Error> {
        let name = String::deserialize(d)?;
        SideName::BOTH
            .into_iter()
            .find(|s| s.as_str() == name)
            .ok_or_else(|| serde::de::Error::unknown_variant(&name, &["master", "slave"]))
    }
}

/// A `u64` as 16 lower-case hex digits (session ids, as in the logs).
mod hex_u64 {
    use serde::{Deserialize, Deserializer, Serializer};

    pub fn serialize<S: Serializer>(v: &u64, s: S) -> Result<S::Ok, S::Error> {
        s.collect_str(&format_args!("{v:016x}"))
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<u64, D::Error> {
        let text = String::deserialize(d)?;
        u64::from_str_radix(&text, 16).map_err(serde::de::Error::custom)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::endpoint::Reject;

    fn config() -> toml::Table {
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs/comparison.toml");
        teleop_scenario::Scenario::load(&path).expect("the shipped scenario loads").document
    }

    fn summary(role: SideName) -> NodeSummary {
        let rejected_by_reason = Rejections { bad_tag: 3, replay: 2, ..Rejections::default() };
        NodeSummary {
            schema_version: NODE_SUMMARY_SCHEMA_VERSION,
            role,
            scenario: "comparison".into(),
            controller: "paper".into(),
            rate_hz: 500.0,
            duration_s: 20.0,
            tau_max_nm: 0.6,
            session_id: 0x00c0_ffee_0000_0042,
            bind: "127.0.0.1:47100".parse().expect("address"),
            peer: "127.0.0.1:47200".parse().expect("address"),
            rt: RtStatus { priority: 80, warnings: vec!["no SCHED_FIFO".into()], ..RtStatus::default() },
            spin_us: 100,
            stopped_by_signal: false,
            rows_written: 10_000,
            cpu: CpuUsage { wall_time_s: 20.5, cpu_time_s: 2.25, cpu_share_of_one_core: 2.25 / 20.5 },
            tick: TickSummary {
                ticks: 10_000,
                tick_lateness_us: LatencySummary { p50: 1.5, p99: 51.0, p999: 112.25, max: 2070.0, count: 10_000 },
                overruns: 1,
                packets: PacketSummary {
                    kernel_drops: Some(0),
                    sent: 10_000,
                    send_errors: 0,
                    received: 9_911,
                    lost: 4,
                    duplicate: 1,
                    reordered: 7,
                    handshake: 3,
                    rejected: 5,
                    rejected_by_reason,
                    peer_sessions_seen: 2,
                    authenticated: true,
                },
                success_rate_last_100: 0.99,
                tracking_error: TrackingError::new(role, vec![0.01, 0.02, 0.03], vec![0.1, 0.2, 0.3]),
                max_abs_torque_nm: vec![0.5, 0.6, 0.4],
                saturated_fraction: 0.125,
                dropped_rows: 0,
                dropped_log_events: 0,
                plant_failed: false,
                wave_channel: None,
                plant: match role {
                    SideName::Master => None,
                    SideName::Slave => Some(crate::plant::PlantSummary {
                        kind: "external".into(),
                        address: "127.0.0.1:9870".into(),
                        counters: teleop_bridge::Counters {
                            hellos_sent: 2,
                            commands_sent: 10_000,
                            replies: 9_990,
                            missing: 9,
                            late: 8,
                            losses: 1,
                            recoveries: 1,
                            ..Default::default()
                        },
                        round_trip_us: LatencySummary { p50: 80.5, p99: 310.0, p999: 900.0, max: 1700.0, count: 9_990 },
                        final_phase: "running".into(),
                        queue_dropped: 0,
                        send_errors: 3,
                        encode_errors: 0,
                    }),
                },
                own_state_implausible: match role {
                    SideName::Master => None,
                    SideName::Slave => Some(OwnStateImplausible {
                        tick: 9_000,
                        t_s: 18.0,
                        joint: 2,
                        field: StateField::Qd,
                        value: Some(-25.5),
                    }),
                },
                link: LinkSummary {
                    states: PerState {
                        tracking: StateSummary { ticks: 9_800, seconds: 19.6, entries: 2 },
                        hold: StateSummary { ticks: 75, seconds: 0.15, entries: 1 },
                        safe: StateSummary { ticks: 100, seconds: 0.2, entries: 1 },
                        recovering: StateSummary { ticks: 25, seconds: 0.05, entries: 1 },
                    },
                    transitions: 4,
                    first_transitions: vec![TransitionRecord {
                        tick: 125,
                        t_s: 0.25,
                        from: LinkState::Tracking,
                        to: LinkState::Hold,
                    }],
                },
                final_link_state: LinkState::Tracking,
            },
            config: config(),
            recording: None,
        }
    }

    #[test]
    fn keeps_the_key_paths_and_round_trips() {
        for role in SideName::BOTH {
            let s = summary(role);
            let text = serde_json::to_string_pretty(&s).expect("serializes");
            let v: serde_json::Value = serde_json::from_str(&text).expect("is JSON");
            assert_eq!(v["schema_version"], NODE_SUMMARY_SCHEMA_VERSION);
            assert_eq!(v["role"], role.as_str());
            assert_eq!(v["session_id"], "00c0ffee00000042");
            assert_eq!(v["bind"], "127.0.0.1:47100");
            assert_eq!(v["wall_time_s"], 20.5);
            assert_eq!(v["cpu_time_s"], 2.25);
            assert!(v.get("cpu").is_none() && v.get("tick").is_none(), "flattened");
            assert_eq!(v["ticks"], 10_000);
            assert_eq!(v["tick_lateness_us"]["p999"], 112.25);
            assert_eq!(v["packets"]["received"], 9_911);
            assert_eq!(v["packets"]["rejected_by_reason"]["bad_tag"], 3);
            assert_eq!(v["packets"]["rejected_by_reason"]["replay"], 2);
            assert_eq!(v["packets"]["rejected_by_reason"].as_object().expect("map").len(), Reject::ALL.len());
            assert_eq!(v["packets"]["handshake"], 3);
            match role {
                SideName::Master => assert!(v["own_state_implausible"].is_null()),
                SideName::Slave => {
                    let o = &v["own_state_implausible"];
                    assert_eq!(
                        (&o["tick"], &o["joint"], &o["field"], &o["value"]),
                        (&9_000.into(), &2.into(), &"qd".into(), &(-25.5).into())
                    );
                }
            }
            assert_eq!(v["link"]["states"]["safe"]["seconds"], 0.2);
            assert_eq!(v["link"]["states"]["hold"]["ticks"], 75);
            assert_eq!(v["link"]["first_transitions"][0]["to"], "hold");
            assert_eq!(v["link"]["first_transitions"][0]["t_s"], 0.25);
            assert_eq!(v["final_link_state"], "tracking");
            assert_eq!(v["rt"]["priority"], 80);
            assert_eq!(v["config"]["name"], s.config["name"].as_str().expect("a name"));
            assert!(v["config"]["paper"]["master"]["k1"].is_number(), "controller tables are echoed");
            let (mine, other) = (role.as_str(), role.other().as_str());
            assert_eq!(v[format!("rms_error_{mine}_rad")][2], 0.03);
            assert_eq!(v[format!("max_error_{mine}_rad")][0], 0.1);
            assert!(v.get(format!("rms_error_{other}_rad")).is_none());
            assert!(v.get(format!("max_error_{other}_rad")).is_none());

            let back: NodeSummary =
                teleop_record::summary::from_json(Path::new("summary.json"), &text).expect("deserializes");
            assert_eq!(back, s);
            assert_eq!(back.tick.tracking_error.side(), role);
            assert_eq!(back.tick.tracking_error.rms_rad(), &[0.01, 0.02, 0.03]);
            assert_eq!(back.tick.tracking_error.max_rad(), &[0.1, 0.2, 0.3]);
        }
    }

    #[test]
    fn written_and_read_back_from_a_file() {
        let dir = std::env::temp_dir().join(format!("teleop-node-summary-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("temp dir");
        let path = dir.join("summary.json");
        let s = summary(SideName::Slave);
        s.write(&path).expect("writes");
        assert_eq!(NodeSummary::read(&path).expect("reads"), s);
        let mut newer = s.clone();
        newer.schema_version = NODE_SUMMARY_SCHEMA_VERSION + 1;
        newer.write(&path).expect("writes");
        let found = u64::from(NODE_SUMMARY_SCHEMA_VERSION + 1);
        assert!(
            matches!(NodeSummary::read(&path), Err(teleop_record::SummaryError::Version { found: f, .. }) if f == found)
        );
        std::fs::write(&path, r#"{"schema_version": 2}"#).expect("writes");
        assert!(matches!(NodeSummary::read(&path), Err(teleop_record::SummaryError::Parse { .. })));
        std::fs::remove_dir_all(&dir).expect("clean up");
    }

    #[test]
    fn every_key_is_one_of_todays() {
        // The top-level keys of a node's summary.json before it was typed, and those added
        // since (`own_state_implausible`; `packets.handshake`).
        let expected = [
            "bind",
            "config",
            "controller",
            "cpu_share_of_one_core",
            "cpu_time_s",
            "dropped_log_events",
            "dropped_rows",
            "duration_s",
            "final_link_state",
            "link",
            "max_abs_torque_nm",
            "max_error_slave_rad",
            "overruns",
            "own_state_implausible",
            "packets",
            "peer",
            "plant",
            "plant_failed",
            "rate_hz",
            "rms_error_slave_rad",
            "role",
            "rows_written",
            "rt",
            "saturated_fraction",
            "scenario",
            "session_id",
            "spin_us",
            "stopped_by_signal",
            "success_rate_last_100",
            "tau_max_nm",
            "tick_lateness_us",
            "ticks",
            "wall_time_s",
        ];
        let v = serde_json::to_value(summary(SideName::Slave)).expect("serializes");
        let mut keys: Vec<&str> = v.as_object().expect("map").keys().map(String::as_str).collect();
        keys.retain(|k| *k != "schema_version");
        keys.sort_unstable();
        assert_eq!(keys, expected);
        let mut packets: Vec<&str> = v["packets"].as_object().expect("map").keys().map(String::as_str).collect();
        packets.sort_unstable();
        assert_eq!(
            packets,
            [
                "authenticated",
                "duplicate",
                "handshake",
                "kernel_drops",
                "lost",
                "peer_sessions_seen",
                "received",
                "rejected",
                "rejected_by_reason",
                "reordered",
                "send_errors",
                "sent"
            ]
        );
    }

    #[test]
    fn a_summary_written_before_the_link_v2_fields_reads() {
        let mut v = serde_json::to_value(summary(SideName::Slave)).expect("serializes");
        v.as_object_mut().expect("map").remove("own_state_implausible");
        let p = v["packets"].as_object_mut().expect("map");
        p.remove("handshake");
        let r = p["rejected_by_reason"].as_object_mut().expect("map");
        for new in ["old_version", "unexpected_tag", "implausible", "unproven_session", "sequence_jump"] {
            r.remove(new).expect("present");
        }
        let back: NodeSummary = serde_json::from_value(v).expect("reads");
        assert_eq!((back.tick.packets.handshake, back.tick.own_state_implausible), (0, None));
        assert_eq!(back.tick.packets.rejected_by_reason.bad_tag, 3);
    }

    #[test]
    fn a_summary_with_neither_or_a_bad_role_is_refused() {
        let mut v = serde_json::to_value(summary(SideName::Master)).expect("serializes");
        let m = v.as_object_mut().expect("map");
        m.remove("rms_error_master_rad");
        assert!(serde_json::from_value::<NodeSummary>(v.clone()).is_err(), "no tracking error");
        let mut v = serde_json::to_value(summary(SideName::Master)).expect("serializes");
        v["role"] = "observer".into();
        assert!(serde_json::from_value::<NodeSummary>(v).is_err(), "unknown role");
    }
}
