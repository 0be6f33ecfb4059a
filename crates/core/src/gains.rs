//! Gain checks: Theorem 4.1's conditions (20) with the feasible interval of `theta`, the design
//! rule of [34], P+d's delay-dependent condition (PD-2) with its discrete-time margin, and the
//! wave scheme's passivity report (docs/CONTROLLERS.md 1.4, 2.8). Reports carry every number so a user
//! can see why a check fails; the P+d and wave reports render (`Display`) as docs/CONTROLLERS.md shows.

use std::f64::consts::PI;

use crate::controller::{BaselineGains, PaperGains};
use crate::delay::DelayProfile;
use crate::math::{Matrix, Vector};
use crate::pd::PdGains;
use crate::robot::Robot;
use crate::wave::{DelayGain, WaveGains};

/// One checked inequality, with the numbers on both sides.
#[derive(Debug, Clone, PartialEq)]
pub struct Condition {
    /// The inequality in words, e.g. `P1 > 1`.
    pub name: String,
    pub lhs: f64,
    /// `">"`, `">="`, `"<="`, `"<"`.
    pub relation: &'static str,
    pub rhs: f64,
    pub holds: bool,
}

impl Condition {
    /// `lhs relation rhs` (`">"`, `">="`, `"<"`, `"<="`), evaluated.
    pub fn new(name: impl Into<String>, lhs: f64, relation: &'static str, rhs: f64) -> Condition {
        let holds = match relation {
            ">" => lhs > rhs,
            ">=" => lhs >= rhs,
            "<" => lhs < rhs,
            "<=" => lhs <= rhs,
            _ => false,
        };
        Condition { name: name.into(), lhs, relation, rhs, holds }
    }
}

/// Theorem 4.1 for one side.
#[derive(Debug, Clone, PartialEq)]
pub struct PaperReport {
    pub side: &'static str,
    pub conditions: Vec<Condition>,
    /// The open interval `(0, upper)` of `theta` satisfying every `theta`-dependent condition;
    /// `None` when it is empty.
    pub theta_interval: Option<(f64, f64)>,
}

impl PaperReport {
    /// True when every condition holds and a `theta > 0` exists.
    pub fn proven(&self) -> bool {
        self.theta_interval.is_some() && self.conditions.iter().all(|c| c.holds)
    }
}

/// Check (20) for one side: `P1 > max{(K2 + lambda_max(K3 K3^T)) tau_M / 2 + theta,
/// tau_M / 2 + theta, 1}`, `P2 >= Ttilde` (the bound on `|Tdot|` of the *incoming* delay),
/// `psi11 / (2 psi12) > theta`, `psi21 / (2 psi22) > theta`, for some `theta > 0`.
///
/// Also checks one implementation condition of the explicit Euler update: `psi11 dt < 1` and
/// `psi21 dt < 1`, without which the estimates can step below zero.
///
/// The paper has one `tau_M` for every joint; with a limit per joint, pass the largest: each
/// condition only gets harder as `tau_M` grows, so the largest covers every joint.
pub fn check_paper(side: &'static str, g: &PaperGains, tau_max: f64, incoming_rate_bound: f64, dt: f64) -> PaperReport {
    let lam = g.lambda_max_k3();
    let b1 = g.p1 - (g.k2 + lam) * tau_max / 2.0;
    let b2 = g.p1 - tau_max / 2.0;
    let b3 = g.psi11 / (2.0 * g.psi12);
    let b4 = g.psi21 / (2.0 * g.psi22);
    let upper = b1.min(b2).min(b3).min(b4);
    let conditions = vec![
        Condition::new("P1 > 1", g.p1, ">", 1.0),
        Condition::new(
            format!("theta < P1 - (K2 + lambda_max(K3 K3^T)) tau_M / 2   [lambda_max = {lam:.6e}]"),
            b1,
            ">",
            0.0,
        ),
        Condition::new("theta < P1 - tau_M / 2", b2, ">", 0.0),
        Condition::new("theta < psi11 / (2 psi12)", b3, ">", 0.0),
        Condition::new("theta < psi21 / (2 psi22)", b4, ">", 0.0),
        Condition::new("P2 >= Ttilde (bound on |dT/dt| of the incoming delay)", g.p2, ">=", incoming_rate_bound),
        Condition::new("w1(0) > 0", g.w1_init, ">", 0.0),
        Condition::new("w2(0) > 0", g.w2_init, ">", 0.0),
        Condition::new("psi11 dt < 1 (explicit Euler keeps w1 > 0)", g.psi11 * dt, "<", 1.0),
        Condition::new("psi21 dt < 1 (explicit Euler keeps w2 > 0)", g.psi21 * dt, "<", 1.0),
    ];
    let theta_interval = if upper > 0.0 { Some((0.0, upper)) } else { None };
    PaperReport { side, conditions, theta_interval }
}

