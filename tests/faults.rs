//! Fault tests with the real binaries on loopback: the link watchdog's reactions, bad and forged
//! input, signals, and a loaded machine. Each test states the fault, the reaction it expects and
//! checks that nothing recorded is lost.
//!
//! They assert what the system promises, not counts that depend on scheduling: the order of the
//! watchdog's states, each deadline either executed or counted as an overrun, bounds derived
//! from times the test measures, each with its margin stated where it is used.

use std::net::UdpSocket;
use std::path::Path;
use std::process::Command;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use crate::util::proc::session_time_s;
use crate::util::summary::norm;
use crate::util::{
    config, path_str, run, serial, simulate, spawn_proxy, start_direct, start_in, NodeSummary, Ports, Proc,
    ProxySummary, Samples, Trio, TrioOptions, MASTER, PROXY,
};

/// The 2 ms tick of the shipped scenarios.
const PERIOD_S: f64 = 0.002;
/// A byte inside `q_1` of a v3 datagram (PROTOCOL.md: `q_1` at bytes 52..60, after the
/// 52-byte header): the fifth of its eight little-endian bytes, in the mantissa.
const Q1_MANTISSA_BYTE: usize = 56;
/// `[link] safe_after_ms` of `comparison.toml` and `free-motion.toml`: safe once more than
/// this passed without a fresh sample.
const SAFE_AFTER_S: f64 = 0.200;
/// Deadlines the last wake-up of a run may overshoot its end by on an otherwise idle machine
/// (50 ms): those deadlines are skipped but not counted, because the loop ends there.
const END_MARGIN_TICKS: u64 = 25;

/// One line for the reliability table of BENCHMARKS.md (shown with `--nocapture`).
fn report(fault: &str, side: &str, s: &NodeSummary) {
    let transitions: Vec<String> = s.transitions().iter().map(|t| format!("{}@{:.3}s", t.to, t.t_s)).collect();
    eprintln!(
        "RELIABILITY {fault} | {side} | transitions {} | safe {:.3} s, hold {:.3} s | ticks {} overruns {} | received {} lost {} rejected {} | rows dropped {}",
        transitions.join(" "),
        s.state_seconds("safe"),
        s.state_seconds("hold"),
        s.ticks(),
        s.overruns(),
        s.received(),
        s.lost(),
        s.rejected(),
        s.dropped_rows(),
    );
}

/// The run in `dir` recorded every executed tick: one complete row each (checked by
/// `Samples::read`), none dropped. And every deadline up to the last executed tick was either
/// executed or counted as an overrun, exactly: `ticks + overruns = last tick index + 1`.
fn check_rows(dir: &Path) -> (NodeSummary, Samples) {
    let summary = NodeSummary::of_run(dir);
    let samples = Samples::read(dir);
    assert_eq!(samples.len() as u64, summary.ticks(), "rows vs ticks in {}", dir.display());
    assert_eq!(summary.dropped_rows(), 0, "{summary}");
    let last = samples.last_tick_index(PERIOD_S);
    assert_eq!(
        summary.ticks() + summary.overruns(),
        last + 1,
        "{}: executed + skipped deadlines vs the last tick index {last}",
        dir.display()
    );
    (summary, samples)
}

/// The node ran its whole length of `run_ticks` deadlines: each executed or counted as an
/// overrun, never more (exact), and at most `margin` of them at the very end unaccounted (a
/// last wake-up past the end skips deadlines that the loop, ending, does not count).
fn assert_ran_to_end(side: &str, s: &NodeSummary, run_ticks: u64, margin: u64) {
    let accounted = s.ticks() + s.overruns();
    assert!(accounted <= run_ticks, "{side}: {} ticks + {} overruns > {run_ticks}", s.ticks(), s.overruns());
    assert!(
        accounted + margin >= run_ticks,
        "{side}: {} ticks + {} overruns, more than {margin} short of {run_ticks}",
        s.ticks(),
        s.overruns()
    );
}

