//! The plant bridge from outside: `scripts/mujoco_plant.py`, a plant written from PLANT-BRIDGE.md
//! alone, agrees with the document's golden vectors and checks (its self-test), and serves
//! `teleop_bridge::PlantLink` over real UDP with a MuJoCo model: the handshake's refusals, then
//! a lock-step run in which every command is answered once and the plant's clock advances one
//! period per command.

use std::net::UdpSocket;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use teleop_bridge::link::{Handled, LinkConfig, Phase, PlantLink, Refusal};
use teleop_bridge::wire::{self, RefuseReason};

use crate::util::figures::assert_networked_run;
use crate::util::{
    guard, root, serial, session_time_s, start_direct_with, start_in, NodeSummary, Ports, Samples, Trio, TrioOptions,
};

fn plant_script() -> std::path::PathBuf {
    root().join("scripts/mujoco_plant.py")
}

/// The self-test needs neither MuJoCo nor numpy (`python3 -S`: no site packages at all).
#[test]
fn a_plant_written_from_the_document_agrees_with_its_golden_vectors_and_checks() {
    let out = Command::new("python3").arg("-S").arg(plant_script()).arg("--self-test").output().expect("python3 runs");
    let text = format!("{}{}", String::from_utf8_lossy(&out.stdout), String::from_utf8_lossy(&out.stderr));
    assert!(out.status.success(), "self-test failed ({}):\n{text}", out.status);
    assert!(text.contains(" 0 failed (6 golden vectors"), "{text}");
}

/// The plant process, killed when dropped.
struct Plant(Child);

impl Plant {
    /// How the plant ended, with what it wrote on stderr (or that it still runs).
    fn ended(&mut self) -> String {
        match self.0.try_wait() {
            Ok(Some(status)) => {
                let mut err = String::new();
                if let Some(mut e) = self.0.stderr.take() {
                    use std::io::Read as _;
                    let _ = e.read_to_string(&mut err);
                }
                format!("it exited ({status}): {err}")
            }
            _ => "it still runs".into(),
        }
    }
}

