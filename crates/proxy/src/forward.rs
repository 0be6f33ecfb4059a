//! The proxy's forwarding as a sans-I/O state machine, after quinn-proto: time and bytes in,
//! datagrams out, the caller told when to wake. Nothing here reads a clock, touches a socket or
//! spawns a thread; [`crate::run`] is the I/O shell that moves bytes between sockets and a
//! [`Forwarder`]'s parts.
//!
//! - [`Forwarder::handle`] takes a datagram, where it came from and the instant it arrived. In
//!   this order, each step refusing what fails it (counted, nothing else read or changed): the
//!   source must be the direction's node ([`Refusal::Source`]); with a key the datagram must
//!   verify under it ([`Refusal::BadTag`], `teleop_wire::decode_authenticated`); without a key
//!   its header must be readable ([`Refusal::UnparsedHeader`]: what the proxy cannot time it
//!   cannot delay as promised). Then it maps the sender's timestamp onto the proxy's clock
//!   ([`SendTimeMap`]: by the session's estimate, or at arrival, never refused), applies the
//!   direction's [`ImpairmentRule`] (which draws only for datagrams that got this far) and
//!   queues the copies for release at `release_time_ns(T, t_send, arrival) + jitter` (ns: exact
//!   for a constant delay, else `ceil(release_time(..)) max arrival`).
//! - [`Forwarder::poll_timeout`] is the next release instant; [`Forwarder::poll_release`] hands
//!   out the earliest datagram due (release time, then arrival order, across both directions).
//! - [`Forwarder::on_sent`] / [`Forwarder::on_send_failed`] record what became of a release: the
//!   release error, the applied delay minus the profile, and the `packets.csv` entry.
//!
//! Guarantee: after warm-up (the release queue's slab has grown to the number of datagrams in
//! flight, [`QUEUE_CAPACITY`] reserved up front) none of these allocates.
//!
//! The real proxy runs the parts on three threads ([`Forwarder::into_parts`]): each receiver owns
//! its direction's [`Ingress`], the [`ReleaseQueue`] is shared under a mutex, and the scheduler
//! owns the [`Egress`].

use std::io::Write;
use std::net::SocketAddr;

use teleop_core::delay::{release_time_ns, DelayProfile};
use teleop_rt::Histogram;
use teleop_wire::{decode_authenticated, peek_header, Key, MAX_DATAGRAM};

use crate::impair::{ImpairmentRule, Impairments, Verdict};
pub use crate::send_time::{Mapped, MappedBy, SendTimeMap};
use crate::summary::DirectionSummary;

/// Slots reserved in the release queue up front: enough for 0.6 s of both directions at 500 Hz
/// with every datagram duplicated, several times over.
pub const QUEUE_CAPACITY: usize = 8192;

/// A direction through the proxy.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Direction {
    /// What the master sends, to the slave.
    MasterToSlave = 0,
    /// What the slave sends, to the master.
    SlaveToMaster = 1,
}

impl Direction {
    /// Both directions, in index order.
    pub const BOTH: [Direction; 2] = [Direction::MasterToSlave, Direction::SlaveToMaster];

    /// The short name in `packets.csv` and thread names.
    pub fn as_str(self) -> &'static str {
        match self {
            Direction::MasterToSlave => "m2s",
            Direction::SlaveToMaster => "s2m",
        }
    }

    /// The seed of this direction's impairment rule, derived from the run's `--seed` (so the two
    /// directions draw independent sequences).
    pub fn impairment_seed(self, seed: u64) -> u64 {
        seed ^ (self as u64 + 1).wrapping_mul(0xa076_1d64_78bd_642f)
    }

    fn index(self) -> usize {
        self as usize
    }
}

/// A datagram on its way through the proxy: its bytes (unchanged) and the numbers the packet log
/// needs.
#[derive(Debug, Clone, Copy)]
pub struct Release {
    pub direction: Direction,
    /// The header's sequence number.
    pub seq: u64,
    /// When it arrived (ns, proxy clock).
    pub arrival_ns: u64,
    /// When it was sent, mapped onto the proxy clock (ns).
    pub t_send_ns: u64,
    /// When it is to be released (ns, proxy clock).
    pub release_ns: u64,
    len: usize,
    bytes: [u8; MAX_DATAGRAM],
}

