//! The real `master`, `slave` and `delay-proxy` on loopback: free ports, the shared t = 0, and a
//! process guard that never leaves a child behind and never signals anything but its own child.

use std::net::{SocketAddr, UdpSocket};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use super::{path_str, root};

pub const MASTER: &str = env!("CARGO_BIN_EXE_master");
pub const SLAVE: &str = env!("CARGO_BIN_EXE_slave");
pub const PROXY: &str = env!("CARGO_BIN_EXE_delay-proxy");

/// `n` distinct free UDP ports on 127.0.0.1 (bound, then released).
fn free_addrs(n: usize) -> Vec<SocketAddr> {
    let socks: Vec<UdpSocket> = (0..n).map(|_| UdpSocket::bind("127.0.0.1:0").expect("bind port 0")).collect();
    socks.iter().map(|s| s.local_addr().expect("local addr")).collect()
}

fn unix_ms_now() -> f64 {
    SystemTime::now().duration_since(UNIX_EPOCH).expect("clock after 1970").as_secs_f64() * 1e3
}

/// Milliseconds since the Unix epoch, `ahead_ms` from now: a shared t = 0 for the processes.
pub fn start_in(ahead_ms: u64) -> u64 {
    unix_ms_now() as u64 + ahead_ms
}

/// Seconds since the shared t = 0 `start_ms` (negative before it).
pub fn session_time_s(start_ms: u64) -> f64 {
    (unix_ms_now() - start_ms as f64) * 1e-3
}

/// A process id that is a real one: `kill(2)` with 0 or a negative pid signals a whole process
/// group (the test runner's included), so no such value can be made.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct Pid(libc::pid_t);

impl Pid {
    fn of(child: &Child) -> Pid {
        let pid = libc::pid_t::try_from(child.id()).expect("pid fits pid_t");
        assert!(pid > 0, "child pid {pid} is not a process id");
        Pid(pid)
    }
}

/// A child process killed on drop (so a failing test leaves nothing running).
#[derive(Debug)]
pub struct Proc {
    pub name: &'static str,
    /// The child's pid, kept after it is reaped (for messages; never signalled then).
    pid: Pid,
    /// `None` once reaped: from then on the pid may belong to another process.
    child: Option<Child>,
    log: PathBuf,
}

impl Proc {
    /// Start `exe` with `args` from the package root, stdout and stderr into `log`.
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
        Proc { name, pid: Pid::of(&child), child: Some(child), log: log.to_path_buf() }
    }

    /// Send `sig` to the child. Panics once the child has been reaped: its pid may have been
    /// reused by then, and signalling a reaped child is a mistake of the test. (An exited child
    /// that is not yet reaped is a zombie and keeps its pid, so the signal reaches no one else.)
    #[track_caller]
    pub fn signal(&self, sig: libc::c_int) {
        assert!(
            self.child.is_some(),
            "{} (pid {}) was already reaped: not sending signal {sig}",
            self.name,
            self.pid.0
        );
        // SAFETY: kill(2) has no memory-safety preconditions; `Pid` is > 0 and names our own
        // child, which is not yet reaped (checked above), so it is not some other process.
        let rc = unsafe { libc::kill(self.pid.0, sig) };
        assert_eq!(rc, 0, "kill({}, {sig}) for {}: {}", self.pid.0, self.name, std::io::Error::last_os_error());
    }

    /// Wait up to `timeout`; returns the exit code (None: killed by a signal). Panics on timeout.
    pub fn wait(&mut self, timeout: Duration) -> Option<i32> {
        let deadline = Instant::now() + timeout;
        let child = self.child.as_mut().unwrap_or_else(|| panic!("{} was already reaped", self.name));
        loop {
            if let Some(status) = child.try_wait().expect("try_wait") {
                self.child = None;
                return status.code();
            }
            if Instant::now() > deadline {
                let _ = child.kill();
                let _ = child.wait();
                self.child = None;
                panic!("{} (pid {}) did not exit within {timeout:?}; log:\n{}", self.name, self.pid.0, self.log_text());
            }
            std::thread::sleep(Duration::from_millis(20));
        }
    }

    /// Wait up to `secs` for exit code 0 (panics with the log otherwise).
    #[track_caller]
    pub fn expect_exit_0(&mut self, secs: u64) {
        let code = self.wait(Duration::from_secs(secs));
        assert_eq!(code, Some(0), "{} exited with {code:?}; log:\n{}", self.name, self.log_text());
    }

    pub fn log_text(&self) -> String {
        std::fs::read_to_string(&self.log).unwrap_or_default()
    }
}

