//! The side plant (MODEL.md sections 1, 2, 7): energy conservation of the unforced frictionless
//! plant (with and without the hand spring and the payload), dissipation by friction and payload
//! damping, the power balance under a constant torque, and the accelerations against an
//! independent assembly of the equations of motion (including the 4x4 payload system).

use teleop_core::math::Vector;
use teleop_core::plant::{Exogenous, Friction, Impedance, Payload, PlantConfig, Sine, Stops, Wall};
use teleop_core::{Phantom, PlanarArm, Plant, PlantState, Robot};

const DT: f64 = 0.002;

const NO_FRICTION: Friction = Friction { viscous: 0.0, coulomb: 0.0, slope: 0.0 };
const MODEL_FRICTION: Friction = Friction { viscous: 5e-4, coulomb: 0.01, slope: 10.0 };
const SPRING_HAND: Impedance = Impedance { mass_kg: 0.2, damping_ns_per_m: 0.0, stiffness_n_per_m: 50.0 };
const MASSLESS_SPRING: Impedance = Impedance { mass_kg: 0.0, damping_ns_per_m: 0.0, stiffness_n_per_m: 50.0 };
const PAYLOAD: Payload = Payload { mass_kg: 0.04, length_m: 0.06, damping: 0.0 };

fn config<const N: usize>(
    impedance: Option<Impedance>,
    payload: Option<Payload>,
    friction: Friction,
) -> PlantConfig<N> {
    PlantConfig {
        impedance,
        exogenous: Exogenous::None,
        friction,
        stops: None,
        wall: None,
        payload,
        gravity: 9.81,
        substeps: 4,
    }
}

fn phantom_start(payload: bool) -> PlantState<3> {
    PlantState {
        q: Vector::<3>::new(0.3, 0.4, 0.6),
        qd: Vector::<3>::new(1.5, -2.0, 2.5),
        phi: if payload { 0.4 } else { 0.0 },
        phid: if payload { -1.5 } else { 0.0 },
    }
}

/// Runs `steps` ticks with `tau` held; returns the energy after each tick (index 0 = initial).
fn run_energy<const N: usize, R: Robot<N>>(plant: &mut Plant<N, R>, steps: usize, tau: &Vector<N>) -> Vec<f64> {
    let mut out = Vec::with_capacity(steps + 1);
    out.push(plant.energy());
    for k in 0..steps {
        plant.step(k as f64 * DT, tau, DT).unwrap_or_else(|e| panic!("plant failed at tick {k}: {e}"));
        out.push(plant.energy());
    }
    out
}

/// The energy scale for relative drift: the largest kinetic energy along the run (the energy
/// that is actually exchanged with the potentials), computed from the state independently.
fn kinetic<const N: usize, R: Robot<N>>(plant: &Plant<N, R>) -> f64 {
    let s = &plant.state;
    let t = plant.robot.terms(&s.q, &s.qd);
    let mut k = 0.5 * s.qd.dot(&(t.mass * s.qd));
    let xd = t.jacobian * s.qd;
    if let Some(imp) = &plant.config.impedance {
        k += 0.5 * imp.mass_kg * xd.norm_squared();
    }
    if let Some(p) = &plant.config.payload {
        let v = xd + teleop_core::math::Vector3::new(s.phi.cos(), s.phi.sin(), 0.0) * (p.length_m * s.phid);
        k += 0.5 * p.mass_kg * v.norm_squared();
    }
    k
}

fn assert_conserved<const N: usize, R: Robot<N> + Clone>(
    label: &str,
    robot: R,
    cfg: PlantConfig<N>,
    s0: PlantState<N>,
) {
    assert_conserved_for(label, robot, cfg, s0, 5000);
}

