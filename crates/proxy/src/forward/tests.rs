//! The forwarder on a fake clock: no sockets, no threads. Time is whatever the test says it is.

use super::*;
use teleop_core::delay::Trace;
use teleop_wire::{encode, encode_authenticated, Kind, StateMessage, HEADER_LEN, PEEK_LEN};

const MS: u64 = 1_000_000;
const US: u64 = 1_000;
const S_NS: u64 = 1_000_000_000;

/// What the proxy's rounding, `ceil(r * 1e9)` with `r` in seconds, can add to an instant: a
/// release due on arrival (`r = arrival_ns * 1e-9`) may come out 1 ns after it (the float round
/// trip); the proxy has always rounded so.
const ROUNDING_NS: u64 = 1;

use Direction::{MasterToSlave as M2S, SlaveToMaster as S2M};

/// The master's and the slave's addresses (the sources the forwarder takes).
fn node(dir: Direction) -> SocketAddr {
    match dir {
        M2S => "127.0.0.1:47100".parse().expect("address"),
        S2M => "127.0.0.1:47101".parse().expect("address"),
    }
}

/// A source that is neither node.
fn stranger() -> SocketAddr {
    "127.0.0.1:47999".parse().expect("address")
}

/// A valid 3-joint datagram of `dir`'s sender.
fn datagram(dir: Direction, session: u64, seq: u64, timestamp_ns: u64) -> Vec<u8> {
    let kind = match dir {
        M2S => Kind::MasterState,
        S2M => Kind::SlaveState,
    };
    let m = StateMessage::new(kind, session, seq, timestamp_ns, &[0.1, -0.5, 1.0], &[0.0, 2.0, -0.25])
        .expect("3 joints are valid");
    let mut buf = [0u8; MAX_DATAGRAM];
    let n = encode(&m, &mut buf).expect("MAX_DATAGRAM holds any message");
    buf[..n].to_vec()
}

/// A direction without impairments (its source is set by [`forwarder`]).
fn clean(profile: DelayProfile) -> DirectionSettings {
    impaired(profile, Impairments::default())
}

fn impaired(profile: DelayProfile, impairments: Impairments) -> DirectionSettings {
    DirectionSettings { profile, impairments, source: stranger() }
}

/// A forwarder taking each direction from its node, without a key, seed 1.
fn forwarder(m2s: DirectionSettings, s2m: DirectionSettings) -> Forwarder {
    keyed(m2s, s2m, 1, None)
}

fn keyed(m2s: DirectionSettings, s2m: DirectionSettings, seed: u64, key: Option<Key>) -> Forwarder {
    Forwarder::new(
        DirectionSettings { source: node(M2S), ..m2s },
        DirectionSettings { source: node(S2M), ..s2m },
        seed,
        key,
    )
}

/// One datagram into the proxy: when it arrives, its direction and its bytes.
type Arrival = (u64, Direction, Vec<u8>);

/// Datagrams of session 1 sent every `period_ns` from `first_ns`, arriving after `latency(k)`.
fn stream(dir: Direction, n: u64, first_ns: u64, period_ns: u64, latency: impl Fn(u64) -> u64) -> Vec<Arrival> {
    (0..n)
        .map(|k| {
            let ts = first_ns + k * period_ns;
            (ts + latency(k), dir, datagram(dir, 1, k, ts))
        })
        .collect()
}

/// Merge streams by arrival (stable: at equal instants the first stream's datagram first).
fn merge(mut a: Vec<Arrival>, b: Vec<Arrival>) -> Vec<Arrival> {
    a.extend(b);
    a.sort_by_key(|x| x.0);
    a
}

/// A perfect scheduler on a fake clock (after quinn-proto's test `Pair::drive`): jump to the next
/// event, an arrival or `poll_timeout`; hand in what arrives at that instant, then send every
/// release due, each at exactly that instant. Returns the releases in the order they were sent.
fn drive(f: &mut Forwarder, arrivals: &[Arrival]) -> Vec<Release> {
    assert!(arrivals.windows(2).all(|w| w[0].0 <= w[1].0), "arrivals in time order");
    let mut out = Vec::new();
    let mut next = 0;
    let mut last = 0;
    loop {
        let now = match (arrivals.get(next).map(|a| a.0), f.poll_timeout()) {
            (None, None) => break,
            (Some(a), Some(t)) => a.min(t),
            (Some(a), None) => a,
            (None, Some(t)) => t,
        };
        assert!(now >= last, "time runs forward: {now} after {last}");
        last = now;
        while let Some((_, dir, bytes)) = arrivals.get(next).filter(|a| a.0 == now) {
            f.handle(now, *dir, node(*dir), bytes);
            next += 1;
        }
        while let Some(r) = f.poll_release(now) {
            assert_eq!(r.release_ns, now, "released exactly when due");
            f.on_sent(&r, now);
            out.push(r);
        }
        assert!(f.poll_timeout().is_none_or(|t| t > now), "nothing due is left behind");
    }
    out
}

/// The release the rule gives, as the proxy rounds it (before jitter).
fn rule_ns(profile: &DelayProfile, t_send_ns: u64, arrival_ns: u64) -> u64 {
    let r = teleop_core::delay::release_time(profile, t_send_ns as f64 * 1e-9, arrival_ns as f64 * 1e-9);
    ((r * 1e9).ceil() as u64).max(arrival_ns)
}

fn seqs(rs: &[Release], dir: Direction) -> Vec<u64> {
    rs.iter().filter(|r| r.direction == dir).map(|r| r.seq).collect()
}

#[test]
fn constant_delay_releases_at_arrival_plus_delay() {
    let mut f = forwarder(clean(DelayProfile::Constant { delay_s: 0.05 }), clean(DelayProfile::ZERO));
    // The sender's clock 1 s behind the proxy's, a steady 40 us latency: t_send = arrival.
    let out = drive(&mut f, &stream(M2S, 500, 0, 2 * MS, |_| 1000 * MS + 40 * US));
    assert_eq!(seqs(&out, M2S), (0..500).collect::<Vec<_>>());
    for r in &out {
        assert_eq!(r.t_send_ns, r.arrival_ns);
        // Within the rule's resolution (1 ns) and the rounding up to whole ns.
        let late = r.release_ns - (r.arrival_ns + 50 * MS);
        assert!(late <= 2, "seq {} released {late} ns after arrival + delay", r.seq);
    }
    // All within the session's first second: its probation, mapped at arrival.
    assert_eq!(
        f.counts(M2S),
        IngressCounts { received: 500, mapped_on_arrival: 500, probation: 500, ..Default::default() }
    );
    assert_eq!(f.stats(M2S).forwarded, 500);
}

