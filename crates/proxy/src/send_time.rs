//! The send-time mapping: a sender's timestamps onto the proxy's clock, following clock drift,
//! and the plausibility rules that keep forged timestamps from moving it. Pure: time is an
//! argument.
//!
//! # The estimate
//!
//! Every datagram gives a sample `s = arrival - timestamp`: the offset between the two clocks
//! plus that datagram's network latency. The mapping is `t_send = timestamp + offset`, with
//! `offset` the smallest sample over a sliding window (the clock offset plus the smallest latency
//! seen lately). The window is a ring of [`WINDOW_BUCKETS`] per-second minima, keyed by the
//! arrival second: the minimum over the current second and the three before it (3 to 4 s).
//!
//! The old estimate, the smallest sample over the whole session, follows a sender clock that runs
//! fast (the samples fall and the minimum falls with them) but not one that runs slow (the
//! samples rise, the minimum stays where it was): at 100 ppm it is 360 ms off after an hour. A
//! windowed minimum is off by at most the drift over the window's age: with a sender at
//! `-d` the window's smallest sample is at most 4 s old, `4 s * d` (0.4 ms at 100 ppm), and
//! with a sender at `+d` it is the newest, a few datagrams old. The cost is a window of 3 to 4 s
//! instead of the whole session for finding the latency floor, which on loopback or a LAN
//! is reached many times a second.
//!
//! Why not a robust linear fit of offset against time: it would be 100 times more precise under
//! drift (about 1 us instead of 0.4 ms at 100 ppm), but its slope extrapolates whatever enters
//! the window, so one accepted forgery moves every later mapping by more than its own error;
//! a minimum can only be lowered by what is accepted, and the rules below bound that.
//!
//! # Plausibility
//!
//! A datagram whose timestamp no real clock could have produced is *implausible*: it is dropped
//! by the caller, counted, and changes nothing here. With `s` its sample:
//!
//! 1. **Before the session's first**: `timestamp + MAX_AGE < first timestamp` (a sender's clock
//!    is monotonic; [`MAX_AGE_NS`] allows for reordering).
//! 2. **Faster than any clock**: since the session's first datagram `(s0, a0)` the sender's
//!    clock gained more than [`MAX_RATE_PPM`] (1000 ppm) on the proxy's, beyond
//!    [`ANCHOR_SLACK_NS`] for the first datagram's own latency:
//!    `s < s0 - 1000 ppm * (arrival - a0) - ANCHOR_SLACK`.
//! 3. **A jump from the window's estimate**: `s < max_i (m_i - 1000 ppm * (arrival - a_i)) - JUMP`
//!    over the window's completed seconds `i`, `m_i` the smallest sample of second `i` and `a_i`
//!    when it arrived: each of them bounds what a clock drifting at most 1000 ppm can give now,
//!    and [`JUMP_NS`] is the latency floor a later datagram may find below them. The current
//!    second is left out and the tightest second counts, so what is accepted now cannot loosen
//!    the bound for the next datagram: a forger must lower every completed second of the window
//!    before the bound moves.
//! 4. **Older than any network holds**: `s > offset + MAX_AGE`: the datagram would have spent
//!    more than [`MAX_AGE_NS`] (1 s) between sender and proxy (a zero or a backward timestamp).
//!
//! Rules 1-3 catch timestamps from the future (huge ones: the forged-timestamp attack on the
//! keyless proxy set `t_send` to 0 and the delay vanished); rule 4 catches those from the past, which could not
//! lower the minimum but would be released at once.
//!
//! Recovery: if a session has had no plausible datagram for [`RESYNC_NS`] (1 s), its next
//! datagram starts the estimate afresh. A sender that is really sending keeps its estimate alive
//! (500 plausible datagrams a second), so forgeries cannot trigger this; it repairs a bad start
//! (a forged or long-delayed first datagram) and a clock that really jumped.
//!
//! Sessions: two are tracked per direction, so a datagram with a forged new session id does not
//! throw away the live session's window. An unknown session replaces a slot that is empty, else
//! one silent for [`RESYNC_NS`], else the younger of the two (a forger's sessions are always the
//! younger, so they replace each other).
//!
//! Limitation: without a key the proxy cannot tell a forged datagram with a plausible timestamp
//! from a real one; such forgeries can move the mapping by at most what rule 2 allows,
//! [`ANCHOR_SLACK_NS`] at once (all of it in a session's first second, before rule 3 has a
//! completed second to go by) and then as a clock 1000 ppm fast would. A forger that always sends
//! the furthest plausible timestamp gets exactly that (the test
//! `a_patient_forger_moves_the_mapping_no_faster_than_the_drift_bound`). With `--key-file`
//! nothing forged reaches the map.

