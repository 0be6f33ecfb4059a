//! P+d and wave variables through the executables: the three-process
//! demo with each (its networked results held to the simulation as the paper's controller is),
//! wave's energy guard on every shipped scenario, the gain checks' text, and `teleop compare`
//! with every controller a scenario has.

use std::path::{Path, PathBuf};

use crate::util::figures::assert_networked_run;
use crate::util::{comparison_with, config, path_str, serial, teleop, Comparison, Ports, SimSummary, Trio};

/// `configs/comparison.toml` with `controller = "<kind>"`, so that the nodes and the
/// simulation the figures compare with both run `kind`.
fn comparison_running(dir: &Path, kind: &str) -> PathBuf {
    let from = "controller = \"paper\"";
    let text = std::fs::read_to_string(config("comparison")).expect("read comparison.toml");
    assert_eq!(text.matches(from).count(), 1, "one `{from}` line in comparison.toml");
    comparison_with(dir, &format!("comparison-{kind}.toml"), from, &format!("controller = \"{kind}\""))
}

/// The three-process demo with `kind` for 6 s through the proxy with the paper's delays, held
/// to `util::figures` (the paper's controller's figures: deadlines, packets, torque bound,
/// applied delay, RMS tracking error within 25 % of `teleop sim` with the same controller).
fn networked_run_matches_the_simulation(kind: &str) {
    let _serial = serial();
    let dir = tempfile::tempdir().expect("temp dir");
    let out = dir.path();
    let scenario = comparison_running(out, kind);
    let duration = 6.0;
    Trio::start(&scenario, out, duration, Ports::free(), Default::default()).finish(30);
    let figures = assert_networked_run(&scenario, out, duration, 500.0);
    // The nodes really ran `kind` (and the wave nodes logged waves, not velocities).
    let read = |side: &str| -> serde_json::Value {
        serde_json::from_str(&std::fs::read_to_string(out.join(side).join("summary.json")).expect("summary"))
            .expect("json")
    };
    let (ms, ss) = (read("master"), read("slave"));
    for (side, summary) in [("master", &ms), ("slave", &ss)] {
        assert_eq!(summary["controller"], kind, "{side}");
        let header = std::fs::read_to_string(out.join(side).join("samples.csv")).expect("samples");
        let header = header.lines().next().expect("a header");
        assert_eq!(header.contains(",wave"), kind == "wave", "{side}: {header}");
        assert_eq!(summary.get("wave_channel").is_some(), kind == "wave", "{side}");
    }
    if kind == "wave" {
        // Over the network too, each receiver used at most the energy the other side sent, per
        // joint (the guard is credited from accepted datagrams only).
        let joints = |v: &serde_json::Value, key: &str| -> Vec<f64> {
            v["wave_channel"][key].as_array().expect(key).iter().map(|x| x.as_f64().expect("number")).collect()
        };
        for (rx, tx, name) in [(&ms, &ss, "master"), (&ss, &ms, "slave")] {
            let (recv, sent) = (joints(rx, "e_recv_j"), joints(tx, "e_sent_j"));
            for j in 0..3 {
                assert!(recv[j] <= sent[j], "{name} joint {}: E_recv {} > E_sent {}", j + 1, recv[j], sent[j]);
                assert!(recv[j] > 0.0, "{name} joint {}: no wave energy used", j + 1);
            }
            println!("{name}: E_recv {recv:.5?} J of the peer's E_sent {sent:.5?} J");
        }
    }
    println!("{kind}: {figures}");
}

#[test]
fn wave_through_the_delay_proxy_matches_the_simulation() {
    networked_run_matches_the_simulation("wave");
}

#[test]
fn pd_through_the_delay_proxy_matches_the_simulation() {
    networked_run_matches_the_simulation("pd");
}

/// The shipped scenarios, by file stem, with their paths.
fn shipped() -> Vec<(String, PathBuf)> {
    let dir = crate::util::root().join("configs");
    let mut found: Vec<(String, PathBuf)> = std::fs::read_dir(&dir)
        .expect("configs/")
        .map(|e| e.expect("entry").path())
        .filter(|p| p.extension().is_some_and(|x| x == "toml"))
        .map(|p| (p.file_stem().expect("stem").to_string_lossy().into_owned(), p))
        .collect();
    found.sort();
    found
}

fn sim_wave(scenario: &Path, out: &Path) -> SimSummary {
    teleop(["sim", &path_str(scenario), "--controller", "wave", "--no-plots", "--out", &path_str(out)]).expect_code(0);
    SimSummary::of_run(out)
}