#[test]
fn releases_follow_the_rule_for_the_papers_profiles() {
    let (tm, ts) = (DelayProfile::PAPER_MASTER, DelayProfile::PAPER_SLAVE);
    let mut f = forwarder(clean(tm.clone()), clean(ts.clone()));
    // 10 s of both directions at 500 Hz, interleaved, with latencies varying in 30..80 us.
    let latency = |k: u64| (30 + (k * 37) % 50) * US;
    let arrivals = merge(stream(M2S, 5000, 0, 2 * MS, latency), stream(S2M, 5000, MS, 2 * MS, latency));
    let out = drive(&mut f, &arrivals);
    assert_eq!(out.len(), 10_000);
    assert!(out.windows(2).all(|w| w[0].release_ns <= w[1].release_ns));
    for (dir, profile, first) in [(M2S, &tm, 0), (S2M, &ts, MS)] {
        let mut rs: Vec<&Release> = out.iter().filter(|r| r.direction == dir).collect();
        rs.sort_by_key(|r| r.seq);
        let mut min_offset = u64::MAX;
        let probation_end = rs[0].arrival_ns + crate::send_time::PROBATION_NS;
        for r in rs {
            let sent = first + r.seq * 2 * MS;
            min_offset = min_offset.min(r.arrival_ns - sent);
            // The first second (the probation) at arrival; then the smallest latency of the
            // window, which is the smallest so far (30 us comes every 50 datagrams).
            let want = if r.arrival_ns <= probation_end { r.arrival_ns } else { sent + min_offset };
            assert_eq!(r.t_send_ns, want, "{dir:?} seq {}: send time mapped", r.seq);
            assert_eq!(r.release_ns, rule_ns(profile, r.t_send_ns, r.arrival_ns), "{dir:?} seq {}", r.seq);
            // The rule itself: r >= arrival, r - T(r) >= t_send, and nothing 3 ns earlier would do.
            let (rel, t_send) = (r.release_ns as f64 * 1e-9, r.t_send_ns as f64 * 1e-9);
            assert!(r.release_ns >= r.arrival_ns);
            assert!(rel - profile.delay_at(rel) >= t_send - 1e-12);
            let earlier = rel - 3e-9;
            assert!(r.release_ns < r.arrival_ns + 3 || earlier - profile.delay_at(earlier) < t_send);
        }
    }
}

#[test]
fn a_fast_shrinking_delay_compresses_releases_but_keeps_send_order() {
    // T = 0.3 s until 0.1 s, then down to 0 at 0.15 s (Tdot = -6). For 0.1 <= r <= 0.15,
    // r - T(r) = 7 r - 0.9, so what is sent at ts <= 0.15 s is released at (ts + 0.9) / 7: 75
    // datagrams sent over 150 ms come out over 21 ms, 2/7 ms apart, each one's delay overlapping
    // the next ones'. The rule is monotone in the send time (the earliest r with r - T(r) >= ts
    // can only move later as ts grows), so it compresses but never reorders; reordering comes
    // from jitter (below).
    let trace = Trace::new(vec![(0.0, 0.3), (0.1, 0.3), (0.15, 0.0)]).expect("valid trace");
    let mut f = forwarder(clean(DelayProfile::Trace(trace)), clean(DelayProfile::ZERO));
    let out = drive(&mut f, &stream(M2S, 150, 0, 2 * MS, |_| 0));
    assert_eq!(seqs(&out, M2S), (0..150).collect::<Vec<_>>(), "released in send order");
    for r in &out {
        let ts = r.seq * 2 * MS;
        let expected = if ts <= 150 * MS { (ts + 900 * MS) / 7 } else { ts };
        assert!(r.release_ns.abs_diff(expected) <= 2, "seq {}: {} vs {expected}", r.seq, r.release_ns);
    }
    for w in out[..76].windows(2) {
        let gap = w[1].release_ns - w[0].release_ns;
        assert!(gap.abs_diff(2 * MS / 7) <= 4, "gap {gap} ns");
    }
    // The first datagram waits 128.6 ms; the one sent at 0.15 s not at all.
    assert!(out[0].release_ns.abs_diff(128_571_429) <= 2);
    assert!(out[75].release_ns - out[75].arrival_ns <= ROUNDING_NS);
}

#[test]
fn jitter_stays_in_bounds_and_can_reorder() {
    let imp = Impairments { jitter_us: 500.0, ..Default::default() };
    let mut f = forwarder(impaired(DelayProfile::ZERO, imp), clean(DelayProfile::ZERO));
    let out = drive(&mut f, &stream(M2S, 2000, 0, 100 * US, |_| 0));
    assert_eq!(out.len(), 2000);
    // The extra delay is exactly the rule's draw for that datagram (same derived seed).
    let mut rule = ImpairmentRule::new(imp, M2S.impairment_seed(1));
    let extra: Vec<u64> = (0..2000)
        .map(|_| match rule.on_datagram() {
            Verdict::Forward { extra_ns, .. } => extra_ns,
            Verdict::Drop => unreachable!("no loss configured"),
        })
        .collect();
    for r in &out {
        let added = r.release_ns - r.arrival_ns;
        assert!(added - extra[r.seq as usize] <= ROUNDING_NS);
        assert!(added <= 500 * US + ROUNDING_NS);
    }
    assert!(out.iter().map(|r| r.release_ns - r.arrival_ns).max() > Some(490 * US));
    // Datagrams 100 us apart with up to 500 us of jitter: later ones overtake earlier ones.
    let inversions = out.windows(2).filter(|w| w[1].seq < w[0].seq).count();
    assert!(inversions > 100, "{inversions} inversions");
}

