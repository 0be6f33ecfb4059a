//! One side's physical plant (MODEL.md sections 1, 2 and 7): the robot, the operator's hand or
//! the environment folded into joint space, friction, joint stops, an optional wall, an optional
//! swinging payload, integrated by classical RK4 with the torque held over the tick.

use crate::math::{Matrix, Vector, Vector3};
use crate::robot::Robot;

/// A task-space impedance `f = M xddot + B xdot + K x` (the hand on the master, the environment
/// on the slave), folded into joint space as `M + m J^T J`, `C + m J^T Jdot + b J^T J`, `k J^T h`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Impedance {
    pub mass_kg: f64,
    pub damping_ns_per_m: f64,
    pub stiffness_n_per_m: f64,
}

/// A sinusoid `amplitude sin(omega t + phase)`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sine {
    pub amplitude: f64,
    pub omega_rad_s: f64,
    pub phase_rad: f64,
}

impl Sine {
    pub const ZERO: Sine = Sine { amplitude: 0.0, omega_rad_s: 0.0, phase_rad: 0.0 };

    #[inline]
    pub fn value(&self, t: f64) -> f64 {
        self.amplitude * (self.omega_rad_s * t + self.phase_rad).sin()
    }

    #[inline]
    pub fn rate(&self, t: f64) -> f64 {
        self.amplitude * self.omega_rad_s * (self.omega_rad_s * t + self.phase_rad).cos()
    }
}

/// The exogenous input on a side (the operator's intent, or nothing).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Exogenous<const N: usize> {
    None,
    /// The hand pulls toward `x_d(t)`: `f* = K_h x_d + B_h xdot_d` (needs an impedance).
    IntendedPoint([Sine; 3]),
    /// A joint torque `J^T f* = [a_i sin(w_i t + p_i)]` (Section V-B).
    JointTorque([Sine; N]),
}

/// Viscous plus smoothed Coulomb friction per joint: `viscous qdot + coulomb tanh(slope qdot)`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Friction {
    pub viscous: f64,
    pub coulomb: f64,
    pub slope: f64,
}

/// Penalty hard stops: beyond a stop `-stiffness (q - q_stop)` plus `-damping qdot` while moving
/// further in.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Stops<const N: usize> {
    pub limits: [[f64; 2]; N],
    pub stiffness: f64,
    pub damping: f64,
}

/// A wall in the path of one joint: while `q_j > position` it applies
/// `-stiffness (q_j - position) - damping max(qdot_j, 0)`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Wall {
    pub joint: usize,
    pub position_rad: f64,
    pub stiffness: f64,
    pub damping: f64,
}

/// A point mass on a massless rod hanging from the end effector, swinging in the world `x-y`
/// plane by `phi` (`phi = 0` hangs straight down). Unknown to every controller.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Payload {
    pub mass_kg: f64,
    pub length_m: f64,
    pub damping: f64,
}

/// Everything about a side's plant except the robot's rigid-body model.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlantConfig<const N: usize> {
    pub impedance: Option<Impedance>,
    pub exogenous: Exogenous<N>,
    pub friction: Friction,
    pub stops: Option<Stops<N>>,
    pub wall: Option<Wall>,
    pub payload: Option<Payload>,
    /// Gravity acceleration for the payload (m/s^2); the robot has its own.
    pub gravity: f64,
    /// RK4 sub-steps per tick.
    pub substeps: u32,
}

/// The plant's continuous state.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlantState<const N: usize> {
    pub q: Vector<N>,
    pub qd: Vector<N>,
    /// Payload swing angle and rate (0 when there is no payload).
    pub phi: f64,
    pub phid: f64,
}

impl<const N: usize> PlantState<N> {
    pub fn at_rest(q: Vector<N>) -> Self {
        PlantState { q, qd: Vector::<N>::zeros(), phi: 0.0, phid: 0.0 }
    }

    fn is_finite(&self) -> bool {
        self.q.iter().chain(self.qd.iter()).all(|x| x.is_finite()) && self.phi.is_finite() && self.phid.is_finite()
    }
}

/// Sinusoids `a_i sin(w_i t + p_i)` stepped through equally spaced instants by rotation:
/// `(sin, cos)(x + k d)` from `(sin, cos)(x + (k-1) d)` and `(sin, cos)(d)`. Over the nine
/// instants of a tick the rounding stays within a few ulps of direct evaluation.
#[derive(Debug, Clone, Copy)]
struct SineRotor<const K: usize> {
    sines: [Sine; K],
    /// Current `(sin, cos)` of each phase, and the rotation per step.
    sc: [(f64, f64); K],
    rot: [(f64, f64); K],
}

