//! `teleop-sim`: the deterministic in-process simulation. The same [`teleop_core::Side::step`]
//! as the networked nodes, with a simulated clock and in-memory delay lines. Rows stream to a
//! [`RowSink`] as they are produced and the metrics are accumulated online, so a run's memory
//! does not grow with its duration. Same scenario and flags give a byte-identical `samples.csv`.

pub mod columns;
pub mod gains;
pub mod run;

use std::collections::BTreeMap;
use std::path::Path;
use std::time::Instant;

use serde::{Deserialize, Serialize};
use teleop_core::gains::GainReport;
use teleop_core::{Accumulator, TorqueStats};
use teleop_record::{CsvWriter, Row, SummaryError, Versioned};
use teleop_scenario::{Configured, RobotKind, Scenario, Sides, WithRobot};

pub use columns::{columns, header_for, SimRow};
use gains::GainCheck;
pub use run::{MixedExchange, Pair, StepError};

/// The version of [`Summary`]'s layout in `summary.json`. 2: `config` is the scenario document
/// (every controller table included), `gain_check` has no `missing`.
pub const SUMMARY_SCHEMA_VERSION: u32 = 2;

/// Per-side values.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PerSide<T> {
    pub master: T,
    pub slave: T,
}

/// What `summary.json` holds for a simulation run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Summary {
    pub schema_version: u32,
    pub scenario: String,
    pub controller: String,
    pub robot: String,
    pub joints: usize,
    pub duration_s: f64,
    pub ticks: u64,
    pub rate_hz: f64,
    pub tau_max_nm: f64,
    /// RMS of `q_m(t) - q_s(t)` per joint over the second half of the run.
    pub rms_sync_error_rad: Vec<f64>,
    pub max_sync_error_rad: Vec<f64>,
    /// RMS of the delayed error `e_m = q_m - q_s(t - T_s)` per joint, second half.
    pub rms_error_master_rad: Vec<f64>,
    pub rms_error_slave_rad: Vec<f64>,
    pub max_error_master_rad: Vec<f64>,
    pub max_error_slave_rad: Vec<f64>,
    pub max_abs_torque_nm: PerSide<Vec<f64>>,
    /// Share of ticks with `|tau_i| > 0.95 tau_M` on any joint.
    pub saturated_fraction: PerSide<f64>,
    /// Share of ticks in which any joint is at or beyond one of the robot's joint limits.
    pub at_stops_fraction: PerSide<f64>,
    /// Range of joint positions over the whole run, `[min, max]` per joint.
    pub q_range_rad: PerSide<Vec<[f64; 2]>>,
    pub wall_time_s: f64,
    pub real_time_factor: f64,
    /// Set when the run stopped early (a numerical failure of the plant).
    pub failure: Option<String>,
    pub gains_proven: bool,
    /// The scenario file the run was made from.
    pub scenario_file: String,
    /// Every gain condition with its numbers (`teleop check-gains`).
    pub gain_check: GainCheck,
    /// The wave channel's energy accounts, per receiving side (wave controller only).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub passivity: Option<PerSide<ChannelSummary>>,
    /// The scenario as run (flags and defaults applied, every controller table), so that the run
    /// can be repeated from its summary (`teleop_scenario::Scenario::from_document`).
    pub config: toml::Table,
}

impl Versioned for Summary {
    const WHAT: &'static str = "simulation summary";
    const SCHEMA_VERSION: u32 = SUMMARY_SCHEMA_VERSION;
}

/// One side's wave channel accounts over a run (per joint, J): what it sent, what it received
/// (after the rate gain and the guard), and its guard's reservoir.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ChannelSummary {
    /// `E_sent = sum 1/2 w_out^2 dt` at the end of the run.
    pub e_sent_j: Vec<f64>,
    /// `E_recv = sum 1/2 w_in^2 dt` at the end of the run.
    pub e_recv_j: Vec<f64>,
    /// The reservoir `R = credited - E_recv` at the end of the run.
    pub reservoir_j: Vec<f64>,
    /// The smallest reservoir of each joint over the run (`>= 0` with the guard on).
    pub min_reservoir_j: Vec<f64>,
    /// The smallest `E_sent (other side) - E_recv (this side)` of each joint over every tick:
    /// `>= 0` means the channel never delivered more energy than it was given.
    pub min_sent_minus_received_j: Vec<f64>,
}

