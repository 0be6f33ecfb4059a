//! Helpers for the tests that spawn the real `master`, `slave` and `delay-proxy` on loopback:
//! free ports, a process guard that never leaves a child behind, summary reading.
#![allow(dead_code)]

use std::net::{SocketAddr, UdpSocket};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::{Mutex, MutexGuard};
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

/// Real-time tests share two cores: one at a time.
static SERIAL: Mutex<()> = Mutex::new(());

pub fn serial() -> MutexGuard<'static, ()> {
    SERIAL.lock().unwrap_or_else(|e| e.into_inner())
}

pub fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

pub fn config(name: &str) -> PathBuf {
    root().join("configs").join(name)
}

/// `n` distinct free UDP ports on 127.0.0.1 (bound, then released).
pub fn free_addrs(n: usize) -> Vec<SocketAddr> {
    let socks: Vec<UdpSocket> = (0..n).map(|_| UdpSocket::bind("127.0.0.1:0").expect("bind port 0")).collect();
    socks.iter().map(|s| s.local_addr().expect("local addr")).collect()
}

/// Milliseconds since the Unix epoch, `ahead_ms` from now.
pub fn start_in(ahead_ms: u64) -> u64 {
    SystemTime::now().duration_since(UNIX_EPOCH).expect("clock after 1970").as_millis() as u64 + ahead_ms
}

/// A child process killed on drop (so a failing test leaves nothing running).
pub struct Proc {
    pub name: &'static str,
    child: Option<Child>,
    pub log: PathBuf,
}

impl Proc {
    pub fn spawn(name: &'static str, exe: &str, args: &[String], log: &Path) -> Proc {
        let file = std::fs::File::create(log).expect("log file");
        let err = file.try_clone().expect("log file clone");
        let child = Command::new(exe)
            .args(args)
            .current_dir(root())
            .stdin(Stdio::null())
            .stdout(file)
            .stderr(err)
            .spawn()
            .unwrap_or_else(|e| panic!("spawn {name}: {e}"));
        Proc { name, child: Some(child), log: log.to_path_buf() }
    }

    pub fn pid(&self) -> i32 {
        self.child.as_ref().map_or(0, |c| c.id() as i32)
    }

    pub fn signal(&self, sig: i32) {
        // SAFETY: kill(2) on our own child's pid.
        unsafe {
            libc::kill(self.pid(), sig);
        }
    }

    /// Wait up to `timeout`; returns the exit code (None: killed by a signal). Panics on timeout.
    pub fn wait(&mut self, timeout: Duration) -> Option<i32> {
        let deadline = Instant::now() + timeout;
        let child = self.child.as_mut().expect("not yet waited");
        loop {
            if let Some(status) = child.try_wait().expect("try_wait") {
                self.child = None;
                return status.code();
            }
            if Instant::now() > deadline {
                let _ = child.kill();
                let _ = child.wait();
                self.child = None;
                panic!("{} did not exit within {timeout:?}; log:\n{}", self.name, self.log_text());
            }
            std::thread::sleep(Duration::from_millis(20));
        }
    }

    pub fn is_running(&mut self) -> bool {
        self.child.as_mut().is_some_and(|c| c.try_wait().ok().flatten().is_none())
    }

    pub fn log_text(&self) -> String {
        std::fs::read_to_string(&self.log).unwrap_or_default()
    }
}

