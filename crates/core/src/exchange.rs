//! What two sides exchange, and the side's half of it.
//!
//! A controller declares its [`Exchange`] once; the side builds its [`Channel`] from it. A state
//! exchange sends the measured `(q, qdot)` and uses the remote sample as it arrives. A wave
//! exchange sends `(q, w)`, `w` the controller's outgoing wave, and passes every incoming wave
//! through the [`WaveChannel`] (the delay-rate gain and the energy guard) before the controller
//! sees it (docs/CONTROLLERS.md section 2).

use crate::delay::DelayProfile;
use crate::math::Vector;
use crate::plant::PlantState;

/// A joint state as sent to the other side. For a wave exchange `qd` carries the wave (the
/// datagram's second field), not a velocity.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JointSample<const N: usize> {
    pub q: Vector<N>,
    pub qd: Vector<N>,
}

impl<const N: usize> JointSample<N> {
    pub fn of(state: &PlantState<N>) -> Self {
        JointSample { q: state.q, qd: state.qd }
    }
}

/// What a controller sends to and receives from the other side.
#[derive(Debug, Clone, PartialEq)]
pub enum Exchange {
    /// Its measured state `(q, qdot)` (datagram kinds 1 and 2).
    State,
    /// Its `q` and a wave per joint, received through a guarded channel (kinds 3 and 4).
    Wave(WaveLink),
}

/// The two families of exchange, without their settings (two linked sides must be of one).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum ExchangeKind {
    State,
    Wave,
}

impl ExchangeKind {
    /// The name used in summaries and messages.
    pub fn as_str(self) -> &'static str {
        match self {
            ExchangeKind::State => "state",
            ExchangeKind::Wave => "wave",
        }
    }

    /// Whether a side sends its sample of tick `k` before the tick runs. A state sample is the
    /// side's measured state at `t_k`, known before the tick, so it is sent first and a peer at
    /// zero delay uses it in the same tick. A wave depends on the incoming one, so it is computed
    /// by the tick and sent after it: look up, compute, then send (the one-tick shift breaks the
    /// algebraic loop at zero delay; docs/CONTROLLERS.md 2.6).
    pub fn sends_before_tick(self) -> bool {
        self == ExchangeKind::State
    }

    /// What a receiver uses before any sample of the other side qualifies, from the other side's
    /// initial state: that state, or for waves its position and a zero wave (nothing was sent).
    pub fn placeholder<const N: usize>(self, initial: &PlantState<N>) -> JointSample<N> {
        match self {
            ExchangeKind::State => JointSample::of(initial),
            ExchangeKind::Wave => JointSample { q: initial.q, qd: Vector::<N>::zeros() },
        }
    }
}

impl Exchange {
    pub fn kind(&self) -> ExchangeKind {
        match self {
            Exchange::State => ExchangeKind::State,
            Exchange::Wave(_) => ExchangeKind::Wave,
        }
    }
}

// ---------------------------------------------------------------------------------------------
// The receiving half of a wave channel (docs/CONTROLLERS.md 2.2, 2.3).