/// Tracks [`ChannelSummary`] for one receiving side, tick by tick.
#[derive(Debug, Clone)]
struct ChannelTracker<const N: usize> {
    min_reservoir: [f64; N],
    min_margin: [f64; N],
    last: Option<(teleop_core::ChannelEnergy<N>, teleop_core::Vector<N>)>,
}

impl<const N: usize> ChannelTracker<N> {
    fn new() -> Self {
        ChannelTracker { min_reservoir: [f64::INFINITY; N], min_margin: [f64::INFINITY; N], last: None }
    }

    /// This side's accounts after a tick, and the other side's `E_sent` then.
    fn add(&mut self, own: teleop_core::ChannelEnergy<N>, peer_sent: teleop_core::Vector<N>) {
        for i in 0..N {
            self.min_reservoir[i] = self.min_reservoir[i].min(own.reservoir[i]);
            self.min_margin[i] = self.min_margin[i].min(peer_sent[i] - own.received[i]);
        }
        self.last = Some((own, peer_sent));
    }

    fn summary(&self) -> Option<ChannelSummary> {
        let (e, _) = self.last?;
        Some(ChannelSummary {
            e_sent_j: e.sent.as_slice().to_vec(),
            e_recv_j: e.received.as_slice().to_vec(),
            reservoir_j: e.reservoir.as_slice().to_vec(),
            min_reservoir_j: self.min_reservoir.to_vec(),
            min_sent_minus_received_j: self.min_margin.to_vec(),
        })
    }
}

impl Summary {
    /// Read a `summary.json` written by `teleop sim`; a `schema_version` other than
    /// [`SUMMARY_SCHEMA_VERSION`] is refused.
    pub fn read(path: &Path) -> Result<Summary, SummaryError> {
        teleop_record::summary::read(path)
    }
}

/// What `comparison.json` of `teleop compare` holds: one [`Summary`] per controller, by the
/// controller's name (`paper`, `baseline`, ...).
pub type Comparison = BTreeMap<String, Summary>;

/// Read a `comparison.json`; every summary in it must have [`SUMMARY_SCHEMA_VERSION`].
pub fn read_comparison(path: &Path) -> Result<Comparison, SummaryError> {
    teleop_record::summary::read_map(path)
}

/// Where the rows of a run go, one call per tick, in order.
pub trait RowSink {
    fn row(&mut self, values: &[f64]) -> std::io::Result<()>;

    /// Whether the sink keeps rows at all (when not, the run does not build them).
    fn wants_rows(&self) -> bool {
        true
    }
}

impl RowSink for CsvWriter {
    fn row(&mut self, values: &[f64]) -> std::io::Result<()> {
        CsvWriter::row(self, values)
    }
}

/// Keeps no rows (sweeps, benchmarks).
#[derive(Debug, Clone, Copy, Default)]
pub struct Discard;

impl RowSink for Discard {
    fn row(&mut self, _: &[f64]) -> std::io::Result<()> {
        Ok(())
    }

    fn wants_rows(&self) -> bool {
        false
    }
}

/// Keeps every row in memory, row-major (tests and short runs: memory grows with the run).
#[derive(Debug, Clone, Default)]
pub struct Collect {
    pub rows: Vec<f64>,
}

impl RowSink for Collect {
    fn row(&mut self, values: &[f64]) -> std::io::Result<()> {
        self.rows.extend_from_slice(values);
        Ok(())
    }
}

/// A finished simulation with its rows kept in memory: the sample table and its summary.
#[derive(Debug, Clone)]
pub struct SimRun {
    pub header: Vec<String>,
    /// Row-major, `header.len()` values per tick.
    pub rows: Vec<f64>,
    pub summary: Summary,
}

impl SimRun {
    pub fn row_count(&self) -> usize {
        self.rows.len() / self.header.len().max(1)
    }
}

/// Check the gains and run a scenario with the controller named `controller`, keeping the rows in
/// memory (see [`simulate_into`] for runs of any length).
pub fn simulate(s: &Scenario, controller: &str) -> Result<SimRun, teleop_scenario::ConfigError> {
    s.require_builtin_plants()?;
    let configured = s.require_controller(controller)?;
    let gains = s.check_gains(controller)?;
    let header = header_for(s, configured);
    let mut rows = Collect { rows: Vec::with_capacity(header.len() * s.ticks() as usize) };
    let summary = simulate_into(s, configured, &gains, &mut rows).expect("collecting rows in memory cannot fail");
    Ok(SimRun { header, rows: rows.rows, summary })
}

