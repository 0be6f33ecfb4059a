//! One side's tick: the pure function shared by the in-process simulation and the networked
//! nodes ([`Side::step`], docs/MODEL.md section 4, the order of operations). Only where the remote
//! sample comes from, who keeps time, and whether a watchdog may override the controller differ
//! between them.

use crate::controller::{AnyController, Command, Controller, Diagnostics, Observation};
pub use crate::exchange::JointSample;
use crate::exchange::{Channel, ChannelEnergy, ExchangeKind};
use crate::math::Vector;
use crate::plant::{Plant, PlantError, PlantState};
use crate::robot::Robot;
use crate::sensor::{Sensor, SensorConfig};

/// Which side a run's record, error or process belongs to (`master` or `slave`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum SideName {
    Master,
    Slave,
}

impl SideName {
    pub const BOTH: [SideName; 2] = [SideName::Master, SideName::Slave];

    /// The name used in file names, summaries and logs.
    pub fn as_str(self) -> &'static str {
        match self {
            SideName::Master => "master",
            SideName::Slave => "slave",
        }
    }

    /// The side at the other end of the link.
    pub fn other(self) -> SideName {
        match self {
            SideName::Master => SideName::Slave,
            SideName::Slave => SideName::Master,
        }
    }
}

/// What one tick did, recorded at the start of the tick (state at `t_k`, torque over the tick).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TickRecord<const N: usize> {
    pub t: f64,
    pub state: PlantState<N>,
    pub remote: JointSample<N>,
    pub command: Command<N>,
    /// `e = q - q_l`.
    pub error: Vector<N>,
    /// Acceleration under the applied torque at `t_k`.
    pub qdd: Vector<N>,
    pub diagnostics: Diagnostics,
}

/// The remote sample a side uses at a tick, as its runner found it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Remote<const N: usize> {
    /// The sample in use (the other side's placeholder before any qualifies,
    /// [`ExchangeKind::placeholder`]).
    pub sample: JointSample<N>,
    /// Its send time on the sender's clock (s); `None` before any sample qualifies.
    pub send_time: Option<f64>,
}

impl<const N: usize> Remote<N> {
    pub fn new(sample: JointSample<N>, send_time: Option<f64>) -> Self {
        Remote { sample, send_time }
    }
}

/// Who drives the actuators at a tick: the controller, a given safe command, or a ramp from the
/// safe command back to the controller's (a link watchdog's states; the simulation always runs
/// [`Drive::Control`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Drive<const N: usize> {
    /// The controller's command.
    Control,
    /// `safe` instead of the controller's command; the controller is neither asked nor updated,
    /// and a wave exchange sends a zero wave.
    Safe(Command<N>),
    /// `tau = alpha tau_controller + (1 - alpha) safe.tau` (`alpha` clamped to `[0, 1]`); the
    /// controller runs and updates as under [`Drive::Control`]. With `reset`, the controller and
    /// the channel's rate estimate start again first (the first tick of a recovery).
    Recover { alpha: f64, reset: bool, safe: Command<N> },
}

/// What [`Side::step`] did.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Step<const N: usize> {
    pub record: TickRecord<N>,
    /// What this side sends stamped with the tick's time: its measured `(q, qdot)` at the start
    /// of the tick for a state exchange; `(q, outgoing wave)` for a wave exchange (a zero wave
    /// under [`Drive::Safe`]).
    pub sent: JointSample<N>,
    /// A wave exchange's `E_sent` through this tick's outgoing wave (what a wave datagram claims);
    /// `None` for a state exchange.
    pub sent_energy: Option<Vector<N>>,
}

/// A side: plant, controller, its half of the link, the tick period and, optionally, a sensor
/// model.
#[derive(Debug, Clone)]
pub struct Side<const N: usize, R> {
    pub plant: Plant<N, R>,
    controller: AnyController<N, R>,
    channel: Channel<N>,
    pub dt: f64,
    /// What the side sees of its own plant (docs/MODEL.md section 1.6); `None`: the exact state
    /// and acceleration (perfect sensors).
    sensor: Option<Sensor<N>>,
}

impl<const N: usize, R: Robot<N>> Side<N, R> {
    /// A side; its channel is built from what the controller exchanges.
    pub fn new(plant: Plant<N, R>, controller: AnyController<N, R>, dt: f64) -> Self {
        let channel = Channel::new(&controller.exchange(), dt);
        Side { plant, controller, channel, dt, sensor: None }
    }

    /// This side with a sensor model: from now on its controller and its samples see the
    /// sensors' angles, velocity and acceleration estimates instead of the exact state. The first
    /// measurement is of the current state.
    pub fn with_sensor(mut self, config: SensorConfig<N>) -> Self {
        let s = &self.plant.state;
        self.sensor = Some(Sensor::new(config, self.dt, &s.q, &s.qd));
        self
    }

    pub fn controller(&self) -> &AnyController<N, R> {
        &self.controller
    }

    /// The side's half of the link.
    pub fn channel(&self) -> &Channel<N> {
        &self.channel
    }

    /// What this side exchanges with the other.
    pub fn exchange(&self) -> ExchangeKind {
        self.channel.kind()
    }

    /// The wave channel's energy accounts (`None` for a state exchange).
    pub fn channel_energy(&self) -> Option<ChannelEnergy<N>> {
        self.channel.energy()
    }

    /// The sensor model, if the side has one.
    pub fn sensor(&self) -> Option<&Sensor<N>> {
        self.sensor.as_ref()
    }

    /// This side's state as measured (what a state exchange sends at the start of the tick).
    pub fn sample(&self) -> JointSample<N> {
        match &self.sensor {
            None => JointSample::of(&self.plant.state),
            Some(s) => JointSample { q: s.q(), qd: s.qd() },
        }
    }

