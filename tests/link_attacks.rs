//! Attacks on the link (replays across runs, absurd values, the one-datagram lock-out, keyless
//! nodes) against the real `master` and `slave`
//! on loopback, connected directly (no proxy: the attacks on the proxy are tested with it). The
//! master sends through a relay of the test where the attack needs its datagrams.
//!
//! Each test states the attack and what the link must still do: keep tracking the live master
//! (final state `tracking`, never `safe`, one peer session, the tracking error of a clean run),
//! and count the attack under its reason. The counts are exact where the test sent the datagrams
//! itself (loopback loses nothing); bounds elsewhere carry their margin.

use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;
use std::time::Duration;

use crate::util::attack::{
    free_addr, key_file, replay, sleep_until, spawn_node, zero_delay_free_motion, Datagram, Extra, Hook, Relay,
};
use crate::util::summary::norm;
use crate::util::{path_str, serial, simulate, start_in, NodeSummary, Samples};

const KEY: [u8; 32] = [0x5a; 32];

/// What every attacked run must show on the slave: it kept tracking the live master, as a clean
/// run does (the in-process simulation of the same zero-delay scenario, which a clean direct
/// link matches within 25 % + 1e-3 rad: `network::direct_link_without_proxy_tracks_closely`).
fn assert_kept_tracking(slave: &NodeSummary, extra: &Extra, sim_rms: f64) {
    assert_eq!(slave.final_link_state(), "tracking", "the slave does not end tracking\n{slave}");
    assert_eq!(slave.state_entries("safe"), 0, "the slave went safe\n{slave}");
    assert_eq!(extra.peer_sessions_seen(), 1, "the slave left the live master's session\n{slave}");
    let got = norm(&slave.rms_error());
    assert!(
        (got - sim_rms).abs() <= 0.25 * sim_rms + 1e-3,
        "slave RMS tracking error {got} vs {sim_rms} of a clean run\n{slave}"
    );
}

/// A master and a slave on a direct link, the master sending through a relay of the test (with
/// `hook`), both with `--key-file` when `keyed`, t = 0 in 600 ms; waits for both to exit 0.
/// `during` runs meanwhile (with the slave's address and the shared t = 0).
fn relayed_run(
    out: &std::path::Path,
    scenario: &std::path::Path,
    duration: f64,
    keyed: bool,
    hook: Option<Hook>,
    during: impl FnOnce(std::net::SocketAddr, u64),
) -> Relay {
    let (m, s) = (free_addr(), free_addr());
    let start_ms = start_in(600);
    let relay = Relay::start(s, 2000, start_ms, hook);
    let key = keyed.then(|| path_str(&key_file(out, KEY)));
    let flags: Vec<&str> = key.as_deref().map(|k| vec!["--key-file", k]).unwrap_or_default();
    let mut slave = spawn_node("slave", scenario, s, m, out, duration, start_ms, &flags);
    let mut master = spawn_node("master", scenario, m, relay.addr, out, duration, start_ms, &flags);
    during(s, start_ms);
    master.expect_exit_0(20);
    slave.expect_exit_0(20);
    relay
}