/// The design rule of [34] for one side: `gamma_i + Kp <= tau_M,i` per joint, `gamma_i` the
/// largest gravity torque of joint `i` over its range (one entry per joint, as `tau_max`).
pub fn check_baseline(side: &'static str, g: &BaselineGains, tau_max: &[f64], max_gravity: &[f64]) -> SideConditions {
    let conditions = max_gravity
        .iter()
        .zip(tau_max)
        .enumerate()
        .map(|(i, (&gamma, &tau_max))| {
            Condition::new(
                format!("joint {}: gamma + Kp <= tau_M   [gamma = {gamma:.6}]", i + 1),
                gamma + g.kp,
                "<=",
                tau_max,
            )
        })
        .collect();
    SideConditions { side, conditions }
}

// ---------------------------------------------------------------------------------------------
// P+d and wave variables (docs/CONTROLLERS.md sections 1.2, 1.4, 2.8)
// ---------------------------------------------------------------------------------------------

/// The effective delay bound of docs/CONTROLLERS.md section 0: `Tbar = *T + 2 dt` (the sample in use
/// is up to one tick older than `T(t)`, and the torque is held one more tick).
pub fn effective_delay_bound(max_delay: f64, dt: f64) -> f64 {
    max_delay + 2.0 * dt
}

/// The smallest eigenvalue of `M(q) + m_task J^T J` over a grid of `points_per_joint` points per
/// joint spanning the joint range (`m_task`: the hand's mass on the master, 0 without one). Not
/// for a tick (it visits `points_per_joint^N` points).
pub fn min_inertia_eigenvalue<const N: usize, R: Robot<N>>(robot: &R, task_mass: f64, points_per_joint: usize) -> f64 {
    let mut best = f64::INFINITY;
    for_each_posture(robot, points_per_joint, |q| {
        let j = robot.jacobian(q);
        let a = robot.mass(q) + j.transpose() * j * task_mass;
        best = best.min(min_symmetric_eigenvalue(&a));
    });
    best
}

/// Call `f` at every posture of a grid of `points_per_joint` points per joint spanning the joint
/// range (a joint without limits, continuous, turns through one revolution).
fn for_each_posture<const N: usize, R: Robot<N>>(robot: &R, points_per_joint: usize, mut f: impl FnMut(&Vector<N>)) {
    let limits = robot.joint_limits();
    let steps = points_per_joint.max(2);
    let total = steps.pow(N as u32);
    for idx in 0..total {
        let mut rest = idx;
        let mut q = Vector::<N>::zeros();
        for (j, lim) in limits.iter().enumerate() {
            let s = rest % steps;
            rest /= steps;
            let [lo, hi] = if lim[0].is_finite() && lim[1].is_finite() { *lim } else { [-PI, PI] };
            q[j] = lo + (hi - lo) * s as f64 / (steps - 1) as f64;
        }
        f(&q);
    }
}

