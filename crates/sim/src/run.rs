//! The in-process runner: a master and a slave [`Side`] ticking on a simulated clock, each
//! direction delayed by a [`DelayLine`] with the receiver's lookup rule (MODEL.md section 6).

use teleop_core::controller::{AnyController, BaselineController, PaperController};
use teleop_core::plant::{Plant, PlantError};
use teleop_core::{DelayLine, DelayProfile, JointSample, Robot, Side, TickRecord};
use teleop_scenario::{ControllerKind, Scenario, SideSpec};

/// Which side a record or an error belongs to.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SideName {
    Master,
    Slave,
}

impl SideName {
    pub fn as_str(self) -> &'static str {
        match self {
            SideName::Master => "master",
            SideName::Slave => "slave",
        }
    }
}

/// A run stopped early: the plant failed numerically on one side.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
#[error("{} plant failed at tick {tick} (t = {t} s): {source}", side.as_str())]
pub struct StepError {
    pub side: SideName,
    pub tick: u64,
    pub t: f64,
    pub source: PlantError,
}

/// Build one side's controller from the scenario.
pub fn controller_for<const N: usize, R: Robot<N> + Clone>(
    s: &Scenario,
    side: SideName,
    kind: ControllerKind,
    robot: &R,
) -> AnyController<N, R> {
    match kind {
        ControllerKind::Paper => {
            let gains = if side == SideName::Master { s.paper_master } else { s.paper_slave };
            AnyController::Paper(PaperController::new(gains, s.tau_max_nm))
        }
        ControllerKind::Baseline => {
            AnyController::Baseline(BaselineController::new(s.baseline, s.tau_max_nm, robot.clone()))
        }
    }
}

/// Build one side (plant, controller, period) from the scenario: the same constructor serves the
/// simulation and the networked nodes.
pub fn side_for<const N: usize, R: Robot<N> + Clone>(
    s: &Scenario,
    side: SideName,
    kind: ControllerKind,
    robot: &R,
) -> Side<N, R> {
    let spec: &SideSpec = if side == SideName::Master { &s.master } else { &s.slave };
    let plant = Plant::new(robot.clone(), s.plant_config::<N>(spec), s.initial_state::<N>(spec));
    Side::new(plant, controller_for(s, side, kind, robot), s.period_s())
}

/// Master and slave with the two delay lines between them.
#[derive(Debug, Clone)]
pub struct Pair<const N: usize, R> {
    pub master: Side<N, R>,
    pub slave: Side<N, R>,
    to_slave: DelayLine<JointSample<N>>,
    to_master: DelayLine<JointSample<N>>,
    master_initial: JointSample<N>,
    slave_initial: JointSample<N>,
    delay_to_slave: DelayProfile,
    delay_to_master: DelayProfile,
    dt: f64,
    tick: u64,
}

impl<const N: usize, R: Robot<N> + Clone> Pair<N, R> {
    pub fn new(s: &Scenario, robot: &R, kind: ControllerKind) -> Self {
        let master = side_for(s, SideName::Master, kind, robot);
        let slave = side_for(s, SideName::Slave, kind, robot);
        let dt = s.period_s();
        let master_initial = master.sample();
        let slave_initial = slave.sample();
        Pair {
            to_slave: DelayLine::with_capacity(
                DelayLine::<JointSample<N>>::capacity_for(&s.delay_master_to_slave, dt),
                master_initial,
            ),
            to_master: DelayLine::with_capacity(
                DelayLine::<JointSample<N>>::capacity_for(&s.delay_slave_to_master, dt),
                slave_initial,
            ),
            master,
            slave,
            master_initial,
            slave_initial,
            delay_to_slave: s.delay_master_to_slave.clone(),
            delay_to_master: s.delay_slave_to_master.clone(),
            dt,
            tick: 0,
        }
    }

    /// Time of the next tick: `k dt`, computed from the tick count (no accumulated rounding).
    pub fn time(&self) -> f64 {
        self.tick as f64 * self.dt
    }

    /// One tick of both sides. Both send their state at `t_k`, then each looks up the newest
    /// remote sample with `t_send <= t_k - T(t_k)` (the other's initial state before any).
    pub fn step(&mut self) -> Result<(TickRecord<N>, TickRecord<N>), StepError> {
        let t = self.time();
        self.to_slave.push(t, self.master.sample());
        self.to_master.push(t, self.slave.sample());
        let for_slave = self.to_slave.lookup(t, &self.delay_to_slave).map_or(self.master_initial, |(_, s)| s);
        let for_master = self.to_master.lookup(t, &self.delay_to_master).map_or(self.slave_initial, |(_, s)| s);
        let err = |side, source| StepError { side, tick: self.tick, t, source };
        let m = self.master.tick(t, &for_master).map_err(|e| err(SideName::Master, e))?;
        let s = self.slave.tick(t, &for_slave).map_err(|e| err(SideName::Slave, e))?;
        self.tick += 1;
        Ok((m, s))
    }
}
