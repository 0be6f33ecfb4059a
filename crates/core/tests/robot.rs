//! Robot models against MODEL.md section 1: the PHANToM's derived coefficients, Property 2.1
//! (bounded, symmetric inertia), Property 2.2 (`Mdot - 2C` skew), the corrected `C32`/`C23`,
//! `g = dV/dq`, `J = dh/dq`, `Jdot qdot`, and the same generic checks for the planar arm.

use super::common;

use common::*;
use proptest::prelude::*;
use teleop_core::math::{Matrix, Vector};
use teleop_core::{Phantom, PlanarArm, Robot};

// ---------------------------------------------------------------------------------------------
// PHANToM: coefficients and closed forms
// ---------------------------------------------------------------------------------------------

#[test]
fn phantom_coefficients_match_model_md() {
    let p = Phantom::default();
    let k = p.coefficients();
    // MODEL.md section 1, "Numerically ...".
    let expected = [
        ("A1", k.a1, 2.832788e-3),
        ("A2", k.a2, 1.131893e-3),
        ("A3", k.a3, -3.912007e-4),
        ("A4", k.a4, 9.122987e-4),
        ("M22", k.m22, 2.426396e-3),
        ("M33", k.m33, 9.318856e-4),
        ("A4/2", k.a4 / 2.0, 4.561494e-4),
    ];
    for (name, got, want) in expected {
        // The published numbers carry 7 significant digits: allow rounding of the last one.
        assert!(rel_diff(got, want) < 2e-6, "{name}: got {got:.9e}, MODEL.md says {want:.9e}");
    }
    // Gravity coefficients carry 5 significant digits in MODEL.md.
    assert!(rel_diff(k.k_g2, -0.016298) < 5e-5, "k_g2 = {:.9e}, MODEL.md says -0.016298", k.k_g2);
    assert!(rel_diff(k.k_g3, -0.073755) < 1e-5, "k_g3 = {:.9e}, MODEL.md says -0.073755", k.k_g3);
}

/// MODEL.md's numeric closed form of `M(q)`.
fn model_md_mass(q: &Vector<3>) -> Matrix<3> {
    let (q2, q3) = (q[1], q[2]);
    let m11 = 2.832788e-3 + 1.131893e-3 * (2.0 * q2).cos() - 3.912007e-4 * (2.0 * q3).cos()
        + 9.122987e-4 * q2.cos() * q3.sin();
    let m23 = -4.561494e-4 * (q2 - q3).sin();
    Matrix::<3>::new(m11, 0.0, 0.0, 0.0, 2.426396e-3, m23, 0.0, m23, 9.318856e-4)
}

fn angle_grid(lo: f64, hi: f64, n: usize) -> impl Iterator<Item = f64> + Clone {
    (0..n).map(move |i| lo + (hi - lo) * i as f64 / (n - 1) as f64)
}

#[test]
fn phantom_mass_and_gravity_match_model_md_numbers() {
    let p = Phantom::default();
    let mut worst = 0.0f64;
    for q1 in angle_grid(-2.0, 2.0, 5) {
        for q2 in angle_grid(-3.2, 3.2, 33) {
            for q3 in angle_grid(-3.2, 3.2, 33) {
                let q = Vector::<3>::new(q1, q2, q3);
                let (m, _) = p.mass_and_partials(&q);
                let want = model_md_mass(&q);
                // Entries are ~1e-3: 1e-6 relative of the matrix scale.
                let err = (m - want).abs().max();
                worst = worst.max(err);
                let g = p.gravity(&q);
                let gw = Vector::<3>::new(0.0, -0.016298 * q2.cos(), -0.073755 * q3.sin());
                assert!((g - gw).abs().max() < 1e-6, "gravity at {q:?}: {g:?} vs MODEL.md {gw:?}");
            }
        }
    }
    assert!(worst < 5.3e-3 * 2e-6, "largest |M - M_MODEL.md| entry = {worst:e}");
}

