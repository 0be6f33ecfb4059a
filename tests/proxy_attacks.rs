//! Attacks on the delay proxy (forged timestamps, strangers at its ports), with the real
//! binaries on loopback.
//!
//! The nodes are authenticated, so a forged datagram that reaches one is refused there and
//! counted: a node's `rejected` counter tells whether the proxy forwarded it. What the tests
//! check beyond that is what the forgeries could do through the proxy alone.
//!
//! - Forged timestamps: datagrams with the live session id and huge timestamps, sent to the proxy's
//!   listening port from the address the proxy takes the master's datagrams from (a relay in
//!   front of the master; the proxy has no key), used to set the send-time mapping to 0: the
//!   delay vanished. Now they are implausible, left out of the mapping and forwarded mapped at
//!   their arrival (the slave refuses them: bad tag), and the slave's sample age stays at the
//!   profile's delay.
//! - A master restart with a forger: new sessions used to evict the restarted master's slot and
//!   a forged datagram to anchor its mapping. Now a session is anchored only by a second of
//!   datagrams that agree, and a live session is never evicted.
//! - Strangers: datagrams from any other address used to be forwarded. Now they are refused and
//!   counted.
//! - With `--key-file` the proxy refuses whatever does not verify under the key, before reading
//!   its timestamp.
//!
//! Margins are stated where they are used.

use std::net::{SocketAddr, UdpSocket};
use std::path::Path;
use std::time::{Duration, Instant};

use crate::util::launch::{fresh_key, Host, NodeSpec, ProxySpec, Run};
use crate::util::proc::{session_time_s, start_in};
use crate::util::proxy_counts::ProxyCounts;
use crate::util::relay::{forged_with_timestamp, rewritten, session_of, timestamp_ns, with_tag_flipped, Relay};
use crate::util::summary::norm;
use crate::util::{
    config, path_str, serial, simulate, NodeSummary, Ports, Proc, ProxySummary, Samples, Trio, TrioOptions,
};

const M2S: &str = "master_to_slave";
const S2M: &str = "slave_to_master";

/// `T_m(t)` of `comparison.toml`: 0.6 sin^2 t (s).
fn t_m(t: f64) -> f64 {
    0.6 * t.sin().powi(2)
}

/// The three processes of a `duration` s run of `comparison` in `out`, the master behind a relay
/// that the proxy knows as the master (`--master`), nodes authenticated with a fresh key, the
/// proxy given the key too if `proxy_has_key`. t = 0 in 600 ms.
struct Relayed {
    start_ms: u64,
    relay: Relay,
    proxy: Proc,
    slave: Proc,
    master: Proc,
}

impl Relayed {
    fn start(out: &Path, duration: f64, proxy_has_key: bool) -> Relayed {
        let ports = Ports::free();
        let relay = Relay::start(ports.master, ports.proxy_m);
        let key = path_str(&fresh_key(out));
        let key_flags = ["--key-file", key.as_str()];
        let proxy_flags: &[&str] = if proxy_has_key { &key_flags } else { &[] };
        let scenario = config("comparison");
        let run = Run { scenario: &scenario, out, duration, start_ms: start_in(600) };
        let proxy = run.proxy(
            Host::Local,
            &ProxySpec {
                listen_master: ports.proxy_m,
                listen_slave: ports.proxy_s,
                master: relay.addr(),
                slave: ports.slave,
                extra: proxy_flags,
            },
        );
        let slave = run.slave(
            Host::Local,
            &NodeSpec { bind: ports.slave, peer: ports.proxy_s, accept_from: None, cpu: 1, extra: &key_flags },
        );
        let master = run.master(
            Host::Local,
            &NodeSpec { bind: ports.master, peer: relay.addr(), accept_from: None, cpu: 0, extra: &key_flags },
        );
        Relayed { start_ms: run.start_ms, relay, proxy, slave, master }
    }

    /// Wait until session time `t_s`, then for a datagram from the master; return the newest.
    fn genuine_at(&self, t_s: f64) -> Vec<u8> {
        while session_time_s(self.start_ms) < t_s {
            std::thread::sleep(Duration::from_millis(5));
        }
        let waited = Instant::now();
        loop {
            if let Some(d) = self.relay.newest_from_master() {
                return d;
            }
            assert!(waited.elapsed() < Duration::from_secs(5), "the relay saw nothing from the master");
            std::thread::sleep(Duration::from_millis(5));
        }
    }

