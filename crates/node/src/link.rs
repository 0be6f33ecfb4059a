//! The node's UDP endpoint, polled from the tick: a non-blocking socket, fixed buffers, the
//! newest remote sample by sequence, and counted rejections. Nothing here blocks or allocates.

use std::io::ErrorKind;
use std::net::{SocketAddr, UdpSocket};

use serde::Serialize;
use teleop_core::{JointSample, Vector};
use teleop_wire::{
    decode, decode_authenticated, encode, encode_authenticated, DecodeError, Key, Kind, StateMessage, MAX_DATAGRAM,
};

use crate::receiver::{Arrival, SequenceTracker, StreamCounts};

/// How many replaced peer sessions are remembered (and refused).
const OLD_SESSIONS: usize = 16;

/// Most datagrams handled per tick: a flood cannot stall the tick.
pub const MAX_DATAGRAMS_PER_POLL: usize = 64;

/// Why a datagram was rejected: the decoder's reasons and the link's own.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Reject {
    Length,
    Magic,
    Version,
    Kind,
    JointCount,
    Flags,
    NonFinite,
    /// A key is configured and the datagram carries no tag.
    Unauthenticated,
    /// The tag does not verify under the configured key.
    BadTag,
    /// From an address other than the configured peer.
    WrongSender,
    /// From a session the peer has since replaced.
    OldSession,
    /// Authenticated, but its sequence is not above the newest seen (anti-replay).
    Replay,
}

impl Reject {
    pub const ALL: [Reject; 12] = [
        Reject::Length,
        Reject::Magic,
        Reject::Version,
        Reject::Kind,
        Reject::JointCount,
        Reject::Flags,
        Reject::NonFinite,
        Reject::Unauthenticated,
        Reject::BadTag,
        Reject::WrongSender,
        Reject::OldSession,
        Reject::Replay,
    ];

    /// The counter name in `summary.json`.
    pub fn as_str(self) -> &'static str {
        match self {
            Reject::Length => "length",
            Reject::Magic => "magic",
            Reject::Version => "version",
            Reject::Kind => "kind",
            Reject::JointCount => "joint_count",
            Reject::Flags => "flags",
            Reject::NonFinite => "non_finite",
            Reject::Unauthenticated => "unauthenticated",
            Reject::BadTag => "bad_tag",
            Reject::WrongSender => "wrong_sender",
            Reject::OldSession => "old_session",
            Reject::Replay => "replay",
        }
    }
}

impl From<DecodeError> for Reject {
    fn from(e: DecodeError) -> Self {
        match e {
            DecodeError::TooShort { .. } | DecodeError::BadLength { .. } => Reject::Length,
            DecodeError::BadMagic { .. } => Reject::Magic,
            DecodeError::BadVersion { .. } => Reject::Version,
            DecodeError::BadKind { .. } => Reject::Kind,
            DecodeError::BadJointCount { .. } => Reject::JointCount,
            DecodeError::BadFlags { .. } => Reject::Flags,
            DecodeError::NonFinite { .. } => Reject::NonFinite,
            DecodeError::Unauthenticated => Reject::Unauthenticated,
            DecodeError::BadTag => Reject::BadTag,
        }
    }
}

/// Rejected datagrams, per reason.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Rejections([u64; 12]);

impl Rejections {
    pub fn total(&self) -> u64 {
        self.0.iter().sum()
    }

    pub fn get(&self, r: Reject) -> u64 {
        self.0[r as usize]
    }

    fn count(&mut self, r: Reject) {
        self.0[r as usize] += 1;
    }
}

impl Serialize for Rejections {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        use serde::ser::SerializeMap;
        let mut m = s.serialize_map(Some(Reject::ALL.len()))?;
        for r in Reject::ALL {
            m.serialize_entry(r.as_str(), &self.get(r))?;
        }
        m.end()
    }
}

/// What one poll of the socket found.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct PollOutcome {
    pub fresh: bool,
    /// The reason of the last rejection, for a rate-limited log line.
    pub last_reject: Option<Reject>,
    pub new_session: Option<u64>,
}

/// Link settings.
#[derive(Debug, Clone)]
pub struct LinkConfig {
    pub own_kind: Kind,
    pub session_id: u64,
    /// Where to send (the proxy or the peer node).
    pub peer: SocketAddr,
    /// Accept datagrams only from this address; `None` accepts any sender.
    pub accept_from: Option<SocketAddr>,
    /// With a key, every datagram sent is tagged and every datagram received must verify, with
    /// a strictly increasing sequence per session.
    pub key: Option<Key>,
}

/// The endpoint.
#[derive(Debug)]
pub struct Link<const N: usize> {
    socket: UdpSocket,
    config: LinkConfig,
    peer_kind: Kind,
    rx: [u8; MAX_DATAGRAM],
    tx: [u8; MAX_DATAGRAM],
    next_seq: u64,
    sent: u64,
    send_errors: u64,
    peer_session: Option<u64>,
    /// Sessions the peer has replaced (a ring of the last 16): their datagrams are dropped.
    old_sessions: [u64; OLD_SESSIONS],
    old_len: usize,
    old_next: usize,
    sessions_seen: u64,
    tracker: SequenceTracker,
    /// Counts of sessions before the current one.
    past: StreamCounts,
    rejections: Rejections,
    remote: JointSample<N>,
    remote_timestamp_ns: Option<u64>,
}