/// Width of one bucket of the window (ns of proxy time).
pub const BUCKET_NS: u64 = 1_000_000_000;
/// Buckets in the window: the current second and the three before it.
pub const WINDOW_BUCKETS: usize = 4;
/// The largest rate at which a real sender's clock may gain on the proxy's (ppm).
pub const MAX_RATE_PPM: i128 = 1000;
/// How much lower than the window's estimate (beyond the drift bound) a sample may be: the
/// latency floor a later datagram may find below the smallest of the last seconds'.
pub const JUMP_NS: i128 = 2_000_000;
/// How much lower than the session's first sample (beyond the drift bound) a sample may be: the
/// first datagram's own latency above the floor (an ARP resolution, a socket read late at start).
pub const ANCHOR_SLACK_NS: i128 = 20_000_000;
/// The longest a datagram may plausibly have spent between sender and proxy.
pub const MAX_AGE_NS: i128 = 1_000_000_000;
/// A session without a plausible datagram for this long starts its estimate afresh.
pub const RESYNC_NS: u64 = 1_000_000_000;

/// The smallest sample of one second of arrivals.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct Bucket {
    second: u64,
    min: i128,
    at_ns: u64,
}

/// One sender session's estimate.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct SessionClock {
    session: u64,
    first_timestamp_ns: u64,
    anchor: i128,
    anchor_ns: u64,
    last_plausible_ns: u64,
    buckets: [Option<Bucket>; WINDOW_BUCKETS],
}

/// `rate * elapsed` at [`MAX_RATE_PPM`] (ns).
fn drift_bound(elapsed_ns: u64) -> i128 {
    elapsed_ns as i128 * MAX_RATE_PPM / 1_000_000
}

impl SessionClock {
    fn start(session: u64, timestamp_ns: u64, arrival_ns: u64) -> Self {
        let mut c = SessionClock {
            session,
            first_timestamp_ns: timestamp_ns,
            anchor: arrival_ns as i128 - timestamp_ns as i128,
            anchor_ns: arrival_ns,
            last_plausible_ns: arrival_ns,
            buckets: [None; WINDOW_BUCKETS],
        };
        c.admit(timestamp_ns, arrival_ns);
        c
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
        arrival_ns.saturating_sub(self.last_plausible_ns) > RESYNC_NS
    }

    /// Whether a real clock could have produced `timestamp_ns` for a datagram arriving at
    /// `arrival_ns` (the rules of the module documentation).
    fn plausible(&self, timestamp_ns: u64, arrival_ns: u64) -> bool {
        let s = arrival_ns as i128 - timestamp_ns as i128;
        if (timestamp_ns as i128) + MAX_AGE_NS < self.first_timestamp_ns as i128 {
            return false;
        }
        if s < self.anchor - drift_bound(arrival_ns.saturating_sub(self.anchor_ns)) - ANCHOR_SLACK_NS {
            return false;
        }
        if self.jump_floor(arrival_ns).is_some_and(|floor| s < floor - JUMP_NS) {
            return false;
        }
        match self.window_min(arrival_ns) {
            Some(m) => s <= m + MAX_AGE_NS,
            // Not reached: a live session has a sample within RESYNC_NS, inside the window.
            None => true,
        }
    }

    /// Take a plausible sample into the window.
    fn admit(&mut self, timestamp_ns: u64, arrival_ns: u64) {
        let s = arrival_ns as i128 - timestamp_ns as i128;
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
        self.last_plausible_ns = self.last_plausible_ns.max(arrival_ns);
    }