#[test]
fn two_directions_interleave_in_release_order() {
    let mut f =
        forwarder(clean(DelayProfile::Constant { delay_s: 0.0105 }), clean(DelayProfile::Constant { delay_s: 0.003 }));
    // Master sends at 0, 2, 4 .. ms (released at 2k + 10.5), slave at 1, 3, 5 .. (at 2k + 4).
    let arrivals = merge(stream(M2S, 100, 0, 2 * MS, |_| 0), stream(S2M, 100, MS, 2 * MS, |_| 0));
    let out = drive(&mut f, &arrivals);
    let mut expected: Vec<(u64, Direction, u64)> =
        (0..100u64).flat_map(|k| [(2 * k * MS + 10_500 * US, M2S, k), ((2 * k + 4) * MS, S2M, k)]).collect();
    expected.sort_by_key(|e| e.0);
    assert_eq!(out.len(), expected.len());
    for (r, (at, dir, seq)) in out.iter().zip(&expected) {
        assert_eq!((r.direction, r.seq), (*dir, *seq));
        assert!(r.release_ns.abs_diff(*at) <= 2);
    }
}

#[test]
fn equal_release_instants_go_in_arrival_order_across_directions() {
    let dup = Impairments { duplicate: 1.0, ..Default::default() };
    let mut f = forwarder(impaired(DelayProfile::ZERO, dup), clean(DelayProfile::ZERO));
    let at = 5 * MS;
    f.handle(at, S2M, node(S2M), &datagram(S2M, 1, 0, at));
    f.handle(at, M2S, node(M2S), &datagram(M2S, 1, 0, at));
    f.handle(at, S2M, node(S2M), &datagram(S2M, 1, 1, at));
    let order: Vec<(Direction, u64)> =
        std::iter::from_fn(|| f.poll_release(at + ROUNDING_NS)).map(|r| (r.direction, r.seq)).collect();
    // The duplicate is queued right behind its original.
    assert_eq!(order, [(S2M, 0), (M2S, 0), (M2S, 0), (S2M, 1)]);
}

#[test]
fn the_forwarder_maps_send_times_per_session_and_direction() {
    let c = DelayProfile::Constant { delay_s: 0.1 };
    let mut f = forwarder(clean(c.clone()), clean(c));
    let mut release = |now: u64, dir: Direction, session: u64, ts: u64| {
        f.handle(now, dir, node(dir), &datagram(dir, session, 0, ts));
        let r = f.poll_release(u64::MAX).expect("queued");
        assert!(r.release_ns.abs_diff(r.t_send_ns + 100 * MS) <= 2);
        r.t_send_ns
    };
    // Master clock 1 s behind, latencies 50, 30, 80 us, then 50 us: its first second (the
    // probation) mapped at arrival, then by the smallest sample of the window.
    assert_eq!(release(1_000_050_000, M2S, 7, 0), 1_000_050_000);
    assert_eq!(release(1_002_030_000, M2S, 7, 2 * MS), 1_002_030_000);
    assert_eq!(release(1_004_080_000, M2S, 7, 4 * MS), 1_004_080_000);
    for k in 3..=500u64 {
        let ts = k * 2 * MS;
        assert_eq!(release(ts + 1_000_050_000, M2S, 7, ts), ts + 1_000_050_000);
    }
    assert_eq!(release(2_002_050_000, M2S, 7, 1_002 * MS), 2_002_030_000);
    assert_eq!(release(1_004_080_000 + S_NS, M2S, 7, 4 * MS + S_NS), 1_004_030_000 + S_NS);
    // The other direction keeps its own map (same session id, other sender).
    assert_eq!(release(2_005_000_000, S2M, 7, 1_004_000_000), 2_005_000_000);
    // A new master session: its own probation, even though this offset is larger.
    assert_eq!(release(5_000_000_000, M2S, 8, 0), 5_000_000_000);
    assert_eq!(release(5_002_010_000, M2S, 8, 2 * MS), 5_002_010_000);
}

#[test]
fn burst_loss_drops_exactly_that_run() {
    let burst = Impairments { burst_loss: 50, burst_start: 1000, ..Default::default() };
    let mut f = forwarder(impaired(DelayProfile::ZERO, burst), clean(DelayProfile::ZERO));
    let arrivals = merge(stream(M2S, 2000, 0, 2 * MS, |_| 0), stream(S2M, 2000, MS, 2 * MS, |_| 0));
    let out = drive(&mut f, &arrivals);
    assert_eq!(seqs(&out, M2S), (0..1000).chain(1050..2000).collect::<Vec<_>>());
    assert_eq!(seqs(&out, S2M), (0..2000).collect::<Vec<_>>(), "the other direction untouched");
    // The first second's 501 datagrams (to the first one a second after the first) in probation.
    let probation = IngressCounts { mapped_on_arrival: 501, probation: 501, ..Default::default() };
    assert_eq!(f.counts(M2S), IngressCounts { received: 2000, dropped: 50, ..probation });
    assert_eq!(f.direction_summary(M2S).forwarded, 1950);
    assert_eq!(f.direction_summary(S2M).dropped_by_impairment, 0);
}

#[test]
fn loss_and_duplication_follow_the_seed() {
    let imp = Impairments { loss: 0.1, duplicate: 0.05, ..Default::default() };
    let n = 20_000u64;
    let run = |seed: u64| {
        let mut f = keyed(impaired(DelayProfile::ZERO, imp), clean(DelayProfile::ZERO), seed, None);
        let out = drive(&mut f, &stream(M2S, n, 0, 2 * MS, |_| 0));
        (seqs(&out, M2S), f.counts(M2S), f.stats(M2S).forwarded)
    };
    let (released, counts, forwarded) = run(42);
    // Exactly the rule's verdicts under the direction's derived seed.
    let mut rule = ImpairmentRule::new(imp, M2S.impairment_seed(42));
    let expected: Vec<u64> = (0..n)
        .flat_map(|k| match rule.on_datagram() {
            Verdict::Drop => vec![],
            Verdict::Forward { copies, .. } => vec![k; usize::from(copies)],
        })
        .collect();
    assert_eq!(released, expected);
    assert_eq!(counts.received, n);
    assert_eq!(forwarded, n - counts.dropped + counts.duplicated);
    // Rates within 5 standard deviations: loss 10 %, duplication 5 % of what is not lost.
    let (lost, dup) = (counts.dropped as f64 / n as f64, counts.duplicated as f64 / n as f64);
    assert!((lost - 0.1).abs() < 5.0 * (0.1f64 * 0.9 / n as f64).sqrt(), "loss {lost}");
    assert!((dup - 0.045).abs() < 5.0 * (0.045f64 * 0.955 / n as f64).sqrt(), "dup {dup}");
    // Reproducible, and another seed draws another sequence.
    assert_eq!(run(42).0, released);
    assert_ne!(run(43).0, released);
}

