//! Scenario files: every shipped config loads, and every kind of bad file is refused with one
//! [`ConfigError`] naming the file, the field and the reason.
//!
//! Bad files are built by text substitution on `configs/comparison.toml`, read at test time, so
//! the cases track the shipped file. Each substitution must match the shipped text exactly once
//! (or at least once for `replace_all`); if the shipped file changes so that a pattern no longer
//! matches, the test fails loudly instead of silently testing a good file.

use std::path::{Path, PathBuf};

use teleop_scenario::{
    ConfigError, PaperSides, PlantSource, PlausibilitySpec, RobotModel, Runner, Scenario, Setup, SideSpec, Sides,
    WithRobot,
};

fn configs_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs")
}

fn comparison_text() -> String {
    let path = configs_dir().join("comparison.toml");
    std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("cannot read {}: {e}", path.display()))
}

/// Replace the single occurrence of `from` in `text` by `to`.
fn replace_once(text: &str, from: &str, to: &str) -> String {
    let n = text.matches(from).count();
    assert_eq!(n, 1, "pattern {from:?} must occur exactly once in configs/comparison.toml (found {n})");
    text.replacen(from, to, 1)
}

/// Replace every occurrence (at least one) of `from` in `text` by `to`.
fn replace_all(text: &str, from: &str, to: &str) -> String {
    assert!(text.contains(from), "pattern {from:?} not found in configs/comparison.toml");
    text.replace(from, to)
}

/// A temp dir holding a scenario file; kept alive while the scenario's path is used.
struct Written {
    _dir: tempfile::TempDir,
    path: PathBuf,
}

fn write_scenario(text: &str) -> Written {
    let dir = tempfile::tempdir().expect("temp dir");
    let path = dir.path().join("bad.toml");
    std::fs::write(&path, text).expect("write scenario");
    Written { _dir: dir, path }
}

/// Load `text` from a temp file and expect an error naming that file, `field`, and a reason
/// containing every one of `reason_parts`.
fn expect_error(text: &str, field: &str, reason_parts: &[&str]) -> ConfigError {
    let w = write_scenario(text);
    let err = match Scenario::load(&w.path) {
        Ok(_) => panic!("expected an error on field {field:?}, but the file loaded"),
        Err(e) => e,
    };
    check_error(&err, &w.path, field, reason_parts);
    err
}

fn check_error(err: &ConfigError, file: &Path, field: &str, reason_parts: &[&str]) {
    assert_eq!(err.file, file, "error names the wrong file: {err}");
    assert_eq!(err.field, field, "error names the wrong field: {err}");
    for part in reason_parts {
        assert!(err.reason.contains(part), "reason {:?} should contain {part:?} (error: {err})", err.reason);
    }
    // Display: `{file}: field `{field}`: {reason}`.
    assert_eq!(err.to_string(), format!("{}: field `{}`: {}", file.display(), field, err.reason));
}

/// 1-based line number of the first line of `text` containing `needle`.
fn line_of(text: &str, needle: &str) -> usize {
    text.lines().position(|l| l.contains(needle)).map(|i| i + 1).expect("needle present")
}

/// The robot's name through the one dispatch.
struct RobotName;

impl WithRobot for RobotName {
    type Output = &'static str;
    fn with<const N: usize, R: teleop_core::Robot<N>>(self, _: &Scenario, sides: &Sides<N, R>) -> &'static str {
        sides.robot.name()
    }
}

fn phantom_sides(s: &Scenario) -> &Sides<3, teleop_core::Phantom> {
    match &s.setup {
        Setup::Phantom(sides) => sides,
        other => panic!("expected the PHANToM, got {other:?}"),
    }
}

// ---------------------------------------------------------------------------------------------
// Shipped files.

#[test]
fn every_shipped_config_loads() {
    let mut files: Vec<PathBuf> = std::fs::read_dir(configs_dir())
        .expect("configs dir")
        .map(|e| e.expect("dir entry").path())
        .filter(|p| p.extension().is_some_and(|e| e == "toml"))
        .collect();
    files.sort();
    assert!(files.len() >= 5, "expected at least 5 shipped scenarios, found {}: {files:?}", files.len());
    for f in &files {
        let s = Scenario::load(f).unwrap_or_else(|e| panic!("{} does not load: {e}", f.display()));
        assert_eq!(s.source, *f);
        assert!(!s.name.trim().is_empty(), "{}: empty name", f.display());
        assert!(s.ticks() > 0, "{}: no ticks", f.display());
        // The model's joint count is the type-level one of its sides.
        assert_eq!(s.setup.joints(), s.joints(), "{}", f.display());
        if s.robot != RobotModel::Urdf {
            assert_eq!(s.robot.as_str(), s.dispatch(RobotName), "{}", f.display());
        }
        assert!(s.tau_max_nm > 0.0 && s.tau_max_nm.is_finite());
    }
}