/// The smallest eigenvalue of a symmetric matrix, by cyclic Jacobi rotations (any `N`).
pub fn min_symmetric_eigenvalue<const N: usize>(m: &Matrix<N>) -> f64 {
    let mut a = *m;
    for _sweep in 0..64 {
        let mut off = 0.0;
        for p in 0..N {
            for q in (p + 1)..N {
                off += a[(p, q)] * a[(p, q)];
            }
        }
        if off <= 1e-32 * a.norm_squared() {
            break;
        }
        for p in 0..N {
            for q in (p + 1)..N {
                let apq = a[(p, q)];
                if apq == 0.0 {
                    continue;
                }
                let theta = (a[(q, q)] - a[(p, p)]) / (2.0 * apq);
                let t = if theta == 0.0 { 1.0 } else { theta.signum() / (theta.abs() + (theta * theta + 1.0).sqrt()) };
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
    (0..N).map(|i| a[(i, i)]).fold(f64::INFINITY, f64::min)
}

/// The largest `lambda_max(A^-1 diag(b))` over the grid of [`min_inertia_eigenvalue`], `A =
/// M + m_task J^T J`: the eigenvalues of `B^(1/2) A^-1 B^(1/2)`, which has them too.
pub fn max_damping_rate<const N: usize, R: Robot<N>>(
    robot: &R,
    task_mass: f64,
    b: &[f64; N],
    points_per_joint: usize,
) -> f64 {
    let root = Vector::<N>::from_fn(|i, _| b[i].max(0.0).sqrt());
    let mut worst = 0.0f64;
    for_each_posture(robot, points_per_joint, |q| {
        let j = robot.jacobian(q);
        let a = robot.mass(q) + j.transpose() * j * task_mass;
        let rate = match a.try_inverse() {
            Some(inv) => {
                let s = Matrix::<N>::from_fn(|r, c| root[r] * inv[(r, c)] * root[c]);
                -min_symmetric_eigenvalue(&(-(s + s.transpose()) * 0.5))
            }
            None => f64::INFINITY,
        };
        worst = worst.max(rate);
    });
    worst
}

/// Points per joint of the inertia grid: 25 up to 3 joints, else the fewest with `points^N >= 25^3`.
pub fn grid_points_per_joint(joints: usize) -> usize {
    if joints <= 3 {
        return 25;
    }
    let mut p = 2usize;
    while p.pow(joints as u32) < 25usize.pow(3) {
        p += 1;
    }
    p
}

/// The smallest eigenvalue of a side's joint-space inertia, and whether it includes the hand's
/// `M_h J^T J` (for the report's wording).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct InertiaBound {
    pub lambda_min: f64,
    pub with_hand: bool,
    /// For a damping that differs between joints: the largest `lambda_max(A^-1 B)` over the
    /// grid (`A` the inertia, `B = diag(b)`), the rate the discrete-damping condition needs; with
    /// one damping on every joint it is `b / lambda_min` and this is `None`.
    pub damping_rate: Option<f64>,
}

impl InertiaBound {
    /// [`min_inertia_eigenvalue`] on a 25-point grid per joint for up to 3 joints; beyond, the
    /// fewest points per joint that still visit at least 25^3 postures (5 for 6 joints, 4 for 7).
    pub fn of<const N: usize, R: Robot<N>>(robot: &R, hand_mass: Option<f64>) -> InertiaBound {
        InertiaBound {
            lambda_min: min_inertia_eigenvalue(robot, hand_mass.unwrap_or(0.0), grid_points_per_joint(N)),
            with_hand: hand_mass.is_some_and(|m| m > 0.0),
            damping_rate: None,
        }
    }

    /// This bound for a joint damping `b`: when `b` differs between joints, also the exact rate
    /// `max over the grid of lambda_max(A^-1 diag(b))` (on an arm whose wrist is a thousand
    /// times lighter than its shoulder, `max b / lambda_min` would ask the shoulder for the
    /// wrist's damping).
    pub fn for_damping<const N: usize, R: Robot<N>>(mut self, robot: &R, hand_mass: Option<f64>, b: &[f64; N]) -> Self {
        if b.iter().any(|x| *x != b[0]) {
            self.damping_rate = Some(max_damping_rate(robot, hand_mass.unwrap_or(0.0), b, grid_points_per_joint(N)));
        }
        self
    }

    /// The damping rate of `b`: [`InertiaBound::damping_rate`], else `max b / lambda_min`.
    fn rate(&self, b: &[f64]) -> f64 {
        self.damping_rate.unwrap_or_else(|| b.iter().copied().fold(0.0, f64::max) / self.lambda_min)
    }

    /// The damping rate's name in P+d's report: `B_m / lambda_min(..)`, or `lambda_max(..^-1 B_m)`.
    fn rate_label(&self, side: &str) -> String {
        if self.damping_rate.is_some() {
            let a = if self.with_hand { format!("(M_{side} + M_h J^T J)") } else { format!("M_{side}") };
            return format!("lambda_max({a}^-1 B_{side})");
        }
        format!("B_{side} / {}", self.label(side))
    }

    fn label(&self, side: &str) -> String {
        if self.with_hand {
            format!("lambda_min(M_{side} + M_h J^T J)")
        } else {
            format!("lambda_min(M_{side})")
        }
    }
}

/// `< 1 OK`, `in [1, 2) WARN` (ringing), `>= 2 FAIL` (the damping held over a tick diverges).
fn discrete_verdict(x: f64) -> &'static str {
    if x < 1.0 {
        "OK"
    } else if x < 2.0 {
        "WARN"
    } else {
        "FAIL"
    }
}

/// (PD-2) and (PD-1) for one joint.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PdJoint {
    pub k_m: f64,
    pub k_s: f64,
    pub b_m: f64,
    pub b_s: f64,
    /// `4 B_m B_s`.
    pub lhs: f64,
    /// `K_m K_s (Tbar_m + Tbar_s)^2`.
    pub rhs: f64,
    /// (PD-2): `lhs > rhs` (strict).
    pub holds: bool,
    /// `lhs / rhs`.
    pub margin: f64,
    /// `lhs / (K_m K_s (Tbar_m^2 + Tbar_s^2))`: the form sometimes quoted, unconfirmed and weaker,
    /// printed for cross-reference only.
    pub alt_margin: f64,
    /// The alphas of docs/CONTROLLERS.md 1.2: `alpha_m = Tbar_s sqrt(a/b)`, `alpha_s = Tbar_m sqrt(b/a)`,
    /// `a = B_m/K_m`, `b = B_s/K_s`.
    pub alpha_m: f64,
    pub alpha_s: f64,
    /// (PD-1), master: `(alpha_m + Tbar_m^2 / alpha_s, 2 B_m / K_m)`, holds when `.0 < .1`.
    pub pd1_master: (f64, f64),
    /// (PD-1), slave: `(alpha_s + Tbar_s^2 / alpha_m, 2 B_s / K_s)`.
    pub pd1_slave: (f64, f64),
    pub pd1_holds: bool,
    /// `2 sqrt(B_m B_s / (K_m K_s))`: the largest `Tbar_m + Tbar_s` (PD-2) proves.
    pub largest_delay_sum: f64,
}

