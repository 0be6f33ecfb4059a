//! Actuator saturation (MODEL.md section 3, the paper's (5) and (9)).

use proptest::prelude::*;
use teleop_core::math::Vector;
use teleop_core::saturation::{clip, clip_vec, mean_value_point, smooth, smooth_vec};

const TAU_M: f64 = 0.2;

/// Beyond |x| ~ 37, 1 - exp(-|x|) rounds to 1 in f64 and P(x) = tau_M exactly: strict `<` can
/// only be asked where it is representable.
const STRICT_RANGE: f64 = 30.0;

#[test]
fn smooth_closed_form_and_special_values() {
    assert_eq!(smooth(0.0, TAU_M), 0.0);
    assert_eq!(smooth(-0.0, TAU_M), 0.0);
    for x in [1e-300f64, 1e-12, 1e-6, 0.01, 0.5, 1.0, 2.0, 5.0, 20.0] {
        let want = TAU_M * (1.0 - (-x).exp());
        let got = smooth(x, TAU_M);
        assert!((got - want).abs() <= 1e-15 * TAU_M + 1e-12 * want.abs(), "P({x}) = {got:e}, want {want:e}");
        assert_eq!(smooth(-x, TAU_M), -got, "P must be odd at {x}");
    }
    // Slope tau_M at the origin (P(x) ~ tau_M x for small x), computed without cancellation.
    let x = 1e-10;
    assert!((smooth(x, TAU_M) / x - TAU_M).abs() < 1e-9);
    // Limits.
    assert_eq!(smooth(f64::INFINITY, TAU_M), TAU_M);
    assert_eq!(smooth(f64::NEG_INFINITY, TAU_M), -TAU_M);
    assert!(smooth(1e308, TAU_M) <= TAU_M);
}