/// MODEL.md section 7: the paper's four scenarios run 20 s at 2 ms ticks with 4 RK4 sub-steps,
/// on the PHANToM, `tau_M = 0.2`, from `q_m = 0`, `q_s = (0.1, 0.1, -0.1)`.
#[test]
fn paper_scenarios_follow_model_section_7() {
    for name in ["comparison", "comparison-nopayload", "free-motion", "obstacle"] {
        let path = configs_dir().join(format!("{name}.toml"));
        let s = Scenario::load(&path).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(s.name, name);
        assert_eq!(s.period_us, 2000, "{name}");
        assert_eq!(s.ticks(), 10_000, "{name}");
        assert_eq!(s.substeps, 4, "{name}");
        assert_eq!(s.tau_max_nm, 0.2, "{name}");
        assert_eq!(s.controller, "paper", "{name}");
        assert_eq!(s.robot, RobotModel::Phantom, "{name}");
        let sides = phantom_sides(&s);
        assert_eq!(sides.master.initial.q.as_slice(), [0.0, 0.0, 0.0], "{name}");
        assert_eq!(sides.slave.initial.q.as_slice(), [0.1, 0.1, -0.1], "{name}");
        assert_eq!(sides.slave.plant.payload.is_some(), name != "comparison-nopayload", "{name}");
        assert_eq!(sides.slave.plant.wall.is_some(), name == "obstacle", "{name}");
    }
}

#[test]
fn missing_file_is_a_file_error() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("does-not-exist.toml");
    let err = Scenario::load(&path).expect_err("missing file must fail");
    check_error(&err, &path, "(file)", &["cannot read"]);
}

// ---------------------------------------------------------------------------------------------
// Overrides (command-line flags).

#[test]
fn set_duration_rejects_negative_and_nan() {
    let path = configs_dir().join("comparison.toml");
    let mut s = Scenario::load(&path).unwrap();
    let before = s.duration_s;
    let err = s.set_duration(-1.0).expect_err("negative duration must fail");
    assert!(err.field.contains("duration_s"), "{err}");
    assert!(err.reason.contains("> 0"), "{err}");
    assert_eq!(err.file, path);
    let err = s.set_duration(f64::NAN).expect_err("NaN duration must fail");
    assert!(err.field.contains("duration_s"), "{err}");
    assert!(err.reason.contains("finite"), "{err}");
    let err = s.set_duration(0.0).expect_err("zero duration must fail");
    assert!(err.field.contains("duration_s"), "{err}");
    assert_eq!(s.duration_s, before, "a refused duration must not change the scenario");
    s.set_duration(2.0).unwrap();
    assert_eq!(s.duration_s, 2.0);
    assert_eq!(s.ticks(), (2.0 * 1e6 / s.period_us as f64).round() as u64);
}

#[test]
fn set_rate_hz_changes_period() {
    let mut s = Scenario::load(&configs_dir().join("comparison.toml")).unwrap();
    s.set_rate_hz(1000.0).unwrap();
    assert_eq!(s.period_us, 1000);
    assert_eq!(s.rate_hz, 1000.0);
    assert_eq!(s.period_s(), 1e-3);
    let err = s.set_rate_hz(300.0).expect_err("300 Hz is not a whole number of microseconds");
    assert!(err.field.contains("rate_hz"), "{err}");
    assert!(err.reason.contains("whole number of microseconds"), "{err}");
    assert_eq!(s.period_us, 1000, "a refused rate must not change the period");
}

// ---------------------------------------------------------------------------------------------
// Bad files: syntax and schema.

#[test]
fn malformed_toml_reports_line() {
    let text = comparison_text();
    let bad = replace_once(&text, "substeps = 4 ", "substeps = = 4 ");
    let line = line_of(&bad, "substeps = = 4");
    expect_error(&bad, "(syntax)", &["malformed TOML", &format!("line {line}")]);
}

#[test]
fn unknown_top_level_field() {
    let text = comparison_text();
    let bad = replace_once(&text, "substeps = 4 ", "frobnicate = 1\nsubsteps = 4 ");
    let line = line_of(&bad, "frobnicate");
    expect_error(&bad, "frobnicate", &["unknown field", "frobnicate", &format!("line {line}")]);
}

#[test]
fn unknown_nested_field() {
    let text = comparison_text();
    let bad = replace_once(&text, "impedance = { mass_kg = 0.2,", "impedance = { foo = 1.0, mass_kg = 0.2,");
    let line = line_of(&bad, "foo = 1.0");
    expect_error(&bad, "master.impedance.foo", &["unknown field", "foo", &format!("line {line}")]);
}

#[test]
fn unknown_field_in_table_header_section() {
    let text = comparison_text();
    let bad = replace_once(&text, "[saturation]\n", "[saturation]\ntau_min_nm = 0.0\n");
    expect_error(&bad, "saturation.tau_min_nm", &["unknown field"]);
}

