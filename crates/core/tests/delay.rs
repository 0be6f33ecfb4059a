//! Delays (MODEL.md section 6): the paper's profiles and their bounds, traces, the receiver's
//! lookup rule (slice and ring buffer, against a brute-force scan), and the proxy's release rule
//! (validity and minimality, including the non-monotone branch where packets may overtake).

use proptest::prelude::*;
use teleop_core::delay::{
    cutoff_ns, delay_ns, lookup_index, parse_trace, release_time, release_time_ns, DelayError, DelayParam, Trace,
    RELEASE_RESOLUTION_S,
};
use teleop_core::{DelayLine, DelayProfile};

// ---------------------------------------------------------------------------------------------
// Profiles
// ---------------------------------------------------------------------------------------------

#[test]
fn paper_profiles_values_and_bounds() {
    let m = DelayProfile::PAPER_MASTER;
    let s = DelayProfile::PAPER_SLAVE;
    for i in 0..=2000 {
        let t = i as f64 * 0.01 - 3.0;
        let tm = 0.6 * t.sin().powi(2);
        let ts = 0.4 * (2.0 * t).cos().powi(2);
        assert!((m.delay_at(t) - tm).abs() < 1e-15, "T_m({t}) = {} vs {tm}", m.delay_at(t));
        assert!((s.delay_at(t) - ts).abs() < 1e-15, "T_s({t}) = {} vs {ts}", s.delay_at(t));
    }
    assert_eq!(m.delay_at(0.0), 0.0);
    assert!((m.delay_at(std::f64::consts::FRAC_PI_2) - 0.6).abs() < 1e-15);
    assert!((s.delay_at(0.0) - 0.4).abs() < 1e-15);
    assert!(s.delay_at(std::f64::consts::FRAC_PI_4).abs() < 1e-15);
    assert_eq!((m.max_delay(), m.max_rate()), (0.6, 0.6));
    assert_eq!((s.max_delay(), s.max_rate()), (0.4, 0.8));
    let c = DelayProfile::Constant { delay_s: 0.25 };
    assert_eq!((c.delay_at(-5.0), c.delay_at(123.0), c.max_delay(), c.max_rate()), (0.25, 0.25, 0.25, 0.0));
    assert_eq!(DelayProfile::ZERO.delay_at(3.0), 0.0);
}

/// `max_delay` bounds `T` and `max_rate` bounds a finite-difference derivative, both tightly.
fn check_bounds(p: &DelayProfile, t0: f64, t1: f64) {
    let n = 200_000;
    let h = (t1 - t0) / n as f64;
    let (mut tmax, mut rmax) = (0.0f64, 0.0f64);
    for i in 0..n {
        let t = t0 + i as f64 * h;
        let d = p.delay_at(t);
        assert!(
            d >= 0.0 && d <= p.max_delay() + 1e-15,
            "{}: T({t}) = {d} outside [0, {}]",
            p.describe(),
            p.max_delay()
        );
        tmax = tmax.max(d);
        let rate = (p.delay_at(t + h) - d) / h;
        assert!(
            rate.abs() <= p.max_rate() * (1.0 + 1e-6) + 1e-9,
            "{}: |dT/dt| ~ {} at t = {t} exceeds max_rate {}",
            p.describe(),
            rate.abs(),
            p.max_rate()
        );
        rmax = rmax.max(rate.abs());
    }
    assert!(tmax >= 0.999 * p.max_delay(), "{}: max_delay {} not approached ({tmax})", p.describe(), p.max_delay());
    assert!(rmax >= 0.999 * p.max_rate(), "{}: max_rate {} not approached ({rmax})", p.describe(), p.max_rate());
}

fn overtaking_trace() -> Trace {
    // Segments with slopes 0, 2 (> 1: packets sent later can arrive earlier), -0.5, 0.2, -3, 0.
    Trace::new(vec![(0.0, 0.1), (1.0, 0.1), (1.2, 0.5), (2.0, 0.1), (3.0, 0.3), (3.1, 0.0), (4.0, 0.0)]).unwrap()
}

