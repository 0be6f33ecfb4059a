//! Rigid-body robot models: the trait every model implements and the PHANToM Premium 1.5A
//! (MODEL.md section 1). A second model, a planar two-link arm, lives in [`crate::planar`].

use crate::math::{Jacobian, Matrix, Vector, Vector3};

/// Everything the dynamics need about a robot at one state, computed in one pass so that the
/// trigonometry is shared (a plant evaluates this 17 times per tick).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RigidBodyTerms<const N: usize> {
    /// Inertia matrix `M(q)`.
    pub mass: Matrix<N>,
    /// `C(q, qdot) qdot`, from the Christoffel symbols of `M`.
    pub coriolis_qd: Vector<N>,
    /// Gravity torque `g(q)` (enters as `M qddot + C qdot + g = tau`).
    pub gravity: Vector<N>,
    /// Forward kinematics `x = h(q)` in the task frame (m).
    pub h: Vector3<f64>,
    /// Jacobian `J = dh/dq`.
    pub jacobian: Jacobian<N>,
    /// `Jdot qdot`.
    pub jdot_qd: Vector3<f64>,
}

/// A rigid-body robot with `N` joints whose task space is 3-D.
///
/// Implementors give `M`, its partial derivatives, `g`, `h`, `J` and `Jdot`; the Coriolis matrix is
/// derived generically from the Christoffel symbols so that `Mdot - 2C` is skew by construction.
pub trait Robot<const N: usize> {
    /// Short name for reports.
    fn name(&self) -> &'static str;
    /// `M(q)` and `dM/dq_k` for each `k`.
    fn mass_and_partials(&self, q: &Vector<N>) -> (Matrix<N>, [Matrix<N>; N]);
    /// `M(q)` alone (models whose partials cost more than `M` override it).
    fn mass(&self, q: &Vector<N>) -> Matrix<N> {
        self.mass_and_partials(q).0
    }
    /// Gravity torque `g(q) = dV/dq`.
    fn gravity(&self, q: &Vector<N>) -> Vector<N>;
    /// Gravity potential `V(q)` (J), with `dV/dq = g(q)`.
    fn potential_energy(&self, q: &Vector<N>) -> f64;
    /// Forward kinematics `h(q)`.
    fn forward_kinematics(&self, q: &Vector<N>) -> Vector3<f64>;
    /// Jacobian `dh/dq`.
    fn jacobian(&self, q: &Vector<N>) -> Jacobian<N>;
    /// Time derivative of the Jacobian along `qdot`.
    fn jacobian_dot(&self, q: &Vector<N>, qd: &Vector<N>) -> Jacobian<N>;
    /// Hard-stop range `[lo, hi]` per joint (rad).
    fn joint_limits(&self) -> [[f64; 2]; N];

    /// Joint friction the model itself carries, per joint: viscous (Nms/rad) and Coulomb (Nm)
    /// coefficients (a URDF's `<dynamics damping friction>`). The plant adds it to the side's own
    /// `friction`, the Coulomb part smoothed with that table's slope. `None` (the default) for a
    /// model without any.
    fn joint_friction(&self) -> Option<(Vector<N>, Vector<N>)> {
        None
    }

    /// All terms at once. Models override this to share trigonometry; the default is correct.
    fn terms(&self, q: &Vector<N>, qd: &Vector<N>) -> RigidBodyTerms<N> {
        let (mass, partials) = self.mass_and_partials(q);
        let jacobian = self.jacobian(q);
        RigidBodyTerms {
            mass,
            coriolis_qd: coriolis_times_qd(&partials, qd),
            gravity: self.gravity(q),
            h: self.forward_kinematics(q),
            jacobian,
            jdot_qd: self.jacobian_dot(q, qd) * qd,
        }
    }