#[test]
fn wrong_type_string_for_number() {
    let text = comparison_text();
    let bad = replace_once(&text, "tau_max_nm = 0.2 ", "tau_max_nm = \"0.2\" ");
    expect_error(&bad, "saturation.tau_max_nm", &["invalid type"]);
}

#[test]
fn missing_required_top_level_field() {
    let text = comparison_text();
    let bad = replace_once(&text, "[saturation]\ntau_max_nm = 0.2", "[saturation]\n");
    expect_error(&bad, "saturation", &["missing field", "tau_max_nm"]);
}

// ---------------------------------------------------------------------------------------------
// Bad files: gains.

#[test]
fn nan_gain() {
    let text = comparison_text();
    // The first `k2 = 10.0` is in [paper.master].
    let bad = replace_all(&text, "k2 = 10.0", "k2 = nan");
    expect_error(&bad, "paper.master.k2", &["finite"]);
}

#[test]
fn zero_gain_k2() {
    let text = comparison_text();
    let bad = replace_all(&text, "k2 = 10.0", "k2 = 0.0");
    expect_error(&bad, "paper.master.k2", &["> 0", "got 0"]);
}

#[test]
fn negative_gain_p1_slave() {
    let text = comparison_text();
    let bad = replace_once(&text, "p1 = 22.25", "p1 = -1.0");
    expect_error(&bad, "paper.slave.p1", &["> 0", "got -1"]);
}

#[test]
fn negative_gain_p1_master() {
    let text = comparison_text();
    let bad = replace_once(&text, "p1 = 23.7", "p1 = -1.0");
    expect_error(&bad, "paper.master.p1", &["> 0", "got -1"]);
}

#[test]
fn psi11_times_dt_at_least_one() {
    let text = comparison_text();
    // dt = 2 ms, so psi11 = 600 gives psi11 dt = 1.2.
    let bad = replace_all(&text, "psi11 = 33.0", "psi11 = 600.0");
    expect_error(&bad, "paper.master.psi11", &["psi11 * dt must be < 1"]);
}

#[test]
fn psi11_times_dt_just_below_one_loads() {
    let text = comparison_text();
    // psi11 dt = 0.998 < 1: accepted (the positive control of the case above).
    let ok = replace_all(&text, "psi11 = 33.0", "psi11 = 499.0");
    let w = write_scenario(&ok);
    let s = Scenario::load(&w.path).unwrap_or_else(|e| panic!("{e}"));
    let paper = s.controller("paper").expect("the paper's table");
    let gains = paper.gains.downcast_ref::<PaperSides>().expect("the paper's gains");
    assert_eq!(gains.master.psi11, 499.0);
}

// ---------------------------------------------------------------------------------------------
// Bad files: delays.

#[test]
fn negative_delay_amplitude() {
    let text = comparison_text();
    let bad = replace_once(&text, "amplitude_s = 0.6,", "amplitude_s = -0.6,");
    expect_error(&bad, "delays.master_to_slave.amplitude_s", &[">= 0", "got -0.6"]);
}

#[test]
fn unknown_delay_kind() {
    let text = comparison_text();
    let bad = replace_once(&text, "kind = \"cos-squared\"", "kind = \"square-wave\"");
    expect_error(&bad, "delays.slave_to_master.kind", &["square-wave"]);
}

#[test]
fn missing_required_delay_field() {
    let text = comparison_text();
    let bad = replace_once(&text, "amplitude_s = 0.6, omega_rad_s = 1.0 }", "amplitude_s = 0.6 }");
    // Reported on the table (the kind decides what it needs), naming the field and the kind.
    expect_error(&bad, "delays.master_to_slave", &["missing field `omega_rad_s`", "required by kind \"sin-squared\""]);
}

#[test]
fn delay_field_not_used_by_kind() {
    let text = comparison_text();
    let bad = replace_once(
        &text,
        "amplitude_s = 0.6, omega_rad_s = 1.0 }",
        "amplitude_s = 0.6, omega_rad_s = 1.0, delay_s = 0.1 }",
    );
    expect_error(&bad, "delays.master_to_slave", &["`delay_s`", "not used by kind \"sin-squared\"", "`omega_rad_s`"]);
}

const M2S_LINE: &str = "master_to_slave = { kind = \"sin-squared\", amplitude_s = 0.6, omega_rad_s = 1.0 }";

/// The scenario with `master_to_slave` read from `trace_name` (relative to the scenario file),
/// written with `trace_body` unless `None`.
fn with_trace(trace_name: &str, trace_body: Option<&str>) -> (Written, String) {
    let text = comparison_text();
    let bad =
        replace_once(&text, M2S_LINE, &format!("master_to_slave = {{ kind = \"trace\", file = \"{trace_name}\" }}"));
    let w = write_scenario(&bad);
    if let Some(body) = trace_body {
        std::fs::write(w.path.parent().unwrap().join(trace_name), body).unwrap();
    }
    (w, bad)
}