fn assert_conserved_for<const N: usize, R: Robot<N> + Clone>(
    label: &str,
    robot: R,
    cfg: PlantConfig<N>,
    s0: PlantState<N>,
    ticks: usize,
) {
    let mut plant = Plant::new(robot, cfg, s0);
    let e0 = plant.energy();
    let mut scale = kinetic(&plant);
    let mut worst = 0.0f64;
    let mut worst_k = 0;
    let zero = Vector::<N>::zeros();
    for k in 0..ticks {
        plant.step(k as f64 * DT, &zero, DT).unwrap_or_else(|e| panic!("{label}: plant failed at tick {k}: {e}"));
        let d = (plant.energy() - e0).abs();
        if d > worst {
            worst = d;
            worst_k = k + 1;
        }
        scale = scale.max(kinetic(&plant));
    }
    assert!(scale > 1e-4, "{label}: the run exchanges almost no energy (max kinetic {scale:e}), the test is vacuous");
    assert!(
        worst <= 1e-6 * scale,
        "{label}: energy drift {worst:e} J at tick {worst_k} of {ticks}, scale (max kinetic energy) {scale:e} J, \
         relative {:e} > 1e-6 (E0 = {e0:e})",
        worst / scale
    );
}

#[test]
fn energy_conserved_bare_phantom() {
    assert_conserved("bare", Phantom::default(), config(None, None, NO_FRICTION), phantom_start(false));
}

#[test]
fn energy_conserved_phantom_with_hand_spring() {
    assert_conserved_for(
        "hand spring",
        Phantom::default(),
        config(Some(SPRING_HAND), None, NO_FRICTION),
        phantom_start(false),
        2500,
    );
    assert_conserved_for(
        "massless spring",
        Phantom::default(),
        config(Some(MASSLESS_SPRING), None, NO_FRICTION),
        phantom_start(false),
        1000,
    );
}

#[test]
fn energy_conserved_phantom_with_payload() {
    assert_conserved("payload", Phantom::default(), config(None, Some(PAYLOAD), NO_FRICTION), phantom_start(true));
}

#[test]
fn energy_conserved_phantom_with_spring_and_payload() {
    assert_conserved(
        "spring + payload",
        Phantom::default(),
        config(Some(SPRING_HAND), Some(PAYLOAD), NO_FRICTION),
        phantom_start(true),
    );
}

#[test]
fn energy_conserved_planar_arm() {
    let s0 = PlantState { q: Vector::<2>::new(0.5, -0.7), qd: Vector::<2>::new(2.0, -3.0), phi: 0.3, phid: 1.0 };
    let bare = PlantState { phi: 0.0, phid: 0.0, ..s0 };
    assert_conserved_for("planar", PlanarArm::default(), config(None, None, NO_FRICTION), bare, 2500);
    assert_conserved_for("planar + payload", PlanarArm::default(), config(None, Some(PAYLOAD), NO_FRICTION), s0, 2500);
}

/// Energy must not rise by more than integration noise in any tick, and must fall overall.
fn assert_dissipates<const N: usize, R: Robot<N> + Clone>(
    label: &str,
    robot: R,
    cfg: PlantConfig<N>,
    s0: PlantState<N>,
) {
    let mut plant = Plant::new(robot, cfg, s0);
    let scale = kinetic(&plant);
    let zero = Vector::<N>::zeros();
    let e = run_energy(&mut plant, 1000, &zero);
    for k in 1..e.len() {
        assert!(
            e[k] <= e[k - 1] + 1e-10 * scale,
            "{label}: energy rose in tick {k}: {:.12e} -> {:.12e} (scale {scale:e})",
            e[k - 1],
            e[k]
        );
    }
    let lost = e[0] - e[e.len() - 1];
    assert!(lost > 0.05 * scale, "{label}: only {lost:e} J dissipated in 2 s (initial kinetic {scale:e} J)");
}

#[test]
fn friction_dissipates_energy_monotonically() {
    assert_dissipates("friction", Phantom::default(), config(None, None, MODEL_FRICTION), phantom_start(false));
    assert_dissipates(
        "friction + spring + payload",
        Phantom::default(),
        config(Some(SPRING_HAND), Some(PAYLOAD), MODEL_FRICTION),
        phantom_start(true),
    );
}

#[test]
fn payload_damping_dissipates_energy() {
    let damped = Payload { damping: 2e-4, ..PAYLOAD };
    assert_dissipates(
        "payload damping",
        Phantom::default(),
        config(None, Some(damped), NO_FRICTION),
        phantom_start(true),
    );
}