#[test]
fn profile_bounds_hold() {
    check_bounds(&DelayProfile::PAPER_MASTER, 0.0, 7.0);
    check_bounds(&DelayProfile::PAPER_SLAVE, 0.0, 7.0);
    check_bounds(&DelayProfile::Trace(overtaking_trace()), -1.0, 5.0);
}

#[test]
fn trace_interpolates_and_holds() {
    let tr = overtaking_trace();
    let p = DelayProfile::Trace(tr.clone());
    assert_eq!(p.max_delay(), 0.5);
    assert!((p.max_rate() - 3.0).abs() < 1e-12, "max_rate {}", p.max_rate());
    // Held outside the trace.
    assert_eq!(p.delay_at(-10.0), 0.1);
    assert_eq!(p.delay_at(100.0), 0.0);
    // At the knots and between them.
    for &(t, d) in tr.points() {
        assert!((p.delay_at(t) - d).abs() < 1e-15, "T({t}) = {} vs {d}", p.delay_at(t));
    }
    let cases = [(0.5, 0.1), (1.1, 0.3), (1.6, 0.3), (2.5, 0.2), (3.05, 0.15), (3.5, 0.0)];
    for (t, want) in cases {
        assert!((p.delay_at(t) - want).abs() < 1e-12, "T({t}) = {} vs {want}", p.delay_at(t));
    }
    let single = DelayProfile::Trace(Trace::new(vec![(2.0, 0.3)]).unwrap());
    assert_eq!(
        (single.delay_at(0.0), single.delay_at(5.0), single.max_delay(), single.max_rate()),
        (0.3, 0.3, 0.3, 0.0)
    );
}

#[test]
fn trace_rejects_bad_input() {
    assert_eq!(Trace::new(vec![]), Err(DelayError::EmptyTrace));
    assert!(matches!(Trace::new(vec![(0.0, 0.1), (f64::NAN, 0.1)]), Err(DelayError::BadPoint { index: 1, .. })));
    assert!(matches!(Trace::new(vec![(0.0, f64::NAN)]), Err(DelayError::BadPoint { index: 0, .. })));
    assert!(matches!(Trace::new(vec![(0.0, 0.1), (1.0, -0.01)]), Err(DelayError::BadPoint { index: 1, .. })));
    assert!(matches!(Trace::new(vec![(f64::INFINITY, 0.1)]), Err(DelayError::BadPoint { index: 0, .. })));
    assert!(matches!(Trace::new(vec![(0.0, f64::INFINITY)]), Err(DelayError::BadPoint { index: 0, .. })));
    assert_eq!(Trace::new(vec![(0.0, 0.1), (1.0, 0.2), (1.0, 0.3)]), Err(DelayError::NotIncreasing { index: 2 }));
    assert_eq!(Trace::new(vec![(0.0, 0.1), (-1.0, 0.2)]), Err(DelayError::NotIncreasing { index: 1 }));
    // Zero delay and a single point are fine.
    assert!(Trace::new(vec![(0.0, 0.0)]).is_ok());
    assert!(Trace::new(vec![(-1.0, 0.0), (0.0, 0.0)]).is_ok());
}

#[test]
fn checked_accepts_finite_non_negative_parameters() {
    for p in [
        DelayProfile::PAPER_MASTER,
        DelayProfile::PAPER_SLAVE,
        DelayProfile::ZERO,
        DelayProfile::Constant { delay_s: 0.25 },
        // omega = 0 is a constant (0 for sin^2, the amplitude for cos^2), but a well-defined one.
        DelayProfile::SinSquared { amplitude_s: 0.1, omega_rad_s: 0.0 },
        DelayProfile::CosSquared { amplitude_s: 0.0, omega_rad_s: 3.0 },
        DelayProfile::Trace(overtaking_trace()),
    ] {
        assert_eq!(p.clone().checked(), Ok(p));
    }
}