#[test]
fn phantom_mass_partials_match_finite_differences() {
    let p = Phantom::default();
    for q2 in angle_grid(-3.0, 3.0, 13) {
        for q3 in angle_grid(-3.0, 3.0, 13) {
            let q = Vector::<3>::new(0.3, q2, q3);
            let (_, partials) = p.mass_and_partials(&q);
            let fd = mass_partials_fd(&p, &q, 1e-6);
            for k in 0..3 {
                let err = (partials[k] - fd[k]).abs().max();
                assert!(err < 1e-9, "dM/dq{} at {q:?}: err {err:e}\n{}\nvs fd\n{}", k + 1, partials[k], fd[k]);
            }
        }
    }
}

#[test]
fn phantom_forward_kinematics_closed_form_and_origin() {
    let p = Phantom::default();
    let h0 = p.forward_kinematics(&Vector::<3>::zeros());
    assert!(h0.norm() < 1e-15, "h(0) = {h0:?}, must be the origin");
    let (l1, l2) = (0.215, 0.170);
    for q1 in angle_grid(-1.6, 1.6, 7) {
        for q2 in angle_grid(-1.0, 1.6, 7) {
            for q3 in angle_grid(-0.5, 2.0, 7) {
                let q = Vector::<3>::new(q1, q2, q3);
                let r = l1 * q2.cos() + l2 * q3.sin();
                let want = [q1.sin() * r, l2 - l2 * q3.cos() + l1 * q2.sin(), -l1 + q1.cos() * r];
                let h = p.forward_kinematics(&q);
                for i in 0..3 {
                    assert!((h[i] - want[i]).abs() < 1e-14, "h at {q:?}: {h:?} vs {want:?}");
                }
            }
        }
    }
}

// ---------------------------------------------------------------------------------------------
// Property 2.1
// ---------------------------------------------------------------------------------------------

#[test]
fn phantom_property_2_1_bounded_symmetric_inertia() {
    let p = Phantom::default();
    let (mut lo, mut hi) = (f64::INFINITY, 0.0f64);
    let (mut q_lo, mut q_hi) = (Vector::<3>::zeros(), Vector::<3>::zeros());
    // Joint range is q1 in [-1.57, 1.57], q2 in [-1, 1.57], q3 in [-0.5, 2]; go well beyond.
    for q1 in angle_grid(-3.2, 3.2, 5) {
        for q2 in angle_grid(-3.2, 3.2, 65) {
            for q3 in angle_grid(-3.2, 3.2, 65) {
                let q = Vector::<3>::new(q1, q2, q3);
                let (m, _) = p.mass_and_partials(&q);
                let asym = (m - m.transpose()).abs().max();
                assert!(asym == 0.0, "M not symmetric at {q:?}: {m}");
                let ev = sym_eigenvalues(&m);
                if ev[0] < lo {
                    lo = ev[0];
                    q_lo = q;
                }
                if ev[2] > hi {
                    hi = ev[2];
                    q_hi = q;
                }
            }
        }
    }
    assert!(
        lo >= 8.0e-4 && hi <= 5.3e-3,
        "eigenvalues of M span [{lo:.6e} at {q_lo:?}, {hi:.6e} at {q_hi:?}], MODEL.md says within [8.0e-4, 5.3e-3]"
    );
    // And the bound is not vacuous: the extremes are close to the published ones.
    assert!(lo < 8.5e-4 && hi > 5.0e-3, "eigenvalue span [{lo:.6e}, {hi:.6e}] far from the published [8.0e-4, 5.3e-3]");
}