/// The watchdog's edges: tracking and recovering go hold or safe when samples stop, hold goes
/// safe or back to tracking, safe goes recovering on a fresh sample, recovering ends in tracking.
const EDGES: [(&str, &str); 8] = [
    ("tracking", "hold"),
    ("tracking", "safe"),
    ("hold", "tracking"),
    ("hold", "safe"),
    ("safe", "recovering"),
    ("recovering", "tracking"),
    ("recovering", "hold"),
    ("recovering", "safe"),
];

/// The node's link states, from `tracking` at the start through every transition, follow the
/// watchdog's edges, pass through `expected` in that order (other episodes, e.g. a hold from a
/// scheduling hiccup, may come in between) and end where the summary says they end.
fn assert_link_sequence(side: &str, s: &NodeSummary, expected: &[&str]) {
    let mut states = vec!["tracking".to_string()];
    for t in s.transitions() {
        let from = states.last().expect("a state");
        assert_eq!(&t.from, from, "{side}: transition {t:?} does not start where the last ended\n{s}");
        assert!(EDGES.contains(&(t.from.as_str(), t.to.as_str())), "{side}: no such watchdog edge: {t:?}\n{s}");
        states.push(t.to);
    }
    let mut want = expected.iter().peekable();
    for st in &states {
        if want.peek().is_some_and(|w| *w == st) {
            want.next();
        }
    }
    assert!(want.peek().is_none(), "{side}: link states {states:?} do not pass through {expected:?} in order\n{s}");
    assert_eq!(states.last().map(String::as_str), Some(s.final_link_state()), "{side}\n{s}");
}

/// The watchdog leaves `safe` on the first fresh sample: no row in state safe (2) had one, and
/// each row after a safe stretch has one and is recovering (3).
fn assert_safe_left_on_first_fresh(side: &str, samples: &Samples) {
    let (state, fresh) = (samples.column("state"), samples.column("fresh"));
    for i in 0..state.len() {
        if state[i] == 2.0 {
            assert_eq!(fresh[i], 0.0, "{side}: row {i} is safe with a fresh sample");
            if let Some(&next) = state.get(i + 1) {
                assert!(
                    next == 2.0 || (next == 3.0 && fresh[i + 1] == 1.0),
                    "{side}: row {} follows safe with state {next}, fresh {}",
                    i + 1,
                    fresh[i + 1]
                );
            }
        }
    }
}

/// A node that received no fresh sample for at least `silent_s` (measured by the test around
/// the kill or the stop) spent at least that long in safe, less: the time to go safe
/// (`SAFE_AFTER_S` and one tick); one tick for the last sample, picked up at the tick after the
/// silence began; 3 ticks (6 ms) for the latency of the kill or stop and the node's own lateness
/// at its first fresh tick; and every deadline it skipped (overruns are in no state).
fn assert_safe_for_at_least(side: &str, s: &NodeSummary, silent_s: f64) {
    let floor = silent_s - SAFE_AFTER_S - 5.0 * PERIOD_S - s.overruns() as f64 * PERIOD_S;
    let safe_s = s.state_seconds("safe");
    assert!(safe_s >= floor, "{side}: {safe_s} s safe, below {floor} s for {silent_s} s without samples\n{s}");
}

/// (a) kill -9 the proxy for 1 s mid-run, then restart it on the same ports: both nodes go
/// hold, safe, recovering, tracking; neither crashes.
#[test]
fn proxy_killed_and_restarted() {
    let _serial = serial();
    let dir = tempfile::tempdir().expect("temp dir");
    let out = dir.path();
    let scenario = config("comparison");
    let ports = Ports::free();
    let duration = 7.0;
    let mut trio = Trio::start(&scenario, out, duration, ports, TrioOptions::default());
    std::thread::sleep(Duration::from_millis(600 + 2500));
    trio.proxy.signal(libc::SIGKILL);
    let killed = Instant::now();
    assert_eq!(trio.proxy.wait(Duration::from_secs(5)), None, "killed by a signal");
    std::thread::sleep(Duration::from_millis(1000));
    // Nothing reaches the nodes from the kill until a new proxy runs, at least this long.
    let outage_s = killed.elapsed().as_secs_f64();
    trio.proxy = spawn_proxy(&scenario, &ports, &out.join("proxy2"), None, &[], "proxy2.log");
    trio.finish(20);
    for side in ["master", "slave"] {
        let (s, samples) = check_rows(&out.join(side));
        report("(a) proxy kill -9 at 2.5 s for 1 s", side, &s);
        // Hold comes before safe unless the node itself stalled for the 150 ms between them.
        assert_link_sequence(side, &s, &["tracking", "hold", "safe", "recovering", "tracking"]);
        assert_eq!(s.final_link_state(), "tracking", "{side}\n{s}");
        // Safe for at least the outage (less its stated margins), and no longer than until the
        // first sample through the new proxy (which also waits out T(t)).
        assert_safe_for_at_least(side, &s, outage_s);
        assert_safe_left_on_first_fresh(side, &samples);
        for tau in s.max_abs_torque() {
            assert!(tau <= 0.2, "{side}: |tau| = {tau} > tau_M");
        }
    }
}

