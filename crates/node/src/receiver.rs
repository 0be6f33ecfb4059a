//! What a receiver knows about the incoming stream: the newest sample by sequence, and counts of
//! received, duplicate, reordered and lost datagrams (a 128-sequence sliding window, as in
//! anti-replay windows).

use serde::Serialize;

/// The verdict on one datagram's sequence number.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Arrival {
    /// Newer than everything before: the receiver uses it.
    Fresh,
    /// Older than the newest but not seen before (it was overtaken): counted, not used.
    Reordered,
    /// Seen before (or too old to tell): counted, dropped.
    Duplicate,
}

/// Counters for `summary.json`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize)]
pub struct StreamCounts {
    /// Distinct sequence numbers received.
    pub received: u64,
    /// Sequence numbers never received between the first and the newest.
    pub lost: u64,
    pub duplicate: u64,
    pub reordered: u64,
}

impl std::ops::AddAssign for StreamCounts {
    fn add_assign(&mut self, o: StreamCounts) {
        self.received += o.received;
        self.lost += o.lost;
        self.duplicate += o.duplicate;
        self.reordered += o.reordered;
    }
}

/// Sequence tracking for one peer session.
#[derive(Debug, Clone, Default)]
pub struct SequenceTracker {
    first: Option<u64>,
    highest: u64,
    /// Bit `i` set: sequence `highest - i` was received.
    window: u128,
    counts: StreamCounts,
}

impl SequenceTracker {
    pub fn new() -> Self {
        Self::default()
    }

    /// Account for a datagram with sequence `seq`.
    pub fn observe(&mut self, seq: u64) -> Arrival {
        let Some(_) = self.first else {
            self.first = Some(seq);
            self.highest = seq;
            self.window = 1;
            self.counts.received = 1;
            return Arrival::Fresh;
        };
        if seq > self.highest {
            let shift = seq - self.highest;
            self.window = if shift >= 128 { 0 } else { self.window << shift };
            self.window |= 1;
            self.highest = seq;
            self.counts.received += 1;
            return Arrival::Fresh;
        }
        let back = self.highest - seq;
        if back >= 128 || self.window & (1u128 << back) != 0 {
            self.counts.duplicate += 1;
            return Arrival::Duplicate;
        }
        self.window |= 1u128 << back;
        self.counts.received += 1;
        self.counts.reordered += 1;
        Arrival::Reordered
    }

    /// The newest sequence seen.
    pub fn highest(&self) -> Option<u64> {
        self.first.map(|_| self.highest)
    }

    pub fn counts(&self) -> StreamCounts {
        let mut c = self.counts;
        if let Some(first) = self.first {
            c.lost = (self.highest - first + 1).saturating_sub(c.received);
        }
        c
    }

    /// Share of the last 100 sequence numbers up to the newest *received* that arrived (the loss
    /// rate of the stream as it stands; an outage that is still going on shows in the watchdog's
    /// state, not here); 0 before any.
    pub fn success_rate_last_100(&self) -> f64 {
        let Some(first) = self.first else { return 0.0 };
        let span = (self.highest - first + 1).min(100);
        let mask = if span >= 128 { u128::MAX } else { (1u128 << span) - 1 };
        (self.window & mask).count_ones() as f64 / span as f64
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn in_order_stream_has_no_loss() {
        let mut t = SequenceTracker::new();
        for s in 10..500 {
            assert_eq!(t.observe(s), Arrival::Fresh);
        }
        assert_eq!(t.counts(), StreamCounts { received: 490, lost: 0, duplicate: 0, reordered: 0 });
        assert_eq!(t.success_rate_last_100(), 1.0);
    }

    #[test]
    fn counts_loss_duplicates_and_reordering() {
        let mut t = SequenceTracker::new();
        for s in 0..100 {
            if s % 10 != 3 {
                t.observe(s);
            }
        }
        assert_eq!(t.observe(50), Arrival::Duplicate);
        assert_eq!(t.observe(93), Arrival::Reordered);
        assert_eq!(t.observe(93), Arrival::Duplicate);
        assert_eq!(t.observe(99), Arrival::Duplicate);
        let c = t.counts();
        assert_eq!((c.received, c.lost, c.duplicate, c.reordered), (91, 9, 3, 1));
        assert!((t.success_rate_last_100() - 0.91).abs() < 1e-12);
        // Far-too-old sequence numbers are treated as duplicates (cannot tell).
        for s in 100..400 {
            t.observe(s);
        }
        assert_eq!(t.observe(5), Arrival::Duplicate);
    }

    #[test]
    fn a_jump_clears_the_window() {
        let mut t = SequenceTracker::new();
        t.observe(0);
        assert_eq!(t.observe(1000), Arrival::Fresh);
        assert_eq!(t.counts().lost, 999);
        assert!((t.success_rate_last_100() - 0.01).abs() < 1e-12);
    }
}
