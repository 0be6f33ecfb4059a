//! The generic serial chain (`teleop_core::chain`): the planar arm rebuilt as a `Chain<2>` against
//! its closed form, and random chains of 1 to 7 mixed revolute/prismatic joints against finite
//! differences and against each other (RNEA, CRBA, ABA, the exact `dM/dq`, `g = dV/dq`,
//! `Mdot - 2C` skew, the task frame, the gravity bound).
//!
//! That the chain's `terms`, `forward_dynamics`, `inverse_dynamics` and `jacobian` allocate
//! nothing is asserted by the chain benchmark's binary (`crates/bench/benches/chain.rs`), which
//! has its own counting allocator: this test binary has one already (`wave.rs`), private to it.

use nalgebra::{Isometry3, Matrix3, SMatrix, Translation3, UnitQuaternion, Vector3};
use teleop_core::chain::ChainTerms;
use teleop_core::math::{Matrix, Vector};
use teleop_core::robot::{coriolis_matrix, coriolis_times_qd};
use teleop_core::{Chain, ChainJoint, Inertial, JointKind, PlanarArm, Robot};

// ---------------------------------------------------------------------------------------------
// Helpers
// ---------------------------------------------------------------------------------------------

/// xorshift64*: a fixed-seed generator.
struct Rng(u64);

impl Rng {
    fn new(seed: u64) -> Self {
        Rng(seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1)
    }
    fn next_u64(&mut self) -> u64 {
        let mut x = self.0;
        x ^= x >> 12;
        x ^= x << 25;
        x ^= x >> 27;
        self.0 = x;
        x.wrapping_mul(0x2545_F491_4F6C_DD1D)
    }
    /// Uniform in `[0, 1)`.
    fn unit(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }
    fn range(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.unit()
    }
    fn vec3(&mut self, r: f64) -> Vector3<f64> {
        Vector3::new(self.range(-r, r), self.range(-r, r), self.range(-r, r))
    }
    fn unit3(&mut self) -> Vector3<f64> {
        loop {
            let v = self.vec3(1.0);
            let n = v.norm();
            if n > 0.2 && n < 1.0 {
                return v / n;
            }
        }
    }
    fn rotation(&mut self) -> UnitQuaternion<f64> {
        let axis = self.unit3();
        UnitQuaternion::from_scaled_axis(axis * self.range(-3.0, 3.0))
    }
    fn vector<const N: usize>(&mut self, r: f64) -> Vector<N> {
        Vector::<N>::from_fn(|_, _| self.range(-r, r))
    }
}

/// `max |a - b| <= rel * max(max |b|, floor)`: a comparison relative to the size of the quantity.
fn assert_close<const R: usize, const C: usize>(
    what: &str,
    a: &SMatrix<f64, R, C>,
    b: &SMatrix<f64, R, C>,
    rel: f64,
    floor: f64,
) {
    let scale = b.amax().max(a.amax()).max(floor);
    let err = (a - b).amax();
    assert!(err <= rel * scale, "{what}: error {err:.3e} > {rel:.1e} * {scale:.3e}\n got {a}\n want {b}");
}

/// A valid rotational inertia: `R diag(sy + sz, sx + sz, sx + sy) R^T` from non-negative second
/// moments (so the triangle inequalities hold).
fn random_inertia(rng: &mut Rng) -> Matrix3<f64> {
    let (sx, sy, sz) = (rng.range(0.0, 0.02), rng.range(0.0, 0.02), rng.range(0.0, 0.02));
    let d = Matrix3::from_diagonal(&Vector3::new(sy + sz, sx + sz, sx + sy));
    let r = rng.rotation().to_rotation_matrix().into_inner();
    r * d * r.transpose()
}