/// Replay across runs: datagrams recorded from an earlier authenticated run, replayed to a freshly
/// started slave (same key), are refused as `unproven_session` (they echo the earlier slave's
/// session), and the slave keeps tracking the live master. (Before version 2: taken for a peer
/// restart, the live master refused as `old_session`, the slave followed the recording, then
/// went safe and stayed safe.)
#[test]
fn a_recording_of_an_earlier_run_cannot_take_over_a_fresh_slave() {
    let _serial = serial();
    let dir = tempfile::tempdir().expect("temp dir");
    let scenario = zero_delay_free_motion(dir.path());
    // Run 1: record 3 s of the master's datagrams (1500).
    let run1 = dir.path().join("run1");
    std::fs::create_dir_all(&run1).expect("dir");
    let relay = relayed_run(&run1, &scenario, 3.0, true, None, |_, _| {});
    let recording = relay.captured();
    drop(relay);
    assert!(recording.len() >= 1400, "recorded {} datagrams", recording.len());
    let d = Datagram::parse(&recording[recording.len() / 2]);
    assert!(d.tagged, "an authenticated run");
    // Run 2: fresh processes, same key. From 1.5 s (long after the one round trip of the
    // handshake) the recording goes to the slave at its own rate, until 1 s before the end (so
    // every replayed datagram is read before the slave exits).
    let run2 = dir.path().join("run2");
    std::fs::create_dir_all(&run2).expect("dir");
    let duration = 5.0;
    let replayed = Arc::new(AtomicU64::new(0));
    let r = replayed.clone();
    relayed_run(&run2, &scenario, duration, true, None, |slave, start_ms| {
        sleep_until(start_ms, 1.5);
        r.store(replay(&recording, slave, Duration::from_millis(2), start_ms, duration - 1.0), Ordering::Relaxed);
    });
    let replayed = replayed.load(Ordering::Relaxed);
    eprintln!("ATTACK (1) replayed {replayed} datagrams of an earlier run");
    let extra = Extra::of_run(&run2.join("slave"));
    eprintln!("ATTACK (1) slave handshake datagrams: {}", extra.handshake());
    assert!(replayed >= 1000, "replayed only {replayed}");
    let slave = NodeSummary::of_run(&run2.join("slave"));
    let sim = simulate(&scenario, duration, &dir.path().join("sim"));
    assert_kept_tracking(&slave, &extra, norm(&sim.rms_error("slave")));
    assert_eq!(extra.rejected_by("unproven_session"), Some(replayed), "{slave}");
    assert_eq!(slave.rejected(), replayed, "nothing else was rejected\n{slave}");
    assert!(slave.authenticated());
}

/// Absurd values: one datagram with `q1 = 1e300` in the live session, with the next sequence number
/// and a valid tag (the attacker has the key; or a faulty peer), is refused as `implausible`;
/// the slave keeps tracking. (Before: accepted; the slave sat at its joint limits for the rest
/// of the run, torque saturated most of the time, while the link stayed `tracking`.)
#[test]
fn one_absurd_sample_is_refused() {
    let _serial = serial();
    let dir = tempfile::tempdir().expect("temp dir");
    let scenario = zero_delay_free_motion(dir.path());
    let duration = 5.0;
    let forged = Arc::new(AtomicU64::new(0));
    let hook: Hook = {
        let forged = forged.clone();
        Box::new(move |bytes, t, socket, to| {
            // Once, at 2 s: right after forwarding datagram k, its successor k + 1 with q1 = 1e300
            // (the genuine k + 1 comes 2 ms later, and is refused as a replay by a keyed slave
            // that took the forgery).
            if t >= 2.0 && forged.load(Ordering::Relaxed) == 0 {
                let mut d = Datagram::parse(bytes);
                d.sequence += 1;
                d.timestamp_ns += 2_000_000;
                d.q[0] = 1e300;
                socket.send_to(&d.to_bytes(Some(KEY)), to).expect("send");
                forged.store(1, Ordering::Relaxed);
            }
        })
    };
    let out = dir.path();
    drop(relayed_run(out, &scenario, duration, true, Some(hook), |_, _| {}));
    assert_eq!(forged.load(Ordering::Relaxed), 1, "the forgery was not sent");
    let slave = NodeSummary::of_run(&out.join("slave"));
    let extra = Extra::of_run(&out.join("slave"));
    let sim = simulate(&scenario, duration, &out.join("sim"));
    eprintln!("ATTACK (2) slave saturated fraction {}", extra.saturated_fraction());
    assert_kept_tracking(&slave, &extra, norm(&sim.rms_error("slave")));
    assert_eq!(extra.rejected_by("implausible"), Some(1), "{slave}");
    assert_eq!(slave.rejected(), 1, "{slave}");
}