/// Run a scenario with a controller, handing each row to `sink` as it is produced. Deterministic:
/// no clock is read except for `wall_time_s`. A plant failure ends the run early and is reported
/// in [`Summary::failure`]; an error of the sink ends it with that error.
pub fn simulate_into(
    s: &Scenario,
    controller: &Configured,
    gains: &GainReport,
    sink: &mut dyn RowSink,
) -> std::io::Result<Summary> {
    s.require_builtin_plants().map_err(|e| std::io::Error::new(std::io::ErrorKind::InvalidInput, e.to_string()))?;
    s.dispatch(Simulate { controller, gains, sink })
}

/// [`simulate_with`] for the scenario's robot.
struct Simulate<'a> {
    controller: &'a Configured,
    gains: &'a GainReport,
    sink: &'a mut dyn RowSink,
}

impl WithRobot for Simulate<'_> {
    type Output = std::io::Result<Summary>;

    fn with<const N: usize, R: RobotKind<N>>(self, s: &Scenario, sides: &Sides<N, R>) -> Self::Output {
        simulate_with(s, sides, self.controller, self.gains, self.sink)
    }
}

/// Share of ticks with any joint at or beyond a limit.
#[derive(Debug, Clone, Copy, Default)]
struct StopCounter {
    at_stops: u64,
    count: u64,
}

impl StopCounter {
    fn add(&mut self, q: &[f64], limits: &[[f64; 2]]) {
        self.at_stops += q.iter().zip(limits).any(|(q, [lo, hi])| q <= lo || q >= hi) as u64;
        self.count += 1;
    }

    fn fraction(&self) -> f64 {
        if self.count == 0 {
            0.0
        } else {
            self.at_stops as f64 / self.count as f64
        }
    }
}

