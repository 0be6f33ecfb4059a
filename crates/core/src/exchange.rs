//! What two sides exchange, and the side's half of it.
//!
//! A controller declares its [`Exchange`] once; the side builds its [`Channel`] from it. A state
//! exchange sends the measured `(q, qdot)` and uses the remote sample as it arrives. A wave
//! exchange sends `(q, w)`, `w` the controller's outgoing wave, and passes every incoming wave
//! through the [`WaveChannel`] (the delay-rate gain and the energy guard) before the controller
//! sees it (docs/CONTROLLERS.md section 2).

use crate::math::Vector;
use crate::plant::PlantState;
use crate::side::JointSample;
use crate::wave::{WaveChannel, WaveLink};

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

/// Energy accounts of a wave channel at one side, per joint (J): what this side sent, what it
/// received (after the rate gain and the guard), and its guard's reservoir `R = credited - E_recv`
/// (`>= 0` with the guard on; negative with it off means the channel created energy).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ChannelEnergy<const N: usize> {
    /// `E_sent = sum 1/2 w_out^2 dt`.
    pub sent: Vector<N>,
    /// `E_recv = sum 1/2 w_in^2 dt`.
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

    pub(crate) fn credit(&mut self, seq: u64, second: &Vector<N>, dt_send: f64) {
        if let Channel::Wave(w) = self {
            w.credit(seq, second, dt_send);
        }
    }

    pub(crate) fn credit_through(&mut self, seq: u64, sent_energy: &Vector<N>) {
        if let Channel::Wave(w) = self {
            w.credit_through(seq, sent_energy);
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
