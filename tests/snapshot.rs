//! A saved snapshot of `teleop sim`'s metrics for every shipped scenario (`configs/*.toml`) and
//! every controller it has gains for (paper and [34] everywhere, P+d and wave where the scenario
//! has their tables), so that a deterministic numeric regression fails here (the determinism test
//! compares a run only with itself and cannot see one).
//!
//! The snapshot is `tests/snapshots/sim-metrics.json`. After a change that is meant to move the
//! numbers, regenerate it, and review the diff, with
//!
//! ```text
//! UPDATE_SNAPSHOTS=1 cargo test --profile ci --test tests snapshot
//! ```
//!
//! Numbers compare within 1e-9, absolute for values up to 1 in magnitude and relative above
//! (`|got - expected| <= 1e-9 max(1, |expected|)`); everything else (strings, null, booleans,
//! array lengths, object keys) compares exactly. Only the metrics in [`METRICS`] are compared, so
//! a key added to `summary.json` later does not break the test; a listed metric missing from a
//! summary does.

use std::path::PathBuf;

use serde_json::{Map, Value};

use crate::util::api::controllers_of;
use crate::util::{path_str, root, teleop, SimSummary};

/// The metrics compared: all but the wall-clock ones (`wall_time_s`, `real_time_factor`).
const METRICS: [&str; 12] = [
    "ticks",
    "duration_s",
    "rms_sync_error_rad",
    "max_sync_error_rad",
    "rms_error_master_rad",
    "rms_error_slave_rad",
    "max_error_master_rad",
    "max_error_slave_rad",
    "max_abs_torque_nm",
    "saturated_fraction",
    "q_range_rad",
    "failure",
];

const TOLERANCE: f64 = 1e-9;

fn snapshot_path() -> PathBuf {
    root().join("tests/snapshots/sim-metrics.json")
}

/// The shipped scenarios, by file stem, sorted.
fn shipped_scenarios() -> Vec<(String, PathBuf)> {
    let dir = root().join("configs");
    let mut found: Vec<(String, PathBuf)> = std::fs::read_dir(&dir)
        .unwrap_or_else(|e| panic!("read {}: {e}", dir.display()))
        .map(|e| e.expect("dir entry").path())
        .filter(|p| p.extension().is_some_and(|x| x == "toml"))
        .map(|p| (p.file_stem().expect("stem").to_string_lossy().into_owned(), p))
        .collect();
    found.sort();
    assert!(!found.is_empty(), "no scenarios in {}", dir.display());
    found
}

/// The listed metrics of one run; a metric missing from its summary is `None`.
#[derive(Debug)]
struct RunMetrics {
    scenario: String,
    controller: &'static str,
    metrics: Vec<(&'static str, Option<Value>)>,
}

impl RunMetrics {
    /// The snapshot's key.
    fn key(&self) -> String {
        format!("{}/{}", self.scenario, self.controller)
    }
}

/// One run of every shipped scenario with every controller.
fn current_metrics() -> Vec<RunMetrics> {
    let tmp = tempfile::tempdir().expect("temp dir");
    let mut runs = Vec::new();
    for (scenario, path) in shipped_scenarios() {
        for controller in controllers_of(&path) {
            let out = tmp.path().join(format!("{scenario}-{controller}"));
            // Some gains are not proven for every scenario (exit 3 without the flag).
            teleop([
                "sim",
                &path_str(&path),
                "--controller",
                controller,
                "--allow-unproven-gains",
                "--no-plots",
                "--out",
                &path_str(&out),
            ])
            .expect_code(0);
            let summary = SimSummary::of_run(&out);
            let metrics = METRICS.iter().map(|&m| (m, summary.metric(m))).collect();
            runs.push(RunMetrics { scenario: scenario.clone(), controller, metrics });
        }
    }
    runs
}

fn update_requested() -> bool {
    std::env::var("UPDATE_SNAPSHOTS").is_ok_and(|v| !v.is_empty() && v != "0")
}

/// Differences of `got` from `want` at `at` (a metric, then `[i]` and `.key` inside), one line each.
fn compare(at: &str, want: &Value, got: &Value, diffs: &mut Vec<String>) {
    match (want, got) {
        (Value::Number(w), Value::Number(g)) => {
            let (w, g) = (w.as_f64().expect("finite"), g.as_f64().expect("finite"));
            if (g - w).abs() > TOLERANCE * w.abs().max(1.0) {
                diffs.push(format!("{at}: expected {w:e}, got {g:e} (difference {:e})", g - w));
            }
        }
        (Value::Array(w), Value::Array(g)) if w.len() == g.len() => {
            for (i, (w, g)) in w.iter().zip(g).enumerate() {
                compare(&format!("{at}[{i}]"), w, g, diffs);
            }
        }
        (Value::Object(w), Value::Object(g)) if w.keys().eq(g.keys()) => {
            for (k, w) in w {
                compare(&format!("{at}.{k}"), w, &g[k], diffs);
            }
        }
        _ if want == got => {}
        _ => diffs.push(format!("{at}: expected {want}, got {got}")),
    }
}

#[test]
fn sim_metrics_match_the_snapshot() {
    let runs = current_metrics();
    let how =
        "regenerate with `UPDATE_SNAPSHOTS=1 cargo test --profile ci --test tests snapshot` (and review the diff)";
    let path = snapshot_path();
    if update_requested() {
        let mut entries = Map::new();
        for run in &runs {
            let mut m = Map::new();
            for (metric, value) in &run.metrics {
                let value = value.clone().unwrap_or_else(|| panic!("{}: summary.json has no {metric}", run.key()));
                m.insert(metric.to_string(), value);
            }
            entries.insert(run.key(), Value::Object(m));
        }
        let mut doc = Map::new();
        doc.insert("about".into(), format!("teleop sim metrics per scenario/controller; {how}").into());
        doc.insert("runs".into(), Value::Object(entries));
        let text = serde_json::to_string_pretty(&Value::Object(doc)).expect("serialise") + "\n";
        std::fs::write(&path, text).unwrap_or_else(|e| panic!("write {}: {e}", path.display()));
        eprintln!("wrote {} ({} runs)", path.display(), runs.len());
        return;
    }
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("read {}: {e}; {how}", path.display()));
    let doc: Value = serde_json::from_str(&text).unwrap_or_else(|e| panic!("parse {}: {e}", path.display()));
    let saved = doc["runs"].as_object().unwrap_or_else(|| panic!("{}: no `runs` object", path.display()));
    let mut diffs = Vec::new();
    for run in &runs {
        let (scenario, controller) = (&run.scenario, run.controller);
        let Some(entry) = saved.get(&run.key()) else {
            diffs.push(format!("scenario {scenario}, controller {controller}: no entry in the snapshot"));
            continue;
        };
        for (metric, got) in &run.metrics {
            let at = format!("scenario {scenario}, controller {controller}, metric {metric}");
            match (entry.get(*metric), got) {
                (_, None) => diffs.push(format!("{at}: missing from summary.json")),
                (None, Some(got)) => diffs.push(format!("{at}: not in the snapshot, got {got}")),
                (Some(want), Some(got)) => compare(&at, want, got, &mut diffs),
            }
        }
    }
    for key in saved.keys().filter(|k| !runs.iter().any(|r| r.key() == **k)) {
        diffs.push(format!("{key}: in the snapshot, but no such scenario/controller is shipped"));
    }
    assert!(
        diffs.is_empty(),
        "teleop sim metrics differ from {} ({} differences):\n{}\n{how}",
        path.display(),
        diffs.len(),
        diffs.join("\n")
    );
}
