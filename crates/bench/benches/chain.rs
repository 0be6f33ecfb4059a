//! The generic serial chain (`teleop_core::chain`): forward dynamics by ABA and by CRBA +
//! Cholesky at 3, 6 and 7 joints, `terms()` and RNEA at 7 joints, on fixed arm-like chains.
//! (That they allocate nothing is a test of the core, `tests/chain.rs`.)
//! Run: `cargo bench -p teleop-bench --bench chain -- --warm-up-time 1 --measurement-time 3`.
//! Medians when written (shared 2-core AMD EPYC): forward dynamics ABA 363 / 775 / 835 ns and
//! CRBA + Cholesky 301 / 594 / 755 ns at 3 / 6 / 7 joints; `terms()` 747 ns, RNEA 562 ns at 7.

use std::hint::black_box;

use criterion::{criterion_group, criterion_main, Criterion};
use nalgebra::{Isometry3, Matrix3, Translation3, UnitQuaternion, Vector3};
use teleop_core::plant::{Exogenous, Friction, Plant, PlantConfig, PlantState};
use teleop_core::{Chain, ChainJoint, Inertial, JointKind, Vector};

/// One link of the table: origin translation, origin roll about x, mass, centre of mass,
/// principal moments of inertia.
type Link = ([f64; 3], f64, f64, [f64; 3], [f64; 3]);

/// A Panda-like arm: alternating z / y axes (joint frames turned by +-90 degrees about x as in
/// the Panda's DH table), links of about 0.3 m, masses from 4 kg at the shoulder to 0.5 kg at the
/// wrist, all revolute, the tip 0.1 m beyond the last joint. The first `N` joints of it.
fn arm<const N: usize>() -> Chain<N> {
    const H: f64 = std::f64::consts::FRAC_PI_2;
    let table: [Link; 7] = [
        ([0.0, 0.0, 0.333], 0.0, 4.0, [0.0, -0.03, -0.07], [0.70e-1, 0.70e-1, 0.9e-2]),
        ([0.0, 0.0, 0.0], -H, 3.5, [0.0, -0.07, 0.03], [0.30e-1, 0.28e-1, 0.8e-2]),
        ([0.0, -0.316, 0.0], H, 3.0, [0.04, 0.02, -0.05], [0.25e-1, 0.24e-1, 0.6e-2]),
        ([0.0825, 0.0, 0.0], H, 2.5, [-0.04, 0.04, 0.03], [0.20e-1, 0.19e-1, 0.5e-2]),
        ([-0.0825, 0.384, 0.0], -H, 2.0, [0.0, 0.04, -0.11], [0.30e-1, 0.28e-1, 0.4e-2]),
        ([0.0, 0.0, 0.0], H, 1.5, [0.05, -0.01, 0.01], [0.4e-2, 0.4e-2, 0.2e-2]),
        ([0.088, 0.0, 0.0], H, 0.5, [0.01, 0.0, 0.08], [0.1e-2, 0.1e-2, 0.5e-3]),
    ];
    let joints = std::array::from_fn(|i| {
        let (t, roll, mass, com, moments) = table[i];
        ChainJoint {
            kind: JointKind::Revolute,
            origin: Isometry3::from_parts(
                Translation3::new(t[0], t[1], t[2]),
                UnitQuaternion::from_euler_angles(roll, 0.0, 0.0),
            ),
            axis: Vector3::z(),
            body: Inertial { mass, com: Vector3::from(com), inertia: Matrix3::from_diagonal(&Vector3::from(moments)) },
            limits: [-2.8, 2.8],
            effort: 87.0,
            velocity: 2.1,
            damping: 0.0,
            friction: 0.0,
            armature: 0.0,
        }
    });
    Chain::new("panda-like", joints, Isometry3::translation(0.0, 0.0, 0.107), Vector3::new(0.0, 0.0, -9.81))
}

fn state<const N: usize>(k: usize) -> (Vector<N>, Vector<N>, Vector<N>) {
    let t = k as f64 * 0.002;
    (
        Vector::<N>::from_fn(|i, _| 0.3 * (t + i as f64).sin()),
        Vector::<N>::from_fn(|i, _| 0.5 * (t * 1.3 + i as f64).cos()),
        Vector::<N>::from_fn(|i, _| 2.0 - 0.4 * i as f64),
    )
}

/// 1000 states along a smooth path, made before measuring (the trigonometry of making them
/// would otherwise be a good part of what is measured).
fn states<const N: usize>() -> Vec<(Vector<N>, Vector<N>, Vector<N>)> {
    (0..1000).map(state::<N>).collect()
}