    /// The send time of a datagram just admitted, clamped to `0..=arrival_ns`.
    fn map(&self, timestamp_ns: u64, arrival_ns: u64) -> u64 {
        let offset = self.window_min(arrival_ns).unwrap_or(arrival_ns as i128 - timestamp_ns as i128);
        (timestamp_ns as i128 + offset).clamp(0, arrival_ns as i128) as u64
    }
}

/// Maps one sender's timestamps onto the proxy's clock (see the module documentation): a
/// windowed minimum of `arrival - timestamp` per session, two sessions tracked, implausible
/// timestamps refused. Constant size; nothing allocates.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct SendTimeMap {
    slots: [Option<SessionClock>; 2],
}

impl SendTimeMap {
    /// The send time on the proxy's clock (ns, in `0..=arrival_ns`) of a datagram of `session`
    /// stamped `timestamp_ns` that arrived at `arrival_ns`, after taking its sample into the
    /// estimate; `None` if the timestamp is implausible (then nothing changed). Arrivals are
    /// expected in time order (a receiver stamps them so).
    pub fn t_send_ns(&mut self, session: u64, timestamp_ns: u64, arrival_ns: u64) -> Option<u64> {
        let known = self.slots.iter().position(|s| s.is_some_and(|c| c.session == session));
        let i = match known {
            Some(i) => i,
            None => {
                let i = self.slot_for_new(arrival_ns);
                self.slots[i] = Some(SessionClock::start(session, timestamp_ns, arrival_ns));
                return self.slots[i].map(|c| c.map(timestamp_ns, arrival_ns));
            }
        };
        let clock = self.slots[i].as_mut()?;
        if clock.stale(arrival_ns) {
            *clock = SessionClock::start(session, timestamp_ns, arrival_ns);
        } else if clock.plausible(timestamp_ns, arrival_ns) {
            clock.admit(timestamp_ns, arrival_ns);
        } else {
            return None;
        }
        Some(clock.map(timestamp_ns, arrival_ns))
    }