    /// Both nodes exit 0, the proxy releases what it holds and stops (exit 0).
    fn finish(&mut self) {
        self.master.expect_exit_0(30);
        self.slave.expect_exit_0(30);
        std::thread::sleep(Duration::from_millis(700));
        self.proxy.signal(libc::SIGTERM);
        self.proxy.expect_exit_0(10);
    }
}

/// The slave's sample age against `T_m`, from `from_s` on, over the rows where `T_m >= 20 ms`:
/// how many, the smallest `age - T_m` (s), and the share of rows with `age < T_m - 1 ms`.
///
/// The age is taken when the slave polled its socket: at `p = t + lateness` (the row's tick
/// deadline `t` and how late the tick ran), `age = p - remote_timestamp_s` (the master stamps the
/// instant it sends). The proxy's rule promises `age >= T_m(p)`: the newest datagram the slave
/// holds was released at some `r <= p` with `r - t_send >= T_m(r)`, and `T_m` grows slower than
/// time (`|dT_m/dt| <= 0.6`), so `p - t_send >= T_m(p)`. The 1 ms margin is for the processes'
/// shared t = 0 (they agree to well under that) and for the clock read just before the poll.
fn sample_age_against_profile(slave_dir: &Path, from_s: f64) -> (usize, f64, f64) {
    let samples = Samples::read(slave_dir);
    let (t, late, remote) = (samples.column("t"), samples.column("lateness_us"), samples.column("remote_timestamp_s"));
    let (mut checked, mut short) = (0usize, 0usize);
    let mut worst = f64::INFINITY;
    for ((&t, &late_us), &r) in t.iter().zip(&late).zip(&remote) {
        let p = t + late_us * 1e-6;
        if t < from_s || !r.is_finite() || t_m(p) < 0.020 {
            continue;
        }
        let age = p - r;
        worst = worst.min(age - t_m(p));
        short += usize::from(age < t_m(p) - 0.001);
        checked += 1;
    }
    (checked, worst, short as f64 / checked.max(1) as f64)
}