/// (b) SIGSTOP the slave for 300 ms, then SIGCONT: the master goes hold, safe and recovers; the
/// slave counts the deadlines it missed as overruns and goes on.
#[test]
fn slave_stopped_for_300_ms() {
    let _serial = serial();
    let dir = tempfile::tempdir().expect("temp dir");
    let out = dir.path();
    let scenario = config("free-motion");
    let duration = 5.0;
    let (mut master, mut slave) = start_direct(&scenario, out, duration, start_in(400));
    std::thread::sleep(Duration::from_millis(400 + 2000));
    slave.signal(libc::SIGSTOP);
    let stopped = Instant::now();
    std::thread::sleep(Duration::from_millis(300));
    // At least this long stopped (SIGSTOP takes effect within microseconds of the call).
    let stopped_s = stopped.elapsed().as_secs_f64();
    slave.signal(libc::SIGCONT);
    master.expect_exit_0(20);
    slave.expect_exit_0(20);
    let (ms, _) = check_rows(&out.join("master"));
    let (ss, _) = check_rows(&out.join("slave"));
    report("(b) SIGSTOP slave at 2 s for 300 ms", "master", &ms);
    report("(b) SIGSTOP slave at 2 s for 300 ms", "slave", &ss);
    // The master hears nothing for the stop (>= 300 ms), more than safe_after_ms = 200 ms plus
    // a tick: it must go safe, by way of hold, and come back.
    assert!(stopped_s > SAFE_AFTER_S + 0.05, "stop of {stopped_s} s");
    assert_link_sequence("master", &ms, &["tracking", "hold", "safe", "recovering", "tracking"]);
    assert_eq!(ms.final_link_state(), "tracking", "{ms}");
    assert_safe_for_at_least("master", &ms, stopped_s);
    // Every deadline that passed while the slave was stopped is an overrun: at least the stopped
    // time in ticks, less 4: the deadline the slave was waiting for when stopped runs late rather
    // than being skipped, the next one may be up to a tick after the stop, one for rounding down,
    // one for the stop's own latency.
    let floor = (stopped_s / PERIOD_S).floor() as u64 - 4;
    assert!(ss.overruns() >= floor, "slave overruns {} for a {stopped_s} s stop (>= {floor})", ss.overruns());
    let run_ticks = (duration / PERIOD_S).round() as u64;
    assert_ran_to_end("slave", &ss, run_ticks, END_MARGIN_TICKS);
    assert_ran_to_end("master", &ms, run_ticks, END_MARGIN_TICKS);
}

