//! The figures the loopback harness (`tests/network.rs`) asserts of a networked run, as one
//! function, so that a run elsewhere (two hosts, `tests/two_hosts.rs`) is held to the same.

use std::path::Path;

use super::proxy_counts::ProxyCounts;
use super::summary::norm;
use super::{simulate_at, NodeSummary, ProxySummary, Samples};

/// The run of `scenario` for `duration` s at `rate_hz` (the scenario's, or the nodes'
/// `--rate-hz`) in `out` (`master/`, `slave/`, `proxy/`) matches `tests/network.rs`'s figures:
/// both nodes ran at `rate_hz`, every deadline of the run either executed or counted as missed
/// (ticks + overruns = duration x rate, within 2), at most 5 % missed, > 90 % of the ticks
/// received, success rate >= 0.99 over the last 100, |tau| <= tau_M = 0.2 Nm in the summary and
/// in every row, nothing rejected, no row dropped; the proxy's applied delay within 1 ms of T(t)
/// at the median and within 10 ms for at least 95 % of them, > 95 % of the datagrams forwarded each way, nothing
/// refused; each side's RMS tracking error within 25 % of the in-process simulation at the same
/// rate (written to `out/sim`). Returns the figures, one line.
///
/// The margins are the machine's, stated: the hypervisor stalls a CPU for 10 ms now and then and
/// for 100 ms or more rarely, so how many deadlines a run misses depends on when it ran (a CI run
/// missed 57 of 5 000 on the slave in 10 s). 5 % allows 300 ms of stalls in the 6 s runs. The datagrams a stall
/// holds are released late by as much, so the applied delay is held to 1 ms at the median and to
/// 10 ms on all but 5 % of the datagrams (`packets.csv`): a run here had a 160 ms stall and an
/// applied-delay p99 of 142 ms. A proxy that loses the delay is off on most of them (forged timestamps:
/// every row after the attack, by up to 598 ms).
pub fn assert_networked_run(scenario: &Path, out: &Path, duration: f64, rate_hz: f64) -> String {
    let ms = NodeSummary::of_run(&out.join("master"));
    let ss = NodeSummary::of_run(&out.join("slave"));
    let ps = ProxySummary::of_run(&out.join("proxy"));
    let counts = ProxyCounts::of_run(&out.join("proxy"));
    let sim = simulate_at(scenario, duration, Some(rate_hz), &out.join("sim"));
    let report = format!("master {ms}\nslave {ss}\nproxy {ps}");
    // Each joint's actuator limit, from the scenario (one for all joints in the PHANToM's).
    let tau_max = teleop_scenario::Scenario::load(scenario).expect("the scenario loads").tau_max_per_joint_nm;

    let deadlines_of_run = duration * rate_hz;
    for (name, node) in [("master", &ms), ("slave", &ss)] {
        assert_eq!(node.rate_hz(), rate_hz, "{name} ran at another rate\n{report}");
        let (ticks, overruns) = (node.ticks(), node.overruns());
        let received = node.received();
        let deadlines = (ticks + overruns) as f64;
        assert!(
            (deadlines - deadlines_of_run).abs() <= 2.0,
            "{name}: {ticks} ticks + {overruns} missed is not the run's {deadlines_of_run} deadlines\n{report}",
        );
        assert!((overruns as f64) <= 0.05 * deadlines, "{name}: {overruns} missed deadlines in {deadlines}\n{report}");
        // Packets in both directions; the last ~T(t) worth are still in the proxy at the end.
        assert!(received as f64 > 0.9 * ticks as f64, "{name}: received {received} of ~{ticks}\n{report}");
        let rate = node.success_rate_last_100();
        assert!(rate >= 0.99, "{name}: success rate {rate}\n{report}");
        let taus = node.max_abs_torque();
        assert_eq!(taus.len(), tau_max.len(), "{name}: one max |tau| per joint\n{report}");
        for (j, (tau, limit)) in taus.iter().zip(&tau_max).enumerate() {
            assert!(tau <= limit, "{name}: joint {}: |tau| = {tau} > tau_M = {limit}\n{report}", j + 1);
        }
        assert_eq!(node.rejected(), 0, "{name}\n{report}");
        assert_eq!(node.dropped_rows(), 0, "{name}\n{report}");
    }
    for side in ["master", "slave"] {
        let samples = Samples::read(&out.join(side));
        let cols: Vec<&String> =
            samples.header().iter().filter(|h| h.starts_with("tau") && !h.starts_with("taubar")).collect();
        assert_eq!(cols.len(), tau_max.len(), "{:?}", samples.header());
        for (c, limit) in cols.into_iter().zip(&tau_max) {
            for (row, tau) in samples.column(c).into_iter().enumerate() {
                assert!(tau.abs() <= *limit, "{side}: {c} = {tau} in row {row} > tau_M = {limit}");
            }
        }
    }
    for d in ["master_to_slave", "slave_to_master"] {
        let (p50, p99) = (ps.applied_minus_profile_p50_us(d), ps.applied_minus_profile_p99_us(d));
        assert!(p50 <= 1000.0, "{d}: |applied - T| p50 = {p50} us\n{report}");
        let off = share_off_profile(&out.join("proxy"), d, 0.010);
        assert!(off <= 0.05, "{d}: {:.1} % of datagrams > 10 ms off T(t) (p99 {p99} us)\n{report}", 100.0 * off);
        assert!(ps.forwarded(d) as f64 > 0.95 * deadlines_of_run, "{d}\n{report}");
        // The nodes' own datagrams are all taken: from the right address, plausible, verified.
        let refused = (counts.refused_source(d), counts.bad_tag(d), counts.implausible_timestamp(d));
        assert_eq!(refused, (0, 0, 0), "{d}: refused (source, tag, timestamp)\n{report}");
    }
    let mut figures = String::new();
    for (side, node) in [("master", &ms), ("slave", &ss)] {
        let got = norm(&node.rms_error());
        let want = norm(&sim.rms_error(side));
        assert!((got - want).abs() <= 0.25 * want, "{side}: RMS tracking error {got} vs simulation {want}\n{report}");
        figures += &format!(
            "{side}: {} ticks, {} overruns, received {}, lateness p99 {} us, RMS error {got:.6} (sim {want:.6}) | ",
            node.ticks(),
            node.overruns(),
            node.received(),
            node.lateness().p99,
        );
    }
    figures += &format!(
        "proxy: forwarded {} / {}, |applied - T| p99 {} / {} us",
        ps.forwarded("master_to_slave"),
        ps.forwarded("slave_to_master"),
        ps.applied_minus_profile_p99_us("master_to_slave"),
        ps.applied_minus_profile_p99_us("slave_to_master"),
    );
    figures
}