#[test]
fn hand_damping_dissipates_energy() {
    let hand = Impedance { damping_ns_per_m: 6.0, ..SPRING_HAND };
    assert_dissipates("hand damping", Phantom::default(), config(Some(hand), None, NO_FRICTION), phantom_start(false));
}

#[test]
fn power_balance_under_constant_torque() {
    // dE/dt = tau . qdot for the frictionless plant, so over any interval with tau held,
    // E(t1) - E(t0) = tau . (q(t1) - q(t0)).
    let tau = Vector::<3>::new(0.05, -0.12, 0.15);
    for (label, cfg, payload) in [
        ("bare", config::<3>(None, None, NO_FRICTION), false),
        ("spring + payload", config::<3>(Some(SPRING_HAND), Some(PAYLOAD), NO_FRICTION), true),
    ] {
        let mut plant = Plant::new(Phantom::default(), cfg, phantom_start(payload));
        let scale = kinetic(&plant);
        // One short tick.
        let (e0, q0) = (plant.energy(), plant.state.q);
        plant.step(0.0, &tau, DT).unwrap();
        let (e1, q1) = (plant.energy(), plant.state.q);
        let work = tau.dot(&(q1 - q0));
        assert!(work.abs() > 1e-5, "{label}: vacuous: work {work:e}");
        assert!(
            (e1 - e0 - work).abs() <= 1e-9 * scale + 1e-6 * work.abs(),
            "{label}: one tick: dE = {:e}, tau.dq = {work:e}",
            e1 - e0
        );
        // And over 125 ticks (0.25 s): the torque spins the arm up, so the scale is the largest
        // kinetic energy reached.
        let (e0, q0) = (plant.energy(), plant.state.q);
        let mut scale = scale;
        for k in 1..=125 {
            plant.step(k as f64 * DT, &tau, DT).unwrap();
            scale = scale.max(kinetic(&plant));
        }
        let work = tau.dot(&(plant.state.q - q0));
        let de = plant.energy() - e0;
        assert!(work.abs() > 1e-3, "{label}: vacuous: work over 0.25 s {work:e}");
        assert!((de - work).abs() <= 1e-6 * scale, "{label}: 0.25 s: dE = {de:e}, tau.dq = {work:e} (scale {scale:e})");
    }
}

/// `M qdd + C qd + g = tau` (and the folded hand impedance) assembled here from the robot terms.
#[test]
fn acceleration_matches_independent_assembly() {
    let robot = Phantom::default();
    let hand = Impedance { mass_kg: 0.2, damping_ns_per_m: 6.0, stiffness_n_per_m: 50.0 };
    let cfg = PlantConfig { impedance: Some(hand), ..config::<3>(None, None, MODEL_FRICTION) };
    let tau = Vector::<3>::new(0.1, -0.05, 0.02);
    for (i, q2) in [-0.8, 0.0, 0.9, 1.4].into_iter().enumerate() {
        let s = PlantState {
            q: Vector::<3>::new(0.2 * i as f64 - 0.3, q2, 1.1 - 0.4 * i as f64),
            qd: Vector::<3>::new(0.7, -1.2, 0.4 * i as f64),
            phi: 0.0,
            phid: 0.0,
        };
        let plant = Plant::new(robot, cfg, s);
        let qdd = plant.acceleration(0.0, &tau).unwrap();
        let t = robot.terms(&s.q, &s.qd);
        let c = robot.coriolis_matrix(&s.q, &s.qd);
        let j = t.jacobian;
        let fric = s.qd.map(|v| 5e-4 * v + 0.01 * (10.0 * v).tanh());
        let mass = t.mass + j.transpose() * j * 0.2;
        let jdot = robot.jacobian_dot(&s.q, &s.qd);
        let force = c * s.qd + t.gravity + j.transpose() * (jdot * s.qd * 0.2 + j * s.qd * 6.0 + t.h * 50.0);
        let rhs = tau - fric - force;
        let want = mass.lu().solve(&rhs).unwrap();
        let err = (qdd - want).abs().max();
        assert!(err <= 1e-9 * want.abs().max().max(1.0), "qdd {qdd:?} vs {want:?} at {s:?}");
    }
}