/// One-datagram lock-out: in plain mode (no key), one spoofed datagram of the live session with sequence
/// `u64::MAX` is refused as `sequence_jump`, and one of a new session id (from a spoofer who
/// cannot know the slave's session, so it echoes another) as `unproven_session`; neither locks
/// the link. (Before: the first made every later datagram a duplicate, the second was taken for a
/// master restart and the live master refused as `old_session`: the slave went safe for good.)
#[test]
fn plain_mode_is_not_locked_by_one_spoofed_datagram() {
    let _serial = serial();
    let dir = tempfile::tempdir().expect("temp dir");
    let scenario = zero_delay_free_motion(dir.path());
    let duration = 5.0;
    let spoofed = Arc::new(AtomicU64::new(0));
    let hook: Hook = {
        let spoofed = spoofed.clone();
        Box::new(move |bytes, t, socket, to| {
            let done = spoofed.load(Ordering::Relaxed);
            let mut d = Datagram::parse(bytes);
            if t >= 1.5 && done == 0 {
                d.sequence = u64::MAX;
            } else if t >= 2.5 && done == 1 {
                d.session = 0x5eed_5eed_5eed_5eed;
                d.sequence += 1;
                d.echo = 0x0bad_0bad_0bad_0bad;
            } else {
                return;
            }
            socket.send_to(&d.to_bytes(None), to).expect("send");
            spoofed.store(done + 1, Ordering::Relaxed);
        })
    };
    let out = dir.path();
    drop(relayed_run(out, &scenario, duration, false, Some(hook), |_, _| {}));
    assert_eq!(spoofed.load(Ordering::Relaxed), 2, "the spoofs were not sent");
    let slave = NodeSummary::of_run(&out.join("slave"));
    let extra = Extra::of_run(&out.join("slave"));
    let sim = simulate(&scenario, duration, &out.join("sim"));
    assert_kept_tracking(&slave, &extra, norm(&sim.rms_error("slave")));
    assert_eq!(extra.rejected_by("sequence_jump"), Some(1), "{slave}");
    assert_eq!(extra.rejected_by("unproven_session"), Some(1), "{slave}");
    assert_eq!(slave.rejected(), 2, "{slave}");
    assert!(!slave.authenticated());
}

/// A keyless node: a slave without a key, sent tagged datagrams by a master with one, refuses every
/// one as `unexpected_tag` and says so in its log; started without a key, it warns once that
/// anyone who can reach its port can steer it. (Before: it took the tagged datagrams, tag
/// unchecked, and said nothing: a key on one side gave an unauthenticated link.)
#[test]
fn a_keyless_node_refuses_tagged_datagrams_and_says_so() {
    let _serial = serial();
    let dir = tempfile::tempdir().expect("temp dir");
    let out = dir.path();
    let scenario = zero_delay_free_motion(out);
    let duration = 3.0;
    let (m, s) = (free_addr(), free_addr());
    let start_ms = start_in(600);
    let key = path_str(&key_file(out, KEY));
    let mut slave = spawn_node("slave", &scenario, s, m, out, duration, start_ms, &[]);
    let mut master = spawn_node("master", &scenario, m, s, out, duration, start_ms, &["--key-file", &key]);
    master.expect_exit_0(20);
    slave.expect_exit_0(20);
    let (ss, se) = (NodeSummary::of_run(&out.join("slave")), Extra::of_run(&out.join("slave")));
    let (ms, me) = (NodeSummary::of_run(&out.join("master")), Extra::of_run(&out.join("master")));
    let log = slave.log_text();
    eprintln!("ATTACK (6) slave received {} rejected {}; master sent {}", ss.received(), ss.rejected(), me.sent());
    assert_eq!(ss.received(), 0, "the keyless slave took tagged datagrams\n{ss}");
    // Every datagram the master sent, less those still in flight when the slave stopped: at most
    // 25 (50 ms of them; the two stop within a tick or two of each other on an idle machine).
    let refused = se.rejected_by("unexpected_tag").unwrap_or(0);
    assert!(refused + 25 >= me.sent() && refused <= me.sent(), "{refused} of {} refused\n{ss}", me.sent());
    assert_eq!(ss.rejected(), refused, "{ss}");
    assert!(!ss.authenticated() && ms.authenticated());
    // The master, for its part, refuses the slave's untagged datagrams.
    assert_eq!(ms.received(), 0, "{ms}");
    assert!(ms.rejected_by("unauthenticated") + 25 >= se.sent(), "{ms}");
    // The log: the keyless warning once at start, and the refusal in a line of its own, limited
    // to one per 5 s (so at most 1 in this 3 s run, besides the generic per-second line).
    let warnings = log.lines().filter(|l| l.contains("link NOT authenticated (no --key-file)")).count();
    assert_eq!(warnings, 1, "the keyless warning, once:\n{log}");
    assert!(log.contains("anyone who can send datagrams to this port can steer"), "{log}");
    let refusals = log.lines().filter(|l| l.contains("refused a tagged (authenticated) datagram")).count();
    assert_eq!(refusals, 1, "one refusal line:\n{log}");
    assert!(log.contains("--key-file"), "{log}");
    assert!(!master.log_text().contains("NOT authenticated"), "the keyed master does not warn");
    // And the one-line result says so.
    assert!(log.contains("link NOT authenticated; "), "{log}");
    assert!(master.log_text().contains("link authenticated; "), "the master's result line");
}