    /// The slot an unknown session takes: an empty one, else a stale one, else the younger.
    fn slot_for_new(&self, arrival_ns: u64) -> usize {
        if let Some(i) = self.slots.iter().position(Option::is_none) {
            return i;
        }
        if let Some(i) = self.slots.iter().position(|s| s.is_some_and(|c| c.stale(arrival_ns))) {
            return i;
        }
        let anchor = |i: usize| self.slots[i].map_or(0, |c| c.anchor_ns);
        if anchor(0) >= anchor(1) {
            0
        } else {
            1
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const MS: u64 = 1_000_000;
    const S: u64 = 1_000_000_000;

    #[test]
    fn one_session_is_the_smallest_sample_of_the_window() {
        let mut m = SendTimeMap::default();
        // Sender clock 1 s behind the proxy, latencies 50, 30, 80 us.
        assert_eq!(m.t_send_ns(1, 0, 1_000_050_000), Some(1_000_050_000));
        assert_eq!(m.t_send_ns(1, 2 * MS, 1_002_030_000), Some(1_002_030_000));
        assert_eq!(m.t_send_ns(1, 4 * MS, 1_004_080_000), Some(1_004_030_000));
        // Then 50 us every 2 ms: the 30 us sample (second 1) is the offset while second 1 is in
        // the window (seconds 1..=4), and forgotten from second 5 on.
        for k in 3..2500u64 {
            let ts = k * 2 * MS;
            let arrival = ts + 1_000_050_000;
            let want = if arrival < 5 * S { ts + 1_000_030_000 } else { arrival };
            assert_eq!(m.t_send_ns(1, ts, arrival), Some(want), "at {arrival}");
        }
        // Never after the arrival, nor before the proxy's t = 0.
        let mut m = SendTimeMap::default();
        assert_eq!(m.t_send_ns(1, 3 * MS, MS), Some(MS));
        assert_eq!(m.t_send_ns(1, 3 * MS + 10, MS + 10), Some(MS + 10));
        assert_eq!(m.t_send_ns(1, 0, 5 * MS), Some(0));
    }

    #[test]
    fn two_sessions_keep_their_own_estimates() {
        let mut m = SendTimeMap::default();
        // Session 1 with offset 100 ms; session 2 (a restarted sender, say) 50 s ahead, arriving
        // 1 ms after: interleaved for 2 s, each is mapped by its own window.
        for k in 0..1000u64 {
            let ts = k * 2 * MS;
            assert_eq!(m.t_send_ns(1, ts, ts + 100 * MS), Some(ts + 100 * MS));
            assert_eq!(m.t_send_ns(2, ts + 50 * S, ts + 101 * MS), Some(ts + 101 * MS));
        }
        // A third session replaces the younger (session 2); session 1's window is kept.
        let t = 2 * S + 100 * MS;
        assert_eq!(m.t_send_ns(3, 0, t), Some(t));
        assert_eq!(m.t_send_ns(1, 2 * S, t + 70_000), Some(t));
        // Session 2 comes back: a new estimate, session 3 replaced in turn; session 1 kept.
        assert_eq!(m.t_send_ns(2, 52 * S, t + 80_000), Some(t + 80_000));
        assert_eq!(m.t_send_ns(1, 2 * S + 2 * MS, t + 2 * MS + 90_000), Some(t + 2 * MS));
        assert_eq!(m.t_send_ns(2, 52 * S + 2 * MS, t + 2 * MS + 95_000), Some(t + 2 * MS + 80_000));
    }

    #[test]
    fn forged_sessions_replace_each_other_not_the_live_one() {
        let mut m = SendTimeMap::default();
        // The live session, 10 s old, offset 100 ms + 50 us.
        let offset = 100 * MS + 50_000;
        for k in 0..5000 {
            let ts = k * 2 * MS;
            assert_eq!(m.t_send_ns(1, ts, ts + offset), Some(ts + offset));
        }
        let now = 5000 * 2 * MS + offset;
        for forged in 100..200u64 {
            // A new session id with a huge timestamp each time: its own slot, mapped on arrival.
            assert_eq!(m.t_send_ns(forged, u64::MAX / 2, now + forged), Some(now + forged));
        }
        // The live session's next datagram, with 400 us of latency, still mapped by its window.
        let ts = 5000 * 2 * MS;
        assert_eq!(m.t_send_ns(1, ts, ts + offset + 350_000), Some(ts + offset));
    }

    #[test]
    fn implausible_timestamps_are_refused_and_change_nothing() {
        let mut m = SendTimeMap::default();
        let offset = 7 * S;
        let mut ts = 3 * S;
        for _ in 0..2000 {
            assert!(m.t_send_ns(9, ts, ts + offset + 40_000).is_some());
            ts += 2 * MS;
        }
        let before = m;
        let arrival = ts + offset + 40_000;
        for bad in [
            u64::MAX,
            ts + 5_650 * MS, // the forged lead of the measured attack, 5.65 s
            ts + 30 * MS,    // past the anchor's slack (20 ms + 1000 ppm of 4 s) and the jump bound
            ts + 4 * MS,     // past the jump bound: 2 ms + 1000 ppm of the 1 s since second 13's
            0,               // before the session's first (3 s)
            ts - 1_100 * MS, // older than a network holds
        ] {
            assert_eq!(m.t_send_ns(9, bad, arrival), None, "timestamp {bad}");
            assert_eq!(m, before, "timestamp {bad} changed the map");
        }
        // A little in the past is plausible (a late datagram): mapped, and the minimum kept.
        assert_eq!(m.t_send_ns(9, ts - 300 * MS, arrival), Some(ts - 300 * MS + offset + 40_000));
        // A little in the future within the bounds too (what a key is for): 1 ms lower.
        assert_eq!(m.t_send_ns(9, ts + MS, arrival), Some(arrival));
    }

    #[test]
    fn a_sender_clock_faster_than_1000_ppm_is_refused() {
        // 1500 ppm fast: rule 2 refuses it once the gain passes 20 ms + 1000 ppm, at 40 s.
        let mut m = SendTimeMap::default();
        let mut first_refused = None;
        for k in 0..30_000u64 {
            let t = k * 2 * MS;
            let ts = t + t * 1500 / 1_000_000;
            if m.t_send_ns(1, ts, t + 50_000).is_none() && first_refused.is_none() {
                first_refused = Some(t);
            }
        }
        let at = first_refused.expect("refused at some point");
        assert!((39 * S..=41 * S).contains(&at), "first refused at {at} ns");
        // 900 ppm fast for 60 s: never refused.
        let mut m = SendTimeMap::default();
        for k in 0..30_000u64 {
            let t = k * 2 * MS;
            assert!(m.t_send_ns(1, t + t * 900 / 1_000_000, t + 50_000).is_some(), "at {t}");
        }
    }

    #[test]
    fn a_forged_start_is_repaired_within_a_second() {
        let mut m = SendTimeMap::default();
        // A forger is first with the live session id and a timestamp 10 s ahead.
        assert!(m.t_send_ns(4, 10 * S, 0).is_some());
        // The real sender's datagrams contradict it: refused, until 1 s without a plausible one.
        let mut refused = 0;
        for k in 0..1000u64 {
            let t = 1 + k * 2 * MS;
            match m.t_send_ns(4, t, t + 50_000) {
                None => refused += 1,
                Some(s) => assert_eq!(s, t + 50_000, "mapped from its own window once restarted"),
            }
        }
        assert!((500..=502).contains(&refused), "{refused} refused");
    }

    /// A forger who knows the live session id and sends, between every two genuine datagrams
    /// from `start_s` on, the timestamp furthest ahead that is still plausible (found by trying);
    /// 60 s of a session. How early the genuine datagrams are mapped then (ns), every second.
    fn patient_forger(start_s: u64) -> Vec<u64> {
        let mut m = SendTimeMap::default();
        let offset = 5 * S;
        let mut shifts = Vec::new();
        for k in 0..30_000u64 {
            let t = k * 2 * MS;
            let genuine = m.t_send_ns(1, t, t + offset + 50_000).expect("the genuine sender is never refused");
            if k % 500 == 0 {
                shifts.push((t + offset).saturating_sub(genuine));
            }
            if t < start_s * S {
                continue;
            }
            let at = t + offset + 60_000;
            let (mut lo, mut hi) = (t, t + 10 * S);
            while hi - lo > 1 {
                let mid = lo + (hi - lo) / 2;
                if m.clone().t_send_ns(1, mid, at).is_some() {
                    lo = mid;
                } else {
                    hi = mid;
                }
            }
            assert!(m.t_send_ns(1, lo, at).is_some());
        }
        shifts
    }

    /// The limitation, measured: without a key, a patient forger moves the mapping by no more
    /// than rule 2 allows (20 ms + 1000 ppm of the session's age); one that starts mid-session
    /// is held back further by rule 3. The genuine sender is never refused meanwhile.
    #[test]
    fn a_patient_forger_moves_the_mapping_no_faster_than_the_drift_bound() {
        let ms = |v: &[u64]| v.iter().map(|x| format!("{:.1}", *x as f64 / 1e6)).collect::<Vec<_>>().join(" ");
        let from_start = patient_forger(0);
        let mid_session = patient_forger(10);
        eprintln!("a patient forger from t = 0, mapping early by (ms, each second): {}", ms(&from_start));
        eprintln!("a patient forger from t = 10 s: {}", ms(&mid_session));
        for (k, shift) in from_start.iter().enumerate() {
            assert!(*shift <= 20 * MS + k as u64 * MS, "{k} s: {shift} ns");
        }
        for (k, shift) in mid_session.iter().enumerate() {
            assert!(*shift <= 20 * MS + k as u64 * MS, "{k} s: {shift} ns");
        }
    }

    #[test]
    fn a_silent_sender_restarts_its_estimate() {
        let mut m = SendTimeMap::default();
        assert_eq!(m.t_send_ns(1, 0, 50_000), Some(50_000));
        // 2 s later its clock says 0.5 s (a restart under the same id, say): not refused forever.
        assert_eq!(m.t_send_ns(1, 500 * MS, 2 * S), Some(2 * S));
    }
}
