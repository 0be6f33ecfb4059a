//! The send-time map on a fake clock: exact mappings of a clean session, and the attacks on a
//! keyless proxy (a master restart with a forger, decoy sessions, a forged start, a patient
//! forger, every strategy of a space of forgers) against the bound of the module documentation.

use super::*;

const US: u64 = 1_000;
const MS: u64 = 1_000_000;
const S: u64 = 1_000_000_000;
/// The tick period of the senders, 2 ms.
const TICK: u64 = 2 * MS;

/// A genuine sender: session `id`, its clock `offset` ns behind the proxy's (its timestamp 0 is
/// the proxy's `offset`), `latency` ns from sender to proxy.
#[derive(Debug, Clone, Copy)]
struct Sender {
    id: u64,
    offset: u64,
    latency: u64,
}

impl Sender {
    /// Its datagram stamped `ts`: (timestamp, arrival).
    fn at(&self, ts: u64) -> (u64, u64) {
        (ts, ts + self.offset + self.latency)
    }

    /// The ideal mapping of a datagram stamped `ts`: the send instant on the proxy's clock plus
    /// the latency floor (what the estimate converges to).
    fn ideal(&self, ts: u64) -> u64 {
        ts + self.offset + self.latency
    }
}

/// The bound of the module documentation for a datagram of `g` stamped `ts` arriving at
/// `arrival`, its estimate anchored no earlier than `start` (proxy time): mapped no earlier than
/// the ideal less 20 ms and 1 ms per second since `start`, and no later than the arrival.
#[track_caller]
fn within_bound(m: Mapped, g: &Sender, ts: u64, arrival: u64, start: u64) {
    let allowed = 20 * MS + arrival.saturating_sub(start) / 1000;
    assert!(m.t_send_ns <= arrival, "{m:?} after the arrival {arrival}");
    assert!(
        m.t_send_ns + allowed >= g.ideal(ts),
        "{m:?}: {} ns early, more than the {allowed} ns allowed",
        g.ideal(ts) - m.t_send_ns
    );
}

#[test]
fn probation_maps_at_arrival_then_the_window_minimum() {
    let mut m = SendTimeMap::default();
    // Sender clock 1 s behind the proxy, latencies 50, 30, 80 us, then 50 us.
    let lat = |k: u64| match k {
        1 => 30_000,
        2 => 80_000,
        _ => 50_000,
    };
    for k in 0..2500u64 {
        let ts = k * TICK;
        let arrival = ts + S + lat(k);
        let got = m.map(1, ts, arrival);
        if arrival <= 2 * S + 50_000 {
            // Probation (the proxy's [1 s, 2 s + 50 us], to the first datagram a second after
            // the first): at arrival.
            assert_eq!(got, Mapped { t_send_ns: arrival, by: MappedBy::Probation }, "at {arrival}");
        } else {
            // Established: the smallest sample of the window, 30 us (second 1) while second 1
            // is in the window (seconds 1..=4), then 50 us.
            let want = if arrival < 5 * S { ts + S + 30_000 } else { arrival };
            assert_eq!(got, Mapped { t_send_ns: want, by: MappedBy::Estimate }, "at {arrival}");
        }
    }
    assert!(m.established(1));
}

#[test]
fn a_contested_probation_starts_again_and_maps_at_arrival_meanwhile() {
    let mut m = SendTimeMap::default();
    let g = Sender { id: 7, offset: 3 * S, latency: 50_000 };
    let mut first_estimate = None;
    for k in 0..3000u64 {
        let (ts, arrival) = g.at(k * TICK);
        let got = m.map(g.id, ts, arrival);
        within_bound(got, &g, ts, arrival, 0);
        if got.by == MappedBy::Estimate && first_estimate.is_none() {
            first_estimate = Some(arrival);
        }
        // One datagram 15 ms ahead in the session's first and second probation seconds: more
        // than the 10 ms spread, so each probation starts again.
        if k == 100 || k == 700 {
            let forged = m.map(g.id, ts + 15 * MS, arrival + 1000);
            assert_eq!(forged, Mapped { t_send_ns: arrival + 1000, by: MappedBy::Probation });
        }
    }
    // Probation from 3 s; contested at 4 s (restarted), at 5 s (restarted: the forgery at 4.4 s),
    // established at the end of the clean second from 5 s.
    let at = first_estimate.expect("established at last");
    assert!((6 * S..6 * S + 3 * TICK).contains(&at), "established at {at}");
}