#[test]
fn trace_file_good_loads() {
    let (w, _) = with_trace("good.csv", Some("t_s,delay_s\n0.0,0.1\n1.0,0.3 # comment\n\n2.0,0.2\n"));
    let s = Scenario::load(&w.path).unwrap_or_else(|e| panic!("{e}"));
    match &s.delay_master_to_slave {
        teleop_core::DelayProfile::Trace(t) => assert_eq!(t.points(), &[(0.0, 0.1), (1.0, 0.3), (2.0, 0.2)]),
        other => panic!("expected a trace, got {other:?}"),
    }
}

#[test]
fn trace_file_missing() {
    let (w, _) = with_trace("nope.csv", None);
    let err = Scenario::load(&w.path).expect_err("missing trace must fail");
    check_error(&err, &w.path, "delays.master_to_slave.file", &["cannot read", "nope.csv"]);
}

#[test]
fn trace_file_malformed() {
    let (w, _) = with_trace("bad.csv", Some("t_s,delay_s\n0.0,0.1\n1.0,abc\n"));
    let err = Scenario::load(&w.path).expect_err("malformed trace must fail");
    check_error(&err, &w.path, "delays.master_to_slave.file", &["bad.csv", "line 3"]);
}

#[test]
fn trace_file_non_increasing() {
    let (w, _) = with_trace("dec.csv", Some("t_s,delay_s\n0.0,0.1\n1.0,0.2\n1.0,0.3\n"));
    let err = Scenario::load(&w.path).expect_err("non-increasing trace must fail");
    check_error(&err, &w.path, "delays.master_to_slave.file", &["dec.csv", "strictly increasing"]);
}

#[test]
fn trace_file_empty() {
    let (w, _) = with_trace("empty.csv", Some("t_s,delay_s\n"));
    let err = Scenario::load(&w.path).expect_err("empty trace must fail");
    check_error(&err, &w.path, "delays.master_to_slave.file", &["empty.csv", "at least one point"]);
}

#[test]
fn trace_file_negative_delay() {
    let (w, _) = with_trace("neg.csv", Some("0.0,0.1\n1.0,-0.2\n"));
    let err = Scenario::load(&w.path).expect_err("negative trace delay must fail");
    check_error(&err, &w.path, "delays.master_to_slave.file", &["neg.csv", "delay >= 0"]);
}

// ---------------------------------------------------------------------------------------------
// Bad files: timing.

#[test]
fn rate_not_whole_microseconds() {
    let text = comparison_text();
    let bad = replace_once(&text, "rate_hz = 500.0 ", "rate_hz = 300.0 ");
    expect_error(&bad, "rate_hz", &["whole number of microseconds", "3333.33"]);
}

#[test]
fn rate_zero() {
    let text = comparison_text();
    let bad = replace_once(&text, "rate_hz = 500.0 ", "rate_hz = 0.0 ");
    expect_error(&bad, "rate_hz", &["> 0"]);
}

#[test]
fn duration_negative_in_file() {
    let text = comparison_text();
    let bad = replace_once(&text, "duration_s = 20.0", "duration_s = -20.0");
    expect_error(&bad, "duration_s", &["> 0"]);
}

// ---------------------------------------------------------------------------------------------
// Bad files: sides.

#[test]
fn wrong_vector_length() {
    let text = comparison_text();
    let bad = replace_once(&text, "initial_q_rad = [0.0, 0.0, 0.0]", "initial_q_rad = [0.0, 0.0]");
    expect_error(&bad, "master.initial_q_rad", &["3 entries", "got 2"]);
}

#[test]
fn wrong_vector_length_input() {
    let text = comparison_text();
    let bad = replace_once(&text, "amplitude_nm = [0.22, 0.2, 0.6]", "amplitude_nm = [0.22, 0.2]");
    expect_error(&bad, "master.input.amplitude_nm", &["3 entries", "got 2"]);
}

const PAYLOAD_LINE: &str =
    "payload = { mass_kg = 0.04, length_m = 0.06, damping_nms_per_rad = 2e-4, initial_angle_rad = 0.0 }";

fn with_wall(joint: usize) -> String {
    let text = comparison_text();
    replace_once(
        &text,
        PAYLOAD_LINE,
        &format!("{PAYLOAD_LINE}\nwall = {{ joint = {joint}, position_rad = 0.1, stiffness_nm_per_rad = 10.0, damping_nms_per_rad = 0.1 }}"),
    )
}

#[test]
fn wall_joint_out_of_range_high() {
    expect_error(&with_wall(4), "slave.wall.joint", &["1..=3", "got 4"]);
}

#[test]
fn wall_joint_out_of_range_zero() {
    expect_error(&with_wall(0), "slave.wall.joint", &["1..=3", "got 0"]);
}