impl Release {
    /// The datagram, as it arrived.
    pub fn bytes(&self) -> &[u8] {
        &self.bytes[..self.len]
    }
}

/// What one direction's ingress has counted.
#[derive(Debug, Default, Clone, Copy, PartialEq, Eq)]
pub struct IngressCounts {
    /// Every datagram read from the socket, refused ones included.
    pub received: u64,
    /// Dropped by the impairment rule.
    pub dropped: u64,
    /// Datagrams queued twice.
    pub duplicated: u64,
    /// Refused: without a key, a header that could not be read ([`Refusal::UnparsedHeader`]).
    pub unparsed: u64,
    /// Refused: from another address than the direction's node ([`Refusal::Source`]).
    pub refused_source: u64,
    /// Refused: did not verify under the key ([`Refusal::BadTag`]).
    pub bad_tag: u64,
    /// Mapped at arrival, for any reason ([`MappedBy`] other than the estimate).
    pub mapped_on_arrival: u64,
    /// Of those, because its session was in probation.
    pub probation: u64,
    /// Of those, because its session was not tracked (both slots held by live sessions).
    pub untracked_session: u64,
    /// Of those, because its timestamp was implausible (not admitted to the estimate).
    pub implausible_timestamp: u64,
}

impl IngressCounts {
    fn mapped(&mut self, by: MappedBy) {
        let counter = match by {
            MappedBy::Estimate => return,
            MappedBy::Probation => &mut self.probation,
            MappedBy::Untracked => &mut self.untracked_session,
            MappedBy::Implausible => &mut self.implausible_timestamp,
        };
        *counter += 1;
        self.mapped_on_arrival += 1;
    }
}

/// Why an [`Ingress`] refused a datagram. A refused datagram is not forwarded and changes no
/// state but its counter.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Refusal {
    /// It came from another address than the direction's node (`--master` / `--slave`, or
    /// `--accept-master-from` / `--accept-slave-from`).
    Source = 0,
    /// A key is configured and the datagram does not verify under it: any error of
    /// `teleop_wire::decode_authenticated` (no tag, a wrong tag, or not a datagram at all).
    BadTag = 1,
    /// No key is configured and its header cannot be read (shorter than a header, or without
    /// the magic): the proxy cannot time it.
    UnparsedHeader = 2,
}

impl Refusal {
    /// Every reason, in counter order.
    pub const ALL: [Refusal; 3] = [Refusal::Source, Refusal::BadTag, Refusal::UnparsedHeader];

    /// The counter's name in `summary.json`.
    pub fn as_str(self) -> &'static str {
        match self {
            Refusal::Source => "refused_source",
            Refusal::BadTag => "bad_tag",
            Refusal::UnparsedHeader => "unparsed_header",
        }
    }
}

/// What [`Ingress::handle`] made of a datagram.
// Boxing the admitted datagram would allocate once per datagram (the receivers allocate nothing
// after warm-up); it is moved once, into the queue.
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone, Copy)]
pub enum Ingested {
    /// To be queued.
    Admitted(Admitted),
    /// Dropped by the impairment rule.
    Dropped,
    /// Refused, for this reason.
    Refused(Refusal),
}

/// `from` is `node`: same port, same address (an IPv4-mapped IPv6 address is its IPv4 address).
fn is_from(from: SocketAddr, node: SocketAddr) -> bool {
    from.port() == node.port() && from.ip().to_canonical() == node.ip().to_canonical()
}

/// A datagram admitted by the impairment rule: its release and how many copies to queue (1 or 2).
#[derive(Debug, Clone, Copy)]
pub struct Admitted {
    pub release: Release,
    pub copies: u8,
    /// How its send time was found.
    pub mapped_by: MappedBy,
}

/// One direction's receiving side: the accepted source, the key, the send-time mapping, the
/// impairment rule, the delay profile and the counters. Owned by that direction's receiver thread
/// in the real proxy.
#[derive(Debug, Clone)]
pub struct Ingress {
    direction: Direction,
    source: SocketAddr,
    key: Option<Key>,
    profile: DelayProfile,
    rule: ImpairmentRule,
    map: SendTimeMap,
    counts: IngressCounts,
}

