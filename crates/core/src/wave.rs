//! Wave variables (scattering) with the time-varying-delay gain and the discrete-time energy guard
//! (CONTROLLERS.md section 2; Niemeyer and Slotine; Lozano, Chopra and Spong).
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

use crate::controller::{Command, Controller, Diagnostics, Observation};
use crate::delay::DelayProfile;
use crate::exchange::{ChannelEnergy, Exchange};
use crate::math::Vector;
use crate::robot::Robot;
use crate::saturation::actuate;
use crate::side::SideName;

/// How the receiver scales the incoming wave for the delay's rate (CONTROLLERS.md 2.2).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DelayGain {
    /// `f = sqrt(clamp(1 - Tdot(t), 0, f_max^2))`, `Tdot` the analytic rate of the incoming
    /// direction's profile at the receiver's `t` ([`delay_rate`]). Needs the proxy's clock: for
    /// the in-process simulation.
    Profile,
    /// `f_k^2 = clamp((s_k - s_{k-N}) / (t_k - t_{k-N}), 0, f_max^2)`, `s_k` the sender timestamp of
    /// the sample in use at tick `k`, `N = ESTIMATOR_WINDOW`; `f = 1` until `N + 1` ticks have
    /// a sample. Only sender-clock differences enter: for the networked nodes.
    Estimated,
    /// `f = 1`: the constant-delay scheme (for tests and comparisons).
    Off,
}

impl DelayGain {
    pub fn as_str(self) -> &'static str {
        match self {
            DelayGain::Profile => "profile",
            DelayGain::Estimated => "estimated",
            DelayGain::Off => "off",
        }
    }
}

/// The `N` of the estimated delay gain: the rate is measured over the last 25 ticks (50 ms).
pub const ESTIMATOR_WINDOW: usize = 25;
const RING: usize = ESTIMATOR_WINDOW + 1;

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
    /// The discrete-time energy guard (CONTROLLERS.md 2.3).
    pub guard: bool,
    pub delay_gain: DelayGain,
}

impl WaveGains {
    /// CONTROLLERS.md 2.9.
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

/// `dT/dt` of a profile at `t`: `A w sin 2wt` for `A sin^2 wt`, `-A w sin 2wt` for `A cos^2 wt`,
/// 0 for a constant, the segment's slope on a trace (0 outside its span; at a knot, the segment
/// that starts there, as `delay_at` does).
pub fn delay_rate(profile: &DelayProfile, t: f64) -> f64 {
    match profile {
        DelayProfile::Constant { .. } => 0.0,
        DelayProfile::SinSquared { amplitude_s, omega_rad_s } => {
            amplitude_s * omega_rad_s * (2.0 * omega_rad_s * t).sin()
        }
        DelayProfile::CosSquared { amplitude_s, omega_rad_s } => {
            -amplitude_s * omega_rad_s * (2.0 * omega_rad_s * t).sin()
        }
        DelayProfile::Trace(tr) => {
            let p = tr.points();
            let i = p.partition_point(|&(ti, _)| ti <= t);
            if i == 0 || i == p.len() {
                0.0
            } else {
                let (t0, d0) = p[i - 1];
                let (t1, d1) = p[i];
                (d1 - d0) / (t1 - t0)
            }
        }
    }
}

/// `sqrt(clamp(x, 0, f_max^2))` without `f64::clamp`'s panics.
#[inline]
fn gain_from_ratio(x: f64, f_max: f64) -> f64 {
    let hi = f_max * f_max;
    if x.is_nan() {
        1.0
    } else {
        x.max(0.0).min(hi).sqrt()
    }
}

/// The receiving half of a wave channel, per joint: the rate gain `f`, the energy guard's credits
/// and reservoir, and the received energy `E_recv`. Fixed size; no method allocates.
///
/// Accounts (per joint, J): `credited` = energy of the samples passed to this receiver (each once,
/// by sequence), `received` = `E_recv`, the energy of the waves it used; the reservoir is
/// `R = credited - received`. With the guard on `R >= 0` at every tick, hence
/// `E_recv <= credited <= E_sent` of the sender, whatever the delays do. With it off, a negative
/// `R` measures the energy the channel created.
#[derive(Debug, Clone, PartialEq)]
pub struct WaveReceiver<const N: usize> {
    pub mode: DelayGain,
    pub f_max: f64,
    pub guard: bool,
    /// The receiver's tick period (s): a used wave `y` costs `1/2 y^2 dt`.
    pub dt: f64,
    /// The incoming direction's profile (used in [`DelayGain::Profile`] mode only).
    pub incoming: DelayProfile,
    credited: Vector<N>,
    credited_through: Vector<N>,
    received: Vector<N>,
    last_seq: Option<u64>,
    ring: [(f64, f64); RING],
    ring_next: usize,
    ring_len: usize,
}

impl<const N: usize> WaveReceiver<N> {
    pub fn new(mode: DelayGain, f_max: f64, guard: bool, dt: f64, incoming: DelayProfile) -> Self {
        WaveReceiver {
            mode,
            f_max,
            guard,
            dt,
            incoming,
            credited: Vector::<N>::zeros(),
            credited_through: Vector::<N>::zeros(),
            received: Vector::<N>::zeros(),
            last_seq: None,
            ring: [(0.0, 0.0); RING],
            ring_next: 0,
            ring_len: 0,
        }
    }