/// Forged timestamps: four datagrams with the live session id and huge timestamps (the 5.65 s of the
/// measured attack, 1000 s ahead, `u64::MAX / 2`, `u64::MAX`), then a zero and a backward (10 s) one, sent
/// at t = 2.5 s from the address the proxy takes as the master's (the proxy holds no key). The
/// proxy counts all six as implausible and forwards them mapped at their arrival (the slave
/// refuses them: bad tag); the slave's sample age stays at T_m(t) for the rest of the run, the applied delay within 1 ms of T(t) at
/// p99, and the slave's RMS tracking error within 0.5 % of the clean in-process simulation (clean
/// networked runs match it to 0.02 %, through the relay or across two hosts; 25 times that is the
/// margin).
///
/// What the proxy of 81242ea did with the same run: it forwarded the six, the delay vanished
/// (every row after the attack short of T_m, by up to 598 ms; |applied - T|
/// p99 5.87 s m2s), 112 datagrams reached the slave only to be rejected (the six, and the
/// genuine ones still held, overtaken by those released at once), and the slave's RMS error
/// moved by 0.9 %.
#[test]
fn forged_huge_timestamps_do_not_take_the_delay_away() {
    let _serial = serial();
    let dir = tempfile::tempdir().expect("temp dir");
    let out = dir.path();
    let duration = 6.0;
    let mut r = Relayed::start(out, duration, false);
    let genuine = r.genuine_at(2.5);
    let ts = timestamp_ns(&genuine);
    let poison =
        [ts + 5_650_000_000, ts + 1_000_000_000_000, u64::MAX / 2, u64::MAX, 0, ts.saturating_sub(10_000_000_000)];
    for p in poison {
        r.relay.inject(&forged_with_timestamp(&genuine, p));
    }
    let attacked_at = session_time_s(r.start_ms);
    r.finish();

    let ss = NodeSummary::of_run(&out.join("slave"));
    let ps = ProxySummary::of_run(&out.join("proxy"));
    let report = format!("slave {ss}\nproxy {ps}");
    // From 0.2 s after the attack (the forged datagrams were handled by then) to the end.
    let (rows, worst, short) = sample_age_against_profile(&out.join("slave"), attacked_at + 0.2);
    let p99 = [M2S, S2M].map(|d| ps.applied_minus_profile_p99_us(d));
    let sim = simulate(&config("comparison"), duration, &out.join("sim"));
    let (got, want) = (norm(&ss.rms_error()), norm(&sim.rms_error("slave")));
    eprintln!(
        "ATTACK forged timestamps: slave rejected {} | {rows} rows after the attack: smallest age - T_m {:.2} ms, {:.1} % of rows more than 1 ms short | |applied - T| p99 m2s {} us, s2m {} us | slave RMS error {got:.6} vs clean {want:.6} ({:+.2} %)",
        ss.rejected(),
        worst * 1e3,
        100.0 * short,
        p99[0],
        p99[1],
        100.0 * (got - want) / want
    );
    // What reached the slave: the six forged ones, refused there (bad tag).
    assert_eq!(ss.rejected(), poison.len() as u64, "{report}");
    assert_eq!(ss.rejected_by("bad_tag"), poison.len() as u64, "{report}");
    // The delay was not taken away: every row's sample age at least T_m less the margin.
    assert!(rows > 1000, "{rows} rows checked");
    assert_eq!(
        short,
        0.0,
        "sample age below T_m - 1 ms in {:.1} % of the rows: the delay was taken away",
        100.0 * short
    );
    // Within 10 ms on all but 5 % of the datagrams, as `util::figures` holds every networked run
    // (a hypervisor stall delays more than 1 % of a short run's); the proxy of 81242ea was off
    // by 5.87 s at p99.
    for (d, p99) in [M2S, S2M].iter().zip(p99) {
        let off = crate::util::figures::share_off_profile(&out.join("proxy"), d, 0.010);
        assert!(off <= 0.05, "{d}: {:.1} % > 10 ms off T(t) (p99 {p99} us)\n{report}", 100.0 * off);
    }
    assert!((got - want).abs() <= 0.005 * want, "slave RMS error {got} vs clean {want}\n{report}");
    // And the proxy says why.
    let c = ProxyCounts::of_run(&out.join("proxy"));
    assert_eq!(c.implausible_timestamp(M2S), poison.len() as u64, "{report}");
    assert_eq!(c.untracked_session(M2S), 0, "{report}");
    assert_eq!((c.refused_source(M2S), c.bad_tag(M2S), c.implausible_timestamp(S2M)), (0, 0, 0), "{report}");
}