impl Ingress {
    /// The impairment rule is seeded from `seed` ([`Direction::impairment_seed`]). With `key`,
    /// only datagrams that verify under it are forwarded.
    pub fn new(direction: Direction, settings: DirectionSettings, seed: u64, key: Option<Key>) -> Self {
        Ingress {
            direction,
            source: settings.source,
            key,
            profile: settings.profile,
            rule: ImpairmentRule::new(settings.impairments, direction.impairment_seed(seed)),
            map: SendTimeMap::default(),
            counts: IngressCounts::default(),
        }
    }

    pub fn direction(&self) -> Direction {
        self.direction
    }

    pub fn counts(&self) -> IngressCounts {
        self.counts
    }

    /// Check the source, verify the tag (with a key), map the send time, impair and compute the
    /// release of a datagram from `from` that arrived at `arrival_ns` (the order of the module
    /// documentation). Bytes beyond [`MAX_DATAGRAM`] are cut, as a receive into a buffer of that
    /// size cuts them.
    pub fn handle(&mut self, arrival_ns: u64, from: SocketAddr, bytes: &[u8]) -> Ingested {
        let bytes = &bytes[..bytes.len().min(MAX_DATAGRAM)];
        self.counts.received += 1;
        if !is_from(from, self.source) {
            return self.refuse(Refusal::Source);
        }
        if self.key.as_ref().is_some_and(|key| decode_authenticated(bytes, key).is_err()) {
            return self.refuse(Refusal::BadTag);
        }
        let Some(h) = peek_header(bytes) else {
            return self.refuse(Refusal::UnparsedHeader);
        };
        let mapped = self.map.map(h.session_id, h.timestamp_ns, arrival_ns);
        self.counts.mapped(mapped.by);
        let (seq, t_send_ns) = (h.sequence, mapped.t_send_ns);
        let (copies, extra_ns) = match self.rule.on_datagram() {
            Verdict::Drop => {
                self.counts.dropped += 1;
                return Ingested::Dropped;
            }
            Verdict::Forward { copies, extra_ns } => (copies, extra_ns),
        };
        let release_ns = release_time_ns(&self.profile, t_send_ns, arrival_ns) + extra_ns;
        let mut release = Release {
            direction: self.direction,
            seq,
            arrival_ns,
            t_send_ns,
            release_ns,
            len: bytes.len(),
            bytes: [0; MAX_DATAGRAM],
        };
        release.bytes[..bytes.len()].copy_from_slice(bytes);
        self.counts.duplicated += u64::from(copies > 1);
        Ingested::Admitted(Admitted { release, copies, mapped_by: mapped.by })
    }

    fn refuse(&mut self, why: Refusal) -> Ingested {
        let counter = match why {
            Refusal::Source => &mut self.counts.refused_source,
            Refusal::BadTag => &mut self.counts.bad_tag,
            Refusal::UnparsedHeader => &mut self.counts.unparsed,
        };
        *counter += 1;
        Ingested::Refused(why)
    }
}

/// Datagrams ordered by release time, then by arrival (a min-heap of keys over a slab of
/// fixed-size entries with a free list, so a push after warm-up does not allocate). One queue for
/// both directions.
#[derive(Debug)]
pub struct ReleaseQueue {
    heap: std::collections::BinaryHeap<std::cmp::Reverse<(u64, u64, usize)>>,
    slots: Vec<Option<Release>>,
    free: Vec<usize>,
    order: u64,
}

impl ReleaseQueue {
    pub fn with_capacity(n: usize) -> Self {
        ReleaseQueue {
            heap: std::collections::BinaryHeap::with_capacity(n),
            slots: Vec::with_capacity(n),
            free: Vec::with_capacity(n),
            order: 0,
        }
    }

    /// Queue one datagram; `true` if it is now the earliest release (strictly earlier than every
    /// datagram queued before: the scheduler must be woken).
    pub fn push(&mut self, release: Release) -> bool {
        let earliest = self.next_release().is_none_or(|b| release.release_ns < b);
        let idx = match self.free.pop() {
            Some(i) => {
                self.slots[i] = Some(release);
                i
            }
            None => {
                self.slots.push(Some(release));
                self.slots.len() - 1
            }
        };
        self.heap.push(std::cmp::Reverse((release.release_ns, self.order, idx)));
        self.order += 1;
        earliest
    }