    fn is_new(&self, seq: u64) -> bool {
        self.last_seq.is_none_or(|last| seq > last)
    }

    /// Credit one received sample: `credited += 1/2 w^2 dt_send` per joint, once per sequence.
    /// A sequence at or below the last credited one is ignored (already credited, or older than a
    /// credited one: dropping its credit is conservative). Node: call it for every accepted
    /// datagram, `dt_send` the sender's period.
    pub fn credit(&mut self, seq: u64, wave: &Vector<N>, dt_send: f64) {
        if !self.is_new(seq) {
            return;
        }
        self.last_seq = Some(seq);
        for i in 0..N {
            let w = wave[i];
            if w.is_finite() && dt_send > 0.0 {
                self.credited[i] += 0.5 * w * w * dt_send;
            }
        }
    }

    /// Credit every sample up to `seq` at once, from the sender's cumulative sent energy through
    /// that sample (per joint, `E_sent` after the sender's update of that tick). Equivalent to
    /// [`WaveReceiver::credit`] on each of the samples passed, skipped ones included; ignored for
    /// a sequence at or below the last credited one. In-process simulation: call it with the
    /// newest qualifying sample. Use one of the two crediting methods per receiver, not both.
    pub fn credit_through(&mut self, seq: u64, sent_energy: &Vector<N>) {
        if !self.is_new(seq) {
            return;
        }
        self.last_seq = Some(seq);
        for i in 0..N {
            // Cumulative: never let a smaller (or non-finite) value reduce the credit.
            if sent_energy[i] > self.credited_through[i] {
                self.credited_through[i] = sent_energy[i];
            }
        }
    }

    /// The send time `s_k` of the sample in use at this tick (`None` before any sample
    /// qualifies), for the estimated rate gain. Call once per tick, before `command`.
    pub fn sample_in_use(&mut self, t: f64, send_time: Option<f64>) {
        let Some(s) = send_time else { return };
        self.ring[self.ring_next] = (t, s);
        self.ring_next = (self.ring_next + 1) % RING;
        self.ring_len = (self.ring_len + 1).min(RING);
    }

    /// The rate gain `f` at `t` (CONTROLLERS.md 2.2).
    pub fn gain(&self, t: f64) -> f64 {
        match self.mode {
            DelayGain::Off => 1.0,
            DelayGain::Profile => gain_from_ratio(1.0 - delay_rate(&self.incoming, t), self.f_max),
            DelayGain::Estimated => {
                if self.ring_len < RING {
                    return 1.0;
                }
                let (t_new, s_new) = self.ring[(self.ring_next + RING - 1) % RING];
                let (t_old, s_old) = self.ring[self.ring_next];
                let span = t_new - t_old;
                if span > 0.0 {
                    gain_from_ratio((s_new - s_old) / span, self.f_max)
                } else {
                    1.0
                }
            }
        }
    }