    /// `C(q, qdot)` with `C_ij = sum_k c_ijk qdot_k`,
    /// `c_ijk = (dM_ij/dq_k + dM_ik/dq_j - dM_jk/dq_i) / 2`.
    fn coriolis_matrix(&self, q: &Vector<N>, qd: &Vector<N>) -> Matrix<N> {
        let (_, partials) = self.mass_and_partials(q);
        coriolis_matrix(&partials, qd)
    }

    /// The largest `|g_i(q)|` over the joint range, per joint (used by the [34] design rule).
    /// The default samples a grid of 49 points per joint; models with a closed form override it.
    fn max_gravity_torque(&self) -> Vector<N> {
        let limits = self.joint_limits();
        let steps = 49usize;
        let total = steps.pow(N as u32);
        let mut best = Vector::<N>::zeros();
        for idx in 0..total {
            let mut rest = idx;
            let mut q = Vector::<N>::zeros();
            for (j, lim) in limits.iter().enumerate() {
                let s = rest % steps;
                rest /= steps;
                q[j] = lim[0] + (lim[1] - lim[0]) * s as f64 / (steps - 1) as f64;
            }
            let g = self.gravity(&q);
            for j in 0..N {
                best[j] = best[j].max(g[j].abs());
            }
        }
        best
    }
}

/// `C(q, qdot)` from the partial derivatives of `M` (Christoffel symbols of the first kind).
pub fn coriolis_matrix<const N: usize>(partials: &[Matrix<N>; N], qd: &Vector<N>) -> Matrix<N> {
    let mut c = Matrix::<N>::zeros();
    for i in 0..N {
        for j in 0..N {
            let mut s = 0.0;
            for k in 0..N {
                s += 0.5 * (partials[k][(i, j)] + partials[j][(i, k)] - partials[i][(j, k)]) * qd[k];
            }
            c[(i, j)] = s;
        }
    }
    c
}

/// `C(q, qdot) qdot = Mdot qdot - (1/2) [qdot^T (dM/dq_i) qdot]_i`, without forming `C`.
pub fn coriolis_times_qd<const N: usize>(partials: &[Matrix<N>; N], qd: &Vector<N>) -> Vector<N> {
    let mut mdot = Matrix::<N>::zeros();
    for k in 0..N {
        mdot += partials[k] * qd[k];
    }
    let mut out = mdot * qd;
    for i in 0..N {
        out[i] -= 0.5 * qd.dot(&(partials[i] * qd));
    }
    out
}

/// Mass and inertia of one PHANToM segment (kg, kg m^2).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Segment {
    pub mass: f64,
    pub ixx: f64,
    pub iyy: f64,
    pub izz: f64,
}

/// The PHANToM Premium 1.5A of Cavusoglu et al. (Presence 2002), MODEL.md section 1.
///
/// Joints: `q1` base yaw, `q2` upper-arm elevation from horizontal, `q3` *absolute* forearm angle
/// from the downward vertical. At `q = 0` the end effector is at the task-frame origin; `y` is up.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Phantom {
    pub a: Segment,
    pub c: Segment,
    pub be: Segment,
    pub df: Segment,
    pub ibase_yy: f64,
    pub l1: f64,
    pub l2: f64,
    pub l3: f64,
    pub l5: f64,
    pub l6: f64,
    pub gravity: f64,
    pub limits: [[f64; 2]; 3],
    coef: PhantomCoefficients,
}

/// Derived constants of the closed form (MODEL.md section 1).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PhantomCoefficients {
    pub a1: f64,
    pub a2: f64,
    pub a3: f64,
    pub a4: f64,
    pub m22: f64,
    pub m33: f64,
    /// `g2 = k_g2 cos q2`.
    pub k_g2: f64,
    /// `g3 = k_g3 sin q3`.
    pub k_g3: f64,
}

