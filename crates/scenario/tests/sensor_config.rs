//! `[master.sensor]` / `[slave.sensor]` (MODEL.md section 1.6): the shipped files' values, absent
//! tables meaning perfect sensors, and every bad value refused with the file, field and reason.
//! Bad files are text substitutions on `configs/comparison-sensors.toml`.

use std::path::{Path, PathBuf};

use teleop_core::{Phantom, SensorConfig, SideName};
use teleop_scenario::{ConfigError, Runner, Scenario, Setup, Sides};

fn configs_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs")
}

fn load(name: &str) -> Scenario {
    let path = configs_dir().join(format!("{name}.toml"));
    Scenario::load(&path).unwrap_or_else(|e| panic!("{e}"))
}

fn phantom(s: &Scenario) -> &Sides<3, Phantom> {
    match &s.setup {
        Setup::Phantom(sides) => sides,
        other => panic!("expected the PHANToM, got {other:?}"),
    }
}

fn sensors_text() -> String {
    std::fs::read_to_string(configs_dir().join("comparison-sensors.toml")).expect("read comparison-sensors.toml")
}

/// The text with every occurrence (at least one) of `from` replaced by `to`.
fn replace_all(text: &str, from: &str, to: &str) -> String {
    assert!(text.contains(from), "pattern {from:?} not in comparison-sensors.toml");
    text.replace(from, to)
}

fn load_text(text: &str) -> Result<Scenario, ConfigError> {
    let dir = tempfile::tempdir().expect("temp dir");
    let path = dir.path().join("bad.toml");
    std::fs::write(&path, text).expect("write");
    Scenario::load(&path)
}

fn expect_error(text: &str, field: &str, reason_part: &str) {
    match load_text(text) {
        Ok(_) => panic!("expected an error on {field}, but the file loaded"),
        Err(e) => {
            assert_eq!(e.field, field, "{e}");
            assert!(e.reason.contains(reason_part), "{e} should say {reason_part:?}");
        }
    }
}

const PHANTOM: SensorConfig<3> = SensorConfig {
    counts_per_rev: [45_000.0, 45_000.0, 35_600.0],
    noise_std_rad: [0.0; 3],
    velocity_cutoff_hz: 30.0,
    acceleration_cutoff_hz: 10.0,
    seed: 0,
};

#[test]
fn shipped_sensor_scenarios_have_the_documented_values() {
    let s = load("comparison-sensors");
    let sides = phantom(&s);
    assert_eq!(sides.master.sensor, Some(PHANTOM));
    assert_eq!(sides.slave.sensor, Some(PHANTOM));
    let n = load("comparison-sensors-noisy");
    let sides = phantom(&n);
    let noisy = |seed| SensorConfig { noise_std_rad: [1e-3; 3], seed, ..PHANTOM };
    assert_eq!(sides.master.sensor, Some(noisy(1)));
    assert_eq!(sides.slave.sensor, Some(noisy(2)));
    // Apart from the sensors, comparison-sensors is comparison.
    let c = load("comparison");
    let (a, b) = (phantom(&c), phantom(&s));
    assert_eq!(
        (a.master.plant, a.slave.plant, a.master.initial, a.slave.initial),
        (b.master.plant, b.slave.plant, b.master.initial, b.slave.initial)
    );
    for name in c.controller_names() {
        assert_eq!(c.check_gains(name).unwrap(), s.check_gains(name).unwrap(), "{name}");
    }
    assert_eq!(
        (&c.delay_master_to_slave, &c.delay_slave_to_master),
        (&s.delay_master_to_slave, &s.delay_slave_to_master)
    );
}

#[test]
fn no_table_means_perfect_sensors() {
    for name in ["comparison", "comparison-nopayload", "free-motion", "obstacle", "obstacle-deep"] {
        let s = load(name);
        let sides = phantom(&s);
        assert_eq!((sides.master.sensor, sides.slave.sensor), (None, None), "{name}");
        let side = s.side_for(sides, SideName::Slave, s.require_controller("paper").unwrap(), Runner::Simulation);
        assert!(side.sensor().is_none(), "{name}");
    }
}

#[test]
fn a_built_side_reports_what_its_encoders_read() {
    let s = load("comparison-sensors");
    let sides = phantom(&s);
    for name in SideName::BOTH {
        let side = s.side_for(sides, name, s.require_controller("paper").unwrap(), Runner::Simulation);
        assert_eq!(side.sensor().map(|x| *x.config()), Some(PHANTOM));
        let (q, truth) = (side.sample().q, side.plant.state.q);
        for i in 0..3 {
            let step = std::f64::consts::TAU / PHANTOM.counts_per_rev[i];
            let counts = q[i] / step;
            assert!((counts - counts.round()).abs() < 1e-6, "{name:?} joint {i}: {} is not a count", q[i]);
            assert!((q[i] - truth[i]).abs() <= 0.5 * step, "{name:?} joint {i}");
        }
    }
}

#[test]
fn bad_sensor_values_are_refused_with_their_field() {
    let t = sensors_text();
    let counts = "counts_per_rev = [45000.0, 45000.0, 35600.0]";
    expect_error(
        &replace_all(&t, counts, "counts_per_rev = [45000.0, 45000.0]"),
        "master.sensor.counts_per_rev",
        "must have 3 entries",
    );
    expect_error(
        &replace_all(&t, counts, "counts_per_rev = [45000.0, 0.0, 35600.0]"),
        "master.sensor.counts_per_rev[1]",
        "> 0",
    );
    expect_error(
        &replace_all(&t, counts, "counts_per_rev = [45000.0, 45000.0, nan]"),
        "master.sensor.counts_per_rev[2]",
        "finite",
    );
    expect_error(
        &replace_all(&t, "velocity_cutoff_hz = 30.0", "velocity_cutoff_hz = -1.0"),
        "master.sensor.velocity_cutoff_hz",
        "> 0",
    );
    expect_error(
        &replace_all(&t, "acceleration_cutoff_hz = 10.0", "acceleration_cutoff_hz = inf"),
        "master.sensor.acceleration_cutoff_hz",
        "finite",
    );
    let noisy = format!("{counts}\nnoise_std_rad = [1e-4, 1e-4, 1e-4]");
    expect_error(&replace_all(&t, counts, &noisy), "master.sensor.seed", "required");
    expect_error(
        &replace_all(&t, counts, &format!("{counts}\nseed = 3")),
        "master.sensor.seed",
        "not used without noise",
    );
    expect_error(
        &replace_all(&t, counts, &format!("{counts}\nnoise_std_rad = [1e-4, -1e-4, 0.0]\nseed = 3")),
        "master.sensor.noise_std_rad[1]",
        ">= 0",
    );
    expect_error(
        &replace_all(&t, counts, &format!("{counts}\nresolution_mm = 0.03")),
        "master.sensor.resolution_mm",
        "unknown field",
    );
    // Only one side with a bad value: the slave's is named.
    let slave_only =
        t.replacen(counts, "@@", 1).replacen(counts, "counts_per_rev = [1.0, -2.0, 3.0]", 1).replacen("@@", counts, 1);
    expect_error(&slave_only, "slave.sensor.counts_per_rev[1]", "> 0");
    // Every field but the cut-offs may be left out: no quantization, no noise.
    let minimal = replace_all(&t, &format!("{counts}\n"), "");
    let s = load_text(&minimal).unwrap_or_else(|e| panic!("{e}"));
    let cfg = phantom(&s).master.sensor.expect("sensor");
    assert_eq!((cfg.counts_per_rev, cfg.noise_std_rad), ([0.0; 3], [0.0; 3]));
}
