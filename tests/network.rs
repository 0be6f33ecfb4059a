//! Black-box tests of the networked system: the real `master`, `slave` and `delay-proxy`
//! executables on loopback with ephemeral ports.

mod netutil;

use std::path::Path;
use std::time::Duration;

use netutil::*;

/// The `comparison` scenario for 10 s through the delay proxy with the paper's delays.
#[test]
fn comparison_through_the_delay_proxy_matches_the_simulation() {
    let _serial = serial();
    let dir = tempfile::tempdir().expect("temp dir");
    let out = dir.path();
    let scenario = config("comparison.toml");
    let duration = 10.0;
    Trio::start(&scenario, out, duration, Ports::free(), TrioOptions::default()).finish();

    let ms = read_json(&out.join("master/summary.json"));
    let ss = read_json(&out.join("slave/summary.json"));
    let ps = read_json(&out.join("proxy/summary.json"));
    let sim = simulate(&scenario, duration, &out.join("sim"));
    let report = format!("master {ms:#}\nslave {ss:#}\nproxy {ps:#}");

    for (name, node) in [("master", &ms), ("slave", &ss)] {
        let ticks = node["ticks"].as_u64().expect("ticks");
        let received = node["packets"]["received"].as_u64().expect("received");
        assert!(ticks as f64 >= 0.99 * duration * 500.0, "{name}: {ticks} ticks\n{report}");
        // Packets in both directions; the last ~T(t) worth are still in the proxy at the end.
        assert!(received as f64 > 0.9 * ticks as f64, "{name}: received {received} of ~{ticks}\n{report}");
        let rate = node["success_rate_last_100"].as_f64().expect("rate");
        assert!(rate >= 0.99, "{name}: success rate {rate}\n{report}");
        let overruns = node["overruns"].as_u64().expect("overruns");
        assert!((overruns as f64) < 0.01 * ticks as f64, "{name}: {overruns} missed deadlines in {ticks}\n{report}");
        for tau in f64s(&node["max_abs_torque_nm"]) {
            assert!(tau <= 0.2, "{name}: |tau| = {tau} > tau_M\n{report}");
        }
        assert_eq!(node["packets"]["rejected"].as_u64(), Some(0), "{name}\n{report}");
        assert_eq!(node["dropped_rows"].as_u64(), Some(0), "{name}\n{report}");
    }
    // |tau| <= tau_M in every recorded row, too.
    for side in ["master", "slave"] {
        let (header, rows) = read_csv(&out.join(side).join("samples.csv"));
        let cols: Vec<usize> = header
            .iter()
            .enumerate()
            .filter(|(_, h)| h.starts_with("tau") && !h.starts_with("taubar"))
            .map(|(i, _)| i)
            .collect();
        assert_eq!(cols.len(), 3, "{header:?}");
        for r in &rows {
            for &c in &cols {
                assert!(r[c].abs() <= 0.2, "{side}: tau {} in row {r:?}", r[c]);
            }
        }
    }
    // The applied delay follows T(t) within 1 ms at p99, both directions.
    for d in ["master_to_slave", "slave_to_master"] {
        let p99 = ps[d]["applied_minus_profile_us"]["p99"].as_f64().expect("p99");
        assert!(p99 <= 1000.0, "{d}: |applied - T| p99 = {p99} us\n{report}");
        assert!(ps[d]["forwarded"].as_u64().expect("forwarded") as f64 > 0.95 * duration * 500.0, "{d}\n{report}");
    }
    // Each side's RMS tracking error within 25 % of the in-process simulation.
    for (side, key) in [("master", "rms_error_master_rad"), ("slave", "rms_error_slave_rad")] {
        let node = if side == "master" { &ms } else { &ss };
        let got = norm(&f64s(&node[key]));
        let want = norm(&f64s(&sim[key]));
        assert!((got - want).abs() <= 0.25 * want, "{side}: RMS tracking error {got} vs simulation {want}\n{report}");
    }
}

/// Master and slave connected directly: no proxy, no added delay.
#[test]
fn direct_link_without_proxy_tracks_closely() {
    let _serial = serial();
    let dir = tempfile::tempdir().expect("temp dir");
    let out = dir.path();
    let scenario = zero_delay_scenario(out);
    let duration = 4.0;
    let (mut master, mut slave) = start_direct(&scenario, out, duration, 500);
    assert_eq!(master.wait(Duration::from_secs(20)), Some(0), "{}", master.log_text());
    assert_eq!(slave.wait(Duration::from_secs(20)), Some(0), "{}", slave.log_text());
    let ms = read_json(&out.join("master/summary.json"));
    let ss = read_json(&out.join("slave/summary.json"));
    let sim = simulate(&scenario, duration, &out.join("sim"));
    for (side, node, key) in [("master", &ms, "rms_error_master_rad"), ("slave", &ss, "rms_error_slave_rad")] {
        let ticks = node["ticks"].as_u64().expect("ticks") as f64;
        let received = node["packets"]["received"].as_u64().expect("received") as f64;
        assert!(received >= 0.99 * ticks, "{side}: received {received} in {ticks} ticks\n{node:#}");
        assert_eq!(node["packets"]["lost"].as_u64(), Some(0), "{side}\n{node:#}");
        assert!(node["success_rate_last_100"].as_f64().expect("rate") >= 0.99, "{side}\n{node:#}");
        // The direct link adds one tick of latency over the zero-delay simulation.
        let got = norm(&f64s(&node[key]));
        let want = norm(&f64s(&sim[key]));
        assert!(
            (got - want).abs() <= 0.25 * want + 1e-3,
            "{side}: RMS tracking error {got} vs simulation {want}\n{node:#}"
        );
    }
}

/// `free-motion.toml` with both delays set to zero, written into `dir`. (Not `comparison`: with
/// no delay its 0.6 Nm joint-3 input drives both arms into the joint stops, a different regime.)
fn zero_delay_scenario(dir: &Path) -> std::path::PathBuf {
    let text = std::fs::read_to_string(config("free-motion.toml")).expect("read free-motion.toml");
    let zero = r#"{ kind = "constant", delay_s = 0.0 }"#;
    let mut out = String::new();
    for line in text.lines() {
        if line.starts_with("master_to_slave =") {
            out.push_str(&format!("master_to_slave = {zero}\n"));
        } else if line.starts_with("slave_to_master =") {
            out.push_str(&format!("slave_to_master = {zero}\n"));
        } else {
            out.push_str(line);
            out.push('\n');
        }
    }
    assert!(out.matches("delay_s = 0.0").count() == 2, "delay lines not found in free-motion.toml");
    let path = dir.join("free-motion-zero-delay.toml");
    std::fs::write(&path, out).expect("write scenario");
    path
}