fn random_chain<const N: usize>(seed: u64) -> Chain<N> {
    let mut rng = Rng::new(seed);
    let joints = std::array::from_fn(|_| {
        let kind = if rng.unit() < 0.7 { JointKind::Revolute } else { JointKind::Prismatic };
        let limits = match kind {
            JointKind::Revolute if rng.unit() < 0.2 => [f64::NEG_INFINITY, f64::INFINITY],
            JointKind::Revolute => [rng.range(-2.8, -0.5), rng.range(0.5, 2.8)],
            JointKind::Prismatic => [rng.range(-0.4, -0.05), rng.range(0.05, 0.4)],
        };
        ChainJoint {
            kind,
            origin: Isometry3::from_parts(Translation3::from(rng.vec3(0.3)), rng.rotation()),
            axis: rng.unit3(),
            body: Inertial { mass: rng.range(0.2, 3.0), com: rng.vec3(0.15), inertia: random_inertia(&mut rng) },
            limits,
            effort: 50.0,
            velocity: 3.0,
            damping: 0.1,
            friction: 0.05,
            // Half the chains carry reflected rotor inertia on their joints.
            armature: if seed % 2 == 1 { rng.range(0.0, 0.2) } else { 0.0 },
        }
    });
    let tip = Isometry3::from_parts(Translation3::from(rng.vec3(0.2)), rng.rotation());
    // Mostly the usual gravity, sometimes tilted.
    let gravity = if seed % 3 == 2 { rng.unit3() * 9.81 } else { Vector3::new(0.0, 0.0, -9.81) };
    Chain::new("random", joints, tip, gravity)
}

/// A state inside the joint range (infinite ranges read as [-pi, pi]).
fn random_q<const N: usize>(chain: &Chain<N>, rng: &mut Rng) -> Vector<N> {
    Vector::<N>::from_fn(|i, _| {
        let [lo, hi] = chain.joints[i].limits;
        if lo.is_finite() {
            rng.range(lo, hi)
        } else {
            rng.range(-std::f64::consts::PI, std::f64::consts::PI)
        }
    })
}

const SEEDS: [u64; 6] = [1, 2, 3, 4, 5, 6];
const STATES: usize = 25;

// ---------------------------------------------------------------------------------------------
// The planar arm as a chain
// ---------------------------------------------------------------------------------------------

/// PlanarArm (MODEL.md 1.5) as a chain: base z up, the arm in the base x-z plane, both axes
/// `-y` (so that a positive angle swings the hanging arm towards `+x`), uniform rods.
fn planar_chain(p: &PlanarArm) -> Chain<2> {
    let rod = |m: f64, l: f64| Inertial {
        mass: m,
        com: Vector3::new(0.0, 0.0, -l / 2.0),
        inertia: Matrix3::from_diagonal(&Vector3::new(m * l * l / 12.0, m * l * l / 12.0, 0.0)),
    };
    let joint = |origin: Isometry3<f64>, body: Inertial, limits: [f64; 2]| ChainJoint {
        kind: JointKind::Revolute,
        origin,
        axis: Vector3::new(0.0, -1.0, 0.0),
        body,
        limits,
        effort: 1.0,
        velocity: 10.0,
        damping: 0.0,
        friction: 0.0,
        armature: 0.0,
    };
    Chain::new(
        "planar-chain",
        [
            joint(Isometry3::identity(), rod(p.m1, p.l1), p.limits[0]),
            joint(Isometry3::translation(0.0, 0.0, -p.l1), rod(p.m2, p.l2), p.limits[1]),
        ],
        Isometry3::translation(0.0, 0.0, -p.l2),
        Vector3::new(0.0, 0.0, -p.gravity),
    )
}

