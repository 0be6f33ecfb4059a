//! Black-box tests of the `teleop` executable.

use std::net::UdpSocket;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use crate::util::api;
use crate::util::proc::session_time_s;
use crate::util::proxy_counts::ProxyCounts;
use crate::util::{
    comparison_with, config, is_png, path_str, serial, teleop, Comparison, NodeSummary, Ports, Samples, SimSummary,
    Trio,
};

/// Rows of `samples.csv` for 2 s at the shipped 500 Hz.
const TWO_SECOND_ROWS: usize = 1000;

#[test]
fn sim_writes_samples_summary_and_plots() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("run");
    let r = teleop(["sim", &path_str(&config("comparison")), "--duration", "2", "--out", &path_str(&out)]);
    r.expect_code(0);

    // (Samples::read checks that every line is as wide as the header.)
    let samples = Samples::read(&out);
    assert_eq!(samples.len(), TWO_SECOND_ROWS, "one line per tick");
    for col in ["t", "qm1", "qm3", "qs1", "qs3", "taum1", "taus3", "em1", "es3"] {
        assert!(samples.header().iter().any(|h| h == col), "header lacks {col}: {:?}", samples.header());
    }

    let summary = SimSummary::of_run(&out);
    for key in [
        "scenario",
        "controller",
        "duration_s",
        "ticks",
        "rms_sync_error_rad",
        "max_sync_error_rad",
        "rms_error_master_rad",
        "rms_error_slave_rad",
        "max_abs_torque_nm.master",
        "max_abs_torque_nm.slave",
        "saturated_fraction.master",
        "saturated_fraction.slave",
        "wall_time_s",
        "real_time_factor",
        "gain_check",
        "config",
    ] {
        assert!(summary.has(key), "summary.json lacks {key}");
    }
    assert_eq!(summary.scenario, "comparison");
    assert_eq!(summary.controller, "paper", "the file's controller is the default");
    assert_eq!(summary.ticks, TWO_SECOND_ROWS as u64);
    let dur = summary.duration_s;
    assert!((dur - 2.0).abs() < 1e-9, "duration_s = {dur}");
    assert_eq!(summary.rms_sync_error_rad.len(), 3);
    assert_eq!(api::scenario_of(&summary.config).duration_s, 2.0, "config echoes the --duration override");
    assert!(summary.gain_check.proven);
    let tau_max = summary.tau_max_nm;
    for side in ["master", "slave"] {
        for v in summary.max_abs_torque(side) {
            assert!(v <= tau_max, "{side} torque {v} above tau_M");
        }
    }

    assert!(is_png(&out.join("positions.png")), "positions.png");
    assert!(is_png(&out.join("torques.png")), "torques.png");
}

#[test]
fn sim_twice_gives_identical_samples() {
    let tmp = tempfile::tempdir().unwrap();
    let (a, b) = (tmp.path().join("a"), tmp.path().join("b"));
    for dir in [&a, &b] {
        teleop(["sim", &path_str(&config("comparison")), "--duration", "2", "--no-plots", "--out", &path_str(dir)])
            .expect_code(0);
    }
    let (x, y) = (std::fs::read(a.join("samples.csv")).unwrap(), std::fs::read(b.join("samples.csv")).unwrap());
    assert!(!x.is_empty());
    assert!(x == y, "samples.csv differs between two identical runs");
    assert!(!a.join("positions.png").exists(), "--no-plots wrote a plot");
}

#[test]
fn sim_with_baseline_controller() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("base");
    teleop([
        "sim",
        &path_str(&config("comparison")),
        "--controller",
        "baseline",
        "--duration",
        "2",
        "--no-plots",
        "--out",
        &path_str(&out),
    ])
    .expect_code(0);
    let summary = SimSummary::of_run(&out);
    assert_eq!(summary.controller, "baseline");
    assert_eq!(summary.gain_check.controller, "baseline");
}