#[test]
fn phantom_property_2_1_with_hand_mass() {
    // The master's folded inertia M + M_h J^T J (M_h = 0.2) stays symmetric, positive definite
    // and bounded below by lambda_min(M); above by lambda_max(M) + M_h |J|^2.
    let p = Phantom::default();
    let mh = 0.2;
    let mut lo = f64::INFINITY;
    let mut hi = 0.0f64;
    for q1 in angle_grid(-3.2, 3.2, 9) {
        for q2 in angle_grid(-3.2, 3.2, 41) {
            for q3 in angle_grid(-3.2, 3.2, 41) {
                let q = Vector::<3>::new(q1, q2, q3);
                let (m, _) = p.mass_and_partials(&q);
                let j = p.jacobian(&q);
                let mt = m + j.transpose() * j * mh;
                assert!((mt - mt.transpose()).abs().max() < 1e-18, "M + M_h J^T J not symmetric at {q:?}");
                let ev = sym_eigenvalues(&mt);
                let ev_m = sym_eigenvalues(&m);
                assert!(
                    ev[0] >= ev_m[0] * (1.0 - 1e-9),
                    "lambda_min(M + M_h J^T J) = {:e} < lambda_min(M) = {:e} at {q:?}",
                    ev[0],
                    ev_m[0]
                );
                let jn = j.norm_squared(); // >= lambda_max(J^T J)
                assert!(ev[2] <= ev_m[2] + mh * jn + 1e-12, "lambda_max too large at {q:?}");
                lo = lo.min(ev[0]);
                hi = hi.max(ev[2]);
            }
        }
    }
    assert!(lo >= 8.0e-4, "lambda_min(M + M_h J^T J) over the grid = {lo:e} (max {hi:e}), expected >= 8.0e-4");
}

// ---------------------------------------------------------------------------------------------
// Generic checks for any Robot<N>
// ---------------------------------------------------------------------------------------------

/// Property 2.2 and the consistency of `C` with `terms().coriolis_qd`; returns a message on failure.
fn check_skew<const N: usize, R: Robot<N>>(robot: &R, q: &Vector<N>, qd: &Vector<N>) -> Result<(), String> {
    let (m, _) = robot.mass_and_partials(q);
    let c = robot.coriolis_matrix(q, qd);
    let mdot = mdot_fd(robot, q, qd, 1e-6);
    let n = mdot - c * 2.0;
    let skew_err = (n + n.transpose()).abs().max();
    let scale = m.abs().max() * qd.abs().max().max(1e-3);
    if skew_err > 1e-7 * scale {
        return Err(format!(
            "Mdot - 2C not skew at q={q:?} qd={qd:?}: |N + N^T| = {skew_err:e} (scale {scale:e})\n{n}"
        ));
    }
    // Mdot itself: sum_k dM/dq_k qd_k against the finite difference.
    let (_, partials) = robot.mass_and_partials(q);
    let mut mdot_exact = Matrix::<N>::zeros();
    for (k, pk) in partials.iter().enumerate() {
        mdot_exact += pk * qd[k];
    }
    let e = (mdot_exact - mdot).abs().max();
    if e > 1e-7 * scale {
        return Err(format!("sum_k dM/dq_k qd_k differs from the finite difference by {e:e} at q={q:?}"));
    }
    // C + C^T = Mdot (equivalent to the skew property, but exact, with the analytic partials).
    let e2 = (c + c.transpose() - mdot_exact).abs().max();
    if e2 > 1e-14 * scale.max(1e-12) + 1e-18 {
        return Err(format!("C + C^T != Mdot at q={q:?}: {e2:e}"));
    }
    let t = robot.terms(q, qd);
    let cqd = c * qd;
    let e3 = (t.coriolis_qd - cqd).abs().max();
    // Relative to |C| |qd| (C qd can cancel to ~0 while its terms do not).
    if e3 > 1e-12 * c.abs().max() * qd.abs().max() + 1e-20 {
        return Err(format!("terms().coriolis_qd = {:?} but C qd = {cqd:?} at q={q:?} qd={qd:?}", t.coriolis_qd));
    }
    Ok(())
}