#[test]
fn checked_names_the_bad_parameter() {
    let bad = |p: DelayProfile| p.checked().expect_err("must be refused");
    use DelayParam::*;
    for x in [-1.0, -1e-300, f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
        let is = |e: DelayError, param: DelayParam| match e {
            DelayError::Parameter { param: p, value } => p == param && (value.to_bits() == x.to_bits()),
            _ => false,
        };
        assert!(is(bad(DelayProfile::Constant { delay_s: x }), DelayS), "{x}");
        assert!(is(bad(DelayProfile::SinSquared { amplitude_s: x, omega_rad_s: 1.0 }), AmplitudeS), "{x}");
        assert!(is(bad(DelayProfile::CosSquared { amplitude_s: x, omega_rad_s: 1.0 }), AmplitudeS), "{x}");
        assert!(is(bad(DelayProfile::SinSquared { amplitude_s: 0.6, omega_rad_s: x }), OmegaRadS), "{x}");
        assert!(is(bad(DelayProfile::CosSquared { amplitude_s: 0.4, omega_rad_s: x }), OmegaRadS), "{x}");
    }
    let e = bad(DelayProfile::SinSquared { amplitude_s: 0.6, omega_rad_s: -1.0 });
    assert_eq!(e.to_string(), "omega_rad_s must be a finite number >= 0 (got -1)");
}

/// Why a negative omega is refused rather than accepted: it is the same profile as `|omega|`
/// (sin^2 and cos^2 are even), bit for bit, so it could only be a second spelling or a typo.
#[test]
fn negative_omega_would_only_respell_the_profile() {
    for (a, w) in [(0.6, 1.0), (0.4, 2.0), (0.3, 7.5)] {
        let pos = [
            DelayProfile::SinSquared { amplitude_s: a, omega_rad_s: w },
            DelayProfile::CosSquared { amplitude_s: a, omega_rad_s: w },
        ];
        let neg = [
            DelayProfile::SinSquared { amplitude_s: a, omega_rad_s: -w },
            DelayProfile::CosSquared { amplitude_s: a, omega_rad_s: -w },
        ];
        for (p, n) in pos.iter().zip(&neg) {
            for i in 0..1000 {
                let t = i as f64 * 0.0137 - 2.0;
                assert_eq!(p.delay_at(t).to_bits(), n.delay_at(t).to_bits());
            }
            assert!(n.clone().checked().is_err());
        }
    }
}

#[test]
fn trace_text_parses_with_header_comments_and_blank_lines() {
    let text = "t_s,delay_s\n0.0,0.1\n1.0, 0.3 # comment\n\n# whole-line comment\n2.0,0.2\n";
    assert_eq!(parse_trace(text), Ok(vec![(0.0, 0.1), (1.0, 0.3), (2.0, 0.2)]));
    assert_eq!(Trace::parse(text).map(|t| t.points().to_vec()), Ok(vec![(0.0, 0.1), (1.0, 0.3), (2.0, 0.2)]));
    // No header is fine too.
    assert_eq!(parse_trace("0,0\n1,0.5"), Ok(vec![(0.0, 0.0), (1.0, 0.5)]));
}

#[test]
fn trace_text_errors_are_typed() {
    assert_eq!(
        parse_trace("t_s,delay_s\n0.0,0.1\n1.0,abc\n"),
        Err(DelayError::TraceLine { line: 3, text: "1.0,abc".into() })
    );
    assert_eq!(parse_trace("0.0,0.1,7\n"), Err(DelayError::TraceLine { line: 1, text: "0.0,0.1,7".into() }));
    // A header after the first point is an error, not a header.
    assert!(matches!(parse_trace("0.0,0.1\nt_s,delay_s\n"), Err(DelayError::TraceLine { line: 2, .. })));
    assert_eq!(Trace::parse("t_s,delay_s\n"), Err(DelayError::EmptyTrace));
    assert_eq!(Trace::parse("0,0.1\n0,0.2\n"), Err(DelayError::NotIncreasing { index: 1 }));
    assert!(matches!(Trace::parse("0,-0.1\n"), Err(DelayError::BadPoint { index: 0, .. })));
}