#[test]
fn wall_joint_in_range_loads_zero_based() {
    let w = write_scenario(&with_wall(3));
    let s = Scenario::load(&w.path).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(phantom_sides(&s).slave.plant.wall.expect("wall").joint, 2, "1-based joint 3 is index 2");
}

// ---------------------------------------------------------------------------------------------
// Bad files: link, controller, robot.

#[test]
fn link_safe_not_above_hold() {
    let text = comparison_text();
    let bad = replace_once(&text, "safe_after_ms = 200.0", "safe_after_ms = 50.0");
    expect_error(&bad, "link.safe_after_ms", &["must be above hold_after_ms"]);
    let bad = replace_once(&text, "safe_after_ms = 200.0", "safe_after_ms = 40.0");
    expect_error(&bad, "link.safe_after_ms", &["must be above hold_after_ms"]);
}

#[test]
fn plausibility_defaults_and_values() {
    let text = comparison_text();
    let w = write_scenario(&text);
    let s = Scenario::load(&w.path).unwrap_or_else(|e| panic!("{e}"));
    // No [plausibility] in the shipped file: the documented defaults, echoed into the config.
    assert_eq!(s.plausibility, PlausibilitySpec { joint_margin_rad: 0.2, max_speed_rad_s: 20.0 });
    assert_eq!(s.plausibility, PlausibilitySpec::default());
    let echo = s.raw.plausibility.clone().expect("echoed");
    assert_eq!((echo.joint_margin_rad, echo.max_speed_rad_s), (Some(0.2), Some(20.0)));
    // The robot's limits, widened by the margin.
    let ranges = s.plausible_ranges(phantom_sides(&s));
    let want = [[-1.77, 1.77], [-1.2, 1.77], [-0.7, 2.2]];
    for (got, want) in ranges.iter().zip(want) {
        assert!((got[0] - want[0]).abs() < 1e-12 && (got[1] - want[1]).abs() < 1e-12, "{ranges:?}");
    }
    // Given values; one of them only.
    let w = write_scenario(&format!("{text}\n[plausibility]\njoint_margin_rad = 0.05\nmax_speed_rad_s = 8.0\n"));
    let s = Scenario::load(&w.path).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(s.plausibility, PlausibilitySpec { joint_margin_rad: 0.05, max_speed_rad_s: 8.0 });
    let w = write_scenario(&format!("{text}\n[plausibility]\nmax_speed_rad_s = 8.0\n"));
    let s = Scenario::load(&w.path).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(s.plausibility, PlausibilitySpec { joint_margin_rad: 0.2, max_speed_rad_s: 8.0 });
    // The echo loads again to the same bounds.
    let again = Scenario::from_document(&s.document, &w.path, &s.registry).expect("loads");
    assert_eq!(again.plausibility, s.plausibility);
}

#[test]
fn plausibility_bad_values() {
    let text = comparison_text();
    let bad = format!("{text}\n[plausibility]\njoint_margin_rad = -0.1\n");
    expect_error(&bad, "plausibility.joint_margin_rad", &["must be >= 0"]);
    let bad = format!("{text}\n[plausibility]\nmax_speed_rad_s = 0.0\n");
    expect_error(&bad, "plausibility.max_speed_rad_s", &["must be > 0"]);
    let bad = format!("{text}\n[plausibility]\nmax_speed_rad_s = nan\n");
    expect_error(&bad, "plausibility.max_speed_rad_s", &["finite"]);
    let bad = format!("{text}\n[plausibility]\nmax_velocity = 3.0\n");
    expect_error(&bad, "plausibility.max_velocity", &["unknown field"]);
}

#[test]
fn unknown_controller() {
    let text = comparison_text();
    let bad = replace_once(&text, "controller = \"paper\"", "controller = \"pid\"");
    expect_error(&bad, "controller", &["unknown controller \"pid\"", "paper, baseline, pd, wave"]);
}

/// A scenario needs tables only for the controllers it runs: without `[paper]` and `[baseline]`
/// it still loads when its `controller` is one it has; its default must be one it has.
#[test]
fn tables_only_for_the_controllers_a_scenario_runs() {
    let text = comparison_text();
    let cut = |text: &str, from: &str, to: &str| {
        let (a, b) = (text.find(from).expect("from"), text.find(to).expect("to"));
        format!("{}{}", &text[..a], &text[b..])
    };
    let pd_only = cut(&cut(&text, "# The paper's controller", "# P+d"), "# Wave variables", "# Link watchdog");
    let pd_only = replace_once(&pd_only, "controller = \"paper\"", "controller = \"pd\"");
    let w = write_scenario(&pd_only);
    let s = Scenario::load(&w.path).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(s.controller_names(), ["pd"]);
    let e = s.require_controller("paper").expect_err("no [paper]");
    assert!(e.reason.contains("no [paper] gains table") && e.reason.contains("gains for: pd"), "{e}");
    let w = write_scenario(&replace_once(&pd_only, "controller = \"pd\"", "controller = \"wave\""));
    let e = Scenario::load(&w.path).expect_err("its default has no table");
    assert_eq!(e.field, "controller");
    assert!(e.reason.contains("add [wave]"), "{e}");
    // A table of no registered controller is an unknown field, with the tables that would do.
    let w = write_scenario(&format!("{text}\n[pid]\nkp = 1.0\n"));
    let e = Scenario::load(&w.path).expect_err("an unknown table");
    assert!(e.reason.contains("unknown field `pid`") && e.reason.contains("paper, baseline, pd, wave"), "{e}");
}