#[test]
fn unparsed_headers_are_refused_and_counted() {
    let mut f = forwarder(clean(DelayProfile::Constant { delay_s: 0.1 }), clean(DelayProfile::ZERO));
    let valid = datagram(M2S, 1, 5, 0);
    let mut bad_magic = valid.clone();
    bad_magic[0] = b'X';
    let junk: [&[u8]; 3] = [b"hello", &valid[..PEEK_LEN - 1], &bad_magic];
    for (i, bytes) in junk.iter().enumerate() {
        let at = (7 + i as u64) * MS;
        assert_eq!(f.handle(at, M2S, node(M2S), bytes), Handled::Refused(Refusal::UnparsedHeader), "{i}");
        assert_eq!(f.poll_timeout(), None, "nothing queued");
    }
    // Only the header is read: a valid header with a cut body is forwarded with its sequence
    // (judging the body is the nodes' business), and the junk left the send-time map alone (the
    // session's first datagram, in probation: mapped at arrival).
    f.handle(20 * MS, M2S, node(M2S), &valid[..HEADER_LEN + 4]);
    let r = f.poll_release(u64::MAX).expect("forwarded");
    assert_eq!((r.seq, r.t_send_ns, r.bytes()), (5, 20 * MS, &valid[..HEADER_LEN + 4]));
    assert_eq!(
        f.counts(M2S),
        IngressCounts { received: 4, unparsed: 3, mapped_on_arrival: 1, probation: 1, ..Default::default() }
    );
    f.handle(30 * MS, S2M, node(S2M), b"?");
    assert_eq!(f.direction_summary(S2M).unparsed_header, 1);
}

#[test]
fn poll_timeout_tells_the_next_wake_up() {
    let burst = Impairments { burst_loss: 1, burst_start: 2, ..Default::default() };
    let mut f = forwarder(
        clean(DelayProfile::Constant { delay_s: 0.01 }),
        impaired(DelayProfile::Constant { delay_s: 0.003 }, burst),
    );
    assert_eq!(f.poll_timeout(), None);
    assert!(f.poll_release(u64::MAX).is_none());
    let queued = |h: Handled| match h {
        Handled::Queued { release_ns, copies: 1, earliest } => (release_ns, earliest),
        other => panic!("{other:?}"),
    };
    // A first datagram is the earliest: wake the scheduler.
    let (m0, wake) = queued(f.handle(0, M2S, node(M2S), &datagram(M2S, 1, 0, 0)));
    assert!(wake && m0.abs_diff(10 * MS) <= 2);
    assert_eq!(f.poll_timeout(), Some(m0));
    // One due earlier, from the other direction: wake again, earlier.
    let (s0, wake) = queued(f.handle(MS, S2M, node(S2M), &datagram(S2M, 1, 0, MS)));
    assert!(wake && s0.abs_diff(4 * MS) <= 2);
    assert_eq!(f.poll_timeout(), Some(s0));
    // In-order traffic does not wake it.
    let (m1, wake) = queued(f.handle(2 * MS, M2S, node(M2S), &datagram(M2S, 1, 1, 2 * MS)));
    assert!(!wake && m1 > m0);
    let (s1, wake) = queued(f.handle(3 * MS, S2M, node(S2M), &datagram(S2M, 1, 1, 3 * MS)));
    assert!(!wake && s1.abs_diff(6 * MS) <= 2);
    // The third slave datagram is the burst: dropped, nothing queued.
    assert_eq!(f.handle(5 * MS, S2M, node(S2M), &datagram(S2M, 1, 2, 5 * MS)), Handled::Dropped);
    assert_eq!(f.poll_timeout(), Some(s0));
    // Nothing before its time; then in order, the timeout following.
    assert!(f.poll_release(s0 - 1).is_none());
    let mut order = Vec::new();
    while let Some(t) = f.poll_timeout() {
        let r = f.poll_release(t).expect("due at its timeout");
        assert_eq!(r.release_ns, t);
        order.push((r.direction, r.seq, t));
    }
    assert_eq!(order, [(S2M, 0, s0), (S2M, 1, s1), (M2S, 0, m0), (M2S, 1, m1)]);
    assert_eq!(f.poll_timeout(), None);
}

#[test]
fn recorded_sends_give_release_error_and_applied_delay_statistics() {
    let mut f = forwarder(clean(DelayProfile::Constant { delay_s: 0.01 }), clean(DelayProfile::ZERO));
    let mut logs = Vec::new();
    for k in 0..100u64 {
        f.handle(k * 2 * MS, M2S, node(M2S), &datagram(M2S, 1, k, k * 2 * MS));
        let r = f.poll_release(u64::MAX).expect("queued");
        // A scheduler 0..9 us late.
        let late = (k % 10) * US;
        logs.push(f.on_sent(&r, r.release_ns + late));
    }
    f.handle(300 * MS, M2S, node(M2S), &datagram(M2S, 1, 100, 300 * MS));
    let failed = f.poll_release(u64::MAX).expect("queued");
    f.on_send_failed(&failed);

    let s = f.direction_summary(M2S);
    assert_eq!((s.received, s.forwarded, s.send_errors), (101, 100, 1));
    assert_eq!(s.release_error_us.count, 100);
    assert!((s.release_error_us.max - 9.0).abs() < 1e-9, "{:?}", s.release_error_us);
    assert!((s.release_error_us.p50 - 4.0).abs() < 0.01, "{:?}", s.release_error_us);
    // applied = actual - t_send = 10 ms + (0..2 ns of rounding) + late, T = 10 ms.
    assert!((s.applied_minus_profile_us.max - 9.0).abs() < 0.01, "{:?}", s.applied_minus_profile_us);
    assert!((s.applied_minus_profile_signed_mean_us - 4.5).abs() < 0.01, "{}", s.applied_minus_profile_signed_mean_us);
    assert_eq!(f.direction_summary(S2M).forwarded, 0);
    assert_eq!(f.direction_summary(S2M).applied_minus_profile_signed_mean_us, 0.0);

    let e = logs[3];
    assert_eq!((e.direction, e.seq, e.arrival_ns, e.t_send_ns), (M2S, 3, 6 * MS, 6 * MS));
    assert_eq!(e.actual_ns - e.scheduled_ns, 3 * US);
    assert_eq!(e.profile_delay_ns, 10 * MS);
}