/// (c) 50 consecutive losses from the proxy's impairment: counted as lost, the slave holds but
/// does not go safe.
#[test]
fn fifty_consecutive_losses() {
    let _serial = serial();
    let dir = tempfile::tempdir().expect("temp dir");
    let out = dir.path();
    let scenario = config("comparison");
    let burst = ["--burst-loss", "50", "--burst-start", "1000", "--burst-dir", "m2s"];
    let opts = TrioOptions { proxy_flags: &burst, ..Default::default() };
    Trio::start(&scenario, out, 4.0, Ports::free(), opts).finish(20);
    let (ss, _) = check_rows(&out.join("slave"));
    let ps = ProxySummary::of_run(&out.join("proxy"));
    report("(c) 50 consecutive losses m->s", "slave", &ss);
    // The proxy's own rule drops datagrams 1000..1050 of the master's stream, whatever the timing.
    assert_eq!(ps.dropped_by_impairment("master_to_slave"), 50, "{ps}");
    // Those 50 are lost to the slave (later ones arrive: the gap is seen). Loopback loses nothing
    // else unless a socket buffer overflows: at most 5 more (0.25 % of the ~2000 datagrams).
    let lost = ss.lost();
    assert!((50..=55).contains(&lost), "slave lost {lost}, the proxy dropped 50\n{ss}");
    // The missing datagrams were sent at 2.000..2.100 s; with T_m = 0.6 sin^2 t their neighbours
    // are released 64 ms apart (32 ticks): over hold_after_ms = 50 ms (25 ticks) by 14 ms, under
    // safe_after_ms = 200 ms by 136 ms. So the slave holds and comes back, never safe.
    assert_link_sequence("slave", &ss, &["tracking", "hold", "tracking"]);
    assert_eq!(ss.state_entries("safe"), 0, "{ss}");
    assert_eq!(ss.final_link_state(), "tracking", "{ss}");
}

/// (d) 10 000 random datagrams and 1 000 forged or replayed ones sent to the slave's port during
/// an authenticated run: all rejected and counted; the slave tracks as in a clean run (the
/// in-process simulation, which a clean networked run matches to 1e-4 rad: see README).
///
/// How fast the attack goes does not matter: it sends in rounds (20 random, 1 forged, 1 replayed
/// datagram, then 3 ms) until done or until 1 s before the run ends, and the slave's counts must
/// equal what was sent. (1 s: the slave polls its socket every 2 ms tick; what is sent by then is
/// read by then.)
#[test]
fn random_forged_and_replayed_datagrams_are_rejected() {
    let _serial = serial();
    let dir = tempfile::tempdir().expect("temp dir");
    let out = dir.path();
    let scenario = config("comparison");
    let key_path = out.join("link.key");
    std::fs::write(&key_path, "00112233445566778899aabbccddeeff00112233445566778899aabbccddeeff\n").expect("key");
    set_mode(&key_path, 0o600);
    let key = path_str(&key_path);
    let ports = Ports::free();
    // The master sends through a relay in this test, which keeps copies to replay later.
    let relay = UdpSocket::bind("127.0.0.1:0").expect("relay");
    relay.set_read_timeout(Some(Duration::from_millis(50))).expect("timeout");
    let relay_addr = relay.local_addr().expect("addr");
    const ORIGINALS: usize = 500;
    let captured: Arc<Mutex<Vec<Vec<u8>>>> = Arc::default();
    let stop = Arc::new(AtomicBool::new(false));
    let relay_thread = {
        let (captured, stop, to) = (captured.clone(), stop.clone(), ports.proxy_m);
        std::thread::spawn(move || {
            let mut buf = [0u8; 512];
            while !stop.load(Ordering::Relaxed) {
                if let Ok((n, _)) = relay.recv_from(&mut buf) {
                    let _ = relay.send_to(&buf[..n], to);
                    let mut c = captured.lock().expect("lock");
                    if c.len() < ORIGINALS {
                        c.push(buf[..n].to_vec());
                    }
                }
            }
        })
    };
    let duration = 6.0;
    let key_flags = ["--key-file", key.as_str()];
    // The proxy takes the master's datagrams only from where they come from: the relay.
    let relay_str = relay_addr.to_string();
    let proxy_flags = ["--accept-master-from", relay_str.as_str()];
    let mut trio = Trio::start(
        &scenario,
        out,
        duration,
        ports,
        TrioOptions {
            node_flags: &key_flags,
            proxy_flags: &proxy_flags,
            master_peer: Some(relay_addr),
            ..Default::default()
        },
    );
    // The first 500 datagrams of the master (1 s of them), then the largest delay of T_m (0.6 s)
    // and 0.2 s more: all of them have reached the slave, so a replayed copy is never first.
    let waited = Instant::now();
    while captured.lock().expect("lock").len() < ORIGINALS {
        assert!(waited.elapsed() < Duration::from_secs(10), "the relay saw fewer than {ORIGINALS} datagrams");
        std::thread::sleep(Duration::from_millis(10));
    }
    let originals = captured.lock().expect("lock").clone();
    std::thread::sleep(Duration::from_millis(800));
    // From a socket of the test: random bytes, and forged and replayed copies of real datagrams.
    let attacker = UdpSocket::bind("127.0.0.1:0").expect("attacker");
    let mut rng = 0x1234_5678_9abc_def0u64;
    let mut next = || {
        rng ^= rng << 13;
        rng ^= rng >> 7;
        rng ^= rng << 17;
        rng
    };
    let stop_attack_at = duration - 1.0;
    let (mut random, mut forged, mut replayed) = (0u64, 0u64, 0u64);
    for d in &originals {
        if session_time_s(trio.start_ms) >= stop_attack_at {
            break;
        }
        for _ in 0..20 {
            let len = (next() % 120) as usize;
            let bytes: Vec<u8> = (0..len).map(|_| next() as u8).collect();
            attacker.send_to(&bytes, ports.slave).expect("send");
            random += 1;
        }
        // Forged: a q value changed, the tag kept. PROTOCOL.md v3: a 52-byte header, then
        // q_1 (little-endian f64) at bytes 52..60; byte 56 is in the middle of its mantissa.
        // A 3-joint tagged state datagram is 52 + 48 + 16 = 116 bytes.
        assert_eq!(d.len(), 116, "not a 3-joint tagged v3 datagram");
        let mut f = d.clone();
        f[Q1_MANTISSA_BYTE] ^= 0x10;
        attacker.send_to(&f, ports.slave).expect("send");
        forged += 1;
        // Replayed: an authentic datagram with an old sequence number.
        attacker.send_to(d, ports.slave).expect("send");
        replayed += 1;
        std::thread::sleep(Duration::from_millis(3));
    }
    eprintln!("RELIABILITY (d) sent {random} random, {forged} forged, {replayed} replayed datagrams");
    assert!(forged > 0, "the run ended before the attack began");
    trio.finish(30);
    stop.store(true, Ordering::Relaxed);
    relay_thread.join().expect("relay");
    let (ss, _) = check_rows(&out.join("slave"));
    report("(d) 10 000 random + 500 forged + 500 replayed", "slave", &ss);
    assert!(ss.authenticated());
    assert_eq!(ss.rejected(), random + forged + replayed, "{ss}");
    assert_eq!(ss.rejected_by("bad_tag"), forged, "{ss}");
    assert_eq!(ss.rejected_by("replay"), replayed, "{ss}");
    assert_eq!(ss.lost(), 0, "{ss}");
    assert_eq!(ss.final_link_state(), "tracking");
    let sim = simulate(&scenario, duration, &out.join("sim"));
    let got = norm(&ss.rms_error());
    let want = norm(&sim.rms_error("slave"));
    eprintln!(
        "RELIABILITY (d) slave RMS tracking error {got:.6} vs clean {want:.6} ({:+.2} %)",
        100.0 * (got - want) / want
    );
    assert!((got - want).abs() <= 0.05 * want, "slave RMS error {got} vs clean {want}");
}