// ---------------------------------------------------------------------------------------------
// Receiver lookup
// ---------------------------------------------------------------------------------------------

/// The rule of MODEL.md section 6.2 by a linear scan: a sample qualifies when the integer gap
/// `ns(t) - ns(t_send)` is at least the delay in nanoseconds, a real number (snapped to a whole
/// nanosecond within 4 ulp, the floating-point spelling of a whole number).
fn brute_force(times: &[f64], t: f64, p: &DelayProfile) -> Option<usize> {
    let ns = |x: f64| (x * 1e9).round() as i64;
    let d = p.delay_at(t) * 1e9;
    let d = if (d - d.round()).abs() <= 4.0 * f64::EPSILON * d.abs().max(1.0) { d.round() } else { d };
    let mut best = None;
    for (i, &ts) in times.iter().enumerate() {
        if ((ns(t) - ns(ts)) as f64) >= d {
            best = Some(i); // ascending: the last qualifying one is the newest
        }
    }
    best
}

fn profiles() -> Vec<DelayProfile> {
    vec![
        DelayProfile::PAPER_MASTER,
        DelayProfile::PAPER_SLAVE,
        DelayProfile::Constant { delay_s: 0.13 },
        DelayProfile::ZERO,
        DelayProfile::Trace(overtaking_trace()),
    ]
}

fn ascending_times() -> impl Strategy<Value = Vec<f64>> {
    (prop::collection::vec(0.0f64..0.05, 0..80), -0.5f64..0.5).prop_map(|(gaps, start)| {
        let mut t = start;
        let mut out = Vec::with_capacity(gaps.len());
        for (i, g) in gaps.iter().enumerate() {
            // Some exact repeats of the 2 ms grid and some irregular gaps; strictly ascending.
            t += if i % 3 == 0 { 0.002 } else { g + 1e-6 };
            out.push(t);
        }
        out
    })
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 200, ..ProptestConfig::default() })]

    #[test]
    fn lookup_index_matches_brute_force(times in ascending_times(), ts in prop::collection::vec(-1.0f64..5.0, 20), k in 0usize..5) {
        let p = &profiles()[k];
        for &t in &ts {
            prop_assert_eq!(lookup_index(&times, t, p), brute_force(&times, t, p), "t = {}, {}", t, p.describe());
        }
        // Exactly at a send time plus the delay: the sample qualifies (<=).
        if let (Some(&t_last), DelayProfile::Constant { delay_s }) = (times.last(), p) {
            let t = t_last + delay_s;
            let idx = lookup_index(&times, t, p);
            prop_assert_eq!(idx, brute_force(&times, t, p));
        }
    }

    #[test]
    fn delay_line_matches_brute_force_after_wrap(
        cap in 1usize..20,
        times in ascending_times(),
        ts in prop::collection::vec(-1.0f64..5.0, 20),
        k in 0usize..5,
    ) {
        let p = &profiles()[k];
        let mut line = DelayLine::with_capacity(cap, (0usize, 0.0f64));
        prop_assert_eq!(line.lookup(10.0, p), None, "an empty line has nothing");
        for (n, &t_send) in times.iter().enumerate() {
            line.push(t_send, (n, t_send * 2.0));
            // What the line still holds: the newest `cap` samples.
            let kept_from = (n + 1).saturating_sub(cap);
            let kept = &times[kept_from..=n];
            for &t in ts.iter().chain([t_send, t_send + p.delay_at(t_send)].iter()) {
                let want = brute_force(kept, t, p).map(|i| (kept[i], (kept_from + i, kept[i] * 2.0)));
                let got = line.lookup(t, p);
                prop_assert_eq!(got, want, "after {} pushes (cap {}), t = {}, {}", n + 1, cap, t, p.describe());
            }
        }
    }
}

