//! Two hosts in the harness. `scripts/run-netns.sh`'s setup as a test: two
//! network namespaces joined by a veth pair, the master on one (10.77.0.1), the slave and the
//! delay proxy on the other (10.77.0.2), the link authenticated with a fresh key that the proxy
//! verifies too; held to the loopback harness's figures (`tests/network.rs`). Needs root (CI runs
//! as root); where namespaces cannot be made the test says why and passes without running.

use std::net::SocketAddr;

use crate::util::figures::assert_networked_run;
use crate::util::launch::{fresh_key, Host, NodeSpec, ProxySpec, Run};
use crate::util::netns::{TwoHosts, MASTER_HOST, SLAVE_HOST};
use crate::util::proc::start_in;
use crate::util::proxy_counts::ProxyCounts;
use crate::util::{config, path_str, serial};

/// The `comparison` scenario for 6 s across the two hosts, through the proxy with the paper's
/// delays: the same figures as on loopback.
#[test]
fn comparison_across_two_hosts_matches_the_loopback_figures() {
    let _serial = serial();
    let hosts = match TwoHosts::make() {
        Ok(h) => h,
        Err(why) => {
            eprintln!("SKIPPED two_hosts: network namespaces cannot be made here: {why}");
            return;
        }
    };
    let dir = tempfile::tempdir().expect("temp dir");
    let out = dir.path();
    let scenario = config("comparison");
    let key = path_str(&fresh_key(out));
    let key_flags = ["--key-file", key.as_str()];
    let duration = 6.0;
    // The addresses of scripts/run-netns.sh (the namespaces are fresh: every port is free).
    let at = |ip, port| SocketAddr::new(ip, port);
    let local = |port| SocketAddr::new([127, 0, 0, 1].into(), port);
    let master = at(MASTER_HOST, 47100);
    let proxy_m = at(SLAVE_HOST, 47102);
    let (slave, proxy_s) = (local(47101), local(47103));
    let run = Run { scenario: &scenario, out, duration, start_ms: start_in(800) };
    let mut proxy = run.proxy(
        Host::Netns(&hosts.slave_ns),
        &ProxySpec { listen_master: proxy_m, listen_slave: proxy_s, master, slave, extra: &key_flags },
    );
    let mut slave_p = run.slave(
        Host::Netns(&hosts.slave_ns),
        &NodeSpec { bind: slave, peer: proxy_s, accept_from: Some(proxy_s), cpu: 1, extra: &key_flags },
    );
    let mut master_p = run.master(
        Host::Netns(&hosts.master_ns),
        &NodeSpec { bind: master, peer: proxy_m, accept_from: Some(proxy_m), cpu: 0, extra: &key_flags },
    );
    master_p.expect_exit_0(30);
    slave_p.expect_exit_0(30);
    std::thread::sleep(std::time::Duration::from_millis(700));
    proxy.signal(libc::SIGTERM);
    proxy.expect_exit_0(10);

    let figures = assert_networked_run(&scenario, out, duration, 500.0);
    eprintln!("TWO HOSTS {figures}");
    assert!(ProxyCounts::of_run(&out.join("proxy")).verifies_tags(), "the proxy verified tags");
}