#[test]
fn clip_properties() {
    assert_eq!(clip(f64::NAN, TAU_M), 0.0);
    assert_eq!(clip(-f64::NAN, TAU_M), 0.0);
    assert_eq!(clip(f64::INFINITY, TAU_M), TAU_M);
    assert_eq!(clip(f64::NEG_INFINITY, TAU_M), -TAU_M);
    assert_eq!(clip(0.1, TAU_M), 0.1);
    assert_eq!(clip(-0.1999, TAU_M), -0.1999);
    assert_eq!(clip(0.2000001, TAU_M), TAU_M);
    let v = Vector::<3>::new(f64::NAN, 5.0, -0.05);
    let c = clip_vec(&v, &Vector::repeat(TAU_M));
    assert_eq!(c, Vector::<3>::new(0.0, TAU_M, -0.05));
    let s = smooth_vec(&Vector::<3>::new(f64::NAN, 1e6, -0.3), &Vector::repeat(TAU_M));
    assert_eq!(s[0], 0.0, "a NaN generalized torque must give 0 torque, got {}", s[0]);
    assert_eq!(s[1], TAU_M);
    assert!((s[2] - smooth(-0.3, TAU_M)).abs() == 0.0);
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 1000, ..ProptestConfig::default() })]

    #[test]
    fn smooth_is_bounded(x in prop::num::f64::NORMAL | prop::num::f64::SUBNORMAL | prop::num::f64::ZERO) {
        let p = smooth(x, TAU_M);
        prop_assert!(p.abs() <= TAU_M, "|P({x:e})| = {:e} > tau_M", p.abs());
        prop_assert!(p == 0.0 || p.signum() == x.signum(), "sign of P({x:e}) = {p:e}");
    }

    #[test]
    fn smooth_strictly_below_tau_m(x in -STRICT_RANGE..STRICT_RANGE) {
        let p = smooth(x, TAU_M);
        prop_assert!(p.abs() < TAU_M, "|P({x:e})| = {:e} must be < tau_M", p.abs());
    }

    #[test]
    fn smooth_is_odd(x in -1e3f64..1e3) {
        prop_assert_eq!(smooth(-x, TAU_M), -smooth(x, TAU_M));
    }

    #[test]
    fn smooth_is_monotone(a in -50.0f64..50.0, b in -50.0f64..50.0) {
        let (lo, hi) = if a <= b { (a, b) } else { (b, a) };
        let (plo, phi) = (smooth(lo, TAU_M), smooth(hi, TAU_M));
        prop_assert!(plo <= phi, "P({lo}) = {plo:e} > P({hi}) = {phi:e}");
        // Strictly increasing where the difference is resolvable.
        if hi - lo > 1e-6 && hi.abs().max(lo.abs()) < 20.0 {
            prop_assert!(plo < phi, "P not strictly increasing: P({lo}) = P({hi}) = {plo:e}");
        }
    }

    #[test]
    fn smooth_is_lipschitz_with_constant_tau_m(a in -20.0f64..20.0, b in -20.0f64..20.0) {
        // |P'(x)| = tau_M exp(-|x|) <= tau_M.
        let d = (smooth(a, TAU_M) - smooth(b, TAU_M)).abs();
        prop_assert!(d <= TAU_M * (a - b).abs() * (1.0 + 1e-12) + 1e-17);
    }

    #[test]
    fn mean_value_form_9(x in -40.0f64..40.0) {
        let c = mean_value_point(x);
        let a = x.abs();
        prop_assert!(c >= 0.0 && c <= a + 1e-15, "c = {c:e} not in [0, |x| = {a:e}]");
        let p = smooth(x, TAU_M);
        let affine = TAU_M * (-c).exp() * x;
        prop_assert!((affine - p).abs() <= 1e-12 * p.abs() + 1e-18, "tau_M exp(-c) x = {affine:e} vs P(x) = {p:e}");
        // The paper's statement of (9): (exp(-|x|) - 1) / (|x| - 0) = -exp(-c).
        if a > 1e-6 {
            let lhs = ((-a).exp() - 1.0) / a;
            prop_assert!((lhs + (-c).exp()).abs() <= 1e-12, "(e^-|x| - 1)/|x| = {lhs:e} vs -e^-c = {:e}", -(-c).exp());
        }
    }

    #[test]
    fn mean_value_form_small_and_large(e in -14.0f64..2.5) {
        // |x| from 1e-14 to ~300: the form stays accurate and c in [0, |x|].
        let x = 10f64.powf(e);
        let c = mean_value_point(x);
        prop_assert!(c >= 0.0 && c <= x, "c = {c:e}, x = {x:e}");
        let p = smooth(x, TAU_M);
        prop_assert!((TAU_M * (-c).exp() * x - p).abs() <= 1e-12 * p, "x = {x:e}, c = {c:e}");
        // c ~ x / 2 for small x (exp(-c) = (1 - e^-x)/x = 1 - x/2 + ...); below 1e-12 the
        // implementation returns c = 0, which still satisfies (9) to within 1e-12.
        if (1e-9..1e-3).contains(&x) {
            prop_assert!((c - x / 2.0).abs() <= 0.1 * x, "c = {c:e} vs x/2 = {:e}", x / 2.0);
        }
    }

    #[test]
    fn clip_never_exceeds(x in prop::num::f64::ANY, tau in 0.0f64..10.0) {
        let c = clip(x, tau);
        prop_assert!(c.abs() <= tau, "clip({x:e}, {tau}) = {c:e}");
        if x.is_nan() {
            prop_assert_eq!(c, 0.0);
        } else if x.abs() <= tau {
            prop_assert_eq!(c, x);
        } else {
            prop_assert_eq!(c, tau * x.signum());
        }
    }

    #[test]
    fn smooth_vec_is_clipped_smooth(a in -100.0f64..100.0, b in -1.0f64..1.0, c in -1e-3f64..1e-3) {
        let v = Vector::<3>::new(a, b, c);
        let s = smooth_vec(&v, &Vector::repeat(TAU_M));
        for i in 0..3 {
            prop_assert_eq!(s[i], smooth(v[i], TAU_M));
            prop_assert!(s[i].abs() <= TAU_M);
        }
    }
}