#[test]
fn two_sessions_keep_their_own_estimates_and_a_live_one_is_never_evicted() {
    let mut m = SendTimeMap::default();
    // Session 1 with offset 100 ms; session 2 (a restarted sender, say) 50 s ahead, arriving
    // 1 ms after: interleaved for 3 s, each mapped by its own estimate once established.
    let a = Sender { id: 1, offset: 100 * MS, latency: 0 };
    for k in 0..1500u64 {
        let ts = k * TICK;
        let (ta, aa) = a.at(ts);
        let (tb, ab) = (ts + 50 * S, ts + 101 * MS);
        let (ma, mb) = (m.map(a.id, ta, aa), m.map(2, tb, ab));
        if aa >= 1_100 * MS + TICK {
            assert_eq!(ma, Mapped { t_send_ns: aa, by: MappedBy::Estimate });
            assert_eq!(mb, Mapped { t_send_ns: ab, by: MappedBy::Estimate });
        }
    }
    // A third session finds both slots live: untracked, mapped at arrival; sessions 1 and 2
    // keep their estimates.
    let t = 3 * S + 100 * MS;
    assert_eq!(m.map(3, 0, t), Mapped { t_send_ns: t, by: MappedBy::Untracked });
    assert_eq!(m.map(1, 3 * S, t + 70_000), Mapped { t_send_ns: t, by: MappedBy::Estimate });
    // Session 2 falls silent (session 1 goes on): 1 s later its slot is free, and session 3
    // takes it (probation).
    for k in 1..=501u64 {
        let ts = 3 * S + k * TICK;
        assert_eq!(m.map(1, ts, ts + 100 * MS), Mapped { t_send_ns: ts + 100 * MS, by: MappedBy::Estimate });
    }
    let later = 3 * S + 502 * TICK + 100 * MS;
    assert_eq!(m.map(3, 10, later), Mapped { t_send_ns: later, by: MappedBy::Probation });
    assert!(m.established(1) && !m.established(2) && !m.established(3));
}

/// The attack of a master restart with a forger: the master's first session `m1` is live
/// (established); it stops and a new session `m2` starts. From m2's fourth datagram on, after
/// each genuine datagram the forger sends one datagram of a brand-new session and one of m2
/// with a timestamp `lead` ahead. Returns how m2's genuine datagrams were mapped.
fn restart_with_forger(lead: u64) -> Vec<(Mapped, u64)> {
    let mut m = SendTimeMap::default();
    let m1 = Sender { id: 0x1111, offset: 5 * S, latency: 60_000 };
    for k in 0..2500u64 {
        let (ts, arrival) = m1.at(k * TICK);
        within_bound(m.map(m1.id, ts, arrival), &m1, ts, arrival, 0);
    }
    // m2 starts 100 ms after m1's last datagram, its clock at 0 then.
    let restart = m1.at(2499 * TICK).1 + 100 * MS;
    let m2 = Sender { id: 0x2222, offset: restart, latency: 60_000 };
    let mut rng = 0x9e37_79b9_7f4a_7c15u64;
    let mut genuine = Vec::new();
    for k in 0..3000u64 {
        let (ts, arrival) = m2.at(k * TICK);
        let got = m.map(m2.id, ts, arrival);
        within_bound(got, &m2, ts, arrival, restart);
        genuine.push((got, arrival));
        if k >= 3 {
            rng ^= rng << 13;
            rng ^= rng >> 7;
            rng ^= rng << 17;
            let _ = m.map(rng | 1, ts, arrival + 1_000);
            let _ = m.map(m2.id, ts + lead, arrival + 2_000);
        }
    }
    genuine
}

