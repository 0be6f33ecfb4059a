//! `[pd.master]`, `[pd.slave]`: P+d, `tau_des = ghat(q) - K (q - q_l) - B qdot` per joint, and its
//! delay-dependent condition (PD-2) with the discrete-time margin (docs/CONTROLLERS.md section 1).

use serde::{Deserialize, Serialize};
use teleop_core::controller::AnyController;
use teleop_core::gains::{check_pd, GainReport, InertiaBound};
use teleop_core::pd::{PdController, PdGains};
use teleop_core::SideName;

use crate::registry::{CheckContext, ControllerDef, RobotKind, SideContext, Table};
use crate::ConfigError;

/// `[pd.master]` and `[pd.slave]` as written.
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct RawPd {
    pub master: RawPdGains,
    pub slave: RawPdGains,
}

/// One side of P+d, one entry per joint.
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct RawPdGains {
    /// `K` (Nm/rad).
    pub k_nm_per_rad: Vec<f64>,
    /// `B` (Nm s/rad).
    pub b_nms_per_rad: Vec<f64>,
}

/// P+d's gains of both sides, checked (one entry per joint).
#[derive(Debug, Clone, PartialEq)]
pub struct PdSpec {
    pub master_k: Vec<f64>,
    pub master_b: Vec<f64>,
    pub slave_k: Vec<f64>,
    pub slave_b: Vec<f64>,
}

impl PdSpec {
    /// One side's gains for a robot of `N` joints (the lengths were checked to be the scenario's
    /// joint count; a shorter list, impossible from a validated scenario, reads as 0 gains).
    pub fn gains<const N: usize>(&self, side: SideName) -> PdGains<N> {
        let (k, b) = match side {
            SideName::Master => (&self.master_k, &self.master_b),
            SideName::Slave => (&self.slave_k, &self.slave_b),
        };
        PdGains {
            k: std::array::from_fn(|i| k.get(i).copied().unwrap_or(0.0)),
            b: std::array::from_fn(|i| b.get(i).copied().unwrap_or(0.0)),
        }
    }
}

/// The registry's entry of P+d.
#[derive(Debug)]
pub struct Pd;

impl ControllerDef for Pd {
    type Gains = PdSpec;
    const NAME: &'static str = "pd";
    const LABEL: &'static str = "P+d";
    const ABOUT: &'static str = "P+d (Nuno, Basanez, Ortega, Spong): `[pd.master]`, `[pd.slave]`";

    /// (PD-2) itself is the gain check's business.
    fn parse(table: &Table<'_>) -> Result<PdSpec, ConfigError> {
        let raw: RawPd = table.deserialize()?;
        let v = table.check();
        let n = table.joints;
        Ok(PdSpec {
            master_k: v.positive_per_joint("master.k_nm_per_rad", &raw.master.k_nm_per_rad, n)?,
            master_b: v.positive_per_joint("master.b_nms_per_rad", &raw.master.b_nms_per_rad, n)?,
            slave_k: v.positive_per_joint("slave.k_nm_per_rad", &raw.slave.k_nm_per_rad, n)?,
            slave_b: v.positive_per_joint("slave.b_nms_per_rad", &raw.slave.b_nms_per_rad, n)?,
        })
    }

    fn build<const N: usize, R: RobotKind<N>>(g: &PdSpec, ctx: &SideContext<'_, N, R>) -> AnyController<N, R> {
        AnyController::Pd(PdController::new(g.gains::<N>(ctx.side), ctx.tau_max(), ctx.robot().clone()))
    }

    /// (PD-2) needs the inertia's smallest eigenvalue, with the hand's mass on the master.
    fn check<const N: usize, R: RobotKind<N>>(g: &PdSpec, ctx: &CheckContext<'_, N, R>) -> GainReport {
        let s = ctx.scenario;
        let (master, slave) = (g.gains::<N>(SideName::Master), g.gains::<N>(SideName::Slave));
        let inertia_m =
            InertiaBound::of(ctx.robot(), ctx.hand_mass()).for_damping(ctx.robot(), ctx.hand_mass(), &master.b);
        let inertia_s = InertiaBound::of(ctx.robot(), None).for_damping(ctx.robot(), None, &slave.b);
        GainReport::Pd(check_pd(
            &master,
            &slave,
            &s.delay_master_to_slave,
            &s.delay_slave_to_master,
            s.period_s(),
            inertia_m,
            inertia_s,
        ))
    }
}