/// The payload's 4x4 system of MODEL.md section 2, solved directly (LU), against the plant.
#[test]
fn payload_acceleration_matches_4x4_system() {
    let robot = Phantom::default();
    let p = Payload { mass_kg: 0.04, length_m: 0.06, damping: 2e-4 };
    let cfg = config::<3>(None, Some(p), MODEL_FRICTION);
    let tau = Vector::<3>::new(-0.03, 0.08, 0.11);
    for i in 0..6 {
        let x = i as f64;
        let s = PlantState {
            q: Vector::<3>::new(0.1 * x - 0.2, 0.3 - 0.2 * x, 0.25 * x - 0.3),
            qd: Vector::<3>::new(0.5 - 0.2 * x, 1.3, -0.6 + 0.1 * x),
            phi: 0.5 * x - 1.2,
            phid: 2.0 - 0.7 * x,
        };
        let mut plant = Plant::new(robot, cfg, s);
        let qdd = plant.acceleration(0.0, &tau).unwrap();

        let t = robot.terms(&s.q, &s.qd);
        let j = t.jacobian;
        let (m, l, g) = (p.mass_kg, p.length_m, 9.81);
        let u = teleop_core::math::Vector3::new(s.phi.sin(), -s.phi.cos(), 0.0);
        let up = teleop_core::math::Vector3::new(s.phi.cos(), s.phi.sin(), 0.0);
        let ey = teleop_core::math::Vector3::new(0.0, 1.0, 0.0);
        let fric = s.qd.map(|v| 5e-4 * v + 0.01 * (10.0 * v).tanh());
        let rhs = tau - fric - t.coriolis_qd - t.gravity;
        let mut a = nalgebra::SMatrix::<f64, 4, 4>::zeros();
        let top = t.mass + j.transpose() * j * m;
        let b = j.transpose() * up * (m * l);
        for r in 0..3 {
            for c in 0..3 {
                a[(r, c)] = top[(r, c)];
            }
            a[(r, 3)] = b[r];
            a[(3, r)] = b[r];
        }
        a[(3, 3)] = m * l * l;
        let r1 = rhs - j.transpose() * (t.jdot_qd - u * (l * s.phid * s.phid)) * m - j.transpose() * ey * (m * g);
        let r2 = -m * l * up.dot(&t.jdot_qd) - m * g * l * s.phi.sin() - p.damping * s.phid;
        let rhs4 = nalgebra::SVector::<f64, 4>::new(r1[0], r1[1], r1[2], r2);
        let sol = a.lu().solve(&rhs4).unwrap();
        let want = Vector::<3>::new(sol[0], sol[1], sol[2]);
        let err = (qdd - want).abs().max();
        assert!(err <= 1e-9 * want.abs().max().max(1.0), "case {i}: qdd {qdd:?} vs 4x4 solve {want:?}");

        // phiddot: check through a tiny step, phid(h) - phid(0) ~ h phidd.
        let h = 1e-6;
        plant.config.substeps = 1;
        plant.step(0.0, &tau, h).unwrap();
        let phidd_fd = (plant.state.phid - s.phid) / h;
        assert!(
            (phidd_fd - sol[3]).abs() <= 1e-3 * sol[3].abs().max(1.0),
            "case {i}: phidd from a tiny step {phidd_fd:e} vs 4x4 solve {:e}",
            sol[3]
        );
    }
}