#[test]
fn a_packet_log_line_keeps_the_csv_format() {
    let e = PacketLog {
        direction: M2S,
        seq: 42,
        arrival_ns: 1_500_000_000,
        t_send_ns: 1_499_950_000,
        scheduled_ns: 1_900_000_000,
        actual_ns: 1_900_012_345,
        profile_delay_ns: 400_000_000,
    };
    let mut out = Vec::new();
    e.write_csv_line(&mut out).expect("writes");
    PacketLog { direction: S2M, seq: u64::MAX, ..e }.write_csv_line(&mut out).expect("writes");
    assert_eq!(
        String::from_utf8(out).expect("ASCII"),
        "m2s,42,1.500000000,1.499950000,1.900000000,1.900012345,0.400062345,0.400000000,12.345\n\
         s2m,-1,1.500000000,1.499950000,1.900000000,1.900012345,0.400062345,0.400000000,12.345\n"
    );
    assert_eq!(PacketLog::csv_header().split(',').count(), 9);
}

fn release_at(release_ns: u64, seq: u64) -> Release {
    Release { direction: M2S, seq, arrival_ns: 0, t_send_ns: 0, release_ns, len: 0, bytes: [0; MAX_DATAGRAM] }
}

#[test]
fn release_queue_pops_in_release_then_arrival_order() {
    let mut q = ReleaseQueue::with_capacity(4);
    let wakes: Vec<bool> =
        [(30, 0), (10, 1), (20, 2), (10, 3)].iter().map(|&(r, s)| q.push(release_at(r, s))).collect();
    assert_eq!(wakes, [true, true, false, false], "only a strictly earlier release is the new earliest");
    assert_eq!((q.next_release(), q.len()), (Some(10), 4));
    assert!(q.pop_due(9).is_none());
    let order: Vec<u64> = std::iter::from_fn(|| q.pop_due(100).map(|p| p.seq)).collect();
    assert_eq!(order, vec![1, 3, 2, 0]);
    assert!(q.is_empty());
    // Slots are reused.
    q.push(release_at(5, 9));
    assert_eq!(q.slots.len(), 4);
    assert_eq!(q.pop_due(5).map(|p| p.seq), Some(9));
}

/// A deterministic stream of draws (xorshift64).
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        self.0
    }

    /// Uniform in `lo..=hi`.
    fn between(&mut self, lo: u64, hi: u64) -> u64 {
        lo + self.next() % (hi - lo + 1)
    }
}

/// A sender on another host: it sends every 2 ms from `first_ns` (proxy time), stamping with a
/// clock that runs at `1 + ppm * 1e-6` of the proxy's and reads `clock_offset_ns` at the
/// proxy's t = 0; each datagram arrives 50..500 us after it was sent.
struct DriftingSender {
    dir: Direction,
    ppm: i128,
    clock_offset_ns: u64,
    first_ns: u64,
    k: u64,
    rng: Rng,
    next_arrival_ns: u64,
}

const PERIOD_NS: u64 = 2 * MS;

impl DriftingSender {
    fn new(dir: Direction, ppm: i128, clock_offset_ns: u64, first_ns: u64, seed: u64) -> Self {
        let mut s = DriftingSender { dir, ppm, clock_offset_ns, first_ns, k: 0, rng: Rng(seed), next_arrival_ns: 0 };
        s.next_arrival_ns = s.sent_ns(0) + s.rng.between(50 * US, 500 * US);
        s
    }

    /// When datagram `k` was sent (proxy time): the truth the mapping estimates.
    fn sent_ns(&self, k: u64) -> u64 {
        self.first_ns + k * PERIOD_NS
    }

    /// The sender's timestamp of datagram `k`.
    fn timestamp_ns(&self, k: u64) -> u64 {
        let t = self.sent_ns(k) as i128;
        (t + t * self.ppm / 1_000_000) as u64 + self.clock_offset_ns
    }

    /// Datagram `k` into `buf`; its length.
    fn encode(&self, k: u64, buf: &mut [u8; MAX_DATAGRAM]) -> usize {
        let kind = if self.dir == M2S { Kind::MasterState } else { Kind::SlaveState };
        let m = StateMessage::new(kind, 1, k, self.timestamp_ns(k), &[0.1, -0.5, 1.0], &[0.0, 2.0, -0.25])
            .expect("3 joints are valid");
        encode(&m, buf).expect("MAX_DATAGRAM holds any message")
    }

    fn advance(&mut self) {
        self.k += 1;
        self.next_arrival_ns = self.sent_ns(self.k) + self.rng.between(50 * US, 500 * US);
    }
}

/// What a drift run came to in one direction.
#[derive(Debug, Default, Clone, Copy)]
struct DriftResult {
    released: u64,
    /// The largest `|applied - T(release)|`, `applied = release - (true send time)` (ns).
    worst_applied_ns: u64,
    /// The largest `|t_send - true send time|` (ns).
    worst_mapping_ns: u64,
    /// The same from the second second on, once the window has seen the latency floor (ns).
    worst_mapping_settled_ns: u64,
    /// The same for the session minimum the proxy used before (ns).
    worst_session_min_ns: u64,
}