impl Default for Phantom {
    fn default() -> Self {
        Phantom::new(
            Segment { mass: 0.0202, ixx: 0.4864e-4, iyy: 0.001843e-4, izz: 0.4864e-4 },
            Segment { mass: 0.0249, ixx: 0.959e-4, iyy: 0.959e-4, izz: 0.0051e-4 },
            Segment { mass: 0.2359, ixx: 11.09e-4, iyy: 10.06e-4, izz: 0.591e-4 },
            Segment { mass: 0.1906, ixx: 7.11e-4, iyy: 0.629e-4, izz: 6.246e-4 },
            PhantomGeometry {
                ibase_yy: 11.87e-4,
                l1: 0.215,
                l2: 0.170,
                l3: 0.0325,
                l5: -0.0368,
                l6: 0.0527,
                gravity: 9.81,
                limits: [[-1.57, 1.57], [-1.0, 1.57], [-0.5, 2.0]],
            },
        )
    }
}

/// Lengths (m), base inertia, gravity and joint range of the PHANToM.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PhantomGeometry {
    pub ibase_yy: f64,
    pub l1: f64,
    pub l2: f64,
    pub l3: f64,
    pub l5: f64,
    pub l6: f64,
    pub gravity: f64,
    pub limits: [[f64; 2]; 3],
}

impl Phantom {
    pub fn new(a: Segment, c: Segment, be: Segment, df: Segment, geo: PhantomGeometry) -> Self {
        let PhantomGeometry { ibase_yy, l1, l2, l3, l5, l6, gravity, limits } = geo;
        let (ma, mc, mbe, mdf) = (a.mass, c.mass, be.mass, df.mass);
        let a1 = (4.0 * a.iyy
            + 4.0 * a.izz
            + 8.0 * ibase_yy
            + 4.0 * be.iyy
            + 4.0 * be.izz
            + 4.0 * c.iyy
            + 4.0 * c.izz
            + 4.0 * df.iyy
            + 4.0 * df.izz
            + 4.0 * l1 * l1 * ma
            + l2 * l2 * ma
            + l1 * l1 * mc
            + 4.0 * l3 * l3 * mc)
            / 8.0;
        let a2 = (4.0 * be.iyy - 4.0 * be.izz + 4.0 * c.iyy - 4.0 * c.izz + l1 * l1 * (4.0 * ma + mc)) / 8.0;
        let a3 = (4.0 * a.iyy - 4.0 * a.izz + 4.0 * df.iyy - 4.0 * df.izz - l2 * l2 * ma - 4.0 * l3 * l3 * mc) / 8.0;
        let a4 = l1 * (l2 * ma + l3 * mc);
        let m22 = (4.0 * (be.ixx + c.ixx + l1 * l1 * ma) + l1 * l1 * mc) / 4.0;
        let m33 = (4.0 * a.ixx + 4.0 * df.ixx + l2 * l2 * ma + 4.0 * l3 * l3 * mc) / 4.0;
        let k_g2 = gravity * (2.0 * l1 * ma + 2.0 * l5 * mbe + l1 * mc) / 2.0;
        let k_g3 = gravity * (l2 * ma + 2.0 * l3 * mc - 2.0 * l6 * mdf) / 2.0;
        Phantom {
            a,
            c,
            be,
            df,
            ibase_yy,
            l1,
            l2,
            l3,
            l5,
            l6,
            gravity,
            limits,
            coef: PhantomCoefficients { a1, a2, a3, a4, m22, m33, k_g2, k_g3 },
        }
    }

    /// The derived constants `A1..A4`, `M22`, `M33` and the gravity coefficients.
    pub fn coefficients(&self) -> &PhantomCoefficients {
        &self.coef
    }

    #[inline]
    fn trig(q: &Vector<3>) -> Trig {
        let (s1, c1) = q[0].sin_cos();
        let (s2, c2) = q[1].sin_cos();
        let (s3, c3) = q[2].sin_cos();
        Trig { s1, c1, s2, c2, s3, c3 }
    }

