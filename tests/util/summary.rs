//! Every `summary.json` the tests read, through the runs' own typed summaries
//! ([`teleop_sim::Summary`], [`teleop_node::NodeSummary`], [`teleop_proxy::ProxySummary`]), so
//! that a renamed key fails to compile here rather than at run time. A file that is missing,
//! does not parse or has another `schema_version` panics naming the file; so does a side, link
//! state, rejection reason or direction given by a name that names none.

use std::ops::Deref;
use std::path::{Path, PathBuf};

use serde_json::Value;
use teleop_node::watchdog::LinkState;
use teleop_node::{Reject, TickSummary};
use teleop_proxy::DirectionSummary;
use teleop_sim::PerSide;

/// The Euclidean norm of a per-joint vector.
pub fn norm(v: &[f64]) -> f64 {
    v.iter().map(|x| x * x).sum::<f64>().sqrt()
}

/// A summary as pretty-printed JSON (`serde_json::to_string_pretty`) after `path`, for messages.
fn show(f: &mut std::fmt::Formatter<'_>, path: &Path, json: serde_json::Result<String>) -> std::fmt::Result {
    write!(f, "{}: {}", path.display(), json.map_err(|_| std::fmt::Error)?)
}

/// The `summary.json` of `teleop sim` (or one controller's part of `comparison.json`); its
/// fields are read directly (`Deref`).
#[derive(Debug, Clone)]
pub struct SimSummary {
    path: PathBuf,
    summary: teleop_sim::Summary,
}

impl Deref for SimSummary {
    type Target = teleop_sim::Summary;

    fn deref(&self) -> &teleop_sim::Summary {
        &self.summary
    }
}

impl SimSummary {
    /// `dir/summary.json`.
    pub fn of_run(dir: &Path) -> SimSummary {
        let path = dir.join("summary.json");
        let summary = teleop_sim::Summary::read(&path).unwrap_or_else(|e| panic!("{e}"));
        SimSummary { path, summary }
    }

    /// The summary as JSON (the layout `summary.json` has).
    fn json(&self) -> Value {
        serde_json::to_value(&self.summary).unwrap_or_else(|e| panic!("{}: serialize: {e}", self.path.display()))
    }

    /// True when the summary writes a value at the dotted path.
    pub fn has(&self, dotted: &str) -> bool {
        let json = self.json();
        dotted.split('.').try_fold(&json, |v, k| v.get(k)).is_some()
    }

    /// A top-level metric as JSON (a number, an array, a per-side object, or null).
    pub fn metric(&self, key: &str) -> Option<Value> {
        self.json().get(key).cloned()
    }

    /// RMS tracking error of `side` (`master` or `slave`), per joint.
    pub fn rms_error(&self, side: &str) -> Vec<f64> {
        let s = &self.summary;
        by_side(&PerSide { master: &s.rms_error_master_rad, slave: &s.rms_error_slave_rad }, side).to_vec()
    }

    /// Largest |tau| of `side`, per joint.
    pub fn max_abs_torque(&self, side: &str) -> Vec<f64> {
        by_side(&self.summary.max_abs_torque_nm, side).clone()
    }
}

/// The `master` or `slave` part.
#[track_caller]
fn by_side<'a, T>(per: &'a PerSide<T>, side: &str) -> &'a T {
    match side {
        "master" => &per.master,
        "slave" => &per.slave,
        other => panic!("no side `{other}` (master or slave)"),
    }
}

/// `comparison.json` of `teleop compare`: one sim summary per controller.
#[derive(Debug, Clone)]
pub struct Comparison {
    path: PathBuf,
    runs: teleop_sim::Comparison,
}

impl Comparison {
    pub fn read(path: &Path) -> Comparison {
        let runs = teleop_sim::read_comparison(path).unwrap_or_else(|e| panic!("{e}"));
        Comparison { path: path.to_path_buf(), runs }
    }

    /// The summary of the run with `controller` (`paper` or `baseline`).
    #[track_caller]
    pub fn run(&self, controller: &str) -> SimSummary {
        let summary = self.runs.get(controller).unwrap_or_else(|| {
            panic!("{} has no `{controller}` (has {:?})", self.path.display(), self.runs.keys().collect::<Vec<_>>())
        });
        SimSummary { path: self.path.join(controller), summary: summary.clone() }
    }
}

/// A change of a node's link state, from the summary's `link.first_transitions`.
#[derive(Debug, Clone, PartialEq)]
pub struct Transition {
    pub from: String,
    pub to: String,
    pub t_s: f64,
}

/// The `summary.json` of `master` or `slave`.
#[derive(Debug, Clone)]
pub struct NodeSummary {
    path: PathBuf,
    node: Box<teleop_node::NodeSummary>,
}

impl NodeSummary {
    /// `dir/summary.json`.
    pub fn of_run(dir: &Path) -> NodeSummary {
        let path = dir.join("summary.json");
        let summary = teleop_node::NodeSummary::read(&path).unwrap_or_else(|e| panic!("{e}"));
        NodeSummary { path, node: Box::new(summary) }
    }

    fn tick(&self) -> &TickSummary {
        &self.node.tick
    }

    /// The external plant's bridge (`None`: the built-in plant).
    pub fn plant(&self) -> Option<&teleop_node::PlantSummary> {
        self.tick().plant.as_ref()
    }

    /// The rate the node ran at (the scenario's, or `--rate-hz`).
    pub fn rate_hz(&self) -> f64 {
        self.node.rate_hz
    }

