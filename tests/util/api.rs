//! Every use of the workspace's library APIs by the tests, so that an item that moves between
//! crates is followed here and nowhere else. The other tests only run the executables.

use std::path::Path;

use teleop_scenario::Scenario;

/// The controllers a scenario file has gains for (`Scenario::controller_names`).
pub fn controllers_of(scenario: &Path) -> Vec<&'static str> {
    Scenario::load(scenario).expect("config loads").controller_names()
}

/// The scenario a run's summary echoes (`config`), validated again: what repeating the run from
/// its summary would run.
pub fn scenario_of(config: &toml::Table) -> Scenario {
    Scenario::from_document(config, Path::new("summary.json"), &teleop_scenario::Registry::builtin())
        .unwrap_or_else(|e| panic!("the summary's config is not a scenario: {e}"))
}