#[test]
fn planar_arm_as_chain_matches_closed_form() {
    let arm = PlanarArm::default();
    let chain = planar_chain(&arm);
    // Task frame: x = base x, y = base z, origin at the hanging tip.
    let r = chain.task.rotation.to_rotation_matrix().into_inner();
    assert_close("task x", &r.column(0).into_owned(), &Vector3::x(), 1e-15, 1.0);
    assert_close("task y", &r.column(1).into_owned(), &Vector3::z(), 1e-15, 1.0);
    assert_close("task origin", &chain.task.translation.vector, &Vector3::new(0.0, 0.0, -0.35), 1e-15, 1.0);
    let mut rng = Rng::new(42);
    let v0 = Robot::potential_energy(&chain, &Vector::<2>::zeros()) - arm.potential_energy(&Vector::<2>::zeros());
    for _ in 0..200 {
        let q = Vector::<2>::new(rng.range(-3.0, 3.0), rng.range(-3.0, 3.0));
        let qd = rng.vector::<2>(4.0);
        let a = Robot::terms(&chain, &q, &qd);
        let b = arm.terms(&q, &qd);
        assert_close("M", &a.mass, &b.mass, 1e-12, 0.0);
        assert_close("C qd", &a.coriolis_qd, &b.coriolis_qd, 1e-12, 1e-300);
        assert_close("g", &a.gravity, &b.gravity, 1e-12, 1e-300);
        assert_close("h", &a.h, &b.h, 1e-12, 1e-300);
        assert_close("J", &a.jacobian, &b.jacobian, 1e-12, 0.0);
        assert_close("Jdot qd", &a.jdot_qd, &b.jdot_qd, 1e-12, 1e-300);
        let dv = Robot::potential_energy(&chain, &q) - arm.potential_energy(&q) - v0;
        assert!(dv.abs() < 1e-12, "potential differs by {dv:e} beyond a constant");
    }
    // The gravity bound: the planar arm's closed form is exact for its default range.
    let ours = chain.max_gravity_torque();
    let theirs = arm.max_gravity_torque();
    assert_close("max gravity torque", &ours, &theirs, 1e-8, 0.0);
}

// ---------------------------------------------------------------------------------------------
// Random chains: every check for every N
// ---------------------------------------------------------------------------------------------