#[test]
fn check_gains_on_shipped_config() {
    let r = teleop(["check-gains", &path_str(&config("comparison"))]);
    r.expect_code(0);
    // MODEL.md section 4: for the paper's gains theta may be anything in (0, 5.5).
    assert!(r.stdout.contains("feasible theta: (0, 5.5"), "stdout:\n{}", r.stdout);
    assert!(!r.stdout.contains("FAIL"), "stdout:\n{}", r.stdout);
}

/// `P2 = 0.5` is below `Ttilde = 0.8` (the bound on `|dT/dt|` of the paper's delays).
fn p2_too_small(dir: &Path) -> PathBuf {
    comparison_with(dir, "p2.toml", "p2 = 2.0", "p2 = 0.5")
}

#[test]
fn check_gains_fails_on_small_p2() {
    let tmp = tempfile::tempdir().unwrap();
    let path = p2_too_small(tmp.path());
    let r = teleop(["check-gains", &path_str(&path)]);
    r.expect_code(3);
    let fail_lines: Vec<&str> = r.stdout.lines().filter(|l| l.contains("FAIL")).collect();
    assert!(fail_lines.iter().any(|l| l.contains("P2 >= Ttilde")), "stdout:\n{}", r.stdout);
    assert!(
        fail_lines.iter().filter(|l| !l.contains("conditions FAIL")).all(|l| l.contains("P2")),
        "only the P2 condition should fail:\n{}",
        r.stdout
    );
}

#[test]
fn sim_refuses_unproven_gains_unless_allowed() {
    let tmp = tempfile::tempdir().unwrap();
    let path = p2_too_small(tmp.path());
    let out = tmp.path().join("refused");
    let r = teleop(["sim", &path_str(&path), "--duration", "2", "--no-plots", "--out", &path_str(&out)]);
    r.expect_code(3);
    assert!(r.stderr.contains("P2 >= Ttilde"), "stderr:\n{}", r.stderr);
    assert!(!out.join("samples.csv").exists(), "a refused run wrote samples");

    let out = tmp.path().join("allowed");
    let r = teleop([
        "sim",
        &path_str(&path),
        "--duration",
        "2",
        "--no-plots",
        "--allow-unproven-gains",
        "--out",
        &path_str(&out),
    ]);
    r.expect_code(0);
    let summary = SimSummary::of_run(&out);
    assert!(!summary.gains_proven);
    assert!(!summary.gain_check.proven);
}

/// `configs/comparison.toml` with an unknown field `master.impedance.foo`.
fn unknown_field_config(dir: &Path) -> PathBuf {
    comparison_with(dir, "bad.toml", "impedance = { mass_kg = 0.2,", "impedance = { foo = 1.0, mass_kg = 0.2,")
}

#[test]
fn bad_config_exits_2_with_one_message() {
    let tmp = tempfile::tempdir().unwrap();
    let path = unknown_field_config(tmp.path());
    let out = tmp.path().join("out");
    let r = teleop(["sim", &path_str(&path), "--duration", "2", "--out", &path_str(&out)]);
    r.expect_code(2);
    let lines: Vec<&str> = r.stderr.lines().filter(|l| !l.trim().is_empty()).collect();
    assert_eq!(lines.len(), 1, "one message on stderr:\n{}", r.stderr);
    let msg = lines[0];
    assert!(msg.contains(&path.display().to_string()), "names the file: {msg}");
    assert!(msg.contains("foo") && msg.contains("unknown field"), "names the problem: {msg}");
    assert!(!out.exists(), "no output for a bad file");
    assert!(r.stdout.trim().is_empty(), "nothing on stdout: {}", r.stdout);
}