/// Both directions for `duration_ns` under the paper's profiles, each from a host whose clock
/// drifts by its `ppm`, released by a perfect scheduler.
fn drift_run(ppm: [i128; 2], duration_ns: u64) -> [DriftResult; 2] {
    let profiles = [DelayProfile::PAPER_MASTER, DelayProfile::PAPER_SLAVE];
    let mut f = forwarder(clean(profiles[0].clone()), clean(profiles[1].clone()));
    let mut senders =
        [DriftingSender::new(M2S, ppm[0], 3_000 * MS, 0, 7), DriftingSender::new(S2M, ppm[1], 1_000_000 * MS, MS, 11)];
    let mut out = [DriftResult::default(); 2];
    // The old rule, `min(arrival - timestamp)` over the session, kept alongside.
    let mut session_min = [i128::MAX; 2];
    let mut buf = [0u8; MAX_DATAGRAM];
    let release_until = |f: &mut Forwarder, until: u64, senders: &[DriftingSender; 2], out: &mut [DriftResult; 2]| {
        while let Some(t) = f.poll_timeout().filter(|t| *t <= until) {
            while let Some(r) = f.poll_release(t) {
                f.on_sent(&r, t);
                let d = r.direction.index();
                let sent = senders[d].sent_ns(r.seq);
                let profile_ns = (profiles[d].delay_at(t as f64 * 1e-9) * 1e9) as i64;
                let o = &mut out[d];
                o.released += 1;
                o.worst_applied_ns = o.worst_applied_ns.max(((t - sent) as i64 - profile_ns).unsigned_abs());
                o.worst_mapping_ns = o.worst_mapping_ns.max(r.t_send_ns.abs_diff(sent));
                if sent >= 1_100 * MS {
                    o.worst_mapping_settled_ns = o.worst_mapping_settled_ns.max(r.t_send_ns.abs_diff(sent));
                }
            }
        }
    };
    loop {
        let i = if senders[0].next_arrival_ns <= senders[1].next_arrival_ns { 0 } else { 1 };
        let s = &senders[i];
        if s.sent_ns(s.k) >= duration_ns {
            break;
        }
        let now = s.next_arrival_ns;
        release_until(&mut f, now, &senders, &mut out);
        let n = s.encode(s.k, &mut buf);
        let handled = f.handle(now, s.dir, node(s.dir), &buf[..n]);
        assert!(matches!(handled, Handled::Queued { .. }), "{:?} datagram {}: {handled:?}", s.dir, s.k);
        let sample = now as i128 - s.timestamp_ns(s.k) as i128;
        session_min[i] = session_min[i].min(sample);
        let old = (s.timestamp_ns(s.k) as i128 + session_min[i]).clamp(0, now as i128) as u64;
        out[i].worst_session_min_ns = out[i].worst_session_min_ns.max(old.abs_diff(s.sent_ns(s.k)));
        senders[i].advance();
    }
    release_until(&mut f, u64::MAX, &senders, &mut out);
    for dir in Direction::BOTH {
        let c = f.counts(dir);
        assert_eq!((c.implausible_timestamp, c.refused_source), (0, 0), "{dir:?}: {c:?}");
        assert_eq!(out[dir.index()].released, c.received, "{dir:?}: every datagram released");
    }
    out
}

/// Clock drift: two hosts whose clocks drift apart by +100 ppm (the master's runs fast) and
/// -100 ppm (the slave's runs slow) for a simulated hour, 500 Hz each way, latency 50..500 us:
/// the applied delay stays within 1 ms of T(t) at every datagram.
///
/// The bound: the mapping is off by the smallest latency in the window (50 us) plus, for the
/// slow clock, the drift over the window's age (at most 4 s * 100 ppm = 0.4 ms); a datagram
/// whose rule releases it on arrival (T below its latency) has `applied = latency <= 0.5 ms`.
#[test]
fn two_hosts_drifting_100_ppm_apart_for_an_hour_keep_the_applied_delay_within_1_ms() {
    let hour = 3600 * 1_000 * MS;
    let [m2s, s2m] = drift_run([100, -100], hour);
    for (name, r) in [("m2s +100 ppm", m2s), ("s2m -100 ppm", s2m)] {
        eprintln!(
            "{name}: {} released; worst |applied - T| {:.1} us, worst |t_send - sent| {:.1} us ({:.1} us after the first second; the session minimum: {:.1} ms)",
            r.released,
            r.worst_applied_ns as f64 / 1e3,
            r.worst_mapping_ns as f64 / 1e3,
            r.worst_mapping_settled_ns as f64 / 1e3,
            r.worst_session_min_ns as f64 / 1e6,
        );
        assert!(r.released >= 1_799_999, "{name}: {r:?}");
        assert!(r.worst_applied_ns < 1_000 * US, "{name}: {r:?}");
        assert!(r.worst_mapping_ns < 500 * US, "{name}: {r:?}");
    }
    // What the old mapping (the session's smallest sample) gave for the slow clock: 360 ms off
    // by the end of the hour (100 ppm of 3600 s).
    assert!(s2m.worst_session_min_ns > 350 * MS, "{s2m:?}");
}

/// On one host (no drift) the mapping is off by the smallest recent latency only.
#[test]
fn one_host_maps_send_times_to_the_latency_floor() {
    let [m2s, s2m] = drift_run([0, 0], 600 * 1_000 * MS);
    for (name, r) in [("m2s", m2s), ("s2m", s2m)] {
        eprintln!(
            "{name}, no drift: worst |t_send - sent| {:.1} us, after the first second {:.1} us, worst |applied - T| {:.1} us",
            r.worst_mapping_ns as f64 / 1e3,
            r.worst_mapping_settled_ns as f64 / 1e3,
            r.worst_applied_ns as f64 / 1e3
        );
        // The first datagrams are mapped by the smallest latency seen so far (at worst the
        // first one's, <= 500 us); from the second second on by the 50 us floor plus the gap to
        // the smallest of ~500 draws a second in 50..500 us (none below 60 us: chance e^-11).
        assert!(r.worst_mapping_ns <= 500 * US, "{name}: {r:?}");
        assert!(r.worst_mapping_settled_ns <= 60 * US, "{name}: {r:?}");
        assert!(r.worst_applied_ns <= 500 * US, "{name}: {r:?}");
    }
}

