//! Fault tests with the real binaries on loopback: the link watchdog's reactions, bad and forged
//! input, signals, and a loaded machine. Each test states the fault, the reaction it expects and
//! checks that nothing recorded is lost.

mod netutil;

use std::net::UdpSocket;
use std::path::Path;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use netutil::*;

fn ok_exit(p: &mut Proc, secs: u64) {
    let code = p.wait(Duration::from_secs(secs));
    assert_eq!(code, Some(0), "{} exited with {code:?}; log:\n{}", p.name, p.log_text());
}

/// One line for the reliability table of BENCHMARKS.md (shown with `--nocapture`).
fn report(fault: &str, side: &str, s: &serde_json::Value) {
    let transitions: Vec<String> = s["link"]["first_transitions"]
        .as_array()
        .map(|a| {
            a.iter()
                .map(|t| format!("{}@{:.3}s", t["to"].as_str().unwrap_or("?"), t["t_s"].as_f64().unwrap_or(0.0)))
                .collect()
        })
        .unwrap_or_default();
    eprintln!(
        "RELIABILITY {fault} | {side} | transitions {} | safe {:.3} s, hold {:.3} s | ticks {} overruns {} | received {} lost {} rejected {} | rows dropped {}",
        transitions.join(" "),
        s["link"]["states"]["safe"]["seconds"].as_f64().unwrap_or(0.0),
        s["link"]["states"]["hold"]["seconds"].as_f64().unwrap_or(0.0),
        s["ticks"],
        s["overruns"],
        s["packets"]["received"],
        s["packets"]["lost"],
        s["packets"]["rejected"],
        s["dropped_rows"],
    );
}

fn entries(summary: &serde_json::Value, state: &str) -> u64 {
    summary["link"]["states"][state]["entries"].as_u64().unwrap_or_else(|| panic!("no link state {state}: {summary:#}"))
}

/// Rows of samples.csv are complete and one per executed tick.
fn assert_rows_complete(dir: &Path) {
    let summary = read_json(&dir.join("summary.json"));
    let (header, rows) = read_csv(&dir.join("samples.csv"));
    let text = std::fs::read_to_string(dir.join("samples.csv")).expect("samples.csv");
    for (i, line) in text.lines().enumerate().skip(1) {
        assert_eq!(line.split(',').count(), header.len(), "row {i} incomplete: {line:?}");
    }
    assert_eq!(rows.len() as u64, summary["ticks"].as_u64().expect("ticks"), "rows vs ticks in {}", dir.display());
    assert_eq!(summary["dropped_rows"].as_u64(), Some(0));
}

/// (a) kill -9 the proxy for 1 s mid-run, then restart it on the same ports: both nodes go
/// hold, safe, recovering, tracking; neither crashes.
#[test]
fn proxy_killed_and_restarted() {
    let _serial = serial();
    let dir = tempfile::tempdir().expect("temp dir");
    let out = dir.path();
    let scenario = config("comparison.toml");
    let ports = Ports::free();
    let start = start_in(600);
    let mut proxy = spawn_proxy(&scenario, &ports, &out.join("proxy1"), Some(start), &[], "proxy1.log");
    let mut slave = Proc::spawn(
        "slave",
        SLAVE,
        &node_args(&scenario, ports.slave, ports.proxy_s, &out.join("slave"), 7.0, start, 1, &[]),
        &out.join("slave.log"),
    );
    let mut master = Proc::spawn(
        "master",
        MASTER,
        &node_args(&scenario, ports.master, ports.proxy_m, &out.join("master"), 7.0, start, 0, &[]),
        &out.join("master.log"),
    );
    std::thread::sleep(Duration::from_millis(600 + 2500));
    proxy.signal(libc::SIGKILL);
    assert_eq!(proxy.wait(Duration::from_secs(5)), None, "killed by a signal");
    std::thread::sleep(Duration::from_millis(1000));
    let mut proxy2 = spawn_proxy(&scenario, &ports, &out.join("proxy2"), None, &[], "proxy2.log");
    ok_exit(&mut master, 20);
    ok_exit(&mut slave, 20);
    std::thread::sleep(Duration::from_millis(700));
    proxy2.signal(libc::SIGTERM);
    ok_exit(&mut proxy2, 10);
    for side in ["master", "slave"] {
        let s = read_json(&out.join(side).join("summary.json"));
        report("(a) proxy kill -9 at 2.5 s for 1 s", side, &s);
        assert!(entries(&s, "hold") >= 1, "{side} never held: {:#}", s["link"]);
        assert!(entries(&s, "safe") >= 1, "{side} never went safe: {:#}", s["link"]);
        assert!(entries(&s, "recovering") >= 1, "{side} never recovered: {:#}", s["link"]);
        assert_eq!(s["final_link_state"], "tracking", "{side}: {:#}", s["link"]);
        // Roughly the outage (1 s plus the restarted proxy's delay) was spent safe.
        let safe_s = s["link"]["states"]["safe"]["seconds"].as_f64().expect("seconds");
        assert!((0.5..3.0).contains(&safe_s), "{side}: {safe_s} s safe");
        for tau in f64s(&s["max_abs_torque_nm"]) {
            assert!(tau <= 0.2);
        }
        assert_rows_complete(&out.join(side));
    }
}