    #[inline]
    fn mass_partials_from(&self, t: &Trig) -> (Matrix<3>, [Matrix<3>; 3]) {
        let k = &self.coef;
        let cos2q2 = 2.0 * t.c2 * t.c2 - 1.0;
        let cos2q3 = 2.0 * t.c3 * t.c3 - 1.0;
        let sin2q2 = 2.0 * t.s2 * t.c2;
        let sin2q3 = 2.0 * t.s3 * t.c3;
        let s23 = t.s2 * t.c3 - t.c2 * t.s3; // sin(q2 - q3)
        let c23 = t.c2 * t.c3 + t.s2 * t.s3; // cos(q2 - q3)
        let m11 = k.a1 + k.a2 * cos2q2 + k.a3 * cos2q3 + k.a4 * t.c2 * t.s3;
        let m23 = -0.5 * k.a4 * s23;
        let mass = Matrix::<3>::new(m11, 0.0, 0.0, 0.0, k.m22, m23, 0.0, m23, k.m33);
        let d11_2 = -2.0 * k.a2 * sin2q2 - k.a4 * t.s2 * t.s3;
        let d11_3 = -2.0 * k.a3 * sin2q3 + k.a4 * t.c2 * t.c3;
        let d23_2 = -0.5 * k.a4 * c23;
        let d23_3 = 0.5 * k.a4 * c23;
        let dq1 = Matrix::<3>::zeros();
        let dq2 = Matrix::<3>::new(d11_2, 0.0, 0.0, 0.0, 0.0, d23_2, 0.0, d23_2, 0.0);
        let dq3 = Matrix::<3>::new(d11_3, 0.0, 0.0, 0.0, 0.0, d23_3, 0.0, d23_3, 0.0);
        (mass, [dq1, dq2, dq3])
    }

    #[inline]
    fn jacobian_from(&self, t: &Trig) -> Jacobian<3> {
        let (l1, l2) = (self.l1, self.l2);
        let r = l1 * t.c2 + l2 * t.s3;
        Jacobian::<3>::new(
            t.c1 * r,
            -l1 * t.s1 * t.s2,
            l2 * t.s1 * t.c3,
            0.0,
            l1 * t.c2,
            l2 * t.s3,
            -t.s1 * r,
            -l1 * t.c1 * t.s2,
            l2 * t.c1 * t.c3,
        )
    }

    #[inline]
    fn jacobian_dot_from(&self, t: &Trig, qd: &Vector<3>) -> Jacobian<3> {
        let (l1, l2) = (self.l1, self.l2);
        let (w1, w2, w3) = (qd[0], qd[1], qd[2]);
        let r = l1 * t.c2 + l2 * t.s3;
        let rdot = -l1 * t.s2 * w2 + l2 * t.c3 * w3;
        Jacobian::<3>::new(
            -t.s1 * w1 * r + t.c1 * rdot,
            -l1 * (t.c1 * w1 * t.s2 + t.s1 * t.c2 * w2),
            l2 * (t.c1 * w1 * t.c3 - t.s1 * t.s3 * w3),
            0.0,
            -l1 * t.s2 * w2,
            l2 * t.c3 * w3,
            -t.c1 * w1 * r - t.s1 * rdot,
            -l1 * (-t.s1 * w1 * t.s2 + t.c1 * t.c2 * w2),
            l2 * (-t.s1 * w1 * t.c3 - t.c1 * t.s3 * w3),
        )
    }
}

/// `C qdot` for the PHANToM's sparsity (`M` depends on `q2`, `q3` only; the only non-zero
/// partials are `dM11/dq2`, `dM11/dq3`, `dM23/dq2`, `dM23/dq3`): the same value as
/// [`coriolis_times_qd`] with a fraction of the flops.
#[inline]
fn phantom_coriolis_qd(p: &[Matrix<3>; 3], qd: &Vector<3>) -> Vector<3> {
    let (w1, w2, w3) = (qd[0], qd[1], qd[2]);
    let (d11_2, d11_3) = (p[1][(0, 0)], p[2][(0, 0)]);
    let (d23_2, d23_3) = (p[1][(1, 2)], p[2][(1, 2)]);
    let m11dot = d11_2 * w2 + d11_3 * w3;
    let m23dot = d23_2 * w2 + d23_3 * w3;
    Vector::<3>::new(
        m11dot * w1,
        m23dot * w3 - 0.5 * (d11_2 * w1 * w1 + 2.0 * d23_2 * w2 * w3),
        m23dot * w2 - 0.5 * (d11_3 * w1 * w1 + 2.0 * d23_3 * w2 * w3),
    )
}

