//! Starting the three processes with addresses chosen by the test (where [`super::Trio`], which
//! gives each node one address for everything, does not fit): behind a relay, or each on its own
//! host (a network namespace, [`super::netns`]).

use std::net::SocketAddr;
use std::path::Path;

use super::path_str;
use super::proc::{node_args, Proc, MASTER, PROXY, SLAVE};

/// Where a process runs: this host, or inside a network namespace (`ip netns exec`, which
/// execs the executable in place, so the [`Proc`] is the executable itself).
#[derive(Debug, Clone, Copy)]
pub enum Host<'a> {
    Local,
    Netns(&'a str),
}

impl Host<'_> {
    fn spawn(self, name: &'static str, exe: &str, args: Vec<String>, log: &Path) -> Proc {
        match self {
            Host::Local => Proc::spawn(name, exe, &args, log),
            Host::Netns(ns) => {
                let mut a: Vec<String> = vec!["netns".into(), "exec".into(), ns.into(), exe.into()];
                a.extend(args);
                Proc::spawn(name, "ip", &a, log)
            }
        }
    }
}

/// One node's addresses and flags.
#[derive(Debug, Clone)]
pub struct NodeSpec<'a> {
    pub bind: SocketAddr,
    pub peer: SocketAddr,
    /// `--accept-from`, if any.
    pub accept_from: Option<SocketAddr>,
    /// The CPU to pin to (clamped to this machine's cores).
    pub cpu: usize,
    pub extra: &'a [&'a str],
}

/// The proxy's addresses and flags.
#[derive(Debug, Clone)]
pub struct ProxySpec<'a> {
    pub listen_master: SocketAddr,
    pub listen_slave: SocketAddr,
    pub master: SocketAddr,
    pub slave: SocketAddr,
    pub extra: &'a [&'a str],
}

/// A run of `scenario` for `duration` s into `out` (`master/`, `slave/`, `proxy/` and their logs)
/// with t = 0 at `start_ms`.
#[derive(Debug, Clone, Copy)]
pub struct Run<'a> {
    pub scenario: &'a Path,
    pub out: &'a Path,
    pub duration: f64,
    pub start_ms: u64,
}

impl Run<'_> {
    /// Start the proxy on `host`.
    pub fn proxy(&self, host: Host, p: &ProxySpec) -> Proc {
        let mut a = vec![
            path_str(self.scenario),
            "--listen-master".into(),
            p.listen_master.to_string(),
            "--listen-slave".into(),
            p.listen_slave.to_string(),
            "--master".into(),
            p.master.to_string(),
            "--slave".into(),
            p.slave.to_string(),
            "--out".into(),
            path_str(&self.out.join("proxy")),
            "--start-at-unix-ms".into(),
            self.start_ms.to_string(),
        ];
        a.extend(p.extra.iter().map(|s| s.to_string()));
        host.spawn("delay-proxy", PROXY, a, &self.out.join("proxy.log"))
    }

    /// Start the slave on `host`.
    pub fn slave(&self, host: Host, n: &NodeSpec) -> Proc {
        host.spawn("slave", SLAVE, self.node_args("slave", n), &self.out.join("slave.log"))
    }

    /// Start the master on `host`.
    pub fn master(&self, host: Host, n: &NodeSpec) -> Proc {
        host.spawn("master", MASTER, self.node_args("master", n), &self.out.join("master.log"))
    }

    /// Start a master on `host` writing into `out/dir` (log `out/dir.log`): one of several
    /// master sessions of a run.
    pub fn master_into(&self, host: Host, dir: &str, n: &NodeSpec) -> Proc {
        host.spawn("master", MASTER, self.node_args(dir, n), &self.out.join(format!("{dir}.log")))
    }

    fn node_args(&self, dir: &str, n: &NodeSpec) -> Vec<String> {
        let mut a =
            node_args(self.scenario, n.bind, n.peer, &self.out.join(dir), self.duration, self.start_ms, n.cpu, &[]);
        if let Some(from) = n.accept_from {
            a.extend(["--accept-from".into(), from.to_string()]);
        }
        a.extend(n.extra.iter().map(|s| s.to_string()));
        a
    }
}

/// A fresh link key in `dir` (32 bytes from /dev/urandom, mode 600, as the scripts make it);
/// its path.
pub fn fresh_key(dir: &Path) -> std::path::PathBuf {
    use std::io::Read;
    use std::os::unix::fs::PermissionsExt;
    let path = dir.join("link.key");
    let mut key = [0u8; 32];
    std::fs::File::open("/dev/urandom").and_then(|mut f| f.read_exact(&mut key)).expect("read /dev/urandom");
    std::fs::write(&path, key).expect("write key");
    std::fs::set_permissions(&path, std::fs::Permissions::from_mode(0o600)).expect("chmod 600");
    path
}