/// (b) SIGSTOP the slave for 300 ms, then SIGCONT: the master holds or goes safe and recovers;
/// the slave counts its overruns and goes on.
#[test]
fn slave_stopped_for_300_ms() {
    let _serial = serial();
    let dir = tempfile::tempdir().expect("temp dir");
    let out = dir.path();
    let scenario = config("free-motion.toml");
    let (mut master, mut slave) = start_direct(&scenario, out, 5.0, 400);
    std::thread::sleep(Duration::from_millis(400 + 2000));
    slave.signal(libc::SIGSTOP);
    std::thread::sleep(Duration::from_millis(300));
    slave.signal(libc::SIGCONT);
    ok_exit(&mut master, 20);
    ok_exit(&mut slave, 20);
    let ms = read_json(&out.join("master/summary.json"));
    let ss = read_json(&out.join("slave/summary.json"));
    report("(b) SIGSTOP slave at 2 s for 300 ms", "master", &ms);
    report("(b) SIGSTOP slave at 2 s for 300 ms", "slave", &ss);
    assert!(entries(&ms, "hold") + entries(&ms, "safe") >= 1, "master did not react: {:#}", ms["link"]);
    assert_eq!(ms["final_link_state"], "tracking", "{:#}", ms["link"]);
    let overruns = ss["overruns"].as_u64().expect("overruns");
    assert!((100..=200).contains(&overruns), "slave overruns {overruns} for a 300 ms stop");
    let ticks = ss["ticks"].as_u64().expect("ticks");
    assert!(ticks + overruns >= 2490 && ticks + overruns <= 2500, "ticks {ticks} + overruns {overruns}");
    assert_rows_complete(&out.join("slave"));
    assert_rows_complete(&out.join("master"));
}

/// (c) 50 consecutive losses from the proxy's impairment: counted as lost, the slave holds but
/// does not go safe (100 ms of sends missing, below safe_after_ms = 200).
#[test]
fn fifty_consecutive_losses() {
    let _serial = serial();
    let dir = tempfile::tempdir().expect("temp dir");
    let out = dir.path();
    let scenario = config("comparison.toml");
    let ports = Ports::free();
    let start = start_in(600);
    let mut proxy = spawn_proxy(
        &scenario,
        &ports,
        &out.join("proxy"),
        Some(start),
        &["--burst-loss", "50", "--burst-start", "1000", "--burst-dir", "m2s"],
        "proxy.log",
    );
    let mut slave = Proc::spawn(
        "slave",
        SLAVE,
        &node_args(&scenario, ports.slave, ports.proxy_s, &out.join("slave"), 4.0, start, 1, &[]),
        &out.join("slave.log"),
    );
    let mut master = Proc::spawn(
        "master",
        MASTER,
        &node_args(&scenario, ports.master, ports.proxy_m, &out.join("master"), 4.0, start, 0, &[]),
        &out.join("master.log"),
    );
    ok_exit(&mut master, 20);
    ok_exit(&mut slave, 20);
    std::thread::sleep(Duration::from_millis(700));
    proxy.signal(libc::SIGTERM);
    ok_exit(&mut proxy, 10);
    let ss = read_json(&out.join("slave/summary.json"));
    let ps = read_json(&out.join("proxy/summary.json"));
    report("(c) 50 consecutive losses m->s", "slave", &ss);
    assert_eq!(ps["master_to_slave"]["dropped_by_impairment"].as_u64(), Some(50), "{ps:#}");
    assert_eq!(ss["packets"]["lost"].as_u64(), Some(50), "{:#}", ss["packets"]);
    assert!(entries(&ss, "hold") >= 1, "{:#}", ss["link"]);
    assert_eq!(entries(&ss, "safe"), 0, "{:#}", ss["link"]);
    assert_eq!(ss["final_link_state"], "tracking");
    assert_rows_complete(&out.join("slave"));
}