/// The share of `direction`'s datagrams in `proxy_dir/packets.csv` whose applied delay is more
/// than `tolerance_s` off the profile's `T(t)`.
pub fn share_off_profile(proxy_dir: &Path, direction: &str, tolerance_s: f64) -> f64 {
    let path = proxy_dir.join("packets.csv");
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("read {}: {e}", path.display()));
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap_or("").split(',').collect();
    let col = |name: &str| header.iter().position(|h| *h == name).unwrap_or_else(|| panic!("no {name} in {header:?}"));
    let (dir, applied, profile) = (col("direction"), col("applied_delay_s"), col("profile_delay_s"));
    let short = match direction {
        "master_to_slave" => "m2s",
        "slave_to_master" => "s2m",
        other => panic!("no direction {other}"),
    };
    let (mut n, mut off) = (0u64, 0u64);
    for line in lines {
        let f: Vec<&str> = line.split(',').collect();
        if f.get(dir) != Some(&short) {
            continue;
        }
        let value = |i: usize| f.get(i).and_then(|x| x.parse::<f64>().ok()).unwrap_or(f64::NAN);
        n += 1;
        // A row that does not parse (NaN) counts as off.
        let within = (value(applied) - value(profile)).abs() <= tolerance_s;
        if !within {
            off += 1;
        }
    }
    assert!(n > 0, "no {short} rows in {}", path.display());
    off as f64 / n as f64
}