/// (e) SIGTERM mid-run: each node stops at once, samples.csv holds one complete row per
/// executed tick, and summary.json is written.
#[test]
fn sigterm_mid_run_keeps_every_row() {
    let _serial = serial();
    let dir = tempfile::tempdir().expect("temp dir");
    let out = dir.path();
    let scenario = config("comparison");
    let start_ms = start_in(300);
    let (mut master, mut slave) = start_direct(&scenario, out, 20.0, start_ms);
    std::thread::sleep(Duration::from_millis(300 + 1700));
    let term_master = session_time_s(start_ms);
    master.signal(libc::SIGTERM);
    let term_slave = session_time_s(start_ms);
    slave.signal(libc::SIGTERM);
    master.expect_exit_0(5);
    slave.expect_exit_0(5);
    for (side, term_s) in [("master", term_master), ("slave", term_slave)] {
        let (summary, samples) = check_rows(&out.join(side));
        report("(e) SIGTERM at 1.7 s", side, &summary);
        // Stopped by the signal (so it ran until the signal came), ...
        assert!(summary.stopped_by_signal(), "{summary}");
        // ... and at once: the last tick is at most 20 ms (10 ticks) after the signal, for the
        // signal's delivery and the tick in progress and the next one (the loop checks the flag
        // between ticks). (A node's t = 0 is not before the shared start, so its clock does not
        // run ahead of the test's.)
        let last_s = samples.last_tick_index(PERIOD_S) as f64 * PERIOD_S;
        assert!(last_s <= term_s + 0.020, "{side}: last tick at {last_s} s, SIGTERM at {term_s} s");
    }
}