impl<const K: usize> SineRotor<K> {
    fn new(sines: &[Sine; K], t: f64, step: f64) -> Self {
        SineRotor {
            sines: *sines,
            sc: std::array::from_fn(|i| (sines[i].omega_rad_s * t + sines[i].phase_rad).sin_cos()),
            rot: std::array::from_fn(|i| (sines[i].omega_rad_s * step).sin_cos()),
        }
    }

    #[inline]
    fn advance(&mut self) {
        for (sc, (sr, cr)) in self.sc.iter_mut().zip(self.rot) {
            let (s, c) = *sc;
            *sc = (s * cr + c * sr, c * cr - s * sr);
        }
    }

    /// `a_i sin(.)`.
    #[inline]
    fn value(&self, i: usize) -> f64 {
        self.sines[i].amplitude * self.sc[i].0
    }

    /// The time derivative `a_i w_i cos(.)`.
    #[inline]
    fn rate(&self, i: usize) -> f64 {
        self.sines[i].amplitude * self.sines[i].omega_rad_s * self.sc[i].1
    }
}

/// The exogenous input of a plant, stepped by [`SineRotor`]s.
#[derive(Debug, Clone, Copy)]
enum ExogenousRotor<const N: usize> {
    None,
    /// The hand pulls toward `x_d(t)`: `f* = K x_d + B xdot_d`.
    Point {
        xd: SineRotor<3>,
        stiffness: f64,
        damping: f64,
    },
    Joint(SineRotor<N>),
}

impl<const N: usize> ExogenousRotor<N> {
    /// The input at `t`, to be stepped by `step` per [`ExogenousRotor::advance`].
    fn new(config: &PlantConfig<N>, t: f64, step: f64) -> Self {
        match (&config.exogenous, &config.impedance) {
            (Exogenous::IntendedPoint(sines), Some(imp)) => ExogenousRotor::Point {
                xd: SineRotor::new(sines, t, step),
                stiffness: imp.stiffness_n_per_m,
                damping: imp.damping_ns_per_m,
            },
            (Exogenous::JointTorque(sines), _) => ExogenousRotor::Joint(SineRotor::new(sines, t, step)),
            // Without an impedance there is no hand to pull: validated away by the scenario.
            (Exogenous::None, _) | (Exogenous::IntendedPoint(_), None) => ExogenousRotor::None,
        }
    }

    #[inline]
    fn advance(&mut self) {
        match self {
            ExogenousRotor::None => {}
            ExogenousRotor::Point { xd, .. } => xd.advance(),
            ExogenousRotor::Joint(r) => r.advance(),
        }
    }

    #[inline]
    fn value(&self) -> ExogenousValue<N> {
        match self {
            ExogenousRotor::None => ExogenousValue::Joint(Vector::<N>::zeros()),
            ExogenousRotor::Point { xd, stiffness, damping } => {
                let x = Vector3::from_fn(|i, _| xd.value(i));
                let v = Vector3::from_fn(|i, _| xd.rate(i));
                ExogenousValue::Task(x * *stiffness + v * *damping)
            }
            ExogenousRotor::Joint(r) => ExogenousValue::Joint(Vector::<N>::from_fn(|i, _| r.value(i))),
        }
    }
}

/// The exogenous input at one instant.
#[derive(Debug, Clone, Copy)]
enum ExogenousValue<const N: usize> {
    /// A task-space force `f*`, entering as `J^T f*`.
    Task(Vector3<f64>),
    /// A joint torque.
    Joint(Vector<N>),
}

#[cfg(test)]
impl<const N: usize> ExogenousValue<N> {
    fn joint_torque(&self, jacobian: &crate::math::Jacobian<N>) -> Vector<N> {
        match self {
            ExogenousValue::Task(f) => jacobian.transpose() * f,
            ExogenousValue::Joint(t) => *t,
        }
    }
}

#[derive(Debug, Clone, Copy)]
struct Derivative<const N: usize> {
    qd: Vector<N>,
    qdd: Vector<N>,
    phid: f64,
    phidd: f64,
}

/// The plant failed numerically (singular mass matrix or a non-finite state).
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum PlantError {
    #[error("the mass matrix is not positive definite at this state")]
    SingularMass,
    #[error("the plant state became non-finite")]
    NonFinite,
}

