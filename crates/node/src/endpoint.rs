//! The link's protocol state without a socket, after quinn-proto's shape, in two halves. The
//! receiving half, [`Endpoint`]: bytes and the time in ([`Endpoint::handle`]), counters and a
//! [`Heard`] snapshot out (the newest remote sample, what to echo); the checks on every datagram,
//! the session handshake and its challenge, the sequence window, anti-replay and the rejection
//! reasons live here. The sending half, [`Outbox`]: sequence numbers and encoding. The node's
//! receiver thread runs the first on every datagram, its tick the second ([`crate::link`]).
//!
//! Nothing here allocates, blocks or reads a clock: unit tests drive it with plain byte arrays
//! and made-up times.

use std::net::SocketAddr;

use serde::{Deserialize, Serialize};
use teleop_core::{JointSample, Vector};
use teleop_wire::{decode_with, encode, encode_authenticated, Auth, DecodeError, Expect, Key, Kind, StateMessage};

use crate::plausible::Bounds;
use crate::receiver::{Arrival, SequenceTracker, StreamCounts};
use crate::summary::PacketSummary;

/// How many replaced peer sessions are remembered to be counted as `old_session`: diagnostics
/// only, since a datagram of any replaced session echoes an earlier challenge of this node and
/// cannot be adopted (it is `unproven_session` once its session has left this memory).
pub const OLD_SESSIONS: usize = 16;

/// How far (in sequence numbers) a datagram may lead the newest accepted one beyond two per tick
/// elapsed since that one arrived: the proxy's jitter and release bursts, at most 64 ticks'
/// worth (PROTOCOL.md, "Sequence numbers").
pub const SEQUENCE_SLACK: u64 = 64;

/// Why a datagram was rejected: the decoder's reasons and the link's own. The variants are in
/// the order the checks run ([`Endpoint::handle`], PROTOCOL.md "Checks").
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Reject {
    /// From an address other than the configured peer (`--accept-from`).
    WrongSender,
    /// Shorter than the header (and tag), or not the length of its joint count and flags.
    Length,
    Magic,
    /// Protocol versions 1 and 2 (before the challenge).
    OldVersion,
    /// Any version but 1, 2 and 3.
    Version,
    /// A key is configured and the datagram carries no tag.
    Unauthenticated,
    /// The tag does not verify under the configured key.
    BadTag,
    /// No key is configured and the datagram carries a tag (its sender has a key: a key on one
    /// side only).
    UnexpectedTag,
    /// Unknown kind, or not the peer's (a node's own kind).
    Kind,
    /// Out of `1..=8`, or not this node's robot's.
    JointCount,
    Flags,
    NonFinite,
    /// A position outside the joint limits plus the margin, a speed above the maximum, or with a
    /// wave kind a wave above the wave bound or an `E_sent` below 0 or above what the bound
    /// allows.
    Implausible,
    /// From a peer session that has since been replaced.
    OldSession,
    /// From a peer session other than the adopted one that does not echo this node's session and
    /// current challenge.
    UnprovenSession,
    /// Keyed: its sequence is not above the newest accepted (anti-replay).
    Replay,
    /// Its sequence leads the newest accepted by more than the time elapsed allows.
    SequenceJump,
}

impl Reject {
    /// Every reason, in the order of the checks.
    pub const ALL: [Reject; 17] = [
        Reject::WrongSender,
        Reject::Length,
        Reject::Magic,
        Reject::OldVersion,
        Reject::Version,
        Reject::Unauthenticated,
        Reject::BadTag,
        Reject::UnexpectedTag,
        Reject::Kind,
        Reject::JointCount,
        Reject::Flags,
        Reject::NonFinite,
        Reject::Implausible,
        Reject::OldSession,
        Reject::UnprovenSession,
        Reject::Replay,
        Reject::SequenceJump,
    ];

    /// The counter name in `summary.json` (`packets.rejected_by_reason`).
    pub fn as_str(self) -> &'static str {
        match self {
            Reject::WrongSender => "wrong_sender",
            Reject::Length => "length",
            Reject::Magic => "magic",
            Reject::OldVersion => "old_version",
            Reject::Version => "version",
            Reject::Unauthenticated => "unauthenticated",
            Reject::BadTag => "bad_tag",
            Reject::UnexpectedTag => "unexpected_tag",
            Reject::Kind => "kind",
            Reject::JointCount => "joint_count",
            Reject::Flags => "flags",
            Reject::NonFinite => "non_finite",
            Reject::Implausible => "implausible",
            Reject::OldSession => "old_session",
            Reject::UnprovenSession => "unproven_session",
            Reject::Replay => "replay",
            Reject::SequenceJump => "sequence_jump",
        }
    }
}

impl From<DecodeError> for Reject {
    fn from(e: DecodeError) -> Self {
        match e {
            DecodeError::TooShort { .. } | DecodeError::BadLength { .. } => Reject::Length,
            DecodeError::BadMagic { .. } => Reject::Magic,
            DecodeError::OldVersion { .. } => Reject::OldVersion,
            DecodeError::BadVersion { .. } => Reject::Version,
            DecodeError::Unauthenticated => Reject::Unauthenticated,
            DecodeError::BadTag => Reject::BadTag,
            DecodeError::UnexpectedTag => Reject::UnexpectedTag,
            DecodeError::BadKind { .. } | DecodeError::UnexpectedKind { .. } => Reject::Kind,
            DecodeError::BadJointCount { .. } | DecodeError::UnexpectedJointCount { .. } => Reject::JointCount,
            DecodeError::BadFlags { .. } => Reject::Flags,
            DecodeError::NonFinite { .. } => Reject::NonFinite,
        }
    }
}

/// A set of [`Reject`] reasons (the ones met in one tick).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct RejectSet(u32);

impl RejectSet {
    pub fn insert(&mut self, r: Reject) {
        self.0 |= 1 << r as u32;
    }

    pub fn contains(self, r: Reject) -> bool {
        self.0 & (1 << r as u32) != 0
    }

    pub fn is_empty(self) -> bool {
        self.0 == 0
    }
}

/// Rejected datagrams, per reason (`packets.rejected_by_reason` in `summary.json`; the field
/// names are [`Reject::as_str`]). A counter missing from a file (one written before it existed)
/// reads as 0.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(default)]
pub struct Rejections {
    pub wrong_sender: u64,
    pub length: u64,
    pub magic: u64,
    pub old_version: u64,
    pub version: u64,
    pub unauthenticated: u64,
    pub bad_tag: u64,
    pub unexpected_tag: u64,
    pub kind: u64,
    pub joint_count: u64,
    pub flags: u64,
    pub non_finite: u64,
    pub implausible: u64,
    pub old_session: u64,
    pub unproven_session: u64,
    pub replay: u64,
    pub sequence_jump: u64,
}

impl Rejections {
    pub fn total(&self) -> u64 {
        Reject::ALL.iter().map(|&r| self.get(r)).sum()
    }

    pub fn get(&self, r: Reject) -> u64 {
        let mut copy = *self;
        *copy.counter(r)
    }

    fn counter(&mut self, r: Reject) -> &mut u64 {
        match r {
            Reject::WrongSender => &mut self.wrong_sender,
            Reject::Length => &mut self.length,
            Reject::Magic => &mut self.magic,
            Reject::OldVersion => &mut self.old_version,
            Reject::Version => &mut self.version,
            Reject::Unauthenticated => &mut self.unauthenticated,
            Reject::BadTag => &mut self.bad_tag,
            Reject::UnexpectedTag => &mut self.unexpected_tag,
            Reject::Kind => &mut self.kind,
            Reject::JointCount => &mut self.joint_count,
            Reject::Flags => &mut self.flags,
            Reject::NonFinite => &mut self.non_finite,
            Reject::Implausible => &mut self.implausible,
            Reject::OldSession => &mut self.old_session,
            Reject::UnprovenSession => &mut self.unproven_session,
            Reject::Replay => &mut self.replay,
            Reject::SequenceJump => &mut self.sequence_jump,
        }
    }

    fn count(&mut self, r: Reject) {
        *self.counter(r) += 1;
    }
}

/// An accepted datagram (one that passed every check).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Received {
    /// Of the adopted peer session: its place in the stream (only [`Arrival::Fresh`] replaced
    /// the remote sample); `new_session` is set when this datagram adopted the session (the
    /// first one, or the peer restarted).
    Stream { arrival: Arrival, new_session: Option<u64> },
    /// Before any peer session is adopted, from a session that has not proved itself yet (it does
    /// not echo this node's session and challenge): heard, so that this node's next datagrams
    /// echo it, but not used (`packets.handshake`).
    Handshake,
}

impl Received {
    /// Newer than everything before: it is now the remote sample.
    pub fn is_fresh(&self) -> bool {
        matches!(self, Received::Stream { arrival: Arrival::Fresh, .. })
    }

    /// The session this datagram adopted, if it did.
    pub fn new_session(&self) -> Option<u64> {
        match self {
            Received::Stream { new_session, .. } => *new_session,
            Received::Handshake => None,
        }
    }
}

/// What the datagrams handled since the last look amount to (the watchdog's input and the log
/// events).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct PollOutcome {
    /// At least one datagram replaced the remote sample.
    pub fresh: bool,
    /// The reason of the last rejection, for a rate-limited log line.
    pub last_reject: Option<Reject>,
    /// Every reason met.
    pub rejected: RejectSet,
    /// The last peer session adopted.
    pub new_session: Option<u64>,
}