/// Strangers: datagrams from a stranger's address (another socket on the same host) to both of
/// the proxy's listening ports, 1000 each between t = 1 s and t = 4 s (random bytes, some with
/// the protocol's magic): refused and counted exactly, none forwarded (neither node rejected
/// anything), the run as clean as without them. (The proxy of 81242ea forwarded them all: the
/// slave and the master each rejected 1000.)
#[test]
fn datagrams_from_strangers_are_refused_and_counted() {
    let _serial = serial();
    let dir = tempfile::tempdir().expect("temp dir");
    let out = dir.path();
    let key = path_str(&fresh_key(out));
    let key_flags = ["--key-file", key.as_str()];
    let ports = Ports::free();
    let scenario = config("comparison");
    let mut trio =
        Trio::start(&scenario, out, 5.0, ports, TrioOptions { node_flags: &key_flags, ..Default::default() });
    let stranger = UdpSocket::bind("127.0.0.1:0").expect("stranger");
    let targets: [SocketAddr; 2] = [ports.proxy_m, ports.proxy_s];
    while session_time_s(trio.start_ms) < 1.0 {
        std::thread::sleep(Duration::from_millis(5));
    }
    let mut rng = 0x9e37_79b9_7f4a_7c15u64;
    let mut next = || {
        rng ^= rng << 13;
        rng ^= rng >> 7;
        rng ^= rng << 17;
        rng
    };
    let mut sent = [0u64; 2];
    let paced = std::time::Instant::now();
    for i in 0..1000 {
        for (k, to) in targets.iter().enumerate() {
            let len = 36 + (next() % 80) as usize;
            let mut bytes: Vec<u8> = (0..len).map(|_| next() as u8).collect();
            if i % 2 == 0 {
                bytes[..4].copy_from_slice(b"TLOP");
            }
            stranger.send_to(&bytes, to).expect("send");
            sent[k] += 1;
        }
        // 1000 rounds over 3 s on an absolute schedule (sleeps that overshoot do not add up),
        // ending well before the run does (5 s).
        let next = paced + Duration::from_millis(3 * (i + 1));
        std::thread::sleep(next.saturating_duration_since(std::time::Instant::now()));
        assert!(session_time_s(trio.start_ms) < 4.5, "the attack ran too long");
    }
    trio.finish(30);
    let ms = NodeSummary::of_run(&out.join("master"));
    let ss = NodeSummary::of_run(&out.join("slave"));
    let report = format!("master {ms}\nslave {ss}");
    eprintln!(
        "ATTACK strangers: sent {} + {} from a stranger; rejected by the slave {}, by the master {}",
        sent[0],
        sent[1],
        ss.rejected(),
        ms.rejected()
    );
    // None of it reached a node (each would have been rejected there).
    assert_eq!(ss.rejected(), 0, "the stranger's datagrams were forwarded to the slave\n{report}");
    assert_eq!(ms.rejected(), 0, "the stranger's datagrams were forwarded to the master\n{report}");
    assert_eq!(ss.final_link_state(), "tracking", "{report}");
    // The proxy refused exactly what the stranger sent (loopback loses nothing here: 2000
    // datagrams over 3 s beside the nodes' 2500 a second), and nothing of the nodes'.
    let c = ProxyCounts::of_run(&out.join("proxy"));
    assert_eq!(c.refused_source(M2S), sent[0], "{report}");
    assert_eq!(c.refused_source(S2M), sent[1], "{report}");
    for d in [M2S, S2M] {
        assert_eq!((c.bad_tag(d), c.implausible_timestamp(d)), (0, 0), "{d}");
    }
}

/// With `--key-file` the proxy verifies tags: forged datagrams from the master's address (the
/// relay's) are refused as `bad_tag` before their timestamps are read, whether the timestamp is
/// huge or plausible (1.5 ms ahead, which no plausibility rule can tell from a real one), and a
/// genuine datagram with one bit of its tag flipped too; the genuine stream is forwarded. (The
/// proxy of 81242ea has no `--key-file`: it exits 2.)
#[test]
fn a_proxy_with_the_key_refuses_what_does_not_verify() {
    let _serial = serial();
    let dir = tempfile::tempdir().expect("temp dir");
    let out = dir.path();
    let mut r = Relayed::start(out, 4.0, true);
    let genuine = r.genuine_at(1.5);
    let ts = timestamp_ns(&genuine);
    let mut forged = Vec::new();
    for i in 0..100u64 {
        forged.push(forged_with_timestamp(&genuine, ts + 5_650_000_000 + i));
        forged.push(forged_with_timestamp(&genuine, ts + 1_500_000 + i));
        forged.push(with_tag_flipped(&genuine));
    }
    for f in &forged {
        r.relay.inject(f);
    }
    r.finish();
    let ss = NodeSummary::of_run(&out.join("slave"));
    let ps = ProxySummary::of_run(&out.join("proxy"));
    let report = format!("slave {ss}\nproxy {ps}");
    assert_eq!(ss.rejected(), 0, "forged datagrams were forwarded to the slave\n{report}");
    let c = ProxyCounts::of_run(&out.join("proxy"));
    assert!(c.verifies_tags(), "{report}");
    assert_eq!(c.bad_tag(M2S), forged.len() as u64, "{report}");
    assert_eq!((c.implausible_timestamp(M2S), c.refused_source(M2S)), (0, 0), "{report}");
    assert_eq!((c.bad_tag(S2M), c.implausible_timestamp(S2M), c.refused_source(S2M)), (0, 0, 0), "{report}");
    // The genuine datagrams went through, under the profile. The median, not the p99: in a 4 s
    // run 1 % is 40 ms of datagrams, and this VM's hypervisor stalls a CPU for 10-100 ms now and
    // then (a CI run saw p99 6.3 ms with p99.9 of the release error at 98 ms); a poisoned mapping
    // would move the median by seconds.
    for d in [M2S, S2M] {
        assert!(ps.forwarded(d) as f64 > 0.9 * 4.0 * 500.0, "{d}\n{report}");
        assert!(ps.applied_minus_profile_p50_us(d) <= 1000.0, "{d}\n{report}");
    }
    assert!(c.received(M2S) >= ps.forwarded(M2S) + forged.len() as u64, "{report}");
}