/// The restart attack with a 0.5 s and a 3 s lead: no genuine datagram of the new session is
/// mapped by a forged anchor. Every forged datagram contradicts the genuine ones, so the new
/// session stays in probation: its datagrams are all mapped at their arrival (the delay lengthened
/// by their own 60 us of latency, never shortened).
#[test]
fn a_restart_with_a_forger_leaves_the_new_session_mapped_at_arrival() {
    for lead in [500 * MS, 3 * S] {
        let genuine = restart_with_forger(lead);
        for (i, (got, arrival)) in genuine.iter().enumerate() {
            assert_eq!(*got, Mapped { t_send_ns: *arrival, by: MappedBy::Probation }, "lead {lead}: datagram {i}");
        }
    }
}

/// The decoy variant: the forger keeps two sessions of its own alive from before the master
/// starts (one datagram each every 100 ms, plausible), so every genuine session is untracked:
/// mapped at its arrival, never refused; with one decoy the first master session is tracked and
/// established, and its restart is untracked until the first session's slot goes stale.
#[test]
fn decoy_sessions_kept_alive_from_before_the_start_leave_genuine_ones_mapped_at_arrival() {
    for decoys in [1u64, 2] {
        let mut m = SendTimeMap::default();
        let g1 = Sender { id: 0xaaaa, offset: 2 * S, latency: 40_000 };
        let g2 = Sender { id: 0xbbbb, offset: 9 * S, latency: 40_000 };
        let mut by = std::collections::HashMap::<(u64, MappedBy), u64>::new();
        for k in 0..8000u64 {
            let t = k * TICK;
            if k % 50 == 0 {
                for d in 0..decoys {
                    let _ = m.map(0xdec0 + d, t, t + 10);
                }
            }
            for (g, from, to) in [(g1, 2 * S, 5 * S), (g2, 9 * S, 16 * S)] {
                if (from..to).contains(&t) {
                    let (ts, arrival) = g.at(t - from);
                    let got = m.map(g.id, ts, arrival);
                    within_bound(got, &g, ts, arrival, from);
                    *by.entry((g.id, got.by)).or_default() += 1;
                }
            }
        }
        eprintln!("{decoys} decoys: {by:?}");
        if decoys == 2 {
            assert_eq!(by.get(&(g1.id, MappedBy::Untracked)), Some(&1500));
            assert_eq!(by.get(&(g2.id, MappedBy::Untracked)), Some(&3500));
        } else {
            assert!(by.get(&(g1.id, MappedBy::Estimate)).is_some_and(|&n| n > 900), "{by:?}");
            assert!(by.get(&(g2.id, MappedBy::Estimate)).is_some_and(|&n| n > 2500), "{by:?}");
        }
    }
}