/// How the receiver scales the incoming wave for the delay's rate (docs/CONTROLLERS.md 2.2).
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
/// Accounts (per joint, J): `credited` = what the sender says it has sent, `received` = `E_recv`,
/// the energy of the waves this receiver used; the reservoir is `R = credited - received`. The
/// credit is either the sender's own claim, its cumulative `E_sent` through the newest sample
/// taken ([`WaveReceiver::credit_through`]: exact, what the simulation and the networked nodes
/// use), or the energy of each sample as it arrives ([`WaveReceiver::credit`]: a receiver that
/// has no claim). With the guard on, `E_recv` grows only while `R > 0`, hence
/// `E_recv <= credited`: the receiver never takes more than the sender says it has sent,
/// whatever the delays do. With it off, a negative `R` measures the energy the channel created.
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
    /// The newest claim of the current sender session.
    claimed: Vector<N>,
    /// The last claims of the sender's earlier sessions, summed.
    claimed_before: Vector<N>,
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
            claimed: Vector::<N>::zeros(),
            claimed_before: Vector::<N>::zeros(),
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

    /// Credit every sample up to `seq` at once, from the sender's claim: its cumulative sent
    /// energy through that sample (per joint, `E_sent` after the sender's update of that tick).
    /// Equivalent to [`WaveReceiver::credit`] on each of the samples passed, skipped ones
    /// included; ignored for a sequence at or below the last credited one. The newest claim
    /// counts, lower or higher: a genuine sender's only grows, so one lower than an earlier claim
    /// unmasks that one as false, and the receiver owes the difference (`R < 0`: no wave passes
    /// until the sender's energy has caught up). A negative or non-finite component is ignored.
    /// Call it with the newest sample taken. Use one of the two crediting methods per receiver,
    /// not both.
    pub fn credit_through(&mut self, seq: u64, sent_energy: &Vector<N>) {
        if !self.is_new(seq) {
            return;
        }
        self.last_seq = Some(seq);
        for i in 0..N {
            let e = sent_energy[i];
            if e.is_finite() && e >= 0.0 {
                self.claimed[i] = e;
            }
        }
    }

    /// The sender restarted: its new session's claims start at 0 and its sequences again. The
    /// last claim of the old session stays credited.
    pub fn new_sender_session(&mut self) {
        self.claimed_before += self.claimed;
        self.claimed = Vector::<N>::zeros();
        self.last_seq = None;
    }

    /// The send time `s_k` of the sample in use at this tick (`None` before any sample
    /// qualifies), for the estimated rate gain. Call once per tick, before `command`.
    pub fn sample_in_use(&mut self, t: f64, send_time: Option<f64>) {
        let Some(s) = send_time else { return };
        self.ring[self.ring_next] = (t, s);
        self.ring_next = (self.ring_next + 1) % RING;
        self.ring_len = (self.ring_len + 1).min(RING);
    }

    /// The rate gain `f` at `t` (docs/CONTROLLERS.md 2.2).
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
        let credited = self.credited();
        for i in 0..N {
            let e = self.received[i] + 0.5 * y[i] * y[i] * self.dt;
            // Rounding of the guard's scaling must not leave E_recv above the credit (set to it
            // exactly), nor lower it when the credit fell below it (a debt: it stays).
            self.received[i] = if self.guard && e > credited[i] { credited[i].max(self.received[i]) } else { e };
        }
        y
    }

    /// The energy the sender says it has sent (per joint, J): its claims, or the energy of the
    /// samples passed.
    pub fn credited(&self) -> Vector<N> {
        self.credited + self.claimed_before + self.claimed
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

/// What a wave controller asks of the side's channel: how the incoming wave is scaled for the
/// delay's rate, and whether the energy guard is on.
#[derive(Debug, Clone, PartialEq)]
pub struct WaveLink {
    pub mode: DelayGain,
    pub f_max: f64,
    pub guard: bool,
    /// The largest wave a genuine sender sends, per joint (sqrt(W)): [`wave_bound`] of the
    /// scenario, or infinite. The sender saturates its outgoing waves to it, and a receiver
    /// takes a larger one as implausible.
    pub wave_bound: f64,
    /// The profile of the direction the side receives (used in [`DelayGain::Profile`] mode only).
    pub incoming: DelayProfile,
}

/// The receiving half of a wave channel and the sent-energy account of one side: what
/// [`crate::side::Side`] keeps for a controller that exchanges waves. No method allocates.
#[derive(Debug, Clone, PartialEq)]
pub struct WaveChannel<const N: usize> {
    receiver: WaveReceiver<N>,
    sent: Vector<N>,
    wave_bound: f64,
}

impl<const N: usize> WaveChannel<N> {
    /// The channel of `link` for a side ticking every `dt` seconds.
    pub fn new(link: &WaveLink, dt: f64) -> Self {
        WaveChannel {
            receiver: WaveReceiver::new(link.mode, link.f_max, link.guard, dt, link.incoming.clone()),
            sent: Vector::<N>::zeros(),
            wave_bound: link.wave_bound,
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

    /// See [`WaveReceiver::new_sender_session`].
    pub fn new_sender_session(&mut self) {
        self.receiver.new_sender_session();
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
        ChannelEnergy {
            sent: self.sent,
            credited: self.receiver.credited(),
            received: self.receiver.received(),
            reservoir: self.receiver.reservoir(),
        }
    }

    /// The largest wave a genuine sender sends (see [`WaveLink::wave_bound`]).
    pub fn wave_bound(&self) -> f64 {
        self.wave_bound
    }
}

/// The plausible bound on a wave, per joint (sqrt(W)), from the physics of the scenario: a wave
/// `(b qdot +- tau) / sqrt(2b)` of a joint no faster than `max_speed` (rad/s) under an effort no
/// larger than `tau_max` (Nm), wave impedance `b` (Nm s/rad): `(b max_speed + tau_max) /
/// sqrt(2b)`, computed in this order in IEEE double (6.640783086353597 for the PHANToM's
/// scenarios: `b` = 0.2, 20 rad/s, 0.2 Nm).
pub fn wave_bound(b: f64, max_speed: f64, tau_max: f64) -> f64 {
    (b * max_speed + tau_max) / (2.0 * b).sqrt()
}

/// Energy accounts of a wave channel at one side, per joint (J): what this side sent, what the
/// other side says it has sent (the credit), what this side received (after the rate gain and the
/// guard), and its guard's reservoir `R = credited - E_recv` (`>= 0` with the guard on, unless a
/// false claim was unmasked; negative with it off means the channel created energy). The guard's
/// promise is `received <= credited`; `received` and `sent` of one side are of two different
/// directions and need not compare.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ChannelEnergy<const N: usize> {
    /// `E_sent = sum 1/2 w_out^2 dt` of this side's outgoing waves.
    pub sent: Vector<N>,
    /// The other side's `E_sent` as it says (through the newest sample taken).
    pub credited: Vector<N>,
    /// `E_recv = sum 1/2 y^2 dt` of the incoming waves this side used.
    pub received: Vector<N>,
    pub reservoir: Vector<N>,
}

impl<const N: usize> ChannelEnergy<N> {
    /// `min_i R_i`.
    pub fn min_reservoir(&self) -> f64 {
        self.reservoir.min()
    }
}

/// A side's half of the link, built from its controller's [`Exchange`].
#[allow(clippy::large_enum_variant)] // one per side, inline so that the tick chases no pointer
#[derive(Debug, Clone, PartialEq)]
pub enum Channel<const N: usize> {
    State,
    Wave(WaveChannel<N>),
}

impl<const N: usize> Channel<N> {
    /// The channel of `exchange` for a side ticking every `dt` seconds.
    pub fn new(exchange: &Exchange, dt: f64) -> Self {
        match exchange {
            Exchange::State => Channel::State,
            Exchange::Wave(link) => Channel::Wave(WaveChannel::new(link, dt)),
        }
    }

    pub fn kind(&self) -> ExchangeKind {
        match self {
            Channel::State => ExchangeKind::State,
            Channel::Wave(_) => ExchangeKind::Wave,
        }
    }

    /// The wave channel, for a wave exchange.
    pub fn wave(&self) -> Option<&WaveChannel<N>> {
        match self {
            Channel::State => None,
            Channel::Wave(w) => Some(w),
        }
    }

    pub(crate) fn credit_through(&mut self, seq: u64, sent_energy: &Vector<N>) {
        if let Channel::Wave(w) = self {
            w.credit_through(seq, sent_energy);
        }
    }

    pub(crate) fn new_sender_session(&mut self) {
        if let Channel::Wave(w) = self {
            w.new_sender_session();
        }
    }

    pub(crate) fn sample_in_use(&mut self, t: f64, send_time: Option<f64>) {
        if let Channel::Wave(w) = self {
            w.sample_in_use(t, send_time);
        }
    }

    pub(crate) fn reset(&mut self) {
        if let Channel::Wave(w) = self {
            w.reset();
        }
    }

    /// The second field as the controller sees it.
    pub(crate) fn incoming(&self, t: f64, second: &Vector<N>) -> Vector<N> {
        match self {
            Channel::State => *second,
            Channel::Wave(w) => w.incoming(t, second),
        }
    }

    pub(crate) fn book(&mut self, t: f64, second: &Vector<N>, outgoing: &Vector<N>) {
        if let Channel::Wave(w) = self {
            w.book(t, second, outgoing);
        }
    }

    /// The wave channel's energy accounts (`None` for a state exchange).
    pub fn energy(&self) -> Option<ChannelEnergy<N>> {
        self.wave().map(WaveChannel::energy)
    }
}