#[test]
fn stops_wall_and_exogenous_torques() {
    let robot = Phantom::default();
    let base = config::<3>(None, None, NO_FRICTION);
    let stops = Stops { limits: [[-1.57, 1.57], [-1.0, 1.57], [-0.5, 2.0]], stiffness: 10.0, damping: 0.1 };
    let tau = Vector::<3>::zeros();
    // Beyond q1's upper stop moving further in, beyond q3's lower stop moving out, q2 inside.
    let s =
        PlantState { q: Vector::<3>::new(1.67, 0.2, -0.6), qd: Vector::<3>::new(0.5, 0.3, 0.4), phi: 0.0, phid: 0.0 };
    let free = Plant::new(robot, base, s).acceleration(0.0, &tau).unwrap();
    let stopped = Plant::new(robot, PlantConfig { stops: Some(stops), ..base }, s).acceleration(0.0, &tau).unwrap();
    let (m, _) = robot.mass_and_partials(&s.q);
    // joint 1: -10 (1.67 - 1.57) - 0.1 * 0.5; joint 3: -10 (-0.6 + 0.5), no damping (moving out).
    let f = Vector::<3>::new(-10.0 * (1.67 - 1.57) - 0.1 * 0.5, 0.0, -10.0 * (-0.6 + 0.5));
    let want = m.lu().solve(&f).unwrap();
    assert!(((stopped - free) - want).abs().max() < 1e-9, "stop forces: {:?} vs {want:?}", stopped - free);

    // Wall at q1 = 0.1.
    let wall = Wall { joint: 0, position_rad: 0.1, stiffness: 10.0, damping: 0.1 };
    let s = PlantState { q: Vector::<3>::new(0.15, 0.2, 0.3), qd: Vector::<3>::new(-0.2, 0.0, 0.0), ..s };
    let free = Plant::new(robot, base, s).acceleration(0.0, &tau).unwrap();
    let walled = Plant::new(robot, PlantConfig { wall: Some(wall), ..base }, s).acceleration(0.0, &tau).unwrap();
    let (m, _) = robot.mass_and_partials(&s.q);
    let want = m.lu().solve(&Vector::<3>::new(-10.0 * 0.05, 0.0, 0.0)).unwrap();
    assert!(((walled - free) - want).abs().max() < 1e-9, "wall force (moving out, no damping)");

    // Joint-torque exogenous input of Section V-B and the intended point through the hand.
    let w = [
        Sine { amplitude: 0.22, omega_rad_s: 0.5, phase_rad: 0.0 },
        Sine { amplitude: 0.2, omega_rad_s: 0.35, phase_rad: 0.0 },
        Sine { amplitude: 0.6, omega_rad_s: 0.8, phase_rad: 0.0 },
    ];
    // Checked through the dynamics: the acceleration with the input minus the one without it is
    // M^-1 (J^T f*) (with the hand's folded inertia for the intended point).
    let plant = Plant::new(robot, PlantConfig { exogenous: Exogenous::JointTorque(w), ..base }, s);
    let unforced = Plant::new(robot, base, s);
    let terms = robot.terms(&s.q, &s.qd);
    for t in [0.0f64, 1.3, 7.7] {
        let got = plant.acceleration(t, &tau).unwrap() - unforced.acceleration(t, &tau).unwrap();
        let torque = Vector::<3>::new(0.22 * (0.5 * t).sin(), 0.2 * (0.35 * t).sin(), 0.6 * (0.8 * t).sin());
        let want = terms.mass.lu().solve(&torque).unwrap();
        assert!(
            (got - want).abs().max() < 1e-9 * want.abs().max().max(1.0),
            "joint torque at {t}: {got:?} vs {want:?}"
        );
    }
    let xd = [
        Sine { amplitude: 0.05, omega_rad_s: 0.6, phase_rad: 0.0 },
        Sine { amplitude: 0.03, omega_rad_s: 1.0, phase_rad: 0.0 },
        Sine { amplitude: 0.03, omega_rad_s: 0.8, phase_rad: 0.5 },
    ];
    let hand = Impedance { mass_kg: 0.2, damping_ns_per_m: 6.0, stiffness_n_per_m: 50.0 };
    let plant =
        Plant::new(robot, PlantConfig { impedance: Some(hand), exogenous: Exogenous::IntendedPoint(xd), ..base }, s);
    let unforced = Plant::new(robot, PlantConfig { impedance: Some(hand), ..base }, s);
    let folded = terms.mass + terms.jacobian.transpose() * terms.jacobian * 0.2;
    for t in [0.0f64, 2.1, 9.4] {
        let x = teleop_core::math::Vector3::new(0.05 * (0.6 * t).sin(), 0.03 * t.sin(), 0.03 * (0.8 * t + 0.5).sin());
        let v = teleop_core::math::Vector3::new(0.03 * (0.6 * t).cos(), 0.03 * t.cos(), 0.024 * (0.8 * t + 0.5).cos());
        let torque = terms.jacobian.transpose() * (x * 50.0 + v * 6.0);
        let want = folded.lu().solve(&torque).unwrap();
        let got = plant.acceleration(t, &tau).unwrap() - unforced.acceleration(t, &tau).unwrap();
        assert!(
            (got - want).abs().max() < 1e-9 * want.abs().max().max(1.0),
            "intended point at {t}: {got:?} vs {want:?}"
        );
    }
}