fn check_chain<const N: usize>(seed: u64) {
    let chain = random_chain::<N>(seed);
    let mut rng = Rng::new(seed ^ 0xABCD);
    for _ in 0..STATES {
        let q = random_q(&chain, &mut rng);
        let qd = rng.vector::<N>(2.0);
        let qdd = rng.vector::<N>(3.0);
        let tau = rng.vector::<N>(10.0);
        let ctx = format!("N = {N}, seed {seed}, q = {q:?}");

        // --- Kinematics: J against central differences of the tip pose.
        let h = 1e-6;
        let jac = chain.jacobian(&q);
        let mut jfd = SMatrix::<f64, 6, N>::zeros();
        for k in 0..N {
            let mut dq = Vector::<N>::zeros();
            dq[k] = h;
            let (pp, pm) = (chain.tip_pose(&(q + dq)), chain.tip_pose(&(q - dq)));
            let lin = (pp.translation.vector - pm.translation.vector) / (2.0 * h);
            let ang = (pp.rotation * pm.rotation.inverse()).scaled_axis() / (2.0 * h);
            jfd.fixed_view_mut::<3, 1>(0, k).copy_from(&lin);
            jfd.fixed_view_mut::<3, 1>(3, k).copy_from(&ang);
        }
        assert_close(&format!("J vs FD, {ctx}"), &jac, &jfd, 1e-7, 1e-3);
        assert_close("tip_position", &chain.tip_position(&q), &chain.tip_pose(&q).translation.vector, 1e-15, 1.0);

        // --- Jdot qd against differences of J qd along qd, and against jacobian_dot.
        let jdqd = chain.jdot_qd(&q, &qd);
        let jdqd_fd = (chain.jacobian(&(q + qd * h)) * qd - chain.jacobian(&(q - qd * h)) * qd) / (2.0 * h);
        assert_close(&format!("Jdot qd vs FD, {ctx}"), &jdqd, &jdqd_fd, 1e-6, 1e-2);
        assert_close("jacobian_dot qd", &(chain.jacobian_dot(&q, &qd) * qd), &jdqd, 1e-12, 1e-3);

        // --- Dynamics: RNEA == M qdd + C qd + g.
        let mass = chain.mass_matrix(&q);
        let cqd = chain.coriolis_qd(&q, &qd);
        let g = chain.gravity_torque(&q);
        let tau_id = chain.inverse_dynamics(&q, &qd, &qdd);
        assert_close(&format!("RNEA vs M qdd + C qd + g, {ctx}"), &tau_id, &(mass * qdd + cqd + g), 1e-12, 1e-6);
        assert_close(
            "g = RNEA(q, 0, 0)",
            &g,
            &chain.inverse_dynamics(&q, &Vector::zeros(), &Vector::zeros()),
            1e-12,
            1e-6,
        );

        // --- M symmetric (exactly) and positive definite.
        assert_eq!(mass, mass.transpose(), "M not exactly symmetric, {ctx}");
        let chol = mass.cholesky().unwrap_or_else(|| panic!("M not positive definite, {ctx}"));

        // --- Forward dynamics: both against a direct solve and against each other.
        let want = chol.solve(&(tau - cqd - g));
        let aba = chain.forward_dynamics_aba(&q, &qd, &tau);
        let crba = chain.forward_dynamics_crba(&q, &qd, &tau);
        assert_close(&format!("ABA vs solve, {ctx}"), &aba, &want, 1e-10, 1e-6);
        assert_close(&format!("CRBA vs solve, {ctx}"), &crba, &want, 1e-10, 1e-6);
        assert_close(&format!("ABA vs CRBA, {ctx}"), &aba, &crba, 1e-10, 1e-6);
        assert_close("forward_dynamics", &chain.forward_dynamics(&q, &qd, &tau), &want, 1e-10, 1e-6);
        // And inverse of forward.
        assert_close("RNEA(ABA)", &chain.inverse_dynamics(&q, &qd, &aba), &tau, 1e-9, 1e-3);

        // --- dM/dq exact against central differences of M.
        let partials = chain.mass_partials(&q);
        for (k, dk) in partials.iter().enumerate() {
            let mut dq = Vector::<N>::zeros();
            dq[k] = h;
            let fd = (chain.mass_matrix(&(q + dq)) - chain.mass_matrix(&(q - dq))) / (2.0 * h);
            assert_close(&format!("dM/dq{k} vs FD, {ctx}"), dk, &fd, 1e-6, mass.amax());
            assert_eq!(*dk, dk.transpose(), "dM/dq{k} not symmetric");
        }

        // --- g = dV/dq.
        let gfd = Vector::<N>::from_fn(|k, _| {
            let mut dq = Vector::<N>::zeros();
            dq[k] = h;
            (chain.potential_energy(&(q + dq)) - chain.potential_energy(&(q - dq))) / (2.0 * h)
        });
        assert_close(&format!("g vs dV/dq, {ctx}"), &g, &gfd, 1e-7, 1e-2);

        // --- Christoffel symbols of the exact partials: C qd agrees with RNEA's, Mdot - 2C skew.
        let c = coriolis_matrix(&partials, &qd);
        assert_close(&format!("C(partials) qd vs RNEA, {ctx}"), &(c * qd), &cqd, 1e-10, 1e-6);
        assert_close("coriolis_times_qd", &coriolis_times_qd(&partials, &qd), &cqd, 1e-10, 1e-6);
        let mut mdot = Matrix::<N>::zeros();
        for (k, dk) in partials.iter().enumerate() {
            mdot += dk * qd[k];
        }
        let mdot_fd = (chain.mass_matrix(&(q + qd * h)) - chain.mass_matrix(&(q - qd * h))) / (2.0 * h);
        assert_close("Mdot vs FD", &mdot, &mdot_fd, 1e-6, mass.amax());
        let n = mdot - c * 2.0;
        assert_close(&format!("Mdot - 2C skew, {ctx}"), &(n + n.transpose()), &Matrix::<N>::zeros(), 1e-12, n.amax());

        // --- terms() equals the separate functions.
        let t: ChainTerms<N> = chain.terms(&q, &qd);
        assert_close("terms M", &t.mass, &mass, 1e-14, 0.0);
        assert_close("terms C qd", &t.coriolis_qd, &cqd, 1e-12, 1e-9);
        assert_close("terms g", &t.gravity, &g, 1e-12, 1e-9);
        assert_close("terms p", &t.tip_position, &chain.tip_position(&q), 1e-14, 1e-9);
        assert_close("terms J", &t.jacobian, &jac, 1e-14, 1e-9);
        assert_close("terms Jdot qd", &t.jdot_qd, &jdqd, 1e-12, 1e-9);

        // --- The Robot trait in the task frame.
        let r = chain.task.rotation.to_rotation_matrix().into_inner();
        let p = chain.tip_position(&q);
        let hq = Robot::forward_kinematics(&chain, &q);
        assert_close("task h", &(r * hq + chain.task.translation.vector), &p, 1e-13, 1.0);
        let jt = Robot::jacobian(&chain, &q);
        assert_close("task J", &(r * jt), &jac.fixed_rows::<3>(0).into_owned(), 1e-13, 1e-3);
        let jdt = Robot::jacobian_dot(&chain, &q, &qd);
        assert_close("task Jdot qd", &(r * jdt * qd), &jdqd.fixed_rows::<3>(0).into_owned(), 1e-12, 1e-3);
        let rt = Robot::terms(&chain, &q, &qd);
        let (m2, p2) = chain.mass_and_partials(&q);
        assert_close("trait terms M", &rt.mass, &m2, 1e-14, 0.0);
        assert_close("trait terms C qd", &rt.coriolis_qd, &coriolis_times_qd(&p2, &qd), 1e-10, 1e-6);
        assert_close("trait terms g", &rt.gravity, &Robot::gravity(&chain, &q), 1e-14, 1e-9);
        assert_close("trait terms h", &rt.h, &hq, 1e-12, 1e-3);
        assert_close("trait terms J", &rt.jacobian, &jt, 1e-13, 1e-3);
        assert_close("trait terms Jdot qd", &rt.jdot_qd, &(jdt * qd), 1e-12, 1e-3);
        assert_close(
            "trait Jdot vs FD",
            &jdt,
            &((Robot::jacobian(&chain, &(q + qd * h)) - Robot::jacobian(&chain, &(q - qd * h))) / (2.0 * h)),
            1e-6,
            1e-2,
        );
    }
    // The home posture is the task origin; y is against gravity.
    let h0 = Robot::forward_kinematics(&chain, &Vector::<N>::zeros());
    assert!(h0.norm() < 1e-14, "h(0) = {h0}");
    let y = chain.task.rotation * Vector3::y();
    assert_close("task y", &y, &(-chain.gravity.normalize()), 1e-14, 1.0);
    assert_eq!(Robot::name(&chain), "random");
    let lim = chain.joint_limits();
    for (l, j) in lim.iter().zip(&chain.joints) {
        assert_eq!(*l, j.limits);
    }
}