/// A side's plant: robot model plus [`PlantConfig`], and its state.
#[derive(Debug, Clone)]
pub struct Plant<const N: usize, R> {
    pub robot: R,
    pub config: PlantConfig<N>,
    pub state: PlantState<N>,
    /// The robot's own joint friction ([`Robot::joint_friction`]), read once here rather than
    /// at each of a tick's 17 evaluations of the dynamics.
    robot_friction: Option<(Vector<N>, Vector<N>)>,
}

impl<const N: usize, R: Robot<N>> Plant<N, R> {
    pub fn new(robot: R, config: PlantConfig<N>, initial: PlantState<N>) -> Self {
        let robot_friction = robot.joint_friction();
        Plant { robot, config, state: initial, robot_friction }
    }

    /// The joint acceleration at time `t` under torque `tau` at the current state
    /// (the ideal accelerometer of MODEL.md section 4 step 3).
    pub fn acceleration(&self, t: f64, tau: &Vector<N>) -> Result<Vector<N>, PlantError> {
        self.derivative(&self.state, tau, &ExogenousRotor::new(&self.config, t, 0.0).value()).map(|d| d.qdd)
    }

    /// Advance the state by `dt` with `tau` held, in `substeps` RK4 steps, and return the
    /// acceleration at the start of the step (the accelerometer reading of MODEL.md section 4
    /// step 3, which is also the first RK4 stage, so it is computed once).
    ///
    /// The exogenous input depends only on time; it is evaluated once per distinct stage time
    /// (`2 substeps + 1` times per tick, not `4 substeps`), by rotating each sinusoid's phase
    /// through half sub-steps (one `sin_cos` per sinusoid per tick instead of nine `sin`).
    pub fn step(&mut self, t: f64, tau: &Vector<N>, dt: f64) -> Result<Vector<N>, PlantError> {
        let n = self.config.substeps.max(1);
        let h = dt / n as f64;
        let mut s = self.state;
        let mut exo = ExogenousRotor::new(&self.config, t, 0.5 * h);
        let mut exo_start = exo.value();
        let mut qdd_start = None;
        for _ in 0..n {
            exo.advance();
            let exo_mid = exo.value();
            exo.advance();
            let exo_end = exo.value();
            let k1 = self.derivative(&s, tau, &exo_start)?;
            qdd_start.get_or_insert(k1.qdd);
            let k2 = self.derivative(&advance(&s, &k1, 0.5 * h), tau, &exo_mid)?;
            let k3 = self.derivative(&advance(&s, &k2, 0.5 * h), tau, &exo_mid)?;
            let k4 = self.derivative(&advance(&s, &k3, h), tau, &exo_end)?;
            s.q += (k1.qd + 2.0 * k2.qd + 2.0 * k3.qd + k4.qd) * (h / 6.0);
            s.qd += (k1.qdd + 2.0 * k2.qdd + 2.0 * k3.qdd + k4.qdd) * (h / 6.0);
            s.phi += (k1.phid + 2.0 * k2.phid + 2.0 * k3.phid + k4.phid) * (h / 6.0);
            s.phid += (k1.phidd + 2.0 * k2.phidd + 2.0 * k3.phidd + k4.phidd) * (h / 6.0);
            exo_start = exo_end;
        }
        if !s.is_finite() {
            return Err(PlantError::NonFinite);
        }
        self.state = s;
        Ok(qdd_start.unwrap_or_else(Vector::<N>::zeros))
    }

    /// Joint torques from friction, stops and the wall (everything but the rigid body, the
    /// impedance and the payload).
    fn joint_effects(&self, q: &Vector<N>, qd: &Vector<N>) -> Vector<N> {
        let f = &self.config.friction;
        let mut out = Vector::<N>::from_fn(|i, _| -(f.viscous * qd[i] + f.coulomb * tanh_fast(f.slope * qd[i])));
        if let Some((viscous, coulomb)) = &self.robot_friction {
            for i in 0..N {
                out[i] -= viscous[i] * qd[i] + coulomb[i] * tanh_fast(f.slope * qd[i]);
            }
        }
        if let Some(stops) = &self.config.stops {
            for i in 0..N {
                let [lo, hi] = stops.limits[i];
                if q[i] > hi {
                    out[i] -= stops.stiffness * (q[i] - hi) + stops.damping * qd[i].max(0.0);
                } else if q[i] < lo {
                    out[i] -= stops.stiffness * (q[i] - lo) + stops.damping * qd[i].min(0.0);
                }
            }
        }
        if let Some(w) = &self.config.wall {
            let j = w.joint;
            if j < N && q[j] > w.position_rad {
                out[j] -= w.stiffness * (q[j] - w.position_rad) + w.damping * qd[j].max(0.0);
            }
        }
        out
    }