#[test]
fn rk4_is_fourth_order() {
    // Halving the sub-step must shrink the half-second error by ~16 (order 4), against a fine run.
    let robot = Phantom::default();
    let cfg = config::<3>(Some(SPRING_HAND), Some(PAYLOAD), NO_FRICTION);
    let s0 = phantom_start(true);
    let tau = Vector::<3>::new(0.02, -0.01, 0.03);
    let run = |substeps: u32| {
        let mut p = Plant::new(robot, PlantConfig { substeps, ..cfg }, s0);
        for k in 0..250 {
            p.step(k as f64 * DT, &tau, DT).unwrap();
        }
        p.state
    };
    let reference = run(16);
    let err = |s: PlantState<3>| (s.q - reference.q).abs().max().max((s.qd - reference.qd).abs().max());
    let (e1, e2) = (err(run(1)), err(run(2)));
    let ratio = e1 / e2;
    assert!(e1 > 0.0 && (10.0..24.0).contains(&ratio), "error ratio for halving the step: {ratio} ({e1:e} / {e2:e})");
}

#[test]
fn energy_function_matches_independent_formula() {
    // E = 1/2 qd^T M qd + V(q) + 1/2 M_h |J qd|^2 + 1/2 K_h |h|^2
    //     + 1/2 m_p |J qd + l_p u' phid|^2 + m_p g (h_y - l_p cos phi).
    let robot = Phantom::default();
    let cfg = config::<3>(Some(SPRING_HAND), Some(PAYLOAD), NO_FRICTION);
    for i in 0..20 {
        let x = i as f64 * 0.37;
        let s = PlantState {
            q: Vector::<3>::new(x.sin(), (1.3 * x).cos(), 0.5 * x - 1.0),
            qd: Vector::<3>::new(1.0 - 0.1 * x, (2.0 * x).sin() * 3.0, 0.7),
            phi: x - 2.0,
            phid: (0.5 * x).cos() * 4.0,
        };
        let plant = Plant::new(robot, cfg, s);
        let t = robot.terms(&s.q, &s.qd);
        let xd = t.jacobian * s.qd;
        let pv = xd + teleop_core::math::Vector3::new(s.phi.cos(), s.phi.sin(), 0.0) * (0.06 * s.phid);
        let want = 0.5 * s.qd.dot(&(t.mass * s.qd))
            + robot.potential_energy(&s.q)
            + 0.5 * 0.2 * xd.norm_squared()
            + 0.5 * 50.0 * t.h.norm_squared()
            + 0.5 * 0.04 * pv.norm_squared()
            + 0.04 * 9.81 * (t.h[1] - 0.06 * s.phi.cos());
        let got = plant.energy();
        assert!((got - want).abs() <= 1e-12 * want.abs().max(1e-3), "energy {got:e} vs {want:e} at {s:?}");
        // The payload's potential: the bob height is h_y - l cos(phi) (phi = 0 hangs straight down).
        let bob = t.h + teleop_core::math::Vector3::new(s.phi.sin(), -s.phi.cos(), 0.0) * 0.06;
        assert!((bob[1] - (t.h[1] - 0.06 * s.phi.cos())).abs() < 1e-15);
    }
}
