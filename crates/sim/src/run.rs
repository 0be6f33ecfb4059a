//! The in-process runner: a master and a slave [`Side`] ticking on a simulated clock, each
//! direction delayed by a [`DelayLine`] with the receiver's lookup rule (docs/MODEL.md section
//! 6.2). The order within a side's tick is [`Side::step`]'s, the nodes' too; the pair only finds
//! each side's remote sample and carries what each side sends.

use teleop_core::plant::PlantError;
use teleop_core::{DelayLine, DelayProfile, Drive, ExchangeKind, JointSample, Remote, Side, SideName, Step, Vector};
use teleop_scenario::{Configured, RobotKind, Runner, Scenario, Sides};

/// A run stopped early: the plant failed numerically on one side.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
#[error("{} plant failed at tick {tick} (t = {t} s): {source}", side.as_str())]
pub struct StepError {
    pub side: SideName,
    pub tick: u64,
    pub t: f64,
    pub source: PlantError,
}

/// The two sides of a pair exchange different things (one state, one waves).
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
#[error("the master exchanges {} samples and the slave {}: a link carries one kind", master.as_str(), slave.as_str())]
pub struct MixedExchange {
    pub master: ExchangeKind,
    pub slave: ExchangeKind,
}

/// What travels through a delay line: the sample, its sequence number (the tick that sent it),
/// and, for a wave exchange, the sender's cumulative sent energy through it (per joint), from
/// which the receiver's energy guard is credited exactly.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Sent<const N: usize> {
    sample: JointSample<N>,
    seq: u64,
    energy: Vector<N>,
}

/// Master and slave with the two delay lines between them.
#[derive(Debug, Clone)]
pub struct Pair<const N: usize, R> {
    pub master: Side<N, R>,
    pub slave: Side<N, R>,
    to_slave: DelayLine<Sent<N>>,
    to_master: DelayLine<Sent<N>>,
    master_initial: JointSample<N>,
    slave_initial: JointSample<N>,
    delay_to_slave: DelayProfile,
    delay_to_master: DelayProfile,
    exchange: ExchangeKind,
    dt: f64,
    tick: u64,
}

impl<const N: usize, R: RobotKind<N>> Pair<N, R> {
    /// Both sides of the scenario with `controller`.
    pub fn new(s: &Scenario, sides: &Sides<N, R>, controller: &Configured) -> Self {
        let master = s.side_for(sides, SideName::Master, controller, Runner::Simulation);
        let slave = s.side_for(sides, SideName::Slave, controller, Runner::Simulation);
        let (m0, s0) = (sides.master.initial, sides.slave.initial);
        let exchange = master.exchange();
        Self::with_sides(s, master, slave, exchange.placeholder(&m0), exchange.placeholder(&s0))
            .expect("both sides run one controller, so they exchange one kind")
    }

    /// A pair of sides built elsewhere (a test with a controller of its own), on this scenario's
    /// delays and period. `*_initial` are what each side *sends* before its first sample is due,
    /// i.e. what the other side uses before any qualifies
    /// ([`ExchangeKind::placeholder`] of its initial state).
    pub fn with_sides(
        s: &Scenario,
        master: Side<N, R>,
        slave: Side<N, R>,
        master_initial: JointSample<N>,
        slave_initial: JointSample<N>,
    ) -> Result<Self, MixedExchange> {
        let exchange = master.exchange();
        if slave.exchange() != exchange {
            return Err(MixedExchange { master: exchange, slave: slave.exchange() });
        }
        let dt = s.period_s();
        let fill = |sample| Sent { sample, seq: 0, energy: Vector::<N>::zeros() };
        Ok(Pair {
            to_slave: DelayLine::with_capacity(
                DelayLine::<Sent<N>>::capacity_for(&s.delay_master_to_slave, dt),
                fill(master_initial),
            ),
            to_master: DelayLine::with_capacity(
                DelayLine::<Sent<N>>::capacity_for(&s.delay_slave_to_master, dt),
                fill(slave_initial),
            ),
            master,
            slave,
            master_initial,
            slave_initial,
            delay_to_slave: s.delay_master_to_slave.clone(),
            delay_to_master: s.delay_slave_to_master.clone(),
            exchange,
            dt,
            tick: 0,
        })
    }

    /// Time of the next tick: `k dt`, computed from the tick count (no accumulated rounding).
    pub fn time(&self) -> f64 {
        self.tick as f64 * self.dt
    }

    /// One tick of both sides. Each side's sample of this tick enters its line before the look-up
    /// when the exchange sends before the tick (state: at zero delay the peer uses it in this
    /// tick), after both steps otherwise (waves: look up, compute, then send). Each side looks up
    /// the newest remote sample with `t_send <= t_k - T(t_k)` (the other's placeholder before
    /// any), is credited through it (waves), and steps.
    pub fn step(&mut self) -> Result<(Step<N>, Step<N>), StepError> {
        let t = self.time();
        let seq = self.tick;
        let early = self.exchange.sends_before_tick();
        if early {
            let (m, s) = (self.master.sample(), self.slave.sample());
            self.to_slave.push(t, sent(&self.master, m, seq));
            self.to_master.push(t, sent(&self.slave, s, seq));
        }
        let for_slave = self.to_slave.lookup(t, &self.delay_to_slave);
        let for_master = self.to_master.lookup(t, &self.delay_to_master);
        let remote_m = receive(&mut self.master, for_master, self.slave_initial);
        let remote_s = receive(&mut self.slave, for_slave, self.master_initial);
        let err = |side, source| StepError { side, tick: seq, t, source };
        let m = self.master.step(t, &remote_m, Drive::Control).map_err(|e| err(SideName::Master, e))?;
        let s = self.slave.step(t, &remote_s, Drive::Control).map_err(|e| err(SideName::Slave, e))?;
        if !early {
            self.to_slave.push(t, sent(&self.master, m.sent, seq));
            self.to_master.push(t, sent(&self.slave, s.sent, seq));
        }
        self.tick += 1;
        Ok((m, s))
    }
}

/// A sample as it enters a line, with the sender's `E_sent` through it (zero for state).
fn sent<const N: usize, R: RobotKind<N>>(side: &Side<N, R>, sample: JointSample<N>, seq: u64) -> Sent<N> {
    Sent { sample, seq, energy: side.channel_energy().map_or(Vector::<N>::zeros(), |e| e.sent) }
}

/// A receiver's look-up result: credit through it (waves), and the remote sample with its send
/// time (`initial` before any qualifies).
fn receive<const N: usize, R: RobotKind<N>>(
    side: &mut Side<N, R>,
    found: Option<(f64, Sent<N>)>,
    initial: JointSample<N>,
) -> Remote<N> {
    match found {
        Some((t_send, sent)) => {
            side.credit_through(sent.seq, &sent.energy);
            Remote::new(sent.sample, Some(t_send))
        }
        None => Remote::new(initial, None),
    }
}