#[test]
fn delay_line_capacity_for_is_enough() {
    // A line sized by capacity_for, fed every 2 ms, answers like the unbounded history.
    let dt = 0.002;
    for p in profiles() {
        let cap = DelayLine::<usize>::capacity_for(&p, dt);
        let mut line = DelayLine::with_capacity(cap, 0usize);
        let mut all = Vec::new();
        for k in 0..3000 {
            let t = k as f64 * dt;
            line.push(t, k);
            all.push(t);
            let want = brute_force(&all, t, &p).map(|i| (all[i], i));
            assert_eq!(line.lookup(t, &p), want, "{}: tick {k} (capacity {cap})", p.describe());
        }
    }
}

/// A constant delay on the 2 ms grid, fed `k dt` as `Pair::step` does: the sample used at tick
/// `k` is the one of tick `k - ceil(d / dt)` (the initial state before tick `ceil(d / dt)`), on
/// every tick, for whole tick counts (where floating-point `t - d` misses the grid) and
/// fractional ones.
#[test]
fn constant_delays_use_exactly_the_sample_of_the_rule() {
    let dt = 0.002;
    // (delay, ticks old): whole tick counts 0, 1, 150, 300, 251 and fractional ones.
    let cases = [
        (0.0, 0),
        (0.002, 1),
        (0.3, 150),
        (0.6, 300),
        (0.502, 251),
        (0.3011, 151),
        (0.601, 301),
        (0.0015, 1),
        (0.2999999, 150),
        (0.3000001, 151),
    ];
    for (d, age) in cases {
        let p = DelayProfile::Constant { delay_s: d };
        let mut line = DelayLine::with_capacity(DelayLine::<u64>::capacity_for(&p, dt), u64::MAX);
        let mut times = Vec::new();
        for k in 0..20_000u64 {
            let t = k as f64 * dt;
            line.push(t, k);
            times.push(t);
            let want = k.checked_sub(age);
            assert_eq!(line.lookup(t, &p).map(|(_, s)| s), want, "constant {d} s, tick {k}");
            assert_eq!(lookup_index(&times, t, &p).map(|i| i as u64), want, "constant {d} s, tick {k}");
        }
    }
}

#[test]
fn floating_point_comparison_misses_whole_tick_delays() {
    // Why the rule is on integers: `k dt - 0.3 >= (k - 150) dt` fails in floating point on a
    // good share of ticks (22 % of them at 0.3 s, measured when the rule was in floating point); on nanoseconds it never does.
    let dt = 0.002;
    let (mut float_misses, mut ns_misses) = (0, 0);
    for k in 150..10_150u64 {
        let (t, t_send) = (k as f64 * dt, (k - 150) as f64 * dt);
        float_misses += u32::from(t_send > t - 0.3);
        ns_misses +=
            u32::from(teleop_core::delay::to_ns(t_send) > cutoff_ns(t, &DelayProfile::Constant { delay_s: 0.3 }));
    }
    assert!(float_misses > 1000, "{float_misses} of 10000 ticks: the floating-point comparison used to miss");
    assert_eq!(ns_misses, 0);
}

