//! Actuator saturation (MODEL.md section 3, the paper's (4)-(9)).

use crate::math::{sgn, Vector};

/// The paper's smooth saturating function (5): `P(x) = tau_M (1 - exp(-|x|)) sgn(x)`.
///
/// Odd, strictly increasing, `|P(x)| < tau_M`, and `P(x) = tau_M exp(-c) x` for some
/// `c in [0, |x|]` (the mean-value form (9)).
#[inline]
pub fn smooth(x: f64, tau_max: f64) -> f64 {
    tau_max * (-(-x.abs()).exp_m1()) * sgn(x)
}

/// The actuator's hard limit: whatever the controller asks, `|tau| <= tau_M`.
/// A NaN request gives 0 torque (a numerically failed controller must not drive the robot).
#[inline]
pub fn clip(x: f64, tau_max: f64) -> f64 {
    if x.is_nan() {
        0.0
    } else {
        x.clamp(-tau_max, tau_max)
    }
}

/// `P` applied per joint with that joint's `tau_M`, followed by the actuator's hard clip.
#[inline]
pub fn smooth_vec<const N: usize>(taubar: &Vector<N>, tau_max: &Vector<N>) -> Vector<N> {
    taubar.zip_map(tau_max, |x, m| clip(smooth(x, m), m))
}

/// The hard clip per joint, each at its own `tau_M`.
#[inline]
pub fn clip_vec<const N: usize>(tau: &Vector<N>, tau_max: &Vector<N>) -> Vector<N> {
    tau.zip_map(tau_max, clip)
}

/// The mean-value point of (9): the `c in [0, |x|]` with `P(x) = tau_M exp(-c) x`,
/// `c = -ln((1 - exp(-|x|)) / |x|)`; `c = 0` at `x = 0`.
pub fn mean_value_point(x: f64) -> f64 {
    let a = x.abs();
    if a < 1e-12 {
        0.0
    } else {
        -((-(-a).exp_m1()) / a).ln()
    }
}
