//! P+d: proportional plus damping injection with gravity compensation (Nuno, Basanez, Ortega,
//! Spong; docs/CONTROLLERS.md section 1). No internal state: `update` and `reset` do nothing.
//!
//! ```text
//! tau_des = ghat(q) - K (q - q_l(t - T_l(t))) - B qdot        (per joint, K, B diagonal)
//! taubar  = tau_des / tau_M,   tau = clip(P(taubar))           (docs/CONTROLLERS.md section 0)
//! ```
//!
//! Its delay-dependent gain condition (PD-2) is checked by [`crate::gains::check_pd`].

use crate::controller::actuate;
use crate::controller::{Command, Controller, Diagnostics, Observation};
use crate::math::Vector;
use crate::robot::Robot;

/// Gains of P+d for one side, per joint: `K` (Nm/rad) and the damping `B` (Nm s/rad).
///
/// The proof of (PD-2) needs `K_m = c K_s` with one ratio `c > 0` on every joint; the check
/// reports it. [`PdGains::uniform`] gives the same gains on every joint.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PdGains<const N: usize> {
    pub k: [f64; N],
    pub b: [f64; N],
}

impl<const N: usize> PdGains<N> {
    /// `K` and `B` equal on every joint.
    pub const fn uniform(k: f64, b: f64) -> Self {
        PdGains { k: [k; N], b: [b; N] }
    }

    /// docs/CONTROLLERS.md 1.5, master: `K = 0.7` Nm/rad, `B = 0.5` Nm s/rad (the hand's inertia
    /// allows the heavier damping).
    pub const MASTER: Self = Self::uniform(0.7, 0.5);
    /// docs/CONTROLLERS.md 1.5, slave: `K = 0.7` Nm/rad, `B = 0.3` Nm s/rad.
    pub const SLAVE: Self = Self::uniform(0.7, 0.3);
}

/// P+d on one side. `nominal` gives `ghat`, the nominal gravity (blind to the payload), as for
/// the baseline [34].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PdController<const N: usize, R> {
    pub gains: PdGains<N>,
    pub tau_max: Vector<N>,
    pub nominal: R,
}

impl<const N: usize, R: Robot<N>> PdController<N, R> {
    pub fn new(gains: PdGains<N>, tau_max: Vector<N>, nominal: R) -> Self {
        PdController { gains, tau_max, nominal }
    }

    /// The physical desired torque `tau_des = ghat(q) - K e - B qdot` (Nm), `e = q - q_l`.
    pub fn desired_torque(&self, obs: &Observation<N>) -> Vector<N> {
        let ghat = self.nominal.gravity(&obs.q);
        let e = obs.error();
        Vector::<N>::from_fn(|i, _| ghat[i] - self.gains.k[i] * e[i] - self.gains.b[i] * obs.qd[i])
    }
}

impl<const N: usize, R: Robot<N>> Controller<N> for PdController<N, R> {
    fn command(&self, obs: &Observation<N>) -> Command<N> {
        actuate(&self.desired_torque(obs), &self.tau_max)
    }

    fn update(&mut self, _obs: &Observation<N>, _qdd: &Vector<N>, _dt: f64) {}

    fn reset(&mut self) {}

    fn diagnostics(&self) -> Diagnostics {
        Diagnostics::default()
    }
}