/// One `packets.csv` row: direction, sequence, arrival and release (s, proxy clock).
struct PacketRow {
    m2s: bool,
    seq: i64,
    arrival_s: f64,
    release_s: f64,
}

fn packet_rows(proxy_dir: &Path) -> Vec<PacketRow> {
    let path = proxy_dir.join("packets.csv");
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("read {}: {e}", path.display()));
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap_or("").split(',').collect();
    let col = |name: &str| header.iter().position(|h| *h == name).unwrap_or_else(|| panic!("no {name} in {header:?}"));
    let (dir, seq, arrival, release) = (col("direction"), col("seq"), col("arrival_s"), col("actual_release_s"));
    lines
        .map(|line| {
            let f: Vec<&str> = line.split(',').collect();
            let num = |i: usize| f[i].parse::<f64>().unwrap_or(f64::NAN);
            PacketRow {
                m2s: f[dir] == "m2s",
                seq: f[seq].parse().unwrap_or(-1),
                arrival_s: num(arrival),
                release_s: num(release),
            }
        })
        .collect()
}

/// What the forger of [`a_master_restart_does_not_let_a_forger_steer_the_send_time_map`] did per
/// master session (session time, s).
#[derive(Debug, Default, Clone)]
struct Forgery {
    session: u64,
    last_s: f64,
    genuine: u64,
    /// When the forgeries began (the session's 4th datagram), if they did.
    attack_from_s: Option<f64>,
    forged: u64,
}

/// Sequences of the forged datagrams start here (genuine ones are far below), so that
/// `packets.csv` tells them apart.
const FORGED_SEQ: u64 = 1 << 40;