#[test]
fn implausible_timestamps_are_mapped_at_arrival_and_change_nothing() {
    let mut m = SendTimeMap::default();
    let g = Sender { id: 9, offset: 7 * S, latency: 40_000 };
    let mut ts = 3 * S;
    for _ in 0..2000 {
        let (t, arrival) = g.at(ts);
        let _ = m.map(g.id, t, arrival);
        ts += TICK;
    }
    assert!(m.established(g.id));
    let before = m;
    let arrival = g.at(ts).1;
    for bad in [
        u64::MAX,
        ts + 5_650 * MS, // the forged lead of the first attack measured on this proxy, 5.65 s
        ts + 30 * MS,    // past the anchor's slack (10 ms + 1000 ppm of 4 s) and the jump bound
        ts + 4 * MS,     // past the jump bound: 2 ms + 1000 ppm of the 1 s since a completed second
        0,               // before the session's first (3 s)
        ts - 1_100 * MS, // older than a network holds
    ] {
        assert_eq!(m.map(g.id, bad, arrival), Mapped { t_send_ns: arrival, by: MappedBy::Implausible }, "{bad}");
        assert_eq!(m, before, "timestamp {bad} changed the map");
    }
    // A little in the past is plausible (a late datagram): mapped, and the minimum kept.
    let late = m.map(g.id, ts - 300 * MS, arrival);
    assert_eq!(late, Mapped { t_send_ns: g.ideal(ts - 300 * MS), by: MappedBy::Estimate });
    // A little in the future within the bounds too (what a key is for): 1 ms later at most.
    assert_eq!(m.map(g.id, ts + MS, arrival), Mapped { t_send_ns: arrival, by: MappedBy::Estimate });
}

#[test]
fn a_sender_clock_faster_than_1000_ppm_ends_mapped_at_arrival() {
    // 1500 ppm fast: rule 2 holds it once its gain on the anchor passes 10 ms + 1000 ppm, 20 s
    // after the anchor (the end of probation, 1 s). From then on at arrival, never refused.
    let mut m = SendTimeMap::default();
    let mut first_implausible = None;
    for k in 0..30_000u64 {
        let t = k * TICK;
        let ts = t + t * 1500 / 1_000_000;
        let got = m.map(1, ts, t + 50_000);
        if got.by == MappedBy::Implausible && first_implausible.is_none() {
            first_implausible = Some(t);
        }
        if first_implausible.is_some() {
            assert_eq!(got, Mapped { t_send_ns: t + 50_000, by: MappedBy::Implausible }, "at {t}");
        }
    }
    let at = first_implausible.expect("implausible at some point");
    assert!((20 * S..=22 * S).contains(&at), "first implausible at {at} ns");
    // 900 ppm fast for 60 s: always plausible, by its estimate after probation.
    let mut m = SendTimeMap::default();
    for k in 0..30_000u64 {
        let t = k * TICK;
        let got = m.map(1, t + t * 900 / 1_000_000, t + 50_000);
        assert_ne!(got.by, MappedBy::Implausible, "at {t}");
    }
}

#[test]
fn a_forged_start_does_not_anchor_the_session() {
    let mut m = SendTimeMap::default();
    // A forger is first with the live session id and a timestamp 10 s ahead, and again a
    // second later; the real sender's datagrams contradict it, so the session stays in
    // probation until a second without forgeries, then is anchored by the genuine ones.
    let g = Sender { id: 4, offset: 0, latency: 50_000 };
    assert_eq!(m.map(g.id, 10 * S, 0).by, MappedBy::Probation);
    let mut estimate_from = None;
    for k in 0..2000u64 {
        let (ts, arrival) = g.at(1 + k * TICK);
        if k == 600 {
            let _ = m.map(g.id, ts + 10 * S, arrival);
        }
        let got = m.map(g.id, ts, arrival);
        within_bound(got, &g, ts, arrival, 0);
        if got.by == MappedBy::Estimate {
            estimate_from.get_or_insert(arrival);
            assert_eq!(got.t_send_ns, arrival, "mapped by the genuine samples alone");
        }
    }
    let at = estimate_from.expect("established");
    assert!((3 * S..3 * S + 2 * TICK).contains(&at), "established at {at}");
}

