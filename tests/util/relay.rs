//! A two-way relay that stands for the master's host in front of the proxy, so that a test can
//! send datagrams the proxy takes for the master's (from the address it knows as `--master`),
//! and the forging of such datagrams. The only use of the wire API by the proxy tests: a forged
//! datagram is a decoded genuine one with a field changed and encoded again, so it follows the
//! protocol's layout whatever its version.

use std::net::{SocketAddr, UdpSocket};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::Duration;

use teleop_wire::{decode, encode_authenticated, peek_header, Key, MAX_DATAGRAM};

/// What the relay's hook sees after forwarding each datagram from the master: the datagram and
/// the relay's socket with the proxy's address, to send more from the master's address.
pub type MasterHook = Box<dyn FnMut(&[u8], &UdpSocket, SocketAddr) + Send>;

/// Relays the master's datagrams to the proxy and the proxy's back to the master, from one
/// socket: the address the proxy is given as `--master`. Keeps the newest datagram from the
/// master.
#[derive(Debug)]
pub struct Relay {
    socket: UdpSocket,
    proxy: SocketAddr,
    newest: Arc<Mutex<Option<Vec<u8>>>>,
    stop: Arc<AtomicBool>,
    thread: Option<JoinHandle<()>>,
}

impl Relay {
    /// A relay on a free port of 127.0.0.1 between `master` and the proxy's `proxy` socket.
    pub fn start(master: SocketAddr, proxy: SocketAddr) -> Relay {
        Relay::with_hook(master, proxy, None)
    }

    /// [`Relay::start`], calling `hook` after forwarding each datagram from the master.
    pub fn with_hook(master: SocketAddr, proxy: SocketAddr, mut hook: Option<MasterHook>) -> Relay {
        let socket = UdpSocket::bind("127.0.0.1:0").expect("relay socket");
        socket.set_read_timeout(Some(Duration::from_millis(20))).expect("timeout");
        let newest: Arc<Mutex<Option<Vec<u8>>>> = Arc::default();
        let stop = Arc::new(AtomicBool::new(false));
        let thread = {
            let (socket, newest, stop) = (socket.try_clone().expect("clone"), newest.clone(), stop.clone());
            std::thread::spawn(move || {
                let mut buf = [0u8; 2048];
                while !stop.load(Ordering::Relaxed) {
                    let Ok((n, from)) = socket.recv_from(&mut buf) else { continue };
                    if from == master {
                        let _ = socket.send_to(&buf[..n], proxy);
                        *newest.lock().expect("lock") = Some(buf[..n].to_vec());
                        if let Some(h) = hook.as_mut() {
                            h(&buf[..n], &socket, proxy);
                        }
                    } else if from == proxy {
                        let _ = socket.send_to(&buf[..n], master);
                    }
                }
            })
        };
        Relay { socket, proxy, newest, stop, thread: Some(thread) }
    }

    /// The address the master sends to and the proxy knows as the master's.
    pub fn addr(&self) -> SocketAddr {
        self.socket.local_addr().expect("relay address")
    }

    /// The newest datagram the master sent, once there is one.
    pub fn newest_from_master(&self) -> Option<Vec<u8>> {
        self.newest.lock().expect("lock").clone()
    }

    /// Send `bytes` to the proxy from the relay's socket: for the proxy, from the master.
    pub fn inject(&self, bytes: &[u8]) {
        self.socket.send_to(bytes, self.proxy).expect("send to the proxy");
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

/// The timestamp (ns) of a datagram.
pub fn timestamp_ns(datagram: &[u8]) -> u64 {
    peek_header(datagram).expect("a datagram with a header").timestamp_ns
}

/// `genuine` (a datagram of the live session) with its timestamp set to `timestamp_ns` and a tag
/// under a key the link does not use: what an attacker without the key can make.
pub fn forged_with_timestamp(genuine: &[u8], timestamp_ns: u64) -> Vec<u8> {
    let mut m = decode(genuine).expect("a valid datagram");
    m.timestamp_ns = timestamp_ns;
    let mut buf = [0u8; MAX_DATAGRAM];
    let n = encode_authenticated(&m, &Key::new([0xa5; 32]), &mut buf).expect("fits");
    buf[..n].to_vec()
}

/// The session id (bytes 8..16) of a datagram.
pub fn session_of(datagram: &[u8]) -> u64 {
    peek_header(datagram).expect("a datagram with a header").session_id
}

/// `genuine` with its session id, sequence and timestamp (bytes 8..32, at the same offsets in
/// every protocol version) replaced, the rest (a tag included) unchanged: what anyone who sees
/// the datagrams can make without the key.
pub fn rewritten(genuine: &[u8], session: u64, sequence: u64, timestamp_ns: u64) -> Vec<u8> {
    let mut d = genuine.to_vec();
    d[8..16].copy_from_slice(&session.to_le_bytes());
    d[16..24].copy_from_slice(&sequence.to_le_bytes());
    d[24..32].copy_from_slice(&timestamp_ns.to_le_bytes());
    d
}

/// `genuine` with the last bit of its tag (its last byte) flipped.
pub fn with_tag_flipped(genuine: &[u8]) -> Vec<u8> {
    let mut d = genuine.to_vec();
    *d.last_mut().expect("not empty") ^= 1;
    d
}