/// (d) 10 000 random datagrams and 1 000 forged or replayed ones sent to the slave's port during
/// an authenticated run: all rejected and counted; the slave tracks as in a clean run (the
/// in-process simulation, which a clean networked run matches to 1e-4 rad: see README).
#[test]
fn random_forged_and_replayed_datagrams_are_rejected() {
    let _serial = serial();
    let dir = tempfile::tempdir().expect("temp dir");
    let out = dir.path();
    let scenario = config("comparison.toml");
    let key_path = out.join("link.key");
    std::fs::write(&key_path, "00112233445566778899aabbccddeeff00112233445566778899aabbccddeeff\n").expect("key");
    set_mode(&key_path, 0o600);
    let key = key_path.display().to_string();
    let ports = Ports::free();
    // The master sends through a relay in this test, which keeps copies to replay later.
    let relay = UdpSocket::bind("127.0.0.1:0").expect("relay");
    relay.set_read_timeout(Some(Duration::from_millis(50))).expect("timeout");
    let relay_addr = relay.local_addr().expect("addr");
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
                    if c.len() < 500 {
                        c.push(buf[..n].to_vec());
                    }
                }
            }
        })
    };
    let duration = 6.0;
    let key_flags = ["--key-file", key.as_str()];
    let mut trio = Trio::start(
        &scenario,
        out,
        duration,
        ports,
        TrioOptions { node_flags: &key_flags, master_peer: Some(relay_addr), ..Default::default() },
    );
    // From a socket of the test: random bytes, then forged and replayed copies of real datagrams.
    std::thread::sleep(Duration::from_millis(600 + 1500));
    let attacker = UdpSocket::bind("127.0.0.1:0").expect("attacker");
    let mut rng = 0x1234_5678_9abc_def0u64;
    let mut next = || {
        rng ^= rng << 13;
        rng ^= rng >> 7;
        rng ^= rng << 17;
        rng
    };
    let began = Instant::now();
    for i in 0..10_000u64 {
        let len = (next() % 120) as usize;
        let bytes: Vec<u8> = (0..len).map(|_| next() as u8).collect();
        attacker.send_to(&bytes, ports.slave).expect("send");
        if i % 20 == 0 {
            std::thread::sleep(Duration::from_millis(3));
        }
    }
    let originals = captured.lock().expect("lock").clone();
    assert_eq!(originals.len(), 500, "relay captured {}", originals.len());
    for d in &originals {
        // Forged: a q value changed, the tag kept.
        let mut forged = d.clone();
        forged[40] ^= 0x10;
        attacker.send_to(&forged, ports.slave).expect("send");
        // Replayed: an authentic datagram with an old sequence number.
        attacker.send_to(d, ports.slave).expect("send");
        std::thread::sleep(Duration::from_micros(500));
    }
    assert!(began.elapsed() < Duration::from_secs(3), "the attack took too long for the run");
    trio.finish();
    stop.store(true, Ordering::Relaxed);
    relay_thread.join().expect("relay");
    let ss = read_json(&out.join("slave/summary.json"));
    report("(d) 10 000 random + 500 forged + 500 replayed", "slave", &ss);
    let p = &ss["packets"];
    let r = &p["rejected_by_reason"];
    assert_eq!(p["authenticated"], true);
    assert_eq!(p["rejected"].as_u64(), Some(11_000), "{p:#}");
    assert_eq!(r["bad_tag"].as_u64(), Some(500), "{p:#}");
    assert_eq!(r["replay"].as_u64(), Some(500), "{p:#}");
    assert_eq!(p["lost"].as_u64(), Some(0), "{p:#}");
    assert_eq!(ss["final_link_state"], "tracking");
    let sim = simulate(&scenario, duration, &out.join("sim"));
    let got = norm(&f64s(&ss["rms_error_slave_rad"]));
    let want = norm(&f64s(&sim["rms_error_slave_rad"]));
    eprintln!(
        "RELIABILITY (d) slave RMS tracking error {got:.6} vs clean {want:.6} ({:+.2} %)",
        100.0 * (got - want) / want
    );
    assert!((got - want).abs() <= 0.05 * want, "slave RMS error {got} vs clean {want}");
    assert_rows_complete(&out.join("slave"));
}

