//! Gain checks: Theorem 4.1's conditions (20) with the feasible interval of `theta`, and the
//! design rule of [34]. Reports carry every number so a user can see why a check fails.

use crate::controller::{BaselineGains, PaperGains};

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
    fn new(name: impl Into<String>, lhs: f64, relation: &'static str, rhs: f64) -> Condition {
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

/// The design rule of [34] for one side: `gamma_i + Kp <= tau_M` per joint, `gamma_i` the
/// largest gravity torque of joint `i` over its range (one entry per joint).
pub fn check_baseline(
    side: &'static str,
    g: &BaselineGains,
    tau_max: f64,
    max_gravity: &[f64],
) -> (&'static str, Vec<Condition>) {
    let conditions = max_gravity
        .iter()
        .enumerate()
        .map(|(i, &gamma)| {
            Condition::new(
                format!("joint {}: gamma + Kp <= tau_M   [gamma = {gamma:.6}]", i + 1),
                gamma + g.kp,
                "<=",
                tau_max,
            )
        })
        .collect();
    (side, conditions)
}