    /// Queue every copy of an admitted datagram; `true` if it is now the earliest release.
    pub fn push_admitted(&mut self, a: &Admitted) -> bool {
        let mut earliest = false;
        for _ in 0..a.copies {
            earliest |= self.push(a.release);
        }
        earliest
    }

    /// The earliest release instant.
    pub fn next_release(&self) -> Option<u64> {
        self.heap.peek().map(|std::cmp::Reverse((r, _, _))| *r)
    }

    /// The earliest datagram if its release time is `<= now_ns`.
    pub fn pop_due(&mut self, now_ns: u64) -> Option<Release> {
        let &std::cmp::Reverse((r, _, idx)) = self.heap.peek()?;
        if r > now_ns {
            return None;
        }
        self.heap.pop();
        self.free.push(idx);
        self.slots[idx].take()
    }

    pub fn len(&self) -> usize {
        self.heap.len()
    }

    pub fn is_empty(&self) -> bool {
        self.heap.is_empty()
    }
}

/// One line of `packets.csv`: a datagram that was sent.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct PacketLog {
    pub direction: Direction,
    pub seq: u64,
    pub arrival_ns: u64,
    pub t_send_ns: u64,
    pub scheduled_ns: u64,
    pub actual_ns: u64,
    /// `T(actual)` (ns).
    pub profile_delay_ns: u64,
}

/// How a column of `packets.csv` is read from a [`PacketLog`] and written.
#[derive(Debug, Clone, Copy)]
pub enum PacketValue {
    /// The direction's name (`m2s`, `s2m`): the recording's channel.
    Direction,
    /// The datagram's sequence.
    Sequence,
    /// A time on the session clock, from ns, written in seconds with 9 decimals.
    Seconds(fn(&PacketLog) -> u64),
    /// A duration in microseconds, from ns, written with 3 decimals.
    Micros(fn(&PacketLog) -> u64),
}

/// One column of `packets.csv`: name, unit, what it is, and its value.
#[derive(Debug, Clone, Copy)]
pub struct PacketColumn {
    pub name: &'static str,
    pub unit: &'static str,
    pub about: &'static str,
    pub value: PacketValue,
}

/// The proxy's columns, declared once: `packets.csv`'s header and lines and the recording's
/// channels and messages (`crate::recording`) are made from this table.
pub const PACKET_COLUMNS: [PacketColumn; 9] = [
    PacketColumn { name: "direction", unit: "", about: "m2s or s2m", value: PacketValue::Direction },
    PacketColumn {
        name: "seq",
        unit: "1",
        about: "the datagram's sequence (-1: header not parsed)",
        value: PacketValue::Sequence,
    },
    PacketColumn {
        name: "arrival_s",
        unit: "s",
        about: "when it reached the proxy",
        value: PacketValue::Seconds(|e| e.arrival_ns),
    },
    PacketColumn {
        name: "t_send_s",
        unit: "s",
        about: "its send time, mapped onto the proxy's clock",
        value: PacketValue::Seconds(|e| e.t_send_ns),
    },
    PacketColumn {
        name: "scheduled_release_s",
        unit: "s",
        about: "the release rule's instant",
        value: PacketValue::Seconds(|e| e.scheduled_ns),
    },
    PacketColumn {
        name: "actual_release_s",
        unit: "s",
        about: "when it was sent on",
        value: PacketValue::Seconds(|e| e.actual_ns),
    },
    PacketColumn {
        name: "applied_delay_s",
        unit: "s",
        about: "actual - t_send",
        value: PacketValue::Seconds(|e| e.actual_ns.saturating_sub(e.t_send_ns)),
    },
    PacketColumn {
        name: "profile_delay_s",
        unit: "s",
        about: "T(actual), the profile's delay",
        value: PacketValue::Seconds(|e| e.profile_delay_ns),
    },
    PacketColumn {
        name: "release_error_us",
        unit: "us",
        about: "actual - scheduled",
        value: PacketValue::Micros(|e| e.actual_ns.saturating_sub(e.scheduled_ns)),
    },
];