fn simulate_with<const N: usize, R: RobotKind<N>>(
    s: &Scenario,
    sides: &Sides<N, R>,
    controller: &Configured,
    gains: &GainReport,
    sink: &mut dyn RowSink,
) -> std::io::Result<Summary> {
    let started = Instant::now();
    let ticks = s.ticks();
    let limits = sides.robot.joint_limits();
    let mut pair = Pair::<N, R>::new(s, sides, controller);
    let table = columns::<N>(s, controller);
    let rows = sink.wants_rows();
    let mut sync = Accumulator::new(N);
    let mut em = Accumulator::new(N);
    let mut es = Accumulator::new(N);
    let mut tm = TorqueStats::new(&s.tau_max_per_joint_nm);
    let mut ts = TorqueStats::new(&s.tau_max_per_joint_nm);
    let (mut stops_m, mut stops_s) = (StopCounter::default(), StopCounter::default());
    let mut range_m = vec![[f64::INFINITY, f64::NEG_INFINITY]; N];
    let mut range_s = range_m.clone();
    let half = ticks / 2;
    let (mut channel_m, mut channel_s) = (ChannelTracker::<N>::new(), ChannelTracker::<N>::new());
    let mut failure = None;
    let mut done = 0u64;
    for k in 0..ticks {
        let (m, sl) = match pair.step() {
            Ok((m, s)) => (m.record, s.record),
            Err(e) => {
                failure = Some(e.to_string());
                break;
            }
        };
        if rows {
            let view = SimRow {
                master: m,
                slave: sl,
                delay_m_s: s.delay_master_to_slave.delay_at(m.t),
                delay_s_s: s.delay_slave_to_master.delay_at(m.t),
            };
            let mut row = Row::default();
            table.fill(&view, &mut row);
            sink.row(row.values())?;
        }
        if k >= half {
            sync.add((0..N).map(|i| m.state.q[i] - sl.state.q[i]));
            em.add(m.error.iter().copied());
            es.add(sl.error.iter().copied());
        }
        tm.add(m.command.tau.iter().copied());
        ts.add(sl.command.tau.iter().copied());
        stops_m.add(m.state.q.as_slice(), &limits);
        stops_s.add(sl.state.q.as_slice(), &limits);
        for i in 0..N {
            range_m[i] = [range_m[i][0].min(m.state.q[i]), range_m[i][1].max(m.state.q[i])];
            range_s[i] = [range_s[i][0].min(sl.state.q[i]), range_s[i][1].max(sl.state.q[i])];
        }
        if let (Some(em), Some(es)) = (pair.master.channel_energy(), pair.slave.channel_energy()) {
            channel_m.add(em, es.sent);
            channel_s.add(es, em.sent);
        }
        done += 1;
    }
    let passivity = match (channel_m.summary(), channel_s.summary()) {
        (Some(master), Some(slave)) => Some(PerSide { master, slave }),
        _ => None,
    };
    let wall_time_s = started.elapsed().as_secs_f64();
    let simulated = done as f64 * s.period_s();
    Ok(Summary {
        schema_version: SUMMARY_SCHEMA_VERSION,
        scenario: s.name.clone(),
        controller: controller.name().to_string(),
        robot: sides.robot.name().to_string(),
        joints: N,
        duration_s: simulated,
        ticks: done,
        rate_hz: s.rate_hz,
        tau_max_nm: s.tau_max_nm,
        rms_sync_error_rad: sync.rms(),
        max_sync_error_rad: sync.max(),
        rms_error_master_rad: em.rms(),
        rms_error_slave_rad: es.rms(),
        max_error_master_rad: em.max(),
        max_error_slave_rad: es.max(),
        max_abs_torque_nm: PerSide { master: tm.max_abs(), slave: ts.max_abs() },
        saturated_fraction: PerSide { master: tm.saturated_fraction(), slave: ts.saturated_fraction() },
        at_stops_fraction: PerSide { master: stops_m.fraction(), slave: stops_s.fraction() },
        q_range_rad: PerSide { master: range_m, slave: range_s },
        wall_time_s,
        // Finite even for an instant run, so that the summary reads back (JSON has no infinity).
        real_time_factor: if wall_time_s > 0.0 { simulated / wall_time_s } else { 0.0 },
        failure,
        gains_proven: gains.proven(),
        scenario_file: s.source.display().to_string(),
        gain_check: GainCheck::of(controller.name(), gains),
        passivity,
        config: s.document.clone(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn short_run() -> Summary {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs/comparison.toml");
        let mut s = Scenario::load(&path).expect("the shipped scenario loads");
        s.set_duration(0.1).expect("a valid duration");
        simulate(&s, "paper").expect("the scenario has the paper's gains").summary
    }

    #[test]
    fn a_summary_is_read_back_and_another_version_refused() {
        let dir = tempfile::tempdir().expect("temp dir");
        let path = dir.path().join("summary.json");
        let s = short_run();
        teleop_record::write_json(&path, &s).expect("writes");
        let back = Summary::read(&path).expect("reads");
        assert_eq!((back.ticks, &back.scenario, &back.config), (s.ticks, &s.scenario, &s.config));
        assert_eq!(back.rms_sync_error_rad.len(), s.rms_sync_error_rad.len());

        let mut newer = serde_json::to_value(&s).expect("serializes");
        newer["schema_version"] = 9.into();
        newer.as_object_mut().expect("an object").remove("ticks");
        teleop_record::write_json(&path, &newer).expect("writes");
        assert!(matches!(Summary::read(&path), Err(SummaryError::Version { found: 9, .. })));
    }

    #[test]
    fn a_comparison_is_read_back_by_controller() {
        let dir = tempfile::tempdir().expect("temp dir");
        let path = dir.path().join("comparison.json");
        let s = short_run();
        let cmp: Comparison = [("paper".to_string(), s.clone())].into();
        teleop_record::write_json(&path, &cmp).expect("writes");
        assert_eq!(read_comparison(&path).expect("reads")["paper"].ticks, s.ticks);
        let mut v = serde_json::to_value(&cmp).expect("serializes");
        v["paper"]["schema_version"] = 7.into();
        teleop_record::write_json(&path, &v).expect("writes");
        assert!(matches!(read_comparison(&path), Err(SummaryError::Version { found: 7, .. })));
    }

    #[test]
    fn a_run_repeats_from_the_config_in_its_summary() {
        let s = short_run();
        let again =
            Scenario::from_document(&s.config, Path::new("summary.json"), &teleop_scenario::Registry::builtin())
                .expect("the echo is a scenario");
        assert_eq!((again.duration_s, again.controller.as_str()), (0.1, "paper"));
        let r = simulate(&again, "paper").expect("runs").summary;
        assert_eq!(r.rms_sync_error_rad, s.rms_sync_error_rad);
    }
}

// The tests of the public API (`tests/`) are compiled into this crate's one test binary, and use
// the crate by its name, as a user would.
#[cfg(test)]
extern crate self as teleop_sim;
#[cfg(test)]
#[path = "../tests/mod.rs"]
mod api_tests;