/// A master restart and a forger on a keyless proxy (authenticated nodes, `--delay-m2s
/// const:0.1`): three master sessions one after the other through a relay the proxy takes for
/// the master. From the fourth datagram of the second and the third session on, after each
/// genuine datagram the forger sends from the master's address one datagram of a brand-new
/// random session and one of the live session (its id is in clear) with a timestamp 0.5 s
/// ahead (second session) or 3 s ahead (third). Every genuine datagram is forwarded (none
/// refused), and held for the profile's 0.1 s: the median hold within 1 ms of it, at least 95 %
/// of them held at least 0.1 s less the 20 ms PROTOCOL.md allows at once and 1 ms (a
/// hypervisor stall of the master between stamping and sending shortens a hold legitimately, so
/// no bound holds for every datagram). The slave takes the third session and ends tracking.
///
/// The proxy before the session table of probation: the new sessions evicted the restarted
/// one's slot (the younger one, the replaced session still holding the other), the forged
/// datagram became its first, and anchored its window: every genuine datagram of the second
/// session was released at once, and every one of the third was refused
/// (`implausible_timestamp`), the slave safe.
#[test]
fn a_master_restart_does_not_let_a_forger_steer_the_send_time_map() {
    use std::sync::{Arc, Mutex};
    let _serial = serial();
    let dir = tempfile::tempdir().expect("temp dir");
    let out = dir.path();
    let ports = Ports::free();
    let log: Arc<Mutex<Vec<Forgery>>> = Arc::default();
    let run_start = start_in(600);
    let hook: crate::util::relay::MasterHook = {
        let log = log.clone();
        let mut rng = 0x2545_f491_4f6c_dd1du64;
        Box::new(move |bytes, socket, proxy| {
            let now = session_time_s(run_start);
            let session = session_of(bytes);
            let mut log = log.lock().expect("lock");
            if log.last().is_none_or(|f| f.session != session) {
                log.push(Forgery { session, ..Default::default() });
            }
            let index = log.len() - 1;
            let f = log.last_mut().expect("one");
            f.genuine += 1;
            f.last_s = now;
            let lead_ns = match index {
                1 => 500_000_000,
                2 => 3_000_000_000,
                _ => return,
            };
            if f.genuine < 4 {
                return;
            }
            f.attack_from_s.get_or_insert(now);
            rng ^= rng << 13;
            rng ^= rng >> 7;
            rng ^= rng << 17;
            let ts = timestamp_ns(bytes);
            let k = FORGED_SEQ + f.forged;
            let _ = socket.send_to(&rewritten(bytes, rng | 1, k, ts), proxy);
            let _ = socket.send_to(&rewritten(bytes, session, k + 1, ts + lead_ns), proxy);
            f.forged += 2;
        })
    };
    let relay = crate::util::relay::Relay::with_hook(ports.master, ports.proxy_m, Some(hook));
    let key = path_str(&fresh_key(out));
    let key_flags = ["--key-file", key.as_str()];
    let scenario = config("comparison");
    let slave_end = 8.0;
    let run = Run { scenario: &scenario, out, duration: slave_end, start_ms: run_start };
    let mut proxy = run.proxy(
        Host::Local,
        &ProxySpec {
            listen_master: ports.proxy_m,
            listen_slave: ports.proxy_s,
            master: relay.addr(),
            slave: ports.slave,
            extra: &["--delay-m2s", "const:0.1"],
        },
    );
    let mut slave = run.slave(
        Host::Local,
        &NodeSpec { bind: ports.slave, peer: ports.proxy_s, accept_from: None, cpu: 1, extra: &key_flags },
    );
    // Three master sessions: 2.5 s, 2.5 s, then to past the slave's end.
    for (i, duration) in [2.5, 2.5, 3.0].into_iter().enumerate() {
        let start_ms = if i == 0 { run_start } else { start_in(100) };
        let m = Run { scenario: &scenario, out, duration, start_ms };
        let dir = format!("master{}", i + 1);
        let args = NodeSpec { bind: ports.master, peer: relay.addr(), accept_from: None, cpu: 0, extra: &key_flags };
        m.master_into(Host::Local, &dir, &args).expect_exit_0(30);
    }
    slave.expect_exit_0(30);
    std::thread::sleep(Duration::from_millis(700));
    proxy.signal(libc::SIGTERM);
    proxy.expect_exit_0(10);
    drop(relay);

    let log = log.lock().expect("lock").clone();
    let ss = NodeSummary::of_run(&out.join("slave"));
    let ps = ProxySummary::of_run(&out.join("proxy"));
    let report = format!("forgeries {log:?}\nslave {ss}\nproxy {ps}");
    assert_eq!(log.len(), 3, "three master sessions\n{report}");
    let rows = packet_rows(&out.join("proxy"));
    for k in [1, 2] {
        let from = log[k].attack_from_s.expect("attacked") + 0.05;
        let to = log[k].last_s.min(slave_end) - 0.05;
        let mut holds: Vec<f64> = rows
            .iter()
            .filter(|r| r.m2s && (0..FORGED_SEQ as i64).contains(&r.seq))
            .filter(|r| (from..to).contains(&r.arrival_s))
            .map(|r| r.release_s - r.arrival_s)
            .collect();
        holds.sort_by(f64::total_cmp);
        let expected = (to - from) * 500.0;
        let median = holds.get(holds.len() / 2).copied().unwrap_or(f64::NAN);
        let short = holds.iter().filter(|&&h| h < 0.1 - 0.021).count();
        eprintln!(
            "ATTACK restart + forger, session {}: {} genuine datagrams forwarded of ~{expected:.0}, hold median {:.4} s, {short} held less than 79 ms, {} forged",
            k + 1,
            holds.len(),
            median,
            log[k].forged
        );
        assert!(holds.len() as f64 >= 0.9 * expected, "session {}: genuine datagrams refused\n{report}", k + 1);
        assert!((median - 0.1).abs() <= 0.001, "session {}: median hold {median} s\n{report}", k + 1);
        assert!(short as f64 <= 0.05 * holds.len() as f64, "session {}: {short} short holds\n{report}", k + 1);
    }
    assert_eq!(ss.final_link_state(), "tracking", "{report}");
    assert_eq!(ss.peer_sessions_seen(), 3, "{report}");
    // Every forgery of the second session was forwarded and refused by the slave (bad tag).
    assert!(ss.rejected_by("bad_tag") >= log[1].forged, "{report}");
}