/// `g = dV/dq`, `J = dh/dq`, `Jdot qd`, and `terms()` against the individual methods.
fn check_kinematics<const N: usize, R: Robot<N>>(robot: &R, q: &Vector<N>, qd: &Vector<N>) -> Result<(), String> {
    let g = robot.gravity(q);
    let gfd = gravity_fd(robot, q, 1e-6);
    let gscale = g.abs().max().max(1e-3);
    if (g - gfd).abs().max() > 1e-7 * gscale {
        return Err(format!("gravity {g:?} != dV/dq {gfd:?} at {q:?}"));
    }
    let j = robot.jacobian(q);
    let jfd = jacobian_fd(robot, q, 1e-6);
    if (j - jfd).abs().max() > 1e-8 {
        return Err(format!("J != dh/dq at {q:?}:\n{j}\nfd\n{jfd}"));
    }
    let jd = robot.jacobian_dot(q, qd);
    let jdfd = jdot_fd(robot, q, qd, 1e-6);
    let jdscale = qd.abs().max().max(1e-3);
    if (jd - jdfd).abs().max() > 1e-7 * jdscale {
        return Err(format!("Jdot != d/dt J at q={q:?} qd={qd:?}:\n{jd}\nfd\n{jdfd}"));
    }
    let t = robot.terms(q, qd);
    let (m, _) = robot.mass_and_partials(q);
    let jdqd = jd * qd;
    let checks = [
        ("mass", (t.mass - m).abs().max(), m.abs().max()),
        ("gravity", (t.gravity - g).abs().max(), gscale),
        ("h", (t.h - robot.forward_kinematics(q)).abs().max(), 1.0),
        ("jacobian", (t.jacobian - j).abs().max(), 1.0),
        ("jdot_qd vs jacobian_dot * qd", (t.jdot_qd - jdqd).abs().max(), jdqd.abs().max().max(1e-9)),
    ];
    // Jdot qd against the finite difference of J along qd (finite-difference noise ~1e-10 |qd|^2).
    let e_fd = (t.jdot_qd - jdfd * qd).abs().max();
    if e_fd > 1e-7 * jdscale * jdscale {
        return Err(format!(
            "terms().jdot_qd = {:?} but (d/dt J) qd = {:?} at q={q:?} qd={qd:?}",
            t.jdot_qd,
            jdfd * qd
        ));
    }
    for (name, err, scale) in checks {
        if err > 1e-12 * scale {
            return Err(format!("terms().{name} differs by {err:e} (scale {scale:e}) at q={q:?} qd={qd:?}"));
        }
    }
    Ok(())
}

fn check_h_origin<const N: usize, R: Robot<N>>(robot: &R) {
    let h = robot.forward_kinematics(&Vector::<N>::zeros());
    assert!(h.norm() < 1e-15, "{}: h(0) = {h:?}", robot.name());
}

/// `max_gravity_torque` against a dense sampling of the joint range: it must be an upper bound
/// of every sample (the [34] design rule uses it as `gamma`) and not much larger than the dense max.
fn check_max_gravity<const N: usize, R: Robot<N>>(robot: &R, per_joint: usize) {
    let reported = robot.max_gravity_torque();
    let limits = robot.joint_limits();
    let mut dense = Vector::<N>::zeros();
    let total = per_joint.pow(N as u32);
    for idx in 0..total {
        let mut rest = idx;
        let mut q = Vector::<N>::zeros();
        for (j, lim) in limits.iter().enumerate() {
            let s = rest % per_joint;
            rest /= per_joint;
            q[j] = lim[0] + (lim[1] - lim[0]) * s as f64 / (per_joint - 1) as f64;
        }
        let g = robot.gravity(&q);
        for j in 0..N {
            dense[j] = dense[j].max(g[j].abs());
        }
    }
    for j in 0..N {
        assert!(
            dense[j] <= reported[j] * (1.0 + 1e-12) + 1e-15,
            "{}: joint {}: max_gravity_torque = {:.9e} but a dense sampling ({per_joint}/joint) finds {:.9e}",
            robot.name(),
            j + 1,
            reported[j],
            dense[j]
        );
        assert!(
            reported[j] <= dense[j] * (1.0 + 1e-4) + 1e-12,
            "{}: joint {}: max_gravity_torque = {:.9e} exceeds the dense max {:.9e} by more than 1e-4",
            robot.name(),
            j + 1,
            reported[j],
            dense[j]
        );
    }
}

// ---------------------------------------------------------------------------------------------
// PHANToM: Property 2.2 and kinematics
// ---------------------------------------------------------------------------------------------

