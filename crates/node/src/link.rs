//! The node's UDP socket: the I/O shell around the link's two halves. A receiver thread
//! ([`Receiver`]) owns the receiving half ([`Endpoint`]): it reads every datagram as it arrives,
//! runs all of the checks (the tag included) and publishes what the tick needs, a [`Heard`]
//! snapshot, into a one-value slot ([`HeardSlot`]). The tick takes the slot without waiting and
//! sends through its own handle on the socket ([`Link::send`]).
//!
//! So a flood costs the tick nothing but the CPU the receiver thread takes: however many
//! datagrams arrive, the tick reads one value; the peer's datagrams are judged in the order the
//! kernel queued them, none is left unread for lack of a per-tick budget, and a stranger's are
//! counted and dropped without the tick seeing them. What a flood can still do is fill the
//! kernel's receive buffer faster than the receiver drains it: the kernel then drops datagrams,
//! the peer's among them, before anyone reads them (`teleop_rt::udp::kernel_drops` counts them).
//!
//! All protocol decisions are the endpoint's. Nothing here allocates after start-up.

use std::io::ErrorKind;
use std::net::{SocketAddr, UdpSocket};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex, TryLockError};
use std::time::Duration;

use teleop_rt::Clock;
use teleop_wire::MAX_DATAGRAM;

use crate::endpoint::{Endpoint, Heard};

/// How long the receiver thread waits for a datagram before it looks at its stop flag.
pub const RECEIVE_TIMEOUT: Duration = Duration::from_millis(20);

/// How many times the tick tries the slot before it goes on with what it took last (the receiver
/// holds the slot for the copy of one snapshot, well under a microsecond).
pub const TAKE_TRIES: usize = 64;

/// The receive buffer asked of the kernel (bytes): 2 s of the peer's datagrams at 1 kHz many
/// times over, so a burst of a flood does not drop them. The kernel may grant less (its
/// `net.core.rmem_max`); the node says so at start.
pub const RECEIVE_BUFFER: usize = 4 << 20;

/// The newest [`Heard`] between the receiver thread and the tick: the outcomes of the datagrams
/// judged since the tick last took it, folded together ([`Heard::absorb`]).
#[derive(Debug)]
pub struct HeardSlot<const N: usize>(Mutex<Heard<N>>);

impl<const N: usize> HeardSlot<N> {
    /// A slot holding `initial` (the endpoint's snapshot before any datagram).
    pub fn new(initial: Heard<N>) -> Self {
        HeardSlot(Mutex::new(initial))
    }

    /// The receiver's side: fold `heard` in (waits only for a tick's copy).
    pub fn publish(&self, heard: Heard<N>) {
        let mut slot = self.0.lock().unwrap_or_else(|poisoned| poisoned.into_inner());
        slot.absorb(heard);
    }

    /// The tick's side, never waiting: the snapshot with the outcomes since the last take, or
    /// `None` if the receiver held the slot at each of [`TAKE_TRIES`] tries (then the outcomes
    /// stay for the next take).
    pub fn try_take(&self) -> Option<Heard<N>> {
        for _ in 0..TAKE_TRIES {
            match self.0.try_lock() {
                Ok(mut slot) => return Some(slot.take()),
                Err(TryLockError::Poisoned(p)) => return Some(p.into_inner().take()),
                Err(TryLockError::WouldBlock) => std::hint::spin_loop(),
            }
        }
        None
    }
}

/// The receiver thread's state: its handle on the socket, the receiving half and the slot.
#[derive(Debug)]
pub struct Receiver<const N: usize> {
    socket: UdpSocket,
    endpoint: Endpoint<N>,
    slot: Arc<HeardSlot<N>>,
    rx: [u8; MAX_DATAGRAM],
}

impl<const N: usize> Receiver<N> {
    /// The receiving half on `socket` (a handle of the node's socket), publishing into `slot`.
    pub fn new(socket: UdpSocket, endpoint: Endpoint<N>, slot: Arc<HeardSlot<N>>) -> Self {
        Receiver { socket, endpoint, slot, rx: [0; MAX_DATAGRAM] }
    }