/// A forger who knows the live session id and sends, between every two genuine datagrams from
/// `start_s` on, the timestamp furthest ahead that its estimate will admit: in probation, just
/// inside the spread (9.9 ms ahead, so that probation still establishes it); once established,
/// the furthest admitted (found by trying). 60 s of a session. How early the genuine datagrams
/// are mapped then (ns), every second; every one is checked against the bound.
fn patient_forger(start_s: u64) -> Vec<u64> {
    let mut m = SendTimeMap::default();
    let g = Sender { id: 1, offset: 5 * S, latency: 50_000 };
    let mut shifts = Vec::new();
    for k in 0..30_000u64 {
        let t = k * TICK;
        let (ts, arrival) = g.at(t);
        let got = m.map(g.id, ts, arrival);
        within_bound(got, &g, ts, arrival, g.offset);
        if k % 500 == 0 {
            shifts.push(g.ideal(ts).saturating_sub(got.t_send_ns));
        }
        if t < start_s * S {
            continue;
        }
        let at = arrival + 10_000;
        if !m.established(g.id) {
            let _ = m.map(g.id, ts + 9_900 * US, at);
            continue;
        }
        let admitted = |m: &SendTimeMap, x: u64| m.clone().map(g.id, x, at).by != MappedBy::Implausible;
        let (mut lo, mut hi) = (t, t + 10 * S);
        while hi - lo > 1 {
            let mid = lo + (hi - lo) / 2;
            if admitted(&m, mid) {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        let _ = m.map(g.id, lo, at);
    }
    shifts
}

/// Without a key, a patient forger moves the mapping by no more than the bound: 20 ms and 1 ms
/// a second since the anchor. From the session's start it gets the 10 ms of the probation's
/// spread into the anchor, then rule 2's 10 ms of slack and its drift; one that starts
/// mid-session is held by rule 3 to a few ms a second, up to the same ceiling.
#[test]
fn a_patient_forger_moves_the_mapping_no_faster_than_the_drift_bound() {
    let ms = |v: &[u64]| v.iter().map(|x| format!("{:.1}", *x as f64 / 1e6)).collect::<Vec<_>>().join(" ");
    let from_start = patient_forger(0);
    let mid_session = patient_forger(10);
    eprintln!("a patient forger from t = 0, mapping early by (ms, each second): {}", ms(&from_start));
    eprintln!("a patient forger from t = 10 s: {}", ms(&mid_session));
    // It gets close to the bound: more than 20 ms and 0.9 ms a second by the end.
    let last = *from_start.last().expect("60 s");
    assert!(last > 20 * MS + 59 * 900 * US, "{}", ms(&from_start));
    assert!(mid_session[..10].iter().all(|&s| s < 100 * US), "{}", ms(&mid_session));
    assert!(mid_session[12] < 12 * MS, "{}", ms(&mid_session));
}

#[test]
fn a_silent_sender_starts_probation_again() {
    let mut m = SendTimeMap::default();
    let g = Sender { id: 1, offset: 0, latency: 50_000 };
    for k in 0..1000u64 {
        let (ts, arrival) = g.at(k * TICK);
        let _ = m.map(g.id, ts, arrival);
    }
    assert!(m.established(g.id));
    // Silent for 2 s, then on with the same clock: probation again (at arrival), then its
    // estimate again.
    for k in 2000..3000u64 {
        let (ts, arrival) = g.at(k * TICK);
        let got = m.map(g.id, ts, arrival);
        let by = if k <= 2500 { MappedBy::Probation } else { MappedBy::Estimate };
        assert_eq!(got, Mapped { t_send_ns: arrival, by }, "datagram {k}");
    }
    // Silent again, its clock then 2.5 s behind where it was (a host suspended: its monotonic
    // clock stood still): probation at a higher offset, which the anchor allows.
    for k in 4000..5000u64 {
        let ts = k * TICK - 2_500 * MS;
        assert_ne!(m.map(g.id, ts, k * TICK).by, MappedBy::Implausible, "datagram {k}");
    }
    assert!(m.established(g.id));
    // And 2.5 s ahead after a silence: no real clock gains that, mapped at arrival, never
    // refused (rule 2 keeps the anchor through the silences).
    let got = m.map(g.id, 14 * S, 12 * S);
    assert_eq!(got, Mapped { t_send_ns: 12 * S, by: MappedBy::Implausible });
}

/// What a forger may do after each genuine datagram, in the space the property test draws from.
#[derive(Debug, Clone, Copy)]
enum Move {
    Nothing,
    /// A datagram of the genuine session with its timestamp moved by this many us (either way).
    Shift(i64),
    /// A datagram of a session of its own (one of a few ids: decoys it keeps alive).
    Decoy(u8, i64),
    /// A datagram of a brand-new session.
    Fresh(i64),
}

fn a_move() -> impl proptest::strategy::Strategy<Value = Move> {
    use proptest::prelude::*;
    prop_oneof![
        Just(Move::Nothing),
        (-3_000_000i64..6_000_000).prop_map(Move::Shift),
        (-40_000i64..40_000).prop_map(Move::Shift),
        (0u8..3, -3_000_000i64..3_000_000).prop_map(|(d, x)| Move::Decoy(d, x)),
        (-3_000_000i64..3_000_000).prop_map(Move::Fresh),
    ]
}

proptest::proptest! {
    #![proptest_config(proptest::prelude::ProptestConfig::with_cases(64))]

    /// Every forger of the space (a schedule of moves repeated over 6 s, starting at a random
    /// tick, against a genuine session that starts at a random instant, with a live earlier
    /// session beside it for the first 2 s): every genuine datagram is mapped within the bound,
    /// and none later than its arrival.
    #[test]
    fn forgeries_move_the_mapping_at_most_by_the_bound(
        schedule in proptest::collection::vec(a_move(), 1..40),
        forger_from in 0u64..1500,
        start in 0u64..3 * S,
        latency in 20_000u64..2_000_000,
    ) {
        let mut m = SendTimeMap::default();
        let old = Sender { id: 0x01d, offset: start, latency };
        let g = Sender { id: 0x9e9, offset: start + 2 * S, latency };
        let mut fresh = 0xf000u64;
        for k in 0..3000u64 {
            let t = k * TICK;
            let (ots, oarr) = old.at(t);
            if t < 2 * S {
                let _ = m.map(old.id, ots, oarr);
            }
            let (ts, arrival) = g.at(t);
            let got = m.map(g.id, ts, arrival);
            within_bound(got, &g, ts, arrival, start + 2 * S);
            if k < forger_from {
                continue;
            }
            let at = arrival + 5_000;
            let moved = |x: i64| (ts as i64 + x * 1000).max(0) as u64;
            match schedule[k as usize % schedule.len()] {
                Move::Nothing => {}
                Move::Shift(x) => { let _ = m.map(g.id, moved(x), at); }
                Move::Decoy(d, x) => { let _ = m.map(0xdec0 + u64::from(d), moved(x), at); }
                Move::Fresh(x) => { fresh += 1; let _ = m.map(fresh, moved(x), at); }
            }
        }
    }
}

/// A datagram held up on its way at the end of a probation (8 ms late), mapped at its arrival,
/// is not overtaken by the next one, the first mapped by the estimate: send times follow the
/// sender's order, each no later than its arrival.
#[test]
fn a_late_datagram_at_the_end_of_probation_is_not_overtaken() {
    let mut m = SendTimeMap::default();
    let g = Sender { id: 7, offset: S, latency: 50 * US };
    let mut last = 0;
    for k in 0..1000u64 {
        let ts = k * TICK;
        let (_, mut arrival) = g.at(ts);
        // The last datagram of the first second arrives 8 ms late, with the three after it.
        if (499..=502).contains(&k) {
            arrival = arrival.max(g.at(502 * TICK).1 + 10 * US);
        }
        let mapped = m.map(g.id, ts, arrival);
        assert!(mapped.t_send_ns >= last, "k {k}: {mapped:?} before the previous {last}");
        assert!(mapped.t_send_ns <= arrival, "k {k}: {mapped:?} after its arrival {arrival}");
        last = mapped.t_send_ns;
    }
    assert!(m.established(g.id));
}