impl PacketLog {
    /// The header line of `packets.csv` ([`PACKET_COLUMNS`]).
    pub fn csv_header() -> String {
        PACKET_COLUMNS.iter().map(|c| c.name).collect::<Vec<_>>().join(",")
    }

    /// Write this entry as one line of `packets.csv` ([`PACKET_COLUMNS`]).
    pub fn write_csv_line(&self, w: &mut impl Write) -> std::io::Result<()> {
        for (i, c) in PACKET_COLUMNS.iter().enumerate() {
            if i > 0 {
                w.write_all(b",")?;
            }
            match c.value {
                PacketValue::Direction => w.write_all(self.direction.as_str().as_bytes())?,
                PacketValue::Sequence => write!(w, "{}", self.seq as i64)?,
                PacketValue::Seconds(f) => write!(w, "{:.9}", f(self) as f64 * 1e-9)?,
                PacketValue::Micros(f) => write!(w, "{:.3}", f(self) as f64 / 1000.0)?,
            }
        }
        w.write_all(b"\n")
    }
}

/// What one direction's releases came to.
#[derive(Debug, Clone)]
pub struct EgressStats {
    pub forwarded: u64,
    pub send_errors: u64,
    /// `actual - scheduled` (ns).
    release_error: Histogram,
    /// `|applied - T(actual)|` (ns), `applied = actual - t_send`.
    delay_error: Histogram,
    delay_error_sum_us: f64,
}

impl EgressStats {
    fn new() -> Self {
        EgressStats {
            forwarded: 0,
            send_errors: 0,
            release_error: Histogram::new(),
            delay_error: Histogram::new(),
            delay_error_sum_us: 0.0,
        }
    }

    /// The release error `actual - scheduled`.
    pub fn release_error(&self) -> &Histogram {
        &self.release_error
    }

    /// `|applied - T(actual)|`.
    pub fn applied_minus_profile(&self) -> &Histogram {
        &self.delay_error
    }

    /// The mean of `applied - T(actual)` (us, signed), 0 before the first send.
    pub fn applied_minus_profile_signed_mean_us(&self) -> f64 {
        if self.forwarded > 0 {
            self.delay_error_sum_us / self.forwarded as f64
        } else {
            0.0
        }
    }
}

/// The sending side of both directions: the profiles (to compare the applied delay with) and the
/// statistics. Owned by the scheduler thread in the real proxy.
#[derive(Debug, Clone)]
pub struct Egress {
    profiles: [DelayProfile; 2],
    stats: [EgressStats; 2],
}

impl Egress {
    /// `profiles` in [`Direction`] index order. Allocates the histograms.
    pub fn new(profiles: [DelayProfile; 2]) -> Self {
        Egress { profiles, stats: [EgressStats::new(), EgressStats::new()] }
    }

    /// `release` was sent at `actual_ns`: record the release error and the applied delay minus
    /// the profile, and return the packet-log entry.
    pub fn on_sent(&mut self, release: &Release, actual_ns: u64) -> PacketLog {
        let d = release.direction.index();
        let st = &mut self.stats[d];
        st.forwarded += 1;
        st.release_error.record(actual_ns.saturating_sub(release.release_ns));
        let profile_delay_ns = (self.profiles[d].delay_at(actual_ns as f64 * 1e-9) * 1e9) as u64;
        let applied = actual_ns.saturating_sub(release.t_send_ns);
        let err = applied as i64 - profile_delay_ns as i64;
        st.delay_error.record(err.unsigned_abs());
        st.delay_error_sum_us += err as f64 / 1000.0;
        PacketLog {
            direction: release.direction,
            seq: release.seq,
            arrival_ns: release.arrival_ns,
            t_send_ns: release.t_send_ns,
            scheduled_ns: release.release_ns,
            actual_ns,
            profile_delay_ns,
        }
    }

    /// Sending `release` failed.
    pub fn on_send_failed(&mut self, release: &Release) {
        self.stats[release.direction.index()].send_errors += 1;
    }

    pub fn stats(&self, dir: Direction) -> &EgressStats {
        &self.stats[dir.index()]
    }
}

