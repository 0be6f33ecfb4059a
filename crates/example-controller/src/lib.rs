//! An example controller defined outside the toolkit's crates, registered as
//! docs/ADD-A-CONTROLLER.md describes: a plain PD coupling on the delayed remote state with
//! gravity compensation and *no* delay compensation,
//!
//! ```text
//! tau_des = ghat(q) - K (q - q_l(t - T)) - D (qdot - qdot_l(t - T))
//! tau     = clip(P(tau_des / tau_M))        (the actuator stage of the other controllers)
//! ```
//!
//! By default with the paper's physical gains (`K = tau_M K2 = 2` Nm/rad, `D = tau_M K1 = 0.08`
//! Nm s/rad). It has no stability argument, so its gain check proves nothing (`teleop sim` needs
//! `--allow-unproven-gains`). It records one column of its own, the coupling spring's energy
//! `1/2 K |e|^2`. A negative control: stiffened for the zero-delay case it oscillates in
//! saturation at the paper's delays (`tests/negative_control.rs` measures it).
//!
//! This file is everything the controller takes: the law ([`PlainPd`]), its registry entry
//! ([`PlainPdDef`]: name, scenario table, build, check, column). The executable `teleop-example`
//! (`src/main.rs`) is the whole `teleop` command line with it added to the registry.

use serde::Deserialize;
use teleop_core::controller::actuate;
use teleop_core::controller::{AnyController, Command, Controller, Diagnostics, Observation};
use teleop_core::gains::GainReport;
use teleop_core::{Robot, Vector};
use teleop_scenario::{
    CheckContext, ConfigError, ControllerColumn, ControllerDef, Registry, RobotKind, SideContext, Table,
};

/// Plain PD on the delayed remote state, with the nominal gravity.
#[derive(Debug, Clone)]
pub struct PlainPd<const N: usize, R> {
    /// Stiffness `K` (Nm/rad).
    pub k: f64,
    /// Damping `D` on the velocity difference (Nm s/rad).
    pub d: f64,
    /// `tau_M` per joint (Nm).
    pub tau_max: Vector<N>,
    /// Gives `ghat(q)` (blind to any payload).
    pub nominal: R,
    /// `1/2 K |e|^2` at the last update (J), for the recorded column.
    spring: f64,
}

impl<const N: usize, R: Robot<N>> PlainPd<N, R> {
    pub fn new(k: f64, d: f64, tau_max: Vector<N>, nominal: R) -> Self {
        PlainPd { k, d, tau_max, nominal, spring: 0.0 }
    }
}

impl<const N: usize, R: Robot<N>> Controller<N> for PlainPd<N, R> {
    fn command(&self, obs: &Observation<N>) -> Command<N> {
        let tau_des = self.nominal.gravity(&obs.q) - obs.error() * self.k - obs.velocity_error() * self.d;
        actuate(&tau_des, &self.tau_max)
    }

    fn update(&mut self, obs: &Observation<N>, _qdd: &Vector<N>, _dt: f64) {
        self.spring = 0.5 * self.k * obs.error().norm_squared();
    }

    fn reset(&mut self) {
        self.spring = 0.0;
    }

    fn diagnostics(&self) -> Diagnostics {
        let mut d = Diagnostics::default();
        d.columns[0] = self.spring;
        d
    }
}

/// `[plain-pd]` as written.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawPlainPd {
    /// `K` (Nm/rad), every joint.
    pub k_nm_per_rad: f64,
    /// `D` (Nm s/rad), every joint.
    pub d_nms_per_rad: f64,
}

/// The gains of [`PlainPd`], checked: `(K, D)`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlainPdGains {
    pub k: f64,
    pub d: f64,
}

/// The registry entry of [`PlainPd`].
#[derive(Debug)]
pub struct PlainPdDef;

impl ControllerDef for PlainPdDef {
    type Gains = PlainPdGains;
    const NAME: &'static str = "plain-pd";
    const LABEL: &'static str = "plain PD";
    const ABOUT: &'static str =
        "Plain PD on the delayed remote state, no delay compensation (an example): `[plain-pd]`";
    const COLUMNS: &'static [ControllerColumn] =
        &[ControllerColumn { name: "spring", unit: "J", about: "coupling spring energy 1/2 K |e|^2" }];
    /// The paper's physical gains, `K = tau_M K2`, `D = tau_M K1` at `tau_M = 0.2` Nm.
    const DEFAULT_TABLE: Option<&'static str> = Some("k_nm_per_rad = 2.0\nd_nms_per_rad = 0.08\n");

    fn parse(table: &Table<'_>) -> Result<PlainPdGains, ConfigError> {
        let raw: RawPlainPd = table.deserialize()?;
        let v = table.check();
        Ok(PlainPdGains {
            k: v.positive("k_nm_per_rad", raw.k_nm_per_rad)?,
            d: v.non_negative("d_nms_per_rad", raw.d_nms_per_rad)?,
        })
    }

    fn build<const N: usize, R: RobotKind<N>>(g: &PlainPdGains, ctx: &SideContext<'_, N, R>) -> AnyController<N, R> {
        AnyController::custom(PlainPd::<N, R>::new(g.k, g.d, ctx.tau_max(), ctx.robot().clone()))
    }

    fn check<const N: usize, R: RobotKind<N>>(_: &PlainPdGains, _: &CheckContext<'_, N, R>) -> GainReport {
        GainReport::Unchecked {
            reason: "plain PD has no delay-dependent gain condition: nothing is proven (a negative control)".into(),
        }
    }
}

/// The toolkit's controllers and this one: the registry of `teleop-example`.
pub fn registry() -> Registry {
    Registry::builtin().with::<PlainPdDef>()
}