/// (e) SIGTERM mid-run: each node stops at once, samples.csv holds one complete row per
/// executed tick, and summary.json is written.
#[test]
fn sigterm_mid_run_keeps_every_row() {
    let _serial = serial();
    let dir = tempfile::tempdir().expect("temp dir");
    let out = dir.path();
    let scenario = config("comparison.toml");
    let (mut master, mut slave) = start_direct(&scenario, out, 20.0, 300);
    std::thread::sleep(Duration::from_millis(300 + 1700));
    master.signal(libc::SIGTERM);
    slave.signal(libc::SIGTERM);
    ok_exit(&mut master, 5);
    ok_exit(&mut slave, 5);
    for side in ["master", "slave"] {
        let summary = read_json(&out.join(side).join("summary.json"));
        report("(e) SIGTERM at 1.7 s", side, &summary);
        assert_eq!(summary["stopped_by_signal"], true);
        let ticks = summary["ticks"].as_u64().expect("ticks");
        assert!((500..2000).contains(&ticks), "{side}: {ticks} ticks in ~2 s");
        assert_rows_complete(&out.join(side));
    }
}

/// (f) Both cores kept busy by another process: the run completes, tracking stays bounded and
/// the missed deadlines are counted.
#[test]
fn both_cores_busy() {
    let _serial = serial();
    let dir = tempfile::tempdir().expect("temp dir");
    let out = dir.path();
    let scenario = config("comparison.toml");
    let ports = Ports::free();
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
    let start = start_in(600);
    let mut proxy = spawn_proxy(&scenario, &ports, &out.join("proxy"), Some(start), &[], "proxy.log");
    let mut slave = Proc::spawn(
        "slave",
        SLAVE,
        &node_args(&scenario, ports.slave, ports.proxy_s, &out.join("slave"), duration, start, 1, &[]),
        &out.join("slave.log"),
    );
    let mut master = Proc::spawn(
        "master",
        MASTER,
        &node_args(&scenario, ports.master, ports.proxy_m, &out.join("master"), duration, start, 0, &[]),
        &out.join("master.log"),
    );
    ok_exit(&mut master, 30);
    ok_exit(&mut slave, 30);
    std::thread::sleep(Duration::from_millis(700));
    proxy.signal(libc::SIGTERM);
    ok_exit(&mut proxy, 10);
    drop(hogs);
    let sim = simulate(&scenario, duration, &out.join("sim"));
    for (side, key) in [("master", "rms_error_master_rad"), ("slave", "rms_error_slave_rad")] {
        let s = read_json(&out.join(side).join("summary.json"));
        let overruns = s["overruns"].as_u64().expect("overruns counted");
        let ticks = s["ticks"].as_u64().expect("ticks");
        assert!(ticks + overruns >= 2450, "{side}: {ticks} ticks + {overruns} overruns");
        let got = norm(&f64s(&s[key]));
        let want = norm(&f64s(&sim[key]));
        report("(f) both cores busy", side, &s);
        eprintln!(
            "RELIABILITY (f) {side} RMS tracking error {got:.6} vs unloaded simulation {want:.6}; lateness {}",
            s["tick_lateness_us"]
        );
        assert!(got <= 1.5 * want + 0.01, "{side}: RMS error {got} vs {want} unloaded");
        assert_rows_complete(&out.join(side));
    }
}

