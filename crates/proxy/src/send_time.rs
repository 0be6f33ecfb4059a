//! The send-time mapping: a sender's timestamps onto the proxy's clock, following clock drift,
//! with rules that keep datagrams forged from the sender's address (without a key the proxy
//! cannot tell them) from moving it. Pure: time is an argument.
//!
//! # The estimate
//!
//! Every datagram gives a sample `s = arrival - timestamp`: the offset between the two clocks
//! plus that datagram's network latency. Once a session's estimate is *established*, the mapping
//! is `t_send = timestamp + offset`, with `offset` the smallest sample over a sliding window (the
//! clock offset plus the smallest latency seen lately). The window is a ring of
//! [`WINDOW_BUCKETS`] per-second minima, keyed by the arrival second: the minimum over the
//! current second and the three before it (3 to 4 s).
//!
//! A windowed minimum follows drift either way: with a sender clock at `-d` the window's
//! smallest sample is at most 4 s old, `4 s * d` off (0.4 ms at 100 ppm); at `+d` it is the
//! newest. (The smallest sample of the whole session could not follow a slow clock: 360 ms off
//! after an hour at 100 ppm.) A robust linear fit would be more precise under drift, but its
//! slope extrapolates whatever enters the window, so one admitted forgery would move every later
//! mapping by more than its own error; a minimum can only be lowered by what is admitted, and the
//! rules below bound that.
//!
//! # Probation: no datagram anchors a session alone
//!
//! A session's first second is its *probation*: its datagrams are mapped at their arrival
//! (`t_send = arrival`: the datagram's own transit latency is not taken off the delay), and the
//! smallest and largest sample are kept. At the end of the second the estimate is established
//! if they lie within [`PROBATION_SPREAD_NS`] (10 ms) of each other: the *anchor* is then the
//! smallest. If they do not, the samples contradict each other (a forgery with the session's id,
//! or a stall of more than 10 ms) and probation starts again, the datagrams still mapped at
//! arrival. So a session that keeps sending is never anchored by a datagram its own contradict:
//! the anchor is at most 10 ms below the smallest genuine sample of that second.
//!
//! # Plausibility
//!
//! A datagram whose timestamp no real clock could have produced is *implausible*: its sample is
//! not admitted (the estimate does not change) and the datagram is mapped at its arrival. It is
//! **not refused**: a rule that refuses could be turned against a genuine session by whoever
//! sets the estimate, and the proxy cannot tell who did. With `s` its sample, a timestamp is
//! implausible if
//!
//! 1. **before the session's first** admitted by more than [`MAX_AGE_NS`] (a sender's clock is
//!    monotonic; the slack allows for reordering): `timestamp + 1 s < first timestamp`;
//! 2. **faster than any clock since the anchor** `(s0, a0)`: the sender's clock would have gained
//!    more than [`MAX_RATE_PPM`] (1000 ppm) on the proxy's, beyond [`ANCHOR_SLACK_NS`] (10 ms):
//!    `s < s0 - 1000 ppm * (arrival - a0) - 10 ms`. The anchor is kept for as long as the session
//!    holds its slot, through later probations too;
//! 3. **a jump from the window's estimate** (established sessions):
//!    `s < max_i (m_i - 1000 ppm * (arrival - a_i)) - JUMP` over the window's completed seconds
//!    `i` (`m_i` the second's smallest sample, `a_i` when it arrived), [`JUMP_NS`] 2 ms. The
//!    current second is left out and the tightest second counts, so what is admitted now cannot
//!    loosen the bound for the next datagram;
//! 4. **older than any network holds** (established sessions): `s > offset + 1 s`, a zero or a
//!    backward timestamp.
//!
//! # Order
//!
//! Within a tracked session a datagram stamped later than the newest one mapped is mapped no
//! earlier than it, so a sender's datagrams are released in the order sent (a datagram held up
//! at the end of a probation, mapped at its late arrival, would otherwise be overtaken by the
//! next, mapped by the estimate). Never after the arrival: the earlier one arrived first.
//!
//! # Sessions
//!
//! Two sessions are tracked per direction (the live one, and a restarted sender's new one). A
//! session that is not tracked takes an empty slot, or that of a session without an admitted
//! sample for [`RESYNC_NS`] (1 s); a live session is never evicted. Without a free slot the
//! datagram is mapped at its arrival (an *untracked* session). A tracked session without an
//! admitted sample for 1 s starts probation again from its next datagram (its anchor kept).
//!
//! # The guarantee, without a key
//!
//! Whatever else arrives from the sender's address, for a session that sends at least once a
//! second: none of its datagrams is refused for its timestamp, and each is mapped either at its
//! arrival or by its estimate, whose offset is at most `20 ms + 1 ms per second since the anchor`
//! below the smallest sample of its genuine datagrams in the anchoring second (10 ms from the
//! probation's spread, 10 ms of rule 2's slack, and rule 2's drift). `t_send` never passes the
//! arrival. A forger can thus shorten the applied delay by at most that much, and lengthen it by
//! at most the datagram's own transit latency (by keeping the session in probation, or both slots
//! taken by sessions of its own). The test `forgeries_move_the_mapping_at_most_by_the_bound` runs
//! every forger strategy of its space against the bound.