/// A scenario whose slave runs in another process (`[slave.plant]`, PLANT-BRIDGE.md) is refused
/// by the simulation, which integrates the built-in model: exit 2, the field named, no output.
#[test]
fn sim_refuses_a_scenario_with_an_external_plant() {
    let tmp = tempfile::tempdir().unwrap();
    let text = std::fs::read_to_string(config("comparison")).expect("read");
    let path = tmp.path().join("external.toml");
    std::fs::write(&path, format!("{text}\n[slave.plant]\nkind = \"external\"\naddress = \"127.0.0.1:9870\"\n"))
        .expect("write");
    let out = tmp.path().join("out");
    let r = teleop(["sim", &path_str(&path), "--duration", "1", "--out", &path_str(&out)]);
    r.expect_code(2);
    assert!(r.stderr.contains("field `slave.plant`") && r.stderr.contains("only in the nodes"), "{}", r.stderr);
    assert!(!out.join("summary.json").exists(), "nothing ran");
}

#[test]
fn bad_config_message_names_the_dotted_field() {
    let tmp = tempfile::tempdir().unwrap();
    let path = unknown_field_config(tmp.path());
    let r = teleop(["check-gains", &path_str(&path)]);
    r.expect_code(2);
    // ConfigError's Display: `{file}: field `{field}`: {reason}`.
    let want = format!("{}: field `master.impedance.foo`: ", path.display());
    assert!(r.stderr.contains(&want), "stderr should contain {want:?}:\n{}", r.stderr);
}

#[test]
fn bad_duration_flag_exits_2() {
    let tmp = tempfile::tempdir().unwrap();
    for bad in ["--duration=-1", "--duration=nan", "--duration=0"] {
        let r = teleop(["sim", &path_str(&config("comparison")), bad, "--out", &path_str(&tmp.path().join("out"))]);
        r.expect_code(2);
        assert!(r.stderr.contains("duration_s"), "{bad}: stderr:\n{}", r.stderr);
        assert!(!tmp.path().join("out").exists(), "{bad}: wrote output");
    }
}

#[test]
fn missing_file_exits_2() {
    let tmp = tempfile::tempdir().unwrap();
    let path = tmp.path().join("no-such.toml");
    let r = teleop(["sim", &path_str(&path), "--out", &path_str(&tmp.path().join("out"))]);
    r.expect_code(2);
    assert!(r.stderr.contains("no-such.toml"), "stderr:\n{}", r.stderr);
    let r = teleop(["check-gains", &path_str(&path)]);
    r.expect_code(2);
}

#[test]
fn bad_usage_exits_2() {
    teleop(["no-such-command"]).expect_code(2);
    teleop(["sim"]).expect_code(2);
}

#[test]
fn compare_writes_table_json_and_plot() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("cmp");
    let r = teleop(["compare", &path_str(&config("comparison")), "--duration", "2", "--out", &path_str(&out)]);
    r.expect_code(0);
    assert!(r.stdout.contains("paper") && r.stdout.contains("baseline"), "stdout:\n{}", r.stdout);
    assert!(r.stdout.contains("RMS sync error joint 3"), "stdout:\n{}", r.stdout);
    let json = Comparison::read(&out.join("comparison.json"));
    for side in ["paper", "baseline"] {
        let run = json.run(side);
        assert_eq!(run.controller, side);
        assert_eq!(run.ticks, TWO_SECOND_ROWS as u64);
        // The per-controller summaries agree with the sub-directories' summary.json.
        let sub = SimSummary::of_run(&out.join(side));
        assert_eq!(sub.rms_sync_error_rad, run.rms_sync_error_rad, "{side}");
    }
    assert!(is_png(&out.join("sync-error.png")), "sync-error.png");
}

#[test]
fn plot_on_sim_output_and_on_empty_dir() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("run");
    teleop(["sim", &path_str(&config("comparison")), "--duration", "2", "--no-plots", "--out", &path_str(&out)])
        .expect_code(0);
    assert!(!out.join("positions.png").exists());
    let r = teleop(["plot", &path_str(&out)]);
    r.expect_code(0);
    assert!(is_png(&out.join("positions.png")), "positions.png");
    assert!(is_png(&out.join("torques.png")), "torques.png");

    let empty = tmp.path().join("empty");
    std::fs::create_dir(&empty).unwrap();
    let r = teleop(["plot", &path_str(&empty)]);
    r.no_panic();
    assert!(matches!(r.code, Some(c) if c != 0), "plot on an empty dir: exit {:?}", r.code);
    assert!(!r.stderr.trim().is_empty(), "plot on an empty dir prints a message");
    assert!(r.stderr.contains("samples.csv"), "the message names the missing file:\n{}", r.stderr);
}

