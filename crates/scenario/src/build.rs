//! What a scenario describes, built: a side (plant and controller) ready to tick, for the
//! simulation and the networked nodes alike (one constructor, so both run the same side), the
//! gain checks of its controllers, and the one dispatch from the scenario's robot model to code
//! generic in the joint count.

use teleop_core::gains::GainReport;
use teleop_core::plant::Plant;
use teleop_core::{DelayProfile, Robot, Side, SideName};

use crate::registry::{CheckContext, Configured, RobotKind, Runner, SideContext};
use crate::{ConfigError, Scenario, Setup, Sides};

/// Code generic in the joint count `N` and the robot `R`, run by [`Scenario::dispatch`] on the
/// scenario's typed [`Sides`]. (A trait rather than a closure: a closure cannot be generic.)
pub trait WithRobot {
    type Output;

    fn with<const N: usize, R: RobotKind<N>>(self, scenario: &Scenario, sides: &Sides<N, R>) -> Self::Output;
}

impl Scenario {
    /// Run `v` on this scenario's robot and sides, with `N` its joint count. The one place that
    /// matches on the robot model.
    pub fn dispatch<V: WithRobot>(&self, v: V) -> V::Output {
        match &self.setup {
            Setup::Phantom(sides) => v.with(self, sides),
            Setup::Planar(sides) => v.with(self, sides),
            Setup::Chain2(sides) => v.with(self, sides),
            Setup::Chain6(sides) => v.with(self, sides),
            Setup::Chain7(sides) => v.with(self, sides),
        }
    }

    /// One actuator limit `tau_M` (Nm) for every joint.
    pub fn set_tau_max_nm(&mut self, tau_max_nm: f64) {
        self.tau_max_nm = tau_max_nm;
        self.tau_max_per_joint_nm.iter_mut().for_each(|t| *t = tau_max_nm);
    }

    /// `tau_M` per joint as a joint-space vector (`N` must be the robot's joint count).
    ///
    /// # Panics
    /// If `N` is not the robot's joint count (a programming error).
    pub fn tau_max_vector<const N: usize>(&self) -> teleop_core::Vector<N> {
        assert_eq!(
            self.tau_max_per_joint_nm.len(),
            N,
            "tau_max_vector::<{N}> of a {}-joint robot",
            self.tau_max_per_joint_nm.len()
        );
        teleop_core::Vector::<N>::from_column_slice(&self.tau_max_per_joint_nm)
    }

    /// The robot's joint count.
    pub fn joints(&self) -> usize {
        struct Joints;
        impl WithRobot for Joints {
            type Output = usize;
            fn with<const N: usize, R: RobotKind<N>>(self, _: &Scenario, _: &Sides<N, R>) -> usize {
                N
            }
        }
        self.dispatch(Joints)
    }

    /// The largest `|g_i|` over the joint range, per joint (for [34]'s design rule).
    pub fn max_gravity_torque(&self) -> Vec<f64> {
        struct MaxGravity;
        impl WithRobot for MaxGravity {
            type Output = Vec<f64>;
            fn with<const N: usize, R: RobotKind<N>>(self, _: &Scenario, sides: &Sides<N, R>) -> Vec<f64> {
                sides.robot.max_gravity_torque().as_slice().to_vec()
            }
        }
        self.dispatch(MaxGravity)
    }

    /// The names of the controllers this scenario has, in the registry's order (what `teleop
    /// compare` runs).
    pub fn controller_names(&self) -> Vec<&'static str> {
        self.controllers.iter().map(Configured::name).collect()
    }

    /// The controller named `name`, if the scenario has it.
    pub fn controller(&self, name: &str) -> Option<&Configured> {
        self.controllers.iter().find(|c| c.name() == name)
    }

    /// Whether the scenario has the controller named `name`.
    pub fn has_controller(&self, name: &str) -> bool {
        self.controller(name).is_some()
    }

    /// The controller named `name`, or the error the front ends print (exit code 2): an unknown
    /// name, or a known controller whose table this scenario lacks.
    pub fn require_controller(&self, name: &str) -> Result<&Configured, ConfigError> {
        if let Some(c) = self.controller(name) {
            return Ok(c);
        }
        let has = self.controller_names().join(", ");
        let reason = if self.registry.get(name).is_some() {
            format!(
                "controller {name} is not available in this scenario: it has no [{name}] gains table (it has gains \
                 for: {has}; docs/CONTROLLERS.md gives default values for the PHANToM only)"
            )
        } else {
            format!("unknown controller {name:?} (known: {})", self.registry.names().join(", "))
        };
        Err(ConfigError { file: self.source.clone(), field: name.to_string(), reason })
    }

    /// The profile of the direction `side` receives (the master receives `T_s`, the slave `T_m`).
    pub fn incoming_delay(&self, side: SideName) -> &DelayProfile {
        match side {
            SideName::Master => &self.delay_slave_to_master,
            SideName::Slave => &self.delay_master_to_slave,
        }
    }

    /// One side (plant, controller, period), ready to tick where it runs (the nodes:
    /// [`Runner::Node`]); `sides` are this scenario's (from [`Scenario::dispatch`]).
    pub fn side_for<const N: usize, R: RobotKind<N>>(
        &self,
        sides: &Sides<N, R>,
        side: SideName,
        controller: &Configured,
        runner: Runner,
    ) -> Side<N, R> {
        let spec = sides.spec(side);
        let plant = Plant::new(sides.robot.clone(), spec.plant, spec.initial);
        let ctx = SideContext { scenario: self, sides, side, runner };
        let built =
            Side::new(plant, R::build(controller.entry.as_ref(), controller.gains.as_ref(), &ctx), self.period_s());
        match spec.sensor {
            Some(sensor) => built.with_sensor(sensor),
            None => built,
        }
    }

    /// The gain check of the controller named `name` on this scenario.
    pub fn check_gains(&self, name: &str) -> Result<GainReport, ConfigError> {
        struct Check<'a>(&'a Configured);
        impl WithRobot for Check<'_> {
            type Output = GainReport;
            fn with<const N: usize, R: RobotKind<N>>(self, s: &Scenario, sides: &Sides<N, R>) -> GainReport {
                R::check(self.0.entry.as_ref(), self.0.gains.as_ref(), &CheckContext { scenario: s, sides })
            }
        }
        let c = self.require_controller(name)?;
        Ok(self.dispatch(Check(c)))
    }

    /// The joint ranges a node takes as possible (`[plausibility]`): the robot's joint limits,
    /// each widened by `joint_margin_rad` on both sides. Speeds are bounded by
    /// `plausibility.max_speed_rad_s`.
    pub fn plausible_ranges<const N: usize, R: Robot<N>>(&self, sides: &Sides<N, R>) -> [[f64; 2]; N] {
        let m = self.plausibility.joint_margin_rad;
        sides.robot.joint_limits().map(|[lo, hi]| [lo - m, hi + m])
    }
}
