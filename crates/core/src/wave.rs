//! Wave variables (scattering) with the time-varying-delay gain and the discrete-time energy guard
//! (docs/CONTROLLERS.md section 2; Niemeyer and Slotine; Lozano, Chopra and Spong).
//!
//! Per joint, wave impedance `b > 0`:
//!
//! ```text
//! u = (b qdot + tau) / sqrt(2b)   (forward wave, master -> slave)
//! v = (b qdot - tau) / sqrt(2b)   (returning wave, slave -> master)
//! qdot tau = 1/2 (u^2 - v^2)      (power into the channel)
//! ```
//!
//! The master sends `(q_m, u_m)`, the slave `(q_s, v_s)`. In the core the incoming wave rides in
//! [`Observation::remote_qd`] (it is *not* a velocity: sqrt(W) per joint) and the sender's
//! position in [`Observation::remote_q`]. The receiving half of the channel (the rate gain `f`,
//! the reservoir of the energy guard, `E_recv`) is [`WaveReceiver`]; [`WaveController`] adds the
//! local port (master: `tau_c`; slave: the PD element with the reference `q_sd`) and `E_sent`.
//!
//! The receiving half of the channel belongs to the side, not to the controller: the controller
//! declares it ([`Controller::exchange`] gives [`Exchange::Wave`] with a [`WaveLink`]) and the
//! side keeps the [`WaveChannel`] built from it, credits what arrives, shapes the incoming wave
//! before the controller sees it and books what is sent (the order is
//! [`crate::side::Side::step`]'s, docs/CONTROLLERS.md 2.6).

use crate::controller::{actuate, Command, Controller, Diagnostics, Observation};
use crate::delay::DelayProfile;
use crate::exchange::Exchange;
use crate::math::Vector;
use crate::robot::Robot;
use crate::side::SideName;

pub use crate::exchange::{delay_rate, wave_bound, DelayGain, WaveChannel, WaveLink, WaveReceiver, ESTIMATOR_WINDOW};

/// Gains of the wave-variable scheme (one table for both sides: `b` must be the same on both;
/// `b_ml` is used by the master only, `k_l`, `b_l`, `lambda` by the slave only).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WaveGains {
    /// Wave impedance `b` (Nm s/rad).
    pub b: f64,
    /// Master local damping `B_ml >= 0` (Nm s/rad).
    pub b_ml: f64,
    /// Slave PD element: stiffness `K_l` (Nm/rad) and damping `B_l` (Nm s/rad).
    pub k_l: f64,
    pub b_l: f64,
    /// Drift correction `lambda` (1/s): pulls `q_sd` toward the delayed master position. 0 keeps the
    /// scheme passive (and drifting).
    pub lambda: f64,
    /// Upper bound of the rate gain `f`.
    pub f_max: f64,
    /// The discrete-time energy guard (docs/CONTROLLERS.md 2.3).
    pub guard: bool,
    pub delay_gain: DelayGain,
}

impl WaveGains {
    /// docs/CONTROLLERS.md 2.9.
    pub const DEFAULT: WaveGains = WaveGains {
        b: 0.2,
        b_ml: 0.5,
        k_l: 3.0,
        b_l: 0.15,
        lambda: 2.0,
        f_max: 2.0,
        guard: true,
        delay_gain: DelayGain::Profile,
    };
}

/// The master's port for the guarded incoming wave `v_m`: torque on the channel and outgoing wave.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MasterPort<const N: usize> {
    /// `tau_c = b qdot_m - sqrt(2b) v_m`.
    pub tau_c: Vector<N>,
    /// `u_m = sqrt(2b) qdot_m - v_m`.
    pub u: Vector<N>,
}

/// The master's wave transformation (docs/CONTROLLERS.md 2.4). `qdot^T tau_c = 1/2(|u|^2 - |v|^2)`.
#[inline]
pub fn master_port<const N: usize>(b: f64, qd: &Vector<N>, v: &Vector<N>) -> MasterPort<N> {
    let s = (2.0 * b).sqrt();
    MasterPort { tau_c: qd * b - v * s, u: qd * s - v }
}

/// The slave's PD element between the wave port and the robot.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SlavePort<const N: usize> {
    /// `F_s = [B_l (sqrt(2/b) u_s - qdot_s) + K_l (q_sd - q_s)] / (1 + B_l / b)`.
    pub force: Vector<N>,
    /// `xd_sd = (sqrt(2b) u_s - F_s) / b`, the velocity command of the channel.
    pub xd: Vector<N>,
    /// `v_s = u_s - sqrt(2/b) F_s`.
    pub v: Vector<N>,
}

/// The slave's wave transformation with its PD element (docs/CONTROLLERS.md 2.4), for the guarded
/// incoming wave `u_s` and `offset = q_sd - q_s`. `xd_sd^T F_s = 1/2(|u|^2 - |v|^2)`, and
/// `F_s = B_l (xd_sd - qdot_s) + K_l offset`.
#[inline]
pub fn slave_port<const N: usize>(
    b: f64,
    k_l: f64,
    b_l: f64,
    u: &Vector<N>,
    qd: &Vector<N>,
    offset: &Vector<N>,
) -> SlavePort<N> {
    let r = (2.0 / b).sqrt();
    let force = ((u * r - qd) * b_l + offset * k_l) / (1.0 + b_l / b);
    let xd = (u * (2.0 * b).sqrt() - force) / b;
    SlavePort { force, xd, v: u - force * r }
}