impl Drop for Proc {
    fn drop(&mut self) {
        // `Child::kill` and `wait` act on the child only while std has not reaped it.
        if let Some(c) = self.child.as_mut() {
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

/// Arguments for a node; `cpu` is clamped to this machine's cores.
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
        path_str(scenario),
        "--bind".into(),
        bind.to_string(),
        "--peer".into(),
        peer.to_string(),
        "--out".into(),
        path_str(out),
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

/// Start the proxy for `ports` into `out` (extra flags appended), its log `log` beside `out`.
pub fn spawn_proxy(
    scenario: &Path,
    ports: &Ports,
    out: &Path,
    start_ms: Option<u64>,
    extra: &[&str],
    log: &str,
) -> Proc {
    let mut a = vec![
        path_str(scenario),
        "--listen-master".into(),
        ports.proxy_m.to_string(),
        "--listen-slave".into(),
        ports.proxy_s.to_string(),
        "--master".into(),
        ports.master.to_string(),
        "--slave".into(),
        ports.slave.to_string(),
        "--out".into(),
        path_str(out),
    ];
    if let Some(s) = start_ms {
        a.extend(["--start-at-unix-ms".into(), s.to_string()]);
    }
    a.extend(extra.iter().map(|s| s.to_string()));
    Proc::spawn("delay-proxy", PROXY, &a, &out.with_file_name(log))
}

/// A proxy, a slave and a master started together with a shared t = 0.
#[derive(Debug)]
pub struct Trio {
    /// The shared t = 0 (Unix ms).
    pub start_ms: u64,
    pub proxy: Proc,
    pub slave: Proc,
    pub master: Proc,
}

/// How to start a [`Trio`].
#[derive(Debug, Default)]
pub struct TrioOptions<'a> {
    pub proxy_flags: &'a [&'a str],
    pub node_flags: &'a [&'a str],
    /// The slave's alone, after `node_flags`.
    pub slave_flags: &'a [&'a str],
    /// Where the master sends instead of the proxy (a relay of the test).
    pub master_peer: Option<SocketAddr>,
}

impl Trio {
    /// Start all three in `out` (`proxy/`, `slave/`, `master/`), t = 0 in 600 ms.
    pub fn start(scenario: &Path, out: &Path, duration: f64, ports: Ports, opts: TrioOptions) -> Trio {
        let start_ms = start_in(600);
        let proxy = spawn_proxy(scenario, &ports, &out.join("proxy"), Some(start_ms), opts.proxy_flags, "proxy.log");
        let node = |name, exe, bind, peer, dir: &str, cpu, own: &[&str]| {
            let flags: Vec<&str> = opts.node_flags.iter().chain(own).copied().collect();
            let args = node_args(scenario, bind, peer, &out.join(dir), duration, start_ms, cpu, &flags);
            Proc::spawn(name, exe, &args, &out.join(format!("{dir}.log")))
        };
        let slave = node("slave", SLAVE, ports.slave, ports.proxy_s, "slave", 1, opts.slave_flags);
        let master = node("master", MASTER, ports.master, opts.master_peer.unwrap_or(ports.proxy_m), "master", 0, &[]);
        Trio { start_ms, proxy, slave, master }
    }

    /// Wait for both nodes to exit 0 (within `secs`), let the proxy release what it holds, stop
    /// it (exit 0). A proxy replaced mid-test (assigned to `self.proxy`) is the one stopped here.
    pub fn finish(&mut self, secs: u64) {
        self.master.expect_exit_0(secs);
        self.slave.expect_exit_0(secs);
        std::thread::sleep(Duration::from_millis(700));
        self.proxy.signal(libc::SIGTERM);
        self.proxy.expect_exit_0(10);
    }
}

/// A master and a slave connected directly (no proxy), t = 0 at `start_ms`: `(master, slave)`.
pub fn start_direct(scenario: &Path, out: &Path, duration: f64, start_ms: u64) -> (Proc, Proc) {
    start_direct_with(scenario, out, duration, start_ms, &[])
}

/// [`start_direct`] with `slave_flags` appended to the slave's.
pub fn start_direct_with(
    scenario: &Path,
    out: &Path,
    duration: f64,
    start_ms: u64,
    slave_flags: &[&str],
) -> (Proc, Proc) {
    let [m, s] = free_addrs(2)[..] else { unreachable!("two addresses") };
    let node = |name, exe, bind, peer, cpu, flags: &[&str]| {
        let args = node_args(scenario, bind, peer, &out.join(name), duration, start_ms, cpu, flags);
        Proc::spawn(name, exe, &args, &out.join(format!("{name}.log")))
    };
    let slave = node("slave", SLAVE, s, m, 1, slave_flags);
    let master = node("master", MASTER, m, s, 0, &[]);
    (master, slave)
}
