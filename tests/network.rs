//! Black-box tests of the networked system: the real `master`, `slave` and `delay-proxy`
//! executables on loopback with ephemeral ports.

use std::time::Duration;

use crate::util::attack::zero_delay_free_motion;
use crate::util::figures::assert_networked_run;
use crate::util::proc::session_time_s;
use crate::util::summary::norm;
use crate::util::{config, serial, simulate, start_direct, start_in, NodeSummary, Ports, Trio, TrioOptions};

/// The `comparison` scenario for 6 s through the delay proxy with the paper's delays.
#[test]
fn comparison_through_the_delay_proxy_matches_the_simulation() {
    let _serial = serial();
    let dir = tempfile::tempdir().expect("temp dir");
    let out = dir.path();
    let scenario = config("comparison");
    let duration = 6.0;
    Trio::start(&scenario, out, duration, Ports::free(), Default::default()).finish(30);
    // The same figures the two-host test holds a run to (`util::figures`), at the scenario's
    // 500 Hz.
    let figures = assert_networked_run(&scenario, out, duration, 500.0);
    println!("loopback: {figures}");
}

/// The same at 1 kHz (a 1 ms tick, as libfranka's): both nodes with `--rate-hz 1000`, held to
/// the same figures against the in-process simulation at 1 kHz. (The proxy has no tick: it
/// releases each datagram at its own instant, whatever the rate.)
#[test]
fn comparison_at_1_khz_through_the_delay_proxy_matches_the_simulation() {
    let _serial = serial();
    let dir = tempfile::tempdir().expect("temp dir");
    let out = dir.path();
    let scenario = config("comparison");
    let duration = 6.0;
    let opts = TrioOptions { node_flags: &["--rate-hz", "1000"], ..Default::default() };
    Trio::start(&scenario, out, duration, Ports::free(), opts).finish(30);
    let figures = assert_networked_run(&scenario, out, duration, 1000.0);
    println!("loopback at 1 kHz: {figures}");
}

/// Two 7-joint Panda arms at their 1 kHz and two 6-joint UR5e arms at 500 Hz, from their URDFs,
/// through the delay proxy: the same figures against the in-process simulation, each joint held
/// to its own torque limit.
#[test]
fn urdf_arms_through_the_delay_proxy_match_the_simulation() {
    for (name, rate) in [("panda-comparison", 1000.0), ("ur5e-comparison", 500.0)] {
        let _serial = serial();
        let dir = tempfile::tempdir().expect("temp dir");
        let out = dir.path();
        let scenario = config(name);
        // 6 s, as the comparison's test: at its end both delays are short, so nearly every
        // datagram sent has arrived.
        let duration = 6.0;
        Trio::start(&scenario, out, duration, Ports::free(), Default::default()).finish(30);
        let figures = assert_networked_run(&scenario, out, duration, rate);
        println!("{name}: {figures}");
    }
}

/// A proxy that reads its sockets late at a session's start (stopped with SIGSTOP from just
/// before t = 0 to 150 ms after, while both nodes send into its socket buffers) still maps every
/// genuine datagram: it stamps them with the kernel's receive time, so the backlog keeps its
/// arrival times and no timestamp looks implausible. (Stamped when read, the first datagram of
/// each session looked ~150 ms slow and the map refused the genuine ones after it, as a clock
/// running ahead, until its 1 s resync: about 500 a direction.)
#[test]
fn a_proxy_that_reads_late_at_the_start_refuses_no_genuine_datagram() {
    let _serial = serial();
    let dir = tempfile::tempdir().expect("temp dir");
    let out = dir.path();
    let scenario = config("comparison");
    let mut trio = Trio::start(&scenario, out, 3.0, Ports::free(), TrioOptions::default());
    // Seconds since the shared t = 0; sleep until `t_s`.
    let until = |t_s: f64| {
        let wait = t_s - session_time_s(trio.start_ms);
        std::thread::sleep(Duration::from_secs_f64(wait.max(0.0)));
    };
    until(-0.05);
    trio.proxy.signal(libc::SIGSTOP);
    until(0.15);
    trio.proxy.signal(libc::SIGCONT);
    trio.finish(30);

    let counts = crate::util::proxy_counts::ProxyCounts::of_run(&out.join("proxy"));
    for d in ["master_to_slave", "slave_to_master"] {
        // The backlog was there to be read: the nodes had sent for 150 ms before the proxy read.
        assert!(counts.received(d) as f64 > 0.95 * 3.0 * 500.0, "{d}: received {}", counts.received(d));
        assert_eq!(counts.implausible_timestamp(d), 0, "{d}: genuine datagrams refused as implausible");
    }
    for side in ["master", "slave"] {
        let s = NodeSummary::of_run(&out.join(side));
        assert_eq!(s.final_link_state(), "tracking", "{side}\n{s}");
        assert_eq!(s.rejected(), 0, "{side}\n{s}");
    }
}

/// Master and slave connected directly: no proxy, no added delay.
#[test]
fn direct_link_without_proxy_tracks_closely() {
    let _serial = serial();
    let dir = tempfile::tempdir().expect("temp dir");
    let out = dir.path();
    let scenario = zero_delay_free_motion(out);
    let duration = 4.0;
    let (mut master, mut slave) = start_direct(&scenario, out, duration, start_in(500));
    assert_eq!(master.wait(Duration::from_secs(20)), Some(0), "{}", master.log_text());
    assert_eq!(slave.wait(Duration::from_secs(20)), Some(0), "{}", slave.log_text());
    let ms = NodeSummary::of_run(&out.join("master"));
    let ss = NodeSummary::of_run(&out.join("slave"));
    let sim = simulate(&scenario, duration, &out.join("sim"));
    for (side, node) in [("master", &ms), ("slave", &ss)] {
        let ticks = node.ticks() as f64;
        let received = node.received() as f64;
        assert!(received >= 0.99 * ticks, "{side}: received {received} in {ticks} ticks\n{node}");
        assert_eq!(node.lost(), 0, "{side}\n{node}");
        assert!(node.success_rate_last_100() >= 0.99, "{side}\n{node}");
        // The direct link adds one tick of latency over the zero-delay simulation.
        let got = norm(&node.rms_error());
        let want = norm(&sim.rms_error(side));
        assert!(
            (got - want).abs() <= 0.25 * want + 1e-3,
            "{side}: RMS tracking error {got} vs simulation {want}\n{node}"
        );
    }
}