#[test]
fn delay_ns_keeps_whole_nanoseconds_and_rounds_the_rest_up() {
    // Whole numbers of ticks and nanoseconds, whatever their floating-point spelling.
    for (d, ns) in [(0.3, 300_000_000), (0.6, 600_000_000), (0.002, 2_000_000), (0.502, 502_000_000), (1e-9, 1)] {
        assert_eq!(delay_ns(d), ns, "{d} s");
    }
    for k in 0..100_000i64 {
        assert_eq!(delay_ns(k as f64 * 0.002), k * 2_000_000, "{k} ticks");
    }
    // Fractions of a nanosecond round up: a delay is never shortened, a positive one never 0.
    assert_eq!(delay_ns(0.0), 0);
    assert_eq!(delay_ns(4.2e-15), 1);
    assert_eq!(delay_ns(0.3011), 301_100_000);
    assert_eq!(delay_ns(0.30000000049), 300_000_001);
}

#[test]
fn a_vanishing_delay_still_delays() {
    // T = 4e-15 s: `t - T` rounds to `t` in floating point, but `t_send = t` does not satisfy
    // `t_send <= t - T`; the integer rule takes the previous sample.
    let p = DelayProfile::Constant { delay_s: 4e-15 };
    let times = [0.0, 0.002, 0.004];
    assert_eq!(lookup_index(&times, 0.004, &p), Some(1));
    assert_eq!(lookup_index(&times, 0.004, &DelayProfile::ZERO), Some(2));
}

#[test]
fn release_time_ns_is_exact_for_constant_delays() {
    let ms = 1_000_000u64;
    let p = DelayProfile::Constant { delay_s: 0.3 };
    // Sent at k * 2 ms, arriving 40 us later: released at exactly send + 300 ms.
    for k in 0..5000u64 {
        let t_send = k * 2 * ms;
        assert_eq!(release_time_ns(&p, t_send, t_send + 40_000), t_send + 300 * ms);
    }
    // Never before arrival.
    assert_eq!(release_time_ns(&p, 0, 400 * ms), 400 * ms);
    // A fractional nanosecond count rounds up, as the lookup does: 300 ms + 0.4 ns waits 1 ns more.
    let q = DelayProfile::Constant { delay_s: 0.3000000004 };
    assert_eq!(release_time_ns(&q, 0, 0), 300 * ms + 1);
    // The paper's profiles: the floating-point rule rounded up to the nanosecond.
    for (t_send, arrival) in [(0u64, 10_000u64), (1_234 * ms, 1_234 * ms + 50_000), (7_000 * ms, 7_100 * ms)] {
        for p in [DelayProfile::PAPER_MASTER, DelayProfile::PAPER_SLAVE] {
            let r = release_time(&p, t_send as f64 * 1e-9, arrival as f64 * 1e-9);
            assert_eq!(release_time_ns(&p, t_send, arrival), ((r * 1e9).ceil() as u64).max(arrival));
        }
    }
}

// ---------------------------------------------------------------------------------------------
// Proxy release rule
// ---------------------------------------------------------------------------------------------

fn f(p: &DelayProfile, t_send: f64, r: f64) -> f64 {
    r - p.delay_at(r) - t_send
}

/// Validity and minimality of `release_time` on a grid of 20 000 points plus `r - 2e-9`.
fn check_release(p: &DelayProfile, t_send: f64, arrival: f64) -> Result<f64, String> {
    let r = release_time(p, t_send, arrival);
    let ctx = || format!("{}: t_send = {t_send}, arrival = {arrival}, r = {r}", p.describe());
    if r.is_nan() || r < arrival {
        return Err(format!("{}: r < arrival", ctx()));
    }
    let fr = f(p, t_send, r);
    if fr.is_nan() || fr < 0.0 {
        return Err(format!("{}: r - T(r) = {} < t_send", ctx(), r - p.delay_at(r)));
    }
    let last = r - 2.0 * RELEASE_RESOLUTION_S;
    if last >= arrival {
        let n = 20_000;
        for i in 0..=n {
            let rp = arrival + (last - arrival) * i as f64 / n as f64;
            if f(p, t_send, rp) >= 0.0 {
                return Err(format!("{}: an earlier r' = {rp} already satisfies r' - T(r') >= t_send", ctx()));
            }
        }
    }
    Ok(r)
}