    /// The wave this receiver passes on at `t` for the incoming `wave`: `y = f w`, then the guard
    /// (`y_i *= sqrt(R_i / d_i)` when the demand `d_i = 1/2 y_i^2 dt` exceeds `R_i`, 0 when
    /// `R_i <= 0`). Non-finite components give 0. Pure.
    pub fn output(&self, t: f64, wave: &Vector<N>) -> Vector<N> {
        let f = self.gain(t);
        let r = self.reservoir();
        Vector::<N>::from_fn(|i, _| {
            let y = f * wave[i];
            if !y.is_finite() {
                return 0.0;
            }
            if !self.guard {
                return y;
            }
            let d = 0.5 * y * y * self.dt;
            if d > r[i] {
                if r[i] > 0.0 {
                    y * (r[i] / d).sqrt()
                } else {
                    0.0
                }
            } else {
                y
            }
        })
    }

    /// Use the wave of this tick: [`WaveReceiver::output`], and its energy drawn from the
    /// reservoir (`E_recv += 1/2 y^2 dt`). Returns `y`.
    pub fn consume(&mut self, t: f64, wave: &Vector<N>) -> Vector<N> {
        let y = self.output(t, wave);
        for i in 0..N {
            let e = self.received[i] + 0.5 * y[i] * y[i] * self.dt;
            // Rounding of the guard's scaling must not leave E_recv above the credit.
            self.received[i] = if self.guard { e.min(self.credited[i] + self.credited_through[i]) } else { e };
        }
        y
    }

    /// The energy passed to this receiver (per joint, J).
    pub fn credited(&self) -> Vector<N> {
        self.credited + self.credited_through
    }

    /// `E_recv` per joint (J).
    pub fn received(&self) -> Vector<N> {
        self.received
    }

    /// `R = credited - E_recv` per joint (J).
    pub fn reservoir(&self) -> Vector<N> {
        self.credited() - self.received
    }

    /// The last credited sequence.
    pub fn last_credited(&self) -> Option<u64> {
        self.last_seq
    }

    /// Forget the send-time history (`f = 1` again for `N` ticks in estimated mode). The
    /// accounts stay: forgetting the last credited sequence could credit a sample twice.
    pub fn reset_estimator(&mut self) {
        self.ring_len = 0;
        self.ring_next = 0;
    }
}

/// The master's port for the guarded incoming wave `v_m`: torque on the channel and outgoing wave.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MasterPort<const N: usize> {
    /// `tau_c = b qdot_m - sqrt(2b) v_m`.
    pub tau_c: Vector<N>,
    /// `u_m = sqrt(2b) qdot_m - v_m`.
    pub u: Vector<N>,
}

/// The master's wave transformation (CONTROLLERS.md 2.4). `qdot^T tau_c = 1/2(|u|^2 - |v|^2)`.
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

/// The slave's wave transformation with its PD element (CONTROLLERS.md 2.4), for the guarded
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

/// What a wave controller asks of the side's channel: how the incoming wave is scaled for the
/// delay's rate, and whether the energy guard is on.
#[derive(Debug, Clone, PartialEq)]
pub struct WaveLink {
    pub mode: DelayGain,
    pub f_max: f64,
    pub guard: bool,
    /// The profile of the direction the side receives (used in [`DelayGain::Profile`] mode only).
    pub incoming: DelayProfile,
}

/// The receiving half of a wave channel and the sent-energy account of one side: what
/// [`crate::side::Side`] keeps for a controller that exchanges waves. No method allocates.
#[derive(Debug, Clone, PartialEq)]
pub struct WaveChannel<const N: usize> {
    receiver: WaveReceiver<N>,
    sent: Vector<N>,
}