impl PdJoint {
    fn new(k_m: f64, k_s: f64, b_m: f64, b_s: f64, tbar_m: f64, tbar_s: f64) -> PdJoint {
        let sum = tbar_m + tbar_s;
        let lhs = 4.0 * b_m * b_s;
        let rhs = k_m * k_s * sum * sum;
        let a = b_m / k_m;
        let b = b_s / k_s;
        let alpha_m = tbar_s * (a / b).sqrt();
        let alpha_s = tbar_m * (b / a).sqrt();
        let pd1_master = (alpha_m + tbar_m * tbar_m / alpha_s, 2.0 * a);
        let pd1_slave = (alpha_s + tbar_s * tbar_s / alpha_m, 2.0 * b);
        PdJoint {
            k_m,
            k_s,
            b_m,
            b_s,
            lhs,
            rhs,
            holds: lhs > rhs,
            margin: lhs / rhs,
            alt_margin: lhs / (k_m * k_s * (tbar_m * tbar_m + tbar_s * tbar_s)),
            alpha_m,
            alpha_s,
            pd1_master,
            pd1_slave,
            pd1_holds: pd1_master.0 < pd1_master.1 && pd1_slave.0 < pd1_slave.1,
            largest_delay_sum: 2.0 * (b_m * b_s / (k_m * k_s)).sqrt(),
        }
    }

    fn same_gains(&self, other: &PdJoint) -> bool {
        (self.k_m, self.k_s, self.b_m, self.b_s) == (other.k_m, other.k_s, other.b_m, other.b_s)
    }
}

/// The P+d check (docs/CONTROLLERS.md 1.2, 1.4): (PD-2) per joint with the effective delay bounds,
/// one ratio `K_m / K_s` on all joints, positive gains, and the discrete-time damping margin.
#[derive(Debug, Clone, PartialEq)]
pub struct PdReport {
    /// `*T_m`, `*T_s` (the profiles' bounds) and `Tbar = *T + 2 dt`.
    pub max_delay_m: f64,
    pub max_delay_s: f64,
    pub tbar_m: f64,
    pub tbar_s: f64,
    pub dt: f64,
    pub joints: Vec<PdJoint>,
    /// `K_m / K_s` of joint 1, and whether every joint has it (relative spread <= 1e-9).
    pub ratio: f64,
    pub ratio_equal: bool,
    pub inertia_m: InertiaBound,
    pub inertia_s: InertiaBound,
    /// `dt max_i B_m,i / lambda_min(M_m (+ M_h J^T J))`, `dt max_i B_s,i / lambda_min(M_s)`:
    /// `< 2` required (the held damping diverges beyond), `< 1` free of ringing.
    pub discrete_m: f64,
    pub discrete_s: f64,
    /// Every checked inequality (what decides [`PdReport::proven`]).
    pub conditions: Vec<Condition>,
}

impl PdReport {
    /// (PD-2) on every joint, one ratio, positive gains, discrete margin `< 2`.
    pub fn proven(&self) -> bool {
        self.conditions.iter().all(|c| c.holds)
    }

    /// The same as [`PdReport::proven`] (uniform with [`WaveReport::passes`]).
    pub fn passes(&self) -> bool {
        self.proven()
    }
}

/// Check P+d's gains (docs/CONTROLLERS.md 1.2): per joint
/// `4 B_m B_s > K_m K_s (Tbar_m + Tbar_s)^2` (PD-2) with `Tbar = *T + 2 dt`, `K_m = c K_s`,
/// `K, B > 0`, and `dt B / lambda_min(M) < 2` per side. The delays' rate bound is not used.
pub fn check_pd<const N: usize>(
    master: &PdGains<N>,
    slave: &PdGains<N>,
    delay_m: &DelayProfile,
    delay_s: &DelayProfile,
    dt: f64,
    inertia_m: InertiaBound,
    inertia_s: InertiaBound,
) -> PdReport {
    let (max_delay_m, max_delay_s) = (delay_m.max_delay(), delay_s.max_delay());
    let tbar_m = effective_delay_bound(max_delay_m, dt);
    let tbar_s = effective_delay_bound(max_delay_s, dt);
    let joints: Vec<PdJoint> =
        (0..N).map(|i| PdJoint::new(master.k[i], slave.k[i], master.b[i], slave.b[i], tbar_m, tbar_s)).collect();
    let ratio = if N > 0 { master.k[0] / slave.k[0] } else { 1.0 };
    // A NaN (a zero K_s) must not be dropped by `max`: it makes the spread NaN, so the check fails.
    let mut spread = 0.0f64;
    for i in 0..N {
        let d = ((master.k[i] / slave.k[i]) / ratio - 1.0).abs();
        spread = if d.is_nan() || spread.is_nan() { f64::NAN } else { spread.max(d) };
    }
    let ratio_equal = spread <= 1e-9;
    let discrete_m = dt * inertia_m.rate(&master.b);
    let discrete_s = dt * inertia_s.rate(&slave.b);
    let mut conditions = Vec::new();
    for (i, j) in joints.iter().enumerate() {
        let min_gain = j.k_m.min(j.k_s).min(j.b_m).min(j.b_s);
        conditions.push(Condition::new(format!("joint {}: K_m, K_s, B_m, B_s > 0", i + 1), min_gain, ">", 0.0));
        conditions.push(Condition::new(
            format!("joint {}: (PD-2) 4 B_m B_s > K_m K_s (Tbar_m + Tbar_s)^2", i + 1),
            j.lhs,
            ">",
            j.rhs,
        ));
    }
    conditions.push(Condition::new(
        format!("K_m / K_s equal on all joints (relative spread; ratio {ratio:.6})"),
        spread,
        "<=",
        1e-9,
    ));
    conditions.push(Condition::new(
        format!("master: dt {} < 2 (discrete damping)", inertia_m.rate_label("m")),
        discrete_m,
        "<",
        2.0,
    ));
    conditions.push(Condition::new(
        format!("slave: dt {} < 2 (discrete damping)", inertia_s.rate_label("s")),
        discrete_s,
        "<",
        2.0,
    ));
    PdReport {
        max_delay_m,
        max_delay_s,
        tbar_m,
        tbar_s,
        dt,
        joints,
        ratio,
        ratio_equal,
        inertia_m,
        inertia_s,
        discrete_m,
        discrete_s,
        conditions,
    }
}