/// A controller table's errors name the dotted field inside it and its line, as the schema's do.
#[test]
fn a_controller_tables_errors_name_the_field_and_line() {
    let text = comparison_text();
    let bad = replace_once(&text, "kp_nm = 0.12", "kp_nm = \"x\"");
    let e = expect_error(&bad, "baseline.kp_nm", &["invalid type", "line "]);
    let line = bad.lines().position(|l| l.starts_with("kp_nm = \"x\"")).expect("the line") + 1;
    assert!(e.reason.contains(&format!("line {line},")), "{e}");
    let bad = replace_once(&text, "lambda_per_rad = 5.0", "lambda_per_rad = 5.0\ngain = 1.0");
    expect_error(&bad, "baseline.gain", &["unknown field `gain`"]);
    let bad = replace_once(&text, "kp_nm = 0.12", "kp_nm = -0.12");
    expect_error(&bad, "baseline.kp_nm", &["must be > 0"]);
}

#[test]
fn unknown_robot_model() {
    let text = comparison_text();
    let bad = replace_once(&text, "model = \"phantom-1.5a\"", "model = \"ur5\"");
    expect_error(&bad, "robot.model", &["unknown variant `ur5`", "`phantom-1.5a`", "`planar-2link`"]);
}

#[test]
fn other_models_table_present() {
    let text = comparison_text();
    let planar = "[robot.\"planar-2link\"]\ngravity_m_s2 = 9.81\nl1_m = 0.20\nl2_m = 0.15\nm1_kg = 0.10\nm2_kg = 0.06\njoint_limits_rad = [[-1.6, 1.6], [-2.4, 2.4]]\n\n[delays]\n";
    let bad = replace_once(&text, "[delays]\n", planar);
    expect_error(&bad, "robot", &["`robot.\"planar-2link\"` is given", "robot.model is \"phantom-1.5a\""]);
}

#[test]
fn chosen_models_table_missing() {
    let text = comparison_text();
    let bad = replace_once(&text, "model = \"phantom-1.5a\"", "model = \"planar-2link\"");
    // The PHANToM table is still there: that is the first problem reported.
    expect_error(&bad, "robot", &["`robot.\"phantom-1.5a\"` is given", "robot.model is \"planar-2link\""]);
}

#[test]
fn chosen_models_table_missing_without_the_other() {
    let text = comparison_text();
    let start = text.find("[robot.\"phantom-1.5a\"]").unwrap();
    let end = text.find("[delays]").unwrap();
    let bad = format!("{}{}", &text[..start], &text[end..]);
    expect_error(&bad, "robot", &["missing the parameter table `robot.\"phantom-1.5a\"`"]);
}

#[test]
fn nested_error_in_model_table_keeps_its_path() {
    let text = comparison_text();
    let bad = replace_once(&text, "c = { mass_kg = 0.0249,", "c = { mass_kg = \"heavy\",");
    let line = line_of(&bad, "heavy");
    expect_error(&bad, "robot.phantom-1.5a.c.mass_kg", &["invalid type", &format!("line {line}")]);
}

// ---------------------------------------------------------------------------------------------
// Tagged tables: errors inside a kind keep their exact path and position.

#[test]
fn wrong_type_inside_a_delay_names_the_field() {
    let text = comparison_text();
    let bad = replace_once(&text, "amplitude_s = 0.6,", "amplitude_s = \"0.6\",");
    let line = line_of(&bad, "amplitude_s = \"0.6\"");
    expect_error(&bad, "delays.master_to_slave.amplitude_s", &["invalid type", &format!("line {line}")]);
}

#[test]
fn unknown_field_inside_a_delay_names_the_field() {
    let text = comparison_text();
    let bad = replace_once(&text, "amplitude_s = 0.6,", "amplitude_s = 0.6, phase_rad = 1.0,");
    expect_error(&bad, "delays.master_to_slave.phase_rad", &["unknown field", "phase_rad"]);
}

#[test]
fn delay_kind_missing() {
    let text = comparison_text();
    let bad = replace_once(&text, "{ kind = \"cos-squared\", ", "{ ");
    expect_error(&bad, "delays.slave_to_master", &["missing field `kind`"]);
}