/// Deliverable 2's other half: a node whose own plant leaves the plausibility bounds goes safe
/// for the rest of the run and says why in `summary.json`. Here the bound on speed is set below
/// what the run reaches (`[plausibility] max_speed_rad_s = 0.3`; free motion reaches 1.5 rad/s),
/// so both sides leave it; each also refuses the other's samples beyond it as `implausible`.
#[test]
fn a_node_whose_own_state_leaves_the_bounds_goes_safe_and_says_why() {
    let _serial = serial();
    let dir = tempfile::tempdir().expect("temp dir");
    let out = dir.path();
    let zero = zero_delay_free_motion(out);
    let text = std::fs::read_to_string(&zero).expect("read") + "\n[plausibility]\nmax_speed_rad_s = 0.3\n";
    let scenario = out.join("slow.toml");
    std::fs::write(&scenario, text).expect("write");
    let (m, s) = (free_addr(), free_addr());
    let start_ms = start_in(600);
    let mut slave = spawn_node("slave", &scenario, s, m, out, 4.0, start_ms, &[]);
    let mut master = spawn_node("master", &scenario, m, s, out, 4.0, start_ms, &[]);
    master.expect_exit_0(20);
    slave.expect_exit_0(20);
    for (side, proc) in [("master", &master), ("slave", &slave)] {
        let dir = out.join(side);
        let (summary, extra) = (NodeSummary::of_run(&dir), Extra::of_run(&dir));
        let (tick, joint, field, value) =
            extra.own_state_implausible().unwrap_or_else(|| panic!("{side}: no own_state_implausible\n{summary}"));
        eprintln!("ATTACK (own) {side}: tick {tick} joint {joint} {field} = {value:?}");
        assert_eq!(field, "qd", "{side}");
        assert!((1..=3).contains(&joint), "{side}: joint {joint}");
        assert!(value.is_some_and(|v| v.abs() > 0.3), "{side}: {value:?}");
        assert_eq!(summary.final_link_state(), "safe", "{side}\n{summary}");
        // Safe from that tick on, in every row (state 2), and never before for want of samples.
        let samples = Samples::read(&dir);
        let (t, state) = (samples.column("t"), samples.column("state"));
        for (i, (&t, &st)) in t.iter().zip(&state).enumerate() {
            let k = (t / 0.002).round() as u64;
            assert_eq!(st == 2.0, k >= tick, "{side}: row {i} (tick {k}) in state {st}, own state out at {tick}");
        }
        assert!(extra.rejected_by("implausible").is_some_and(|n| n > 0), "{side}: the peer's samples too\n{summary}");
        assert!(proc.log_text().contains("own joint state outside the plausibility bounds"), "{side}");
    }
}