#[derive(Debug, Clone, Copy)]
struct Trig {
    s1: f64,
    c1: f64,
    s2: f64,
    c2: f64,
    s3: f64,
    c3: f64,
}

impl Robot<3> for Phantom {
    fn name(&self) -> &'static str {
        "phantom-1.5a"
    }

    fn mass_and_partials(&self, q: &Vector<3>) -> (Matrix<3>, [Matrix<3>; 3]) {
        self.mass_partials_from(&Self::trig(q))
    }

    fn gravity(&self, q: &Vector<3>) -> Vector<3> {
        Vector::<3>::new(0.0, self.coef.k_g2 * q[1].cos(), self.coef.k_g3 * q[2].sin())
    }

    fn potential_energy(&self, q: &Vector<3>) -> f64 {
        self.coef.k_g2 * q[1].sin() - self.coef.k_g3 * q[2].cos()
    }

    fn forward_kinematics(&self, q: &Vector<3>) -> Vector3<f64> {
        let t = Self::trig(q);
        let r = self.l1 * t.c2 + self.l2 * t.s3;
        Vector3::new(t.s1 * r, self.l2 - self.l2 * t.c3 + self.l1 * t.s2, -self.l1 + t.c1 * r)
    }

    fn jacobian(&self, q: &Vector<3>) -> Jacobian<3> {
        self.jacobian_from(&Self::trig(q))
    }

    fn jacobian_dot(&self, q: &Vector<3>, qd: &Vector<3>) -> Jacobian<3> {
        self.jacobian_dot_from(&Self::trig(q), qd)
    }

    fn joint_limits(&self) -> [[f64; 2]; 3] {
        self.limits
    }

    fn terms(&self, q: &Vector<3>, qd: &Vector<3>) -> RigidBodyTerms<3> {
        let t = Self::trig(q);
        let (mass, partials) = self.mass_partials_from(&t);
        let r = self.l1 * t.c2 + self.l2 * t.s3;
        RigidBodyTerms {
            mass,
            coriolis_qd: phantom_coriolis_qd(&partials, qd),
            gravity: Vector::<3>::new(0.0, self.coef.k_g2 * t.c2, self.coef.k_g3 * t.s3),
            h: Vector3::new(t.s1 * r, self.l2 - self.l2 * t.c3 + self.l1 * t.s2, -self.l1 + t.c1 * r),
            jacobian: self.jacobian_from(&t),
            jdot_qd: self.jacobian_dot_from(&t, qd) * qd,
        }
    }

    fn max_gravity_torque(&self) -> Vector<3> {
        // g2 = k cos q2 and g3 = k sin q3: the extremes are at the range ends or at 0 / pi/2.
        let max_abs = |f: &dyn Fn(f64) -> f64, lim: [f64; 2], crit: f64| -> f64 {
            let mut m = f(lim[0]).abs().max(f(lim[1]).abs());
            if crit > lim[0] && crit < lim[1] {
                m = m.max(f(crit).abs());
            }
            m
        };
        let k = self.coef;
        Vector::<3>::new(
            0.0,
            max_abs(&|x: f64| k.k_g2 * x.cos(), self.limits[1], 0.0),
            max_abs(&|x: f64| k.k_g3 * x.sin(), self.limits[2], std::f64::consts::FRAC_PI_2),
        )
    }
}