impl PollOutcome {
    /// Fold in the result of one [`Endpoint::handle`].
    pub fn absorb(&mut self, result: Result<Received, Reject>) {
        match result {
            Ok(r) => {
                self.fresh |= r.is_fresh();
                if let Some(s) = r.new_session() {
                    self.new_session = Some(s);
                }
            }
            Err(reason) => {
                self.last_reject = Some(reason);
                self.rejected.insert(reason);
            }
        }
    }

    /// Fold in a later outcome.
    pub fn merge(&mut self, later: PollOutcome) {
        self.fresh |= later.fresh;
        self.last_reject = later.last_reject.or(self.last_reject);
        self.rejected.0 |= later.rejected.0;
        self.new_session = later.new_session.or(self.new_session);
    }
}

/// What this node's datagrams echo: the peer session it has heard and that session's challenge
/// (PROTOCOL.md, "Sessions"). All zero before anything was heard.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Echo {
    pub session: u64,
    pub challenge: u32,
}

/// What the tick needs of the receiving half, as one `Copy` value: the outcome of the datagrams
/// handled since the last [`Endpoint::take_heard`], the newest remote sample and what the next
/// datagram sent must carry. A receiver thread hands it to the tick through a slot
/// ([`Heard::absorb`], [`Heard::take`]); the tick reads nothing else of the link.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Heard<const N: usize> {
    pub poll: PollOutcome,
    /// The newest remote sample (the peer's initial state before any arrived).
    pub remote: JointSample<N>,
    /// With a wave kind, the newest sample's `E_sent` per joint (the sender's claim).
    pub remote_energy: Option<Vector<N>>,
    /// Sender timestamp of the newest remote sample.
    pub remote_timestamp_ns: Option<u64>,
    /// Sequence number of the newest remote sample (within its session).
    pub remote_sequence: Option<u64>,
    /// What this node's datagrams echo.
    pub echo: Echo,
    /// This node's challenge: how many peer sessions it has adopted.
    pub challenge: u32,
    /// Rejections so far, all reasons and `unexpected_tag` alone (for the log events).
    pub rejected_total: u64,
    pub unexpected_tag_total: u64,
}

impl<const N: usize> Heard<N> {
    /// Fold a newer snapshot into this one: the outcomes add up, the rest is the newer's.
    pub fn absorb(&mut self, newer: Heard<N>) {
        let mut poll = self.poll;
        poll.merge(newer.poll);
        *self = newer;
        self.poll = poll;
    }

    /// This snapshot with no outcome: nothing new heard.
    pub fn without_news(&self) -> Heard<N> {
        Heard { poll: PollOutcome::default(), ..*self }
    }

    /// This snapshot, leaving the outcome empty (the rest stays: the remote sample is still the
    /// newest).
    pub fn take(&mut self) -> Heard<N> {
        let h = *self;
        self.poll = PollOutcome::default();
        h
    }
}

/// A datagram to send: the first `len` bytes of the buffer given to [`Outbox::transmit`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Transmit {
    pub destination: SocketAddr,
    pub len: usize,
}

/// Link settings.
#[derive(Debug, Clone)]
pub struct LinkConfig {
    pub own_kind: Kind,
    /// This run's session id; never 0 (0 is the echo of a node that has heard no one).
    pub session_id: u64,
    /// Where to send (the proxy or the peer node).
    pub peer: SocketAddr,
    /// Accept datagrams only from this address; `None` accepts any sender.
    pub accept_from: Option<SocketAddr>,
    /// With a key, every datagram sent is tagged and every datagram received must verify, with
    /// a strictly increasing sequence per session. Without, a tagged datagram is refused.
    pub key: Option<Key>,
    /// The tick period (ns): the peer sends at most one datagram per tick, which bounds how far
    /// its sequence can advance in a given time, and a wave sender's energy.
    pub period_ns: u64,
    /// With a wave exchange, the largest wave a genuine peer sends per joint (sqrt(W),
    /// [`teleop_core::wave::wave_bound`] of the scenario); infinite for a state exchange.
    pub wave_bound: f64,
}

impl LinkConfig {
    /// The most `E_sent` a genuine wave sender can claim per joint with sequence `seq`: `seq + 1`
    /// ticks of the largest wave, `(seq + 1) 1/2 w_max^2 dt`, plus a relative 1e-9 for rounding.
    pub fn energy_bound(&self, seq: u64) -> f64 {
        let dt = self.period_ns as f64 * 1e-9;
        (seq as f64 + 1.0) * 0.5 * self.wave_bound * self.wave_bound * dt * (1.0 + 1e-9)
    }
}

/// The receiving half of the link's protocol state for a robot of `N` joints: no socket, no
/// clock, no allocation. The sending half is [`Outbox`].
#[derive(Debug, Clone)]
pub struct Endpoint<const N: usize> {
    config: LinkConfig,
    peer_kind: Kind,
    bounds: Bounds<N>,
    /// The adopted peer session.
    peer_session: Option<u64>,
    /// The adopted session's challenge, as its newest accepted datagram carries it.
    peer_challenge: u32,
    /// Before any adoption: the session and challenge of the newest handshake datagram (what
    /// this node echoes).
    heard: Echo,
    /// The last [`OLD_SESSIONS`] sessions the peer has replaced, in a ring: their datagrams are
    /// counted as `old_session` (diagnostics only: the challenge alone keeps them out).
    old_sessions: [u64; OLD_SESSIONS],
    old_len: usize,
    old_next: usize,
    /// Peer sessions adopted so far; as `u32` (wrapping), this node's challenge.
    sessions_seen: u64,
    handshake: u64,
    tracker: SequenceTracker,
    /// Counts of sessions before the current one.
    past: StreamCounts,
    rejections: Rejections,
    remote: JointSample<N>,
    remote_energy: Option<Vector<N>>,
    remote_timestamp_ns: Option<u64>,
    remote_received_ns: Option<u64>,
    remote_sequence: Option<u64>,
    /// The outcome of the datagrams handled since the last [`Endpoint::take_heard`].
    poll: PollOutcome,
}

/// What the session check made of a datagram.
enum Session {
    /// Of the adopted session.
    Current,
    /// It adopted its session (`replacing` the one before, if any).
    Adopted { replacing: Option<u64> },
    /// Heard before any adoption, not proved.
    Handshake,
}

impl<const N: usize> Endpoint<N> {
    /// A fresh endpoint; `initial_remote` is the remote sample until one arrives; `bounds` are
    /// what a remote sample must lie within.
    pub fn new(config: LinkConfig, initial_remote: JointSample<N>, bounds: Bounds<N>) -> Self {
        let peer_kind = config.own_kind.peer();
        Endpoint {
            config,
            peer_kind,
            bounds,
            peer_session: None,
            peer_challenge: 0,
            heard: Echo::default(),
            old_sessions: [0; OLD_SESSIONS],
            old_len: 0,
            old_next: 0,
            sessions_seen: 0,
            handshake: 0,
            tracker: SequenceTracker::new(),
            past: StreamCounts::default(),
            rejections: Rejections::default(),
            remote: initial_remote,
            remote_energy: None,
            remote_timestamp_ns: None,
            remote_received_ns: None,
            remote_sequence: None,
            poll: PollOutcome::default(),
        }
    }

    pub fn config(&self) -> &LinkConfig {
        &self.config
    }

    /// Judge one datagram received at `now_ns` (the caller's clock) from `from`. An accepted
    /// fresh one becomes the remote sample; a rejection is counted under its reason.
    pub fn handle(&mut self, now_ns: u64, from: SocketAddr, bytes: &[u8]) -> Result<Received, Reject> {
        let result = self.accept(now_ns, from, bytes);
        match result {
            Err(reason) => self.rejections.count(reason),
            Ok(Received::Handshake) => self.handshake += 1,
            Ok(Received::Stream { .. }) => {}
        }
        self.poll.absorb(result);
        result
    }