/// Groups of consecutive joints with the same gains: `(first, last)`, 0-based.
fn joint_groups(joints: &[PdJoint]) -> Vec<(usize, usize)> {
    let mut groups: Vec<(usize, usize)> = Vec::new();
    for i in 0..joints.len() {
        match groups.last_mut() {
            Some((first, last)) if joints[*first].same_gains(&joints[i]) => *last = i,
            _ => groups.push((i, i)),
        }
    }
    groups
}

fn joint_label(first: usize, last: usize) -> String {
    if first == last {
        format!("{}", first + 1)
    } else {
        format!("{}..{}", first + 1, last + 1)
    }
}

fn ok(b: bool) -> &'static str {
    if b {
        "OK"
    } else {
        "FAIL"
    }
}

/// The text of docs/CONTROLLERS.md 1.4.
impl std::fmt::Display for PdReport {
    fn fmt(&self, out: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        writeln!(out, "controller pd: P+d (Nuno et al. IJRR 2009; Automatica 2011). Condition (PD-2) reconstructed.")?;
        writeln!(
            out,
            "delays  Tbar_m = {:.3} s ({} + 2 dt)  Tbar_s = {:.3} s ({} + 2 dt)  (rate bound not used)",
            self.tbar_m, self.max_delay_m, self.tbar_s, self.max_delay_s
        )?;
        writeln!(
            out,
            "joint  K_m    K_s    B_m    B_s    4 B_m B_s  K_m K_s (Tm+Ts)^2  margin      [alt (Tm^2+Ts^2)]"
        )?;
        let groups = joint_groups(&self.joints);
        for &(first, last) in &groups {
            let j = &self.joints[first];
            writeln!(
                out,
                "{:<7}{:<7.3}{:<7.3}{:<7.3}{:<7.3}{:<11.4}{:<19.4}{:<7.3}{:<5}{:.3}",
                joint_label(first, last),
                j.k_m,
                j.k_s,
                j.b_m,
                j.b_s,
                j.lhs,
                j.rhs,
                j.margin,
                ok(j.holds),
                j.alt_margin
            )?;
        }
        let ratio = if self.ratio_equal {
            format!("K_m / K_s equal on all joints ({:.3})", self.ratio)
        } else {
            let r = self.joints.iter().map(|j| j.k_m / j.k_s);
            let (lo, hi) = r.fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), x| (lo.min(x), hi.max(x)));
            format!("K_m / K_s NOT equal on all joints ({lo:.3} .. {hi:.3})")
        };
        writeln!(out, "{ratio:<73}{}", ok(self.ratio_equal))?;
        for &(first, last) in &groups {
            let j = &self.joints[first];
            let prefix = match (groups.len(), first == last) {
                (1, _) => String::new(),
                (_, true) => format!("joint {}: ", first + 1),
                (_, false) => format!("joints {}: ", joint_label(first, last)),
            };
            writeln!(
                out,
                "{prefix}alpha_m = {:.4} alpha_s = {:.4}: {:.4} < 2B_m/K_m = {:.4}; {:.4} < 2B_s/K_s = {:.4}  {}",
                j.alpha_m,
                j.alpha_s,
                j.pd1_master.0,
                j.pd1_master.1,
                j.pd1_slave.0,
                j.pd1_slave.1,
                ok(j.pd1_holds)
            )?;
        }
        let largest = self.joints.iter().map(|j| j.largest_delay_sum).fold(f64::INFINITY, f64::min);
        writeln!(out, "largest proven Tbar_m + Tbar_s = 2 sqrt(B_m B_s / (K_m K_s)) = {largest:.4} s")?;
        let worst = if self.discrete_m.max(self.discrete_s) < 1.0 {
            "(< 2; < 1 OK)"
        } else if self.discrete_m.max(self.discrete_s) < 2.0 {
            "(< 2 OK; > 1 WARN: ringing)"
        } else {
            "(>= 2 FAIL)"
        };
        writeln!(
            out,
            "discrete: dt {} = {:.2}   dt {} = {:.2}  {worst}",
            self.inertia_m.rate_label("m"),
            self.discrete_m,
            self.inertia_s.rate_label("s"),
            self.discrete_s
        )?;
        writeln!(out, "not covered: saturation P, payload gravity (ghat nominal), exogenous operator force")?;
        if self.proven() {
            writeln!(out, "verdict: PROVEN (continuous time, unsaturated, exact gravity)")
        } else {
            let failed: Vec<&str> = self.conditions.iter().filter(|c| !c.holds).map(|c| c.name.as_str()).collect();
            writeln!(out, "verdict: NOT PROVEN (failed: {})", failed.join("; "))
        }
    }
}

