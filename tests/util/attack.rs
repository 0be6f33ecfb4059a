//! What the link attack tests (`tests/link_attacks.rs`) need besides the other helpers: a
//! datagram reader and writer field by field (to forge what a node sent), a relay that forwards
//! a node's datagrams and keeps copies, and the summary keys the other readers do not have.

use std::net::{SocketAddr, UdpSocket};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use super::proc::{node_args, MASTER, SLAVE};
use super::{config, Proc};

/// A 32-byte link key as 64 hex digits in `dir/link.key`, mode 600; its path.
pub fn key_file(dir: &Path, key: [u8; 32]) -> PathBuf {
    use std::os::unix::fs::PermissionsExt;
    let path = dir.join("link.key");
    let hex: String = key.iter().map(|b| format!("{b:02x}")).collect();
    std::fs::write(&path, hex + "\n").expect("write key");
    std::fs::set_permissions(&path, std::fs::Permissions::from_mode(0o600)).expect("chmod 600");
    path
}

/// `free-motion.toml` with both delays zero, into `dir` (a direct link adds no delay; the
/// comparison with `teleop sim` is then like for like). Not `comparison`: with no delay its
/// 0.6 Nm joint-3 input drives both arms into the joint stops, a different regime.
pub fn zero_delay_free_motion(dir: &Path) -> PathBuf {
    let text = std::fs::read_to_string(config("free-motion")).expect("read free-motion.toml");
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
    assert_eq!(out.matches("delay_s = 0.0").count(), 2, "delay lines not found in free-motion.toml");
    let path = dir.join("free-motion-zero-delay.toml");
    std::fs::write(&path, out).expect("write scenario");
    path
}

/// A free loopback address (bound, then released).
pub fn free_addr() -> SocketAddr {
    UdpSocket::bind("127.0.0.1:0").expect("bind").local_addr().expect("addr")
}

/// One node of the build under attack: `role` (`master`/`slave`) of `scenario` bound to `bind`,
/// sending to `peer`, into `out/role/` (log `out/role.log`), t = 0 at `start_ms`.
#[allow(clippy::too_many_arguments)]
pub fn spawn_node(
    role: &'static str,
    scenario: &Path,
    bind: SocketAddr,
    peer: SocketAddr,
    out: &Path,
    duration: f64,
    start_ms: u64,
    extra: &[&str],
) -> Proc {
    let cpu = if role == "slave" { 1 } else { 0 };
    let args = node_args(scenario, bind, peer, &out.join(role), duration, start_ms, cpu, extra);
    let exe = if role == "master" { MASTER } else { SLAVE };
    Proc::spawn(role, exe, &args, &out.join(format!("{role}.log")))
}

/// A datagram read field by field (the layout of PROTOCOL.md), to be changed and written back
/// in the same protocol version: 3, or 2 (the layout before the challenge and `E_sent`, to run
/// an attack against an older build).
#[derive(Debug, Clone, PartialEq)]
pub struct Datagram {
    pub version: u16,
    pub kind: u8,
    pub session: u64,
    pub sequence: u64,
    pub timestamp_ns: u64,
    pub echo: u64,
    pub flags: u32,
    /// Version 3: the sender's challenge and the peer's it echoes (0 in version 2).
    pub challenge: u32,
    pub echo_challenge: u32,
    pub q: Vec<f64>,
    pub qd: Vec<f64>,
    /// Version 3 wave kinds (3, 4): `E_sent` per joint (empty otherwise).
    pub energy: Vec<f64>,
    /// Tagged (flag bit 0): the datagram ends with a 16-byte tag.
    pub tagged: bool,
}

fn u64_at(b: &[u8], at: usize) -> u64 {
    u64::from_le_bytes(b[at..at + 8].try_into().expect("8 bytes"))
}

fn u32_at(b: &[u8], at: usize) -> u32 {
    u32::from_le_bytes(b[at..at + 4].try_into().expect("4 bytes"))
}

fn f64_at(b: &[u8], at: usize) -> f64 {
    f64::from_le_bytes(b[at..at + 8].try_into().expect("8 bytes"))
}

impl Datagram {
    /// The header's length in `version` (44 in 2, 52 in 3).
    fn header_len(version: u16) -> usize {
        if version == 2 {
            44
        } else {
            52
        }
    }

    /// How many arrays of joint values follow the header.
    fn arrays(version: u16, kind: u8) -> usize {
        if version >= 3 && (kind == 3 || kind == 4) {
            3
        } else {
            2
        }
    }