#[test]
fn constant_delay_loads_and_a_trace_needs_its_file() {
    let text = comparison_text();
    let ok = replace_once(&text, M2S_LINE, "master_to_slave = { kind = \"constant\", delay_s = 0.05 }");
    let w = write_scenario(&ok);
    let s = Scenario::load(&w.path).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(s.delay_master_to_slave, teleop_core::DelayProfile::Constant { delay_s: 0.05 });
    let bad = replace_once(&text, M2S_LINE, "master_to_slave = { kind = \"trace\" }");
    expect_error(&bad, "delays.master_to_slave", &["missing field `file`", "\"trace\""]);
}

/// A negative omega is refused, as by the proxy's flags (the same check, `DelayProfile::checked`):
/// sin^2 and cos^2 are even, so it would only respell the profile of |omega|.
#[test]
fn negative_delay_omega() {
    let text = comparison_text();
    let bad = replace_once(&text, "omega_rad_s = 2.0 }", "omega_rad_s = -2.0 }");
    expect_error(&bad, "delays.slave_to_master.omega_rad_s", &[">= 0", "got -2"]);
    let bad = replace_once(&text, "omega_rad_s = 2.0 }", "omega_rad_s = nan }");
    expect_error(&bad, "delays.slave_to_master.omega_rad_s", &["finite", "got NaN"]);
}

#[test]
fn input_kind_fields() {
    let text = comparison_text();
    let line = "input = { kind = \"joint-torque\", amplitude_nm = [0.22, 0.2, 0.6],";
    let bad = replace_once(&text, line, "input = { kind = \"joint-torque\", amplitude_m = [0.22, 0.2, 0.6],");
    expect_error(&bad, "master.input", &["`amplitude_m`", "not used by kind \"joint-torque\""]);
    let bad = replace_once(&text, line, "input = { kind = \"joint-torque\",");
    expect_error(&bad, "master.input", &["missing field `amplitude_nm`", "\"joint-torque\""]);
    let bad = replace_once(&text, line, "input = { kind = \"wave\", amplitude_nm = [0.22, 0.2, 0.6],");
    expect_error(&bad, "master.input.kind", &["unknown variant `wave`", "`intended-point`", "`joint-torque`"]);
    let bad = replace_once(&text, line, "input = { kind = \"joint-torque\", amplitude_nm = [0.22, \"x\", 0.6],");
    expect_error(&bad, "master.input.amplitude_nm[1]", &["invalid type"]);
}

#[test]
fn intended_point_needs_three_entries_and_an_impedance() {
    let text = comparison_text();
    let line = "input = { kind = \"joint-torque\", amplitude_nm = [0.22, 0.2, 0.6], omega_rad_s = [0.5, 0.35, 0.8], phase_rad = [0.0, 0.0, 0.0] }";
    let point = "input = { kind = \"intended-point\", amplitude_m = [0.05, 0.03], omega_rad_s = [0.6, 1.0, 0.0], phase_rad = [0.0, 0.0, 0.0] }";
    expect_error(&replace_once(&text, line, point), "master.input.amplitude_m", &["3 entries", "x, y, z", "got 2"]);
    let no_hand =
        replace_once(&text, "impedance = { mass_kg = 0.2, damping_ns_per_m = 6.0, stiffness_n_per_m = 50.0 }\n", "");
    let point = point.replace("[0.05, 0.03]", "[0.05, 0.03, 0.0]");
    expect_error(&replace_once(&no_hand, line, &point), "master.input.kind", &["needs an impedance"]);
}

// ---------------------------------------------------------------------------------------------
// Typed sides and the dispatch.

/// The side data is what the plant gets: checked arrays of the robot's joint count.
#[test]
fn sides_are_typed_plant_data() {
    let s = Scenario::load(&configs_dir().join("comparison.toml")).unwrap();
    let sides = phantom_sides(&s);
    let m: &SideSpec<3> = sides.spec(teleop_core::SideName::Master);
    assert_eq!(m.plant.substeps, 4);
    assert_eq!(m.plant.gravity, 9.81);
    assert_eq!(m.plant.stops.expect("stops").limits, [[-1.57, 1.57], [-1.0, 1.57], [-0.5, 2.0]]);
    match m.plant.exogenous {
        teleop_core::plant::Exogenous::JointTorque(w) => {
            assert_eq!(w.map(|w| w.amplitude), [0.22, 0.2, 0.6]);
            assert_eq!(w.map(|w| w.omega_rad_s), [0.5, 0.35, 0.8]);
        }
        other => panic!("expected a joint torque, got {other:?}"),
    }
    let paper = s.require_controller("paper").expect("the paper's table");
    let side = s.side_for(sides, teleop_core::SideName::Slave, paper, Runner::Simulation);
    assert_eq!(side.plant.state.q.as_slice(), [0.1, 0.1, -0.1]);

    let planar = Scenario::load(&configs_dir().join("planar-free-motion.toml")).unwrap();
    assert_eq!(planar.robot, RobotModel::Planar);
    assert!(matches!(planar.setup, Setup::Planar(_)));
    assert_eq!(planar.joints(), 2);
    assert_eq!(planar.max_gravity_torque().len(), 2);
}

