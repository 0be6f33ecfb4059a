//! Helpers shared by the integration tests: finite differences and tolerant comparisons.
#![allow(dead_code)]

use teleop_core::math::{Jacobian, Matrix, Vector};
use teleop_core::Robot;

/// `|a - b| <= abs + rel * max(|a|, |b|)`.
pub fn close(a: f64, b: f64, abs: f64, rel: f64) -> bool {
    (a - b).abs() <= abs + rel * a.abs().max(b.abs())
}

/// Relative difference `|a - b| / |b|` (with `b != 0`).
pub fn rel_diff(a: f64, b: f64) -> f64 {
    (a - b).abs() / b.abs()
}

/// Largest absolute entry of a matrix-like slice.
pub fn max_abs(xs: &[f64]) -> f64 {
    xs.iter().fold(0.0, |m, x| m.max(x.abs()))
}

/// Central finite difference of `M` along `q + s qd`: an estimate of `Mdot`.
pub fn mdot_fd<const N: usize, R: Robot<N>>(robot: &R, q: &Vector<N>, qd: &Vector<N>, h: f64) -> Matrix<N> {
    let (mp, _) = robot.mass_and_partials(&(q + qd * h));
    let (mm, _) = robot.mass_and_partials(&(q - qd * h));
    (mp - mm) / (2.0 * h)
}

/// Central finite difference of `J` along `q + s qd`: an estimate of `Jdot`.
pub fn jdot_fd<const N: usize, R: Robot<N>>(robot: &R, q: &Vector<N>, qd: &Vector<N>, h: f64) -> Jacobian<N> {
    (robot.jacobian(&(q + qd * h)) - robot.jacobian(&(q - qd * h))) / (2.0 * h)
}

/// Central finite difference of the forward kinematics: an estimate of `J`.
pub fn jacobian_fd<const N: usize, R: Robot<N>>(robot: &R, q: &Vector<N>, h: f64) -> Jacobian<N> {
    let mut j = Jacobian::<N>::zeros();
    for k in 0..N {
        let mut dq = Vector::<N>::zeros();
        dq[k] = h;
        let d = (robot.forward_kinematics(&(q + dq)) - robot.forward_kinematics(&(q - dq))) / (2.0 * h);
        j.set_column(k, &d);
    }
    j
}

/// Central finite difference of the potential energy: an estimate of `g(q)`.
pub fn gravity_fd<const N: usize, R: Robot<N>>(robot: &R, q: &Vector<N>, h: f64) -> Vector<N> {
    Vector::<N>::from_fn(|k, _| {
        let mut dq = Vector::<N>::zeros();
        dq[k] = h;
        (robot.potential_energy(&(q + dq)) - robot.potential_energy(&(q - dq))) / (2.0 * h)
    })
}

/// Central finite differences of `M` along each joint: an estimate of `dM/dq_k`.
pub fn mass_partials_fd<const N: usize, R: Robot<N>>(robot: &R, q: &Vector<N>, h: f64) -> [Matrix<N>; N] {
    std::array::from_fn(|k| {
        let mut dq = Vector::<N>::zeros();
        dq[k] = h;
        let (mp, _) = robot.mass_and_partials(&(q + dq));
        let (mm, _) = robot.mass_and_partials(&(q - dq));
        (mp - mm) / (2.0 * h)
    })
}

/// Eigenvalues of a small symmetric matrix by cyclic Jacobi rotations (independent of nalgebra's
/// solver), ascending.
pub fn sym_eigenvalues<const N: usize>(m: &Matrix<N>) -> [f64; N] {
    let mut a = *m;
    for _sweep in 0..100 {
        let mut off = 0.0;
        for i in 0..N {
            for j in 0..N {
                if i != j {
                    off += a[(i, j)] * a[(i, j)];
                }
            }
        }
        if off < 1e-30 * a.norm_squared().max(1e-300) {
            break;
        }
        for p in 0..N {
            for q in (p + 1)..N {
                let apq = a[(p, q)];
                if apq == 0.0 {
                    continue;
                }
                let theta = (a[(q, q)] - a[(p, p)]) / (2.0 * apq);
                let t = theta.signum() / (theta.abs() + (theta * theta + 1.0).sqrt());
                let t = if theta == 0.0 { 1.0 } else { t };
                let c = 1.0 / (t * t + 1.0).sqrt();
                let s = t * c;
                let mut rot = Matrix::<N>::identity();
                rot[(p, p)] = c;
                rot[(q, q)] = c;
                rot[(p, q)] = s;
                rot[(q, p)] = -s;
                a = rot.transpose() * a * rot;
            }
        }
    }
    let mut ev: [f64; N] = std::array::from_fn(|i| a[(i, i)]);
    ev.sort_by(|x, y| x.partial_cmp(y).unwrap());
    ev
}