/// (f) Both cores kept busy by another process: the run completes, tracking stays bounded and
/// the missed deadlines are counted.
#[test]
fn both_cores_busy() {
    let _serial = serial();
    let dir = tempfile::tempdir().expect("temp dir");
    let out = dir.path();
    let scenario = config("comparison");
    let hogs: Vec<Proc> = (0..2)
        .map(|i| {
            Proc::spawn(
                "busy loop",
                "sh",
                &["-c".into(), "while :; do :; done".into()],
                &out.join(format!("hog{i}.log")),
            )
        })
        .collect();
    let duration = 5.0;
    Trio::start(&scenario, out, duration, Ports::free(), TrioOptions::default()).finish(30);
    drop(hogs);
    let sim = simulate(&scenario, duration, &out.join("sim"));
    for side in ["master", "slave"] {
        let (s, _) = check_rows(&out.join(side));
        // With both cores busy the last wake-up may come later: 100 ms (50 ticks) of margin.
        assert_ran_to_end(side, &s, (duration / PERIOD_S).round() as u64, 2 * END_MARGIN_TICKS);
        let got = norm(&s.rms_error());
        let want = norm(&sim.rms_error(side));
        report("(f) both cores busy", side, &s);
        eprintln!(
            "RELIABILITY (f) {side} RMS tracking error {got:.6} vs unloaded simulation {want:.6}; lateness {:?}",
            s.lateness()
        );
        assert!(got <= 1.5 * want + 0.01, "{side}: RMS error {got} vs {want} unloaded");
    }
}

fn set_mode(path: &Path, mode: u32) {
    use std::os::unix::fs::PermissionsExt;
    std::fs::set_permissions(path, std::fs::Permissions::from_mode(mode)).expect("chmod");
}