/// Width of one bucket of the window (ns of proxy time).
pub const BUCKET_NS: u64 = 1_000_000_000;
/// Buckets in the window: the current second and the three before it.
pub const WINDOW_BUCKETS: usize = 4;
/// The largest rate at which a real sender's clock may gain on the proxy's (ppm).
pub const MAX_RATE_PPM: i128 = 1000;
/// How much lower than the window's estimate (beyond the drift bound) a sample may be: the
/// latency floor a later datagram may find below the smallest of the last seconds'.
pub const JUMP_NS: i128 = 2_000_000;
/// How much lower than the anchor (beyond the drift bound) a sample may be.
pub const ANCHOR_SLACK_NS: i128 = 10_000_000;
/// How long a session's probation lasts (ns of proxy time).
pub const PROBATION_NS: u64 = 1_000_000_000;
/// The largest spread of a probation's samples that establishes the estimate.
pub const PROBATION_SPREAD_NS: i128 = 10_000_000;
/// The longest a datagram may plausibly have spent between sender and proxy.
pub const MAX_AGE_NS: i128 = 1_000_000_000;
/// A session without an admitted sample for this long gives up its slot to a new session, and
/// starts probation again from its next datagram.
pub const RESYNC_NS: u64 = 1_000_000_000;

/// How a datagram's send time was found.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum MappedBy {
    /// By its session's established estimate.
    Estimate,
    /// At its arrival: its session is in probation.
    Probation,
    /// At its arrival: its session is not tracked (both slots held by live sessions).
    Untracked,
    /// At its arrival: its timestamp is implausible (not admitted to the estimate).
    Implausible,
}

/// A datagram's send time on the proxy's clock (ns, in `0..=arrival`) and how it was found.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Mapped {
    pub t_send_ns: u64,
    pub by: MappedBy,
}

impl Mapped {
    fn at_arrival(arrival_ns: u64, by: MappedBy) -> Mapped {
        Mapped { t_send_ns: arrival_ns, by }
    }
}

/// The smallest sample of one second of arrivals.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct Bucket {
    second: u64,
    min: i128,
    at_ns: u64,
}

/// A sample and when it arrived.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct Anchor {
    s: i128,
    at_ns: u64,
}

/// Where a session's estimate stands.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Phase {
    /// Mapped at arrival; the smallest and largest sample since `since_ns`.
    Probation {
        since_ns: u64,
        min: Anchor,
        max: i128,
    },
    Established,
}

/// One sender session's estimate.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct SessionClock {
    session: u64,
    phase: Phase,
    /// Rule 2's anchor, from the first probation that established the estimate.
    anchor: Option<Anchor>,
    /// The smallest timestamp admitted (rule 1).
    first_timestamp_ns: u64,
    last_admitted_ns: u64,
    buckets: [Option<Bucket>; WINDOW_BUCKETS],
    /// The newest timestamp mapped by the estimate or at arrival in probation, and its send time:
    /// a later timestamp is never mapped before it (the order of the sender's datagrams kept).
    newest: Option<(u64, u64)>,
}

/// `rate * elapsed` at [`MAX_RATE_PPM`] (ns).
fn drift_bound(elapsed_ns: u64) -> i128 {
    elapsed_ns as i128 * MAX_RATE_PPM / 1_000_000
}

fn sample(timestamp_ns: u64, arrival_ns: u64) -> i128 {
    arrival_ns as i128 - timestamp_ns as i128
}

impl SessionClock {
    /// A session heard first at `arrival_ns`, in probation from then; the sample is admitted.
    fn start(session: u64, timestamp_ns: u64, arrival_ns: u64) -> Self {
        let mut c = SessionClock {
            session,
            phase: Phase::Established,
            anchor: None,
            first_timestamp_ns: timestamp_ns,
            last_admitted_ns: arrival_ns,
            buckets: [None; WINDOW_BUCKETS],
            newest: Some((timestamp_ns, arrival_ns)),
        };
        c.restart_probation(timestamp_ns, arrival_ns);
        c
    }