impl Drop for Proc {
    fn drop(&mut self) {
        if let Some(c) = self.child.as_mut() {
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

pub fn read_json(path: &Path) -> serde_json::Value {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("read {}: {e}", path.display()));
    serde_json::from_str(&text).unwrap_or_else(|e| panic!("parse {}: {e}", path.display()))
}

pub fn f64s(v: &serde_json::Value) -> Vec<f64> {
    v.as_array().unwrap_or_else(|| panic!("not an array: {v}")).iter().map(|x| x.as_f64().expect("number")).collect()
}

pub fn norm(v: &[f64]) -> f64 {
    v.iter().map(|x| x * x).sum::<f64>().sqrt()
}

/// Arguments for a node.
#[allow(clippy::too_many_arguments)]
pub fn node_args(
    scenario: &Path,
    bind: SocketAddr,
    peer: SocketAddr,
    out: &Path,
    duration: f64,
    start_ms: u64,
    cpu: usize,
    extra: &[&str],
) -> Vec<String> {
    let mut a: Vec<String> = vec![
        scenario.display().to_string(),
        "--bind".into(),
        bind.to_string(),
        "--peer".into(),
        peer.to_string(),
        "--out".into(),
        out.display().to_string(),
        "--duration".into(),
        duration.to_string(),
        "--start-at-unix-ms".into(),
        start_ms.to_string(),
        "--cpu".into(),
        cpu.min(std::thread::available_parallelism().map_or(1, |n| n.get()) - 1).to_string(),
    ];
    a.extend(extra.iter().map(|s| s.to_string()));
    a
}

/// Read a CSV into its header and rows of numbers (NaN for non-numbers).
pub fn read_csv(path: &Path) -> (Vec<String>, Vec<Vec<f64>>) {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("read {}: {e}", path.display()));
    let mut lines = text.lines();
    let header: Vec<String> = lines.next().unwrap_or("").split(',').map(String::from).collect();
    let rows = lines.map(|l| l.split(',').map(|x| x.parse().unwrap_or(f64::NAN)).collect()).collect();
    (header, rows)
}

/// The in-process simulation of the same scenario and duration, via `teleop sim`.
pub fn simulate(scenario: &Path, duration: f64, out: &Path) -> serde_json::Value {
    let status = Command::new(env!("CARGO_BIN_EXE_teleop"))
        .args(["sim", &scenario.display().to_string(), "--duration", &duration.to_string(), "--no-plots", "--out"])
        .arg(out)
        .stdout(Stdio::null())
        .status()
        .expect("run teleop sim");
    assert!(status.success(), "teleop sim failed");
    read_json(&out.join("summary.json"))
}

pub const MASTER: &str = env!("CARGO_BIN_EXE_master");
pub const SLAVE: &str = env!("CARGO_BIN_EXE_slave");
pub const PROXY: &str = env!("CARGO_BIN_EXE_delay-proxy");

/// Addresses of one three-process run.
#[derive(Debug, Clone, Copy)]
pub struct Ports {
    pub master: SocketAddr,
    pub slave: SocketAddr,
    pub proxy_m: SocketAddr,
    pub proxy_s: SocketAddr,
}

impl Ports {
    pub fn free() -> Ports {
        let a = free_addrs(4);
        Ports { master: a[0], slave: a[1], proxy_m: a[2], proxy_s: a[3] }
    }
}

/// Start the proxy for `ports` (extra flags appended).
pub fn spawn_proxy(
    scenario: &Path,
    ports: &Ports,
    out: &Path,
    start_ms: Option<u64>,
    extra: &[&str],
    log: &str,
) -> Proc {
    let mut a = vec![
        scenario.display().to_string(),
        "--listen-master".into(),
        ports.proxy_m.to_string(),
        "--listen-slave".into(),
        ports.proxy_s.to_string(),
        "--master".into(),
        ports.master.to_string(),
        "--slave".into(),
        ports.slave.to_string(),
        "--out".into(),
        out.display().to_string(),
    ];
    if let Some(s) = start_ms {
        a.extend(["--start-at-unix-ms".into(), s.to_string()]);
    }
    a.extend(extra.iter().map(|s| s.to_string()));
    Proc::spawn("delay-proxy", PROXY, &a, &out.with_file_name(log))
}

/// A proxy, a slave and a master started together with a shared t = 0.
pub struct Trio {
    pub ports: Ports,
    pub proxy: Proc,
    pub slave: Proc,
    pub master: Proc,
}

/// How to start a [`Trio`].
#[derive(Default)]
pub struct TrioOptions<'a> {
    pub proxy_flags: &'a [&'a str],
    pub node_flags: &'a [&'a str],
    /// Where the master sends instead of the proxy (a relay of the test).
    pub master_peer: Option<SocketAddr>,
}

impl Trio {
    /// Start all three in `out` (`proxy/`, `slave/`, `master/`), t = 0 in 600 ms.
    pub fn start(scenario: &Path, out: &Path, duration: f64, ports: Ports, opts: TrioOptions) -> Trio {
        let start = start_in(600);
        let proxy = spawn_proxy(scenario, &ports, &out.join("proxy"), Some(start), opts.proxy_flags, "proxy.log");
        let node = |name, exe, bind, peer, dir: &str, cpu| {
            let args = node_args(scenario, bind, peer, &out.join(dir), duration, start, cpu, opts.node_flags);
            Proc::spawn(name, exe, &args, &out.join(format!("{dir}.log")))
        };
        let slave = node("slave", SLAVE, ports.slave, ports.proxy_s, "slave", 1);
        let master = node("master", MASTER, ports.master, opts.master_peer.unwrap_or(ports.proxy_m), "master", 0);
        Trio { ports, proxy, slave, master }
    }

    /// Wait for both nodes to exit 0, let the proxy release what it holds, stop it (exit 0).
    pub fn finish(&mut self) {
        // (A proxy that was replaced mid-test is the one stopped here.)
        for p in [&mut self.master, &mut self.slave] {
            let code = p.wait(Duration::from_secs(30));
            assert_eq!(code, Some(0), "{} exited with {code:?}; log:\n{}", p.name, p.log_text());
        }
        std::thread::sleep(Duration::from_millis(700));
        self.proxy.signal(libc::SIGTERM);
        let code = self.proxy.wait(Duration::from_secs(10));
        assert_eq!(code, Some(0), "proxy exited with {code:?}; log:\n{}", self.proxy.log_text());
    }
}

/// A master and a slave connected directly (no proxy), t = 0 in `ahead_ms`: `(master, slave)`.
pub fn start_direct(scenario: &Path, out: &Path, duration: f64, ahead_ms: u64) -> (Proc, Proc) {
    let [m, s] = free_addrs(2)[..] else { unreachable!("two addresses") };
    let start = start_in(ahead_ms);
    let node = |name, exe, bind, peer, cpu| {
        let args = node_args(scenario, bind, peer, &out.join(name), duration, start, cpu, &[]);
        Proc::spawn(name, exe, &args, &out.join(format!("{name}.log")))
    };
    let slave = node("slave", SLAVE, s, m, 1);
    let master = node("master", MASTER, m, s, 0);
    (master, slave)
}