    /// State derivative under `tau`. Every task-space force is gathered into one vector `f` so
    /// that `J^T` is applied once: `rhs = tau + exo + joint effects - C qdot - g + J^T f`.
    fn derivative(
        &self,
        s: &PlantState<N>,
        tau: &Vector<N>,
        exo: &ExogenousValue<N>,
    ) -> Result<Derivative<N>, PlantError> {
        let terms = self.robot.terms(&s.q, &s.qd);
        let jt = terms.jacobian.transpose();
        let mut rhs = tau + self.joint_effects(&s.q, &s.qd) - terms.coriolis_qd - terms.gravity;
        let mut f = Vector3::<f64>::zeros();
        match exo {
            ExogenousValue::Task(force) => f += force,
            ExogenousValue::Joint(t) => rhs += t,
        }
        // Mass added in task space (the hand's M_h and the payload's m_p both enter as m J^T J).
        let mut task_mass = 0.0;
        if let Some(imp) = &self.config.impedance {
            task_mass += imp.mass_kg;
            f -= terms.jdot_qd * imp.mass_kg
                + terms.jacobian * s.qd * imp.damping_ns_per_m
                + terms.h * imp.stiffness_n_per_m;
        }
        let Some(p) = &self.config.payload else {
            rhs += jt * f;
            let mass = terms.mass + jt * terms.jacobian * task_mass;
            return Ok(Derivative { qd: s.qd, qdd: solve_spd(mass, rhs)?, phid: s.phid, phidd: 0.0 });
        };
        let (sp, cp) = s.phi.sin_cos();
        let u = Vector3::new(sp, -cp, 0.0);
        let up = Vector3::new(cp, sp, 0.0);
        let (m, l, g) = (p.mass_kg, p.length_m, self.config.gravity);
        task_mass += m;
        // [A b; b^T c] [qdd; phidd] = [r1; r2] (MODEL.md section 2), solved through the Schur
        // complement of c: (A - b b^T / c) qdd = r1 - b r2 / c, then phidd = (r2 - b^T qdd) / c.
        f -= (terms.jdot_qd - u * (l * s.phid * s.phid)) * m;
        f[1] -= m * g;
        let r1 = rhs + jt * f;
        let r2 = -m * l * up.dot(&terms.jdot_qd) - m * g * l * sp - p.damping * s.phid;
        let a = terms.mass + jt * terms.jacobian * task_mass;
        let b = jt * up * (m * l);
        let c = m * l * l;
        let qdd = solve_spd(a - b * b.transpose() / c, r1 - b * (r2 / c))?;
        let phidd = (r2 - b.dot(&qdd)) / c;
        Ok(Derivative { qd: s.qd, qdd, phid: s.phid, phidd })
    }

    /// Total mechanical energy of the unforced plant: robot kinetic and gravity potential, hand
    /// kinetic and spring energy, payload kinetic and potential (J). Used by the energy tests.
    pub fn energy(&self) -> f64 {
        let s = &self.state;
        let terms = self.robot.terms(&s.q, &s.qd);
        let mut e = 0.5 * s.qd.dot(&(terms.mass * s.qd)) + self.robot.potential_energy(&s.q);
        let xd = terms.jacobian * s.qd;
        if let Some(imp) = &self.config.impedance {
            e += 0.5 * imp.mass_kg * xd.norm_squared() + 0.5 * imp.stiffness_n_per_m * terms.h.norm_squared();
        }
        if let Some(p) = &self.config.payload {
            let (sp, cp) = s.phi.sin_cos();
            let v = xd + Vector3::new(cp, sp, 0.0) * (p.length_m * s.phid);
            e += 0.5 * p.mass_kg * v.norm_squared() + p.mass_kg * self.config.gravity * (terms.h[1] - p.length_m * cp);
        }
        e
    }
}

#[inline]
fn advance<const N: usize>(s: &PlantState<N>, d: &Derivative<N>, h: f64) -> PlantState<N> {
    PlantState { q: s.q + d.qd * h, qd: s.qd + d.qdd * h, phi: s.phi + d.phid * h, phid: s.phid + d.phidd * h }
}