    /// Probation again from this (admitted) sample; the window's buckets are emptied, the anchor
    /// kept.
    fn restart_probation(&mut self, timestamp_ns: u64, arrival_ns: u64) {
        let s = sample(timestamp_ns, arrival_ns);
        self.phase = Phase::Probation { since_ns: arrival_ns, min: Anchor { s, at_ns: arrival_ns }, max: s };
        self.buckets = [None; WINDOW_BUCKETS];
        self.admit(timestamp_ns, arrival_ns);
    }

    /// The smallest sample of the window at `arrival_ns` (the current second and the three
    /// before it), `None` if none is that recent.
    fn window_min(&self, arrival_ns: u64) -> Option<i128> {
        let now = arrival_ns / BUCKET_NS;
        self.buckets
            .iter()
            .flatten()
            .filter(|b| b.second + WINDOW_BUCKETS as u64 > now && b.second <= now)
            .map(|b| b.min)
            .min()
    }

    /// Rule 3's bound before [`JUMP_NS`]: the highest `m_i - 1000 ppm * (arrival - a_i)` over the
    /// window's completed seconds, `None` before the first second is complete.
    fn jump_floor(&self, arrival_ns: u64) -> Option<i128> {
        let now = arrival_ns / BUCKET_NS;
        self.buckets
            .iter()
            .flatten()
            .filter(|b| b.second + WINDOW_BUCKETS as u64 > now && b.second < now)
            .map(|b| b.min - drift_bound(arrival_ns.saturating_sub(b.at_ns)))
            .max()
    }

    fn stale(&self, arrival_ns: u64) -> bool {
        arrival_ns.saturating_sub(self.last_admitted_ns) > RESYNC_NS
    }

    /// Rules 1 and 2 (every phase), and 3 and 4 once established: whether a real clock could
    /// have produced `timestamp_ns` for a datagram arriving at `arrival_ns`.
    fn plausible(&self, timestamp_ns: u64, arrival_ns: u64) -> bool {
        let s = sample(timestamp_ns, arrival_ns);
        if (timestamp_ns as i128) + MAX_AGE_NS < self.first_timestamp_ns as i128 {
            return false;
        }
        if let Some(a) = self.anchor {
            if s < a.s - drift_bound(arrival_ns.saturating_sub(a.at_ns)) - ANCHOR_SLACK_NS {
                return false;
            }
        }
        if self.phase != Phase::Established {
            return true;
        }
        if self.jump_floor(arrival_ns).is_some_and(|floor| s < floor - JUMP_NS) {
            return false;
        }
        self.window_min(arrival_ns).is_none_or(|m| s <= m + MAX_AGE_NS)
    }

    /// Take a plausible sample into the window.
    fn admit(&mut self, timestamp_ns: u64, arrival_ns: u64) {
        let s = sample(timestamp_ns, arrival_ns);
        let second = arrival_ns / BUCKET_NS;
        let slot = &mut self.buckets[(second % WINDOW_BUCKETS as u64) as usize];
        match slot {
            Some(b) if b.second == second => {
                if s < b.min {
                    b.min = s;
                    b.at_ns = arrival_ns;
                }
            }
            _ => *slot = Some(Bucket { second, min: s, at_ns: arrival_ns }),
        }
        self.first_timestamp_ns = self.first_timestamp_ns.min(timestamp_ns);
        self.last_admitted_ns = self.last_admitted_ns.max(arrival_ns);
    }

    /// Map a datagram of this session (the rules of the module documentation), no earlier than
    /// the send time of an earlier timestamp of it ([`SessionClock::in_order`]).
    fn map(&mut self, timestamp_ns: u64, arrival_ns: u64) -> Mapped {
        let m = self.map_alone(timestamp_ns, arrival_ns);
        if m.by == MappedBy::Implausible {
            return m;
        }
        self.in_order(timestamp_ns, m)
    }