/// Bad configuration of the node executables: exit code 2 and one message naming the problem.
#[test]
fn bad_node_configuration_exits_2_with_a_message() {
    // The executables under test are the real-time ones (they exit before their loop here).
    let _serial = serial();
    let dir = tempfile::tempdir().expect("temp dir");
    let out = path_str(&dir.path().join("o"));
    let sc = path_str(&config("comparison"));
    let key = dir.path().join("open.key");
    std::fs::write(&key, [7u8; 32]).expect("key");
    set_mode(&key, 0o644);
    let short_key = dir.path().join("short.key");
    std::fs::write(&short_key, [7u8; 31]).expect("key");
    set_mode(&short_key, 0o600);
    let bad_toml = dir.path().join("bad.toml");
    std::fs::write(&bad_toml, "name = [").expect("toml");
    // Scenario files with one bad value each, from the shipped comparison.toml.
    let shipped = std::fs::read_to_string(config("comparison")).expect("read");
    let variant = |name: &str, from: &str, to: &str| -> String {
        assert!(shipped.contains(from), "{from:?} not in comparison.toml");
        let path = dir.path().join(name);
        std::fs::write(&path, shipped.replacen(from, to, 1)).expect("write");
        path_str(&path)
    };
    let nan_gain = variant("nan.toml", "k2 = 10.0", "k2 = nan");
    let negative = variant("negative.toml", "p1 = 23.7", "p1 = -1.0");
    let wrong_type = variant("type.toml", "duration_s = 20.0", "duration_s = \"long\"");
    let unknown = variant("unknown.toml", "substeps = 4", "substeps = 4\nsubstep_count = 4");
    let bad_rate = variant("rate.toml", "rate_hz = 500.0", "rate_hz = 300.0");
    let cases: Vec<(Vec<String>, &str)> = vec![
        (
            vec![
                sc.clone(),
                "--bind".into(),
                "127.0.0.1:99999".into(),
                "--peer".into(),
                "127.0.0.1:5".into(),
                "--out".into(),
                out.clone(),
            ],
            "--bind",
        ),
        (
            vec![
                sc.clone(),
                "--bind".into(),
                "not-an-address".into(),
                "--peer".into(),
                "127.0.0.1:5".into(),
                "--out".into(),
                out.clone(),
            ],
            "--bind",
        ),
        // A well-formed address that is not this machine's (TEST-NET-1; nothing is sent).
        (
            vec![
                sc.clone(),
                "--bind".into(),
                "192.0.2.1:47999".into(),
                "--peer".into(),
                "127.0.0.1:5".into(),
                "--out".into(),
                out.clone(),
                "--duration".into(),
                "1".into(),
            ],
            "cannot bind",
        ),
        (
            vec![
                sc.clone(),
                "--bind".into(),
                "127.0.0.1:0".into(),
                "--peer".into(),
                "127.0.0.1:0".into(),
                "--out".into(),
                out.clone(),
            ],
            "--peer",
        ),
        (
            vec![
                sc.clone(),
                "--bind".into(),
                "127.0.0.1:0".into(),
                "--peer".into(),
                "127.0.0.1:5".into(),
                "--out".into(),
                out.clone(),
                "--rate-hz".into(),
                "300".into(),
            ],
            "rate_hz",
        ),
        (
            vec![
                sc.clone(),
                "--bind".into(),
                "127.0.0.1:0".into(),
                "--peer".into(),
                "127.0.0.1:5".into(),
                "--out".into(),
                out.clone(),
                "--duration".into(),
                "nan".into(),
            ],
            "duration_s",
        ),
        (
            vec![
                sc.clone(),
                "--bind".into(),
                "127.0.0.1:0".into(),
                "--peer".into(),
                "127.0.0.1:5".into(),
                "--out".into(),
                out.clone(),
                "--key-file".into(),
                path_str(&key),
            ],
            "world-readable",
        ),
        (
            vec![
                sc.clone(),
                "--bind".into(),
                "127.0.0.1:0".into(),
                "--peer".into(),
                "127.0.0.1:5".into(),
                "--out".into(),
                out.clone(),
                "--key-file".into(),
                path_str(&short_key),
            ],
            "32 raw bytes",
        ),
        (
            vec![
                path_str(&bad_toml),
                "--bind".into(),
                "127.0.0.1:0".into(),
                "--peer".into(),
                "127.0.0.1:5".into(),
                "--out".into(),
                out.clone(),
            ],
            "bad.toml",
        ),
    ];
    let mut cases = cases;
    for (file, want) in [
        (&nan_gain, "paper.master.k2"),
        (&negative, "paper.master.p1"),
        (&wrong_type, "duration_s"),
        (&unknown, "substep_count"),
        (&bad_rate, "whole number of microseconds"),
    ] {
        let args = [file.as_str(), "--bind", "127.0.0.1:0", "--peer", "127.0.0.1:5", "--out", out.as_str()];
        cases.push((args.iter().map(|s| s.to_string()).collect(), want));
    }
    for (args, want) in cases {
        let o = run(Command::new(MASTER).args(&args));
        let stderr = &o.stderr;
        assert_eq!(o.code, Some(2), "{args:?}: exit {:?}\n{stderr}", o.code);
        assert!(stderr.contains(want), "{args:?}: stderr does not mention {want:?}:\n{stderr}");
        assert!(!stderr.contains("panicked"), "{args:?}: panic\n{stderr}");
        assert_eq!(
            stderr.lines().filter(|l| l.contains("error")).count(),
            1,
            "{args:?}: one message expected:\n{stderr}"
        );
    }
    // The proxy too.
    for (args, want) in [
        (vec!["--delay-m2s", "sin2:0.6"], "--delay-m2s"),
        (vec!["--loss-pct", "120"], "--loss-pct"),
        (vec!["--master", "127.0.0.1:0"], "--master"),
    ] {
        let mut a: Vec<String> = [
            "--listen-master",
            "127.0.0.1:0",
            "--listen-slave",
            "127.0.0.1:0",
            "--slave",
            "127.0.0.1:9",
            "--out",
            &out,
        ]
        .iter()
        .map(|s| s.to_string())
        .collect();
        if !args.contains(&"--master") {
            a.extend(["--master".to_string(), "127.0.0.1:8".to_string()]);
        }
        a.extend(args.iter().map(|s| s.to_string()));
        let o = run(Command::new(PROXY).args(&a));
        let stderr = &o.stderr;
        assert_eq!(o.code, Some(2), "{a:?}: exit {:?}\n{stderr}", o.code);
        assert!(stderr.contains(want), "{a:?}: {stderr}");
    }
}