/// Solve `m x = rhs` for a symmetric positive definite `m` by an `L D L^T` factorization
/// (no square roots, one division per pivot). `Err` when a pivot is not positive.
///
/// For 2 and 3 joints the solve is in closed form (adjugate over determinant, positive definiteness
/// by the leading principal minors): one division instead of a chain of them.
#[inline]
fn solve_spd<const N: usize>(m: Matrix<N>, rhs: Vector<N>) -> Result<Vector<N>, PlantError> {
    if N == 3 {
        return solve_spd3(&m, &rhs);
    }
    if N == 2 {
        let (a, b, d) = (m[(0, 0)], m[(0, 1)], m[(1, 1)]);
        let det = a * d - b * b;
        if a.is_nan() || a <= 0.0 || det.is_nan() || det <= 0.0 {
            return Err(PlantError::SingularMass);
        }
        let inv = 1.0 / det;
        let mut x = rhs;
        x[0] = (d * rhs[0] - b * rhs[1]) * inv;
        x[1] = (a * rhs[1] - b * rhs[0]) * inv;
        return Ok(x);
    }
    solve_ldlt(m, rhs)
}

/// Closed-form 3x3 symmetric solve (only called with `N == 3`).
#[inline]
fn solve_spd3<const N: usize>(m: &Matrix<N>, r: &Vector<N>) -> Result<Vector<N>, PlantError> {
    let (a, b, c) = (m[(0, 0)], m[(0, 1)], m[(0, 2)]);
    let (d, e, f) = (m[(1, 1)], m[(1, 2)], m[(2, 2)]);
    // Cofactors of the symmetric matrix [a b c; b d e; c e f].
    let c00 = d * f - e * e;
    let c01 = c * e - b * f;
    let c02 = b * e - c * d;
    let c11 = a * f - c * c;
    let c12 = b * c - a * e;
    let c22 = a * d - b * b;
    let det = a * c00 + b * c01 + c * c02;
    // Sylvester's criterion; the negated form also rejects NaN.
    if !(a > 0.0 && c22 > 0.0 && det > 0.0) {
        return Err(PlantError::SingularMass);
    }
    let inv = 1.0 / det;
    let mut x = *r;
    x[0] = (c00 * r[0] + c01 * r[1] + c02 * r[2]) * inv;
    x[1] = (c01 * r[0] + c11 * r[1] + c12 * r[2]) * inv;
    x[2] = (c02 * r[0] + c12 * r[1] + c22 * r[2]) * inv;
    Ok(x)
}

/// `L D L^T` solve for any size.
fn solve_ldlt<const N: usize>(m: Matrix<N>, rhs: Vector<N>) -> Result<Vector<N>, PlantError> {
    let mut l = Matrix::<N>::identity();
    let mut d = [0.0f64; N];
    let mut inv_d = [0.0f64; N];
    for j in 0..N {
        let mut dj = m[(j, j)];
        for k in 0..j {
            dj -= l[(j, k)] * l[(j, k)] * d[k];
        }
        // Rejects NaN as well as non-positive pivots.
        if dj.is_nan() || dj <= 0.0 {
            return Err(PlantError::SingularMass);
        }
        d[j] = dj;
        inv_d[j] = 1.0 / dj;
        for i in (j + 1)..N {
            let mut lij = m[(i, j)];
            for k in 0..j {
                lij -= l[(i, k)] * l[(j, k)] * d[k];
            }
            l[(i, j)] = lij * inv_d[j];
        }
    }
    let mut x = rhs;
    for i in 0..N {
        for k in 0..i {
            x[i] -= l[(i, k)] * x[k];
        }
    }
    for i in 0..N {
        x[i] *= inv_d[i];
    }
    for i in (0..N).rev() {
        for k in (i + 1)..N {
            x[i] -= l[(k, i)] * x[k];
        }
    }
    Ok(x)
}