macro_rules! random_chain_tests {
    ($($name:ident: $n:literal),*) => {$(
        #[test]
        fn $name() {
            for seed in SEEDS {
                check_chain::<$n>(seed);
            }
        }
    )*};
}

random_chain_tests!(random_chain_1: 1, random_chain_2: 2, random_chain_3: 3, random_chain_5: 5, random_chain_6: 6, random_chain_7: 7);

// ---------------------------------------------------------------------------------------------
// The gravity bound
// ---------------------------------------------------------------------------------------------

fn check_gravity_bound<const N: usize>(seed: u64) -> Vector<N> {
    let chain = random_chain::<N>(seed);
    let bound = chain.max_gravity_torque();
    let mut rng = Rng::new(seed ^ 0x5555);
    let mut seen = Vector::<N>::zeros();
    for _ in 0..2000 {
        let q = random_q(&chain, &mut rng);
        let g = chain.gravity_torque(&q);
        for i in 0..N {
            assert!(g[i].abs() <= bound[i], "N = {N} seed {seed}: |g{i}| = {} > bound {}", g[i].abs(), bound[i]);
            seen[i] = seen[i].max(g[i].abs());
        }
    }
    // Not absurd: within a factor of the largest sampled value (the bound is loose but finite).
    for i in 0..N {
        assert!(bound[i].is_finite());
        if seen[i] > 1e-9 {
            assert!(bound[i] < 20.0 * seen[i], "N = {N} seed {seed}: bound {} vs sampled {}", bound[i], seen[i]);
        }
    }
    seen
}

#[test]
fn max_gravity_torque_bounds_sampled_gravity() {
    for seed in SEEDS {
        check_gravity_bound::<1>(seed);
        check_gravity_bound::<2>(seed);
        check_gravity_bound::<3>(seed);
        check_gravity_bound::<5>(seed);
        check_gravity_bound::<6>(seed);
        check_gravity_bound::<7>(seed);
    }
}