/// The exact earliest release for a piecewise-linear trace: `f` is linear between knots.
fn exact_release_trace(tr: &Trace, t_send: f64, arrival: f64) -> f64 {
    let p = DelayProfile::Trace(tr.clone());
    let mut a = arrival;
    if f(&p, t_send, a) >= 0.0 {
        return a;
    }
    for &(b, _) in tr.points().iter().filter(|(tk, _)| *tk > arrival) {
        let (fa, fb) = (f(&p, t_send, a), f(&p, t_send, b));
        if fb >= 0.0 {
            return a + (b - a) * (-fa) / (fb - fa);
        }
        a = b;
    }
    // After the last knot T is constant.
    let d_last = tr.points()[tr.points().len() - 1].1;
    a.max(t_send + d_last)
}

#[test]
fn release_time_simple_cases() {
    let c = DelayProfile::Constant { delay_s: 0.1 };
    // Arrives early: held until t_send + 0.1. Arrives late: released on arrival.
    let r = release_time(&c, 1.0, 1.02);
    assert!((r - 1.1).abs() <= RELEASE_RESOLUTION_S + 1e-15 && r >= 1.1 - 1e-15, "r = {r}");
    assert_eq!(release_time(&c, 1.0, 1.5), 1.5);
    assert_eq!(release_time(&DelayProfile::ZERO, 2.0, 2.0), 2.0);
    // Paper master delay: T_m(t) = 0.6 sin^2 t; a packet sent at pi/2 (T = 0.6) arriving at once.
    let p = DelayProfile::PAPER_MASTER;
    let ts = std::f64::consts::FRAC_PI_2;
    let r = check_release(&p, ts, ts).unwrap();
    assert!(r > ts + 0.3 && r < ts + 0.6, "r = {r}");
}

fn release_pairs() -> impl Strategy<Value = (f64, f64)> {
    (-1.0f64..6.0, prop_oneof![Just(0.0), 0.0f64..1.0, 0.0f64..1e-3]).prop_map(|(ts, d)| (ts, ts + d))
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 60, ..ProptestConfig::default() })]

    #[test]
    fn release_time_valid_and_minimal((t_send, arrival) in release_pairs(), k in 0usize..5) {
        let p = &profiles()[k];
        if let Err(msg) = check_release(p, t_send, arrival) {
            prop_assert!(false, "{}", msg);
        }
    }

    #[test]
    fn release_time_exact_on_overtaking_trace((t_send, arrival) in release_pairs()) {
        let tr = overtaking_trace();
        let p = DelayProfile::Trace(tr.clone());
        let r = match check_release(&p, t_send, arrival) {
            Ok(r) => r,
            Err(msg) => return Err(TestCaseError::fail(msg)),
        };
        let want = exact_release_trace(&tr, t_send, arrival);
        prop_assert!(r >= want - 1e-12 && r <= want + RELEASE_RESOLUTION_S + 1e-12,
            "t_send = {}, arrival = {}: r = {} but the exact earliest release is {}", t_send, arrival, r, want);
    }

    #[test]
    fn release_time_exact_on_random_traces(
        pts in prop::collection::vec((0.02f64..1.0, 0.0f64..1.5), 1..8),
        (t_send, arrival) in release_pairs(),
    ) {
        let mut t = -0.5;
        let points: Vec<(f64, f64)> = pts.iter().map(|&(gap, d)| { t += gap; (t, d) }).collect();
        let tr = Trace::new(points).unwrap();
        let p = DelayProfile::Trace(tr.clone());
        let r = release_time(&p, t_send, arrival);
        prop_assert!(r >= arrival && f(&p, t_send, r) >= 0.0, "invalid r = {} (t_send {}, arrival {})", r, t_send, arrival);
        let want = exact_release_trace(&tr, t_send, arrival);
        prop_assert!(r >= want - 1e-12 && r <= want + RELEASE_RESOLUTION_S + 1e-12,
            "trace {:?} (max_rate {}), t_send = {}, arrival = {}: r = {} but the exact earliest release is {}",
            tr.points(), p.max_rate(), t_send, arrival, r, want);
    }
}