/// Every rejection reason of a node's `summary.json` (`packets.rejected_by_reason`), in the
/// order of PROTOCOL.md's checks.
const REJECTION_REASONS: [&str; 17] = [
    "wrong_sender",
    "length",
    "magic",
    "old_version",
    "version",
    "unauthenticated",
    "bad_tag",
    "unexpected_tag",
    "kind",
    "joint_count",
    "flags",
    "non_finite",
    "implausible",
    "old_session",
    "unproven_session",
    "replay",
    "sequence_jump",
];

/// The cells of the report's row named `name` (the first 34 columns), split at whitespace;
/// panics if there is no such row or more than one.
#[track_caller]
fn report_row<'a>(report: &'a str, name: &str) -> Vec<&'a str> {
    let rows: Vec<&str> =
        report.lines().filter(|l| l.len() > 34 && l.is_char_boundary(34) && l[..34].trim() == name).collect();
    assert_eq!(rows.len(), 1, "{} rows named {name:?} in the report:\n{report}", rows.len());
    rows[0][34..].split_whitespace().collect()
}

/// A datagram of `len` bytes that starts with `TLOP` and `version` (little-endian), zeros after;
/// `flags` at byte 40 (PROTOCOL.md's layout, the same in versions 2 and 3).
fn datagram(version: u16, flags: u8, len: usize) -> Vec<u8> {
    let mut d = vec![0u8; len];
    d[..4].copy_from_slice(b"TLOP");
    d[4..6].copy_from_slice(&version.to_le_bytes());
    d[40] = flags;
    d
}