#[test]
fn max_gravity_torque_of_a_vertical_first_axis_is_zero() {
    let mut chain = random_chain::<4>(11);
    chain.gravity = Vector3::new(0.0, 0.0, -9.81);
    chain.joints[0].kind = JointKind::Revolute;
    chain.joints[0].origin = Isometry3::translation(0.1, 0.0, 0.3);
    chain.joints[0].axis = Vector3::z();
    let bound = chain.max_gravity_torque();
    assert_eq!(bound[0], 0.0);
    let mut rng = Rng::new(3);
    for _ in 0..200 {
        let q = random_q(&chain, &mut rng);
        assert!(chain.gravity_torque(&q)[0].abs() < 1e-12);
    }
}

// ---------------------------------------------------------------------------------------------
// Inertial
// ---------------------------------------------------------------------------------------------

/// Rotational inertia about the frame's origin.
fn about_origin(b: &Inertial) -> Matrix3<f64> {
    b.inertia + (Matrix3::identity() * b.com.norm_squared() - b.com * b.com.transpose()) * b.mass
}

#[test]
fn inertial_transformed_and_combined() {
    let mut rng = Rng::new(9);
    for _ in 0..50 {
        let a = Inertial { mass: rng.range(0.1, 2.0), com: rng.vec3(0.3), inertia: random_inertia(&mut rng) };
        let b = Inertial { mass: rng.range(0.1, 2.0), com: rng.vec3(0.3), inertia: random_inertia(&mut rng) };
        let pose = Isometry3::from_parts(Translation3::from(rng.vec3(0.5)), rng.rotation());
        // Transformed: the same body; its inertia about its own com rotates, mass is kept.
        let bt = b.transformed(&pose);
        let r = pose.rotation.to_rotation_matrix().into_inner();
        assert_eq!(bt.mass, b.mass);
        assert_close("com", &bt.com, &(r * b.com + pose.translation.vector), 1e-14, 1.0);
        assert_close("inertia", &bt.inertia, &(r * b.inertia * r.transpose()), 1e-14, 1e-3);
        // Round trip.
        let back = bt.transformed(&pose.inverse());
        assert_close("round trip com", &back.com, &b.com, 1e-14, 1.0);
        assert_close("round trip inertia", &back.inertia, &b.inertia, 1e-13, 1e-3);
        // Combined: mass, first moment and inertia about the origin add.
        let c = a.combined(&bt);
        assert!((c.mass - a.mass - bt.mass).abs() < 1e-15);
        assert_close("first moment", &(c.com * c.mass), &(a.com * a.mass + bt.com * bt.mass), 1e-14, 1.0);
        assert_close("about origin", &about_origin(&c), &(about_origin(&a) + about_origin(&bt)), 1e-13, 1e-3);
        assert_close("symmetric", &c.inertia, &c.inertia.transpose(), 1e-15, 1e-3);
        assert_eq!(a.combined(&Inertial::zero()), a);
    }
    assert_eq!(Inertial::zero().combined(&Inertial::zero()), Inertial::zero());
    // Two point masses 1 m apart on x: I_yy = I_zz = m1 m2 / (m1 + m2) d^2 about the com.
    let p = |m: f64, x: f64| Inertial { mass: m, com: Vector3::new(x, 0.0, 0.0), inertia: Matrix3::zeros() };
    let c = p(1.0, 0.0).combined(&p(3.0, 1.0));
    assert_close("point masses com", &c.com, &Vector3::new(0.75, 0.0, 0.0), 1e-15, 1.0);
    assert_close("point masses I", &c.inertia, &Matrix3::from_diagonal(&Vector3::new(0.0, 0.75, 0.75)), 1e-15, 1.0);
}