/// `tanh` through one `exp`: `(e^{2x} - 1) / (e^{2x} + 1)`, saturated beyond `|x| > 20` (where
/// `tanh` is 1 to double precision). Absolute error below `1e-15`; cheaper than libm's `tanh`
/// (which goes through `expm1`), and friction is evaluated 48 times per tick.
#[inline]
pub fn tanh_fast(x: f64) -> f64 {
    if x > 20.0 {
        1.0
    } else if x < -20.0 {
        -1.0
    } else {
        let e = (2.0 * x).exp();
        (e - 1.0) / (e + 1.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rotated_exogenous_input_matches_direct_evaluation() {
        let sines = [
            Sine { amplitude: 0.22, omega_rad_s: 0.5, phase_rad: 0.0 },
            Sine { amplitude: 0.2, omega_rad_s: 0.35, phase_rad: 0.3 },
            Sine { amplitude: 0.6, omega_rad_s: 0.8, phase_rad: -1.0 },
        ];
        let imp = Impedance { mass_kg: 0.2, damping_ns_per_m: 6.0, stiffness_n_per_m: 50.0 };
        for exogenous in [Exogenous::JointTorque(sines), Exogenous::IntendedPoint(sines)] {
            let config = PlantConfig::<3> {
                impedance: Some(imp),
                exogenous,
                friction: Friction { viscous: 0.0, coulomb: 0.0, slope: 1.0 },
                stops: None,
                wall: None,
                payload: None,
                gravity: 9.81,
                substeps: 4,
            };
            let t = 1234.567;
            let mut rotor = ExogenousRotor::new(&config, t, 0.00025);
            let jac = crate::Robot::jacobian(&crate::Phantom::default(), &Vector::<3>::new(0.1, 0.2, 0.3));
            for k in 0..9 {
                let tk = t + 0.00025 * k as f64;
                let direct = match exogenous {
                    Exogenous::JointTorque(w) => Vector::<3>::from_fn(|i, _| w[i].value(tk)),
                    _ => {
                        let x = Vector3::from_fn(|i, _| sines[i].value(tk));
                        let v = Vector3::from_fn(|i, _| sines[i].rate(tk));
                        jac.transpose() * (x * imp.stiffness_n_per_m + v * imp.damping_ns_per_m)
                    }
                };
                let rotated = rotor.value().joint_torque(&jac);
                assert!((direct - rotated).norm() < 1e-12, "k = {k}: {direct} vs {rotated}");
                rotor.advance();
            }
        }
    }

    #[test]
    fn tanh_fast_matches_libm() {
        let mut worst = 0.0f64;
        for i in -40_000..=40_000 {
            let x = i as f64 * 1e-3;
            worst = worst.max((tanh_fast(x) - x.tanh()).abs());
        }
        assert!(worst < 1e-15, "worst absolute error {worst:e}");
        assert_eq!(tanh_fast(1e300), 1.0);
        assert_eq!(tanh_fast(-1e300), -1.0);
    }

    #[test]
    fn solve_spd_matches_cholesky_and_rejects_indefinite() {
        let a = Matrix::<3>::new(4.0, 1.0, 0.5, 1.0, 3.0, 0.2, 0.5, 0.2, 2.0);
        let b = Vector::<3>::new(1.0, -2.0, 0.5);
        let x = solve_spd(a, b).expect("SPD");
        let y = a.cholesky().expect("SPD").solve(&b);
        assert!((x - y).norm() < 1e-14, "{x} vs {y}");
        assert!((solve_ldlt(a, b).expect("SPD") - y).norm() < 1e-14);
        let a2 = Matrix::<2>::new(2.0, 0.5, 0.5, 1.0);
        let b2 = Vector::<2>::new(1.0, -1.0);
        let y2 = a2.cholesky().expect("SPD").solve(&b2);
        assert!((solve_spd(a2, b2).expect("SPD") - y2).norm() < 1e-14);
        assert_eq!(solve_spd(Matrix::<2>::new(1.0, 2.0, 2.0, 1.0), b2), Err(PlantError::SingularMass));
        let a4 = Matrix::<4>::identity() * 2.0 + Matrix::<4>::from_element(0.1);
        let b4 = Vector::<4>::new(1.0, 2.0, 3.0, 4.0);
        assert!((solve_spd(a4, b4).expect("SPD") - a4.cholesky().expect("SPD").solve(&b4)).norm() < 1e-14);
        let bad = Matrix::<3>::new(1.0, 2.0, 0.0, 2.0, 1.0, 0.0, 0.0, 0.0, 1.0);
        assert_eq!(solve_spd(bad, b), Err(PlantError::SingularMass));
        let nan = Matrix::<3>::from_element(f64::NAN);
        assert_eq!(solve_spd(nan, b), Err(PlantError::SingularMass));
    }
}
