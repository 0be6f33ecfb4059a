//! Helpers shared by the integration tests: finite differences, tolerant comparisons, and a
//! master/slave loop with delay lines for the closed-loop controller tests.
#![allow(dead_code)]

use teleop_core::math::{Jacobian, Matrix, Vector};
use teleop_core::plant::{Exogenous, Friction, Impedance, PlantError, Sine, Stops};
use teleop_core::robot::PhantomGeometry;
use teleop_core::Robot;
use teleop_core::{
    DelayLine, DelayProfile, Drive, JointSample, Phantom, Plant, PlantConfig, PlantState, Remote, Side, TickRecord,
};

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

// ---------------------------------------------------------------------------------------------
// A master/slave loop with two delay lines (the idea of `teleop-sim`'s `Pair`, MODEL.md 6.2)
// ---------------------------------------------------------------------------------------------

pub const DT: f64 = 0.002;
pub const TAU_M: f64 = 0.2;

/// What travels in one direction: the sender's tick, `q`, the second field (`qdot`, or the wave)
/// and, for wave senders, the cumulative sent energy through this sample (in-process crediting).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WireSample<const N: usize> {
    pub seq: u64,
    pub q: Vector<N>,
    pub second: Vector<N>,
    pub sent_energy: Vector<N>,
}

/// What one tick of the loop did.
#[derive(Debug, Clone, Copy)]
pub struct LoopTick<const N: usize> {
    pub t: f64,
    pub master: TickRecord<N>,
    pub slave: TickRecord<N>,
    /// Sequence of the sample each side used (`None`: none qualified yet).
    pub master_used: Option<u64>,
    pub slave_used: Option<u64>,
    /// The second field each side sent at this tick.
    pub master_sent: Vector<N>,
    pub slave_sent: Vector<N>,
}

/// Master and slave sides with a delay line per direction. State controllers push `(q, qdot)` at
/// `t_k` before either looks up (MODEL.md 6.2); wave controllers look up first (samples of
/// `t_{k-1}` or earlier), credit, tick, and push `(q_k, outgoing)` stamped `t_k` afterwards
/// (docs/CONTROLLERS.md 2.6).
#[derive(Debug, Clone)]
pub struct Loop<const N: usize, R> {
    pub master: Side<N, R>,
    pub slave: Side<N, R>,
    pub delay_m: DelayProfile,
    pub delay_s: DelayProfile,
    to_slave: DelayLine<WireSample<N>>,
    to_master: DelayLine<WireSample<N>>,
    master_initial: WireSample<N>,
    slave_initial: WireSample<N>,
    pub tick: u64,
}

impl<const N: usize, R: Robot<N>> Loop<N, R> {
    /// `delay_m`: master to slave (`T_m`); `delay_s`: slave to master (`T_s`).
    pub fn new(master: Side<N, R>, slave: Side<N, R>, delay_m: DelayProfile, delay_s: DelayProfile) -> Self {
        assert_eq!(master.exchange(), slave.exchange(), "one family per link");
        let init = |side: &Side<N, R>| {
            let s = side.exchange().placeholder(&side.plant.state);
            WireSample { seq: u64::MAX, q: s.q, second: s.qd, sent_energy: Vector::<N>::zeros() }
        };
        let (master_initial, slave_initial) = (init(&master), init(&slave));
        let dt = master.dt;
        Loop {
            to_slave: DelayLine::with_capacity(DelayLine::<WireSample<N>>::capacity_for(&delay_m, dt), master_initial),
            to_master: DelayLine::with_capacity(DelayLine::<WireSample<N>>::capacity_for(&delay_s, dt), slave_initial),
            master,
            slave,
            delay_m,
            delay_s,
            master_initial,
            slave_initial,
            tick: 0,
        }
    }

    pub fn time(&self) -> f64 {
        self.tick as f64 * self.master.dt
    }

    fn wire(side: &Side<N, R>, seq: u64, sample: JointSample<N>) -> WireSample<N> {
        let sent_energy = side.channel_energy().map_or(Vector::<N>::zeros(), |e| e.sent);
        WireSample { seq, q: sample.q, second: sample.qd, sent_energy }
    }