/// How far the wave channel's passivity goes (docs/CONTROLLERS.md 2.7).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ChannelPassivity {
    /// The energy guard is on: passive at every tick for any profile, reordering and loss.
    Guarded,
    /// Guard off, but `f^2 <= 1 - Tdot` is defined (`max |Tdot| < 1` with a rate gain, or a
    /// constant delay): passive in continuous time only.
    ContinuousOnly,
    /// Guard off and `max |Tdot| >= 1`, or `f = 1` with a varying delay.
    NotPassive,
}

/// The wave-variable check (docs/CONTROLLERS.md 2.8). No delay-dependent gain condition exists; the
/// report states what the passivity argument covers, the virtual tool, and the discrete margins.
#[derive(Debug, Clone, PartialEq)]
pub struct WaveReport {
    pub gains: WaveGains,
    pub tbar_m: f64,
    pub tbar_s: f64,
    pub dt: f64,
    /// `max |dT_m/dt|`, `max |dT_s/dt|` (the profiles' rate bounds).
    pub max_rate_m: f64,
    pub max_rate_s: f64,
    /// Both rate bounds `< 1` (then `f^2 = 1 - Tdot > 0` is defined).
    pub rate_defined: bool,
    /// The range of `f` on the master (which receives `T_s`) and on the slave (`T_m`), and their
    /// union; `(1, 1)` when the delay gain is off.
    pub f_range_master: (f64, f64),
    pub f_range_slave: (f64, f64),
    pub f_range: (f64, f64),
    /// The slave element as seen from the robot: stiffness `K_l / (1 + B_l / b)` and damping
    /// `B_l b / (B_l + b)`.
    pub slave_stiffness: f64,
    pub slave_damping: f64,
    pub passivity: ChannelPassivity,
    /// Virtual tool: `T = (Tbar_m + Tbar_s) / 2`, mass `b T`, stiffness `b / T`.
    pub tool_delay: f64,
    pub tool_mass: f64,
    pub tool_stiffness: f64,
    pub inertia_m: InertiaBound,
    pub inertia_s: InertiaBound,
    /// `dt (b + B_ml) / lambda_min(M_m (+ M_h J^T J))` and `dt B_l b / (B_l + b) / lambda_min(M_s)`.
    pub discrete_m: f64,
    pub discrete_s: f64,
    /// Sign conditions on the gains and the discrete margins (`< 2`).
    pub conditions: Vec<Condition>,
}

impl WaveReport {
    /// The conditions hold and the channel is passive (at least in continuous time).
    pub fn passes(&self) -> bool {
        self.passivity != ChannelPassivity::NotPassive && self.conditions.iter().all(|c| c.holds)
    }
}

fn f_range(rate: f64, g: &WaveGains) -> (f64, f64) {
    if g.delay_gain == DelayGain::Off {
        return (1.0, 1.0);
    }
    let cap = g.f_max * g.f_max;
    ((1.0 - rate).max(0.0).min(cap).sqrt(), (1.0 + rate).max(0.0).min(cap).sqrt())
}

/// Check the wave scheme's gains for the delay profiles `delay_m` (`T_m`, master to slave) and
/// `delay_s` (`T_s`) at the tick period `dt`.
pub fn check_wave(
    g: &WaveGains,
    delay_m: &DelayProfile,
    delay_s: &DelayProfile,
    dt: f64,
    inertia_m: InertiaBound,
    inertia_s: InertiaBound,
) -> WaveReport {
    let tbar_m = effective_delay_bound(delay_m.max_delay(), dt);
    let tbar_s = effective_delay_bound(delay_s.max_delay(), dt);
    let (max_rate_m, max_rate_s) = (delay_m.max_rate(), delay_s.max_rate());
    let rate_defined = max_rate_m < 1.0 && max_rate_s < 1.0;
    let f_range_master = f_range(max_rate_s, g);
    let f_range_slave = f_range(max_rate_m, g);
    let f_all = (f_range_master.0.min(f_range_slave.0), f_range_master.1.max(f_range_slave.1));
    let constant = max_rate_m == 0.0 && max_rate_s == 0.0;
    let passivity = if g.guard {
        ChannelPassivity::Guarded
    } else if constant || (rate_defined && g.delay_gain != DelayGain::Off) {
        ChannelPassivity::ContinuousOnly
    } else {
        ChannelPassivity::NotPassive
    };
    let slave_damping = g.b_l * g.b / (g.b_l + g.b);
    let tool_delay = 0.5 * (tbar_m + tbar_s);
    let discrete_m = dt * (g.b + g.b_ml) / inertia_m.lambda_min;
    let discrete_s = dt * slave_damping / inertia_s.lambda_min;
    let conditions = vec![
        Condition::new("b > 0", g.b, ">", 0.0),
        Condition::new("B_ml >= 0", g.b_ml, ">=", 0.0),
        Condition::new("K_l >= 0", g.k_l, ">=", 0.0),
        Condition::new("B_l >= 0", g.b_l, ">=", 0.0),
        Condition::new("lambda >= 0", g.lambda, ">=", 0.0),
        Condition::new("f_max >= 1", g.f_max, ">=", 1.0),
        Condition::new(
            format!("master: dt (b + B_ml) / {} < 2 (discrete damping)", inertia_m.label("m")),
            discrete_m,
            "<",
            2.0,
        ),
        Condition::new(
            format!("slave: dt B_l b / (B_l + b) / {} < 2 (discrete damping)", inertia_s.label("s")),
            discrete_s,
            "<",
            2.0,
        ),
    ];
    WaveReport {
        gains: *g,
        tbar_m,
        tbar_s,
        dt,
        max_rate_m,
        max_rate_s,
        rate_defined,
        f_range_master,
        f_range_slave,
        f_range: f_all,
        slave_stiffness: g.k_l / (1.0 + g.b_l / g.b),
        slave_damping,
        passivity,
        tool_delay,
        tool_mass: g.b * tool_delay,
        tool_stiffness: g.b / tool_delay,
        inertia_m,
        inertia_s,
        discrete_m,
        discrete_s,
        conditions,
    }
}