fn vec3(range: f64) -> impl Strategy<Value = Vector<3>> {
    (-range..range, -range..range, -range..range).prop_map(|(a, b, c)| Vector::<3>::new(a, b, c))
}

fn vec2(range: f64) -> impl Strategy<Value = Vector<2>> {
    (-range..range, -range..range).prop_map(|(a, b)| Vector::<2>::new(a, b))
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 400, ..ProptestConfig::default() })]

    #[test]
    fn phantom_property_2_2_skew(q in vec3(3.5), qd in vec3(8.0)) {
        let p = Phantom::default();
        if let Err(msg) = check_skew(&p, &q, &qd) {
            prop_assert!(false, "{}", msg);
        }
    }

    #[test]
    fn phantom_corrected_coriolis_entries(q in vec3(3.5), qd in vec3(8.0)) {
        let p = Phantom::default();
        let a4 = p.coefficients().a4;
        let c = p.coriolis_matrix(&q, &qd);
        let c23 = (q[1] - q[2]).cos();
        let want32 = -(a4 / 2.0) * c23 * qd[1];
        let want23 = (a4 / 2.0) * c23 * qd[2];
        let tol = 1e-15 + 1e-12 * a4 * qd.abs().max();
        prop_assert!((c[(2, 1)] - want32).abs() <= tol, "C32 = {:e}, want -(A4/2) cos(q2-q3) qd2 = {:e}", c[(2, 1)], want32);
        prop_assert!((c[(1, 2)] - want23).abs() <= tol, "C23 = {:e}, want +(A4/2) cos(q2-q3) qd3 = {:e}", c[(1, 2)], want23);
        // The wrong circulated sign would make these coincide only when the product vanishes.
        prop_assert!(c[(0, 0)].is_finite());
    }

    #[test]
    fn phantom_kinematics_and_gravity(q in vec3(3.5), qd in vec3(8.0)) {
        let p = Phantom::default();
        if let Err(msg) = check_kinematics(&p, &q, &qd) {
            prop_assert!(false, "{}", msg);
        }
    }

    #[test]
    fn planar_property_2_2_skew(q in vec2(3.5), qd in vec2(8.0)) {
        let arm = PlanarArm::default();
        if let Err(msg) = check_skew(&arm, &q, &qd) {
            prop_assert!(false, "{}", msg);
        }
    }

    #[test]
    fn planar_kinematics_and_gravity(q in vec2(3.5), qd in vec2(8.0)) {
        let arm = PlanarArm::default();
        if let Err(msg) = check_kinematics(&arm, &q, &qd) {
            prop_assert!(false, "{}", msg);
        }
    }
}

#[test]
fn phantom_h_at_zero_and_max_gravity() {
    let p = Phantom::default();
    check_h_origin(&p);
    check_max_gravity(&p, 121);
    // The closed form: |k_g2| (q2 = 0 is inside [-1, 1.57]) and |k_g3| (q3 = pi/2 inside [-0.5, 2]).
    let k = p.coefficients();
    let g = p.max_gravity_torque();
    assert_eq!(g[0], 0.0);
    assert!(rel_diff(g[1], k.k_g2.abs()) < 1e-12, "gamma_2 = {:e}", g[1]);
    assert!(rel_diff(g[2], k.k_g3.abs()) < 1e-12, "gamma_3 = {:e}", g[2]);
}

#[test]
fn planar_h_at_zero_and_max_gravity() {
    let arm = PlanarArm::default();
    check_h_origin(&arm);
    check_max_gravity(&arm, 1201);
}

