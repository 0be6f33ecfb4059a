//! The node's UDP socket as the tick sees it: the I/O shell around a [`crate::tick::NodeCore`].
//! It owns the non-blocking socket and the fixed receive buffer, hands every datagram read (at
//! most [`MAX_DATAGRAMS_PER_POLL`] per tick) to the core and sends what the core's tick encoded.
//! All protocol decisions are the core's. Nothing here blocks or allocates.

use std::io::ErrorKind;
use std::net::{SocketAddr, UdpSocket};

use teleop_wire::MAX_DATAGRAM;

/// Most datagrams handled per tick: a flood cannot stall the tick.
pub const MAX_DATAGRAMS_PER_POLL: usize = 64;

/// The socket and its receive buffer.
#[derive(Debug)]
pub struct Link {
    socket: UdpSocket,
    rx: [u8; MAX_DATAGRAM],
}

impl Link {
    /// Wrap a bound socket (set non-blocking here).
    pub fn new(socket: UdpSocket) -> std::io::Result<Self> {
        socket.set_nonblocking(true)?;
        Ok(Link { socket, rx: [0; MAX_DATAGRAM] })
    }

    /// Read what is waiting (at most [`MAX_DATAGRAMS_PER_POLL`]), handing each datagram and its
    /// sender to `handle`.
    pub fn drain(&mut self, mut handle: impl FnMut(SocketAddr, &[u8])) {
        for _ in 0..MAX_DATAGRAMS_PER_POLL {
            match self.socket.recv_from(&mut self.rx) {
                Ok((len, from)) => handle(from, &self.rx[..len]),
                Err(e) if e.kind() == ErrorKind::WouldBlock => break,
                // ICMP errors from earlier sends (ECONNREFUSED) and the like: nothing to read.
                Err(_) => continue,
            }
        }
    }

    /// Send `bytes` to `to`; false when the socket refused (peer unreachable, buffer full).
    pub fn send(&self, bytes: &[u8], to: SocketAddr) -> bool {
        self.socket.send_to(bytes, to).is_ok()
    }
}