impl Drop for Plant {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// The planar arm (`robots/planar-2link.urdf`) in MuJoCo at 50 Hz, from q = (0.5, 0.3).
fn start_plant(port: u16) -> Plant {
    let child = Command::new("python3")
        .arg(plant_script())
        .arg(root().join("robots/planar-2link.urdf"))
        .args(["--listen", &format!("127.0.0.1:{port}"), "--rate-hz", "50", "--fix-inertia", "--q0", "0.5,0.3"])
        .args(["--once", "--quiet"])
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("python3 runs");
    Plant(child)
}

const PERIOD_NS: u64 = 20_000_000;

fn names(n: &[&str]) -> Vec<String> {
    n.iter().map(|s| s.to_string()).collect()
}

/// Say hello until the plant answers (it may still be loading MuJoCo), handing what comes back
/// to the link; the link's phase after the handshake.
fn handshake<const N: usize>(link: &mut PlantLink<N>, sock: &UdpSocket, started: Instant) -> Phase {
    let mut buf = [0u8; wire::MAX_LEN];
    let mut rx = [0u8; 2048];
    let until = Instant::now() + Duration::from_secs(30);
    while link.phase() == Phase::Connecting && Instant::now() < until {
        let now = started.elapsed().as_nanos() as u64;
        if let Some(n) = link.poll_hello(now, &mut buf).expect("a hello encodes") {
            // Refused while the plant's socket is not yet bound: tried again at the next hello.
            let _ = sock.send(&buf[..n]);
        }
        if let Ok(n) = sock.recv(&mut rx) {
            link.handle(started.elapsed().as_nanos() as u64, &rx[..n]);
        }
    }
    link.phase()
}

#[test]
fn a_mujoco_plant_refuses_another_model_then_runs_in_lock_step() {
    let _cores = guard::shared();
    // The node's socket first, so that the free port found for the plant cannot be its own.
    let sock = UdpSocket::bind("127.0.0.1:0").expect("bind");
    let port = UdpSocket::bind("127.0.0.1:0").expect("bind").local_addr().expect("addr").port();
    let mut plant = start_plant(port);
    sock.connect(("127.0.0.1", port)).expect("connect");
    sock.set_read_timeout(Some(Duration::from_millis(50))).expect("timeout");
    let started = Instant::now();

    // A scenario of three joints: refused for the joint count, with the plant's words.
    let mut three = PlantLink::<3>::new(
        LinkConfig::for_period(names(&["planar_joint1", "planar_joint2", "planar_joint3"]), PERIOD_NS),
        0x0a0b_0c01,
    )
    .expect("a valid configuration");
    let phase = handshake(&mut three, &sock, started);
    if phase == Phase::Connecting {
        panic!(
            "no answer from the plant in 30 s: {}\n(the plant needs the Python packages mujoco and numpy: scripts/test.sh installs them into target/venv)",
            plant.ended()
        );
    }
    assert_eq!(phase, Phase::Refused);
    let Some(Refusal::ByPlant { reason, text, .. }) = three.refusal() else { panic!("{:?}", three.refusal()) };
    assert_eq!(*reason, RefuseReason::JointCount, "{text}");
    assert!(text.contains('2'), "the text says what the plant has: {text:?}");

    // Two joints of other names: refused for the names.
    let mut renamed =
        PlantLink::<2>::new(LinkConfig::for_period(names(&["shoulder", "elbow"]), PERIOD_NS), 0x0a0b_0c02)
            .expect("valid");
    assert_eq!(handshake(&mut renamed, &sock, started), Phase::Refused);
    assert!(matches!(renamed.refusal(), Some(Refusal::ByPlant { reason: RefuseReason::JointNames, .. })));

    // The model's own names: welcomed; 100 commands of zero torque, each awaited.
    let mut link =
        PlantLink::<2>::new(LinkConfig::for_period(names(&["planar_joint1", "planar_joint2"]), PERIOD_NS), 0x0a0b_0c03)
            .expect("valid");
    assert_eq!(handshake(&mut link, &sock, started), Phase::Running);
    let mut buf = [0u8; wire::MAX_LEN];
    let mut rx = [0u8; 2048];
    let first = link.settle(0).expect("the welcome's state");
    assert_eq!(first.state.position, [0.5, 0.3], "the welcome carries the initial state");
    let commands = 100u64;
    let mut fresh_states = Vec::new();
    for k in 0..commands {
        let now = started.elapsed().as_nanos() as u64;
        if k > 0 {
            let s = link.settle(now).expect("running");
            if s.fresh {
                fresh_states.push((k, s.state));
            }
        }
        let n = link.command(k, now, &[0.0; 2], &mut buf).expect("encodes");
        sock.send(&buf[..n]).expect("send");
        // Wait for the answer (lock-step: the plant steps once per command, whatever the wall
        // clock), then go on at once.
        let until = Instant::now() + Duration::from_secs(5);
        while Instant::now() < until {
            if let Ok(n) = sock.recv(&mut rx) {
                if matches!(
                    link.handle(started.elapsed().as_nanos() as u64, &rx[..n]),
                    Handled::Reply | Handled::Dropped(_)
                ) {
                    break;
                }
            }
        }
    }
    let n = link.bye(started.elapsed().as_nanos() as u64, &mut buf).expect("encodes");
    sock.send(&buf[..n]).expect("send");
    let c = *link.counters();
    // Every command was answered exactly once: in time (within 16 ms) or late, never twice.
    assert_eq!(c.replies + c.late, commands, "{c:?}");
    assert_eq!((c.duplicates, c.unexpected_seq, c.malformed, c.wrong_session), (0, 0, 0, 0), "{c:?}");
    // A stated margin: at most 5 of 100 replies later than 16 ms on a loaded 2-core machine.
    assert!(c.late <= 5, "{c:?}");
    // The plant's clock: one period per command it applied, the state answering command k - 1.
    assert!(fresh_states.len() >= 90, "{}", fresh_states.len());
    for (k, s) in &fresh_states {
        assert_eq!((s.seq, s.time_ns), (k - 1, k * PERIOD_NS), "tick {k}");
    }
    // The arm swings under gravity (a double pendulum released at rest) within its joint limits
    // (+-1.6, +-2.4 rad).
    let swing = fresh_states.iter().map(|(_, s)| (s.position[1] - 0.3).abs()).fold(0.0, f64::max);
    assert!(swing > 0.05, "the elbow moved at most {swing} rad");
    for (k, s) in &fresh_states {
        assert!(s.position[0].abs() <= 1.6 + 1e-6 && s.position[1].abs() <= 2.4 + 1e-6, "tick {k}: {:?}", s.position);
    }
    // With --once the plant ends after the bye, exit 0, its counters on stderr.
    let status = {
        let until = Instant::now() + Duration::from_secs(10);
        loop {
            if let Some(s) = plant.0.try_wait().expect("wait") {
                break s;
            }
            assert!(Instant::now() < until, "the plant did not end after the bye");
            std::thread::sleep(Duration::from_millis(20));
        }
    };
    let mut err = String::new();
    use std::io::Read as _;
    plant.0.stderr.take().expect("stderr").read_to_string(&mut err).expect("read");
    assert!(status.success(), "{status}: {err}");
}

/// The scenario of the runs with the slave's robot in MuJoCo: the PHANToM without the payload
/// (robots/phantom-1.5a.xml has none).
fn phantom_scenario() -> std::path::PathBuf {
    root().join("configs/comparison-nopayload.toml")
}

/// The PHANToM of the built-in model in MuJoCo (`robots/phantom-1.5a.xml`) serving the bridge
/// on `port` at 500 Hz from the slave's initial posture, `extra` flags appended; returns once it
/// answers (a handshake of a session of the test's own, ended with a bye).
fn start_phantom(port: u16, extra: &[&str]) -> Plant {
    let child = Command::new("python3")
        .arg(plant_script())
        .arg(root().join("robots/phantom-1.5a.xml"))
        .args(["--listen", &format!("127.0.0.1:{port}"), "--rate-hz", "500", "--q0", "0.1,0.1,-0.1", "--quiet"])
        .args(extra)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("python3 runs");
    let mut plant = Plant(child);
    let sock = UdpSocket::bind("127.0.0.1:0").expect("bind");
    sock.connect(("127.0.0.1", port)).expect("connect");
    sock.set_read_timeout(Some(Duration::from_millis(50))).expect("timeout");
    let mut probe = PlantLink::<3>::new(LinkConfig::for_period(names(&["j1", "j2", "j3"]), 2_000_000), 0x7e57)
        .expect("a valid configuration");
    let started = Instant::now();
    let phase = handshake(&mut probe, &sock, started);
    assert_eq!(phase, Phase::Running, "the PHANToM plant does not welcome: {:?}; {}", probe.refusal(), plant.ended());
    let mut buf = [0u8; wire::MAX_LEN];
    let n = probe.bye(started.elapsed().as_nanos() as u64, &mut buf).expect("a bye encodes");
    sock.send(&buf[..n]).expect("send the bye");
    plant
}

fn free_port() -> u16 {
    UdpSocket::bind("127.0.0.1:0").expect("bind").local_addr().expect("addr").port()
}

/// The largest difference between the slave's joint angles of a networked run and those of the
/// in-process simulation of the same scenario, over rows of the same tick (rad).
fn max_slave_difference(run: &std::path::Path, sim: &std::path::Path) -> f64 {
    let (a, b) = (Samples::read(run), Samples::read(sim));
    let mut worst = 0.0f64;
    for j in 1..=3 {
        let (x, y) = (a.column(&format!("qs{j}")), b.column(&format!("qs{j}")));
        for (p, q) in x.iter().zip(&y) {
            worst = worst.max((p - q).abs());
        }
    }
    worst
}

/// Through the proxy with the paper's delays, the slave's robot in MuJoCo: everything a
/// networked run promises (`assert_networked_run`: ticks, packets, torque bounds, both sides'
/// RMS tracking errors within 25 % of the simulation's with the built-in plant), every command
/// answered in time but 3 %, the slave's RMS tracking error within 5 % of the simulation's
/// (measured: 0.1 %), and its joint angles within `BOUND` of the built-in plant's at every tick
/// (measured: 0.043 rad, the forearm's; MuJoCo's soft parallelogram constraint, its fitted
/// friction and stops against docs/MODEL.md's, on a joint that gravity destabilizes near
/// `q3 = 0`, and the network's timing; robots/README.md).
#[test]
fn a_slave_in_mujoco_tracks_through_the_proxy_near_the_built_in_plant() {
    const BOUND: f64 = 0.1;
    let _rt = serial();
    let port = free_port();
    let _plant = start_phantom(port, &[]);
    let scenario = phantom_scenario();
    let dir = tempfile::tempdir().expect("temp dir");
    let out = dir.path();
    let plant_flag = format!("external:127.0.0.1:{port}");
    let duration = 6.0;
    let opts = TrioOptions { slave_flags: &["--plant", &plant_flag], ..Default::default() };
    Trio::start(&scenario, out, duration, Ports::free(), opts).finish(30);
    let figures = assert_networked_run(&scenario, out, duration, 500.0);
    let slave = NodeSummary::of_run(&out.join("slave"));
    let p = slave.plant().expect("the slave ran an external plant");
    let c = p.counters;
    assert_eq!(c.commands_sent, slave.ticks(), "one command per tick: {p:?}");
    // A Python plant on two busy cores misses its 1.6 ms deadline now and then (measured: 0.2 to
    // 1.1 % of commands).
    assert!(c.replies as f64 >= 0.97 * c.commands_sent as f64, "replies in time: {p:?}");
    assert_eq!((c.losses, p.final_phase.as_str()), (0, "running"), "{p:?}");
    assert!(c.commands_sent - 1 <= c.replies + c.missing && c.replies + c.missing <= c.commands_sent, "{p:?}");
    assert_eq!(slave.final_link_state(), "tracking");
    let sim = crate::util::SimSummary::of_run(&out.join("sim"));
    let (got, want) =
        (crate::util::summary::norm(&slave.rms_error()), crate::util::summary::norm(&sim.rms_error("slave")));
    assert!((got - want).abs() <= 0.05 * want, "slave RMS tracking error {got} in MuJoCo, {want} built in");
    let worst = max_slave_difference(&out.join("slave"), &out.join("sim"));
    assert!(worst <= BOUND, "slave in MuJoCo vs the built-in plant: max |dq| = {worst} rad > {BOUND}\n{figures}");
    eprintln!("slave in MuJoCo: max |q - q_builtin| = {worst:.5} rad; round trip {:?}; {figures}", p.round_trip_us);
}

/// A plant that answers late on every 10th command, then is killed mid-run: the late replies are
/// counted and not used while the run goes on tracking; after the kill the slave holds
/// `hold_limit` (50) ticks, goes safe within 60 ticks of the kill and runs to the end, keeping
/// every row.
#[test]
fn a_plant_late_on_a_tenth_of_ticks_then_killed_the_slave_counts_then_goes_safe_keeping_every_row() {
    let _rt = serial();
    let port = free_port();
    let mut plant = start_phantom(port, &["--late-every", "10"]);
    let scenario = phantom_scenario();
    let dir = tempfile::tempdir().expect("temp dir");
    let out = dir.path();
    let plant_flag = format!("external:127.0.0.1:{port}");
    let duration = 4.0;
    let start_ms = start_in(600);
    let (mut master, mut slave) = start_direct_with(&scenario, out, duration, start_ms, &["--plant", &plant_flag]);
    // Kill the plant 2.5 s into the run.
    std::thread::sleep(Duration::from_millis(600 + 2500));
    let _ = plant.0.kill();
    let killed_at_s = session_time_s(start_ms);
    let _ = plant.0.wait();
    assert_eq!(master.wait(Duration::from_secs(20)), Some(0), "{}", master.log_text());
    assert_eq!(slave.wait(Duration::from_secs(20)), Some(0), "{}", slave.log_text());
    let s = NodeSummary::of_run(&out.join("slave"));
    let p = s.plant().expect("an external plant");
    let c = p.counters;
    // Before the kill: one late reply in ten commands, each also a tick held.
    let before = killed_at_s * 500.0;
    assert!(
        (c.late as f64 - before / 10.0).abs() <= 0.1 * before / 10.0 + 3.0,
        "late {} of ~{before} commands: {p:?}",
        c.late
    );
    assert!(c.missing >= c.late, "{p:?}");
    assert_eq!((c.losses, c.recoveries, p.final_phase.as_str()), (1, 0, "lost"), "{p:?}");
    // Safe within 60 ticks of the kill (50 held, then lost; 10 ticks of margin for the test's
    // own clock reading), never before it.
    let safe = s.transitions().into_iter().find(|t| t.to == "safe").expect("the slave went safe");
    let after = (safe.t_s - killed_at_s) / 0.002;
    assert!((40.0..=60.0).contains(&after), "safe {after} ticks after the kill (at {} s)", safe.t_s);
    assert_eq!(s.final_link_state(), "safe");
    // Every row kept, to the end of the run.
    let rows = Samples::read(&out.join("slave"));
    assert_eq!(rows.len() as u64, s.ticks(), "a row per tick");
    assert!((s.ticks() + s.overruns()) as f64 >= duration * 500.0 - 2.0, "ran to the end: {} ticks", s.ticks());
    assert!(slave.log_text().contains("external plant lost"), "{}", slave.log_text());
}

/// A plant whose model has two joints, for a scenario of three: the slave refuses it at the
/// handshake, names both counts and the plant's words, and does not start.
#[test]
fn a_plant_with_the_wrong_joint_count_is_refused_at_the_handshake() {
    let _cores = guard::shared();
    let port = free_port();
    let child = Command::new("python3")
        .arg(plant_script())
        .arg(root().join("robots/planar-2link.urdf"))
        .args(["--listen", &format!("127.0.0.1:{port}"), "--rate-hz", "500", "--fix-inertia", "--quiet"])
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("python3 runs");
    let _plant = Plant(child);
    let dir = tempfile::tempdir().expect("temp dir");
    let out = Command::new(crate::util::proc::SLAVE)
        .arg(phantom_scenario())
        .args(["--bind", "127.0.0.1:0", "--peer", "127.0.0.1:9", "--duration", "1", "--rt", "off"])
        .arg("--out")
        .arg(dir.path())
        .args(["--plant", &format!("external:127.0.0.1:{port}")])
        .output()
        .expect("the slave runs");
    let text = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "exit code of a refused plant:\n{text}");
    assert!(text.contains("refused") && text.contains("joint count"), "{text}");
    assert!(text.contains("the node does not start"), "{text}");
    assert!(!dir.path().join("summary.json").exists(), "nothing ran");
}