    pub fn step(&mut self) -> Result<LoopTick<N>, PlantError> {
        let t = self.time();
        let k = self.tick;
        let early = self.master.exchange().sends_before_tick();
        if early {
            self.to_slave.push(t, Self::wire(&self.master, k, self.master.sample()));
            self.to_master.push(t, Self::wire(&self.slave, k, self.slave.sample()));
        }
        let for_master = self.to_master.lookup(t, &self.delay_s);
        let for_slave = self.to_slave.lookup(t, &self.delay_m);
        let (rm, used_m) = receive(&mut self.master, for_master, &self.slave_initial);
        let (rs, used_s) = receive(&mut self.slave, for_slave, &self.master_initial);
        let m = self.master.step(t, &rm, Drive::Control)?;
        let s = self.slave.step(t, &rs, Drive::Control)?;
        if !early {
            self.to_slave.push(t, Self::wire(&self.master, k, m.sent));
            self.to_master.push(t, Self::wire(&self.slave, k, s.sent));
        }
        self.tick += 1;
        Ok(LoopTick {
            t,
            master: m.record,
            slave: s.record,
            master_used: used_m,
            slave_used: used_s,
            master_sent: m.sent.qd,
            slave_sent: s.sent.qd,
        })
    }
}

/// The receiving side's part of step 1: credits for wave exchanges, and the remote sample for
/// the tick with its send time (the other side's placeholder before any).
fn receive<const N: usize, R: Robot<N>>(
    side: &mut Side<N, R>,
    found: Option<(f64, WireSample<N>)>,
    initial: &WireSample<N>,
) -> (Remote<N>, Option<u64>) {
    match found {
        Some((t_send, s)) => {
            side.credit_through(s.seq, &s.sent_energy);
            (Remote::new(JointSample { q: s.q, qd: s.second }, Some(t_send)), Some(s.seq))
        }
        None => (Remote::new(JointSample { q: initial.q, qd: initial.second }, None), None),
    }
}

/// The PHANToM of MODEL.md with gravity `g` (9.81 nominal, 0 for the gravity-free tests).
pub fn phantom_with_gravity(g: f64) -> Phantom {
    let p = Phantom::default();
    Phantom::new(
        p.a,
        p.c,
        p.be,
        p.df,
        PhantomGeometry {
            ibase_yy: p.ibase_yy,
            l1: p.l1,
            l2: p.l2,
            l3: p.l3,
            l5: p.l5,
            l6: p.l6,
            gravity: g,
            limits: p.limits,
        },
    )
}

pub const NO_FRICTION: Friction = Friction { viscous: 0.0, coulomb: 0.0, slope: 1.0 };
/// MODEL.md 1.4.
pub const MODEL_FRICTION: Friction = Friction { viscous: 5e-4, coulomb: 0.01, slope: 10.0 };
/// MODEL.md 2.1: the hand on the master.
pub const HAND: Impedance = Impedance { mass_kg: 0.2, damping_ns_per_m: 6.0, stiffness_n_per_m: 50.0 };

/// A bare plant: no hand, no input, no payload, no wall; `friction`, optional MODEL.md stops.
pub fn bare_config(friction: Friction, stops: bool) -> PlantConfig<3> {
    PlantConfig {
        impedance: None,
        exogenous: Exogenous::None,
        friction,
        stops: stops.then_some(Stops { limits: Phantom::default().limits, stiffness: 10.0, damping: 0.1 }),
        wall: None,
        payload: None,
        gravity: 9.81,
        substeps: 4,
    }
}

/// The master of `comparison-nopayload`: hand attached, Section V-B's joint torques, friction
/// and stops of MODEL.md.
pub fn comparison_master_config() -> PlantConfig<3> {
    PlantConfig {
        impedance: Some(HAND),
        exogenous: Exogenous::JointTorque([
            Sine { amplitude: 0.22, omega_rad_s: 0.5, phase_rad: 0.0 },
            Sine { amplitude: 0.2, omega_rad_s: 0.35, phase_rad: 0.0 },
            Sine { amplitude: 0.6, omega_rad_s: 0.8, phase_rad: 0.0 },
        ]),
        ..bare_config(MODEL_FRICTION, true)
    }
}

/// A side with a plant at rest at `q0`.
pub fn side<R: Robot<3>>(
    robot: R,
    config: PlantConfig<3>,
    q0: Vector<3>,
    controller: teleop_core::AnyController<3, R>,
) -> Side<3, R> {
    Side::new(Plant::new(robot, config, PlantState::at_rest(q0)), controller, DT)
}