    /// The sender's order kept: a datagram stamped after the newest mapped one is mapped no
    /// earlier than it. (At the end of a probation, a datagram held up on its way, mapped at its
    /// late arrival, would otherwise be released after the next one, mapped by the estimate;
    /// a keyed node refuses the overtaken one as a replay.) Never after `m`'s arrival: the
    /// earlier one arrived first.
    fn in_order(&mut self, timestamp_ns: u64, mut m: Mapped) -> Mapped {
        match self.newest {
            Some((ts, t_send)) if timestamp_ns > ts => {
                m.t_send_ns = m.t_send_ns.max(t_send);
                self.newest = Some((timestamp_ns, m.t_send_ns));
            }
            Some(_) => {}
            None => self.newest = Some((timestamp_ns, m.t_send_ns)),
        }
        m
    }

    /// [`SessionClock::map`] without the order rule.
    fn map_alone(&mut self, timestamp_ns: u64, arrival_ns: u64) -> Mapped {
        if self.stale(arrival_ns) {
            if !self.plausible_against_anchor(timestamp_ns, arrival_ns) {
                return Mapped::at_arrival(arrival_ns, MappedBy::Implausible);
            }
            self.restart_probation(timestamp_ns, arrival_ns);
            return Mapped::at_arrival(arrival_ns, MappedBy::Probation);
        }
        if !self.plausible(timestamp_ns, arrival_ns) {
            return Mapped::at_arrival(arrival_ns, MappedBy::Implausible);
        }
        let s = sample(timestamp_ns, arrival_ns);
        if let Phase::Probation { since_ns, mut min, mut max } = self.phase {
            if s < min.s {
                min = Anchor { s, at_ns: arrival_ns };
            }
            max = max.max(s);
            if arrival_ns.saturating_sub(since_ns) < PROBATION_NS {
                self.phase = Phase::Probation { since_ns, min, max };
                self.admit(timestamp_ns, arrival_ns);
            } else if max - min.s <= PROBATION_SPREAD_NS {
                self.phase = Phase::Established;
                self.anchor.get_or_insert(min);
                self.admit(timestamp_ns, arrival_ns);
            } else {
                self.restart_probation(timestamp_ns, arrival_ns);
            }
            return Mapped::at_arrival(arrival_ns, MappedBy::Probation);
        }
        self.admit(timestamp_ns, arrival_ns);
        let offset = self.window_min(arrival_ns).unwrap_or(s);
        let t_send_ns = (timestamp_ns as i128 + offset).clamp(0, arrival_ns as i128) as u64;
        Mapped { t_send_ns, by: MappedBy::Estimate }
    }

    /// Rule 2 alone (a stale session's next datagram starts probation only if the anchor allows
    /// it).
    fn plausible_against_anchor(&self, timestamp_ns: u64, arrival_ns: u64) -> bool {
        let s = sample(timestamp_ns, arrival_ns);
        self.anchor.is_none_or(|a| s >= a.s - drift_bound(arrival_ns.saturating_sub(a.at_ns)) - ANCHOR_SLACK_NS)
    }
}

/// Maps one sender's timestamps onto the proxy's clock (see the module documentation): per
/// session a probation, then a windowed minimum of `arrival - timestamp`; two sessions tracked;
/// implausible timestamps mapped at arrival. Constant size; nothing allocates.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct SendTimeMap {
    slots: [Option<SessionClock>; 2],
}

impl SendTimeMap {
    /// The send time on the proxy's clock of a datagram of `session` stamped `timestamp_ns` that
    /// arrived at `arrival_ns`, after taking its sample into the estimate if it is plausible.
    /// Arrivals are expected in time order (a receiver stamps them so).
    pub fn map(&mut self, session: u64, timestamp_ns: u64, arrival_ns: u64) -> Mapped {
        if let Some(clock) = self.slots.iter_mut().flatten().find(|c| c.session == session) {
            return clock.map(timestamp_ns, arrival_ns);
        }
        let free = self.slots.iter().position(|s| s.is_none_or(|c| c.stale(arrival_ns)));
        match free {
            Some(i) => {
                self.slots[i] = Some(SessionClock::start(session, timestamp_ns, arrival_ns));
                Mapped::at_arrival(arrival_ns, MappedBy::Probation)
            }
            None => Mapped::at_arrival(arrival_ns, MappedBy::Untracked),
        }
    }

    /// [`SendTimeMap::map`]'s send time alone.
    pub fn t_send_ns(&mut self, session: u64, timestamp_ns: u64, arrival_ns: u64) -> u64 {
        self.map(session, timestamp_ns, arrival_ns).t_send_ns
    }

    /// Whether `session` has an established estimate.
    pub fn established(&self, session: u64) -> bool {
        self.slots.iter().flatten().any(|c| c.session == session && c.phase == Phase::Established)
    }
}

#[cfg(test)]
mod tests;