    /// Every sample through `seq` at once, from the sender's cumulative sent energy through it
    /// (its claim, [`crate::exchange::WaveReceiver::credit_through`]; a no-op for a state
    /// exchange). The simulation and the nodes call it with the newest sample taken, before the
    /// tick.
    pub fn credit_through(&mut self, seq: u64, sent_energy: &Vector<N>) {
        self.channel.credit_through(seq, sent_energy);
    }

    /// The other side restarted (a new session): its claims and sequences start again (a no-op
    /// for a state exchange).
    pub fn new_sender_session(&mut self) {
        self.channel.new_sender_session();
    }

    /// The largest wave a genuine sender sends (`None` for a state exchange).
    pub fn wave_bound(&self) -> Option<f64> {
        self.channel.wave().map(|w| w.wave_bound())
    }

    /// Step the plant over one period at `t` with a held torque and no control (a node's coasting
    /// over a skipped deadline); the sensors keep sampling. Returns the plant's acceleration.
    pub fn coast(&mut self, t: f64, tau: &Vector<N>) -> Result<Vector<N>, PlantError> {
        let qdd = self.plant.step(t, tau, self.dt)?;
        if let Some(s) = &mut self.sensor {
            s.measure(&self.plant.state.q);
        }
        Ok(qdd)
    }

    /// One tick at `t`, in the one order every runner uses (docs/MODEL.md section 4,
    /// docs/CONTROLLERS.md 2.6):
    ///
    /// 1. the channel learns the send time of the sample in use (a wave's estimated rate gain);
    /// 2. on the first tick of a recovery, the controller and the channel's rate estimate reset;
    /// 3. the observation: own state as measured, the remote sample, its second field shaped by
    ///    the channel (a wave's rate gain and energy guard);
    /// 4. the controller's command (pure), unless the drive is safe;
    /// 5. the applied torque: the command, the safe one, or the recovery's blend;
    /// 6. what is sent, stamped `t`: the measured state, or `q` with the outgoing wave;
    /// 7. the plant over `dt` (its acceleration at `t` under the applied torque), then the
    ///    controller's update and the channel's books (not while safe), then the sensors sample.
    ///
    /// Allocates nothing.
    pub fn step(&mut self, t: f64, remote: &Remote<N>, drive: Drive<N>) -> Result<Step<N>, PlantError> {
        let dt = self.dt;
        self.step_with(t, remote, drive, |plant, tau| plant.step(t, tau, dt))
    }

    /// [`Side::step`] for a plant that runs elsewhere (a node's external plant, PLANT-BRIDGE.md):
    /// the state at `t` was measured and set ([`Side::measured`]) before the tick, the torque is
    /// applied by the plant after it, and `qdd` is the acceleration the controller's update sees
    /// (a device measures none: the node differences the measured velocities). The side has no
    /// sensor model (the plant's measurements are its sensors). Allocates nothing.
    pub fn step_measured(&mut self, t: f64, remote: &Remote<N>, drive: Drive<N>, qdd: &Vector<N>) -> Step<N> {
        match self.step_with(t, remote, drive, |_, _| Ok::<_, std::convert::Infallible>(*qdd)) {
            Ok(step) => step,
            Err(never) => match never {},
        }
    }

    /// The plant's state as a plant that runs elsewhere measured it (the state of the coming
    /// [`Side::step_measured`]).
    pub fn measured(&mut self, state: PlantState<N>) {
        self.plant.state = state;
    }

    fn step_with<E>(
        &mut self,
        t: f64,
        remote: &Remote<N>,
        drive: Drive<N>,
        plant_step: impl FnOnce(&mut Plant<N, R>, &Vector<N>) -> Result<Vector<N>, E>,
    ) -> Result<Step<N>, E> {
        self.channel.sample_in_use(t, remote.send_time);
        if let Drive::Recover { reset: true, .. } = drive {
            self.controller.reset();
            self.channel.reset();
        }
        let state = self.plant.state;
        let own = self.sample();
        let seen = self.channel.incoming(t, &remote.sample.qd);
        let obs = Observation {
            t,
            q: own.q,
            qd: own.qd,
            remote_q: remote.sample.q,
            remote_qd: seen,
            remote_send_time: remote.send_time,
        };
        let (command, update) = match drive {
            Drive::Control => (self.controller.command(&obs), true),
            Drive::Safe(safe) => (Command { wave: Vector::<N>::zeros(), ..safe }, false),
            Drive::Recover { alpha, safe, .. } => {
                let c = self.controller.command(&obs);
                let a = alpha.clamp(0.0, 1.0);
                (Command { tau: c.tau * a + safe.tau * (1.0 - a), ..c }, true)
            }
        };
        let sent = match self.channel.kind() {
            ExchangeKind::State => own,
            ExchangeKind::Wave => JointSample { q: own.q, qd: command.wave },
        };
        let qdd = plant_step(&mut self.plant, &command.tau)?;
        let record = TickRecord {
            t,
            state,
            remote: remote.sample,
            command,
            error: obs.error(),
            qdd,
            diagnostics: self.controller.diagnostics(),
        };
        if update {
            let qdd_seen = self.sensor.as_ref().map_or(qdd, |s| s.qdd());
            self.controller.update(&obs, &qdd_seen, self.dt);
            self.channel.book(t, &remote.sample.qd, &command.wave);
        }
        if let Some(s) = &mut self.sensor {
            s.measure(&self.plant.state.q);
        }
        let sent_energy = self.channel.wave().map(|w| w.sent());
        Ok(Step { record, sent, sent_energy })
    }
}