/// Everything one tick of [`WaveController`] computes from an observation (pure).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WaveTick<const N: usize> {
    /// The incoming wave after the channel's rate gain and guard (`v_m` on the master, `u_s` on
    /// the slave): the observation's `remote_qd`.
    pub incoming: Vector<N>,
    /// The outgoing wave (`u_m` on the master, `v_s` on the slave).
    pub outgoing: Vector<N>,
    /// The port's effort: `tau_c` on the master, `F_s` on the slave.
    pub effort: Vector<N>,
    /// The port's flow: `qdot_m` on the master, `xd_sd` on the slave. `effort^T flow` is the
    /// power into the channel at the master (`1/2(|outgoing|^2 - |incoming|^2)`) and out of it at
    /// the slave (`1/2(|incoming|^2 - |outgoing|^2)`).
    pub flow: Vector<N>,
    /// Physical desired torque (Nm): `ghat - tau_c - B_ml qdot` or `ghat + F_s`.
    pub tau_des: Vector<N>,
    /// The slave's reference `q_sd` used at this tick (the master's `q`).
    pub reference: Vector<N>,
}

/// The wave-variable controller of one side: the local port (master: `tau_c`; slave: the PD
/// element with the reference `q_sd`). The channel it declares ([`WaveLink`]) is the side's.
///
/// State: on the slave the reference `q_sd` (`None` until the first update, when it starts at the
/// observed `q_s`).
///
/// The outgoing wave saturates at the link's wave bound ([`WaveController::with_wave_bound`],
/// infinite unless set): a wave beyond it stands for an effort the actuators cannot produce at a
/// speed the joints do not reach. Saturating a wave only takes energy out of the channel (what
/// enters is `1/2 u^2 dt` of the wave sent, less than the port delivered), so it keeps the scheme
/// passive.
#[derive(Debug, Clone, PartialEq)]
pub struct WaveController<const N: usize, R> {
    pub role: SideName,
    pub gains: WaveGains,
    pub tau_max: Vector<N>,
    pub nominal: R,
    link: WaveLink,
    reference: Option<Vector<N>>,
}

impl<const N: usize, R: Robot<N>> WaveController<N, R> {
    /// `incoming`: the profile of the direction this side *receives* (the master: slave-to-master
    /// `T_s`; the slave: `T_m`), used by [`DelayGain::Profile`].
    pub fn new(role: SideName, gains: WaveGains, tau_max: Vector<N>, nominal: R, incoming: DelayProfile) -> Self {
        let link = WaveLink {
            mode: gains.delay_gain,
            f_max: gains.f_max,
            guard: gains.guard,
            wave_bound: f64::INFINITY,
            incoming,
        };
        WaveController { role, gains, tau_max, nominal, link, reference: None }
    }

    /// This controller with its outgoing waves saturated at `bound` per joint (sqrt(W)), which
    /// its link declares to the receiver (see [`crate::exchange::wave_bound`]).
    pub fn with_wave_bound(mut self, bound: f64) -> Self {
        self.link.wave_bound = bound;
        self
    }

    /// The slave's reference `q_sd` (`None` on the master and before the first update).
    pub fn reference(&self) -> Option<Vector<N>> {
        self.reference
    }

    /// The tick's numbers, from the observation (whose `remote_qd` is the shaped incoming wave)
    /// and the current state (pure).
    pub fn evaluate(&self, obs: &Observation<N>) -> WaveTick<N> {
        let g = &self.gains;
        let incoming = obs.remote_qd;
        let ghat = self.nominal.gravity(&obs.q);
        match self.role {
            SideName::Master => {
                let p = master_port(g.b, &obs.qd, &incoming);
                WaveTick {
                    incoming,
                    outgoing: p.u,
                    effort: p.tau_c,
                    flow: obs.qd,
                    tau_des: ghat - p.tau_c - obs.qd * g.b_ml,
                    reference: obs.q,
                }
            }
            SideName::Slave => {
                let reference = self.reference.unwrap_or(obs.q);
                let p = slave_port(g.b, g.k_l, g.b_l, &incoming, &obs.qd, &(reference - obs.q));
                WaveTick { incoming, outgoing: p.v, effort: p.force, flow: p.xd, tau_des: ghat + p.force, reference }
            }
        }
    }
}

impl<const N: usize, R: Robot<N>> Controller<N> for WaveController<N, R> {
    fn exchange(&self) -> Exchange {
        Exchange::Wave(self.link.clone())
    }

    fn command(&self, obs: &Observation<N>) -> Command<N> {
        let tick = self.evaluate(obs);
        let w = self.link.wave_bound;
        let wave = tick.outgoing.map(|x| {
            if x > w {
                w
            } else if x < -w {
                -w
            } else {
                x
            }
        });
        Command { wave, ..actuate(&tick.tau_des, &self.tau_max) }
    }

    /// On the slave, moves the reference: `q_sd += dt (xd_sd + lambda (q_m^d - q_sd))`,
    /// `q_m^d = obs.remote_q`. The master's port keeps no state.
    fn update(&mut self, obs: &Observation<N>, _qdd: &Vector<N>, dt: f64) {
        if self.role == SideName::Slave {
            let tick = self.evaluate(obs);
            let r = tick.reference;
            self.reference = Some(r + (tick.flow + (obs.remote_q - r) * self.gains.lambda) * dt);
        }
    }

    /// The watchdog's recovery: the slave's `q_sd` restarts at the next observed `q_s` (no spring
    /// offset, bumpless). (The side's channel forgets its rate history at the same time.)
    fn reset(&mut self) {
        self.reference = None;
    }

    fn diagnostics(&self) -> Diagnostics {
        Diagnostics::default()
    }
}