fn forward_dynamics_at<const N: usize>(c: &mut Criterion) {
    let chain = arm::<N>();
    let xs = states::<N>();
    let mut group = c.benchmark_group(format!("chain forward dynamics, {N} joints"));
    let mut k = 0usize;
    group.bench_function("ABA", |b| {
        b.iter(|| {
            k = (k + 1) % 1000;
            let (q, qd, tau) = &xs[k];
            black_box(chain.forward_dynamics_aba(black_box(q), black_box(qd), black_box(tau)))
        })
    });
    group.bench_function("CRBA + Cholesky", |b| {
        b.iter(|| {
            k = (k + 1) % 1000;
            let (q, qd, tau) = &xs[k];
            black_box(chain.forward_dynamics_crba(black_box(q), black_box(qd), black_box(tau)))
        })
    });
    group.finish();
}

fn forward_dynamics(c: &mut Criterion) {
    forward_dynamics_at::<3>(c);
    forward_dynamics_at::<6>(c);
    forward_dynamics_at::<7>(c);
}

fn terms_and_rnea(c: &mut Criterion) {
    let chain = arm::<7>();
    let xs = states::<7>();
    let mut k = 0usize;
    c.bench_function("chain terms(), 7 joints", |b| {
        b.iter(|| {
            k = (k + 1) % 1000;
            let (q, qd, _) = &xs[k];
            black_box(chain.terms(black_box(q), black_box(qd)))
        })
    });
    c.bench_function("chain inverse dynamics (RNEA), 7 joints", |b| {
        b.iter(|| {
            k = (k + 1) % 1000;
            let (q, qd, qdd) = &xs[k];
            black_box(chain.inverse_dynamics(black_box(q), black_box(qd), black_box(qdd)))
        })
    });
}

/// A bare plant (no hand, friction, stops or payload) of `robot`: what a plant tick costs in
/// rigid-body dynamics alone, to set beside Pinocchio's (`scripts/bench-dynamics.sh`).
fn bare_plant<const N: usize, R: teleop_core::Robot<N>>(robot: R, q: Vector<N>) -> Plant<N, R> {
    let config = PlantConfig {
        impedance: None,
        exogenous: Exogenous::None,
        friction: Friction { viscous: 0.0, coulomb: 0.0, slope: 1.0 },
        stops: None,
        wall: None,
        payload: None,
        gravity: 9.81,
        substeps: 4,
    };
    Plant::new(robot, config, PlantState::at_rest(q))
}

fn shipped(file: &str) -> teleop_scenario::urdf::AnyChain {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../robots").join(file);
    teleop_scenario::urdf::load(&path, None, None, 9.81).expect("the shipped URDF loads").chain
}

/// The shipped Panda (robots/panda.urdf, 7 joints): one forward dynamics and one plant tick (4
/// RK4 sub-steps, 16 evaluations of the dynamics), the figures Pinocchio's are set beside; and
/// the planar arm through the generic path against its hand-derived model, one plant tick each.
fn shipped_arms(c: &mut Criterion) {
    let teleop_scenario::urdf::AnyChain::J7(panda) = shipped("panda.urdf") else { panic!("7 joints") };
    let xs = states::<7>();
    let mut k = 0usize;
    c.bench_function("panda.urdf forward dynamics (CRBA + Cholesky)", |b| {
        b.iter(|| {
            k = (k + 1) % 1000;
            let (q, qd, tau) = &xs[k];
            black_box(panda.forward_dynamics(black_box(q), black_box(qd), black_box(tau)))
        })
    });
    let home = Vector::<7>::from_column_slice(&[0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785]);
    let mut plant = bare_plant(panda, home);
    let mut t = 0.0;
    c.bench_function("panda.urdf plant tick (4 RK4 sub-steps)", |b| {
        b.iter(|| {
            k = (k + 1) % 1000;
            t += 0.001;
            let tau = xs[k].2 * 0.1;
            plant.state = PlantState::at_rest(home);
            black_box(plant.step(t, black_box(&tau), 0.001).expect("finite"))
        })
    });
    let q2 = Vector::<2>::new(0.3, -0.4);
    let mut hand = bare_plant(teleop_core::PlanarArm::default(), q2);
    let teleop_scenario::urdf::AnyChain::J2(planar) = shipped("planar-2link.urdf") else { panic!("2 joints") };
    let mut generic = bare_plant(planar, q2);
    let tau = Vector::<2>::new(0.05, -0.02);
    let mut group = c.benchmark_group("planar arm plant tick (4 RK4 sub-steps)");
    group.bench_function("hand-derived", |b| {
        b.iter(|| {
            hand.state = PlantState::at_rest(q2);
            black_box(hand.step(0.0, black_box(&tau), 0.002).expect("finite"))
        })
    });
    group.bench_function("generic chain from URDF", |b| {
        b.iter(|| {
            generic.state = PlantState::at_rest(q2);
            black_box(generic.step(0.0, black_box(&tau), 0.002).expect("finite"))
        })
    });
    group.finish();
}

criterion_group!(benches, forward_dynamics, terms_and_rnea, shipped_arms);
criterion_main!(benches);