fn discrete_note(x: f64) -> &'static str {
    match discrete_verdict(x) {
        "OK" => "OK",
        "WARN" => "(< 2 OK, > 1 WARN)",
        _ => "(>= 2 FAIL)",
    }
}

/// The text of docs/CONTROLLERS.md 2.8.
impl std::fmt::Display for WaveReport {
    fn fmt(&self, out: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let g = &self.gains;
        writeln!(out, "controller wave: Niemeyer & Slotine 1991/2004; delay gain Lozano, Chopra & Spong 2002")?;
        writeln!(
            out,
            "b = {:.3} Nm s/rad   master local damping B_ml = {:.3}   slave PD K_l = {:.3}, B_l = {:.3}",
            g.b, g.b_ml, g.k_l, g.b_l
        )?;
        writeln!(
            out,
            "  slave effective: stiffness K_l/(1+B_l/b) = {:.3}, damping B_l b/(B_l+b) = {:.4}",
            self.slave_stiffness, self.slave_damping
        )?;
        let defined = if self.rate_defined { "(< 1: defined)" } else { "(>= 1: f = 0 while the delay outgrows time)" };
        writeln!(
            out,
            "delay gain: {}   max dT_m/dt = {:.3}  max dT_s/dt = {:.3}   {defined}   f in [{:.3}, {:.3}]",
            g.delay_gain.as_str(),
            self.max_rate_m,
            self.max_rate_s,
            self.f_range.0,
            self.f_range.1
        )?;
        match self.passivity {
            ChannelPassivity::Guarded => {
                writeln!(out, "energy guard: on   -> channel passive in discrete time for any delay profile")?
            }
            ChannelPassivity::ContinuousOnly => writeln!(
                out,
                "energy guard: off  -> channel passive in continuous time only (discrete lookup, loss not covered)"
            )?,
            ChannelPassivity::NotPassive => writeln!(
                out,
                "energy guard: off  -> channel NOT PASSIVE (max dT/dt >= 1, or f = 1 with a varying delay)"
            )?,
        }
        if g.lambda > 0.0 {
            writeln!(
                out,
                "drift correction: lambda = {:.1} 1/s   (NOT covered by the passivity argument; 0 = passive, drifts)",
                g.lambda
            )?;
        } else {
            writeln!(out, "drift correction: off (lambda = 0: passive; the position drift stays)")?;
        }
        writeln!(
            out,
            "virtual tool: T = (Tbar_m + Tbar_s)/2 = {:.3} s, mass b T = {:.3}, stiffness b/T = {:.3}",
            self.tool_delay, self.tool_mass, self.tool_stiffness
        )?;
        writeln!(
            out,
            "discrete: dt (b + B_ml)/{} = {:.2} {}   slave {:.2} {}",
            self.inertia_m.label("m"),
            self.discrete_m,
            discrete_note(self.discrete_m),
            self.discrete_s,
            discrete_note(self.discrete_s)
        )?;
        let failed: Vec<&str> = self.conditions.iter().filter(|c| !c.holds).map(|c| c.name.as_str()).collect();
        if self.passivity == ChannelPassivity::NotPassive {
            writeln!(out, "verdict: channel NOT PASSIVE")
        } else if !failed.is_empty() {
            writeln!(out, "verdict: FAILED ({})", failed.join("; "))
        } else {
            let channel =
                if self.passivity == ChannelPassivity::Guarded { "PASSIVE" } else { "PASSIVE (continuous time only)" };
            let why = if g.lambda > 0.0 { "lambda > 0, saturation P" } else { "saturation P" };
            writeln!(out, "verdict: channel {channel}; closed loop not proven ({why})")
        }
    }
}

/// [34]'s design rule on one side.
#[derive(Debug, Clone, PartialEq)]
pub struct SideConditions {
    pub side: &'static str,
    pub conditions: Vec<Condition>,
}