/// A fixed child merged with `combined`/`transformed` moves like the parent carrying it: the
/// chain whose body 1 carries a merged point mass has the dynamics of a chain whose body 1 is
/// that mass's combination computed another way (about the origin).
#[test]
fn merged_body_changes_dynamics_consistently() {
    let base = random_chain::<3>(21);
    let extra = Inertial {
        mass: 0.7,
        com: Vector3::new(0.02, -0.01, 0.03),
        inertia: Matrix3::from_diagonal(&Vector3::new(1e-3, 2e-3, 2.5e-3)),
    };
    let pose =
        Isometry3::from_parts(Translation3::new(0.1, 0.05, -0.2), UnitQuaternion::from_euler_angles(0.3, -0.2, 0.9));
    let mut merged = base;
    merged.joints[1].body = base.joints[1].body.combined(&extra.transformed(&pose));
    // M of the merged chain = M of the base + the extra body's J^T I J, checked through RNEA's
    // linearity in the inertias: tau_merged - tau_base is the extra body's own inverse dynamics.
    let mut only_extra = base;
    for j in &mut only_extra.joints {
        j.body = Inertial::zero();
        j.armature = 0.0;
    }
    only_extra.joints[1].body = extra.transformed(&pose);
    let mut rng = Rng::new(5);
    for _ in 0..20 {
        let q = random_q(&base, &mut rng);
        let qd = rng.vector::<3>(2.0);
        let qdd = rng.vector::<3>(2.0);
        let lhs = merged.inverse_dynamics(&q, &qd, &qdd);
        let rhs = base.inverse_dynamics(&q, &qd, &qdd) + only_extra.inverse_dynamics(&q, &qd, &qdd);
        assert_close("merged inverse dynamics", &lhs, &rhs, 1e-12, 1e-6);
    }
}

// ---------------------------------------------------------------------------------------------
// Task frame construction
// ---------------------------------------------------------------------------------------------

#[test]
fn task_frame_fallbacks() {
    // Gravity along base x: x would be parallel to y, so base y is used.
    let mut chain = random_chain::<2>(1);
    chain.gravity = Vector3::new(-9.81, 0.0, 0.0);
    let c = chain.with_home(&Vector::<2>::zeros());
    let r = c.task.rotation.to_rotation_matrix().into_inner();
    assert_close("y", &r.column(1).into_owned(), &Vector3::x(), 1e-15, 1.0);
    assert_close("x", &r.column(0).into_owned(), &Vector3::y(), 1e-15, 1.0);
    assert_close("z", &r.column(2).into_owned(), &(-Vector3::z()), 1e-15, 1.0);
    // No gravity: y = base z, x = base x.
    chain.gravity = Vector3::zeros();
    let c = chain.with_home(&Vector::<2>::new(0.3, -0.2));
    let r = c.task.rotation.to_rotation_matrix().into_inner();
    assert_close("y", &r.column(1).into_owned(), &Vector3::z(), 1e-15, 1.0);
    assert_close("x", &r.column(0).into_owned(), &Vector3::x(), 1e-15, 1.0);
    assert_close("origin", &c.task.translation.vector, &c.tip_position(&Vector::<2>::new(0.3, -0.2)), 1e-15, 1.0);
    assert!(Robot::forward_kinematics(&c, &Vector::<2>::new(0.3, -0.2)).norm() < 1e-14);
}

/// The real-time entry points of a 7-joint chain allocate nothing (counted by this binary's
/// allocator, `wave::counting`): what the plant calls per RK4 stage, both forward dynamics, RNEA
/// and the Jacobians, and the `Robot` trait's `terms`.
#[test]
fn a_seven_joint_chain_allocates_nothing() {
    use super::wave::counting;
    let chain = random_chain::<7>(77);
    let mut rng = Rng(0x5eed);
    let states: [(Vector<7>, Vector<7>, Vector<7>); 8] =
        std::array::from_fn(|_| (random_q(&chain, &mut rng), rng.vector::<7>(2.0), rng.vector::<7>(5.0)));
    let probe = counting::count();
    std::hint::black_box(vec![0u8; 16]);
    assert!(counting::count() > probe, "the counter counts");
    let before = counting::count();
    for (q, qd, tau) in &states {
        std::hint::black_box(chain.terms(q, qd));
        std::hint::black_box(Robot::terms(&chain, q, qd));
        std::hint::black_box(chain.forward_dynamics(q, qd, tau));
        std::hint::black_box(chain.forward_dynamics_aba(q, qd, tau));
        std::hint::black_box(chain.forward_dynamics_crba(q, qd, tau));
        std::hint::black_box(chain.inverse_dynamics(q, qd, tau));
        std::hint::black_box(chain.jacobian(q));
        std::hint::black_box(chain.jacobian_dot(q, qd));
        std::hint::black_box(chain.joint_friction());
    }
    assert_eq!(counting::count() - before, 0, "a chain function allocated");
}