impl<const N: usize> WaveChannel<N> {
    /// The channel of `link` for a side ticking every `dt` seconds.
    pub fn new(link: &WaveLink, dt: f64) -> Self {
        WaveChannel {
            receiver: WaveReceiver::new(link.mode, link.f_max, link.guard, dt, link.incoming.clone()),
            sent: Vector::<N>::zeros(),
        }
    }

    pub fn receiver(&self) -> &WaveReceiver<N> {
        &self.receiver
    }

    /// See [`WaveReceiver::credit`].
    pub fn credit(&mut self, seq: u64, wave: &Vector<N>, dt_send: f64) {
        self.receiver.credit(seq, wave, dt_send);
    }

    /// See [`WaveReceiver::credit_through`].
    pub fn credit_through(&mut self, seq: u64, sent_energy: &Vector<N>) {
        self.receiver.credit_through(seq, sent_energy);
    }

    /// See [`WaveReceiver::sample_in_use`].
    pub fn sample_in_use(&mut self, t: f64, send_time: Option<f64>) {
        self.receiver.sample_in_use(t, send_time);
    }

    /// The wave the controller sees at `t` for the incoming `wave` (rate gain, then guard). Pure.
    pub fn incoming(&self, t: f64, wave: &Vector<N>) -> Vector<N> {
        self.receiver.output(t, wave)
    }

    /// After a tick whose controller used the incoming `wave` and sent `outgoing`: draw the used
    /// wave's energy from the reservoir (`E_recv`) and add the outgoing wave's to `E_sent`.
    pub fn book(&mut self, t: f64, wave: &Vector<N>, outgoing: &Vector<N>) {
        self.receiver.consume(t, wave);
        let period = self.receiver.dt;
        for i in 0..N {
            self.sent[i] += 0.5 * outgoing[i] * outgoing[i] * period;
        }
    }

    /// The watchdog's recovery: the estimated rate gain forgets its history (`f = 1` for `N`
    /// ticks). The accounts stay (credits by sequence, reservoir, `E_sent`, `E_recv`): they
    /// describe the session's channel, and forgetting the last credited sequence could credit a
    /// sample twice.
    pub fn reset(&mut self) {
        self.receiver.reset_estimator();
    }

    /// `E_sent` per joint (J): `sum 1/2 w_out^2 dt` over the ticks booked so far.
    pub fn sent(&self) -> Vector<N> {
        self.sent
    }

    /// The channel's energy accounts.
    pub fn energy(&self) -> ChannelEnergy<N> {
        ChannelEnergy { sent: self.sent, received: self.receiver.received(), reservoir: self.receiver.reservoir() }
    }
}

/// The wave-variable controller of one side: the local port (master: `tau_c`; slave: the PD
/// element with the reference `q_sd`). The channel it declares ([`WaveLink`]) is the side's.
///
/// State: on the slave the reference `q_sd` (`None` until the first update, when it starts at the
/// observed `q_s`).
#[derive(Debug, Clone, PartialEq)]
pub struct WaveController<const N: usize, R> {
    pub role: SideName,
    pub gains: WaveGains,
    pub tau_max: f64,
    pub nominal: R,
    link: WaveLink,
    reference: Option<Vector<N>>,
}

impl<const N: usize, R: Robot<N>> WaveController<N, R> {
    /// `incoming`: the profile of the direction this side *receives* (the master: slave-to-master
    /// `T_s`; the slave: `T_m`), used by [`DelayGain::Profile`].
    pub fn new(role: SideName, gains: WaveGains, tau_max: f64, nominal: R, incoming: DelayProfile) -> Self {
        let link = WaveLink { mode: gains.delay_gain, f_max: gains.f_max, guard: gains.guard, incoming };
        WaveController { role, gains, tau_max, nominal, link, reference: None }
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
        Command { wave: tick.outgoing, ..actuate(&tick.tau_des, self.tau_max) }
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