    /// Parse a well-formed datagram of protocol version 2 or 3 (panics otherwise: the tests only
    /// read what a node sent).
    pub fn parse(b: &[u8]) -> Datagram {
        assert_eq!(&b[..4], b"TLOP", "not a datagram: {b:02x?}");
        let version = u16::from_le_bytes([b[4], b[5]]);
        assert!(version == 2 || version == 3, "protocol version 2 or 3, not {version}");
        let flags = u32_at(b, 40);
        let (kind, n) = (b[6], b[7] as usize);
        let at = Self::header_len(version);
        let arrays = Self::arrays(version, kind);
        let tagged = flags & 1 != 0;
        assert_eq!(b.len(), at + 8 * arrays * n + if tagged { 16 } else { 0 }, "length of {b:02x?}");
        let array = |k: usize| (0..n).map(|i| f64_at(b, at + 8 * (k * n + i))).collect::<Vec<f64>>();
        Datagram {
            version,
            kind,
            session: u64_at(b, 8),
            sequence: u64_at(b, 16),
            timestamp_ns: u64_at(b, 24),
            echo: u64_at(b, 32),
            flags,
            challenge: if version >= 3 { u32_at(b, 44) } else { 0 },
            echo_challenge: if version >= 3 { u32_at(b, 48) } else { 0 },
            q: array(0),
            qd: array(1),
            energy: if arrays == 3 { array(2) } else { Vec::new() },
            tagged,
        }
    }

    /// The datagram its sender would send next (the next sequence number, one 2 ms tick later),
    /// the rest unchanged: what a forger puts in front of the genuine one.
    pub fn successor(&self) -> Datagram {
        Datagram { sequence: self.sequence + 1, timestamp_ns: self.timestamp_ns + 2_000_000, ..self.clone() }
    }

    /// The bytes; tagged under `key` when `tagged` (a key is then required).
    pub fn to_bytes(&self, key: Option<[u8; 32]>) -> Vec<u8> {
        let mut b = Vec::with_capacity(256);
        b.extend_from_slice(b"TLOP");
        b.extend_from_slice(&self.version.to_le_bytes());
        b.push(self.kind);
        b.push(self.q.len() as u8);
        for v in [self.session, self.sequence, self.timestamp_ns, self.echo] {
            b.extend_from_slice(&v.to_le_bytes());
        }
        b.extend_from_slice(&self.flags.to_le_bytes());
        if self.version >= 3 {
            b.extend_from_slice(&self.challenge.to_le_bytes());
            b.extend_from_slice(&self.echo_challenge.to_le_bytes());
        }
        let energy = if Self::arrays(self.version, self.kind) == 3 { &self.energy[..] } else { &[] };
        for x in self.q.iter().chain(&self.qd).chain(energy) {
            b.extend_from_slice(&x.to_le_bytes());
        }
        if self.tagged {
            let key = teleop_wire::Key::new(key.expect("a key to tag with"));
            let tag = key.tag(&b);
            b.extend_from_slice(&tag);
        }
        b
    }
}

/// What the relay's hook sees: each datagram forwarded, with the session time it was forwarded
/// at (s), and a socket to send extra datagrams to the destination from.
pub type Hook = Box<dyn FnMut(&[u8], f64, &UdpSocket, SocketAddr) + Send>;

/// A relay between a node and its peer: forwards every datagram from `listen` to `to`, keeps
/// the first `keep` of them, and calls the hook after each.
#[derive(Debug)]
pub struct Relay {
    pub addr: SocketAddr,
    captured: Arc<Mutex<Vec<Vec<u8>>>>,
    stop: Arc<AtomicBool>,
    thread: Option<JoinHandle<()>>,
}

impl Relay {
    /// Start relaying to `to`; session time is measured from `start_ms` (Unix ms).
    pub fn start(to: SocketAddr, keep: usize, start_ms: u64, mut hook: Option<Hook>) -> Relay {
        let socket = UdpSocket::bind("127.0.0.1:0").expect("relay socket");
        socket.set_read_timeout(Some(Duration::from_millis(20))).expect("timeout");
        let addr = socket.local_addr().expect("addr");
        let captured: Arc<Mutex<Vec<Vec<u8>>>> = Arc::default();
        let stop = Arc::new(AtomicBool::new(false));
        let thread = {
            let (captured, stop) = (captured.clone(), stop.clone());
            std::thread::spawn(move || {
                let mut buf = [0u8; 512];
                while !stop.load(Ordering::Relaxed) {
                    let Ok((n, _)) = socket.recv_from(&mut buf) else { continue };
                    let _ = socket.send_to(&buf[..n], to);
                    let t = super::proc::session_time_s(start_ms);
                    if let Some(h) = hook.as_mut() {
                        h(&buf[..n], t, &socket, to);
                    }
                    let mut c = captured.lock().expect("lock");
                    if c.len() < keep {
                        c.push(buf[..n].to_vec());
                    }
                }
            })
        };
        Relay { addr, captured, stop, thread: Some(thread) }
    }