fn set_mode(path: &Path, mode: u32) {
    use std::os::unix::fs::PermissionsExt;
    std::fs::set_permissions(path, std::fs::Permissions::from_mode(mode)).expect("chmod");
}

/// Bad configuration of the node executables: exit code 2 and one message naming the problem.
#[test]
fn bad_node_configuration_exits_2_with_a_message() {
    let dir = tempfile::tempdir().expect("temp dir");
    let out = dir.path().join("o").display().to_string();
    let sc = config("comparison.toml").display().to_string();
    let key = dir.path().join("open.key");
    std::fs::write(&key, [7u8; 32]).expect("key");
    set_mode(&key, 0o644);
    let short_key = dir.path().join("short.key");
    std::fs::write(&short_key, [7u8; 31]).expect("key");
    set_mode(&short_key, 0o600);
    let bad_toml = dir.path().join("bad.toml");
    std::fs::write(&bad_toml, "name = [").expect("toml");
    // Scenario files with one bad value each, from the shipped comparison.toml.
    let shipped = std::fs::read_to_string(config("comparison.toml")).expect("read");
    let variant = |name: &str, from: &str, to: &str| -> String {
        assert!(shipped.contains(from), "{from:?} not in comparison.toml");
        let path = dir.path().join(name);
        std::fs::write(&path, shipped.replacen(from, to, 1)).expect("write");
        path.display().to_string()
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
                key.display().to_string(),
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
                short_key.display().to_string(),
            ],
            "32 raw bytes",
        ),
        (
            vec![
                bad_toml.display().to_string(),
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
        let o = std::process::Command::new(MASTER).args(&args).output().expect("run master");
        let stderr = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{args:?}: exit {:?}\n{stderr}", o.status.code());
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
        let o = std::process::Command::new(PROXY).args(&a).output().expect("run proxy");
        let stderr = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{a:?}: exit {:?}\n{stderr}", o.status.code());
        assert!(stderr.contains(want), "{a:?}: {stderr}");
    }
}

/// `--rt enforce` fails with a clear message where SCHED_FIFO and mlockall are not permitted;
/// `--rt try` (the default) warns and runs. As root the test drops CAP_SYS_NICE and
/// CAP_IPC_LOCK with `setpriv`; otherwise the process has no such privilege to begin with.
#[test]
fn rt_enforce_refuses_without_privileges_and_try_warns() {
    let dir = tempfile::tempdir().expect("temp dir");
    // SAFETY: geteuid has no preconditions.
    let root = unsafe { libc::geteuid() } == 0;
    let run = |mode: &str, out: &str| {
        let mut cmd = if root {
            let mut c = std::process::Command::new("setpriv");
            c.args(["--bounding-set=-sys_nice,-ipc_lock", MASTER]);
            c
        } else {
            std::process::Command::new(MASTER)
        };
        let out = dir.path().join(out).display().to_string();
        let sc = config("comparison.toml").display().to_string();
        cmd.args([sc.as_str(), "--bind", "127.0.0.1:0", "--peer", "127.0.0.1:5", "--out", out.as_str()]);
        cmd.args(["--duration", "0.2", "--rt", mode]);
        cmd.output().expect("run master")
    };
    let enforce = run("enforce", "e");
    let stderr = String::from_utf8_lossy(&enforce.stderr);
    assert_eq!(enforce.status.code(), Some(2), "{stderr}");
    assert!(stderr.contains("--rt enforce") && stderr.contains("--rt try"), "{stderr}");
    let tried = run("try", "t");
    let stderr = String::from_utf8_lossy(&tried.stderr);
    assert_eq!(tried.status.code(), Some(0), "{stderr}");
    assert!(stderr.contains("real-time setting not applied"), "{stderr}");
    let summary = read_json(&dir.path().join("t/summary.json"));
    assert_eq!(summary["rt"]["sched_fifo"], false);
    assert_eq!(summary["ticks"].as_u64(), Some(100));
}