/// One run of 30 s of both directions under the paper's profiles with impairments (loss,
/// duplication, jitter), latency 50..500 us; `poison` adds arrivals. The releases, in order.
fn poison_run(imp: Impairments, poison: &[(u64, Direction, SocketAddr, Vec<u8>)]) -> (Vec<Release>, Forwarder) {
    let mut f = forwarder(impaired(DelayProfile::PAPER_MASTER, imp), impaired(DelayProfile::PAPER_SLAVE, imp));
    let mut senders = [DriftingSender::new(M2S, 0, 3_000 * MS, 0, 5), DriftingSender::new(S2M, 0, 70 * MS, MS, 6)];
    let mut genuine = Vec::new();
    let mut buf = [0u8; MAX_DATAGRAM];
    loop {
        let i = if senders[0].next_arrival_ns <= senders[1].next_arrival_ns { 0 } else { 1 };
        if senders[i].sent_ns(senders[i].k) >= 30_000 * MS {
            break;
        }
        let n = senders[i].encode(senders[i].k, &mut buf);
        genuine.push((senders[i].next_arrival_ns, senders[i].dir, node(senders[i].dir), buf[..n].to_vec()));
        senders[i].advance();
    }
    let mut all: Vec<(u64, Direction, SocketAddr, Vec<u8>)> =
        genuine.into_iter().chain(poison.iter().cloned()).collect();
    all.sort_by_key(|a| a.0);
    let mut out = Vec::new();
    for (at, dir, from, bytes) in &all {
        while let Some(t) = f.poll_timeout().filter(|t| t <= at) {
            while let Some(r) = f.poll_release(t) {
                f.on_sent(&r, t);
                out.push(r);
            }
        }
        f.handle(*at, *dir, *from, bytes);
    }
    while let Some(t) = f.poll_timeout() {
        while let Some(r) = f.poll_release(t) {
            f.on_sent(&r, t);
            out.push(r);
        }
    }
    (out, f)
}

/// Forged timestamps: a burst of poisoned timestamps with the live session id, from
/// the nodes' own addresses (spoofed: the proxy has no key), changes no genuine release. 1000
/// datagrams a direction over 10..12 s, huge (the 5.65 s of the measured attack, and far
/// beyond), zero and backwards (by more than 1 s); and 1000 more from a stranger's address. The
/// poisoned ones are forwarded, mapped at their arrival (implausible: the nodes judge them); the
/// stranger's are refused. The genuine datagrams' releases (instant, send time, order) are
/// identical to the run without them. (Without impairments: a forwarded datagram draws from the
/// impairment rule like any other, which would shift the genuine ones' draws.)
#[test]
fn a_burst_of_poisoned_timestamps_changes_no_release() {
    const POISON_SEQ: u64 = 1_000_000;
    let imp = Impairments::default();
    let (clean_run, clean_f) = poison_run(imp, &[]);
    let mut poison = Vec::new();
    for (dir, clock_offset) in [(M2S, 3_000 * MS), (S2M, 70 * MS)] {
        for i in 0..1000u64 {
            let at = 10_000 * MS + i * 2 * MS + 333 * US;
            let now_ts = at + clock_offset;
            let ts = match i % 6 {
                0 => now_ts + 5_650 * MS,
                1 => u64::MAX - i,
                2 => now_ts + 1_000_000 * 1_000 * MS,
                3 => 0,
                4 => now_ts - 1_500 * MS,
                _ => now_ts.saturating_sub(20_000 * MS),
            };
            poison.push((at, dir, node(dir), datagram(dir, 1, POISON_SEQ + i, ts)));
            poison.push((at + 1, dir, stranger(), datagram(dir, 1, POISON_SEQ + i, now_ts + 5_650 * MS)));
        }
    }
    let (poisoned_run, poisoned_f) = poison_run(imp, &poison);
    assert!(clean_run.len() > 29_000, "{} released", clean_run.len());
    let key = |r: &Release| (r.direction, r.seq, r.arrival_ns, r.t_send_ns, r.release_ns);
    let (poisoned, genuine): (Vec<&Release>, Vec<&Release>) = poisoned_run.iter().partition(|r| r.seq >= POISON_SEQ);
    assert_eq!(poisoned.len(), 2000, "the poisoned datagrams from the nodes' addresses are forwarded");
    assert!(poisoned.iter().all(|r| r.t_send_ns == r.arrival_ns), "mapped at arrival");
    assert_eq!(genuine.len(), clean_run.len());
    for (a, b) in clean_run.iter().zip(&genuine) {
        assert_eq!(key(a), key(b), "a genuine release changed");
    }
    for dir in Direction::BOTH {
        let (c, p) = (clean_f.counts(dir), poisoned_f.counts(dir));
        assert_eq!(p.implausible_timestamp, 1000, "{dir:?}: {p:?}");
        assert_eq!(p.mapped_on_arrival, c.mapped_on_arrival + 1000, "{dir:?}: {p:?}");
        assert_eq!(p.refused_source, 1000, "{dir:?}: {p:?}");
        assert_eq!(p.received, c.received + 2000, "{dir:?}");
    }
}

/// Forged datagrams with new session ids (from the node's address) neither poison the live
/// session's mapping nor throw its window away: without impairments (an admitted forgery draws
/// from the impairment rule like any datagram), the genuine releases are unchanged.
#[test]
fn forged_sessions_leave_the_live_sessions_releases_alone() {
    let (clean_run, _) = poison_run(Impairments::default(), &[]);
    let poison: Vec<_> = (0..500u64)
        .map(|i| (10_000 * MS + i * 4 * MS + 500 * US, M2S, node(M2S), datagram(M2S, 1000 + i, 0, u64::MAX / 2)))
        .collect();
    let (run, f) = poison_run(Impairments::default(), &poison);
    let genuine: Vec<_> = run.iter().filter(|r| r.seq != 0 || r.arrival_ns < 10_000 * MS).collect();
    assert_eq!(run.len(), clean_run.len() + 500, "the forged sessions are forwarded (the nodes judge them)");
    assert_eq!(genuine.len(), clean_run.len());
    for (a, b) in clean_run.iter().zip(genuine) {
        assert_eq!((a.direction, a.seq, a.t_send_ns, a.release_ns), (b.direction, b.seq, b.t_send_ns, b.release_ns));
    }
    assert_eq!(f.counts(M2S).implausible_timestamp, 0);
}

