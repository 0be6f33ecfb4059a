//! A planar two-link arm in the vertical `x-y` plane: the second robot, which shows that the
//! core is not tied to three joints.
//!
//! `q1` is the absolute angle of link 1 from the downward vertical, `q2` the elbow angle relative
//! to link 1. Links are uniform rods (centre of mass at half length, `I = m l^2 / 12` about the
//! centre). The task frame has its origin at the hanging pose `q = 0`, `y` up, `z` unused
//! (its Jacobian row is zero). Default parameters (a small desktop arm, chosen for this project):
//! `l1 = 0.20 m`, `l2 = 0.15 m`, `m1 = 0.10 kg`, `m2 = 0.06 kg`, range `q1 in [-1.6, 1.6]`,
//! `q2 in [-2.4, 2.4]`.

use crate::math::{Jacobian, Matrix, Vector, Vector3};
use crate::robot::Robot;

/// Planar two-link arm (see the module documentation).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlanarArm {
    pub l1: f64,
    pub l2: f64,
    pub m1: f64,
    pub m2: f64,
    pub gravity: f64,
    pub limits: [[f64; 2]; 2],
}

impl Default for PlanarArm {
    fn default() -> Self {
        PlanarArm { l1: 0.20, l2: 0.15, m1: 0.10, m2: 0.06, gravity: 9.81, limits: [[-1.6, 1.6], [-2.4, 2.4]] }
    }
}

impl PlanarArm {
    fn lc1(&self) -> f64 {
        self.l1 / 2.0
    }
    fn lc2(&self) -> f64 {
        self.l2 / 2.0
    }
    fn i1(&self) -> f64 {
        self.m1 * self.l1 * self.l1 / 12.0
    }
    fn i2(&self) -> f64 {
        self.m2 * self.l2 * self.l2 / 12.0
    }
}

impl Robot<2> for PlanarArm {
    fn name(&self) -> &'static str {
        "planar-2link"
    }

    fn mass_and_partials(&self, q: &Vector<2>) -> (Matrix<2>, [Matrix<2>; 2]) {
        let (m1, m2, l1, lc1, lc2) = (self.m1, self.m2, self.l1, self.lc1(), self.lc2());
        let (s2, c2) = q[1].sin_cos();
        let m11 = m1 * lc1 * lc1 + self.i1() + m2 * (l1 * l1 + lc2 * lc2 + 2.0 * l1 * lc2 * c2) + self.i2();
        let m12 = m2 * (lc2 * lc2 + l1 * lc2 * c2) + self.i2();
        let m22 = m2 * lc2 * lc2 + self.i2();
        let d11 = -2.0 * m2 * l1 * lc2 * s2;
        let d12 = -m2 * l1 * lc2 * s2;
        (Matrix::<2>::new(m11, m12, m12, m22), [Matrix::<2>::zeros(), Matrix::<2>::new(d11, d12, d12, 0.0)])
    }

    fn gravity(&self, q: &Vector<2>) -> Vector<2> {
        let s1 = q[0].sin();
        let s12 = (q[0] + q[1]).sin();
        let g = self.gravity;
        let g2 = self.m2 * g * self.lc2() * s12;
        Vector::<2>::new((self.m1 * self.lc1() + self.m2 * self.l1) * g * s1 + g2, g2)
    }

    fn potential_energy(&self, q: &Vector<2>) -> f64 {
        let c1 = q[0].cos();
        let c12 = (q[0] + q[1]).cos();
        -(self.m1 * self.lc1() + self.m2 * self.l1) * self.gravity * c1 - self.m2 * self.gravity * self.lc2() * c12
    }

    fn forward_kinematics(&self, q: &Vector<2>) -> Vector3<f64> {
        let (s1, c1) = q[0].sin_cos();
        let (s12, c12) = (q[0] + q[1]).sin_cos();
        Vector3::new(self.l1 * s1 + self.l2 * s12, self.l1 + self.l2 - self.l1 * c1 - self.l2 * c12, 0.0)
    }

    fn jacobian(&self, q: &Vector<2>) -> Jacobian<2> {
        let (s1, c1) = q[0].sin_cos();
        let (s12, c12) = (q[0] + q[1]).sin_cos();
        Jacobian::<2>::new(
            self.l1 * c1 + self.l2 * c12,
            self.l2 * c12,
            self.l1 * s1 + self.l2 * s12,
            self.l2 * s12,
            0.0,
            0.0,
        )
    }

    fn jacobian_dot(&self, q: &Vector<2>, qd: &Vector<2>) -> Jacobian<2> {
        let (s1, c1) = q[0].sin_cos();
        let (s12, c12) = (q[0] + q[1]).sin_cos();
        let w1 = qd[0];
        let w12 = qd[0] + qd[1];
        Jacobian::<2>::new(
            -self.l1 * s1 * w1 - self.l2 * s12 * w12,
            -self.l2 * s12 * w12,
            self.l1 * c1 * w1 + self.l2 * c12 * w12,
            self.l2 * c12 * w12,
            0.0,
            0.0,
        )
    }

    fn joint_limits(&self) -> [[f64; 2]; 2] {
        self.limits
    }

    /// A closed-form upper bound: `|g1| <= (m1 lc1 + m2 l1) g max|sin q1| + m2 g lc2 max|sin(q1 + q2)|`
    /// and `|g2| <= m2 g lc2 max|sin(q1 + q2)|`, the maxima over the joint range (and over the
    /// range of `q1 + q2`). Exact when both maxima are reached together, as for the default arm
    /// at `q = (pi/2, 0)`; never an underestimate, as the design rule of [34] needs.
    fn max_gravity_torque(&self) -> Vector<2> {
        let [r1, r2] = self.limits;
        let s1 = max_abs_sin(r1[0], r1[1]);
        let s12 = max_abs_sin(r1[0] + r2[0], r1[1] + r2[1]);
        let g = self.gravity;
        let g2 = self.m2 * g * self.lc2() * s12;
        Vector::<2>::new((self.m1 * self.lc1() + self.m2 * self.l1) * g * s1 + g2, g2)
    }
}

/// `max |sin x|` over `[lo, hi]`.
fn max_abs_sin(lo: f64, hi: f64) -> f64 {
    use std::f64::consts::{FRAC_PI_2, PI};
    // A peak of |sin| (x = pi/2 + k pi) inside the interval gives 1.
    let k = ((lo - FRAC_PI_2) / PI).ceil();
    if FRAC_PI_2 + k * PI <= hi {
        1.0
    } else {
        lo.sin().abs().max(hi.sin().abs())
    }
}