/// The `config` echo (summaries) is the scenario as run, every controller table included, and
/// validates again to the same scenario; `--duration` and `--rate-hz` are echoed.
#[test]
fn the_echoed_document_is_the_scenario_again() {
    let mut s = Scenario::load(&configs_dir().join("comparison.toml")).unwrap();
    s.set_duration(3.5).unwrap();
    s.set_rate_hz(1000.0).unwrap();
    let doc = &s.document;
    assert_eq!(
        doc["delays"]["master_to_slave"],
        toml::Value::Table(toml::from_str("kind = \"sin-squared\"\namplitude_s = 0.6\nomega_rad_s = 1.0").unwrap())
    );
    assert_eq!(doc["controller"].as_str(), Some("paper"));
    for table in ["paper", "baseline", "pd", "wave"] {
        assert!(doc.contains_key(table), "{table} is echoed");
    }
    assert_eq!(doc["plausibility"]["max_speed_rad_s"].as_float(), Some(20.0), "the defaults used are echoed");
    let json = serde_json::to_value(doc).unwrap();
    let back: toml::Table = serde_json::from_value(json).unwrap();
    assert_eq!(&back, doc, "the JSON echo reads back");
    let again = Scenario::from_document(doc, &s.source, &s.registry).unwrap();
    assert_eq!((again.duration_s, again.period_us), (3.5, 1000));
    assert_eq!(again.raw, s.raw);
    assert_eq!(again.controller_names(), s.controller_names());
}

/// `[slave.plant]`: the external plant's table, each field checked and named in its error;
/// the simulation refuses a scenario that names one.
#[test]
fn plant_tables_are_checked_and_the_simulation_refuses_an_external_one() {
    let base = comparison_text();
    let with = |table: &str| format!("{base}\n[slave.plant]\n{table}\n");
    let w = write_scenario(&with(
        "kind = \"external\"\naddress = \"127.0.0.1:9870\"\nreply_deadline_ms = 1.5\nhold_limit = 20\nconnect_timeout_s = 3.0",
    ));
    let s = Scenario::load(&w.path).expect("loads");
    let PlantSource::External(spec) = &s.slave_plant else { panic!("external: {:?}", s.slave_plant) };
    assert_eq!(spec.address, "127.0.0.1:9870".parse().expect("addr"));
    assert_eq!((spec.reply_deadline_ns, spec.hold_limit, spec.connect_timeout_s), (Some(1_500_000), 20, 3.0));
    assert_eq!(s.master_plant, PlantSource::Builtin);
    assert_eq!(s.joint_names, ["j1", "j2", "j3"]);
    let err = s.require_builtin_plants().expect_err("the simulation refuses it");
    check_error(&err, &w.path, "slave.plant", &["only in the nodes"]);
    // A builtin table is the same as none.
    let w = write_scenario(&with("kind = \"builtin\""));
    assert!(Scenario::load(&w.path).expect("loads").require_builtin_plants().is_ok());
    expect_error(&with("kind = \"external\""), "slave.plant.address", &["needs one"]);
    expect_error(&with("kind = \"external\"\naddress = \"localhost\""), "slave.plant.address", &["HOST:PORT"]);
    expect_error(
        &with("kind = \"external\"\naddress = \"127.0.0.1:1\"\nreply_deadline_ms = 2.0"),
        "slave.plant.reply_deadline_ms",
        &["shorter than the tick period (2 ms)"],
    );
    expect_error(
        &with("kind = \"external\"\naddress = \"127.0.0.1:1\"\nhold_limit = 0"),
        "slave.plant.hold_limit",
        &["at least 1"],
    );
    expect_error(&with("kind = \"mujoco\""), "slave.plant.kind", &["\"builtin\" or \"external\""]);
    expect_error(&with("kind = \"builtin\"\naddress = \"127.0.0.1:1\""), "slave.plant.address", &["only to kind"]);
    // A sensor model is of the built-in plant.
    let sensors = std::fs::read_to_string(configs_dir().join("comparison-sensors.toml")).expect("reads");
    expect_error(
        &format!("{sensors}\n[slave.plant]\nkind = \"external\"\naddress = \"127.0.0.1:1\"\n"),
        "slave.sensor",
        &["external plant"],
    );
}

/// A URDF robot's joint names are its moving joints' (what an external plant must serve).
#[test]
fn a_urdf_robots_joint_names_are_its_moving_joints() {
    let s = Scenario::load(&configs_dir().join("ur5e-comparison.toml")).expect("loads");
    assert_eq!(
        s.joint_names,
        ["shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint", "wrist_1_joint", "wrist_2_joint", "wrist_3_joint"]
    );
}