impl<const N: usize> Link<N> {
    /// Wrap a bound socket (set non-blocking here). `initial_remote` is used until a sample arrives.
    pub fn new(socket: UdpSocket, config: LinkConfig, initial_remote: JointSample<N>) -> std::io::Result<Self> {
        socket.set_nonblocking(true)?;
        let peer_kind = match config.own_kind {
            Kind::MasterState => Kind::SlaveState,
            Kind::SlaveState => Kind::MasterState,
        };
        Ok(Link {
            socket,
            config,
            peer_kind,
            rx: [0; MAX_DATAGRAM],
            tx: [0; MAX_DATAGRAM],
            next_seq: 0,
            sent: 0,
            send_errors: 0,
            peer_session: None,
            old_sessions: [0; OLD_SESSIONS],
            old_len: 0,
            old_next: 0,
            sessions_seen: 0,
            tracker: SequenceTracker::new(),
            past: StreamCounts::default(),
            rejections: Rejections::default(),
            remote: initial_remote,
            remote_timestamp_ns: None,
        })
    }

    /// The newest remote sample (the peer's initial state before any arrived).
    pub fn remote(&self) -> &JointSample<N> {
        &self.remote
    }

    /// Sender timestamp of the newest remote sample.
    pub fn remote_timestamp_ns(&self) -> Option<u64> {
        self.remote_timestamp_ns
    }

    /// Send this side's state. A failed send (peer unreachable, buffer full) is counted.
    pub fn send(&mut self, sample: &JointSample<N>, timestamp_ns: u64) {
        let Some(msg) = StateMessage::new(
            self.config.own_kind,
            self.config.session_id,
            self.next_seq,
            timestamp_ns,
            sample.q.as_slice(),
            sample.qd.as_slice(),
        ) else {
            self.send_errors += 1;
            return;
        };
        self.next_seq += 1;
        let encoded = match &self.config.key {
            Some(k) => encode_authenticated(&msg, k, &mut self.tx),
            None => encode(&msg, &mut self.tx),
        };
        match encoded {
            Ok(len) => match self.socket.send_to(&self.tx[..len], self.config.peer) {
                Ok(_) => self.sent += 1,
                Err(_) => self.send_errors += 1,
            },
            Err(_) => self.send_errors += 1,
        }
    }

    /// Drain the socket (at most [`MAX_DATAGRAMS_PER_POLL`]), keeping the newest sample by sequence.
    pub fn poll(&mut self) -> PollOutcome {
        let mut out = PollOutcome::default();
        for _ in 0..MAX_DATAGRAMS_PER_POLL {
            let (len, from) = match self.socket.recv_from(&mut self.rx) {
                Ok(r) => r,
                Err(e) if e.kind() == ErrorKind::WouldBlock => break,
                // ICMP errors from earlier sends (ECONNREFUSED) and the like: nothing to read.
                Err(_) => continue,
            };
            if let Err(reason) = self.accept(len, from, &mut out) {
                self.rejections.count(reason);
                out.last_reject = Some(reason);
            }
        }
        out
    }

    fn accept(&mut self, len: usize, from: SocketAddr, out: &mut PollOutcome) -> Result<(), Reject> {
        if self.config.accept_from.is_some_and(|a| a != from) {
            return Err(Reject::WrongSender);
        }
        let bytes = &self.rx[..len];
        let msg = match &self.config.key {
            Some(k) => decode_authenticated(bytes, k),
            None => decode(bytes),
        }
        .map_err(Reject::from)?;
        if msg.kind != self.peer_kind {
            return Err(Reject::Kind);
        }
        if msg.joints() != N {
            return Err(Reject::JointCount);
        }
        match self.peer_session {
            Some(s) if s == msg.session_id => {}
            _ if self.old_sessions[..self.old_len].contains(&msg.session_id) => return Err(Reject::OldSession),
            Some(s) => {
                // The peer restarted: a new session replaces the old one.
                self.past += self.tracker.counts();
                self.old_sessions[self.old_next] = s;
                self.old_next = (self.old_next + 1) % OLD_SESSIONS;
                self.old_len = (self.old_len + 1).min(OLD_SESSIONS);
                self.sessions_seen += 1;
                self.tracker = SequenceTracker::new();
                self.peer_session = Some(msg.session_id);
                out.new_session = Some(msg.session_id);
            }
            None => {
                self.peer_session = Some(msg.session_id);
                out.new_session = Some(msg.session_id);
                self.sessions_seen += 1;
            }
        }
        if self.config.key.is_some() && self.tracker.highest().is_some_and(|h| msg.sequence <= h) {
            return Err(Reject::Replay);
        }
        if self.tracker.observe(msg.sequence) == Arrival::Fresh {
            self.remote = JointSample {
                q: Vector::<N>::from_fn(|i, _| msg.q()[i]),
                qd: Vector::<N>::from_fn(|i, _| msg.qd()[i]),
            };
            self.remote_timestamp_ns = Some(msg.timestamp_ns);
            out.fresh = true;
        }
        Ok(())
    }

    /// Packet counters for `summary.json`.
    pub fn packet_summary(&self) -> serde_json::Value {
        let mut c = self.past;
        c += self.tracker.counts();
        serde_json::json!({
            "sent": self.sent,
            "send_errors": self.send_errors,
            "received": c.received,
            "lost": c.lost,
            "duplicate": c.duplicate,
            "reordered": c.reordered,
            "rejected": self.rejections.total(),
            "rejected_by_reason": self.rejections,
            "peer_sessions_seen": self.sessions_seen,
            "authenticated": self.config.key.is_some(),
        })
    }

    pub fn success_rate_last_100(&self) -> f64 {
        self.tracker.success_rate_last_100()
    }

    pub fn rejections(&self) -> &Rejections {
        &self.rejections
    }
}