/// Strangers at the proxy: each direction takes datagrams only from its node. Anything
/// else is refused and counted, queues nothing, draws nothing and leaves the mapping alone.
#[test]
fn each_direction_takes_datagrams_only_from_its_node() {
    let loss = Impairments { burst_loss: 1, burst_start: 1, ..Default::default() };
    let mut f = forwarder(impaired(DelayProfile::Constant { delay_s: 0.1 }, loss), clean(DelayProfile::ZERO));
    let master: SocketAddr = node(M2S);
    let others: [SocketAddr; 5] = [
        stranger(),
        "127.0.0.2:47100".parse().expect("address"), // the master's port, another address
        node(S2M),                                   // the slave is not the master
        "[::1]:47100".parse().expect("address"),
        "10.77.0.1:47100".parse().expect("address"),
    ];
    assert!(matches!(f.handle(MS, M2S, master, &datagram(M2S, 1, 0, 0)), Handled::Queued { .. }));
    let first = f.poll_release(u64::MAX).expect("queued");
    assert_eq!(first.t_send_ns, MS);
    for (i, from) in others.iter().enumerate() {
        let at = (2 + i as u64) * MS;
        // A huge timestamp, which would set t_send to 0 for this session if it were heard.
        let h = f.handle(at, M2S, *from, &datagram(M2S, 1, 1 + i as u64, u64::MAX / 4));
        assert_eq!(h, Handled::Refused(Refusal::Source), "from {from}");
        assert_eq!(f.poll_timeout(), None, "nothing queued from {from}");
    }
    assert_eq!(f.counts(M2S).refused_source, 5);
    // The burst (datagram 1 of the direction) is still the next one from the master: refused
    // datagrams drew nothing. The session is in probation: mapped at arrival.
    assert_eq!(f.handle(20 * MS, M2S, master, &datagram(M2S, 1, 1, 2 * MS)), Handled::Dropped);
    // An IPv4-mapped IPv6 source is its IPv4 address (a dual-stack socket reports it so).
    let mapped: SocketAddr = "[::ffff:127.0.0.1]:47100".parse().expect("address");
    assert!(matches!(f.handle(21 * MS, M2S, mapped, &datagram(M2S, 1, 2, 4 * MS)), Handled::Queued { .. }));
    assert_eq!(f.poll_release(u64::MAX).map(|r| r.t_send_ns), Some(21 * MS));
    assert_eq!(f.counts(M2S).implausible_timestamp, 0, "the strangers' timestamps were never read");
    // The other direction only from the slave.
    assert_eq!(f.handle(30 * MS, S2M, master, &datagram(S2M, 1, 0, 0)), Handled::Refused(Refusal::Source));
    assert!(matches!(f.handle(30 * MS, S2M, node(S2M), &datagram(S2M, 1, 0, 0)), Handled::Queued { .. }));
    let (m, s) = (f.direction_summary(M2S), f.direction_summary(S2M));
    assert_eq!((m.received, m.refused_source, m.dropped_by_impairment), (8, 5, 1));
    assert_eq!((s.received, s.refused_source), (2, 1));
}

/// The keyed proxy: with a key the proxy forwards only what verifies under it, and what does not
/// is refused before anything reads it (it reaches neither the mapping nor the impairment
/// rule); without a key it forwards as before.
#[test]
fn with_a_key_only_what_verifies_is_forwarded() {
    let key = Key::new(std::array::from_fn(|i| i as u8));
    let other = Key::new([7; 32]);
    let tagged = |k: &Key, seq: u64, ts: u64| {
        let m = StateMessage::new(Kind::MasterState, 1, seq, ts, &[0.1, -0.5, 1.0], &[0.0, 2.0, -0.25]).expect("valid");
        let mut buf = [0u8; MAX_DATAGRAM];
        let n = encode_authenticated(&m, k, &mut buf).expect("fits");
        buf[..n].to_vec()
    };
    let c = DelayProfile::Constant { delay_s: 0.1 };
    let mut f = keyed(clean(c.clone()), clean(c.clone()), 1, Some(key.clone()));
    // Genuine: 50 us of latency, for 1.2 s (past the session's probation).
    const N: u64 = 600;
    for k in 0..N {
        let h = f.handle(k * 2 * MS + 50 * US, M2S, node(M2S), &tagged(&key, k, k * 2 * MS));
        assert!(matches!(h, Handled::Queued { .. }), "{h:?}");
    }
    let ts = N * 2 * MS;
    let mut altered = tagged(&key, N, ts);
    altered[40] ^= 1;
    let mut bad_tag = tagged(&key, N, ts);
    *bad_tag.last_mut().expect("a tag") ^= 0x80;
    let refused: [Vec<u8>; 6] = [
        datagram(M2S, 1, N, ts), // not authenticated
        tagged(&other, N, ts),   // another key
        // A plausible timestamp 1.5 ms ahead: without a key it would move the mapping (below).
        tagged(&other, N, ts + 1_500 * US),
        altered,
        bad_tag,
        b"hello".to_vec(), // not even a header: with a key, refused as bad_tag
    ];
    for (i, bytes) in refused.iter().enumerate() {
        let h = f.handle(ts + 50 * US, M2S, node(M2S), bytes);
        assert_eq!(h, Handled::Refused(Refusal::BadTag), "datagram {i}");
    }
    let h = f.handle(ts + 60 * US, M2S, node(M2S), &tagged(&key, N, ts));
    assert!(matches!(h, Handled::Queued { .. }), "{h:?}");
    let last = std::iter::from_fn(|| f.poll_release(u64::MAX)).last().expect("released");
    assert_eq!((last.seq, last.t_send_ns), (N, ts + 50 * US), "the mapping did not move");
    let counts = f.counts(M2S);
    assert_eq!((counts.received, counts.bad_tag, counts.unparsed), (N + 7, 6, 0));
    // The source is checked first: a stranger's datagram is refused as such, key or not.
    let h = f.handle(ts + MS, M2S, stranger(), &tagged(&key, N + 1, ts + MS));
    assert_eq!(h, Handled::Refused(Refusal::Source));

    // Without a key, the tagged datagrams are forwarded, the forged one too, and the one 1.5 ms
    // ahead moves the mapping by 1.5 ms: what a key prevents and the plausibility rules cannot.
    let mut f = forwarder(clean(c.clone()), clean(c));
    for k in 0..N {
        f.handle(k * 2 * MS + 50 * US, M2S, node(M2S), &tagged(&key, k, k * 2 * MS));
    }
    assert!(matches!(f.handle(ts + 50 * US, M2S, node(M2S), &refused[2]), Handled::Queued { .. }));
    f.handle(ts + 60 * US, M2S, node(M2S), &tagged(&key, N, ts));
    let last = std::iter::from_fn(|| f.poll_release(u64::MAX)).find(|r| r.arrival_ns == ts + 60 * US);
    assert_eq!(last.map(|r| r.t_send_ns), Some(ts + 50 * US - 1_500 * US));
}
