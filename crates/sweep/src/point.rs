//! The one module that calls the scenario and simulation crates: validate a point's scenario
//! text, run it as `teleop sim` would, and turn the summary into [`Metrics`].

use std::path::Path;

use teleop_core::gains::GainReport;
use teleop_record::{write_json, CsvWriter};
pub use teleop_scenario::{ConfigError, Registry, Scenario};
use teleop_sim::Discard;

use crate::results::Metrics;

/// A point's scenario text validated like a scenario file; `base_path` (the base scenario's
/// path) names it in errors and anchors relative trace files.
pub fn validate(text: &str, base_path: &Path, registry: &Registry) -> Result<Scenario, ConfigError> {
    Scenario::from_toml_with(text, base_path, registry)
}

/// The robot's joint count.
pub fn joints(s: &Scenario) -> usize {
    s.joints()
}

/// Where a chosen point's samples go.
#[derive(Debug, Clone, Copy)]
pub struct SamplesOut<'a> {
    pub dir: &'a Path,
    /// The point's scenario file text, written as `scenario.toml` beside the samples.
    pub scenario_text: &'a str,
}

/// Run the point's scenario with its `controller`, exactly as `teleop sim` does (gain check,
/// then the simulation); with `samples`, also write `samples.csv`, `summary.json` and
/// `scenario.toml` into its directory.
pub fn run_point(s: &Scenario, samples: Option<SamplesOut<'_>>) -> std::io::Result<Metrics> {
    // A validated scenario has its default controller.
    let invalid = |e: ConfigError| std::io::Error::new(std::io::ErrorKind::InvalidInput, e.to_string());
    let controller = s.require_controller(&s.controller).map_err(invalid)?;
    let report = s.check_gains(&s.controller).map_err(invalid)?;
    let proven = report.proven();
    let theta = |side: &str| match &report {
        GainReport::Paper(r) => r.iter().find(|r| r.side == side).and_then(|r| r.theta_interval),
        _ => None,
    };
    let m = match samples {
        Some(out) => {
            std::fs::create_dir_all(out.dir)?;
            let mut csv = CsvWriter::create(&out.dir.join("samples.csv"), &teleop_sim::header_for(s, controller))?;
            let summary = teleop_sim::simulate_into(s, controller, &report, &mut csv)?;
            csv.finish()?;
            write_json(&out.dir.join("summary.json"), &summary)?;
            std::fs::write(out.dir.join("scenario.toml"), out.scenario_text)?;
            summary
        }
        // No rows kept: a point's memory does not depend on its duration.
        None => teleop_sim::simulate_into(s, controller, &report, &mut Discard)?,
    };
    Ok(Metrics {
        controller: controller.name().to_string(),
        gains_proven: proven,
        theta_master: theta("master"),
        theta_slave: theta("slave"),
        rms_sync_error_rad: m.rms_sync_error_rad,
        max_sync_error_rad: m.max_sync_error_rad,
        rms_error_master_rad: m.rms_error_master_rad,
        rms_error_slave_rad: m.rms_error_slave_rad,
        max_abs_torque_master_nm: m.max_abs_torque_nm.master,
        max_abs_torque_slave_nm: m.max_abs_torque_nm.slave,
        saturated_fraction_master: m.saturated_fraction.master,
        saturated_fraction_slave: m.saturated_fraction.slave,
        at_stops_fraction_master: m.at_stops_fraction.master,
        at_stops_fraction_slave: m.at_stops_fraction.slave,
        ticks: m.ticks,
        failure: m.failure,
        sim_wall_s: m.wall_time_s,
    })
}