    /// Every check on a datagram, in the one order PROTOCOL.md ("Checks") states and numbers, so
    /// that each datagram has one reason. Nothing changes before the session (12); a rejected
    /// datagram changes nothing but its counter.
    fn accept(&mut self, now_ns: u64, from: SocketAddr, bytes: &[u8]) -> Result<Received, Reject> {
        // 1. The sender's address.
        if self.config.accept_from.is_some_and(|a| a != from) {
            return Err(Reject::WrongSender);
        }
        // 2-10. The datagram itself, in `decode_with`'s order: length, magic, version, the tag
        // (with a key: before anything after the header is read; without: none allowed), kind
        // (the peer's), joint count (this robot's), flags, exact length, finite values.
        let auth = match &self.config.key {
            Some(k) => Auth::Key(k),
            None => Auth::Plain,
        };
        let expect = Expect { auth, kind: Some(self.peer_kind), joints: Some(N) };
        let msg = decode_with(bytes, &expect).map_err(Reject::from)?;
        // 11. Plausibility: every position within the limits plus the margin; every speed below
        // the maximum, or with a wave kind every wave within the wave bound and every `E_sent`
        // between 0 and what that bound allows by this sequence.
        if !self.plausible(&msg) {
            return Err(Reject::Implausible);
        }
        // 12. The session: the adopted one, a replaced one, or one that proves it has heard this
        // node since its last adoption (it echoes this node's session and challenge) and is
        // adopted; before any adoption, one that does not is the handshake.
        let session = self.session(&msg)?;
        // 13. The sequence, within the adopted session (a newly adopted one starts its window
        // with this datagram).
        if let (Session::Current, Some(highest)) = (&session, self.tracker.highest()) {
            if self.config.key.is_some() && msg.sequence <= highest {
                return Err(Reject::Replay);
            }
            if msg.sequence > highest && msg.sequence - highest > self.sequence_allowance(now_ns) {
                return Err(Reject::SequenceJump);
            }
        }
        let new_session = match session {
            Session::Handshake => {
                self.heard = Echo { session: msg.session_id, challenge: msg.challenge };
                return Ok(Received::Handshake);
            }
            Session::Current => None,
            Session::Adopted { replacing } => {
                if let Some(old) = replacing {
                    // The peer restarted: a new session replaces the old one.
                    self.past += self.tracker.counts();
                    self.old_sessions[self.old_next] = old;
                    self.old_next = (self.old_next + 1) % OLD_SESSIONS;
                    self.old_len = (self.old_len + 1).min(OLD_SESSIONS);
                    self.tracker = SequenceTracker::new();
                }
                self.peer_session = Some(msg.session_id);
                self.sessions_seen += 1;
                Some(msg.session_id)
            }
        };
        let arrival = self.tracker.observe(msg.sequence);
        if arrival == Arrival::Fresh {
            self.remote = JointSample {
                q: Vector::<N>::from_fn(|i, _| msg.q()[i]),
                qd: Vector::<N>::from_fn(|i, _| msg.qd()[i]),
            };
            self.remote_energy = msg.kind.is_wave().then(|| Vector::<N>::from_fn(|i, _| msg.energy()[i]));
            self.remote_timestamp_ns = Some(msg.timestamp_ns);
            self.remote_received_ns = Some(now_ns);
            self.remote_sequence = Some(msg.sequence);
            self.peer_challenge = msg.challenge;
        }
        Ok(Received::Stream { arrival, new_session })
    }

    /// Check 11 of [`Endpoint::accept`].
    fn plausible(&self, msg: &StateMessage) -> bool {
        if !msg.kind.is_wave() {
            return self.bounds.check(msg.q(), msg.qd()).is_ok();
        }
        let w = self.config.wave_bound;
        let e_max = self.config.energy_bound(msg.sequence);
        self.bounds.check(msg.q(), &[]).is_ok()
            && msg.qd().iter().all(|x| (-w..=w).contains(x))
            && msg.energy().iter().all(|e| (0.0..=e_max).contains(e))
    }

    /// Check 12 of [`Endpoint::accept`], without changing anything.
    fn session(&self, msg: &StateMessage) -> Result<Session, Reject> {
        if self.peer_session == Some(msg.session_id) {
            return Ok(Session::Current);
        }
        if self.old_sessions[..self.old_len].contains(&msg.session_id) {
            return Err(Reject::OldSession);
        }
        // The proof: the sender has heard this node's current run since this node's last
        // adoption. A recording from an earlier run echoes an earlier session id of this node; a
        // datagram of a session this node replaced echoes an earlier challenge; an off-path
        // spoofer knows neither.
        if msg.echo_session != 0 && msg.echo_session == self.config.session_id && msg.echo_challenge == self.challenge()
        {
            return Ok(Session::Adopted { replacing: self.peer_session });
        }
        match self.peer_session {
            None => Ok(Session::Handshake),
            Some(_) => Err(Reject::UnprovenSession),
        }
    }

    /// How far a sequence may lead the newest accepted one at `now_ns`: 2 per whole tick since
    /// that one arrived, plus [`SEQUENCE_SLACK`].
    fn sequence_allowance(&self, now_ns: u64) -> u64 {
        let since = now_ns.saturating_sub(self.remote_received_ns.unwrap_or(now_ns));
        (since / self.config.period_ns.max(1)).saturating_mul(2).saturating_add(SEQUENCE_SLACK)
    }

    /// What this node's datagrams echo: the adopted peer session and its challenge, or before
    /// any adoption, the newest heard in the handshake (zeros before anything was heard).
    pub fn echo(&self) -> Echo {
        match self.peer_session {
            Some(session) => Echo { session, challenge: self.peer_challenge },
            None => self.heard,
        }
    }

    /// This node's challenge: the number of peer sessions adopted, as `u32` (wrapping).
    pub fn challenge(&self) -> u32 {
        self.sessions_seen as u32
    }

    /// The snapshot the tick reads, with the outcome since the last call (which starts again).
    pub fn take_heard(&mut self) -> Heard<N> {
        let heard = self.snapshot();
        self.poll = PollOutcome::default();
        heard
    }

    /// The snapshot [`Endpoint::take_heard`] would give, leaving the outcome as it is.
    pub fn snapshot(&self) -> Heard<N> {
        Heard {
            poll: self.poll,
            remote: self.remote,
            remote_energy: self.remote_energy,
            remote_timestamp_ns: self.remote_timestamp_ns,
            remote_sequence: self.remote_sequence,
            echo: self.echo(),
            challenge: self.challenge(),
            rejected_total: self.rejections.total(),
            unexpected_tag_total: self.rejections.unexpected_tag,
        }
    }

    /// The newest remote sample (the peer's initial state before any arrived).
    pub fn remote(&self) -> &JointSample<N> {
        &self.remote
    }

    /// With a wave kind, `E_sent` of the newest remote sample.
    pub fn remote_energy(&self) -> Option<&Vector<N>> {
        self.remote_energy.as_ref()
    }

    /// Sender timestamp of the newest remote sample.
    pub fn remote_timestamp_ns(&self) -> Option<u64> {
        self.remote_timestamp_ns
    }

    /// Sequence number of the newest remote sample (within its session).
    pub fn remote_sequence(&self) -> Option<u64> {
        self.remote_sequence
    }

    /// When (the `now_ns` given to [`Endpoint::handle`]) the newest remote sample arrived.
    pub fn remote_received_ns(&self) -> Option<u64> {
        self.remote_received_ns
    }

    /// The adopted peer session.
    pub fn peer_session(&self) -> Option<u64> {
        self.peer_session
    }

    /// Stream counts over every peer session so far.
    pub fn counts(&self) -> StreamCounts {
        let mut c = self.past;
        c += self.tracker.counts();
        c
    }

    pub fn rejections(&self) -> &Rejections {
        &self.rejections
    }

    /// Handshake datagrams ([`Received::Handshake`]) so far.
    pub fn handshake(&self) -> u64 {
        self.handshake
    }

    /// See [`SequenceTracker::success_rate_last_100`] (current peer session).
    pub fn success_rate_last_100(&self) -> f64 {
        self.tracker.success_rate_last_100()
    }

    /// Packet counters for `summary.json`, with the sending half's.
    pub fn packet_summary(&self, outbox: &Outbox) -> PacketSummary {
        let c = self.counts();
        PacketSummary {
            sent: outbox.sent,
            send_errors: outbox.send_errors,
            received: c.received,
            lost: c.lost,
            duplicate: c.duplicate,
            reordered: c.reordered,
            handshake: self.handshake,
            rejected: self.rejections.total(),
            rejected_by_reason: self.rejections,
            peer_sessions_seen: self.sessions_seen,
            authenticated: self.config.key.is_some(),
            kernel_drops: None,
        }
    }
}

/// The sending half of the link: sequence numbers, encoding (tagged with a key), the send
/// counters. What a datagram echoes comes from the receiving half ([`Heard`]).
#[derive(Debug, Clone)]
pub struct Outbox {
    kind: Kind,
    session_id: u64,
    peer: SocketAddr,
    key: Option<Key>,
    next_seq: u64,
    sent: u64,
    send_errors: u64,
}

impl Outbox {
    /// The sending half of `config`.
    pub fn new(config: &LinkConfig) -> Self {
        Outbox {
            kind: config.own_kind,
            session_id: config.session_id,
            peer: config.peer,
            key: config.key.clone(),
            next_seq: 0,
            sent: 0,
            send_errors: 0,
        }
    }

    /// Encode this side's state into `buf` (tagged when keyed), echoing `heard.echo`, carrying
    /// `heard.challenge` and with a wave kind `energy` (its `E_sent`; zeros if `None`), taking
    /// the next sequence number. Returns where to send the first `len` bytes, or `None` (counted
    /// as a send error) when the state cannot be encoded (`buf` too small: use
    /// [`teleop_wire::MAX_DATAGRAM`]). Report the socket's verdict with [`Outbox::record_send`].
    pub fn transmit<const N: usize>(
        &mut self,
        sample: &JointSample<N>,
        energy: Option<&Vector<N>>,
        timestamp_ns: u64,
        heard: &Heard<N>,
        buf: &mut [u8],
    ) -> Option<Transmit> {
        let msg = StateMessage::new(
            self.kind,
            self.session_id,
            self.next_seq,
            timestamp_ns,
            sample.q.as_slice(),
            sample.qd.as_slice(),
        )
        .map(|m| m.echoing(heard.echo.session, heard.echo.challenge).with_challenge(heard.challenge));
        let msg = match (msg, energy) {
            (Some(m), Some(e)) if self.kind.is_wave() => m.with_energy(e.as_slice()),
            (m, _) => m,
        };
        let Some(msg) = msg else {
            self.send_errors += 1;
            return None;
        };
        self.next_seq += 1;
        let encoded = match &self.key {
            Some(k) => encode_authenticated(&msg, k, buf),
            None => encode(&msg, buf),
        };
        match encoded {
            Ok(len) => Some(Transmit { destination: self.peer, len }),
            Err(_) => {
                self.send_errors += 1;
                None
            }
        }
    }