/// docs/CONTROLLERS.md 2.3: with the guard on, the energy the master's receiver used is at most what
/// the slave sent, and the other way round, per joint, at every tick (the summary's minimum of
/// `E_sent - E_recv` over the run's ticks), on every shipped scenario that has wave gains. The
/// scenarios without (the planar arm) refuse `--controller wave` with a message that says so.
#[test]
fn wave_energy_guard_holds_on_every_shipped_scenario() {
    let tmp = tempfile::tempdir().expect("temp dir");
    let mut checked = 0;
    for (name, path) in shipped() {
        let text = std::fs::read_to_string(&path).expect("read scenario");
        let out = tmp.path().join(&name);
        if !text.contains("\n[wave]") {
            let r = teleop(["sim", &path_str(&path), "--controller", "wave", "--no-plots", "--out", &path_str(&out)]);
            r.expect_code(2);
            assert!(r.stderr.contains("no [wave] gains table"), "{name}: {}", r.stderr);
            continue;
        }
        let s = sim_wave(&path, &out);
        assert_eq!(s.failure, None, "{name}");
        let p = s.passivity.as_ref().unwrap_or_else(|| panic!("{name}: no passivity in summary.json"));
        for (side, c) in [("master", &p.master), ("slave", &p.slave)] {
            // One entry per joint: the shipped arms have 2, 3 (the PHANToM), 6 and 7.
            let n = c.e_recv_j.len();
            assert!([2, 3, 6, 7].contains(&n), "{name} {side}: {n} joints");
            assert_eq!((c.min_sent_minus_received_j.len(), c.min_reservoir_j.len()), (n, n), "{name} {side}");
            for j in 0..n {
                let margin = c.min_sent_minus_received_j[j];
                assert!(margin >= 0.0, "{name} {side} joint {}: min E_sent - E_recv = {margin:e} J", j + 1);
                assert!(c.min_reservoir_j[j] >= 0.0, "{name} {side} joint {}: {:e}", j + 1, c.min_reservoir_j[j]);
                // The waves did carry energy (so the bound is not that of an idle channel).
                assert!(c.e_recv_j[j] > 1e-6, "{name} {side} joint {}: E_recv {:e}", j + 1, c.e_recv_j[j]);
            }
        }
        checked += 1;
    }
    assert!(checked >= 4, "only {checked} scenarios have wave gains");
}

/// The same test can fail: with the guard off and a rate gain that does not match the profile
/// (`f = 1` on the paper's time-varying delays) the channel creates energy, and the summary's
/// margin goes below zero on some joint (docs/CONTROLLERS.md 2.3 reports about -0.005 J).
#[test]
fn without_the_guard_the_channel_creates_energy() {
    let tmp = tempfile::tempdir().expect("temp dir");
    let text = std::fs::read_to_string(config("comparison")).expect("read");
    let text = text
        .replace("energy_guard = true", "energy_guard = false")
        .replace("delay_gain = \"profile\"", "delay_gain = \"off\"");
    let path = tmp.path().join("unguarded.toml");
    std::fs::write(&path, text).expect("write");
    // check-gains calls that channel not passive (exit 3); the run needs the flag.
    let r = teleop(["check-gains", &path_str(&path), "--controller", "wave"]);
    r.expect_code(3);
    assert!(r.stdout.contains("NOT PASSIVE"), "{}", r.stdout);
    let out = tmp.path().join("run");
    teleop([
        "sim",
        &path_str(&path),
        "--controller",
        "wave",
        "--allow-unproven-gains",
        "--no-plots",
        "--out",
        &path_str(&out),
    ])
    .expect_code(0);
    let s = SimSummary::of_run(&out);
    let p = s.passivity.as_ref().expect("passivity");
    let least = p
        .master
        .min_sent_minus_received_j
        .iter()
        .chain(&p.slave.min_sent_minus_received_j)
        .copied()
        .fold(f64::INFINITY, f64::min);
    assert!(least < -1e-4, "unguarded channel: least E_sent - E_recv {least:e} J");
    println!("unguarded, f = 1: least E_sent - E_recv = {least:e} J");
}