#[test]
fn planar_property_2_1_bounded_symmetric_inertia() {
    let arm = PlanarArm::default();
    let (mut lo, mut hi) = (f64::INFINITY, 0.0f64);
    for q1 in angle_grid(-3.2, 3.2, 9) {
        for q2 in angle_grid(-3.2, 3.2, 361) {
            let q = Vector::<2>::new(q1, q2);
            let (m, _) = arm.mass_and_partials(&q);
            assert!((m - m.transpose()).abs().max() == 0.0, "M not symmetric at {q:?}");
            let ev = sym_eigenvalues(&m);
            lo = lo.min(ev[0]);
            hi = hi.max(ev[1]);
        }
    }
    // A two-link arm's M is positive definite for all q (det > 0 even at full extension).
    assert!(lo > 0.0 && hi.is_finite(), "planar eigenvalues span [{lo:e}, {hi:e}]");
    // M depends only on q2; its trace bound: lambda_max <= trace at q2 = 0.
    let (m0, _) = arm.mass_and_partials(&Vector::<2>::zeros());
    assert!(hi <= m0.trace() * (1.0 + 1e-12), "lambda_max {hi:e} > trace at q2=0 {:e}", m0.trace());
}

#[test]
fn planar_mass_partials_match_finite_differences() {
    let arm = PlanarArm::default();
    for q1 in angle_grid(-3.0, 3.0, 7) {
        for q2 in angle_grid(-3.0, 3.0, 25) {
            let q = Vector::<2>::new(q1, q2);
            let (_, partials) = arm.mass_and_partials(&q);
            let fd = mass_partials_fd(&arm, &q, 1e-6);
            for k in 0..2 {
                let err = (partials[k] - fd[k]).abs().max();
                assert!(err < 1e-10, "planar dM/dq{} at {q:?}: err {err:e}", k + 1);
            }
        }
    }
}

#[test]
fn default_trait_terms_agree_with_phantom_override() {
    // A wrapper that only forwards the required methods, so it uses the trait's default terms().
    struct Plain(Phantom);
    impl Robot<3> for Plain {
        fn name(&self) -> &'static str {
            "plain"
        }
        fn mass_and_partials(&self, q: &Vector<3>) -> (Matrix<3>, [Matrix<3>; 3]) {
            self.0.mass_and_partials(q)
        }
        fn gravity(&self, q: &Vector<3>) -> Vector<3> {
            self.0.gravity(q)
        }
        fn potential_energy(&self, q: &Vector<3>) -> f64 {
            self.0.potential_energy(q)
        }
        fn forward_kinematics(&self, q: &Vector<3>) -> teleop_core::math::Vector3<f64> {
            self.0.forward_kinematics(q)
        }
        fn jacobian(&self, q: &Vector<3>) -> teleop_core::math::Jacobian<3> {
            self.0.jacobian(q)
        }
        fn jacobian_dot(&self, q: &Vector<3>, qd: &Vector<3>) -> teleop_core::math::Jacobian<3> {
            self.0.jacobian_dot(q, qd)
        }
        fn joint_limits(&self) -> [[f64; 2]; 3] {
            self.0.joint_limits()
        }
    }
    let p = Phantom::default();
    let plain = Plain(p);
    // The default grid-sampled max gravity agrees with the closed form to the grid's accuracy.
    let g_grid = plain.max_gravity_torque();
    let g_closed = p.max_gravity_torque();
    for j in 0..3 {
        assert!(g_grid[j] <= g_closed[j] * (1.0 + 1e-12), "grid max exceeds closed form at joint {}", j + 1);
        assert!(g_grid[j] >= g_closed[j] * (1.0 - 1e-3), "grid max {:e} vs closed {:e}", g_grid[j], g_closed[j]);
    }
    for q2 in angle_grid(-3.0, 3.0, 9) {
        for q3 in angle_grid(-3.0, 3.0, 9) {
            let q = Vector::<3>::new(0.7, q2, q3);
            let qd = Vector::<3>::new(1.3, -2.1, 0.8);
            let a = p.terms(&q, &qd);
            let b = plain.terms(&q, &qd);
            assert!((a.mass - b.mass).abs().max() < 1e-18);
            assert!((a.coriolis_qd - b.coriolis_qd).abs().max() < 1e-15);
            assert!((a.gravity - b.gravity).abs().max() < 1e-15);
            assert!((a.h - b.h).abs().max() < 1e-15);
            assert!((a.jacobian - b.jacobian).abs().max() < 1e-15);
            assert!((a.jdot_qd - b.jdot_qd).abs().max() < 1e-14);
        }
    }
}