/// What a controller's gain check found: one variant per kind of argument. A controller defined
/// elsewhere reports its own inequalities ([`GainReport::Conditions`]) or that it has none to
/// check ([`GainReport::Unchecked`], never proven).
#[derive(Debug, Clone, PartialEq)]
pub enum GainReport {
    /// Theorem 4.1, master then slave.
    Paper([PaperReport; 2]),
    /// [34]'s rule `gamma_i + Kp <= tau_M`, master then slave.
    Baseline([SideConditions; 2]),
    /// (PD-2) and its discrete-time margin.
    Pd(PdReport),
    /// The wave scheme's passivity report.
    Wave(WaveReport),
    /// The inequalities of another controller's argument, under a title for the report.
    Conditions { title: String, conditions: Vec<Condition> },
    /// A controller without a stability argument: nothing is proven.
    Unchecked { reason: String },
}

impl GainReport {
    /// True when every condition holds (for the paper's controller, a theta exists too; for P+d,
    /// (PD-2) holds; for the wave scheme, the channel is passive and the margins hold).
    pub fn proven(&self) -> bool {
        match self {
            GainReport::Paper(r) => r.iter().all(PaperReport::proven),
            GainReport::Baseline(s) => s.iter().all(|s| s.conditions.iter().all(|c| c.holds)),
            GainReport::Pd(r) => r.proven(),
            GainReport::Wave(r) => r.passes(),
            GainReport::Conditions { conditions, .. } => conditions.iter().all(|c| c.holds),
            GainReport::Unchecked { .. } => false,
        }
    }

    /// Every checked inequality of a report that lists them flat (P+d, wave, another
    /// controller's); the paper's and [34]'s are per side.
    pub fn flat_conditions(&self) -> &[Condition] {
        match self {
            GainReport::Pd(r) => &r.conditions,
            GainReport::Wave(r) => &r.conditions,
            GainReport::Conditions { conditions, .. } => conditions,
            GainReport::Paper(_) | GainReport::Baseline(_) | GainReport::Unchecked { .. } => &[],
        }
    }

    /// The conditions that fail, one line each.
    pub fn failures(&self) -> Vec<String> {
        let mut out = Vec::new();
        let line = |c: &Condition| format!("{} ({} {} {} is false)", c.name, c.lhs, c.relation, c.rhs);
        for c in self.flat_conditions().iter().filter(|c| !c.holds) {
            out.push(line(c));
        }
        match self {
            GainReport::Wave(w) if w.passivity == ChannelPassivity::NotPassive => out.push(format!(
                "wave: channel not passive (energy guard off, max dT/dt = {:.3} / {:.3})",
                w.max_rate_m, w.max_rate_s
            )),
            GainReport::Paper(reports) => {
                for r in reports {
                    for c in r.conditions.iter().filter(|c| !c.holds) {
                        out.push(format!("{}: {}", r.side, line(c)));
                    }
                    if r.theta_interval.is_none() {
                        out.push(format!("{}: no theta > 0 satisfies Theorem 4.1's conditions (20)", r.side));
                    }
                }
            }
            GainReport::Baseline(sides) => {
                for s in sides {
                    for c in s.conditions.iter().filter(|c| !c.holds) {
                        out.push(format!("{}: {}", s.side, line(c)));
                    }
                }
            }
            GainReport::Unchecked { reason } => out.push(reason.clone()),
            _ => {}
        }
        out
    }
}

/// A human-readable report of every condition with its numbers (`teleop check-gains`).
impl std::fmt::Display for GainReport {
    fn fmt(&self, s: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let line = |s: &mut std::fmt::Formatter<'_>, c: &Condition| {
            writeln!(
                s,
                "  [{}] {:<84} {:>12.6} {:<2} {:<12.6}",
                if c.holds { " ok " } else { "FAIL" },
                c.name,
                c.lhs,
                c.relation,
                c.rhs
            )
        };
        match self {
            GainReport::Paper(reports) => {
                for r in reports {
                    writeln!(s, "Theorem 4.1 (20), {} side:", r.side)?;
                    for c in &r.conditions {
                        line(s, c)?;
                    }
                    match r.theta_interval {
                        Some((lo, hi)) => writeln!(s, "  feasible theta: ({lo}, {hi:.6})")?,
                        None => writeln!(s, "  feasible theta: empty (not proven stable)")?,
                    }
                }
            }
            GainReport::Baseline(sides) => {
                for side in sides {
                    writeln!(s, "[34] design rule gamma_i + Kp <= tau_M, {} side:", side.side)?;
                    for c in &side.conditions {
                        line(s, c)?;
                    }
                }
            }
            GainReport::Pd(r) => write!(s, "{r}")?,
            GainReport::Wave(r) => write!(s, "{r}")?,
            GainReport::Conditions { title, conditions } => {
                writeln!(s, "{title}:")?;
                for c in conditions {
                    line(s, c)?;
                }
            }
            GainReport::Unchecked { reason } => writeln!(s, "not checked: {reason}")?,
        }
        writeln!(s, "{}", if self.proven() { "all conditions hold" } else { "some conditions FAIL" })
    }
}