/// One direction's settings.
#[derive(Debug, Clone, PartialEq)]
pub struct DirectionSettings {
    pub profile: DelayProfile,
    pub impairments: Impairments,
    /// The only address this direction takes datagrams from: its sending node.
    pub source: SocketAddr,
}

/// What [`Forwarder::handle`] did with a datagram.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Handled {
    /// Refused, for this reason (not forwarded; nothing but the counter changed).
    Refused(Refusal),
    /// Dropped by the impairment rule.
    Dropped,
    /// Queued (`copies` times) for release at `release_ns`; `earliest`: it is now the next
    /// release, so a sleeping scheduler must be woken.
    Queued { release_ns: u64, copies: u8, earliest: bool },
}

/// The whole forwarding state of the proxy: per direction the accepted source, the key, the
/// send-time mapping, the impairment rule, the delay profile and the counters, one release queue
/// for both directions, and the release statistics.
#[derive(Debug)]
pub struct Forwarder {
    ingress: [Ingress; 2],
    queue: ReleaseQueue,
    egress: Egress,
}

/// A [`Forwarder`] taken apart for the threads of the real proxy.
#[derive(Debug)]
pub struct Parts {
    pub master_to_slave: Ingress,
    pub slave_to_master: Ingress,
    pub queue: ReleaseQueue,
    pub egress: Egress,
}

impl Forwarder {
    /// The impairment rules are seeded from `seed` per direction ([`Direction::impairment_seed`]).
    /// With `key`, only datagrams that verify under it are forwarded (both directions).
    pub fn new(
        master_to_slave: DirectionSettings,
        slave_to_master: DirectionSettings,
        seed: u64,
        key: Option<Key>,
    ) -> Self {
        let egress = Egress::new([master_to_slave.profile.clone(), slave_to_master.profile.clone()]);
        Forwarder {
            ingress: [
                Ingress::new(Direction::MasterToSlave, master_to_slave, seed, key.clone()),
                Ingress::new(Direction::SlaveToMaster, slave_to_master, seed, key),
            ],
            queue: ReleaseQueue::with_capacity(QUEUE_CAPACITY),
            egress,
        }
    }

    /// A datagram of direction `dir` from `from` arrived at `now_ns`.
    pub fn handle(&mut self, now_ns: u64, dir: Direction, from: SocketAddr, bytes: &[u8]) -> Handled {
        match self.ingress[dir.index()].handle(now_ns, from, bytes) {
            Ingested::Refused(why) => Handled::Refused(why),
            Ingested::Dropped => Handled::Dropped,
            Ingested::Admitted(a) => Handled::Queued {
                release_ns: a.release.release_ns,
                copies: a.copies,
                earliest: self.queue.push_admitted(&a),
            },
        }
    }

    /// The earliest queued datagram whose release time is `<= now_ns`.
    pub fn poll_release(&mut self, now_ns: u64) -> Option<Release> {
        self.queue.pop_due(now_ns)
    }

    /// The next release instant (ns), `None` while nothing is queued.
    pub fn poll_timeout(&self) -> Option<u64> {
        self.queue.next_release()
    }

    /// `release` was sent at `actual_ns`; the entry for `packets.csv`.
    pub fn on_sent(&mut self, release: &Release, actual_ns: u64) -> PacketLog {
        self.egress.on_sent(release, actual_ns)
    }

    /// Sending `release` failed.
    pub fn on_send_failed(&mut self, release: &Release) {
        self.egress.on_send_failed(release);
    }

    pub fn counts(&self, dir: Direction) -> IngressCounts {
        self.ingress[dir.index()].counts()
    }

    pub fn stats(&self, dir: Direction) -> &EgressStats {
        self.egress.stats(dir)
    }

    /// `summary.json`'s record of one direction so far.
    pub fn direction_summary(&self, dir: Direction) -> DirectionSummary {
        DirectionSummary::new(self.counts(dir), self.stats(dir))
    }

    /// The parts, for the receiver threads (one [`Ingress`] each), the shared queue and the
    /// scheduler ([`Egress`]).
    pub fn into_parts(self) -> Parts {
        let [master_to_slave, slave_to_master] = self.ingress;
        Parts { master_to_slave, slave_to_master, queue: self.queue, egress: self.egress }
    }
}

#[cfg(test)]
mod tests;