/// `teleop check-gains` prints docs/CONTROLLERS.md 1.4's and 2.8's reports for the defaults.
#[test]
fn check_gains_prints_the_pd_and_wave_reports() {
    let r = teleop(["check-gains", &path_str(&config("comparison"))]);
    r.expect_code(0);
    for line in [
        "controller pd: P+d (Nuno et al. IJRR 2009; Automatica 2011). Condition (PD-2) reconstructed.",
        "delays  Tbar_m = 0.604 s (0.6 + 2 dt)  Tbar_s = 0.404 s (0.4 + 2 dt)  (rate bound not used)",
        "1..3   0.700  0.700  0.500  0.300  0.6000     0.4979             1.205  OK   2.319",
        "largest proven Tbar_m + Tbar_s = 2 sqrt(B_m B_s / (K_m K_s)) = 1.1066 s",
        "verdict: PROVEN (continuous time, unsaturated, exact gravity)",
        "controller wave: Niemeyer & Slotine 1991/2004; delay gain Lozano, Chopra & Spong 2002",
        "delay gain: profile   max dT_m/dt = 0.600  max dT_s/dt = 0.800   (< 1: defined)   f in [0.447, 1.342]",
        "virtual tool: T = (Tbar_m + Tbar_s)/2 = 0.504 s, mass b T = 0.101, stiffness b/T = 0.397",
        "verdict: channel PASSIVE; closed loop not proven (lambda > 0, saturation P)",
    ] {
        assert!(r.stdout.lines().any(|l| l == line), "missing line {line:?} in:\n{}", r.stdout);
    }
    // (PD-2) fails when the master's damping is at the boundary of 1.6-3's example.
    let tmp = tempfile::tempdir().expect("temp dir");
    let text = std::fs::read_to_string(config("comparison")).expect("read");
    let text = text.replace("b_nms_per_rad = [0.5, 0.5, 0.5]", "b_nms_per_rad = [0.4, 0.5, 0.5]");
    let path = tmp.path().join("soft.toml");
    std::fs::write(&path, text).expect("write");
    let r = teleop(["check-gains", &path_str(&path), "--controller", "pd"]);
    r.expect_code(3);
    assert!(r.stdout.contains("verdict: NOT PROVEN (failed: joint 1: (PD-2)"), "{}", r.stdout);
}

/// The planar arm has no P+d or wave gains: check-gains and compare say so, and a node refuses
/// the controller at start (exit 2) rather than running defaults meant for the PHANToM.
#[test]
fn a_scenario_without_gains_says_so() {
    let planar = config("planar-free-motion");
    let r = teleop(["check-gains", &path_str(&planar)]);
    r.expect_code(0);
    assert!(r.stdout.contains("not run: pd, wave (scenario planar-free-motion has no gains table"), "{}", r.stdout);
    let r = teleop(["check-gains", &path_str(&planar), "--controller", "pd"]);
    r.expect_code(2);
    assert!(r.stderr.contains("controller pd is not available in this scenario"), "{}", r.stderr);
    let tmp = tempfile::tempdir().expect("temp dir");
    let r = crate::util::run(
        std::process::Command::new(crate::util::MASTER)
            .args([&path_str(&planar), "--bind", "127.0.0.1:0", "--peer", "127.0.0.1:9", "--controller", "wave"])
            .args(["--out", &path_str(&tmp.path().join("m")), "--rt", "off"]),
    );
    r.expect_code(2);
    assert!(r.stderr.contains("no [wave] gains table"), "{}", r.stderr);
}

/// `teleop compare configs/comparison.toml` runs the four controllers side by side.
#[test]
fn compare_runs_every_controller_the_scenario_has() {
    let tmp = tempfile::tempdir().expect("temp dir");
    let out = tmp.path().join("cmp");
    let r = teleop([
        "compare",
        &path_str(&config("comparison")),
        "--duration",
        "4",
        "--no-plots",
        "--out",
        &path_str(&out),
    ]);
    r.expect_code(0);
    let head = r.stdout.lines().nth(1).expect("a header line");
    let cols: Vec<&str> = head.split_whitespace().collect();
    assert_eq!(cols, ["metric", "paper", "baseline", "[34]", "P+d", "wave"], "{}", r.stdout);
    assert!(r.stdout.contains("wave: min E_sent - E_recv (J)"), "{}", r.stdout);
    let json = Comparison::read(&out.join("comparison.json"));
    for kind in ["paper", "baseline", "pd", "wave"] {
        let run = json.run(kind);
        assert_eq!(run.controller, kind);
        assert_eq!(run.passivity.is_some(), kind == "wave", "{kind}");
        assert!(
            run.rms_sync_error_rad.iter().all(|e| e.is_finite() && *e < 0.5),
            "{kind}: {:?}",
            run.rms_sync_error_rad
        );
    }
}