/// `teleop report` on a real three-process run shows the link counters with the summaries'
/// values: the node's `packets.handshake` and every rejection reason, the proxy's
/// `refused_source`, `bad_tag`, `unparsed_header` and `implausible_timestamp` per direction. The run (no key) is
/// sent, from a socket of the test, short, version 2 and tagged datagrams straight to the
/// slave and datagrams to both of the proxy's ports, so that some counters are not zero.
#[test]
fn report_shows_the_link_counters_of_a_real_run() {
    let _serial = serial();
    let dir = tempfile::tempdir().expect("temp dir");
    let out = dir.path();
    let duration = 3.0;
    let ports = Ports::free();
    let mut trio = Trio::start(&config("comparison"), out, duration, ports, Default::default());
    let waited = Instant::now();
    while session_time_s(trio.start_ms) < 1.0 {
        assert!(waited.elapsed() < Duration::from_secs(10), "the run did not start");
        std::thread::sleep(Duration::from_millis(10));
    }
    let stranger = UdpSocket::bind("127.0.0.1:0").expect("bind");
    let sends: [(Vec<u8>, _, usize); 5] = [
        (vec![0x54; 10], ports.slave, 5),        // length
        (datagram(2, 0, 92), ports.slave, 7),    // old_version
        (datagram(3, 1, 116), ports.slave, 3),   // unexpected_tag (the slave has no key)
        (datagram(3, 0, 100), ports.proxy_m, 4), // refused_source, master -> slave
        (datagram(3, 0, 100), ports.proxy_s, 6), // refused_source, slave -> master
    ];
    for (bytes, to, n) in &sends {
        for _ in 0..*n {
            stranger.send_to(bytes, to).expect("send");
        }
    }
    trio.finish(30);
    let r = teleop(["report", &path_str(out)]);
    r.expect_code(0);
    let report = &r.stdout;
    let (ms, ss) = (NodeSummary::of_run(&out.join("master")), NodeSummary::of_run(&out.join("slave")));
    let pc = ProxyCounts::of_run(&out.join("proxy"));

    let both = |m: u64, s: u64| vec![m.to_string(), s.to_string()];
    assert_eq!(report_row(report, "packets handshake (not used)"), both(ms.handshake(), ss.handshake()), "{report}");
    assert_eq!(report_row(report, "packets rejected"), both(ms.rejected(), ss.rejected()), "{report}");
    for reason in REJECTION_REASONS {
        let want = both(ms.rejected_by(reason), ss.rejected_by(reason));
        assert_eq!(report_row(report, &format!("rejected: {reason}")), want, "{reason}\n{report}");
    }
    assert_eq!(report_row(report, "own state out of bounds (safe)"), ["no", "no"], "{report}");
    let dirs = |f: &dyn Fn(&str) -> u64| vec![f("master_to_slave").to_string(), f("slave_to_master").to_string()];
    assert_eq!(report_row(report, "received"), dirs(&|d| pc.received(d)), "{report}");
    assert_eq!(report_row(report, "refused: source (not its node)"), dirs(&|d| pc.refused_source(d)), "{report}");
    assert_eq!(report_row(report, "refused: bad_tag"), dirs(&|d| pc.bad_tag(d)), "{report}");
    assert_eq!(report_row(report, "implausible_timestamp"), dirs(&|d| pc.implausible_timestamp(d)), "{report}");
    assert_eq!(report_row(report, "refused: unparsed_header"), dirs(&|d| pc.unparsed_header(d)), "{report}");
    assert_eq!(report_row(report, "proxy verifies tags"), ["no"], "{report}");

    // The counters the test provoked are not zero (loopback delivers them all, but a row of
    // zeros would show nothing about the report).
    for reason in ["length", "old_version", "unexpected_tag"] {
        assert!(ss.rejected_by(reason) > 0, "slave: no {reason} rejection\n{ss}");
    }
    for d in ["master_to_slave", "slave_to_master"] {
        assert!(pc.refused_source(d) > 0, "proxy {d}: nothing refused by source\n{report}");
    }
    println!("{report}");

    // A proxy summary of another layout is named as such (`ProxySummary::read` checks the
    // version first), and the node rows still print.
    let path = out.join("proxy/summary.json");
    let text = std::fs::read_to_string(&path).expect("read the proxy summary");
    let mut v: serde_json::Value = serde_json::from_str(&text).expect("JSON");
    v["schema_version"] = 99.into();
    std::fs::write(&path, v.to_string()).expect("write");
    let r = teleop(["report", &path_str(out)]);
    r.expect_code(0);
    let note = format!(
        "delay proxy: {}: proxy summary schema version 99, this build reads {}",
        path.display(),
        teleop_proxy::summary::SCHEMA_VERSION
    );
    assert!(r.stdout.contains(&note), "no {note:?} in\n{}", r.stdout);
    assert_eq!(
        report_row(&r.stdout, "rejected: old_version"),
        both(ms.rejected_by("old_version"), ss.rejected_by("old_version"))
    );
}

/// `teleop sim --rate-hz` runs at that rate (1 kHz: twice the rows of 500 Hz) and refuses a
/// rate whose period is not a whole number of microseconds, naming the flag.
#[test]
fn sim_rate_flag_sets_the_rate_and_is_checked() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("run");
    let scenario = path_str(&config("comparison"));
    teleop(["sim", &scenario, "--duration", "2", "--rate-hz", "1000", "--no-plots", "--out", &path_str(&out)])
        .expect_code(0);
    assert_eq!(SimSummary::of_run(&out).rate_hz, 1000.0);
    assert_eq!(Samples::read(&out).len(), 2 * TWO_SECOND_ROWS);
    let r = teleop(["sim", &scenario, "--rate-hz", "300", "--no-plots", "--out", &path_str(&tmp.path().join("bad"))]);
    r.expect_code(2);
    assert!(r.stderr.contains("--rate-hz"), "the message names the flag:\n{}", r.stderr);
}