    /// Read one datagram, if one waits (the socket is non-blocking), judge it at `now_ns()` and
    /// publish the snapshot. False when there was none to read (would block, or an ICMP error of
    /// an earlier send, which carries no datagram).
    pub fn receive_one(&mut self, now_ns: impl FnOnce() -> u64) -> bool {
        match self.socket.recv_from(&mut self.rx) {
            Ok((len, from)) => {
                let _ = self.endpoint.handle(now_ns(), from, &self.rx[..len]);
                self.slot.publish(self.endpoint.take_heard());
                true
            }
            Err(e) if matches!(e.kind(), ErrorKind::WouldBlock | ErrorKind::TimedOut) => false,
            // ECONNREFUSED from an earlier send and the like: nothing to read.
            Err(_) => false,
        }
    }

    /// The thread's loop: every datagram until `stop`, at the instants of `clock`. Returns the
    /// endpoint (its counters go to the summary). The socket is non-blocking (the tick's handle
    /// made it so, for both), so between datagrams the thread waits in `poll`, at most
    /// [`RECEIVE_TIMEOUT`] before it looks at `stop` again.
    pub fn run(mut self, clock: &impl Clock, stop: &AtomicBool) -> Endpoint<N> {
        while !stop.load(Ordering::Relaxed) {
            if !self.receive_one(|| clock.now_ns()) {
                teleop_rt::udp::wait_readable(&self.socket, RECEIVE_TIMEOUT);
            }
        }
        self.endpoint
    }

    /// The receiving half (its counters).
    pub fn endpoint(&self) -> &Endpoint<N> {
        &self.endpoint
    }
}

/// The tick's handle on the socket.
#[derive(Debug)]
pub struct Link {
    socket: UdpSocket,
}

impl Link {
    /// Wrap a handle of the node's socket (set non-blocking here: the tick never waits on a
    /// send; the receiver's handle shares the flag and waits in `poll`, [`Receiver::run`]).
    pub fn new(socket: UdpSocket) -> std::io::Result<Self> {
        socket.set_nonblocking(true)?;
        Ok(Link { socket })
    }

    /// Send `bytes` to `to`; false when the socket refused (peer unreachable, buffer full).
    pub fn send(&self, bytes: &[u8], to: SocketAddr) -> bool {
        self.socket.send_to(bytes, to).is_ok()
    }
}

/// Stop the receiver thread when dropped (the tick thread ended, by return or panic).
#[derive(Debug)]
pub struct StopOnDrop(pub Arc<AtomicBool>);

impl Drop for StopOnDrop {
    fn drop(&mut self) {
        self.0.store(true, Ordering::Relaxed);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_slot_folds_what_the_tick_has_not_taken() {
        use crate::endpoint::{PollOutcome, Reject};
        use teleop_core::{JointSample, Vector};
        let mut h = Heard::<1> {
            poll: PollOutcome::default(),
            remote: JointSample { q: Vector::<1>::zeros(), qd: Vector::<1>::zeros() },
            remote_energy: None,
            remote_timestamp_ns: None,
            remote_sequence: None,
            echo: Default::default(),
            challenge: 0,
            rejected_total: 0,
            unexpected_tag_total: 0,
        };
        let slot = HeardSlot::new(h);
        h.poll.fresh = true;
        h.remote_sequence = Some(1);
        slot.publish(h);
        h.poll = PollOutcome { fresh: false, last_reject: Some(Reject::BadTag), ..Default::default() };
        h.poll.rejected.insert(Reject::BadTag);
        h.remote_sequence = Some(1);
        h.rejected_total = 1;
        slot.publish(h);
        let taken = slot.try_take().expect("free");
        assert!(taken.poll.fresh, "a fresh sample published before a rejection is not lost");
        assert_eq!(taken.poll.last_reject, Some(Reject::BadTag));
        assert_eq!((taken.remote_sequence, taken.rejected_total), (Some(1), 1));
        let again = slot.try_take().expect("free");
        assert_eq!(again.poll, PollOutcome::default(), "taken once");
        assert_eq!(again.remote_sequence, Some(1), "the sample stays the newest");
    }
}