    /// The datagrams kept so far.
    pub fn captured(&self) -> Vec<Vec<u8>> {
        self.captured.lock().expect("lock").clone()
    }
}

impl Drop for Relay {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

/// What the attack tests read of a node's `summary.json` besides `util::summary`'s accessors,
/// from the typed summary.
#[derive(Debug, Clone)]
pub struct Extra(teleop_node::NodeSummary);

impl Extra {
    pub fn of_run(dir: &Path) -> Extra {
        Extra(teleop_node::NodeSummary::read(&dir.join("summary.json")).unwrap_or_else(|e| panic!("{e}")))
    }

    /// `packets.rejected_by_reason.{reason}` (`None` for a name that is no reason).
    pub fn rejected_by(&self, reason: &str) -> Option<u64> {
        let r = teleop_node::Reject::ALL.into_iter().find(|r| r.as_str() == reason)?;
        Some(self.0.tick.packets.rejected_by_reason.get(r))
    }

    pub fn peer_sessions_seen(&self) -> u64 {
        self.0.tick.packets.peer_sessions_seen
    }

    pub fn sent(&self) -> u64 {
        self.0.tick.packets.sent
    }

    pub fn handshake(&self) -> u64 {
        self.0.tick.packets.handshake
    }

    /// `own_state_implausible`: `(tick, joint, field, value)`, or `None`.
    pub fn own_state_implausible(&self) -> Option<(u64, u64, String, Option<f64>)> {
        let o = self.0.tick.own_state_implausible?;
        Some((o.tick, o.joint as u64, o.field.as_str().to_string(), o.value))
    }

    pub fn saturated_fraction(&self) -> f64 {
        self.0.tick.saturated_fraction
    }

    /// `packets.kernel_drops` (`None` where the kernel did not say).
    pub fn kernel_drops(&self) -> Option<u64> {
        self.0.tick.packets.kernel_drops
    }

    /// `wave_channel` (a wave node's accounts).
    pub fn wave_channel(&self) -> Option<&teleop_node::summary::WaveChannel> {
        self.0.tick.wave_channel.as_ref()
    }
}

/// Send well-formed datagrams of protocol `version` with a wrong tag (random bytes) to `to`:
/// `rate` a second (each millisecond the ones due by then), or back to back with `rate` 0, for
/// `duration`; how many the socket took.
pub fn flood_wrong_tags(to: SocketAddr, version: u16, rate: f64, duration: Duration) -> u64 {
    let socket = UdpSocket::bind("127.0.0.1:0").expect("flood socket");
    let make = |i: u64| {
        let d = Datagram {
            version,
            kind: 1,
            session: 0x0bad_5eed,
            sequence: i,
            timestamp_ns: i * 2_000_000,
            echo: 0,
            flags: 1,
            challenge: 0,
            echo_challenge: 0,
            q: vec![0.0; 3],
            qd: vec![0.0; 3],
            energy: Vec::new(),
            tagged: false,
        };
        let mut b = d.to_bytes(None);
        b.extend((0..16u64).map(|k| (i.wrapping_mul(0x9e37_79b9).wrapping_add(k * 77) >> 3) as u8));
        b
    };
    let datagrams: Vec<Vec<u8>> = (0..256).map(make).collect();
    let begin = Instant::now();
    let mut sent = 0u64;
    while begin.elapsed() < duration {
        let due = if rate > 0.0 { (begin.elapsed().as_secs_f64() * rate) as u64 } else { sent + 64 };
        while sent < due {
            if socket.send_to(&datagrams[(sent % 256) as usize], to).is_ok() {
                sent += 1;
            }
        }
        if rate > 0.0 {
            std::thread::sleep(Duration::from_millis(1));
        }
    }
    sent
}

/// Send `datagrams` to `to`, one every `every`, from a socket of the test, stopping at session
/// time `until_s` (from `start_ms`); how many were sent.
pub fn replay(datagrams: &[Vec<u8>], to: SocketAddr, every: Duration, start_ms: u64, until_s: f64) -> u64 {
    let socket = UdpSocket::bind("127.0.0.1:0").expect("attacker socket");
    let mut sent = 0;
    let mut next = Instant::now();
    for d in datagrams {
        if super::proc::session_time_s(start_ms) >= until_s {
            break;
        }
        socket.send_to(d, to).expect("send");
        sent += 1;
        next += every;
        std::thread::sleep(next.saturating_duration_since(Instant::now()));
    }
    sent
}

/// Sleep until session time `t_s` (from `start_ms`).
pub fn sleep_until(start_ms: u64, t_s: f64) {
    let left = t_s - super::proc::session_time_s(start_ms);
    if left > 0.0 {
        std::thread::sleep(Duration::from_secs_f64(left));
    }
}