/// `--rt enforce` fails with a clear message where SCHED_FIFO and mlockall are not permitted;
/// `--rt try` (the default) warns and runs. As root the test drops CAP_SYS_NICE and
/// CAP_IPC_LOCK with `setpriv`; otherwise the process has no such privilege to begin with.
#[test]
fn rt_enforce_refuses_without_privileges_and_try_warns() {
    let _serial = serial();
    let dir = tempfile::tempdir().expect("temp dir");
    // SAFETY: geteuid has no preconditions.
    let root = unsafe { libc::geteuid() } == 0;
    let run = |mode: &str, out: &str| {
        let mut cmd = if root {
            let mut c = Command::new("setpriv");
            c.args(["--bounding-set=-sys_nice,-ipc_lock", MASTER]);
            c
        } else {
            Command::new(MASTER)
        };
        let out = path_str(&dir.path().join(out));
        let sc = path_str(&config("comparison"));
        cmd.args([sc.as_str(), "--bind", "127.0.0.1:0", "--peer", "127.0.0.1:5", "--out", out.as_str()]);
        cmd.args(["--duration", "0.2", "--rt", mode]);
        run(&mut cmd)
    };
    let enforce = run("enforce", "e");
    let stderr = &enforce.stderr;
    assert_eq!(enforce.code, Some(2), "{stderr}");
    assert!(stderr.contains("--rt enforce") && stderr.contains("--rt try"), "{stderr}");
    let tried = run("try", "t");
    let stderr = &tried.stderr;
    assert_eq!(tried.code, Some(0), "{stderr}");
    assert!(stderr.contains("real-time setting not applied"), "{stderr}");
    let summary = NodeSummary::of_run(&dir.path().join("t"));
    assert!(!summary.sched_fifo(), "{summary}");
    // Its whole 0.2 s, 100 deadlines, ran (each executed or counted as an overrun).
    assert_ran_to_end("master", &summary, 100, END_MARGIN_TICKS);
}

/// (g) `kill -9` of a node mid-run: nothing is written at exit, yet `samples.csv` holds every
/// row up to at most 100 ms before the kill, each row complete (the writer hands whole lines to
/// the file at least every 50 ms; the margin covers that interval, the queue, and the kill's
/// delivery).
#[test]
fn sigkill_loses_at_most_100_ms_of_rows() {
    let _serial = serial();
    let dir = tempfile::tempdir().expect("temp dir");
    let out = dir.path();
    let scenario = config("free-motion");
    let start_ms = start_in(300);
    let (mut master, mut slave) = start_direct(&scenario, out, 20.0, start_ms);
    std::thread::sleep(Duration::from_millis(300 + 1500));
    let kill_s = session_time_s(start_ms);
    slave.signal(libc::SIGKILL);
    assert_eq!(slave.wait(Duration::from_secs(5)), None, "the slave was killed by the signal");
    master.signal(libc::SIGTERM);
    master.expect_exit_0(5);
    // `Samples::read` panics on any incomplete row.
    let samples = Samples::read(&out.join("slave"));
    let last_s = samples.last_tick_index(PERIOD_S) as f64 * PERIOD_S;
    println!("SIGKILL at {kill_s:.3} s: last row at {last_s:.3} s, {} rows", samples.len());
    assert!(last_s >= kill_s - 0.100, "last row at {last_s} s, killed at {kill_s} s: more than 100 ms lost");
    let t = samples.column("t");
    assert!(t.windows(2).all(|w| w[1] > w[0]), "rows out of order");
    assert!(!out.join("slave/summary.json").exists(), "a killed node cannot have written its summary");
}