    /// Executed ticks (one row each).
    pub fn ticks(&self) -> u64 {
        self.tick().ticks
    }

    /// Deadlines skipped (not executed).
    pub fn overruns(&self) -> u64 {
        self.tick().overruns
    }

    pub fn received(&self) -> u64 {
        self.tick().packets.received
    }

    pub fn lost(&self) -> u64 {
        self.tick().packets.lost
    }

    pub fn rejected(&self) -> u64 {
        self.tick().packets.rejected
    }

    /// Peer sessions adopted (the first, and one per peer restart).
    pub fn peer_sessions_seen(&self) -> u64 {
        self.tick().packets.peer_sessions_seen
    }

    /// Datagrams heard before a peer session was adopted, from one not yet proved.
    pub fn handshake(&self) -> u64 {
        self.tick().packets.handshake
    }

    /// Rejections for one reason (`bad_tag`, `replay`, `unauthenticated`, ...).
    #[track_caller]
    pub fn rejected_by(&self, reason: &str) -> u64 {
        let r = Reject::ALL
            .into_iter()
            .find(|r| r.as_str() == reason)
            .unwrap_or_else(|| panic!("no rejection reason `{reason}`"));
        self.tick().packets.rejected_by_reason.get(r)
    }

    pub fn authenticated(&self) -> bool {
        self.tick().packets.authenticated
    }

    pub fn success_rate_last_100(&self) -> f64 {
        self.tick().success_rate_last_100
    }

    /// RMS tracking error of this node's side, per joint.
    pub fn rms_error(&self) -> Vec<f64> {
        self.tick().tracking_error.rms_rad().to_vec()
    }

    pub fn max_abs_torque(&self) -> Vec<f64> {
        self.tick().max_abs_torque_nm.clone()
    }

    pub fn dropped_rows(&self) -> u64 {
        self.tick().dropped_rows
    }

    #[track_caller]
    pub fn stopped_by_signal(&self) -> bool {
        self.node.stopped_by_signal
    }

    #[track_caller]
    pub fn sched_fifo(&self) -> bool {
        self.node.rt.sched_fifo
    }

    /// The lateness statistics (for reports).
    pub fn lateness(&self) -> &teleop_rt::LatencySummary {
        &self.tick().tick_lateness_us
    }

    pub fn final_link_state(&self) -> &'static str {
        self.tick().final_link_state.as_str()
    }

    /// How often the watchdog entered `state`.
    #[track_caller]
    pub fn state_entries(&self, state: &str) -> u64 {
        self.tick().link.states.get(link_state(state)).entries
    }

    /// Seconds of executed ticks spent in `state`.
    #[track_caller]
    pub fn state_seconds(&self, state: &str) -> f64 {
        self.tick().link.states.get(link_state(state)).seconds
    }

    /// Every link state change (the summary keeps the first 64; panics if there were more).
    pub fn transitions(&self) -> Vec<Transition> {
        let link = &self.tick().link;
        assert_eq!(link.first_transitions.len() as u64, link.transitions, "more link transitions than kept: {self}");
        link.first_transitions
            .iter()
            .map(|t| Transition { from: t.from.as_str().to_string(), to: t.to.as_str().to_string(), t_s: t.t_s })
            .collect()
    }
}

/// The link state named `name` (`tracking`, `hold`, `safe`, `recovering`).
#[track_caller]
fn link_state(name: &str) -> LinkState {
    LinkState::ALL.into_iter().find(|s| s.as_str() == name).unwrap_or_else(|| panic!("no link state `{name}`"))
}

impl std::fmt::Display for NodeSummary {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        show(f, &self.path, serde_json::to_string_pretty(&self.node))
    }
}

/// The `summary.json` of `delay-proxy`; a direction is `master_to_slave` or `slave_to_master`.
#[derive(Debug, Clone)]
pub struct ProxySummary {
    path: PathBuf,
    summary: teleop_proxy::ProxySummary,
}

impl ProxySummary {
    /// `dir/summary.json`.
    pub fn of_run(dir: &Path) -> ProxySummary {
        let path = dir.join("summary.json");
        let summary = teleop_proxy::ProxySummary::read(&path).unwrap_or_else(|e| panic!("{e}"));
        ProxySummary { path, summary }
    }

    #[track_caller]
    fn direction(&self, dir: &str) -> &DirectionSummary {
        match dir {
            "master_to_slave" => &self.summary.master_to_slave,
            "slave_to_master" => &self.summary.slave_to_master,
            other => panic!("no direction `{other}` (master_to_slave or slave_to_master)"),
        }
    }

    #[track_caller]
    pub fn forwarded(&self, dir: &str) -> u64 {
        self.direction(dir).forwarded
    }

    #[track_caller]
    pub fn dropped_by_impairment(&self, dir: &str) -> u64 {
        self.direction(dir).dropped_by_impairment
    }

    /// p99 of |applied delay - T(t)| in microseconds.
    #[track_caller]
    pub fn applied_minus_profile_p99_us(&self, dir: &str) -> f64 {
        self.direction(dir).applied_minus_profile_us.p99
    }

    /// Median of |applied delay - T(t)| in microseconds.
    #[track_caller]
    pub fn applied_minus_profile_p50_us(&self, dir: &str) -> f64 {
        self.direction(dir).applied_minus_profile_us.p50
    }
}

impl std::fmt::Display for ProxySummary {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        show(f, &self.path, serde_json::to_string_pretty(&self.summary))
    }
}