    /// Whether the datagram of the last [`Outbox::transmit`] left (peer unreachable, buffer
    /// full: a send error).
    pub fn record_send(&mut self, delivered: bool) {
        if delivered {
            self.sent += 1;
        } else {
            self.send_errors += 1;
        }
    }

    /// The sequence number the next datagram sent will carry.
    pub fn next_sequence(&self) -> u64 {
        self.next_seq
    }

    /// Datagrams the socket took so far.
    pub fn sent(&self) -> u64 {
        self.sent
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::plausible::Bounds;
    use teleop_wire::{decode_authenticated, decode_with, HEADER_LEN, MAX_DATAGRAM};

    /// This (master) endpoint's session.
    const ME: u64 = 0xaaaa;
    /// Peer (slave) sessions.
    const A: u64 = 0x1111;
    const B: u64 = 0x2222;
    /// The tick period, 2 ms.
    const P: u64 = 2_000_000;

    fn peer() -> SocketAddr {
        SocketAddr::from(([127, 0, 0, 1], 47_001))
    }

    fn stranger() -> SocketAddr {
        SocketAddr::from(([127, 0, 0, 1], 47_999))
    }

    fn key() -> Key {
        Key::new([7; 32])
    }

    /// The PHANToM's joint limits widened by 0.2 rad, and 20 rad/s (the scenario defaults).
    fn bounds() -> Bounds<3> {
        Bounds { q: [[-1.77, 1.77], [-1.2, 1.77], [-0.7, 2.2]], qd_max: 20.0 }
    }

    fn config(session_id: u64, own_kind: Kind, key: Option<Key>, accept_from: Option<SocketAddr>) -> LinkConfig {
        LinkConfig { own_kind, session_id, peer: peer(), accept_from, key, period_ns: P, wave_bound: WAVE_BOUND }
    }

    /// The PHANToM scenarios' wave bound (b = 0.2, 20 rad/s, 0.2 Nm).
    const WAVE_BOUND: f64 = 6.640783086353597;

    /// Both halves of one node's link, as the node keeps them: what the endpoint heard is what
    /// the outbox echoes.
    #[derive(Debug, Clone)]
    struct Peer {
        e: Endpoint<3>,
        o: Outbox,
    }

    impl Peer {
        fn new(config: LinkConfig) -> Peer {
            let initial = JointSample { q: Vector::<3>::zeros(), qd: Vector::<3>::zeros() };
            let o = Outbox::new(&config);
            Peer { e: Endpoint::new(config, initial, bounds()), o }
        }

        /// The node's send path: the sample, echoing what was heard so far.
        fn transmit(&mut self, sample: &JointSample<3>, timestamp_ns: u64, buf: &mut [u8]) -> Option<Transmit> {
            let heard = self.e.snapshot();
            self.o.transmit(sample, None, timestamp_ns, &heard, buf)
        }

        fn packet_summary(&self) -> PacketSummary {
            self.e.packet_summary(&self.o)
        }
    }

    impl std::ops::Deref for Peer {
        type Target = Endpoint<3>;
        fn deref(&self) -> &Endpoint<3> {
            &self.e
        }
    }

    impl std::ops::DerefMut for Peer {
        fn deref_mut(&mut self) -> &mut Endpoint<3> {
            &mut self.e
        }
    }

    /// A master's endpoint for 3 joints, session [`ME`].
    fn endpoint(key: Option<Key>, accept_from: Option<SocketAddr>) -> Peer {
        Peer::new(config(ME, Kind::MasterState, key, accept_from))
    }

    /// The joint position the peer sends with sequence `seq` (to tell samples apart).
    fn q_of(seq: u64) -> f64 {
        seq as f64 * 0.001
    }

    fn message(kind: Kind, session: u64, seq: u64, echo: u64, q: &[f64]) -> StateMessage {
        StateMessage::new(kind, session, seq, seq.wrapping_mul(P), q, &vec![0.5; q.len()])
            .expect("valid message")
            .echoing(echo, 0)
    }

    fn bytes(msg: &StateMessage, key: Option<&Key>) -> Vec<u8> {
        let mut buf = [0u8; MAX_DATAGRAM];
        let n = match key {
            Some(k) => encode_authenticated(msg, k, &mut buf),
            None => encode(msg, &mut buf),
        }
        .expect("fits");
        buf[..n].to_vec()
    }

    /// A slave state of `session` at `seq` echoing `echo`, 3 joints.
    fn slave_echoing(session: u64, seq: u64, echo: u64, key: Option<&Key>) -> Vec<u8> {
        bytes(&message(Kind::SlaveState, session, seq, echo, &[q_of(seq % 1000), 0.0, 0.0]), key)
    }

    /// A slave state of `session` at `seq` that has heard this endpoint before its first
    /// adoption (echoes [`ME`] and challenge 0).
    fn slave(session: u64, seq: u64, key: Option<&Key>) -> Vec<u8> {
        slave_echoing(session, seq, ME, key)
    }

    /// A slave state of `session` at `seq` that echoes [`ME`] and `challenge`.
    fn slave_proving(session: u64, seq: u64, challenge: u32, key: Option<&Key>) -> Vec<u8> {
        let msg = message(Kind::SlaveState, session, seq, ME, &[q_of(seq % 1000), 0.0, 0.0]);
        bytes(&msg.echoing(ME, challenge), key)
    }

    /// `e` handles the datagram at the time its sequence was sent (no delay).
    fn on_time(e: &mut Endpoint<3>, d: &[u8]) -> Result<Received, Reject> {
        let seq = teleop_wire::peek_header(d).expect("header").sequence;
        e.handle(seq.saturating_mul(P), peer(), d)
    }

    fn only(r: Reject, e: &Endpoint<3>) {
        for other in Reject::ALL {
            assert_eq!(e.rejections().get(other), u64::from(other == r), "{other:?} after a {r:?}");
        }
        assert_eq!(e.rejections().total(), 1);
        assert_eq!(e.counts().received, 0);
    }

    /// One datagram, rejected for `reason` and counted under it alone.
    fn rejects(mut e: Peer, from: SocketAddr, datagram: &[u8], reason: Reject) {
        assert_eq!(e.handle(0, from, datagram), Err(reason));
        only(reason, &e);
        assert_eq!(e.peer_session(), None, "a rejected datagram opens no session");
        assert_eq!(e.echo().session, 0, "a rejected datagram is not heard");
        assert_eq!(e.handshake(), 0);
    }

    fn stream(arrival: Arrival, new_session: Option<u64>) -> Result<Received, Reject> {
        Ok(Received::Stream { arrival, new_session })
    }

    // -----------------------------------------------------------------------------------------
    // Each reason, alone.

    #[test]
    fn rejects_length() {
        let d = slave(A, 0, None);
        rejects(endpoint(None, None), peer(), &d[..d.len() - 1], Reject::Length);
        rejects(endpoint(None, None), peer(), &d[..HEADER_LEN - 1], Reject::Length);
        let k = key();
        let d = slave(A, 0, Some(&k));
        rejects(endpoint(Some(k.clone()), None), peer(), &d[..HEADER_LEN + 4], Reject::Length);
    }

    #[test]
    fn rejects_magic() {
        let mut d = slave(A, 0, None);
        d[0] = b'X';
        rejects(endpoint(None, None), peer(), &d, Reject::Magic);
    }

    #[test]
    fn rejects_versions_1_and_2_and_others_apart() {
        for old in [1, 2] {
            let mut d = slave(A, 0, None);
            d[4] = old;
            rejects(endpoint(None, None), peer(), &d, Reject::OldVersion);
            rejects(endpoint(Some(key()), None), peer(), &d, Reject::OldVersion);
        }
        let mut d = slave(A, 0, None);
        d[4] = 4;
        rejects(endpoint(None, None), peer(), &d, Reject::Version);
    }

    #[test]
    fn rejects_kind_unknown_and_own() {
        let mut d = slave(A, 0, None);
        d[6] = 9;
        rejects(endpoint(None, None), peer(), &d, Reject::Kind);
        // A master does not take a master state (its own echo).
        let own = bytes(&message(Kind::MasterState, A, 0, ME, &[0.0; 3]), None);
        rejects(endpoint(None, None), peer(), &own, Reject::Kind);
    }

    /// docs/CONTROLLERS.md 2.10-5 (node part): a state-controller node refuses the wave kinds, a wave
    /// node the state kinds (`kind`), and a wave node takes its peer's wave, whose second field
    /// becomes the remote sample's `qd` as it is (and is reported with its sequence).
    #[test]
    fn the_wave_family_and_the_state_family_do_not_mix() {
        for k in [Kind::SlaveWave, Kind::MasterWave] {
            let d = bytes(&message(k, A, 0, ME, &[0.0; 3]), None);
            rejects(endpoint(None, None), peer(), &d, Reject::Kind);
        }
        let initial = JointSample { q: Vector::<3>::zeros(), qd: Vector::<3>::zeros() };
        let wave_master = || Peer::new(config(ME, Kind::MasterWave, None, None));
        rejects(wave_master(), peer(), &slave(A, 0, None), Reject::Kind);
        rejects(wave_master(), peer(), &bytes(&message(Kind::MasterWave, A, 0, ME, &[0.0; 3]), None), Reject::Kind);
        let mut e = wave_master();
        let d = bytes(&message(Kind::SlaveWave, A, 3, ME, &[0.1, 0.2, 0.3]), None);
        assert!(e.handle(0, peer(), &d).expect("a slave wave is taken").is_fresh());
        assert_eq!(e.remote().qd, Vector::<3>::from([0.5; 3]));
        assert_eq!(e.remote_sequence(), Some(3));
        // What it sends is a master wave.
        let mut buf = [0u8; MAX_DATAGRAM];
        let t = e.transmit(&initial, 0, &mut buf).expect("encodes");
        assert_eq!(
            decode_with(&buf[..t.len], &Expect { auth: Auth::Plain, kind: None, joints: None }).map(|m| m.kind),
            Ok(Kind::MasterWave)
        );
    }

    /// A wave is implausible beyond the scenario's wave bound, and so is a claim of `E_sent`
    /// below 0 or above what waves at that bound could have sent by the datagram's sequence.
    #[test]
    fn rejects_waves_beyond_the_bound_and_impossible_energy_claims() {
        let wave = |seq: u64, w: f64, e: f64| {
            let m = StateMessage::new(Kind::SlaveWave, A, seq, seq * P, &[0.0; 3], &[0.0, w, 0.0])
                .expect("valid")
                .echoing(ME, 0)
                .with_energy(&[0.0, e, 0.0])
                .expect("3 joints");
            bytes(&m, None)
        };
        let wave_master = || Peer::new(config(ME, Kind::MasterWave, None, None));
        let c = config(ME, Kind::MasterWave, None, None);
        // Inside: the bound itself, and the most energy 11 ticks at the bound carry.
        let mut e = wave_master();
        assert!(e.handle(10 * P, peer(), &wave(10, WAVE_BOUND, c.energy_bound(10))).expect("plausible").is_fresh());
        assert!(e.handle(11 * P, peer(), &wave(11, -WAVE_BOUND, 0.0)).expect("plausible").is_fresh());
        assert_eq!(e.remote_energy(), Some(&Vector::<3>::zeros()));
        // The attack of 19.9 sqrt(W) per joint, a wave just past the bound, a negative claim, a
        // claim past the bound's energy: all implausible, counted, nothing used.
        for d in [
            wave(0, 19.9, 0.0),
            wave(0, WAVE_BOUND * (1.0 + 1e-12), 0.0),
            wave(0, 0.0, -1e-12),
            wave(10, 0.0, c.energy_bound(10) * (1.0 + 1e-6)),
            wave(0, 0.0, 1e300),
        ] {
            rejects(wave_master(), peer(), &d, Reject::Implausible);
        }
        // 0.5 * 6.64^2 * 0.002 * 11 = 0.485 J: the bound grows with the sequence.
        assert!((c.energy_bound(10) - 0.5 * WAVE_BOUND * WAVE_BOUND * 0.002 * 11.0).abs() < 1e-9);
    }

    #[test]
    fn rejects_joint_count_out_of_range_and_other_robot() {
        let mut d = slave(A, 0, None);
        d[7] = 0;
        rejects(endpoint(None, None), peer(), &d, Reject::JointCount);
        // A valid datagram of a 2-joint robot.
        let planar = bytes(&message(Kind::SlaveState, A, 0, ME, &[0.0; 2]), None);
        rejects(endpoint(None, None), peer(), &planar, Reject::JointCount);
    }

    #[test]
    fn rejects_flags() {
        let mut d = slave(A, 0, None);
        d[40] = 0b10;
        rejects(endpoint(None, None), peer(), &d, Reject::Flags);
    }

    #[test]
    fn rejects_non_finite() {
        let nan = bytes(&message(Kind::SlaveState, A, 0, ME, &[0.0, f64::NAN, 0.0]), None);
        rejects(endpoint(None, None), peer(), &nan, Reject::NonFinite);
        let inf = bytes(&message(Kind::SlaveState, A, 0, ME, &[0.0, 0.0, f64::INFINITY]), Some(&key()));
        rejects(endpoint(Some(key()), None), peer(), &inf, Reject::NonFinite);
    }

    #[test]
    fn rejects_unauthenticated() {
        rejects(endpoint(Some(key()), None), peer(), &slave(A, 0, None), Reject::Unauthenticated);
    }

    #[test]
    fn rejects_bad_tag() {
        let mut d = slave(A, 0, Some(&key()));
        *d.last_mut().expect("tag") ^= 1;
        rejects(endpoint(Some(key()), None), peer(), &d, Reject::BadTag);
        let wrong_key = slave(A, 0, Some(&Key::new([8; 32])));
        rejects(endpoint(Some(key()), None), peer(), &wrong_key, Reject::BadTag);
        // A changed body under an intact tag.
        let mut d = slave(A, 0, Some(&key()));
        d[16] ^= 1;
        rejects(endpoint(Some(key()), None), peer(), &d, Reject::BadTag);
    }

    #[test]
    fn a_keyless_node_refuses_tagged_datagrams() {
        let tagged = slave(A, 0, Some(&key()));
        rejects(endpoint(None, None), peer(), &tagged, Reject::UnexpectedTag);
        // Whatever the tag protects: a valid one, or garbage behind the flag.
        let mut forged = tagged.clone();
        forged[44..52].copy_from_slice(&f64::NAN.to_le_bytes());
        rejects(endpoint(None, None), peer(), &forged, Reject::UnexpectedTag);
        let mut out = PollOutcome::default();
        out.absorb(endpoint(None, None).handle(0, peer(), &tagged));
        assert!(out.rejected.contains(Reject::UnexpectedTag) && !out.rejected.contains(Reject::BadTag));
    }

    #[test]
    fn rejects_implausible_positions_and_speeds() {
        let b = bounds();
        for (j, [lo, hi]) in b.q.iter().copied().enumerate() {
            for x in [lo - 1e-9, hi + 1e-9, 1e300, -1e300] {
                let mut q = [0.0; 3];
                q[j] = x;
                let d = bytes(&message(Kind::SlaveState, A, 0, ME, &q), None);
                rejects(endpoint(None, None), peer(), &d, Reject::Implausible);
            }
            // At the bound itself: plausible.
            let mut q = [0.0; 3];
            q[j] = hi;
            let d = bytes(&message(Kind::SlaveState, A, 0, ME, &q), None);
            assert!(endpoint(None, None).handle(0, peer(), &d).is_ok());
        }
        for v in [20.000001, -20.000001, 1e154] {
            let m =
                StateMessage::new(Kind::SlaveState, A, 0, 0, &[0.0; 3], &[0.0, v, 0.0]).expect("valid").echoing(ME, 0);
            rejects(endpoint(Some(key()), None), peer(), &bytes(&m, Some(&key())), Reject::Implausible);
        }
    }

    #[test]
    fn rejects_wrong_sender_before_anything_else() {
        rejects(endpoint(None, Some(peer())), stranger(), &slave(A, 0, None), Reject::WrongSender);
        rejects(endpoint(None, Some(peer())), stranger(), b"garbage", Reject::WrongSender);
        let mut e = endpoint(None, Some(peer()));
        assert!(e.handle(0, peer(), &slave(A, 0, None)).is_ok());
        // Without `accept_from`, any sender.
        assert!(endpoint(None, None).handle(0, stranger(), &slave(A, 0, None)).is_ok());
    }

    // -----------------------------------------------------------------------------------------
    // The order of the checks (PROTOCOL.md, "Checks").

    #[test]
    fn with_a_key_a_forged_datagram_is_a_bad_tag_whatever_it_holds() {
        let k = key();
        // A NaN, an absurd value, a wrong kind, joint count or flag, a new session, a jump:
        // each under a tag that no longer matches. All bad_tag, none read.
        let genuine = slave(A, 0, Some(&k));
        let edits: [(usize, &[u8]); 7] = [
            (44, &f64::NAN.to_le_bytes()),
            (44, &1e300f64.to_le_bytes()),
            (6, &[1]),
            (7, &[2]),
            (40, &[3]),
            (8, &B.to_le_bytes()),
            (16, &u64::MAX.to_le_bytes()),
        ];
        for (at, with) in edits {
            let mut d = genuine.clone();
            d[at..at + with.len()].copy_from_slice(with);
            rejects(endpoint(Some(k.clone()), None), peer(), &d, Reject::BadTag);
        }
        // An authentic NaN is a non-finite value; an authentic 1e300 is implausible.
        let nan = bytes(&message(Kind::SlaveState, A, 0, ME, &[f64::NAN, 0.0, 0.0]), Some(&k));
        rejects(endpoint(Some(k.clone()), None), peer(), &nan, Reject::NonFinite);
        let huge = bytes(&message(Kind::SlaveState, A, 0, ME, &[1e300, 0.0, 0.0]), Some(&k));
        rejects(endpoint(Some(k.clone()), None), peer(), &huge, Reject::Implausible);
    }

    #[test]
    fn kind_before_joint_count_before_flags_before_length_before_values() {
        let mut d = bytes(&message(Kind::MasterState, A, 0, ME, &[f64::NAN; 2]), None);
        d[40] = 4;
        rejects(endpoint(None, None), peer(), &d, Reject::Kind);
        d[6] = Kind::SlaveState as u8;
        rejects(endpoint(None, None), peer(), &d, Reject::JointCount);
        d[7] = 3;
        rejects(endpoint(None, None), peer(), &d, Reject::Flags);
        d[40] = 0;
        rejects(endpoint(None, None), peer(), &d, Reject::Length);
        let d = bytes(&message(Kind::SlaveState, A, 0, ME, &[f64::NAN, 1e300, 0.0]), None);
        rejects(endpoint(None, None), peer(), &d, Reject::NonFinite);
    }

    #[test]
    fn plausibility_before_session_before_sequence() {
        let k = key();
        let mut e = endpoint(Some(k.clone()), None);
        on_time(&mut e, &slave(A, 5, Some(&k))).expect("A opens");
        // Implausible and a replay, of an unknown session, of a replaced one: implausible.
        let huge = |session, seq| bytes(&message(Kind::SlaveState, session, seq, ME, &[1e300, 0.0, 0.0]), Some(&k));
        assert_eq!(e.handle(0, peer(), &huge(A, 3)), Err(Reject::Implausible));
        assert_eq!(e.handle(0, peer(), &huge(B, 0)), Err(Reject::Implausible));
        // An unproven session with an old sequence: the session is judged first.
        assert_eq!(e.handle(0, peer(), &slave_echoing(B, 1, 0, Some(&k))), Err(Reject::UnprovenSession));
        assert_eq!((e.rejections().implausible, e.rejections().unproven_session, e.rejections().total()), (2, 1, 3));
        assert_eq!(e.peer_session(), Some(A));
    }

    // -----------------------------------------------------------------------------------------
    // Sessions: the handshake, adoption, restarts, replays across runs.

    #[test]
    fn before_any_adoption_an_unproven_session_is_the_handshake() {
        let mut e = endpoint(None, None);
        let mut buf = [0u8; MAX_DATAGRAM];
        let sample = JointSample { q: Vector::<3>::zeros(), qd: Vector::<3>::zeros() };
        let sent = |e: &mut Peer, buf: &mut [u8; MAX_DATAGRAM]| {
            let t = e.transmit(&sample, 0, buf).expect("encodes");
            decode_with(&buf[..t.len], &Expect { auth: Auth::Plain, kind: None, joints: None }).expect("decodes")
        };
        assert_eq!(sent(&mut e, &mut buf).echo_session, 0, "nothing heard yet");
        // The peer has not heard this node yet (echo 0), or heard an earlier run of it.
        assert_eq!(e.handle(0, peer(), &slave_echoing(A, 0, 0, None)), Ok(Received::Handshake));
        assert_eq!(e.handle(P, peer(), &slave_echoing(A, 1, 0x5555, None)), Ok(Received::Handshake));
        // Heard, not used: this node now echoes A; no sample, no session, no rejection.
        assert_eq!(sent(&mut e, &mut buf).echo_session, A);
        assert_eq!((e.peer_session(), e.remote_timestamp_ns(), e.handshake()), (None, None, 2));
        let p = e.packet_summary();
        assert_eq!((p.received, p.handshake, p.rejected, p.peer_sessions_seen), (0, 2, 0, 0));
        // Once A echoes this node, it is adopted.
        assert_eq!(e.handle(2 * P, peer(), &slave(A, 2, None)), stream(Arrival::Fresh, Some(A)));
        assert_eq!((e.peer_session(), e.remote().q[0], e.echo().session), (Some(A), q_of(2), A));
        // From then on, A's datagrams need no echo (it may have heard someone else meanwhile).
        assert_eq!(e.handle(3 * P, peer(), &slave_echoing(A, 3, 0x5555, None)), stream(Arrival::Fresh, None));
        let p = e.packet_summary();
        assert_eq!((p.received, p.handshake, p.rejected, p.peer_sessions_seen), (2, 2, 0, 1));
    }

    #[test]
    fn the_handshake_echoes_the_newest_heard() {
        let mut e = endpoint(None, None);
        e.handle(0, peer(), &slave_echoing(A, 0, 0, None)).expect("handshake");
        e.handle(0, peer(), &slave_echoing(B, 0, 0, None)).expect("handshake");
        assert_eq!(e.echo().session, B);
        // Adopted: the echo stays the adopted session, whatever else is heard.
        e.handle(0, peer(), &slave(A, 1, None)).expect("A adopted");
        assert_eq!(e.handle(0, peer(), &slave_echoing(B, 1, 0, None)), Err(Reject::UnprovenSession));
        assert_eq!(e.echo().session, A);
    }

    #[test]
    fn the_echo_zero_proves_nothing() {
        // An endpoint whose own session were 0 (a node never picks it) adopts nothing by echo 0.
        let mut e = Peer::new(config(0, Kind::MasterState, None, None));
        assert_eq!(e.handle(0, peer(), &slave_echoing(A, 0, 0, None)), Ok(Received::Handshake));
        assert_eq!(e.peer_session(), None);
    }

    /// Datagrams on their way: (arrival tick, bytes).
    type InFlight = Vec<(u64, Vec<u8>)>;

    #[test]
    fn two_endpoints_adopt_each_other_in_one_round_trip() {
        // A master (ME) and a slave (A) on a link with a one-way delay of `d` ticks, starting
        // together; each sends every tick. In flight: (arrival tick, bytes).
        for key in [None, Some(key())] {
            let d = 5u64;
            let mut m = endpoint(key.clone(), None);
            let mut s = Peer::new(config(A, Kind::SlaveState, key.clone(), None));
            let sample = JointSample { q: Vector::<3>::new(0.1, 0.1, -0.1), qd: Vector::<3>::zeros() };
            let (mut to_m, mut to_s) = (InFlight::new(), InFlight::new());
            let (mut m_first, mut s_first) = (None, None);
            let mut buf = [0u8; MAX_DATAGRAM];
            for k in 0..40u64 {
                for (e, inbox, first) in [(&mut m, &mut to_m, &mut m_first), (&mut s, &mut to_s, &mut s_first)] {
                    for (_, bytes) in inbox.iter().filter(|(at, _)| *at == k) {
                        let r = e.handle(k * P, peer(), bytes).expect("no rejection in a clean handshake");
                        if r.is_fresh() && first.is_none() {
                            *first = Some(k);
                        }
                    }
                }
                let t = m.transmit(&sample, k * P, &mut buf).expect("encodes");
                to_s.push((k + d, buf[..t.len].to_vec()));
                let t = s.transmit(&sample, k * P, &mut buf).expect("encodes");
                to_m.push((k + d, buf[..t.len].to_vec()));
            }
            // Each hears the other at tick d and echoes it from tick d on; that echo arrives
            // at 2d: one round trip, for both.
            assert_eq!((m_first, s_first), (Some(2 * d), Some(2 * d)), "keyed: {}", key.is_some());
            assert_eq!((m.peer_session(), s.peer_session()), (Some(A), Some(ME)));
            // Handshake datagrams: those that arrived in ticks d .. 2d - 1.
            assert_eq!((m.handshake(), s.handshake()), (d, d));
            assert_eq!((m.rejections().total(), s.rejections().total()), (0, 0));
        }
    }

    #[test]
    fn a_restarted_peer_is_adopted_again_in_one_round_trip() {
        // Master (ME) and slave (A) linked with a one-way delay of d ticks; at tick 100 the slave
        // process is replaced by a fresh one (session B) that starts sending at tick 110. The
        // old slave's last datagrams are still in flight when the new one starts.
        let k = key();
        let d = 5u64;
        let slave_endpoint = |session| Peer::new(config(session, Kind::SlaveState, Some(k.clone()), None));
        let mut m = endpoint(Some(k.clone()), None);
        let mut s = slave_endpoint(A);
        let sample = JointSample { q: Vector::<3>::new(0.1, 0.1, -0.1), qd: Vector::<3>::zeros() };
        let (mut to_m, mut to_s) = (InFlight::new(), InFlight::new());
        let mut buf = [0u8; MAX_DATAGRAM];
        let (mut m_fresh_from_b, mut s2_first) = (None, None);
        for t in 0..200u64 {
            if t == 100 {
                s = slave_endpoint(B);
                // What the old slave sent is still on its way; what was on its way to it is lost.
                to_s.retain(|(at, _)| *at < t);
            }
            for (_, bytes) in to_m.iter().filter(|(at, _)| *at == t) {
                if let Ok(r) = m.handle(t * P, peer(), bytes) {
                    if r.new_session() == Some(B) {
                        m_fresh_from_b = Some(t);
                    }
                }
            }
            if !(100..110).contains(&t) {
                for (_, bytes) in to_s.iter().filter(|(at, _)| *at == t) {
                    let r = s.handle(t * P, peer(), bytes).expect("the slave refuses nothing");
                    if t > 100 && r.is_fresh() && s2_first.is_none() {
                        s2_first = Some(t);
                    }
                }
                let tx = s.transmit(&sample, t * P, &mut buf).expect("encodes");
                to_m.push((t + d, buf[..tx.len].to_vec()));
            }
            let tx = m.transmit(&sample, t * P, &mut buf).expect("encodes");
            to_s.push((t + d, buf[..tx.len].to_vec()));
        }
        // The new slave hears the master at 110 (sending from then on, echoing it from 110 on):
        // the master adopts it at 110 + d and echoes it; that reaches the new slave at 110 + 2d.
        assert_eq!((m_fresh_from_b, s2_first), (Some(110 + d), Some(110 + 2 * d)));
        assert_eq!((m.peer_session(), s.peer_session(), m.echo().session), (Some(B), Some(ME), B));
        let p = m.packet_summary();
        assert_eq!((p.peer_sessions_seen, p.rejected, p.handshake), (2, 0, d));
        // The new slave: handshake from 110 until the master's echo of it arrived.
        assert_eq!((s.handshake(), s.rejections().total()), (2 * d, 0));
    }

    #[test]
    fn after_adoption_an_unproven_session_is_refused() {
        let mut e = endpoint(None, None);
        on_time(&mut e, &slave(A, 0, None)).expect("A opens");
        // A spoofed restart that cannot know this node's session (echo 0, or a guess).
        for echo in [0, 0x5555, A] {
            assert_eq!(e.handle(P, peer(), &slave_echoing(B, 0, echo, None)), Err(Reject::UnprovenSession));
        }
        assert_eq!(e.peer_session(), Some(A));
        assert_eq!(e.rejections().unproven_session, 3);
        // A keeps going.
        assert_eq!(on_time(&mut e, &slave(A, 1, None)), stream(Arrival::Fresh, None));
        assert_eq!(e.remote().q[0], q_of(1));
    }

    #[test]
    fn a_recording_of_an_earlier_run_is_refused_across_restarts() {
        // Run 1: this node was session ME; the peer A's datagrams (keyed) echo ME. Recorded.
        let k = key();
        let recording: Vec<Vec<u8>> = (0..50).map(|s| slave(A, s, Some(&k))).collect();
        // Run 2, a fresh process: a new session of this node, a live peer B.
        const ME2: u64 = 0xbbbb;
        let mut e = Peer::new(config(ME2, Kind::MasterState, Some(k.clone()), None));
        // Replayed before the live peer is adopted: heard, not adopted.
        assert_eq!(e.handle(0, peer(), &recording[0]), Ok(Received::Handshake));
        let live = |s| slave_echoing(B, s, ME2, Some(&k));
        assert_eq!(on_time(&mut e, &live(0)), stream(Arrival::Fresh, Some(B)));
        // Replayed after: refused, every one.
        for d in &recording {
            assert_eq!(e.handle(P, peer(), d), Err(Reject::UnprovenSession));
        }
        assert_eq!(on_time(&mut e, &live(1)), stream(Arrival::Fresh, None));
        assert_eq!((e.peer_session(), e.rejections().unproven_session), (Some(B), 50));
        assert_eq!(e.remote().q[0], q_of(1));
        assert_eq!(e.packet_summary().peer_sessions_seen, 1);
    }

    #[test]
    fn a_restart_needs_a_verified_datagram() {
        let k = key();
        let mut e = endpoint(Some(k.clone()), None);
        e.handle(0, peer(), &slave(A, 0, Some(&k))).expect("A opens");
        let mut forged = slave(B, 0, Some(&k));
        forged[50] ^= 0x10;
        assert_eq!(e.handle(1, peer(), &forged), Err(Reject::BadTag));
        assert_eq!(e.peer_session(), Some(A));
        assert_eq!(e.packet_summary().peer_sessions_seen, 1);
    }

    #[test]
    fn peer_restart_replaces_the_session_and_carries_the_counts() {
        let k = key();
        let mut e = endpoint(Some(k.clone()), None);
        let first = e.handle(0, peer(), &slave(A, 0, Some(&k))).expect("A opens");
        assert_eq!(first.new_session(), Some(A));
        for s in [1, 2, 4, 5, 10] {
            assert_eq!(e.handle(s * P, peer(), &slave(A, s, Some(&k))).expect("A").new_session(), None);
        }
        // The restarted peer, before it heard this node: refused (and not heard: this node keeps
        // echoing A until B proves itself).
        assert_eq!(e.handle(20 * P, peer(), &slave_echoing(B, 0, 0, Some(&k))), Err(Reject::UnprovenSession));
        assert_eq!(e.echo().session, A);
        // Echoing this node's first challenge (0, before A) proves nothing any more: A was
        // adopted since.
        assert_eq!(e.handle(20 * P, peer(), &slave(B, 0, Some(&k))), Err(Reject::UnprovenSession));
        // Echoing the current one (1) it is adopted. It counts from 0 again: not a replay, since
        // the session is new.
        assert_eq!(e.challenge(), 1);
        let restart = e.handle(21 * P, peer(), &slave_proving(B, 1, 1, Some(&k)));
        assert_eq!(restart, stream(Arrival::Fresh, Some(B)));
        assert_eq!((e.peer_session(), e.echo().session), (Some(B), B));
        assert_eq!(e.remote().q[0], q_of(1));
        assert_eq!(e.remote_timestamp_ns(), Some(P));
        assert_eq!(e.remote_received_ns(), Some(21 * P));
        e.handle(22 * P, peer(), &slave(B, 2, Some(&k))).expect("B");
        let p = e.packet_summary();
        // A: 6 received, 5 lost (3, 6..=9); B: 2 received.
        assert_eq!((p.received, p.lost, p.peer_sessions_seen, p.rejected), (8, 5, 2, 2));
        assert_eq!(e.challenge(), 2);
        // Its sequence window is B's alone.
        assert_eq!(e.success_rate_last_100(), 1.0);
        // A's datagrams still in flight (they echo this node too): refused as old_session.
        assert_eq!(e.handle(23 * P, peer(), &slave(A, 11, Some(&k))), Err(Reject::OldSession));
        assert_eq!(e.peer_session(), Some(B));
    }

    #[test]
    fn a_replaced_session_is_never_adopted_again_however_many_restarts_ago() {
        for key in [None, Some(key())] {
            let k = key.as_ref();
            let mut e = endpoint(key.clone(), None);
            // 18 peer sessions, 100..=117, each adopted on the challenge of its time (i), then
            // streaming echoing the challenge after its adoption (i + 1), as a real peer does.
            let mut last = Vec::new();
            for (i, s) in (100..=117u64).enumerate() {
                let i = i as u32;
                let t = 10 * i as u64 * P;
                assert_eq!(e.handle(t, peer(), &slave_proving(s, 0, i, k)), stream(Arrival::Fresh, Some(s)));
                for seq in 1..=3 {
                    let d = slave_proving(s, seq, i + 1, k);
                    assert!(e.handle(t + seq * P, peer(), &d).expect("streams").is_fresh());
                    last.push(d);
                }
            }
            assert_eq!((e.peer_session(), e.challenge()), (Some(117), 18));
            // The ring holds 101..=116: their datagrams are counted as old_session. Those of 100,
            // fallen out of it, echo a challenge long gone: unproven_session, never a restart.
            assert_eq!(e.handle(200 * P, peer(), &last[3]), Err(Reject::OldSession), "session 101");
            for d in &last[..3] {
                assert_eq!(e.handle(200 * P, peer(), d), Err(Reject::UnprovenSession), "session 100");
            }
            // Nor with the challenge of any earlier adoption.
            for c in 0..18 {
                assert_eq!(e.handle(200 * P, peer(), &slave_proving(100, 9, c, k)), Err(Reject::UnprovenSession));
            }
            assert_eq!(e.peer_session(), Some(117), "the live session is kept");
            assert!(e.handle(200 * P, peer(), &slave_proving(117, 4, 18, k)).expect("live").is_fresh());
            assert_eq!(e.packet_summary().peer_sessions_seen, 18);
        }
    }

    // -----------------------------------------------------------------------------------------
    // Sequence numbers: anti-replay, jumps, the window.

    #[test]
    fn rejects_replay_when_keyed() {
        let k = key();
        let mut e = endpoint(Some(k.clone()), None);
        for s in [3, 5] {
            assert!(on_time(&mut e, &slave(A, s, Some(&k))).expect("accepted").is_fresh());
        }
        // The same datagram again, and an older one: both refused, the remote sample unchanged.
        assert_eq!(e.handle(6 * P, peer(), &slave(A, 5, Some(&k))), Err(Reject::Replay));
        assert_eq!(e.handle(7 * P, peer(), &slave(A, 4, Some(&k))), Err(Reject::Replay));
        assert_eq!(e.rejections().replay, 2);
        assert_eq!(e.rejections().total(), 2);
        assert_eq!(e.remote().q[0], q_of(5));
        let p = e.packet_summary();
        assert_eq!((p.received, p.duplicate, p.reordered, p.lost), (2, 0, 0, 1));
        assert!(p.authenticated);
    }

    #[test]
    fn a_sequence_far_ahead_is_refused_not_adopted() {
        for key in [None, Some(key())] {
            let k = key.as_ref();
            let mut e = endpoint(key.clone(), None);
            on_time(&mut e, &slave(A, 100, k)).expect("A opens at 100");
            // One spoofed datagram of the live session, sequence u64::MAX: refused, and the
            // stream goes on.
            assert_eq!(e.handle(100 * P, peer(), &slave(A, u64::MAX, k)), Err(Reject::SequenceJump));
            assert_eq!(on_time(&mut e, &slave(A, 101, k)), stream(Arrival::Fresh, None));
            // The allowance: 2 per whole tick since the newest arrived, plus the slack.
            let t = 101 * P;
            let edge = 101 + SEQUENCE_SLACK;
            assert_eq!(e.handle(t, peer(), &slave(A, edge + 1, k)), Err(Reject::SequenceJump));
            assert_eq!(e.handle(t + P - 1, peer(), &slave(A, edge + 1, k)), Err(Reject::SequenceJump));
            assert_eq!(e.handle(t + P, peer(), &slave(A, edge + 2, k)), stream(Arrival::Fresh, None));
            // After an outage of 1 s (500 ticks), a jump of 1000 is taken; 1065 is not.
            let newest = edge + 2;
            let t = t + P + 500 * P;
            assert_eq!(
                e.handle(t, peer(), &slave(A, newest + 1000 + SEQUENCE_SLACK + 1, k)),
                Err(Reject::SequenceJump)
            );
            assert_eq!(e.handle(t, peer(), &slave(A, newest + 1000, k)), stream(Arrival::Fresh, None));
            assert_eq!(e.rejections().sequence_jump, 4);
            assert_eq!(e.rejections().total(), 4);
        }
    }

    #[test]
    fn plain_mode_cannot_be_locked_by_one_spoofed_datagram() {
        let mut e = endpoint(None, None);
        for s in 0..10 {
            on_time(&mut e, &slave(A, s, None)).expect("A");
        }
        // A spoofer off the path knows neither session id: a new session is unproven; with the
        // live session (learnt somehow), sequence u64::MAX is a jump.
        assert_eq!(e.handle(10 * P, peer(), &slave_echoing(B, u64::MAX, 0, None)), Err(Reject::UnprovenSession));
        assert_eq!(e.handle(10 * P, peer(), &slave(A, u64::MAX, None)), Err(Reject::SequenceJump));
        for s in 10..20 {
            assert!(on_time(&mut e, &slave(A, s, None)).expect("A goes on").is_fresh());
        }
        assert_eq!((e.peer_session(), e.remote().q[0]), (Some(A), q_of(19)));
        let p = e.packet_summary();
        assert_eq!((p.received, p.lost, p.rejected), (20, 0, 2));
    }

    #[test]
    fn one_absurd_value_is_refused_and_the_stream_goes_on() {
        // Absurd values: live session, next sequence, valid tag, q = 1e300.
        let k = key();
        let mut e = endpoint(Some(k.clone()), None);
        for s in 0..10 {
            on_time(&mut e, &slave(A, s, Some(&k))).expect("A");
        }
        let huge = bytes(&message(Kind::SlaveState, A, 10, ME, &[1e300, 0.0, 0.0]), Some(&k));
        assert_eq!(e.handle(10 * P, peer(), &huge), Err(Reject::Implausible));
        assert_eq!(e.remote().q[0], q_of(9), "not used");
        // The genuine datagram with that sequence is still taken (the refused one left no trace).
        assert_eq!(on_time(&mut e, &slave(A, 10, Some(&k))), stream(Arrival::Fresh, None));
        let p = e.packet_summary();
        assert_eq!((p.received, p.lost, p.rejected, p.rejected_by_reason.implausible), (11, 0, 1, 1));
    }

    #[test]
    fn reordered_datagrams_are_counted_not_used() {
        let mut e = endpoint(None, None);
        e.handle(0, peer(), &slave(A, 0, None)).expect("0");
        e.handle(1, peer(), &slave(A, 2, None)).expect("2");
        assert_eq!(e.packet_summary().lost, 1);
        let late = e.handle(2, peer(), &slave(A, 1, None)).expect("1, overtaken");
        assert_eq!(late, Received::Stream { arrival: Arrival::Reordered, new_session: None });
        assert!(!late.is_fresh());
        assert_eq!(e.remote().q[0], q_of(2));
        assert_eq!(e.remote_timestamp_ns(), Some(2 * P));
        assert_eq!(e.remote_received_ns(), Some(1));
        let p = e.packet_summary();
        assert_eq!((p.received, p.reordered, p.lost, p.duplicate, p.rejected), (3, 1, 0, 0, 0));
    }

    #[test]
    fn gaps_are_counted_as_lost() {
        let mut e = endpoint(None, None);
        for s in [10, 11, 15, 16, 20] {
            on_time(&mut e, &slave(A, s, None)).expect("accepted");
        }
        let p = e.packet_summary();
        assert_eq!((p.received, p.lost), (5, 6));
        assert!((e.success_rate_last_100() - 5.0 / 11.0).abs() < 1e-12);
    }

    #[test]
    fn duplicates_are_counted_when_unkeyed() {
        let mut e = endpoint(None, None);
        let d = slave(A, 0, None);
        assert!(e.handle(0, peer(), &d).expect("first").is_fresh());
        let again = e.handle(1, peer(), &d).expect("a duplicate is not a rejection without a key");
        assert_eq!(again, Received::Stream { arrival: Arrival::Duplicate, new_session: None });
        let p = e.packet_summary();
        assert_eq!((p.received, p.duplicate, p.rejected), (1, 1, 0));
        assert!(!p.authenticated);
    }

    #[test]
    fn fresh_only_when_a_newer_sample_was_accepted() {
        let mut e = endpoint(None, Some(peer()));
        let tick = |e: &mut Endpoint<3>, datagrams: &[(SocketAddr, Vec<u8>)]| {
            let mut out = PollOutcome::default();
            for (from, d) in datagrams {
                out.absorb(e.handle(0, *from, d));
            }
            out
        };
        assert_eq!(tick(&mut e, &[]), PollOutcome::default());
        let out = tick(&mut e, &[(peer(), slave(A, 5, None)), (stranger(), slave(A, 9, None))]);
        let mut wrong_sender = RejectSet::default();
        wrong_sender.insert(Reject::WrongSender);
        assert_eq!(
            out,
            PollOutcome {
                fresh: true,
                last_reject: Some(Reject::WrongSender),
                rejected: wrong_sender,
                new_session: Some(A)
            }
        );
        // Rejected, duplicate and reordered datagrams do not feed the watchdog.
        let out = tick(&mut e, &[(peer(), slave(A, 5, None)), (peer(), slave(A, 3, None)), (peer(), b"x".to_vec())]);
        assert_eq!((out.fresh, out.last_reject, out.new_session), (false, Some(Reject::Length), None));
        assert!(out.rejected.contains(Reject::Length) && !out.rejected.contains(Reject::WrongSender));
        let out = tick(&mut e, &[(peer(), slave(A, 4, None)), (peer(), slave(A, 6, None))]);
        assert_eq!(
            out,
            PollOutcome { fresh: true, last_reject: None, rejected: RejectSet::default(), new_session: None }
        );
        assert!(out.rejected.is_empty());
        assert_eq!(e.remote().q[0], q_of(6));
    }

    #[test]
    fn transmit_numbers_encodes_tags_and_echoes() {
        let k = key();
        let mut e = endpoint(Some(k.clone()), None);
        let sample = JointSample { q: Vector::<3>::new(0.1, 0.2, 0.3), qd: Vector::<3>::new(-1.0, 0.0, 1.0) };
        let mut buf = [0u8; MAX_DATAGRAM];
        for seq in 0..3 {
            if seq == 2 {
                e.handle(0, peer(), &slave(A, 0, Some(&k))).expect("A adopted");
            }
            let t = e.transmit(&sample, 1000 + seq, &mut buf).expect("encodes");
            assert_eq!(t, Transmit { destination: peer(), len: 116 });
            let msg = decode_authenticated(&buf[..t.len], &k).expect("verifies");
            assert_eq!(
                (msg.kind, msg.session_id, msg.sequence, msg.timestamp_ns, msg.echo_session),
                (Kind::MasterState, ME, seq, 1000 + seq, if seq == 2 { A } else { 0 })
            );
            // This node's challenge: 1 once it adopted A; A's (0, as A's datagram carried it).
            assert_eq!((msg.challenge, msg.echo_challenge), (if seq == 2 { 1 } else { 0 }, 0));
            assert_eq!((msg.q(), msg.qd()), (&[0.1, 0.2, 0.3][..], &[-1.0, 0.0, 1.0][..]));
            e.o.record_send(seq != 1);
        }
        assert_eq!(e.o.next_sequence(), 3);
        // A buffer too small: a send error; the sequence number is used up, as a lost datagram.
        assert_eq!(e.transmit(&sample, 0, &mut [0u8; 115]), None);
        assert_eq!(e.o.next_sequence(), 4);
        let p = e.packet_summary();
        assert_eq!((p.sent, p.send_errors), (2, 2));
        // Unkeyed: 100 bytes, no tag.
        let mut plain = endpoint(None, None);
        let t = plain.transmit(&sample, 0, &mut buf).expect("encodes");
        assert_eq!(t.len, 100);
        assert!(decode_with(&buf[..t.len], &Expect { auth: Auth::Plain, kind: None, joints: None }).is_ok());
    }

    #[test]
    fn rejection_counters_are_named_as_the_reasons() {
        let mut r = Rejections::default();
        for (i, reason) in Reject::ALL.into_iter().enumerate() {
            for _ in 0..=i {
                r.count(reason);
            }
        }
        let json = serde_json::to_value(r).expect("serializes");
        let map = json.as_object().expect("a map");
        assert_eq!(map.len(), Reject::ALL.len());
        for (i, reason) in Reject::ALL.into_iter().enumerate() {
            assert_eq!(map[reason.as_str()], i as u64 + 1, "{reason:?}");
            assert_eq!(r.get(reason), i as u64 + 1);
        }
        assert_eq!(r.total(), (1..=Reject::ALL.len() as u64).sum::<u64>());
        assert_eq!(serde_json::from_value::<Rejections>(json).expect("deserializes"), r);
        // The set of reasons holds each apart.
        let mut set = RejectSet::default();
        for reason in Reject::ALL {
            assert!(!set.contains(reason));
            set.insert(reason);
            assert!(set.contains(reason));
        }
        // A file written before the new counters existed reads them as 0.
        let old: Rejections = serde_json::from_str(r#"{"length": 2, "bad_tag": 1}"#).expect("reads");
        assert_eq!((old.length, old.bad_tag, old.implausible, old.total()), (2, 1, 0, 3));
    }
}