#[test]
fn release_keeps_order_when_rate_below_one() {
    // |Tdot| < 1: packets sent in order are released in order (MODEL.md section 6).
    for p in [DelayProfile::PAPER_MASTER, DelayProfile::PAPER_SLAVE] {
        let mut prev = f64::NEG_INFINITY;
        for k in 0..2000 {
            let ts = k as f64 * 0.002;
            let r = release_time(&p, ts, ts);
            assert!(r >= prev, "{}: packet {k} released at {r} before the previous at {prev}", p.describe());
            prev = r;
        }
    }
}

#[test]
fn release_order_with_slope_above_one() {
    // On the slope-2 segment of the trace, r - T(r) falls: packets sent just after t = 0.9 can
    // no longer go out at their own t_send + T and wait for the recovery after t = 1.2 (a gap).
    // With in-order arrivals the rule's minimality still implies in-order releases
    // (r2 >= arrival2 >= arrival1 and r2 - T(r2) >= t2 > t1 make r2 a candidate for packet 1),
    // so check that consequence to within the resolution, and that the gap really appears.
    let p = DelayProfile::Trace(overtaking_trace());
    let mut prev = f64::NEG_INFINITY;
    let mut largest_gap = 0.0f64;
    for k in 0..1000 {
        let ts = 0.8 + k as f64 * 0.001;
        let arrival = ts + 0.05;
        let r = check_release(&p, ts, arrival).unwrap();
        assert!(r >= prev - RELEASE_RESOLUTION_S, "packet sent at {ts} released at {r} before the previous ({prev})");
        if prev.is_finite() {
            largest_gap = largest_gap.max(r - prev);
        }
        prev = r;
    }
    // t_send = 0.9 goes at 1.0; t_send = 0.901 must wait until 1.5 r - 1.1 >= 0.901, r = 1.334.
    assert!(largest_gap > 0.3, "no hold-back gap on a trace with slope 2 (largest gap {largest_gap})");
    let r = release_time(&p, 0.901, 0.951);
    assert!((r - (0.901 + 1.1) / 1.5).abs() <= 2.0 * RELEASE_RESOLUTION_S, "r = {r}");
}

#[test]
fn release_after_a_link_stall_is_minimal() {
    // A link stall: the delay grows 1:1 with time for 2 s (slope exactly 1: the newest usable
    // sample is frozen), then recovers in 0.1 s (slope -20, so the non-monotone branch runs).
    // A later spike sets Tbar = 5 s. A packet sent 10 us after the frozen instant must be
    // released as soon as the delay recovers, just after t = 3, not at t_send + Tbar.
    let tr =
        Trace::new(vec![(0.0, 0.05), (1.0, 0.05), (3.0, 2.05), (3.1, 0.05), (10.0, 0.05), (10.5, 5.0), (11.0, 0.05)])
            .unwrap();
    let p = DelayProfile::Trace(tr.clone());
    let t_send = 0.95 + 1e-5;
    let arrival = 1.0 + 1e-5;
    let r = release_time(&p, t_send, arrival);
    let want = exact_release_trace(&tr, t_send, arrival);
    assert!((want - (3.0 + 1e-5 / 21.0)).abs() < 1e-9, "reference {want}");
    assert!(r >= arrival && f(&p, t_send, r) >= 0.0, "invalid r = {r}");
    assert!(
        r <= want + RELEASE_RESOLUTION_S + 1e-12,
        "link stall: released at r = {r}, but r' = {want} already satisfies r' - T(r') >= t_send \
         ({} s late; t_send + Tbar = {})",
        r - want,
        t_send + p.max_delay()
    );
}
